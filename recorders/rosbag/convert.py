"""`convert()`: one robot recording (ROS 1 or ROS 2 bag) → one episode log.

Two passes over the bag: pass 1 indexes every mapped topic (image stamps from their
headers, small topics decoded), the plan picks the steps and scene frames and pairs
each frame with depth, camera info, joint state and a tf pose; pass 2 fetches only the
chosen frames and writes the log. The per-frame work is thus proportional to what a
model will see, not to the size of the bag.

Partial input converts what it has and warns (or, with `strict`, raises before writing).
What cannot be converted at all — no camera stream — raises `NothingToConvertError`:
a log is a sequence of steps, and a step is a camera frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from owmm_logs.episode import EpisodeInfo
from owmm_logs.files import atomic_output, refuse_output
from recorders.rosbag.bag import Bag, open_bag
from recorders.rosbag.errors import ConvertError, StrictError
from recorders.rosbag.index import BagIndex, build_index
from recorders.rosbag.labels import Labels, load_labels
from recorders.rosbag.output import write_log
from recorders.rosbag.plan import NS, Plan, Tolerances, make_plan
from recorders.rosbag.progress import Bar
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
    progress: bool | None = None         # None: when stderr is a terminal
    overwrite: bool = False              # replace an existing output log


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

    def lines(self) -> list[str]:
        c, tol = self.counts, self.tolerances
        n = c.get("planned_steps", self.steps)
        out = [f"{self.output}: {self.steps} step(s) ({self.steps_mode}), {self.scene_frames} scene frame(s) "
               f"({self.scene_mode}) from {len(self.inputs)} {self.kind} input(s)"]
        out.append("  topics: " + ", ".join(f"{r}={t}" for r, t in sorted(self.topics.items())))
        if "depth_out_of_tolerance" in c:
            out.append(f"  depth paired within {tol['depth_s'] * 1e3:.0f} ms: "
                       f"{n - c['depth_out_of_tolerance']}/{n} step frame(s)")
        if "tf_out_of_tolerance" in c:
            posed = n - c.get("no_pose", 0)
            out.append(f"  camera pose from tf within {tol['tf_s'] * 1e3:.0f} ms: "
                       f"{posed - c['tf_out_of_tolerance']}/{n} step frame(s)")
        return out

    def to_json(self) -> dict[str, Any]:
        return {"output": str(self.output), "inputs": self.inputs, "format": self.kind, "steps": self.steps,
                "scene_frames": self.scene_frames, "steps_mode": self.steps_mode, "scene_mode": self.scene_mode,
                "topics": self.topics, "missing": self.missing, "tolerances": self.tolerances,
                "counts": self.counts, "warnings": self.warnings}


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
        task=opts.task or (labels.task if labels else None) or "",
        scene=opts.scene or (labels.scene if labels else None) or "real",
        robot=robot, source="rosbag", extra=extra)


def _bad_messages(ix: BagIndex) -> list[str]:
    return [f"{n} undecodable message(s) on {topic} skipped" for topic, n in sorted(ix.bad.items())]


def _strict(warnings: list[str]) -> None:
    if warnings:
        more = f" (and {len(warnings) - 1} more warning(s))" if len(warnings) > 1 else ""
        raise StrictError(f"--strict: {warnings[0]}{more}")


def convert(inputs: list[str | Path], output: str | Path, opts: ConvertOptions = ConvertOptions()) -> ConvertReport:
    """Convert the bag(s) `inputs` of one recording into the episode log `output`."""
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

    with open_bag(inputs) as bag, Bar(opts.progress) as bar:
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
    if stats.request_images_differ:
        warnings.append(f"{stats.request_images_differ} agent request(s) name image bytes the log does not "
                        "hold (the robot encoded them differently); `owmm check` reports them")
    return ConvertReport(out, [str(p) for p in inputs], bag.kind, stats.steps, stats.scene_frames,
                         plan.steps_mode, plan.scene_mode, dict(sorted(ix.topics.items())), plan.missing,
                         tol.to_json(), dict(sorted(plan.counts.items())), warnings)
