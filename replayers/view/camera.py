"""The head camera: what the robot saw at each step, and where the model pointed in it.

Entities under `entities.EGO`: the camera's pose and pinhole, the RGB bytes the model was
sent (passed through as an EncodedImage, never re-encoded), the depth image (passed
through as 16-bit millimetres or 32-bit metres), and on the image the action's box, its
back-projected target pixel, the ground-truth box and, with a replay, the replayed box
labelled with the model id. A step without a box clears the box, so a box never lingers
onto a step it does not belong to.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np
import rerun as rr

from owmm_logs import cdr, contract, rosmsg
from owmm_logs.agent.backproject import norm_to_pixel
from owmm_logs.episode import Step
from owmm_logs.geometry import matrix_to_quat
from replayers.view import entities as E
from replayers.view.context import LOGGED, REPLAYED, TRUTH, Layer, StepView, ViewContext

BOX_FIELDS = ("centers", "half_sizes", "labels", "colors")
IMAGE_PLANE_M = 0.5       # frustum depth of the head camera in the 3D view
_PNG = b"\x89PNG"
_JPEG = b"\xff\xd8"


def media_type(fmt: str | None, data: bytes) -> str:
    """The MIME type of an encoded image, from its ROS `format` string or its magic bytes."""
    f = (fmt or "").lower()
    if data.startswith(_PNG) or ("png" in f and not data.startswith(_JPEG)):
        return "image/png"
    if data.startswith(_JPEG) or "jpeg" in f or "jpg" in f:
        return "image/jpeg"
    return "image/png"


def pose_fields(t: np.ndarray) -> tuple[list[float], list[float]]:
    """(translation, quaternion xyzw) of a 4×4 pose."""
    return [float(v) for v in t[:3, 3]], list(matrix_to_quat(t[:3, :3]))


def box_fields(box: Sequence[float], size: tuple[int, int]) -> tuple[list[float], list[float]]:
    """(centre, half size) in pixels of a 0–1000 xyxy box on an image of `size` (W, H)."""
    x1, y1 = norm_to_pixel(box[0], box[1], size)
    x2, y2 = norm_to_pixel(box[2], box[3], size)
    return [(x1 + x2) / 2, (y1 + y2) / 2], [abs(x2 - x1) / 2, abs(y2 - y1) / 2]


def target_pixel(action: Mapping[str, Any] | None) -> list[float] | None:
    target = action.get("target") if action else None
    pixel = target.get("pixel") if isinstance(target, Mapping) else None
    try:
        return [float(pixel[0]), float(pixel[1])] if pixel else None
    except (TypeError, ValueError, IndexError, KeyError):
        return None


_RAW_DEPTH: dict[str, tuple[Literal["U16", "F32"], int, float]] = {
    "16UC1": ("U16", 2, 1000.0), "mono16": ("U16", 2, 1000.0), "32FC1": ("F32", 4, 1.0)}
"""Depth encodings passed through as they are: channel type, bytes per pixel, units per metre."""


def _depth(step: Step) -> tuple[memoryview | bytes, rr.components.ImageFormat, float] | None:
    """The step's depth image as (buffer, format, meter), the pixels untouched when they are
    little-endian 16UC1 or 32FC1 rows without padding (else converted to float metres)."""
    msgs = step.topic_messages(contract.DEPTH)
    if not msgs:
        return None
    view = cdr.image_view(msgs[0].data)
    raw = _RAW_DEPTH.get(view.encoding) if view is not None else None
    if view is not None and raw is not None and not view.bigendian and view.step == view.width * raw[1] \
            and len(view.data) == view.step * view.height:
        return view.data, _format(view.width, view.height, raw[0]), raw[2]
    msg = rosmsg.deserialize(msgs[0].data, contract.TOPICS[contract.DEPTH].type)
    metres = rosmsg.depth_to_metres(msg)
    return metres.tobytes(), _format(int(msg.width), int(msg.height), "F32"), 1.0


_FORMATS: dict[tuple[int, int, str], rr.components.ImageFormat] = {}


def _format(width: int, height: int, channel: Literal["U16", "F32"]) -> rr.components.ImageFormat:
    """A depth image's format (one object per size and type: every step shares it)."""
    key = (width, height, channel)
    f = _FORMATS.get(key)
    if f is None:
        f = _FORMATS[key] = rr.components.ImageFormat(width=width, height=height, channel_datatype=channel)
    return f


