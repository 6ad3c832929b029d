"""Typed records of the log's JSON payloads: the step record (`/owmm/step`), the request
record (`/owmm/agent/request`) and the result record (`/owmm/result`).

Each is a frozen dataclass: `from_json` checks a decoded record's shape once and raises
`MalformedRecordError` (a `CorruptLogError`, and a `ValueError` for callers that treat any
unreadable step data alike) with a one-line message naming the field; `to_json` returns
exactly the dict the writer writes (`owmm_logs/writer.py`, `owmm_logs/agent/records.py`),
so a log's bytes do not depend on whether its record passed through this class. Fields
that a record may carry beyond its own (a step record's ``scene_order``, ``phase`` …) are
kept in `extra`, unchecked, and written back as they came. See docs/design.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from owmm_logs import contract
from owmm_logs.errors import CorruptLogError


class MalformedRecordError(CorruptLogError, ValueError):
    """A JSON record of a log lacks a field or holds one of the wrong type."""


def _field(d: Mapping[str, Any], key: str, what: str, source: str) -> Any:
    if key not in d:
        raise MalformedRecordError(source, f"{what}: no field {key!r}")
    return d[key]


def _int(d: Mapping[str, Any], key: str, what: str, source: str) -> int:
    """A whole number, as the writer writes it (a bool is not one)."""
    value = _field(d, key, what, source)
    if isinstance(value, bool) or not isinstance(value, int):
        raise MalformedRecordError(source, f"{what}: field {key!r} is not an integer ({type(value).__name__})")
    return value


def _opt(d: Mapping[str, Any], key: str, kinds: tuple[type, ...], what: str, source: str) -> Any:
    """An optional field (absent reads as None) of one of `kinds`, or None."""
    value = d.get(key)
    if value is not None and (isinstance(value, bool) and bool not in kinds or not isinstance(value, kinds)):
        names = " or ".join(k.__name__ for k in kinds)
        raise MalformedRecordError(source, f"{what}: field {key!r} is not {names} ({type(value).__name__})")
    return value


def _str(d: Mapping[str, Any], key: str, what: str, source: str) -> str:
    value = _field(d, key, what, source)
    if not isinstance(value, str):
        raise MalformedRecordError(source, f"{what}: field {key!r} is not a string ({type(value).__name__})")
    return value


def _mapping(d: Mapping[str, Any], key: str, what: str, source: str) -> dict[str, Any]:
    value = _field(d, key, what, source)
    if not isinstance(value, Mapping):
        raise MalformedRecordError(source, f"{what}: field {key!r} is not an object ({type(value).__name__})")
    return dict(value)


def _list(d: Mapping[str, Any], key: str, what: str, source: str) -> list[Any]:
    value = _field(d, key, what, source)
    if not isinstance(value, list):
        raise MalformedRecordError(source, f"{what}: field {key!r} is not a list ({type(value).__name__})")
    return value


def _object(d: object, what: str, source: str) -> Mapping[str, Any]:
    if not isinstance(d, Mapping):
        raise MalformedRecordError(source, f"{what} is not a JSON object ({type(d).__name__})")
    return d


# --- the step record -----------------------------------------------------------
@dataclass(frozen=True)
class StepRecord:
    """The ``owmm.step/1`` record, written last in each step (`StepWriter.end`)."""
    index: int
    start_ns: int
    end_ns: int
    model: str | None = None
    latency_s: float | None = None
    outcome: str | None = "ok"
    ground_truth: dict[str, Any] | None = None   # `GroundTruth.to_json()`, parsed by `Step.ground_truth`
    extra: dict[str, Any] = field(default_factory=dict)   # the writer's **extra: scene_order, phase …
    schema: str = contract.STEP_SCHEMA

    @classmethod
    def from_json(cls, d: object, source: str = "log") -> StepRecord:
        what = "step record"
        rec = _object(d, what, source)
        gt = _opt(rec, "ground_truth", (Mapping,), what, source)
        return cls(index=_int(rec, "index", what, source), start_ns=_int(rec, "start_ns", what, source),
                   end_ns=_int(rec, "end_ns", what, source), model=_opt(rec, "model", (str,), what, source),
                   latency_s=_opt(rec, "latency_s", (int, float), what, source),
                   outcome=_opt(rec, "outcome", (str,), what, source),
                   ground_truth=dict(gt) if gt is not None else None,
                   extra={k: v for k, v in rec.items() if k not in contract.STEP_RECORD_KEYS},
                   schema=str(rec.get("schema", contract.STEP_SCHEMA)))

    def to_json(self) -> dict[str, Any]:
        return {"schema": self.schema, "index": self.index, "start_ns": self.start_ns,
                "end_ns": self.end_ns, "model": self.model, "latency_s": self.latency_s,
                "outcome": self.outcome, "ground_truth": self.ground_truth, **self.extra}

    @property
    def scene_order(self) -> object:
        """The step's ``scene_order`` as logged (None: the episode's order); checked by the
        replay, which words its own error (`replayers/replay/step.py`)."""
        return self.extra.get("scene_order")


# --- the request record --------------------------------------------------------
@dataclass(frozen=True)
class ImageRef:
    """Where one image of a request lives in the log (`agent.records.image_ref`)."""
    role: str
    index: int
    topic: str
    stamp_ns: int
    sha256: str
    format: str

    @classmethod
    def from_json(cls, d: object, source: str = "log") -> ImageRef:
        what = "request image"
        rec = _object(d, what, source)
        return cls(role=_str(rec, "role", what, source), index=_int(rec, "index", what, source),
                   topic=_str(rec, "topic", what, source), stamp_ns=_int(rec, "stamp_ns", what, source),
                   sha256=_str(rec, "sha256", what, source), format=_str(rec, "format", what, source))

    def to_json(self) -> dict[str, Any]:
        return {"role": self.role, "index": self.index, "topic": self.topic,
                "stamp_ns": self.stamp_ns, "sha256": self.sha256, "format": self.format}


@dataclass(frozen=True)
class RequestRecord:
    """The ``owmm.request/1`` record of a step (`agent.records.request_record`). `parts`
    are the message parts as logged (text and image items: ``{"type": "text", "text": …}``,
    ``{"type": "image", "image": i}``)."""
    step: int
    prompt_version: str
    task: str
    history: str
    parts: tuple[dict[str, Any], ...]
    images: tuple[ImageRef, ...]
    model: str
    decoding: dict[str, Any]
    input_fingerprint: str
    request_key: str
    schema: str = contract.REQUEST_SCHEMA

    @classmethod
    def from_json(cls, d: object, source: str = "log") -> RequestRecord:
        what = "request record"
        rec = _object(d, what, source)
        parts = _list(rec, "parts", what, source)
        for p in parts:
            _object(p, "request part", source)
        return cls(step=_int(rec, "step", what, source), prompt_version=_str(rec, "prompt_version", what, source),
                   task=_str(rec, "task", what, source), history=_str(rec, "history", what, source),
                   parts=tuple(dict(p) for p in parts),
                   images=tuple(ImageRef.from_json(i, source) for i in _list(rec, "images", what, source)),
                   model=_str(rec, "model", what, source), decoding=_mapping(rec, "decoding", what, source),
                   input_fingerprint=_str(rec, "input_fingerprint", what, source),
                   request_key=_str(rec, "request_key", what, source),
                   schema=_str(rec, "schema", what, source))

    def to_json(self) -> dict[str, Any]:
        return {"schema": self.schema, "step": self.step, "prompt_version": self.prompt_version,
                "task": self.task, "history": self.history, "parts": [dict(p) for p in self.parts],
                "images": [i.to_json() for i in self.images], "model": self.model,
                "decoding": dict(self.decoding), "input_fingerprint": self.input_fingerprint,
                "request_key": self.request_key}

    def ego_stamp_ns(self) -> int | None:
        """The stamp of the head-camera image the request refers to (its first ``ego``)."""
        return next((i.stamp_ns for i in self.images if i.role == "ego"), None)


# --- the result record ---------------------------------------------------------
@dataclass(frozen=True)
class ResultRecord:
    """The ``owmm.result/1`` record (`EpisodeWriter.set_result`), its metrics and extra
    decoded; `steps` is None in a record read before the writer closed."""
    outcome: str
    reason: str
    metrics: dict[str, Any]
    extra: dict[str, Any]
    steps: int | None = None
    schema: str = contract.RESULT_SCHEMA

    @classmethod
    def from_json(cls, d: object, source: str = "log") -> ResultRecord:
        """From `EpisodeReader.result` (metrics and extra decoded, steps an int)."""
        what = "result record"
        rec = _object(d, what, source)
        steps = _opt(rec, "steps", (int,), what, source)
        return cls(outcome=_str(rec, "outcome", what, source), reason=_str(rec, "reason", what, source),
                   metrics=_mapping(rec, "metrics", what, source), extra=_mapping(rec, "extra", what, source),
                   steps=steps, schema=_str(rec, "schema", what, source))

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"schema": self.schema, "outcome": self.outcome, "reason": self.reason,
                               "metrics": dict(self.metrics), "extra": dict(self.extra)}
        if self.steps is not None:
            out["steps"] = self.steps
        return out
