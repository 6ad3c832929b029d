"""Where recording jobs run: in this process, in a pool of worker processes, or on Ray
(the job engine, `owmm_logs/jobs.py`).

A job is one episode, keyed by (split, seed); its log depends only on the job and the
options, never on the worker that runs it or on what ran before it there, so every engine
gives the same bytes. Each worker loads its own model once (from the policy spec) and
reuses it for its jobs; the parent collects the rows the jobs return, in the order of the
jobs. Pool workers are forks of this process where that is safe, else start from a fork
server (`pool_context`), so a script that calls `run_jobs` (or
`record_episodes(..., workers=N)`) needs the usual ``if __name__ == "__main__":`` guard.

    for row in run_jobs(jobs, run_one, policy, workers=2):    # or ray="local" / "HOST:PORT"
        ...
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from functools import partial
from typing import Any, TypeVar

from owmm_logs import jobs as job_engine
from owmm_logs.errors import OwmmError
from owmm_logs.jobs import ProgressMeter, Tick
from owmm_logs.parallel import pool_context as parallel_pool_context
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import Model

J = TypeVar("J")
R = TypeVar("R")
JobFn = Callable[[J, Model], R]


class EngineError(OwmmError):
    """A worker died, or the Ray cluster cannot be reached."""


_WORKER: dict[Any, Any] = {}


def _init_worker(policy: str, options: dict[str, Any]) -> None:
    # The models stay: a Ray worker may serve several runs in turn, each keyed below.
    _WORKER["policy"] = policy
    _WORKER["options"] = options


def _worker_model(policy: str, options: dict[str, Any]) -> Model:
    # Keyed by the options too: a Ray worker may serve several runs in turn.
    key = ("model", policy, tuple(sorted((k, repr(v)) for k, v in options.items())))
    model: Model | None = _WORKER.get(key)
    if model is None:
        model = _WORKER[key] = load_model(policy, **options)
    return model


def _worker_task(fn: JobFn[J, R], job: J, tick: Tick) -> R:
    return fn(job, _worker_model(_WORKER["policy"], _WORKER["options"]))


def _local_task(fn: JobFn[J, R], model: Model, job: J, tick: Tick) -> R:
    return fn(job, model)


def run_jobs(jobs: Sequence[J], fn: JobFn[J, R], policy: str, *, workers: int = 1, ray: str | None = None,
             model: Model | None = None, options: dict[str, Any] | None = None,
             on_start: Callable[[], None] | None = None, meter: ProgressMeter | None = None,
             detail: Callable[[R], str | None] | None = None) -> Iterator[R]:
    """Run `fn(job, model)` for every job; yield the results in the order of `jobs`.
    `model` (serial only) is used instead of loading `policy` with its backend `options`.
    `on_start` is called once the workers exist, before the first result: a caller that
    starts threads (a live progress bar) starts them there, after the pool has forked.
    Each finished job advances `meter` by one, with `detail(result)`."""
    options = dict(options or {})
    how = job_engine.Engine(workers=workers, ray=ray, initializer=_init_worker, initargs=(policy, options),
                            window=None if ray is not None else len(jobs), error=EngineError,
                            after="finished episodes are kept: rerun with --resume")
    if not how.in_process(len(jobs)):
        if ray is None:
            how = replace(how, context=pool_context())
        yield from job_engine.run_jobs(jobs, partial(_worker_task, fn), how, meter=meter, detail=detail,
                                       on_start=on_start)
        return
    own = model is None
    m = model if model is not None else load_model(policy, **options)
    try:
        yield from job_engine.run_jobs(jobs, partial(_local_task, fn, m), how, meter=meter, detail=detail,
                                       on_start=on_start)
    finally:
        if own:
            m.close()


def pool_context() -> Any:
    """The multiprocessing context of the recording workers: a fork of this process when
    that is safe (`fork_is_safe`, and the EGL renderer never loaded here: its threads and
    GL state would be the child's), so that the workers start with the simulator and the
    model code imported; else a fork server (or spawn). The live progress bar starts its
    thread after the fork (see `run_jobs`)."""
    from recorders.pybullet_fetch.sensors import egl_tried

    return parallel_pool_context(can_fork=not egl_tried())
