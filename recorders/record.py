"""`owmm record`: run a policy over seeded simulated episodes, log each, tabulate the metrics."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from owmm_logs.check import check_log
from owmm_logs.digest import dumps
from owmm_logs.files import write_atomic
from owmm_logs.metrics import EPISODE_FACT_KEYS, EPISODIC_ORDER, EPISODIC_TOLERANCES, episodic_rates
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


def record_episodes(spec: RecordSpec, out_dir: Path, model: Model | None = None,
                    progress: bool = True) -> dict[str, Any]:
    """Record `spec.episodes` episodes (scene seeds scene_seed, scene_seed + 1, …) into
    `out_dir`, check every file, and write the episodic table to out_dir/episodic.json."""
    out_dir.mkdir(parents=True, exist_ok=True)
    owned = model is None
    model = model or load_model(spec.policy)
    results: list[EpisodeResult] = []
    try:
        with Progress(TextColumn("[bold]record[/bold] {task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), disable=not progress, transient=True) as bar:
            task = bar.add_task(spec.split, total=spec.episodes)
            for seed in range(spec.scene_seed, spec.scene_seed + spec.episodes):
                eid = episode_id(spec.split, seed)
                bar.update(task, description=eid)
                results.append(record_episode(spec.split, seed, model, out_dir / f"{eid}.mcap",
                                              max_steps=spec.max_steps, width=spec.width,
                                              height=spec.height, hfov=spec.hfov, max_hop_m=spec.max_hop_m))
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


METRIC_LABELS = {"task_success": "full task success", "image_retrieval_object": "image retrieval (object)",
                 "image_retrieval_goal": "image retrieval (goal)", "close_to_object": "robot close to object",
                 "close_to_goal": "robot close to goal", "object_picked": "object picked"}


def table_rows(table: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(metric, strict, lenient) rows in the paper's order, rates as percentages."""
    rates = table["rates"]
    n = rates["episodes"]
    rows = []
    for name in EPISODIC_ORDER:
        cells = []
        for tol in EPISODIC_TOLERANCES:
            c = rates[tol][name]
            cells.append(f"{100 * c['rate']:.1f}% ({c['count']}/{n})" if n else "–")
        rows.append((METRIC_LABELS[name], cells[0], cells[1]))
    rows.append(("dead loops", str(rates["dead_loops"]), str(rates["dead_loops"])))
    return rows
