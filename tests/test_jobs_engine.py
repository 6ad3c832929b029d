"""The job engine (`owmm_logs/jobs.py`) with real processes: serial and pool runs give the
results in the order of the jobs, progress arrives as events (a worker's ticks too),
a run stops on a result or an explicit cancel, a dead worker is one error, Ctrl-C stops
busy workers at once, and a run whose results were all taken ends its pool as finished
work."""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from owmm_logs.errors import OwmmError
from owmm_logs.jobs import Engine, ProgressEvent, ProgressMeter, Tick, run_jobs
from tests.pool_support import assert_interrupt_stops_busy_workers

REPO = Path(__file__).resolve().parents[1]
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers and /proc: Linux")


def _fork() -> Any:
    import multiprocessing as mp
    return mp.get_context("fork")       # this test process may have threads: the jobs here are safe to fork


def _pool(**kw: Any) -> Engine:
    return Engine(workers=2, context=_fork(), **kw)


class _Events:
    def __init__(self) -> None:
        self.events: list[ProgressEvent] = []

    def __call__(self, event: ProgressEvent) -> None:
        self.events.append(event)


# --- module-level tasks: a pool pickles them -----------------------------------------
def _slow_first(job: int, tick: Tick) -> tuple[int, int]:
    time.sleep(0.3 if job == 0 else 0.0)      # the first job finishes last
    return job * 10, os.getpid()


def _ticking(job: int, tick: Tick) -> int:
    for _ in range(job):
        tick(1)
    return job


def _stop_at_zero(job: int, tick: Tick) -> str:
    if job != 0:
        time.sleep(0.2)
    return "stop" if job == 0 else str(job)


_STATE: dict[str, Any] = {}


def _remember(word: str) -> None:
    _STATE["word"] = word


def _greet(job: int, tick: Tick) -> str:
    return f"{_STATE.get('word')} {job}"


def _die(job: int, tick: Tick) -> None:
    os.kill(os.getpid(), signal.SIGKILL)       # a worker killed from outside (the OOM killer, say)


def _mark_clean_exit(folder: str) -> None:
    from multiprocessing.util import Finalize
    # Finalizers with a priority run when a worker process ends normally, not when it is killed.
    Finalize(None, lambda: Path(folder, f"exit-{os.getpid()}").touch(), exitpriority=1)


def _pid(job: int, tick: Tick) -> int:
    time.sleep(0.05)
    return os.getpid()


class DiedError(OwmmError):
    pass


# --- serial ----------------------------------------------------------------------------
def test_serial_runs_here_in_order_with_progress() -> None:
    seen = _Events()
    meter = ProgressMeter(seen, 6, description="jobs")
    out = list(run_jobs([3, 1, 2], _ticking, Engine(), meter=meter, weights=[3, 1, 2],
                        detail=lambda r: f"last {r}"))
    assert out == [3, 1, 2]
    assert seen.events[0].kind == "start" and seen.events[0].total == 6
    advances = [e for e in seen.events if e.kind == "advance"]
    assert [e.completed for e in advances][-1] == 6
    assert all(a.completed <= b.completed for a, b in zip(advances, advances[1:]))
    assert advances[-1].detail == "last 2"


def test_serial_stops_on_a_result_and_on_cancel() -> None:
    assert list(run_jobs([1, 0, 2, 3], _stop_at_zero, Engine(), stop_when=lambda r: r == "stop")) == ["1", "stop"]
    stop = threading.Event()
    got = []
    for r in run_jobs([1, 2, 3], _ticking, Engine(), cancel=stop):
        got.append(r)
        stop.set()
    assert got == [1]
    calls = iter([False, False, True])
    assert list(run_jobs([1, 2, 3], _ticking, Engine(), cancel=lambda: next(calls))) == [1, 2]


def test_one_job_runs_here_whatever_the_workers() -> None:
    assert Engine(workers=4).in_process(1) and not Engine(workers=4).in_process(2)
    assert not Engine(ray="local").in_process(1)
    assert list(run_jobs([5], _slow_first, Engine(workers=4)))[0][1] == os.getpid()


# --- the pool --------------------------------------------------------------------------
@linux_only
def test_a_pool_yields_in_the_order_of_the_jobs() -> None:
    out = list(run_jobs([0, 1, 2, 3], _slow_first, _pool()))
    assert [r for r, _ in out] == [0, 10, 20, 30]
    assert os.getpid() not in {pid for _, pid in out}


@linux_only
def test_a_pool_workers_ticks_reach_the_meter() -> None:
    seen = _Events()
    jobs = [40, 3, 17, 0, 25]
    meter = ProgressMeter(seen, sum(jobs))
    assert list(run_jobs(jobs, _ticking, _pool(), meter=meter, weights=jobs)) == jobs
    advances = [e for e in seen.events if e.kind == "advance"]
    assert advances and advances[-1].completed == sum(jobs)
    assert all(a.completed <= b.completed <= sum(jobs) for a, b in zip(advances, advances[1:]))


