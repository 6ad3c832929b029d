"""The privileged expert policy: what an expert does at each step, from the simulator's state.

It follows the paper's phases — search the source frame → navigate → pick → search the
goal frame → navigate → place — and answers each step as ground truth (`GroundTruth`):
the action, its box (0–1000, xyxy, on the current view) or frame index, the 3D point the
box marks, and templated reasoning and summarization.

As in the paper's data, an approach is a series of bounded hops: each navigation step marks
the next waypoint of the planned base path on the navigable floor (at most `max_hop_m`
ahead, its length drawn per step, visible in the current view; 20×20 px at 512², as the
authors' labels). The last hop ends where the robot can reach the target; the robot arrives
facing the way it drove, and pick / place are asked from there, so the target lies wherever
it falls in the view. A pick or place spans `MANIP_STAGES` steps (the arm unfolds, reaches
above the target, then grasps or releases): each is labelled with the object's segmentation box, or with a box
around the place point — a reachable point of the goal's top drawn once per place. The same
answers serve as the `oracle` model's replies and as the ground truth logged with every
step, whatever model drives the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from owmm_logs.agent.backproject import back_project, box_from_pixels, project
from owmm_logs.agent.types import GroundTruth
from owmm_logs.geometry import invert, planar_pose

from ..hops import MAX_HOP_M, MIN_HOP_M
from .occupancy import segment_crosses
from .planning import MANIP_STAGES, reach_check
from .scenes import SPLIT_SALT
from .sim import Sim

SEARCH_SOURCE, NAV_SOURCE, PICK = "search_source", "nav_source", "pick"
SEARCH_GOAL, NAV_GOAL, PLACE = "search_goal", "nav_goal", "place"

WAYPOINT_PX_AT_512 = 20      # the authors' nav labels: a 20×20 px box at 512²
ONWARD_IN_VIEW_RAD = 0.6     # where the robot stops, the way on should lie this near ahead
STAND_BAND_M = (0.45, 0.9)   # base-to-target distance of a last hop's stand point
MAX_STAND_CHECKS = 80        # stand points examined per step at most
MAX_STAND_RENDERS = 3        # look-ahead renders per step at most
MANIP_REACH_M = 1.0          # base-to-target distance at which pick / place is attempted
EXPERT_SALT = 0x0EC1E
MIN_VISIBLE_PX = 30          # mask pixels for "visible in the current view", at 512²
OCCLUSION_TOL_M = 0.15       # a projected point counts as seen if the depth there is no nearer


@dataclass
class ExpertState:
    """What the expert remembers between steps: which phases' searches were done."""
    searched: set[str] = field(default_factory=set)
    history: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class View:
    """The current head-camera view, as the expert sees it (privileged: segmentation)."""
    depth: np.ndarray
    seg: np.ndarray
    camera_pose: np.ndarray


