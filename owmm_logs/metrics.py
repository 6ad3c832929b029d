"""The paper's metrics (docs/design.md §5), computed one way for every consumer.

Single step — what `owmm replay` reports, over steps with ground truth:

* **ego-centric decision-making**: the predicted action equals the ground-truth action.
  An answer that does not parse into a known action counts as wrong. An answer whose
  action name reads correctly but whose ``action_information`` is malformed counts as
  the right decision; the malformed part costs it in retrieval or grounding instead.
* **image retrieval**: over ground-truth ``search_scene_frame`` steps, the predicted
  frame index equals the ground-truth one.
* **affordance grounding**, per kind (object = pick, receptacle = place, navigation =
  nav_to_point, by the ground truth's action): ``s = 1[valid] · (1 − d / diag)`` where
  ``1[valid]`` needs the right action and a valid box, ``d`` is the distance between the
  predicted box centre and the ground-truth point (the centre of the ground-truth box),
  both in 0–1000 units, and ``diag = 1000·√2``. Reported as mean ± standard deviation
  (population std, ddof = 0, so one step has std 0).

Beside the paper's, metrics that separate models the paper's score may not (its
``1 − d/diag`` gives a centred guess ~0.8): per grounding kind the **hit rate** (the
predicted box centre lies inside the ground-truth box, edges included; 0 for a wrong
action or an invalid box) and the **IoU** of the predicted and ground-truth boxes (0
likewise), and a **95 % percentile-bootstrap interval** of the paper's score, of the hit
rate and of the decision-making and retrieval rates (`BOOTSTRAP_RESAMPLES` resamples
drawn by ``numpy.random.default_rng(BOOTSTRAP_SEED)``, so the same scores give the same
bytes).

Episodic — what the simulator reports over whole episodes: rates of task success,
image retrieval per phase, closeness of the base, grasping, each at the strict and the
lenient tolerance of `EPISODIC_TOLERANCES`, and the count of dead loops. The simulator
records one fact dict per episode (`EPISODE_FACT_KEYS`); `episodic_rates` turns many
of them into the rates, so the thresholds live here and nowhere else.

Everything here is pure and deterministic: the same inputs give the same floats, and
the output dicts have the same keys in the same order whatever the inputs.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from owmm_logs.agent.parse import Action
from owmm_logs.agent.types import GroundTruth
from owmm_logs.errors import OwmmError

DIAG = 1000.0 * math.sqrt(2.0)
"""The image diagonal in normalised 0–1000 units."""

GROUNDING_KINDS: dict[str, str] = {"pick": "object", "place": "receptacle", "nav_to_point": "navigation"}
"""Ground-truth action → affordance-grounding kind, as in the paper's Table 1."""
GROUNDING_ORDER = ("object", "receptacle", "navigation")

SEARCH = "search_scene_frame"

BOOTSTRAP_RESAMPLES = 1000
BOOTSTRAP_SEED = 0
"""The 95 % intervals: percentile bootstrap, this many resamples, this seed (every interval
draws from its own generator seeded so: an interval depends only on its own values)."""


class MetricsError(OwmmError):
    """Facts handed to a metric are malformed (a missing key, a value of the wrong type)."""


# --- single step -----------------------------------------------------------------
@dataclass(frozen=True)
class StepScore:
    """The scores of one predicted action against its ground truth.

    `retrieval` is None unless the ground truth is a frame search; `grounding`,
    `grounding_kind`, `hit` and `iou` are None unless the ground truth is a box action
    with a box (then `hit` is False and `iou` 0 for a wrong action or an invalid box).
    `distance` is None too when the prediction has no usable box.
    """
    decision: bool
    retrieval: bool | None = None
    grounding: float | None = None
    grounding_kind: str | None = None
    distance: float | None = None
    hit: bool | None = None
    iou: float | None = None

    def to_json(self) -> dict[str, Any]:
        return {"decision": self.decision, "retrieval": self.retrieval, "grounding": self.grounding,
                "grounding_kind": self.grounding_kind, "distance": self.distance, "hit": self.hit,
                "iou": self.iou}


def box_center(box: Iterable[float]) -> tuple[float, float]:
    """Centre of an xyxy box in 0–1000 units."""
    x1, y1, x2, y2 = (float(v) for v in box)
    return ((x1 + x2) / 2.0, (y1 + y2) / 2.0)


def center_distance(a: Iterable[float], b: Iterable[float]) -> float:
    """Distance between the centres of two xyxy boxes, in 0–1000 units."""
    (ax, ay), (bx, by) = box_center(a), box_center(b)
    return math.hypot(ax - bx, ay - by)


