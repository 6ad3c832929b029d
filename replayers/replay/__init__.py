"""Offline replay evaluation and regression (`owmm replay`).

Re-run a model against logged episodes — rebuilding each step's request from the log
and checking it against the logged input fingerprint — score its answers with the
paper's single-step metrics (`owmm_logs.metrics`), compare them with the logged actions
and, given a baseline run, fail on regressions. Modules, one job each:

* `inputs`  — which logs, checked up front;      * `step`    — replay one step;
* `episode` — replay one log (the unit of work);  * `runner`  — serial / pool / Ray, merge;
* `rundir`  — the run directory's files;          * `layer`   — the replay MCAP layer;
* `summary` — summary.json and its table;         * `regress` — baseline comparison;
* `report`  — report.md and junit.xml.

    from replayers.replay import ReplayOptions, replay
    result = replay(["logs/"], ReplayOptions(model="oracle", run_dir=Path("runs/oracle")))
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from replayers.replay.inputs import ReplayInputError
    from replayers.replay.regress import (
        DEFAULT_BOX_THRESHOLD,
        DEFAULT_TOLERANCES,
        BaselineError,
        ToleranceError,
        compare_runs,
        load_baseline,
        parse_tolerances,
    )
    from replayers.replay.runner import ReplayError, ReplayOptions, ReplayResult, replay
    from replayers.replay.step import replay_step

# The package's names load with their module on first use (PEP 562): a consumer that needs
# one module (the view's overlay reads only `rundir`) does not load the runner, the
# scoring and the engines with it.
_HOME = {"ReplayInputError": "inputs", "DEFAULT_BOX_THRESHOLD": "regress", "DEFAULT_TOLERANCES": "regress",
         "BaselineError": "regress", "ToleranceError": "regress", "compare_runs": "regress",
         "load_baseline": "regress", "parse_tolerances": "regress", "ReplayError": "runner",
         "ReplayOptions": "runner", "ReplayResult": "runner", "replay": "runner", "replay_step": "step"}

__all__ = ["DEFAULT_BOX_THRESHOLD", "DEFAULT_TOLERANCES", "BaselineError", "ReplayError",
           "ReplayInputError", "ReplayOptions", "ReplayResult", "ToleranceError", "compare_runs",
           "load_baseline", "parse_tolerances", "replay", "replay_step"]
assert sorted(__all__) == sorted(_HOME)


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOME})
