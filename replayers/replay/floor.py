"""The trivial baselines' floor next to a model's scores (`owmm replay --floor`).

A score means little without the floor it stands on: the same inputs replayed with
agents that see next to nothing show what a benchmark gives away for free. Always:

* `baseline:center` — the right action and frame, the centre box;
* `baseline:random?seed=0` — a random valid answer;
* `baseline:random-frame?seed=0` — the right action, a random frame for a search;
* `baseline:blob` — the right action, the box of the most saturated colour blob of the
  current view (it looks at that image alone).

With ``--floor-fit TRAIN_DATASET`` (an `owmm export-sft` folder), also the agents fitted
on that train set (`owmm_logs.vlm.floor_fit`):

* `baseline:constant?fit=TRAIN_DATASET` — the right action, the train set's best
  constant point per box action (a 20-unit box) and its most frequent frame;
* `baseline:history-masked?fit=TRAIN_DATASET` — the same with the task's names masked in
  the history (one entry per phase sentence);
* `baseline:history?fit=TRAIN_DATASET` — the action the prompt's history text alone
  predicts on the train set, with the constant box or frame.

Each baseline is an ordinary model backend, replayed into ``RUN_DIR/floor/<name>/`` by the
same code, scored by the same metrics. ``RUN_DIR/floor.json`` holds their metrics beside
the model's (``metrics``: spec → metrics, the model included), one entry per baseline
(``floors``: name, spec, run folder, ``fitted_on``), the fit (``fit``: train dataset,
samples, the fitted points / frame) and what their runs reported (``problems``); the
same object is the ``floor`` section of ``RUN_DIR/summary.json``, and report.md shows it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from owmm_logs.files import write_atomic
from owmm_logs.metrics import GROUNDING_ORDER

from .inputs import discover_logs
from .rundir import RunDir, write_json
from .runner import ReplayOptions, replay
from .summary import floor_label, floor_rows, mean_std, pct  # noqa: F401 - floor_label is public here

FLOOR_MODELS = {"center": "baseline:center", "random": "baseline:random?seed=0",
                "random-frame": "baseline:random-frame?seed=0", "blob": "baseline:blob",
                "colour-word": "baseline:colour-word"}
FITTED_FLOORS = ("constant", "history", "history-masked")
FLOOR_SCHEMA = "owmm.replay_floor/1"


def floor_models(fit: str | Path | None = None) -> dict[str, str]:
    """name → spec of the floor's baselines (the fitted ones with a train dataset)."""
    out = dict(FLOOR_MODELS)
    if fit is not None:
        out.update({name: f"baseline:{name}?fit={fit}" for name in FITTED_FLOORS})
    return out


def check_fit(fit: str | Path) -> dict[str, Any]:
    """Fit the floors on `fit` now (a bad train dataset fails before anything runs); the
    fit's summary."""
    from owmm_logs.vlm.floor_fit import load_fit
    return load_fit(str(fit)).summary()


def replay_floor(logs: Sequence[str | Path], options: ReplayOptions, model_summary: Mapping[str, Any], *,
                 fit: str | Path | None = None, regression: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Replay each baseline on the inputs of a finished run; write floor.json, add it to
    summary.json (``floor``) and report.md, and return it."""
    rows: dict[str, Any] = {options.model: model_summary["metrics"]}
    floors: list[dict[str, Any]] = []
    problems: list[str] = []                 # what the baselines' runs report, as a run's `problems`
    # The inputs the model's run read, not what the folders hold now: the run folder itself
    # (its replay layers) may lie inside an input folder.
    inputs = [] if options.dataset is not None else [str(p) for p in discover_logs([Path(p) for p in logs],
                                                                                    exclude=options.run_dir)]
    fit_summary = check_fit(fit) if fit is not None else None
    for name, spec in floor_models(fit).items():
        fitted_on = str(fit) if name in FITTED_FLOORS else None
        if spec in rows:                     # the model is this baseline: its row is the run itself
            floors.append({"name": name, "spec": spec, "run": ".", "fitted_on": fitted_on})
            continue
        opts = replace(options, model=spec, run_dir=options.run_dir / "floor" / name, model_options={},
                       baseline=None, progress=False)
        run = replay(inputs, opts)
        rows[spec] = run.summary["metrics"]
        floors.append({"name": name, "spec": spec, "run": f"floor/{name}", "fitted_on": fitted_on})
        problems += [f"{spec}: {line}" for line in run.problems]
    out = {"schema": FLOOR_SCHEMA, "model": options.model, "metrics": rows, "floors": floors,
           "fit": fit_summary, "problems": problems}
    write_atomic(options.run_dir / "floor.json", (json.dumps(out, indent=2, sort_keys=True) + "\n").encode())
    _add_to_run(options, dict(model_summary), out, regression)
    return out


def _add_to_run(options: ReplayOptions, summary: dict[str, Any], floor: Mapping[str, Any],
                regression: Mapping[str, Any] | None) -> None:
    """summary.json with its ``floor`` section, and report.md with the floor's table."""
    from .regress import load_baseline
    from .report import render_report
    run = RunDir(options.run_dir)
    summary["floor"] = dict(floor)
    write_json(run.summary, summary)
    base = load_baseline(options.baseline).summary if options.baseline is not None else None
    write_atomic(run.report, render_report(summary, regression, base).encode("utf-8"))


def _hits(m: Mapping[str, Any]) -> str:
    return " / ".join(pct(m["grounding"][k].get("hit_rate")) for k in GROUNDING_ORDER)


def print_floor(floor: Mapping[str, Any], console: Any) -> None:
    """The model's metrics and the baselines', one row each."""
    from rich.table import Table
    t = Table(title="the floor: trivial baselines on the same inputs", show_edge=False, pad_edge=False)
    for i, h in enumerate(["model", "decision", "retrieval", "grounding: object", "receptacle", "navigation",
                           "hit: obj / rec / nav"]):
        t.add_column(h, justify="left" if i == 0 else "right")
    for name, m in floor_rows(floor):
        t.add_row(name, pct(m["decision_making"]["rate"]), pct(m["image_retrieval"]["rate"]),
                  *(mean_std(m["grounding"][k]) for k in GROUNDING_ORDER), _hits(m))
    console.print(t)
