"""Key-step selection and filters: which logged steps become training samples.

The paper's pipeline keeps only the steps where the expert makes a decision worth
learning, and drops the ones whose label cannot be trusted. A log here holds every
agent step, each with its ground truth (what the expert does), so selection works on
the logged steps of one episode at a time. Every dropped step is counted under the
*first* reason below that applies (the reason names are the keys of stats.json).

Episode rules (every step of the episode is dropped):

* ``same_receptacle`` — the episode's source and goal receptacles coincide
  (``episode.extra["source_receptacle"] == extra["goal_receptacle"]``, ignoring case and
  surrounding spaces): moving an object onto where it already is teaches nothing.
* ``green_point_check`` — only for an arm-workspace export (`ExportOptions.arm_workspace`):
  a kept pick sample has no green point on the object's box, or a place sample fewer than
  13 on the goal's (the authors' checks, `replayers.sft.arm_variant`).

Step rules, in order:

1. ``no_ground_truth`` — the step has no ground truth: there is no label.
2. ``no_request`` — the step has no logged request: the question is unknown.
3. ``prompt_drift`` — the prompt rebuilt from the log (`build_prompt` with the logged task,
   scene frames, head-camera bytes and logged history) does not reproduce the logged input
   fingerprint (the training text would not be what the model was asked), or one of its
   text parts holds InternVL's ``<image>`` placeholder (the text would not split back into
   the question).
4. ``bad_image`` — an image of the question does not decode (its size is unknown, and
   no trainer could read it).
5. ``bad_ground_truth`` — the ground truth cannot be written as an answer (a box outside
   0–1000, a search without a frame …).
6. Key steps. The *phase* of a step is its record's ``phase`` (search_source, nav_source,
   pick, search_goal, nav_goal, place; the ground truth's ``extra.phase``, else its action,
   when absent); a step *starts a phase* when its phase differs from the previous step's.

   * ``not_phase_start`` — a ``search_scene_frame`` step that does not start its phase
     (the search is learnt at each phase start; repeats of it are not);
   * ``not_first_frame`` — a ``pick`` / ``place`` step after the first `Rules.manip_frames`
     (default 3, as the paper) of its attempt (a staged pick or place spans several steps; a
     step after a failed one starts a new attempt);
   * ``nav_to_point`` steps are all candidates (waypoints along the path), see 9.
7. ``unreachable`` — the target could not be reached. Either the step's own outcome is
   neither ``ok`` nor ``in_progress`` (a stage of a pick or place before its last) while the
   robot executed the ground-truth action (so the outcome is about that target; a step
   without an outcome is not judged); or the step belongs to the object side of the task
   (search_source, nav_source, pick) and the episode never picked the object, or to the goal
   side (search_goal, nav_goal, place) and it never placed it (a pick / place step with
   outcome ``ok``).
8. Visibility, for box actions, from the step's depth image, intrinsics and camera pose:

   * ``invalid_backprojection`` — the ground-truth box centre has no valid depth in the
     box (`back_project` gives no point), or the step has no depth / intrinsics / pose;
   * ``not_visible`` — the label's point (a waypoint's base position ahead, the object, the
     place point) does not project into the image in front of the camera. As in the authors'
     pipeline its depth is not compared (a stretch may turn behind furniture, and a pick /
     place box is the visible part of its object or receptacle).
9. ``not_sampled`` — with a per-phase cap K on waypoints, the ``nav_to_point`` steps that
   pass every rule above are sampled K per phase, evenly along the path (first and last
   included).

With ``all_steps`` only rules 1–5 apply: every step with a faithful question and a usable
label is kept (a test split scored like the logs it came from).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from owmm_logs.contract import OUTCOME_IN_PROGRESS, OUTCOME_OK

SEARCH, NAV, PICK, PLACE = "search_scene_frame", "nav_to_point", "pick", "place"

OBJECT_SIDE = frozenset({"search_source", "nav_source", "pick"})
GOAL_SIDE = frozenset({"search_goal", "nav_goal", "place"})

EPISODE_REASONS = ("same_receptacle", "green_point_check")
STEP_REASONS = ("no_ground_truth", "no_request", "prompt_drift", "bad_image", "bad_ground_truth", "not_phase_start",
                "not_first_frame", "unreachable", "invalid_backprojection", "not_visible", "not_sampled")
REASONS = EPISODE_REASONS + STEP_REASONS
"""Every drop reason, in the order they are tested (and reported)."""


@dataclass(frozen=True)
class Rules:
    """How strictly to select. `nav_per_phase` None keeps every waypoint that passes."""
    all_steps: bool = False
    nav_per_phase: int | None = None
    manip_frames: int = 3

    def __post_init__(self) -> None:
        if self.manip_frames < 1:
            raise ValueError(f"the pick / place frames kept must be ≥ 1, not {self.manip_frames}")
        if self.nav_per_phase is not None and self.nav_per_phase < 1:
            raise ValueError(f"the waypoints per phase must be ≥ 1, not {self.nav_per_phase}")


@dataclass(frozen=True)
class StepFacts:
    """What selection needs to know of one logged step (computed while the step is read).

    `problem` is a reason of rules 1–5 already found; `visibility` one of rule 8 (None:
    visible, or not a box action); `executed_gt` whether the robot executed the
    ground-truth action, so that `outcome` speaks about the ground truth's target."""
    index: int
    action: str | None
    phase: str | None
    outcome: str | None
    executed_gt: bool = True
    problem: str | None = None
    visibility: str | None = None


