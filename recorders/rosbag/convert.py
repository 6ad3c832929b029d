"""`convert()`: one robot recording (ROS 1 or ROS 2 bag) → one episode log.

Two passes over the bag: pass 1 indexes every mapped topic (image stamps from their
headers, small topics decoded), the plan picks the steps and scene frames and pairs
each frame with depth, camera info, joint state and a tf pose; pass 2 fetches only the
chosen frames and writes the log. The per-frame work is thus proportional to what a
model will see, not to the size of the bag.

Partial input converts what it has and warns (or, with `strict`, raises before writing).
What cannot be converted at all — no camera stream — raises `NothingToConvertError`:
a log is a sequence of steps, and a step is a camera frame.

A recording that is an owmm log (its episode record in MCAP metadata or on
/owmm/episode: the log itself, or the ROS 1 / ROS 2 bag a ROS tool made of it) is
restored instead, message for message (`restore`). Either way the report lists the
topics left out, and the output is checked against the contract (`check`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from owmm_logs import contract
from owmm_logs.check import check_log
from owmm_logs.episode import EpisodeInfo
from owmm_logs.files import atomic_output, refuse_output
from owmm_logs.jobs import ProgressCallback
from recorders.rosbag.bag import Bag, open_bag
from recorders.rosbag.errors import ConvertError, StrictError
from recorders.rosbag.index import BagIndex, build_index, parse_json
from recorders.rosbag.labels import Labels, load_labels
from recorders.rosbag.output import write_log
from recorders.rosbag.plan import NS, Plan, Tolerances, make_plan
from recorders.rosbag.progress import Bar
from recorders.rosbag.restore import RestoreStats, Source, find_source, restore
from recorders.rosbag.schedule import MAX_SECONDS, parse_scene_frames, parse_steps
from recorders.rosbag.topicmap import load_topic_map


@dataclass(frozen=True)
class ConvertOptions:
    """Everything `owmm convert` takes besides its inputs and output."""
    profile: str = "fetch"
    topic_map: Path | None = None
    steps: str = "auto"
    scene_frames: str = "auto"
    labels: Path | None = None
    task: str | None = None
    episode_id: str | None = None
    scene: str | None = None
    depth_tolerance_s: float = 0.05
    tf_tolerance_s: float = 0.1
    strict: bool = False
    progress: bool | None = None         # False: report no progress (not even to `convert`'s callback)
    overwrite: bool = False              # replace an existing output log
    check: bool = True                   # check the output against the contract


@dataclass
class ConvertReport:
    """What a conversion did; `lines()` for people, `to_json()` for scripts."""
    output: Path
    inputs: list[str]
    kind: str
    steps: int
    scene_frames: int
    steps_mode: str
    scene_mode: str
    topics: dict[str, str]
    missing: list[str]
    tolerances: dict[str, float]
    counts: dict[str, int]
    warnings: list[str] = field(default_factory=list)
    mode: str = "convert"                # "convert" (sampled from a recording) | "restore" (an owmm log)
    ignored_topics: dict[str, str] = field(default_factory=dict)   # bag topic → why it was left out
    check: list[str] | None = None       # `owmm check` violations of the output (None: not checked)

    def lines(self) -> list[str]:
        c, tol = self.counts, self.tolerances
        n = c.get("planned_steps", self.steps)
        out = [f"{self.output}: {self.steps} step(s) ({self.steps_mode}), {self.scene_frames} scene frame(s) "
               f"({self.scene_mode}) from {len(self.inputs)} {self.kind} input(s)"]
        if self.mode == "restore":
            records = "its metadata records" if c.get("records_from_metadata") else "/owmm/episode and /owmm/result"
            out.append(f"  restored the owmm episode from {records}: {c.get('messages', 0)} message(s) of "
                       f"{len(self.topics)} contract topic(s), at their own times")
        else:
            out.append("  topics: " + ", ".join(f"{r}={t}" for r, t in sorted(self.topics.items())))
        if self.ignored_topics:
            out.append(f"  ignored {len(self.ignored_topics)} topic(s): " + "; ".join(
                f"{t} ({why})" for t, why in sorted(self.ignored_topics.items())))
        if "depth_out_of_tolerance" in c:
            out.append(f"  depth paired within {tol['depth_s'] * 1e3:.0f} ms: "
                       f"{n - c['depth_out_of_tolerance']}/{n} step frame(s)")
        if "tf_out_of_tolerance" in c:
            posed = n - c.get("no_pose", 0)
            out.append(f"  camera pose from tf within {tol['tf_s'] * 1e3:.0f} ms: "
                       f"{posed - c['tf_out_of_tolerance']}/{n} step frame(s)")
        if self.check is not None:
            out.append("  owmm check: ok" if not self.check else
                       f"  owmm check: {len(self.check)} violation(s): " + "; ".join(self.check[:5])
                       + (" …" if len(self.check) > 5 else ""))
        return out

    def to_json(self) -> dict[str, Any]:
        return {"output": str(self.output), "inputs": self.inputs, "format": self.kind, "steps": self.steps,
                "scene_frames": self.scene_frames, "steps_mode": self.steps_mode, "scene_mode": self.scene_mode,
                "topics": self.topics, "missing": self.missing, "tolerances": self.tolerances,
                "counts": self.counts, "warnings": self.warnings, "mode": self.mode,
                "ignored_topics": self.ignored_topics, "check": self.check}


def _episode_info(opts: ConvertOptions, labels: Labels | None, bag: Bag, ix: BagIndex, plan: Plan,
                  robot: str, profile: str, tol: Tolerances) -> EpisodeInfo:
    first = bag.paths[0]
    extra: dict[str, Any] = {
        "bag": {"format": bag.kind, "files": [p.name for p in bag.paths], "start_ns": bag.start_ns,
                "end_ns": bag.end_ns, "messages": bag.message_count},
        "topics": dict(sorted(ix.topics.items())),
        "streams": {k: s.desc for k, s in (("rgb", ix.rgb), ("depth", ix.depth)) if s is not None},
        "conversion": {"profile": profile, "steps": plan.steps_mode, "scene_frames": plan.scene_mode,
                       "tolerances": tol.to_json(), "counts": dict(sorted(plan.counts.items())),
                       "missing": plan.missing, "warnings": plan.warnings},
    }
    if ix.camera_info:
        m = ix.camera_info[0][1]
        extra["camera"] = {"width": m.width, "height": m.height, "hfov_deg": m.hfov_deg, "frame_id": m.frame_id}
    return EpisodeInfo(
        episode_id=opts.episode_id or (labels.episode_id if labels else None) or (first.stem or first.name),
        task=opts.task or (labels.task if labels else None) or _recorded_task(ix),
        scene=opts.scene or (labels.scene if labels else None) or "real",
        robot=robot, source="rosbag", extra=extra)


def _recorded_task(ix: BagIndex) -> str:
    """The task the robot's agent was given: every request record names it."""
    for _t, text in ix.agent.get("request") or ():
        task = (parse_json(text) or {}).get("task")
        if isinstance(task, str) and task:
            return task
    return ""


