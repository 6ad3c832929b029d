"""Run a replay: find the logs, run every episode, merge, summarise, compare, report.

Execution modes (the job engine, `owmm_logs/jobs.py`), all running `episode.run_episode`
on the same jobs, so that their results are byte-identical:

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
from collections.abc import Callable, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from owmm_logs.errors import FolderLockedError, OwmmError
from owmm_logs.files import folder_lock, folder_locked
from owmm_logs.jobs import Engine, ProgressCallback, ProgressMeter, Tick, run_jobs
from owmm_logs.vlm import Model, load_model, model_box_format
from owmm_logs.vlm.spec import parse_spec
from replayers.replay.breaker import DEFAULT_LIMIT, CircuitBreaker
from replayers.replay.episode import EpisodeJob, EpisodeOutcome, run_episode
from replayers.replay.failures import error_problems
from replayers.replay.inputs import (
    LogEntry,
    ReplayInputError,
    Skipped,
    discover_logs,
    probe_logs,
)
from replayers.replay.regress import (
    DEFAULT_BOX_THRESHOLD,
    Baseline,
    compare_runs,
    load_baseline,
)
from replayers.replay.report import render_junit, render_report
from replayers.replay.rundir import (
    RUN_SCHEMA,
    RunDir,
    episode_key,
    write_atomic,
    write_json,
)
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
    progress: bool = True            # report progress to `replay`'s callback (False: never)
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


# --- execution (the job engine, `owmm_logs/jobs.py`) --------------------------------
_WORKER: dict[str, Any] = {}


def _init_worker(spec: str, options: dict[str, Any], limit: int) -> None:
    # A Ray worker process outlives a run (the cluster may serve several in one session):
    # its model, and so its breaker, belongs to one run with one set of options.
    held = _WORKER.pop("model", None)
    if held is not None:
        held.close()
    _WORKER.pop("error", None)
    try:
        _WORKER["model"] = CircuitBreaker(load_model(spec, **options), limit)
    except Exception as exc:  # noqa: BLE001 - reported by the first task, not as a broken pool
        _WORKER["error"] = f"a worker cannot load the model: {exc}"


def _worker_task(job: EpisodeJob, tick: Tick) -> EpisodeOutcome:
    if "error" in _WORKER:
        raise ReplayError(_WORKER["error"])
    return run_episode(job, _WORKER["model"], tick)


def _local_task(model: CircuitBreaker, job: EpisodeJob, tick: Tick) -> EpisodeOutcome:
    return run_episode(job, model, tick)


def _stopped(outcome: EpisodeOutcome) -> bool:
    """The circuit breaker ended this episode: the model is down, start no more."""
    return outcome.stopped is not None


def _execute(jobs: Sequence[EpisodeJob], spec: str, options: Mapping[str, Any], limit: int, workers: int,
             ray_address: str | None, model: Model | None, meter: ProgressMeter) -> list[EpisodeOutcome]:
    """Every episode's outcome: in this process with `model`, or in `workers` pool
    workers or Ray tasks that load their own (longest episodes first: the run ends on
    short ones and balances better). `meter` counts steps, as the episodes ask them."""
    engine = Engine(workers=workers, ray=None if ray_address is None else ray_address or "local",
                    initializer=_init_worker, initargs=(spec, dict(options), limit),
                    window=workers if ray_address is not None else None,
                    # A task that only waits on a server reserves no CPU: otherwise Ray runs at
                    # most one per core, however many requests the server could take
                    # (--workers / --max-inflight bound them instead).
                    ray_options={"num_cpus": 0} if io_bound(spec) else {},
                    error=ReplayError, after="finished steps are kept: rerun with --resume")
    if engine.in_process(len(jobs)):
        assert model is not None
        task: Callable[[EpisodeJob, Tick], EpisodeOutcome] = partial(_local_task, CircuitBreaker(model, limit))
    else:
        jobs = sorted(jobs, key=lambda j: (-j.steps, j.key))
        task = _worker_task
    return list(run_jobs(jobs, task, engine, meter=meter, weights=[j.steps for j in jobs], stop_when=_stopped))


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


def _dataset_entries(dataset: Path) -> list[LogEntry]:
    """The episodes of an exported dataset as replay inputs ("DATASET#episode" names them)."""
    from replayers.sft.dataset import dataset_episodes
    from replayers.sft.dataset_files import DatasetError
    try:
        return [LogEntry(f"{dataset}#{e.episode_id}", e.episode_id, e.split, e.scene, e.samples)
                for e in dataset_episodes(dataset)]
    except DatasetError as exc:
        raise ReplayInputError(str(exc)) from None


def replay(inputs: Sequence[str | Path], options: ReplayOptions,
           progress: ProgressCallback | None = None) -> ReplayResult:
    """Replay every step of the logs `inputs` name against `options.model`, write the
    run directory and return its summary, regression report and exit code. `progress`
    gets the run's progress in steps (unless `options.progress` is False)."""
    o = options
    _check_options(o)
    run = RunDir(o.run_dir)
    _check_run_folder(run, o.resume)
    baseline = load_baseline(o.baseline) if o.baseline is not None else None
    entries, skipped = _replay_inputs(inputs, o, run)
    workers, threads = _concurrency(o, len(entries))
    model_options = _model_options(o.model, o.model_options, threads)
    model: Model | None = load_model(o.model, **model_options)
    held = ExitStack()
    try:
        assert model is not None
        model_id, decoding = model.model_id, dict(model.decoding)
        box_format = model_box_format(model)         # None: each input's own convention
        _open_run(run, model_id, decoding, box_format, o.resume, held)
        write_json(run.run_json, _run_record(model_id, decoding, box_format, inputs, o))
        jobs = _episode_jobs(entries, run, threads, o)
        meter = ProgressMeter(progress if o.progress else None, sum(e.steps for e in entries),
                              description="replay")
        if workers > 1 or o.ray_address is not None:     # the workers load their own copies
            model.close()
            model = None
        outcomes = _execute(jobs, o.model, model_options, o.max_consecutive_errors, workers, o.ray_address,
                            model, meter)
        meter.done()
        return _finish(run, entries, skipped, outcomes, model_id, decoding, baseline, o)
    finally:
        if model is not None:
            model.close()
        held.close()


