"""`owmm record`: run a policy over seeded simulated episodes, log each, tabulate the metrics.

Episodes are independent jobs keyed by (split, seed): each writes its own log through the
crash-safe writer (NAME.mcap.XXXX.partial, renamed when complete) and is checked where it
was recorded; the parent only merges the rows into the episodic table, in seed order. The
engine (this process, `workers` processes, or Ray) changes the wall time, never a byte of a
log or of the table. `resume` keeps every log that is complete and valid for this spec
(it passes `owmm check`, has its result, and was recorded by the same model, loaded with
the same backend options, with the same camera, hop, scene variety, renderer when one is
named, and a step limit that gives the same episode) and redoes the others.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from owmm_logs.check import check_log
from owmm_logs.digest import dumps
from owmm_logs.errors import LogError
from owmm_logs.files import (
    PARTIAL_SUFFIX,
    atomic_output,
    folder_lock,
    refuse_output,
    write_atomic,
)
from owmm_logs.jobs import ProgressCallback, ProgressMeter
from owmm_logs.metrics import (
    EPISODE_FACT_KEYS,
    EPISODIC_LABELS,
    EPISODIC_ORDER,
    EPISODIC_TOLERANCES,
    episodic_cell,
    episodic_rates,
)
from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm import answering_options, recorded_model_options
from owmm_logs.vlm.base import Model

from .engines import run_jobs
from .hops import MAX_HOP_M
from .pybullet_fetch.agent_loop import episode_id, record_episode
from .pybullet_fetch.scenes import DEFAULT_VARIETY, Variety
from .pybullet_fetch.sensors import renderer_choice

EPISODIC_JSON = "episodic.json"


@dataclass(frozen=True)
class RecordSpec:
    policy: str
    split: str
    scene_seed: int
    episodes: int
    max_steps: int = 30
    width: int = 512
    height: int = 512
    hfov: float = 90.0
    max_hop_m: float = MAX_HOP_M
    variety: Variety = DEFAULT_VARIETY
    renderer: str = "auto"
    model_options: dict[str, Any] = field(default_factory=dict)   # backend options of the policy's model
    arm_workspace: bool = False     # the model sees the arm's reachable points (the authors' second variant)
    rgb_format: str = "png"         # camera frames stored as png (lossless) or jpeg

    @property
    def seeds(self) -> range:
        return range(self.scene_seed, self.scene_seed + self.episodes)


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to record: everything its log depends on, and where it goes."""
    split: str
    seed: int
    path: Path
    max_steps: int
    width: int
    height: int
    hfov: float
    max_hop_m: float
    variety: Variety
    renderer: str
    overwrite: bool
    model_options: dict[str, Any] = field(default_factory=dict)
    """The backend options of the model, as the log records them (`recorded_model_options`)."""
    kept: tuple[dict[str, Any], str] | None = None
    """Under resume: the row of the complete log already at `path`, and the model id that
    recorded it. The job keeps it when that is the id of its own model (known only where
    the model is loaded), and redoes the episode otherwise."""
    arm_workspace: bool = False
    """The model sees the arm's reachable points drawn on its view (`record_episode`)."""
    rgb_format: str = "png"
    """How camera frames are stored (`owmm_logs.images.RGB_FORMATS`)."""


def _row(eid: str, path: Path, outcome: str, reason: str, steps: int, metrics: dict[str, Any]) -> dict[str, Any]:
    violations = [str(v) for v in check_log(path)]
    return {"episode_id": eid, "file": path.name, "outcome": outcome, "reason": reason, "steps": steps,
            "check": violations or "ok", "facts": {k: metrics[k] for k in EPISODE_FACT_KEYS}}


def record_job(job: EpisodeJob, model: Model) -> tuple[dict[str, Any], str]:
    """Record and check one episode; its episodic row and the model's id."""
    if job.kept is not None and job.kept[1] == model.model_id:
        return job.kept
    with atomic_output(job.path, overwrite=job.overwrite, keep_on_error=True) as tmp:
        r = record_episode(job.split, job.seed, model, tmp, max_steps=job.max_steps, width=job.width,
                           height=job.height, hfov=job.hfov, max_hop_m=job.max_hop_m, variety=job.variety,
                           renderer=job.renderer, model_options=job.model_options, arm_workspace=job.arm_workspace,
                           rgb_format=job.rgb_format)
    return _row(r.episode_id, job.path, r.outcome, r.reason, r.steps, r.metrics), model.model_id


