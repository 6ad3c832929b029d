"""The replay's typed records (`replayers/replay/records.py`): a run's steps.jsonl lines and
summary.json read into their classes and back to the same dicts, and malformed ones are
refused naming the field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from owmm_logs.digest import dumps
from owmm_logs.vlm.base import ANSWER_META, ModelAnswer
from replayers.replay import ReplayOptions, replay
from replayers.replay.records import (
    MalformedReplayRecordError,
    ReplaySummary,
    StepResult,
)
from replayers.replay.sink import iter_step_results, iter_steps
from tests.replay_support import make_logs


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("replay")
    logs = make_logs(root / "logs", n=2, steps=3)
    replay(logs, ReplayOptions(model="baseline:random?seed=3", run_dir=root / "run", progress=False))
    return root / "run"


def test_step_results_round_trip(run: Path) -> None:
    raw = list(iter_steps(run / "steps.jsonl"))
    typed = list(iter_step_results(run / "steps.jsonl"))
    assert len(typed) == len(raw) == 6
    assert [dumps(t.to_json()) for t in typed] == [dumps(r) for r in raw]
    assert [t.ok for t in typed] == [r["status"] == "ok" for r in raw]
    assert [list(t.fingerprint.drift) for t in typed] == [r["fingerprint"]["drift"] for r in raw]


def test_answers_keep_the_backends_facts(run: Path) -> None:
    """`ModelAnswer.to_record` is what a step's ``answer`` holds, field for field."""
    answers = [t.answer for t in iter_step_results(run / "steps.jsonl") if t.answer is not None]
    assert answers
    expected = ["text", "model", "prompt_tokens", "completion_tokens", *ANSWER_META, "box_format"]
    assert all(sorted(a) == sorted(expected) for a in answers)       # steps.jsonl sorts keys
    answer = ModelAnswer("hi", "m", prompt_tokens=3, extra={"attempts": 2, "other": 1})
    record = answer.to_record("xywh")
    assert record["attempts"] == 2 and "other" not in record and record["box_format"] == "xywh"


def test_summary_round_trips(run: Path) -> None:
    summary = json.loads((run / "summary.json").read_text())
    typed = ReplaySummary.from_json(summary)
    assert typed.to_json() == summary
    assert typed.model == summary["model"] and typed.counts["steps"] == 6


def test_malformed_step_results_name_their_field(run: Path) -> None:
    line = next(iter_steps(run / "steps.jsonl"))
    with pytest.raises(MalformedReplayRecordError, match="step result: field 'step' is not int"):
        StepResult.from_json({**line, "step": "1"})
    with pytest.raises(MalformedReplayRecordError, match="fingerprint: field 'drift'"):
        StepResult.from_json({**line, "fingerprint": {**line["fingerprint"], "drift": [1]}})
    with pytest.raises(MalformedReplayRecordError, match="step result: field 'scores'"):
        StepResult.from_json({**line, "scores": 0.5})
    with pytest.raises(MalformedReplayRecordError, match="replay summary: no field 'metrics'"):
        ReplaySummary.from_json({"model": "m", "counts": {}})
