"""What the layers of a view share, and the interface every layer implements.

A layer owns a group of entities (the head camera, the scene frames, the world, the
robot, the text, the scalars). The exporter calls `statics` once, `add` for every step
and `drain` after every batch of steps, and sends the chunks they return in that order;
a layer reports the parts of the log it found absent through `ViewContext.miss`, which
become the single "not shown" warning line.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from owmm_logs import cdr, contract
from owmm_logs.episode import EpisodeInfo, SceneFrame, Step
from owmm_logs.geometry import Intrinsics
from replayers.view.columns import CHUNK_BYTES, Archetype, Chunk, Series, Timelines
from replayers.view.overlay import ReplayLog, ReplayStep

# Colours, so that a reader learns them once: the logged answer, a replayed model's, the truth.
LOGGED = (255, 190, 0)
REPLAYED = (230, 40, 230)
TRUTH = (40, 210, 80)
NEUTRAL = (150, 150, 150)


@dataclass
class ViewContext:
    timelines: Timelines
    episode: EpisodeInfo
    scene_frames: list[SceneFrame]
    camera: Intrinsics | None               # the head camera's intrinsics (scene frames share them)
    topics: dict[str, str] = field(default_factory=dict)     # topic → ROS type, of the log
    replay: ReplayLog | None = None
    missing: dict[str, str] = field(default_factory=dict)   # part → what was looked for
    episode_messages: dict[str, list[Any]] = field(default_factory=dict)  # latched topics (e.g. /map)

    def miss(self, part: str, why: str) -> None:
        self.missing.setdefault(part, why)


MAX_MOTION_SAMPLES = 50
"""Base-pose samples drawn per step at most (a rosbag's 100 Hz tf is thinned evenly)."""


class StepView:
    """One step as the layers see it: the log's `Step`, its replay (if any) and the facts
    several layers need, computed once."""

    def __init__(self, step: Step, replay: ReplayStep | None) -> None:
        self.step = step
        self.replay = replay

    @property
    def index(self) -> int:
        return self.step.index

    @cached_property
    def rgb(self) -> cdr.ImageBytes | None:
        """The step's head-camera image (its first), its bytes viewed in place."""
        for m in self.step.messages:
            if m.topic == contract.RGB:
                view = cdr.compressed_image_view(m.data)
                if view is not None:
                    return view
                data, stamp = self.step.rgb_bytes, self.step.rgb_stamp_ns   # not plain CDR: decode it
                assert data is not None
                return cdr.ImageBytes(stamp if stamp is not None else m.log_time, self.step.camera_frame,
                                      memoryview(data), format=self.step.rgb_format or "")
        return None

    @cached_property
    def view_ns(self) -> int:
        """When the model's view was taken (the RGB stamp), else the step start."""
        return self.rgb.stamp_ns if self.rgb is not None else self.step.start_ns

    @cached_property
    def camera_pose(self) -> np.ndarray | None:
        """T_map_camera at the view (what `Step.camera_pose` gives, without decoding the image)."""
        frame = self.rgb.frame_id if self.rgb is not None and self.rgb.frame_id else contract.CAMERA_FRAME
        return self.step.tf.lookup(contract.MAP_FRAME, frame, self.view_ns)

    def stamp_of(self, topic: str) -> int:
        """Log time of the step's first message on `topic`, else the step start."""
        for m in self.step.messages:
            if m.topic == topic:
                return m.log_time
        return self.step.start_ns

    @cached_property
    def base_samples(self) -> list[tuple[int, np.ndarray]]:
        """(stamp, T_map_base) at the view and at every tf message of the step, in time order."""
        stamps = sorted({self.view_ns} | {m.log_time for m in self.step.messages if m.topic == contract.TF})
        if len(stamps) > MAX_MOTION_SAMPLES:
            keep = np.linspace(0, len(stamps) - 1, MAX_MOTION_SAMPLES).round().astype(int)
            stamps = [stamps[j] for j in keep]
        out = []
        for t in stamps:
            pose = self.step.tf.lookup(contract.MAP_FRAME, contract.BASE_FRAME, t)
            if pose is not None:
                out.append((t, pose))
        return out


class Layer:
    """A group of entities; subclasses fill `series` in `add` (one `Series` per entity)."""

    def __init__(self) -> None:
        self.series: dict[tuple[str, str, bool], Series] = {}

    def serie(self, path: str, archetype: Archetype, with_step: bool = True, fields: tuple[str, ...] = ()) -> Series:
        """The rows of `archetype` (e.g. ``rr.Boxes2D``) on entity `path` (an entity may hold several archetypes);
        `fields` are the ones every row has (see `Series`)."""
        key = (path, archetype.__name__, with_step)
        s = self.series.get(key)
        if s is None:
            s = self.series[key] = Series(path, archetype, with_step, fields)
        return s

    def statics(self, ctx: ViewContext) -> Iterable[Chunk]:
        return ()

    def add(self, ctx: ViewContext, view: StepView) -> None:
        raise NotImplementedError

    def drain(self, ctx: ViewContext) -> Iterable[Chunk]:
        for s in self.series.values():
            chunk = s.drain(ctx.timelines)
            if chunk is not None:
                yield chunk

    def drain_heavy(self, ctx: ViewContext) -> Iterable[Chunk]:
        """The entities already holding `CHUNK_BYTES` of images (between batches)."""
        for s in self.series.values():
            if s.nbytes >= CHUNK_BYTES:
                chunk = s.drain(ctx.timelines)
                if chunk is not None:
                    yield chunk

    def finish(self, ctx: ViewContext) -> None:
        """Called after the last step: report what the log lacked."""
