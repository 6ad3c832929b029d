"""The pieces of the job engine (`owmm_logs/jobs.py`) that start and stop its workers.

* `fork_is_safe`, `pool_context`: whether workers may be forks of this process, and the
  multiprocessing context a pool starts them with (else a fork server).
* `worker_pool`: a process pool whose workers report their ids as they start (`WorkerPids`),
  so an interrupted run stops them at once (``ProcessPoolExecutor`` offers no public way
  to stop busy workers before Python 3.14; `shutdown` waits for their tasks), and whose
  death is one clear error.
* `ray_session`: joins a Ray cluster (``"local"`` starts one on this machine) for the
  length of a run, and shuts down only what it started.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

from owmm_logs.errors import OwmmError

FORK_UNSAFE_MODULES = ("torch", "tensorflow", "jax", "ray")
"""Libraries whose thread pools, device contexts or connections a forked child inherits
but cannot use (CUDA refuses a forked child; an OpenMP pool hangs in one; a Ray driver's
listener threads are gone): a process that loaded one starts workers another way."""


def fork_is_safe() -> bool:
    """Whether a pool's workers may be forks of this process: Linux, no Python thread but
    this one (a thread of ours would leave the child holding locks of a thread it does not
    have), and none of `FORK_UNSAFE_MODULES` loaded. The idle pools numpy, OpenCV and Arrow
    start at import are fork-aware, as every fork-started pool on Linux relies on."""
    return (sys.platform.startswith("linux") and threading.active_count() == 1
            and not any(name in sys.modules for name in FORK_UNSAFE_MODULES))


def pool_context(can_fork: bool = True) -> Any:
    """The multiprocessing context of a worker pool: a fork of this process where that is
    safe (`fork_is_safe`, and `can_fork`: the caller's own reasons, e.g. a renderer's
    threads), so that workers start with this process's imports; else a fork server (or
    spawn, where there is none)."""
    import multiprocessing as mp

    methods = mp.get_all_start_methods()
    if can_fork and "fork" in methods and fork_is_safe():
        return mp.get_context("fork")
    return mp.get_context("forkserver" if "forkserver" in methods else "spawn")


class WorkerPids:
    """The ids of a pool's live workers. Create it with the pool's multiprocessing context,
    pass it in the pool's ``initargs``, call `register` in the initializer and `terminate`
    in the parent when the run is interrupted."""

    def __init__(self, ctx: Any) -> None:
        self._queue = ctx.SimpleQueue()
        self._seen: list[int] = []

    def register(self) -> None:
        """In a worker: report this process."""
        self._queue.put(os.getpid())

    def pids(self) -> list[int]:
        """In the parent: every worker that has reported so far."""
        while not self._queue.empty():
            self._seen.append(int(self._queue.get()))
        return list(self._seen)

    def terminate(self) -> None:
        """In the parent: stop every reported worker now (SIGTERM; one that is gone already
        is skipped). Call it while the pool is still open, so no id has been reused."""
        for pid in self.pids():
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass


def _start_worker(pids: WorkerPids, initializer: Callable[..., None], initargs: tuple[Any, ...]) -> None:
    pids.register()
    initializer(*initargs)


def _stop_workers(pids: WorkerPids, before: set[int]) -> None:
    """Stop every worker of a pool now: those that reported (`pids`), and any child process
    started since the pool was made (`before`: the children alive then) that has not
    reported yet. A worker stopped while idle may take the call queue's lock with it, and a
    late one left running would wait on that lock forever (and `shutdown` on it). Python
    offers no public way to list a pool's processes before 3.14's ``terminate_workers``;
    `multiprocessing.active_children` lists this process's children."""
    pids.terminate()
    for process in multiprocessing.active_children():
        if process.pid not in before and process.is_alive():
            process.terminate()


@contextmanager
def worker_pool(workers: int, ctx: Any, initializer: Callable[..., None], initargs: tuple[Any, ...],
                error: type[OwmmError], after: str) -> Iterator[ProcessPoolExecutor]:
    """A pool of `workers` processes of context `ctx`, each started with
    `initializer(*initargs)`. Leaving it waits for the workers; an interruption (or any
    other exception) stops them first; a worker that died is `error`, whose one line
    ends with `after` (what is kept, what to do)."""
    pids = WorkerPids(ctx)
    before = {p.pid for p in multiprocessing.active_children() if p.pid is not None}
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_start_worker,
                               initargs=(pids, initializer, initargs))
    try:
        yield pool
    except BrokenProcessPool:
        raise error(f"a worker process died (killed, or out of memory?); {after}") from None
    except BaseException:
        _stop_workers(pids, before)   # interrupted: stop the workers now, not after their tasks
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def ray_session(address: str, error: type[OwmmError]) -> Iterator[Any]:
    """The `ray` module, connected to the cluster at `address` ("local" or "": a new
    one-machine cluster) unless this process is connected already; on leaving, shut down
    what was started here. Raises `error` with one line when Ray is not installed or the
    cluster cannot be reached."""
    try:
        import ray
    except ImportError:
        raise error("--ray needs the optional extra: pip install 'owmm-logs[ray]'") from None
    started = False
    if not ray.is_initialized():
        try:
            # "local" is Ray's own word for a new one-machine cluster; address=None would
            # join any cluster `ray start` left on this machine (a stale one hangs the run)
            ray.init(address="local" if address in ("", "local") else address, include_dashboard=False,
                     log_to_driver=False, logging_level=logging.ERROR)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise error(f"--ray {address}: cannot connect ({' '.join(str(exc).split())[:200]})") from None
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
