"""`export_sft`: expert episode logs → an InternVL instruction-tuning dataset.

Logs are found and opened once up front (their header and metadata only), put in
episode-id order and filtered by split; then each is streamed step by step, its steps
turned into candidates (`extract`), selected (`select`) and its samples appended to the
dataset (`dataset_writer`). One episode is in memory at a time, and nothing in the output depends
on the machine, the clock or the order of the command line — the same logs give the
same bytes.

A log that cannot be read, or repeats an episode id, is skipped with its reason (in
stats.json and on stderr), or stops the export under `strict`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from owmm_logs.episode import EpisodeInfo
from owmm_logs.errors import LogError, OwmmError
from owmm_logs.files import atomic_folder, named_errors
from owmm_logs.reader import EpisodeReader
from replayers.replay.inputs import discover_logs, probe_logs
from replayers.sft.dataset_writer import DatasetWriter, check_output
from replayers.sft.extract import Candidate, EpisodeInputs, extract
from replayers.sft.layout import dataset_name
from replayers.sft.select import Rules, select
from replayers.sft.stats import ExportStats

logger = logging.getLogger(__name__)

Tick = Callable[[int], None]
ProgressFactory = Callable[[int], Tick]
"""Called once with the number of logged steps to read; returns the per-step tick."""


class ExportError(OwmmError):
    """The export cannot run as asked (no log of the split, an unreadable log under --strict)."""


@dataclass(frozen=True)
class ExportOptions:
    """How to export; see `export_sft`. `root` is the dataset folder as the training job
    will see it (meta.json's ``root``); None writes paths relative to the folder."""
    output: Path
    split: str | None = None
    rules: Rules = field(default_factory=Rules)
    name: str | None = None
    root: str | None = None
    strict: bool = False
    shuffle_frames: int | None = None   # seed of the per-sample scene-frame order (training sets)


@dataclass(frozen=True)
class ExportResult:
    output: Path
    stats: dict[str, Any]
    problems: list[str]          # one line per skipped log


def same_receptacle(info: EpisodeInfo) -> bool:
    """Whether the episode's source and goal receptacles are the same one (by name)."""
    src, goal = info.extra.get("source_receptacle"), info.extra.get("goal_receptacle")
    if not isinstance(src, str) or not isinstance(goal, str):
        return False
    return src.strip().lower() == goal.strip().lower()


def _read_episode(path: str, rules: Rules, tick: Tick) -> tuple[EpisodeInputs, list[Candidate]]:
    """One log's candidates, streamed step by step (a step's depth is gone once read)."""
    with EpisodeReader(path) as reader:
        ep = EpisodeInputs.of(reader.episode, reader.scene_frames)
        candidates = []
        for step in reader:
            candidates.append(extract(ep, step, rules.depth_tolerance_m))
            tick(1)
    return ep, candidates


def export_sft(inputs: Sequence[str | Path], options: ExportOptions,
               progress: ProgressFactory | None = None) -> ExportResult:
    """Export the logs `inputs` name (files, or folders of ``*.mcap``) to `options.output`."""
    o = options
    check_output(o.output)
    paths = discover_logs([Path(p) for p in inputs], exclude=o.output)
    entries, skipped = probe_logs(paths)
    if o.strict and skipped:
        raise ExportError(f"{skipped[0].log}: {skipped[0].reason} (--strict stops on an unreadable log)")
    stats = ExportStats()
    for s in skipped:
        logger.info("skipped %s: %s", s.log, s.reason)
        stats.skip(s.log, s.reason)
    wanted = [e for e in entries if o.split is None or e.split == o.split]
    stats.episodes["other_split"] = len(entries) - len(wanted)
    if not wanted:
        if o.split is not None and entries:
            found = ", ".join(sorted({e.split for e in entries}))
            raise ExportError(f"no episode of split {o.split!r} in the inputs (their splits: {found})")
        raise ExportError("no episode log to export" + (f" ({len(skipped)} unreadable; {skipped[0].log}: "
                                                         f"{skipped[0].reason})" if skipped else ""))
    tick = progress(sum(e.steps for e in wanted)) if progress is not None else (lambda n: None)
    problems = [f"{s.log}: {s.reason}" for s in skipped]
    with named_errors(o.output), atomic_folder(o.output) as folder, \
            DatasetWriter(folder, o.name or dataset_name(o.split), o.root, o.shuffle_frames) as writer:
        for entry in wanted:
            try:
                ep, candidates = _read_episode(entry.log, o.rules, tick)
            except LogError as exc:
                if o.strict:
                    raise ExportError(f"{exc} (--strict stops on an unreadable log)") from None
                logger.info("skipped %s", exc)
                stats.skip(entry.log, exc.problem)
                problems.append(str(exc))
                continue
            stats.episodes["read"] += 1
            same = same_receptacle(ep.info)
            stats.episodes["same_receptacle"] += same
            reasons = select([c.facts for c in candidates], o.rules, same)
            kept = []
            for c, why in zip(candidates, reasons):
                stats.add_step(c.facts.action, why)
                if why is None and c.sample is not None:
                    kept.append(c.sample)
                    stats.validity.add_label(c.sample.ground_truth)
            stats.validity.add_episode(len(candidates), len(kept))
            if kept:
                writer.write_episode(ep, kept, Path(entry.log).name)
                stats.episodes["exported"] += 1
        result = stats.to_json(writer.images)
        writer.finish(result)
    return ExportResult(o.output, result, problems)
