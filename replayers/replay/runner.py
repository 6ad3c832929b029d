"""Run a replay: find the logs, run every episode, merge, summarise, compare, report.

Execution modes, all running `episode.run_episode` on the same jobs, so that their
results are byte-identical:

* in this process (``workers=1``, no Ray);
* a process pool (``workers=N``): each worker loads the model once and streams its
  own logs; the pool is forked before any thread of ours starts;
* a Ray cluster (``ray_address``; ``"local"`` starts one on this machine): one task
  per episode, at most ``workers`` at a time. Workers read the logs and write the
  run directory at the same paths, so a multi-node cluster needs a shared file system.

Requests in flight stay ≤ ``max_inflight`` (default: one per worker): at most
``min(workers, max_inflight)`` workers run, each with ``max_inflight // workers``
threads asking the model.

Ordering is fixed by the data, never by timing: part files are merged in episode-id
order and step order, so steps.jsonl and summary.json depend only on the logs and the
model's answers.
"""

from __future__ import annotations

import json
import os
import queue as queue_mod
import signal
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import ExitStack, nullcontext
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, ContextManager

from owmm_logs.errors import FolderLockedError, OwmmError
from owmm_logs.files import folder_lock, folder_locked
from owmm_logs.parallel import pool_context, ray_session, worker_pool
from owmm_logs.procs import die_with_parent
from owmm_logs.vlm import Model, load_model, model_box_format
from owmm_logs.vlm.spec import parse_spec
from replayers.replay.breaker import DEFAULT_LIMIT, CircuitBreaker
from replayers.replay.failures import error_problems
from replayers.replay.episode import EpisodeJob, EpisodeOutcome, Progress, run_episode
from replayers.replay.inputs import LogEntry, ReplayInputError, Skipped, discover_logs, probe_logs
from replayers.replay.regress import DEFAULT_BOX_THRESHOLD, compare_runs, load_baseline
from replayers.replay.report import render_junit, render_report
from replayers.replay.rundir import (RUN_SCHEMA, RunDir, episode_key,
                                     write_atomic, write_json)
from replayers.replay.sink import ResultsSink, iter_steps

class ReplayError(OwmmError):
    """The run cannot go on as asked (a run directory in the way, Ray missing, …)."""


@dataclass(frozen=True)
class ReplayOptions:
    """How to run a replay; see `replay`."""
    model: str
    run_dir: Path
    model_options: Mapping[str, Any] = field(default_factory=dict)
    baseline: Path | None = None
    workers: int = 1
    ray_address: str | None = None
    max_inflight: int | None = None
    resume: bool = False
    strict: bool = False
    tolerances: Mapping[str, float] | None = None
    box_threshold: float = DEFAULT_BOX_THRESHOLD
    progress: bool = True
    dataset: Path | None = None      # replay an exported SFT dataset's samples instead of logs
    max_consecutive_errors: int = DEFAULT_LIMIT   # the circuit breaker (0: never stop)
    allow_errors: bool = False       # errored steps do not fail the run (exit 0)


@dataclass(frozen=True)
class ReplayResult:
    run_dir: Path
    summary: dict[str, Any]
    regression: dict[str, Any] | None
    outcomes: list[EpisodeOutcome]
    exit_code: int               # 0; 1: a regression or (strict) drifted input; 2: (strict) a log broke
    problems: list[str]          # one line each, why the exit code is not 0


# --- execution modes --------------------------------------------------------------
# Each takes the jobs, the progress callback and `live`, the progress display to
# enter once its workers exist: forking while the display's thread runs could leave a
# child holding a lock that thread had.
def _serial(jobs: Sequence[EpisodeJob], spec: str, options: Mapping[str, Any], limit: int, progress: Progress,
            live: ContextManager[Any], model: Model | None = None) -> list[EpisodeOutcome]:
    own = model is None
    model = model if model is not None else load_model(spec, **options)
    guarded = CircuitBreaker(model, limit)
    try:
        with live:
            outcomes = []
            for job in jobs:
                outcomes.append(run_episode(job, guarded, progress))
                if guarded.tripped is not None:
                    break
            return outcomes
    finally:
        if own:
            model.close()


_WORKER: dict[str, Any] = {}


