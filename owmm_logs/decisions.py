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
everything else grey. Building these costs well under a millisecond a step: a dozen
small type-store messages, no image work.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from owmm_logs import contract, rosmsg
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


@dataclass
class DecisionState:
    """What the overlay carries from step to step: the scene frames' camera poses and the
    frame the model retrieved last (highlighted until it retrieves another)."""
    scene_poses: dict[int, np.ndarray] = field(default_factory=dict)
    retrieved: int | None = None
    _frusta: dict[tuple[int, Intrinsics], list[Any]] = field(default_factory=dict, repr=False)

    def frustum(self, index: int, k: Intrinsics) -> list[Any]:
        """Scene frame `index`'s frustum points, built once (only its colour changes)."""
        key = (index, k)
        if key not in self._frusta:
            self._frusta[key] = _frustum(self.scene_poses[index], k)
        return self._frusta[key]


def _new(typename: str, **fields: Any) -> Any:
    return rosmsg.store_class(typename)(**fields)


def _time(stamp_ns: int) -> Any:
    return rosmsg.to_time(stamp_ns)


def _fcolor(c: RGBA) -> Any:
    return _new("foxglove_msgs/msg/Color", r=c[0], g=c[1], b=c[2], a=c[3])


def _rcolor(c: RGBA) -> Any:
    return _new("std_msgs/msg/ColorRGBA", r=c[0], g=c[1], b=c[2], a=c[3])


def _p2(x: float, y: float) -> Any:
    return _new("foxglove_msgs/msg/Point2", x=float(x), y=float(y))


def _text(stamp: Any, x: float, y: float, text: str, colour: RGBA) -> Any:
    return _new("foxglove_msgs/msg/TextAnnotation", timestamp=stamp, position=_p2(x, y), text=text,
                font_size=14.0, text_color=_fcolor(colour), background_color=_fcolor(_LABEL_BG))


def _box_px(box: Sequence[float], k: Intrinsics) -> tuple[float, float, float, float]:
    """An xyxy box in 0–1000 units as pixels of the k.width × k.height image."""
    sx, sy = k.width / 1000.0, k.height / 1000.0
    return (float(box[0]) * sx, float(box[1]) * sy, float(box[2]) * sx, float(box[3]) * sy)


def _describe(who: str, kind: str | None, frame: Any) -> str:
    if kind == "search_scene_frame" and frame is not None:
        return f"{who}: search_scene_frame → Image-{frame}"
    return f"{who}: {kind}"


def image_annotations(stamp_ns: int, k: Intrinsics, action: Mapping[str, Any] | None,
                      truth: Mapping[str, Any] | None) -> Any:
    """The step's ImageAnnotations (see the module's docstring), stamped `stamp_ns`."""
    t = _time(stamp_ns)
    points, circles, texts = [], [], []
    line = 0                                   # text lines for answers without a box

    def draw(who: str, colour: RGBA, kind: str | None, box: Any, frame: Any, pixel: Any) -> None:
        nonlocal line
        label = _describe(who, kind, frame)
        if box is None or len(box) != 4:
            texts.append(_text(t, 8.0, 8.0 + 22.0 * line, label, colour))
            line += 1
            return
        x1, y1, x2, y2 = _box_px(box, k)
        points.append(_new("foxglove_msgs/msg/PointsAnnotation", timestamp=t, type=_LINE_LOOP,
                           points=[_p2(x1, y1), _p2(x2, y1), _p2(x2, y2), _p2(x1, y2)],
                           outline_color=_fcolor(colour), outline_colors=[], fill_color=_fcolor(_CLEAR),
                           thickness=2.0))
        if pixel is None:
            pixel = ((x1 + x2) / 2, (y1 + y2) / 2)
        circles.append(_new("foxglove_msgs/msg/CircleAnnotation", timestamp=t, position=_p2(*pixel[:2]),
                            diameter=8.0, thickness=2.0, fill_color=_fcolor(colour),
                            outline_color=_fcolor(colour)))
        texts.append(_text(t, x1, max(0.0, y1 - 20.0), label, colour))

    if action is not None:
        if action.get("valid"):
            target = action.get("target") or {}
            draw("model", MODEL, action.get("kind"), action.get("box"), action.get("frame"), target.get("pixel"))
        else:
            reason = str(action.get("error") or "unparseable")[:80]
            texts.append(_text(t, 8.0, 8.0, f"model: invalid ({reason})", MODEL))
            line += 1
    if truth:
        draw("truth", TRUTH, truth.get("action"), truth.get("box"), truth.get("frame"), None)
    return _new(ANNOTATIONS_TYPE, circles=circles, points=points, texts=texts)