def box_contains(box: Sequence[float], point: Sequence[float]) -> bool:
    """Whether an xyxy box holds a point, its edges included."""
    x1, y1, x2, y2 = (float(v) for v in box)
    x, y = float(point[0]), float(point[1])
    return min(x1, x2) <= x <= max(x1, x2) and min(y1, y2) <= y <= max(y1, y2)


def box_iou(a: Sequence[float], b: Sequence[float]) -> float:
    """Intersection over union of two xyxy boxes (0 when they do not overlap, or both
    have no area)."""
    ax1, ay1, ax2, ay2 = (float(v) for v in a)
    bx1, by1, bx2, by2 = (float(v) for v in b)
    iw = min(ax2, bx2) - max(ax1, bx1)
    ih = min(ay2, by2) - max(ay1, by1)
    inter = iw * ih if iw > 0 and ih > 0 else 0.0
    union = max(0.0, ax2 - ax1) * max(0.0, ay2 - ay1) + max(0.0, bx2 - bx1) * max(0.0, by2 - by1) - inter
    return inter / union if union > 0 else 0.0


def score_step(predicted: Action, truth: GroundTruth) -> StepScore:
    """Score one parsed answer against the step's ground truth (docs/design.md §5)."""
    decision = predicted.kind is not None and predicted.kind == truth.action
    if truth.action == SEARCH:
        if truth.frame is None:
            return StepScore(decision=decision)
        right = decision and predicted.valid and predicted.frame is not None \
            and int(predicted.frame) == int(truth.frame)
        return StepScore(decision=decision, retrieval=bool(right))
    kind = GROUNDING_KINDS.get(truth.action)
    if kind is None or truth.box is None:
        return StepScore(decision=decision)
    if not (decision and predicted.valid and predicted.box is not None):
        return StepScore(decision=decision, grounding=0.0, grounding_kind=kind, hit=False, iou=0.0)
    d = center_distance(predicted.box, truth.box)
    return StepScore(decision=decision, grounding=max(0.0, 1.0 - d / DIAG), grounding_kind=kind, distance=d,
                     hit=box_contains(truth.box, box_center(predicted.box)), iou=box_iou(predicted.box, truth.box))


def _interval(lo: float, hi: float) -> list[float]:
    return [float(lo), float(hi)]