def _init_worker(spec: str, options: dict[str, Any], limit: int, progress_queue: Any, parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is the parent's to handle
    die_with_parent(parent_pid)                      # a killed parent leaves no worker writing parts/
    _WORKER["queue"] = progress_queue
    try:
        _WORKER["model"] = CircuitBreaker(load_model(spec, **options), limit)
    except Exception as exc:  # noqa: BLE001 - reported by the first task, not as a broken pool
        _WORKER["error"] = f"a worker cannot load the model: {exc}"


class _Batched:
    """Progress sent to the parent in batches (every `every` steps or `interval_s`):
    one queue message per fast step would cost the parent — on a small machine, a
    worker's core — more than it shows."""

    def __init__(self, q: Any, every: int = 16, interval_s: float = 0.2) -> None:
        self.q, self.every, self.interval_s, self.n = q, every, interval_s, 0
        self.last = time.monotonic()

    def __call__(self, n: int) -> None:
        self.n += n
        if self.n >= self.every or time.monotonic() - self.last >= self.interval_s:
            self.flush()

    def flush(self) -> None:
        if self.n:
            self.q.put(self.n)
            self.n = 0
        self.last = time.monotonic()


def _pool_task(job: EpisodeJob) -> EpisodeOutcome:
    if "error" in _WORKER:
        raise ReplayError(_WORKER["error"])
    tick = _Batched(_WORKER["queue"])
    try:
        return run_episode(job, _WORKER["model"], tick)
    finally:
        tick.flush()


def _drain(q: Any, progress: Progress, timeout: float | None) -> None:
    try:
        progress(q.get(timeout=timeout) if timeout else q.get_nowait())
        while True:
            progress(q.get_nowait())
    except queue_mod.Empty:
        pass


def _stopped(f: Any) -> bool:
    """A finished pool future whose episode the circuit breaker ended."""
    return f.done() and not f.cancelled() and f.exception() is None and f.result().stopped is not None


def _pool(jobs: Sequence[EpisodeJob], spec: str, options: Mapping[str, Any], limit: int, workers: int,
          progress: Progress, live: ContextManager[Any]) -> list[EpisodeOutcome]:
    ctx = pool_context()        # a fork server once this process loaded torch (an `hf` model) or has threads
    q = ctx.Queue()
    with worker_pool(workers, ctx, _init_worker, (spec, dict(options), limit, q, os.getpid()), ReplayError,
                     "finished steps are kept: rerun with --resume") as pool:
        # Longest episodes first: the pool ends on short ones and balances better.
        futures = [pool.submit(_pool_task, job) for job in sorted(jobs, key=lambda j: (-j.steps, j.key))]
        with live:
            while not all(f.done() for f in futures):
                _drain(q, progress, 0.02)
                if any(_stopped(f) for f in futures):    # the model is down: start no more episodes
                    for f in futures:
                        f.cancel()
            _drain(q, progress, None)
            return [f.result() for f in futures if not f.cancelled()]


def _ray_task(job: EpisodeJob, spec: str, options: dict[str, Any], limit: int) -> EpisodeOutcome:
    # A Ray worker process outlives a run (the cluster may serve several in one session):
    # its model, and so its breaker, belongs to one run with one set of options.
    key = (str(job.run_dir), spec, repr(sorted(options.items())), limit)
    held = _WORKER.get("ray")
    if held is None or held[0] != key:
        if held is not None:
            held[1].close()
        _WORKER["ray"] = held = (key, CircuitBreaker(load_model(spec, **options), limit))
    return run_episode(job, held[1])


def _ray(jobs: Sequence[EpisodeJob], spec: str, options: Mapping[str, Any], limit: int, workers: int, address: str,
         progress: Progress, live: ContextManager[Any]) -> list[EpisodeOutcome]:
    with ray_session(address, ReplayError) as ray:
        # A task that only waits on a server reserves no CPU: otherwise Ray runs at most one
        # per core, however many requests the server could take (--workers / --max-inflight
        # bound them instead).
        task = ray.remote(num_cpus=0)(_ray_task) if io_bound(spec) else ray.remote(_ray_task)
        todo = sorted(jobs, key=lambda j: (-j.steps, j.key))
        running: dict[Any, EpisodeJob] = {}
        outcomes: list[EpisodeOutcome] = []
        with live:
            while todo or running:
                while todo and len(running) < workers:
                    job = todo.pop(0)
                    running[task.remote(job, spec, dict(options), limit)] = job
                ready, _ = ray.wait(list(running), num_returns=1)
                for ref in ready:
                    job = running.pop(ref)
                    outcomes.append(ray.get(ref))
                    progress(job.steps)
                    if outcomes[-1].stopped is not None:   # the model is down: start no more episodes
                        todo.clear()
        return outcomes


# --- the run ------------------------------------------------------------------------
def _check_run_dir(run: RunDir, model_id: str, decoding: Mapping[str, Any], resume: bool,
                   box_format: str | None = None) -> None:
    if run.root.exists() and not run.root.is_dir():
        raise ReplayError(f"{run.root}: exists and is not a folder")
    if run.is_empty():
        return
    if not resume:
        raise ReplayError(f"{run.root}: folder is not empty; pass --resume to continue that run "
                          f"or choose a new folder")
    try:
        prior = json.loads(run.run_json.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise ReplayError(f"{run.run_json}: missing or unreadable; {run.root} is not a replay run "
                          f"that --resume can continue") from None
    if prior.get("model") != model_id or prior.get("decoding") != dict(decoding):
        raise ReplayError(f"{run.root}: was run with model {prior.get('model')} "
                          f"{prior.get('decoding')}, not {model_id} {dict(decoding)}; --resume needs the same model")
    if prior.get("box_format") != box_format:
        raise ReplayError(f"{run.root}: was run with box_format {prior.get('box_format') or 'of the input'}, "
                          f"not {box_format or 'of the input'}; --resume needs the same")


def _kinds(spec: str) -> list[str]:
    """The backend kinds a spec runs (a recording cassette's inner model, a modular
    model's planner and grounder)."""
    parsed = parse_spec(spec)
    if parsed.kind == "cassette":
        inner = parsed.options.get("model")
        return _kinds(inner) if inner is not None and parsed.options.get("mode", "replay") != "replay" else ["cassette"]
    if parsed.kind == "modular":
        return _kinds(parsed.options["planner"]) + _kinds(parsed.options["grounder_model"])
    return [parsed.kind]


def io_bound(spec: str) -> bool:
    """Whether a worker of this model mostly waits on a server (and computes nothing heavy)."""
    kinds = _kinds(spec)
    return "openai" in kinds and "hf" not in kinds


def _inner_kind(spec: str) -> str:
    parsed = parse_spec(spec)
    if parsed.kind == "cassette" and parsed.options.get("mode", "replay") != "replay" and "model" in parsed.options:
        return parse_spec(parsed.options["model"]).kind
    return parsed.kind


def _model_options(spec: str, options: Mapping[str, Any], threads: int) -> dict[str, Any]:
    """An OpenAI-compatible client may hold as many connections as its worker's threads."""
    out = dict(options)
    if _inner_kind(spec) == "openai" and "max_inflight" not in out:
        out["max_inflight"] = max(1, threads)
    return out


def _progress_bar(total: int, enabled: bool) -> tuple[ContextManager[Any], Progress]:
    """(the display to enter, the callback that advances it) — rich, on stderr."""
    if not enabled:
        return nullcontext(), lambda n: None
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress as Bar, TextColumn, TimeRemainingColumn
    bar = Bar(TextColumn("replay"), BarColumn(), MofNCompleteColumn(), TextColumn("steps"),
              TimeRemainingColumn(), console=Console(stderr=True), transient=False)
    tid = bar.add_task("replay", total=total)
    return bar, lambda n: bar.advance(tid, n)


def _dataset_entries(dataset: Path) -> list[LogEntry]:
    """The episodes of an exported dataset as replay inputs ("DATASET#episode" names them)."""
    from replayers.sft.dataset import dataset_episodes
    from replayers.sft.layout import DatasetError
    try:
        return [LogEntry(f"{dataset}#{e.episode_id}", e.episode_id, e.split, e.scene, e.samples)
                for e in dataset_episodes(dataset)]
    except DatasetError as exc:
        raise ReplayInputError(str(exc)) from None


def replay(inputs: Sequence[str | Path], options: ReplayOptions) -> ReplayResult:
    """Replay every step of the logs `inputs` name against `options.model`, write the
    run directory and return its summary, regression report and exit code."""
    o = options
    if o.workers < 1:
        raise ReplayError(f"--workers must be ≥ 1, not {o.workers}")
    if o.max_inflight is not None and o.max_inflight < 1:
        raise ReplayError(f"--max-inflight must be ≥ 1, not {o.max_inflight}")
    parse_spec(o.model)                                   # a bad spec fails before any I/O
    run = RunDir(o.run_dir)
    # The run folder is checked before logs are searched and a model is loaded (an hf
    # checkpoint takes a while): a mistyped -o should cost nothing.
    if run.root.exists() and not run.root.is_dir():
        raise ReplayError(f"{run.root}: exists and is not a folder")
    if not o.resume and not run.is_empty():
        raise ReplayError(f"{run.root}: folder is not empty; pass --resume to continue that run "
                          f"or choose a new folder")
    holder = folder_locked(run.root)
    if holder is not None:
        raise FolderLockedError(f"{run.root}: in use by {holder}; wait for it to finish")
    baseline = load_baseline(o.baseline) if o.baseline is not None else None
    if o.dataset is not None:
        if inputs:
            raise ReplayInputError("give episode logs or --dataset, not both")
        entries, skipped = _dataset_entries(o.dataset), []
    else:
        paths = discover_logs([Path(p) for p in inputs], exclude=run.root)
        entries, skipped = probe_logs(paths)
    if o.strict and skipped:
        raise ReplayInputError(f"{skipped[0].log}: {skipped[0].reason} (--strict stops on an unreadable log)")
    if not entries:
        raise ReplayInputError(f"{skipped[0].log}: {skipped[0].reason} (no readable episode log to replay)"
                               if skipped else "no episode log to replay")

    inflight = o.max_inflight if o.max_inflight is not None else o.workers
    workers = max(1, min(o.workers, inflight, len(entries) or 1))
    threads = max(1, inflight // workers)
    model_options = _model_options(o.model, o.model_options, threads)
    model: Model | None = load_model(o.model, **model_options)
    held = ExitStack()
    try:
        assert model is not None
        model_id, decoding = model.model_id, dict(model.decoding)
        box_format = model_box_format(model)         # None: each input's own convention
        _check_run_dir(run, model_id, decoding, o.resume, box_format)
        held.enter_context(folder_lock(run.root))     # one run per folder; forked workers hold it too
        run.root.mkdir(parents=True, exist_ok=True)
        write_json(run.run_json, {"schema": RUN_SCHEMA, "model": model_id, "decoding": decoding,
                                  "spec": o.model, "strict": o.strict, "box_format": box_format,
                                  "inputs": [str(p) for p in inputs] if o.dataset is None
                                  else [f"--dataset {o.dataset}"]})
        root = str(run.root.resolve())
        jobs = [EpisodeJob(log=e.log, key=episode_key(e.episode_id), run_dir=root, steps=e.steps,
                           strict=o.strict, threads=threads,
                           path="" if o.dataset is not None else str(Path(e.log).resolve()),
                           dataset=str(Path(o.dataset).resolve()) if o.dataset is not None else "",
                           episode_id=e.episode_id)
                for e in entries]
        live, tick = _progress_bar(sum(e.steps for e in entries), o.progress)
        execute: Callable[[Progress, ContextManager[Any]], list[EpisodeOutcome]]
        if o.ray_address is None and workers == 1:
            execute = partial(_serial, jobs, o.model, model_options, o.max_consecutive_errors, model=model)
        else:                                   # the workers load their own copies
            model.close()
            model = None
            limit = o.max_consecutive_errors
            execute = (partial(_ray, jobs, o.model, model_options, limit, workers, o.ray_address or "local")
                       if o.ray_address is not None else partial(_pool, jobs, o.model, model_options, limit, workers))
        outcomes = execute(tick, live)
        return _finish(run, entries, skipped, outcomes, model_id, decoding, baseline, o)
    finally:
        if model is not None:
            model.close()
        held.close()


def _finish(run: RunDir, entries: Sequence[LogEntry], skipped: list[Skipped], outcomes: list[EpisodeOutcome],
            model_id: str, decoding: dict[str, Any], baseline: Any, o: ReplayOptions) -> ReplayResult:
    failures = sorted((Skipped(x.log, x.failure) for x in outcomes if x.failure), key=lambda s: s.log)
    with ResultsSink(run) as sink:                      # steps streamed, summary aggregated online
        for e in entries:                               # sorted by episode id
            sink.add_episode(episode_key(e.episode_id))
    all_skipped = [s.to_json() for s in [*skipped, *failures]]
    summary = sink.summary.result(model_id=model_id, decoding=decoding, logs=len(entries) + len(skipped),
                                  episodes=[e.episode_id for e in entries], skipped=all_skipped)
    summary.update(sink.answers.to_json(outcomes))
    write_json(run.summary, summary)
    regression = None
    if baseline is not None:
        regression = compare_runs(summary, iter_steps(run.steps), baseline, o.tolerances, o.box_threshold)
        write_json(run.regression, regression)
    write_atomic(run.report, render_report(summary, regression,
                                           baseline.summary if baseline is not None else None).encode("utf-8"))
    write_atomic(run.junit, render_junit(summary, regression))
    problems = []
    if regression is not None and regression["regression"]:
        bad = [m["metric"] for m in regression["metrics"] if m["status"] == "regressed"]
        problems.append(f"regression against {regression['baseline']['run']}: "
                        + ", ".join(bad + ([f"{regression['steps']['regressed']} step(s)"]
                                           if regression["steps"]["regressed"] else [])))
    if o.strict and summary["counts"]["drifted"]:
        problems.append(f"--strict: {summary['counts']['drifted']} step(s) with drifted input were not replayed")
    if o.strict and failures:
        problems.append(f"--strict: {failures[0].log}: {failures[0].reason}")
    problems += error_problems(summary, sink.summary.first_error, sum(e.steps for e in entries), o.allow_errors)
    code = 2 if o.strict and failures else 1 if problems else 0
    return ReplayResult(run.root, summary, regression, outcomes, code, problems)
