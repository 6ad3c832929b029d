"""The arm's reachable workspace, the green points of a view, drawing and counting them,
and the arm-workspace prompt variant."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from owmm_logs import contract
from owmm_logs.agent import (
    ARM_WORKSPACE_PARAGRAPH,
    ARM_WORKSPACE_PROMPT_VERSION,
    PROMPT_VERSION,
    PromptImage,
    build_prompt,
    check_request_drift,
    prompt_from_record,
    request_record,
    task_instruction,
    unproject,
)
from owmm_logs.agent.green_points import (
    GREEN,
    box_norm_to_xywh_px,
    can_pick,
    can_place,
    count_points_in_box,
    count_points_in_norm_box,
    dot_radius,
    draw_green_points,
    relabel_navigation,
)
from owmm_logs.geometry import Intrinsics, planar_pose
from recorders.pybullet_fetch import workspace as W
from recorders.pybullet_fetch.planning.arm import ARM_REACH, reach_check, solve_ik
from recorders.pybullet_fetch.robot import FetchRobot

TABLE_Z = 0.75


@pytest.fixture(scope="module")
def ws() -> W.ArmWorkspace:
    return W.arm_workspace()


# --- the workspace -------------------------------------------------------------------------
def test_vectorised_fk_matches_pybullet() -> None:
    rng = np.random.default_rng(7)
    ranges = W.joint_ranges()
    q = ranges[:, 0] + (ranges[:, 1] - ranges[:, 0]) * rng.random((12, len(W.WORKSPACE_JOINTS)))
    links = W.arm_link_positions(q)
    client = p.connect(p.DIRECT)
    try:
        robot = FetchRobot(client)
        for k, row in enumerate(q):
            robot.set_joint_positions(dict(zip(W.WORKSPACE_JOINTS, row)))
            for link in ("shoulder_lift_link", "elbow_flex_link", "wrist_flex_link", "gripper_link"):
                np.testing.assert_allclose(links[link][k], robot.link_pose(link)[:3, 3], atol=1e-6)
    finally:
        p.disconnect(client)


@pytest.mark.parametrize("point", [(0.5, 0.0, TABLE_Z), (0.7, 0.0, TABLE_Z), (0.6, 0.25, TABLE_Z),
                                   (0.6, -0.25, TABLE_Z), (0.4, 0.0, 0.9), (0.6, 0.0, 0.45)])
def test_points_in_front_at_table_height_are_reachable(ws: W.ArmWorkspace, point) -> None:
    assert ws.contains(np.array(point))[0]


@pytest.mark.parametrize("point", [
    (-0.45, 0.0, TABLE_Z), (-0.35, 0.5, TABLE_Z), (-0.35, -0.5, TABLE_Z),   # behind the robot
    (0.3, 0.0, 2.5), (0.0, 0.0, 2.4),                                       # above it
    (3.0, 0.0, TABLE_Z), (0.0, 3.0, TABLE_Z), (1.4, 0.0, TABLE_Z),           # too far
    (0.1, 0.0, 0.2), (-0.1, 0.0, 0.7),                                      # inside its own body
    (0.6, 0.0, -0.2),                                                       # under the floor
])
def test_points_behind_above_far_or_inside_are_not(ws: W.ArmWorkspace, point) -> None:
    assert not ws.contains(np.array(point))[0]


def test_nothing_reachable_beyond_the_arm_or_behind_the_torso(ws: W.ArmWorkspace) -> None:
    idx = np.argwhere(ws.occupied)
    centres = ws.origin + (idx + 0.5) * ws.voxel
    client = p.connect(p.DIRECT)
    try:
        robot = FetchRobot(client)
        # every reachable voxel is within the arm's reach (up to a voxel's diagonal)
        worst = max(reach_check(robot, c)[1] for c in centres[::97])
    finally:
        p.disconnect(client)
    assert worst <= ARM_REACH + ws.voxel * math.sqrt(3)
    assert centres[:, 0].min() > -0.25            # the torso's back is at x ≈ −0.21
    assert 2.0 < ws.volume_m3 < 6.0


def test_reachable_voxels_are_reachable_by_our_ik(ws: W.ArmWorkspace) -> None:
    idx = np.argwhere(ws.occupied)
    centres = ws.origin + (idx + 0.5) * ws.voxel
    at_table = centres[np.abs(centres[:, 2] - TABLE_Z) < ws.voxel]
    sample = at_table[np.random.default_rng(3).choice(len(at_table), 15, replace=False)]
    client = p.connect(p.DIRECT)
    try:
        robot = FetchRobot(client)
        ok = [solve_ik(robot, c, tol=0.03).ok for c in sample]
    finally:
        p.disconnect(client)
    assert sum(ok) >= 14


def test_the_workspace_is_deterministic_and_cached(ws: W.ArmWorkspace) -> None:
    a = W.build_arm_workspace(samples=30_000)
    b = W.build_arm_workspace(samples=30_000)
    assert np.array_equal(a.origin, b.origin) and np.array_equal(a.occupied, b.occupied)
    assert W.arm_workspace() is ws
    assert not ws.occupied.flags.writeable


def test_map_points_follow_the_base_pose(ws: W.ArmWorkspace) -> None:
    base = (2.0, -1.0, math.pi / 2)                         # facing +y in the map
    ahead = planar_pose(*base) @ np.array([0.6, 0.0, TABLE_Z, 1.0])
    behind = planar_pose(*base) @ np.array([-0.6, 0.0, TABLE_Z, 1.0])
    assert ws.contains_map(np.array([ahead[:3], behind[:3]]), base).tolist() == [True, False]


# --- green points of a view -------------------------------------------------------------------
def _table_view(width: int = 128, height: int = 128):
    """A camera 1.1 m up at the base, pitched 45° down, over a table top at TABLE_Z that
    ends 1.6 m ahead (beyond it: nothing, depth 0). Base at the origin, facing +x."""
    k = Intrinsics.from_fov(width, height, 90.0)
    pitch = math.radians(45.0)
    # optical frame: z forward (pitched down), x right (−y of the base), y down
    z_ax = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    x_ax = np.array([0.0, -1.0, 0.0])
    y_ax = np.cross(z_ax, x_ax)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x_ax, y_ax, z_ax, (0.1, 0.0, 1.1)
    cols, rows = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    rays = np.stack([(cols - k.cx) / k.fx, (rows - k.cy) / k.fy, np.ones_like(cols)], axis=-1) @ t[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (TABLE_Z - 1.1) / rays[..., 2]                  # ray parameter = optical depth (z = 1)
    hit_x = 0.1 + s * rays[..., 0]
    depth = np.where((s > 0) & (hit_x < 1.6), s, 0.0).astype(np.float32)
    return depth, k, t


def test_grid_spacing_scales_with_resolution() -> None:
    assert W.grid_spacing(512) == 16 and W.grid_spacing(128) == 4 and W.grid_spacing(1024) == 32
    g = W.pixel_grid(512, 512)
    assert len(g) == 32 * 32 and g[:2].tolist() == [[8, 8], [24, 8]]
    assert len(W.pixel_grid(128, 128)) == 32 * 32


def test_green_points_are_the_reachable_grid_pixels(ws: W.ArmWorkspace) -> None:
    depth, k, t = _table_view()
    base = (0.0, 0.0, 0.0)
    px = W.green_points(depth, k, t, base)
    assert px.dtype == np.int64 and px.ndim == 2 and px.shape[1] == 2 and len(px) > 20
    # sorted by row, then column
    order = np.lexsort((px[:, 0], px[:, 1]))
    assert np.array_equal(order, np.arange(len(px)))
    # the same as a pixel-by-pixel check through back_project's unproject
    expected = []
    for col, row in W.pixel_grid(k.width, k.height).tolist():
        z = float(depth[row, col])
        if z > 0 and ws.contains(np.array(unproject(col + 0.5, row + 0.5, z, k, t)))[0]:
            expected.append((col, row))
    assert [tuple(v) for v in px.tolist()] == expected
    # some valid table pixels are out of reach, and none without depth is green
    assert (depth[W.pixel_grid(128, 128)[:, 1], W.pixel_grid(128, 128)[:, 0]] > 0).sum() > len(px)
    assert np.all(depth[px[:, 1], px[:, 0]] > 0)
    # deterministic
    assert np.array_equal(px, W.green_points(depth.copy(), k, t.copy(), base))


def test_green_points_follow_the_base_and_honour_the_mask() -> None:
    depth, k, t = _table_view()
    px = W.green_points(depth, k, t, (0.0, 0.0, 0.0))
    # the same view with the base 3 m away: nothing is reachable
    assert len(W.green_points(depth, k, t, (-3.0, 0.0, 0.0))) == 0
    # both expressed in a moved map frame: the same pixels
    m = planar_pose(1.5, -2.0, 0.7)
    moved = W.green_points(depth, k, m @ t, (1.5, -2.0, 0.7))
    assert np.array_equal(px, moved)
    mask = np.zeros(depth.shape, bool)
    mask[:, : k.width // 2] = True
    kept = W.green_points(depth, k, t, (0.0, 0.0, 0.0), exclude=mask)
    assert len(kept) and np.all(kept[:, 0] >= k.width // 2)
    assert {tuple(v) for v in kept.tolist()} == {tuple(v) for v in px.tolist() if v[0] >= k.width // 2}
    with pytest.raises(ValueError):
        W.green_points(depth[:10], k, t, (0.0, 0.0, 0.0))


# --- drawing and counting ---------------------------------------------------------------------
def test_counting_in_a_box_is_inclusive() -> None:
    pts = np.array([[10, 10], [20, 10], [10, 20], [20, 20], [15, 15],      # corners and centre
                    [9, 15], [21, 15], [15, 9], [15, 21], [30, 30]])       # just outside
    assert count_points_in_box(pts, [10, 10, 10, 10]) == 5
    assert count_points_in_box(pts, [10, 10, 0, 0]) == 1                   # a point box
    assert count_points_in_box(pts, [9, 9, 12, 12]) == 9
    assert count_points_in_box(pts, [0, 0, 100, 100]) == 10
    assert count_points_in_box(np.zeros((0, 2), int), [0, 0, 100, 100]) == 0
    assert count_points_in_box([], [0, 0, 100, 100]) == 0


def test_boxes_in_0_1000_become_the_authors_pixel_boxes() -> None:
    assert box_norm_to_xywh_px((100, 200, 300, 400), (512, 512)) == (51, 102, 102, 102)
    assert box_norm_to_xywh_px((300, 400, 100, 200), (512, 512)) == (51, 102, 102, 102)
    assert box_norm_to_xywh_px((0, 0, 1000, 1000), Intrinsics.from_fov(128, 96, 90.0)) == (0, 0, 128, 96)
    pts = np.array([[51, 102], [153, 204], [50, 102], [154, 204], [100, 150]])
    assert count_points_in_norm_box(pts, (100, 200, 300, 400), (512, 512)) == 3


def test_the_authors_thresholds() -> None:
    assert not can_pick(0) and can_pick(1)
    assert not can_place(12) and can_place(13)
    assert relabel_navigation("nav_to_point", holding=False, object_points=1) == "pick"
    assert relabel_navigation("nav_to_point", holding=False, object_points=0, goal_points=50) == "nav_to_point"
    assert relabel_navigation("nav_to_point", holding=True, goal_points=5) == "nav_to_point"
    assert relabel_navigation("nav_to_point", holding=True, object_points=9, goal_points=6) == "place"
    assert relabel_navigation("search_scene_frame", holding=False, object_points=9) == "search_scene_frame"


def test_drawing_changes_only_pixels_near_the_points() -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 200, (96, 128, 3), dtype=np.uint8)      # never pure green
    before = rgb.copy()
    pts = np.array([[10, 10], [64, 48], [127, 95], [0, 50]])
    out = draw_green_points(rgb, pts, radius=3)
    assert np.array_equal(rgb, before) and out is not rgb and out.shape == rgb.shape
    changed = np.argwhere(np.any(out != rgb, axis=2))             # (row, col)
    d = np.min(np.hypot(changed[:, 1, None] - pts[None, :, 0], changed[:, 0, None] - pts[None, :, 1]), axis=1)
    assert len(changed) and d.max() <= 3 + 0.5
    assert np.all(out[changed[:, 0], changed[:, 1]] == GREEN)
    for col, row in pts:
        assert tuple(out[row, col]) == GREEN
        for dc, dr in ((3, 0), (-3, 0), (0, 3), (0, -3)):          # filled out to the radius
            c, r = col + dc, row + dr
            if 0 <= c < 128 and 0 <= r < 96:
                assert tuple(out[r, c]) == GREEN
    assert dot_radius(512) == 4 and dot_radius(128) == 1 and dot_radius(1024) == 8
    assert np.array_equal(draw_green_points(rgb, np.zeros((0, 2), int)), rgb)


# --- the prompt variant -----------------------------------------------------------------------
def _images() -> tuple[list[PromptImage], PromptImage]:
    scene = [PromptImage(bytes([i]) * 12, "png", "scene", i, contract.SCENE_IMAGES, 1000 + i) for i in range(1, 9)]
    return scene, PromptImage(b"ego" * 5, "png", "ego", 9, contract.RGB, 5_000_000)


def test_the_arm_workspace_prompt_has_the_paragraph_where_the_authors_put_it() -> None:
    scene, ego = _images()
    task = task_instruction("the apple", "sofa", "table")
    plain = build_prompt(task, scene, ego, "h")
    arm = build_prompt(task, scene, ego, "h", arm_workspace=True)
    assert ARM_WORKSPACE_PARAGRAPH not in plain.text and "green points" not in plain.text
    assert plain.version == PROMPT_VERSION and arm.version == ARM_WORKSPACE_PROMPT_VERSION
    assert plain == build_prompt(task, scene, ego, "h", arm_workspace=False)
    anchor = ("Robot's current view is: Image-9:<image>.If you can find the position that you should "
              "navigate to, pick or place,you should output your action information.\n")
    assert anchor + ARM_WORKSPACE_PARAGRAPH + "\nBesides,you need to explain" in arm.text
    assert arm.text.replace(ARM_WORKSPACE_PARAGRAPH + "\n", "") == plain.text
    assert arm.fingerprint != plain.fingerprint
    # a logged arm-workspace request rebuilds as itself
    record = request_record(arm, 0, "m", {})
    assert check_request_drift(record, prompt_from_record(record, list(arm.images))) == []
    assert "prompt template" in check_request_drift(record, plain)


# --- end to end, in the simulator -------------------------------------------------------------
def test_green_points_in_the_simulator_fall_on_near_surfaces_only() -> None:
    from recorders.pybullet_fetch.sim import Sim

    with Sim("test", 101, width=128, height=128) as sim:
        for phase in ("start", "at the object"):
            if phase != "start":
                obj = sim.object_position()
                sim.navigate(sim.plan_base_to(obj))
                sim.look_at(obj)
            rgb, depth, seg = sim.render()
            own = seg == sim.robot.body_id
            px = W.green_points(depth, sim.intrinsics, sim.camera_pose(), sim.base_pose(), exclude=own)
            assert np.array_equal(px, W.green_points(depth, sim.intrinsics, sim.camera_pose(), sim.base_pose(),
                                                     exclude=own))
            green = {tuple(v) for v in px.tolist()}
            assert len(green) > 0
            # every grid pixel with depth: green only if its surface point is within reach of
            # the shoulder (up to a voxel), never when it is clearly beyond
            far = 0
            for col, row in W.pixel_grid(128, 128).tolist():
                if depth[row, col] <= 0:
                    assert (col, row) not in green
                    continue
                pt = unproject(col + 0.5, row + 0.5, float(depth[row, col]), sim.intrinsics, sim.camera_pose())
                dist = reach_check(sim.robot, pt)[1]
                if (col, row) in green:
                    assert dist <= ARM_REACH + 0.07 and not own[row, col]
                elif dist > ARM_REACH + 0.1:
                    far += 1
            if phase == "start":
                assert far > 100              # the room beyond the arm's reach is in view, not green
        # next to the object, the object has green points: the arm can pick it, and does
        target = sim.scene.episode.target_object_id
        rows, cols = np.nonzero(seg == target)
        box = (cols.min(), rows.min(), cols.max() - cols.min(), rows.max() - rows.min())
        assert can_pick(count_points_in_box(px, box))
        drawn = draw_green_points(rgb, px)
        assert np.all(drawn[px[:, 1], px[:, 0]] == GREEN)
        # the workspace is a voxel grid: a green point may lie up to a voxel beyond the arm's
        # analytic reach, where IK rightly refuses; every one inside it is solved
        solved = []
        for col, row in px[:: max(1, len(px) // 6)].tolist():
            pt = unproject(col + 0.5, row + 0.5, float(depth[row, col]), sim.intrinsics, sim.camera_pose())
            inside, dist = reach_check(sim.robot, pt)
            assert dist <= ARM_REACH + 0.07
            ok = solve_ik(sim.robot, pt).ok
            assert ok or not inside
            solved.append(ok)
        assert sum(solved) * 2 >= len(solved)
