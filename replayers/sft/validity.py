"""Does the dataset measure something? Label spread and the trivial baselines' floor.

A benchmark on which a constant answer scores near the expert measures nothing, and a
training set whose labels sit in one spot teaches a model to answer that spot. stats.json
therefore reports, per box action, how many samples there are and where their label
centres fall (mean and standard deviation of x and y, 0–1000 units), the share of
navigation labels on the floor, steps and samples per episode, and the grounding score
the centre baseline (`baseline:center`: the right action, the centre box) earns on the
exported samples — the floor a model must clear.

It also carries the floors of the agents `owmm replay --floor --floor-fit` fits on a
train set (`owmm_logs.vlm.floor_fit`), here **fitted in-sample on this same dataset and
scored on it** (``fitted_floors_in_sample``): per grounding kind the best constant point
with its paper score and hit rate, and the decision-making rate of the history-only
agent (the most frequent action after each exact history). In-sample numbers flatter
the fitted agents; on held-out data they are what `--floor-fit` measures.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from typing import Any, TypeVar

from owmm_logs.agent.types import GroundTruth
from owmm_logs.metrics import DIAG, GROUNDING_KINDS, box_center, box_contains, mean_std
from owmm_logs.vlm.baseline import CENTER_BOX
from owmm_logs.vlm.floor_fit import constant_point, masked_history

IN_SAMPLE_NOTE = ("fitted in-sample on this same dataset and scored on it (optimistic); "
                  "`owmm replay --floor --floor-fit TRAIN_DATASET` measures these agents on held-out inputs")

FLOOR_TOLERANCE_M = 0.05
"""A navigation label is on the floor when its 3D point lies this close to floor height."""


class ValidityStats:
    """Filled with every kept sample's ground truth; `to_json` is stats.json's "validity"."""

    def __init__(self) -> None:
        self._x: dict[str, list[float]] = defaultdict(list)
        self._y: dict[str, list[float]] = defaultdict(list)
        self._center: dict[str, list[float]] = defaultdict(list)
        self._boxes: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
        self._history: Counter[tuple[str, str]] = Counter()      # (history, action) → samples
        self._masked: Counter[tuple[str, str]] = Counter()       # (history, names masked; action)
        self._nav_points = 0
        self._nav_floor = 0
        self._steps: list[int] = []
        self._samples: list[int] = []

    def merge(self, other: ValidityStats) -> None:
        """Append `other`'s labels after this one's (the order a serial export adds them)."""
        for mine, theirs in ((self._x, other._x), (self._y, other._y), (self._center, other._center)):
            _append_lists(mine, theirs)
        _append_lists(self._boxes, other._boxes)
        self._history.update(other._history)
        self._masked.update(other._masked)
        self._nav_points += other._nav_points
        self._nav_floor += other._nav_floor
        self._steps.extend(other._steps)
        self._samples.extend(other._samples)

    def add_episode(self, steps: int, samples: int) -> None:
        self._steps.append(steps)
        self._samples.append(samples)

    def add_label(self, gt: GroundTruth, history: str | None = None, task: str = "") -> None:
        """One kept sample's label; `history` is its prompt's history text (None: not
        known, the sample does not count for the history-only floors) and `task` its
        instruction (whose names the masked floor hides)."""
        if history is not None:
            self._history[(history, gt.action)] += 1
            self._masked[(masked_history(history, task), gt.action)] += 1
        if gt.action not in GROUNDING_KINDS or gt.box is None:
            return
        x1, y1, x2, y2 = gt.box
        self._boxes[gt.action].append((float(x1), float(y1), float(x2), float(y2)))
        cx, cy = box_center(gt.box)
        self._x[gt.action].append(cx)
        self._y[gt.action].append(cy)
        d = math.hypot(cx - (CENTER_BOX[0] + CENTER_BOX[2]) / 2, cy - (CENTER_BOX[1] + CENTER_BOX[3]) / 2)
        self._center[GROUNDING_KINDS[gt.action]].append(1.0 - d / DIAG)
        if gt.action == "nav_to_point" and gt.point is not None:
            self._nav_points += 1
            self._nav_floor += abs(float(gt.point[2])) <= FLOOR_TOLERANCE_M

    def to_json(self) -> dict[str, Any]:
        labels = {a: {"count": len(self._x[a]), "center_x": mean_std(self._x[a]), "center_y": mean_std(self._y[a])}
                  for a in GROUNDING_KINDS}
        floor = {kind: mean_std(self._center[kind]) for kind in GROUNDING_KINDS.values()}
        return {
            "labels": labels,
            "navigation_on_floor": (round(self._nav_floor / self._nav_points, 4) if self._nav_points else None),
            "per_episode": {"steps": mean_std([float(n) for n in self._steps]),
                            "samples": mean_std([float(n) for n in self._samples])},
            "center_baseline_grounding": floor,
            "fitted_floors_in_sample": self._fitted_floors(),
        }

    def _fitted_floors(self) -> dict[str, Any]:
        constant: dict[str, Any] = {}
        for action, kind in GROUNDING_KINDS.items():
            centres = list(zip(self._x[action], self._y[action]))
            p = constant_point(centres)
            scores = [1.0 - math.hypot(p[0] - x, p[1] - y) / DIAG for x, y in centres]
            hits = sum(box_contains(b, p) for b in self._boxes[action])
            n = len(self._boxes[action])
            constant[kind] = {"action": action, "point": list(p), "grounding": mean_std(scores),
                              "hit_rate": hits / n if n else None}
        return {"note": IN_SAMPLE_NOTE,
                "constant_point": constant,
                "history_decision": _best_by_history(self._history),
                "masked_history_decision": _best_by_history(self._masked)}


def _best_by_history(table: Counter[tuple[str, str]]) -> dict[str, Any]:
    """The in-sample decision-making of the most frequent action after each history."""
    best: dict[str, int] = {}
    for (history, _), c in table.items():
        best[history] = max(best.get(history, 0), c)
    count = sum(table.values())
    correct = sum(best.values())
    return {"correct": correct, "count": count, "rate": correct / count if count else None, "histories": len(best)}


_T = TypeVar("_T")


def _append_lists(mine: dict[str, list[_T]], theirs: dict[str, list[_T]]) -> None:
    """Append each of `theirs`' lists to `mine`'s of the same key (`mine` is a defaultdict)."""
    for k, v in theirs.items():
        mine[k].extend(v)
