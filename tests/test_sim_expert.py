"""The expert's episodes are the authors' samples: two searches, one driven approach per
phase asked along its trajectory, pick / place asked at the last two approach frames and the
arrival frame, their phase sentences as the history; ground-truth frames from touring poses,
floor distractors."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest

from owmm_logs.agent.backproject import project
from owmm_logs.agent.parse import Action
from owmm_logs.agent.types import GroundTruth
from owmm_logs.episode import Step
from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm import load_model
from recorders.pybullet_fetch.agent_loop import _LoopWatch, record_episode
from recorders.pybullet_fetch.expert import (
    HABITAT_FRAME_M,
    HABITAT_FRAME_RAD,
    habitat_frames,
)
from recorders.pybullet_fetch.planning import BaseState
from recorders.pybullet_fetch.premap import gt_distance_range
from recorders.pybullet_fetch.scenes import FLOOR, generate_layout
from recorders.pybullet_fetch.sim import Sim

SIZE = 192
T = TypeVar("T")


def _truth(s: Step) -> GroundTruth:
    """A step's ground truth (every step of an expert episode has one)."""
    assert s.ground_truth is not None
    return s.ground_truth


def _present(value: T | None) -> T:
    """`value`, which the log must hold."""
    assert value is not None
    return value


def _request(s: Step) -> dict[str, Any]:
    """A step's logged request record (every recorded step has one)."""
    assert s.request is not None
    return s.request


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("expert") / "test-000101.mcap"
    res = record_episode("test", 101, load_model("oracle"), path, width=SIZE, height=SIZE)
    assert res.outcome == "success", res.reason
    return path


def test_the_steps_are_the_authors_samples(episode: Path) -> None:
    with EpisodeReader(episode) as r:
        steps = list(r)
    kinds = [_truth(s).action for s in steps]
    n = len(kinds)
    # search, navigation…, pick × 3, search, navigation…, place × 3
    assert kinds[0] == "search_scene_frame" and kinds.count("search_scene_frame") == 2
    k = kinds.index("pick")
    assert kinds[k:k + 4] == ["pick"] * 3 + ["search_scene_frame"] and kinds[n - 3:] == ["place"] * 3
    assert set(kinds[1:k]) == {"nav_to_point"} and set(kinds[k + 4:n - 3]) == {"nav_to_point"}
    # no arm moves in a sample frame: only the arrival frame's decision moves it
    for i in list(range(k, k + 3)) + list(range(n - 3, n)):
        assert (steps[i].arm_trajectory is not None) == (i in (k + 2, n - 1)), i
    # every sample has an ego image of its own
    digests = [hashlib.sha256(_present(s.rgb_bytes)).hexdigest() for s in steps]
    assert len(set(digests)) == n


def test_navigation_labels_mark_the_base_further_along_the_trajectory(episode: Path) -> None:
    with EpisodeReader(episode) as r:
        steps = list(r)
    navs = [s for s in steps if _truth(s).action == "nav_to_point"]
    assert navs
    for s in navs:
        gt = _truth(s)
        assert gt.point is not None and gt.box is not None
        assert abs(gt.point[2]) < 1e-6                        # a base position, on the floor
        x1, y1, x2, y2 = gt.box
        assert 0 <= x1 < x2 <= 1000 and 0 <= y1 < y2 <= 1000
        assert x2 - x1 <= 20 / 512 * 1000 + 1 and y2 - y1 <= 20 / 512 * 1000 + 1      # a 20 px box
        uv = project(gt.point, _present(s.intrinsics), _present(s.camera_pose))
        assert uv is not None                                 # stepped back until in the image
        cx, cy = (x1 + x2) / 2 * SIZE / 1000, (y1 + y2) / 2 * SIZE / 1000
        if 10 * SIZE / 512 < uv[0] < SIZE - 10 * SIZE / 512 and 10 * SIZE / 512 < uv[1] < SIZE - 10 * SIZE / 512:
            assert math.hypot(cx - uv[0], cy - uv[1]) < 1.5
    # the robot reaches what the label marks: the next step starts where the point is
    for s in navs:
        nxt = steps[s.index + 1]
        if _truth(nxt).action == "nav_to_point":
            assert np.allclose(_present(nxt.base_pose)[:2, 3], _present(_truth(s).point)[:2], atol=1e-6)


