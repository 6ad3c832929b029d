"""ROS 2 message types of the contract through the rosbags type store: definitions,
serialisation, builders, and decoding with the hand decoders of `owmm_logs.cdr` first.

Built on the rosbags type store (ROS 2 Humble definitions), so that the bytes we write
are the bytes `ros2 bag`, rosbags and mcap_ros2 expect, and the schema text is the full
concatenated `ros2msg` definition rosbag2 writes. Reading decodes the contract's types
directly (`cdr`); the store loads on first need.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from functools import cache, lru_cache
from typing import Any

import numpy as np

from owmm_logs import cdr
from owmm_logs.errors import MessageDecodeError
from owmm_logs.geometry import Intrinsics, Transform, matrix_to_quat

# foxglove_msgs (Foxglove's ROS package, ros-<distro>-foxglove-msgs): the types Foxglove's
# Image panel draws as annotations. The Humble store lacks them, so their .msg text is
# registered here, as the package publishes it (comments left out).
FOXGLOVE_MSGS: dict[str, str] = {
    "foxglove_msgs/msg/Color": "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
    "foxglove_msgs/msg/Point2": "float64 x\nfloat64 y\n",
    "foxglove_msgs/msg/CircleAnnotation": (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nfloat64 diameter\n"
        "float64 thickness\nfoxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color\n"),
    "foxglove_msgs/msg/PointsAnnotation": (
        "uint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\nuint8 LINE_STRIP=3\nuint8 LINE_LIST=4\n"
        "builtin_interfaces/Time timestamp\nuint8 type\nfoxglove_msgs/Point2[] points\n"
        "foxglove_msgs/Color outline_color\nfoxglove_msgs/Color[] outline_colors\n"
        "foxglove_msgs/Color fill_color\nfloat64 thickness\n"),
    "foxglove_msgs/msg/TextAnnotation": (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nstring text\nfloat64 font_size\n"
        "foxglove_msgs/Color text_color\nfoxglove_msgs/Color background_color\n"),
    "foxglove_msgs/msg/ImageAnnotations": (
        "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] points\n"
        "foxglove_msgs/TextAnnotation[] texts\n"),
}


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The rosbags ROS 2 Humble type store with `FOXGLOVE_MSGS`, loaded on first use:
    importing it costs a tenth of a second, and reading a log mostly does without it (`cdr`).
    Typed Any: rosbags types the messages it decodes as `object`, and callers read their fields."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in FOXGLOVE_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


@cache
def store_class(typename: str) -> Any:
    """The type store's message class of `typename` (``sensor_msgs/msg/CameraInfo`` …)."""
    return typestore().types[typename]


def _new(cls: type[cdr.Message], **fields: Any) -> Any:
    """A type-store message of the type of `cls` (a `cdr` message class), from its fields."""
    return store_class(cls.__msgtype__)(**fields)


_F64 = np.float64


@cache
def message_definition(typename: str) -> str:
    """The full concatenated ros2msg definition of `typename`, as rosbag2 writes it."""
    text: str = typestore().generate_msgdef(typename, ros_version=2)[0]   # (definition, md5)
    return text


def serialize(msg: Any, typename: str) -> memoryview:
    """CDR bytes of `msg` (a view of a fresh buffer: no second copy of large images)."""
    data: memoryview = typestore().serialize_cdr(msg, typename)
    return data


def deserialize(data: bytes | bytearray | memoryview, typename: str) -> Any:
    """The message in `data` (CDR): the contract's types through `cdr`, everything else
    through the type store. MessageDecodeError when it does not decode."""
    try:
        msg = cdr.decode(data, typename)
    except cdr.DECODE_ERRORS as e:
        raise MessageDecodeError(typename, str(e)) from e
    if msg is not None:
        return msg
    store = typestore()
    from rosbags.serde import SerdeError
    try:
        return store.deserialize_cdr(bytes(data), typename)
    except (SerdeError, ValueError, IndexError, struct.error) as e:
        raise MessageDecodeError(typename, str(e)) from e


# --- time -------------------------------------------------------------------
def to_time(stamp_ns: int) -> Any:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return _new(cdr.Time, sec=sec, nanosec=nsec)


