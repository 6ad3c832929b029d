"""What the model was asked and what it said: one text document per entity and step.

`entities.TEXT_STEP` is the first-screen summary (markdown): the action, its target, the
ground truth, reasoning and summarization, the outcome and, with a replay, the replayed
answer with its scores. The other documents are the raw material: the prompt (images
shown as ``<Image-N>``), the raw answer, reasoning, summarization and the step record.
A step without one of them clears its document rather than showing the previous step's.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from typing import Any

import rerun as rr

from owmm_logs import contract
from owmm_logs.episode import Step
from replayers.view import entities as E
from replayers.view.columns import Chunk, Timelines
from replayers.view.context import Layer, StepView, ViewContext
from replayers.view.overlay import ReplayStep

PLAIN = "text/plain"
MARKDOWN = "text/markdown"


def prompt_text(request: Mapping[str, Any] | None) -> str | None:
    """The prompt of an ``owmm.request/1`` record as one text, images as ``<Image-N>``."""
    parts = request.get("parts") if request else None
    if not isinstance(parts, list):
        return None
    refs = request.get("images") if request else None
    images: list[Any] = refs if isinstance(refs, list) else []
    out = []
    for p in parts:
        if not isinstance(p, Mapping):
            continue
        if p.get("type") == "text":
            out.append(str(p.get("text", "")))
        elif p.get("type") == "image":
            i = p.get("image")
            ref = images[i] if isinstance(i, int) and 0 <= i < len(images) else {}
            out.append(f"<Image-{ref.get('index', '?') if isinstance(ref, Mapping) else '?'}>")
    return "".join(out)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def action_line(action: Mapping[str, Any] | None) -> str:
    """One line for an ``owmm.action/1`` record: kind, frame or box, target, validity."""
    if not action:
        return "no parsed action"
    bits = [str(action.get("kind") or "unknown action")]
    if action.get("frame") is not None:
        bits.append(f"Image-{action['frame']}")
    if action.get("box") is not None:
        bits.append(f"box {_fmt(action['box'])}")
    target = action.get("target")
    if isinstance(target, Mapping) and target.get("valid") and target.get("point") is not None:
        bits.append(f"target {_fmt(target['point'])} m")
    if not action.get("valid"):
        bits.append(f"invalid: {action.get('error') or 'unknown reason'}")
    return " · ".join(bits)


def _json_block(value: Any) -> str:
    return "```json\n" + json.dumps(value, indent=2, sort_keys=True, default=str) + "\n```"


def step_markdown(view: StepView) -> str:
    """The step panel: the logged step (model, outcome, action, ground truth, texts), then
    its replay, if any."""
    lines = _logged_lines(view.step)
    if view.replay is not None:
        lines += _replay_lines(view.replay)
    return "\n".join(lines) + "\n"


def _logged_lines(step: Step) -> list[str]:
    action, record = step.action, step.record
    lines = [f"### Step {step.index} — {(action or {}).get('kind') or 'no answer'}", ""]
    latency = record.get("latency_s")
    lines.append(f"**model** {record.get('model') or '?'} · **outcome** {record.get('outcome') or '?'}"
                 + (f" · **latency** {latency:.3g} s" if isinstance(latency, (int, float)) else ""))
    lines += ["", f"**action** {action_line(action)}"]
    gt = step.ground_truth
    if gt is not None:
        truth = [gt.action] + ([f"Image-{gt.frame}"] if gt.frame is not None else []) \
            + ([f"box {_fmt(list(gt.box))}"] if gt.box is not None else [])
        lines += ["", f"**ground truth** {' · '.join(truth)}"]
    for key in ("reasoning", "summarization"):
        if action and action.get(key):
            lines += ["", f"**{key}** {action[key]}"]
    return lines


def _replay_lines(r: ReplayStep) -> list[str]:
    lines = ["", f"#### Replay — {r.model}", "", f"**action** {action_line(r.action)}"]
    rec = r.record or {}
    for key in ("status", "error"):
        if rec.get(key):
            lines.append(f"**{key}** {rec[key]}")
    scores = rec.get("scores")
    if isinstance(scores, Mapping):
        lines += ["", "**scores** " + " · ".join(f"{k} {_fmt(v)}" for k, v in scores.items() if v is not None)]
    diff = rec.get("diff")
    if isinstance(diff, Mapping):
        lines += ["", "**vs. logged** " + " · ".join(f"{k} {_fmt(v)}" for k, v in diff.items() if v is not None)]
    return lines


class TextLayer(Layer):
    def __init__(self) -> None:
        super().__init__()
        self.seen: set[str] = set()

    def statics(self, ctx: ViewContext) -> Iterable[Chunk]:
        ep = ctx.episode
        text = (f"### {ep.task}\n\nepisode **{ep.episode_id}** · scene {ep.scene} ({ep.split} split, seed {ep.seed})"
                f" · source {ep.source} · robot {ep.robot}\n")
        yield Timelines.static(E.TEXT_TASK, rr.TextDocument(text, media_type=MARKDOWN))

    def _doc(self, path: str, view: StepView, t: int, text: str | None, media: str = PLAIN) -> None:
        s = self.serie(path, rr.TextDocument, fields=("text", "media_type"))
        if text is None:
            s.clear(view.index, t)
        else:
            self.seen.add(path)
            s.add(view.index, t, 1, text=[text], media_type=[media])

    def add(self, ctx: ViewContext, view: StepView) -> None:
        step, action = view.step, view.step.action
        t_action = view.stamp_of(contract.ACTION)
        self._doc(E.TEXT_STEP, view, t_action, step_markdown(view), MARKDOWN)
        self._doc(E.TEXT_PROMPT, view, view.stamp_of(contract.REQUEST), prompt_text(step.request))
        self._doc(E.TEXT_ANSWER, view, view.stamp_of(contract.RESPONSE), step.response)
        for key, path in (("reasoning", E.TEXT_REASONING), ("summarization", E.TEXT_SUMMARIZATION)):
            value = action.get(key) if action else None
            self._doc(path, view, t_action, str(value) if value is not None else None)
        self._doc(E.TEXT_RECORD, view, step.end_ns, _json_block(step.record), MARKDOWN)
        if ctx.replay is not None:
            r = view.replay
            self._doc(E.TEXT_REPLAY_ANSWER, view, t_action, r.response if r is not None else None)
            self._doc(E.TEXT_REPLAY_RECORD, view, t_action,
                      _json_block({"action": r.action, "record": r.record}) if r is not None else None, MARKDOWN)

    def finish(self, ctx: ViewContext) -> None:
        for path, part, topic in ((E.TEXT_PROMPT, "model prompt", contract.REQUEST),
                                  (E.TEXT_ANSWER, "model answer", contract.RESPONSE),
                                  (E.TEXT_REASONING, "parsed action", contract.ACTION)):
            if path not in self.seen:
                ctx.miss(part, topic)
