"""A conversion's progress, phase by phase ("reading", "writing", "restoring"), as
`owmm_logs.jobs.ProgressEvent`s: each phase is one task that starts, advances and is done.
Nothing here draws; `owmm convert` shows the events as a bar on stderr when stderr is a
terminal (`owmm_cli/progress.py`)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from owmm_logs.jobs import ProgressCallback, ProgressMeter


class Bar:
    """The phases of one conversion, reported to `progress` (None, or a bool as older
    callers pass: reported to nobody)."""

    def __init__(self, progress: ProgressCallback | bool | None = None) -> None:
        self.progress = progress if callable(progress) else None

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    @contextmanager
    def task(self, description: str, total: int) -> Iterator[Callable[[int], None]]:
        """A phase: yields `advance(n)`; when it ends, it counts as complete (its total was
        an estimate, e.g. the bag's message counts)."""
        meter = ProgressMeter(self.progress, max(total, 1), description=description)
        meter.start()

        def advance(n: int = 1) -> None:
            meter.advance(n)

        try:
            yield advance
        finally:
            meter.done(complete=True)
