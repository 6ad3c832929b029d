"""`owmm synth`: a synthesis run spec (TOML) → sharded logs and a manifest, resumable."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import typer

from owmm_cli.loading import libraries


def synth_cmd(
    spec_file: Path = typer.Argument(..., metavar="SPEC.toml", help="The run spec: splits and seed ranges, "
                                     "policy, camera, scene variety, shard size, export rules (see README).",
                                     show_default=False),
    output: Path = typer.Option(..., "-o", "--output", metavar="DIR", help="Run folder: DIR/shard-00000/…, "
                                "DIR/manifest.json."),
    workers: int = typer.Option(1, "--workers", min=1, max=256, help="Record in N processes; with --ray, the "
                                "most episodes in flight (default: the cluster's CPUs)."),
    ray_address: str | None = typer.Option(None, "--ray", metavar="ADDRESS", help="Run on a Ray cluster: "
                                              "'local' or HOST:PORT (needs the 'ray' extra)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Redo every episode, also when DIR holds a run of "
                                   "another spec, and remove what that run wrote that this spec does not make "
                                   "(shards, logs), so DIR holds what its manifest lists; a DIR holding "
                                   "anything else is refused, with nothing removed."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar on stderr."),
) -> int:
    """Synthesize episodes at scale. Every (split, seed) of the spec is an independent job
    recorded by the oracle expert (or the spec's policy) on this machine's cores or a Ray
    cluster; logs land in shards of `shard_size` consecutive seeds, each with its episodic.json,
    and DIR/manifest.json (written last) gives every shard's counts and digest. Rerunning the
    same command resumes: complete, valid logs are kept, the rest redone, and the manifest comes
    out the same as an uninterrupted run's. The data set is then
    `owmm export-sft DIR/manifest.json -o DATASET` (the spec's [export] rules apply).
    Exit 1 when a log fails `owmm check`, 2 on a bad spec."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with libraries():
        from recorders.synthesis_run import load_spec, synthesize  # loads the simulator
    spec = load_spec(spec_file)
    console = Console(stderr=True)
    bar = Progress(TextColumn("[bold]synth[/bold]"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("episodes · {task.fields[success]} success"), TimeElapsedColumn(), TextColumn("ETA"),
                   TimeRemainingColumn(), console=console, disable=not progress, transient=True)
    counts = {"success": 0}

    def tick(total: int, done: int) -> Any:
        task = bar.add_task("synth", total=total, completed=done, success=0)

        def one(row: dict[str, Any]) -> None:
            counts["success"] += row["outcome"] == "success"
            bar.update(task, advance=1, success=counts["success"])
        return one

    try:      # the bar's refresh thread starts once the workers are forked
        manifest = synthesize(spec, output, workers=workers, ray=ray_address, overwrite=overwrite, tick=tick,
                              on_start=bar.start)
    finally:
        bar.stop()
    out = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    bad = sum(s["check_failures"] for s in manifest["shards"])
    out.print(f"{manifest['episodes']} episodes ({manifest['success']} success, {manifest['steps']} steps) in "
              f"{len(manifest['shards'])} shard(s); manifest {output / 'manifest.json'} digest {manifest['digest'][:16]}")
    if bad:
        out.print(f"{bad} log(s) fail `owmm check` (see each shard's episodic.json)")
    return 1 if bad else 0
