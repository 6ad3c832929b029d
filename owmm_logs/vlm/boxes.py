"""Answers written in the box convention they will be parsed in.

Our own answerers (the oracle, the baselines, a modular model) write canonical answers
(`agent.parse.format_answer`). A replay parses every answer in one convention — the
model's ``box_format`` option, else the input's (`ModelRequest.box_format`) — so these
answerers must write their boxes in it: an oracle replayed on an ``xywh`` dataset answers
``[[x, y, w, h]]`` and stays perfect.
"""

from __future__ import annotations

from owmm_logs.agent.parse import format_answer, parse_action
from owmm_logs.vlm.base import ModelAnswer, ModelRequest, model_box_format
from owmm_logs.vlm.baseline import RandomBaseline


def answer_box_format(model: object, request: ModelRequest) -> str:
    """The convention `model` writes its boxes in for `request`: its own option, else the request's."""
    return model_box_format(model) or request.box_format


def in_box_format(text: str, box_format: str, num_frames: int = 8) -> str:
    """A canonical xyxy answer (`format_answer`'s) rewritten with its box in `box_format`;
    the text as it is when it holds no valid box or the format is xyxy."""
    if box_format == "xyxy":
        return text
    action = parse_action(text, num_frames=num_frames)
    if not action.valid or action.box is None or action.kind is None:
        return text
    return format_answer(action.kind, box=action.box, reasoning=action.reasoning or "",
                         summarization=action.summarization or "", box_format=box_format)


class RandomBaselineInFormat(RandomBaseline):
    """`baseline:random`, its boxes written in the convention its answers are parsed in."""

    box_format: str | None = None

    def answer(self, request: ModelRequest) -> ModelAnswer:
        out = super().answer(request)
        fmt = answer_box_format(self, request)
        if fmt == "xyxy":
            return out
        n = sum(1 for img in request.prompt.images if img.role == "scene") or 8
        return ModelAnswer(in_box_format(out.text, fmt, n), out.model_id, out.latency_s, out.prompt_tokens,
                           out.completion_tokens, dict(out.extra))
