"""The authors' second image variant end to end: recorded (`record --arm-workspace`, the
model sees the green points) and exported from any log (`export-sft --arm-workspace`), both
replaying without drift and scoring; their three label checks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest

from owmm_logs.agent.prompt import ARM_WORKSPACE_PARAGRAPH
from owmm_logs.agent.types import GroundTruth
from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm import load_model
from replayers.replay import ReplayOptions, replay
from replayers.sft import ExportOptions, export_sft
from replayers.sft.arm_variant import passes_checks, relabelled

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


SIZE = 192


def _record(root: Path, arm: bool) -> Path:
    from recorders.pybullet_fetch.agent_loop import record_episode
    logs = root / ("arm_logs" if arm else "logs")
    logs.mkdir()
    res = record_episode("test", 101, load_model("oracle"), logs / "test-000101.mcap", width=SIZE, height=SIZE,
                         arm_workspace=arm)
    assert res.outcome == "success", res.reason
    return logs


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("arm")
    return _record(root, False), _record(root, True)


def _text(request: dict) -> str:
    return "".join(p.get("text", "") for p in request["parts"] if p.get("type") == "text")


def _annotations(dataset: Path) -> list[dict]:
    return [json.loads(line) for line in (dataset / "annotation.jsonl").read_text().splitlines()]


def test_every_log_records_the_reachable_points_and_an_arm_log_shows_them(recorded) -> None:
    head, arm = recorded
    with EpisodeReader(head / "test-000101.mcap") as h, EpisodeReader(arm / "test-000101.mcap") as a:
        assert "arm_workspace" not in h.episode.extra and a.episode.extra["arm_workspace"] is True
        hs, as_ = list(h), list(a)
    assert len(hs) == len(as_)
    for x, y in zip(hs, as_):
        # the same episode: the same points, the same labels; only what the model saw differs
        assert x.record["green_points"] == y.record["green_points"]
        assert _present(x.ground_truth).to_json() == _present(y.ground_truth).to_json()
        assert ARM_WORKSPACE_PARAGRAPH in _text(_present(y.request)) and ARM_WORKSPACE_PARAGRAPH not in _text(_present(x.request))
        if x.record["green_points"]:
            green = np.all(y.rgb == (0, 255, 0), axis=-1) & ~np.all(x.rgb == (0, 255, 0), axis=-1)
            assert green.any()
    # pick frames: the arm reaches the object, so points lie on it
    picks = [s for s in hs if _present(s.ground_truth).action == "pick"]
    assert any(s.record["green_points"] for s in picks)


@pytest.mark.parametrize("which", ["head", "arm"])
def test_both_variants_replay_without_drift_and_score(recorded, tmp_path: Path, which: str) -> None:
    logs = recorded[0] if which == "head" else recorded[1]
    run = replay([logs], ReplayOptions(model="oracle", run_dir=tmp_path / "run", progress=False))
    assert run.summary["metrics"]["decision_making"]["rate"] == 1.0
    steps = [json.loads(line) for line in (tmp_path / "run" / "steps.jsonl").read_text().splitlines()]
    assert steps and not any((st.get("fingerprint") or {}).get("drift") for st in steps)


def test_an_arm_export_draws_the_points_adds_the_paragraph_and_scores(recorded, tmp_path: Path) -> None:
    head_logs, arm_logs = recorded
    plain = tmp_path / "plain"
    from_head = tmp_path / "from_head"
    from_arm = tmp_path / "from_arm"
    export_sft([head_logs], ExportOptions(output=plain, split="test"))
    export_sft([head_logs], ExportOptions(output=from_head, split="test", arm_workspace=True))
    export_sft([arm_logs], ExportOptions(output=from_arm, split="test", arm_workspace=True))
    meta = json.loads((from_head / "meta.json").read_text())
    assert next(iter(meta.values()))["image_variant"] == "arm_workspace_rgb"
    assert next(iter(json.loads((plain / "meta.json").read_text()).values()))["image_variant"] == "head_rgb"
    a, b, c = _annotations(plain), _annotations(from_head), _annotations(from_arm)
    assert len(a) == len(b) == len(c)
    for x, y, z in zip(a, b, c):
        assert ARM_WORKSPACE_PARAGRAPH in y["conversations"][0]["value"]
        assert ARM_WORKSPACE_PARAGRAPH not in x["conversations"][0]["value"]
        # drawn at export from the logged points: the same view the recorded model saw
        assert (from_head / y["image"][-1]).read_bytes() == (from_arm / z["image"][-1]).read_bytes()
        assert y["conversations"][1]["value"] == z["conversations"][1]["value"]
    answers = [json.loads(y["conversations"][1]["value"]) for y in b]
    assert any("green points" in ans["reasoning"] for ans in answers)
    for dataset in (from_head, from_arm):
        run = replay([], ReplayOptions(model="oracle", run_dir=tmp_path / f"run_{dataset.name}", dataset=dataset,
                                       progress=False)).summary
        assert run["metrics"]["decision_making"]["rate"] == 1.0
        assert all(g["hit_rate"] == 1.0 for g in run["metrics"]["grounding"].values() if g.get("count"))


def test_the_authors_checks_and_relabels() -> None:
    size = (512, 512)
    obj_box = (400.0, 400.0, 500.0, 500.0)              # pixels 204.8–256 on both axes
    on_obj = np.array([[220, 220]])
    off = np.array([[10, 10]])
    pick = GroundTruth("pick", box=obj_box)
    assert passes_checks(pick, on_obj, size) and not passes_checks(pick, off, size)
    assert not passes_checks(pick, None, size)
    place = GroundTruth("place", box=obj_box)
    thirteen = np.array([[210 + i, 230] for i in range(13)])
    assert passes_checks(place, thirteen, size) and not passes_checks(place, thirteen[:12], size)
    assert passes_checks(GroundTruth("nav_to_point", box=(0.0, 0.0, 10.0, 10.0)), None, size)
    extra = {"object_box": list(obj_box), "goal_box": list(obj_box), "reasoning": "nav", "reasoning_arm": "nav arm",
             "reasoning_arm_arrival": "pick arm", "summarization": "s", "summarization_arm_arrival": "picked"}
    nav = GroundTruth("nav_to_point", box=(0.0, 900.0, 39.0, 939.0), point=(1.0, 2.0, 0.0), extra=extra)
    before = relabelled(nav, on_obj, size, picked=False)      # ≥ 1 point on the object: pick it
    assert before.action == "pick" and before.box == obj_box and before.extra["reasoning"] == "pick arm"
    assert before.extra["summarization"] == "picked"
    kept = relabelled(nav, off, size, picked=False)
    assert kept.action == "nav_to_point" and kept.extra["reasoning"] == "nav arm"
    after = relabelled(nav, thirteen[:5], size, picked=True)  # > 5 on the goal needed after the pick
    assert after.action == "nav_to_point"
    assert relabelled(nav, thirteen[:6], size, picked=True).action == "place"
