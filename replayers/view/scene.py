"""The pre-mapped scene frames (Image-1 … Image-N): each posed in 3D with its frustum and
image, and marked on the steps whose answer retrieves it.

The frames are static; what changes per step is which one is retrieved: its frustum turns
the logged answer's colour (a replayed model's colour when only the replay retrieves it)
and its image gets a frame drawn around it, one per answer.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import rerun as rr

from owmm_logs import contract
from owmm_logs.geometry import Intrinsics
from replayers.view import entities as E
from replayers.view.camera import BOX_FIELDS, media_type, pose_fields
from replayers.view.columns import Chunk, Timelines
from replayers.view.context import (
    LOGGED,
    NEUTRAL,
    REPLAYED,
    Layer,
    StepView,
    ViewContext,
)

IMAGE_PLANE_M = 0.4       # frustum depth in the 3D view
_WIDTH = {True: 0.02, False: 0.004}


def retrieved_frame(action: Mapping[str, Any] | None) -> int | None:
    """The frame index an action retrieves (valid `search_scene_frame` answers only)."""
    if not action or action.get("kind") != contract.ACTIONS[0] or not action.get("valid"):
        return None
    frame = action.get("frame")
    return int(frame) if isinstance(frame, int) else None


class SceneLayer(Layer):
    def __init__(self) -> None:
        super().__init__()
        self.sizes: dict[int, tuple[int, int]] = {}

    def _intrinsics(self, ctx: ViewContext, index: int) -> Intrinsics:
        frame = next(f for f in ctx.scene_frames if f.index == index)
        h, w = frame.rgb.shape[:2] if ctx.camera is None else (ctx.camera.height, ctx.camera.width)
        if ctx.camera is not None and (ctx.camera.width, ctx.camera.height) == (w, h):
            return ctx.camera
        return Intrinsics.from_fov(w, h, 90.0)

    def statics(self, ctx: ViewContext) -> Iterable[Chunk]:
        if not ctx.scene_frames:
            ctx.miss("scene frames", contract.SCENE_IMAGES)
            return
        for f in ctx.scene_frames:
            k = self._intrinsics(ctx, f.index)
            self.sizes[f.index] = (k.width, k.height)
            translation, quaternion = pose_fields(f.pose)
            yield Timelines.static(
                E.scene_frame(f.index),
                rr.Transform3D(translation=translation, quaternion=rr.Quaternion(xyzw=quaternion)),
                rr.Pinhole(image_from_camera=k.matrix(), resolution=[k.width, k.height],
                           image_plane_distance=IMAGE_PLANE_M))
            yield Timelines.static(E.scene_image(f.index),
                                   rr.EncodedImage(contents=f.data, media_type=media_type(f.format, f.data)))

    def add(self, ctx: ViewContext, view: StepView) -> None:
        step, replay = view.step, view.replay
        if not ctx.scene_frames:
            return
        i = step.index
        t = view.stamp_of(contract.ACTION)
        logged = retrieved_frame(step.action)
        replayed = retrieved_frame(replay.action) if replay is not None else None
        for f in ctx.scene_frames:
            k = self.sizes[f.index]
            on = f.index in (logged, replayed)
            colour = LOGGED if f.index == logged else (REPLAYED if f.index == replayed else NEUTRAL)
            self.serie(E.scene_frame(f.index), rr.Pinhole).add(i, t, 1, color=[colour], line_width=[_WIDTH[on]])
            self._frame(E.scene_retrieved(f.index), i, t, k, f.index == logged, "retrieved", LOGGED, 0)
            if ctx.replay is not None:
                self._frame(E.scene_replay_retrieved(f.index), i, t, k, f.index == replayed,
                            replay.model if replay is not None else "", REPLAYED, 4)

    def _frame(self, path: str, step: int, t: int, size: tuple[int, int], on: bool, label: str,
               colour: tuple[int, int, int], inset: float) -> None:
        s = self.serie(path, rr.Boxes2D, fields=BOX_FIELDS)
        if not on:
            s.clear(step, t)
            return
        w, h = size
        s.add(step, t, 1, centers=[[w / 2, h / 2]], half_sizes=[[w / 2 - inset, h / 2 - inset]],
              labels=[label], colors=[colour])
