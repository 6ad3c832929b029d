"""The oracle model: answers every step with its ground truth.

It exists to test everything around the model — the agent loop, the planners, the
log, replay scoring — with a perfect, deterministic answerer, and to make demo
episodes without a served model. Its answers are written in the paper's JSON format
by `agent.parse.format_answer`, so they go through the same parser as a real model's,
with the box in the convention they are parsed in (its ``box_format`` option, else the
request's: an oracle replayed on an xywh dataset answers xywh and stays perfect).
"""

from __future__ import annotations

from typing import Any

from owmm_logs.agent.types import GroundTruth
from owmm_logs.contract import ACTIONS
from owmm_logs.errors import ModelError
from owmm_logs.vlm.base import (
    ModelAnswer,
    ModelRequest,
    answering_box_format,
    model_box_format,
)

ORACLE_ID = "oracle"

# Short, fixed texts for answers whose ground truth carries no reasoning or
# summarization of its own (`GroundTruth.extra["reasoning"|"summarization"]`).
_REASONING = {
    "search_scene_frame": "The target is not in the current view. Image-{frame} shows it, "
                          "so I go to the place where that frame was taken.",
    "nav_to_point": "The target is in the current view but too far away, so I move closer to it.",
    "pick": "The object is in the current view and within reach, so I pick it up.",
    "place": "The goal receptacle is in the current view and within reach, so I place the object on it.",
}
_SUMMARIZATION = {
    "search_scene_frame": "I went to the place where Image-{frame} was taken.",
    "nav_to_point": "I moved closer to the target.",
    "pick": "I picked up the object.",
    "place": "I placed the object on the goal receptacle.",
}


class OracleModel:
    """`Model` that turns `request.ground_truth` into an answer text."""

    box_format: str | None = None     # the `box_format` option (None: the request's)

    def __init__(self) -> None:
        from owmm_logs.agent.parse import (
            format_answer,  # the one canonical answer writer
        )
        self._format = format_answer

    @property
    def model_id(self) -> str:
        return ORACLE_ID

    @property
    def decoding(self) -> dict[str, Any]:
        return {}

    def answer(self, request: ModelRequest) -> ModelAnswer:
        gt = request.ground_truth
        if gt is None:
            raise ModelError(f"{self.model_id}: step {request.step_id} has no ground truth to answer from")
        return ModelAnswer(text=self.text_for(self.answer_for(gt), request.step_id,
                                              box_format=model_box_format(self) or request.box_format),
                           model_id=self.model_id, latency_s=None)

    def answer_for(self, gt: GroundTruth) -> GroundTruth:
        """What this model answers for a ground truth: the ground truth itself."""
        return gt

    def text_for(self, gt: GroundTruth, step_id: str = "?", box_format: str | None = None) -> str:
        """The answer text for one ground truth (also what a perfect model would say), its
        box written in `box_format` (``xyxy`` or ``xywh``; the ground truth's is xyxy). None:
        this model's ``box_format`` option, else the format of the answer being made
        (`base.answering_in`: a replay step's), else xyxy."""
        box_format = box_format or model_box_format(self) or answering_box_format() or "xyxy"
        if gt.action not in ACTIONS:
            raise ModelError(f"{self.model_id}: step {step_id} has ground-truth action {gt.action!r}, "
                             f"not one of {', '.join(ACTIONS)}")
        if gt.action == "search_scene_frame":
            if gt.frame is None:
                raise ModelError(f"{self.model_id}: step {step_id} ground truth is search_scene_frame without a frame")
            box, frame = None, int(gt.frame)
        else:
            if gt.box is None:
                raise ModelError(f"{self.model_id}: step {step_id} ground truth is {gt.action} without a box")
            x1, y1, x2, y2 = gt.box         # as a tuple, whatever sequence a recorder gave
            box, frame = (x1, y1, x2, y2), None
        fill = {"frame": frame if frame is not None else ""}
        reasoning = gt.extra.get("reasoning") or _REASONING[gt.action].format(**fill)
        summarization = gt.extra.get("summarization") or _SUMMARIZATION[gt.action].format(**fill)
        try:
            return self._format(gt.action, box=box, frame=frame, reasoning=str(reasoning),
                                summarization=str(summarization), box_format=box_format)
        except ValueError as exc:   # a ground truth no answer can express (box out of range…)
            raise ModelError(f"{self.model_id}: step {step_id} ground truth cannot be answered: {exc}") from None

    def close(self) -> None:
        pass

    def __repr__(self) -> str:
        return "OracleModel()"
