"""Position-based planners of the simulator: base navigation, arm motion, suction grasp.

* **Base**: A* on the occupancy grid inflated by the robot radius (8-connected, with a
  clearance cost that keeps the path off the walls), a line-of-sight shortcut pass, and a goal
  chooser that picks a free pose within reach of a target point, facing it. The follower
  drives the planned path at a fixed tick with a differential-drive controller whose (v, ω)
  stay within Fetch's limits (1.0 m/s, 1.7 rad/s) and acceleration limits, and yields the base
  state every tick.
* **Arm**: inverse kinematics with PyBullet's null-space solver on the torso + 7-DOF arm
  (gripper pointing down first, position-only as a fallback), a reach pre-check, and
  cosine-smoothed joint trajectories sampled at the tick. Targets out of reach give a failed
  result with a reason — never an exception.
* **Grasp**: suction as in HomeRobot — the nearest object within the grasp radius of the
  end effector (0.15 m strict, 0.8 m lenient) is snapped under the gripper and held by a fixed
  constraint (and carried kinematically); place releases it over the target and sets it down
  on the surface below.

Nothing here reads a clock: callers pass the start time and get stamped states back.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
import pybullet as p

from owmm_logs.geometry import invert, make_transform, matrix_to_quat, rpy_to_quat

from .occupancy import OccupancyGrid, segment_crosses
from .robot import (ARM_JOINTS, EE_LINK, MAX_ANGULAR_VELOCITY, MAX_LINEAR_VELOCITY, ROBOT_RADIUS,
                    TORSO_JOINT, TUCKED_ARM, FetchRobot, JointState, wrap_angle)

DEFAULT_TICK_HZ = 20.0
STRICT_GRASP_RADIUS = 0.15
LENIENT_GRASP_RADIUS = 0.8
#: Base acceleration limits used by the follower.
MAX_LINEAR_ACCEL = 1.0       # m/s²
MAX_ANGULAR_ACCEL = 2.5      # rad/s²
#: Reach of the arm from the shoulder-lift axis to the gripper_link origin (sum of link lengths).
ARM_REACH = 0.219 + 0.133 + 0.197 + 0.1245 + 0.1385 + 0.16645
ARM_CHAIN = (TORSO_JOINT,) + ARM_JOINTS
#: IK seed / null-space rest pose: arm forward, elbow and wrist bent (gripper down-forward).
READY_ARM = {"shoulder_pan_joint": 0.0, "shoulder_lift_joint": -0.4, "upperarm_roll_joint": 0.0,
             "elbow_flex_joint": 1.6, "forearm_roll_joint": 0.0, "wrist_flex_joint": 1.3,
             "wrist_roll_joint": 0.0}
#: Arm pose while carrying an object: folded at the robot's left, gripper down, out of the
#: head camera's view.
#: How near a floor waypoint the base must stop.
FLOOR_GOAL_TOLERANCE_M = 0.35
#: Agent steps of a staged pick or place (the paper keeps the first three frames of each).
MANIP_STAGES = 3
#: The first stage's arm pose: unfolded low at the robot's side, clear of the head camera's view
#: of what lies ahead.
UNFOLD_ARM = {"shoulder_pan_joint": -1.2, "shoulder_lift_joint": 0.4, "upperarm_roll_joint": 0.0,
              "elbow_flex_joint": 1.6, "forearm_roll_joint": 0.0, "wrist_flex_joint": 1.2,
              "wrist_roll_joint": 0.0}
CARRY_ARM = {"shoulder_pan_joint": 1.5, "shoulder_lift_joint": -1.0, "upperarm_roll_joint": 0.0,
             "elbow_flex_joint": 2.25, "forearm_roll_joint": 0.0, "wrist_flex_joint": 0.3,
             "wrist_roll_joint": 0.0}


def tick_ns(tick_hz: float) -> int:
    return int(round(1e9 / float(tick_hz)))


# ================================================================== base planning
@dataclass(frozen=True)
class BasePlan:
    """A planned base motion. `path` is (N, 2) map waypoints from the start to the goal."""
    ok: bool
    reason: str = ""
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    goal: tuple[float, float, float] | None = None          # x, y, yaw
    target: tuple[float, float, float] | None = None        # the point the goal faces
    length: float = 0.0
    within_reach: bool = False                              # goal within the requested band

    def poses(self) -> np.ndarray:
        """(N, 3) x, y, yaw along the path (yaw of each segment; the goal yaw at the end)."""
        if len(self.path) == 0:
            return np.zeros((0, 3))
        yaw = np.zeros(len(self.path))
        d = np.diff(self.path, axis=0)
        if len(d):
            yaw[:-1] = np.arctan2(d[:, 1], d[:, 0])
        yaw[-1] = self.goal[2] if self.goal else (yaw[-2] if len(yaw) > 1 else 0.0)
        return np.column_stack([self.path, yaw])


_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


class BasePlanner:
    """A* over an occupancy grid for a disc robot of `radius`."""

    def __init__(self, grid: OccupancyGrid, radius: float = ROBOT_RADIUS, clearance_weight: float = 1.0,
                 clearance_band: float = 0.35) -> None:
        self.grid = grid
        self.radius = float(radius)
        self.free = grid.inflated_free(self.radius)
        clear = grid.clearance()
        extra = np.clip((clear - self.radius) / clearance_band, 0.0, 1.0)
        self._penalty = (1.0 + clearance_weight * (1.0 - extra)).reshape(-1).tolist()
        self._free_flat = self.free.reshape(-1).tolist()
        _, self._labels = cv2.connectedComponents(self.free.astype(np.uint8), connectivity=8)

    # ---- cells ----------------------------------------------------------------------------
    def nearest_free_cell(self, x: float, y: float, max_dist: float = 0.6) -> tuple[int, int] | None:
        r, c = self.grid.world_to_cell(x, y)
        if self.grid.inside(r, c) and self.free[r, c]:
            return (r, c)
        k = int(math.ceil(max_dist / self.grid.resolution))
        r0, r1 = max(r - k, 0), min(r + k + 1, self.grid.rows)
        c0, c1 = max(c - k, 0), min(c + k + 1, self.grid.cols)
        if r0 >= r1 or c0 >= c1:
            return None
        rows, cols = np.nonzero(self.free[r0:r1, c0:c1])
        if rows.size == 0:
            return None
        d = (rows + r0 - r) ** 2 + (cols + c0 - c) ** 2
        i = int(np.argmin(d))
        if d[i] > k * k:
            return None
        return (int(rows[i] + r0), int(cols[i] + c0))

    def reachable_mask(self, x: float, y: float) -> np.ndarray:
        """Free cells in the same connected component as map point (x, y) (all False when
        (x, y) is not near free space)."""
        sc = self.nearest_free_cell(x, y)
        if sc is None:
            return np.zeros_like(self.free)
        return self.free & (self._labels == self._labels[sc])

    # ---- A* -------------------------------------------------------------------------------
    def astar(self, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]] | None:
        rows, cols = self.grid.rows, self.grid.cols
        free, pen = self._free_flat, self._penalty
        s, g = start[0] * cols + start[1], goal[0] * cols + goal[1]
        if not (free[s] and free[g]):
            return None
        gr, gc = goal
        sq2 = math.sqrt(2.0)
        best = {s: 0.0}
        parent = {s: -1}
        heap = [(0.0, s)]
        closed = set()
        while heap:
            _, u = heapq.heappop(heap)
            if u == g:
                break
            if u in closed:
                continue
            closed.add(u)
            ur, uc = divmod(u, cols)
            gu = best[u]
            for dr, dc in _NEIGHBOURS:
                vr, vc = ur + dr, uc + dc
                if vr < 0 or vr >= rows or vc < 0 or vc >= cols:
                    continue
                v = vr * cols + vc
                if not free[v] or v in closed:
                    continue
                if dr and dc and not (free[ur * cols + vc] and free[vr * cols + uc]):
                    continue   # no corner cutting
                step = (sq2 if dr and dc else 1.0) * 0.5 * (pen[u] + pen[v])
                nv = gu + step
                if nv < best.get(v, math.inf):
                    best[v] = nv
                    parent[v] = u
                    ar, ac = abs(vr - gr), abs(vc - gc)
                    h = (ar + ac) + (sq2 - 2.0) * min(ar, ac)
                    heapq.heappush(heap, (nv + h, v))
        if g not in parent:
            return None
        out = []
        u = g
        while u != -1:
            out.append(divmod(u, cols))
            u = parent[u]
        return out[::-1]

    def _shortcut(self, cells: list[tuple[int, int]]) -> np.ndarray:
        """Waypoints (map xy) of a cell path with line-of-sight shortcuts on the free mask."""
        pts = self.grid.cells_to_world(np.asarray(cells))
        if len(pts) <= 2:
            return pts
        # keep the corners of the grid path, then shortcut between them
        d = np.diff(np.asarray(cells), axis=0)
        keep = [0] + [i for i in range(1, len(cells) - 1) if (d[i - 1] != d[i]).any()] + [len(cells) - 1]
        corners = pts[keep]
        blocked = ~self.free
        out = [corners[0]]
        i = 0
        while i < len(corners) - 1:
            j = len(corners) - 1
            while j > i + 1 and segment_crosses(blocked, self.grid, corners[i], corners[j]):
                j -= 1
            out.append(corners[j])
            i = j
        return np.asarray(out)

    # ---- plans ----------------------------------------------------------------------------
    def plan_to_pose(self, start: Sequence[float], goal: Sequence[float]) -> BasePlan:
        """A path from base pose `start` (x, y, yaw) to pose `goal` (x, y, yaw)."""
        sc = self.nearest_free_cell(start[0], start[1])
        if sc is None:
            return BasePlan(False, "the robot's start pose is not in free space")
        gc = self.nearest_free_cell(goal[0], goal[1], max_dist=0.5)
        if gc is None:
            return BasePlan(False, "the goal pose is not in free space", goal=tuple(goal))
        return self._plan_cells(start, sc, gc, float(goal[2]), None, True)

    def _plan_cells(self, start, sc, gc, goal_yaw, target, within) -> BasePlan:
        if self._labels[sc] != self._labels[gc]:
            return BasePlan(False, "the goal is not reachable from the robot's position")
        cells = self.astar(sc, gc)
        if cells is None:
            return BasePlan(False, "no collision-free path to the goal")
        pts = self._shortcut(cells)
        pts = np.vstack([[float(start[0]), float(start[1])], pts]) if len(pts) else pts
        if len(pts) >= 2 and np.hypot(*(pts[1] - pts[0])) < 1e-6:
            pts = pts[1:]
        gx, gy = (float(v) for v in pts[-1])
        length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) if len(pts) > 1 else 0.0
        return BasePlan(True, "", pts, (gx, gy, wrap_angle(goal_yaw)),
                        tuple(float(v) for v in target) if target is not None else None, length, within)

    def plan_to_point(self, start: Sequence[float], target: Sequence[float], d_min: float = 0.45,
                      d_pref: float = 0.7, d_max: float = 0.95) -> BasePlan:
        """A path to a free pose whose distance to `target` (map point; xy used) lies in
        [d_min, d_max] (preferring d_pref), in line of sight of it, facing it. When no pose of
        that band is reachable, the band widens to 2.5 m and `within_reach` is False."""
        sc = self.nearest_free_cell(start[0], start[1])
        if sc is None:
            return BasePlan(False, "the robot's start pose is not in free space")
        tx, ty = float(target[0]), float(target[1])
        rows, cols = np.nonzero(self.reachable_mask(start[0], start[1]))
        if rows.size == 0:
            return BasePlan(False, "no free space around the robot")
        xy = self.grid.cells_to_world(np.stack([rows, cols], 1))
        dist = np.hypot(xy[:, 0] - tx, xy[:, 1] - ty)
        clear = self.grid.clearance()[rows, cols]
        from_start = np.hypot(xy[:, 0] - start[0], xy[:, 1] - start[1])
        walls = self.grid.walls if self.grid.walls is not None else np.zeros_like(self.free)
        for lo, hi, within in ((d_min, d_max, True), (d_min, 1.5, False), (0.0, 2.5, False)):
            band = np.nonzero((dist >= lo) & (dist <= hi))[0]
            if band.size == 0:
                continue
            score = (3.0 * np.abs(dist[band] - d_pref) + 0.15 * from_start[band]
                     + 0.5 * np.clip(0.6 - clear[band], 0.0, None))
            for k in band[np.argsort(score, kind="stable")][:40]:
                cx, cy = xy[k]
                # line of sight to (just short of) the target: no wall in between
                dx, dy = tx - cx, ty - cy
                n = math.hypot(dx, dy)
                end = (tx - dx / n * 0.12, ty - dy / n * 0.12) if n > 0.12 else (cx, cy)
                if segment_crosses(walls, self.grid, (cx, cy), end):
                    continue
                yaw = math.atan2(ty - cy, tx - cx)
                plan = self._plan_cells(start, sc, (int(rows[k]), int(cols[k])), yaw, target, within)
                if plan.ok:
                    return plan
        return BasePlan(False, "no reachable free pose near the target", target=tuple(float(v) for v in target))


    def plan_to_floor_point(self, start: Sequence[float], point: Sequence[float],
                            tolerance: float = FLOOR_GOAL_TOLERANCE_M) -> BasePlan:
        """A path to (within `tolerance` of) a floor point, arriving the way it drives: the goal
        yaw is the heading of the path's last leg (the robot does not turn to face anything)."""
        plan = self.plan_to_point(start, point, 0.0, 0.0, tolerance)
        if not plan.ok or plan.goal is None:
            return plan
        if len(plan.path) >= 2:
            leg = plan.path[-1] - plan.path[-2]
            yaw = math.atan2(float(leg[1]), float(leg[0]))
        else:
            yaw = float(start[2])
        return replace(plan, goal=(plan.goal[0], plan.goal[1], wrap_angle(yaw)), target=None)

