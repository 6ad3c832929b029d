"""The benchmark must measure something: trivial answers score far below the expert.

Oracle episodes of the test split are recorded, exported as a test set and replayed with
the trivial baselines. The centre baseline — the right action and frame, the centre box —
must stay below the grounding floor for every kind, the labels must spread across the
view, navigation labels must lie on the floor, and an approach must be asked several
times. A change that makes the data trivial again (targets centred, one navigation label
at the target) fails here. The protocol (20 episodes at 512², a few minutes) is slow-marked;
CI runs it (`make test-slow`). The floor's arithmetic is checked fast on hand-made labels.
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
        # (the expert's boxes are written with integer corners: its centres move by < 1 unit)
        assert rand["grounding"][kind]["mean"] < g["mean"] < 0.999 < expert["grounding"][kind]["mean"]
    assert center["decision_making"]["rate"] == 1.0 and center["image_retrieval"]["rate"] == 1.0
    assert rand["decision_making"]["rate"] < 0.5 and rand["image_retrieval"]["rate"] < 0.5
    return scores


@pytest.mark.slow
def test_the_full_validity_protocol(tmp_path: Path) -> None:
    """20 test episodes (--scene-seed 100) at 512², as the benchmark is meant to be run."""
    dataset, out = _record_and_export(tmp_path, range(100, 120), 512)
    assert sum(o == "success" for o in out["outcomes"]) >= 18
    scores = _check(tmp_path, dataset, out["stats"], 20)
    (tmp_path / "scores.json").write_text(json.dumps({k: v["metrics"] for k, v in scores.items()}))


def test_the_validity_stats_see_a_centred_benchmark_for_what_it_is() -> None:
    """Labels all at the centre: no spread, and the centre baseline scores 1."""
    from owmm_logs.agent.types import GroundTruth
    from replayers.sft.validity import ValidityStats
    v = ValidityStats()
    for action in ("pick", "place", "nav_to_point"):
        for _ in range(3):
            v.add_label(GroundTruth(action, box=(490.0, 490.0, 510.0, 510.0), point=(1.0, 2.0, 0.3)))
    v.add_episode(steps=12, samples=9)
    out = v.to_json()
    assert all(out["center_baseline_grounding"][k]["mean"] == 1.0 for k in ("object", "receptacle", "navigation"))
    assert all(lab["center_x"]["std"] == 0.0 and lab["count"] == 3 for lab in out["labels"].values())
    assert out["navigation_on_floor"] == 0.0          # z = 0.3 m is not the floor
    spread = ValidityStats()
    spread.add_label(GroundTruth("nav_to_point", box=(0.0, 980.0, 20.0, 1000.0), point=(1.0, 2.0, 0.0)))
    spread.add_label(GroundTruth("nav_to_point", box=(980.0, 0.0, 1000.0, 20.0), point=(1.0, 2.0, 0.02)))
    nav = spread.to_json()
    assert nav["navigation_on_floor"] == 1.0 and nav["labels"]["nav_to_point"]["center_x"]["std"] == 490.0
    assert nav["center_baseline_grounding"]["navigation"]["mean"] == pytest.approx(1 - 490 * 2 ** 0.5 / 1000 / 2 ** 0.5)
