"""The one interface every model backend implements."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from owmm_logs.agent.types import GroundTruth, Prompt


@dataclass(frozen=True)
class ModelRequest:
    """One step's question to a model.

    `box_format` is the convention the answer's box will be parsed in (``xyxy`` or
    ``xywh``, `agent.parse.BOX_FORMATS`): the model's own ``box_format`` option, else the
    input's (a dataset's labels, a log's record). Answerers that write their own boxes (the
    oracle, the baselines, a modular model) write them in it; a served model is not told."""
    prompt: Prompt
    step_id: str                          # "<episode_id>:<step index>", for messages
    ground_truth: GroundTruth | None = None   # only the oracle may look at this
    box_format: str = "xyxy"


# What a backend may say about an answer beyond its text (keys of `ModelAnswer.extra`):
# how it ended ("length": cut at max tokens), how many attempts it took, the content
# layout it was asked in, and which server model gave it. A replay step's record and a
# cassette's answer keep exactly these.
ANSWER_META: tuple[str, ...] = ("finish_reason", "attempts", "layout", "served_model", "system_fingerprint")


@dataclass(frozen=True)
class ModelAnswer:
    text: str                             # the raw answer, unparsed
    model_id: str
    latency_s: float | None = None        # None where not measured (oracle, cassette replay)
    prompt_tokens: int | None = None
    completion_tokens: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_record(self, box_format: str) -> dict[str, Any]:
        """What a replay step's record keeps of the answer (steps.jsonl's ``answer``): the
        text, who gave it, its token counts, the `ANSWER_META` facts (None where the backend
        did not say) and the box convention the answer is read in."""
        return {"text": self.text, "model": self.model_id,
                "prompt_tokens": self.prompt_tokens, "completion_tokens": self.completion_tokens,
                **{k: self.extra.get(k) for k in ANSWER_META}, "box_format": box_format}


@runtime_checkable
class Model(Protocol):
    """A backend: `answer` returns the raw text or raises `errors.ModelError`."""

    @property
    def model_id(self) -> str: ...

    @property
    def decoding(self) -> dict[str, Any]: ...

    def answer(self, request: ModelRequest) -> ModelAnswer: ...

    def close(self) -> None: ...


def model_box_format(model: object) -> str | None:
    """The box convention a loaded model's answers are parsed in (its ``box_format``
    option: every backend `load_model` opens carries it as an attribute), or None: the
    input's convention (a dataset's meta.json, a log's episode record; xyxy without one)."""
    value = getattr(model, "box_format", None)
    return value if isinstance(value, str) else None


_ANSWER_BOX_FORMAT: ContextVar[str | None] = ContextVar("owmm_answer_box_format", default=None)


@contextmanager
def answering_in(box_format: str | None) -> Iterator[None]:
    """Within this block (this thread), answers are parsed in `box_format`: what an answerer
    that writes its own boxes without being told (`OracleModel.text_for` with no
    `box_format`, as a baseline built on it calls it) writes them in. A replay step and the
    agent loop ask their model inside it, with the request's `box_format`."""
    token = _ANSWER_BOX_FORMAT.set(box_format)
    try:
        yield
    finally:
        _ANSWER_BOX_FORMAT.reset(token)


def answering_box_format() -> str | None:
    """The `answering_in` box format of the answer being made now (None: none set)."""
    return _ANSWER_BOX_FORMAT.get()
