"""The benchmark must measure something: trivial answers score far below the expert.

Oracle episodes of the test split are recorded, exported as a test set and replayed with
the trivial baselines. The centre baseline — the right action and frame, the centre box —
must stay below the grounding floor for every kind, the labels must spread across the
view, navigation labels must lie on the floor, and an approach must be asked several
times. A change that makes the data trivial again (targets centred, one navigation label
at the target) fails here. The full protocol (20 episodes at 512²) is the slow test.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from owmm_logs.vlm import load_model
from replayers.sft import ExportOptions, export_sft
from replayers.replay import ReplayOptions, replay

CENTER_FLOOR = 0.82         # centre-baseline grounding at most, per kind
MIN_SPREAD = 120.0          # label-centre standard deviation at least, both axes, per kind
MIN_NAV_PER_EPISODE = 3.0
MIN_FLOOR_SHARE = 0.95


def _record_and_export(root: Path, seeds: range, size: int) -> tuple[Path, dict]:
    from recorders.pybullet_fetch.agent_loop import record_episode
    logs = root / "logs"
    logs.mkdir()
    oracle = load_model("oracle")
    outcomes = [record_episode("test", s, oracle, logs / f"test-{s:06d}.mcap", width=size, height=size).outcome
                for s in seeds]
    dataset = root / "set"
    stats = export_sft([logs], ExportOptions(output=dataset, split="test")).stats
    return dataset, {"stats": stats, "outcomes": outcomes}


def _check(root: Path, dataset: Path, stats: dict, episodes: int) -> dict[str, dict]:
    v = stats["validity"]
    for action, lab in v["labels"].items():
        assert lab["count"] > 0, action
        assert lab["center_x"]["std"] >= MIN_SPREAD and lab["center_y"]["std"] >= MIN_SPREAD, (action, lab)
    assert v["navigation_on_floor"] >= MIN_FLOOR_SHARE
    assert stats["by_action"]["nav_to_point"] / episodes >= MIN_NAV_PER_EPISODE
    scores = {}
    for spec in ("oracle", "baseline:center", "baseline:random?seed=0"):
        run = root / spec.replace(":", "_").replace("?", "_")
        scores[spec] = replay([], ReplayOptions(model=spec, run_dir=run, dataset=dataset, progress=False)).summary
    center = scores["baseline:center"]["metrics"]
    rand = scores["baseline:random?seed=0"]["metrics"]
    expert = scores["oracle"]["metrics"]
    for kind, g in center["grounding"].items():
        assert g["mean"] <= CENTER_FLOOR, (kind, g)
        # what stats.json says of the floor is what a replay of the baseline scores
        assert g["mean"] == pytest.approx(v["center_baseline_grounding"][kind]["mean"], abs=1e-3)
        assert rand["grounding"][kind]["mean"] < g["mean"] < expert["grounding"][kind]["mean"] == 1.0
    assert center["decision_making"]["rate"] == 1.0 and center["image_retrieval"]["rate"] == 1.0
    assert rand["decision_making"]["rate"] < 0.5 and rand["image_retrieval"]["rate"] < 0.5
    return scores


def test_trivial_answers_score_far_below_the_expert(tmp_path: Path) -> None:
    dataset, out = _record_and_export(tmp_path, range(100, 108), 128)
    assert sum(o == "success" for o in out["outcomes"]) >= 7
    _check(tmp_path, dataset, out["stats"], 8)


@pytest.mark.slow
def test_the_full_validity_protocol(tmp_path: Path) -> None:
    """20 test episodes (--scene-seed 100) at 512², as the benchmark is meant to be run."""
    dataset, out = _record_and_export(tmp_path, range(100, 120), 512)
    assert sum(o == "success" for o in out["outcomes"]) >= 18
    scores = _check(tmp_path, dataset, out["stats"], 20)
    (tmp_path / "scores.json").write_text(json.dumps({k: v["metrics"] for k, v in scores.items()}))
