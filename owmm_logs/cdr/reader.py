"""Reading CDR: a cursor, the decoders of the contract's types, and zero-copy views of the
image messages."""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from owmm_logs.errors import CdrError
from owmm_logs.tf import Pose as LoggedPose

from .messages import (
    CameraInfo,
    CompressedImage,
    Duration,
    Header,
    Image,
    JointState,
    JointTrajectory,
    JointTrajectoryPoint,
    MapMetaData,
    Message,
    OccupancyGrid,
    Path,
    Point,
    PointStamped,
    Pose,
    PoseStamped,
    Quaternion,
    RegionOfInterest,
    String,
    TFMessage,
    Time,
    Transform,
    TransformStamped,
    Vector3,
)
from .wire import CDR_LE, F32, F64X3, F64X7, I32U32, U32

DECODE_ERRORS = (ValueError, IndexError, struct.error)
"""What reading a damaged message raises: `CdrError` (a ValueError) for what the reader checks
itself, UnicodeDecodeError (a ValueError) for a bad string, IndexError and struct.error for a
message cut short."""


_last_strings: dict[int, tuple[bytes, tuple[str, ...]]] = {}
"""Alignment phase of a string[] sequence → (its encoded bytes, its strings), the last one
decoded: a sequence is self-delimiting, so the same bytes at the same phase decode alike."""


class CdrReader:
    """A cursor over one CDR message. Raises `CdrError` on a string or array that runs past
    the message, and IndexError / struct.error / UnicodeDecodeError on other damage."""

    __slots__ = ("buf", "pos")

    def __init__(self, data: bytes | bytearray | memoryview) -> None:
        self.buf = memoryview(data).cast("B") if not isinstance(data, bytes) else data
        self.pos = 4

    def align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def u8(self) -> int:
        v = self.buf[self.pos]
        self.pos += 1
        return int(v)

    # The 4-aligned reads below align inline (not through `align`): they are most of a
    # log's decoding calls.
    def u32(self) -> int:
        pos = self.pos + (-(self.pos - 4)) % 4
        (v,) = U32.unpack_from(self.buf, pos)
        self.pos = pos + 4
        return int(v)

    def f32(self) -> float:
        self.align(4)
        (v,) = F32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return float(v)

    def time(self) -> tuple[int, int]:
        pos = self.pos + (-(self.pos - 4)) % 4
        sec, nsec = I32U32.unpack_from(self.buf, pos)
        self.pos = pos + 8
        return int(sec), int(nsec)

    def string(self) -> str:
        buf = self.buf
        pos = self.pos + (-(self.pos - 4)) % 4
        (n,) = U32.unpack_from(buf, pos)
        pos += 4
        if n == 0 or pos + n > len(buf):
            raise CdrError("bad string", pos)
        self.pos = pos + n
        return str(buf[pos:pos + n - 1], "utf-8")

    def strings(self) -> list[str]:
        """A string[] sequence. A log's joint states name the same joints in every message:
        when the bytes here repeat those of the last sequence read (at the same alignment),
        its strings are reused rather than decoded again."""
        start, phase = self.pos, (self.pos - 4) % 4
        last = _last_strings.get(phase)
        if last is not None and self.buf[start:start + len(last[0])] == last[0]:
            self.pos = start + len(last[0])
            return list(last[1])
        out = self._decode_strings()
        _last_strings[phase] = (bytes(self.buf[start:self.pos]), tuple(out))
        return out

    def _decode_strings(self) -> list[str]:
        """A string[] sequence, decoded (inlined: joint-state names are most of a log's strings)."""
        count = self.u32()
        buf, pos, size, out = self.buf, self.pos, len(self.buf), []
        for _ in range(count):
            pos += (-(pos - 4)) % 4
            (n,) = U32.unpack_from(buf, pos)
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

    def f64x7(self) -> LoggedPose:
        """Seven float64s: a pose (tx, ty, tz, qx, qy, qz, qw), as `tf.Pose` holds it
        (aligned inline, as the 4-aligned reads: a log's tf carries one per link and stamp)."""
        pos = self.pos + (-(self.pos - 4)) % 8
        v: LoggedPose = F64X7.unpack_from(self.buf, pos)
        self.pos = pos + 56
        return v

    def check_end(self, typename: str) -> None:
        """CDR pads the end to 4 bytes; more left over is not this type."""
        if self.pos + 3 < len(self.buf):
            raise CdrError(f"{len(self.buf) - self.pos} bytes left over after a {typename}", self.pos)


def _header(r: CdrReader) -> Header:
    sec, nsec = r.time()
    return Header(Time(sec, nsec), r.string())


def _pose(r: CdrReader) -> Pose:
    px, py, pz, qx, qy, qz, qw = r.f64x7()
    return Pose(Point(px, py, pz), Quaternion(qx, qy, qz, qw))


def _tf(r: CdrReader) -> TFMessage:
    out = []
    for _ in range(r.u32()):
        h = _header(r)
        child = r.string()
        tx, ty, tz, qx, qy, qz, qw = r.f64x7()
        out.append(TransformStamped(h, child, Transform(Vector3(tx, ty, tz), Quaternion(qx, qy, qz, qw))))
    return TFMessage(out)


def _joint_state(r: CdrReader) -> JointState:
    return JointState(_header(r), r.strings(), r.f64_seq(), r.f64_seq(), r.f64_seq())


def _string(r: CdrReader) -> String:
    return String(r.string())


def _point_stamped(r: CdrReader) -> PointStamped:
    h = _header(r)
    return PointStamped(h, Point(*r.f64x(F64X3)))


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


DECODERS: dict[str, Callable[[CdrReader], Message]] = {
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


def decode(data: bytes | bytearray | memoryview, typename: str) -> Any | None:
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


TfPose = tuple[int, str, str, LoggedPose]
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
        out.append((sec * 1_000_000_000 + nsec, parent, child, r.f64x7()))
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
