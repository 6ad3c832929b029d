"""The benchmark must measure something: the expert succeeds, its samples are the authors',
and blind agents fitted on a train export score far below it on a test export.

Slow-marked (CI runs it with `make test-slow`): oracle episodes at 512² are recorded on the
four seed ranges of the issue that asked for it (test seeds 100 and 300, train seeds 0 and
200, 20 episodes each), and on two ranges drawn once at random when this test was written
(test 5887–5906, train 4063–4082: not ranges anything was tuned on). The random pair is
exported and the floors are fitted on the train export and replayed on the test export.
The validity stats' arithmetic is checked fast on hand-made labels.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TypeVar

import pytest

from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm import load_model
from replayers.replay import ReplayOptions, replay
from replayers.sft import ExportOptions, export_sft

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


EPISODES = 20
MIN_SUCCESS = 0.95
FIXED_RANGES = (("test", 100), ("test", 300), ("train", 0), ("train", 200))
RANDOM_TEST, RANDOM_TRAIN = ("test", 5887), ("train", 4063)     # drawn at random, once
MAX_HISTORY_DECISION = 0.85
MAX_CONSTANT_HIT = {"navigation": 0.10, "object": 0.25}
MIN_UNIQUE_EGO = 0.95
MAX_COLOUR_WORD_HIT = 0.20


def _record(root: Path, split: str, first: int) -> tuple[Path, list]:
    from recorders.pybullet_fetch.agent_loop import record_episode
    logs = root / f"{split}-{first}"
    logs.mkdir()
    oracle = load_model("oracle")
    results = [record_episode(split, s, oracle, logs / f"{split}-{s:06d}.mcap") for s in range(first, first + EPISODES)]
    return logs, results


def _episode_shape(logs: Path) -> dict[str, float]:
    counts = {"search_scene_frame": 0, "nav_to_point": 0, "pick": 0, "place": 0}
    files = sorted(logs.glob("*.mcap"))
    for f in files:
        with EpisodeReader(f) as r:
            for st in r:
                counts[_present(st.ground_truth).action] += 1
    return {k: v / len(files) for k, v in counts.items()}


def _check_expert(logs: Path, results: list) -> None:
    ok = sum(r.outcome == "success" for r in results)
    failed = [(r.episode_id, r.outcome, r.reason) for r in results if r.outcome != "success"]
    assert ok / len(results) >= MIN_SUCCESS, failed
    assert not any(r.metrics["dead_loop"] for r in results)
    shape = _episode_shape(logs)
    assert shape["search_scene_frame"] == 2.0          # exactly two searches per episode
    assert shape["pick"] == pytest.approx(3.0, abs=0.2) and shape["place"] == pytest.approx(3.0, abs=0.2)
    assert 2.0 <= shape["nav_to_point"] <= 4.0


@pytest.mark.slow
@pytest.mark.parametrize("split, first", FIXED_RANGES)
def test_the_expert_succeeds_on_the_fixed_ranges(tmp_path: Path, split: str, first: int) -> None:
    logs, results = _record(tmp_path, split, first)
    _check_expert(logs, results)


@pytest.mark.slow
def test_blind_agents_fitted_on_train_stay_far_below_the_expert_on_test(tmp_path: Path) -> None:
    test_logs, test_results = _record(tmp_path, *RANDOM_TEST)
    train_logs, train_results = _record(tmp_path, *RANDOM_TRAIN)
    _check_expert(test_logs, test_results)
    _check_expert(train_logs, train_results)
    test_set, train_set = tmp_path / "test_set", tmp_path / "train_set"
    stats = export_sft([test_logs], ExportOptions(output=test_set, split="test")).stats
    export_sft([train_logs], ExportOptions(output=train_set, split="train"))
    # ≥ 95 % of the samples have an ego image no other sample has
    egos = [json.loads(line)["image"][-1] for line in (test_set / "annotation.jsonl").read_text().splitlines()]
    digests = [hashlib.sha256((test_set / e).read_bytes()).hexdigest() for e in egos]
    once = sum(digests.count(d) == 1 for d in digests)
    assert once / len(digests) >= MIN_UNIQUE_EGO
    scores = {}
    for name, spec in (("oracle", "oracle"), ("center", "baseline:center"), ("colour-word", "baseline:colour-word"),
                       ("constant", f"baseline:constant?fit={train_set}"),
                       ("history", f"baseline:history?fit={train_set}"),
                       ("history-masked", f"baseline:history-masked?fit={train_set}")):
        run = tmp_path / f"run_{name}"
        scores[name] = replay([], ReplayOptions(model=spec, run_dir=run, dataset=test_set, progress=False)).summary
    expert = scores["oracle"]["metrics"]
    assert expert["decision_making"]["rate"] == 1.0
    # the bar is on the agent the issue names (most frequent action per history string); with
    # the names masked the authors' fixed phase sentences give most decisions away — printed
    # (and in README) rather than hidden, no bar: their samples are not ours to change
    assert scores["history"]["metrics"]["decision_making"]["rate"] <= MAX_HISTORY_DECISION
    constant = scores["constant"]["metrics"]["grounding"]
    for kind, bar in MAX_CONSTANT_HIT.items():
        assert constant[kind]["hit_rate"] <= bar, (kind, constant[kind])
    for kind, g in expert["grounding"].items():
        assert g["hit_rate"] == 1.0, kind
    # names that need the picture: the task's colour word and the largest blob of that colour
    # find the object no better than the centre box does
    colour, centre = scores["colour-word"]["metrics"]["grounding"], scores["center"]["metrics"]["grounding"]
    print("object grounding, paper score / hit rate: colour-word", colour["object"]["mean"], colour["object"]["hit_rate"],
          "· centre", centre["object"]["mean"], centre["object"]["hit_rate"])
    assert colour["object"]["hit_rate"] <= MAX_COLOUR_WORD_HIT
    assert colour["object"]["mean"] <= centre["object"]["mean"]
    # the test split holds out the train split's instances, textures and layouts
    train_stats = json.loads((train_set / "stats.json").read_text())
    for side in (stats, train_stats):
        counts = next(iter(side["scene_variety"]["splits"].values()))
        assert counts["object_categories"] >= 20 and counts["object_instances"] >= 40, counts
        assert counts["receptacle_categories"] >= 15 and counts["textures"] >= 200, counts
    joint = export_sft([test_logs, train_logs], ExportOptions(output=tmp_path / "both")).stats["scene_variety"]
    assert joint["train_test_overlap"] == {"object_instances": 0, "textures": 0, "layouts": 0}
    figures = {k: v["metrics"] for k, v in scores.items()}
    (tmp_path / "scores.json").write_text(json.dumps({"figures": figures, "validity": stats.get("validity")}))
    print(json.dumps({k: {"decision": v["decision_making"]["rate"],
                          **{g: [round(x["mean"], 3), x.get("hit_rate")] for g, x in v["grounding"].items()}}
                      for k, v in figures.items()}))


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
