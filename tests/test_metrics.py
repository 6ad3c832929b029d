"""The paper's metrics (DESIGN.md §5): single-step scores and episodic rates."""

from __future__ import annotations

import math

import pytest

from owmm_logs.agent.parse import Action, format_answer, parse_action
from owmm_logs.agent.types import GroundTruth
from owmm_logs.metrics import (DIAG, EPISODE_FACT_KEYS, EPISODIC_TOLERANCES, MetricsError, StepScore,
                               episode_passes, episodic_rates, score_step, single_step_metrics)

PICK_GT = GroundTruth("pick", box=(100, 200, 300, 400))          # centre (200, 300)


def box_action(kind: str, box: tuple[float, float, float, float]) -> Action:
    return parse_action(format_answer(kind, box=box))


def test_grounding_is_one_minus_distance_over_diagonal() -> None:
    # centre (230, 340): d = hypot(30, 40) = 50
    s = score_step(box_action("pick", (130, 240, 330, 440)), PICK_GT)
    assert s.decision is True and s.retrieval is None
    assert s.grounding_kind == "object"
    assert s.distance == pytest.approx(50.0)
    assert s.grounding == pytest.approx(1 - 50 / (1000 * math.sqrt(2)))
    assert DIAG == pytest.approx(1414.2135623730951)


def test_grounding_kinds_follow_the_ground_truth_action() -> None:
    box = (10, 10, 20, 20)
    for kind, name in (("pick", "object"), ("place", "receptacle"), ("nav_to_point", "navigation")):
        s = score_step(box_action(kind, box), GroundTruth(kind, box=box))
        assert (s.grounding_kind, s.grounding, s.decision) == (name, 1.0, True)


def test_wrong_action_scores_zero_grounding_and_wrong_decision() -> None:
    s = score_step(box_action("place", (100, 200, 300, 400)), PICK_GT)     # same box, wrong action
    assert (s.decision, s.grounding, s.grounding_kind, s.distance) == (False, 0.0, "object", None)


def test_unparseable_answer_is_wrong_everywhere() -> None:
    junk = parse_action("I think I should pick the apple")
    assert not junk.valid
    assert score_step(junk, PICK_GT) == StepScore(decision=False, grounding=0.0, grounding_kind="object")
    s = score_step(junk, GroundTruth("search_scene_frame", frame=3))
    assert (s.decision, s.retrieval) == (False, False)


def test_right_action_with_malformed_box_counts_the_decision_not_the_grounding() -> None:
    bad_box = parse_action('{"action": "pick", "action_information": "[[1, 2, 3]]"}')
    assert bad_box.kind == "pick" and not bad_box.valid
    s = score_step(bad_box, PICK_GT)
    assert (s.decision, s.grounding) == (True, 0.0)


def test_image_retrieval_only_on_search_steps() -> None:
    gt = GroundTruth("search_scene_frame", frame=3)
    assert score_step(parse_action(format_answer("search_scene_frame", frame=3)), gt).retrieval is True
    assert score_step(parse_action(format_answer("search_scene_frame", frame=4)), gt).retrieval is False
    assert score_step(box_action("pick", (1, 1, 2, 2)), gt).retrieval is False
    assert score_step(box_action("pick", (100, 200, 300, 400)), PICK_GT).retrieval is None


def test_aggregate_counts_rates_and_population_std() -> None:
    gt_search = GroundTruth("search_scene_frame", frame=2)
    scores = [
        score_step(parse_action(format_answer("search_scene_frame", frame=2)), gt_search),   # right
        score_step(parse_action(format_answer("search_scene_frame", frame=5)), gt_search),   # wrong frame
        score_step(box_action("pick", (100, 200, 300, 400)), PICK_GT),                       # s = 1
        score_step(parse_action("nonsense"), PICK_GT),                                       # s = 0
    ]
    m = single_step_metrics(scores)
    assert m["decision_making"] == {"correct": 3, "count": 4, "rate": 0.75}
    assert m["image_retrieval"] == {"correct": 1, "count": 2, "rate": 0.5}
    assert m["grounding"]["object"] == {"count": 2, "mean": 0.5, "std": 0.5}
    assert m["grounding"]["receptacle"] == {"count": 0, "mean": None, "std": None}
    # the JSON form of the scores (what steps.jsonl keeps) gives the same result
    assert single_step_metrics([s.to_json() for s in scores]) == m
    assert single_step_metrics([]) ["decision_making"] == {"correct": 0, "count": 0, "rate": None}


def facts(i: int, **kw: object) -> dict[str, object]:
    base = {"episode_id": f"e{i}", "object_to_goal_m": 0.5, "retrieved_object_frame": True,
            "retrieved_goal_frame": True, "base_to_object_m": 1.0, "base_to_goal_m": 1.0,
            "grasp_to_object_m": 0.1, "dead_loop": False}
    base.update(kw)
    assert set(base) == set(EPISODE_FACT_KEYS)
    return base


def test_episodic_rates_at_both_tolerances() -> None:
    eps = [
        facts(0),                                                        # passes everything
        facts(1, object_to_goal_m=1.2, base_to_object_m=1.8, grasp_to_object_m=0.5),   # lenient only
        facts(2, object_to_goal_m=None, retrieved_goal_frame=False, base_to_goal_m=None,
              grasp_to_object_m=0.9, dead_loop=True),                   # never placed, loops
        facts(3, object_to_goal_m=0.85, base_to_object_m=1.5, grasp_to_object_m=0.15),  # exactly at strict
    ]
    r = episodic_rates(eps)
    assert r["episodes"] == 4 and r["dead_loops"] == 1
    assert r["tolerances"] == EPISODIC_TOLERANCES
    strict, lenient = r["strict"], r["lenient"]
    assert strict["task_success"] == {"count": 2, "rate": 0.5}
    assert lenient["task_success"] == {"count": 3, "rate": 0.75}
    assert strict["close_to_object"]["count"] == 3 and lenient["close_to_object"]["count"] == 4
    assert strict["close_to_goal"]["count"] == 3 and lenient["close_to_goal"]["count"] == 3
    assert strict["object_picked"]["count"] == 2 and lenient["object_picked"]["count"] == 3
    assert strict["image_retrieval_object"]["rate"] == lenient["image_retrieval_object"]["rate"] == 1.0
    assert strict["image_retrieval_goal"]["count"] == 3
    assert list(strict) == ["task_success", "image_retrieval_object", "image_retrieval_goal",
                            "close_to_object", "close_to_goal", "object_picked"]


def test_episodic_rates_of_nothing_and_bad_facts() -> None:
    empty = episodic_rates([])
    assert empty["episodes"] == 0 and empty["strict"]["task_success"]["rate"] is None
    with pytest.raises(MetricsError, match="episode e7: missing fact dead_loop"):
        bad = facts(7)
        del bad["dead_loop"]
        episodic_rates([bad])
    with pytest.raises(MetricsError, match="object_to_goal_m must be a non-negative distance"):
        episodic_rates([facts(1, object_to_goal_m=-1.0)])
    with pytest.raises(MetricsError, match="retrieved_object_frame must be true or false"):
        episodic_rates([facts(1, retrieved_object_frame="yes")])
    with pytest.raises(MetricsError, match="unknown tolerance"):
        episode_passes(facts(0), "loose")
