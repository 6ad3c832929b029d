"""Joint transforms and forward kinematics over a URDF parsed by Rerun (`rerun.urdf.UrdfTree`).

Two uses in the viewer, both from the joints' origins and axes as Rerun parsed them (so
what we compute agrees with how Rerun draws the model):

* `joint_transforms`: a joint's parent→child transform at many values at once, as the
  columns of a Transform3D (vectorised: a log has thousands of joint-state samples);
* `Chain`: the gripper's pose for a planned arm trajectory, to draw its path in the map.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from owmm_logs.geometry import quat_to_matrix, rpy_to_quat

EE_LINKS = ("gripper_link", "wrist_roll_link")
"""End-effector link names tried in order (the Fetch gripper, then its wrist)."""
ROTATING = ("revolute", "continuous")
SLIDING = ("prismatic",)


class UrdfJoint(Protocol):
    """A joint as Rerun's URDF tree gives it (``rerun.urdf.UrdfJoint``)."""
    @property
    def name(self) -> str: ...
    @property
    def joint_type(self) -> str: ...
    @property
    def parent_link(self) -> str: ...
    @property
    def child_link(self) -> str: ...
    @property
    def axis(self) -> tuple[float, float, float]: ...
    @property
    def origin_xyz(self) -> tuple[float, float, float]: ...
    @property
    def origin_rpy(self) -> tuple[float, float, float]: ...


@dataclass(frozen=True)
class JointModel:
    """A joint's constants: origin (translation, quaternion xyzw, rotation) and unit axis."""
    name: str
    kind: str
    parent: str
    child: str
    origin_t: np.ndarray
    origin_q: np.ndarray
    origin_r: np.ndarray
    axis: np.ndarray

    @classmethod
    def of(cls, joint: UrdfJoint) -> JointModel:
        q = np.asarray(rpy_to_quat(*joint.origin_rpy), dtype=float)
        axis = np.asarray(joint.axis, dtype=float)
        norm = float(np.linalg.norm(axis))
        kind = joint.joint_type if norm > 0.0 else "fixed"
        return cls(joint.name, kind, joint.parent_link, joint.child_link, np.asarray(joint.origin_xyz, dtype=float),
                   q, quat_to_matrix(q), axis / norm if norm > 0.0 else axis)

    @property
    def movable(self) -> bool:
        return self.kind in ROTATING or self.kind in SLIDING


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of xyzw quaternions (broadcast over leading axes)."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def joint_transforms(joint: JointModel, values: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(translations N×3, quaternions N×4 xyzw) of T_parent_child at each value (rad or m)."""
    v = np.asarray(values, dtype=float)
    n = len(v)
    t = np.repeat(joint.origin_t[None, :], n, axis=0)
    q = np.repeat(joint.origin_q[None, :], n, axis=0)
    if joint.kind in SLIDING:
        t = t + (v[:, None] * joint.axis[None, :]) @ joint.origin_r.T
    elif joint.kind in ROTATING:
        half = v / 2.0
        motion = np.concatenate([joint.axis[None, :] * np.sin(half)[:, None], np.cos(half)[:, None]], axis=1)
        q = _quat_mul(q, motion)
    return t, q


def matrices(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """N×4×4 transforms from N translations and N xyzw quaternions."""
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    m = np.zeros((len(t), 4, 4))
    m[:, 0, 0], m[:, 0, 1], m[:, 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    m[:, 1, 0], m[:, 1, 1], m[:, 1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    m[:, 2, 0], m[:, 2, 1], m[:, 2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    m[:, :3, 3] = t
    m[:, 3, 3] = 1.0
    return m


def _skew(a: np.ndarray) -> np.ndarray:
    x, y, z = a
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


class Chain:
    """The serial chain from the URDF's root link to an end-effector link.

    Posing it is a product of 4×4 matrices, one per joint, vectorised over the value sets:
    a joint's transform is its origin times its motion, and a rotation about a unit axis is
    I + sin(v)·K + (1 − cos(v))·K² (K the axis' cross-product matrix, Rodrigues) — a few
    array operations per joint, whatever the number of values. Fixed joints are folded
    into the origin of the next moving one beforehand.
    """

    def __init__(self, joints: Sequence[JointModel], tip: str) -> None:
        by_child = {j.child: j for j in joints}
        chain: list[JointModel] = []
        link = tip
        while link in by_child:
            chain.append(by_child[link])
            link = by_child[link].parent
        self.tip = tip
        self.joints = chain[::-1]
        # (name, origin 4×4 before the joint's motion, K, K² or the slide, kind) per moving
        # joint, and the fixed transform after the last one.
        self._moving: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, bool]] = []
        fixed = np.eye(4)
        for j in self.joints:
            origin = fixed @ matrices(j.origin_t[None, :], j.origin_q[None, :])[0]
            if j.kind in ROTATING or j.kind in SLIDING:
                k = np.zeros((4, 4))
                if j.kind in ROTATING:
                    k[:3, :3] = _skew(j.axis)
                    self._moving.append((j.name, origin, k, k @ k, True))
                else:
                    k[:3, 3] = j.axis
                    self._moving.append((j.name, origin, k, k, False))
                fixed = np.eye(4)
            else:
                fixed = origin
        self._tail = fixed

    @classmethod
    def to_end_effector(cls, joints: Sequence[JointModel], moving: Sequence[str]) -> Chain | None:
        """The chain to the first of `EE_LINKS` present, else to the child of the last of
        the `moving` joints; None when neither exists."""
        links = {j.child for j in joints}
        tip = next((name for name in EE_LINKS if name in links), None)
        if tip is None and moving:
            tip = next((j.child for j in joints if j.name == moving[-1]), None)
        return None if tip is None else cls(joints, tip)

    def poses(self, values: Sequence[Mapping[str, float]]) -> np.ndarray:
        """T_root_tip (N×4×4) for N sets of joint values by name (missing joints at 0)."""
        n = len(values)
        acc = np.repeat(np.eye(4)[None], n, axis=0)
        eye = np.eye(4)
        for name, origin, k, k2, rotating in self._moving:
            v = np.array([float(x.get(name, 0.0)) for x in values])
            if rotating:
                motion = eye + np.sin(v)[:, None, None] * k + (1.0 - np.cos(v))[:, None, None] * k2
            else:
                motion = eye + v[:, None, None] * k
            acc = acc @ (origin @ motion)
        return acc @ self._tail