# ================================================================== path following
@dataclass(frozen=True)
class BaseState:
    """The base at one tick: stamp (ns), pose and the (v, ω) applied during the tick."""
    t_ns: int
    x: float
    y: float
    yaw: float
    v: float
    w: float
    done: bool = False


def follow_path(robot: FetchRobot, plan: BasePlan, start_ns: int, tick_hz: float = DEFAULT_TICK_HZ,
                max_v: float = MAX_LINEAR_VELOCITY, max_w: float = MAX_ANGULAR_VELOCITY,
                acc_v: float = MAX_LINEAR_ACCEL, acc_w: float = MAX_ANGULAR_ACCEL,
                pos_tol: float = 0.04, yaw_tol: float = 0.03, max_time_s: float = 180.0) -> Iterator[BaseState]:
    """Drive `robot` along `plan` and yield its state every tick (the last one has done=True).

    A unicycle controller: turn in place when the heading error is large, otherwise drive
    with a speed that can still stop at the next sharp corner; finally turn to the goal yaw.
    (v, ω) never exceed `max_v` / `max_w` and change by at most `acc_v` / `acc_w` per second
    (except the final stop)."""
    if not plan.ok or len(plan.path) == 0:
        return
    max_v, max_w = min(max_v, MAX_LINEAR_VELOCITY), min(max_w, MAX_ANGULAR_VELOCITY)
    dt_ns = tick_ns(tick_hz)
    dt = dt_ns / 1e9
    pts = np.asarray(plan.path, dtype=float)
    goal_yaw = plan.goal[2] if plan.goal else 0.0
    # corners where the robot must (nearly) stop
    stops = [len(pts) - 1]
    for i in range(1, len(pts) - 1):
        a, b = pts[i] - pts[i - 1], pts[i + 1] - pts[i]
        turn = abs(wrap_angle(math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])))
        if turn > 0.6:
            stops.append(i)
    stops.sort()
    i = 1 if len(pts) > 1 else 0
    v = w = 0.0
    t = int(start_ns)
    max_ticks = int(max_time_s * tick_hz)

    def step(v_des, w_des):
        nonlocal v, w, t
        v = v + float(np.clip(v_des - v, -acc_v * dt, acc_v * dt))
        w = w + float(np.clip(w_des - w, -acc_w * dt, acc_w * dt))
        v, w = float(np.clip(v, -max_v, max_v)), float(np.clip(w, -max_w, max_w))
        v, w = robot.apply_base_velocity(v, w, dt)
        t += dt_ns
        b = robot.base_pose
        return BaseState(t, b.x, b.y, b.yaw, v, w)

    def w_for(err):
        lim = math.sqrt(2.0 * acc_w * abs(err)) * 0.9
        return float(np.clip(2.5 * err, -min(max_w, lim), min(max_w, lim)))

    ticks = 0
    # ---- drive the waypoints ----
    while i < len(pts) and ticks < max_ticks:
        b = robot.base_pose
        dx, dy = pts[i, 0] - b.x, pts[i, 1] - b.y
        d = math.hypot(dx, dy)
        last = i == len(pts) - 1
        if d < (pos_tol if last or i in stops else 0.2):
            i += 1
            continue
        err = wrap_angle(math.atan2(dy, dx) - b.yaw)
        nxt = next(s for s in stops if s >= i)
        d_stop = d + float(np.sum(np.hypot(*np.diff(pts[i:nxt + 1], axis=0).T))) if nxt > i else d
        if abs(err) > 0.5:
            v_des = 0.0
        else:
            v_des = min(max_v, math.sqrt(2.0 * acc_v * max(d_stop - 0.5 * pos_tol, 0.0)) * 0.9,
                        1.5 * d_stop) * math.cos(err)
        yield step(v_des, w_for(err))
        ticks += 1
    # ---- brake, then turn to the goal yaw ----
    while abs(v) > 1e-6 and ticks < max_ticks:
        yield step(0.0, 0.0)
        ticks += 1
    while ticks < max_ticks:
        err = wrap_angle(goal_yaw - robot.base_pose.yaw)
        if abs(err) < yaw_tol and abs(w) < 0.3:
            break
        yield step(0.0, w_for(err))
        ticks += 1
    robot.stop_base()
    t += dt_ns
    b = robot.base_pose
    yield BaseState(t, b.x, b.y, b.yaw, 0.0, 0.0, True)


