"""From one logged step to a candidate training sample and the facts selection needs.

The question is the logged one, rebuilt: `prompt_from_record` with the logged request
(its task and history), the log's scene frames and the head-camera bytes the request
names, checked against the logged input fingerprint — so training text is what a deployed
model is asked, and a template change can never slip a different question into a
dataset. The answer is the ground truth in the paper's format, written by the oracle
model's `text_for` (`format_answer` with the ground truth's reasoning and summarization),
so that a perfect model's replay answer and the training label are the same text.

Everything a step's visibility check needs (depth, intrinsics, pose) is looked at here,
while the step is in memory; a candidate keeps only the bytes and records a sample needs.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import PIL.Image

from owmm_logs import contract, rosmsg
from owmm_logs.agent.backproject import back_project, project
from owmm_logs.agent.prompt import prompt_from_record
from owmm_logs.agent.types import GroundTruth, Prompt, PromptImage
from owmm_logs.digest import sha256_hex
from owmm_logs.episode import EpisodeInfo, SceneFrame, Step
from owmm_logs.errors import ModelError
from owmm_logs.vlm.oracle import OracleModel
from replayers.sft.dataset_files import IMAGE_TOKEN, known_image_format, sample_id
from replayers.sft.select import StepFacts

_ORACLE = OracleModel()


@dataclass(frozen=True)
class EpisodeInputs:
    """What every step of one episode shares."""
    info: EpisodeInfo
    scene: tuple[PromptImage, ...]                     # Image-1 … Image-N, as logged
    poses: tuple[np.ndarray | None, ...]               # their T_map_camera, same order
    sizes: tuple[tuple[int, int] | None, ...]          # their (width, height); None: does not decode
    receptacles: dict[str, tuple[float, float, float] | None]   # "object" / "goal" side → position

    @classmethod
    def of(cls, info: EpisodeInfo, frames: Sequence[SceneFrame]) -> EpisodeInputs:
        scene = tuple(PromptImage(f.data, f.format, "scene", f.index, contract.SCENE_IMAGES, f.stamp_ns)
                      for f in frames)
        return cls(info, scene, tuple(f.pose for f in frames), tuple(image_size(f.data) for f in frames),
                   {"object": _position(info.extra.get("source_position")),
                    "goal": _position(info.extra.get("goal_position"))})


@dataclass(frozen=True)
class Sample:
    """One step as a training sample, before it is written."""
    step: int
    prompt: Prompt
    sizes: tuple[tuple[int, int], ...]     # (width, height) of each prompt image
    answer: str
    ground_truth: GroundTruth
    request: dict[str, Any]
    action: dict[str, Any] | None
    phase: str | None
    outcome: str | None
    start_ns: int
    end_ns: int
    action_ns: int


@dataclass(frozen=True)
class Candidate:
    facts: StepFacts
    sample: Sample | None          # None when a problem (rules 1–4) leaves nothing to write


def image_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) of encoded image bytes from their header (Pillow reads it without
    decoding the pixels: decoding every head-camera PNG only for its size was a third of
    the export's time); None when the header does not parse."""
    try:
        with PIL.Image.open(io.BytesIO(data)) as im:
            w, h = im.size
    except (PIL.UnidentifiedImageError, OSError, ValueError, SyntaxError):
        return None
    return (int(w), int(h)) if w > 0 and h > 0 else None


def _position(value: Any) -> tuple[float, float, float] | None:
    try:
        x, y, z = (float(v) for v in value)
    except (TypeError, ValueError):
        return None
    return (x, y, z) if all(math.isfinite(v) for v in (x, y, z)) else None


def ego_image(step: Step, request: Mapping[str, Any], index: int) -> PromptImage | None:
    """The head-camera image the request names (by digest), else the step's first."""
    messages = step.topic_messages(contract.RGB)
    refs = [r for r in request.get("images") or [] if isinstance(r, Mapping) and r.get("role") == "ego"]
    want = refs[0].get("sha256") if refs else None
    first: PromptImage | None = None
    for m in messages:
        msg = rosmsg.deserialize(m.data, contract.TOPICS[contract.RGB].type)
        data = bytes(np.asarray(msg.data, dtype=np.uint8))
        img = PromptImage(data, str(msg.format) or "png", "ego", index, contract.RGB,
                          rosmsg.from_time(msg.header.stamp))
        if want is None or len(messages) == 1 or sha256_hex(data) == want:
            return img
        first = first or img
    return first


