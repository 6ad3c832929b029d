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
import posixpath
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from owmm_logs.agent.parse import BOX_FORMATS
from owmm_logs.episode import EpisodeInfo
from owmm_logs.errors import LogError, OwmmError
from owmm_logs.files import atomic_folder, named_errors, write_atomic
from owmm_logs.jobs import Engine, ProgressCallback, ProgressMeter, Tick, run_jobs
from owmm_logs.parallel import pool_context
from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm.oracle import OracleModel
from replayers.replay.inputs import LogEntry, Skipped, discover_logs, probe_logs
from replayers.sft import arm_variant
from replayers.sft.dataset_files import META, STATS, dataset_name, sample_id
from replayers.sft.dataset_writer import (
    DatasetWriter,
    EpisodeLines,
    check_output,
    episode_lines,
    pretty_json,
)
from replayers.sft.extract import EpisodeInputs, Sample, extract
from replayers.sft.select import GOAL_SIDE, Rules, select
from replayers.sft.stats import ExportStats

logger = logging.getLogger(__name__)
_ORACLE = OracleModel()      # the one answer writer: a relabelled sample's label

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
    shuffle_frames: int | None = 0      # seed of the per-sample scene-frame order (None: the logged order)
    box_format: str = "xywh"            # how the labels write their boxes: xywh (the authors') or xyxy
    arm_workspace: bool = False         # the authors' arm_workspace_rgb variant (`arm_variant`)
    workers: int = 1                    # processes over logs (the output is the same for any)
    shard_size: int | None = None       # episodes per shard folder (None: one dataset folder)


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


@dataclass
class LogOutput:
    """What exporting one log gives the parent: its lines (None: nothing to write), its
    counts, and the problem that skipped it (None: it was read)."""
    lines: EpisodeLines | None
    stats: ExportStats
    problem: str | None = None


def export_log(log: str, root: Path, rules: Rules, shuffle_seed: int | None = 0,
               box_format: str = "xywh", arm_workspace: bool = False) -> LogOutput:
    """One log → its dataset lines, in two streaming passes: the first turns each step into
    the facts selection needs (a step's images and depth are gone once read), the second
    reads only the selected steps again, through the index, and renders them. Memory holds
    one step and one episode's text, whatever the log's size."""
    stats = ExportStats()
    try:
        with EpisodeReader(log) as reader:
            ep = EpisodeInputs.of(reader.episode, reader.scene_frames)
            facts, usable, checked = [], [], []
            for step in reader:
                c = extract(ep, step)
                facts.append(c.facts)
                usable.append(c.sample is not None)
                checked.append(not arm_workspace or c.sample is None
                               or arm_variant.passes_checks(c.sample.ground_truth, arm_variant.step_points(step.record),
                                                            c.sample.sizes[-1]))
            stats.episodes["read"] += 1
            stats.variety.add(ep.info.split, ep.info.extra.get("scene_assets"))
            same = same_receptacle(ep.info)
            stats.episodes["same_receptacle"] += same
            reasons = select(facts, rules, same)
            keep = [k for k, (why, ok) in enumerate(zip(reasons, usable)) if why is None and ok]
            if not all(checked[k] for k in keep):
                # the authors leave out an episode whose pick or place label fails its check
                stats.episodes[arm_variant.CHECK_REASON] += 1
                reasons = [arm_variant.CHECK_REASON if why is None else why for why in reasons]
                keep = []
            for f, why in zip(facts, reasons):
                stats.add_step(f.action, why)
            drawn = bool(ep.info.extra.get("arm_workspace"))

            def samples() -> Iterator[Sample]:
                for k in keep:
                    step = reader.step(k)
                    sample = extract(ep, step).sample
                    assert sample is not None     # the same step gives the same candidate
                    if arm_workspace:
                        sample = _arm_sample(sample, step.record, drawn, ep.info.episode_id)
                    stats.validity.add_label(sample.ground_truth, sample.prompt.history, sample.prompt.task)
                    yield sample

            lines = (episode_lines(root, ep, samples(), Path(log).name, shuffle_seed=shuffle_seed,
                                   box_format=box_format) if keep else None)
    except LogError as exc:
        stats = ExportStats()
        stats.skip(log, exc.problem)
        return LogOutput(None, stats, str(exc))
    stats.validity.add_episode(len(facts), len(keep))
    stats.episodes["exported"] += lines is not None
    return LogOutput(lines, stats)


