"""Occupancy grid, base planning and following, arm IK, suction pick/place, pre-mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from recorders.pybullet_fetch.occupancy import FREE, OCCUPIED, UNKNOWN
from recorders.pybullet_fetch.planning import (
    LENIENT_GRASP_RADIUS,
    MAX_LINEAR_ACCEL,
    STRICT_GRASP_RADIUS,
    solve_ik,
)
from recorders.pybullet_fetch.premap import MIN_RANDOM_DISTANCE
from recorders.pybullet_fetch.robot import (
    MAX_ANGULAR_VELOCITY,
    MAX_LINEAR_VELOCITY,
    ROBOT_RADIUS,
)
from recorders.pybullet_fetch.sim import Sim


def small_sim(seed: int = 7, split: str = "train") -> Sim:
    return Sim(split, seed, width=96, height=96)


def clearance_at(grid, xy) -> float:
    r, c = grid.world_to_cell(*xy)
    return float(grid.clearance()[r, c])


# ---- occupancy ---------------------------------------------------------------------------------
def test_occupancy_grid_marks_walls_furniture_and_free_space():
    with small_sim() as sim:
        g = sim.occupancy
        assert g.resolution == 0.05 and g.data.dtype == np.int8
        ros = g.to_ros()
        assert (ros["width"], ros["height"]) == (g.cols, g.rows) and len(ros["data"]) == g.rows * g.cols
        lay = sim.scene.layout
        for w in lay.walls:
            assert g.data[g.world_to_cell(w.center[0], w.center[1])] == OCCUPIED
        for r in lay.receptacles:
            assert g.data[g.world_to_cell(r.x, r.y)] == OCCUPIED
        x, y, _ = sim.base_pose()
        assert g.data[g.world_to_cell(x, y)] == FREE
        assert not g.inside(*g.world_to_cell(-5.0, -5.0))        # beyond the house: off the grid
        assert g.data[0, 0] == UNKNOWN
        for row, col in ((3, 4), (10, 20)):
            assert g.world_to_cell(*g.cell_to_world(row, col)) == (row, col)
        assert g.walls is not None and g.walls.sum() > 0


# ---- base --------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [3, 7, 11])
def test_base_path_avoids_obstacles_and_faces_the_target(seed):
    with small_sim(seed) as sim:
        target = sim.object_position()
        plan = sim.plan_base_to(target)
        assert plan.ok, plan.reason
        assert plan.within_reach
        path = plan.path
        assert np.allclose(path[0], sim.base_pose()[:2])
        # densely along every segment: clear of obstacles by the robot radius (± one cell)
        for a, b in zip(path[:-1], path[1:]):
            for t in np.linspace(0, 1, max(2, int(np.hypot(*(b - a)) / 0.02))):
                assert clearance_at(sim.occupancy, a + (b - a) * t) >= ROBOT_RADIUS - 0.05
        gx, gy, gyaw = plan.goal
        d = math.hypot(target[0] - gx, target[1] - gy)
        assert 0.45 - 0.01 <= d <= 0.95 + 0.01
        assert abs(math.remainder(math.atan2(target[1] - gy, target[0] - gx) - gyaw, 2 * math.pi)) < 1e-6


def test_following_stays_within_the_velocity_limits():
    with small_sim(11) as sim:
        plan = sim.plan_base_to(sim.goal_position())
        assert plan.ok and plan.length > 1.0
        t0 = sim.time_ns
        states = list(sim.follow(plan))
        assert len(states) > 20 and states[-1].done
        dt = sim.tick_ns
        assert sim.tick_ns == 50_000_000                    # 20 Hz
        prev = None
        for s in states:
            assert abs(s.v) <= MAX_LINEAR_VELOCITY + 1e-9 and abs(s.w) <= MAX_ANGULAR_VELOCITY + 1e-9
            assert clearance_at(sim.occupancy, (s.x, s.y)) >= ROBOT_RADIUS - 0.1
            if prev is not None:
                assert s.t_ns - prev.t_ns == dt
                step = math.hypot(s.x - prev.x, s.y - prev.y)
                assert step / (dt / 1e9) <= MAX_LINEAR_VELOCITY + 1e-6
                assert abs(math.remainder(s.yaw - prev.yaw, 2 * math.pi)) / (dt / 1e9) <= MAX_ANGULAR_VELOCITY + 1e-6
                if not s.done:
                    assert abs(s.v - prev.v) <= MAX_LINEAR_ACCEL * dt / 1e9 + 1e-9
            prev = s
        assert states[0].t_ns == t0 + dt and sim.time_ns == states[-1].t_ns
        gx, gy, gyaw = plan.goal
        assert math.hypot(states[-1].x - gx, states[-1].y - gy) < 0.06
        assert abs(math.remainder(states[-1].yaw - gyaw, 2 * math.pi)) < 0.05
        assert sim.base_distance_to(sim.goal_position()) < 1.0


def test_unreachable_base_goals_fail_cleanly():
    with small_sim() as sim:
        plan = sim.plan_base_to((-30.0, -30.0, 0.5))
        assert not plan.ok and plan.reason
        assert list(sim.follow(plan)) == [] and sim.time_ns == 0
        # just outside the house's south wall: free space starts inside it, beyond the snap radius
        wall = min(sim.scene.layout.walls, key=lambda w: w.center[1])
        plan = sim.plan_base_to_pose((wall.center[0], wall.center[1] - wall.half[1] - 0.6, 0.0))
        assert not plan.ok and "free space" in plan.reason


# ---- arm and grasp -------------------------------------------------------------------------------
def _go_to(sim, point):
    plan = sim.plan_base_to(point)
    assert plan.ok, plan.reason
    sim.navigate(plan)


def test_pick_within_radius_then_place_on_the_goal():
    with small_sim(3) as sim:
        ep = sim.scene.episode
        obj = sim.object_position()
        _go_to(sim, obj)
        t0 = sim.time_ns
        res = sim.pick(obj, radius=STRICT_GRASP_RADIUS)
        assert res.ok, res.reason
        assert res.object_id == ep.target_object_id == sim.held_object
        assert res.distance <= STRICT_GRASP_RADIUS
        stamps = [t for t, _ in res.states]
        assert stamps[0] > t0 and np.all(np.diff(stamps) == sim.tick_ns) and sim.time_ns == stamps[-1]
        assert res.trajectory is not None and len(res.trajectory) == len(res.states) + 1
        assert res.trajectory.joint_names[0] == "torso_lift_joint"
        # the object travels with the gripper
        ee = sim.robot.ee_pose()[:3, 3]
        assert np.linalg.norm(sim.object_position() - ee) < 0.2
        goal = sim.goal_position()
        _go_to(sim, goal)
        assert np.linalg.norm(sim.object_position() - sim.robot.ee_pose()[:3, 3]) < 0.2
        placed = sim.place(goal)
        assert placed.ok, placed.reason
        assert sim.held_object == -1
        assert placed.receptacle_id == ep.goal_receptacle_id
        lo, _ = sim.scene.aabb(ep.target_object_id)
        assert lo[2] == pytest.approx(sim.scene.surfaces[ep.goal_receptacle_id].z, abs=0.01)
        assert sim.object_to_goal_distance() < 0.85                 # the paper's strict success
        assert not sim.place(goal).ok                                # nothing held any more


def test_pick_outside_the_radius_fails_and_the_lenient_radius_grasps():
    with small_sim(5) as sim:
        obj = sim.object_position()
        _go_to(sim, obj)
        bx, by, _ = sim.base_pose()
        toward = np.array([bx - obj[0], by - obj[1]])
        point = obj + np.append(toward / np.linalg.norm(toward) * 0.28, 0.0)   # 28 cm short of the object
        res = sim.pick(point, radius=STRICT_GRASP_RADIUS)
        assert not res.ok and "no object within 0.15 m" in res.reason
        assert sim.held_object == -1 and res.states                          # the arm did move
        res = sim.pick(point, radius=LENIENT_GRASP_RADIUS)
        assert res.ok, res.reason
        assert STRICT_GRASP_RADIUS < res.distance <= LENIENT_GRASP_RADIUS
        assert sim.held_object == res.object_id


def test_unreachable_arm_target_fails_cleanly():
    with small_sim() as sim:
        q0, t0 = sim.robot.joint_positions(), sim.time_ns
        x, y, yaw = sim.base_pose()
        far = (x + 3.0 * math.cos(yaw), y + 3.0 * math.sin(yaw), 0.8)
        res = sim.pick(far)
        assert not res.ok and "out of reach" in res.reason
        assert res.states == () and sim.time_ns == t0 and sim.robot.joint_positions() == q0
        assert not solve_ik(sim.robot, (x, y, 2.9)).ok                        # far above the head
        near = (x + 0.7 * math.cos(yaw), y + 0.7 * math.sin(yaw), 0.75)
        ik = solve_ik(sim.robot, near)
        assert ik.ok and ik.error < 0.02 and ik.oriented
        assert sim.robot.joint_positions() == q0                              # IK leaves the state alone


# ---- pre-mapping and a whole oracle episode ----------------------------------------------------------
def test_premap_is_deterministic():
    a, b = small_sim(9), small_sim(9)
    try:
        pa, pb = a.premap(), b.premap()
        assert (pa.source_index, pa.goal_index) == (pb.source_index, pb.goal_index)
        for fa, fb in zip(pa.frames, pb.frames):
            assert fa.base_pose == fb.base_pose and np.array_equal(fa.rgb, fb.rgb)
        assert a.base_pose() == pytest.approx(a.scene.robot_start)            # the robot was put back
    finally:
        a.close()
        b.close()


def test_oracle_episode_at_512_follows_the_premap_rule():
    """(Its wall time is measured by bench/bench_sim.py.)"""
    with Sim("train", 3) as sim:
        assert (sim.intrinsics.width, sim.intrinsics.height) == (512, 512)
        assert sim.intrinsics.hfov_deg == pytest.approx(90.0)
        pm = sim.premap()
        assert [f.index for f in pm.frames] == list(range(1, 9))
        roles = [f.role for f in pm.frames]
        assert roles.count("source") == 1 and roles.count("goal") == 1 and roles.count("random") == 6
        assert pm.frame(pm.source_index).role == "source" and pm.frame(pm.goal_index).role == "goal"
        ep = sim.scene.episode
        src, goal = sim.scene.surfaces[ep.source_receptacle_id], sim.scene.surfaces[ep.goal_receptacle_id]
        assert pm.frame(pm.source_index).visible[src.name] >= 0.02
        assert pm.frame(pm.goal_index).visible[goal.name] >= 0.02
        for f in pm.frames:
            assert f.rgb.shape == (512, 512, 3) and f.camera_pose.shape == (4, 4)
            if f.role == "random":
                assert f.visible[src.name] == 0 and f.visible[goal.name] == 0
                for s in (src, goal):
                    assert s.distance((*f.base_pose[:2], s.z)) >= MIN_RANDOM_DISTANCE
        # the oracle: one render per step, as an agent loop would do
        steps = 0
        sim.render()
        for target, act in ((sim.object_position(), "pick"), (sim.goal_position(), "place")):
            plan = sim.plan_base_to(target)
            assert plan.ok
            for _state in sim.follow(plan):
                pass
            sim.look_at(target)
            sim.render()
            res = sim.pick(target) if act == "pick" else sim.place(target)
            assert res.ok, res.reason
            sim.render()
            steps += 2
        assert sim.object_to_goal_distance() < 0.85