def _visibility(gt: GroundTruth, step: Step) -> str | None:
    """Rule 8 of `select`: None when the label marks something in the image."""
    try:
        depth, k, pose = step.depth, step.intrinsics, step.camera_pose
        if gt.box is None or depth is None or k is None or pose is None:
            return "invalid_backprojection"
        hit = back_project(gt.box, depth, k, pose)
    except (ValueError, KeyError, TypeError):        # a malformed depth image or pose in the log
        return "invalid_backprojection"
    if not hit.valid or hit.depth_m is None:
        return "invalid_backprojection"
    # As the authors: the labelled point (a waypoint's base position ahead, the object, the
    # place point) lies in the image; its depth is not compared (a stretch may turn behind
    # furniture, and a pick / place box is the visible part of its object or receptacle).
    if gt.point is not None and project(gt.point, k, pose) is None:
        return "not_visible"
    return None


def _executed_gt(action: Mapping[str, Any] | None, gt: GroundTruth) -> bool:
    """Whether the robot executed the ground-truth action (so the outcome is about its target)."""
    return isinstance(action, Mapping) and bool(action.get("valid")) and action.get("kind") == gt.action


def _records(step: Step) -> tuple[GroundTruth | None, dict[str, Any] | None, dict[str, Any] | None]:
    """The step's ground truth, request and action records; None for each that is missing
    or does not decode (a damaged record is no label, no question, no known outcome)."""
    try:
        gt = step.ground_truth
    except (KeyError, TypeError, ValueError):
        gt = None
    out: list[dict[str, Any] | None] = []
    for name in ("request", "action"):
        try:
            value = getattr(step, name)
        except (ValueError, TypeError):
            value = None
        out.append(value if isinstance(value, dict) else None)
    return gt, out[0], out[1]


def extract(ep: EpisodeInputs, step: Step) -> Candidate:
    """The candidate sample of one logged step (see the module docstring)."""
    gt, request, action = _records(step)
    phase = step.record.get("phase")
    if phase is None and gt is not None:
        phase = gt.extra.get("phase")
    phase = str(phase) if phase is not None else None

    def problem(reason: str) -> Candidate:
        return Candidate(StepFacts(step.index, gt.action if gt is not None else None, phase, step.outcome,
                                   problem=reason), None)

    if gt is None:
        return problem("no_ground_truth")
    if request is None:
        return problem("no_request")
    ego = ego_image(step, request, len(ep.scene) + 1)
    if ego is None:
        return problem("prompt_drift")
    try:
        prompt = prompt_from_record(request, ep.scene + (ego,))
    except ValueError:
        return problem("prompt_drift")
    if prompt.fingerprint != request.get("input_fingerprint") or any(IMAGE_TOKEN in t for t in prompt.text_parts):
        return problem("prompt_drift")
    sizes = ep.sizes + (image_size(ego.data),)
    if any(size is None for size in sizes) or not all(known_image_format(im.format) for im in prompt.images):
        return problem("bad_image")
    try:
        answer = _ORACLE.text_for(gt, sample_id(ep.info.episode_id, step.index), box_format="xyxy")
    except ModelError:
        return problem("bad_ground_truth")
    visibility = None
    if gt.action != "search_scene_frame":
        visibility = _visibility(gt, step)
    actions = step.topic_messages(contract.ACTION)
    facts = StepFacts(step.index, gt.action, phase, step.outcome, executed_gt=_executed_gt(action, gt),
                      visibility=visibility)
    sample = Sample(step.index, prompt, tuple(sz for sz in sizes if sz is not None), answer, gt, request, action,
                    phase, step.outcome, step.start_ns, step.end_ns,
                    actions[0].log_time if actions else step.start_ns)
    return Candidate(facts, sample)
