"""The expert's episodes look like the paper's data: hops to floor waypoints, no re-aimed
head, staged picks and places, ground-truth frames from touring poses, floor distractors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from owmm_logs.agent.backproject import back_project
from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm import load_model
from recorders.pybullet_fetch.agent_loop import record_episode
from recorders.pybullet_fetch.planning import MANIP_STAGES
from recorders.pybullet_fetch.premap import gt_distance_range
from recorders.pybullet_fetch.scenes import FLOOR, generate_layout
from recorders.pybullet_fetch.sim import Sim

MAX_HOP = 1.0


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("expert") / "test-000101.mcap"
    res = record_episode("test", 101, load_model("oracle"), path, width=192, height=192, max_hop_m=MAX_HOP)
    assert res.outcome == "success", res.reason
    return path


def test_navigation_hops_to_floor_waypoints_within_the_longest_hop(episode: Path) -> None:
    with EpisodeReader(episode) as r:
        assert r.episode.extra["max_hop_m"] == MAX_HOP
        navs = [s for s in r if s.ground_truth is not None and s.ground_truth.action == "nav_to_point"]
    assert len(navs) >= 3                    # an approach is asked several times
    for s in navs:
        point = np.asarray(s.ground_truth.point)
        assert abs(point[2]) < 1e-6          # on the floor, never the target itself
        base = s.base_pose[:3, 3]
        # a hop runs along the path, so its straight distance is at most its length
        assert math.hypot(*(point[:2] - base[:2])) <= MAX_HOP + 1e-6
        x1, y1, x2, y2 = s.ground_truth.box
        assert 0 <= x1 < x2 <= 1000 and 0 <= y1 < y2 <= 1000
        # what the view shows at the label is the floor too (not a distractor or furniture)
        hit = back_project(s.ground_truth.box, s.depth, s.intrinsics, s.camera_pose)
        assert hit.valid and abs(hit.point[2]) < 0.05


def test_the_head_keeps_the_driving_tilt(episode: Path) -> None:
    with EpisodeReader(episode) as r:
        tilt = r.episode.extra["head_tilt_rad"]
        heads = [s.joint_state.as_dict() for s in r]
    assert 0.2 <= tilt <= 0.75
    for js in heads:
        assert js["head_pan_joint"] == pytest.approx(0.0, abs=1e-6)
        assert js["head_tilt_joint"] == pytest.approx(tilt, abs=1e-6)


def test_picks_and_places_span_three_steps_and_targets_are_not_centred(episode: Path) -> None:
    with EpisodeReader(episode) as r:
        steps = [(s.ground_truth.action, s.outcome, s.ground_truth.box) for s in r]
    for kind in ("pick", "place"):
        run = [(out, box) for a, out, box in steps if a == kind]
        assert [out for out, _ in run] == ["in_progress"] * (MANIP_STAGES - 1) + ["ok"]
    centres = [((b[0] + b[2]) / 2, (b[1] + b[3]) / 2) for a, _, b in steps if a in ("pick", "place")]
    # where it stood, not aimed: on average far from the centre
    assert sum(math.hypot(x - 500, y - 500) for x, y in centres) / len(centres) > 100


def test_another_answer_mid_pick_stows_the_arm() -> None:
    with Sim("test", 101, width=96, height=96) as sim:
        obj = sim.object_position()
        plan = sim.plan_base_to(obj)
        sim.navigate(plan)
        first = sim.pick_stage(obj)
        assert first.ok and not first.complete and sim.manipulator.in_progress == "pick"
        stowed = sim.stow_arm()
        assert stowed is not None and sim.manipulator.in_progress is None and sim.held_object < 0
        assert sim.stow_arm() is None
        for _ in range(MANIP_STAGES - 1):
            assert not sim.pick_stage(obj).complete
        last = sim.pick_stage(obj)
        assert last.complete and last.ok and sim.held_object == sim.scene.episode.target_object_id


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


class InterruptingModel:
    """The oracle, except that in the middle of its first pick it answers navigation once."""

    model_id = "interrupting"
    decoding: dict = {}

    def __init__(self) -> None:
        from owmm_logs.vlm.oracle import OracleModel
        self.oracle, self.picks, self.interrupted = OracleModel(), 0, False

    def answer(self, request):
        from owmm_logs.agent.parse import format_answer
        from owmm_logs.vlm.base import ModelAnswer
        gt = request.ground_truth
        if gt.action == "pick":
            self.picks += 1
            if self.picks == 2 and not self.interrupted:
                self.interrupted = True
                return ModelAnswer(format_answer("nav_to_point", box=gt.box, reasoning="", summarization=""),
                                   self.model_id)
        return self.oracle.answer(request)

    def close(self) -> None:
        pass


def test_another_answer_mid_pick_stows_the_arm_and_the_pick_starts_again(tmp_path: Path) -> None:
    path = tmp_path / "interrupted.mcap"
    res = record_episode("test", 101, InterruptingModel(), path, width=128, height=128)
    assert res.outcome == "success", res.reason
    with EpisodeReader(path) as r:
        steps = list(r)
    kinds = [(s.action["kind"] if s.action and s.action["valid"] else None, s.outcome) for s in steps]
    k = next(i for i, s in enumerate(steps) if s.ground_truth.action == "pick")
    assert kinds[k] == ("pick", "in_progress") and kinds[k + 1][0] == "nav_to_point"
    assert steps[k + 1].arm_trajectory is not None          # the arm went back before driving
    picks = [out for kind, out in kinds[k + 2:] if kind == "pick"]
    assert picks[:MANIP_STAGES] == ["in_progress"] * (MANIP_STAGES - 1) + ["ok"]     # a whole new pick
    # the expert's history tells only what was done: the step that drove instead adds no reach
    summary = steps[k + 2].ground_truth.extra["summarization"]
    assert summary.count("reached towards") == 2           # step k's and this step's own
