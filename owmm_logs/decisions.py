"""The agent's decisions as standard visualisation messages, so that Foxglove (and any ROS
tool) draws them without knowing the owmm JSON records.

Per step, from the step's action record (`owmm.action/1`), its ground truth, the head
camera's intrinsics and the scene-frame poses:

* `foxglove_msgs/msg/ImageAnnotations` on the head camera (`contract.ANNOTATIONS`): the
  model's box and the ground-truth box, labelled, the target pixel; for a
  `search_scene_frame` step (or an invalid answer) a text line instead. Stamped with the
  RGB image's header stamp, which is how Foxglove's Image panel pairs them.
* `visualization_msgs/msg/MarkerArray` in `map` (`contract.MARKERS`): the 3D target, the
  ground-truth point, the object and the goal receptacle, and the scene-frame camera
  frusta, the one retrieved highlighted. A DELETEALL marker first: each step's array
  replaces the last one.

Colours are fixed (the same as `owmm view`): model = amber, ground truth = green,
everything else grey. Both are encoded straight to CDR (see below): a fraction of a
millisecond a step, no image work.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from owmm_logs import contract, rosmsg
from owmm_logs.cdr import CdrWriter
from owmm_logs.cdr.wire import I32U32
from owmm_logs.geometry import Intrinsics

RGBA = tuple[float, float, float, float]
MODEL: RGBA = (1.0, 190 / 255, 0.0, 1.0)
TRUTH: RGBA = (40 / 255, 210 / 255, 80 / 255, 1.0)
NEUTRAL: RGBA = (150 / 255, 150 / 255, 150 / 255, 0.8)
OBJECT: RGBA = (70 / 255, 150 / 255, 1.0, 1.0)
GOAL: RGBA = (230 / 255, 40 / 255, 230 / 255, 1.0)
_CLEAR: RGBA = (0.0, 0.0, 0.0, 0.0)
_LABEL_BG: RGBA = (0.0, 0.0, 0.0, 0.6)

FRUSTUM_DEPTH_M = 0.4
"""How far from its optical centre a scene frame's frustum is drawn."""

ANNOTATIONS_TYPE = "foxglove_msgs/msg/ImageAnnotations"
MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"

# PointsAnnotation.type and Marker.type / .action (their .msg constants).
_LINE_LOOP = 2
_SPHERE, _LINE_LIST, _TEXT = 2, 5, 9
_ADD, _DELETEALL = 0, 3

XYZ = tuple[float, float, float]


class _Marker(NamedTuple):
    ns: str
    id: int
    type: int
    colour: RGBA
    at: XYZ = (0.0, 0.0, 0.0)
    scale: float = 0.1
    points: tuple[XYZ, ...] = ()
    text: str = ""
    action: int = _ADD


@dataclass
class DecisionState:
    """What the overlay carries from step to step: the scene frames' camera poses and the
    frame the model retrieved last (highlighted until it retrieves another)."""
    scene_poses: dict[int, np.ndarray] = field(default_factory=dict)
    retrieved: int | None = None
    _frusta: dict[tuple[int, Intrinsics], tuple[XYZ, ...]] = field(default_factory=dict, repr=False)

    def frustum(self, index: int, k: Intrinsics) -> tuple[XYZ, ...]:
        """Scene frame `index`'s frustum points, built once (only its colour changes)."""
        key = (index, k)
        if key not in self._frusta:
            self._frusta[key] = _frustum(self.scene_poses[index], k)
        return self._frusta[key]


# --- CDR of the two types (the layout `owmm_logs.cdr` describes) -----------------
# Built here rather than through the type store: its first MarkerArray costs a process
# 0.3 s of generated code, and each step ~2 ms; this takes a tenth of that. The test
# suite checks every message byte for byte against the type store's own serialisation.
def _f64(out: CdrWriter, *values: float) -> None:
    out.align(8)
    out.b += struct.pack(f"<{len(values)}d", *values)


def _f32(out: CdrWriter, *values: float) -> None:
    out.align(4)
    out.b += struct.pack(f"<{len(values)}f", *values)


def _i32(out: CdrWriter, *values: int) -> None:
    out.align(4)
    out.b += struct.pack(f"<{len(values)}i", *values)


