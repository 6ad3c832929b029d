"""The one job engine of `owmm record`, `owmm replay` and `owmm export-sft`, and how they
report progress.

`run_jobs` runs a sequence of jobs in this process, in a pool of worker processes, or on a
Ray cluster (`Engine`), and yields their results in the order of the jobs, whatever order
they finish in: a caller's output depends on the jobs, never on timing.

* Pool workers are forks of this process where that is safe, else start from a fork server
  (`owmm_logs.parallel.pool_context`); each ignores Ctrl-C (the parent's to handle), dies
  with the run that started it (`owmm_logs.procs.die_with_parent`) and runs the caller's
  initializer once. An interrupted run stops its workers at once; a worker that died is one
  clear error (`owmm_logs.parallel.worker_pool`).
* On Ray (an optional import), the initializer runs once per worker process and run.
* A run stops starting jobs when `cancel` is set (a `threading.Event`, or a callable that
  returns True) or a result says so (`stop_when`); the jobs already running finish and
  their results are yielded.
* Progress goes to a `ProgressMeter` as `ProgressEvent`s: a job's task gets a tick it may
  call as its work advances (from a pool worker the ticks come back through a queue, in
  batches), and whatever a finished job did not tick is counted when it finishes. Library
  code never draws: the command line turns events into a bar (`owmm_cli/progress.py`).

A script that runs a pool needs the usual ``if __name__ == "__main__":`` guard (a fork
server imports the script's main module).
"""

from __future__ import annotations

import os
import signal
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Literal, TypeVar

from owmm_logs.errors import OwmmError
from owmm_logs.parallel import pool_context, ray_session, worker_pool
from owmm_logs.procs import die_with_parent

J = TypeVar("J")
R = TypeVar("R")

Tick = Callable[[int], None]
"""Called by a job's task with the units of work it just finished."""
Task = Callable[[J, Tick], R]
"""What runs one job: ``task(job, tick)``. In a pool or on Ray it must pickle (a
module-level function, or a `functools.partial` of one)."""
Cancel = threading.Event | Callable[[], bool]
"""An explicit stop: an event that is set, or a callable that returns True."""


# --- progress -----------------------------------------------------------------------
ProgressKind = Literal["start", "advance", "done"]


@dataclass(frozen=True)
class ProgressEvent:
    """One change of a task's progress: it started (`total` units, `completed` of them done
    already), advanced to `completed`, or is done. `description` names the task (several
    may run one after the other, as a conversion's phases); `detail` is a caller's word on
    it (e.g. "3 success")."""
    kind: ProgressKind
    total: int
    completed: int
    description: str = ""
    detail: str = ""


ProgressCallback = Callable[[ProgressEvent], None]


class ProgressMeter:
    """Counts one task's units of work and sends each change to `callback` (None: it only
    counts). `start` is idempotent, so that whoever first knows the work has begun (the
    engine, once its workers exist) may call it."""

    def __init__(self, callback: ProgressCallback | None, total: int, *, completed: int = 0,
                 description: str = "", detail: str = "") -> None:
        self.callback = callback
        self.total = total
        self.completed = completed
        self.description = description
        self.detail = detail
        self.started = False

    def _send(self, kind: ProgressKind) -> None:
        if self.callback is not None:
            self.callback(ProgressEvent(kind, self.total, self.completed, self.description, self.detail))

    def start(self) -> None:
        if not self.started:
            self.started = True
            self._send("start")

    def advance(self, n: int = 1, detail: str | None = None) -> None:
        self.start()
        self.completed += n
        if detail is not None:
            self.detail = detail
        self._send("advance")

    def done(self, complete: bool = False) -> None:
        """The task ended (`complete`: count every unit done, as a phase whose total was an
        estimate)."""
        self.start()
        if complete:
            self.completed = max(self.completed, self.total)
        self._send("done")


class _JobMeter:
    """A run's progress per job: `weights[i]` units for job i, of which its ticks count as
    they come and the rest when it finishes (a tick past its weight is not counted)."""

    def __init__(self, meter: ProgressMeter | None, weights: Sequence[int]) -> None:
        self.meter = meter
        self.weights = weights
        self.counted = [0] * len(weights)

    def tick(self, index: int, n: int) -> None:
        n = min(n, self.weights[index] - self.counted[index])
        if n > 0 and self.meter is not None:
            self.counted[index] += n
            self.meter.advance(n)

    def finish(self, index: int, detail: str | None) -> None:
        rest = self.weights[index] - self.counted[index]
        self.counted[index] = self.weights[index]
        if self.meter is not None and (rest > 0 or detail is not None):
            self.meter.advance(max(rest, 0), detail)


# --- where jobs run -----------------------------------------------------------------
class JobError(OwmmError):
    """A worker died, or the Ray cluster cannot be reached."""


