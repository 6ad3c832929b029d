"""Pre-mapping: the 8 posed scene frames of an episode, and the scene's occupancy grid.

The frames follow the paper's data pipeline: 2 ground-truth frames — one from a pose that
sees the source receptacle, one from a pose that sees the goal receptacle (the receptacle
visible in segmentation and reasonably sized; for the source, the target object too when
possible) — plus 6 frames from random navigable poses at least 2 m away from both receptacles
in which neither receptacle is visible. The 8 are shuffled with a per-episode seed (fixed for
the episode) and numbered 1…8; the result says which index is the source and which the goal
frame.

Ground-truth frames are what a robot touring the house sees: taken with the driving head
from a reachable pose drawn at any distance of `gt_distance_range` and with the receptacle
at any bearing within `GT_BEARING_RAD` of the optical axis — not from a framing camera — so
the receptacle falls anywhere in the frame, and an approach from there takes several hops.

Candidate poses are cells of the occupancy grid that the robot can reach from its start (the
inflated free space, same connected component). The robot is moved there to render and put
back afterwards.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from owmm_logs.geometry import Intrinsics

from .occupancy import OccupancyGrid, segment_crosses
from .planning import BasePlanner
from .robot import (
    DEFAULT_HEAD,
    ROBOT_RADIUS,
    TORSO_JOINT,
    TUCKED_ARM,
    BasePose,
    FetchRobot,
    driving_head,
)
from .sensors import CameraImage, HeadCamera
from .vectors import Point

if TYPE_CHECKING:   # annotations only: `premap_seed` imports the scenes package lazily too
    from .scenes.build import Scene, Surface

PREMAP_SALT = 0x5CE9E
N_RANDOM_FRAMES = 6
MIN_RANDOM_DISTANCE = 2.0          # m from both receptacles
#: A ground-truth receptacle must cover this share of the image (and at most the upper bound).
GT_MIN_FRACTION = 0.02
GT_MAX_FRACTION = 0.65
GT_DISTANCE_RANGE = (1.2, 5.0)     # m from the receptacle surface centre, at most
GT_BEARING_RAD = 0.6               # the receptacle's bearing off the optical axis, at most
GT_MIN_OBJECT_FRACTION = 2e-4      # the target object in the source frame (~50 px at 512²)
GT_TRIES = 20                      # renders per ground-truth frame at most


@dataclass(frozen=True)
class SceneFrame:
    index: int                               # 1-based Image-N number
    rgb: np.ndarray                          # uint8 H×W×3
    depth: np.ndarray                        # float32 H×W metres (0 = invalid)
    camera_pose: np.ndarray                  # 4×4 map ← head_camera_rgb_optical_frame
    base_pose: tuple[float, float, float]    # x, y, yaw of the base when it was taken
    head: tuple[float, float]                # head pan, tilt
    role: str                                # "source" | "goal" | "random"
    visible: dict[str, float] = field(default_factory=dict)   # receptacle/object name → image share


@dataclass(frozen=True)
class Premap:
    frames: tuple[SceneFrame, ...]           # ordered by index 1…8
    source_index: int
    goal_index: int
    intrinsics: Intrinsics
    seed: int
    notes: tuple[str, ...] = ()
    renders: int = 0                          # how many images the selection rendered

    def frame(self, index: int) -> SceneFrame:
        return self.frames[index - 1]


def gt_distance_range(half_extent: float) -> tuple[float, float]:
    """Distances (m) a ground-truth frame is taken from, for a receptacle of this half size:
    about 2–4 m for a table, nearer for a stool, up to 5 m for a bed."""
    lo = 1.0 + 1.8 * half_extent
    return max(GT_DISTANCE_RANGE[0], lo), min(GT_DISTANCE_RANGE[1], lo + 1.0 + 2.0 * half_extent)


def premap_seed(split: str, seed: int) -> np.random.SeedSequence:
    from .scenes import SPLIT_SALT
    return np.random.SeedSequence([PREMAP_SALT, SPLIT_SALT[split], int(seed)])


class _Pose:
    """Saves the robot's base and joints; restores them on exit."""

    def __init__(self, robot: FetchRobot) -> None:
        self.robot = robot

    def __enter__(self):
        self.base = self.robot.base_pose.as_tuple()
        self.q = self.robot.joint_positions()
        return self

    def __exit__(self, *exc):
        self.robot.set_joint_positions(self.q)
        self.robot.zero_velocities()
        self.robot.set_base_pose(*self.base)


@dataclass(frozen=True)
class _Floor:
    """Where frames may be taken from: the reachable cells (world x, y rows) and the walls."""
    grid: OccupancyGrid
    cells_xy: np.ndarray
    walls: np.ndarray

    def blocked(self, a: Sequence[float], b: Sequence[float]) -> bool:
        """Whether a wall stands between the map points `a` and `b`."""
        return segment_crosses(self.walls, self.grid, a, b)


