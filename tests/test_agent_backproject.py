"""Back-projection of boxes to map points, and projection of map points to boxes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from owmm_logs import digest
from owmm_logs.agent import (
    Target,
    back_project,
    box_from_pixels,
    norm_to_pixel,
    pixel_to_norm,
    project,
)
from owmm_logs.geometry import Intrinsics, make_transform, rpy_to_quat

K = Intrinsics.from_fov(512, 384, 90.0)   # non-square image: catches swapped axes


def _pose() -> np.ndarray:
    """A camera 1.2 m up, looking along map +x and slightly down (optical: z fwd, x right, y down)."""
    # optical axes in map: z_opt = +x_map, x_opt = -y_map, y_opt = -z_map, then pitch down 0.3 rad
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    tilt = make_transform((0, 0, 0), rpy_to_quat(-0.3, 0.0, 0.0))[:3, :3]  # about optical x
    t = np.eye(4)
    t[:3, :3] = base @ tilt
    t[:3, 3] = (2.0, -1.0, 1.2)
    return t


def _plane_depth(t: np.ndarray, k: Intrinsics, normal_map, offset: float) -> np.ndarray:
    """Depth (z along the optical axis) of the plane n·p = offset seen through each pixel centre."""
    u, v = np.meshgrid(np.arange(k.width) + 0.5, np.arange(k.height) + 0.5)
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)  # z = 1
    n_cam = t[:3, :3].T @ np.asarray(normal_map, dtype=float)
    denom = rays @ n_cam
    z = (offset - np.dot(normal_map, t[:3, 3])) / denom
    z[~(z > 0)] = 0.0
    return z.astype(np.float32)


T = _pose()
FLOOR = _plane_depth(T, K, (0.0, 0.0, 1.0), 0.0)          # the floor z = 0
WALL = _plane_depth(T, K, (1.0, 0.3, 0.0), 5.0)           # a slanted wall


def _near(a, b, rel=1e-6):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.linalg.norm(a - b) <= rel * max(1.0, np.linalg.norm(b))


def test_camera_pose_is_an_optical_frame():
    # the image centre looks forward-and-down: along +x in map, below the camera
    centre = back_project((500, 500), FLOOR, K, T)
    # on the floor, up to the depth's one-pixel quantisation (depth is sampled at pixel centres)
    assert centre.valid and centre.point[0] > T[0, 3] and abs(centre.point[2]) < 0.02
    # image right is map -y (the camera looks along +x)
    right = back_project((900, 900), FLOOR, K, T)
    assert right.point[1] < centre.point[1]


@pytest.mark.parametrize("depth", [FLOOR, WALL], ids=["floor", "slanted wall"])
@pytest.mark.parametrize("col,row", [(256, 300), (10, 370), (500, 200), (0, 383), (511, 191)])
def test_project_then_back_project_round_trips(depth, col, row):
    # the map point seen at a pixel centre, from the synthetic depth
    z = float(depth[row, col])
    assert z > 0
    u, v = col + 0.5, row + 0.5
    p_cam = np.array([(u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z])
    point = T[:3, :3] @ p_cam + T[:3, 3]
    uvz = project(point, K, T)
    assert uvz is not None and _near(uvz, (u, v, z))
    x, y = pixel_to_norm(uvz[0], uvz[1], K)
    # as a point and as a box centred on it
    for target in (back_project((x, y), depth, K, T),
                   back_project((x - 3, y - 2, x + 3, y + 2), depth, K, T)):
        assert target.valid and target.depth_source == "center"
        assert _near(target.point, point)
        assert target.depth_m == pytest.approx(z)


@settings(max_examples=60, deadline=None)
@given(st.floats(0, 1000), st.floats(0, 1000), st.floats(0.2, 20.0))
def test_constant_depth_round_trip_at_any_point(x, y, z):
    depth = np.full((K.height, K.width), z, dtype=np.float32)
    t = back_project((x, y), depth, K, T)
    assert t.valid
    uvz = project(t.point, K, T)
    assert uvz is not None
    u, v = norm_to_pixel(x, y, K)
    assert _near(uvz, (u, v, float(np.float32(z))), rel=1e-6)


def test_norm_pixel_helpers_are_inverse_and_span_the_edges():
    assert norm_to_pixel(0, 0, K) == (0.0, 0.0)
    assert norm_to_pixel(1000, 1000, K) == (512.0, 384.0)
    assert norm_to_pixel(500, 250, (200, 100)) == (100.0, 25.0)
    assert pixel_to_norm(*norm_to_pixel(123.4, 876.5, K), K) == pytest.approx((123.4, 876.5))


def test_invalid_centre_falls_back_to_nearest_valid_pixel_in_box():
    depth = WALL.copy()
    u, v = norm_to_pixel(500, 500, K)        # centre pixel (256, 192)
    col, row = int(u), int(v)
    depth[row - 3:row + 4, col - 3:col + 4] = np.nan            # a hole around the centre
    depth[row, col + 4] = 0.0                                   # and zeros beside it
    t = back_project((400, 400, 600, 600), depth, K, T)
    assert t.valid and t.depth_source == "nearest_in_box"
    assert "nearest" in t.reason
    pc, pr = int(t.pixel[0]), int(t.pixel[1])
    assert max(abs(pc - col), abs(pr - row)) == 4 and math.isfinite(depth[pr, pc]) and depth[pr, pc] > 0
    # the fallback pixel is the nearest valid one: no valid pixel is closer to the centre
    rr, cc = np.nonzero(np.isfinite(depth) & (depth > 0))
    d_best = (pc + 0.5 - u) ** 2 + (pr + 0.5 - v) ** 2
    assert d_best <= ((cc + 0.5 - u) ** 2 + (rr + 0.5 - v) ** 2).min() + 1e-9
    # the point is the one at that pixel's centre
    z = float(depth[pr, pc])
    expect = T[:3, :3] @ np.array([(pc + 0.5 - K.cx) / K.fx * z, (pr + 0.5 - K.cy) / K.fy * z, z]) + T[:3, 3]
    assert _near(t.point, expect)


@pytest.mark.parametrize("bad", [0.0, np.nan, np.inf, -1.0])
def test_no_valid_depth_in_box_is_an_invalid_target(bad):
    depth = FLOOR.copy()
    u, v = norm_to_pixel(300, 700, K)
    depth[int(v) - 20:int(v) + 20, int(u) - 20:int(u) + 20] = bad
    t = back_project((290, 690, 310, 710), depth, K, T)          # a box inside the hole
    assert not t.valid and t.point is None and "no valid depth" in t.reason
    # a bigger box reaches valid depth again
    assert back_project((200, 600, 400, 800), depth, K, T).depth_source == "nearest_in_box"
    assert not back_project((300, 700), depth, K, T).valid       # a point has no box to search


def test_box_edges_are_clamped_into_the_image():
    for box, pixel in [((1000, 1000, 1000, 1000), (511, 383)), ((0, 0, 0, 0), (0, 0)),
                       ((990, 0, 1000, 10), (509, 1))]:
        t = back_project(box, WALL, K, T)
        assert t.valid, t.reason
        assert (int(min(t.pixel[0], K.width - 1)), int(min(t.pixel[1], K.height - 1))) == pixel
        assert 0 <= t.pixel[0] <= K.width and 0 <= t.pixel[1] <= K.height
    # a box reaching past the image is clamped, not refused
    assert back_project((-50, -50, 1200, 1200), WALL, K, T).valid


def test_malformed_coordinates_give_an_invalid_target():
    for bad in [(1, 2, 3), (float("nan"), 2), ("a", "b"), None]:
        t = back_project(bad, WALL, K, T)
        assert not t.valid and t.reason


def test_caller_bugs_raise():
    with pytest.raises(ValueError):
        back_project((500, 500), WALL[:100], K, T)              # depth size ≠ intrinsics
    with pytest.raises(ValueError):
        back_project((500, 500), (WALL * 1000).astype(np.uint16), K, T)   # millimetres
    with pytest.raises(ValueError):
        back_project((500, 500), WALL, K, np.eye(3))
    assert back_project((500, 500), WALL[:, :, None], K, T).valid  # H×W×1 is fine


def test_project_behind_and_outside():
    ahead = T[:3, 3] + T[:3, :3] @ np.array([0.0, 0.0, 2.0])
    behind = T[:3, 3] + T[:3, :3] @ np.array([0.0, 0.0, -2.0])
    aside = T[:3, 3] + T[:3, :3] @ np.array([5.0, 0.0, 1.0])    # 79° off-axis, outside the 90° fov
    assert project(ahead, K, T) == pytest.approx((K.cx, K.cy, 2.0))
    assert project(behind, K, T) is None
    assert project(aside, K, T) is None
    assert project(aside, K, T, require_in_image=False) is not None


def test_box_from_pixels():
    box = box_from_pixels([(51.2, 38.4), (102.4, 76.8), (76.8, 60)], K)
    assert box == pytest.approx((100.0, 100.0, 200.0, 200.0))
    assert box_from_pixels([(-10, -10), (600, 500)], K) == pytest.approx((0, 0, 1000, 1000))
    assert box_from_pixels([], K) is None
    assert box_from_pixels([(600, 500), (700, 600)], K) is None
    assert box_from_pixels([(10, 10)], K, pad_px=5)[0] == pytest.approx(5 / 512 * 1000)


def test_target_json_is_canonical_and_round_trips():
    t = back_project((500, 500), WALL, K, T)
    d = json.loads(digest.dumps(t.to_json()))                   # no NaN, plain JSON types
    assert Target.from_json(d) == t
    bad = back_project((300, 700), np.zeros_like(WALL), K, T)
    assert Target.from_json(json.loads(digest.dumps(bad.to_json()))) == bad
    assert Target.from_json(None) is None
