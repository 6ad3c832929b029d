"""The run's results, streamed: steps.jsonl and timings.jsonl written episode by episode
from the workers' parts, and summary.json aggregated as each record goes by — memory
is flat in the number of steps (one episode's records at a time).

    with ResultsSink(run) as sink:
        for key in episode_keys:                  # in episode-id order
            sink.add_episode(key)
    sink.summary.result(...)
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import IO, Any

import orjson

from owmm_logs.files import atomic_output, json_line, named_errors
from replayers.replay.failures import AnswerFacts
from replayers.replay.records import StepResult
from replayers.replay.rundir import RunDir, iter_latest_by_step
from replayers.replay.summary import SummaryBuilder


class ResultsSink:
    """Writes steps.jsonl / timings.jsonl under temporary names (renamed on a clean
    exit, so a reader sees the old files or the new ones) and builds the summary."""

    def __init__(self, run: RunDir) -> None:
        self.run = run
        self.summary = SummaryBuilder()
        self.answers = AnswerFacts()
        self._stack = ExitStack()
        self._files: list[IO[bytes]] = []

    def __enter__(self) -> ResultsSink:
        with ExitStack() as stack:
            for path in (self.run.steps, self.run.timings):
                tmp = stack.enter_context(atomic_output(path))
                self._files.append(stack.enter_context(open(tmp, "wb")))
            self._stack = stack.pop_all()
        return self

    def __exit__(self, *exc: Any) -> bool | None:
        return self._stack.__exit__(*exc)

    def add_episode(self, key: str) -> None:
        """Append one episode's latest step records and timings (step order)."""
        steps, timings = self._files
        with named_errors(self.run.steps):
            for rec in iter_latest_by_step(self.run.part(key)):
                steps.write(json_line(rec))
                self.summary.add(rec)
                self.answers.add(rec)
        with named_errors(self.run.timings):
            for t in iter_latest_by_step(self.run.part_timings(key)):
                timings.write(json_line(t))


def iter_step_results(path: Path) -> Iterator[StepResult]:
    """`iter_steps` typed: each line's shape checked (`MalformedReplayRecordError` names
    the field of the first line that is not a step result)."""
    for rec in iter_steps(path):
        yield StepResult.from_json(rec)


def iter_steps(path: Path) -> Iterator[dict[str, Any]]:
    """steps.jsonl's records one line at a time (never the whole file in memory)."""
    with open(path, "rb") as f:
        for line in f:
            if line.strip():
                yield orjson.loads(line)
