"""Path following: the planned base path driven at a fixed tick by a differential-drive
controller whose (v, ω) stay within Fetch's limits (1.0 m/s, 1.7 rad/s) and acceleration
limits, yielding the base state every tick.

Nothing here reads a clock: callers pass the start time and get stamped states back.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..robot import MAX_ANGULAR_VELOCITY, MAX_LINEAR_VELOCITY, BasePose, FetchRobot, integrate_unicycle, wrap_angle
from .nav import BasePlan
from .ticks import DEFAULT_TICK_HZ, tick_ns

#: Base acceleration limits used by the follower.
MAX_LINEAR_ACCEL = 1.0       # m/s²
MAX_ANGULAR_ACCEL = 2.5      # rad/s²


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


class GhostBase:
    """A base that only integrates: what `follow_path` needs of a robot, to dry-run a plan
    (the expert's look-ahead) without moving anything in the simulation. Its poses are the
    ones the robot reaches driving the same (v, ω) from the same start (`integrate_unicycle`)."""

    def __init__(self, x: float, y: float, yaw: float) -> None:
        self.base_pose = BasePose(float(x), float(y), wrap_angle(float(yaw)))

    def apply_base_velocity(self, v: float, w: float, dt: float) -> tuple[float, float]:
        v, w = FetchRobot.clamp_velocity(v, w)
        x, y, yaw = integrate_unicycle(self.base_pose, v, w, dt)
        self.base_pose = BasePose(float(x), float(y), wrap_angle(float(yaw)))
        return v, w

    def stop_base(self) -> None:
        pass


def follow_path(robot: FetchRobot | GhostBase, plan: BasePlan, start_ns: int, tick_hz: float = DEFAULT_TICK_HZ,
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