def _same_spec(extra: dict[str, Any], job: EpisodeJob) -> bool:
    cam = extra.get("camera") or {}
    renderer = renderer_choice(job.renderer)
    return (cam.get("width") == job.width and cam.get("height") == job.height
            and abs(float(cam.get("hfov_deg", -1)) - job.hfov) < 1e-6
            and extra.get("max_hop_m") == job.max_hop_m
            and bool(extra.get("arm_workspace", False)) == job.arm_workspace
            and extra.get("rgb_format", "png") == job.rgb_format
            and extra.get("variety", DEFAULT_VARIETY.to_json()) == job.variety.to_json()
            and (renderer == "auto" or extra.get("renderer") == renderer)
            # a log without the field was recorded without options; timeouts, retries and
            # concurrency may change between runs (a rerun after timeouts keeps its logs)
            and answering_options(extra.get("model_options") or {}) == answering_options(job.model_options))


def _same_length(outcome: Any, steps: int, max_steps: int) -> bool:
    """Whether an episode that ended so would end the same under `max_steps`: the step
    limit only cuts an episode short (a log does not hold it otherwise), so one that ended
    by itself within the limit is the same, and one cut by a limit only under that limit."""
    return steps == max_steps if outcome == "step_limit" else steps <= max_steps


def finished_row(job: EpisodeJob) -> tuple[dict[str, Any], str] | None:
    """The row of `job`'s log and the model id that recorded it, when the log is complete
    and valid for this job (it passes the check, has its result, matches the spec, the
    model options and the step limit), else None: the episode must be redone. Whether its model is the job's is
    for `record_job` to see."""
    if not job.path.is_file():
        return None
    try:
        with EpisodeReader(job.path) as reader:
            info, result, steps = reader.episode, reader.result, len(reader)
        if result is None or info.split != job.split or info.seed != job.seed or not _same_spec(info.extra, job):
            return None
        if not _same_length(result.get("outcome"), steps, job.max_steps):
            return None
        if check_log(job.path):
            return None
        metrics = result.get("metrics")
        if not isinstance(metrics, dict) or any(k not in metrics for k in EPISODE_FACT_KEYS):
            return None
        row = {"episode_id": info.episode_id, "file": job.path.name, "outcome": result.get("outcome"),
               "reason": result.get("reason", ""), "steps": steps, "check": "ok",
               "facts": {k: metrics[k] for k in EPISODE_FACT_KEYS}}
        return row, str(info.extra.get("policy", ""))
    except LogError:
        return None


def _stale_partials(path: Path) -> list[Path]:
    return sorted(path.parent.glob(f"{path.name}.*{PARTIAL_SUFFIX}"))


def record_episodes(spec: RecordSpec, out_dir: Path, model: Model | None = None,
                    progress: ProgressCallback | None = None, overwrite: bool = False, *, workers: int = 1,
                    ray: str | None = None, resume: bool = False) -> dict[str, Any]:
    """Record `spec.episodes` episodes (scene seeds scene_seed, scene_seed + 1, …) into
    `out_dir`, check every file, and write the episodic table to out_dir/episodic.json.

    The folder is locked for the run (a second run on it fails at once, naming the
    holder). An existing log is never replaced without `overwrite` (or, under `resume`,
    unless it is incomplete or invalid); each log is written as NAME.mcap.XXXX.partial and
    renamed when complete, so a killed run leaves the finished logs untouched and its
    episodes in progress under .partial names (`owmm recover`, or `resume`, which redoes
    them: the same job gives the same bytes). `workers` > 1 records in that many
    processes, `ray` (an address, or "local") on a Ray cluster; `model` is for serial
    runs only. `progress` gets the run's progress in episodes (its detail: "N success");
    a bool (as older callers pass) reports none."""
    if model is not None and (workers > 1 or ray is not None):
        raise ValueError("a model object runs in this process only: pass workers=1 and no ray")
    with folder_lock(out_dir):
        return _record_locked(spec, out_dir, model, progress, overwrite, workers, ray, resume)