@linux_only
def test_a_job_that_does_not_tick_counts_its_weight_when_it_ends() -> None:
    seen = _Events()
    meter = ProgressMeter(seen, 14, completed=4)         # 4 done before this run
    list(run_jobs([1, 2], _slow_first, _pool(), meter=meter, weights=[3, 7]))
    assert seen.events[0].kind == "start" and seen.events[0].completed == 4
    assert sorted(e.completed for e in seen.events if e.kind == "advance")[-1] == 14


@linux_only
def test_each_worker_runs_the_initializer() -> None:
    out = list(run_jobs([1, 2, 3], _greet, _pool(initializer=_remember, initargs=("hello",))))
    assert out == ["hello 1", "hello 2", "hello 3"]
    assert "word" not in _STATE                         # not in this process


@linux_only
def test_a_pool_stops_starting_jobs_after_a_stopping_result() -> None:
    out = list(run_jobs([0, 1, 2, 3, 4, 5], _stop_at_zero, _pool(window=2), stop_when=lambda r: r == "stop"))
    assert out == ["stop", "1"]                          # the job in flight finished; none started after


@linux_only
def test_a_cancelled_pool_yields_what_was_running_and_stops() -> None:
    stop = threading.Event()
    jobs = list(range(1, 21))
    got = []
    for r in run_jobs(jobs, _stop_at_zero, _pool(window=2), cancel=stop):
        got.append(r)
        stop.set()
    assert got == [str(j) for j in jobs[:len(got)]] and len(got) <= 2


@linux_only
def test_a_worker_that_dies_is_one_clear_error() -> None:
    with pytest.raises(DiedError, match=r"^a worker process died \(killed, or out of memory\?\); rerun it$"):
        list(run_jobs([1, 2], _die, _pool(error=DiedError, after="rerun it")))


@linux_only
def test_a_run_whose_results_were_all_taken_ends_its_pool_as_finished_work(tmp_path: Path) -> None:
    """A consumer that stops at the last result (zip without strict) closes the generator
    before it ends: no job runs, so the workers exit by themselves rather than being
    stopped (a stopped idle worker can hold the pool queue's lock)."""
    jobs = run_jobs([1, 2, 3, 4], _pid, _pool(initializer=_mark_clean_exit, initargs=(str(tmp_path),)))
    pids = {pid for _, pid in zip(range(4), jobs)}
    del jobs
    gc.collect()
    assert {p.name for p in tmp_path.iterdir()} == {f"exit-{pid}" for pid in pids}


_INTERRUPTED = """
import sys, threading
from owmm_logs.jobs import Engine, run_jobs
def stuck(job, tick):
    import os                          # one write: two workers that start at once must not interleave
    os.write(1, f"worker {os.getpid()}\\n".encode())
    threading.Event().wait()           # a job that would never end by itself
def main():
    try:
        for _ in run_jobs([1, 2], stuck, Engine(workers=2)):
            pass
    except KeyboardInterrupt:
        print("interrupted", flush=True)
    sys.stdin.readline()               # stay alive: the workers must be gone before this process is
if __name__ == "__main__":
    main()
"""


@linux_only
def test_an_interrupted_pool_stops_its_busy_workers_at_once(tmp_path: Path) -> None:
    script = tmp_path / "run.py"
    script.write_text(_INTERRUPTED)
    assert_interrupt_stops_busy_workers(script)


# --- Ray -------------------------------------------------------------------------------
_RAY_TASKS = """
WORD = {}
def remember(word):
    WORD["w"] = word
def greet(job, tick):
    import time
    time.sleep(0.2 if job == 0 else 0.0)
    return f"{WORD.get('w')} {job}"
"""

_RAY = """
from owmm_logs.jobs import Engine, ProgressMeter, run_jobs
from ray_tasks import greet, remember            # by reference, as a package's functions go
if __name__ == "__main__":
    events = []
    meter = ProgressMeter(events.append, 4)
    out = list(run_jobs([0, 1, 2, 3], greet, Engine(workers=2, ray="local", initializer=remember,
                                                    initargs=("hi",)), meter=meter))
    print("|".join(out))
    print(events[-1].completed)
"""


def test_a_ray_run_yields_in_the_order_of_the_jobs(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    script = tmp_path / "ray_run.py"
    script.write_text(_RAY)
    (tmp_path / "ray_tasks.py").write_text(_RAY_TASKS)
    # its own process: a Ray driver keeps threads, and this one forks pools
    p = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(tmp_path)])})
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.splitlines()[-2:] == ["hi 0|hi 1|hi 2|hi 3", "4"]
