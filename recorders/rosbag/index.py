"""Pass 1: read the recording once and index what a conversion may need.

Image topics are indexed by their header stamps, read from the serialised bytes (no
pixel is decoded here); the small topics (tf, camera info, joint states, odometry, the
map, the robot's agent and scene-frame topics) are decoded and kept. Pass 2 then fetches
only the few images that become steps or scene frames.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from rosbags.interfaces import Connection

from owmm_logs import contract, rosmsg
from owmm_logs.episode import JointSample
from owmm_logs.geometry import make_transform
from recorders.rosbag import images
from recorders.rosbag.bag import Bag, header_of
from recorders.rosbag.messages import CameraModel
from recorders.rosbag.poses import TfStore, pose_values, transform_values
from recorders.rosbag.progress import Bar
from recorders.rosbag.topicmap import ROLES, TopicMap

STRING = "std_msgs/msg/String"
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
ROLE_TYPES: dict[str, tuple[str, ...]] = {
    "rgb": images.IMAGE_TYPES, "depth": images.IMAGE_TYPES,
    "camera_info": ("sensor_msgs/msg/CameraInfo",), "joint_states": ("sensor_msgs/msg/JointState",),
    "tf": TF_TYPES, "tf_static": TF_TYPES, "odom": ("nav_msgs/msg/Odometry",),
    "map": ("nav_msgs/msg/OccupancyGrid",),
    "request": (STRING,), "response": (STRING,), "action": (STRING,), "step": (STRING,),
    "scene_images": (images.COMPRESSED,), "scene_poses": ("geometry_msgs/msg/PoseStamped",),
    "robot_description": (STRING,),
}


@dataclass(frozen=True)
class FrameRef:
    """Where one image message lives in the bag."""
    stamp_ns: int              # header.stamp (the bag time when the header has none)
    log_time: int              # the bag's record time (how pass 2 finds it)
    conn: Connection
    frame_id: str


@dataclass
class Stream:
    topic: str
    msgtype: str
    desc: str = ""
    frames: list[FrameRef] = field(default_factory=list)

    @cached_property
    def stamps(self) -> list[int]:
        return [f.stamp_ns for f in self.frames]

    @property
    def frame_id(self) -> str:
        return next((f.frame_id for f in self.frames if f.frame_id), "")


@dataclass(frozen=True)
class RobotSceneFrame:
    """A scene frame the robot's agent recorded on /owmm/scene_frames/*."""
    index: int
    data: bytes
    format: str
    stamp_ns: int
    pose: np.ndarray | None


@dataclass
class BagIndex:
    topics: dict[str, str]                                 # role → the bag topic used
    ignored: dict[str, str] = field(default_factory=dict)  # role → why its topic was not used
    rgb: Stream | None = None
    depth: Stream | None = None
    camera_info: list[tuple[int, CameraModel]] = field(default_factory=list)
    joints: list[JointSample] = field(default_factory=list)
    tf: TfStore = field(default_factory=TfStore)
    grid: tuple[int, Any] | None = None                   # (stamp, message) of the latest map
    robot_description: str | None = None                  # the bag's own URDF (the latest)
    agent: dict[str, list[tuple[int, str]]] = field(default_factory=dict)
    scene_frames: list[RobotSceneFrame] = field(default_factory=list)
    bad: Counter[str] = field(default_factory=Counter)     # topic → undecodable messages

    @cached_property
    def info_stamps(self) -> list[int]:
        return [s for s, _ in self.camera_info]

    @cached_property
    def joint_stamps(self) -> list[int]:
        return [j.stamp_ns for j in self.joints]


def resolve_topics(bag: Bag, tmap: TopicMap) -> tuple[dict[str, str], dict[str, str]]:
    """(role → bag topic, role → why a present topic was passed over) for every role."""
    used: dict[str, str] = {}
    ignored: dict[str, str] = {}
    for role in ROLES:
        for topic in tmap.candidates(role):
            if topic not in bag.topics:
                continue
            msgtype = bag.msgtype(topic)
            if msgtype in ROLE_TYPES[role]:
                used[role] = topic
                break
            ignored.setdefault(role, f"{topic} is {msgtype}, not {' or '.join(ROLE_TYPES[role])}")
    return used, ignored


