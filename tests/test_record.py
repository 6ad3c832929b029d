"""The agent loop and `owmm record`: checked logs, determinism, garbage-proof, the oracle bar."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, TypedDict, TypeVar

import numpy as np
import pytest

from owmm_logs.check import check_log
from owmm_logs.errors import ModelError
from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import ModelAnswer, ModelRequest
from recorders.pybullet_fetch.agent_loop import record_episode
from tests.conftest import run_owmm

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


class _Size(TypedDict):
    width: int
    height: int


SMALL: _Size = {"width": 160, "height": 160}


def _digests(path: Path) -> list[tuple[str, int, str]]:
    with EpisodeReader(path) as r:
        return [(m.topic, m.log_time, hashlib.sha256(m.data).hexdigest()) for m in r.iter_raw()]


def test_oracle_episode_is_complete_and_checked(tmp_path: Path) -> None:
    path = tmp_path / "ep.mcap"
    res = record_episode("test", 1, load_model("oracle"), path, **SMALL)
    assert res.outcome == "success", res.reason
    assert check_log(path) == []
    with EpisodeReader(path) as r:
        assert r.episode.source == "sim" and r.episode.task.startswith("Move ")
        assert len(r.scene_frames) == 8
        steps = list(r)
        kinds = [_present(s.action)["kind"] for s in steps]
        # The paper's phases: search → navigate → pick → search → navigate → place.
        assert kinds[0] == "search_scene_frame" and kinds[-1] == "place" and "pick" in kinds
        first_pick = kinds.index("pick")
        assert "nav_to_point" in kinds[:first_pick] and "search_scene_frame" in kinds[first_pick:]
        for s in steps:
            gt = s.ground_truth
            assert gt is not None and gt.action == _present(s.action)["kind"]      # the oracle answers its ground truth
            if gt.action == "search_scene_frame":
                assert gt.frame == _present(s.action)["frame"]
            else:
                assert gt.box is not None and s.target is not None and gt.point is not None
            assert _present(s.request)["model"] == "oracle" and _present(s.rgb).shape == (160, 160, 3)
            # joint states stream at ≥ 10 Hz while the robot moves
            stamps = [j.stamp_ns for j in s.joint_states]
            if len(stamps) > 1:
                assert max(np.diff(stamps)) <= 100_000_000 + 1
        assert steps[1].path, "a navigation step logs its planned path"
        assert any(s.arm_trajectory for s in steps if _present(s.action)["kind"] == "pick")
        res_md = _present(r.result)
        assert res_md["outcome"] == "success" and res_md["metrics"]["strict"]["task_success"] is True


def test_same_seed_same_log_content(tmp_path: Path) -> None:
    a = record_episode("train", 4, load_model("oracle"), tmp_path / "a.mcap", **SMALL)
    b = record_episode("train", 4, load_model("oracle"), tmp_path / "b.mcap", **SMALL)
    assert a.outcome == b.outcome
    da, db = _digests(tmp_path / "a.mcap"), _digests(tmp_path / "b.mcap")
    assert da == db
    record_episode("train", 5, load_model("oracle"), tmp_path / "c.mcap", **SMALL)
    assert _digests(tmp_path / "c.mcap") != da


class GarbageModel:
    """Answers invalid JSON, impossible targets, out-of-range frames, or fails outright."""

    model_id = "garbage"
    decoding: dict[str, Any] = {}

    def __init__(self) -> None:
        self.calls = 0

    def answer(self, request: ModelRequest) -> ModelAnswer:
        self.calls += 1
        answers = [
            "I think the robot should go left",                                         # no JSON
            '{"action": "pick", "action_information": "[[1200, 5, 3, 4]]"',            # truncated
            '{"action": "nav_to_point", "action_information": [[0, 0, 2, 2]]}',         # top-left: sky / wall
            '{"action": "search_scene_frame", "action_information": 42}',               # no such frame
            '{"action": "place", "action_information": [[500, 500, 510, 510]]}',       # nothing held
            '{"action": "pick", "action_information": [[0, 990, 10, 1000]]}',          # out of reach
            '{"action": "dance", "action_information": 1}',                             # unknown action
        ]
        if self.calls % 8 == 0:
            raise ModelError(f"{request.step_id}: endpoint timed out")
        return ModelAnswer(answers[self.calls % len(answers)], self.model_id)

    def close(self) -> None:
        pass


def test_garbage_policy_never_crashes_the_loop(tmp_path: Path) -> None:
    path = tmp_path / "garbage.mcap"
    res = record_episode("test", 2, GarbageModel(), path, max_steps=10, **SMALL)
    assert res.outcome in ("step_limit", "dead_loop") and res.reason
    assert check_log(path) == []
    with EpisodeReader(path) as r:
        steps = list(r)
        assert len(steps) == res.steps
        outcomes = [s.outcome for s in steps]
        assert "invalid_action" in outcomes and "model_error" in outcomes
        assert any(o is not None and o.startswith(("invalid_target", "pick failed", "place failed", "no path")) for o in outcomes)
        for s in steps:
            assert s.ground_truth is not None               # ground truth is logged whatever the model says
            if s.outcome == "invalid_action":
                assert _present(s.action)["valid"] is False and _present(s.action)["error"]
        assert _present(r.result)["metrics"]["invalid_steps"] >= 3


def test_record_cli_writes_checked_logs_and_the_episodic_table(tmp_path: Path) -> None:
    p = run_owmm("record", "--policy", "oracle", "--split", "test", "--scene-seed", "3", "--episodes", "2",
                 "-o", str(tmp_path), "--width", "160", "--height", "160")
    assert p.returncode == 0, p.stderr
    assert "full task success" in p.stdout and "dead loops" in p.stdout
    table = json.loads((tmp_path / "episodic.json").read_text())
    assert [e["episode_id"] for e in table["episodes"]] == ["test-000003", "test-000004"]
    assert all(e["check"] == "ok" for e in table["episodes"])
    assert table["rates"]["episodes"] == 2
    for e in table["episodes"]:
        assert check_log(tmp_path / e["file"]) == []


def test_record_cli_bad_split(tmp_path: Path) -> None:
    p = run_owmm("record", "--split", "validation", "-o", str(tmp_path))
    assert p.returncode == 2 and "train or test" in p.stderr and "Traceback" not in p.stderr
    p = run_owmm("record", "--max-hop", "0.3", "-o", str(tmp_path))
    assert p.returncode == 2 and "--max-hop" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.slow
def test_oracle_bar_20_test_episodes_at_512(tmp_path: Path) -> None:
    """The bar: the oracle completes ≥ 90% of test-split scenes 0–19 at 512² (strict); scenes
    100–119 are held to it by the benchmark-validity protocol."""
    p = run_owmm("record", "--split", "test", "--scene-seed", "0", "--episodes", "20", "-o", str(tmp_path),
                 timeout=1800)
    assert p.returncode == 0, p.stderr
    table = json.loads((tmp_path / "episodic.json").read_text())
    assert table["rates"]["strict"]["task_success"]["rate"] >= 0.9
    for e in table["episodes"]:
        assert e["check"] == "ok"
        with EpisodeReader(tmp_path / e["file"]) as r:
            assert _present(r.result)["outcome"] == e["outcome"] and _present(r.result)["reason"]


@pytest.mark.slow
def test_oracle_bar_20_test_episodes_small(tmp_path: Path) -> None:
    """The same bar at a smaller camera resolution (about 25 s)."""
    from recorders.record import RecordSpec, record_episodes
    table = record_episodes(RecordSpec("oracle", "test", 100, 20, width=128, height=128), tmp_path)
    assert table["rates"]["strict"]["task_success"]["rate"] >= 0.9, [
        (e["episode_id"], e["outcome"], e["reason"]) for e in table["episodes"] if e["outcome"] != "success"]
    assert all(e["check"] == "ok" for e in table["episodes"])
    assert all(e["reason"] for e in table["episodes"])


class DownModel(GarbageModel):
    model_id = "down"

    def answer(self, request: ModelRequest) -> ModelAnswer:
        raise ModelError(f"{request.step_id}: connection refused")


def test_an_unavailable_model_ends_the_episode_with_that_reason(tmp_path: Path) -> None:
    res = record_episode("test", 2, DownModel(), tmp_path / "down.mcap", max_steps=10, **SMALL)
    assert res.outcome == "model_unavailable" and "3 steps in a row" in res.reason and res.steps == 3
    assert check_log(tmp_path / "down.mcap") == []
