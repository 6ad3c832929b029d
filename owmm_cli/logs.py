"""`owmm info`, `owmm check`, `owmm recover`: look at, validate and repair logs."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from owmm_cli.output import print_report

if TYPE_CHECKING:
    from rich.console import Console

# The log modules (and the ROS type store behind them) load when a command runs, so
# that `owmm --help` stays quick.



def _console() -> Console:
    """Where tables go; rich loads only for the commands that print one."""
    from rich.console import Console
    # Wide enough for the longest contract topic when piped (rich defaults to 80 columns).
    return Console(highlight=False, soft_wrap=True, width=None if sys.stdout.isatty() else 140)


def _human_bytes(n: int) -> str:
    size = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    return str(size)


def log_info(path: Path) -> dict[str, Any]:
    from owmm_logs.reader import EpisodeReader
    with EpisodeReader(path) as r:
        start, end = r.time_range_ns
        ep = r.episode
        return {
            "path": str(path),
            "episode_id": ep.episode_id, "task": ep.task, "scene": ep.scene, "split": ep.split,
            "seed": ep.seed, "robot": ep.robot, "source": ep.source,
            "tool_version": ep.tool_version, "contract_version": ep.contract_version,
            "extra": ep.extra,
            "steps": len(r), "scene_frames": len(r.scene_frames),
            "start_ns": start, "end_ns": end, "duration_s": (end - start) / 1e9,
            "size_bytes": path.stat().st_size,
            "channels": [{"topic": c.topic, "type": c.type, "count": c.count} for c in r.channels()],
            "result": r.result,
            "records_from": dict(sorted(r.record_sources.items())),
        }


def print_info(d: dict[str, Any]) -> None:
    from owmm_logs.printable import for_console as safe
    out = _console()
    out.print(f"[bold]{safe(d['path'])}[/bold]")
    rows = [("episode", d["episode_id"]), ("task", d["task"]), ("scene", f"{d['scene']} ({d['split']} split, seed {d['seed']})"),
            ("source", f"{d['source']} · robot {d['robot']} · owmm-logs {d['tool_version']} · contract {d['contract_version']}"),
            ("steps", f"{d['steps']} · {d['scene_frames']} scene frames"),
            ("duration", f"{d['duration_s']:.3f} s (sim time)"), ("size", _human_bytes(d["size_bytes"]))]
    from_topics = sorted(n for n, src in d["records_from"].items() if src == "topic")
    if from_topics:      # a copy made by a ROS tool: the records come from their latched topics
        rows.append(("records", f"{', '.join(from_topics)} from their latched topics (no MCAP metadata)"))
    for k, v in rows:
        out.print(f"  {k:<9} {safe(v)}")
    from rich.table import Table
    t = Table(title=None, show_edge=False, pad_edge=False)
    t.add_column("topic")
    t.add_column("type")
    t.add_column("messages", justify="right")
    for c in d["channels"]:
        t.add_row(safe(c["topic"]), safe(c["type"]), str(c["count"]))
    out.print(t)
    res = d["result"]
    if res is None:
        out.print("  result    none recorded (the episode did not finish)")
    else:
        out.print(f"  result    {safe(res.get('outcome'))}" + (f" — {safe(res['reason'])}" if res.get("reason") else ""))
        metrics = res.get("metrics") or {}
        for k in sorted(metrics):
            out.print(f"    {safe(k):<32} {safe(metrics[k])}")


def info_cmd(log: Path = typer.Argument(..., help="An episode log (.mcap)."),
             as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table.")) -> int:
    """Show an episode: task, steps, channels with counts and types, duration, size, result."""
    d = log_info(log)
    if as_json:
        typer.echo(json.dumps(d, indent=2, sort_keys=True))
    else:
        print_info(d)
    return 0


def check_cmd(logs: list[Path] = typer.Argument(..., help="Episode logs (.mcap) to validate."),
              as_json: bool = typer.Option(False, "--json", help="Print JSON results.")) -> int:
    """Validate logs against the episode contract.

    Exit 0 when every log conforms, 1 when any has violations (each listed), 2 when a
    log cannot be read at all.
    """
    from owmm_logs.check import check_log
    from owmm_logs.errors import LogError
    from owmm_logs.printable import printable
    worst = 0
    results = []
    for path in logs:
        try:
            violations = check_log(path)
        except LogError as e:
            results.append({"path": str(path), "readable": False, "error": e.problem})
            typer.echo(f"owmm: error: {e}", err=True)
            worst = 2
            continue
        results.append({"path": str(path), "readable": True, "ok": not violations,
                        "violations": [{"code": v.code, "message": v.message} for v in violations]})
        if violations:
            worst = max(worst, 1)
            if not as_json:
                typer.echo(f"{path}: {len(violations)} violation(s)")
                for v in violations:
                    typer.echo(f"  {printable(v)}")
        elif not as_json:
            typer.echo(f"{path}: ok")
    if as_json:
        typer.echo(json.dumps(results, indent=2, sort_keys=True))
    return worst


def recover_cmd(log: Path = typer.Argument(..., help="A truncated or footer-less episode log."),
                output: Path = typer.Option(..., "-o", "--output", help="Where to write the repaired log."),
                as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
                overwrite: bool = typer.Option(False, "--overwrite", help="Replace OUTPUT if it exists.")) -> int:
    """Salvage every complete step of a truncated log into a valid, indexed file."""
    from owmm_logs.recover import recover
    report = recover(log, output, overwrite=overwrite)
    print_report(report, as_json)
    return 0


