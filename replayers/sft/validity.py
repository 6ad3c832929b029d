"""Does the dataset measure something? Label spread and the trivial baselines' floor.

A benchmark on which a constant answer scores near the expert measures nothing, and a
training set whose labels sit in one spot teaches a model to answer that spot. stats.json
therefore reports, per box action, how many samples there are and where their label
centres fall (mean and standard deviation of x and y, 0–1000 units), the share of
navigation labels on the floor, steps and samples per episode, and the grounding score
the centre baseline (`baseline:center`: the right action, the centre box) earns on the
exported samples — the floor a model must clear.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

from owmm_logs.agent.types import GroundTruth
from owmm_logs.metrics import DIAG, GROUNDING_KINDS, box_center, mean_std
from owmm_logs.vlm.baseline import CENTER_BOX

FLOOR_TOLERANCE_M = 0.05
"""A navigation label is on the floor when its 3D point lies this close to floor height."""


class ValidityStats:
    """Filled with every kept sample's ground truth; `to_json` is stats.json's "validity"."""

    def __init__(self) -> None:
        self._x: dict[str, list[float]] = defaultdict(list)
        self._y: dict[str, list[float]] = defaultdict(list)
        self._center: dict[str, list[float]] = defaultdict(list)
        self._nav_points = 0
        self._nav_floor = 0
        self._steps: list[int] = []
        self._samples: list[int] = []

    def merge(self, other: "ValidityStats") -> None:
        """Append `other`'s labels after this one's (the order a serial export adds them)."""
        for mine, theirs in ((self._x, other._x), (self._y, other._y), (self._center, other._center)):
            for k, v in theirs.items():
                mine[k].extend(v)
        self._nav_points += other._nav_points
        self._nav_floor += other._nav_floor
        self._steps.extend(other._steps)
        self._samples.extend(other._samples)

    def add_episode(self, steps: int, samples: int) -> None:
        self._steps.append(steps)
        self._samples.append(samples)

    def add_label(self, gt: GroundTruth) -> None:
        if gt.action not in GROUNDING_KINDS or gt.box is None:
            return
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
        }
