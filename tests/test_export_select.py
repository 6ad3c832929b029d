"""Key-step selection and filters: the rules on hand-made steps, visibility on logged ones."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest

from owmm_logs.agent.backproject import project
from owmm_logs.episode import EpisodeInfo, Step
from owmm_logs.reader import EpisodeReader
from replayers.sft.extract import EpisodeInputs, extract
from replayers.sft.logs_to_dataset import same_receptacle
from replayers.sft.select import Rules, StepFacts, select

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


S, N, P, L = "search_scene_frame", "nav_to_point", "pick", "place"


def episode(*steps: tuple[str, str, str]) -> list[StepFacts]:
    """Steps as (action, phase, outcome)."""
    return [StepFacts(i, a, ph, out) for i, (a, ph, out) in enumerate(steps)]


EXPERT = episode((S, "search_source", "ok"), (N, "nav_source", "ok"), (N, "nav_source", "ok"),
                 (P, "pick", "ok"), (S, "search_goal", "ok"), (N, "nav_goal", "ok"), (L, "place", "ok"))


def test_a_clean_expert_episode_is_kept_whole() -> None:
    assert select(EXPERT, Rules()) == [None] * 7


def test_searches_are_kept_at_phase_starts_and_picks_places_at_their_first_three_frames() -> None:
    steps = episode((S, "search_source", "ok"), (S, "search_source", "ok"), (N, "nav_source", "ok"),
                    (S, "search_source", "ok"),            # lost sight: a new start of the phase
                    (N, "nav_source", "ok"), (P, "pick", "pick failed: out of reach"),
                    (P, "pick", "in_progress"), (P, "pick", "in_progress"), (P, "pick", "ok"),
                    (S, "search_goal", "ok"), (N, "nav_goal", "ok"),
                    (L, "place", "in_progress"), (L, "place", "in_progress"), (L, "place", "ok"))
    # the failed pick is an attempt of its own: the retry's three frames are its first
    assert select(steps, Rules()) == [None, "not_phase_start", None, None, None, "unreachable",
                                      None, None, None, None, None, None, None, None]
    # the paper keeps three; a rule of one keeps each attempt's first frame only
    assert select(steps, Rules(manip_frames=1))[6:9] == [None, "not_first_frame", "not_first_frame"]
    assert select(steps, Rules(manip_frames=1))[11:] == [None, "not_first_frame", "not_first_frame"]


def test_a_retry_after_a_failed_attempt_keeps_its_own_first_frames() -> None:
    steps = episode((S, "search_source", "ok"), (N, "nav_source", "ok"), (P, "pick", "in_progress"),
                    (P, "pick", "in_progress"), (P, "pick", "pick failed: no object within 0.15 m"),
                    (P, "pick", "in_progress"), (P, "pick", "in_progress"), (P, "pick", "ok"))
    assert select(steps, Rules())[2:] == [None, None, "unreachable", None, None, None]


def test_a_stage_in_progress_is_not_an_unreachable_target_but_does_not_complete_a_pick() -> None:
    staged = episode((S, "search_source", "ok"), (N, "nav_source", "ok"), (P, "pick", "in_progress"),
                     (P, "pick", "in_progress"), (P, "pick", "pick failed: no object within 0.15 m"))
    assert select(staged, Rules()) == ["unreachable"] * 5       # the object was never picked
    with pytest.raises(ValueError, match="frames kept"):
        Rules(manip_frames=0)


def test_a_phase_never_completed_makes_its_side_unreachable() -> None:
    no_place = EXPERT[:6] + [StepFacts(6, L, "place", "place failed: no surface")]
    assert select(no_place, Rules()) == [None] * 4 + ["unreachable"] * 3
    no_pick = [replace(f, outcome="pick failed") if f.action == P else f for f in EXPERT]
    assert select(no_pick, Rules())[:4] == ["unreachable"] * 4


def test_an_outcome_of_another_action_says_nothing_about_the_target() -> None:
    steps = list(EXPERT)
    steps[1] = replace(steps[1], outcome="invalid_action", executed_gt=False)
    assert select(steps, Rules())[1] is None
    unknown = [replace(f, outcome=None) for f in EXPERT]      # a log without outcomes
    assert select(unknown, Rules()) == [None] * 7


def test_problems_and_visibility_are_reasons_and_all_steps_keeps_the_rest() -> None:
    steps = list(EXPERT)
    steps[0] = replace(steps[0], problem="prompt_drift")
    steps[2] = replace(steps[2], visibility="not_visible")
    steps[5] = replace(steps[5], visibility="invalid_backprojection")
    assert select(steps, Rules()) == ["prompt_drift", None, "not_visible", None, None,
                                      "invalid_backprojection", None]
    assert select(steps, Rules(all_steps=True)) == ["prompt_drift"] + [None] * 6
    assert select(steps, Rules(), same_receptacle=True) == ["same_receptacle"] * 7


@pytest.mark.parametrize("k,kept", [(1, [1]), (2, [1, 5]), (3, [1, 3, 5]), (9, [1, 2, 3, 4, 5])])
def test_waypoints_are_sampled_evenly_per_phase(k: int, kept: list[int]) -> None:
    steps = episode((S, "search_source", "ok"), *[(N, "nav_source", "ok")] * 5, (P, "pick", "ok"),
                    (S, "search_goal", "ok"), (N, "nav_goal", "ok"), (L, "place", "ok"))
    out = select(steps, Rules(nav_per_phase=k))
    assert [i for i in range(1, 6) if out[i] is None] == kept
    assert all(out[i] == "not_sampled" for i in range(1, 6) if i not in kept)
    assert out[8] is None                                  # each phase gets its own K


def test_rules_reject_nonsense() -> None:
    with pytest.raises(ValueError):
        Rules(nav_per_phase=0)


def test_same_receptacle_compares_names() -> None:
    info = EpisodeInfo("e", "t", "s", extra={"source_receptacle": "Oak Table ", "goal_receptacle": "oak table"})
    assert same_receptacle(info)
    assert not same_receptacle(replace(info, extra={"source_receptacle": "oak table", "goal_receptacle": "sofa"}))
    assert not same_receptacle(replace(info, extra={}))


# --- visibility and prompt checks on logged steps ---------------------------------------
@pytest.fixture(scope="module")
def logged(expert_logs: Path) -> tuple[EpisodeInputs, list[Step], EpisodeReader]:
    path = expert_logs / "test-000000.mcap"
    reader = EpisodeReader(path)
    return EpisodeInputs.of(reader.episode, reader.scene_frames), list(reader), reader


def _with_gt(step: Step, reader: EpisodeReader, **changes: object) -> Step:
    gt = {**step.record["ground_truth"], **changes}
    return Step({**step.record, "ground_truth": gt}, step.messages, reader.static_tf)


def _box_step(steps: list[Step], action: str) -> Step:
    return next(s for s in steps if _present(s.ground_truth).action == action)


def test_logged_expert_steps_are_visible_with_the_logged_prompt(logged) -> None:
    ep, steps, _ = logged
    hidden = 0
    for st in steps:
        c = extract(ep, st)
        assert c.facts.problem is None and c.facts.executed_gt
        assert c.sample is not None and c.sample.prompt.fingerprint == st.request["input_fingerprint"]
        if c.facts.visibility is not None:
            # only the reaching arm of a staged pick / place may hide its target: the view's
            # depth at the target is then nearer than the target
            assert c.facts.visibility == "not_visible" and st.ground_truth.action in ("pick", "place")
            u, v, z = _present(project(_present(st.ground_truth).point, _present(st.intrinsics),
                                       _present(st.camera_pose)))
            assert st.depth[int(v), int(u)] < z - 0.25
            hidden += 1
    assert hidden <= sum(st.ground_truth.action in ("pick", "place") for st in steps) // 2


@pytest.mark.parametrize("action", ["nav_to_point", "pick", "place"])
def test_a_target_behind_the_view_is_not_visible_and_one_behind_furniture_is_kept(logged, action: str) -> None:
    ep, steps, reader = logged
    st = _box_step(steps, action)
    pose = _present(st.camera_pose)
    forward = pose[:3, 2]
    behind = (np.asarray(_present(st.ground_truth).point) - 3.0 * forward).tolist()
    assert extract(ep, _with_gt(st, reader, point=behind)).facts.visibility == "not_visible"
    # as the authors label: a point in the image counts whatever the depth sees there
    farther = (np.asarray(_present(st.ground_truth).point) + 1.0 * forward).tolist()
    assert extract(ep, _with_gt(st, reader, point=farther)).facts.visibility is None


def test_a_box_without_depth_is_an_invalid_backprojection(logged) -> None:
    ep, steps, reader = logged
    st = _box_step(steps, "nav_to_point")
    no_depth = Step(st.record, [m for m in st.messages if m.topic != "/head_camera/depth/image_raw"], reader.static_tf)
    assert extract(ep, no_depth).facts.visibility == "invalid_backprojection"


def test_an_edited_question_or_a_missing_label_is_a_problem(logged) -> None:
    from owmm_logs import cdr
    from owmm_logs.contract import REQUEST
    from owmm_logs.digest import dumps
    from owmm_logs.episode import RawMessage
    ep, steps, reader = logged
    st = steps[1]
    no_request = Step(st.record, [m for m in st.messages if m.topic != REQUEST], reader.static_tf)
    assert extract(ep, no_request).facts.problem == "no_request"
    edited = cdr.encode_string(dumps(dict(st.request, history="something else happened")))
    msgs = [RawMessage(m.topic, m.log_time, edited) if m.topic == REQUEST else m for m in st.messages]
    assert extract(ep, Step(st.record, msgs, reader.static_tf)).facts.problem == "prompt_drift"
    unlabelled = Step({**st.record, "ground_truth": None}, st.messages, reader.static_tf)
    assert extract(ep, unlabelled).facts.problem == "no_ground_truth"
    off = _with_gt(_box_step(steps, "pick"), reader, box=[0, 0, 2000, 10])
    assert extract(ep, off).facts.problem == "bad_ground_truth"
