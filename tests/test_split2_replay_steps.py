"""The named steps of `replay` and `_finish` (replayers/replay/runner.py), each on its own."""

from __future__ import annotations

import json
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import pytest

from owmm_logs.errors import FolderLockedError
from owmm_logs.files import folder_lock
from replayers.replay import runner
from replayers.replay.episode import EpisodeOutcome
from replayers.replay.inputs import LogEntry, ReplayInputError, Skipped
from replayers.replay.rundir import RunDir
from replayers.replay.runner import ReplayError, ReplayOptions


def _options(tmp_path: Path, **kw: Any) -> ReplayOptions:
    return ReplayOptions(model="oracle", run_dir=tmp_path / "run", **kw)


def _entry(episode_id: str, steps: int = 4) -> LogEntry:
    return LogEntry(f"logs/{episode_id}.mcap", episode_id, "test", "scene", steps)


@pytest.mark.parametrize("kw, message", [
    ({"workers": 0}, "--workers must be ≥ 1, not 0"),
    ({"max_inflight": 0}, "--max-inflight must be ≥ 1, not 0"),
])
def test_check_options_refuses_a_bad_bound(tmp_path: Path, kw: dict[str, Any], message: str) -> None:
    with pytest.raises(ReplayError, match=message):
        runner._check_options(_options(tmp_path, **kw))
    runner._check_options(_options(tmp_path, workers=2, max_inflight=3))


def test_check_run_folder_refuses_a_file_or_a_used_folder(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "run")
    runner._check_run_folder(run, resume=False)                  # absent: fine
    (tmp_path / "run").write_text("x")
    with pytest.raises(ReplayError, match="exists and is not a folder"):
        runner._check_run_folder(run, resume=True)
    (tmp_path / "run").unlink()
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.json").write_text("{}")
    with pytest.raises(ReplayError, match="folder is not empty; pass --resume"):
        runner._check_run_folder(run, resume=False)
    runner._check_run_folder(run, resume=True)
    with folder_lock(run.root), pytest.raises(FolderLockedError, match="in use by"):
        runner._check_run_folder(run, resume=True)


def test_replay_inputs_takes_logs_or_a_dataset_not_both(tmp_path: Path) -> None:
    with pytest.raises(ReplayInputError, match="give episode logs or --dataset, not both"):
        runner._replay_inputs(["a.mcap"], _options(tmp_path, dataset=tmp_path / "ds"), RunDir(tmp_path / "run"))


def test_replay_inputs_needs_a_readable_log(tmp_path: Path) -> None:
    (tmp_path / "logs").mkdir()
    bad = tmp_path / "logs" / "bad.mcap"
    bad.write_bytes(b"not a log")
    run = RunDir(tmp_path / "run")
    with pytest.raises(ReplayInputError, match=r"bad.mcap: .* \(no readable episode log to replay\)"):
        runner._replay_inputs([tmp_path / "logs"], _options(tmp_path), run)
    with pytest.raises(ReplayInputError, match=r"\(--strict stops on an unreadable log\)"):
        runner._replay_inputs([tmp_path / "logs"], _options(tmp_path, strict=True), run)


def test_replay_inputs_reads_the_logs(tmp_path: Path, synthetic_log: Path) -> None:
    entries, skipped = runner._replay_inputs([synthetic_log], _options(tmp_path), RunDir(tmp_path / "run"))
    assert [e.episode_id for e in entries] == ["synth-7"] and skipped == []


@pytest.mark.parametrize("workers, inflight, episodes, expected", [
    (1, None, 5, (1, 1)),
    (4, None, 5, (4, 1)),
    (4, None, 2, (2, 2)),          # no more workers than episodes; their share of the requests in threads
    (4, 2, 5, (2, 1)),             # no more workers than requests in flight
    (2, 9, 5, (2, 4)),
])
def test_concurrency_bounds_workers_and_threads(tmp_path: Path, workers: int, inflight: int | None, episodes: int,
                                                expected: tuple[int, int]) -> None:
    assert runner._concurrency(_options(tmp_path, workers=workers, max_inflight=inflight), episodes) == expected


