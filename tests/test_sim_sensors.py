"""Head camera: image formats, metric depth, and pixel + depth → the right world point."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from owmm_logs.agent.backproject import unproject
from owmm_logs.geometry import Intrinsics
from recorders.pybullet_fetch.sensors import (
    HeadCamera,
    _gpu_render_device,
    depth_from_buffer,
    projection_matrix,
)
from recorders.pybullet_fetch.sim import Sim


def look_at(eye, target) -> np.ndarray:
    """Optical-frame pose (z forward, x right, y down) at `eye` looking at `target`."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, np.cross(z, x), z, eye
    return t


@pytest.fixture()
def box_world():
    cid = p.connect(p.DIRECT)
    centre, half = np.array([3.0, 0.4, 0.5]), np.array([0.4, 0.6, 0.5])
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=cid)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=(0.8, 0.2, 0.2, 1), physicsClientId=cid)
    box = p.createMultiBody(0, col, vis, basePosition=centre.tolist(),
                            baseOrientation=p.getQuaternionFromEuler((0, 0, 0.3)), physicsClientId=cid)
    yield cid, box, centre, half, 0.3
    p.disconnect(cid)


def test_depth_buffer_conversion():
    near, far = 0.05, 20.0
    z = np.array([0.0, 0.5, 1.0], dtype=np.float32)
    d = depth_from_buffer(z, near, far)
    assert d.dtype == np.float32
    assert d[0] == pytest.approx(near)
    assert d[1] == pytest.approx(far * near / (far - (far - near) * 0.5))
    assert d[2] == 0.0                                  # nothing hit: invalid
    # the projection of a point at z metres in front of the camera maps back to z
    k = Intrinsics.from_fov(64, 48, 70)
    proj = projection_matrix(k, near, far)
    for zm in (0.3, 1.7, 9.0):
        clip = proj @ np.array([0.1, -0.05, -zm, 1.0])
        zbuf = (clip[2] / clip[3] + 1) / 2
        assert depth_from_buffer(np.array([zbuf]), near, far)[0] == pytest.approx(zm, rel=1e-5)


@pytest.mark.parametrize("size,hfov", [((512, 512), 90.0), ((640, 480), 58.0)])
def test_pixel_and_depth_backproject_onto_the_box(box_world, size, hfov):
    cid, box, centre, half, yaw = box_world
    cam = HeadCamera(cid, *size, hfov, renderer="tiny")
    k = cam.intrinsics
    assert (k.width, k.height) == size and k.hfov_deg == pytest.approx(hfov)
    t = look_at((0.2, -0.5, 1.3), (3.0, 0.2, 0.55))
    img = cam.render(t)
    assert img.rgb.shape == (size[1], size[0], 3) and img.rgb.dtype == np.uint8
    assert img.depth.shape == (size[1], size[0]) and img.depth.dtype == np.float32
    assert img.seg.shape == (size[1], size[0]) and img.seg.dtype == np.int32
    rows, cols = np.nonzero(img.seg == box)
    assert rows.size > 500
    assert (img.depth[img.seg == -1] == 0).all()        # background: invalid depth
    assert (img.depth[img.seg == box] > 0).all()
    # every box pixel back-projects onto the box surface
    rng = np.random.default_rng(0)
    pick = rng.choice(rows.size, size=300, replace=False)
    c, s = math.cos(yaw), math.sin(yaw)
    r_wb = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    errs = []
    for i in pick:
        u, v = cols[i] + 0.5, rows[i] + 0.5
        pw = np.asarray(unproject(u, v, float(img.depth[rows[i], cols[i]]), k, t))
        pb = r_wb.T @ (pw - centre)                      # in the box frame
        errs.append(float(np.max(np.abs(pb) - half)))    # 0 on the surface
    errs = np.abs(errs)
    assert np.median(errs) < 0.003 and np.max(errs) < 0.02
    # and the box centre projects to where the image shows the box
    pc = np.linalg.inv(t) @ np.append(centre, 1.0)
    u = k.fx * pc[0] / pc[2] + k.cx
    v = k.fy * pc[1] / pc[2] + k.cy
    assert img.seg[int(v), int(u)] == box


def test_sim_camera_floor_pixels_backproject_to_the_floor():
    with Sim("train", 2, width=256, height=256) as sim:
        sim.robot.set_joint_positions({"head_tilt_joint": 0.6})
        rgb, depth, seg = sim.render()
        t, k = sim.camera_pose(), sim.intrinsics
        floors = set(sim.scene.floor_ids)
        rows, cols = np.nonzero(np.isin(seg, list(floors)))
        assert rows.size > 100
        z = [unproject(c + 0.5, r + 0.5, float(depth[r, c]), k, t)[2] for r, c in zip(rows[::37], cols[::37])]
        # the floor's top is z = 0; depth-buffer quantisation grows with range (~1 cm at 8 m)
        assert np.abs(z).max() < 0.015
        # the optical frame sits at the tf chain's end, at head height, looking down
        assert np.allclose(sim.robot.compose(sim.robot.tf_chain()), t, atol=1e-6)
        assert 0.9 < t[2, 3] < 1.5 and t[2, 2] < 0


def test_egl_renderer_when_it_loads_agrees_with_the_pinhole_model():
    cid = p.connect(p.DIRECT)
    try:
        cam = HeadCamera(cid, 160, 120, 70.0, renderer="egl")     # before any body, as EGL needs
        if cam.renderer != "egl":
            pytest.skip("the eglRenderer plugin does not load here")
        centre, half = np.array([2.5, 0.0, 0.5]), np.array([0.3, 0.5, 0.5])
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=(0.2, 0.6, 0.2, 1),
                                  physicsClientId=cid)
        box = p.createMultiBody(0, col, vis, basePosition=centre.tolist(), physicsClientId=cid)
        t = look_at((0.0, -0.3, 1.2), centre)
        img = cam.render(t)
        rows, cols = np.nonzero(img.seg == box)
        assert rows.size > 200
        errs = [np.max(np.abs(np.asarray(unproject(c + 0.5, r + 0.5, float(img.depth[r, c]), cam.intrinsics, t)) - centre) - half)
                for r, c in zip(rows[::11], cols[::11])]
        assert np.median(np.abs(errs)) < 0.003
        with pytest.raises(ValueError):
            HeadCamera(cid, renderer="egl")                       # bodies exist already
    finally:
        p.disconnect(cid)


def test_renderer_choice(box_world):
    """(The render time is measured by bench/bench_sim.py.)"""
    cid = box_world[0]
    cam = HeadCamera(cid, 512, 512, 90.0, renderer="auto")
    if not _gpu_render_device():
        assert cam.renderer == "tiny"
    with pytest.raises(ValueError):
        HeadCamera(cid, renderer="vulkan")
    frame = cam.render(look_at((0.0, 0.0, 1.2), (3.0, 0.4, 0.5)))
    assert frame.rgb.shape == (512, 512, 3) and frame.depth.shape == (512, 512)
