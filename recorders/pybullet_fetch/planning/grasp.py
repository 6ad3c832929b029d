"""Suction grasp, as in HomeRobot, and the staged pick and place of the agent's steps.

The nearest object within the grasp radius of the end effector (0.15 m strict, 0.8 m lenient)
is snapped under the gripper and held by a fixed constraint (and carried kinematically); place
releases it over the target and sets it down on the surface below. A pick or place spans
`MANIP_STAGES` agent steps: reach high above the target, then just above it, then grasp (or
release) and stow.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import pybullet as p

from owmm_logs.geometry import invert, make_transform, matrix_to_quat

from ..robot import EE_LINK, TUCKED_ARM, FetchRobot, JointState
from ..scenes import Scene, set_down
from ..vectors import Point, as_xyz
from .arm import ARM_CHAIN, ArmTrajectory, execute_trajectory, interpolate, solve_ik
from .ticks import DEFAULT_TICK_HZ

STRICT_GRASP_RADIUS = 0.15
LENIENT_GRASP_RADIUS = 0.8
#: Agent steps of a staged pick or place (the paper keeps the first three frames of each).
MANIP_STAGES = 3
#: The first stage's arm pose: unfolded low at the robot's side, clear of the head camera's view
#: of what lies ahead.
UNFOLD_ARM = {"shoulder_pan_joint": -1.2, "shoulder_lift_joint": 0.4, "upperarm_roll_joint": 0.0,
              "elbow_flex_joint": 1.6, "forearm_roll_joint": 0.0, "wrist_flex_joint": 1.2,
              "wrist_roll_joint": 0.0}
#: Arm pose while carrying an object: folded at the robot's left, gripper down, out of the
#: head camera's view.
CARRY_ARM = {"shoulder_pan_joint": 1.5, "shoulder_lift_joint": -1.0, "upperarm_roll_joint": 0.0,
             "elbow_flex_joint": 2.25, "forearm_roll_joint": 0.0, "wrist_flex_joint": 0.3,
             "wrist_roll_joint": 0.0}


def nearest_object(robot: FetchRobot, scene: Scene, point: Point, exclude: Sequence[int] = ()) -> tuple[int, float]:
    """The scene object whose AABB centre is nearest to `point` (id, distance); (-1, inf) if none."""
    best, best_d = -1, math.inf
    pt = np.asarray(point, float)[:3]
    for oid in scene.object_ids:
        if oid in exclude:
            continue
        d = float(np.linalg.norm(scene.position(oid) - pt))
        if d < best_d:
            best, best_d = oid, d
    return best, best_d


@dataclass(frozen=True)
class ManipulationResult:
    """What a pick or place did. `states` are the (stamp ns, joint state) samples of the
    motion, `trajectory` the planned arm motion (times from `start_ns`)."""
    ok: bool
    action: str                                  # "pick" | "place"
    reason: str = ""
    object_id: int = -1
    object_name: str = ""
    distance: float = math.inf                   # pick: gripper → object; place: object → target
    ee_position: tuple[float, float, float] | None = None
    object_position: tuple[float, float, float] | None = None
    receptacle_id: int = -1                      # place: the receptacle (or floor) under the object
    receptacle_name: str = ""
    start_ns: int = 0
    end_ns: int = 0
    trajectory: ArmTrajectory | None = None
    states: tuple[tuple[int, JointState], ...] = ()
    stage: int = 0                               # staged: the stage this step did (0: not staged)
    complete: bool = True                        # False for the stages before the grasp / release


def _failed(action: str, reason: str, start_ns: int, stowed: ManipulationResult | None = None,
            object_id: int = -1, object_name: str = "") -> ManipulationResult:
    """A manipulation that could not go on; the arm motion back to its stowed pose, if any."""
    if stowed is None:
        return ManipulationResult(False, action, reason, object_id, object_name, start_ns=start_ns, end_ns=start_ns)
    return ManipulationResult(False, action, reason, object_id, object_name, start_ns=start_ns,
                              end_ns=stowed.end_ns, trajectory=stowed.trajectory, states=stowed.states)


class Manipulator:
    """Pick and place for `robot` in `scene`, with a fixed-constraint suction grasp."""

    def __init__(self, robot: FetchRobot, scene: Scene, tick_hz: float = DEFAULT_TICK_HZ) -> None:
        self.robot = robot
        self.scene = scene
        self.tick_hz = float(tick_hz)
        self.held: int = -1
        self._stage = 0                          # stages done of the staged manipulation
        self._staged: str | None = None          # its kind
        self._target = np.zeros(3)               # its target (map)

    # ---- motion ---------------------------------------------------------------------------
    def _run(self, goals: Sequence[Mapping[str, float]], start_ns: int):
        robot = self.robot
        parts = []
        cur = robot.joint_positions(ARM_CHAIN)
        for g in goals:
            g = {n: g[n] for n in ARM_CHAIN if n in g}
            parts.append(interpolate(robot, cur, g, self.tick_hz))
            cur = {**cur, **g}
        traj = ArmTrajectory.concat(parts)
        states = tuple(execute_trajectory(robot, traj, start_ns))
        return traj, states

    def _ee(self) -> tuple[float, float, float]:
        x, y, z = (float(v) for v in self.robot.ee_pose()[:3, 3])
        return (x, y, z)

    # ---- staged pick and place ---------------------------------------------------------------
    # A pick or place spans MANIP_STAGES agent steps, as the paper's skills span several frames:
    # unfold the arm (clear of the view), reach just above the target, then grasp (or release)
    # and stow. The
    # target is the one of the first stage: later answers continue the skill (their boxes,
    # seen past the reaching arm, would back-project onto the arm).
    def stow(self, start_ns: int) -> ManipulationResult | None:
        """End a staged manipulation early: the arm goes back to its stowed pose (carrying
        or tucked). None when nothing is in progress."""
        if self._stage == 0:
            return None
        action = self._staged or "pick"
        self._stage, self._staged = 0, None
        traj, states = self._run([dict(CARRY_ARM if self.held >= 0 else TUCKED_ARM)], start_ns)
        end = states[-1][0] if states else start_ns
        return ManipulationResult(True, action, "stowed", start_ns=start_ns, end_ns=end, trajectory=traj,
                                  states=states, stage=0)

    def _aim(self, goal: np.ndarray, approach_height: float) -> tuple[list[dict], str]:
        """IK goals of the next stage before the last, towards `goal` (the gripper's final
        position, checked reachable first): the unfolded arm, then just above the goal."""
        at = solve_ik(self.robot, goal)
        if not at.ok:
            return [], at.reason
        if self._stage == 0:
            return [dict(UNFOLD_ARM)], ""
        above = solve_ik(self.robot, goal + (0, 0, approach_height), seeds=[at.positions])
        return [above.positions if above.ok else at.positions], ""

    def _restart_if(self, action: str) -> None:
        """A staged manipulation of the other kind is abandoned where its arm stands."""
        if self._stage > 0 and self._staged != action:
            self._stage, self._staged = 0, None

    def _stage_target(self, target: Point) -> np.ndarray:
        """The first stage's target, kept for the later ones."""
        if self._stage == 0:
            self._target = np.asarray(target, float)[:3].copy()
        return self._target

    def pick_stage(self, target: Point, start_ns: int, radius: float = STRICT_GRASP_RADIUS,
                   approach_height: float = 0.12) -> ManipulationResult:
        """The next stage of a staged pick of `target` (see `pick` for the last stage)."""
        self._restart_if("pick")
        if self.held >= 0:
            return ManipulationResult(False, "pick", "already holding an object", self.held,
                                      self.scene.bodies[self.held].name, start_ns=start_ns, end_ns=start_ns)
        return self._next_stage("pick", target, start_ns, approach_height, lambda t: t + (0, 0, 0.02),
                                lambda t: self.pick(t, start_ns, radius, approach_height, from_stage=True))

    def place_stage(self, target: Point, start_ns: int, release_height: float = 0.04,
                    approach_height: float = 0.12, settle_steps: int = 0) -> ManipulationResult:
        """The next stage of a staged place onto `target` (see `place` for the last stage)."""
        self._restart_if("place")
        if self.held < 0:
            return ManipulationResult(False, "place", "not holding an object", start_ns=start_ns, end_ns=start_ns)
        return self._next_stage("place", target, start_ns, approach_height,
                                lambda t: self._release_goal(t, release_height),
                                lambda t: self.place(t, start_ns, release_height, approach_height, settle_steps,
                                                     from_stage=True))

    def _next_stage(self, action: str, target: Point, start_ns: int, approach_height: float,
                    gripper_goal: Callable[[np.ndarray], np.ndarray],
                    last_stage: Callable[[np.ndarray], ManipulationResult]) -> ManipulationResult:
        """One stage of a staged `action`: the arm moves towards `gripper_goal(target)`, or, at
        the last stage, `last_stage(target)` grasps or releases."""
        target = self._stage_target(target)
        if self._stage >= MANIP_STAGES - 1:
            res = last_stage(target)
            self._stage, self._staged = 0, None
            return replace(res, stage=MANIP_STAGES)
        oid, name = (self.held, self.scene.bodies[self.held].name) if self.held >= 0 else (-1, "")
        goals, reason = self._aim(gripper_goal(target), approach_height)
        if not goals:
            return _failed(action, reason, start_ns, self.stow(start_ns), oid, name)
        traj, states = self._run(goals, start_ns)
        self._stage, self._staged = self._stage + 1, action
        end = states[-1][0] if states else start_ns
        return ManipulationResult(True, action, "", oid, name, ee_position=self._ee(), start_ns=start_ns,
                                  end_ns=end, trajectory=traj, states=states, stage=self._stage, complete=False)

    # ---- pick -----------------------------------------------------------------------------
    def pick(self, target: Point, start_ns: int, radius: float = STRICT_GRASP_RADIUS,
             approach_height: float = 0.12, stow: Mapping[str, float] | None = None,
             from_stage: bool = False) -> ManipulationResult:
        """Reach `target` from above, grasp the nearest object if its centre lies within `radius`
        of the gripper, lift and stow the arm (CARRY_ARM). Unreachable: no motion, ok False.
        `from_stage`: the arm is already above the target (the last stage of `pick_stage`)."""
        target = np.asarray(target, float)[:3]
        if self.held >= 0:
            return ManipulationResult(False, "pick", "already holding an object", self.held,
                                      self.scene.bodies[self.held].name, start_ns=start_ns, end_ns=start_ns)
        grasp = solve_ik(self.robot, target + (0, 0, 0.02))
        if not grasp.ok:
            return _failed("pick", grasp.reason, start_ns, self.stow(start_ns) if from_stage else None)
        pre = solve_ik(self.robot, target + (0, 0, 0.02 + approach_height), seeds=[grasp.positions])
        goals = ([pre.positions] if pre.ok and not from_stage else []) + [grasp.positions]
        traj1, states1 = self._run(goals, start_ns)
        t = states1[-1][0] if states1 else start_ns
        ee = np.array(self._ee())
        oid, dist = nearest_object(self.robot, self.scene, ee)
        ok = oid >= 0 and dist <= radius
        if ok:
            self._attach(oid)
        back = ([pre.positions] if pre.ok else []) + [dict(stow or CARRY_ARM)]
        traj2, states2 = self._run(back, t)
        end = states2[-1][0] if states2 else t
        traj = ArmTrajectory.concat([traj1, traj2])
        name = self.scene.bodies[oid].name if oid >= 0 else ""
        reason = "" if ok else (f"no object within {radius:.2f} m of the gripper"
                                + (f" (nearest: {name} at {dist:.2f} m)" if oid >= 0 else ""))
        return ManipulationResult(ok, "pick", reason, oid if ok else -1, name if ok else "", dist,
                                  as_xyz(ee),
                                  as_xyz(self.scene.position(oid)) if ok else None,
                                  start_ns=start_ns, end_ns=end, trajectory=traj, states=states1 + states2)

    def _attach(self, oid: int) -> None:
        robot, c = self.robot, self.robot.client
        t_ee = robot.ee_pose()
        lo, hi = self.scene.aabb(oid)
        centre = (lo + hi) / 2
        t_obj = self.scene.pose(oid)
        # snap: the object's AABB centre goes just beyond the gripper along its x axis
        axis = t_ee[:3, 0]
        half = 0.5 * float(np.abs(axis) @ (hi - lo))
        new_centre = t_ee[:3, 3] + axis * (half + 0.005)
        t_obj[:3, 3] += new_centre - centre
        t_ee_obj = invert(t_ee) @ t_obj
        # constraint frames are relative to the link's inertial frame
        link = robot.link_index[EE_LINK]
        dyn = p.getDynamicsInfo(robot.body_id, link, physicsClientId=c)
        t_com_obj = invert(make_transform(dyn[3], dyn[4])) @ t_ee_obj
        cid = p.createConstraint(robot.body_id, link, oid, -1, p.JOINT_FIXED, (0, 0, 0),
                                 parentFramePosition=t_com_obj[:3, 3].tolist(),
                                 childFramePosition=(0, 0, 0),
                                 parentFrameOrientation=matrix_to_quat(t_com_obj[:3, :3]),
                                 physicsClientId=c)
        robot.attach(oid, t_ee_obj, cid)
        self.held = oid

    # ---- place ----------------------------------------------------------------------------
    def _release_goal(self, target: np.ndarray, release_height: float) -> np.ndarray:
        """Where the gripper goes so that the held object hangs `release_height` above `target`."""
        lo, _ = self.scene.aabb(self.held)
        below = max(float(self._ee()[2] - lo[2]), 0.0)      # how far the object hangs below the gripper
        return target + (0, 0, release_height + below)

    def place(self, target: Point, start_ns: int, release_height: float = 0.04,
              approach_height: float = 0.12, settle_steps: int = 0,
              stow: Mapping[str, float] | None = None, from_stage: bool = False) -> ManipulationResult:
        """Move the held object above `target`, release it there and set it down on the surface
        below (kinematically; `settle_steps` > 0 adds physics steps), then stow the arm.
        `from_stage`: the arm is already above the target (the last stage of `place_stage`)."""
        target = np.asarray(target, float)[:3]
        if self.held < 0:
            return ManipulationResult(False, "place", "not holding an object", start_ns=start_ns, end_ns=start_ns)
        oid = self.held
        goal = self._release_goal(target, release_height)
        at = solve_ik(self.robot, goal)
        if not at.ok:
            return _failed("place", at.reason, start_ns, self.stow(start_ns) if from_stage else None,
                           oid, self.scene.bodies[oid].name)
        pre = solve_ik(self.robot, goal + (0, 0, approach_height), seeds=[at.positions])
        goals = ([pre.positions] if pre.ok and not from_stage else []) + [at.positions]
        traj1, states1 = self._run(goals, start_ns)
        t = states1[-1][0] if states1 else start_ns
        self._release(settle_steps)
        back = ([pre.positions] if pre.ok else []) + [dict(stow or TUCKED_ARM)]
        traj2, states2 = self._run(back, t)
        end = states2[-1][0] if states2 else t
        pos = self.scene.position(oid)
        lo, _ = self.scene.aabb(oid)
        rid, _surf = self.scene.surface_below(float(pos[0]), float(pos[1]), z_top=float(lo[2]) + 0.02)
        if rid < 0:
            rid = next((f for f in self.scene.floor_ids if self.scene.bodies[f].aabb[0][0] <= pos[0]
                        <= self.scene.bodies[f].aabb[1][0] and self.scene.bodies[f].aabb[0][1] <= pos[1]
                        <= self.scene.bodies[f].aabb[1][1]), -1)
        info = self.scene.bodies.get(rid)
        return ManipulationResult(True, "place", "", oid, self.scene.bodies[oid].name,
                                  float(np.linalg.norm(pos[:2] - target[:2])), as_xyz(self._ee()),
                                  as_xyz(pos), rid, info.name if info else "",
                                  start_ns=start_ns, end_ns=end, trajectory=ArmTrajectory.concat([traj1, traj2]),
                                  states=states1 + states2)

    def _release(self, settle_steps: int = 0) -> int:
        robot, c = self.robot, self.robot.client
        oid = self.held
        for cid in robot.detach(oid):
            p.removeConstraint(cid, physicsClientId=c)
        self.held = -1
        lo, hi = self.scene.aabb(oid)
        cx, cy = float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2)
        # the highest thing below the object (rays at the centre and the footprint corners)
        z_hit, body = 0.0, -1
        rays_from, rays_to = [], []
        for ox, oy in ((0, 0), (-1, -1), (-1, 1), (1, -1), (1, 1)):
            x = cx + ox * 0.4 * (hi[0] - lo[0])
            y = cy + oy * 0.4 * (hi[1] - lo[1])
            rays_from.append((x, y, float(lo[2]) - 1e-3))
            rays_to.append((x, y, -0.5))
        for hit in p.rayTestBatch(rays_from, rays_to, physicsClientId=c):
            hid, pos = hit[0], hit[3]
            if hid >= 0 and hid not in (oid, robot.body_id) and pos[2] > z_hit:
                z_hit, body = float(pos[2]), hid
        # a receptacle top the object was released just above or slightly into (arm slop)
        rid, surf = self.scene.surface_below(cx, cy, z_top=float(lo[2]) + 0.15)
        if surf is not None and surf.z > z_hit:
            z_hit, body = surf.z, rid
        if body < 0:   # the floor under the object
            z_hit = 0.0
            for fid in self.scene.floor_ids:
                if self.scene.bodies[fid].aabb[0][0] <= cx <= self.scene.bodies[fid].aabb[1][0] and \
                        self.scene.bodies[fid].aabb[0][1] <= cy <= self.scene.bodies[fid].aabb[1][1]:
                    body = fid
        set_down(c, oid, z_hit)
        if settle_steps > 0:
            for _ in range(int(settle_steps)):
                p.stepSimulation(physicsClientId=c)
            robot.reapply()
        return body