def test_pick_and_place_boxes_are_the_object_and_the_receptacle_facing_it(episode: Path) -> None:
    with EpisodeReader(episode) as r:
        info = r.episode.extra
        steps = list(r)
    for kind, where in (("pick", "object_position"), ("place", "goal_position")):
        run = [s for s in steps if _truth(s).action == kind]
        assert len(run) == 3
        arrival = run[-1]
        base = _present(arrival.base_pose)
        target = np.asarray(info[where])
        bearing = math.atan2(target[1] - base[1, 3], target[0] - base[0, 3])
        yaw = math.atan2(base[1, 0], base[0, 0])
        assert abs(math.atan2(math.sin(bearing - yaw), math.cos(bearing - yaw))) <= 0.5    # turned to face it
        for s in run:
            x1, y1, x2, y2 = _present(_truth(s).box)
            if kind == "pick":         # the object's own box holds where the object is
                uv = project(target.tolist(), _present(s.intrinsics), _present(s.camera_pose))
                assert uv is not None
                u, v, _ = uv
                assert x1 <= u * 1000 / SIZE <= x2 and y1 <= v * 1000 / SIZE <= y2
            else:                      # the receptacle's visible box: large
                assert (x2 - x1) * (y2 - y1) > 100 * 100


def test_the_history_is_the_authors_phase_sentences(episode: Path) -> None:
    with EpisodeReader(episode) as r:
        steps = [(_truth(s).action, _request(s)["history"]) for s in r]
    k = [a for a, _ in steps].index("pick")
    # unchanged through the pick frames, and through the place frames
    assert len({h for a, h in steps[k:k + 3]}) == 1 and len({h for a, h in steps[-3:]}) == 1
    assert "getting closer" in steps[k][1] and "picked up" not in steps[k][1]
    assert "picked up" in steps[k + 3][1]
    # no sentence names the next action: "getting closer" comes before navigation and pick alike
    with EpisodeReader(episode) as r:
        gts = [_truth(s) for s in r]
    for gt in gts:    # the head-camera answers never speak of green points; the arm variant's do
        assert "green point" not in gt.extra["reasoning"]
        if gt.action in ("pick", "place"):
            assert "green points" in gt.extra["reasoning_arm"]
    for _, h in steps:
        for word in ("pick it", "place it", "reached", "moved", "search"):
            assert word not in h.lower()


def test_habitat_frames_are_one_frame_of_motion_apart() -> None:
    states = [BaseState(i, 0.01 * i, 0.0, 0.0, 0.2, 0.0) for i in range(100)]      # 0.99 m straight
    states += [BaseState(100 + i, 0.99, 0.0, 0.02 * (i + 1), 0.0, 0.4) for i in range(25)]   # a 0.5 rad turn
    states.append(BaseState(200, 0.99, 0.0, 0.5, 0.0, 0.0))                       # the stop: no motion
    frames = habitat_frames(states)
    assert frames[0] == 0 and frames[-1] == len(states) - 1
    assert len(frames) == len(set(frames))
    expected = 0.99 / HABITAT_FRAME_M + 0.5 / HABITAT_FRAME_RAD
    assert abs(len(frames) - 1 - expected) <= 1.0
    poses = {(states[i].x, states[i].yaw) for i in frames}
    assert len(poses) == len(frames)                # never two frames of one pose


def _act(kind: str, frame: int | None = None) -> Action:
    return Action(valid=True, kind=kind, frame=frame, box=None if frame else (0.0, 0.0, 10.0, 10.0))