def test_run_record_names_the_inputs_or_the_dataset(tmp_path: Path) -> None:
    record = runner._run_record("m", {"t": 0}, "xyxy", ["a.mcap", Path("b")], _options(tmp_path, strict=True))
    assert record == {"schema": runner.RUN_SCHEMA, "model": "m", "decoding": {"t": 0}, "spec": "oracle",
                      "strict": True, "box_format": "xyxy", "inputs": ["a.mcap", "b"]}
    dataset = runner._run_record("m", {}, None, [], _options(tmp_path, dataset=Path("ds")))
    assert dataset["inputs"] == ["--dataset ds"] and dataset["box_format"] is None


def test_open_run_locks_creates_and_checks_the_folder(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "run")
    with ExitStack() as held:
        runner._open_run(run, "m", {}, None, resume=False, held=held)
        assert run.root.is_dir()
        with pytest.raises(FolderLockedError):
            with folder_lock(run.root):
                pass
    run.run_json.write_text(json.dumps({"model": "other", "decoding": {}, "box_format": None}))
    with ExitStack() as held, pytest.raises(ReplayError, match="--resume needs the same model"):
        runner._open_run(run, "m", {}, None, resume=True, held=held)


def test_episode_jobs_name_logs_or_the_dataset_by_absolute_path(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "run")
    run.root.mkdir()
    jobs = runner._episode_jobs([_entry("e0", 3), _entry("e1", 5)], run, 2, _options(tmp_path, strict=True))
    assert [(j.episode_id, j.steps, j.threads, j.strict) for j in jobs] == [("e0", 3, 2, True), ("e1", 5, 2, True)]
    assert all(j.run_dir == str(run.root.resolve()) and j.dataset == "" for j in jobs)
    assert jobs[0].path == str(Path("logs/e0.mcap").resolve()) and jobs[0].key != jobs[1].key
    ds = runner._episode_jobs([_entry("e0")], run, 1, _options(tmp_path, dataset=Path("ds")))
    assert ds[0].path == "" and ds[0].dataset == str(Path("ds").resolve())


def _outcome(log: str, failure: str | None = None) -> EpisodeOutcome:
    return EpisodeOutcome(key=log, log=log, episode_id=log, steps=1, replayed=1, failure=failure)


def test_failures_are_the_broken_logs_by_path() -> None:
    outcomes = [_outcome("c", "cut"), _outcome("a"), _outcome("b", "bad")]
    assert runner._failures(outcomes) == [Skipped("b", "bad"), Skipped("c", "cut")]


def test_compare_without_a_baseline_writes_nothing(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    assert runner._compare(run, {}, None, _options(tmp_path)) is None
    assert not run.regression.exists()


def _regression(metrics: list[tuple[str, str]], steps: int) -> dict[str, Any]:
    return {"regression": bool(steps) or any(s == "regressed" for _, s in metrics), "baseline": {"run": "base"},
            "metrics": [{"metric": m, "status": s} for m, s in metrics], "steps": {"regressed": steps}}


def test_regression_problem_names_what_regressed() -> None:
    assert runner._regression_problem(None) is None
    assert runner._regression_problem(_regression([("success", "ok")], 0)) is None
    assert runner._regression_problem(_regression([("success", "regressed"), ("iou", "ok")], 2)) == \
        "regression against base: success, 2 step(s)"
    assert runner._regression_problem(_regression([], 1)) == "regression against base: 1 step(s)"


def test_problems_under_strict_name_drift_and_the_first_broken_log() -> None:
    summary = {"counts": {"drifted": 3}}
    failures = [Skipped("a.mcap", "cut"), Skipped("b.mcap", "bad")]
    assert runner._problems(summary, None, failures, strict=False) == []
    assert runner._problems(summary, _regression([], 1), failures, strict=True) == [
        "regression against base: 1 step(s)",
        "--strict: 3 step(s) with drifted input were not replayed",
        "--strict: a.mcap: cut"]


@pytest.mark.parametrize("strict, failures, problems, code", [
    (False, [], [], 0),
    (False, [Skipped("a", "cut")], [], 0),
    (False, [Skipped("a", "cut")], ["x"], 1),
    (True, [], ["x"], 1),
    (True, [Skipped("a", "cut")], ["x"], 2),
])
def test_exit_code(strict: bool, failures: list[Skipped], problems: list[str], code: int) -> None:
    assert runner._exit_code(strict, failures, problems) == code