def plan_jobs(spec: RecordSpec, out_dir: Path, overwrite: bool, resume: bool, model: Model | None = None
              ) -> tuple[list[EpisodeJob], list[tuple[dict[str, Any], str]]]:
    """The episodes still to record (under `resume`, some with a log to keep if their model
    recorded it), and the rows of those kept from an earlier run (by `model`, when given)."""
    todo: list[EpisodeJob] = []
    kept: list[tuple[dict[str, Any], str]] = []
    options = recorded_model_options(spec.policy, spec.model_options)
    for seed in spec.seeds:
        path = out_dir / f"{episode_id(spec.split, seed)}.mcap"
        job = EpisodeJob(spec.split, seed, path, spec.max_steps, spec.width, spec.height, spec.hfov,
                         spec.max_hop_m, spec.variety, spec.renderer, overwrite, options,
                         arm_workspace=spec.arm_workspace, rgb_format=spec.rgb_format)
        if resume:
            # What a killed run left of this episode (the folder is locked: no writer is
            # live) is either the complete log already or reproduced exactly by the job.
            for stale in _stale_partials(path):
                stale.unlink(missing_ok=True)
            done = None if overwrite else finished_row(job)
            if done is not None and model is not None and done[1] == model.model_id:
                kept.append(done)
                continue
            # The model that will run is known only where it is loaded: the job itself keeps
            # the log when that model recorded it.
            job = replace(job, overwrite=True, kept=done)
        else:
            refuse_output(path, overwrite=overwrite, what="log")
        todo.append(job)
    return todo, kept


def _record_locked(spec: RecordSpec, out_dir: Path, model: Model | None, progress: ProgressCallback | None,
                   overwrite: bool, workers: int, ray: str | None, resume: bool) -> dict[str, Any]:
    todo, kept = plan_jobs(spec, out_dir, overwrite, resume, model)
    rows = [r for r, _ in kept]
    policies = [p for _, p in kept]
    successes = sum(r["outcome"] == "success" for r in rows)
    meter = ProgressMeter(progress if callable(progress) else None, spec.episodes, completed=len(rows),
                          description=spec.split, detail=f"{successes} success")

    def detail(done: tuple[dict[str, Any], str]) -> str:
        nonlocal successes
        successes += done[0]["outcome"] == "success"
        return f"{successes} success"

    # the meter starts (and a live bar its thread) once the workers are forked (see run_jobs)
    for row, model_id in run_jobs(todo, record_job, spec.policy, workers=workers, ray=ray, model=model,
                                  options=spec.model_options, meter=meter, detail=detail):
        rows.append(row)
        policies.append(model_id)
    meter.done()
    policy = model.model_id if model is not None else (policies[0] if policies else spec.policy)
    return write_episodic(out_dir, spec, rows, policy)


def write_episodic(folder: Path, spec: RecordSpec, rows: list[dict[str, Any]], policy: str) -> dict[str, Any]:
    """The episodic table of `rows` (sorted by episode id) as folder/episodic.json."""
    episodes = sorted(rows, key=lambda r: r["episode_id"])
    table = {"schema": "owmm.episodic/1", "policy": policy, "split": spec.split,
             "scene_seeds": [spec.scene_seed, spec.scene_seed + spec.episodes - 1],
             "max_steps": spec.max_steps, "max_hop_m": spec.max_hop_m, "arm_workspace": spec.arm_workspace,
             "rates": episodic_rates(e["facts"] for e in episodes),
             # each episode that did not succeed, and why it ended
             "failures": [{"episode_id": e["episode_id"], "outcome": e["outcome"], "reason": e["reason"]}
                          for e in episodes if e["outcome"] != "success"],
             "episodes": episodes}
    if not spec.variety.is_default:
        table["variety"] = spec.variety.to_json()
    write_atomic(folder / EPISODIC_JSON, (json.dumps(json.loads(dumps(table)), indent=2) + "\n").encode())
    return table


def table_rows(table: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(metric, strict, lenient) rows in the paper's order, rates as percentages."""
    rates = table["rates"]
    n = rates["episodes"]
    rows = []
    for name in EPISODIC_ORDER:
        cells = [episodic_cell(rates[tol][name], n) for tol in EPISODIC_TOLERANCES]
        rows.append((EPISODIC_LABELS[name], cells[0], cells[1]))
    rows.append(("dead loops", str(rates["dead_loops"]), str(rates["dead_loops"])))
    return rows