def _stamp(out: CdrWriter, stamp_ns: int) -> None:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    out.align(4)
    out.b += I32U32.pack(sec, nsec)


def _encode_annotations(stamp_ns: int, circles: list[tuple[float, float, RGBA]],
                        boxes: list[tuple[tuple[tuple[float, float], ...], RGBA]],
                        texts: list[tuple[float, float, str, RGBA]]) -> bytes:
    out = CdrWriter()
    out.u32(len(circles))
    for x, y, colour in circles:                       # CircleAnnotation
        _stamp(out, stamp_ns)
        _f64(out, x, y, 8.0, 2.0, *colour, *colour)    # position, diameter, thickness, fill, outline
    out.u32(len(boxes))
    for corners, colour in boxes:                      # PointsAnnotation, LINE_LOOP
        _stamp(out, stamp_ns)
        out.b.append(_LINE_LOOP)
        out.u32(len(corners))
        for x, y in corners:
            _f64(out, x, y)
        _f64(out, *colour)                             # outline_color
        out.u32(0)                                     # outline_colors
        _f64(out, *_CLEAR, 2.0)                        # fill_color, thickness
    out.u32(len(texts))
    for x, y, text, colour in texts:                   # TextAnnotation
        _stamp(out, stamp_ns)
        _f64(out, x, y)
        out.string(text)
        _f64(out, 14.0, *colour, *_LABEL_BG)           # font_size, text_color, background_color
    return out.bytes()


def _tail() -> bytes:
    """The fields of a Marker between its points and its text, the same in every marker:
    no colours, no texture (an empty CompressedImage), no UV coordinates. Only 4-byte
    alignment inside, and it starts 4-aligned (after the points), so its bytes are fixed."""
    out = CdrWriter()
    out.u32(0)                                         # colors
    out.string("")                                     # texture_resource
    out.header(0, "")                                  # texture: header, format, data
    out.string("")
    out.u32(0)
    out.u32(0)                                         # uv_coordinates
    return out.bytes()[4:]


_MARKER_TAIL = _tail()


def _encode_markers(stamp_ns: int, frame_id: str, markers: list[_Marker]) -> bytes:
    out = CdrWriter()
    out.u32(len(markers))
    for m in markers:
        out.header(stamp_ns, frame_id)
        out.string(m.ns)
        _i32(out, m.id, m.type, m.action)
        _f64(out, *m.at, 0.0, 0.0, 0.0, 1.0)           # pose
        _f64(out, m.scale, m.scale, m.scale)           # scale
        _f32(out, *m.colour)                           # color (ColorRGBA: float32)
        _i32(out, 0, 0)                                # lifetime 0: forever
        out.b.append(0)                                # frame_locked
        out.u32(len(m.points))
        if m.points:
            _f64(out, *(c for p in m.points for c in p))
        out.b += _MARKER_TAIL
        out.string(m.text)
        out.string("")                                 # mesh_resource
        out.string("")                                 # mesh_file: empty
        out.u32(0)
        out.b.append(0)                                # mesh_use_embedded_materials
    return out.bytes()


# --- what is drawn ------------------------------------------------------------------
def _numbers(v: Any, n: int) -> tuple[float, ...] | None:
    """`v` as `n` finite floats, or None: a converted robot's records may hold anything,
    and drawing them never stops a step from being written."""
    if not isinstance(v, (list, tuple, np.ndarray)) or len(v) != n:
        return None
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError, OverflowError):     # OverflowError: an int beyond a double
        return None
    return out if all(np.isfinite(out)) else None


def _box_px(box: Sequence[float], k: Intrinsics) -> tuple[float, float, float, float]:
    """An xyxy box in 0–1000 units as pixels of the k.width × k.height image."""
    sx, sy = k.width / 1000.0, k.height / 1000.0
    return (float(box[0]) * sx, float(box[1]) * sy, float(box[2]) * sx, float(box[3]) * sy)


def _describe(who: str, kind: str | None, frame: Any) -> str:
    if kind == "search_scene_frame" and frame is not None:
        return f"{who}: search_scene_frame → Image-{frame}"
    return f"{who}: {kind}"


