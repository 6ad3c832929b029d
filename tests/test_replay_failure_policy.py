"""The replay's failure policy against misbehaving servers on 127.0.0.1: a dead one, a
hanging one, one that drips its answer a byte at a time, one that floods, one that cuts
answers at max_tokens. Each is bounded by an option (timeouts, total deadline, size
cap, circuit breaker); none of these tests asserts a wall-clock time — each is bounded
by those options and by the subprocess timeout of the command-line ones."""

from __future__ import annotations

import json
from collections.abc import Callable
from contextlib import closing
from pathlib import Path

import pytest

from owmm_logs.agent.parse import format_answer
from owmm_logs.errors import ModelError
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import ModelAnswer, ModelRequest
from replayers.replay import ReplayOptions, replay
from tests.chat_server import ChatServer, Reply, free_port, make_prompt
from tests.conftest import run_owmm
from tests.replay_support import lines

ANSWER = format_answer("search_scene_frame", frame=2, reasoning="r", summarization="s")
FAST = {"retries": 0, "read_timeout_s": 0.5, "connect_timeout_s": 1.0}


@pytest.fixture(scope="module")
def logs(synthetic_logs: Callable[..., Path]) -> Path:
    """The shared synthetic episodes in the shape this module's scripts expect."""
    return synthetic_logs(n=3, steps=4, size=64)


def _ask(srv_url: str, **options: object) -> ModelAnswer:
    with closing(load_model(f"openai:{srv_url}#owmm-vlm", **{**FAST, **options})) as model:
        return model.answer(ModelRequest(make_prompt(), "ep:0"))


@pytest.mark.faults
def test_dead_server_trips_the_breaker_and_exits_1(logs: Path, tmp_path: Path) -> None:
    port = free_port()                                 # nothing listens there
    res = run_owmm("replay", str(logs), "--model", f"openai:http://127.0.0.1:{port}/v1#owmm-vlm",
                   "--model-option", "retries=1", "--model-option", "backoff_s=0", "--model-option",
                   "layout=interleaved", "--max-consecutive-errors", "3", "-o", str(tmp_path / "run"),
                   "--no-progress", timeout=120)
    assert res.returncode == 1, res.stderr
    recs = lines(tmp_path / "run" / "steps.jsonl")
    assert len(recs) == 3 and all(r["status"] == "error" for r in recs)     # 12 steps, 3 asked
    assert "ConnectError" in recs[0]["error"] and "after 2 attempts" in recs[0]["error"]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stopped"].startswith("the model failed 3 steps in a row; the last: openai:")
    assert "stopped: the model failed 3 steps in a row" in res.stderr and "9 step(s) not asked" in res.stderr
    assert "Stopped early" in (tmp_path / "run" / "report.md").read_text()
    assert "Traceback" not in res.stderr


@pytest.mark.faults
def test_breaker_counts_errors_in_a_row_only(logs: Path, tmp_path: Path) -> None:
    bad = Reply(status=400, text="bad request")
    script = [bad, bad, Reply(ANSWER), bad, bad, Reply(ANSWER)]
    with ChatServer(script, default=Reply(ANSWER)) as srv:
        result = replay([logs / "ep0.mcap", logs / "ep1.mcap"],
                        ReplayOptions(model=f"openai:{srv.url}#owmm-vlm", run_dir=tmp_path / "run",
                                      progress=False, model_options={**FAST, "layout": "interleaved"},
                                      max_consecutive_errors=3))
    assert result.summary["stopped"] is None and result.summary["counts"]["steps"] == 8
    assert result.exit_code == 1 and "4 of 8 step(s) errored" in result.problems[0]   # a 400 is an error step
    with ChatServer(default=bad) as srv:
        result = replay([logs / "ep0.mcap", logs / "ep1.mcap"],
                        ReplayOptions(model=f"openai:{srv.url}#owmm-vlm", run_dir=tmp_path / "run2",
                                      progress=False, model_options={**FAST, "layout": "interleaved"},
                                      max_consecutive_errors=3, workers=2))
        assert srv.chat_count <= 6                      # at most 3 per worker before each stopped
    assert result.summary["stopped"] and result.exit_code == 1


@pytest.mark.faults
def test_hanging_server_is_cut_at_the_read_timeout_and_the_total_deadline() -> None:
    with ChatServer(default=Reply(ANSWER, sleep=30)) as srv:
        with pytest.raises(ModelError, match="ReadTimeout"):
            _ask(srv.url, read_timeout_s=0.3)
        # a read timeout longer than the deadline does not outlast the deadline
        with pytest.raises(ModelError, match=r"within total_timeout_s=0.5"):
            _ask(srv.url, read_timeout_s=20, total_timeout_s=0.5, retries=3, backoff_s=0.1)
        assert srv.chat_count <= 5


