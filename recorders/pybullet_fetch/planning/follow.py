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

from ..robot import (
    MAX_ANGULAR_VELOCITY,
    MAX_LINEAR_VELOCITY,
    BasePose,
    FetchRobot,
    integrate_unicycle,
    wrap_angle,
)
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
    pts = np.asarray(plan.path, dtype=float)
    goal_yaw = plan.goal[2] if plan.goal else 0.0
    follower = _Follower(robot, tick_ns(tick_hz), max_v, max_w, acc_v, acc_w, int(start_ns),
                         int(max_time_s * tick_hz))
    yield from follower.drive_waypoints(pts, _corner_stops(pts), pos_tol)
    yield from follower.brake()
    yield from follower.turn_to(goal_yaw, yaw_tol)
    yield follower.stop()


def _corner_stops(pts: np.ndarray) -> list[int]:
    """The waypoints where the robot must (nearly) stop: corners sharper than 0.6 rad, and
    the last one; ascending."""
    stops = [len(pts) - 1]
    for i in range(1, len(pts) - 1):
        a, b = pts[i] - pts[i - 1], pts[i + 1] - pts[i]
        turn = abs(wrap_angle(math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])))
        if turn > 0.6:
            stops.append(i)
    stops.sort()
    return stops


class _Follower:
    """The controller driving one plan: the (v, ω) it applies, the clock and the ticks left."""

    def __init__(self, robot: FetchRobot | GhostBase, dt_ns: int, max_v: float, max_w: float,
                 acc_v: float, acc_w: float, start_ns: int, max_ticks: int) -> None:
        self.robot = robot
        self.dt_ns, self.dt = dt_ns, dt_ns / 1e9
        self.max_v, self.max_w, self.acc_v, self.acc_w = max_v, max_w, acc_v, acc_w
        self.v = self.w = 0.0
        self.t = start_ns
        self.ticks, self.max_ticks = 0, max_ticks

    def _in_time(self) -> bool:
        return self.ticks < self.max_ticks

    def _step(self, v_des: float, w_des: float) -> BaseState:
        """One tick towards (v_des, ω_des), within the acceleration and speed limits."""
        dt = self.dt
        v = self.v + float(np.clip(v_des - self.v, -self.acc_v * dt, self.acc_v * dt))
        w = self.w + float(np.clip(w_des - self.w, -self.acc_w * dt, self.acc_w * dt))
        v, w = float(np.clip(v, -self.max_v, self.max_v)), float(np.clip(w, -self.max_w, self.max_w))
        self.v, self.w = self.robot.apply_base_velocity(v, w, dt)
        self.t += self.dt_ns
        self.ticks += 1
        b = self.robot.base_pose
        return BaseState(self.t, b.x, b.y, b.yaw, self.v, self.w)

    def _w_for(self, err: float) -> float:
        """The turn rate for heading error `err`: one that can still stop at zero error."""
        lim = math.sqrt(2.0 * self.acc_w * abs(err)) * 0.9
        return float(np.clip(2.5 * err, -min(self.max_w, lim), min(self.max_w, lim)))

    def _v_for(self, pts: np.ndarray, stops: list[int], i: int, d: float, err: float, pos_tol: float) -> float:
        """The speed towards waypoint `i` (`d` away, heading error `err`): zero while turning
        in place, else one that can still stop at the next stop."""
        if abs(err) > 0.5:
            return 0.0
        nxt = next(s for s in stops if s >= i)
        d_stop = d + float(np.sum(np.hypot(*np.diff(pts[i:nxt + 1], axis=0).T))) if nxt > i else d
        return min(self.max_v, math.sqrt(2.0 * self.acc_v * max(d_stop - 0.5 * pos_tol, 0.0)) * 0.9,
                   1.5 * d_stop) * math.cos(err)

    def drive_waypoints(self, pts: np.ndarray, stops: list[int], pos_tol: float) -> Iterator[BaseState]:
        """Drive through the waypoints (passing within 0.2 m, reaching stops within `pos_tol`)."""
        i = 1 if len(pts) > 1 else 0
        while i < len(pts) and self._in_time():
            b = self.robot.base_pose
            dx, dy = pts[i, 0] - b.x, pts[i, 1] - b.y
            d = math.hypot(dx, dy)
            last = i == len(pts) - 1
            if d < (pos_tol if last or i in stops else 0.2):
                i += 1
                continue
            err = wrap_angle(math.atan2(dy, dx) - b.yaw)
            yield self._step(self._v_for(pts, stops, i, d, err, pos_tol), self._w_for(err))

    def brake(self) -> Iterator[BaseState]:
        while abs(self.v) > 1e-6 and self._in_time():
            yield self._step(0.0, 0.0)

    def turn_to(self, goal_yaw: float, yaw_tol: float) -> Iterator[BaseState]:
        """Turn in place to `goal_yaw` (within `yaw_tol`, turning slower than 0.3 rad/s)."""
        while self._in_time():
            err = wrap_angle(goal_yaw - self.robot.base_pose.yaw)
            if abs(err) < yaw_tol and abs(self.w) < 0.3:
                break
            yield self._step(0.0, self._w_for(err))

    def stop(self) -> BaseState:
        """The final stop: the base halts, one tick later (the done state)."""
        self.robot.stop_base()
        self.t += self.dt_ns
        b = self.robot.base_pose
        return BaseState(self.t, b.x, b.y, b.yaw, 0.0, 0.0, True)