def image_annotations(stamp_ns: int, k: Intrinsics, action: Mapping[str, Any] | None,
                      truth: Mapping[str, Any] | None) -> bytes:
    """CDR of the step's ImageAnnotations (see the module's docstring), stamped `stamp_ns`."""
    boxes: list[tuple[tuple[tuple[float, float], ...], RGBA]] = []
    circles: list[tuple[float, float, RGBA]] = []
    texts: list[tuple[float, float, str, RGBA]] = []

    lines = [0]                                        # text lines so far, for answers without a box

    def line(label: str, colour: RGBA) -> None:
        texts.append((8.0, 8.0 + 22.0 * lines[0], label, colour))
        lines[0] += 1

    def draw(who: str, colour: RGBA, kind: str | None, box: Any, frame: Any, pixel: Any) -> None:
        label = _describe(who, kind, frame)
        xyxy = _numbers(box, 4)
        if xyxy is None:
            line(label, colour)
            return
        x1, y1, x2, y2 = _box_px(xyxy, k)
        boxes.append((((x1, y1), (x2, y1), (x2, y2), (x1, y2)), colour))
        px = _numbers(pixel[:2] if isinstance(pixel, (list, tuple)) else None, 2) or ((x1 + x2) / 2, (y1 + y2) / 2)
        circles.append((px[0], px[1], colour))
        texts.append((x1, max(0.0, y1 - 20.0), label, colour))

    if action is not None:
        if action.get("valid"):
            target = _target(action)
            draw("model", MODEL, action.get("kind"), action.get("box"), action.get("frame"), target.get("pixel"))
        else:
            line(f"model: invalid ({str(action.get('error') or 'unparseable')[:80]})", MODEL)
    if truth:
        draw("truth", TRUTH, truth.get("action"), truth.get("box"), truth.get("frame"), None)
    return _encode_annotations(stamp_ns, circles, boxes, texts)


def _target(action: Mapping[str, Any]) -> Mapping[str, Any]:
    """An action's `target` record; empty when it has none (or not a record)."""
    target = action.get("target")
    return target if isinstance(target, Mapping) else {}


def _xyz(v: Any) -> XYZ | None:
    xyz = _numbers(v, 3)
    return None if xyz is None else (xyz[0], xyz[1], xyz[2])


def _frustum(pose: np.ndarray, k: Intrinsics, depth: float = FRUSTUM_DEPTH_M) -> tuple[XYZ, ...]:
    """LINE_LIST points of a camera's frustum: apex to the four far corners, then the far
    rectangle; optical frame (x right, y down, z forward) posed by `pose` (T_map_camera)."""
    corners = np.array([[(u - k.cx) / k.fx * depth, (v - k.cy) / k.fy * depth, depth]
                        for u, v in ((0, 0), (k.width, 0), (k.width, k.height), (0, k.height))])
    world = [tuple(float(c) for c in p) for p in corners @ pose[:3, :3].T + pose[:3, 3]]
    apex = tuple(float(c) for c in pose[:3, 3])
    segs: list[Any] = []
    for i in range(4):
        segs += [apex, world[i], world[i], world[(i + 1) % 4]]
    return tuple(segs)


