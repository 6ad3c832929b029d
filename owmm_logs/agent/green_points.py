"""The arm-workspace "green points" on an ego image: drawing them and counting them in boxes.

The OWMM-VLM authors' second ego-image variant (``arm_workspace_rgb``) is the head-camera
image with the points the arm can reach drawn as filled green dots, and their labels lean
on how many of those points fall in a box: a pick needs at least `PICK_MIN_POINTS` on the
object's box, a place at least `PLACE_MIN_POINTS` on the goal receptacle's box, and a
navigation frame is relabelled as a pick when the object's box already holds
`NAV_PICK_MIN_POINTS` (before the pick) or as a place when the goal's box holds more than
`NAV_PLACE_MORE_THAN` (after it). The counting rule is theirs — a box ``[x, y, w, h]`` in
pixels holds a point ``(px, py)`` when ``x <= px <= x + w`` and ``y <= py <= y + h``
(inclusive) — the code is ours.

Points are pixel positions ``(col, row)`` as integers, (N, 2) — what
`recorders.pybullet_fetch.workspace.green_points` returns. This module is pure numpy /
OpenCV; it knows nothing of the simulator.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from owmm_logs.geometry import Intrinsics

#: The dot colour (RGB).
GREEN = (0, 255, 0)
#: Dot radius at a 512-pixel-wide image (scaled with the width, at least 1 px).
DOT_RADIUS_512 = 4

#: The authors' thresholds (points in the box).
PICK_MIN_POINTS = 1
PLACE_MIN_POINTS = 13
NAV_PICK_MIN_POINTS = 1
NAV_PLACE_MORE_THAN = 5


def _points(pixels: np.ndarray | Sequence[Sequence[int]]) -> np.ndarray:
    pts = np.asarray(pixels)
    if pts.size == 0:
        return np.zeros((0, 2), np.int64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must be N×2 (col, row), got shape {pts.shape}")
    return pts


def dot_radius(width: int) -> int:
    """The dot radius for an image `width` px wide."""
    return max(1, round(DOT_RADIUS_512 * int(width) / 512))


def draw_green_points(rgb: np.ndarray, pixels: np.ndarray | Sequence[Sequence[int]],
                      radius: int | None = None, color: tuple[int, int, int] = GREEN) -> np.ndarray:
    """A copy of `rgb` (H×W×3 uint8) with a filled dot of `color` centred on every point
    (col, row); `radius` defaults to `dot_radius(W)`. Points off the image are clipped by
    the drawing, not rejected. The input is not modified."""
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"rgb must be H×W×3 uint8, got {img.shape} {img.dtype}")
    out = np.ascontiguousarray(img).copy()
    r = dot_radius(img.shape[1]) if radius is None else max(0, int(radius))
    c = tuple(int(v) for v in color)
    for col, row in _points(pixels).astype(np.int64).tolist():
        cv2.circle(out, (int(col), int(row)), r, c, thickness=-1, lineType=cv2.LINE_8)
    return out


def count_points_in_box(pixels: np.ndarray | Sequence[Sequence[int]],
                        box_xywh_px: Sequence[float]) -> int:
    """How many points lie in the pixel box ``[x, y, w, h]``, bounds inclusive
    (``x <= px <= x + w`` and ``y <= py <= y + h``)."""
    x, y, w, h = (float(v) for v in box_xywh_px)
    pts = _points(pixels)
    if not len(pts):
        return 0
    px, py = pts[:, 0], pts[:, 1]
    return int(np.count_nonzero((px >= x) & (px <= x + w) & (py >= y) & (py <= y + h)))


def _size(size: Intrinsics | tuple[int, int]) -> tuple[int, int]:
    if isinstance(size, Intrinsics):
        return size.width, size.height
    w, h = size
    return int(w), int(h)


def box_norm_to_xywh_px(box_xyxy_0_1000: Sequence[float],
                        size: Intrinsics | tuple[int, int]) -> tuple[int, int, int, int]:
    """Our 0–1000 ``(x1, y1, x2, y2)`` box as the authors' integer pixel ``[x, y, w, h]``:
    each corner truncated as in their lookup (``int(n · W / 1000)``); `size` is intrinsics
    or (W, H). Corners given in either order are sorted."""
    w, h = _size(size)
    x1, y1, x2, y2 = (float(v) for v in box_xyxy_0_1000)
    x1, x2 = sorted((x1, x2))
    y1, y2 = sorted((y1, y2))
    px1, px2 = int(x1 * w / 1000.0), int(x2 * w / 1000.0)
    py1, py2 = int(y1 * h / 1000.0), int(y2 * h / 1000.0)
    return (px1, py1, px2 - px1, py2 - py1)


def count_points_in_norm_box(pixels: np.ndarray | Sequence[Sequence[int]], box_xyxy_0_1000: Sequence[float],
                             size: Intrinsics | tuple[int, int]) -> int:
    """`count_points_in_box` for a box in our 0–1000 xyxy convention."""
    return count_points_in_box(pixels, box_norm_to_xywh_px(box_xyxy_0_1000, size))


def can_pick(object_points: int) -> bool:
    """The authors' pick check: enough green points on the object's box."""
    return int(object_points) >= PICK_MIN_POINTS


def can_place(goal_points: int) -> bool:
    """The authors' place check: enough green points on the goal receptacle's box."""
    return int(goal_points) >= PLACE_MIN_POINTS


def relabel_navigation(action: str, holding: bool, object_points: int = 0, goal_points: int = 0) -> str:
    """The authors' relabelling of a navigation frame: ``"nav_to_point"`` becomes
    ``"pick"`` when, before the pick (`holding` False), the object's box holds at least
    `NAV_PICK_MIN_POINTS`, and ``"place"`` when, after it, the goal's box holds more than
    `NAV_PLACE_MORE_THAN`. Any other action is returned unchanged."""
    if action != "nav_to_point":
        return action
    if not holding and int(object_points) >= NAV_PICK_MIN_POINTS:
        return "pick"
    if holding and int(goal_points) > NAV_PLACE_MORE_THAN:
        return "place"
    return action
