"""Regression against a baseline run: metric by metric with tolerances, step by step.

Metrics (overall, from the two summaries): a higher-is-better metric regresses when it
falls by more than its tolerance; the error count regresses when it grows by more than
its tolerance. A metric either run could not compute (no step of that kind) is "n/a".

Steps (by episode id and step index, over the episodes both runs replayed): a step
*changed* when its action changed (name or validity), its frame changed, or its box
centre moved more than `box_threshold` (0–1000 units). A changed step *regressed* when

* it has ground truth and got worse: decision or retrieval right → wrong, or its
  grounding score fell by more than ``box_threshold / diag`` (its centre moved away
  from the ground truth by more than the threshold); or
* it has no ground truth (a real robot's log): then any change is flagged, as nothing
  tells better from worse;

and a step regressed too when it answered in the baseline but errored now, or is
missing from an episode both runs replayed. Equal inputs give no change, so a run
compared with itself is never a regression.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from owmm_logs.errors import OwmmError
from owmm_logs.metrics import DIAG, GROUNDING_ORDER
from replayers.replay.records import MalformedReplayRecordError, ReplaySummary
from replayers.replay.rundir import RunDir, read_jsonl
from replayers.replay.step import action_diff

REGRESSION_SCHEMA = "owmm.replay_regression/1"
DEFAULT_TOLERANCES: dict[str, float] = {
    "decision_making": 0.01,            # rates: absolute drop allowed (0.01 = 1 point)
    "image_retrieval": 0.01,
    **{f"grounding.{k}": 0.01 for k in GROUNDING_ORDER},   # mean score drop allowed
    "errors": 0.0,                      # more error steps than the baseline allowed
}
DEFAULT_BOX_THRESHOLD = 50.0            # 0–1000 units: 5 % of the image width
MAX_LISTED_STEPS = 200


class BaselineError(OwmmError):
    """The --baseline folder is not a finished replay run."""


class ToleranceError(OwmmError):
    """A --tolerance option is malformed or names no metric."""


def parse_tolerances(items: Iterable[str]) -> tuple[dict[str, float], float]:
    """``NAME=VALUE`` overrides → (tolerances, box threshold). NAME is a key of
    `DEFAULT_TOLERANCES` or ``box`` (the step box-centre threshold)."""
    tol = dict(DEFAULT_TOLERANCES)
    box = DEFAULT_BOX_THRESHOLD
    for item in items:
        name, eq, value = item.partition("=")
        name = name.strip()
        try:
            number = float(value)
        except ValueError:
            number = float("nan")
        if not eq or not number >= 0:
            raise ToleranceError(f"--tolerance {item!r}: expected NAME=VALUE with VALUE ≥ 0")
        if name == "box":
            box = number
        elif name in tol:
            tol[name] = number
        else:
            raise ToleranceError(f"--tolerance {item!r}: unknown metric {name!r} "
                                 f"(known: {', '.join([*DEFAULT_TOLERANCES, 'box'])})")
    return tol, box


@dataclass(frozen=True)
class Baseline:
    root: str
    summary: dict[str, Any]
    records: dict[tuple[str, int], dict[str, Any]]


def load_baseline(path: str | Path) -> Baseline:
    """Read a finished run's summary.json and steps.jsonl."""
    run = RunDir(path)
    if not run.root.is_dir():
        raise BaselineError(f"{run.root}: baseline is not a folder")
    try:
        summary = json.loads(run.summary.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BaselineError(f"{run.summary}: no summary.json (is {run.root} a finished replay run?)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BaselineError(f"{run.summary}: unreadable ({type(exc).__name__})") from None
    try:        # checked here; kept as read: `Baseline.summary` is the file's dict
        ReplaySummary.from_json(summary)
    except MalformedReplayRecordError:
        raise BaselineError(f"{run.summary}: not a replay summary") from None
    if not run.steps.is_file():
        raise BaselineError(f"{run.steps}: no steps.jsonl (is {run.root} a finished replay run?)")
    records = {(str(r.get("episode_id")), int(r["step"])): r for r in read_jsonl(run.steps)
               if isinstance(r, dict) and isinstance(r.get("step"), int)}
    # Read everything the comparison will use now, before any model is asked: a bad
    # baseline found after an hour of replay costs the hour.
    try:
        _metric_values(summary)
        for rec in records.values():
            _action_of(rec)
    except (KeyError, TypeError, AttributeError, ValueError) as exc:
        raise BaselineError(f"{run.root}: not a replay run this version can compare with "
                            f"({type(exc).__name__}: {exc})"[:300]) from None
    return Baseline(str(run.root), summary, records)


def _metric_values(summary: Mapping[str, Any]) -> dict[str, float | None]:
    m = summary["metrics"]
    out: dict[str, float | None] = {"decision_making": m["decision_making"]["rate"],
                                    "image_retrieval": m["image_retrieval"]["rate"]}
    for k in GROUNDING_ORDER:
        out[f"grounding.{k}"] = m["grounding"][k]["mean"]
    out["errors"] = float(summary["counts"]["errors"])
    return out


def compare_metrics(current: Mapping[str, Any], baseline: Mapping[str, Any],
                    tolerances: Mapping[str, float]) -> list[dict[str, Any]]:
    """One row per metric: baseline, current, delta, tolerance and status
    (ok | regressed | improved | n/a)."""
    cur, base = _metric_values(current), _metric_values(baseline)
    rows = []
    for name in DEFAULT_TOLERANCES:
        c, b, tol = cur[name], base[name], float(tolerances[name])
        higher_better = name != "errors"
        if c is None or b is None:
            status, delta = "n/a", None
        else:
            delta = c - b
            worse = -delta if higher_better else delta
            status = "regressed" if worse > tol + 1e-12 else "improved" if -worse > tol + 1e-12 else "ok"
        rows.append({"metric": name, "baseline": b, "current": c, "delta": delta, "tolerance": tol,
                     "higher_is_better": higher_better, "status": status})
    return rows


def _action_of(rec: Mapping[str, Any]) -> dict[str, Any]:
    a = rec.get("action") or {}
    target = a.get("target") or {}
    return {"valid": bool(a.get("valid")), "kind": a.get("kind"), "frame": a.get("frame"), "box": a.get("box"),
            "target": target.get("point") if target.get("valid") else None}


def _worse(cur: Mapping[str, Any] | None, base: Mapping[str, Any] | None, box_threshold: float) -> list[str]:
    if not cur or not base:
        return []
    why = []
    if base.get("decision") and not cur.get("decision"):
        why.append("decision right → wrong")
    if base.get("retrieval") and cur.get("retrieval") is False:
        why.append("retrieval right → wrong")
    g0, g1 = base.get("grounding"), cur.get("grounding")
    if g0 is not None and g1 is not None and g1 < g0 - box_threshold / DIAG:
        why.append(f"grounding {g0:.3f} → {g1:.3f}")
    return why


def compare_step(cur: Mapping[str, Any], base: Mapping[str, Any], box_threshold: float) -> dict[str, Any]:
    """How one step changed from the baseline: ``{changes, regressed, why}``."""
    if base.get("status") == "ok" and cur.get("status") != "ok":
        return {"changes": ["error"], "regressed": True, "why": [f"error: {cur.get('error')}"]}
    if base.get("status") != "ok":
        return {"changes": ["recovered"] if cur.get("status") == "ok" else [], "regressed": False, "why": []}
    d = action_diff(_action_of(cur), _action_of(base)) or {}
    changes = []
    if d.get("action_changed"):
        changes.append("action")
    if d.get("frame_changed"):
        changes.append("frame")
    moved = d.get("box_center_moved")
    if moved is not None and moved > box_threshold:
        changes.append("box")
    if not changes:
        return {"changes": [], "regressed": False, "why": []}
    if cur.get("ground_truth") is None:
        return {"changes": changes, "regressed": True, "why": ["changed, and the step has no ground truth"]}
    why = _worse(cur.get("scores"), base.get("scores"), box_threshold)
    return {"changes": changes, "regressed": bool(why), "why": why}


def compare_runs(summary: Mapping[str, Any], records: Iterable[Mapping[str, Any]], baseline: Baseline,
                 tolerances: Mapping[str, float] | None = None,
                 box_threshold: float = DEFAULT_BOX_THRESHOLD) -> dict[str, Any]:
    """The regression report of a run (its summary and step records) against `baseline`."""
    tol = {**DEFAULT_TOLERANCES, **(tolerances or {})}
    metrics = compare_metrics(summary, baseline.summary, tol)
    current = {(str(r.get("episode_id")), int(r["step"])): r for r in records}
    cur_eps = {k[0] for k in current}
    base_eps = {k[0] for k in baseline.records}
    listed: list[dict[str, Any]] = []
    changed = regressed = missing = 0
    for key in sorted(set(current) | {k for k in baseline.records if k[0] in cur_eps}):
        cur, base = current.get(key), baseline.records.get(key)
        if base is None:
            continue                                   # new step: nothing to compare with
        entry: dict[str, Any]
        if cur is None:
            entry = {"changes": ["missing"], "regressed": True, "why": ["missing from this run"]}
            missing += 1
        else:
            entry = compare_step(cur, base, box_threshold)
        if entry["changes"]:
            changed += 1
            regressed += bool(entry["regressed"])
            if len(listed) < MAX_LISTED_STEPS:
                listed.append({"episode_id": key[0], "step": key[1], **entry})
    compared = sum(1 for k in current if k in baseline.records)
    step_report = {"compared": compared, "changed": changed, "regressed": regressed, "missing": missing,
                   "new": sum(1 for k in current if k not in baseline.records),
                   "episodes_not_replayed": sorted(base_eps - cur_eps), "listed": listed}
    return {"schema": REGRESSION_SCHEMA, "baseline": {"run": baseline.root, "model": baseline.summary.get("model")},
            "tolerances": tol, "box_threshold": box_threshold, "metrics": metrics, "steps": step_report,
            "regression": any(m["status"] == "regressed" for m in metrics) or regressed > 0}
