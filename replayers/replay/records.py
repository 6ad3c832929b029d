"""Typed records of a replay run's files: a step's result line (steps.jsonl, a part file)
and the run's summary (summary.json).

Frozen dataclasses, as the log's records (`owmm_logs/records.py`): `from_json` checks a
decoded record's shape once and raises `MalformedReplayRecordError` with a one-line
message naming the field; `to_json` returns exactly the dict that was read or that the
replay writes (`replayers/replay/step.py`, `replayers/replay/summary.py`), so the run's
bytes do not depend on whether a record passed through here. The sub-records a consumer
reads field by field (a step's fingerprint) are typed; the others (answer, action, scores,
diff …) are kept as the JSON objects they are, checked to be objects.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from owmm_logs.errors import OwmmError


class MalformedReplayRecordError(OwmmError, ValueError):
    """A line of steps.jsonl or a summary.json lacks a field or holds one of the wrong type."""


def _need(d: Mapping[str, Any], key: str, what: str) -> Any:
    if key not in d:
        raise MalformedReplayRecordError(f"{what}: no field {key!r}")
    return d[key]


def _of(d: Mapping[str, Any], key: str, kinds: tuple[type, ...], what: str, *, optional: bool = False) -> Any:
    """Field `key` of one of `kinds` (a bool is not a number); None allowed when `optional`."""
    value = _need(d, key, what)
    if value is None and optional:
        return None
    if isinstance(value, kinds) and not (isinstance(value, bool) and bool not in kinds):
        return value
    names = " or ".join(k.__name__ for k in kinds) + (" or null" if optional else "")
    raise MalformedReplayRecordError(f"{what}: field {key!r} is not {names} ({type(value).__name__})")


def _object(d: object, what: str) -> Mapping[str, Any]:
    if not isinstance(d, Mapping):
        raise MalformedReplayRecordError(f"{what} is not a JSON object ({type(d).__name__})")
    return d


def _opt_object(d: Mapping[str, Any], key: str, what: str) -> dict[str, Any] | None:
    value = _of(d, key, (Mapping,), what, optional=True)
    return None if value is None else dict(value)


# --- steps.jsonl -----------------------------------------------------------------
@dataclass(frozen=True)
class Fingerprint:
    """How a replayed step's question compares with the logged one (`step.Question`)."""
    logged: str | None
    rebuilt: str | None
    drift: tuple[str, ...]
    prompt: str                  # which prompt was sent: "rebuilt" | "logged" | "none"
    sent: str | None

    @classmethod
    def from_json(cls, d: object) -> Fingerprint:
        what = "step result's fingerprint"
        rec = _object(d, what)
        drift = _of(rec, "drift", (list,), what)
        if not all(isinstance(x, str) for x in drift):
            raise MalformedReplayRecordError(f"{what}: field 'drift' is not a list of strings")
        return cls(logged=_of(rec, "logged", (str,), what, optional=True),
                   rebuilt=_of(rec, "rebuilt", (str,), what, optional=True), drift=tuple(drift),
                   prompt=_of(rec, "prompt", (str,), what), sent=_of(rec, "sent", (str,), what, optional=True))

    def to_json(self) -> dict[str, Any]:
        return {"logged": self.logged, "rebuilt": self.rebuilt, "drift": list(self.drift),
                "prompt": self.prompt, "sent": self.sent}


@dataclass(frozen=True)
class StepResult:
    """One line of steps.jsonl (``owmm.replay_record/1``, `step.replay_step`)."""
    schema: str
    episode_id: str
    step: int
    log: str
    split: str
    scene: str
    start_ns: int
    end_ns: int
    action_ns: int
    status: str                      # "ok" | "error"
    error: str | None
    model: str
    request_key: str | None
    fingerprint: Fingerprint
    answer: dict[str, Any] | None
    action: dict[str, Any] | None
    ground_truth: dict[str, Any] | None
    scores: dict[str, Any] | None
    logged: dict[str, Any] | None
    diff: dict[str, Any] | None
    extra: dict[str, Any] = field(default_factory=dict)    # fields a later version adds, kept as read

    @classmethod
    def from_json(cls, d: object) -> StepResult:
        what = "step result"
        rec = _object(d, what)
        objects = {k: _opt_object(rec, k, what) for k in _OBJECT_FIELDS}
        return cls(schema=_of(rec, "schema", (str,), what), episode_id=_of(rec, "episode_id", (str,), what),
                   step=_of(rec, "step", (int,), what), log=_of(rec, "log", (str,), what),
                   split=_of(rec, "split", (str,), what), scene=_of(rec, "scene", (str,), what),
                   start_ns=_of(rec, "start_ns", (int,), what), end_ns=_of(rec, "end_ns", (int,), what),
                   action_ns=_of(rec, "action_ns", (int,), what), status=_of(rec, "status", (str,), what),
                   error=_of(rec, "error", (str,), what, optional=True), model=_of(rec, "model", (str,), what),
                   request_key=_of(rec, "request_key", (str,), what, optional=True),
                   fingerprint=Fingerprint.from_json(_need(rec, "fingerprint", what)),
                   answer=objects["answer"], action=objects["action"], ground_truth=objects["ground_truth"],
                   scores=objects["scores"], logged=objects["logged"], diff=objects["diff"],
                   extra={k: v for k, v in rec.items() if k not in _STEP_RESULT_FIELDS})

    def to_json(self) -> dict[str, Any]:
        return {"schema": self.schema, "episode_id": self.episode_id, "step": self.step, "log": self.log,
                "split": self.split, "scene": self.scene, "start_ns": self.start_ns, "end_ns": self.end_ns,
                "action_ns": self.action_ns, "status": self.status, "error": self.error, "model": self.model,
                "request_key": self.request_key, "fingerprint": self.fingerprint.to_json(),
                "answer": self.answer, "action": self.action, "ground_truth": self.ground_truth,
                "scores": self.scores, "logged": self.logged, "diff": self.diff, **self.extra}

    @property
    def ok(self) -> bool:
        return self.status == "ok"


_OBJECT_FIELDS = ("answer", "action", "ground_truth", "scores", "logged", "diff")
_STEP_RESULT_FIELDS = frozenset(f.name for f in fields(StepResult)) - {"extra"}


# --- summary.json ------------------------------------------------------------------
@dataclass(frozen=True)
class ReplaySummary:
    """A run's summary.json (`summary.SummaryBuilder.result`, plus what the runner adds:
    floor, layouts, stopped …). The fields every consumer reads are typed; the rest are
    kept in `rest`, as read (a summary written by an earlier version may lack some)."""
    model: str
    metrics: dict[str, Any]
    counts: dict[str, Any]
    rest: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_json(cls, d: object) -> ReplaySummary:
        what = "replay summary"
        rec = _object(d, what)
        return cls(model=_of(rec, "model", (str,), what), metrics=dict(_of(rec, "metrics", (Mapping,), what)),
                   counts=dict(_of(rec, "counts", (Mapping,), what)),
                   rest={k: v for k, v in rec.items() if k not in _SUMMARY_TYPED})

    def to_json(self) -> dict[str, Any]:
        return {**self.rest, "model": self.model, "counts": self.counts, "metrics": self.metrics}


_SUMMARY_TYPED = ("model", "metrics", "counts")