def _ignored_topics(bag: Bag, ix: BagIndex) -> dict[str, str]:
    """Bag topics the conversion did not use, and why."""
    used = set(ix.topics.values())
    why: dict[str, str] = {}
    for role, text in ix.ignored.items():       # "TOPIC is TYPE, not …": a candidate of the wrong type
        topic, _, rest = text.partition(" ")
        why.setdefault(topic, f"{rest} (role {role})")
    for t in _REDRAWN:
        why.setdefault(t, "the writer draws it again from the converted steps")
    return {t: why.get(t, f"{bag.msgtype(t)}: no role in the topic map")
            for t in sorted(bag.topics) if t not in used}


# The decision overlay is derived from each step's action; the writer redraws it.
_REDRAWN = (contract.ANNOTATIONS, contract.MARKERS)


def _bad_messages(ix: BagIndex) -> list[str]:
    return [f"{n} undecodable message(s) on {topic} skipped" for topic, n in sorted(ix.bad.items())]


def _strict(warnings: list[str]) -> None:
    if warnings:
        more = f" (and {len(warnings) - 1} more warning(s))" if len(warnings) > 1 else ""
        raise StrictError(f"--strict: {warnings[0]}{more}")


def convert(inputs: list[str | Path], output: str | Path, opts: ConvertOptions = ConvertOptions(),
            progress: ProgressCallback | None = None) -> ConvertReport:
    """Convert the bag(s) `inputs` of one recording into the episode log `output`;
    `progress` gets each phase's progress (unless `opts.progress` is False)."""
    out = Path(output)
    steps, scene = parse_steps(opts.steps), parse_scene_frames(opts.scene_frames)
    tmap = load_topic_map(opts.profile, opts.topic_map)
    labels = load_labels(opts.labels) if opts.labels is not None else None
    for name, v in (("--depth-tolerance", opts.depth_tolerance_s), ("--tf-tolerance", opts.tf_tolerance_s)):
        if not 0 <= v <= MAX_SECONDS:
            raise ConvertError(f"{name} must be ≥ 0 seconds (and at most {MAX_SECONDS:.0f}), got {v}")
    tol = Tolerances(int(round(opts.depth_tolerance_s * NS)), int(round(opts.tf_tolerance_s * NS)))
    if out.is_dir():
        raise ConvertError(f"{out}: is a directory; give the output log's file name (OUT.mcap)")
    if any(Path(p).resolve() == out.resolve() for p in inputs):
        raise ConvertError(f"{out}: the output would overwrite an input")
    refuse_output(out, inputs=[Path(p) for p in inputs], overwrite=opts.overwrite, what="log")

    with open_bag(inputs) as bag, Bar(progress if opts.progress is not False else None) as bar:
        source = find_source(bag) if _may_restore(opts) else None
        if source is not None:
            report = _restore(bag, source, out, opts, bar, [str(p) for p in inputs], tol)
            return _checked(report, opts)
        ix = build_index(bag, tmap, bar)
        plan = make_plan(ix, tmap, steps, scene, tol, bag.start_ns, list(bag.topics), labels)
        warnings = plan.warnings + _bad_messages(ix)
        if opts.strict:
            _strict(warnings)
        info = _episode_info(opts, labels, bag, ix, plan, tmap.robot, tmap.name, tol)
        with atomic_output(out, overwrite=opts.overwrite) as part:
            with bar.task("writing", len(plan.steps) + plan.scene_count) as advance:
                stats = write_log(part, info, bag, ix, plan, advance,
                                  {"conversion_warnings": len(warnings)})
            if opts.strict:
                _strict(stats.warnings)
    warnings += stats.warnings
    ignored = _ignored_topics(bag, ix)
    if stats.request_images_differ:
        warnings.append(f"{stats.request_images_differ} agent request(s) name image bytes the log does not "
                        "hold (the robot encoded them differently); `owmm check` reports them")
    report = ConvertReport(out, [str(p) for p in inputs], bag.kind, stats.steps, stats.scene_frames,
                           plan.steps_mode, plan.scene_mode, dict(sorted(ix.topics.items())), plan.missing,
                           tol.to_json(), dict(sorted(plan.counts.items())), warnings,
                           ignored_topics=ignored)
    return _checked(report, opts)


