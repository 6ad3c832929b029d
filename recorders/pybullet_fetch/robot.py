"""The simulated Fetch: our primitive-shape model (`fetch.urdf`) in a PyBullet client.

The robot is kinematic. Joint positions are reset, not driven by motors, and the base is a
planar pose (x, y, yaw) integrated from velocity commands (v, ω) clamped to Fetch's limits
and applied by resetting the base pose each tick — no wheel physics. The wheel joints are
turned to match the commanded motion so that `/joint_states` looks like the real robot's.

Frames follow ROS: `map` → `odom` (identity in the simulator: perfect localisation) →
`base_link` (on the floor, x forward) → the URDF tree. :meth:`FetchRobot.tf_dynamic` and
:meth:`FetchRobot.tf_static` give every edge of that tree as ``(parent, child, T_parent_child)``
from the URDF joint origins and the current joint values (what robot_state_publisher does).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from owmm_logs.data import FETCH_URDF as URDF_PATH
from owmm_logs.geometry import (
    Transform,
    make_transform,
    matrix_to_quat,
    planar_pose,
    quat_to_matrix,
    rpy_to_quat,
)

from .vectors import Point

# --- Fetch facts ---------------------------------------------------------------------------
#: Base speed limits used by the simulator (Fetch's published top speed is 1.0 m/s).
MAX_LINEAR_VELOCITY = 1.0        # m/s
MAX_ANGULAR_VELOCITY = 1.7       # rad/s
#: Wheel radius = height of the wheel axle above the floor; track = distance between wheels.
WHEEL_RADIUS = 0.055325          # m
WHEEL_TRACK = 2 * 0.18738        # m
#: Footprint radius used for planning (the base is ~0.56 m across).
ROBOT_RADIUS = 0.3               # m

ARM_JOINTS = (
    "shoulder_pan_joint", "shoulder_lift_joint", "upperarm_roll_joint", "elbow_flex_joint",
    "forearm_roll_joint", "wrist_flex_joint", "wrist_roll_joint",
)
TORSO_JOINT = "torso_lift_joint"
HEAD_JOINTS = ("head_pan_joint", "head_tilt_joint")
GRIPPER_JOINTS = ("l_gripper_finger_joint", "r_gripper_finger_joint")
WHEEL_JOINTS = ("l_wheel_joint", "r_wheel_joint")
BELLOWS_JOINT = "bellows_joint"
#: The order of `/joint_states` names, as the real Fetch publishes them.
JOINT_STATE_NAMES = (
    WHEEL_JOINTS + (TORSO_JOINT, BELLOWS_JOINT) + HEAD_JOINTS + ARM_JOINTS + GRIPPER_JOINTS
)

EE_LINK = "gripper_link"
RGB_OPTICAL_FRAME = "head_camera_rgb_optical_frame"
DEPTH_OPTICAL_FRAME = "head_camera_depth_optical_frame"

#: Fetch's standard "tucked" arm configuration (arm folded beside the torso).
TUCKED_ARM = {
    "shoulder_pan_joint": 1.32, "shoulder_lift_joint": 1.40, "upperarm_roll_joint": -0.2,
    "elbow_flex_joint": 1.72, "forearm_roll_joint": 0.0, "wrist_flex_joint": 1.66,
    "wrist_roll_joint": 0.0,
}
#: Head pose used while driving: straight ahead, tilted down a little.
DEFAULT_HEAD = {"head_pan_joint": 0.0, "head_tilt_joint": 0.35}
#: The range an episode's driving tilt is drawn from (rad, down): how far ahead Fetch looks
#: while it drives varies between set-ups, and with it where floor and furniture fall in view.
NAV_TILT_RANGE = (0.2, 0.75)


def driving_head(tilt: float) -> dict[str, float]:
    """The head pose while driving: straight ahead, tilted down by `tilt` rad."""
    return {"head_pan_joint": 0.0, "head_tilt_joint": float(tilt)}


def wrap_angle(a: float) -> float:
    """`a` wrapped to [-π, π)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