@pytest.mark.faults
def test_dripping_server_is_cut_at_the_total_deadline() -> None:
    # a byte every 0.05 s never trips a 0.5 s read timeout; the 1 s deadline cuts it off
    with ChatServer(default=Reply(ANSWER, drip_s=0.05)) as srv:
        with pytest.raises(ModelError, match=r"did not finish its response within total_timeout_s=1 \(\d+ char"):
            _ask(srv.url, total_timeout_s=1.0)


@pytest.mark.faults
@pytest.mark.parametrize("no_length", [False, True])
def test_huge_response_is_refused_at_the_size_cap(no_length: bool) -> None:
    with ChatServer(default=Reply(ANSWER, pad=5_000_000, no_length=no_length)) as srv:
        with pytest.raises(ModelError, match="over max_response_bytes=100000; not read"):
            _ask(srv.url, max_response_bytes=100_000)
        ok = _ask(srv.url)                              # the default cap (8 MiB) takes 5 MB
        assert ok.text == ANSWER


@pytest.mark.faults
def test_truncated_answer_keeps_finish_reason_attempts_and_server_identity(logs: Path, tmp_path: Path) -> None:
    script = [Reply(status=503, text="warming up"), Reply('{"reasoning": "the cup is on', finish_reason="length",
                                                          system_fingerprint="fp_1")]
    with ChatServer(script, default=Reply(ANSWER, system_fingerprint="fp_1")) as srv:
        result = replay([logs / "ep0.mcap"], ReplayOptions(
            model=f"openai:{srv.url}#owmm-vlm", run_dir=tmp_path / "run", progress=False,
            model_options={"retries": 1, "backoff_s": 0.0, "layout": "interleaved"}))
    recs = lines(tmp_path / "run" / "steps.jsonl")
    first = recs[0]["answer"]
    assert first["finish_reason"] == "length" and first["attempts"] == 2 and first["layout"] == "interleaved"
    assert first["served_model"] == "owmm-vlm" and first["system_fingerprint"] == "fp_1"
    assert recs[0]["action"]["valid"] is False                 # the cut answer does not parse …
    assert [r["answer"]["finish_reason"] for r in recs[1:]] == ["stop"] * 3
    s = result.summary
    assert s["finish_reasons"] == {"length": 1, "stop": 3}      # … and the summary says why
    assert s["layouts"] == ["interleaved"] and s["served_models"] == ["owmm-vlm"]
    assert "answers ended: length 1, stop 3" in (tmp_path / "run" / "report.md").read_text()
    assert result.exit_code == 0


@pytest.mark.faults
def test_allow_errors_accepts_errored_steps_on_the_command_line(logs: Path, tmp_path: Path) -> None:
    for extra, code in (([], 1), (["--allow-errors"], 0)):
        with ChatServer([Reply(ANSWER), Reply(status=400, text="bad image")], default=Reply(ANSWER)) as srv:
            res = run_owmm("replay", str(logs / "ep0.mcap"), "--model", f"openai:{srv.url}#owmm-vlm",
                           "--model-option", "layout=interleaved", "-o", str(tmp_path / f"run{code}"),
                           "--no-progress", *extra, timeout=120)
        assert res.returncode == code, res.stderr
        assert ("1 of 4 step(s) errored" in res.stderr) == (code == 1)


@pytest.mark.faults
def test_the_deadline_does_not_count_time_queued_for_a_slot() -> None:
    # one slot, two threads: the second waits out the first's whole answer (2 s) before it
    # is sent; its own answer (2 s) is within the 3 s deadline, the two together are not
    from concurrent.futures import ThreadPoolExecutor
    with ChatServer(default=Reply(ANSWER, sleep=2.0)) as srv:
        with closing(load_model(f"openai:{srv.url}#owmm-vlm", retries=0, read_timeout_s=10, total_timeout_s=3.0,
                                max_inflight=1, layout="interleaved")) as model:
            with ThreadPoolExecutor(2) as pool:
                answers = list(pool.map(lambda i: model.answer(ModelRequest(make_prompt(), f"ep:{i}")), range(2)))
        assert srv.max_in_flight == 1 and srv.chat_count == 2
    assert [a.text for a in answers] == [ANSWER, ANSWER]


@pytest.mark.faults
def test_answers_of_another_server_model_fail_the_run(logs: Path, tmp_path: Path) -> None:
    # a checkpoint swapped behind the same name and address halfway through a run
    script = [Reply(ANSWER)] * 4 + [Reply(ANSWER, model="owmm-vlm-v2")] * 4
    with ChatServer(script) as srv:
        result = replay([logs / "ep0.mcap", logs / "ep1.mcap"], ReplayOptions(
            model=f"openai:{srv.url}#owmm-vlm", run_dir=tmp_path / "run", progress=False,
            model_options={**FAST, "layout": "interleaved"}))
    assert result.summary["counts"]["errors"] == 0
    assert result.summary["served_models"] == ["owmm-vlm", "owmm-vlm-v2"]
    assert result.exit_code == 1
    assert any("2 different server models (owmm-vlm, owmm-vlm-v2)" in p for p in result.problems)
