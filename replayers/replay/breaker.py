"""The replay's circuit breaker: K model errors in a row end the run.

A dead server fails every step after its retries (seconds each), a hanging one after
its deadline (minutes each); replaying a thousand steps against either costs hours and
measures nothing. `CircuitBreaker` wraps the model a worker asks: each failed answer
counts, a good one resets the count, and at `limit` failures in a row it trips — the
worker asks nothing more, and the run ends with the reason, its finished steps kept for
``--resume``. This is the episode rule of ``owmm record`` (an episode ends after its
model fails several steps in a row) applied to a replay run.

Each worker counts its own requests, so with N workers the run stops after about K
errors on each of them.
"""

from __future__ import annotations

import threading
from typing import Any

from owmm_logs.errors import ModelError
from owmm_logs.vlm.base import Model, ModelAnswer, ModelRequest, model_box_format

DEFAULT_LIMIT = 5


class BreakerOpenError(ModelError):
    """The breaker has tripped: the step was not asked."""


class CircuitBreaker:
    """A `Model` that passes requests to `model` until `limit` answers in a row fail
    (``limit`` 0: never trips). `tripped` is then the reason, naming the last error."""

    def __init__(self, model: Model, limit: int = DEFAULT_LIMIT) -> None:
        if limit < 0:
            raise ValueError(f"the error limit must be ≥ 0, not {limit}")
        self.inner = model
        self.limit = limit
        self._in_row = 0
        self._tripped: str | None = None
        self._lock = threading.Lock()

    @property
    def model_id(self) -> str:
        return self.inner.model_id

    @property
    def decoding(self) -> dict[str, Any]:
        return self.inner.decoding

    @property
    def box_format(self) -> str | None:
        """The wrapped model's ``box_format`` option (None: the input's convention)."""
        return model_box_format(self.inner)

    @property
    def tripped(self) -> str | None:
        return self._tripped

    def answer(self, request: ModelRequest) -> ModelAnswer:
        if self._tripped is not None:
            raise BreakerOpenError(f"not asked: {self._tripped}")
        try:
            out = self.inner.answer(request)
        except Exception as exc:
            with self._lock:
                self._in_row += 1
                if self.limit and self._in_row >= self.limit and self._tripped is None:
                    last = " ".join(str(exc).split())[:300]
                    self._tripped = f"the model failed {self._in_row} steps in a row; the last: {last}"
            raise
        with self._lock:
            self._in_row = 0
        return out

    def close(self) -> None:
        self.inner.close()


def tripped(model: Model) -> str | None:
    """Why `model`'s breaker stopped the run, or None (not tripped, or no breaker)."""
    return model.tripped if isinstance(model, CircuitBreaker) else None
