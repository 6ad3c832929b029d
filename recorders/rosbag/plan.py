"""Decide what the converted log holds, from the pass-1 index alone.

Which camera frames become steps and scene frames; for each, the depth image nearest
in time, the camera info and joint state nearest in time, and the camera pose in `map`
looked up in tf at the image stamp (interpolated). Every pairing is checked against a
stated tolerance and violations are counted, so the report can say how well the
recording's streams line up. Nothing is decoded here: pass 2 fetches the chosen images.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from owmm_logs import contract
from owmm_logs.agent.types import GroundTruth
from owmm_logs.episode import JointSample
from owmm_logs.geometry import Transform
from recorders.rosbag.errors import ConvertError, NothingToConvertError
from recorders.rosbag.index import BagIndex, FrameRef, RobotSceneFrame, parse_json
from recorders.rosbag.labels import Labels
from recorders.rosbag.messages import CameraModel
from recorders.rosbag.schedule import (
    DEFAULT_EVERY_S,
    DEFAULT_SCENE_FRAMES,
    NS,
    OUTSIDE_SLACK_NS,
    Schedule,
    nearest,
    pick,
)
from recorders.rosbag.topicmap import AGENT_ROLES, SENSOR_ROLES, TopicMap

MS = 1_000_000


@dataclass(frozen=True)
class Tolerances:
    """How far apart paired data may be before it counts as a violation."""
    depth_ns: int = 50 * MS      # RGB frame ↔ nearest depth image
    tf_ns: int = 100 * MS        # image stamp outside an edge's tf samples (extrapolation)

    def to_json(self) -> dict[str, float]:
        return {"depth_s": self.depth_ns / NS, "tf_s": self.tf_ns / NS}


@dataclass
class FramePlan:
    """One camera frame of the log and everything paired with it."""
    rgb: FrameRef
    frame_id: str                          # the camera frame (header + tf look-up)
    depth: FrameRef | None = None
    depth_skew_ns: int | None = None
    info: tuple[int, CameraModel] | None = None
    joints: JointSample | None = None
    pose: np.ndarray | None = None         # T_map_camera at the image stamp
    tf_gap_ns: int | None = None           # None: no pose
    transforms: list[Transform] = field(default_factory=list)

    @property
    def stamp_ns(self) -> int:
        return self.rgb.stamp_ns

    def sync(self) -> dict[str, object]:
        """The step record's account of how this frame was paired."""
        return {"rgb_stamp_ns": self.stamp_ns,
                "depth_stamp_ns": self.depth.stamp_ns if self.depth else None,
                "depth_skew_ns": self.depth_skew_ns,
                "tf_gap_ns": self.tf_gap_ns}


@dataclass
class StepPlan:
    frame: FramePlan
    agent: dict[str, tuple[int, str]] = field(default_factory=dict)   # role → (log time, text)
    label: GroundTruth | None = None


@dataclass
class Plan:
    steps: list[StepPlan]
    steps_mode: str
    scene_mode: str
    tour_frames: list[FramePlan] = field(default_factory=list)       # scene frames from the tour
    robot_frames: list[RobotSceneFrame] = field(default_factory=list)  # or the robot's own
    static: list[Transform] = field(default_factory=list)
    camera_frame: str = contract.CAMERA_FRAME
    warnings: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)                   # roles the bag lacks
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def scene_count(self) -> int:
        return len(self.robot_frames) if self.robot_frames else len(self.tour_frames)


def _ms(ns: int) -> str:
    return f"{ns / MS:.0f} ms" if ns < 10 * NS else f"{ns / NS:.1f} s"


