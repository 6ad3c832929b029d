"""`owmm compare`: the paper's Table 1 over finished runs, one row per run.

Single-step rows come from replay runs (``RUN_DIR/summary.json``): ego-centric
decision-making, image retrieval, affordance grounding (object / receptacle /
navigation, mean ± std) and the model's time per step (the mean latency it reported;
"—" where none was measured, as in a cassette replay). A run replayed with ``--floor``
brings its trivial baselines' rows (``floor.json``); those rows, and runs of
``baseline:center`` / ``baseline:random`` given as such, are marked as the floor. Episodic
tables come from ``owmm record`` runs (``DIR/episodic.json``): each run's rates, strict
and lenient, side by side.

Rows keep the order the runs were given in; a run folder that is neither kind is a
`CompareError` naming it. Reading is all this does: nothing in a run folder changes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from owmm_logs.errors import OwmmError
from owmm_logs.input_files import read_regular
from owmm_logs.metrics import EPISODIC_LABELS, EPISODIC_ORDER, EPISODIC_TOLERANCES, GROUNDING_ORDER, episodic_cell
from owmm_logs.printable import printable
from replayers.replay.summary import mean_std, pct

COMPARE_SCHEMA = "owmm.compare/1"
SUMMARY, FLOOR, TIMINGS, EPISODIC = "summary.json", "floor.json", "timings.jsonl", "episodic.json"
SINGLE_HEADERS = ["Model", "Run", "Ego-centric decision-making", "Image retrieval", "Affordance grounding: object",
                  "receptacle", "navigation", "Time per step (s)"]


class CompareError(OwmmError):
    """A folder given to `owmm compare` is not a finished replay or record run."""


def _json(path: Path) -> Any:
    try:
        return json.loads(read_regular(path, "a run file").decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, OwmmError) as exc:
        raise CompareError(f"{path}: unreadable ({' '.join(str(exc).split())[:200]})") from None


def _time_per_step(run: Path) -> float | None:
    """Mean model latency over the run's steps that measured one (timings.jsonl)."""
    path = run / TIMINGS
    if not path.is_file():
        return None
    values: list[float] = []
    try:
        text = read_regular(path, "a run file").decode("utf-8", "replace")
    except (OSError, OwmmError):
        return None
    for line in text.splitlines():
        try:
            v = json.loads(line).get("latency_s")
        except (ValueError, AttributeError):
            continue
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            values.append(float(v))
    return sum(values) / len(values) if values else None


def _single_row(model: str, run: str, metrics: Mapping[str, Any], time_s: float | None,
                floor: bool = False) -> dict[str, Any]:
    try:
        return {"model": model, "run": run, "floor": floor,
                "decision_making": metrics["decision_making"]["rate"],
                "image_retrieval": metrics["image_retrieval"]["rate"],
                "grounding": {k: {"mean": metrics["grounding"][k].get("mean"), "std": metrics["grounding"][k].get("std"),
                                  "count": metrics["grounding"][k].get("count")} for k in GROUNDING_ORDER},
                "time_per_step_s": time_s}
    except (KeyError, TypeError, AttributeError):
        raise CompareError(f"{run}: summary metrics are not those of an owmm replay run") from None


def build_comparison(runs: Sequence[Path]) -> dict[str, Any]:
    """The comparison of `runs` (replay and record run folders) as a JSON-able dict."""
    if not runs:
        raise CompareError("give at least one run folder (an `owmm replay -o` or `owmm record -o` folder)")
    single: list[dict[str, Any]] = []
    episodic: list[dict[str, Any]] = []
    for run in runs:
        name = str(run)
        if not run.is_dir():
            raise CompareError(f"{run}: not a folder")
        found = False
        if (run / SUMMARY).is_file():
            found = True
            summary = _json(run / SUMMARY)
            if not isinstance(summary, dict) or not isinstance(summary.get("metrics"), dict):
                raise CompareError(f"{run / SUMMARY}: not an owmm replay summary")
            model = str(summary.get("model"))
            single.append(_single_row(model, name, summary["metrics"], _time_per_step(run),
                                      floor=model.startswith("baseline:")))     # a floor run given as such
            if (run / FLOOR).is_file():
                floor = _json(run / FLOOR)
                rows = floor.get("metrics") if isinstance(floor, dict) else None
                if not isinstance(rows, dict):
                    raise CompareError(f"{run / FLOOR}: not an owmm floor table")
                for spec, metrics in rows.items():
                    if spec != floor.get("model") and spec != model:
                        single.append(_single_row(spec, name, metrics,
                                                  _time_per_step(run / "floor" / spec.split(":")[1].split("?")[0]),
                                                  floor=True))
        if (run / EPISODIC).is_file():
            found = True
            table = _json(run / EPISODIC)
            rates = table.get("rates") if isinstance(table, dict) else None
            if not isinstance(rates, dict) or any(t not in rates for t in EPISODIC_TOLERANCES):
                raise CompareError(f"{run / EPISODIC}: not an owmm episodic table")
            episodic.append({"policy": str(table.get("policy")), "run": name, "split": table.get("split"),
                             "episodes": rates.get("episodes"), "dead_loops": rates.get("dead_loops"),
                             **{t: {m: rates[t].get(m) for m in EPISODIC_ORDER} for t in EPISODIC_TOLERANCES}})
        if not found:
            raise CompareError(f"{run}: neither a replay run ({SUMMARY}) nor a record run ({EPISODIC})")
    return {"schema": COMPARE_SCHEMA, "single_step": single, "episodic": episodic}


def _time(v: float | None) -> str:
    return "—" if v is None else f"{v:.3f}"


def single_step_rows(table: Mapping[str, Any]) -> list[list[str]]:
    return [[printable(r["model"]) + (" (floor)" if r["floor"] else ""), printable(r["run"]),
             pct(r["decision_making"]), pct(r["image_retrieval"]),
             *(mean_std(r["grounding"][k]) for k in GROUNDING_ORDER), _time(r["time_per_step_s"])]
            for r in table["single_step"]]


def episodic_rows(table: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """(headers, rows): one row per metric, a strict and a lenient column per run."""
    runs = table["episodic"]
    headers = ["Metric"] + [f"{printable(r['policy'])} · {t}" for r in runs for t in EPISODIC_TOLERANCES]
    rows = []
    for m in EPISODIC_ORDER:
        cells = [EPISODIC_LABELS[m]]
        for r in runs:
            for t in EPISODIC_TOLERANCES:
                cells.append(episodic_cell(r[t].get(m), r["episodes"]))
        rows.append(cells)
    rows.append(["dead loops"] + [str(r["dead_loops"]) for r in runs for _ in EPISODIC_TOLERANCES])
    rows.append(["episodes"] + [str(r["episodes"]) for r in runs for _ in EPISODIC_TOLERANCES])
    return headers, rows


def _md(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"
    return [line(headers), "|" + "|".join("---" for _ in headers) + "|", *(line(r) for r in rows)]


def render_markdown(table: Mapping[str, Any]) -> str:
    out: list[str] = []
    if table["single_step"]:
        out += ["## Single-step evaluation (the paper's Table 1)", ""]
        out += _md(SINGLE_HEADERS, single_step_rows(table))
        out += ["", "Grounding is mean ± std of `1[valid]·(1 − d/diag)`; time per step is the model's "
                "mean reported latency (— where none was measured).", ""]
    if table["episodic"]:
        headers, rows = episodic_rows(table)
        out += ["## Episodic evaluation (simulated episodes)", ""]
        out += _md(headers, rows)
        out += [""]
    return "\n".join(out)
