"""The recording's whole tf tree, kept compactly, and camera poses looked up in it.

A robot publishes tf at 50–100 Hz for a few dozen frames: a long bag has millions of
samples. They are stored as flat arrays per edge (stamps, xyz + quaternion) rather than
matrices; a look-up at stamp t builds a `TfBuffer` from just the two samples around t of
each edge, so interpolation (linear + slerp) and chaining are `owmm_logs.tf`'s own.

Tolerance: tf2 refuses to extrapolate; here a look-up at a stamp that lies more than
`tol_ns` outside the samples of some edge on the chain is counted as a violation (the
pose is then the nearest sample's, as `TfBuffer` clamps).
"""

from __future__ import annotations

import bisect
from array import array
from dataclasses import dataclass
from typing import Any

import numpy as np

from owmm_logs.geometry import Transform, make_transform
from owmm_logs.tf import TfBuffer


class _Edge:
    __slots__ = ("parent", "stamps", "values", "sorted")

    def __init__(self, parent: str) -> None:
        self.parent = parent
        self.stamps = array("q")
        self.values = array("d")        # x y z qx qy qz qw per sample
        self.sorted = True

    def add(self, stamp: int, values: tuple[float, ...]) -> None:
        if self.stamps and stamp < self.stamps[-1]:
            self.sorted = False
        self.stamps.append(stamp)
        self.values.extend(values)

    def finish(self) -> None:
        if self.sorted:
            return
        order = np.argsort(np.frombuffer(self.stamps, dtype=np.int64), kind="stable")
        vals = np.frombuffer(self.values, dtype=np.float64).reshape(-1, 7)[order]
        self.stamps = array("q", np.frombuffer(self.stamps, dtype=np.int64)[order].tobytes())
        self.values = array("d", vals.tobytes())
        self.sorted = True

    def matrix(self, i: int) -> np.ndarray:
        v = self.values[7 * i:7 * i + 7]
        return make_transform(v[:3], v[3:])


@dataclass(frozen=True)
class PoseLookup:
    matrix: np.ndarray | None      # T_target_source, None when the frames are not connected
    gap_ns: int                    # how far the stamp lies outside some edge's samples (0: inside)


class TfStore:
    """All static and dynamic tf edges of a recording."""

    def __init__(self) -> None:
        self._static: dict[str, Transform] = {}
        self._dynamic: dict[str, _Edge] = {}

    # --- filling -----------------------------------------------------------------
    def add(self, stamp_ns: int, parent: str, child: str, xyz: tuple[float, float, float],
            quat: tuple[float, float, float, float], static: bool = False) -> None:
        if not parent or not child or parent == child:
            return
        if static:
            self._static[child] = Transform(parent, child, make_transform(xyz, quat))
            return
        edge = self._dynamic.get(child)
        if edge is None:
            edge = self._dynamic[child] = _Edge(parent)
        edge.parent = parent
        edge.add(int(stamp_ns), (*xyz, *quat))

    def add_static(self, tr: Transform) -> None:
        self._static[tr.child] = tr

    def has_edge(self, child: str) -> bool:
        return child in self._static or child in self._dynamic

    def finish(self) -> None:
        for e in self._dynamic.values():
            e.finish()

    # --- structure ---------------------------------------------------------------
    def frames(self) -> set[str]:
        out = set(self._static) | set(self._dynamic)
        out |= {t.parent for t in self._static.values()} | {e.parent for e in self._dynamic.values()}
        return out

    def _parent(self, child: str) -> str | None:
        if child in self._static:
            return self._static[child].parent
        e = self._dynamic.get(child)
        return e.parent if e is not None else None

    def chain(self, frame: str) -> list[str]:
        """`frame` and its ancestors up to the root (the root last)."""
        out, seen = [frame], {frame}
        while (p := self._parent(out[-1])) is not None and p not in seen:
            out.append(p)
            seen.add(p)
        return out

    def root(self, frame: str) -> str:
        return self.chain(frame)[-1]

    @property
    def static_transforms(self) -> list[Transform]:
        return [self._static[c] for c in sorted(self._static)]

    # --- look-ups ----------------------------------------------------------------
    def buffer_at(self, stamp_ns: int) -> TfBuffer:
        """A TfBuffer holding the static edges and, per dynamic edge, its samples around t."""
        buf = TfBuffer()
        for tr in self._static.values():
            buf.add(0, tr, static=True)
        for child, e in self._dynamic.items():
            if child in self._static:
                continue
            n = len(e.stamps)
            i = bisect.bisect_left(e.stamps, stamp_ns)
            for j in sorted({min(max(i - 1, 0), n - 1), min(i, n - 1)}):
                buf.add(e.stamps[j], Transform(e.parent, child, e.matrix(j)))
        return buf

    def gap_ns(self, frame: str, stamp_ns: int) -> int:
        """How far `stamp_ns` lies outside the samples of the dynamic edges above `frame`."""
        worst = 0
        for child in self.chain(frame)[:-1]:
            e = self._dynamic.get(child)
            if e is None or child in self._static:
                continue
            worst = max(worst, e.stamps[0] - stamp_ns, stamp_ns - e.stamps[-1])
        return int(worst)

    def coverage(self, frame: str) -> tuple[int, int] | None:
        """The time range in which every dynamic edge above `frame` has samples on both
        sides; None when the chain is all static (any time will do)."""
        edges = [self._dynamic[c] for c in self.chain(frame)[:-1]
                 if c in self._dynamic and c not in self._static]
        if not edges:
            return None
        return max(e.stamps[0] for e in edges), min(e.stamps[-1] for e in edges)

    def lookup(self, target: str, source: str, stamp_ns: int,
               buf: TfBuffer | None = None) -> PoseLookup:
        """T_target_source at `stamp_ns`, interpolated, and the extrapolation gap."""
        buf = buf if buf is not None else self.buffer_at(stamp_ns)
        m = buf.lookup(target, source, stamp_ns)
        return PoseLookup(m, max(self.gap_ns(source, stamp_ns), self.gap_ns(target, stamp_ns)))

    def dynamic_at(self, stamp_ns: int, buf: TfBuffer | None = None) -> list[Transform]:
        """Every dynamic edge evaluated at `stamp_ns` (one /tf message for a step)."""
        buf = buf if buf is not None else self.buffer_at(stamp_ns)
        out = []
        for child in sorted(self._dynamic):
            if child in self._static:
                continue
            parent = self._dynamic[child].parent
            m = buf.lookup(parent, child, stamp_ns)
            if m is not None:
                out.append(Transform(parent, child, m))
        return out


def transform_values(t: Any) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """(xyz, xyzw) of a geometry_msgs/Transform of any ROS version (rosbags' message classes
    are made at run time: untyped)."""
    tr, rot = t.translation, t.rotation
    return ((float(tr.x), float(tr.y), float(tr.z)),
            (float(rot.x), float(rot.y), float(rot.z), float(rot.w)))


def pose_values(p: Any) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """(xyz, xyzw) of a geometry_msgs/Pose of any ROS version (an untyped rosbags message)."""
    pos, o = p.position, p.orientation
    return ((float(pos.x), float(pos.y), float(pos.z)), (float(o.x), float(o.y), float(o.z), float(o.w)))