class _Planner:
    def __init__(self, ix: BagIndex, tmap: TopicMap, tol: Tolerances, bag_start_ns: int) -> None:
        self.ix, self.tmap, self.tol, self.bag_start = ix, tmap, tol, bag_start_ns
        assert ix.rgb is not None
        self.rgb = ix.rgb
        self.camera_frame = tmap.camera_frame or self.rgb.frame_id or contract.CAMERA_FRAME
        self.warnings: list[str] = []
        self.has_pose = False
        self.static: list[Transform] = []
        self._resolve_map_frame()

    # --- tf: is the camera in the map at all? --------------------------------------
    def _resolve_map_frame(self) -> None:
        tf, cam, map_frame = self.ix.tf, self.camera_frame, self.tmap.map_frame
        self.static = list(tf.static_transforms)
        frames = tf.frames()
        if not frames:
            return          # no tf at all: reported as a missing topic
        if cam not in frames:
            self.warnings.append(f"camera frame {cam!r} is not in tf: frames have no camera pose "
                                 "(set [frames] camera in --map)")
            return
        root = tf.root(cam)
        if root != map_frame:
            if map_frame in frames:
                self.warnings.append(f"camera frame {cam!r} is not connected to {map_frame!r} in tf "
                                     f"(its tree's root is {root!r}): frames have no camera pose")
                return
            fallback = Transform(map_frame, root, np.eye(4))
            tf.add_static(fallback)
            self.static.append(fallback)
            self.warnings.append(f"tf has no {map_frame!r} frame: poses are in {root!r} "
                                 f"({map_frame} = {root})")
        self.has_pose = True

    # --- one frame ------------------------------------------------------------------
    def frame(self, ref: FrameRef, with_depth: bool = True) -> FramePlan:
        ix = self.ix
        fp = FramePlan(ref, self.camera_frame)
        t = ref.stamp_ns
        if with_depth and ix.depth is not None and ix.depth.frames:
            d = ix.depth.frames[nearest(ix.depth.stamps, t)]
            fp.depth, fp.depth_skew_ns = d, abs(d.stamp_ns - t)
        if ix.camera_info:
            fp.info = ix.camera_info[nearest(ix.info_stamps, t)]
        if ix.joints:
            fp.joints = ix.joints[nearest(ix.joint_stamps, t)]
        if ix.tf.frames():
            buf = ix.tf.buffer_at(t)
            fp.transforms = ix.tf.dynamic_at(t, buf)
            if self.has_pose:
                look = ix.tf.lookup(self.tmap.map_frame, self.camera_frame, t, buf)
                fp.pose, fp.tf_gap_ns = look.matrix, look.gap_ns
        return fp

    # --- steps ----------------------------------------------------------------------
    def agent_steps(self) -> list[StepPlan]:
        requests = self.ix.agent.get("request") or []
        if not requests:
            raise ConvertError(f"--steps agent: the bag has no agent requests "
                               f"({self.tmap.describe('request')}); use --steps every:SECONDS")
        stamps = self.rgb.stamps
        steps = []
        incomplete = 0
        for k, (rt, text) in enumerate(requests):
            until = requests[k + 1][0] if k + 1 < len(requests) else None
            agent = {"request": (rt, text)}
            for role in AGENT_ROLES[1:]:
                hit = next(((t, s) for t, s in self.ix.agent.get(role, ()) if t >= rt and (until is None or t < until)),
                           None)
                if hit is not None:
                    agent[role] = hit
            incomplete += not {"response", "action"} <= set(agent)
            steps.append(StepPlan(self.frame(self.rgb.frames[self._ego_index(text, rt, stamps)]), agent))
        if incomplete:
            self.warnings.append(f"{incomplete} of {len(requests)} agent request(s) have no recorded "
                                 "response or action before the next request")
        return steps

    def _ego_index(self, request_text: str, request_ns: int, stamps: list[int]) -> int:
        """The frame the request was made from: the ego image it names by stamp, else the
        last frame before the request."""
        rec = parse_json(request_text) or {}
        imgs = [im for im in rec.get("images") or [] if isinstance(im, dict)]
        ego = [im for im in imgs if im.get("role") == "ego"] or imgs[-1:]
        for im in ego:
            s = im.get("stamp_ns")
            if isinstance(s, int):
                i = nearest(stamps, s)
                if stamps[i] == s:
                    return i
        i = bisect.bisect_right(stamps, request_ns) - 1
        return i if i >= 0 else nearest(stamps, request_ns)

    def keyframe_steps(self, sched: Schedule) -> tuple[list[StepPlan], int]:
        stamps = self.rgb.stamps
        targets = sched.targets(stamps[0], stamps[-1], self.bag_start)
        chosen, skipped = pick(stamps, targets, OUTSIDE_SLACK_NS if sched.kind == "times" else None)
        return [StepPlan(self.frame(self.rgb.frames[i])) for i in chosen], skipped

    # --- scene frames ---------------------------------------------------------------
    def tour_frames(self, sched: Schedule) -> tuple[list[FramePlan], int]:
        if not self.has_pose:
            return [], 0
        frames = self.rgb.frames
        cov = self.ix.tf.coverage(self.camera_frame)
        if cov is not None:
            lo, hi = cov[0] - self.tol.tf_ns, cov[1] + self.tol.tf_ns
            frames = [f for f in frames if lo <= f.stamp_ns <= hi]
        if not frames:
            self.warnings.append("no camera frame lies within the tf data: no scene frames")
            return [], 0
        stamps = [f.stamp_ns for f in frames]
        targets = sched.targets(stamps[0], stamps[-1], self.bag_start)
        chosen, skipped = pick(stamps, targets, OUTSIDE_SLACK_NS if sched.kind == "times" else None)
        return [self.frame(frames[i], with_depth=False) for i in chosen], skipped