class CameraLayer(Layer):
    def __init__(self) -> None:
        super().__init__()
        self.seen: set[str] = set()

    def _box(self, path: str, step: int, t: int, box: Sequence[float] | None, size: tuple[int, int] | None,
             label: str, colour: tuple[int, int, int]) -> None:
        s = self.serie(path, rr.Boxes2D, fields=BOX_FIELDS)
        # A logged record is data: a box that is not four numbers is shown as no box.
        if (box is None or size is None or not isinstance(box, (list, tuple)) or len(box) != 4
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in box)):
            s.clear(step, t)
            return
        centre, half = box_fields(box, size)
        s.add(step, t, 1, centers=[centre], half_sizes=[half], labels=[label], colors=[colour])

    def _point(self, path: str, step: int, t: int, pixel: list[float] | None, colour: tuple[int, int, int]) -> None:
        s = self.serie(path, rr.Points2D, fields=("positions", "colors", "radii"))
        if pixel is None:
            s.clear(step, t)
        else:
            s.add(step, t, 1, positions=[pixel], colors=[colour], radii=[4.0])

    def add(self, ctx: ViewContext, view: StepView) -> None:
        step, replay = view.step, view.replay
        k, i = step.intrinsics, step.index
        t = view.view_ns
        pose = view.camera_pose
        if pose is not None:
            self.seen.add("pose")
            translation, quaternion = pose_fields(pose)
            self.serie(E.EGO, rr.Transform3D).add(i, t, 1, translation=[translation], quaternion=[quaternion])
        if k is not None:
            self.seen.add("intrinsics")
            self.serie(E.EGO, rr.Pinhole).add(
                i, t, 1, image_from_camera=[k.matrix()], resolution=[[k.width, k.height]],
                image_plane_distance=[IMAGE_PLANE_M])
        size = (k.width, k.height) if k is not None else (
            (ctx.camera.width, ctx.camera.height) if ctx.camera is not None else None)

        image = view.rgb
        rgb = self.serie(E.EGO_RGB, rr.EncodedImage, fields=("blob", "media_type"))
        if image is None:
            rgb.clear(i, t)
        else:
            self.seen.add("rgb")
            rgb.add(i, t, 1, blob=[image.data], media_type=[media_type(image.format, bytes(image.data[:4]))])
        depth = _depth(step)
        ds = self.serie(E.EGO_DEPTH, rr.DepthImage, fields=("buffer", "format", "meter"))
        if depth is None:
            ds.clear(i, t)
        else:
            self.seen.add("depth")
            ds.add(i, t, 1, buffer=[depth[0]], format=[depth[1]], meter=[depth[2]])

        action = step.action
        box = action.get("box") if action else None
        label = "" if not action else str(action.get("kind") or "?") + ("" if action.get("valid") else " (invalid)")
        self._box(E.EGO_ACTION, i, t, box, size, label, LOGGED)
        self._point(E.EGO_TARGET, i, t, target_pixel(action), LOGGED)
        gt = step.ground_truth
        self._box(E.EGO_TRUTH, i, t, gt.box if gt is not None else None, size, "ground truth", TRUTH)
        if ctx.replay is not None:
            ra = replay.action if replay is not None else None
            self._box(E.EGO_REPLAY, i, t, ra.get("box") if ra else None, size,
                      replay.model if replay is not None else "", REPLAYED)
            self._point(E.EGO_REPLAY_TARGET, i, t, target_pixel(ra), REPLAYED)

    def finish(self, ctx: ViewContext) -> None:
        for part, topic in (("rgb", contract.RGB), ("depth", contract.DEPTH),
                            ("intrinsics", contract.CAMERA_INFO), ("pose", contract.TF)):
            if part not in self.seen:
                ctx.miss(f"head camera {part}", topic)
