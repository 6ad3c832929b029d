"""The one interface every model backend implements."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from owmm_logs.agent.types import GroundTruth, Prompt


@dataclass(frozen=True)
class ModelRequest:
    """One step's question to a model."""
    prompt: Prompt
    step_id: str                          # "<episode_id>:<step index>", for messages
    ground_truth: GroundTruth | None = None   # only the oracle may look at this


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


@runtime_checkable
class Model(Protocol):
    """A backend: `answer` returns the raw text or raises `errors.ModelError`."""

    @property
    def model_id(self) -> str: ...

    @property
    def decoding(self) -> dict[str, Any]: ...

    def answer(self, request: ModelRequest) -> ModelAnswer: ...

    def close(self) -> None: ...
