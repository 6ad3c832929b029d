"""The JSON records of `/owmm/agent/request` and `/owmm/agent/action`, and drift checks.

A request record holds what the model was asked — prompt version, task, history, the
message parts with image *references* (topic, stamp, sha256; the bytes live on their own
topics) and the decoding — plus two digests: the model-independent input fingerprint,
which a replay recomputes from the log to prove it asks the same question, and the
request key (fingerprint + model + decoding) that cassettes are keyed by.

When a rebuilt prompt's fingerprint differs, `check_request_drift` names the input that
changed, so a failing replay says "image 3 drifted" instead of "fingerprint mismatch".
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from owmm_logs import digest
from owmm_logs.agent.backproject import Target
from owmm_logs.agent.parse import Action
from owmm_logs.agent.prompt import (
    build_prompt,
    fingerprint_of,
    is_arm_workspace_version,
)
from owmm_logs.agent.types import Prompt, PromptImage
from owmm_logs.contract import ACTION_SCHEMA, REQUEST_SCHEMA
from owmm_logs.records import ImageRef, RequestRecord


def image_ref(img: PromptImage) -> dict[str, Any]:
    """Where an image of the prompt lives in the log, and its digest."""
    return _image_ref(img).to_json()


def request_record(prompt: Prompt, step: int, model_id: str,
                   decoding: Mapping[str, Any]) -> dict[str, Any]:
    """The ``owmm.request/1`` record of a step.

    The fingerprint is recomputed from the prompt's content rather than trusted, so a
    `Prompt` edited after it was built cannot log a fingerprint of some other input.
    """
    return typed_request_record(prompt, step, model_id, decoding).to_json()


def typed_request_record(prompt: Prompt, step: int, model_id: str,
                         decoding: Mapping[str, Any]) -> RequestRecord:
    """`request_record` as a `RequestRecord` (its `to_json` is the logged record)."""
    fingerprint = fingerprint_of(prompt.version, prompt.parts, prompt.images)
    if fingerprint != prompt.fingerprint:
        raise ValueError("the prompt's fingerprint does not match its content "
                         "(was it modified after build_prompt?)")
    decoding = dict(decoding)
    return RequestRecord(
        schema=REQUEST_SCHEMA, step=int(step), prompt_version=prompt.version, task=prompt.task,
        history=prompt.history, parts=tuple(dict(p) for p in prompt.parts),
        images=tuple(_image_ref(img) for img in prompt.images), model=model_id, decoding=decoding,
        input_fingerprint=fingerprint, request_key=digest.request_key(fingerprint, model_id, decoding))


def _image_ref(img: PromptImage) -> ImageRef:
    return ImageRef(role=img.role, index=img.index, topic=img.topic, stamp_ns=int(img.stamp_ns),
                    sha256=img.sha256, format=img.format)


def action_record(action: Action, step: int, target: Target | None) -> dict[str, Any]:
    """The ``owmm.action/1`` record: the parsed action (valid or not, with its reason)
    and its back-projected target (None for `search_scene_frame` or when not computed)."""
    return {"schema": ACTION_SCHEMA, "step": int(step), **action.to_json(),
            "target": target.to_json() if target is not None else None}


def action_from_record(record: Mapping[str, Any]) -> tuple[Action, Target | None]:
    """Inverse of `action_record`."""
    return Action.from_json(dict(record)), Target.from_json(record.get("target"))


def _texts(parts: Any) -> list[object] | None:
    """The text items of logged message parts, in order (as logged: a text need not be a
    string); None when the parts are not a list of text and image items."""
    if not isinstance(parts, list):
        return None
    out: list[object] = []
    for p in parts:
        if not isinstance(p, Mapping) or p.get("type") not in ("text", "image"):
            return None
        if p["type"] == "text":
            out.append(p.get("text"))
    return out


def _part_kinds(parts: Any) -> list[Any]:
    """Each part's kind in order: "text", or the image it names."""
    return [p.get("image") if p.get("type") == "image" else "text" for p in parts]


def check_request_drift(record: Mapping[str, Any], rebuilt: Prompt) -> list[str]:
    """What differs between a logged request and a prompt rebuilt from the log.

    Names, in this order: ``"prompt template"`` (the version, or the text the template
    makes from the logged task and history), ``"task"``, ``"history"``, and
    ``"image N"`` for every Image-N whose digest (or presence) differs. When none of
    those explain a fingerprint mismatch, ``"input fingerprint"``. An empty list means
    the replay asks the logged question.
    """
    drift: list[str] = []
    if _template_drifted(record, rebuilt):
        drift.append("prompt template")
    if record.get("task") != rebuilt.task:
        drift.append("task")
    if (record.get("history") or "") != (rebuilt.history or ""):
        drift.append("history")
    drift += [f"image {label}" for label in _drifted_images(record, rebuilt)]
    if not drift and record.get("input_fingerprint") != rebuilt.fingerprint:
        drift.append("input fingerprint")
    return drift


def _template_drifted(record: Mapping[str, Any], rebuilt: Prompt) -> bool:
    """Whether the prompt template differs: another version, parts that are not text and
    image items, or texts (or the images' places among them) other than those the rebuilt
    prompt's template makes from the logged task and history."""
    logged_texts = _texts(record.get("parts"))
    if record.get("prompt_version") != rebuilt.version or logged_texts is None:
        return True
    # Rebuild with the logged task and history: what differs then is the template.
    try:
        probe = build_prompt(str(record.get("task") or "?"), rebuilt.images[:-1],
                             rebuilt.images[-1], record.get("history") or "",
                             arm_workspace=is_arm_workspace_version(rebuilt.version))
        same = (probe.text_parts == logged_texts
                and _part_kinds(probe.parts) == _part_kinds(record["parts"]))
    except (ValueError, IndexError):
        same = rebuilt.text_parts == logged_texts
    return not same


def _drifted_images(record: Mapping[str, Any], rebuilt: Prompt) -> list[object]:
    """The labels (Image-N's N) of the images whose digest differs, or that only one of
    the logged request and the rebuilt prompt has, in order."""
    logged = record.get("images")
    logged = logged if isinstance(logged, list) else []
    labels: list[object] = []
    for i in range(max(len(logged), len(rebuilt.images))):
        old = logged[i] if i < len(logged) and isinstance(logged[i], Mapping) else None
        new = rebuilt.images[i] if i < len(rebuilt.images) else None
        if old is None or new is None or old.get("sha256") != new.sha256:
            labels.append((new.index if new is not None else (old or {}).get("index")) or i + 1)
    return labels