def _check_options(o: ReplayOptions) -> None:
    """Raise for a worker count, in-flight bound or model spec the run cannot use (before any I/O)."""
    if o.workers < 1:
        raise ReplayError(f"--workers must be ≥ 1, not {o.workers}")
    if o.max_inflight is not None and o.max_inflight < 1:
        raise ReplayError(f"--max-inflight must be ≥ 1, not {o.max_inflight}")
    parse_spec(o.model)                                   # a bad spec fails before any I/O


def _check_run_folder(run: RunDir, resume: bool) -> None:
    """Raise when the run folder is a file, in use (without `resume`) or locked by another run."""
    # The run folder is checked before logs are searched and a model is loaded (an hf
    # checkpoint takes a while): a mistyped -o should cost nothing.
    if run.root.exists() and not run.root.is_dir():
        raise ReplayError(f"{run.root}: exists and is not a folder")
    if not resume and not run.is_empty():
        raise ReplayError(f"{run.root}: folder is not empty; pass --resume to continue that run "
                          f"or choose a new folder")
    holder = folder_locked(run.root)
    if holder is not None:
        raise FolderLockedError(f"{run.root}: in use by {holder}; wait for it to finish")


def _replay_inputs(inputs: Sequence[str | Path], o: ReplayOptions, run: RunDir) -> tuple[list[LogEntry], list[Skipped]]:
    """The episodes to replay (of the logs `inputs` name, or of `o.dataset`) and the logs set aside."""
    if o.dataset is not None:
        if inputs:
            raise ReplayInputError("give episode logs or --dataset, not both")
        entries, skipped = _dataset_entries(o.dataset), list[Skipped]()
    else:
        paths = discover_logs([Path(p) for p in inputs], exclude=run.root)
        entries, skipped = probe_logs(paths)
    if o.strict and skipped:
        raise ReplayInputError(f"{skipped[0].log}: {skipped[0].reason} (--strict stops on an unreadable log)")
    if not entries:
        raise ReplayInputError(f"{skipped[0].log}: {skipped[0].reason} (no readable episode log to replay)"
                               if skipped else "no episode log to replay")
    return entries, skipped


