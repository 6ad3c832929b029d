"""`owmm export-sft`: expert episode logs → an InternVL instruction-tuning dataset."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from owmm_cli.loading import libraries
from owmm_logs.printable import printable

if TYPE_CHECKING:    # the export loads in the command (under `libraries`)
    from replayers.sft import ExportOptions, ExportResult


def export_sft_cmd(
    logs: list[Path] = typer.Argument(..., metavar="LOG_OR_DIR...", help="Episode logs (.mcap), folders "
                                      "of them (searched recursively), or an `owmm synth` manifest.json (its "
                                      "logs, with its spec's export rules).", show_default=False),
    output: Path = typer.Option(..., "-o", "--output", metavar="DATASET_DIR", help="Dataset folder to write; "
                                "must be new or empty."),
    split: str | None = typer.Option(None, "--split", metavar="train|test", help="Export only episodes of "
                                        "this split (default: every split)."),
    all_steps: bool = typer.Option(False, "--all-steps", help="Keep every step with a faithful prompt and a "
                                   "usable ground truth: no key-step selection, no reachability or visibility "
                                   "filter (e.g. a test split scored like its logs)."),
    nav_per_phase: int | None = typer.Option(None, "--nav-per-phase", min=1, metavar="K", help="Sample at "
                                                "most K navigation waypoints per phase, evenly along the path "
                                                "(default: every waypoint that passes the filters)."),
    depth_tolerance: float | None = typer.Option(
        None, "--depth-tolerance", hidden=True, metavar="METRES",
        help="No effect, kept for older scripts: as in the authors' pipeline, the visibility rule compares no depth."),
    name: str | None = typer.Option(None, "--name", help="Dataset name in meta.json "
                                       "(default: owmm_sft_SPLIT, or owmm_sft)."),
    root: str | None = typer.Option(None, "--root", help="DATASET_DIR as the training job will see it, "
                                       "for meta.json's root and annotation (default: paths relative to "
                                       "DATASET_DIR)."),
    shuffle_frames: int | None = typer.Option(None, "--shuffle-frames", min=0, metavar="SEED", help="The "
                                                 "seed of every sample's own order of the 8 scene frames (the "
                                                 "ground-truth frame and every Image-N reference follow), as the "
                                                 "authors' data in every split (default: on, seed 0)."),
    no_shuffle: bool = typer.Option(False, "--no-shuffle", help="Keep the logged scene-frame order in every "
                                    "sample (for debugging: a model can then learn where a frame sits)."),
    arm_workspace: bool = typer.Option(False, "--arm-workspace", help="The authors' second variant "
                                       "(arm_workspace_rgb): the current view with the arm's reachable points drawn "
                                       "green, their prompt paragraph, and their checks (an episode whose pick has "
                                       "no point on the object, or whose place fewer than 13 on the goal, is left "
                                       "out; a navigation frame with points on the target becomes its pick / place)."),
    box_format: str | None = typer.Option(None, "--box-format", metavar="xywh|xyxy", help="How the labels "
                                             "write a box: xywh [[x, y, w, h]] as the authors' training labels "
                                             "(default), or xyxy [[x1, y1, x2, y2]] as the prompt shows it; "
                                             "0–1000 units either way, recorded in meta.json."),
    workers: int = typer.Option(1, "--workers", min=1, max=256, help="Read logs in N processes (the dataset is "
                                "the same bytes for any N)."),
    shard_size: int | None = typer.Option(None, "--shard-size", min=1, metavar="EPISODES", help="Write "
                                             "DATASET_DIR/shard-00000/… of this many episodes each (each a "
                                             "complete dataset folder), a meta.json naming every shard and "
                                             "stats.json aggregated over them."),
    strict: bool = typer.Option(False, "--strict", help="Stop on an unreadable log (exit 2) instead of "
                                "skipping it."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar on stderr."),
    as_json: bool = typer.Option(False, "--json", help="Print stats.json instead of the tables."),
) -> int:
    """Turn recorded expert episodes into InternVL-style chat data for fine-tuning a VLM.

    Key steps are selected as in the paper's pipeline — the search at each phase start,
    navigation waypoints where the receptacle and the waypoint are visible, the first
    three frames of each pick and place — and steps whose target is unreachable or not visible,
    and episodes whose source and goal receptacles coincide, are dropped. Each sample is
    the exact prompt the model saw (9 images, each as an `<image>` placeholder; the 8 scene frames in an
    order of the sample's own unless --no-shuffle) and the ground truth as the paper's JSON answer (its
    box in --box-format). DATASET_DIR gets annotation.jsonl, meta.json (InternVL's meta
    file), samples.jsonl (what `owmm replay --dataset` needs), episodes.jsonl, stats.json (samples
    per action, dropped steps per reason) and images/ (the logged bytes, once each).
    The same logs give byte-identical files. Exit 0, 2 on bad input.
    """
    with libraries():
        from replayers.sft import export_sft
    inputs, choices = _read_manifests(logs, _Choices(split, all_steps, nav_per_phase,
                                                     shuffle_frames, no_shuffle, box_format))
    opts = _export_options(choices, output=output, name=name, root=root, strict=strict, workers=workers,
                           shard_size=shard_size, arm_workspace=arm_workspace)
    from owmm_cli.progress import EXPORT, ProgressBar
    try:
        with ProgressBar(EXPORT, enabled=progress) as bar:
            result = export_sft(inputs, opts, progress=bar)
    except KeyboardInterrupt:
        typer.echo(f"owmm: interrupted; nothing was written to {output}", err=True)
        return 130
    _print_result(result, output, as_json, shard_size)
    return 0


@dataclass(frozen=True)
class _Choices:
    """The options an `owmm synth` manifest's spec may fill in where the command line
    leaves them at their default."""
    split: str | None
    all_steps: bool
    nav_per_phase: int | None
    shuffle_frames: int | None
    no_shuffle: bool
    box_format: str | None


def _read_manifests(logs: list[Path], choices: _Choices) -> tuple[list[Path], _Choices]:
    """The logs to export (a synthesis manifest: its logs), and the choices with each
    manifest's export rules applied in turn."""
    from owmm_logs.manifest import is_manifest, read_manifest
    inputs: list[Path] = []
    for p in logs:
        if not is_manifest(p):
            inputs.append(p)
            continue
        listed, rules_of_spec = read_manifest(p)
        inputs += listed
        choices = _with_spec_rules(choices, rules_of_spec)
    return inputs, choices


def _with_spec_rules(c: _Choices, spec: dict[str, Any]) -> _Choices:
    """`c` with a synthesis spec's export rules where the command line left an option at its default."""
    shuffle_frames, no_shuffle = c.shuffle_frames, c.no_shuffle
    if shuffle_frames is None and not no_shuffle:
        if spec.get("shuffle") is False:
            no_shuffle = True
        else:
            shuffle_frames = spec.get("shuffle_frames")
    return _Choices(
        split=c.split if c.split is not None else spec.get("split"),
        all_steps=c.all_steps or bool(spec.get("all_steps", False)),
        nav_per_phase=c.nav_per_phase if c.nav_per_phase is not None else spec.get("nav_per_phase"),
        shuffle_frames=shuffle_frames, no_shuffle=no_shuffle,
        box_format=c.box_format if c.box_format is not None else spec.get("box_format"))


def _export_options(c: _Choices, *, output: Path, name: str | None, root: str | None, strict: bool, workers: int,
                    shard_size: int | None, arm_workspace: bool) -> ExportOptions:
    """The export's options, the choices checked (one line, exit 2, on a contradiction)."""
    from owmm_logs.errors import OwmmError
    from replayers.sft import ExportOptions, Rules

    if c.no_shuffle and c.shuffle_frames is not None:
        raise OwmmError("--no-shuffle and --shuffle-frames SEED contradict each other: give one")
    box_format = c.box_format if c.box_format is not None else "xywh"
    if box_format not in ("xywh", "xyxy"):
        raise OwmmError(f"--box-format must be xywh or xyxy, not {printable(box_format)!r}")
    seed = None if c.no_shuffle else c.shuffle_frames if c.shuffle_frames is not None else 0
    rules = Rules(all_steps=c.all_steps, nav_per_phase=c.nav_per_phase)
    return ExportOptions(output=output, split=c.split, rules=rules, name=name, root=root, strict=strict,
                         shuffle_frames=seed, box_format=box_format, workers=workers, shard_size=shard_size,
                         arm_workspace=arm_workspace)


def _print_result(result: ExportResult, output: Path, as_json: bool, shard_size: int | None) -> None:
    """The skipped logs on stderr; the stats (as JSON, or tables) and what was written on stdout."""
    from rich.console import Console

    from replayers.sft.stats import print_tables
    for line in result.problems:
        typer.echo(f"owmm: warning: skipped {printable(line)}", err=True)
    if as_json:
        typer.echo(json.dumps(result.stats, indent=2, sort_keys=True))
        return
    print_tables(result.stats, Console(highlight=False, soft_wrap=True, width=None if sys.stdout.isatty() else 160))
    if shard_size is None:
        typer.echo(f"wrote {output}/meta.json, annotation.jsonl ({result.stats['samples']} samples), "
                   f"samples.jsonl, stats.json, images/")
    else:
        typer.echo(f"wrote {output}/meta.json, stats.json and {len(result.stats['shards'])} shard folder(s) "
                   f"({result.stats['samples']} samples)")
