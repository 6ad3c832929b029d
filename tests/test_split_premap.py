"""The steps of pre-mapping (recorders/pybullet_fetch/premap.py), each on its own: the
reachable floor, rendering and measuring a view, the ground-truth search and score, the
random-frame rule and the numbering. (That the whole renders exactly as before is pinned by
tests/test_sim_planners.py and tests/test_sim_expert.py.)"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from recorders.pybullet_fetch import premap as P
from recorders.pybullet_fetch.occupancy import OccupancyGrid
from recorders.pybullet_fetch.robot import BasePose
from recorders.pybullet_fetch.scenes.build import Surface
from recorders.pybullet_fetch.sim import Sim


@pytest.fixture(scope="module")
def sim() -> Iterator[Sim]:
    with Sim("train", 9, width=48, height=48) as s:
        yield s


@pytest.fixture()
def shots(sim: Sim) -> P._Shots:
    return P._Shots(sim.scene, sim.robot, sim.camera, sim.head_tilt)


@pytest.fixture()
def floor(sim: Sim) -> P._Floor:
    return P._reachable_floor(sim.occupancy, BasePose(*sim.scene.robot_start))


def _start(sim: Sim) -> BasePose:
    return BasePose(*sim.scene.robot_start)


def _frame(role: str, k: int = 0) -> P.SceneFrame:
    z = np.zeros((1, 1))
    return P.SceneFrame(0, z, z, np.eye(4), (float(k), 0.0, 0.0), (0.0, 0.0), role)


# --- pure steps -------------------------------------------------------------------------------
def test_gt_score_rewards_a_reasonably_sized_receptacle_and_the_visible_target() -> None:
    ok = P.GT_MIN_FRACTION * 2
    assert P._gt_score({1: ok, 2: 1.0}, "source", 1, 2) == (pytest.approx(3.0 + ok), True)
    assert P._gt_score({1: ok, 2: 0.0}, "source", 1, 2) == (pytest.approx(2.0 + ok), False)
    assert P._gt_score({1: ok}, "goal", 1, 2) == (pytest.approx(3.0 + ok), True)         # no object to see
    assert P._gt_score({1: 0.9}, "goal", 1, 2) == (pytest.approx(1.3), False)            # too large: capped
    assert P._gt_score({1: 0.0}, "goal", 1, 2) == (pytest.approx(1.0), False)


def test_distance_to_rects_is_zero_inside_and_euclidean_outside() -> None:
    cells = np.array([[0.5, 0.5], [2.0, 0.5], [2.0, 2.0], [10.0, 0.5]])
    rects = [Surface(1, "a", 0.0, 0.0, 1.0, 1.0, 0.5), Surface(2, "b", 9.0, 0.0, 9.5, 1.0, 0.5)]
    assert P._distance_to_rects(cells, rects) == pytest.approx([0.0, 1.0, math.hypot(1.0, 1.0), 0.5])
    assert np.all(np.isinf(P._distance_to_rects(cells, [])))


def test_numbered_shuffles_with_the_generator_and_numbers_from_one() -> None:
    frames = [_frame("source", 0), _frame("goal", 1), _frame("random", 2), _frame("random", 3)]
    order = np.random.default_rng(5).permutation(4)
    out = P._numbered(frames, np.random.default_rng(5))
    assert [f.index for f in out] == [1, 2, 3, 4]
    assert [f.base_pose[0] for f in out] == [float(k) for k in order]
    assert [f.role for f in out] == [frames[int(k)].role for k in order]


def test_floor_blocked_only_across_a_wall() -> None:
    grid = OccupancyGrid.from_boxes([], [(0.0, 0.0, 4.0, 2.0)], 0.05, wall_boxes=[(1.95, 0.0, 0.0, 2.05, 2.0, 2.4)])
    assert grid.walls is not None
    f = P._Floor(grid, np.zeros((0, 2)), grid.walls)
    assert f.blocked((1.0, 1.0), (3.0, 1.0)) and not f.blocked((0.5, 0.5), (1.5, 1.5))


# --- the scene --------------------------------------------------------------------------------
def test_reachable_floor_holds_free_cells_and_the_start(sim: Sim, floor: P._Floor) -> None:
    assert len(floor.cells_xy) > 100 and floor.walls.shape == sim.occupancy.clearance().shape
    start = _start(sim)
    assert np.min(np.hypot(floor.cells_xy[:, 0] - start.x, floor.cells_xy[:, 1] - start.y)) < 0.1
    inflated = sim.occupancy.inflated_free(P.ROBOT_RADIUS)
    for x, y in floor.cells_xy[:: max(1, len(floor.cells_xy) // 50)]:
        assert inflated[sim.occupancy.world_to_cell(x, y)]


def test_shares_measure_the_image_fraction_of_each_body(shots: P._Shots) -> None:
    seg = np.full((48, 48), -1, dtype=np.int32)
    seg[:12] = 3
    assert shots.shares(seg, [3, 4]) == {3: 0.25, 4: 0.0}
    assert shots.shares(np.full((48, 48), -1), [3]) == {3: 0.0}


def test_shoot_renders_from_the_pose_and_counts(sim: Sim, shots: P._Shots, floor: P._Floor) -> None:
    x, y = floor.cells_xy[0]
    img = shots.shoot(float(x), float(y), 0.3)
    assert shots.renders == 1 and img.rgb.shape == (48, 48, 3)
    assert sim.robot.base_pose.as_tuple() == pytest.approx((x, y, 0.3))
    frame = shots.frame(img, "random", float(x), float(y), 0.3, {sim.scene.episode.source_receptacle_id: 0.1})
    assert frame.role == "random" and frame.base_pose == pytest.approx((x, y, 0.3))
    assert list(frame.visible) == [sim.scene.bodies[sim.scene.episode.source_receptacle_id].name]


def test_gt_candidates_are_the_cells_in_range_shuffled(sim: Sim, floor: P._Floor) -> None:
    surf = sim.scene.surfaces[sim.scene.episode.goal_receptacle_id]
    cand = P._gt_candidates(np.random.default_rng(1), floor, surf)
    d = np.hypot(floor.cells_xy[:, 0] - surf.center[0], floor.cells_xy[:, 1] - surf.center[1])
    lo, hi = P.gt_distance_range(max(surf.half_extents))
    assert sorted(cand.tolist()) == np.nonzero((d >= lo) & (d <= hi))[0].tolist()
    assert cand.tolist() != sorted(cand.tolist())


def test_best_gt_view_keeps_the_best_score_within_the_budgets(sim: Sim, shots: P._Shots, floor: P._Floor) -> None:
    ep = sim.scene.episode
    assert P._best_gt_view(shots, np.random.default_rng(2), floor, "goal", ep.goal_receptacle_id,
                           ep.target_object_id, max_renders=0) is None
    best = P._best_gt_view(shots, np.random.default_rng(2), floor, "source", ep.source_receptacle_id,
                           ep.target_object_id, max_renders=5)
    assert best is not None and 1 <= shots.renders <= 5
    score, frame = best
    vis = {sim.scene.bodies[ep.source_receptacle_id].name: 0.0, **frame.visible}
    assert frame.role == "source" and score >= min(vis[sim.scene.bodies[ep.source_receptacle_id].name], 0.3)


def test_gt_frame_falls_back_to_the_start_pose_and_notes_it(sim: Sim, shots: P._Shots, floor: P._Floor) -> None:
    notes: list[str] = []
    start = _start(sim)
    frame = P._gt_frame(shots, np.random.default_rng(0), floor, "goal", sim.scene.episode.goal_receptacle_id,
                        sim.scene.episode.target_object_id, start, 0, notes)
    assert frame.base_pose == pytest.approx(start.as_tuple()) and frame.role == "goal"
    assert notes == ["no candidate pose for the goal frame; used the start pose"] and shots.renders == 1


# --- random frames ----------------------------------------------------------------------------
def test_maybe_visible_looks_for_a_receptacle_in_the_field_of_view(sim: Sim, shots: P._Shots,
                                                                  floor: P._Floor) -> None:
    ep = sim.scene.episode
    rf = P._RandomFrames(shots, np.random.default_rng(0), floor, (ep.source_receptacle_id, ep.goal_receptacle_id), 6)
    bx, by, br = rf.discs[0]
    open_floor = P._Floor(floor.grid, floor.cells_xy, np.zeros_like(floor.walls))
    rf.floor = open_floor
    x, y = bx + br + 3.0, by
    rf.discs = [(bx, by, br)]
    assert rf._maybe_visible(x, y, math.pi)          # facing it
    assert not rf._maybe_visible(x, y, 0.0)          # back to it
    assert rf._maybe_visible(bx, by, 0.0)            # standing on it


def test_acceptable_views_show_no_receptacle_and_no_bare_wall(sim: Sim, shots: P._Shots, floor: P._Floor) -> None:
    ep = sim.scene.episode
    ids = (ep.source_receptacle_id, ep.goal_receptacle_id)
    rf = P._RandomFrames(shots, np.random.default_rng(0), floor, ids, 6)
    x, y = floor.cells_xy[0]
    img = shots.shoot(float(x), float(y), 0.0)
    wall = type(img)(img.rgb, np.full_like(img.depth, 0.5), np.full_like(img.seg, -1))
    deep = type(img)(img.rgb, np.full_like(img.depth, 5.0), np.full_like(img.seg, -1))
    none = {ids[0]: 0.0, ids[1]: 0.0}
    assert not rf._acceptable(deep, {ids[0]: 0.01, ids[1]: 0.0}, informative=False)
    assert not rf._acceptable(wall, none, informative=True) and rf._acceptable(wall, none, informative=False)
    assert rf._acceptable(deep, none, informative=True)


def test_blind_yaw_faces_a_far_point_without_a_receptacle_in_view(sim: Sim, shots: P._Shots,
                                                                  floor: P._Floor) -> None:
    ep = sim.scene.episode
    rf = P._RandomFrames(shots, np.random.default_rng(4), floor, (ep.source_receptacle_id, ep.goal_receptacle_id), 6)
    far = int(np.argmax(rf.rect_d))
    x, y = (float(v) for v in floor.cells_xy[far])
    yaws = [rf._blind_yaw(x, y) for _ in range(10)]
    assert any(yaw is not None for yaw in yaws)
    assert all(not rf._maybe_visible(x, y, yaw) for yaw in yaws if yaw is not None)
    rf.floor = P._Floor(floor.grid, np.array([[x, y]]), floor.walls)      # nowhere 2 m away to face
    assert rf._blind_yaw(x, y) is None


def test_random_frames_follow_the_rule_and_note_each_relaxation(sim: Sim, shots: P._Shots, floor: P._Floor) -> None:
    ep = sim.scene.episode
    ids = (ep.source_receptacle_id, ep.goal_receptacle_id)
    notes: list[str] = []
    frames = P._RandomFrames(shots, np.random.default_rng(3), floor, ids, 4).take(32, notes)
    assert len(frames) <= 4 and shots.renders <= 32 and all(f.role == "random" for f in frames)
    names = {sim.scene.bodies[i].name for i in ids}
    assert all(f.visible.get(n, 0.0) == 0.0 for f in frames for n in names)
    for i, a in enumerate(frames):
        assert all(math.hypot(a.base_pose[0] - b.base_pose[0], a.base_pose[1] - b.base_pose[1]) >= 0.3
                   for b in frames[:i])
    assert all(n.startswith("random frames: relaxed to") or n.startswith("only ") for n in notes)
    starved: list[str] = []
    assert P._RandomFrames(shots, np.random.default_rng(3), floor, ids, 4).take(0, starved) == []
    assert starved[-1].startswith("only 0 random frames met the rule") and len(starved) == 4