def _arm_sample(sample: Sample, record: dict, drawn: bool, episode_id: str) -> Sample:
    """The sample as the authors' arm-workspace variant: drawn view, paragraph, relabel."""
    points = arm_variant.step_points(record)
    assert points is not None            # its check passed
    picked = sample.phase in GOAL_SIDE
    gt = arm_variant.relabelled(sample.ground_truth, points, sample.sizes[-1], picked)
    prompt, request = arm_variant.arm_question(sample, points, drawn)
    answer = _ORACLE.text_for(gt, sample_id(episode_id, sample.step))
    return replace(sample, prompt=prompt, request=request, ground_truth=gt, answer=answer)


def _export_task(args: tuple[str, Path, Rules, int | None, str, bool], tick: Tick) -> LogOutput:
    return export_log(*args)


def _outputs(logs: Sequence[str], steps: Sequence[int], root: Path, options: ExportOptions,
             meter: ProgressMeter) -> Iterator[LogOutput]:
    """Every log's output, in the given order: in this process, or in `options.workers`
    processes with a bounded window of logs in flight (so neither memory nor the parent's
    queue grows with the number of logs). Log i is `steps[i]` steps of `meter`."""
    args = [(log, root, options.rules, options.shuffle_frames, options.box_format, options.arm_workspace)
            for log in logs]
    engine = Engine(workers=options.workers, window=4 * options.workers, error=ExportError,
                    after=f"nothing was written to {options.output}")
    if not engine.in_process(len(args)):
        engine = replace(engine, context=pool_context())
    return run_jobs(args, _export_task, engine, meter=meter, weights=steps)


def export_sft(inputs: Sequence[str | Path], options: ExportOptions,
               progress: ProgressCallback | None = None) -> ExportResult:
    """Export the logs `inputs` name (files, or folders of ``*.mcap``) to `options.output`;
    `progress` gets the export's progress in logged steps read."""
    o = options
    _check_options(o)
    check_output(o.output)
    entries, skipped = _probe_inputs(inputs, o)
    stats = _skipped_stats(skipped)
    wanted = _of_split(entries, o.split)
    stats.episodes["other_split"] = len(entries) - len(wanted)
    if not wanted:
        raise _nothing_to_export(entries, skipped, o.split)
    meter = ProgressMeter(progress, sum(e.steps for e in wanted), description="export")
    problems = [f"{s.log}: {s.reason}" for s in skipped]
    shards = _shard_plan(wanted, o.shard_size)
    with named_errors(o.output), atomic_folder(o.output) as folder:
        done = [_export_shard(folder, i, group, o, stats, meter, problems) for i, group in enumerate(shards)]
        result = done[0].stats_json if o.shard_size is None else _write_shard_totals(folder, stats, done)
    meter.done()
    return ExportResult(o.output, result, problems)


def _check_options(o: ExportOptions) -> None:
    """Raise `ExportError` for a box format or frame-shuffle seed the export cannot write."""
    if o.box_format not in BOX_FORMATS:
        raise ExportError(f"box format {o.box_format!r} is not one of {', '.join(BOX_FORMATS)}")
    if o.shuffle_frames is not None and (isinstance(o.shuffle_frames, bool) or not isinstance(o.shuffle_frames, int)
                                         or o.shuffle_frames < 0):
        raise ExportError(f"the frame-shuffle seed must be an integer ≥ 0, not {o.shuffle_frames!r}")


def _probe_inputs(inputs: Sequence[str | Path], o: ExportOptions) -> tuple[list[LogEntry], list[Skipped]]:
    """The readable logs `inputs` name and those set aside (`ExportError` for one under `strict`)."""
    paths = discover_logs([Path(p) for p in inputs], exclude=o.output)
    entries, skipped = probe_logs(paths)
    if o.strict and skipped:
        raise ExportError(f"{skipped[0].log}: {skipped[0].reason} (--strict stops on an unreadable log)")
    return entries, skipped


def _skipped_stats(skipped: Sequence[Skipped]) -> ExportStats:
    """The run's counts so far: the logs set aside before export, each logged as skipped."""
    stats = ExportStats()
    for s in skipped:
        logger.info("skipped %s: %s", s.log, s.reason)
        stats.skip(s.log, s.reason)
    return stats


def _of_split(entries: Sequence[LogEntry], split: str | None) -> list[LogEntry]:
    """The entries of `split` (all of them when None), in their order."""
    return [e for e in entries if split is None or e.split == split]