# --- the URDF as data ------------------------------------------------------------------------
@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str                                  # revolute | continuous | prismatic | fixed
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    effort: float | None = None

    @property
    def origin(self) -> np.ndarray:
        """T_parent_jointframe (the joint at zero)."""
        return make_transform(self.xyz, rpy_to_quat(*self.rpy))

    def motion(self, q: float) -> np.ndarray:
        """The joint's own motion at value `q` (about / along its axis)."""
        t = np.eye(4)
        if self.type in ("revolute", "continuous") and q != 0.0:
            ax = np.asarray(self.axis, dtype=float)
            ax = ax / np.linalg.norm(ax)
            s = math.sin(q / 2)
            t[:3, :3] = quat_to_matrix((ax[0] * s, ax[1] * s, ax[2] * s, math.cos(q / 2)))
        elif self.type == "prismatic":
            t[:3, 3] = np.asarray(self.axis, dtype=float) * q
        return t

    def transform(self, q: float = 0.0) -> np.ndarray:
        """T_parent_child at joint value `q`."""
        return self.origin @ self.motion(q)


def _floats(text: str | None, default: float = 0.0) -> tuple[float, float, float]:
    """The three numbers of a URDF vector attribute ("0 0 0.3"); all `default` when it is
    absent or does not hold exactly three."""
    vals = tuple(float(v) for v in text.split()) if text else ()
    if len(vals) != 3:
        return (default, default, default)
    return (vals[0], vals[1], vals[2])


def _attr(el: ET.Element | None, key: str, what: str) -> str:
    """Attribute `key` of URDF element `el` (`what` names it in the error)."""
    v = el.get(key) if el is not None else None
    if v is None:
        raise ValueError(f"URDF {what} has no {key!r}")
    return v


def parse_urdf_joints(path: str | Path = URDF_PATH) -> dict[str, UrdfJoint]:
    """Every joint of a URDF file, by name (used for our model and, in tests, the reference)."""
    root = ET.parse(str(path)).getroot()
    joints: dict[str, UrdfJoint] = {}
    for j in root.iter("joint"):
        origin = j.find("origin")
        axis = j.find("axis")
        limit = j.find("limit")
        def get(k: str, limit: ET.Element | None = limit) -> float | None:
            v = limit.get(k) if limit is not None else None
            return float(v) if v is not None else None
        name = _attr(j, "name", "joint")
        joints[name] = UrdfJoint(
            name=name, type=_attr(j, "type", f"joint {name}"),
            parent=_attr(j.find("parent"), "link", f"joint {name}'s parent"),
            child=_attr(j.find("child"), "link", f"joint {name}'s child"),
            xyz=_floats(origin.get("xyz") if origin is not None else None),
            rpy=_floats(origin.get("rpy") if origin is not None else None),
            axis=_floats(axis.get("xyz") if axis is not None else None, default=0.0)
            if axis is not None else (1.0, 0.0, 0.0),
            lower=get("lower"), upper=get("upper"), velocity=get("velocity"), effort=get("effort"),
        )
    return joints


# --- state records ----------------------------------------------------------------------------
# One tf edge: the pose of `child` in `parent` (T_parent_child); unpacks as a triple.
TfEdge = Transform


@dataclass(frozen=True)
class JointState:
    """A `/joint_states` sample (no stamp: the simulator adds one)."""
    names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray

    def as_dict(self) -> dict[str, float]:
        return {n: float(q) for n, q in zip(self.names, self.positions)}


def integrate_unicycle(b: BasePose, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """The pose (x, y, yaw, yaw not wrapped) after driving (v, ω) for `dt` seconds from `b`:
    one function for the robot and for a dry run of the follower (`planning.follow.GhostBase`),
    so that both arrive at the same floats."""
    if abs(w) < 1e-9:
        x = b.x + v * dt * math.cos(b.yaw)
        y = b.y + v * dt * math.sin(b.yaw)
    else:   # exact arc
        r = v / w
        x = b.x + r * (math.sin(b.yaw + w * dt) - math.sin(b.yaw))
        y = b.y - r * (math.cos(b.yaw + w * dt) - math.cos(b.yaw))
    return x, y, b.yaw + w * dt


@dataclass(frozen=True)
class BasePose:
    x: float
    y: float
    yaw: float

    def matrix(self) -> np.ndarray:
        return planar_pose(self.x, self.y, self.yaw)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)


