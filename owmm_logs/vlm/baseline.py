"""Trivial baselines: the floor any benchmark report should print next to a model.

* ``baseline:center`` — the right action and, for a search, the right frame (both read from
  the step's ground truth, as the oracle does), but always the centre box
  ``[[480, 480, 520, 520]]``. On a faithful benchmark it scores perfectly on decision-making
  and retrieval and poorly on grounding: whatever grounding it earns is what the data gives
  away for free.
* ``baseline:random?seed=N`` — a random valid answer: one of the four actions, a random
  frame among the prompt's scene frames, a random box. It needs no ground truth. Its draws
  depend only on the seed and the step id, so any worker order gives the same answers.

Answers are written in the paper's JSON format (`agent.parse.format_answer`), so they go
through the same parser as a real model's.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from owmm_logs.agent.types import GroundTruth
from owmm_logs.contract import ACTIONS
from owmm_logs.vlm.base import ModelAnswer, ModelRequest
from owmm_logs.vlm.oracle import OracleModel

BASELINES = ("center", "random")
CENTER_BOX = (480.0, 480.0, 520.0, 520.0)
"""The centre baseline's box: 40 units wide, at the image centre."""
RANDOM_MIN_SIDE = 20.0
"""The random baseline's boxes are at least this wide and tall (0–1000 units)."""


class CenterBaseline(OracleModel):
    """`Model` answering the ground truth's action and frame with the centre box."""

    @property
    def model_id(self) -> str:
        return "baseline:center"

    def answer_for(self, gt: GroundTruth) -> GroundTruth:
        box = None if gt.action == "search_scene_frame" else CENTER_BOX
        return GroundTruth(gt.action, box=box, frame=gt.frame, extra={"reasoning": "baseline"})

    def __repr__(self) -> str:
        return "CenterBaseline()"


class RandomBaseline:
    """`Model` answering a random valid action, frame and box, seeded per step."""

    def __init__(self, seed: int = 0) -> None:
        from owmm_logs.agent.parse import format_answer
        self._format = format_answer
        self.seed = int(seed)

    @property
    def model_id(self) -> str:
        return f"baseline:random?seed={self.seed}"

    @property
    def decoding(self) -> dict[str, Any]:
        return {"seed": self.seed}

    def _rng(self, step_id: str) -> np.random.Generator:
        digest = hashlib.sha256(step_id.encode("utf-8")).digest()
        return np.random.default_rng(np.random.SeedSequence([self.seed, int.from_bytes(digest[:8], "little")]))

    def answer(self, request: ModelRequest) -> ModelAnswer:
        rng = self._rng(request.step_id)
        action = ACTIONS[int(rng.integers(len(ACTIONS)))]
        if action == "search_scene_frame":
            n = sum(1 for img in request.prompt.images if img.role == "scene") or 1
            text = self._format(action, frame=int(rng.integers(1, n + 1)), reasoning="baseline", summarization="")
        else:
            x1, y1 = (float(v) for v in rng.uniform(0.0, 1000.0 - RANDOM_MIN_SIDE, 2))
            x2 = float(rng.uniform(x1 + RANDOM_MIN_SIDE, 1000.0))
            y2 = float(rng.uniform(y1 + RANDOM_MIN_SIDE, 1000.0))
            text = self._format(action, box=(x1, y1, x2, y2), reasoning="baseline", summarization="")
        return ModelAnswer(text=text, model_id=self.model_id, latency_s=None)

    def close(self) -> None:
        pass

    def __repr__(self) -> str:
        return f"RandomBaseline(seed={self.seed})"
