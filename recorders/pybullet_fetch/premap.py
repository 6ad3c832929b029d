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
from dataclasses import dataclass, field

import numpy as np

from owmm_logs.geometry import Intrinsics

from .occupancy import OccupancyGrid, segment_crosses
from .planning import BasePlanner
from .robot import DEFAULT_HEAD, ROBOT_RADIUS, TORSO_JOINT, TUCKED_ARM, FetchRobot, driving_head
from .sensors import HeadCamera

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


def capture_premap(scene, robot: FetchRobot, camera: HeadCamera, grid: OccupancyGrid,
                   seed: int | None = None, n_random: int = N_RANDOM_FRAMES,
                   max_renders: int = 64, head_tilt: float = DEFAULT_HEAD["head_tilt_joint"]) -> Premap:
    """Render the episode's scene frames (see the module doc). Deterministic for a seed
    (default: the scene's seed, salted per split). The ground-truth frames are taken with the
    driving head (`head_tilt`), as a touring robot would see the receptacle."""
    seed = int(scene.seed if seed is None else seed)
    rng = np.random.default_rng(premap_seed(scene.split, seed))
    ep = scene.episode
    src_id, goal_id, obj_id = ep.source_receptacle_id, ep.goal_receptacle_id, ep.target_object_id
    planner = BasePlanner(grid, ROBOT_RADIUS)
    start = robot.base_pose
    mask = planner.reachable_mask(start.x, start.y)
    if not mask.any():
        mask = planner.free
    rows, cols = np.nonzero(mask)
    cells_xy = grid.cells_to_world(np.stack([rows, cols], 1))
    walls = grid.walls if grid.walls is not None else np.zeros_like(mask)
    notes: list[str] = []
    renders = 0
    n_pix = camera.width * camera.height

    def shoot(x, y, yaw, look=None, tilt=None):
        """Render from base pose (x, y, yaw) with the driving head (`head_tilt`), or aimed."""
        nonlocal renders
        robot.set_base_pose(x, y, yaw)
        robot.set_joint_positions({**TUCKED_ARM, TORSO_JOINT: 0.0, **driving_head(head_tilt)})
        if look is not None:
            robot.look_at(look)
        elif tilt is not None:
            robot.set_joint_positions({"head_pan_joint": 0.0, "head_tilt_joint": tilt})
        img = camera.render(robot.camera_pose())
        renders += 1
        return img

    def shares(seg, ids):
        counts = np.bincount(seg[seg >= 0].ravel(), minlength=max(ids) + 1) if (seg >= 0).any() else None
        return {i: (float(counts[i]) / n_pix if counts is not None and i < len(counts) else 0.0) for i in ids}

    def make(img, role, x, y, yaw, vis):
        pan = robot.joint_positions(["head_pan_joint"])["head_pan_joint"]
        tilt = robot.joint_positions(["head_tilt_joint"])["head_tilt_joint"]
        return SceneFrame(0, img.rgb, img.depth, robot.camera_pose(), (float(x), float(y), float(yaw)),
                          (float(pan), float(tilt)), role,
                          {scene.bodies[i].name: round(v, 5) for i, v in vis.items()})

    with _Pose(robot):
        gt_frames = []
        for role, rid in (("source", src_id), ("goal", goal_id)):
            surf = scene.surfaces[rid]
            centre = surf.center
            d = np.hypot(cells_xy[:, 0] - centre[0], cells_xy[:, 1] - centre[1])
            # small receptacles from nearer, so that they still show (GT_MIN_FRACTION)
            d_lo, d_hi = gt_distance_range(max(surf.half_extents))
            cand = np.nonzero((d >= d_lo) & (d <= d_hi))[0]
            # Where a robot touring the house could stand: any distance of the range, any
            # bearing that keeps the receptacle in view (so it falls anywhere in the frame).
            cand = cand[rng.permutation(cand.size)]
            best = None
            tried = 0
            for k in cand:
                if tried >= GT_TRIES or renders >= max_renders:
                    break
                x, y = cells_xy[k]
                if segment_crosses(walls, grid, (x, y), centre[:2]):
                    continue
                tried += 1
                yaw = math.atan2(centre[1] - y, centre[0] - x) + float(rng.uniform(-GT_BEARING_RAD, GT_BEARING_RAD))
                img = shoot(x, y, yaw)
                vis = shares(img.seg, [rid, obj_id] if role == "source" else [rid])
                frac = vis[rid]
                good = GT_MIN_FRACTION <= frac <= GT_MAX_FRACTION
                obj_ok = role != "source" or vis.get(obj_id, 0.0) >= GT_MIN_OBJECT_FRACTION
                score = (2.0 if good else 0.0) + (1.0 if obj_ok else 0.0) + min(frac, 0.3)
                if best is None or score > best[0]:
                    best = (score, make(img, role, x, y, yaw, vis))
                if good and obj_ok:
                    break
            if best is None:   # nothing in range: look from the start pose
                img = shoot(start.x, start.y, start.yaw, look=centre)
                vis = shares(img.seg, [rid])
                best = (0.0, make(img, role, start.x, start.y, start.yaw, vis))
                notes.append(f"no candidate pose for the {role} frame; used the start pose")
            elif best[0] < 3.0:
                notes.append(f"the {role} frame is not ideal (score {best[0]:.2f})")
            gt_frames.append(best[1])

        # random frames: far from both receptacles, neither visible. The rule is relaxed in
        # steps only when a level runs out of poses or renders (noted in `notes`).
        rand_frames: list[SceneFrame] = []
        rects = [scene.surfaces[src_id], scene.surfaces[goal_id]]
        rect_d = np.full(len(cells_xy), np.inf)
        for sf in rects:
            dx = np.maximum(np.maximum(sf.xmin - cells_xy[:, 0], cells_xy[:, 0] - sf.xmax), 0.0)
            dy = np.maximum(np.maximum(sf.ymin - cells_xy[:, 1], cells_xy[:, 1] - sf.ymax), 0.0)
            rect_d = np.minimum(rect_d, np.hypot(dx, dy))
        other_ids = [i for i in scene.receptacle_ids + scene.object_ids if i not in (src_id, goal_id)]
        half_fov = math.atan(camera.intrinsics.cx / camera.intrinsics.fx)
        bodies = []
        for rid in (src_id, goal_id):
            lo, hi = scene.aabb(rid)
            bodies.append((float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2),
                           0.5 * float(np.hypot(hi[0] - lo[0], hi[1] - lo[1]))))

        def maybe_visible(x, y, yaw) -> bool:
            """Geometric pre-check: could a receptacle lie in the horizontal field of view?"""
            for bx, by, br in bodies:
                dist = math.hypot(bx - x, by - y)
                if dist <= br or not segment_crosses(walls, grid, (x, y), (bx, by)):
                    ang = abs(math.remainder(math.atan2(by - y, bx - x) - yaw, 2 * math.pi))
                    if dist <= br or ang < half_fov + math.asin(min(1.0, br / dist)) + 0.1:
                        return True
            return False

        levels = ((MIN_RANDOM_DISTANCE, True, 0.8), (MIN_RANDOM_DISTANCE, False, 0.5), (1.5, False, 0.4),
                  (0.0, False, 0.3))
        taken: list[tuple[float, float]] = []
        for li, (min_d, informative, spacing) in enumerate(levels):
            if len(rand_frames) >= n_random:
                break
            if li > 0:
                notes.append(f"random frames: relaxed to {min_d:.1f} m"
                             + ("" if informative else ", any view") + f" after {renders} renders")
            pool = np.nonzero(rect_d >= min_d)[0]
            pool = pool[rng.permutation(pool.size)]
            budget_end = renders + (max_renders // 2 if li == 0 else max_renders // 4)
            for k in pool:
                if len(rand_frames) >= n_random or renders >= budget_end:
                    break
                x, y = cells_xy[k]
                if any(math.hypot(x - a, y - b) < spacing for a, b in taken):
                    continue   # spread the frames out
                yaw = None
                for _ in range(6):   # face a free point ≥ 2 m away, so the view shows the room
                    look = cells_xy[int(rng.integers(len(cells_xy)))]
                    if math.hypot(look[0] - x, look[1] - y) < 2.0:
                        continue
                    cand_yaw = math.atan2(look[1] - y, look[0] - x) + float(rng.uniform(-0.3, 0.3))
                    if not maybe_visible(x, y, cand_yaw):
                        yaw = cand_yaw
                        break
                if yaw is None:
                    continue
                img = shoot(x, y, yaw)    # the driving head, as the ground-truth frames: no tell
                vis = shares(img.seg, [src_id, goal_id])
                if vis[src_id] > 0 or vis[goal_id] > 0:
                    continue
                if informative:
                    deep = float((img.depth > 2.0).mean())
                    furniture = sum(shares(img.seg, other_ids).values()) if other_ids else 0.0
                    if deep < 0.3 and furniture < 0.01:
                        continue   # facing a wall: uninformative
                rand_frames.append(make(img, "random", x, y, yaw, vis))
                taken.append((x, y))
        if len(rand_frames) < n_random:
            notes.append(f"only {len(rand_frames)} random frames met the rule after {renders} renders")

    frames = gt_frames + rand_frames
    order = rng.permutation(len(frames))
    out = []
    for new_idx, k in enumerate(order, start=1):
        f = frames[int(k)]
        out.append(SceneFrame(new_idx, f.rgb, f.depth, f.camera_pose, f.base_pose, f.head, f.role, f.visible))
    src_index = next(f.index for f in out if f.role == "source")
    goal_index = next(f.index for f in out if f.role == "goal")
    return Premap(tuple(out), src_index, goal_index, camera.intrinsics, seed, tuple(notes), renders)
