"""Replay one logged step: rebuild its question, ask the model, read and score the answer.

The question is rebuilt from the log alone — the episode's task, the scene frames, the
step's head-camera bytes and the history (the previous step's logged summarization) —
and checked against the logged input fingerprint. When it differs, the record names
what drifted (prompt template, task, history, image N) and, unless `strict`, the model
is asked the *logged* prompt (its logged text parts with the log's image bytes), so a
template change in this code base cannot silently change what a replay measures.

A step's record is a plain JSON-able dict (one line of steps.jsonl) with nothing in it
that depends on the wall clock or the machine; timings go to a separate dict.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from owmm_logs import contract, rosmsg
from owmm_logs.agent.backproject import Target, back_project
from owmm_logs.agent.parse import BOX_FORMATS, Action, parse_action
from owmm_logs.agent.prompt import (
    build_prompt,
    fingerprint_of,
    is_arm_workspace_version,
)
from owmm_logs.agent.records import check_request_drift
from owmm_logs.agent.types import GroundTruth, Prompt, PromptImage
from owmm_logs.digest import request_key
from owmm_logs.episode import EpisodeInfo, SceneFrame, Step
from owmm_logs.errors import OwmmError
from owmm_logs.metrics import center_distance, score_step
from owmm_logs.vlm.base import (
    Model,
    ModelAnswer,
    ModelRequest,
    answering_in,
    model_box_format,
)

RECORD_SCHEMA = "owmm.replay_record/1"
OK = "ok"
ERROR = "error"


def episode_box_format(episode: EpisodeInfo) -> str:
    """The box convention of a log's answers: its episode record's ``box_format`` (in the
    record's extra fields), else that of the ``model_options`` it was recorded with, else
    ``xyxy`` (every log written before the field existed)."""
    extra = episode.extra if isinstance(episode.extra, Mapping) else {}
    options = extra.get("model_options")
    if not isinstance(options, Mapping):
        options = {}
    for value in (extra.get("box_format"), options.get("box_format")):
        if value in BOX_FORMATS:
            return str(value)
    return "xyxy"


@dataclass(frozen=True)
class EpisodeContext:
    """What every step of one episode shares. `box_format` is the input's box convention
    (a log's `episode_box_format`, a dataset's labels'): the one answers are parsed in when
    the model has no ``box_format`` option of its own."""
    log: str                               # the log's path, as the run names it
    episode: EpisodeInfo
    scene_images: tuple[PromptImage, ...]  # Image-1 … Image-N
    box_format: str = "xyxy"

    @classmethod
    def of(cls, log: str, episode: EpisodeInfo, frames: Sequence[SceneFrame],
           box_format: str | None = None) -> EpisodeContext:
        images = tuple(PromptImage(f.data, f.format, "scene", f.index, contract.SCENE_IMAGES, f.stamp_ns)
                       for f in frames)
        return cls(log, episode, images, box_format or episode_box_format(episode))

    def for_step(self, step: Step) -> EpisodeContext:
        """The context a step is asked in: the episode's, with its scene frames in the order
        the step's record names (``scene_order``: the episode's frame index shown as Image-1,
        Image-2, …; a sample of a frame-shuffled dataset has one) and renumbered to it."""
        order = step.step_record.scene_order
        if order is None:
            return self
        by_index = {img.index: img for img in self.scene_images}
        if (not isinstance(order, list) or len(order) != len(by_index) or set(order) != set(by_index)
                or not all(isinstance(i, int) and not isinstance(i, bool) for i in order)):
            raise ValueError(f"the step's scene_order {order!r:.80} is not an order of the episode's "
                             f"{len(by_index)} scene frames")
        scene = tuple(replace(by_index[old], index=new) for new, old in enumerate(order, start=1))
        return replace(self, scene_images=scene)


def logged_history(step: Step) -> str:
    """The summarization a step hands to the next one: its logged action's, else its
    logged answer's as parsed, else empty."""
    action = step.action
    if isinstance(action, Mapping) and isinstance(action.get("summarization"), str):
        return action["summarization"]
    text = step.response
    if text is not None:
        return parse_action(text).summarization or ""
    return ""


def _ego_image(step: Step, record: Mapping[str, Any] | None) -> PromptImage | None:
    """The head-camera image the step's request refers to (by stamp), else the first."""
    msgs = step.topic_messages(contract.RGB)
    if not msgs:
        return None
    chosen = None
    if len(msgs) > 1 and record is not None:
        refs = [r for r in record.get("images") or [] if isinstance(r, Mapping) and r.get("role") == "ego"]
        stamp = refs[0].get("stamp_ns") if refs else None
        chosen = next((m for m in msgs if m.log_time == stamp), None)
    if chosen is None:
        data, fmt, stamp_ns = step.rgb_bytes, step.rgb_format, step.rgb_stamp_ns
    else:
        msg = rosmsg.deserialize(chosen.data, contract.TOPICS[contract.RGB].type)
        data, fmt, stamp_ns = bytes(msg.data), str(msg.format), chosen.log_time
    assert data is not None
    return PromptImage(data, fmt or "png", "ego", 0, contract.RGB, int(stamp_ns or 0))


def _logged_prompt(record: Mapping[str, Any], scene: Sequence[PromptImage],
                   ego: PromptImage) -> Prompt | None:
    """The prompt exactly as logged: its text parts, with the log's images in the
    record's order. None when the record does not describe a usable prompt."""
    parts, refs = record.get("parts"), record.get("images")
    if not isinstance(parts, list) or not isinstance(refs, list) or not isinstance(record.get("prompt_version"), str):
        return None
    by_index = {img.index: img for img in scene}
    images: list[PromptImage] = []
    for ref in refs:
        if not isinstance(ref, Mapping):
            return None
        if ref.get("role") == "ego":
            images.append(replace(ego, index=int(ref.get("index") or len(scene) + 1)))
        elif ref.get("index") in by_index:
            images.append(by_index[ref["index"]])
        else:
            return None
    clean: list[dict[str, Any]] = []
    for p in parts:
        if not isinstance(p, Mapping):
            return None
        if p.get("type") == "text" and isinstance(p.get("text"), str):
            clean.append({"type": "text", "text": p["text"]})
        elif p.get("type") == "image" and isinstance(p.get("image"), int) and 0 <= p["image"] < len(images):
            clean.append({"type": "image", "image": p["image"]})
        else:
            return None
    version = record["prompt_version"]
    return Prompt(version=version, task=str(record.get("task") or ""), history=str(record.get("history") or ""),
                  parts=tuple(clean), images=tuple(images), fingerprint=fingerprint_of(version, clean, images))


@dataclass(frozen=True)
class Question:
    """A step's rebuilt question and how it compares with the logged one."""
    prompt: Prompt | None
    logged_fingerprint: str | None
    rebuilt_fingerprint: str | None
    drift: tuple[str, ...]
    source: str                     # which prompt is sent: "rebuilt" | "logged" | "none"
    problem: str | None = None      # why the step cannot be asked at all


def rebuild_question(ctx: EpisodeContext, step: Step, history: str) -> Question:
    """Rebuild step's prompt from the log and compare it with the logged request."""
    record = step.request
    logged_fp = record.get("input_fingerprint") if isinstance(record, Mapping) else None
    ego = _ego_image(step, record)
    if ego is None:
        return Question(None, logged_fp, None, (), "none", "the step has no head-camera image")
    if not ctx.scene_images:
        return Question(None, logged_fp, None, (), "none", "the log has no scene frames")
    ego = replace(ego, index=len(ctx.scene_images) + 1)
    try:
        arm = isinstance(record, Mapping) and is_arm_workspace_version(record.get("prompt_version"))
        rebuilt = build_prompt(ctx.episode.task, ctx.scene_images, ego, history, arm_workspace=arm)
    except ValueError as exc:
        return Question(None, logged_fp, None, (), "none", f"cannot rebuild the prompt: {exc}")
    if not isinstance(record, Mapping):
        return Question(rebuilt, None, rebuilt.fingerprint, (), "rebuilt")
    drift = tuple(check_request_drift(record, rebuilt))
    if not drift:
        return Question(rebuilt, logged_fp, rebuilt.fingerprint, (), "rebuilt")
    logged = _logged_prompt(record, ctx.scene_images, ego)
    if logged is None:
        return Question(rebuilt, logged_fp, rebuilt.fingerprint, drift, "rebuilt")
    return Question(logged, logged_fp, rebuilt.fingerprint, drift, "logged")


def _target(action: Action, step: Step) -> Target | None:
    if action.box is None:
        return None
    depth, k, pose = step.depth, step.intrinsics, step.camera_pose
    if depth is None or k is None or pose is None:
        missing = [n for n, v in (("depth", depth), ("intrinsics", k), ("camera pose", pose)) if v is None]
        return Target(valid=False, reason=f"the log has no {', '.join(missing)} for this step")
    try:
        return back_project(action.box, depth, k, pose)
    except ValueError as exc:
        return Target(valid=False, reason=f"cannot back-project: {exc}")


def log_name(log: str) -> str:
    """How results name a log: its file name, so that the same logs give the same results
    however their paths were typed (episode ids identify episodes)."""
    return Path(log).name


def _dist3(a: Sequence[float] | None, b: Sequence[float] | None) -> float | None:
    if a is None or b is None:
        return None
    return math.dist([float(v) for v in a], [float(v) for v in b])


def _logged_action(step: Step) -> dict[str, Any] | None:
    rec = step.action
    if not isinstance(rec, Mapping):
        return None
    target = rec.get("target") if isinstance(rec.get("target"), Mapping) else None
    point = target.get("point") if target and target.get("valid") else None
    box = rec.get("box")
    # A logged record is data, not trusted code: keep only a well-formed box and point.
    if not (isinstance(box, (list, tuple)) and len(box) == 4
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in box)):
        box = None
    if not (isinstance(point, (list, tuple)) and len(point) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in point)):
        point = None
    return {"valid": bool(rec.get("valid")), "kind": rec.get("kind"), "frame": rec.get("frame"),
            "box": box, "target": point}


