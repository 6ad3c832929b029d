"""summary.json: a run's single-step metrics, overall, per split and per scene, with counts.

Computed from the step records alone (steps.jsonl), so a summary can be rebuilt and
checked from a run's files. Steps whose status is ``error`` are not scored — a model
that did not answer says nothing about the model — but they are counted, overall and
in each group, and listed; a regression check compares those counts too.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from owmm_logs.metrics import GROUNDING_ORDER, SingleStepAccumulator
from owmm_logs.printable import for_console, printable

SUMMARY_SCHEMA = "owmm.replay_summary/1"
MAX_LISTED_ERRORS = 200


class _Group:
    """Counts and metrics of one set of steps (the run, a split, a scene)."""

    def __init__(self) -> None:
        self.steps = self.ok = self.errors = self.drifted = 0
        self.acc = SingleStepAccumulator()

    def add(self, rec: Mapping[str, Any]) -> None:
        self.steps += 1
        if (rec.get("fingerprint") or {}).get("drift"):
            self.drifted += 1
        if rec.get("status") != "ok":
            self.errors += 1
            return
        self.ok += 1
        if rec.get("scores") is not None:
            self.acc.add(rec["scores"])

    def to_json(self) -> dict[str, Any]:
        return {"counts": {"steps": self.steps, "ok": self.ok, "errors": self.errors,
                           "scored": self.acc.count, "drifted": self.drifted},
                "metrics": self.acc.result()}


class _Agreement:
    """How the replayed actions compare with the logged ones (useful where there is no
    ground truth: a real robot's log), counted as the records go by."""

    def __init__(self) -> None:
        self.compared = self.same = self.frames = self.box_compared = 0
        self.moved_sum = 0.0

    def add(self, r: Mapping[str, Any]) -> None:
        d = r.get("diff")
        if r.get("status") != "ok" or d is None:
            return
        self.compared += 1
        self.same += not d["action_changed"]
        self.frames += bool(d.get("frame_changed"))
        if d.get("box_center_moved") is not None:
            self.box_compared += 1
            self.moved_sum += float(d["box_center_moved"])

    def to_json(self) -> dict[str, Any]:
        return {"compared": self.compared, "same_action": self.same,
                "same_action_rate": self.same / self.compared if self.compared else None,
                "frame_changed": self.frames,
                "box_center_moved_mean": self.moved_sum / self.box_compared if self.box_compared else None,
                "box_compared": self.box_compared}


class SummaryBuilder:
    """summary.json computed online: `add` each step record as it is written, `result` at
    the end. Memory holds counters and the scores, never the records themselves."""

    def __init__(self) -> None:
        self.overall = _Group()
        self.splits: dict[str, _Group] = {}
        self.scenes: dict[str, _Group] = {}
        self.drift: Counter[str] = Counter()
        self.agreement = _Agreement()
        self.errors: list[dict[str, Any]] = []            # the first MAX_LISTED_ERRORS
        self.errors_by_episode: Counter[str] = Counter()

    def add(self, rec: Mapping[str, Any]) -> None:
        self.overall.add(rec)
        self.splits.setdefault(str(rec.get("split")), _Group()).add(rec)
        self.scenes.setdefault(str(rec.get("scene")), _Group()).add(rec)
        self.drift.update((rec.get("fingerprint") or {}).get("drift") or [])
        self.agreement.add(rec)
        if rec.get("status") != "ok":
            self.errors_by_episode[str(rec.get("episode_id"))] += 1
            if len(self.errors) < MAX_LISTED_ERRORS:
                self.errors.append({"episode_id": rec.get("episode_id"), "step": rec.get("step"),
                                    "error": rec.get("error")})

    @property
    def first_error(self) -> str | None:
        return next((e["error"] for e in self.errors if e.get("error")), None)

    def result(self, *, model_id: str, decoding: Mapping[str, Any], logs: int, episodes: Sequence[str],
               skipped: Sequence[Mapping[str, str]]) -> dict[str, Any]:
        body = self.overall.to_json()
        return {
            "schema": SUMMARY_SCHEMA,
            "model": model_id,
            "decoding": dict(decoding),
            "counts": {**body["counts"], "logs": logs, "episodes": len(episodes), "skipped_logs": len(skipped)},
            "episode_ids": sorted(episodes),
            "metrics": body["metrics"],
            "by_split": {k: self.splits[k].to_json() for k in sorted(self.splits)},
            "by_scene": {k: self.scenes[k].to_json() for k in sorted(self.scenes)},
            "agreement_with_log": self.agreement.to_json(),
            "drift": {k: self.drift[k] for k in sorted(self.drift)},
            "errors": list(self.errors),
            "errors_listed": len(self.errors),
            # every episode's error count, also past the listed ones (junit marks each episode)
            "errors_by_episode": dict(sorted(self.errors_by_episode.items())),
            "skipped": sorted((dict(s) for s in skipped), key=lambda s: (s.get("log", ""), s.get("reason", ""))),
        }


def summarize(records: Iterable[Mapping[str, Any]], *, model_id: str, decoding: Mapping[str, Any],
              logs: int, episodes: Sequence[str], skipped: Sequence[Mapping[str, str]]) -> dict[str, Any]:
    """The summary of a run's step records (see the module docstring)."""
    builder = SummaryBuilder()
    for rec in records:
        builder.add(rec)
    return builder.result(model_id=model_id, decoding=decoding, logs=logs, episodes=episodes, skipped=skipped)


# --- shown as a table ------------------------------------------------------------
def pct(rate: float | None) -> str:
    return "—" if rate is None else f"{100.0 * rate:.1f}%"


def mean_std(g: Mapping[str, Any]) -> str:
    return "—" if g.get("mean") is None else f"{g['mean']:.3f} ± {g['std']:.3f}"


def ci_text(ci: Any, as_pct: bool = False) -> str:
    """A 95 % interval ``[lo, hi]`` as a table shows it (— where there is none)."""
    if not isinstance(ci, (list, tuple)) or len(ci) != 2 or any(v is None for v in ci):
        return "—"
    lo, hi = ci
    return f"[{100 * lo:.1f}%, {100 * hi:.1f}%]" if as_pct else f"[{lo:.3f}, {hi:.3f}]"


def floor_label(spec: str, fitted_on: str | None) -> str:
    """How a table names a floor's row: ``SPEC (floor)``; a fitted one without its long
    ``?fit=`` and with its train set, ``baseline:NAME (floor, fitted on DIR)``."""
    if fitted_on is not None:
        return f"{printable(spec.split('?', 1)[0])} (floor, fitted on {printable(fitted_on)})"
    return f"{printable(spec)} (floor)"


def floor_entries(floor: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The baselines of a floor table (floor.json), in their order, each ``{name, spec,
    run, fitted_on}``, the model's own row left out. A table written before ``floors``
    existed: its other rows, sorted by spec."""
    model, metrics = floor.get("model"), floor["metrics"]
    listed = floor.get("floors")
    if not isinstance(listed, list):
        listed = [{"name": s.split(":", 1)[-1].split("?", 1)[0], "spec": s, "fitted_on": None}
                  for s in sorted(metrics) if s != model]
    return [dict(f) for f in listed if f.get("spec") in metrics and f.get("spec") != model]


def floor_rows(floor: Mapping[str, Any]) -> list[tuple[str, Mapping[str, Any]]]:
    """(label, metrics) of the model, then of each baseline in the floor's order."""
    model, metrics = floor.get("model"), floor["metrics"]
    head = [(str(model), metrics[model])] if model in metrics else []
    return head + [(floor_label(f["spec"], f.get("fitted_on")), metrics[f["spec"]]) for f in floor_entries(floor)]


def _n(v: Any) -> str:
    return "—" if v is None else str(v)


DETAIL_HEADERS = ["Measure", "n", "Value", "95% CI", "Hit rate", "Hit 95% CI", "IoU (mean ± std)"]
"""The metrics beside the paper's, one row per measure (`detail_rows`)."""


def detail_rows(m: Mapping[str, Any]) -> list[list[str]]:
    """Rows of `DETAIL_HEADERS` for one run's metrics: decision-making and retrieval (rate,
    n, interval), then per grounding kind the paper's score (mean ± std, interval), the
    hit rate (interval) and the IoU. A summary written before these metrics shows —."""
    out = []
    for key, label in (("decision_making", "decision-making"), ("image_retrieval", "image retrieval")):
        r = m[key]
        out.append([label, _n(r.get("count")), pct(r.get("rate")), ci_text(r.get("ci95"), True), "—", "—", "—"])
    for k in GROUNDING_ORDER:
        g = m["grounding"][k]
        iou = "—" if g.get("iou_mean") is None else f"{g['iou_mean']:.3f} ± {g['iou_std']:.3f}"
        out.append([f"grounding: {k}", _n(g.get("count")), mean_std(g), ci_text(g.get("ci95")),
                    pct(g.get("hit_rate")), ci_text(g.get("hit_ci95"), True), iou])
    return out


def table_rows(summary: Mapping[str, Any]) -> list[list[str]]:
    """Rows of the summary table: overall, then each split, then each scene."""
    def row(name: str, counts: Mapping[str, Any], m: Mapping[str, Any]) -> list[str]:
        return [name, str(counts["steps"]), str(counts["scored"]), str(counts["errors"]),
                pct(m["decision_making"]["rate"]), pct(m["image_retrieval"]["rate"]),
                *(mean_std(m["grounding"][k]) for k in GROUNDING_ORDER)]

    rows = [row("overall", summary["counts"], summary["metrics"])]
    rows += [row(f"split {printable(k)}", v["counts"], v["metrics"]) for k, v in summary["by_split"].items()]
    rows += [row(f"scene {printable(k)}", v["counts"], v["metrics"]) for k, v in summary["by_scene"].items()]
    return rows


TABLE_HEADERS = ["", "steps", "scored", "errors", "decision", "retrieval",
                 "grounding: object", "receptacle", "navigation"]


def print_table(summary: Mapping[str, Any], console: Any) -> None:
    """Print the summary as a rich table on `console`."""
    from rich.table import Table
    t = Table(title=f"replay of {summary['model']}", show_edge=False, pad_edge=False)
    for i, h in enumerate(TABLE_HEADERS):
        t.add_column(h, justify="left" if i == 0 else "right")
    for r in table_rows(summary):
        t.add_row(*(for_console(c) for c in r))
    console.print(t)
    c = summary["counts"]
    console.print(f"{c['episodes']} episode(s), {c['steps']} step(s), {c['errors']} error(s), "
                  f"{c['drifted']} drifted, {c['skipped_logs']} log(s) skipped")
