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

from replayers.replay.inputs import ReplayInputError
from replayers.replay.regress import (DEFAULT_BOX_THRESHOLD, DEFAULT_TOLERANCES, BaselineError, ToleranceError,
                                      compare_runs, load_baseline, parse_tolerances)
from replayers.replay.runner import ReplayError, ReplayOptions, ReplayResult, replay
from replayers.replay.step import replay_step

__all__ = ["BaselineError", "DEFAULT_BOX_THRESHOLD", "DEFAULT_TOLERANCES", "ReplayError", "ReplayInputError",
           "ReplayOptions", "ReplayResult", "ToleranceError", "compare_runs", "load_baseline",
           "parse_tolerances", "replay", "replay_step"]
