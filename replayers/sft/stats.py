"""The export's counts: samples per action, dropped steps per filter reason (stats.json).

Like the paper's dataset table, plus why every other logged step was left out, so a
dataset can be audited from its own files: every logged step of every read episode is
counted exactly once, as a sample or under its drop reason.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from owmm_logs.contract import ACTIONS
from owmm_logs.metrics import GROUNDING_KINDS
from replayers.sft.dataset_files import STATS_SCHEMA
from replayers.sft.select import REASONS
from replayers.sft.validity import ValidityStats
from replayers.sft.variety import SceneVariety

if TYPE_CHECKING:   # rich is imported when the tables are printed
    from rich.table import Table

NO_LABEL = "no_label"
"""The action column of steps without ground truth."""
_COLUMNS = ACTIONS + (NO_LABEL,)


class ExportStats:
    """Counters filled while exporting; `to_json` is stats.json."""

    def __init__(self) -> None:
        self.samples: Counter[str] = Counter()
        self.dropped: dict[str, Counter[str]] = {r: Counter() for r in REASONS}
        self.episodes: Counter[str] = Counter()
        self.skipped: list[dict[str, str]] = []
        self.validity = ValidityStats()
        self.variety = SceneVariety()

    def add_step(self, action: str | None, reason: str | None) -> None:
        col = action if action in ACTIONS else NO_LABEL
        if reason is None:
            self.samples[col] += 1
        else:
            self.dropped[reason][col] += 1

    def skip(self, log: str, reason: str) -> None:
        self.skipped.append({"log": log, "reason": reason})

    def merge(self, other: ExportStats) -> None:
        """Add `other`'s counts (an episode's, a worker's or a shard's), in that order."""
        self.samples.update(other.samples)
        for r in REASONS:
            self.dropped[r].update(other.dropped[r])
        self.episodes.update(other.episodes)
        self.skipped.extend(other.skipped)
        self.validity.merge(other.validity)
        self.variety.merge(other.variety)

    def to_json(self, images: int) -> dict[str, Any]:
        kept = sum(self.samples.values())
        dropped = sum(sum(c.values()) for c in self.dropped.values())
        return {
            "schema": STATS_SCHEMA,
            "samples": kept,
            "steps": kept + dropped,
            "images": images,
            "by_action": {a: self.samples[a] for a in _COLUMNS},
            "dropped": {r: sum(self.dropped[r].values()) for r in REASONS},
            "dropped_by_action": {r: {a: self.dropped[r][a] for a in _COLUMNS} for r in REASONS},
            "episodes": {k: self.episodes[k] for k in sorted(self.episodes)},
            "skipped_logs": sorted(self.skipped, key=lambda s: (s["log"], s["reason"])),
            "validity": self.validity.to_json(),
            "scene_variety": self.variety.to_json(),
        }


def print_tables(stats: Mapping[str, Any], console: Any) -> None:
    """stats.json as two tables: samples per action, dropped steps per reason (then the
    label spread and the floors, and the episodes exported)."""
    console.print(_samples_table(stats))
    if any(stats["dropped"].values()):
        console.print(_dropped_table(stats))
    v = stats.get("validity")
    if v is not None:
        _print_validity(v, console)
    e = stats["episodes"]
    console.print(f"{e.get('exported', 0)} of {e.get('read', 0)} episode(s) exported, "
                  f"{stats['images']} image(s), {len(stats['skipped_logs'])} log(s) skipped"
                  + (f", {e['other_split']} of another split" if e.get("other_split") else ""))


def _samples_table(stats: Mapping[str, Any]) -> Table:
    from rich.table import Table

    total = stats["samples"]
    t = Table(title=f"SFT samples · {total} of {stats['steps']} logged steps", show_edge=False)
    t.add_column("action")
    t.add_column("samples", justify="right")
    t.add_column("share", justify="right")
    for action in ACTIONS:
        n = stats["by_action"][action]
        t.add_row(action, str(n), f"{100.0 * n / total:.1f}%" if total else "—")
    t.add_row("total", str(total), "100.0%" if total else "—")
    return t


def _dropped_table(stats: Mapping[str, Any]) -> Table:
    from rich.table import Table

    d = Table(title="dropped steps per filter reason", show_edge=False)
    d.add_column("reason")
    for action in _COLUMNS:
        d.add_column(action, justify="right")
    d.add_column("total", justify="right")
    for reason in REASONS:
        if stats["dropped"][reason]:
            row = stats["dropped_by_action"][reason]
            d.add_row(reason, *(str(row[a]) for a in _COLUMNS), str(stats["dropped"][reason]))
    return d


def _print_validity(v: Mapping[str, Any], console: Any) -> None:
    """The label spread and the floors: the table, the floor share, the history-only rates."""
    fitted = v.get("fitted_floors_in_sample") or {}
    console.print(_validity_table(v, fitted))
    if v["navigation_on_floor"] is not None:
        console.print(f"navigation labels on the floor: {100.0 * v['navigation_on_floor']:.1f}%")
    for key, what in (("history_decision", "history-only"), ("masked_history_decision", "history-only, names masked,")):
        h = fitted.get(key) or {}
        if h.get("rate") is not None:
            console.print(f"{what} decision-making (fitted in-sample): {100.0 * h['rate']:.1f}% "
                          f"({h['correct']}/{h['count']}, {h['histories']} distinct histories)")


def _validity_table(v: Mapping[str, Any], fitted: Mapping[str, Any]) -> Table:
    from rich.table import Table

    t = Table(title="label spread and the centre baseline's floor (0–1000 units)", show_edge=False)
    for col in ("action", "labels", "centre x (mean ± std)", "centre y (mean ± std)", "baseline:center grounding",
                "best constant point (in-sample)", "its grounding", "its hit rate"):
        t.add_column(col, justify="left" if col == "action" else "right")
    for action, kind in GROUNDING_KINDS.items():
        lab, floor = v["labels"][action], v["center_baseline_grounding"][kind]
        c = (fitted.get("constant_point") or {}).get(kind) or {}
        hit = c.get("hit_rate")
        t.add_row(action, str(lab["count"]), _mean_std_text(lab["center_x"], 0), _mean_std_text(lab["center_y"], 0),
                  _mean_std_text(floor, 3), f"({c['point'][0]}, {c['point'][1]})" if c.get("point") else "—",
                  _mean_std_text(c["grounding"], 3) if c.get("grounding") else "—",
                  "—" if hit is None else f"{100.0 * hit:.1f}%")
    return t


def _mean_std_text(m: Mapping[str, Any], digits: int) -> str:
    if m["mean"] is None:
        return "—"
    return f"{m['mean']:.{digits}f} ± {m['std']:.{digits}f}"