def _reachable_floor(grid: OccupancyGrid, start: BasePose) -> _Floor:
    """The cells reachable from `start` (all free cells when none is)."""
    planner = BasePlanner(grid, ROBOT_RADIUS)
    mask = planner.reachable_mask(start.x, start.y)
    if not mask.any():
        mask = planner.free
    rows, cols = np.nonzero(mask)
    walls = grid.walls if grid.walls is not None else np.zeros_like(mask)
    return _Floor(grid, grid.cells_to_world(np.stack([rows, cols], 1)), walls)


class _Shots:
    """Renders views of the scene from base poses, counts them and measures what they show."""

    def __init__(self, scene: Scene, robot: FetchRobot, camera: HeadCamera, head_tilt: float) -> None:
        self.scene = scene
        self.robot = robot
        self.camera = camera
        self.head_tilt = head_tilt
        self.renders = 0
        self._n_pix = camera.width * camera.height

    def shoot(self, x: float, y: float, yaw: float, look: Point | None = None,
              tilt: float | None = None) -> CameraImage:
        """Render from base pose (x, y, yaw) with the driving head (`head_tilt`), or aimed."""
        self.robot.set_base_pose(x, y, yaw)
        self.robot.set_joint_positions({**TUCKED_ARM, TORSO_JOINT: 0.0, **driving_head(self.head_tilt)})
        if look is not None:
            self.robot.look_at(look)
        elif tilt is not None:
            self.robot.set_joint_positions({"head_pan_joint": 0.0, "head_tilt_joint": tilt})
        img = self.camera.render(self.robot.camera_pose())
        self.renders += 1
        return img

    def shares(self, seg: np.ndarray, ids: list[int]) -> dict[int, float]:
        """The share of the image each body of `ids` covers in segmentation `seg`."""
        counts = np.bincount(seg[seg >= 0].ravel(), minlength=max(ids) + 1) if (seg >= 0).any() else None
        return {i: (float(counts[i]) / self._n_pix if counts is not None and i < len(counts) else 0.0) for i in ids}

    def frame(self, img: CameraImage, role: str, x: float, y: float, yaw: float,
              vis: dict[int, float]) -> SceneFrame:
        """The (unnumbered) scene frame of the view just rendered."""
        pan = self.robot.joint_positions(["head_pan_joint"])["head_pan_joint"]
        tilt = self.robot.joint_positions(["head_tilt_joint"])["head_tilt_joint"]
        return SceneFrame(0, img.rgb, img.depth, self.robot.camera_pose(), (float(x), float(y), float(yaw)),
                          (float(pan), float(tilt)), role,
                          {self.scene.bodies[i].name: round(v, 5) for i, v in vis.items()})


def capture_premap(scene: Scene, robot: FetchRobot, camera: HeadCamera, grid: OccupancyGrid,
                   seed: int | None = None, n_random: int = N_RANDOM_FRAMES,
                   max_renders: int = 64, head_tilt: float = DEFAULT_HEAD["head_tilt_joint"]) -> Premap:
    """Render the episode's scene frames (see the module doc). Deterministic for a seed
    (default: the scene's seed, salted per split). The ground-truth frames are taken with the
    driving head (`head_tilt`), as a touring robot would see the receptacle."""
    seed = int(scene.seed if seed is None else seed)
    rng = np.random.default_rng(premap_seed(scene.split, seed))
    ep = scene.episode
    src_id, goal_id, obj_id = ep.source_receptacle_id, ep.goal_receptacle_id, ep.target_object_id
    start = robot.base_pose
    floor = _reachable_floor(grid, start)
    shots = _Shots(scene, robot, camera, head_tilt)
    notes: list[str] = []
    with _Pose(robot):
        gt_frames = [_gt_frame(shots, rng, floor, role, rid, obj_id, start, max_renders, notes)
                     for role, rid in (("source", src_id), ("goal", goal_id))]
        rand_frames = _RandomFrames(shots, rng, floor, (src_id, goal_id), n_random).take(max_renders, notes)
    out = _numbered(gt_frames + rand_frames, rng)
    src_index = next(f.index for f in out if f.role == "source")
    goal_index = next(f.index for f in out if f.role == "goal")
    return Premap(tuple(out), src_index, goal_index, camera.intrinsics, seed, tuple(notes), shots.renders)


