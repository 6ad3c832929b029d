"""Where recording jobs run: in this process, in a pool of worker processes, or on Ray.

A job is one episode, keyed by (split, seed); its log depends only on the job and the
options, never on the worker that runs it or on what ran before it there, so every engine
gives the same bytes. Each worker loads its own model once (from the policy spec) and
reuses it for its jobs; the parent only collects the rows the jobs return, in completion
order (the caller sorts them). Pool workers are forks of this process where that is safe,
else start from a fork server (`pool_context`), so a script that calls `run_jobs` (or
`record_episodes(..., workers=N)`) needs the usual ``if __name__ == "__main__":`` guard.

    for row in run_jobs(jobs, run_one, policy, workers=2):    # or ray="local" / "HOST:PORT"
        ...
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, wait
from typing import Any, TypeVar

from owmm_logs.errors import OwmmError
from owmm_logs.parallel import pool_context as parallel_pool_context, ray_session, worker_pool
from owmm_logs.procs import die_with_parent
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import Model

J = TypeVar("J")
R = TypeVar("R")
JobFn = Callable[[J, Model], R]


class EngineError(OwmmError):
    """A worker died, or the Ray cluster cannot be reached."""


_WORKER: dict[str, Any] = {}


def _init_worker(policy: str, options: dict[str, Any], parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is the parent's to handle
    die_with_parent(parent_pid)                      # a killed run leaves no worker writing
    _WORKER.clear()
    _WORKER["policy"] = policy
    _WORKER["options"] = options


def _worker_model(policy: str, options: dict[str, Any]) -> Model:
    # Keyed by the options too: a Ray worker may serve several runs in turn.
    key = ("model", policy, tuple(sorted((k, repr(v)) for k, v in options.items())))
    model = _WORKER.get(key)
    if model is None:
        model = _WORKER[key] = load_model(policy, **options)
    return model


def _pool_task(fn: JobFn, job: Any) -> Any:
    return fn(job, _worker_model(_WORKER["policy"], _WORKER["options"]))


def _ray_task(fn: JobFn, job: Any, policy: str, options: dict[str, Any]) -> Any:
    return fn(job, _worker_model(policy, options))


def run_jobs(jobs: Sequence[J], fn: JobFn, policy: str, *, workers: int = 1, ray: str | None = None,
             model: Model | None = None, options: dict[str, Any] | None = None,
             on_start: Callable[[], None] | None = None) -> Iterator[R]:
    """Run `fn(job, model)` for every job; yield each result as it completes. `model`
    (serial only) is used instead of loading `policy` with its backend `options`.
    `on_start` is called once the workers exist, before the first result: a caller that
    starts threads (a live progress bar) starts them there, after the pool has forked."""
    options = dict(options or {})
    started = on_start if on_start is not None else (lambda: None)
    if ray is not None:
        yield from _ray(jobs, fn, policy, options, workers, ray, started)
    elif workers <= 1 or len(jobs) <= 1:
        own = model is None
        m = model if model is not None else load_model(policy, **options)
        started()
        try:
            for job in jobs:
                yield fn(job, m)
        finally:
            if own:
                m.close()
    else:
        yield from _pool(jobs, fn, policy, options, workers, started)


def pool_context() -> Any:
    """The multiprocessing context of the recording workers: a fork of this process when
    that is safe (`fork_is_safe`, and the EGL renderer never loaded here: its threads and
    GL state would be the child's), so that the workers start with the simulator and the
    model code imported; else a fork server (or spawn). The live progress bar starts its
    thread after the fork (see `run_jobs`)."""
    from recorders.pybullet_fetch.sensors import egl_tried

    return parallel_pool_context(can_fork=not egl_tried())


def _pool(jobs: Sequence[J], fn: JobFn, policy: str, options: dict[str, Any], workers: int,
          started: Callable[[], None]) -> Iterator[R]:
    ctx = pool_context()
    with worker_pool(min(workers, len(jobs)), ctx, _init_worker, (policy, options, os.getpid()), EngineError,
                     "finished episodes are kept: rerun with --resume") as pool:
        pending = {pool.submit(_pool_task, fn, job) for job in jobs}    # a fork pool forks its workers here
        started()
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()


def _ray(jobs: Sequence[J], fn: JobFn, policy: str, options: dict[str, Any], workers: int,
         address: str, started: Callable[[], None]) -> Iterator[R]:
    with ray_session(address, EngineError) as ray:
        started()
        task = ray.remote(_ray_task)
        # At most `workers` in flight (default: the cluster's CPUs), so progress is live
        # and a cancelled run leaves few episodes half done.
        limit = workers if workers > 1 else max(1, int(ray.cluster_resources().get("CPU", 1)))
        todo = list(jobs)
        running: list[Any] = []
        while todo or running:
            while todo and len(running) < limit:
                running.append(task.remote(fn, todo.pop(0), policy, options))
            ready, running = ray.wait(running, num_returns=1)
            for ref in ready:
                yield ray.get(ref)
