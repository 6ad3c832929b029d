"""Rigid transforms and pinhole intrinsics, in numpy.

Poses are 4×4 homogeneous matrices (float64) mapping child-frame coordinates into the
parent frame (`T_parent_child`), as tf does. Quaternions are (x, y, z, w), ROS order.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np


def _rotation_rows(q: np.ndarray | Sequence[float]) -> list[list[float]] | None:
    """The rows of the rotation of quaternion `q` (x, y, z, w), normalised; None for zero."""
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if n == 0.0:
        return None
    x, y, z, w = x / n, y / n, z / n, w / n
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


def quat_to_matrix(q: np.ndarray | tuple[float, float, float, float]) -> np.ndarray:
    """3×3 rotation from a quaternion (x, y, z, w); normalises it first."""
    rows = _rotation_rows(q)
    return np.eye(3) if rows is None else np.array(rows)


def matrix_to_quat(r: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) with w ≥ 0 from a 3×3 rotation."""
    # Plain floats: element access on a numpy array costs more than the arithmetic.
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(r, dtype=float)[:3, :3].tolist()
    tr = m00 + m11 + m22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    return (float(x), float(y), float(z), float(w))


def make_transform(translation: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
                   quaternion: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    rows = _rotation_rows(quaternion) or [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    tx, ty, tz = (float(v) for v in np.asarray(translation, dtype=float).reshape(3))
    return np.array([[*rows[0], tx], [*rows[1], ty], [*rows[2], tz], [0.0, 0.0, 0.0, 1.0]])


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """URDF fixed-axis roll-pitch-yaw to a quaternion (x, y, z, w)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def planar_pose(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """The 4×4 pose of a planar base at (x, y) facing `yaw` (radians)."""
    return make_transform((x, y, z), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))


def invert(t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    r = t[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t[:3, 3]
    return out


@dataclass(frozen=True)
class Transform:
    """One tf edge: the pose of `child` in `parent`."""
    parent: str
    child: str
    matrix: np.ndarray

    @property
    def translation(self) -> tuple[float, float, float]:
        x, y, z = (float(v) for v in self.matrix[:3, 3])
        return (x, y, z)

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        return matrix_to_quat(self.matrix[:3, :3])

    def __iter__(self) -> Iterator[str | np.ndarray]:
        """Unpacks as ``parent, child, matrix``."""
        return iter((self.parent, self.child, self.matrix))


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an image of `width` × `height` pixels."""
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> Intrinsics:
        """Square pixels, principal point at the centre, `hfov_deg` horizontal field of view."""
        fx = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, fx, fx, width / 2.0, height / 2.0)

    @property
    def k(self) -> list[float]:
        return [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2 * math.atan((self.width / 2.0) / self.fx))

    def matrix(self) -> np.ndarray:
        return np.array(self.k).reshape(3, 3)
