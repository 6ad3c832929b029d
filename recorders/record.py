"""`owmm record`: run a policy over seeded simulated episodes, log each, tabulate the metrics."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from owmm_logs.check import check_log
from owmm_logs.digest import dumps
from owmm_logs.files import atomic_output, folder_lock, refuse_output, write_atomic
from owmm_logs.metrics import (EPISODE_FACT_KEYS, EPISODIC_LABELS, EPISODIC_ORDER, EPISODIC_TOLERANCES,
                                episodic_cell, episodic_rates)
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import Model

from .pybullet_fetch.agent_loop import EpisodeResult, episode_id, record_episode
from .pybullet_fetch.expert import MAX_HOP_M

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
    model_options: dict[str, Any] = field(default_factory=dict)   # backend options of the policy's model


def record_episodes(spec: RecordSpec, out_dir: Path, model: Model | None = None,
                    progress: bool = True, overwrite: bool = False) -> dict[str, Any]:
    """Record `spec.episodes` episodes (scene seeds scene_seed, scene_seed + 1, …) into
    `out_dir`, check every file, and write the episodic table to out_dir/episodic.json.

    The folder is locked for the run (a second run on it fails at once, naming the
    holder). An existing log is never replaced without `overwrite`; each log is written
    as NAME.mcap.XXXX.partial and renamed when complete, so a killed run leaves the old
    logs untouched and its episode in progress under the .partial name (`owmm recover`)."""
    with folder_lock(out_dir):
        return _record_locked(spec, out_dir, model, progress, overwrite)


def _record_locked(spec: RecordSpec, out_dir: Path, model: Model | None, progress: bool,
                   overwrite: bool) -> dict[str, Any]:
    seeds = range(spec.scene_seed, spec.scene_seed + spec.episodes)
    for seed in seeds:
        refuse_output(out_dir / f"{episode_id(spec.split, seed)}.mcap", overwrite=overwrite, what="log")
    owned = model is None
    model = model or load_model(spec.policy, **spec.model_options)
    results: list[EpisodeResult] = []
    try:
        with Progress(TextColumn("[bold]record[/bold] {task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), disable=not progress, transient=True) as bar:
            task = bar.add_task(spec.split, total=spec.episodes)
            for seed in seeds:
                eid = episode_id(spec.split, seed)
                bar.update(task, description=eid)
                final = out_dir / f"{eid}.mcap"
                with atomic_output(final, overwrite=overwrite, keep_on_error=True) as tmp:
                    result = record_episode(spec.split, seed, model, tmp, max_steps=spec.max_steps,
                                            width=spec.width, height=spec.height, hfov=spec.hfov,
                                            max_hop_m=spec.max_hop_m)
                results.append(replace(result, path=final))
                bar.advance(task)
    finally:
        if owned:
            model.close()
    episodes = []
    for r in results:
        assert r.path is not None
        violations = [str(v) for v in check_log(r.path)]
        episodes.append({"episode_id": r.episode_id, "file": r.path.name, "outcome": r.outcome,
                         "reason": r.reason, "steps": r.steps, "check": violations or "ok",
                         "facts": {k: r.metrics[k] for k in EPISODE_FACT_KEYS}})
    table = {"schema": "owmm.episodic/1", "policy": model.model_id, "split": spec.split,
             "scene_seeds": [spec.scene_seed, spec.scene_seed + spec.episodes - 1],
             "max_steps": spec.max_steps, "max_hop_m": spec.max_hop_m,
             "rates": episodic_rates(e["facts"] for e in episodes), "episodes": episodes}
    write_atomic(out_dir / EPISODIC_JSON, (json.dumps(json.loads(dumps(table)), indent=2) + "\n").encode())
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
