"""The paper's metrics (docs/design.md §5): single-step scores and episodic rates."""

from __future__ import annotations

import math

import pytest

from owmm_logs.agent.parse import Action, format_answer, parse_action
from owmm_logs.agent.types import GroundTruth
from owmm_logs.metrics import (
    DIAG,
    EPISODE_FACT_KEYS,
    EPISODIC_TOLERANCES,
    MetricsError,
    StepScore,
    episode_passes,
    episodic_rates,
    score_step,
    single_step_metrics,
)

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
    assert score_step(junk, PICK_GT) == StepScore(decision=False, grounding=0.0, grounding_kind="object",
                                                  hit=False, iou=0.0)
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
    def paper(d, keys):                                  # the paper's keys, as before
        return {k: d[k] for k in keys}
    assert paper(m["decision_making"], ("correct", "count", "rate")) == {"correct": 3, "count": 4, "rate": 0.75}
    assert paper(m["image_retrieval"], ("correct", "count", "rate")) == {"correct": 1, "count": 2, "rate": 0.5}
    assert paper(m["grounding"]["object"], ("count", "mean", "std")) == {"count": 2, "mean": 0.5, "std": 0.5}
    assert paper(m["grounding"]["receptacle"], ("count", "mean", "std")) == {"count": 0, "mean": None, "std": None}
    # the JSON form of the scores (what steps.jsonl keeps) gives the same result
    assert single_step_metrics([s.to_json() for s in scores]) == m
    assert paper(single_step_metrics([])["decision_making"], ("correct", "count", "rate")) == \
        {"correct": 0, "count": 0, "rate": None}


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


# --- beyond the paper: hit rate, IoU, bootstrap intervals -----------------------------------
def test_hit_is_the_predicted_centre_inside_the_truth_box_and_iou_the_overlap() -> None:
    from owmm_logs.metrics import box_contains, box_iou
    gt = GroundTruth("pick", box=(5, 0, 15, 10))
    s = score_step(box_action("pick", (0, 0, 10, 10)), gt)      # centre (5, 5): on the left edge
    assert s.hit is True
    assert s.iou == pytest.approx(50 / 150)                    # 5×10 of 100 + 100 − 50
    far = score_step(box_action("pick", (100, 100, 110, 110)), gt)
    assert (far.hit, far.iou) == (False, 0.0)
    wrong = score_step(box_action("place", (5, 0, 15, 10)), gt)   # the very box, the wrong action
    assert (wrong.hit, wrong.iou, wrong.grounding) == (False, 0.0, 0.0)
    search = score_step(parse_action(format_answer("search_scene_frame", frame=1)), GroundTruth("search_scene_frame", frame=1))
    assert (search.hit, search.iou) == (None, None)
    assert box_contains((0, 0, 10, 10), (10, 10)) and not box_contains((0, 0, 10, 10), (10.5, 5))
    assert box_iou((0, 0, 10, 10), (0, 0, 10, 10)) == 1.0 and box_iou((0, 0, 0, 0), (0, 0, 0, 0)) == 0.0
    assert box_iou((0, 0, 10, 10), (10, 0, 20, 10)) == 0.0      # touching is no overlap


def test_hit_rate_iou_and_intervals_per_kind() -> None:
    gt = GroundTruth("pick", box=(5, 0, 15, 10))                # centre (10, 5)
    scores = [score_step(box_action("pick", (0, 0, 10, 10)), gt),      # d = 5, hit, IoU 1/3
              score_step(box_action("place", (5, 0, 15, 10)), gt),     # wrong action: 0, miss, IoU 0
              score_step(box_action("pick", (5, 0, 15, 10)), gt),      # exact: 1, hit, IoU 1
              score_step(parse_action("nonsense"), gt)]                # 0, miss, IoU 0
    o = single_step_metrics(scores)["grounding"]["object"]
    assert o["count"] == o["hit_count"] == o["iou_count"] == 4
    assert o["hit_rate"] == 0.5
    assert o["iou_mean"] == pytest.approx((1 / 3 + 1) / 4)
    mean_iou = (1 / 3 + 1) / 4
    assert o["iou_std"] == pytest.approx(math.sqrt(((1 / 3 - mean_iou) ** 2 + (1 - mean_iou) ** 2
                                                    + 2 * mean_iou ** 2) / 4))
    assert o["mean"] == pytest.approx((1 - 5 / DIAG + 1) / 4)
    lo, hi = o["ci95"]
    assert 0.0 <= lo < o["mean"] < hi <= 1.0
    hlo, hhi = o["hit_ci95"]
    assert 0.0 <= hlo < 0.5 < hhi <= 1.0
    # no step of a kind: None everywhere but the counts
    r = single_step_metrics(scores)["grounding"]["receptacle"]
    assert (r["ci95"], r["hit_rate"], r["hit_ci95"], r["iou_mean"], r["hit_count"]) == (None, None, None, None, 0)
    # scores written before hit and IoU existed count in the paper's score only
    old = [{k: v for k, v in s.to_json().items() if k not in ("hit", "iou")} for s in scores]
    oo = single_step_metrics(old)["grounding"]["object"]
    assert (oo["count"], oo["mean"], oo["hit_count"], oo["hit_rate"], oo["iou_mean"]) == (4, o["mean"], 0, None, None)


def test_bootstrap_intervals_by_hand_and_deterministic() -> None:
    from owmm_logs.metrics import bootstrap_mean_ci, bootstrap_rate_ci
    assert bootstrap_mean_ci([]) is None and bootstrap_rate_ci(0, 0) is None
    assert bootstrap_mean_ci([0.7]) == [0.7, 0.7]                       # one value, or all equal
    assert bootstrap_mean_ci([0.25, 0.25, 0.25]) == [0.25, 0.25]
    assert bootstrap_rate_ci(0, 9) == [0.0, 0.0] and bootstrap_rate_ci(9, 9) == [1.0, 1.0]
    # two values 0 and 1: a resample's mean is 0, ½ or 1 (¼, ½, ¼), so of 1000 resamples the
    # 2.5th percentile is 0 and the 97.5th is 1 — for the scores and, from counts, for a rate
    assert bootstrap_mean_ci([0.0, 1.0]) == [0.0, 1.0]
    assert bootstrap_rate_ci(1, 2) == [0.0, 1.0]
    # the same values give the same interval; the interval narrows with n
    assert bootstrap_mean_ci([0.1, 0.5, 0.9, 0.3]) == bootstrap_mean_ci([0.1, 0.5, 0.9, 0.3])
    small, big = bootstrap_rate_ci(5, 10), bootstrap_rate_ci(500, 1000)
    assert small is not None and big is not None
    assert small[0] <= 0.5 <= small[1] and big[0] <= 0.5 <= big[1]
    assert big[1] - big[0] < (small[1] - small[0]) / 5
    # the percentile bootstrap of a rate: about ±1.96·√(p(1−p)/n)
    assert big[0] == pytest.approx(0.5 - 1.96 * math.sqrt(0.25 / 1000), abs=0.006)
    m = single_step_metrics([score_step(box_action("pick", (100, 200, 300, 400)), PICK_GT),
                             score_step(parse_action("nonsense"), PICK_GT)])
    assert m["decision_making"]["ci95"] == [0.0, 1.0] and m["grounding"]["object"]["ci95"] == [0.0, 1.0]