@dataclass(frozen=True)
class Engine:
    """Where a run's jobs go: this process (`workers` 1, no `ray`, or a single job), a pool
    of `workers` processes, or the Ray cluster at `ray` ("local" starts one here), at most
    `window` jobs in flight (default: 4 per pool worker; on Ray `workers` when more than 1,
    else the cluster's CPUs). `initializer(*initargs)` runs once in each worker (not in this
    process). `context` is the pool's multiprocessing context (default `pool_context()`);
    `ray_options` go to ``ray.remote``. A dead worker or an unreachable cluster raises
    `error`, whose one line ends with `after` (what is kept, what to do)."""
    workers: int = 1
    ray: str | None = None
    initializer: Callable[..., None] | None = None
    initargs: tuple[Any, ...] = ()
    context: Any = None
    window: int | None = None
    ray_options: Mapping[str, Any] = field(default_factory=dict)
    error: type[OwmmError] = JobError
    after: str = "finished work is kept"

    def in_process(self, jobs: int) -> bool:
        """Whether a run of `jobs` jobs runs in this process (its task need not pickle)."""
        return self.ray is None and (self.workers <= 1 or jobs <= 1)


@dataclass
class _Run:
    """What one run's loop needs besides the jobs."""
    meter: _JobMeter
    stop_when: Callable[[Any], bool]
    detail: Callable[[Any], str | None]
    cancel: Callable[[], bool]
    on_start: Callable[[], None]
    stopping: bool = False

    def started(self) -> None:
        """The workers exist: a caller's threads (a live bar) may start now."""
        self.on_start()
        if self.meter.meter is not None:
            self.meter.meter.start()

    def finished(self, index: int, result: Any) -> None:
        self.meter.finish(index, self.detail(result))
        if self.stop_when(result):
            self.stopping = True

    def should_stop(self) -> bool:
        self.stopping = self.stopping or self.cancel()
        return self.stopping


def _cancel_check(cancel: Cancel | None) -> Callable[[], bool]:
    if cancel is None:
        return lambda: False
    if isinstance(cancel, threading.Event):
        return cancel.is_set
    return cancel


def run_jobs(jobs: Sequence[J], task: Task[J, R], engine: Engine | None = None, *,
             meter: ProgressMeter | None = None, weights: Sequence[int] | None = None,
             detail: Callable[[R], str | None] | None = None, stop_when: Callable[[R], bool] | None = None,
             cancel: Cancel | None = None, on_start: Callable[[], None] | None = None) -> Iterator[R]:
    """Run `task(job, tick)` for every job where `engine` says; yield the results in the
    order of `jobs`. Job i is `weights[i]` units of `meter` (default 1 each); `detail(result)`
    is the detail of the event its end sends (None: unchanged). After a result for which
    `stop_when` is true, or once `cancel` is set, no more jobs start. `on_start` is called
    once the workers exist, before the first result: a caller that starts threads (a live
    progress bar) starts them there, after the pool has forked; `meter` is started then too."""
    engine = engine if engine is not None else Engine()
    run = _Run(_JobMeter(meter, list(weights) if weights is not None else [1] * len(jobs)),
               stop_when if stop_when is not None else (lambda r: False),
               detail if detail is not None else (lambda r: None),
               _cancel_check(cancel), on_start if on_start is not None else (lambda: None))
    if engine.ray is not None:
        return _ray(jobs, task, engine, engine.ray, run)
    if engine.in_process(len(jobs)):
        return _serial(jobs, task, run)
    return _pool(jobs, task, engine, run)


def _serial(jobs: Sequence[J], task: Task[J, R], run: _Run) -> Iterator[R]:
    run.started()
    for i, job in enumerate(jobs):
        if run.should_stop():
            return
        result = task(job, partial(run.meter.tick, i))
        run.finished(i, result)
        yield result


# --- the pool -------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}
"""A pool worker's engine state: the queue its ticks go to."""