def _concurrency(o: ReplayOptions, episodes: int) -> tuple[int, int]:
    """(workers, threads per worker): at most `o.max_inflight` requests in flight over `episodes`."""
    inflight = o.max_inflight if o.max_inflight is not None else o.workers
    workers = max(1, min(o.workers, inflight, episodes or 1))
    return workers, max(1, inflight // workers)


def _run_record(model_id: str, decoding: dict[str, Any], box_format: str | None,
                inputs: Sequence[str | Path], o: ReplayOptions) -> dict[str, Any]:
    """run.json: the model and options a --resume of this run must match, and its inputs."""
    return {"schema": RUN_SCHEMA, "model": model_id, "decoding": decoding,
            "spec": o.model, "strict": o.strict, "box_format": box_format,
            "inputs": [str(p) for p in inputs] if o.dataset is None
            else [f"--dataset {o.dataset}"]}


def _open_run(run: RunDir, model_id: str, decoding: dict[str, Any], box_format: str | None, resume: bool,
              held: ExitStack) -> None:
    """Check the run folder against this model, lock it (until `held` closes) and create it."""
    _check_run_dir(run, model_id, decoding, resume, box_format)
    held.enter_context(folder_lock(run.root))     # one run per folder; forked workers hold it too
    run.root.mkdir(parents=True, exist_ok=True)


def _episode_jobs(entries: Sequence[LogEntry], run: RunDir, threads: int, o: ReplayOptions) -> list[EpisodeJob]:
    """One job per episode, naming its log (or dataset) and the run folder by absolute path."""
    root = str(run.root.resolve())
    return [EpisodeJob(log=e.log, key=episode_key(e.episode_id), run_dir=root, steps=e.steps,
                       strict=o.strict, threads=threads,
                       path="" if o.dataset is not None else str(Path(e.log).resolve()),
                       dataset=str(Path(o.dataset).resolve()) if o.dataset is not None else "",
                       episode_id=e.episode_id)
            for e in entries]


def _finish(run: RunDir, entries: Sequence[LogEntry], skipped: list[Skipped], outcomes: list[EpisodeOutcome],
            model_id: str, decoding: dict[str, Any], baseline: Baseline | None, o: ReplayOptions) -> ReplayResult:
    """Merge the episodes' parts, write summary, regression, report and JUnit; judge the run."""
    failures = _failures(outcomes)
    with ResultsSink(run) as sink:                      # steps streamed, summary aggregated online
        for e in entries:                               # sorted by episode id
            sink.add_episode(episode_key(e.episode_id))
    summary = _summary(sink, entries, [*skipped, *failures], len(entries) + len(skipped), model_id, decoding,
                       outcomes)
    write_json(run.summary, summary)
    regression = _compare(run, summary, baseline, o)
    _write_reports(run, summary, regression, baseline)
    problems = _problems(summary, regression, failures, o.strict)
    problems += error_problems(summary, sink.summary.first_error, sum(e.steps for e in entries), o.allow_errors)
    return ReplayResult(run.root, summary, regression, outcomes, _exit_code(o.strict, failures, problems), problems)


def _failures(outcomes: Sequence[EpisodeOutcome]) -> list[Skipped]:
    """The episodes whose log broke during the run, by log path."""
    return sorted((Skipped(x.log, x.failure) for x in outcomes if x.failure), key=lambda s: s.log)


def _summary(sink: ResultsSink, entries: Sequence[LogEntry], skipped: Sequence[Skipped], logs: int, model_id: str,
             decoding: dict[str, Any], outcomes: Sequence[EpisodeOutcome]) -> dict[str, Any]:
    """summary.json: the sink's aggregate over the run's episodes, with the answers' facts."""
    summary = sink.summary.result(model_id=model_id, decoding=decoding, logs=logs,
                                  episodes=[e.episode_id for e in entries], skipped=[s.to_json() for s in skipped])
    summary.update(sink.answers.to_json(outcomes))
    return summary


def _compare(run: RunDir, summary: dict[str, Any], baseline: Baseline | None,
             o: ReplayOptions) -> dict[str, Any] | None:
    """The regression report against `baseline`, written to regression.json (None: no baseline)."""
    if baseline is None:
        return None
    regression = compare_runs(summary, iter_steps(run.steps), baseline, o.tolerances, o.box_threshold)
    write_json(run.regression, regression)
    return regression


def _write_reports(run: RunDir, summary: dict[str, Any], regression: dict[str, Any] | None,
                   baseline: Baseline | None) -> None:
    """Write the Markdown report, then the JUnit XML."""
    write_atomic(run.report, render_report(summary, regression,
                                           baseline.summary if baseline is not None else None).encode("utf-8"))
    write_atomic(run.junit, render_junit(summary, regression))


def _problems(summary: Mapping[str, Any], regression: Mapping[str, Any] | None, failures: Sequence[Skipped],
              strict: bool) -> list[str]:
    """One line per reason, other than errored steps, the run's exit code is not 0."""
    problems = []
    regressed = _regression_problem(regression)
    if regressed is not None:
        problems.append(regressed)
    if strict and summary["counts"]["drifted"]:
        problems.append(f"--strict: {summary['counts']['drifted']} step(s) with drifted input were not replayed")
    if strict and failures:
        problems.append(f"--strict: {failures[0].log}: {failures[0].reason}")
    return problems


def _regression_problem(regression: Mapping[str, Any] | None) -> str | None:
    """The line naming what regressed against the baseline (None: nothing did, or no baseline)."""
    if regression is None or not regression["regression"]:
        return None
    bad = [m["metric"] for m in regression["metrics"] if m["status"] == "regressed"]
    return (f"regression against {regression['baseline']['run']}: "
            + ", ".join(bad + ([f"{regression['steps']['regressed']} step(s)"]
                               if regression["steps"]["regressed"] else [])))


def _exit_code(strict: bool, failures: Sequence[Skipped], problems: Sequence[str]) -> int:
    """2: (strict) a log broke; 1: any other problem; 0: none."""
    return 2 if strict and failures else 1 if problems else 0