def _map_hint(tmap: TopicMap, ix: BagIndex) -> str:
    """How to point the conversion at the camera: a --map file, or what the given one lacked."""
    if not tmap.file:
        return " (map the camera with --map MAP.toml)"
    if "rgb" in ix.ignored:
        lack = "an rgb topic of an image type"
    elif "rgb" in tmap.file_roles:
        lack = f"an rgb topic the bag has: its topics.rgb is {tmap.describe('rgb')}"
    else:
        lack = f"a topics.rgb entry, and the {tmap.name.split('+', 1)[0]} profile's camera topics are not in the bag"
    return f" (--map {tmap.file} lacks {lack}; set topics.rgb to the bag's camera topic)"


def make_plan(ix: BagIndex, tmap: TopicMap, steps: Schedule, scene: Schedule, tol: Tolerances,
              bag_start_ns: int, bag_topics: list[str], labels: Labels | None = None) -> Plan:
    """The conversion plan; NothingToConvertError when there is no camera stream."""
    _require_camera(ix, tmap, bag_topics)
    p = _Planner(ix, tmap, tol, bag_start_ns)
    step_plans, skipped, steps_mode = _plan_steps(p, ix, steps)
    plan = Plan(step_plans, steps_mode, scene.text, static=p.static, camera_frame=p.camera_frame)
    plan.counts["planned_steps"] = len(step_plans)
    plan.counts["skipped_step_times"] = skipped
    if skipped:
        plan.warnings.append(f"{skipped} step time(s) lie outside the camera's time range: skipped")
    _plan_scene(plan, p, ix, scene)
    if steps_mode == "agent" and plan.scene_count == 0:
        plan.warnings.append("agent steps without scene frames: the log's requests name images it lacks")
    plan.warnings[:0] = p.warnings
    _note_missing(plan, ix, tmap)
    _count_violations(plan, tol, ix)
    if labels is not None:
        labels.check_fits(len(plan.steps), plan.scene_count)
        for i, st in enumerate(plan.steps):
            st.label = labels.steps.get(i)
    return plan


def _require_camera(ix: BagIndex, tmap: TopicMap, bag_topics: list[str]) -> None:
    """NothingToConvertError unless the bag has a camera stream with a decodable frame."""
    if ix.rgb is None:
        why = f"; {ix.ignored['rgb']}" if "rgb" in ix.ignored else ""
        raise NothingToConvertError(
            f"nothing to convert: no camera topic ({tmap.describe('rgb')}){why}; "
            f"the bag has {', '.join(sorted(bag_topics)) or 'no topics'}{_map_hint(tmap, ix)}")
    if not ix.rgb.frames:
        raise NothingToConvertError(f"nothing to convert: {ix.rgb.topic} has no decodable frame")