def action_diff(new: Mapping[str, Any] | None, old: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """How one action differs from another (both as ``{valid, kind, frame, box, target}``):
    action changed (name or validity), frame changed, box centre moved (0–1000 units),
    3D target moved (m). None when either side is missing."""
    if new is None or old is None:
        return None
    changed = (new.get("kind"), bool(new.get("valid"))) != (old.get("kind"), bool(old.get("valid")))
    frame_changed = (new.get("kind") == old.get("kind") == "search_scene_frame"
                     and new.get("frame") != old.get("frame"))
    moved = None
    if new.get("box") is not None and old.get("box") is not None:
        moved = center_distance(new["box"], old["box"])
    return {"action_changed": changed, "frame_changed": frame_changed, "box_center_moved": moved,
            "target_moved_m": _dist3(new.get("target"), old.get("target"))}


def _base_record(ctx: EpisodeContext, step: Step) -> dict[str, Any]:
    actions = step.topic_messages(contract.ACTION)
    return {"schema": RECORD_SCHEMA, "episode_id": ctx.episode.episode_id, "step": step.index,
            "log": log_name(ctx.log), "split": ctx.episode.split, "scene": ctx.episode.scene,
            "start_ns": step.start_ns, "end_ns": step.end_ns,
            "action_ns": actions[0].log_time if actions else step.start_ns}


_DATA_ERRORS = (ValueError, KeyError, TypeError, IndexError)


def replay_step(ctx: EpisodeContext, step: Step, history: str, model: Model,
                strict: bool = False) -> tuple[dict[str, Any], dict[str, Any]]:
    """Replay one step: ``(record, timing)``. Never raises for a model that fails or a
    step that cannot be asked (no image, damaged messages, malformed ground truth): the
    record's status is then ``error`` with the reason."""
    t0 = time.perf_counter()
    rec = _base_record(ctx, step)
    rec.update({"status": OK, "error": None, "model": model.model_id, "request_key": None,
                "fingerprint": {"logged": None, "rebuilt": None, "drift": [], "prompt": "none", "sent": None},
                "answer": None, "action": None, "ground_truth": None, "scores": None, "logged": None, "diff": None})
    timing: dict[str, Any] = {"episode_id": ctx.episode.episode_id, "step": step.index,
                              "model_s": None, "latency_s": None, "step_s": None}
    try:
        _replay_into(rec, timing, ctx, step, history, model, strict)
    except _StepFailed as failure:
        rec["status"], rec["error"] = ERROR, " ".join(failure.problem.split())[:500]
    timing["step_s"] = time.perf_counter() - t0
    return rec, timing


class _StepFailed(Exception):
    """A step that cannot be replayed; `problem` is the record's error."""

    def __init__(self, problem: str) -> None:
        super().__init__(problem)
        self.problem = problem


def _replay_into(rec: dict[str, Any], timing: dict[str, Any], ctx: EpisodeContext, step: Step, history: str,
                 model: Model, strict: bool) -> None:
    """The steps of `replay_step`, filling `rec` and `timing`; raises `_StepFailed`."""
    gt, logged, ctx, q = _read_step(rec, ctx, step, history)
    prompt = _sendable_prompt(rec, q, strict)
    rec["request_key"] = request_key(prompt.fingerprint, model.model_id, model.decoding)
    box_format = model_box_format(model) or ctx.box_format      # the model's option, else the input's
    answer = _ask(model, prompt, f"{ctx.episode.episode_id}:{step.index}", gt, box_format, timing)
    timing["latency_s"] = answer.latency_s
    if "attempts" in answer.extra:
        timing["attempts"] = answer.extra["attempts"]
    rec["answer"] = answer.to_record(box_format)
    action = parse_action(answer.text, num_frames=len(ctx.scene_images), box_format=box_format)
    _score_answer(rec, step, action, gt, logged)


def _read_step(rec: dict[str, Any], ctx: EpisodeContext, step: Step, history: str
               ) -> tuple[GroundTruth | None, dict[str, Any] | None, EpisodeContext, Question]:
    """The step's ground truth, logged action, context and rebuilt question (the first two
    go into `rec`)."""
    try:
        gt = step.ground_truth
        rec["ground_truth"] = gt.to_json() if gt is not None else None
        rec["logged"] = logged = _logged_action(step)
        ctx = ctx.for_step(step)
        q = rebuild_question(ctx, step, history)
    except _DATA_ERRORS as exc:
        raise _StepFailed(f"unreadable step data ({type(exc).__name__}: {exc})") from exc
    return gt, logged, ctx, q


def _sendable_prompt(rec: dict[str, Any], q: Question, strict: bool) -> Prompt:
    """The prompt to send (its fingerprints go into `rec`), unless the step cannot be asked."""
    rec["fingerprint"] = {"logged": q.logged_fingerprint, "rebuilt": q.rebuilt_fingerprint,
                          "drift": list(q.drift), "prompt": q.source,
                          "sent": q.prompt.fingerprint if q.prompt is not None else None}
    if q.problem is not None:
        raise _StepFailed(q.problem)
    if strict and q.drift:
        raise _StepFailed(f"input drift ({', '.join(q.drift)}); --strict does not replay drifted steps")
    assert q.prompt is not None
    empty = [f"image {im.index}" for im in q.prompt.images if not im.data]
    if empty:       # a dataset image path that led outside its folder: nothing to send
        raise _StepFailed(f"no bytes for {', '.join(empty)} (a path outside the dataset, or an empty file); not sent")
    return q.prompt


def _ask(model: Model, prompt: Prompt, request_id: str, gt: GroundTruth | None, box_format: str,
         timing: dict[str, Any]) -> ModelAnswer:
    """The model's answer, its time in `timing`; a failing model fails the step."""
    t_model = time.perf_counter()
    try:
        with answering_in(box_format):
            return model.answer(ModelRequest(prompt, request_id, gt, box_format))
    except OwmmError as exc:
        raise _StepFailed(str(exc)) from exc
    except Exception as exc:   # a backend's own failure marks the step, not the run
        raise _StepFailed(f"{type(exc).__name__}: {exc}") from exc
    finally:
        timing["model_s"] = time.perf_counter() - t_model


def _score_answer(rec: dict[str, Any], step: Step, action: Action, gt: GroundTruth | None,
                  logged: dict[str, Any] | None) -> None:
    """Back-project the answer's box, score it against the ground truth and diff it with the
    logged action (all into `rec`)."""
    try:
        target = _target(action, step)
    except _DATA_ERRORS as exc:
        target = Target(valid=False, reason=f"unreadable depth, intrinsics or pose ({type(exc).__name__})")
    rec["action"] = {**action.to_json(), "target": target.to_json() if target is not None else None}
    point = target.point if target is not None and target.valid else None
    if gt is not None:
        scores = score_step(action, gt).to_json()
        scores["target_error_m"] = _dist3(point, gt.point)
        rec["scores"] = scores
    rec["diff"] = action_diff({"valid": action.valid, "kind": action.kind, "frame": action.frame,
                               "box": list(action.box) if action.box is not None else None,
                               "target": list(point) if point is not None else None}, logged)
