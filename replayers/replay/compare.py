"""`owmm compare`: the paper's Table 1 over finished runs, one row per run.

Single-step rows come from replay runs (``RUN_DIR/summary.json``): ego-centric
decision-making, image retrieval, affordance grounding (object / receptacle /
navigation, mean ± std) and the model's time per step (the mean latency it reported;
"—" where none was measured, as in a cassette replay). A run replayed with ``--floor``
brings its trivial baselines' rows (``floor.json``); those rows, and runs of any
``baseline:`` model given as such, are marked as the floor, a fitted one with the train
dataset it was fitted on (``fitted_on``). Beside Table 1, a second table holds the
metrics that separate models (`replayers.replay.summary.detail_rows`): the rates' n and
95 % intervals, and per grounding kind n, the paper's score with its interval, the hit
rate with its interval and the IoU (— for runs written before these existed). Episodic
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
from owmm_logs.metrics import (
    EPISODIC_LABELS,
    EPISODIC_ORDER,
    EPISODIC_TOLERANCES,
    GROUNDING_ORDER,
    episodic_cell,
)
from owmm_logs.printable import printable
from replayers.replay.records import MalformedReplayRecordError, ReplaySummary
from replayers.replay.summary import (
    DETAIL_HEADERS,
    detail_rows,
    floor_entries,
    floor_label,
    mean_std,
    pct,
)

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


GROUNDING_KEYS = ("mean", "std", "count", "ci95", "hit_rate", "hit_ci95", "hit_count", "iou_mean", "iou_std",
                  "iou_count")


def _fitted_on(model: str) -> str | None:
    """The train dataset of a fitted floor's spec (``baseline:NAME?fit=DIR``), else None."""
    head, sep, query = model.partition("?")
    return query[len("fit="):] if head.startswith("baseline:") and sep and query.startswith("fit=") else None


def _single_row(model: str, run: str, metrics: Mapping[str, Any], time_s: float | None,
                floor: bool = False, fitted_on: str | None = None) -> dict[str, Any]:
    try:
        d, r = metrics["decision_making"], metrics["image_retrieval"]
        return {"model": model, "run": run, "floor": floor, "fitted_on": fitted_on,
                "decision_making": d["rate"], "image_retrieval": r["rate"],
                "decision_making_count": d.get("count"), "decision_making_ci95": d.get("ci95"),
                "image_retrieval_count": r.get("count"), "image_retrieval_ci95": r.get("ci95"),
                "grounding": {k: {key: metrics["grounding"][k].get(key) for key in GROUNDING_KEYS}
                              for k in GROUNDING_ORDER},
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
            single += _replay_rows(run, name)
        if (run / EPISODIC).is_file():
            found = True
            episodic.append(_episodic_row(run, name))
        if not found:
            raise CompareError(f"{run}: neither a replay run ({SUMMARY}) nor a record run ({EPISODIC})")
    return {"schema": COMPARE_SCHEMA, "single_step": single, "episodic": episodic}


def _replay_rows(run: Path, name: str) -> list[dict[str, Any]]:
    """A replay run's single-step rows: its model's, then those of the floors it ran (if any)."""
    try:
        summary = ReplaySummary.from_json(_json(run / SUMMARY))
    except MalformedReplayRecordError:
        raise CompareError(f"{run / SUMMARY}: not an owmm replay summary") from None
    model = summary.model
    rows = [_single_row(model, name, summary.metrics, _time_per_step(run),
                        floor=model.startswith("baseline:"),     # a floor run given as such
                        fitted_on=_fitted_on(model))]
    if (run / FLOOR).is_file():
        rows += _floor_rows(run, name, model)
    return rows


def _floor_rows(run: Path, name: str, model: str) -> list[dict[str, Any]]:
    """The rows of the floors a replay run ran beside `model` (its floor table's)."""
    floor = _json(run / FLOOR)
    metrics = floor.get("metrics") if isinstance(floor, dict) else None
    if not isinstance(metrics, dict):
        raise CompareError(f"{run / FLOOR}: not an owmm floor table")
    try:
        entries = floor_entries(floor)
    except (KeyError, TypeError, AttributeError):
        raise CompareError(f"{run / FLOOR}: not an owmm floor table") from None
    rows = []
    for f in entries:
        spec = str(f["spec"])
        if spec == model:
            continue
        sub = str(f.get("run") or f"floor/{f.get('name')}")
        fitted = f.get("fitted_on")
        rows.append(_single_row(spec, name, metrics[spec], _time_per_step(run / sub), floor=True,
                                fitted_on=str(fitted) if fitted is not None else None))
    return rows


def _episodic_row(run: Path, name: str) -> dict[str, Any]:
    """A record run's episodic row: its rates at each tolerance."""
    table = _json(run / EPISODIC)
    rates = table.get("rates") if isinstance(table, dict) else None
    if not isinstance(rates, dict) or any(t not in rates for t in EPISODIC_TOLERANCES):
        raise CompareError(f"{run / EPISODIC}: not an owmm episodic table")
    return {"policy": str(table.get("policy")), "run": name, "split": table.get("split"),
            "episodes": rates.get("episodes"), "dead_loops": rates.get("dead_loops"),
            **{t: {m: rates[t].get(m) for m in EPISODIC_ORDER} for t in EPISODIC_TOLERANCES}}


def _time(v: float | None) -> str:
    return "—" if v is None else f"{v:.3f}"


def row_label(r: Mapping[str, Any]) -> str:
    """A row's model as the tables name it: a floor marked, a fitted one with its train set."""
    return floor_label(r["model"], r.get("fitted_on")) if r["floor"] else printable(r["model"])


def single_step_rows(table: Mapping[str, Any]) -> list[list[str]]:
    return [[row_label(r), printable(r["run"]),
             pct(r["decision_making"]), pct(r["image_retrieval"]),
             *(mean_std(r["grounding"][k]) for k in GROUNDING_ORDER), _time(r["time_per_step_s"])]
            for r in table["single_step"]]


DETAIL_TABLE_HEADERS = ["Model", "Run", *DETAIL_HEADERS]


def detail_table_rows(table: Mapping[str, Any]) -> list[list[str]]:
    """The second table: per run, one row per measure (`DETAIL_HEADERS`)."""
    out = []
    for r in table["single_step"]:
        metrics = {"decision_making": {"rate": r["decision_making"], "count": r.get("decision_making_count"),
                                       "ci95": r.get("decision_making_ci95")},
                   "image_retrieval": {"rate": r["image_retrieval"], "count": r.get("image_retrieval_count"),
                                       "ci95": r.get("image_retrieval_ci95")},
                   "grounding": r["grounding"]}
        out += [[row_label(r), printable(r["run"]), *cells] for cells in detail_rows(metrics)]
    return out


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
        out += ["## Beyond the paper: n, 95% intervals, hit rate, IoU", ""]
        out += _md(DETAIL_TABLE_HEADERS, detail_table_rows(table))
        out += ["", "Hit rate: the predicted box centre lies inside the ground-truth box; IoU: of the predicted "
                "and ground-truth boxes (both 0 for a wrong action or an invalid box). Intervals: 95% "
                "percentile bootstrap, 1000 resamples, fixed seed.", ""]
    if table["episodic"]:
        headers, rows = episodic_rows(table)
        out += ["## Episodic evaluation (simulated episodes)", ""]
        out += _md(headers, rows)
        out += [""]
    return "\n".join(out)