def _point(xyz: Sequence[float]) -> Any:
    return _new("geometry_msgs/msg/Point", x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


_IDENTITY = np.eye(4)


def _marker(header: Any, ns: str, mid: int, mtype: int, colour: RGBA, *, at: Sequence[float] | None = None,
            scale: float = 0.1, points: Sequence[Any] = (), text: str = "") -> Any:
    pose = rosmsg.pose_msg(_IDENTITY)
    if at is not None:
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in at[:3])
    return _new("visualization_msgs/msg/Marker", header=header, ns=ns, id=mid, type=mtype, action=_ADD, pose=pose,
                scale=_new("geometry_msgs/msg/Vector3", x=scale, y=scale, z=scale), color=_rcolor(colour),
                lifetime=_new("builtin_interfaces/msg/Duration", sec=0, nanosec=0), frame_locked=False,
                points=list(points), colors=[], texture_resource="",
                texture=rosmsg.compressed_image(0, "", "", b""), uv_coordinates=[], text=text,
                mesh_resource="", mesh_file=_new("visualization_msgs/msg/MeshFile", filename="",
                                                 data=np.zeros(0, dtype=np.uint8)),
                mesh_use_embedded_materials=False)


def _frustum(pose: np.ndarray, k: Intrinsics, depth: float = FRUSTUM_DEPTH_M) -> list[Any]:
    """LINE_LIST points of a camera's frustum: apex to the four far corners, then the far
    rectangle; optical frame (x right, y down, z forward) posed by `pose` (T_map_camera)."""
    corners = np.array([[(u - k.cx) / k.fx * depth, (v - k.cy) / k.fy * depth, depth]
                        for u, v in ((0, 0), (k.width, 0), (k.width, k.height), (0, k.height))])
    world = corners @ pose[:3, :3].T + pose[:3, 3]
    apex = pose[:3, 3]
    segs: list[Any] = []
    for i in range(4):
        segs += [_point(apex), _point(world[i]), _point(world[i]), _point(world[(i + 1) % 4])]
    return segs


def marker_array(stamp_ns: int, k: Intrinsics | None, action: Mapping[str, Any] | None,
                 truth: Mapping[str, Any] | None, state: DecisionState,
                 episode_extra: Mapping[str, Any]) -> Any:
    """The step's MarkerArray in `map` (see the module's docstring), stamped `stamp_ns`."""
    header = rosmsg.header(stamp_ns, contract.MAP_FRAME)
    markers = [_marker(header, "", 0, _SPHERE, _CLEAR)]
    markers[0].action = _DELETEALL
    if action is not None and action.get("valid"):
        target = action.get("target") or {}
        if target.get("valid") and target.get("point") is not None:
            markers.append(_marker(header, "target", 0, _SPHERE, MODEL, at=target["point"], scale=0.12))
            markers.append(_marker(header, "target", 1, _TEXT, MODEL, at=_above(target["point"]), scale=0.1,
                                   text=f"model: {action.get('kind')}"))
    if truth and truth.get("point") is not None:
        markers.append(_marker(header, "truth", 0, _SPHERE, TRUTH, at=truth["point"], scale=0.08))
    for ns, key, name_key, colour in (("object", "object_position", "object", OBJECT),
                                      ("goal", "goal_position", "goal_receptacle", GOAL)):
        where = episode_extra.get(key)
        if isinstance(where, (list, tuple)) and len(where) == 3:
            markers.append(_marker(header, ns, 0, _SPHERE, colour, at=where, scale=0.1))
            markers.append(_marker(header, ns, 1, _TEXT, colour, at=_above(where), scale=0.1,
                                   text=str(episode_extra.get(name_key) or ns)))
    if k is not None and state.scene_poses:
        truth_frame = truth.get("frame") if truth and truth.get("action") == "search_scene_frame" else None
        for i, pose in sorted(state.scene_poses.items()):
            colour = MODEL if i == state.retrieved else TRUTH if i == truth_frame else NEUTRAL
            markers.append(_marker(header, "scene_frames", i, _LINE_LIST, colour,
                                   scale=0.02 if i == state.retrieved else 0.01, points=state.frustum(i, k)))
            markers.append(_marker(header, "scene_frame_labels", i, _TEXT, colour, at=pose[:3, 3] + [0, 0, 0.1],
                                   scale=0.1, text=f"Image-{i}"))
    return _new(MARKERS_TYPE, markers=markers)


def _above(xyz: Sequence[float], dz: float = 0.15) -> list[float]:
    return [float(xyz[0]), float(xyz[1]), float(xyz[2]) + dz]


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
        if k.width <= 0 or k.height <= 0 or k.fx <= 0 or k.fy <= 0:
            k = None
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

