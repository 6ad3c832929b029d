"""Direct CDR decoding of the contract's message types, into light message objects shaped
like the rosbags type store's.

Reading a log decodes several messages per step (tf, joint states, the agent's strings,
camera info, plans). The type store decodes them generically, and a process pays about a
fifth of a second before its first message: importing the ROS 2 Humble store (it defines
every message type of four ROS distributions) and generating each type's (de)serialisers.
These decoders read the same little-endian CDR straight into named tuples with the type
store's field names and value types (``float64[]`` and ``uint8[]`` as numpy arrays,
``string[]`` as lists, nested messages as nested tuples), so `rosmsg.deserialize` callers
cannot tell the difference; `tests/test_cdr_decode.py` checks that field by field against
the type store on generated messages. Anything else — another type, big-endian CDR — goes
to the type store.

Layout: see `cdr_fast` (the encoders of the same format).
"""

from __future__ import annotations

import struct
from collections import namedtuple
from collections.abc import Callable
from typing import Any

import numpy as np

CDR_LE = b"\x00\x01"
"""The encapsulation kind of little-endian plain CDR, the only one decoded here."""

_U32 = struct.Struct("<I")
_I32U32 = struct.Struct("<iI")
_F32 = struct.Struct("<f")
_F64X3 = struct.Struct("<3d")
_F64X7 = struct.Struct("<7d")


class CdrReader:
    """A cursor over one CDR message (alignment relative to the byte after the 4-byte
    encapsulation header). Raises ValueError or struct.error on a truncated message."""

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
            raise ValueError("bad string")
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
                raise ValueError("bad string")
            out.append(str(buf[pos:pos + n - 1], "utf-8"))
            pos += n
        self.pos = pos
        return out

    def blob(self) -> memoryview:
        """A uint8[] sequence, viewed in place."""
        n = self.u32()
        if self.pos + n > len(self.buf):
            raise ValueError("array runs past the message")
        view = memoryview(self.buf)[self.pos:self.pos + n]
        self.pos += n
        return view

    def _f64s(self, n: int) -> np.ndarray:
        if n:
            self.align(8)
        end = self.pos + 8 * n
        if end > len(self.buf):
            raise ValueError("array runs past the message")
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


def _types(spec: str) -> dict[str, Any]:
    out = {}
    for line in spec.strip().splitlines():
        full, *fields = line.split()
        cls = namedtuple(full.rsplit("/", 1)[-1], fields)  # type: ignore[misc]
        cls.__msgtype__ = full        # as the type store's classes carry it
        out[cls.__name__] = cls
    return out


T = _types("""
builtin_interfaces/msg/Time sec nanosec
builtin_interfaces/msg/Duration sec nanosec
std_msgs/msg/Header stamp frame_id
std_msgs/msg/String data
geometry_msgs/msg/Vector3 x y z
geometry_msgs/msg/Point x y z
geometry_msgs/msg/Quaternion x y z w
geometry_msgs/msg/Transform translation rotation
geometry_msgs/msg/TransformStamped header child_frame_id transform
tf2_msgs/msg/TFMessage transforms
sensor_msgs/msg/JointState header name position velocity effort
geometry_msgs/msg/Pose position orientation
geometry_msgs/msg/PoseStamped header pose
geometry_msgs/msg/PointStamped header point
nav_msgs/msg/Path header poses
sensor_msgs/msg/CompressedImage header format data
sensor_msgs/msg/Image header height width encoding is_bigendian step data
sensor_msgs/msg/RegionOfInterest x_offset y_offset height width do_rectify
sensor_msgs/msg/CameraInfo header height width distortion_model d k r p binning_x binning_y roi
trajectory_msgs/msg/JointTrajectoryPoint positions velocities accelerations effort time_from_start
trajectory_msgs/msg/JointTrajectory header joint_names points
nav_msgs/msg/MapMetaData map_load_time resolution width height origin
nav_msgs/msg/OccupancyGrid header info data
""")
"""The message classes, by short name (``T["Header"]``)."""


def _header(r: CdrReader) -> Any:
    sec, nsec = r.time()
    return T["Header"](T["Time"](sec, nsec), r.string())


def _pose(r: CdrReader) -> Any:
    px, py, pz, qx, qy, qz, qw = r.f64x(_F64X7)
    return T["Pose"](T["Point"](px, py, pz), T["Quaternion"](qx, qy, qz, qw))


def _tf(r: CdrReader) -> Any:
    out = []
    for _ in range(r.u32()):
        h = _header(r)
        child = r.string()
        tx, ty, tz, qx, qy, qz, qw = r.f64x(_F64X7)
        out.append(T["TransformStamped"](h, child, T["Transform"](T["Vector3"](tx, ty, tz),
                                                                   T["Quaternion"](qx, qy, qz, qw))))
    return T["TFMessage"](out)