@dataclass
class _Attachment:
    body_id: int
    t_ee_body: np.ndarray
    constraint_id: int | None = None


# --- the robot ----------------------------------------------------------------------------
class FetchRobot:
    """Our Fetch model loaded into PyBullet client `client` (kinematic base and joints)."""

    def __init__(self, client: int, base_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 urdf_path: str | Path = URDF_PATH) -> None:
        self.client = client
        self.urdf_path = Path(urdf_path)
        self.urdf_joints = parse_urdf_joints(self.urdf_path)
        self.body_id = p.loadURDF(str(self.urdf_path), basePosition=(0, 0, 0), useFixedBase=True,
                                  flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        base_name = p.getBodyInfo(self.body_id, physicsClientId=client)[0].decode()
        self.link_index[base_name] = -1
        self.base_link = base_name
        for i in range(p.getNumJoints(self.body_id, physicsClientId=client)):
            info = p.getJointInfo(self.body_id, i, physicsClientId=client)
            self.joint_index[info[1].decode()] = i
            self.link_index[info[12].decode()] = i
        #: Movable joints in PyBullet's DoF order (what calculateInverseKinematics returns).
        self.dof_joints: tuple[str, ...] = tuple(
            n for n, i in sorted(self.joint_index.items(), key=lambda kv: kv[1])
            if self.urdf_joints[n].type != "fixed")
        # base_link inertial frame offset (zero in our URDF; handled for generality)
        dyn = p.getDynamicsInfo(self.body_id, -1, physicsClientId=client)
        self._t_link_com = make_transform(dyn[3], dyn[4])
        # kinematic state
        self._q: dict[str, float] = {n: 0.0 for n in self.dof_joints}
        self._qd: dict[str, float] = {n: 0.0 for n in self.dof_joints}
        self._base = BasePose(*base_pose)
        self._attachments: list[_Attachment] = []
        self.set_base_pose(*base_pose)
        self.set_joint_positions({**TUCKED_ARM, **DEFAULT_HEAD, TORSO_JOINT: 0.0})

    # ---- limits ----------------------------------------------------------------------------
    def limits(self, name: str) -> tuple[float, float]:
        """Position limits of joint `name` ((-inf, inf) for continuous joints)."""
        j = self.urdf_joints[name]
        if j.type == "continuous" or j.lower is None or j.upper is None:
            return (-math.inf, math.inf)
        return (j.lower, j.upper)

    def velocity_limit(self, name: str) -> float:
        v = self.urdf_joints[name].velocity
        return float(v) if v else 1.0

    # ---- joints ----------------------------------------------------------------------------
    def set_joint_positions(self, positions: Mapping[str, float],
                            velocities: Mapping[str, float] | None = None) -> None:
        """Reset the named joints (clamped to their limits); joints not named keep their value
        and get velocity 0 unless `velocities` names them."""
        for name, q in positions.items():
            lo, hi = self.limits(name)
            q = float(min(max(q, lo), hi))
            qd = float(velocities.get(name, 0.0)) if velocities else 0.0
            self._q[name], self._qd[name] = q, qd
            p.resetJointState(self.body_id, self.joint_index[name], q, qd, physicsClientId=self.client)
            if name == TORSO_JOINT:   # the bellows follow the torso
                self._q[BELLOWS_JOINT], self._qd[BELLOWS_JOINT] = q, qd
                p.resetJointState(self.body_id, self.joint_index[BELLOWS_JOINT], q, qd,
                                  physicsClientId=self.client)
        self._sync_attachments()

    def reapply(self) -> None:
        """Reset PyBullet to the kinematic state (after somebody stepped the physics)."""
        for n in self.dof_joints:
            p.resetJointState(self.body_id, self.joint_index[n], self._q[n], self._qd[n],
                              physicsClientId=self.client)
        self.set_base_pose(*self._base.as_tuple())

    def zero_velocities(self, names: Iterable[str] | None = None) -> None:
        for n in (names if names is not None else self.dof_joints):
            self._qd[n] = 0.0

    def joint_positions(self, names: Sequence[str] | None = None) -> dict[str, float]:
        return {n: self._q[n] for n in (names if names is not None else self.dof_joints)}

    def joint_state(self) -> JointState:
        names = JOINT_STATE_NAMES
        return JointState(names, np.array([self._q[n] for n in names]),
                          np.array([self._qd[n] for n in names]))

    # ---- base ------------------------------------------------------------------------------
    @property
    def base_pose(self) -> BasePose:
        return self._base

    def set_base_pose(self, x: float, y: float, yaw: float) -> None:
        """Teleport the base to (x, y, yaw) on the floor."""
        self._base = BasePose(float(x), float(y), wrap_angle(float(yaw)))
        t_com = planar_pose(self._base.x, self._base.y, self._base.yaw) @ self._t_link_com
        p.resetBasePositionAndOrientation(self.body_id, t_com[:3, 3], matrix_to_quat(t_com[:3, :3]),
                                          physicsClientId=self.client)
        self._sync_attachments()

    @staticmethod
    def clamp_velocity(v: float, w: float) -> tuple[float, float]:
        return (float(np.clip(v, -MAX_LINEAR_VELOCITY, MAX_LINEAR_VELOCITY)),
                float(np.clip(w, -MAX_ANGULAR_VELOCITY, MAX_ANGULAR_VELOCITY)))

    def apply_base_velocity(self, v: float, w: float, dt: float) -> tuple[float, float]:
        """Integrate the unicycle (v, ω) — clamped to the limits — over `dt` seconds, reset
        the base there and turn the wheels to match. Returns the (v, ω) applied."""
        v, w = self.clamp_velocity(v, w)
        x, y, yaw = integrate_unicycle(self._base, v, w, dt)
        wr = (v + w * WHEEL_TRACK / 2) / WHEEL_RADIUS
        wl = (v - w * WHEEL_TRACK / 2) / WHEEL_RADIUS
        for name, rate in (("r_wheel_joint", wr), ("l_wheel_joint", wl)):
            q = wrap_angle(self._q[name] + rate * dt)
            self._q[name], self._qd[name] = q, rate
            p.resetJointState(self.body_id, self.joint_index[name], q, rate, physicsClientId=self.client)
        self.set_base_pose(x, y, yaw)
        return v, w

    def stop_base(self) -> None:
        self.zero_velocities(WHEEL_JOINTS)

    # ---- kinematics ---------------------------------------------------------------------------
    def link_pose(self, link: str) -> np.ndarray:
        """World (= map) pose of URDF link `link`, 4×4, from PyBullet's forward kinematics."""
        idx = self.link_index[link]
        if idx == -1:
            return planar_pose(self._base.x, self._base.y, self._base.yaw)
        st = p.getLinkState(self.body_id, idx, computeForwardKinematics=True, physicsClientId=self.client)
        return make_transform(st[4], st[5])

    def ee_pose(self) -> np.ndarray:
        return self.link_pose(EE_LINK)

    def camera_pose(self, depth: bool = False) -> np.ndarray:
        """Pose of the head camera's optical frame (x right, y down, z forward) in the map."""
        return self.link_pose(DEPTH_OPTICAL_FRAME if depth else RGB_OPTICAL_FRAME)

    def look_at(self, point: Point, iterations: int = 4) -> tuple[float, float]:
        """Aim the head camera's optical axis at world `point` (pan/tilt within limits)."""
        target = np.asarray(point, dtype=float)[:3]
        pan, tilt = self._q["head_pan_joint"], self._q["head_tilt_joint"]
        for _ in range(iterations):
            t_torso = self.link_pose("torso_lift_link")
            cam = self.camera_pose()[:3, 3]
            d = t_torso[:3, :3].T @ (target - cam)          # direction in the torso frame
            pan = math.atan2(d[1], d[0])
            tilt = math.atan2(-d[2], math.hypot(d[0], d[1]))
            self.set_joint_positions({"head_pan_joint": pan, "head_tilt_joint": tilt})
        return self._q["head_pan_joint"], self._q["head_tilt_joint"]

    # ---- tf ---------------------------------------------------------------------------------
    def _edge(self, j: UrdfJoint) -> TfEdge:
        q = self._q.get(j.name, 0.0) if j.type != "fixed" else 0.0
        return TfEdge(j.parent, j.child, j.transform(q))

    def tf_static(self) -> list[TfEdge]:
        """Edges of the fixed joints (for `/tf_static`)."""
        return [self._edge(j) for j in self.urdf_joints.values() if j.type == "fixed"]

    def tf_dynamic(self, include_map: bool = True) -> list[TfEdge]:
        """map→odom (identity), odom→base_link and every movable joint's edge (for `/tf`)."""
        out: list[TfEdge] = []
        if include_map:
            out.append(TfEdge("map", "odom", np.eye(4)))
            out.append(TfEdge("odom", self.base_link, self._base.matrix()))
        out.extend(self._edge(j) for j in self.urdf_joints.values() if j.type != "fixed")
        return out

    def tf_chain(self, child: str = RGB_OPTICAL_FRAME) -> list[TfEdge]:
        """The edges from `map` down to `child`, root first (e.g. map→odom→base_link→
        torso_lift_link→head_pan_link→head_tilt_link→head_camera_link→head_camera_rgb_frame→
        head_camera_rgb_optical_frame)."""
        by_child = {j.child: j for j in self.urdf_joints.values()}
        chain: list[TfEdge] = []
        link = child
        while link in by_child:
            j = by_child[link]
            chain.append(self._edge(j))
            link = j.parent
        if link != self.base_link:
            raise KeyError(f"{child!r} is not a link of the robot")
        chain.append(TfEdge("odom", self.base_link, self._base.matrix()))
        chain.append(TfEdge("map", "odom", np.eye(4)))
        return chain[::-1]

    def arm_chain(self) -> list[TfEdge]:
        """base_link→torso_lift_link→shoulder_pan_link→…→wrist_roll_link→gripper_link."""
        return self.tf_chain(EE_LINK)[2:]

    @staticmethod
    def compose(edges: Iterable[TfEdge]) -> np.ndarray:
        t = np.eye(4)
        for e in edges:
            t = t @ e.matrix
        return t

    # ---- attachments (suction grasp) -----------------------------------------------------------
    def attach(self, body_id: int, t_ee_body: np.ndarray, constraint_id: int | None = None) -> None:
        """Carry `body_id` rigidly at `t_ee_body` relative to the gripper."""
        self._attachments.append(_Attachment(body_id, np.asarray(t_ee_body, float), constraint_id))
        self._sync_attachments()

    def detach(self, body_id: int | None = None) -> list[int]:
        """Release attached bodies (all, or `body_id`); returns the constraint ids released."""
        keep: list[_Attachment] = []
        gone: list[_Attachment] = []
        for a in self._attachments:
            (gone if body_id is None or a.body_id == body_id else keep).append(a)
        self._attachments = keep
        return [a.constraint_id for a in gone if a.constraint_id is not None]

    def _sync_attachments(self) -> None:
        if not getattr(self, "_attachments", None):
            return
        t_ee = self.ee_pose()
        for a in self._attachments:
            t = t_ee @ a.t_ee_body
            p.resetBasePositionAndOrientation(a.body_id, t[:3, 3], matrix_to_quat(t[:3, :3]),
                                              physicsClientId=self.client)
            p.resetBaseVelocity(a.body_id, (0, 0, 0), (0, 0, 0), physicsClientId=self.client)
