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

import collections
import logging
import os
import posixpath
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from owmm_logs.agent.parse import BOX_FORMATS
from owmm_logs.episode import EpisodeInfo
from owmm_logs.errors import LogError, OwmmError
from owmm_logs.files import atomic_folder, named_errors, write_atomic
from owmm_logs.parallel import pool_context, worker_pool
from owmm_logs.procs import die_with_parent
from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm.oracle import OracleModel
from replayers.replay.inputs import LogEntry, discover_logs, probe_logs
from replayers.sft import arm_variant
from replayers.sft.dataset_writer import DatasetWriter, EpisodeLines, check_output, episode_lines, pretty_json
from replayers.sft.extract import EpisodeInputs, Sample, extract
from replayers.sft.layout import META, STATS, dataset_name, sample_id
from replayers.sft.select import GOAL_SIDE, Rules, select
from replayers.sft.stats import ExportStats

logger = logging.getLogger(__name__)
_ORACLE = OracleModel()      # the one answer writer: a relabelled sample's label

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
                c = extract(ep, step, rules.depth_tolerance_m)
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
            for f, why, ok in zip(facts, reasons, usable):
                stats.add_step(f.action, why)
            drawn = bool(ep.info.extra.get("arm_workspace"))

            def samples() -> Iterator[Sample]:
                for k in keep:
                    step = reader.step(k)
                    sample = extract(ep, step, rules.depth_tolerance_m).sample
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


def _init_worker(parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is the parent's to handle
    die_with_parent(parent_pid)                      # a killed export leaves no worker writing images


def _export_task(args: tuple[str, Path, Rules, int | None, str, bool]) -> LogOutput:
    return export_log(*args)


def _outputs(logs: Sequence[str], root: Path, options: "ExportOptions") -> Iterator[LogOutput]:
    """Every log's output, in the given order: in this process, or in `options.workers`
    processes with a bounded window of logs in flight (so neither memory nor the parent's
    queue grows with the number of logs)."""
    args = [(log, root, options.rules, options.shuffle_frames, options.box_format, options.arm_workspace)
            for log in logs]
    if options.workers <= 1 or len(logs) <= 1:
        for a in args:
            yield _export_task(a)
        return
    ctx = pool_context()
    window = 4 * options.workers
    with worker_pool(min(options.workers, len(logs)), ctx, _init_worker, (os.getpid(),), ExportError,
                     f"nothing was written to {options.output}") as pool:
        pending: collections.deque[Future[LogOutput]] = collections.deque()
        todo = iter(args)
        for a in todo:
            pending.append(pool.submit(_export_task, a))
            if len(pending) >= window:
                break
        while pending:
            out = pending.popleft().result()
            nxt = next(todo, None)
            if nxt is not None:
                pending.append(pool.submit(_export_task, nxt))
            yield out


def export_sft(inputs: Sequence[str | Path], options: ExportOptions,
               progress: ProgressFactory | None = None) -> ExportResult:
    """Export the logs `inputs` name (files, or folders of ``*.mcap``) to `options.output`."""
    o = options
    if o.box_format not in BOX_FORMATS:
        raise ExportError(f"box format {o.box_format!r} is not one of {', '.join(BOX_FORMATS)}")
    if o.shuffle_frames is not None and (isinstance(o.shuffle_frames, bool) or not isinstance(o.shuffle_frames, int)
                                         or o.shuffle_frames < 0):
        raise ExportError(f"the frame-shuffle seed must be an integer ≥ 0, not {o.shuffle_frames!r}")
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
    shards = _shard_plan(wanted, o.shard_size)
    with named_errors(o.output), atomic_folder(o.output) as folder:
        shard_stats = []
        for i, group in enumerate(shards):
            root = folder if o.shard_size is None else folder / shard_folder(i)
            part = ExportStats()
            with DatasetWriter(root, o.name or dataset_name(o.split), o.root if o.shard_size is None
                               else _join(o.root, shard_folder(i)), shuffle_seed=o.shuffle_frames,
                               box_format=o.box_format, arm_workspace=o.arm_workspace) as writer:
                # strict: the outputs run to their end and leave their pool as finished work; a
                # generator closed early counts as interrupted (its workers are stopped), and a
                # stopped idle worker can take the pool queue's lock with it
                for entry, out in zip(group, _outputs([e.log for e in group], root, o), strict=True):
                    tick(entry.steps)
                    if out.problem is not None:
                        if o.strict:
                            raise ExportError(f"{out.problem} (--strict stops on an unreadable log)")
                        logger.info("skipped %s", out.problem)
                        problems.append(out.problem)
                    part.merge(out.stats)
                    if out.lines is not None:
                        writer.append(out.lines)
                if o.shard_size is None:          # one folder: its stats are the run's
                    stats.merge(part)
                    result = stats.to_json(writer.images)
                    writer.finish(result)
                else:
                    writer.finish(part.to_json(writer.images))
                shard_stats.append((part, writer.images, writer.meta()))
        if o.shard_size is not None:          # stats.json aggregated over the shards
            for part, _, _ in shard_stats:
                stats.merge(part)
            result = stats.to_json(sum(n for _, n, _ in shard_stats))
            result["shards"] = [{"name": shard_folder(i), "samples": p.to_json(n)["samples"], "images": n}
                                for i, (p, n, _) in enumerate(shard_stats)]
            write_atomic(folder / STATS, pretty_json(result))
            meta: dict[str, Any] = {}
            for i, (_, _, m) in enumerate(shard_stats):
                for name, entry in m.items():
                    meta[f"{name}_{shard_folder(i)}"] = entry
            write_atomic(folder / META, pretty_json(meta))
    return ExportResult(o.output, result, problems)


def shard_folder(i: int) -> str:
    return f"shard-{i:05d}"


def _join(prefix: str | None, name: str) -> str:
    return name if not prefix else posixpath.join(prefix, name)


def _shard_plan(entries: Sequence[LogEntry], shard_size: int | None) -> list[list[LogEntry]]:
    """Episodes (in order) cut into shards of `shard_size` episodes; one group when None."""
    if shard_size is None:
        return [list(entries)]
    return [list(entries[i:i + shard_size]) for i in range(0, len(entries), shard_size)]
