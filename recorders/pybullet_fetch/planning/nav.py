"""Base navigation: A* on the occupancy grid inflated by the robot radius (8-connected, with a
clearance cost that keeps the path off the walls), a line-of-sight shortcut pass, and goal
choosers that pick a free pose within reach of a target point, facing it (or a floor point,
arriving the way the robot drives).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from ..occupancy import OccupancyGrid, segment_crosses
from ..robot import ROBOT_RADIUS, wrap_angle
from ..vectors import Point, as_xyz

#: How near a floor waypoint the base must stop.
FLOOR_GOAL_TOLERANCE_M = 0.35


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
        """The cheapest 8-connected cell path from `start` to `goal` over the free mask (no
        corner cutting; a step costs its length times the mean clearance penalty of its two
        cells), or None. The search stays one loop on purpose: it is the planner's hot path,
        and its neighbour expansion works on local names that a helper call per cell would
        slow down."""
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
        return _trace_back(parent, g, cols)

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
            return BasePlan(False, "the goal pose is not in free space", goal=as_xyz(goal))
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
                        as_xyz(target) if target is not None else None, length, within)

    def plan_to_point(self, start: Sequence[float], target: Point, d_min: float = 0.45,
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
        return BasePlan(False, "no reachable free pose near the target", target=as_xyz(target))

    def plan_to_floor_point(self, start: Sequence[float], point: Point,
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


def _trace_back(parent: dict[int, int], goal: int, cols: int) -> list[tuple[int, int]] | None:
    """The (row, col) cells from the search's start to flat cell `goal`, following `parent`
    links back (the start's parent is -1); None when the search never reached `goal`."""
    if goal not in parent:
        return None
    out = []
    u = goal
    while u != -1:
        out.append(divmod(u, cols))
        u = parent[u]
    return out[::-1]
