"""A small tf buffer: time-stamped transform edges and chain look-ups.

Enough of tf2 for logs: static and dynamic edges, look-up of `T_target_source` between
any two connected frames at a stamp, with linear/slerp interpolation between the two
nearest samples of each edge (clamped at the ends).
"""

from __future__ import annotations

import bisect
from collections import defaultdict

import numpy as np
import numpy.typing as npt

from owmm_logs.geometry import Transform, invert, make_transform, matrix_to_quat


def _slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    # numpy's stubs type arithmetic on dtype-less arrays as Any: the results are float64 quaternions.
    if d > 0.9995:
        q: npt.NDArray[np.float64] = q0 + a * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(d)
    slerped: npt.NDArray[np.float64] = (np.sin((1 - a) * th) * q0 + np.sin(a * th) * q1) / np.sin(th)
    return slerped


def interpolate(t0: np.ndarray, t1: np.ndarray, a: float) -> np.ndarray:
    """Pose `a` ∈ [0, 1] of the way from `t0` to `t1`."""
    q = _slerp(np.array(matrix_to_quat(t0)), np.array(matrix_to_quat(t1)), a)
    p = (1 - a) * t0[:3, 3] + a * t1[:3, 3]
    return make_transform(p, q)


Pose = tuple[float, float, float, float, float, float, float]
"""A transform as logged: translation x, y, z and quaternion x, y, z, w."""


class _Sample:
    """One edge sample: its parent and transform, the matrix made on first use (a log's
    tf carries every link of the robot at every stamp; a look-up needs a few of them)."""

    __slots__ = ("_m", "_pose", "parent")

    def __init__(self, parent: str, matrix: np.ndarray | None, pose: Pose | None = None) -> None:
        self.parent = parent
        self._m = matrix
        self._pose = pose

    @property
    def matrix(self) -> np.ndarray:
        if self._m is None:
            assert self._pose is not None
            self._m = make_transform(self._pose[:3], self._pose[3:])
        return self._m


class TfBuffer:
    def __init__(self) -> None:
        self._static: dict[str, _Sample] = {}                         # child → its edge
        self._stamps: dict[str, list[int]] = defaultdict(list)        # child → sorted stamps
        self._samples: dict[str, list[_Sample]] = defaultdict(list)

    def with_static_of(self, other: TfBuffer) -> TfBuffer:
        """This buffer, also holding `other`'s static edges (a step's tf over the log's)."""
        self._static.update(other._static)
        return self

    def add(self, stamp_ns: int, tr: Transform, static: bool = False) -> None:
        self._put(stamp_ns, tr.child, _Sample(tr.parent, tr.matrix), static)

    def add_pose(self, stamp_ns: int, parent: str, child: str, pose: Pose, static: bool = False) -> None:
        """An edge as logged (translation + quaternion); its matrix is made when looked up."""
        self._put(stamp_ns, child, _Sample(parent, None, pose), static)

    def _put(self, stamp_ns: int, child: str, sample: _Sample, static: bool) -> None:
        if static:
            self._static[child] = sample
            return
        stamps = self._stamps[child]
        if not stamps or stamps[-1] <= stamp_ns:      # in time order, as logged
            stamps.append(stamp_ns)
            self._samples[child].append(sample)
            return
        i = bisect.bisect_right(stamps, stamp_ns)
        stamps.insert(i, stamp_ns)
        self._samples[child].insert(i, sample)

    def frames(self) -> set[str]:
        out = set(self._static) | set(self._stamps)
        out |= {s.parent for s in self._static.values()}
        out |= {s.parent for samples in self._samples.values() for s in samples}
        return out

    def _edge(self, child: str, stamp_ns: int | None) -> tuple[str, np.ndarray] | None:
        """(parent, T_parent_child) of `child` at `stamp_ns`."""
        s = self._static.get(child)
        if s is not None:
            return s.parent, s.matrix
        stamps = self._stamps.get(child)
        if not stamps:
            return None
        samples = self._samples[child]
        if stamp_ns is None or len(stamps) == 1:
            s = samples[-1] if stamp_ns is None else samples[0]
            return s.parent, s.matrix
        i = bisect.bisect_left(stamps, stamp_ns)
        if i <= 0:
            return samples[0].parent, samples[0].matrix
        if i >= len(stamps):
            return samples[-1].parent, samples[-1].matrix
        a, b = samples[i - 1], samples[i]
        s0, s1 = stamps[i - 1], stamps[i]
        if s1 == stamp_ns or a.parent != b.parent or s1 == s0:   # a sample's own stamp: no interpolation
            return b.parent, b.matrix
        return a.parent, interpolate(a.matrix, b.matrix, (stamp_ns - s0) / (s1 - s0))

    def _to_root(self, frame: str, stamp_ns: int | None) -> tuple[str, np.ndarray]:
        """(root, T_root_frame): walk parent edges from `frame` up to its root."""
        acc: np.ndarray | None = None      # None: identity; the first edge is taken as is
        stored = False                     # acc is a buffer's own matrix (copy before handing out)
        seen = {frame}
        cur = frame
        while (edge := self._edge(cur, stamp_ns)) is not None:
            parent, t = edge
            if parent in seen:  # a cycle: stop rather than loop
                break
            seen.add(parent)
            acc, stored = (t, True) if acc is None else (t @ acc, False)
            cur = parent
        if acc is None:
            return cur, np.eye(4)
        return cur, acc.copy() if stored else acc

    def lookup(self, target: str, source: str, stamp_ns: int | None = None) -> np.ndarray | None:
        """`T_target_source` (maps source coordinates into target), or None if unconnected."""
        if target == source:
            return np.eye(4)
        root_s, t_root_source = self._to_root(source, stamp_ns)
        if root_s == target and target not in self._static and not self._stamps.get(target):
            return t_root_source      # the usual case, a pose in the root frame ("map")
        root_t, t_root_target = self._to_root(target, stamp_ns)
        if root_t != root_s:
            return None
        t_target_source: npt.NDArray[np.float64] = invert(t_root_target) @ t_root_source
        return t_target_source
