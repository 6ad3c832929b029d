"""The paper's modular baselines: a planner VLM with an affordance model (Appendix).

``modular:planner=SPEC,grounder=robopoint:SPEC`` (or ``pivot:SPEC``): the planner (e.g.
GPT-4o) answers the OWMM prompt as any model does. When it chooses ``nav_to_point``,
``pick`` or ``place``, the grounder is asked where, on the current view (Image-9)
alone, with a single-image instruction in place of the OWMM task — the appendix's task
redefinition (`grounding_instruction`) — and its point becomes the answer's box (a
small box centred on it: the grounding rule scores the box centre, i.e. the point).
``search_scene_frame`` answers, and answers that do not parse, are the planner's own.

The answer text is the contract's JSON (`format_answer`) with the planner's reasoning
and summarization; what each part said is kept in the answer's ``extra``.
"""

from __future__ import annotations

import re
from dataclasses import replace
from typing import Any

from owmm_logs.agent.parse import BOX_ACTIONS, format_answer, parse_action
from owmm_logs.agent.types import Prompt, PromptImage
from owmm_logs.errors import ModelError
from owmm_logs.vlm.base import (
    ANSWER_META,
    Model,
    ModelAnswer,
    ModelRequest,
    model_box_format,
)
from owmm_logs.vlm.grounders import PivotParams, ask_pivot, ask_robopoint
from owmm_logs.vlm.spec import GROUNDER_KINDS

POINT_HALF_BOX = 5          # half the side of the box placed on a point (0–1000 units)

_TASK = re.compile(r"move\s+(?:the\s+)?(?P<object>.+?)\s+from\s+(?:the\s+)?(?P<source>.+?)\s+to\s+(?:the\s+)?"
                   r"(?P<goal>.+?)\s*\.?\s*$", re.IGNORECASE)
_HOLDING = re.compile(r"\b(picked|holding|grasped|carrying|in (?:the )?gripper|have the)\b", re.IGNORECASE)


def task_names(task: str) -> tuple[str, str, str]:
    """(object, source receptacle, goal receptacle) of ``Move {object} from the {source} to the {goal}.``"""
    m = _TASK.match(task.strip())
    if m is None:
        return "target object", "source receptacle", "goal receptacle"
    return m.group("object"), m.group("source"), m.group("goal")


def grounding_instruction(action: str, task: str, history: str) -> str:
    """The single-image instruction the grounder gets for an OWMM action (the appendix's
    task redefinition): pick → the object; place → a free spot on the goal receptacle;
    navigation → floor in front of the receptacle the robot heads for (the goal once the
    history says the object is held, else the source)."""
    obj, source, goal = task_names(task)
    if action == "pick":
        return f"Point to the {obj} so that the robot can pick it up."
    if action == "place":
        return f"Point to a free spot on the {goal} where the {obj} can be placed."
    receptacle = goal if _HOLDING.search(history or "") else source
    return (f"Point to a spot on the free floor, towards the {receptacle}, that the robot can drive to "
            f"in order to reach the {receptacle}.")


def _current_view(prompt: Prompt) -> PromptImage:
    ego = [img for img in prompt.images if img.role == "ego"]
    if not ego and not prompt.images:
        raise ModelError("modular: the prompt has no current view to ground on")
    return ego[-1] if ego else prompt.images[-1]


class ModularModel:
    """`Model`: a planner and a grounder (``robopoint`` or ``pivot``); see the module.

    Its answer's box is written in the convention it is parsed in (its ``box_format``, else
    the request's), and the planner's answer is read in that convention too (the planner
    is asked the same question)."""

    box_format: str | None = None

    def __init__(self, planner: Model, grounder_kind: str, grounder: Model,
                 pivot: PivotParams | None = None) -> None:
        if grounder_kind not in GROUNDER_KINDS:
            raise ValueError(f"unknown grounder {grounder_kind!r}")
        self.planner, self.grounder, self.kind, self.pivot = (planner, grounder, grounder_kind,
                                                            pivot or PivotParams())

    @property
    def model_id(self) -> str:
        return f"modular:planner={self.planner.model_id},grounder={self.kind}:{self.grounder.model_id}"

    @property
    def decoding(self) -> dict[str, Any]:
        out: dict[str, Any] = {"planner": self.planner.decoding, "grounder": self.grounder.decoding}
        if self.kind == "pivot":
            out["pivot"] = self.pivot.to_json()
        return out

    def answer(self, request: ModelRequest) -> ModelAnswer:
        fmt = model_box_format(self) or request.box_format
        request = replace(request, box_format=fmt)
        plan = self.planner.answer(request)
        n = sum(1 for i in request.prompt.images if i.role == "scene") or 8
        action = parse_action(plan.text, num_frames=n, box_format=model_box_format(self.planner) or fmt)
        # the planner's own facts (how its answer ended, its attempts, layout, server) are the step's
        extra: dict[str, Any] = {**{k: plan.extra[k] for k in ANSWER_META if k in plan.extra}, "planner": plan.text}
        if not action.valid or action.kind not in BOX_ACTIONS:
            return ModelAnswer(plan.text, self.model_id, plan.latency_s, plan.prompt_tokens,
                               plan.completion_tokens, extra)
        instruction = grounding_instruction(action.kind, request.prompt.task, request.prompt.history)
        view = _current_view(request.prompt)
        if self.kind == "robopoint":
            point, info = ask_robopoint(self.grounder, instruction, view, request.step_id)
        else:
            point, info = ask_pivot(self.grounder, instruction, view, request.step_id, self.pivot)
        extra.update({"instruction": instruction, "grounder": info,
                      "point": list(point) if point is not None else None})
        # a step's time is the planner's and the grounder's: the modular pipeline answers after both
        grounder_s = info.get("latency_s")
        latency = None if plan.latency_s is None or grounder_s is None else plan.latency_s + grounder_s
        if point is None:        # the grounder gave no usable point: the step has no box
            text = ('{"reasoning": ' + _json_str(action.reasoning) + f', "action": "{action.kind}", '
                    '"action_information": "no point from the grounder", "summarization": '
                    + _json_str(action.summarization) + "}")
        else:
            cx, cy = 1000.0 * point[0], 1000.0 * point[1]
            # narrower at the image's edge rather than cut there: the box's centre stays the point
            hx = min(POINT_HALF_BOX, cx, 1000.0 - cx)
            hy = min(POINT_HALF_BOX, cy, 1000.0 - cy)
            box = (cx - hx, cy - hy, cx + hx, cy + hy)
            text = format_answer(action.kind, box=box, reasoning=action.reasoning or "",
                                 summarization=action.summarization or "", box_format=fmt)
        return ModelAnswer(text, self.model_id, latency, plan.prompt_tokens, plan.completion_tokens, extra)

    def close(self) -> None:
        try:
            self.planner.close()
        finally:
            self.grounder.close()


def _json_str(value: str | None) -> str:
    import json
    return json.dumps(value or "")