# ================================================================== arm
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


def reach_check(robot: FetchRobot, target: Sequence[float]) -> tuple[bool, float]:
    """Whether `target` can be within the arm's reach for some torso height, and the best
    distance from the shoulder-lift axis (bounded below by the pan offset)."""
    base = robot.base_pose.matrix()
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


def solve_ik(robot: FetchRobot, target: Sequence[float], orientation: str | None = "down",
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
    def concat(parts: Sequence["ArmTrajectory"]) -> "ArmTrajectory":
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


# ================================================================== grasp / place
def nearest_object(robot: FetchRobot, scene, point: Sequence[float], exclude: Sequence[int] = ()) -> tuple[int, float]:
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

    def __init__(self, robot: FetchRobot, scene, tick_hz: float = DEFAULT_TICK_HZ) -> None:
        self.robot = robot
        self.scene = scene
        self.tick_hz = float(tick_hz)
        self.held: int = -1
        self._constraint: int | None = None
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
    # reach high above the target, then just above it, then grasp (or release) and stow. The
    # target is the one of the first stage: later answers continue the skill (their boxes,
    # seen past the reaching arm, would back-project onto the arm).
    @property
    def in_progress(self) -> str | None:
        """"pick" or "place" while a staged manipulation has begun and not ended."""
        return self._staged if self._stage > 0 else None

    @property
    def stage(self) -> int:
        """How many stages of the current manipulation are done (0: none in progress)."""
        return self._stage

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
        position): first high above it, then just above it."""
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

    def _stage_target(self, target: Sequence[float]) -> np.ndarray:
        """The first stage's target, kept for the later ones."""
        if self._stage == 0:
            self._target = np.asarray(target, float)[:3].copy()
        return self._target

    def pick_stage(self, target: Sequence[float], start_ns: int, radius: float = STRICT_GRASP_RADIUS,
                   approach_height: float = 0.12) -> ManipulationResult:
        """The next stage of a staged pick of `target` (see `pick` for the last stage)."""
        self._restart_if("pick")
        if self.held >= 0:
            return ManipulationResult(False, "pick", "already holding an object", self.held,
                                      self.scene.bodies[self.held].name, start_ns=start_ns, end_ns=start_ns)
        target = self._stage_target(target)
        if self._stage >= MANIP_STAGES - 1:
            res = self.pick(target, start_ns, radius, approach_height, from_stage=True)
            self._stage, self._staged = 0, None
            return replace(res, stage=MANIP_STAGES)
        target = np.asarray(target, float)[:3]
        goals, reason = self._aim(target + (0, 0, 0.02), approach_height)
        if not goals:
            stowed = self.stow(start_ns)
            return _failed("pick", reason, start_ns, stowed)
        traj, states = self._run(goals, start_ns)
        self._stage, self._staged = self._stage + 1, "pick"
        end = states[-1][0] if states else start_ns
        return ManipulationResult(True, "pick", "", ee_position=self._ee(), start_ns=start_ns, end_ns=end,
                                  trajectory=traj, states=states, stage=self._stage, complete=False)

    def place_stage(self, target: Sequence[float], start_ns: int, release_height: float = 0.04,
                    approach_height: float = 0.12, settle_steps: int = 0) -> ManipulationResult:
        """The next stage of a staged place onto `target` (see `place` for the last stage)."""
        self._restart_if("place")
        if self.held < 0:
            return ManipulationResult(False, "place", "not holding an object", start_ns=start_ns, end_ns=start_ns)
        target = self._stage_target(target)
        if self._stage >= MANIP_STAGES - 1:
            res = self.place(target, start_ns, release_height, approach_height, settle_steps, from_stage=True)
            self._stage, self._staged = 0, None
            return replace(res, stage=MANIP_STAGES)
        target = np.asarray(target, float)[:3]
        goals, reason = self._aim(self._release_goal(target, release_height), approach_height)
        if not goals:
            stowed = self.stow(start_ns)
            return _failed("place", reason, start_ns, stowed, self.held, self.scene.bodies[self.held].name)
        traj, states = self._run(goals, start_ns)
        self._stage, self._staged = self._stage + 1, "place"
        end = states[-1][0] if states else start_ns
        return ManipulationResult(True, "place", "", self.held, self.scene.bodies[self.held].name,
                                  ee_position=self._ee(), start_ns=start_ns, end_ns=end, trajectory=traj,
                                  states=states, stage=self._stage, complete=False)

    # ---- pick -----------------------------------------------------------------------------
    def pick(self, target: Sequence[float], start_ns: int, radius: float = STRICT_GRASP_RADIUS,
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
                                  tuple(float(v) for v in ee),
                                  tuple(float(v) for v in self.scene.position(oid)) if ok else None,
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
        self.held, self._constraint = oid, cid

    # ---- place ----------------------------------------------------------------------------
    def _release_goal(self, target: np.ndarray, release_height: float) -> np.ndarray:
        """Where the gripper goes so that the held object hangs `release_height` above `target`."""
        lo, _ = self.scene.aabb(self.held)
        below = max(float(self._ee()[2] - lo[2]), 0.0)      # how far the object hangs below the gripper
        return target + (0, 0, release_height + below)

    def place(self, target: Sequence[float], start_ns: int, release_height: float = 0.04,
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
                                  float(np.linalg.norm(pos[:2] - target[:2])), tuple(float(v) for v in self._ee()),
                                  tuple(float(v) for v in pos), rid, info.name if info else "",
                                  start_ns=start_ns, end_ns=end, trajectory=ArmTrajectory.concat([traj1, traj2]),
                                  states=states1 + states2)

    def _release(self, settle_steps: int = 0) -> int:
        from .scenes import set_down
        robot, c = self.robot, self.robot.client
        oid = self.held
        for cid in robot.detach(oid):
            p.removeConstraint(cid, physicsClientId=c)
        self.held, self._constraint = -1, None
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