def from_time(t: Any) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def header(stamp_ns: int, frame_id: str) -> Any:
    return _new(cdr.Header, stamp=to_time(stamp_ns), frame_id=frame_id)


# --- builders ---------------------------------------------------------------
def string(text: str) -> Any:
    return _new(cdr.String, data=text)


def compressed_image(stamp_ns: int, frame_id: str, fmt: str, data: bytes) -> Any:
    return _new(cdr.CompressedImage, header=header(stamp_ns, frame_id), format=fmt,
                data=np.frombuffer(data, dtype=np.uint8))


def depth_image(stamp_ns: int, frame_id: str, depth: np.ndarray) -> Any:
    """A depth Image: uint16 arrays as 16UC1 (mm), float arrays as 32FC1 (m)."""
    if depth.ndim != 2:
        raise ValueError(f"depth must be H×W, got shape {depth.shape}")
    if depth.dtype == np.uint16:
        encoding, arr = "16UC1", depth
    else:
        encoding, arr = "32FC1", depth.astype(np.float32, copy=False)
    arr = np.ascontiguousarray(arr)
    h, w = arr.shape
    return _new(cdr.Image, header=header(stamp_ns, frame_id), height=h, width=w, encoding=encoding,
                is_bigendian=0, step=w * arr.itemsize, data=arr.view(np.uint8).reshape(-1))


def camera_info(stamp_ns: int, frame_id: str, k: Intrinsics) -> Any:
    p = np.array([k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0], dtype=_F64)
    return _new(
        cdr.CameraInfo,
        header=header(stamp_ns, frame_id), height=k.height, width=k.width,
        distortion_model="plumb_bob", d=np.zeros(5, dtype=_F64),
        k=np.array(k.k, dtype=_F64), r=np.eye(3, dtype=_F64).reshape(-1), p=p,
        binning_x=0, binning_y=0,
        roi=_new(cdr.RegionOfInterest, x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


def intrinsics_of(info: Any) -> Intrinsics:
    k = info.k
    return Intrinsics(int(info.width), int(info.height), float(k[0]), float(k[4]), float(k[2]), float(k[5]))


def _g_transform(m: np.ndarray) -> Any:
    x, y, z, w = matrix_to_quat(m)
    tx, ty, tz = m[:3, 3].tolist()
    return _new(cdr.Transform, translation=_new(cdr.Vector3, x=tx, y=ty, z=tz),
                rotation=_new(cdr.Quaternion, x=x, y=y, z=z, w=w))


def pose_msg(m: np.ndarray) -> Any:
    x, y, z, w = matrix_to_quat(m)
    tx, ty, tz = m[:3, 3].tolist()
    return _new(cdr.Pose, position=_new(cdr.Point, x=tx, y=ty, z=tz),
                orientation=_new(cdr.Quaternion, x=x, y=y, z=z, w=w))


def matrix_of_pose(p: Any) -> np.ndarray:
    from owmm_logs.geometry import make_transform
    return make_transform((p.position.x, p.position.y, p.position.z),
                          (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w))


def tf_message(stamp_ns: int, transforms: Iterable[Transform]) -> Any:
    return _new(cdr.TFMessage, transforms=[
        _new(cdr.TransformStamped, header=header(stamp_ns, tr.parent), child_frame_id=tr.child,
             transform=_g_transform(tr.matrix))
        for tr in transforms])


def tf_poses(data: bytes | memoryview) -> list[cdr.TfPose]:
    """The transforms of a TFMessage's CDR bytes as (stamp ns, parent, child, (tx, ty, tz,
    qx, qy, qz, qw)); MessageDecodeError when they do not decode."""
    try:
        out = cdr.tf_poses(data)
    except cdr.DECODE_ERRORS as e:
        raise MessageDecodeError(cdr.TFMessage.__msgtype__, str(e)) from e
    if out is None:
        msg = deserialize(data, "tf2_msgs/msg/TFMessage")
        out = [(from_time(ts.header.stamp), ts.header.frame_id, ts.child_frame_id,
                (ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z,
                 ts.transform.rotation.x, ts.transform.rotation.y, ts.transform.rotation.z,
                 ts.transform.rotation.w)) for ts in msg.transforms]
    return out


def pose_stamped(stamp_ns: int, frame_id: str, m: np.ndarray) -> Any:
    return _new(cdr.PoseStamped, header=header(stamp_ns, frame_id), pose=pose_msg(m))


def point_stamped(stamp_ns: int, frame_id: str, xyz: Sequence[float]) -> Any:
    return _new(cdr.PointStamped, header=header(stamp_ns, frame_id),
                point=_new(cdr.Point, x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])))


