"""CDR by hand for the contract's message types: a reader, a writer, message classes and
zero-copy views of the image messages.

Layout (XCDR1, little endian, as ROS 2 writes): a 4-byte encapsulation header, then each
primitive aligned to its size relative to the byte after that header; strings are a
uint32 length (terminating NUL included), the bytes and the NUL; sequences a uint32 count,
then the elements; fixed arrays just the elements. CDR pads a message's end to 4 bytes.

Why by hand. Reading a log decodes several messages per step (tf, joint states, the
agent's strings, camera info, plans), and the rosbags type store costs a process about a
fifth of a second before its first message (importing the ROS 2 Humble store and
generating each type's (de)serialisers). `bench/bench_cdr.py` measures both: a fresh
process decodes its first message of every contract type ~2.5× sooner by hand; per
message, tf is ~2× faster by hand, poses, points, paths and joint states 1.1–1.5×, images
and strings on a par, camera info and joint trajectories ~0.75× — kept by hand all the
same, since a step decodes them and the first one through the store would cost the
process its import. So the reader decodes the contract's types itself
into the `typing.NamedTuple` classes below — the type store's field names and value types
(``float64[]`` and ``uint8[]`` as numpy arrays, ``string[]`` as lists, nested messages as
nested tuples), so `rosmsg.deserialize` callers cannot tell the difference — and the
writer encodes the two high-rate types (tf, joint states) and strings without building
message objects, where building them costs more than the encoding. `tests/test_cdr.py`
checks both field by field and byte for byte against the type store. Anything else —
another type, big-endian CDR — goes to the type store (`owmm_logs.rosmsg`).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from owmm_logs.errors import CdrError
from owmm_logs.geometry import matrix_to_quat
from owmm_logs.geometry import Transform as Edge

CDR_LE = b"\x00\x01"
"""The encapsulation kind of little-endian plain CDR, the only one handled here."""

_ENCAPSULATION = CDR_LE + b"\x00\x00"
_U32 = struct.Struct("<I")
_I32U32 = struct.Struct("<iI")
_F32 = struct.Struct("<f")
_F64X3 = struct.Struct("<3d")
_F64X7 = struct.Struct("<7d")

DECODE_ERRORS = (ValueError, IndexError, struct.error)
"""What reading a damaged message raises: `CdrError` (a ValueError) for what the reader checks
itself, UnicodeDecodeError (a ValueError) for a bad string, IndexError and struct.error for a
message cut short."""


# --- the message classes ----------------------------------------------------------
class Time(NamedTuple):
    __msgtype__ = "builtin_interfaces/msg/Time"
    sec: int
    nanosec: int


class Duration(NamedTuple):
    __msgtype__ = "builtin_interfaces/msg/Duration"
    sec: int
    nanosec: int


class Header(NamedTuple):
    __msgtype__ = "std_msgs/msg/Header"
    stamp: Time
    frame_id: str


class String(NamedTuple):
    __msgtype__ = "std_msgs/msg/String"
    data: str


class Vector3(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Vector3"
    x: float
    y: float
    z: float


class Point(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Point"
    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Quaternion"
    x: float
    y: float
    z: float
    w: float


class Transform(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Transform"
    translation: Vector3
    rotation: Quaternion


class TransformStamped(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/TransformStamped"
    header: Header
    child_frame_id: str
    transform: Transform


class TFMessage(NamedTuple):
    __msgtype__ = "tf2_msgs/msg/TFMessage"
    transforms: list[TransformStamped]


class JointState(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/JointState"
    header: Header
    name: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class Pose(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Pose"
    position: Point
    orientation: Quaternion


class PoseStamped(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/PoseStamped"
    header: Header
    pose: Pose


class PointStamped(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/PointStamped"
    header: Header
    point: Point


class Path(NamedTuple):
    __msgtype__ = "nav_msgs/msg/Path"
    header: Header
    poses: list[PoseStamped]


class CompressedImage(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/CompressedImage"
    header: Header
    format: str
    data: np.ndarray


class Image(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/Image"
    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: np.ndarray


class RegionOfInterest(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/RegionOfInterest"
    x_offset: int
    y_offset: int
    height: int
    width: int
    do_rectify: bool


class CameraInfo(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/CameraInfo"
    header: Header
    height: int
    width: int
    distortion_model: str
    d: np.ndarray
    k: np.ndarray
    r: np.ndarray
    p: np.ndarray
    binning_x: int
    binning_y: int
    roi: RegionOfInterest


class JointTrajectoryPoint(NamedTuple):
    __msgtype__ = "trajectory_msgs/msg/JointTrajectoryPoint"
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray
    time_from_start: Duration


class JointTrajectory(NamedTuple):
    __msgtype__ = "trajectory_msgs/msg/JointTrajectory"
    header: Header
    joint_names: list[str]
    points: list[JointTrajectoryPoint]


class MapMetaData(NamedTuple):
    __msgtype__ = "nav_msgs/msg/MapMetaData"
    map_load_time: Time
    resolution: float
    width: int
    height: int
    origin: Pose


class OccupancyGrid(NamedTuple):
    __msgtype__ = "nav_msgs/msg/OccupancyGrid"
    header: Header
    info: MapMetaData
    data: np.ndarray


MESSAGE_CLASSES: tuple[type, ...] = (
    Time, Duration, Header, String, Vector3, Point, Quaternion, Transform, TransformStamped, TFMessage,
    JointState, Pose, PoseStamped, PointStamped, Path, CompressedImage, Image, RegionOfInterest, CameraInfo,
    JointTrajectoryPoint, JointTrajectory, MapMetaData, OccupancyGrid)
"""Every message class of this module (each carries its ROS type name as `__msgtype__`)."""


# --- reading ----------------------------------------------------------------------
class CdrReader:
    """A cursor over one CDR message. Raises `CdrError` on a string or array that runs past
    the message, and IndexError / struct.error / UnicodeDecodeError on other damage."""

    __slots__ = ("buf", "pos")

    def __init__(self, data: bytes | memoryview) -> None:
        self.buf = memoryview(data).cast("B") if not isinstance(data, bytes) else data
        self.pos = 4

    def align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def u8(self) -> int:
        v = self.buf[self.pos]
        self.pos += 1
        return int(v)

    def u32(self) -> int:
        self.align(4)
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return int(v)

    def f32(self) -> float:
        self.align(4)
        (v,) = _F32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return float(v)

    def time(self) -> tuple[int, int]:
        self.align(4)
        sec, nsec = _I32U32.unpack_from(self.buf, self.pos)
        self.pos += 8
        return int(sec), int(nsec)

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.buf):
            raise CdrError("bad string", self.pos)
        s = str(self.buf[self.pos:self.pos + n - 1], "utf-8")
        self.pos += n
        return s

    def strings(self) -> list[str]:
        """A string[] sequence (inlined: joint-state names are most of a log's strings)."""
        count = self.u32()
        buf, pos, size, out = self.buf, self.pos, len(self.buf), []
        for _ in range(count):
            pos += (-(pos - 4)) % 4
            (n,) = _U32.unpack_from(buf, pos)
            pos += 4
            if n == 0 or pos + n > size:
                raise CdrError("bad string", pos)
            out.append(str(buf[pos:pos + n - 1], "utf-8"))
            pos += n
        self.pos = pos
        return out

    def blob(self) -> memoryview:
        """A uint8[] sequence, viewed in place."""
        n = self.u32()
        if self.pos + n > len(self.buf):
            raise CdrError("array runs past the message", self.pos)
        view = memoryview(self.buf)[self.pos:self.pos + n]
        self.pos += n
        return view

    def _f64s(self, n: int) -> np.ndarray:
        if n:
            self.align(8)
        end = self.pos + 8 * n
        if end > len(self.buf):
            raise CdrError("array runs past the message", self.pos)
        arr = np.frombuffer(self.buf, dtype="<f8", count=n, offset=self.pos).copy()
        self.pos = end
        return arr

    def f64_seq(self) -> np.ndarray:
        return self._f64s(self.u32())

    def f64_array(self, n: int) -> np.ndarray:
        return self._f64s(n)

    def f64x(self, s: struct.Struct) -> tuple[float, ...]:
        self.align(8)
        v = s.unpack_from(self.buf, self.pos)
        self.pos += s.size
        return v

    def check_end(self, typename: str) -> None:
        """CDR pads the end to 4 bytes; more left over is not this type."""
        if self.pos + 3 < len(self.buf):
            raise CdrError(f"{len(self.buf) - self.pos} bytes left over after a {typename}", self.pos)


def _header(r: CdrReader) -> Header:
    sec, nsec = r.time()
    return Header(Time(sec, nsec), r.string())


def _pose(r: CdrReader) -> Pose:
    px, py, pz, qx, qy, qz, qw = r.f64x(_F64X7)
    return Pose(Point(px, py, pz), Quaternion(qx, qy, qz, qw))


def _tf(r: CdrReader) -> TFMessage:
    out = []
    for _ in range(r.u32()):
        h = _header(r)
        child = r.string()
        tx, ty, tz, qx, qy, qz, qw = r.f64x(_F64X7)
        out.append(TransformStamped(h, child, Transform(Vector3(tx, ty, tz), Quaternion(qx, qy, qz, qw))))
    return TFMessage(out)


def _joint_state(r: CdrReader) -> JointState:
    return JointState(_header(r), r.strings(), r.f64_seq(), r.f64_seq(), r.f64_seq())


def _string(r: CdrReader) -> String:
    return String(r.string())


def _point_stamped(r: CdrReader) -> PointStamped:
    h = _header(r)
    return PointStamped(h, Point(*r.f64x(_F64X3)))


def _pose_stamped(r: CdrReader) -> PoseStamped:
    return PoseStamped(_header(r), _pose(r))


def _path(r: CdrReader) -> Path:
    h = _header(r)
    return Path(h, [_pose_stamped(r) for _ in range(r.u32())])


def _compressed_image_fields(r: CdrReader) -> tuple[str, memoryview]:
    """After its header: a CompressedImage's (format, data viewed in place)."""
    return r.string(), r.blob()


def _image_fields(r: CdrReader) -> tuple[int, int, str, int, int, memoryview]:
    """After its header: an Image's (height, width, encoding, is_bigendian, step, data viewed in place)."""
    height, width = r.u32(), r.u32()
    encoding = r.string()
    big = r.u8()
    step = r.u32()
    return height, width, encoding, big, step, r.blob()


def _copy(view: memoryview) -> np.ndarray:
    return np.frombuffer(view, dtype=np.uint8).copy()


def _compressed_image(r: CdrReader) -> CompressedImage:
    h = _header(r)
    fmt, data = _compressed_image_fields(r)
    return CompressedImage(h, fmt, _copy(data))


def _image(r: CdrReader) -> Image:
    h = _header(r)
    height, width, encoding, big, step, data = _image_fields(r)
    return Image(h, height, width, encoding, big, step, _copy(data))


def _camera_info(r: CdrReader) -> CameraInfo:
    h = _header(r)
    height, width = r.u32(), r.u32()
    model = r.string()
    d = r.f64_seq()
    k, rr, p = r.f64_array(9), r.f64_array(9), r.f64_array(12)
    bx, by = r.u32(), r.u32()
    roi = RegionOfInterest(r.u32(), r.u32(), r.u32(), r.u32(), bool(r.u8()))
    return CameraInfo(h, height, width, model, d, k, rr, p, bx, by, roi)


def _joint_trajectory(r: CdrReader) -> JointTrajectory:
    h = _header(r)
    names = r.strings()
    points = []
    for _ in range(r.u32()):
        pos, vel, acc, eff = r.f64_seq(), r.f64_seq(), r.f64_seq(), r.f64_seq()
        points.append(JointTrajectoryPoint(pos, vel, acc, eff, Duration(*r.time())))
    return JointTrajectory(h, names, points)


def _occupancy_grid(r: CdrReader) -> OccupancyGrid:
    h = _header(r)
    load = Time(*r.time())
    resolution = r.f32()
    width, height = r.u32(), r.u32()
    info = MapMetaData(load, resolution, width, height, _pose(r))
    return OccupancyGrid(h, info, np.frombuffer(r.blob(), dtype=np.int8).copy())


DECODERS: dict[str, Callable[[CdrReader], Any]] = {
    TFMessage.__msgtype__: _tf,
    JointState.__msgtype__: _joint_state,
    String.__msgtype__: _string,
    PointStamped.__msgtype__: _point_stamped,
    PoseStamped.__msgtype__: _pose_stamped,
    Path.__msgtype__: _path,
    CompressedImage.__msgtype__: _compressed_image,
    Image.__msgtype__: _image,
    CameraInfo.__msgtype__: _camera_info,
    JointTrajectory.__msgtype__: _joint_trajectory,
    OccupancyGrid.__msgtype__: _occupancy_grid,
}
"""The types decoded here, by ROS type name."""


def decode(data: bytes | memoryview, typename: str) -> Any | None:
    """The message, or None when `typename` or the encoding has no decoder here. Raises one
    of `DECODE_ERRORS` on a damaged message, and `CdrError` on one with bytes left over
    (another type's body), as the type store does."""
    fn = DECODERS.get(typename)
    if fn is None or bytes(data[:2]) != CDR_LE:
        return None
    r = CdrReader(data)
    msg = fn(r)
    r.check_end(typename)
    return msg


TfPose = tuple[int, str, str, tuple[float, ...]]
"""One transform of a TFMessage: (stamp ns, parent, child, (tx, ty, tz, qx, qy, qz, qw))."""


def tf_poses(data: bytes | memoryview) -> list[TfPose] | None:
    """A TFMessage's transforms without building message objects (a log's tf carries every
    link at every stamp); None when it is not little-endian CDR. Raises as `decode` does."""
    if bytes(data[:2]) != CDR_LE:
        return None
    r = CdrReader(data)
    out = []
    for _ in range(r.u32()):
        sec, nsec = r.time()
        parent = r.string()
        child = r.string()
        out.append((sec * 1_000_000_000 + nsec, parent, child, r.f64x(_F64X7)))
    r.check_end(TFMessage.__msgtype__)
    return out


# --- zero-copy views of the image messages -----------------------------------------
@dataclass(frozen=True)
class ImageBytes:
    """An image message's header fields and its pixel bytes, viewed inside the message."""

    stamp_ns: int
    frame_id: str
    data: memoryview          # the encoded (CompressedImage) or raw (Image) pixel bytes
    format: str = ""          # CompressedImage
    height: int = 0           # Image
    width: int = 0
    encoding: str = ""
    bigendian: bool = False
    step: int = 0


def _view(data: bytes | memoryview, body: Callable[[CdrReader, int, str], ImageBytes]) -> ImageBytes | None:
    """Run `body` on a little-endian CDR message after its header; None if it is not one."""
    buf = memoryview(data).cast("B")
    if bytes(buf[:2]) != CDR_LE:
        return None
    try:
        c = CdrReader(buf)
        sec, nsec = c.time()
        return body(c, sec * 1_000_000_000 + nsec, c.string())
    except DECODE_ERRORS:
        return None


def compressed_image_view(data: bytes | memoryview) -> ImageBytes | None:
    """A sensor_msgs/msg/CompressedImage's stamp, frame, format and encoded bytes, without
    copying them; None for anything not recognised (big-endian CDR, a truncated message):
    decode those the ordinary way (`rosmsg.deserialize`)."""
    def body(c: CdrReader, stamp: int, frame: str) -> ImageBytes:
        fmt, blob = _compressed_image_fields(c)
        return ImageBytes(stamp, frame, blob, format=fmt)
    return _view(data, body)


def image_view(data: bytes | memoryview) -> ImageBytes | None:
    """A sensor_msgs/msg/Image's stamp, frame, geometry, encoding and pixel bytes, without
    copying them; None as for `compressed_image_view`."""
    def body(c: CdrReader, stamp: int, frame: str) -> ImageBytes:
        height, width, encoding, big, step, blob = _image_fields(c)
        return ImageBytes(stamp, frame, blob, height=height, width=width, encoding=encoding,
                          bigendian=bool(big), step=step)
    return _view(data, body)


# --- writing ----------------------------------------------------------------------
class CdrWriter:
    """Little-endian CDR into a growing buffer, the encapsulation header first."""

    __slots__ = ("b",)

    def __init__(self) -> None:
        self.b = bytearray(_ENCAPSULATION)

    def align(self, n: int) -> None:
        pad = -(len(self.b) - 4) % n
        if pad:
            self.b += b"\x00" * pad

    def u32(self, v: int) -> None:
        self.align(4)
        self.b += _U32.pack(v)

    def string(self, s: str) -> None:
        raw = s.encode("utf-8")
        self.u32(len(raw) + 1)
        self.b += raw
        self.b += b"\x00"

    def header(self, stamp_ns: int, frame_id: str) -> None:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        self.align(4)
        self.b += _I32U32.pack(sec, nsec)
        self.string(frame_id)

    def f64_seq(self, values: Sequence[float] | np.ndarray | None) -> None:
        arr = np.asarray(values if values is not None else (), dtype="<f8").reshape(-1)
        self.u32(len(arr))
        if len(arr):
            self.align(8)
            self.b += arr.tobytes()

    def bytes(self) -> bytes:
        return bytes(self.b)


def encode_string(text: str) -> bytes:
    """CDR of std_msgs/msg/String (the agent topics carry several of these per step)."""
    raw = text.encode("utf-8")
    return _ENCAPSULATION + (len(raw) + 1).to_bytes(4, "little") + raw + b"\x00"


def encode_tf_message(stamp_ns: int, transforms: Iterable[Edge]) -> bytes:
    """CDR of tf2_msgs/msg/TFMessage, every transform stamped `stamp_ns`."""
    trs = list(transforms)
    out = CdrWriter()
    out.u32(len(trs))
    for tr in trs:
        out.header(stamp_ns, tr.parent)
        out.string(tr.child)
        out.align(8)
        m = tr.matrix
        x, y, z, w = matrix_to_quat(m)
        tx, ty, tz = m[:3, 3].tolist()
        out.b += _F64X7.pack(tx, ty, tz, x, y, z, w)
    return out.bytes()


def encode_joint_state(stamp_ns: int, names: Sequence[str], positions: Sequence[float],
                       velocities: Sequence[float] | None = None, efforts: Sequence[float] | None = None,
                       frame_id: str = "") -> bytes:
    """CDR of sensor_msgs/msg/JointState."""
    out = CdrWriter()
    out.header(stamp_ns, frame_id)
    out.u32(len(names))
    for n in names:
        out.string(n)
    out.f64_seq(positions)
    out.f64_seq(velocities)
    out.f64_seq(efforts)
    return out.bytes()
