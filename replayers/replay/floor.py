"""The trivial baselines' floor next to a model's scores (`owmm replay --floor`).

A score means little without the floor it stands on: the same inputs replayed with
`baseline:center` (the right action and frame, the centre box) and `baseline:random`
(a random valid answer) show what a benchmark gives away for nothing. Each baseline is
an ordinary replay into ``RUN_DIR/floor/<name>/``; ``RUN_DIR/floor.json`` holds their
metrics beside the model's, and what their runs reported (`problems`).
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
from .runner import ReplayOptions, replay
from .summary import mean_std, pct

FLOOR_MODELS = {"center": "baseline:center", "random": "baseline:random?seed=0"}
FLOOR_SCHEMA = "owmm.replay_floor/1"


def replay_floor(logs: Sequence[str | Path], options: ReplayOptions, model_summary: Mapping[str, Any]) -> dict[str, Any]:
    """Replay each baseline on the inputs of a finished run; write and return floor.json."""
    rows: dict[str, Any] = {options.model: model_summary["metrics"]}
    problems: list[str] = []                 # what the baselines' runs report, as a run's `problems`
    # The inputs the model's run read, not what the folders hold now: the run folder itself
    # (its replay layers) may lie inside an input folder.
    inputs = [] if options.dataset is not None else [str(p) for p in discover_logs([Path(p) for p in logs],
                                                                                    exclude=options.run_dir)]
    for name, spec in FLOOR_MODELS.items():
        if spec in rows:
            continue                     # the model is this baseline: its row is the run itself
        opts = replace(options, model=spec, run_dir=options.run_dir / "floor" / name, model_options={},
                       baseline=None, progress=False)
        run = replay(inputs, opts)
        rows[spec] = run.summary["metrics"]
        problems += [f"{spec}: {line}" for line in run.problems]
    out = {"schema": FLOOR_SCHEMA, "model": options.model, "metrics": rows, "problems": problems}
    write_atomic(options.run_dir / "floor.json", (json.dumps(out, indent=2, sort_keys=True) + "\n").encode())
    return out


def print_floor(floor: Mapping[str, Any], console: Any) -> None:
    """The model's metrics and the baselines', one row each."""
    from rich.table import Table
    t = Table(title="the floor: trivial baselines on the same inputs", show_edge=False, pad_edge=False)
    for i, h in enumerate(["model", "decision", "retrieval", "grounding: object", "receptacle", "navigation"]):
        t.add_column(h, justify="left" if i == 0 else "right")
    for name, m in floor["metrics"].items():
        t.add_row(name, pct(m["decision_making"]["rate"]), pct(m["image_retrieval"]["rate"]),
                  *(mean_std(m["grounding"][k]) for k in GROUNDING_ORDER))
    console.print(t)