def joint_state(stamp_ns: int, names: Sequence[str], positions: Sequence[float] | np.ndarray,
                velocities: Sequence[float] | np.ndarray | None = None,
                efforts: Sequence[float] | np.ndarray | None = None) -> Any:
    def arr(v: Sequence[float] | np.ndarray | None) -> np.ndarray:
        return np.asarray(v if v is not None else [], dtype=_F64)
    return _new(cdr.JointState, header=header(stamp_ns, ""), name=list(names), position=arr(positions),
                velocity=arr(velocities), effort=arr(efforts))


def path_msg(stamp_ns: int, frame_id: str, poses: Sequence[np.ndarray]) -> Any:
    h = header(stamp_ns, frame_id)   # one header shared by the poses: same stamp and frame
    return _new(cdr.Path, header=h, poses=[_new(cdr.PoseStamped, header=h, pose=pose_msg(m)) for m in poses])


def joint_trajectory(stamp_ns: int, joint_names: Sequence[str],
                     points: Sequence[tuple[float, Sequence[float]]], frame_id: str = "") -> Any:
    pts = []
    for t, q in points:
        sec, nsec = divmod(int(round(float(t) * 1e9)), 1_000_000_000)
        pts.append(_new(
            cdr.JointTrajectoryPoint,
            positions=np.asarray(q, dtype=_F64), velocities=np.zeros(0, dtype=_F64),
            accelerations=np.zeros(0, dtype=_F64), effort=np.zeros(0, dtype=_F64),
            time_from_start=_new(cdr.Duration, sec=sec, nanosec=nsec)))
    return _new(cdr.JointTrajectory, header=header(stamp_ns, frame_id), joint_names=list(joint_names), points=pts)


def occupancy_grid(stamp_ns: int, frame_id: str, resolution: float, origin: np.ndarray,
                   data: np.ndarray) -> Any:
    """nav_msgs/OccupancyGrid: `data` rows × cols int8 (0 free, 100 occupied, -1 unknown),
    row 0 at the origin's y; `origin` the 4×4 pose of cell (0, 0)'s corner in `frame_id`."""
    grid = np.ascontiguousarray(data, dtype=np.int8)
    rows, cols = grid.shape
    info = _new(cdr.MapMetaData, map_load_time=to_time(stamp_ns), resolution=float(resolution),
                width=int(cols), height=int(rows), origin=pose_msg(origin))
    return _new(cdr.OccupancyGrid, header=header(stamp_ns, frame_id), info=info, data=grid.reshape(-1))


def stamp_of(msg: Any) -> int | None:
    """header.stamp in ns, or None for header-less messages (String, TFMessage)."""
    h = getattr(msg, "header", None)
    return from_time(h.stamp) if h is not None else None


def depth_to_metres(msg: Any) -> np.ndarray:
    """Decode a 16UC1 (mm) or 32FC1 (m) Image to float32 metres; invalid → 0."""
    h, w = int(msg.height), int(msg.width)
    buf = np.asarray(msg.data, dtype=np.uint8)
    big = bool(msg.is_bigendian)
    if msg.encoding in ("16UC1", "mono16"):
        arr = buf.view(">u2" if big else "<u2").reshape(h, int(msg.step) // 2)[:, :w]
        return arr.astype(np.float32) * np.float32(0.001)
    if msg.encoding == "32FC1":
        arr = buf.view(">f4" if big else "<f4").reshape(h, int(msg.step) // 4)[:, :w].astype(np.float32)
        arr[~np.isfinite(arr)] = 0.0
        return arr
    raise ValueError(f"unsupported depth encoding {msg.encoding!r}")
