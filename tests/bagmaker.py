"""Write Fetch-like robot bags with rosbags' own ROS 1 and ROS 2 writers, for the converter tests.

A bag holds a head camera (raw `rgb8` / `bgr8` / `rgba8` / `mono8`, or compressed JPEG /
PNG), depth (`16UC1`, `32FC1` or `compressedDepth`), camera info, tf (map → odom slow,
odom → base_link fast, static base_link → camera), joint states, odometry and a map;
optionally the on-robot agent topics and a type known only from the bag's definitions.

Frame k's pixels and depth encode k (`rgb_pixels(k)`, `depth_mm(k)`), so a test can tell
which frame and which depth image became a step.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from owmm_logs.geometry import make_transform, matrix_to_quat, rpy_to_quat

NS = 1_000_000_000
T0 = 1_700_000_000 * NS          # the recording's first stamp
CAMERA_FRAME = "head_camera_rgb_optical_frame"
JOINTS = ("torso_lift_joint", "head_pan_joint", "head_tilt_joint", "shoulder_pan_joint")
CUSTOM_TYPE = "fetch_lab_msgs/msg/BatteryState"
CUSTOM_DEF = "float32 voltage\nuint8 charge_percent\nstring note\n"
TF_DEF = "geometry_msgs/TransformStamped[] transforms\n"
# T_base_camera: 1.1 m up, looking along +x (optical: z forward, x right, y down).
T_BASE_CAMERA = make_transform((0.15, 0.0, 1.1), rpy_to_quat(-math.pi / 2, 0, -math.pi / 2))


@dataclass
class BagSpec:
    """What goes into a test bag."""
    fmt: str = "ros2-mcap"               # "ros1" | "ros2-mcap" | "ros2-sqlite3"
    seconds: float = 6.0
    fps: float = 5.0
    width: int = 64
    height: int = 48
    rgb: str | None = "rgb8"             # rgb8 bgr8 rgba8 mono8 jpeg png, or None
    rgb_topic: str | None = None         # default: the Fetch raw / compressed topic
    depth: str | None = "16UC1"          # 16UC1 32FC1 compressedDepth16 compressedDepth32, or None
    depth_lag_s: float = 0.0             # depth stamps trail the RGB stamps by this much
    camera_info: bool = True
    tf: bool = True
    tf_static: bool = True
    map_frame: bool = True               # tf has map → odom
    odom_in_tf: bool = True              # odom → base_link on /tf (else only on /odom)
    tf_until_s: float | None = None      # dynamic tf stops after this time
    joint_states: bool = True
    odom: bool = True
    occupancy: bool = True
    noise: bool = False                  # camera-like noise on the RGB frames
    custom: bool = False                 # a topic of a type only the bag defines
    agent: bool = False                  # /owmm/agent/* + /owmm/scene_frames/* topics
    window: tuple[float, float] | None = None   # only the messages in [a, b) s (a split file)
    broken_frames: tuple[int, ...] = ()  # raw RGB frames whose pixel data is cut short
    task: str = "Move the red mug from the oak dining table to the white sofa."
    robot_description: str | None = None  # a latched /robot_description (std_msgs/String) with this URDF

    @property
    def frames(self) -> int:
        return int(round(self.seconds * self.fps))

    def stamp(self, k: int) -> int:
        return T0 + int(round(k * NS / self.fps))


def rgb_pixels(k: int, w: int, h: int, noise: bool = False) -> np.ndarray:
    """Frame k as H×W×3 RGB uint8: a gradient whose red channel base is 10·k (plus, with
    `noise`, seeded sensor noise of up to 16 levels, so that PNG works as on camera frames)."""
    x = np.linspace(0, 200, w, dtype=np.float32)[None, :]
    y = np.linspace(0, 50, h, dtype=np.float32)[:, None]
    img = np.empty((h, w, 3), np.uint8)
    img[..., 0] = (10 * k) % 200
    img[..., 1] = (x + y).astype(np.uint8)
    img[..., 2] = (200 - x).astype(np.uint8).repeat(h, 0)
    if noise:
        img += np.random.default_rng(k).integers(0, 16, img.shape, dtype=np.uint8)
    return img


def depth_mm(k: int, w: int, h: int) -> np.ndarray:
    """Depth image k in mm: 1000 + 10·k + row."""
    return (1000 + 10 * k + np.arange(h, dtype=np.uint16)[:, None]).repeat(w, 1).astype(np.uint16)


def base_pose(t_s: float) -> np.ndarray:
    """odom → base_link: driving along x at 0.5 m/s, turning slowly."""
    yaw = 0.1 * t_s
    return make_transform((0.5 * t_s, 0.0, 0.0), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))


def map_odom(t_s: float) -> np.ndarray:
    return make_transform((1.0 + 0.01 * t_s, -2.0, 0.0))


def camera_pose(t_s: float) -> np.ndarray:
    """The true T_map_camera at time t (s from T0)."""
    return map_odom(t_s) @ base_pose(t_s) @ T_BASE_CAMERA


def compressed_depth(mm: np.ndarray | None, metres: np.ndarray | None) -> bytes:
    """compressed_depth_image_transport's PNG codec: 12-byte config header + PNG."""
    if mm is not None:
        ok, png = cv2.imencode(".png", mm)
        return struct.pack("<iff", 0, 0.0, 0.0) + png.tobytes()
    assert metres is not None
    z0, dmax = 100.0, 10.0
    a = z0 * (z0 + 1.0)
    b = 1.0 - a / dmax
    with np.errstate(divide="ignore"):
        q = np.where(metres > 0, a / metres + b, 0).astype(np.uint16)
    ok, png = cv2.imencode(".png", q)
    return struct.pack("<iff", 0, a, b) + png.tobytes()