def _plan_steps(p: _Planner, ix: BagIndex, steps: Schedule) -> tuple[list[StepPlan], int, str]:
    """The steps (the agent's own, or keyframes on the schedule), how many step times were
    skipped, and the steps' mode; NothingToConvertError when none is left."""
    has_agent = bool(ix.agent.get("request"))
    if steps.kind == "agent" or (steps.kind == "auto" and has_agent):
        step_plans, skipped, steps_mode = p.agent_steps(), 0, "agent"
    else:
        sched = steps if steps.kind != "auto" else Schedule("every", f"every:{DEFAULT_EVERY_S:g}",
                                                              seconds=DEFAULT_EVERY_S)
        (step_plans, skipped), steps_mode = p.keyframe_steps(sched), sched.text
    if not step_plans:
        raise NothingToConvertError(f"nothing to convert: no camera frame matches --steps {steps.text}")
    return step_plans, skipped, steps_mode


def _plan_scene(plan: Plan, p: _Planner, ix: BagIndex, scene: Schedule) -> None:
    """The scene frames: the bag's recorded ones, or frames of the robot's tour on the schedule."""
    if scene.kind == "auto" and ix.scene_frames:
        plan.robot_frames, plan.scene_mode = list(ix.scene_frames), "recorded"
        return
    sched = scene if scene.kind != "auto" else Schedule("spread", f"spread:{DEFAULT_SCENE_FRAMES}",
                                                          count=DEFAULT_SCENE_FRAMES)
    plan.tour_frames, sk = p.tour_frames(sched)
    plan.scene_mode = sched.text
    plan.counts["skipped_scene_times"] = sk
    if sk:
        plan.warnings.append(f"{sk} scene-frame time(s) lie outside the posed camera frames: skipped")
    if not plan.tour_frames and ix.rgb is not None and ix.rgb.frames and not p.has_pose:
        plan.warnings.append("no camera pose in tf: the log has no scene frames")


def _note_missing(plan: Plan, ix: BagIndex, tmap: TopicMap) -> None:
    """The sensor roles the bag lacks, named in the first warning."""
    plan.missing = [r for r in SENSOR_ROLES if r not in ix.topics]
    if plan.missing:
        plan.warnings.insert(0, "the bag lacks " + "; ".join(
            f"{r} ({ix.ignored[r] if r in ix.ignored else tmap.describe(r)})" for r in plan.missing)
            + ": converted without " + ("it" if len(plan.missing) == 1 else "them"))


def _count_violations(plan: Plan, tol: Tolerances, ix: BagIndex) -> None:
    frames = [s.frame for s in plan.steps]
    n = len(frames)
    c = plan.counts
    if ix.depth is not None:
        skews = [f.depth_skew_ns for f in frames if f.depth_skew_ns is not None]
        bad = [s for s in skews if s > tol.depth_ns]
        c["depth_out_of_tolerance"] = len(bad)
        if bad:
            plan.warnings.append(f"depth: {len(bad)} of {n} step frame(s) have no depth image within "
                                 f"{_ms(tol.depth_ns)} (worst {_ms(max(bad))}); the nearest is used")
    if ix.tf.frames():
        gaps = [f.tf_gap_ns for f in frames if f.tf_gap_ns is not None]
        bad = [g for g in gaps if g > tol.tf_ns]
        c["tf_out_of_tolerance"] = len(bad)
        c["no_pose"] = sum(1 for f in frames if f.pose is None)
        if bad:
            plan.warnings.append(f"tf: {len(bad)} of {n} step frame(s) lie more than {_ms(tol.tf_ns)} "
                                 f"outside the tf data (worst {_ms(max(bad))}); the nearest sample is used")
        scene_bad = [f for f in plan.tour_frames if f.tf_gap_ns is not None and f.tf_gap_ns > tol.tf_ns]
        c["scene_tf_out_of_tolerance"] = len(scene_bad)