def _stamp(msg: Any, log_time: int) -> int:
    s = rosmsg.stamp_of(msg)
    return s if s else log_time


class _Indexer:
    def __init__(self, bag: Bag, index: BagIndex) -> None:
        self.bag, self.ix = bag, index
        self.handlers: dict[str, Callable[[Connection, int, bytes], None]] = {}
        self._odom: list[tuple[int, str, str, Any]] = []
        self._scene_images: list[tuple[int, Any]] = []
        self._scene_poses: list[Any] = []
        t = index.topics
        for role, fn in (("rgb", self._rgb), ("depth", self._depth), ("camera_info", self._info),
                         ("joint_states", self._joints), ("tf", self._tf), ("tf_static", self._tf_static),
                         ("odom", self._odometry), ("map", self._map), ("scene_images", self._scene_image),
                         ("scene_poses", self._scene_pose), ("robot_description", self._robot_description)):
            if role in t:
                self.handlers[t[role]] = fn
        for role in ("request", "response", "action", "step"):
            if role in t:
                index.agent[role] = []
                self.handlers[t[role]] = self._agent(role)
        if "rgb" in t:
            index.rgb = Stream(t["rgb"], bag.msgtype(t["rgb"]))
        if "depth" in t and t["depth"] != t.get("rgb"):
            index.depth = Stream(t["depth"], bag.msgtype(t["depth"]))

    def _decode(self, conn: Connection, raw: bytes) -> Any | None:
        try:
            return self.bag.deserialize(raw, conn.msgtype)
        except ValueError:
            self.ix.bad[conn.topic] += 1
            return None

    # --- images: stamps only ----------------------------------------------------
    def _image(self, stream: Stream, check: Callable[[Any, str, str], str],
               conn: Connection, log_time: int, raw: bytes) -> None:
        try:
            stamp, frame = header_of(raw, self.bag.ros1)
        except ValueError:
            self.ix.bad[conn.topic] += 1
            return
        if not stream.desc:       # the first frame says what the stream is
            msg = self._decode(conn, raw)
            if msg is None:
                return
            stream.desc = check(msg, conn.msgtype, conn.topic)
        stream.frames.append(FrameRef(stamp or log_time, log_time, conn, frame.lstrip("/")))

    def _rgb(self, conn: Connection, t: int, raw: bytes) -> None:
        assert self.ix.rgb is not None
        self._image(self.ix.rgb, images.check_rgb_stream, conn, t, raw)

    def _depth(self, conn: Connection, t: int, raw: bytes) -> None:
        assert self.ix.depth is not None
        self._image(self.ix.depth, images.check_depth_stream, conn, t, raw)

    # --- small topics -------------------------------------------------------------
    def _info(self, conn: Connection, t: int, raw: bytes) -> None:
        if (msg := self._decode(conn, raw)) is not None:
            model = CameraModel.of(msg)
            prev = self.ix.camera_info[-1][1] if self.ix.camera_info else None
            self.ix.camera_info.append((_stamp(msg, t), prev if prev == model else model))

    def _joints(self, conn: Connection, t: int, raw: bytes) -> None:
        if (msg := self._decode(conn, raw)) is not None:
            self.ix.joints.append(JointSample.of(_stamp(msg, t), msg))

    def _transforms(self, conn: Connection, t: int, raw: bytes, static: bool) -> None:
        if (msg := self._decode(conn, raw)) is None:
            return
        for ts in msg.transforms:
            xyz, q = transform_values(ts.transform)
            self.ix.tf.add(_stamp(ts, t), str(ts.header.frame_id).lstrip("/"),
                           str(ts.child_frame_id).lstrip("/"), xyz, q, static=static)

    def _tf(self, conn: Connection, t: int, raw: bytes) -> None:
        self._transforms(conn, t, raw, False)

    def _tf_static(self, conn: Connection, t: int, raw: bytes) -> None:
        self._transforms(conn, t, raw, True)

    def _odometry(self, conn: Connection, t: int, raw: bytes) -> None:
        if (msg := self._decode(conn, raw)) is not None:
            self._odom.append((_stamp(msg, t), str(msg.header.frame_id).lstrip("/"),
                               str(msg.child_frame_id).lstrip("/"), msg.pose.pose))

    def _map(self, conn: Connection, t: int, raw: bytes) -> None:
        if (msg := self._decode(conn, raw)) is not None:
            self.ix.grid = (_stamp(msg, t), msg)

    def _robot_description(self, conn: Connection, t: int, raw: bytes) -> None:
        if (msg := self._decode(conn, raw)) is not None:
            self.ix.robot_description = str(msg.data)

    def _agent(self, role: str) -> Callable[[Connection, int, bytes], None]:
        def handle(conn: Connection, t: int, raw: bytes) -> None:
            if (msg := self._decode(conn, raw)) is not None:
                self.ix.agent[role].append((t, str(msg.data)))
        return handle

    def _scene_image(self, conn: Connection, t: int, raw: bytes) -> None:
        if (msg := self._decode(conn, raw)) is not None:
            self._scene_images.append((_stamp(msg, t), msg))

    def _scene_pose(self, conn: Connection, t: int, raw: bytes) -> None:
        if (msg := self._decode(conn, raw)) is not None:
            self._scene_poses.append(msg)

    # --- the end ------------------------------------------------------------------
    def finish(self) -> None:
        ix = self.ix
        # Odometry stands in for the odom → base edge only where tf lacks it.
        fallback = {c for _, _, c, _ in self._odom if c and not ix.tf.has_edge(c)}
        for stamp, parent, child, pose in self._odom:
            if child in fallback:
                xyz, q = pose_values(pose)
                ix.tf.add(stamp, parent, child, xyz, q)
        ix.tf.finish()
        for s in (ix.rgb, ix.depth):
            if s is not None:
                s.frames.sort(key=lambda f: (f.stamp_ns, f.log_time))
        ix.camera_info.sort(key=lambda x: x[0])
        ix.joints.sort(key=lambda j: j.stamp_ns)
        self._robot_scene_frames()

    def _robot_scene_frames(self) -> None:
        seen: set[int] = set()
        for i, (stamp, msg) in enumerate(self._scene_images):
            idx = contract.scene_frame_index(str(msg.header.frame_id))
            if idx is None or idx in seen:
                continue
            data = bytes(np.asarray(msg.data, dtype=np.uint8))
            kind = images.compressed_kind(data)
            if kind is None:
                self.ix.bad[self.ix.topics["scene_images"]] += 1
                continue
            pose = None
            if i < len(self._scene_poses):
                xyz, q = pose_values(self._scene_poses[i].pose)
                pose = make_transform(xyz, q)
            seen.add(idx)
            self.ix.scene_frames.append(RobotSceneFrame(idx, data, kind, stamp, pose))
        self.ix.scene_frames.sort(key=lambda f: f.index)


def build_index(bag: Bag, tmap: TopicMap, bar: Bar | None = None) -> BagIndex:
    """Read every message of the mapped topics once (log-time order) and index them."""
    used, ignored = resolve_topics(bag, tmap)
    ix = BagIndex(used, ignored)
    indexer = _Indexer(bag, ix)
    conns = bag.connections(list(indexer.handlers))
    handlers = indexer.handlers
    bar = bar if bar is not None else Bar(False)
    with bar.task("reading", sum(int(c.msgcount) for c in conns)) as advance:
        n = 0
        for conn, t, raw in bag.messages(conns):
            handlers[conn.topic](conn, t, raw)
            n += 1
            if n & 255 == 0:
                advance(256)
    indexer.finish()
    return ix


def parse_json(text: str) -> dict[str, Any] | None:
    """A JSON object from an agent String topic, or None."""
    try:
        v = json.loads(text)
    except (ValueError, RecursionError):
        return None
    return v if isinstance(v, dict) else None