def _gt_frame(shots: _Shots, rng: np.random.Generator, floor: _Floor, role: str, rid: int, obj_id: int,
              start: BasePose, max_renders: int, notes: list[str]) -> SceneFrame:
    """The ground-truth frame of receptacle `rid`: the best view, else the view from the start (noted)."""
    best = _best_gt_view(shots, rng, floor, role, rid, obj_id, max_renders)
    if best is None:   # nothing in range: look from the start pose
        img = shots.shoot(start.x, start.y, start.yaw, look=shots.scene.surfaces[rid].center)
        vis = shots.shares(img.seg, [rid])
        notes.append(f"no candidate pose for the {role} frame; used the start pose")
        return shots.frame(img, role, start.x, start.y, start.yaw, vis)
    if best[0] < 3.0:
        notes.append(f"the {role} frame is not ideal (score {best[0]:.2f})")
    return best[1]


def _gt_candidates(rng: np.random.Generator, floor: _Floor, surf: Surface) -> np.ndarray:
    """Indexes of the floor cells in `gt_distance_range` of the surface centre, shuffled."""
    centre = surf.center
    d = np.hypot(floor.cells_xy[:, 0] - centre[0], floor.cells_xy[:, 1] - centre[1])
    # small receptacles from nearer, so that they still show (GT_MIN_FRACTION)
    d_lo, d_hi = gt_distance_range(max(surf.half_extents))
    cand = np.nonzero((d >= d_lo) & (d <= d_hi))[0]
    # Where a robot touring the house could stand: any distance of the range, any
    # bearing that keeps the receptacle in view (so it falls anywhere in the frame).
    return cand[rng.permutation(cand.size)]


def _best_gt_view(shots: _Shots, rng: np.random.Generator, floor: _Floor, role: str, rid: int, obj_id: int,
                  max_renders: int) -> tuple[float, SceneFrame] | None:
    """(score, frame) of the best of up to `GT_TRIES` clear views of `rid`, or None without a candidate."""
    # The first ideal view ends the search; the renders stop at `max_renders`.
    centre = shots.scene.surfaces[rid].center
    best: tuple[float, SceneFrame] | None = None
    tried = 0
    for k in _gt_candidates(rng, floor, shots.scene.surfaces[rid]):
        if tried >= GT_TRIES or shots.renders >= max_renders:
            break
        x, y = floor.cells_xy[k]
        if floor.blocked((x, y), (centre[0], centre[1])):
            continue
        tried += 1
        yaw = math.atan2(centre[1] - y, centre[0] - x) + float(rng.uniform(-GT_BEARING_RAD, GT_BEARING_RAD))
        img = shots.shoot(x, y, yaw)
        vis = shots.shares(img.seg, [rid, obj_id] if role == "source" else [rid])
        score, ideal = _gt_score(vis, role, rid, obj_id)
        if best is None or score > best[0]:
            best = (score, shots.frame(img, role, x, y, yaw, vis))
        if ideal:
            break
    return best


def _gt_score(vis: dict[int, float], role: str, rid: int, obj_id: int) -> tuple[float, bool]:
    """(score, ideal) of a ground-truth view: the receptacle well sized 2, the target seen 1, + its share."""
    frac = vis[rid]
    good = GT_MIN_FRACTION <= frac <= GT_MAX_FRACTION
    obj_ok = role != "source" or vis.get(obj_id, 0.0) >= GT_MIN_OBJECT_FRACTION
    return (2.0 if good else 0.0) + (1.0 if obj_ok else 0.0) + min(frac, 0.3), good and obj_ok


#: The random-frame rule, relaxed level by level: (distance from both receptacles, m;
#: informative views only; spacing between frames, m).
_RANDOM_LEVELS = ((MIN_RANDOM_DISTANCE, True, 0.8), (MIN_RANDOM_DISTANCE, False, 0.5), (1.5, False, 0.4),
                  (0.0, False, 0.3))


def _distance_to_rects(cells_xy: np.ndarray, rects: Sequence[Surface]) -> np.ndarray:
    """Each cell's distance (m) to the nearest of the surface rectangles `rects`."""
    rect_d = np.full(len(cells_xy), np.inf)
    for sf in rects:
        dx = np.maximum(np.maximum(sf.xmin - cells_xy[:, 0], cells_xy[:, 0] - sf.xmax), 0.0)
        dy = np.maximum(np.maximum(sf.ymin - cells_xy[:, 1], cells_xy[:, 1] - sf.ymax), 0.0)
        rect_d = np.minimum(rect_d, np.hypot(dx, dy))
    return rect_d


def _body_discs(scene: Scene, ids: Sequence[int]) -> list[tuple[float, float, float]]:
    """(x, y, radius) of the disc around each body's AABB footprint."""
    discs = []
    for rid in ids:
        lo, hi = scene.aabb(rid)
        discs.append((float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2),
                      0.5 * float(np.hypot(hi[0] - lo[0], hi[1] - lo[1]))))
    return discs


