"""Arm motion: inverse kinematics with PyBullet's null-space solver on the torso + 7-DOF arm
(gripper pointing down first, position-only as a fallback), a reach pre-check, and
cosine-smoothed joint trajectories sampled at the tick. Targets out of reach give a failed
result with a reason — never an exception.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from owmm_logs.geometry import invert, planar_pose, rpy_to_quat

from ..robot import ARM_JOINTS, EE_LINK, TORSO_JOINT, FetchRobot, JointState, wrap_angle
from ..vectors import Point
from .ticks import DEFAULT_TICK_HZ, tick_ns

#: Reach of the arm from the shoulder-lift axis to the gripper_link origin (sum of link lengths).
ARM_REACH = 0.219 + 0.133 + 0.197 + 0.1245 + 0.1385 + 0.16645
ARM_CHAIN = (TORSO_JOINT,) + ARM_JOINTS
#: IK seed / null-space rest pose: arm forward, elbow and wrist bent (gripper down-forward).
READY_ARM = {"shoulder_pan_joint": 0.0, "shoulder_lift_joint": -0.4, "upperarm_roll_joint": 0.0,
             "elbow_flex_joint": 1.6, "forearm_roll_joint": 0.0, "wrist_flex_joint": 1.3,
             "wrist_roll_joint": 0.0}


@dataclass(frozen=True)
class IkResult:
    ok: bool
    reason: str = ""
    positions: dict[str, float] = field(default_factory=dict)   # torso + arm joints
    error: float = math.inf                                      # metres, at the solution
    oriented: bool = False                                       # gripper pointing down


def _ik_limits(robot: FetchRobot):
    lo, hi, rng = [], [], []
    for n in robot.dof_joints:
        a, b = robot.limits(n)
        if not math.isfinite(a):
            a, b = -math.pi, math.pi
        lo.append(a)
        hi.append(b)
        rng.append(b - a)
    return lo, hi, rng


def reach_check(robot: FetchRobot, target: Point,
                base_pose: Sequence[float] | None = None) -> tuple[bool, float]:
    """Whether `target` can be within the arm's reach for some torso height, and the best
    distance from the shoulder-lift axis (bounded below by the pan offset). `base_pose`
    (x, y, yaw): judge it from there instead of where the base stands."""
    base = robot.base_pose.matrix() if base_pose is None else planar_pose(*(float(v) for v in base_pose[:3]))
    local = invert(base) @ np.array([*map(float, target[:3]), 1.0])
    j_t = robot.urdf_joints[TORSO_JOINT]
    j_p = robot.urdf_joints["shoulder_pan_joint"]
    j_l = robot.urdf_joints["shoulder_lift_joint"]
    pan_xy = np.array([j_t.xyz[0] + j_p.xyz[0], j_t.xyz[1] + j_p.xyz[1]])
    z_lo = j_t.xyz[2] + j_p.xyz[2] + j_l.xyz[2]
    z_hi = z_lo + (robot.limits(TORSO_JOINT)[1])
    horiz = max(float(np.hypot(*(local[:2] - pan_xy))) - j_l.xyz[0], 0.0)
    dz = 0.0 if z_lo <= local[2] <= z_hi else min(abs(local[2] - z_lo), abs(local[2] - z_hi))
    dist = math.hypot(horiz, dz)
    return dist <= ARM_REACH, dist


def solve_ik(robot: FetchRobot, target: Point, orientation: str | None = "down",
             tol: float = 0.02, seeds: Sequence[Mapping[str, float]] | None = None,
             iterations: int = 12) -> IkResult:
    """Joint positions of the torso + arm that put the gripper_link origin at `target`.

    With orientation "down" the gripper's x axis points to the floor (yawed toward the target);
    if that fails, position-only IK is tried. The robot's state is left unchanged."""
    target = np.asarray(target, dtype=float)[:3]
    reachable, dist = reach_check(robot, target)
    if not reachable:
        return IkResult(False, f"target out of reach ({dist:.2f} m from the shoulder, reach {ARM_REACH:.2f} m)")
    saved = robot.joint_positions(ARM_CHAIN)
    lo, hi, rng = _ik_limits(robot)
    ee = robot.link_index[EE_LINK]
    b = robot.base_pose
    yaw = math.atan2(target[1] - b.y, target[0] - b.x)
    down = rpy_to_quat(0.0, math.pi / 2, 0.0)
    q_yaw = rpy_to_quat(0.0, 0.0, yaw)
    _, q_down = p.multiplyTransforms((0, 0, 0), q_yaw, (0, 0, 0), down)
    seeds = list(seeds) if seeds else [{**READY_ARM, TORSO_JOINT: float(np.clip(target[2] - 0.75, 0.0, 0.38))}, saved]
    best = IkResult(False, "inverse kinematics did not converge")
    try:
        for orient in ((q_down, None) if orientation == "down" else (None,)):
            for seed in seeds:
                robot.set_joint_positions(seed)
                for _ in range(iterations):
                    cur = list(robot.joint_positions(robot.dof_joints).values())
                    kw = dict(lowerLimits=lo, upperLimits=hi, jointRanges=rng, restPoses=cur,
                              maxNumIterations=100, residualThreshold=1e-5, physicsClientId=robot.client)
                    if orient is not None:
                        sol = p.calculateInverseKinematics(robot.body_id, ee, target.tolist(), orient, **kw)
                    else:
                        sol = p.calculateInverseKinematics(robot.body_id, ee, target.tolist(), **kw)
                    q = {n: (wrap_angle(v) if not math.isfinite(robot.limits(n)[0]) else v)
                         for n, v in zip(robot.dof_joints, sol) if n in ARM_CHAIN}
                    robot.set_joint_positions(q)
                    err = float(np.linalg.norm(robot.ee_pose()[:3, 3] - target))
                    if err < tol * 0.25:
                        break
                t_ee = robot.ee_pose()
                oriented = bool(t_ee[2, 0] < -0.95)
                if err < best.error:
                    best = IkResult(err <= tol, "" if err <= tol else
                                    f"inverse kinematics did not converge (error {err:.3f} m)",
                                    robot.joint_positions(ARM_CHAIN), err, oriented)
                if best.ok and (orient is None or best.oriented):
                    return best
            if best.ok:
                return best
        return best
    finally:
        robot.set_joint_positions(saved)