def tf_poses(data: bytes | memoryview) -> list[tuple[int, str, str, tuple[float, ...]]] | None:
    """A TFMessage's transforms as (stamp ns, parent, child, (tx, ty, tz, qx, qy, qz, qw)),
    without building message objects (a log's tf carries every link at every stamp); None
    when it is not little-endian CDR. Raises as `decode` does."""
    if bytes(data[:2]) != CDR_LE:
        return None
    r = CdrReader(data)
    out = []
    for _ in range(r.u32()):
        sec, nsec = r.time()
        parent = r.string()
        child = r.string()
        out.append((sec * 1_000_000_000 + nsec, parent, child, r.f64x(_F64X7)))
    if r.pos + 3 < len(r.buf):
        raise ValueError(f"{len(r.buf) - r.pos} bytes left over after a tf2_msgs/msg/TFMessage")
    return out


def _joint_state(r: CdrReader) -> Any:
    return T["JointState"](_header(r), r.strings(), r.f64_seq(), r.f64_seq(), r.f64_seq())


def _string(r: CdrReader) -> Any:
    return T["String"](r.string())


def _point_stamped(r: CdrReader) -> Any:
    h = _header(r)
    return T["PointStamped"](h, T["Point"](*r.f64x(_F64X3)))


def _pose_stamped(r: CdrReader) -> Any:
    return T["PoseStamped"](_header(r), _pose(r))


def _path(r: CdrReader) -> Any:
    h = _header(r)
    return T["Path"](h, [_pose_stamped(r) for _ in range(r.u32())])


def compressed_image_fields(r: CdrReader) -> tuple[str, memoryview]:
    """After its header: a CompressedImage's (format, data viewed in place)."""
    return r.string(), r.blob()


def image_fields(r: CdrReader) -> tuple[int, int, str, int, int, memoryview]:
    """After its header: an Image's (height, width, encoding, is_bigendian, step, data viewed in place)."""
    height, width = r.u32(), r.u32()
    encoding = r.string()
    big = r.u8()
    step = r.u32()
    return height, width, encoding, big, step, r.blob()


def _copy(view: memoryview) -> np.ndarray:
    return np.frombuffer(view, dtype=np.uint8).copy()


def _compressed_image(r: CdrReader) -> Any:
    h = _header(r)
    fmt, data = compressed_image_fields(r)
    return T["CompressedImage"](h, fmt, _copy(data))


def _image(r: CdrReader) -> Any:
    h = _header(r)
    *fields, data = image_fields(r)
    return T["Image"](h, *fields, _copy(data))


def _camera_info(r: CdrReader) -> Any:
    h = _header(r)
    height, width = r.u32(), r.u32()
    model = r.string()
    d = r.f64_seq()
    k, rr, p = r.f64_array(9), r.f64_array(9), r.f64_array(12)
    bx, by = r.u32(), r.u32()
    roi = T["RegionOfInterest"](r.u32(), r.u32(), r.u32(), r.u32(), bool(r.u8()))
    return T["CameraInfo"](h, height, width, model, d, k, rr, p, bx, by, roi)


def _joint_trajectory(r: CdrReader) -> Any:
    h = _header(r)
    names = r.strings()
    points = []
    for _ in range(r.u32()):
        pos, vel, acc, eff = r.f64_seq(), r.f64_seq(), r.f64_seq(), r.f64_seq()
        points.append(T["JointTrajectoryPoint"](pos, vel, acc, eff, T["Duration"](*r.time())))
    return T["JointTrajectory"](h, names, points)


def _occupancy_grid(r: CdrReader) -> Any:
    h = _header(r)
    load = T["Time"](*r.time())
    resolution = r.f32()
    width, height = r.u32(), r.u32()
    info = T["MapMetaData"](load, resolution, width, height, _pose(r))
    return T["OccupancyGrid"](h, info, np.frombuffer(r.blob(), dtype=np.int8).copy())


DECODERS: dict[str, Callable[[CdrReader], Any]] = {
    "tf2_msgs/msg/TFMessage": _tf,
    "sensor_msgs/msg/JointState": _joint_state,
    "std_msgs/msg/String": _string,
    "geometry_msgs/msg/PointStamped": _point_stamped,
    "geometry_msgs/msg/PoseStamped": _pose_stamped,
    "nav_msgs/msg/Path": _path,
    "sensor_msgs/msg/CompressedImage": _compressed_image,
    "sensor_msgs/msg/Image": _image,
    "sensor_msgs/msg/CameraInfo": _camera_info,
    "trajectory_msgs/msg/JointTrajectory": _joint_trajectory,
    "nav_msgs/msg/OccupancyGrid": _occupancy_grid,
}


def decode(data: bytes | memoryview, typename: str) -> Any | None:
    """The message, or None when `typename` or the encoding has no decoder here. Raises
    ValueError / struct.error / UnicodeDecodeError on a damaged message, and ValueError on
    one with bytes left over (another type's body), as the type store does."""
    fn = DECODERS.get(typename)
    if fn is None or bytes(data[:2]) != CDR_LE:
        return None
    r = CdrReader(data)
    msg = fn(r)
    if r.pos + 3 < len(r.buf):        # CDR pads the end to 4 bytes; more is not this type
        raise ValueError(f"{len(r.buf) - r.pos} bytes left over after a {typename}")
    return msg
