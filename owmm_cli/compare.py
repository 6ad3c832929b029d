"""`owmm compare`: the paper's Table 1 over finished replay and record runs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer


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
    from owmm_logs.printable import for_console
    from replayers.replay.compare import (DETAIL_TABLE_HEADERS, SINGLE_HEADERS, build_comparison,
                                          detail_table_rows, episodic_rows, render_markdown, single_step_rows)

    if markdown and as_json:
        raise OwmmError("give --markdown or --json, not both")
    table = build_comparison(runs)
    if as_json:
        typer.echo(json.dumps(table, indent=2, sort_keys=True))
        return 0
    if markdown:
        typer.echo(render_markdown(table), nl=False)
        return 0
    from rich.console import Console
    from rich.table import Table
    console = Console(highlight=False, soft_wrap=True, width=None if sys.stdout.isatty() else 200)
    if table["single_step"]:
        t = Table(title="single-step evaluation (Table 1)", show_edge=False, pad_edge=False)
        for i, h in enumerate(SINGLE_HEADERS):
            t.add_column(h, justify="left" if i < 2 else "right")
        for row in single_step_rows(table):
            t.add_row(*(for_console(c) for c in row))
        console.print(t)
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
        console.print(t)
    if table["episodic"]:
        headers, rows = episodic_rows(table)
        t = Table(title="episodic evaluation", show_edge=False, pad_edge=False)
        for i, h in enumerate(headers):
            t.add_column(h, justify="left" if i == 0 else "right")
        for row in rows:
            t.add_row(*(for_console(c) for c in row))
        console.print(t)
    return 0
