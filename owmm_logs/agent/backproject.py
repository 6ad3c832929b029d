"""From a box on the current view to a 3D target in `map`, and back.

The model points with a box in 0–1000 coordinates of the current view; the planners
need a point in the map. The box centre is mapped to the image, the depth image gives
its distance, and the camera pose puts it in the map.

Image coordinates are continuous: the image spans ``[0, W] × [0, H]`` and pixel
``(col, row)`` covers ``[col, col+1) × [row, row+1)`` (its centre is at +0.5). A
normalised coordinate ``n`` (0–1000) is the image coordinate ``n / 1000 · W``, so 0 and
1000 are the image edges, as in the paper's convention. This matches
`Intrinsics.from_fov` (principal point at ``W/2``) and the authors' pixel lookup
``int(n · 512 / 1000)``.

The camera frame is the ROS optical frame (z forward, x right, y down) and a depth
pixel holds z along the optical axis (the ROS depth-image convention), not the range.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from owmm_logs.contract import MAP_FRAME
from owmm_logs.geometry import Intrinsics


@dataclass(frozen=True)
class Target:
    """A back-projected target.

    `pixel` is the image point (continuous coordinates) whose ray was used; the depth was
    read at pixel ``(floor(u), floor(v))``. `depth_source` says whether that is the box
    centre or, when the centre had no valid depth, the nearest valid pixel in the box.
    """
    valid: bool
    point: tuple[float, float, float] | None = None     # in `frame_id`
    pixel: tuple[float, float] | None = None
    depth_m: float | None = None
    depth_source: str | None = None                     # "center" | "nearest_in_box"
    reason: str | None = None
    frame_id: str = MAP_FRAME

    def to_json(self) -> dict[str, Any]:
        return {"valid": self.valid,
                "point": list(self.point) if self.point is not None else None,
                "pixel": list(self.pixel) if self.pixel is not None else None,
                "depth_m": self.depth_m, "depth_source": self.depth_source,
                "reason": self.reason, "frame_id": self.frame_id}

    @classmethod
    def from_json(cls, d: dict[str, Any] | None) -> Target | None:
        if not d:
            return None
        point, pixel = d.get("point"), d.get("pixel")
        return cls(valid=bool(d.get("valid")),
                   point=tuple(float(v) for v in point) if point is not None else None,  # type: ignore[arg-type]  # as logged by to_json: 3 numbers, not re-checked
                   pixel=tuple(float(v) for v in pixel) if pixel is not None else None,  # type: ignore[arg-type]  # as logged by to_json: 2 numbers, not re-checked
                   depth_m=d.get("depth_m"), depth_source=d.get("depth_source"),
                   reason=d.get("reason"), frame_id=d.get("frame_id") or MAP_FRAME)


def _size(size: Intrinsics | tuple[int, int]) -> tuple[int, int]:
    if isinstance(size, Intrinsics):
        return size.width, size.height
    w, h = size
    return int(w), int(h)


def norm_to_pixel(x_norm: float, y_norm: float,
                  size: Intrinsics | tuple[int, int]) -> tuple[float, float]:
    """0–1000 coordinates → continuous image coordinates (u, v); `size` is intrinsics or (W, H)."""
    w, h = _size(size)
    return (float(x_norm) / 1000.0 * w, float(y_norm) / 1000.0 * h)


def pixel_to_norm(u: float, v: float,
                  size: Intrinsics | tuple[int, int]) -> tuple[float, float]:
    """Continuous image coordinates (u, v) → 0–1000 coordinates (inverse of `norm_to_pixel`)."""
    w, h = _size(size)
    return (float(u) / w * 1000.0, float(v) / h * 1000.0)


def box_from_pixels(uv: Iterable[Sequence[float]], size: Intrinsics | tuple[int, int],
                    pad_px: float = 0.0) -> tuple[float, float, float, float] | None:
    """The 0–1000 box enclosing image points (e.g. an object's projected corners),
    padded by `pad_px` pixels and clipped to the image; None when no point is given
    or the box falls wholly outside the image."""
    pts = np.asarray([tuple(p)[:2] for p in uv], dtype=float)
    if pts.size == 0:
        return None
    w, h = _size(size)
    u0, v0 = pts.min(axis=0) - pad_px
    u1, v1 = pts.max(axis=0) + pad_px
    u0, u1 = max(0.0, u0), min(float(w), u1)
    v0, v1 = max(0.0, v0), min(float(h), v1)
    if u1 < u0 or v1 < v0:
        return None
    x1, y1 = pixel_to_norm(u0, v0, (w, h))
    x2, y2 = pixel_to_norm(u1, v1, (w, h))
    return (x1, y1, x2, y2)


def _check_pose(t: np.ndarray) -> np.ndarray:
    m = np.asarray(t, dtype=float)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise ValueError("T_map_camera must be a finite 4×4 matrix")
    return m


def project(point_map: Sequence[float], intrinsics: Intrinsics, T_map_camera: np.ndarray,
            require_in_image: bool = True) -> tuple[float, float, float] | None:
    """A map point → (u, v, depth) on the image; None when it lies behind the camera
    (or, with `require_in_image`, outside ``[0, W] × [0, H]``)."""
    t = _check_pose(T_map_camera)
    p = np.asarray(point_map, dtype=float).reshape(3)
    r, c = t[:3, :3], t[:3, 3]
    x, y, z = r.T @ (p - c)
    if not z > 1e-9:
        return None
    u = intrinsics.fx * x / z + intrinsics.cx
    v = intrinsics.fy * y / z + intrinsics.cy
    eps = 1e-9 * max(intrinsics.width, intrinsics.height)    # points exactly on an edge
    if require_in_image and not (-eps <= u <= intrinsics.width + eps
                                 and -eps <= v <= intrinsics.height + eps):
        return None
    return (float(u), float(v), float(z))


def unproject(u: float, v: float, z: float, intrinsics: Intrinsics,
              t: np.ndarray) -> tuple[float, float, float]:
    """The map point of continuous pixel (u, v) at optical-frame depth z, camera pose `t`
    (T_map_camera, ROS optical frame): the inverse of `project`."""
    p_cam = np.array([(u - intrinsics.cx) / intrinsics.fx * z,
                      (v - intrinsics.cy) / intrinsics.fy * z, z])
    p = t[:3, :3] @ p_cam + t[:3, 3]
    return (float(p[0]), float(p[1]), float(p[2]))


def _depth_image(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    d = np.asarray(depth_m)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[:, :, 0]
    if d.ndim != 2:
        raise ValueError(f"depth must be an H×W image, got shape {d.shape}")
    if not np.issubdtype(d.dtype, np.floating):
        raise ValueError(f"depth must be float metres, got {d.dtype} (convert 16UC1 "
                         f"millimetres to metres first)")
    if d.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(f"depth is {d.shape[1]}×{d.shape[0]} but the intrinsics are "
                         f"{intrinsics.width}×{intrinsics.height}")
    return d


def _valid_depth(z: float) -> bool:
    return math.isfinite(z) and z > 0.0


def back_project(box_or_point_0_1000: Sequence[float], depth_m: np.ndarray,
                 intrinsics: Intrinsics, T_map_camera: np.ndarray) -> Target:
    """The 3D map point of a box centre (or of a point), from depth and camera pose.

    `box_or_point_0_1000` is ``(x1, y1, x2, y2)`` or ``(x, y)`` in 0–1000 units of the
    image; `depth_m` an H×W float image in metres where 0, NaN, ±inf and negative values
    mean "no depth"; `T_map_camera` the 4×4 pose of the optical frame in `map`.

    The centre is clamped into the image. If its pixel has no valid depth, the valid
    pixel of the box nearest to the centre is used instead (ties: first in row-major
    order), its centre giving the ray, and `depth_source` says so — a box around a thin
    or shiny object often has holes right where the model pointed. No valid depth in the
    box gives ``Target(valid=False, reason=…)``. Malformed coordinates give an invalid
    target too; a malformed depth image or pose (a caller bug) raises `ValueError`.
    """
    t = _check_pose(T_map_camera)
    depth = _depth_image(depth_m, intrinsics)
    try:
        vals = [float(v) for v in box_or_point_0_1000]
    except (TypeError, ValueError):
        return Target(valid=False, reason="the box is not a sequence of numbers")
    if len(vals) not in (2, 4) or not all(math.isfinite(v) for v in vals):
        return Target(valid=False, reason=f"expected a finite (x, y) point or (x1, y1, x2, y2) "
                                          f"box, got {len(vals)} values")
    w, h = intrinsics.width, intrinsics.height
    if len(vals) == 4:
        x1, x2 = sorted((vals[0], vals[2]))
        y1, y2 = sorted((vals[1], vals[3]))
    else:
        x1 = x2 = vals[0]
        y1 = y2 = vals[1]
    u, v = norm_to_pixel((x1 + x2) / 2.0, (y1 + y2) / 2.0, (w, h))
    u = min(max(u, 0.0), float(w))
    v = min(max(v, 0.0), float(h))
    col = min(int(math.floor(u)), w - 1)
    row = min(int(math.floor(v)), h - 1)
    z = float(depth[row, col])
    if _valid_depth(z):
        return Target(valid=True, point=unproject(u, v, z, intrinsics, t), pixel=(u, v),
                      depth_m=z, depth_source="center")

    # nearest valid depth pixel inside the box (always including the centre pixel)
    c0 = min(max(int(math.floor(x1 / 1000.0 * w)), 0), col)
    c1 = max(min(int(math.ceil(x2 / 1000.0 * w)) - 1, w - 1), col)
    r0 = min(max(int(math.floor(y1 / 1000.0 * h)), 0), row)
    r1 = max(min(int(math.ceil(y2 / 1000.0 * h)) - 1, h - 1), row)
    crop = depth[r0:r1 + 1, c0:c1 + 1].astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(crop) & (crop > 0.0)
    if not ok.any():
        return Target(valid=False, pixel=(u, v),
                      reason=f"no valid depth in the box (pixels {c0}…{c1} × {r0}…{r1})")
    rows, cols = np.nonzero(ok)
    du = (cols + c0 + 0.5) - u
    dv = (rows + r0 + 0.5) - v
    k = int(np.argmin(du * du + dv * dv))
    pc, pr = int(cols[k]) + c0, int(rows[k]) + r0
    pu, pv = pc + 0.5, pr + 0.5
    z = float(depth[pr, pc])
    return Target(valid=True, point=unproject(pu, pv, z, intrinsics, t), pixel=(pu, pv),
                  depth_m=z, depth_source="nearest_in_box",
                  reason=f"no valid depth at the box centre pixel ({col}, {row}); "
                         f"used the nearest valid pixel ({pc}, {pr})")