@dataclass(frozen=True)
class ArmTrajectory:
    """Joint-space trajectory: times from its start (ns), positions and velocities (N × J)."""
    joint_names: tuple[str, ...]
    times_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    @property
    def duration_ns(self) -> int:
        return int(self.times_ns[-1]) if len(self.times_ns) else 0

    def __len__(self) -> int:
        return len(self.times_ns)

    @staticmethod
    def concat(parts: Sequence[ArmTrajectory]) -> ArmTrajectory:
        parts = [q for q in parts if len(q)]
        if not parts:
            return ArmTrajectory(ARM_CHAIN, np.zeros(0, np.int64), np.zeros((0, len(ARM_CHAIN))),
                                 np.zeros((0, len(ARM_CHAIN))))
        names = parts[0].joint_names
        times, pos, vel = [], [], []
        offset = 0
        for k, q in enumerate(parts):
            sl = slice(0, None) if k == 0 else slice(1, None)   # drop the repeated joint point
            times.append(q.times_ns[sl] + offset)
            pos.append(q.positions[sl])
            vel.append(q.velocities[sl])
            offset += q.duration_ns
        return ArmTrajectory(names, np.concatenate(times), np.vstack(pos), np.vstack(vel))


def interpolate(robot: FetchRobot, start: Mapping[str, float], goal: Mapping[str, float],
                tick_hz: float = DEFAULT_TICK_HZ, speed: float = 0.8, min_duration: float = 0.4,
                names: Sequence[str] = ARM_CHAIN) -> ArmTrajectory:
    """Cosine-smoothed joint interpolation from `start` to `goal`, its peak joint speeds at
    most `speed` × the URDF velocity limits, sampled at `tick_hz`."""
    names = tuple(names)
    q0 = np.array([float(start[n]) for n in names])
    q1 = np.array([float(goal.get(n, start[n])) for n in names])
    dq = q1 - q0
    vmax = np.array([robot.velocity_limit(n) * speed for n in names])
    duration = max(min_duration, float(np.max(np.abs(dq) * (math.pi / 2) / vmax)))
    dt_ns = tick_ns(tick_hz)
    n = int(math.ceil(duration * 1e9 / dt_ns))
    duration_ns = n * dt_ns
    t_ns = np.arange(n + 1, dtype=np.int64) * dt_ns
    s = t_ns / duration_ns
    pos = q0 + dq * ((1 - np.cos(np.pi * s)) / 2)[:, None]
    vel = dq * (np.pi / 2 * np.sin(np.pi * s) / (duration_ns / 1e9))[:, None]
    return ArmTrajectory(names, t_ns, pos, vel)


def execute_trajectory(robot: FetchRobot, traj: ArmTrajectory, start_ns: int) -> Iterator[tuple[int, JointState]]:
    """Apply `traj` point by point; yield (stamp ns, joint state) for every point after the first."""
    for k in range(1, len(traj)):
        q = dict(zip(traj.joint_names, traj.positions[k]))
        qd = dict(zip(traj.joint_names, traj.velocities[k]))
        robot.set_joint_positions(q, qd)
        yield int(start_ns + traj.times_ns[k]), robot.joint_state()
    robot.zero_velocities(traj.joint_names)
