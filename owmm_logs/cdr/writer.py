"""Writing CDR: a builder, and direct encoders of the high-rate types (tf, joint states) and
strings, which cost less than building message objects."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from owmm_logs.geometry import Transform as Edge
from owmm_logs.geometry import matrix_to_quat

from .wire import ENCAPSULATION, F64X7, I32U32, U32


class CdrWriter:
    """Little-endian CDR into a growing buffer, the encapsulation header first."""

    __slots__ = ("b",)

    def __init__(self) -> None:
        self.b = bytearray(ENCAPSULATION)

    def align(self, n: int) -> None:
        pad = -(len(self.b) - 4) % n
        if pad:
            self.b += b"\x00" * pad

    def u32(self, v: int) -> None:
        self.align(4)
        self.b += U32.pack(v)

    def string(self, s: str) -> None:
        raw = s.encode("utf-8")
        self.u32(len(raw) + 1)
        self.b += raw
        self.b += b"\x00"

    def header(self, stamp_ns: int, frame_id: str) -> None:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        self.align(4)
        self.b += I32U32.pack(sec, nsec)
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
    return ENCAPSULATION + (len(raw) + 1).to_bytes(4, "little") + raw + b"\x00"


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
        out.b += F64X7.pack(tx, ty, tz, x, y, z, w)
    return out.bytes()


def encode_joint_state(stamp_ns: int, names: Sequence[str], positions: Sequence[float] | np.ndarray,
                       velocities: Sequence[float] | np.ndarray | None = None,
                       efforts: Sequence[float] | np.ndarray | None = None, frame_id: str = "") -> bytes:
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