def _may_restore(opts: ConvertOptions) -> bool:
    """An owmm log is restored unless the options ask for a sampled conversion."""
    return (opts.steps == "auto" and opts.scene_frames == "auto" and opts.labels is None
            and opts.topic_map is None)


def _restore(bag: Bag, source: Source, out: Path, opts: ConvertOptions, bar: Bar, inputs: list[str],
             tol: Tolerances) -> ConvertReport:
    with atomic_output(out, overwrite=opts.overwrite) as part:
        with bar.task("restoring", sum(int(c.msgcount) for c in bag.topics.get(contract.STEP, ()))) as advance:
            _info, stats = _restore_into(bag, source, part, opts, advance)
        if opts.strict:
            _strict(stats.warnings)
    counts = {"messages": sum(stats.messages.values()), **{f"messages:{t}": n for t, n in sorted(stats.messages.items())},
              "outside_steps": sum(stats.outside_steps.values()),
              "records_from_metadata": int(source.records_from == "metadata")}
    return ConvertReport(out, inputs, bag.kind, stats.steps, stats.scene_frames, "restored", "restored",
                         {t: t for t in sorted(stats.messages)}, [], tol.to_json(), counts, stats.warnings,
                         mode="restore", ignored_topics=stats.ignored)


def _restore_into(bag: Bag, source: Source, part: Path, opts: ConvertOptions,
                  advance: Callable[[int], None]) -> tuple[EpisodeInfo, RestoreStats]:
    if any(v is not None for v in (opts.task, opts.episode_id, opts.scene)):
        # --task / --episode-id / --scene still say what the episode is
        try:
            info = EpisodeInfo.from_metadata(source.episode)
            ep = replace(info, task=_given(opts.task, info.task), episode_id=_given(opts.episode_id, info.episode_id),
                         scene=_given(opts.scene, info.scene)).to_metadata()
        except (KeyError, ValueError) as e:
            raise ConvertError(f"{bag.label}: malformed owmm.episode record ({e})") from None
        source = Source(ep, source.result, source.records_from)
    return restore(bag, source, part, advance)


def _given(option: str | None, logged: str) -> str:
    """An option the command line gave, else what the log says."""
    return option if option is not None else logged


def _checked(report: ConvertReport, opts: ConvertOptions) -> ConvertReport:
    """The report with `owmm check`'s verdict on the output (`owmm convert` exits 1 on a violation)."""
    if opts.check:
        report.check = [str(v) for v in check_log(report.output)]
    return report