def bootstrap_mean_ci(values: Sequence[float], resamples: int = BOOTSTRAP_RESAMPLES,
                      seed: int = BOOTSTRAP_SEED) -> list[float] | None:
    """The 95 % percentile-bootstrap interval ``[lo, hi]`` of the mean of `values` (None
    for no values). Deterministic: the same values give the same interval."""
    x = np.asarray(values, dtype=float)
    n = len(x)
    if n == 0:
        return None
    if np.all(x == x[0]):
        return _interval(x[0], x[0])
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    batch = max(1, min(resamples, 4_000_000 // n))     # bounded memory whatever n
    for start in range(0, resamples, batch):
        rows = min(batch, resamples - start)
        means[start:start + rows] = x[rng.integers(0, n, size=(rows, n))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return _interval(lo, hi)


def bootstrap_rate_ci(correct: int, count: int, resamples: int = BOOTSTRAP_RESAMPLES,
                      seed: int = BOOTSTRAP_SEED) -> list[float] | None:
    """The 95 % percentile-bootstrap interval of a rate `correct / count` (None for no
    count). A resample of n yes/no outcomes has a binomial number of yeses, so it is
    drawn as one: the same interval as resampling the outcomes, from their counts alone."""
    if count <= 0:
        return None
    if correct in (0, count):
        return _interval(correct / count, correct / count)
    rng = np.random.default_rng(seed)
    rates = rng.binomial(count, correct / count, size=resamples) / count
    lo, hi = np.percentile(rates, [2.5, 97.5])
    return _interval(lo, hi)


def _rate(correct: int, count: int) -> dict[str, Any]:
    return {"correct": correct, "count": count, "rate": (correct / count) if count else None,
            "ci95": bootstrap_rate_ci(correct, count)}


def mean_std(values: list[float]) -> dict[str, Any]:
    """Count, mean and population standard deviation (None for no values)."""
    n = len(values)
    if not n:
        return {"count": 0, "mean": None, "std": None}
    mean = math.fsum(values) / n
    var = math.fsum((v - mean) ** 2 for v in values) / n
    return {"count": n, "mean": mean, "std": math.sqrt(var)}


class SingleStepAccumulator:
    """Collects step scores and gives the single-step metrics of docs/design.md §5.

    Scores are added as `StepScore` objects or as their JSON form (what `owmm replay`
    keeps in steps.jsonl), so a summary can be recomputed from a run's files alone.
    """

    def __init__(self) -> None:
        self._decision = [0, 0]
        self._retrieval = [0, 0]
        self._grounding: dict[str, list[float]] = {k: [] for k in GROUNDING_ORDER}
        self._hits: dict[str, list[int]] = {k: [0, 0] for k in GROUNDING_ORDER}   # [hits, counted]
        self._iou: dict[str, list[float]] = {k: [] for k in GROUNDING_ORDER}

    def add(self, score: StepScore | Mapping[str, Any]) -> None:
        s = score.to_json() if isinstance(score, StepScore) else score
        self._decision[1] += 1
        self._decision[0] += bool(s.get("decision"))
        if s.get("retrieval") is not None:
            self._retrieval[1] += 1
            self._retrieval[0] += bool(s["retrieval"])
        kind = s.get("grounding_kind")
        if kind is not None and s.get("grounding") is not None:
            if kind not in self._grounding:
                raise MetricsError(f"unknown grounding kind {kind!r} (known: {', '.join(GROUNDING_ORDER)})")
            self._grounding[kind].append(float(s["grounding"]))
            # (scores written before hit and IoU existed have neither: they count in the
            # paper's score only)
            if s.get("hit") is not None:
                self._hits[kind][1] += 1
                self._hits[kind][0] += bool(s["hit"])
            if s.get("iou") is not None:
                self._iou[kind].append(float(s["iou"]))

    @property
    def count(self) -> int:
        return self._decision[1]

    def result(self) -> dict[str, Any]:
        """``{"decision_making": {correct, count, rate, ci95}, "image_retrieval": {…},
        "grounding": {"object" | "receptacle" | "navigation": {count, mean, std, ci95,
        hit_count, hit_rate, hit_ci95, iou_count, iou_mean, iou_std}}}``: `count`, `mean`
        and `std` are the paper's score, `ci95` its interval ``[lo, hi]``, `hit_*` the hit
        rate over `hit_count` steps, `iou_*` the IoU over `iou_count` steps. A rate, mean,
        std or interval is None where nothing was counted."""
        return {"decision_making": _rate(*self._decision),
                "image_retrieval": _rate(*self._retrieval),
                "grounding": {k: self._kind(k) for k in GROUNDING_ORDER}}

    def _kind(self, kind: str) -> dict[str, Any]:
        hits, counted = self._hits[kind]
        iou = mean_std(self._iou[kind])
        return {**mean_std(self._grounding[kind]), "ci95": bootstrap_mean_ci(self._grounding[kind]),
                "hit_count": counted, "hit_rate": hits / counted if counted else None,
                "hit_ci95": bootstrap_rate_ci(hits, counted),
                "iou_count": iou["count"], "iou_mean": iou["mean"], "iou_std": iou["std"]}


def single_step_metrics(scores: Iterable[StepScore | Mapping[str, Any]]) -> dict[str, Any]:
    """The single-step metrics of many step scores (see `SingleStepAccumulator.result`)."""
    acc = SingleStepAccumulator()
    for s in scores:
        acc.add(s)
    return acc.result()


# --- episodic ----------------------------------------------------------------------
EPISODIC_TOLERANCES: dict[str, dict[str, float]] = {
    # metres; a fact passes a tolerance when its distance is ≤ the threshold
    "strict": {"task_success": 0.85, "close_to_object": 1.5, "close_to_goal": 1.5, "object_picked": 0.15},
    "lenient": {"task_success": 1.7, "close_to_object": 2.0, "close_to_goal": 2.0, "object_picked": 0.8},
}
"""Thresholds of the episodic metrics (docs/design.md §5), the paper's strict / lenient pairs:
object–goal distance for full success (0.85 / 1.7 m), base distance before picking or
placing (1.5 / 2.0 m), end effector–object distance at the grasp (0.15 / 0.8 m, as in
HomeRobot)."""

EPISODE_FACT_KEYS: dict[str, str] = {
    "episode_id": "the episode's id (str)",
    "object_to_goal_m": "final distance of the object to the goal receptacle (m), None if never placed",
    "retrieved_object_frame": "the right scene frame was retrieved in the object phase (bool)",
    "retrieved_goal_frame": "the right scene frame was retrieved in the goal phase (bool)",
    "base_to_object_m": "base distance to the object when the pick was executed (m), None if never",
    "base_to_goal_m": "base distance to the goal receptacle when the place was executed (m), None if never",
    "grasp_to_object_m": "end effector–object distance at the grasp (m), None if no grasp was tried",
    "dead_loop": "the episode ended by a dead loop (bool)",
}
"""The facts the simulator records per episode, one dict per episode."""

_DISTANCE_FACTS = {"task_success": "object_to_goal_m", "close_to_object": "base_to_object_m",
                   "close_to_goal": "base_to_goal_m", "object_picked": "grasp_to_object_m"}
EPISODIC_ORDER = ("task_success", "image_retrieval_object", "image_retrieval_goal",
                  "close_to_object", "close_to_goal", "object_picked")
# How tables name the episodic metrics (the paper's wording), for every table that shows them.
EPISODIC_LABELS = {"task_success": "full task success", "image_retrieval_object": "image retrieval (object)",
                   "image_retrieval_goal": "image retrieval (goal)", "close_to_object": "robot close to object",
                   "close_to_goal": "robot close to goal", "object_picked": "object picked"}


def episodic_cell(cell: Mapping[str, Any] | None, episodes: int) -> str:
    """One episodic rate as a table shows it: ``62.5% (5/8)``, ``—`` with no episode."""
    if not cell or cell.get("rate") is None:
        return "—"
    return f"{100 * cell['rate']:.1f}% ({cell['count']}/{episodes})"


def _fact_distance(facts: Mapping[str, Any], key: str, where: str) -> float | None:
    v = facts[key]
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)) or v < 0:
        raise MetricsError(f"{where}: {key} must be a non-negative distance in metres or None, not {v!r}")
    return float(v)


def _fact_flag(facts: Mapping[str, Any], key: str, where: str) -> bool:
    v = facts[key]
    if not isinstance(v, bool):
        raise MetricsError(f"{where}: {key} must be true or false, not {v!r}")
    return v


def episode_passes(facts: Mapping[str, Any], tolerance: str = "strict") -> dict[str, bool]:
    """Which episodic criteria one episode meets at `tolerance` ("strict" | "lenient").
    A distance that is None (the phase was never reached) fails every tolerance."""
    if tolerance not in EPISODIC_TOLERANCES:
        raise MetricsError(f"unknown tolerance {tolerance!r} (known: {', '.join(EPISODIC_TOLERANCES)})")
    if not isinstance(facts, Mapping):
        raise MetricsError(f"episode facts must be a dict, not {type(facts).__name__}")
    where = f"episode {facts.get('episode_id', '?')}"
    missing = [k for k in EPISODE_FACT_KEYS if k not in facts]
    if missing:
        raise MetricsError(f"{where}: missing fact{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
    thresholds = EPISODIC_TOLERANCES[tolerance]
    out: dict[str, bool] = {}
    for name in EPISODIC_ORDER:
        if name == "image_retrieval_object":
            out[name] = _fact_flag(facts, "retrieved_object_frame", where)
        elif name == "image_retrieval_goal":
            out[name] = _fact_flag(facts, "retrieved_goal_frame", where)
        else:
            d = _fact_distance(facts, _DISTANCE_FACTS[name], where)
            out[name] = d is not None and d <= thresholds[name]
    return out


def episodic_rates(episodes: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """The episodic metrics over many episodes' facts (keys: `EPISODE_FACT_KEYS`).

    Returns ``{"episodes": n, "dead_loops": k, "tolerances": EPISODIC_TOLERANCES,
    "strict": {metric: {"count": passed, "rate": passed / n}}, "lenient": {…}}`` with the
    metrics of `EPISODIC_ORDER`; rates are None when there is no episode. Raises
    `MetricsError` for malformed facts, naming the episode.
    """
    counts = {t: dict.fromkeys(EPISODIC_ORDER, 0) for t in EPISODIC_TOLERANCES}
    n = dead = 0
    for facts in episodes:
        for tol in EPISODIC_TOLERANCES:
            for name, ok in episode_passes(facts, tol).items():
                counts[tol][name] += ok
        dead += _fact_flag(facts, "dead_loop", f"episode {facts.get('episode_id', '?')}")
        n += 1
    out: dict[str, Any] = {"episodes": n, "dead_loops": dead,
                           "tolerances": {t: dict(v) for t, v in EPISODIC_TOLERANCES.items()}}
    for tol in EPISODIC_TOLERANCES:
        out[tol] = {name: {"count": c, "rate": (c / n) if n else None} for name, c in counts[tol].items()}
    return out