def marker_array(stamp_ns: int, k: Intrinsics | None, action: Mapping[str, Any] | None,
                 truth: Mapping[str, Any] | None, state: DecisionState,
                 episode_extra: Mapping[str, Any]) -> bytes:
    """CDR of the step's MarkerArray in `map` (see the module's docstring), stamped `stamp_ns`."""
    markers = [_Marker("", 0, _SPHERE, _CLEAR, action=_DELETEALL)]
    if action is not None and action.get("valid"):
        target = _target(action)
        point = _xyz(target.get("point"))
        if target.get("valid") and point is not None:
            markers.append(_Marker("target", 0, _SPHERE, MODEL, point, 0.12))
            markers.append(_Marker("target", 1, _TEXT, MODEL, _above(point), text=f"model: {action.get('kind')}"))
    gt_point = _xyz(truth.get("point")) if truth else None
    if gt_point is not None:
        markers.append(_Marker("truth", 0, _SPHERE, TRUTH, gt_point, 0.08))
    for ns, key, name_key, colour in (("object", "object_position", "object", OBJECT),
                                      ("goal", "goal_position", "goal_receptacle", GOAL)):
        where = _xyz(episode_extra.get(key))
        if where is not None:
            markers.append(_Marker(ns, 0, _SPHERE, colour, where))
            markers.append(_Marker(ns, 1, _TEXT, colour, _above(where), text=str(episode_extra.get(name_key) or ns)))
    if k is not None and state.scene_poses:
        truth_frame = truth.get("frame") if truth and truth.get("action") == "search_scene_frame" else None
        for i, pose in sorted(state.scene_poses.items()):
            colour = MODEL if i == state.retrieved else TRUTH if i == truth_frame else NEUTRAL
            markers.append(_Marker("scene_frames", i, _LINE_LIST, colour, scale=0.02 if i == state.retrieved else 0.01,
                                   points=state.frustum(i, k)))
            markers.append(_Marker("scene_frame_labels", i, _TEXT, colour, _above(pose[:3, 3], 0.1),
                                   text=f"Image-{i}"))
    return _encode_markers(stamp_ns, contract.MAP_FRAME, markers)


def _above(xyz: Sequence[float] | np.ndarray, dz: float = 0.15) -> XYZ:
    return (float(xyz[0]), float(xyz[1]), float(xyz[2]) + dz)


# --- the writer's side: what a step wrote, in whatever form it wrote it --------------
def _decoded(msg: Any, typename: str) -> Any:
    """A message a step wrote: a type-store object, a `cdr` tuple, or its CDR bytes."""
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return rosmsg.deserialize(msg, typename)
    return msg


def _json(msg: Any) -> dict[str, Any] | None:
    import orjson
    text = msg if isinstance(msg, str) else _decoded(msg, "std_msgs/msg/String").data
    try:
        out = orjson.loads(text)
    except orjson.JSONDecodeError:
        return None
    return out if isinstance(out, dict) else None


def step_messages(inputs: Mapping[str, tuple[int, Any]], ground_truth: Mapping[str, Any] | None,
                  state: DecisionState, episode_extra: Mapping[str, Any]) -> list[tuple[str, int, Any]]:
    """(topic, log time, message) of a step's decision overlay, from the messages it wrote
    (`inputs`: topic → (log time, message), the last one of each of RGB, CAMERA_INFO and
    ACTION). Empty for a step without an action record (a converted keyframe). Updates
    `state.retrieved` from the step's answer."""
    if contract.ACTION not in inputs:
        return []
    t_action, raw = inputs[contract.ACTION]
    action = _json(raw)
    if action is not None and action.get("valid") and action.get("kind") == "search_scene_frame":
        frame = action.get("frame")
        if isinstance(frame, int) and not isinstance(frame, bool):
            state.retrieved = frame
    truth = ground_truth if isinstance(ground_truth, Mapping) else None
    k = None
    if contract.CAMERA_INFO in inputs:
        k = rosmsg.intrinsics_of(_decoded(inputs[contract.CAMERA_INFO][1], "sensor_msgs/msg/CameraInfo"))
        usable = k.width > 0 and k.height > 0 and k.fx > 0 and k.fy > 0
        if not (usable and np.isfinite([k.fx, k.fy, k.cx, k.cy]).all()):
            k = None                                   # no usable camera model: nothing to draw on it
    out: list[tuple[str, int, Any]] = []
    if k is not None and contract.RGB in inputs:
        t_rgb, rgb = inputs[contract.RGB]
        stamp = rosmsg.stamp_of(_decoded(rgb, "sensor_msgs/msg/CompressedImage"))
        out.append((contract.ANNOTATIONS, t_rgb, image_annotations(t_rgb if stamp is None else stamp, k,
                                                                   action, truth)))
    out.append((contract.MARKERS, t_action, marker_array(t_action, k, action, truth, state, episode_extra)))
    return out


# Topics whose last message of a step feeds `step_messages`.
INPUT_TOPICS = frozenset((contract.RGB, contract.CAMERA_INFO, contract.ACTION))