def test_the_dead_loop_detector_sees_cycles_repeats_and_back_and_forth() -> None:
    w = _LoopWatch()       # search → nav → search of the same frame: a cycle
    assert w.see(_act("search_scene_frame", 3), (0, 0), False) is None
    assert w.see(_act("nav_to_point"), (1, 0), False) is None
    assert "cycle" in _present(w.see(_act("search_scene_frame", 3), (0, 0), False))
    w = _LoopWatch()       # the same place three times, standing still
    assert w.see(_act("nav_to_point"), (1, 0), True) is None
    assert w.see(_act("place"), (1, 0), True) is None and w.see(_act("place"), (1, 0), True) is None
    assert "without the robot getting anywhere" in _present(w.see(_act("place"), (1, 0), True))
    w = _LoopWatch()       # back and forth between two poses
    out = [w.see(_act("nav_to_point"), ((i % 2) * 2.0, 0.0), False) for i in range(6)]
    assert out[:5] == [None] * 5 and "back and forth" in _present(out[5])
    w = _LoopWatch()       # an approach making progress is no loop
    assert all(w.see(_act("nav_to_point"), (0.5 * i, 0.0), False) is None for i in range(8))


def test_the_head_keeps_the_driving_tilt(episode: Path) -> None:
    with EpisodeReader(episode) as r:
        tilt = r.episode.extra["head_tilt_rad"]
        heads = [_present(s.joint_state).as_dict() for s in r]
    assert 0.2 <= tilt <= 0.75
    for js in heads:
        assert js["head_pan_joint"] == pytest.approx(0.0, abs=1e-6)
        assert js["head_tilt_joint"] == pytest.approx(tilt, abs=1e-6)


def test_ground_truth_frames_are_touring_poses_at_a_spread_of_distances() -> None:
    distances = []
    for seed in range(3):
        with Sim("test", seed, width=96, height=96) as sim:
            pm = sim.premap()
            for idx, rid in ((pm.source_index, sim.scene.episode.source_receptacle_id),
                             (pm.goal_index, sim.scene.episode.goal_receptacle_id)):
                f, surf = pm.frame(idx), sim.scene.surfaces[rid]
                lo, hi = gt_distance_range(max(surf.half_extents))
                d = math.hypot(f.base_pose[0] - surf.center[0], f.base_pose[1] - surf.center[1])
                assert lo - 0.05 <= d <= hi + 0.05
                distances.append(d)
            # every frame, ground truth or random, is taken with the driving head: no tell
            assert all(f.head == pytest.approx((0.0, sim.head_tilt)) for f in pm.frames)
    assert max(distances) - min(distances) > 0.8


def test_scenes_have_distractors_on_the_open_floor() -> None:
    floors = [sum(o.receptacle == FLOOR for o in generate_layout("test", s).objects) for s in range(10)]
    assert all(1 <= n <= 3 for n in floors)
    with Sim("test", 0, width=64, height=64) as sim:
        on_floor = [i for i in sim.scene.object_ids if sim.scene.position(i)[2] < 0.2]
        assert on_floor and sim.scene.episode.target_object_id not in on_floor


class LiteralOracle:
    """The oracle's answers under another name: executed literally by the planners, not
    driven as the expert."""

    model_id = "literal-oracle"
    decoding: dict = {}

    def __init__(self) -> None:
        from owmm_logs.vlm.oracle import OracleModel
        self.oracle = OracleModel()

    def answer(self, request):
        return self.oracle.answer(request)

    def close(self) -> None:
        pass


def test_another_model_is_executed_literally_and_the_expert_replans(tmp_path: Path) -> None:
    path = tmp_path / "literal.mcap"
    res = record_episode("test", 101, LiteralOracle(), path, width=128, height=128)
    assert res.outcome == "success", res.reason
    with EpisodeReader(path) as r:
        steps = list(r)
    kinds = [_truth(s).action for s in steps]
    # its first pick answer picks at once (no expert drive to the arrival frame)
    k = kinds.index("pick")
    assert steps[k].arm_trajectory is not None and kinds[k + 1] == "search_scene_frame"
    # its history is its own summarization
    assert _request(steps[1])["history"] == _truth(steps[0]).extra["summarization"]