def _phase_key(f: StepFacts) -> str | None:
    return f.phase if f.phase is not None else f.action


def _completed(facts: Sequence[StepFacts]) -> tuple[bool | None, bool | None]:
    """Whether the episode picked / placed the object; None when its steps have no outcome."""
    if all(f.outcome is None for f in facts):
        return None, None
    picked = any(f.outcome == OUTCOME_OK and (f.phase == "pick" or (f.phase is None and f.action == PICK))
                 for f in facts)
    placed = any(f.outcome == OUTCOME_OK and (f.phase == "place" or (f.phase is None and f.action == PLACE))
                 for f in facts)
    return picked, placed


def _sample(n: int, k: int) -> set[int]:
    """k of n positions, evenly spread, first and last included."""
    if n <= k:
        return set(range(n))
    if k == 1:
        return {0}
    return {round(i * (n - 1) / (k - 1)) for i in range(k)}


def select(facts: Sequence[StepFacts], rules: Rules, same_receptacle: bool = False) -> list[str | None]:
    """The drop reason of each step of one episode (None: kept), in step order."""
    if same_receptacle:
        return ["same_receptacle"] * len(facts)
    picked, placed = _completed(facts)
    out: list[str | None] = []
    previous: str | None = None
    run = 0                                   # the step's position in its phase's run (0: starts it)
    failed = False                            # the previous step's attempt failed
    for i, f in enumerate(facts):
        phase = _phase_key(f)
        # a new phase, or a new attempt after a failed one, starts a run of its own
        run = 0 if i == 0 or phase != previous or failed else run + 1
        previous = phase
        failed = f.outcome not in (None, OUTCOME_OK, OUTCOME_IN_PROGRESS)
        out.append(f.problem or (None if rules.all_steps else _step_reason(f, run, rules, picked, placed)))
    if rules.nav_per_phase is not None and not rules.all_steps:
        by_phase: dict[str | None, list[int]] = {}
        for i, f in enumerate(facts):
            if out[i] is None and f.action == NAV:
                by_phase.setdefault(_phase_key(f), []).append(i)
        for positions in by_phase.values():
            keep = _sample(len(positions), rules.nav_per_phase)
            for j, i in enumerate(positions):
                if j not in keep:
                    out[i] = "not_sampled"
    return out


def _step_reason(f: StepFacts, run: int, rules: Rules, picked: bool | None, placed: bool | None) -> str | None:
    if f.action == SEARCH and run > 0:
        return "not_phase_start"
    if f.action in (PICK, PLACE) and run >= rules.manip_frames:
        return "not_first_frame"
    if f.executed_gt and f.outcome is not None and f.outcome not in (OUTCOME_OK, OUTCOME_IN_PROGRESS):
        return "unreachable"
    if (f.phase in OBJECT_SIDE and picked is False) or (f.phase in GOAL_SIDE and placed is False):
        return "unreachable"
    return f.visibility