class _Out:
    """One bag writer, ROS 1 or ROS 2, with message builders of its ROS version."""

    def __init__(self, path: Path, fmt: str) -> None:
        self.ros1 = fmt == "ros1"
        self.store = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        extra = get_types_from_msg(CUSTOM_DEF, CUSTOM_TYPE)
        if self.ros1:
            extra.update(get_types_from_msg(TF_DEF, "tf2_msgs/msg/TFMessage"))
        self.store.register(extra)
        if self.ros1:
            self.w: Any = Writer1(path)
        else:
            plugin = StoragePlugin.MCAP if fmt == "ros2-mcap" else StoragePlugin.SQLITE3
            self.w = Writer2(path, version=9, storage_plugin=plugin)
        self.w.open()
        self.conns: dict[str, Any] = {}
        self.T = self.store.types

    def connection(self, topic: str, msgtype: str) -> Any:
        if topic not in self.conns:
            self.conns[topic] = self.w.add_connection(topic, msgtype, typestore=self.store)
        return self.conns[topic]

    def write(self, topic: str, msgtype: str, t_ns: int, msg: Any) -> None:
        data = self.store.serialize_ros1(msg, msgtype) if self.ros1 else self.store.serialize_cdr(msg, msgtype)
        self.w.write(self.connection(topic, msgtype), t_ns, data)

    def header(self, t_ns: int, frame: str) -> Any:
        sec, nsec = divmod(t_ns, NS)
        stamp = self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        if self.ros1:
            return self.T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def image(self, t_ns: int, frame: str, arr: np.ndarray, encoding: str) -> Any:
        arr = np.ascontiguousarray(arr)
        h, w = arr.shape[:2]
        return self.T["sensor_msgs/msg/Image"](header=self.header(t_ns, frame), height=h, width=w,
                                               encoding=encoding, is_bigendian=0, step=arr.nbytes // h,
                                               data=arr.view(np.uint8).reshape(-1))

    def compressed(self, t_ns: int, frame: str, fmt: str, data: bytes) -> Any:
        return self.T["sensor_msgs/msg/CompressedImage"](header=self.header(t_ns, frame), format=fmt,
                                                         data=np.frombuffer(data, np.uint8))

    def _vec(self, name: str, **kw: float) -> Any:
        return self.T[name](**kw)

    def transform(self, t_ns: int, parent: str, child: str, m: np.ndarray) -> Any:
        x, y, z, w = matrix_to_quat(m[:3, :3])
        tr = self.T["geometry_msgs/msg/Transform"](
            translation=self._vec("geometry_msgs/msg/Vector3", x=m[0, 3], y=m[1, 3], z=m[2, 3]),
            rotation=self._vec("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w))
        return self.T["geometry_msgs/msg/TransformStamped"](header=self.header(t_ns, parent),
                                                            child_frame_id=child, transform=tr)

    def pose(self, m: np.ndarray) -> Any:
        x, y, z, w = matrix_to_quat(m[:3, :3])
        return self.T["geometry_msgs/msg/Pose"](
            position=self._vec("geometry_msgs/msg/Point", x=m[0, 3], y=m[1, 3], z=m[2, 3]),
            orientation=self._vec("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w))

    def camera_info(self, t_ns: int, w: int, h: int) -> Any:
        fx = w / 2.0
        k = np.array([fx, 0, w / 2, 0, fx, h / 2, 0, 0, 1], np.float64)
        p = np.array([fx, 0, w / 2, 0, 0, fx, h / 2, 0, 0, 0, 1, 0], np.float64)
        d, r = np.array([0.01, -0.02, 0, 0, 0], np.float64), np.eye(3).reshape(-1)
        roi = self.T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        fields = {"D": d, "K": k, "R": r, "P": p} if self.ros1 else {"d": d, "k": k, "r": r, "p": p}
        return self.T["sensor_msgs/msg/CameraInfo"](header=self.header(t_ns, CAMERA_FRAME), height=h, width=w,
                                                    distortion_model="plumb_bob", binning_x=0, binning_y=0,
                                                    roi=roi, **fields)

    def close(self) -> None:
        self.w.close()


def _rgb_message(o: _Out, spec: BagSpec, k: int, t: int) -> tuple[str, str, Any]:
    px = rgb_pixels(k, spec.width, spec.height, spec.noise)
    raw_topic, comp_topic = "/head_camera/rgb/image_raw", "/head_camera/rgb/image_raw/compressed"
    enc = spec.rgb
    assert enc is not None
    if enc in ("jpeg", "png"):
        ok, buf = cv2.imencode(f".{'jpg' if enc == 'jpeg' else 'png'}", cv2.cvtColor(px, cv2.COLOR_RGB2BGR))
        fmt = "rgb8; jpeg compressed bgr8" if enc == "jpeg" else "rgb8; png compressed bgr8"
        return (spec.rgb_topic or comp_topic, "sensor_msgs/msg/CompressedImage",
                o.compressed(t, CAMERA_FRAME, fmt, buf.tobytes()))
    arr = {"rgb8": px, "bgr8": px[..., ::-1], "rgba8": np.dstack([px, np.full(px.shape[:2], 255, np.uint8)]),
           "mono8": cv2.cvtColor(px, cv2.COLOR_RGB2GRAY)}[enc]
    return spec.rgb_topic or raw_topic, "sensor_msgs/msg/Image", o.image(t, CAMERA_FRAME, arr, enc)


def _depth_message(o: _Out, spec: BagSpec, k: int, t: int) -> tuple[str, str, Any]:
    mm = depth_mm(k, spec.width, spec.height)
    raw = "/head_camera/depth_registered/image_raw"
    if spec.depth == "16UC1":
        return raw, "sensor_msgs/msg/Image", o.image(t, CAMERA_FRAME, mm, "16UC1")
    if spec.depth == "32FC1":
        return raw, "sensor_msgs/msg/Image", o.image(t, CAMERA_FRAME, mm.astype(np.float32) / 1000, "32FC1")
    topic = raw + "/compressedDepth"
    if spec.depth == "compressedDepth16":
        return topic, "sensor_msgs/msg/CompressedImage", o.compressed(
            t, CAMERA_FRAME, "16UC1; compressedDepth png", compressed_depth(mm, None))
    assert spec.depth == "compressedDepth32"
    return topic, "sensor_msgs/msg/CompressedImage", o.compressed(
        t, CAMERA_FRAME, "32FC1; compressedDepth png", compressed_depth(None, mm.astype(np.float32) / 1000))


def write_bag(path: Path, spec: BagSpec | None = None) -> Path:
    """Write the bag `spec` describes to `path` (a .bag file or a ROS 2 bag directory)."""
    spec = spec or BagSpec()
    o = _Out(path, spec.fmt)
    events: list[tuple[int, int, str, str, Any]] = []      # (log time, order, topic, type, msg)

    def put(t: int, topic: str, msgtype: str, msg: Any) -> None:
        events.append((t, len(events), topic, msgtype, msg))

    tfm = "tf2_msgs/msg/TFMessage"
    if spec.tf_static:
        put(T0, "/tf_static", tfm, o.T[tfm](transforms=[
            o.transform(T0, "base_link", "head_camera_link", T_BASE_CAMERA @ np.linalg.inv(
                make_transform((0, 0, 0), rpy_to_quat(-math.pi / 2, 0, -math.pi / 2)))),
            o.transform(T0, "head_camera_link", CAMERA_FRAME,
                        make_transform((0, 0, 0), rpy_to_quat(-math.pi / 2, 0, -math.pi / 2)))]))
    end = T0 + int(spec.seconds * NS)
    if spec.tf:
        tf_end = end if spec.tf_until_s is None else T0 + int(spec.tf_until_s * NS)
        for t in range(T0 - NS // 10, tf_end + NS // 10, NS // 20):          # 20 Hz, a little beyond
            s = (t - T0) / NS
            trs = [o.transform(t, "base_link", "torso_lift_link", make_transform((0, 0, 0.3 + 0.01 * s)))]
            if spec.odom_in_tf:
                trs.append(o.transform(t, "odom", "base_link", base_pose(s)))
            put(t, "/tf", tfm, o.T[tfm](transforms=trs))
        if spec.map_frame:
            for t in range(T0 - NS // 2, tf_end + NS // 2, NS // 2):         # 2 Hz, as AMCL
                put(t, "/tf", tfm, o.T[tfm](transforms=[o.transform(t, "map", "odom", map_odom((t - T0) / NS))]))
    if spec.odom:
        odt = "nav_msgs/msg/Odometry"
        for t in range(T0, end, NS // 10):
            pc = o.T["geometry_msgs/msg/PoseWithCovariance"](pose=o.pose(base_pose((t - T0) / NS)),
                                                             covariance=np.zeros(36))
            tw = o.T["geometry_msgs/msg/Twist"](linear=o._vec("geometry_msgs/msg/Vector3", x=0.5, y=0, z=0),
                                                angular=o._vec("geometry_msgs/msg/Vector3", x=0, y=0, z=0.1))
            twc = o.T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36))
            put(t, "/odom", odt, o.T[odt](header=o.header(t, "odom"), child_frame_id="base_link", pose=pc, twist=twc))
    if spec.joint_states:
        for t in range(T0, end, NS // 10):
            s = (t - T0) / NS
            put(t, "/joint_states", "sensor_msgs/msg/JointState", o.T["sensor_msgs/msg/JointState"](
                header=o.header(t, ""), name=list(JOINTS), position=np.array([0.3, 0.1 * s, 0.2, -0.5]),
                velocity=np.zeros(4), effort=np.zeros(4)))
    if spec.occupancy:
        grid = "nav_msgs/msg/OccupancyGrid"
        meta = o.T["nav_msgs/msg/MapMetaData"](map_load_time=o.header(T0, "").stamp, resolution=0.05, width=20,
                                              height=10, origin=o.pose(make_transform((-0.5, -0.25, 0))))
        put(T0, "/map", grid, o.T[grid](header=o.header(T0, "map"), info=meta,
                                        data=(np.arange(200) % 101).astype(np.int8)))
    if spec.robot_description is not None:
        put(T0, "/robot_description", "std_msgs/msg/String", o.T["std_msgs/msg/String"](data=spec.robot_description))
    if spec.custom:
        for t in range(T0, end, NS):
            put(t, "/battery", CUSTOM_TYPE, o.T[CUSTOM_TYPE](voltage=24.5, charge_percent=80, note="ok"))

    for k in range(spec.frames):
        t = spec.stamp(k)
        if spec.rgb is not None:
            topic, typ, msg = _rgb_message(o, spec, k, t)
            if k in spec.broken_frames:
                msg.data = msg.data[:10]
            put(t, topic, typ, msg)
        if spec.depth is not None:
            td = t + int(spec.depth_lag_s * NS)
            topic, typ, msg = _depth_message(o, spec, k, td)
            put(td, topic, typ, msg)
        if spec.camera_info:
            put(t, "/head_camera/rgb/camera_info", "sensor_msgs/msg/CameraInfo",
                o.camera_info(t, spec.width, spec.height))
    if spec.agent:
        _agent_topics(o, spec, put)

    for t, _, topic, typ, msg in sorted(events, key=lambda e: (e[0], e[1])):
        if spec.window is None or spec.window[0] <= (t - T0) / NS < spec.window[1]:
            o.write(topic, typ, t, msg)
    o.close()
    return path


def jpeg_of(k: int, spec: BagSpec) -> bytes:
    px = rgb_pixels(k, spec.width, spec.height, spec.noise)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(px, cv2.COLOR_RGB2BGR))
    return buf.tobytes()


AGENT_FRAMES = (4, 14, 24)      # camera frames the agent asked about (needs spec.rgb == "jpeg")


def _agent_topics(o: _Out, spec: BagSpec, put: Any) -> None:
    """What an on-robot agent would publish: 8 scene frames, then a request / response /
    action / step record per step, made with the project's own prompt and records."""
    from owmm_logs import contract
    from owmm_logs.agent.parse import format_answer, parse_action
    from owmm_logs.agent.prompt import build_prompt
    from owmm_logs.agent.records import action_record, request_record
    from owmm_logs.agent.types import PromptImage
    from owmm_logs.digest import dumps

    s = "std_msgs/msg/String"
    scene: list[PromptImage] = []
    for i in range(1, 9):
        data = jpeg_of(30 + i, spec)
        t = T0 - NS + i
        put(t, contract.SCENE_IMAGES, "sensor_msgs/msg/CompressedImage",
            o.compressed(t, f"scene_frame_{i}", "jpeg", data))
        put(t, contract.SCENE_POSES, "geometry_msgs/msg/PoseStamped", o.T["geometry_msgs/msg/PoseStamped"](
            header=o.header(t, "map"), pose=o.pose(make_transform((float(i), 0.0, 1.1)))))
        scene.append(PromptImage(data, "jpeg", "scene", i, contract.SCENE_IMAGES, t))
    answers = [format_answer("search_scene_frame", frame=3), format_answer("nav_to_point", box=(400, 500, 600, 700)),
               format_answer("pick", box=(450, 450, 550, 550))]
    history = ""
    for step, (k, answer) in enumerate(zip(AGENT_FRAMES, answers)):
        t_img = spec.stamp(k)
        ego = PromptImage(jpeg_of(k, spec), "jpeg", "ego", 9, "/head_camera/rgb/image_raw/compressed", t_img)
        prompt = build_prompt(spec.task, scene, ego, history)
        t_req = t_img + NS // 10
        request = request_record(prompt, step, "owmm-vlm-8b", {"temperature": 0})
        put(t_req, contract.REQUEST, s, o.T[s](data=dumps(request)))
        put(t_req + NS // 2, contract.RESPONSE, s, o.T[s](data=answer))
        act = parse_action(answer)
        put(t_req + NS // 2 + 1, contract.ACTION, s, o.T[s](data=dumps(action_record(act, step, None))))
        put(t_req + NS // 2 + 2, contract.STEP, s, o.T[s](data=dumps({
            "schema": contract.STEP_SCHEMA, "index": step, "start_ns": t_img, "end_ns": t_req + NS // 2 + 2,
            "model": "owmm-vlm-8b", "latency_s": 0.5, "outcome": "ok", "ground_truth": None,
            "battery": 80})))
        history = act.summarization or ""