def _start_worker(ticks: Any, parent_pid: int, initializer: Callable[..., None] | None,
                  initargs: tuple[Any, ...]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is the parent's to handle
    die_with_parent(parent_pid)                      # a killed run leaves no worker writing
    _WORKER["ticks"] = ticks
    if initializer is not None:
        initializer(*initargs)


class _Batched:
    """A job's ticks sent to the parent in batches (every `every` units or `interval_s`):
    one queue message per fast step would cost the parent — on a small machine, a
    worker's core — more than it shows."""

    def __init__(self, send: Callable[[int], None], every: int = 16, interval_s: float = 0.2) -> None:
        self.send, self.every, self.interval_s, self.n = send, every, interval_s, 0
        self.last = time.monotonic()

    def __call__(self, n: int) -> None:
        self.n += n
        if self.n >= self.every or time.monotonic() - self.last >= self.interval_s:
            self.flush()

    def flush(self) -> None:
        if self.n:
            self.send(self.n)
            self.n = 0
        self.last = time.monotonic()


def _pool_call(task: Task[Any, Any], index: int, job: Any) -> Any:
    ticks = _WORKER["ticks"]
    tick = _Batched(lambda n: ticks.put((index, n)))
    try:
        return task(job, tick)
    finally:
        tick.flush()        # a SimpleQueue writes at once: these ticks arrive before the result


def _drain(ticks: Any, meter: _JobMeter) -> None:
    while not ticks.empty():
        index, n = ticks.get()
        meter.tick(index, n)


def _pool(jobs: Sequence[J], task: Task[J, R], engine: Engine, run: _Run) -> Iterator[R]:
    ctx = engine.context if engine.context is not None else pool_context()
    ticks = ctx.SimpleQueue()
    workers = min(engine.workers, len(jobs))
    window = engine.window if engine.window is not None else 4 * workers
    with worker_pool(workers, ctx, _start_worker, (ticks, os.getpid(), engine.initializer, engine.initargs),
                     engine.error, engine.after) as pool:
        todo = iter(enumerate(jobs))
        flight: deque[tuple[int, Future[R]]] = deque()
        _submit(pool, task, todo, flight, window)      # a fork pool forks its workers here
        run.started()
        seen: set[int] = set()
        while flight:
            # the ticks are read every 50 ms while a job runs
            wait([f for _, f in flight if not f.done()], timeout=0.05, return_when=FIRST_COMPLETED)
            _drain(ticks, run.meter)
            _note_finished(flight, seen, run)
            if run.should_stop():
                for _, f in flight:
                    f.cancel()          # queued ones only: a running job finishes
            while flight and flight[0][1].done():
                i, f = flight.popleft()
                if f.cancelled():
                    continue
                result = f.result()     # a dead worker raises here: `engine.error`
                try:
                    yield result
                except GeneratorExit:
                    if not any(not f.done() for _, f in flight):
                        return          # nothing runs: the pool ends as finished work
                    raise               # closed early: its workers are stopped
            if not run.should_stop():
                _submit(pool, task, todo, flight, window)


def _note_finished(flight: deque[tuple[int, Future[R]]], seen: set[int], run: _Run) -> None:
    """Count the jobs that finished since last time (whatever their place in the order)."""
    for i, f in flight:
        if i not in seen and f.done() and not f.cancelled() and f.exception() is None:
            seen.add(i)
            run.finished(i, f.result())


def _submit(pool: ProcessPoolExecutor, task: Task[J, R], todo: Iterator[tuple[int, J]],
            flight: deque[tuple[int, Future[R]]], window: int) -> None:
    while len(flight) < window:
        nxt = next(todo, None)
        if nxt is None:
            return
        flight.append((nxt[0], pool.submit(_pool_call, task, nxt[0], nxt[1])))


# --- Ray ------------------------------------------------------------------------------
def _ray_call(run_id: str, initializer: Callable[..., None] | None, initargs: tuple[Any, ...],
              task: Task[Any, Any], job: Any) -> Any:
    # A Ray worker process outlives a run (the cluster may serve several in one session):
    # the initializer runs once per run in each process that takes one of its jobs.
    if _WORKER.get("ray_run") != run_id:
        if initializer is not None:
            initializer(*initargs)
        _WORKER["ray_run"] = run_id
    return task(job, lambda n: None)


def _ray(jobs: Sequence[J], task: Task[J, R], engine: Engine, address: str, run: _Run) -> Iterator[R]:
    with ray_session(address, engine.error) as ray:
        run.started()
        remote = ray.remote(**engine.ray_options)(_ray_call) if engine.ray_options else ray.remote(_ray_call)
        # At most `window` in flight, so progress is live and a cancelled run leaves few
        # jobs half done.
        window = engine.window if engine.window is not None else (
            engine.workers if engine.workers > 1 else max(1, int(ray.cluster_resources().get("CPU", 1))))
        run_id = uuid.uuid4().hex
        todo = iter(enumerate(jobs))
        running: dict[Any, int] = {}
        done: dict[int, R] = {}
        order = 0                         # the next job to yield
        started: list[int] = []
        while True:
            while not run.should_stop() and len(running) < window:
                nxt = next(todo, None)
                if nxt is None:
                    break
                started.append(nxt[0])
                running[remote.remote(run_id, engine.initializer, engine.initargs, task, nxt[1])] = nxt[0]
            if not running:
                break
            ready, _ = ray.wait(list(running), num_returns=1, timeout=0.2)
            for ref in ready:
                i = running.pop(ref)
                done[i] = ray.get(ref)
                run.finished(i, done[i])
            while order < len(started) and started[order] in done:
                yield done.pop(started[order])
                order += 1
        while order < len(started):
            yield done.pop(started[order])
            order += 1