class Expert:
    """The expert of one episode in `sim`: `decide` states a step's ground truth from the current
    view, `searched` and `remember` note what was done."""

    def __init__(self, sim: Sim, max_hop_m: float = MAX_HOP_M) -> None:
        if not max_hop_m >= MIN_HOP_M:
            raise ValueError(f"the longest hop must be ≥ {MIN_HOP_M} m, not {max_hop_m}")
        self.sim = sim
        self.max_hop_m = float(max_hop_m)
        self.state = ExpertState()
        # Hop lengths and place points are drawn from the episode's own stream.
        self.rng = np.random.default_rng(np.random.SeedSequence([EXPERT_SALT, SPLIT_SALT[sim.split], sim.seed]))
        self.place_point: np.ndarray | None = None
        # the label of the staged pick / place under way: (its kind, box, point)
        self.last_manipulation: tuple[str, tuple[float, ...], np.ndarray | None] | None = None
        pm = sim.premap()
        self.source_frame = pm.source_index
        self.goal_frame = pm.goal_index
        ep = sim.scene.episode
        self.object_id = ep.target_object_id
        self.goal_id = ep.goal_receptacle_id
        self.names = {"object": ep.object_name, "source": ep.source_name, "goal": ep.goal_name}

    # --- the phase ----------------------------------------------------------
    def phase(self, view: View) -> str:
        holding = self.sim.held_object == self.object_id
        staged = self.sim.manipulator.in_progress
        if not holding:
            if SEARCH_SOURCE not in self.state.searched:
                return SEARCH_SOURCE
            if staged == "pick":
                return PICK
            obj = self.sim.object_position()
            if self._visible(view, self.object_id) and self._in_reach(obj):
                return PICK
            return NAV_SOURCE
        if SEARCH_GOAL not in self.state.searched:
            return SEARCH_GOAL
        if staged == "place":
            return PLACE
        if self._visible(view, self.goal_id) and self._in_reach(self._goal_point_near_base()):
            return PLACE
        return NAV_GOAL

    def searched(self, phase: str) -> None:
        """The robot now stands where the phase's scene frame was taken."""
        self.state.searched.add(phase)

    # --- the decision -------------------------------------------------------
    def decide(self, view: View) -> GroundTruth:
        phase = self.phase(view)
        obj, src, goal = self.names["object"], self.names["source"], self.names["goal"]
        if phase in (SEARCH_SOURCE, SEARCH_GOAL):
            frame = self.source_frame if phase == SEARCH_SOURCE else self.goal_frame
            where = src if phase == SEARCH_SOURCE else goal
            what = obj if phase == SEARCH_SOURCE else f"the {goal}"
            return self._gt("search_scene_frame", phase, frame=frame,
                            reasoning=f"I cannot see {what} in the current view. Image-{frame} shows "
                                      f"the {where}, so the robot should go to that frame.",
                            summary=f"The robot searched for the {where} and chose Image-{frame}.")
        staged = self.sim.manipulator.in_progress
        if staged is None:
            self.last_manipulation, self.place_point = None, None
        if phase in (PICK, PLACE):
            box, point = (self._object_box(view) if phase == PICK else self._surface_box(view))
            last = self.last_manipulation
            if box is None and last is not None and last[0] == staged == phase:
                _, box, point = last                  # the reaching arm moved the view: go on
            if box is not None:
                self.last_manipulation = (phase, box, point)
                return self._manipulation(phase, box, point)
            phase = NAV_SOURCE if phase == PICK else NAV_GOAL   # not in view well enough: move
        target_id = self.object_id if phase == NAV_SOURCE else self.goal_id
        target = self.sim.object_position() if phase == NAV_SOURCE else self._goal_point_near_base()
        where = src if phase == NAV_SOURCE else goal
        box, point = self._waypoint(view, target_id, target)
        if box is None:
            # Nothing of the way is in view: search the phase's frame again.
            frame = self.source_frame if phase == NAV_SOURCE else self.goal_frame
            return self._gt("search_scene_frame", SEARCH_SOURCE if phase == NAV_SOURCE else SEARCH_GOAL,
                            frame=frame, reasoning=f"The way to the {where} is not in view; Image-{frame} shows it.",
                            summary=f"The robot lost sight of the {where} and chose Image-{frame} again.")
        return self._gt("nav_to_point", phase, box=box, point=point,
                        reasoning=f"The {where} is in view but out of reach. The robot should move "
                                  f"along the free floor towards it.",
                        summary=f"The robot moved towards the {where}.")

    def _manipulation(self, phase: str, box: tuple[float, ...], point: np.ndarray | None) -> GroundTruth:
        obj, src, goal = self.names["object"], self.names["source"], self.names["goal"]
        stage = self.sim.manipulator.stage + 1          # the stage this step will do
        last = stage >= MANIP_STAGES
        if phase == PICK:
            text = (f"The {obj} is on the {src} within reach, so the robot should pick it up." if stage == 1 else
                    f"The arm is reaching for the {obj}; the robot should go on picking it up.")
            summary = (f"The robot picked up the {obj} from the {src}." if last else
                       f"The robot reached towards the {obj} on the {src}.")
            return self._gt("pick", phase, box=box, point=point, reasoning=text, summary=summary)
        text = (f"The robot holds the {obj} and the {goal} is within reach, so it should place it there."
                if stage == 1 else f"The arm is over the {goal}; the robot should go on placing the {obj}.")
        summary = (f"The robot placed the {obj} on the {goal}." if last else
                   f"The robot moved the {obj} over the {goal}.")
        return self._gt("place", phase, box=box, point=point, reasoning=text, summary=summary)

    def _gt(self, action: str, phase: str, *, box=None, frame=None, point=None, reasoning: str = "",
            summary: str = "") -> GroundTruth:
        # The summarization carries the robot's history forward, as the authors' labels do:
        # the last two things it did, then this step.
        summarization = " ".join(self.state.history[-2:] + [summary])
        pt = None if point is None else tuple(round(float(v), 6) for v in point)
        return GroundTruth(action, box=box, frame=frame, point=pt,
                           extra={"phase": phase, "reasoning": reasoning, "summarization": summarization,
                                  "step_summary": summary})

    def remember(self, gt: GroundTruth) -> None:
        """The step `gt` describes was executed: its summary joins the history."""
        self.state.history.append(str(gt.extra.get("step_summary", "")))

    # --- perception (privileged) ----------------------------------------------
    def _min_px(self) -> int:
        w, h = self._size()
        return max(4, round(MIN_VISIBLE_PX * w * h / 512 ** 2))

    def _visible(self, view: View, body_id: int) -> bool:
        return int(np.count_nonzero(view.seg == body_id)) >= self._min_px()

    def _goal_point_near_base(self, inset: float = 0.1) -> np.ndarray:
        """The point of the goal's top surface nearest the base (inset from its edges): a
        large receptacle (a bed) is in reach when its near edge is, not its centre."""
        x, y, _ = self.sim.base_pose()
        return self._goal_point_near((x, y), inset)

    def _goal_point_near(self, xy: tuple[float, float] | np.ndarray, inset: float = 0.1) -> np.ndarray:
        """The point of the goal's top surface nearest map point `xy`, inset from its edges."""
        return self._goal_points_near(np.asarray(xy, float).reshape(1, 2), inset)[0]

    def _goal_points_near(self, xy: np.ndarray, inset: float = 0.1) -> np.ndarray:
        """`_goal_point_near` of each row of `xy` (N × 2) at once: N × 3."""
        surf = self.sim.scene.surfaces[self.goal_id]
        cx, cy = surf.center[0], surf.center[1]
        px = np.clip(xy[:, 0], min(surf.xmin + inset, cx), max(surf.xmax - inset, cx))
        py = np.clip(xy[:, 1], min(surf.ymin + inset, cy), max(surf.ymax - inset, cy))
        return np.column_stack([px, py, np.full(len(xy), surf.z)])

    def _in_reach(self, point: np.ndarray) -> bool:
        """Close enough to try: the base within `MANIP_REACH_M` and the arm able to reach."""
        return (self.sim.base_distance_to(point) <= MANIP_REACH_M
                and reach_check(self.sim.robot, np.asarray(point, float) + (0.0, 0.0, 0.05))[0])

    def _size(self) -> tuple[int, int]:
        k = self.sim.intrinsics
        return k.width, k.height

    def _seen(self, view: View, point: np.ndarray, margin_px: float = 4.0) -> tuple[float, float] | None:
        """Pixel of a map point if it is inside the image and not hidden behind something."""
        k = self.sim.intrinsics
        uvz = project(point, k, view.camera_pose)
        if uvz is None:
            return None
        u, v, z = uvz
        if not (margin_px <= u < k.width - margin_px and margin_px <= v < k.height - margin_px):
            return None
        d = float(view.depth[int(v), int(u)])
        if d <= 0 or d < z - OCCLUSION_TOL_M:
            return None
        return u, v

    def _nearest_pixel(self, view: View, body_id: int, target: np.ndarray) -> tuple[float, float]:
        """The pixel of `body_id`'s mask nearest the projection of `target` (or its centroid)."""
        ys, xs = np.nonzero(view.seg == body_id)
        uvz = project(target, self.sim.intrinsics, view.camera_pose, require_in_image=False)
        if uvz is None:
            u0, v0 = float(xs.mean()), float(ys.mean())
        else:
            u0, v0 = uvz[0], uvz[1]
        i = int(np.argmin((xs - u0) ** 2 + (ys - v0) ** 2))
        return float(xs[i]) + 0.5, float(ys[i]) + 0.5

    def _object_box(self, view: View) -> tuple[tuple[float, ...] | None, np.ndarray | None]:
        """The object's segmentation box; while the arm reaches and hides it, a box around
        where it projects."""
        ys, xs = np.nonzero(view.seg == self.object_id)
        point = self.sim.object_position()
        if len(xs) >= self._min_px():
            return box_from_pixels(np.stack([xs, ys], axis=1).astype(float), self._size(), pad_px=1.0), point
        if self.sim.manipulator.in_progress == "pick":
            uvz = project(point, self.sim.intrinsics, view.camera_pose)
            if uvz is not None:
                return self._square(uvz[:2], WAYPOINT_PX_AT_512), point
        return None, None

    def _surface_box(self, view: View) -> tuple[tuple[float, ...] | None, np.ndarray | None]:
        """A box around the place point: a visible, reachable point of the goal's top drawn
        when the place begins and kept through its stages."""
        if self.place_point is None:                  # `decide` clears it between manipulations
            self.place_point = self._draw_place_point(view)
        if self.place_point is None:
            return None, None
        uvz = project(self.place_point, self.sim.intrinsics, view.camera_pose)
        uv = self._seen(view, self.place_point) or (uvz[:2] if uvz is not None else None)
        if uv is None:
            return None, None
        return self._square(uv, 30), self.place_point

    def _draw_place_point(self, view: View, inset: float = 0.12, spacing: float = 0.08) -> np.ndarray | None:
        surf = self.sim.scene.surfaces[self.goal_id]
        xs = np.arange(surf.xmin + inset, surf.xmax - inset + 1e-9, spacing) if surf.xmax - surf.xmin > 2 * inset \
            else np.array([surf.center[0]])
        ys = np.arange(surf.ymin + inset, surf.ymax - inset + 1e-9, spacing) if surf.ymax - surf.ymin > 2 * inset \
            else np.array([surf.center[1]])
        candidates = [np.array([x, y, surf.z]) for x in xs for y in ys]
        good = [c for c in candidates if self._in_reach(c) and self._seen(view, c) is not None]
        if good:
            return good[int(self.rng.integers(len(good)))]
        # The top is hidden (behind an armrest, a headboard): the visible part of the
        # receptacle nearest the reachable edge; the object is released onto what lies below.
        if not self._visible(view, self.goal_id):
            return None
        near = self._goal_point_near_base(inset=inset)
        box = self._square(self._nearest_pixel(view, self.goal_id, near), 30)
        if box is None:
            return None
        hit = back_project(box, view.depth, self.sim.intrinsics, view.camera_pose)
        return np.asarray(hit.point) if hit.valid and hit.point is not None else None

    def _square(self, uv: tuple[float, float], px_at_512: float) -> tuple[float, ...] | None:
        w, h = self._size()
        half = px_at_512 * w / 512 / 2
        u, v = uv
        pts = np.array([[u - half, v - half], [u + half, v + half]])
        pts[:, 0] = np.clip(pts[:, 0], 0, w)
        pts[:, 1] = np.clip(pts[:, 1], 0, h)
        return box_from_pixels(pts, (w, h))

    def _waypoint(self, view: View, target_id: int, target: np.ndarray) -> tuple[tuple[float, ...] | None, np.ndarray | None]:
        """The next hop: a floor point of the planned path, at most a drawn hop length ahead
        and visible in the current view; the path's end (where the robot can reach the
        target) once it lies within the hop. The robot arrives facing the way it drove, so a
        point is preferred from which the way on (or, at the end, the target) lies ahead."""
        hop = float(self.rng.uniform(MIN_HOP_M, self.max_hop_m))
        last = self._last_hop(view, target_id, hop)
        if last is not None:
            return last
        here_d = float(np.hypot(*(np.asarray(self.sim.base_pose()[:2]) - np.asarray(target[:2]))))
        if here_d < STAND_BAND_M[1] + 0.5:
            # Close, but no stand point in reach sees the target: step to where it is seen.
            near = self._last_hop(view, target_id, hop, band=(STAND_BAND_M[0], STAND_BAND_M[1] + 0.6))
            if near is not None:
                return near
        plan = self.sim.plan_base_to(target)
        if not plan.ok or len(plan.path) == 0:
            return None, None
        path = np.asarray(plan.path, dtype=float)
        here = np.array(self.sim.base_pose()[:2])
        points = np.asarray([here] + _densify(np.vstack([here, path]), 0.1))
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        total = float(arc[-1])
        best, fallback = None, None
        for i in range(1, len(points)):
            if arc[i] > hop + 1e-9:
                break
            if arc[i] < 0.3:
                continue
            if np.hypot(*(points[i] - target[:2])) < STAND_BAND_M[1] + 0.1:
                continue   # where to stand in reach is the last hop's choice (it checks the view)
            p3 = np.array([points[i][0], points[i][1], 0.0])
            uv = self._seen(view, p3)
            if uv is None:
                continue
            fallback = (uv, p3)
            leg = points[i] - points[i - 1]
            heading = math.atan2(float(leg[1]), float(leg[0]))
            if arc[i] >= total - 1e-6:
                onward = np.asarray(target[:2], float)
            else:
                onward = points[int(np.searchsorted(arc, min(arc[i] + 0.8, total)))]
            d = onward - points[i]
            if np.hypot(*d) < 0.3 or abs(_angle(math.atan2(d[1], d[0]) - heading)) <= ONWARD_IN_VIEW_RAD:
                best = (uv, p3)
        best = best or fallback
        if best is None:
            return self._turn_waypoint(view, path, target)
        return self._square(best[0], WAYPOINT_PX_AT_512), best[1]

    def _last_hop(self, view: View, target_id: int, hop: float,
                  band: tuple[float, float] = STAND_BAND_M) -> tuple[tuple[float, ...], np.ndarray] | None:
        """A stand point in reach of the target, at most `hop` away in a straight free line
        and visible, from which — arriving the way it drives — the robot sees the target (it
        may lie anywhere in the view). Drawn among all such points; None when there is none."""
        planner = self.sim.planner
        x, y, _ = self.sim.base_pose()
        here = np.array([x, y])
        rows, cols = np.nonzero(planner.reachable_mask(x, y))
        if rows.size == 0:
            return None
        xy = planner.grid.cells_to_world(np.stack([rows, cols], 1))
        from_here = np.hypot(xy[:, 0] - x, xy[:, 1] - y)
        near = np.nonzero((from_here >= 0.3) & (from_here <= hop))[0]
        # what to reach from each cell: the object, or the goal top's nearest inset point
        targets = (np.tile(self.sim.object_position(), (len(near), 1)) if target_id == self.object_id
                   else self._goal_points_near(xy[near]))
        to_target = np.hypot(targets[:, 0] - xy[near, 0], targets[:, 1] - xy[near, 1])
        inside = (to_target >= band[0]) & (to_target <= band[1])
        order = self.rng.permutation(int(inside.sum()))
        cand, tgts = near[inside][order], targets[inside][order]
        walls = planner.grid.walls
        # The camera rides on the base: where it will be after the hop follows from where it is.
        base_camera = invert(planar_pose(x, y, self.sim.base_pose()[2])) @ view.camera_pose
        k_cam = self.sim.intrinsics
        margin = 0.05 * k_cam.width
        renders = 0
        for k, t in list(zip(cand, tgts))[:MAX_STAND_CHECKS]:
            c = xy[k]
            heading = math.atan2(c[1] - y, c[0] - x)
            there = planar_pose(float(c[0]), float(c[1]), heading) @ base_camera
            uvz = project(t, k_cam, there)
            if uvz is None or not (margin <= uvz[0] <= k_cam.width - margin
                                   and margin <= uvz[1] <= k_cam.height - margin):
                continue
            p3 = np.array([c[0], c[1], 0.0])
            uv = self._seen(view, p3)
            if uv is None or not self._straight_free(here, c):
                continue
            if walls is not None and segment_crosses(walls, planner.grid, tuple(c), tuple(t[:2])):
                continue
            if renders >= MAX_STAND_RENDERS:
                break
            # Privileged look-ahead: is the target seen from there, or hidden by its own receptacle?
            renders += 1
            seg = self.sim.camera.render(there).seg
            if int(np.count_nonzero(seg == target_id)) < self._min_px():
                continue
            box = self._square(uv, WAYPOINT_PX_AT_512)
            if box is not None:
                return box, p3
        return None

    def _straight_free(self, a: np.ndarray, b: np.ndarray, step: float = 0.05) -> bool:
        """Whether the base can drive the straight line a → b (every cell on it free)."""
        planner = self.sim.planner
        n = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / step)))
        for i in range(n + 1):
            q = a + (b - a) * (i / n)
            r, c = planner.grid.world_to_cell(float(q[0]), float(q[1]))
            if not (planner.grid.inside(r, c) and planner.free[r, c]):
                return False
        return True

    def _turn_waypoint(self, view: View, path: np.ndarray, target: np.ndarray) -> tuple[tuple[float, ...] | None, np.ndarray | None]:
        """No point of the path is in view (it turns behind the robot or a corner, or the robot
        stands in reach facing away): mark the free floor point in view that heads most nearly
        the way the path goes — or, at the path's end, towards the target."""
        x, y, yaw = self.sim.base_pose()
        pts = _densify(np.vstack([[x, y], path]), 0.25)
        ahead = [pt for pt in pts if np.hypot(pt[0] - x, pt[1] - y) >= 1.0]
        if ahead:
            want, reach = math.atan2(ahead[0][1] - y, ahead[0][0] - x), (1.6, 1.2, 0.8, 0.5)
        else:   # a short step that turns the robot towards the target
            want, reach = math.atan2(float(target[1]) - y, float(target[0]) - x), (0.9, 0.7, 0.5, 0.35)
        grid = self.sim.planner
        best = None
        for d in reach:
            for bearing in np.radians(np.arange(-45, 46, 7.5)):
                a = yaw + float(bearing)
                p3 = np.array([x + d * math.cos(a), y + d * math.sin(a), 0.0])
                r, c = grid.grid.world_to_cell(p3[0], p3[1])
                if not (grid.grid.inside(r, c) and grid.free[r, c]):
                    continue
                uv = self._seen(view, p3)
                if uv is None:
                    continue
                err = abs(math.atan2(math.sin(a - want), math.cos(a - want)))
                if best is None or err < best[0] - 1e-9:
                    best = (err, uv, p3)
        if best is None:
            return None, None
        return self._square(best[1], WAYPOINT_PX_AT_512), best[2]


def _angle(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _densify(path: np.ndarray, step: float) -> list[np.ndarray]:
    out: list[np.ndarray] = []
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        out.extend(a + (b - a) * (i / n) for i in range(1, n + 1))
    return out
