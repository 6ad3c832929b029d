"""Faults: a failing endpoint, unreadable logs, a killed or interrupted run, in-flight bounds."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from owmm_logs.agent.parse import format_answer
from owmm_logs.reader import EpisodeReader
from replayers.replay import ReplayOptions, replay, replay_step
from replayers.replay.runner import ReplayError
from replayers.replay.step import EpisodeContext
from tests.chat_server import ChatServer, Reply
from tests.conftest import REPO, run_owmm
from tests.replay_support import lines, rewrite_log

ANSWER = format_answer("search_scene_frame", frame=2, reasoning="r", summarization="s")
FAST = {"retries": 0, "read_timeout_s": 0.5, "connect_timeout_s": 2.0}


@pytest.fixture(scope="module")
def logs(synthetic_logs: Callable[..., Path]) -> Path:
    """The shared synthetic episodes in the shape this module's scripts expect."""
    return synthetic_logs(n=3, steps=6)


def _spec(srv: ChatServer) -> str:
    return f"openai:{srv.url}#owmm-vlm"


def test_failed_steps_are_marked_counted_and_asked_again_on_resume(logs: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    script = [Reply(ANSWER), Reply(status=500, text="overloaded"), Reply(ANSWER), Reply(ANSWER, sleep=2.0)]
    with ChatServer(script, default=Reply(ANSWER)) as srv:
        result = replay([logs / "ep0.mcap"], ReplayOptions(model=_spec(srv), run_dir=run, progress=False,
                                                          model_options=FAST))
        assert srv.chat_count == 6 and srv.errors == []
    recs = lines(run / "steps.jsonl")
    assert [r["status"] for r in recs] == ["ok", "error", "ok", "error", "ok", "ok"]     # none dropped
    assert "HTTP 500" in recs[1]["error"] and "overloaded" in recs[1]["error"]
    assert "Timeout" in recs[3]["error"]
    assert recs[1]["answer"] is None and recs[1]["scores"] is None
    s = result.summary
    assert s["counts"]["steps"] == 6 and s["counts"]["errors"] == 2 and s["counts"]["scored"] == 4
    assert [(e["step"], e["episode_id"]) for e in s["errors"]] == [(1, "ep-0"), (3, "ep-0")]
    assert s["metrics"]["decision_making"]["count"] == 4
    assert '<error message="2 step(s) errored">' in (run / "junit.xml").read_text()
    assert "## Errors" in (run / "report.md").read_text()

    port = srv.port
    with ChatServer(default=Reply(ANSWER)) as other:       # the same name on another server: another model
        with pytest.raises(ReplayError, match="--resume needs the same model"):
            replay([logs / "ep0.mcap"], ReplayOptions(model=_spec(other), run_dir=run, resume=True,
                                                      progress=False, model_options=FAST))
        assert other.chat_count == 0
    with ChatServer(default=Reply(ANSWER), port=port) as srv:   # the endpoint is healthy again
        again = replay([logs / "ep0.mcap"], ReplayOptions(model=_spec(srv), run_dir=run, resume=True,
                                                         progress=False, model_options=FAST))
        assert srv.chat_count == 2                         # only the failed steps
    assert again.summary["counts"]["errors"] == 0
    assert [r["status"] for r in lines(run / "steps.jsonl")] == ["ok"] * 6


def test_unreadable_logs_are_reported_and_skipped_or_fatal_with_strict(logs: Path, tmp_path: Path) -> None:
    folder = tmp_path / "mixed"
    folder.mkdir()
    shutil.copy(logs / "ep0.mcap", folder / "good.mcap")
    (folder / "garbage.mcap").write_bytes(b"this is not an mcap file at all")
    data = (logs / "ep1.mcap").read_bytes()
    (folder / "cut.mcap").write_bytes(data[: len(data) // 2])
    res = run_owmm("replay", str(folder), "--model", "oracle", "-o", str(tmp_path / "run"), "--no-progress")
    assert res.returncode == 0, res.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["counts"]["episodes"] == 1 and s["counts"]["skipped_logs"] == 2 and s["counts"]["logs"] == 3
    reasons = {Path(x["log"]).name: x["reason"] for x in s["skipped"]}
    assert reasons["garbage.mcap"] == "not an MCAP file (bad magic bytes)"
    assert reasons["cut.mcap"].startswith("truncated MCAP")
    assert "2 log(s) skipped" in res.stdout

    res = run_owmm("replay", str(folder), "--model", "oracle", "-o", str(tmp_path / "strict"), "--strict")
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("owmm: error: ")
    assert "cut.mcap: truncated MCAP" in res.stderr and "--strict" in res.stderr


def test_in_flight_requests_stay_within_max_inflight(logs: Path, tmp_path: Path) -> None:
    with ChatServer(default=Reply(ANSWER, sleep=0.1)) as srv:
        res = run_owmm("replay", str(logs), "--model", _spec(srv), "-o", str(tmp_path / "wide"),
                       "--workers", "2", "--max-inflight", "4", "--no-progress")
        assert res.returncode == 0, res.stderr
        assert 2 <= srv.max_in_flight <= 4 and srv.chat_count == 18
    with ChatServer(default=Reply(ANSWER, sleep=0.02), port=srv.port) as srv:   # the same server again
        res = run_owmm("replay", str(logs), "--model", _spec(srv), "-o", str(tmp_path / "one"),
                       "--workers", "2", "--max-inflight", "1", "--no-progress")
        assert res.returncode == 0, res.stderr
        assert srv.max_in_flight == 1
    for name in ("steps.jsonl", "summary.json"):
        assert (tmp_path / "wide" / name).read_bytes() == (tmp_path / "one" / name).read_bytes()


def _start(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "owmm_cli", *args], cwd=REPO, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for_steps(run: Path, n: int, proc: subprocess.Popen[str], timeout: float = 60) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        done = sum(len(lines(p)) for p in (run / "parts").glob("*[!s].jsonl")) if (run / "parts").exists() else 0
        if done >= n:
            return done
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    raise AssertionError(f"no {n} steps in {timeout} s")


def _same_results(a: Path, b: Path) -> None:
    for name in ("steps.jsonl", "summary.json", "report.md", "junit.xml"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert sorted(p.name for p in (a / "replay").iterdir()) == sorted(p.name for p in (b / "replay").iterdir())
    for p in (a / "replay").iterdir():
        assert (b / "replay" / p.name).read_bytes() == p.read_bytes(), p.name


@pytest.mark.faults
def test_a_killed_run_resumes_to_the_same_results_without_redoing_steps(logs: Path, tmp_path: Path) -> None:
    with ChatServer(default=Reply(ANSWER, sleep=0.06)) as srv:
        args = [str(logs), "--model", _spec(srv), "--no-progress"]
        res = run_owmm("replay", *args, "-o", str(tmp_path / "whole"))
        assert res.returncode == 0, res.stderr
        assert srv.chat_count == 18

        killed = tmp_path / "killed"
        proc = _start(["replay", *args, "-o", str(killed)])
        _wait_for_steps(killed, 7, proc)
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate()
        assert proc.returncode == -signal.SIGKILL
        assert not (killed / "steps.jsonl").exists()            # it did not get to the end
        before = srv.chat_count - 18
        done = sum(len(lines(p)) for p in (killed / "parts").glob("*[!s].jsonl"))
        assert 7 <= done < 18

        res = run_owmm("replay", *args, "-o", str(killed), "--resume")
        assert res.returncode == 0, res.stderr
        asked_after = srv.chat_count - 18 - before
        assert asked_after == 18 - done                          # finished steps were not redone
        assert before + asked_after <= 18 + 1                    # at most the step in flight, twice
    _same_results(tmp_path / "whole", killed)


@pytest.mark.faults
def test_ctrl_c_stops_cleanly_and_resume_finishes(logs: Path, tmp_path: Path) -> None:
    with ChatServer(default=Reply(ANSWER, sleep=0.1)) as srv:
        args = [str(logs / "ep2.mcap"), "--model", _spec(srv), "--no-progress"]
        run = tmp_path / "run"
        proc = _start(["replay", *args, "-o", str(run)])
        _wait_for_steps(run, 2, proc)
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=30)
        assert proc.returncode == 130, err
        assert "interrupted" in err and "--resume" in err and "Traceback" not in err
        res = run_owmm("replay", *args, "-o", str(run), "--resume")
        assert res.returncode == 0, res.stderr
        res = run_owmm("replay", *args, "-o", str(tmp_path / "whole"))
        assert res.returncode == 0, res.stderr
    _same_results(tmp_path / "whole", run)


def test_resume_refuses_another_model_and_a_used_folder_needs_resume(logs: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert run_owmm("replay", str(logs / "ep0.mcap"), "--model", "oracle", "-o", str(run),
                    "--no-progress").returncode == 0
    res = run_owmm("replay", str(logs / "ep0.mcap"), "--model", "oracle", "-o", str(run))
    assert res.returncode == 2 and "folder is not empty; pass --resume" in res.stderr
    with ChatServer(default=Reply(ANSWER)) as srv:
        res = run_owmm("replay", str(logs / "ep0.mcap"), "--model", _spec(srv), "-o", str(run), "--resume")
    assert res.returncode == 2 and res.stderr.count("\n") == 1
    assert "was run with model oracle" in res.stderr and "--resume needs the same model" in res.stderr


class _Backend:
    """A model whose backend fails in its own way, or answers nonsense."""
    model_id = "flaky"
    decoding: dict[str, object] = {}

    def __init__(self, text: str | None) -> None:
        self.text = text

    def answer(self, request):
        from owmm_logs.vlm.base import ModelAnswer
        if self.text is None:
            raise RuntimeError("CUDA out of memory")
        return ModelAnswer(self.text, self.model_id)

    def close(self) -> None:
        pass


def test_a_backend_crash_or_nonsense_answer_marks_only_that_step(logs: Path) -> None:
    with EpisodeReader(logs / "ep0.mcap") as r:
        ctx = EpisodeContext.of(str(logs / "ep0.mcap"), r.episode, r.scene_frames)
        step = r.step(0)
        crashed, timing = replay_step(ctx, step, "", _Backend(None))
        nonsense, _ = replay_step(ctx, step, "", _Backend("I would rather not."))
    assert crashed["status"] == "error" and crashed["error"] == "RuntimeError: CUDA out of memory"
    assert timing["model_s"] is not None and crashed["ground_truth"] is not None
    assert nonsense["status"] == "ok" and nonsense["action"]["valid"] is False
    assert nonsense["scores"]["decision"] is False and nonsense["diff"]["action_changed"] is True


def test_a_malformed_step_record_is_an_error_step_not_a_crash(logs: Path, tmp_path: Path) -> None:
    def bad_truth(step: int, topic: str, rec: dict[str, object]) -> dict[str, object]:
        if topic.endswith("/step") and step == 2:
            rec["ground_truth"] = {"box": [1, 2, 3, 4]}          # no action
        return rec
    log = rewrite_log(logs / "ep0.mcap", tmp_path / "bad.mcap", bad_truth)
    result = replay([log], ReplayOptions(model="oracle", run_dir=tmp_path / "run", progress=False))
    recs = lines(tmp_path / "run" / "steps.jsonl")
    assert [r["status"] for r in recs] == ["ok", "ok", "error", "ok", "ok", "ok"]
    assert recs[2]["error"].startswith("unreadable step data (ValueError: ground truth needs an 'action'")
    assert result.summary["counts"]["errors"] == 1 and result.exit_code == 1      # an errored step fails the run
    assert "1 of 6 step(s) errored; the first: unreadable step data" in result.problems[0]
    accepted = replay([log], ReplayOptions(model="oracle", run_dir=tmp_path / "run2", progress=False,
                                           allow_errors=True))
    assert accepted.exit_code == 0 and accepted.problems == []


def test_a_malformed_ground_truth_box_is_an_error_step_not_a_crash(logs: Path, tmp_path: Path) -> None:
    def bad_box(step: int, topic: str, rec: dict[str, object]) -> dict[str, object]:
        if topic.endswith("/step") and step == 1:
            rec["ground_truth"] = {"action": "pick", "box": [1, 2, "x"]}
        if topic.endswith("/action") and step == 3:
            rec["box"] = [1, 2]                                   # a logged action's short box
        return rec
    log = rewrite_log(logs / "ep0.mcap", tmp_path / "bad.mcap", bad_box)
    result = replay([log], ReplayOptions(model="oracle", run_dir=tmp_path / "run", progress=False))
    recs = lines(tmp_path / "run" / "steps.jsonl")
    assert recs[1]["status"] == "error" and "box" in recs[1]["error"]
    assert recs[3]["status"] == "ok" and recs[3]["logged"]["box"] is None
    assert result.summary["counts"]["errors"] == 1