class _RandomFrames:
    """The random frames: far from both receptacles, neither visible (module doc)."""

    def __init__(self, shots: _Shots, rng: np.random.Generator, floor: _Floor, receptacles: tuple[int, int],
                 n_random: int) -> None:
        scene = shots.scene
        self.shots, self.rng, self.floor, self.n_random = shots, rng, floor, n_random
        self.receptacles = receptacles
        self.rect_d = _distance_to_rects(floor.cells_xy, [scene.surfaces[i] for i in receptacles])
        self.other_ids = [i for i in scene.receptacle_ids + scene.object_ids if i not in receptacles]
        self.half_fov = math.atan(shots.camera.intrinsics.cx / shots.camera.intrinsics.fx)
        self.discs = _body_discs(scene, receptacles)
        self.frames: list[SceneFrame] = []
        self.taken: list[tuple[float, float]] = []

    def take(self, max_renders: int, notes: list[str]) -> list[SceneFrame]:
        """Up to `n_random` frames, level by level, within the levels' render budgets."""
        for li, (min_d, informative, spacing) in enumerate(_RANDOM_LEVELS):
            if len(self.frames) >= self.n_random:
                break
            if li > 0:
                notes.append(f"random frames: relaxed to {min_d:.1f} m"
                             + ("" if informative else ", any view") + f" after {self.shots.renders} renders")
            budget = max_renders // 2 if li == 0 else max_renders // 4
            self._take_level(min_d, informative, spacing, self.shots.renders + budget)
        if len(self.frames) < self.n_random:
            notes.append(f"only {len(self.frames)} random frames met the rule after {self.shots.renders} renders")
        return self.frames

    def _take_level(self, min_d: float, informative: bool, spacing: float, budget_end: int) -> None:
        """Try the cells at least `min_d` from both receptacles, in random order."""
        pool = np.nonzero(self.rect_d >= min_d)[0]
        pool = pool[self.rng.permutation(pool.size)]
        for k in pool:
            if len(self.frames) >= self.n_random or self.shots.renders >= budget_end:
                break
            self._try_cell(int(k), informative, spacing)

    def _try_cell(self, k: int, informative: bool, spacing: float) -> None:
        """Take a frame from cell `k` when the rule allows it."""
        x, y = self.floor.cells_xy[k]
        if any(math.hypot(x - a, y - b) < spacing for a, b in self.taken):
            return   # spread the frames out
        yaw = self._blind_yaw(x, y)
        if yaw is None:
            return
        img = self.shots.shoot(x, y, yaw)    # the driving head, as the ground-truth frames: no tell
        vis = self.shots.shares(img.seg, list(self.receptacles))
        if not self._acceptable(img, vis, informative):
            return
        self.frames.append(self.shots.frame(img, "random", x, y, yaw, vis))
        self.taken.append((x, y))

    def _blind_yaw(self, x: float, y: float) -> float | None:
        """A heading from (x, y) to a free point ≥ 2 m away with no receptacle in view (6 draws), or None."""
        # Facing a far point makes the view show the room.
        cells_xy = self.floor.cells_xy
        for _ in range(6):
            look = cells_xy[int(self.rng.integers(len(cells_xy)))]
            if math.hypot(look[0] - x, look[1] - y) < 2.0:
                continue
            cand_yaw = math.atan2(look[1] - y, look[0] - x) + float(self.rng.uniform(-0.3, 0.3))
            if not self._maybe_visible(x, y, cand_yaw):
                return cand_yaw
        return None

    def _maybe_visible(self, x: float, y: float, yaw: float) -> bool:
        """Geometric pre-check: could a receptacle lie in the horizontal field of view?"""
        for bx, by, br in self.discs:
            dist = math.hypot(bx - x, by - y)
            if dist <= br or not self.floor.blocked((x, y), (bx, by)):
                ang = abs(math.remainder(math.atan2(by - y, bx - x) - yaw, 2 * math.pi))
                if dist <= br or ang < self.half_fov + math.asin(min(1.0, br / dist)) + 0.1:
                    return True
        return False

    def _acceptable(self, img: CameraImage, vis: dict[int, float], informative: bool) -> bool:
        """Neither receptacle shows; at an informative level, the view is not of a bare wall."""
        if any(vis[i] > 0 for i in self.receptacles):
            return False
        if informative:
            deep = float((img.depth > 2.0).mean())
            furniture = sum(self.shots.shares(img.seg, self.other_ids).values()) if self.other_ids else 0.0
            if deep < 0.3 and furniture < 0.01:
                return False   # facing a wall: uninformative
        return True


def _numbered(frames: list[SceneFrame], rng: np.random.Generator) -> list[SceneFrame]:
    """The frames shuffled with the episode's generator and numbered 1…n in that order."""
    order = rng.permutation(len(frames))
    return [replace(frames[int(k)], index=new_idx) for new_idx, k in enumerate(order, start=1)]
