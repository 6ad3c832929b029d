"""`owmm compare`: the paper's Table 1 over finished replay and record runs."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:   # rich is imported when a table is printed (the CLI starts without it)
    from rich.table import Table


def compare_cmd(
    runs: list[Path] = typer.Argument(..., metavar="RUN_DIR...", help="Folders written by `owmm replay -o` "
                                      "(single-step rows) or `owmm record -o` (episodic columns).",
                                      show_default=False),
    markdown: bool = typer.Option(False, "--markdown", help="Print Markdown tables (for a README or a PR)."),
    as_json: bool = typer.Option(False, "--json", help="Print the comparison as JSON."),
) -> int:
    """Compare runs as the paper's Table 1: one row per replay run (decision-making,
    image retrieval, grounding object / receptacle / navigation, time per step), with
    the trivial baselines' rows of a run replayed with --floor (fitted ones name their
    train set), then the metrics beside the paper's (n, 95% bootstrap intervals, hit rate,
    IoU per grounding kind), and the episodic metrics of `owmm record` runs side by side.
    Exit 0, 2 when a folder is not a finished run."""
    from owmm_logs.errors import OwmmError
    from replayers.replay.compare import build_comparison, render_markdown

    if markdown and as_json:
        raise OwmmError("give --markdown or --json, not both")
    table = build_comparison(runs)
    if as_json:
        typer.echo(json.dumps(table, indent=2, sort_keys=True))
        return 0
    if markdown:
        typer.echo(render_markdown(table), nl=False)
        return 0
    _print_tables(table)
    return 0


def _print_tables(table: dict[str, Any]) -> None:
    """The comparison as console tables: the single-step ones, then the episodic one."""
    from rich.console import Console
    console = Console(highlight=False, soft_wrap=True, width=None if sys.stdout.isatty() else 200)
    if table["single_step"]:
        console.print(_single_step_table(table))
        console.print(_detail_table(table))
    if table["episodic"]:
        console.print(_episodic_table(table))


def _single_step_table(table: dict[str, Any]) -> Table:
    from rich.table import Table

    from owmm_logs.printable import for_console
    from replayers.replay.compare import SINGLE_HEADERS, single_step_rows
    t = Table(title="single-step evaluation (Table 1)", show_edge=False, pad_edge=False)
    for i, h in enumerate(SINGLE_HEADERS):
        t.add_column(h, justify="left" if i < 2 else "right")
    for row in single_step_rows(table):
        t.add_row(*(for_console(c) for c in row))
    return t


def _detail_table(table: dict[str, Any]) -> Table:
    """The measures beyond the paper's, one block of rows per run (its model and run named once)."""
    from rich.table import Table

    from owmm_logs.printable import for_console
    from replayers.replay.compare import DETAIL_TABLE_HEADERS, detail_table_rows
    t = Table(title="beyond the paper: n, 95% intervals, hit rate, IoU", show_edge=False, pad_edge=False)
    for i, h in enumerate(DETAIL_TABLE_HEADERS):
        t.add_column(h, justify="left" if i < 3 else "right")
    last = None
    for row in detail_table_rows(table):
        key = (row[0], row[1])
        if last is not None and key != last:
            t.add_section()                  # one block of rows per run
        cells = row if key != last else ["", "", *row[2:]]
        last = key
        t.add_row(*(for_console(c) for c in cells))
    return t


def _episodic_table(table: dict[str, Any]) -> Table:
    from rich.table import Table

    from owmm_logs.printable import for_console
    from replayers.replay.compare import episodic_rows
    headers, rows = episodic_rows(table)
    t = Table(title="episodic evaluation", show_edge=False, pad_edge=False)
    for i, h in enumerate(headers):
        t.add_column(h, justify="left" if i == 0 else "right")
    for row in rows:
        t.add_row(*(for_console(c) for c in row))
    return t