def _nothing_to_export(entries: Sequence[LogEntry], skipped: Sequence[Skipped], split: str | None) -> ExportError:
    """The error that says why no episode is left to export (wrong split, or no readable log)."""
    if split is not None and entries:
        found = ", ".join(sorted({e.split for e in entries}))
        return ExportError(f"no episode of split {split!r} in the inputs (their splits: {found})")
    return ExportError("no episode log to export" + (f" ({len(skipped)} unreadable; {skipped[0].log}: "
                                                     f"{skipped[0].reason})" if skipped else ""))


@dataclass(frozen=True)
class _ShardDone:
    """One written dataset folder: its counts, images, meta.json entries and stats.json."""
    part: ExportStats
    images: int
    meta: dict[str, Any]
    stats_json: dict[str, Any]


def _export_shard(folder: Path, i: int, group: Sequence[LogEntry], o: ExportOptions, stats: ExportStats,
                  meter: ProgressMeter, problems: list[str]) -> _ShardDone:
    """Write shard `i` of `group`'s logs (the whole dataset when `o.shard_size` is None)."""
    sharded = o.shard_size is not None
    root = folder / shard_folder(i) if sharded else folder
    prefix = _join(o.root, shard_folder(i)) if sharded else o.root
    with DatasetWriter(root, o.name or dataset_name(o.split), prefix, shuffle_seed=o.shuffle_frames,
                       box_format=o.box_format, arm_workspace=o.arm_workspace) as writer:
        part = ExportStats()
        # The loop holds the only reference to the outputs: an error ends them (and their
        # workers) here, before the writer closes and the folder is removed.
        for out in _outputs([e.log for e in group], [e.steps for e in group], root, o, meter):
            _take_output(writer, part, out, o.strict, problems)
        stats_json = _shard_stats_json(stats, part, writer.images, sharded)
        writer.finish(stats_json)
        return _ShardDone(part, writer.images, writer.meta(), stats_json)


def _take_output(writer: DatasetWriter, part: ExportStats, out: LogOutput, strict: bool,
                 problems: list[str]) -> None:
    """Append one log's lines to `writer` and counts to `part`; note its problem (raise under `strict`)."""
    if out.problem is not None:
        if strict:
            raise ExportError(f"{out.problem} (--strict stops on an unreadable log)")
        logger.info("skipped %s", out.problem)
        problems.append(out.problem)
    part.merge(out.stats)
    if out.lines is not None:
        writer.append(out.lines)


def _shard_stats_json(stats: ExportStats, part: ExportStats, images: int, sharded: bool) -> dict[str, Any]:
    """A dataset folder's stats.json: a shard's own counts, or (one folder) the run's with `part` merged in."""
    if sharded:
        return part.to_json(images)
    stats.merge(part)          # one folder: its stats are the run's
    return stats.to_json(images)


def _write_shard_totals(folder: Path, stats: ExportStats, done: Sequence[_ShardDone]) -> dict[str, Any]:
    """Write the sharded dataset's top stats.json (over all shards) and meta.json; return the stats."""
    result = _sharded_stats_json(stats, done)
    write_atomic(folder / STATS, pretty_json(result))
    write_atomic(folder / META, pretty_json(_sharded_meta(done)))
    return result


def _sharded_stats_json(stats: ExportStats, done: Sequence[_ShardDone]) -> dict[str, Any]:
    """stats.json aggregated over the shards (merged into `stats`), with one line per shard."""
    for shard in done:
        stats.merge(shard.part)
    result = stats.to_json(sum(shard.images for shard in done))
    result["shards"] = [{"name": shard_folder(i), "samples": shard.part.to_json(shard.images)["samples"],
                         "images": shard.images} for i, shard in enumerate(done)]
    return result


def _sharded_meta(done: Sequence[_ShardDone]) -> dict[str, Any]:
    """The top meta.json: every shard's entries, each name suffixed with its shard folder."""
    meta: dict[str, Any] = {}
    for i, shard in enumerate(done):
        for name, entry in shard.meta.items():
            meta[f"{name}_{shard_folder(i)}"] = entry
    return meta


def shard_folder(i: int) -> str:
    return f"shard-{i:05d}"


def _join(prefix: str | None, name: str) -> str:
    return name if not prefix else posixpath.join(prefix, name)


def _shard_plan(entries: Sequence[LogEntry], shard_size: int | None) -> list[list[LogEntry]]:
    """Episodes (in order) cut into shards of `shard_size` episodes; one group when None."""
    if shard_size is None:
        return [list(entries)]
    return [list(entries[i:i + shard_size]) for i in range(0, len(entries), shard_size)]
