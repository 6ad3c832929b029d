"""Procedural meshes: every object category builds a closed, outward-facing mesh of plausible
size resting on z = 0; OBJ bytes are deterministic; receptacle parts have metric UVs; and in
PyBullet each object settles upright on a plane, renders in TinyRenderer (textured, not black)
and follows a suction-like fixed constraint lifted 0.3 m."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
import pytest

from recorders.pybullet_fetch.scenes.meshes import (
    OBJECT_CATEGORIES,
    Mesh,
    MeshError,
    box_mesh,
    cylinder_mesh,
    extrude,
    merge,
    mesh_file,
    object_mesh,
    revolve,
)

CATEGORIES = sorted(OBJECT_CATEGORIES)
THIN = {"phone": 0.007}          # real objects thinner than the general 2 cm lower bound
HZ = 240


def volume(m: Mesh) -> float:
    """Signed volume by the divergence theorem: > 0 for a closed mesh with outward faces."""
    v = m.vertices[m.faces]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6)


def unmatched_edges(m: Mesh) -> int:
    """Directed edges (between positions) without their reverse: 0 for a closed, consistently
    oriented surface."""
    key = np.unique(np.round(m.vertices, 7), axis=0, return_inverse=True)[1].reshape(-1)
    count: Counter[tuple[int, int]] = Counter()
    for a, b, c in key[m.faces].tolist():
        count.update([(a, b), (b, c), (c, a)])
    return sum(1 for (a, b), n in count.items() if count.get((b, a), 0) != n)


def test_catalogue_of_categories() -> None:
    assert len(OBJECT_CATEGORIES) >= 32
    assert list(OBJECT_CATEGORIES) == CATEGORIES
    for dims in OBJECT_CATEGORIES.values():
        assert dims and all(isinstance(v, float) and v > 0 for v in dims.values())


@pytest.mark.parametrize("category", CATEGORIES)
def test_object_mesh_is_closed_outward_and_plausible(category: str) -> None:
    m = object_mesh(category)
    v, uv, f = m.vertices, m.uvs, m.faces
    assert v.dtype == np.float64 and uv.dtype == np.float64 and f.dtype == np.int64
    assert v.shape[1] == 3 and uv.shape == (len(v), 2) and f.shape[1] == 3
    assert np.isfinite(v).all() and np.isfinite(uv).all() and (uv >= 0).all()
    assert f.min() >= 0 and f.max() < len(v)
    assert 12 <= len(f) <= 1500
    lo, hi = v.min(axis=0), v.max(axis=0)
    assert lo[2] == pytest.approx(0.0, abs=1e-12)
    assert (lo[:2] + hi[:2]) / 2 == pytest.approx((0.0, 0.0), abs=1e-12)
    ext = m.extent()
    assert ext == pytest.approx(tuple(hi - lo))
    assert all(THIN.get(category, 0.02) <= e <= 0.35 for e in ext), ext
    assert unmatched_edges(m) == 0
    assert 0 < volume(m) <= ext[0] * ext[1] * ext[2] * (1 + 1e-9)
    normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    outward = np.einsum("ij,ij->i", v[f].mean(axis=1) - v.mean(axis=0), normals)
    assert outward.sum() > 0


def test_dims_resize_and_defaults_are_kept() -> None:
    default = object_mesh("mug")
    wide = object_mesh("mug", {"radius": 0.05})
    assert wide.extent()[1] == pytest.approx(0.1, abs=1e-6)
    assert wide.extent()[2] == pytest.approx(default.extent()[2])
    assert object_mesh("box", {"length": 0.3, "width": 0.1, "height": 0.05}).extent() == pytest.approx((0.3, 0.1, 0.05))
    assert OBJECT_CATEGORIES["mug"]["radius"] == 0.04


def test_every_category_scales_with_its_dims() -> None:
    for category, dims in OBJECT_CATEGORIES.items():
        big = object_mesh(category, {k: 1.25 * v for k, v in dims.items()})
        assert big.extent() == pytest.approx(tuple(1.25 * e for e in object_mesh(category).extent()), rel=0.02), category
        assert unmatched_edges(big) == 0 and volume(big) > 0


def test_to_obj_is_deterministic_and_complete() -> None:
    a, b = object_mesh("teapot").to_obj(), object_mesh("teapot").to_obj()
    assert a == b
    m = object_mesh("teapot")
    lines = a.decode("ascii").splitlines()
    kinds = Counter(line.split()[0] for line in lines if not line.startswith("#"))
    assert kinds == {"v": len(m.vertices), "vt": len(m.vertices), "vn": len(m.vertices), "f": len(m.faces)}
    vs = np.array([[float(x) for x in line.split()[1:]] for line in lines if line.startswith("v ")])
    assert vs == pytest.approx(m.vertices, abs=1e-5)
    ns = np.array([[float(x) for x in line.split()[1:]] for line in lines if line.startswith("vn ")])
    assert np.linalg.norm(ns, axis=1) == pytest.approx(np.ones(len(ns)), abs=1e-4)
    for line in lines:
        if line.startswith(("v ", "vt ", "vn ")):
            assert all(len(x.split(".")[1]) == 5 and x != "-0.00000" for x in line.split()[1:])
    first = next(line for line in lines if line.startswith("f "))
    i = first.split()[1].split("/")
    assert i[0] == i[1] == i[2]


def test_box_mesh_has_metric_uvs_on_every_face() -> None:
    tile = 0.25
    m = box_mesh((1.0, 0.5, 0.25), tile)
    assert len(m.vertices) == 24 and len(m.faces) == 12
    assert (m.vertices.min(axis=0), m.vertices.max(axis=0)) == (pytest.approx((-1, -0.5, -0.25)), pytest.approx((1, 0.5, 0.25)))
    assert volume(m) == pytest.approx(2 * 1 * 0.5)
    assert unmatched_edges(m) == 0
    full = np.array([2.0, 1.0, 0.5])
    for face in range(6):
        idx = np.arange(4 * face, 4 * face + 4)
        vv, uv = m.vertices[idx], m.uvs[idx]
        axis = int(np.flatnonzero(np.ptp(vv, axis=0) == 0)[0])
        spans = sorted(np.ptp(uv, axis=0))
        assert spans == pytest.approx(sorted(np.delete(full, axis) / tile))
    top = next(np.arange(4 * i, 4 * i + 4) for i in range(6) if np.allclose(m.vertices[4 * i:4 * i + 4, 2], 0.25))
    assert np.ptp(m.uvs[top, 0]) == pytest.approx(2 / tile)     # the 2 m side of the top face


def test_cylinder_mesh_is_centred_with_arc_length_uvs() -> None:
    r, h, tile, n = 0.3, 0.4, 0.1, 24
    m = cylinder_mesh(r, h, tile, segments=n)
    assert m.extent() == pytest.approx((2 * r, 2 * r, 2 * h), rel=1e-3)
    assert m.vertices.min(axis=0) + m.vertices.max(axis=0) == pytest.approx((0, 0, 0), abs=1e-9)
    polygon_area = 0.5 * n * r * r * math.sin(2 * math.pi / n)
    assert volume(m) == pytest.approx(polygon_area * 2 * h)
    assert unmatched_edges(m) == 0
    radial = np.hypot(m.vertices[:, 0], m.vertices[:, 1])
    side = [i for i, (a, b, c) in enumerate(m.faces) if np.ptp(m.vertices[[a, b, c], 2]) > 0]
    side_v = np.unique(m.faces[side])
    assert np.allclose(radial[side_v], r)
    assert np.ptp(m.uvs[side_v, 0]) == pytest.approx(2 * math.pi * r / tile)
    dv = m.uvs[side_v, 1] - m.vertices[side_v, 2] / tile
    assert np.allclose(dv, np.round(dv[0]))                      # v = z / tile (plus whole tiles)


def test_revolve_hollow_and_ring_profiles() -> None:
    R, H, w = 0.1, 0.08, 0.01
    cup = revolve([(0, 0), (R, 0), (R, H), (R - w, H), (R - w, w), (0, w)], 0.1, segments=32)
    k = 32 * math.sin(2 * math.pi / 32) / (2 * math.pi)         # polygon / circle area
    assert volume(cup) == pytest.approx(k * math.pi * (R * R * H - (R - w) ** 2 * (H - w)), rel=1e-9)
    assert unmatched_edges(cup) == 0
    ring = revolve([(0.03, 0), (0.05, 0), (0.05, 0.02), (0.03, 0.02), (0.03, 0)], 0.1)
    assert unmatched_edges(ring) == 0
    assert volume(ring) > 0
    assert np.hypot(ring.vertices[:, 0], ring.vertices[:, 1]).min() == pytest.approx(0.03)
    assert unmatched_edges(revolve([(0.05, 0.0), (0.05, 0.1)], 0.1)) == 0   # open ends get discs


def test_extrude_non_convex_outline_either_winding() -> None:
    ell = [(0, 0), (0.3, 0), (0.3, 0.1), (0.1, 0.1), (0.1, 0.2), (0, 0.2)]
    for outline in (ell, ell[::-1]):
        m = extrude(outline, 0.05, 0.1)
        assert volume(m) == pytest.approx((0.3 * 0.1 + 0.1 * 0.1) * 0.05)
        assert unmatched_edges(m) == 0
        assert m.vertices[:, 2].min() == 0 and m.vertices[:, 2].max() == pytest.approx(0.05)


def test_merge_rests_and_centres() -> None:
    a = box_mesh((0.1, 0.1, 0.1), 0.1)
    b = cylinder_mesh(0.05, 0.05, 0.1)
    m = merge(a, Mesh(b.vertices + (0.3, 0.0, 0.5), b.uvs, b.faces))
    assert len(m.vertices) == len(a.vertices) + len(b.vertices)
    assert len(m.faces) == len(a.faces) + len(b.faces)
    lo, hi = m.vertices.min(axis=0), m.vertices.max(axis=0)
    assert lo[2] == 0 and (lo[:2] + hi[:2]) / 2 == pytest.approx((0, 0), abs=1e-12)
    assert m.extent() == pytest.approx((0.45, 0.2, 0.65))


@pytest.mark.parametrize(("call", "needle"), [
    (lambda: object_mesh("spaceship"), "spaceship"),
    (lambda: object_mesh("mug", {"diameter": 0.1}), "diameter"),
    (lambda: object_mesh("mug", {"radius": -0.1}), "radius"),
    (lambda: object_mesh("mug", {"height": float("nan")}), "height"),
    (lambda: object_mesh("bowl", {"wall": 0.05}), "wall"),
    (lambda: object_mesh("mug", tile_m=0), "tile_m"),
    (lambda: box_mesh((0.1, 0.0, 0.1), 0.1), "half[1]"),
    (lambda: cylinder_mesh(0.1, 0.1, 0.1, segments=2), "segments"),
    (lambda: revolve([(-0.1, 0), (0.1, 1)], 0.1), "radii"),
    (lambda: extrude([(0, 0), (1, 0), (2, 0)], 0.1, 0.1), "outline"),
])
def test_bad_input_names_what_is_wrong(call, needle: str) -> None:
    with pytest.raises(MeshError, match=None) as info:
        call()
    assert needle in str(info.value)
    assert isinstance(info.value, ValueError)


def test_mesh_file_is_cached_by_key(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path))
    m = object_mesh("can")
    path = mesh_file("can:default", m)
    assert path.parent == tmp_path / "assets" and path.suffix == ".obj"
    assert path.read_bytes() == m.to_obj()
    assert mesh_file("can:default", object_mesh("fruit_apple")) == path   # the key decides
    assert mesh_file("can:other", m) != path


# --------------------------------------------------------------------------- PyBullet

@pytest.fixture(scope="module")
def texture_png(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A bright checker: a body drawn with negative (black) UVs would show up dark."""
    img = np.full((32, 32, 3), 220, np.uint8)
    img[::4, :] = (200, 170, 90)
    img[:, ::4] = (200, 170, 90)
    path = tmp_path_factory.mktemp("tex") / "checker.png"
    cv2.imwrite(str(path), img)
    return str(path)


@pytest.fixture
def client(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path))
    c = p.connect(p.DIRECT)
    p.setGravity(0, 0, -9.81, physicsClientId=c)
    p.setTimeStep(1 / HZ, physicsClientId=c)
    plane = p.createCollisionShape(p.GEOM_BOX, halfExtents=(1, 1, 0.05), physicsClientId=c)
    p.createMultiBody(0, plane, -1, basePosition=(0, 0, -0.05), physicsClientId=c)
    yield c
    p.disconnect(c)


def _object_body(c: int, category: str, texture: str) -> tuple[int, Mesh]:
    m = object_mesh(category)
    path = str(mesh_file(f"{category}:test", m))
    col = p.createCollisionShape(p.GEOM_MESH, fileName=path, physicsClientId=c)
    vis = p.createVisualShape(p.GEOM_MESH, fileName=path, physicsClientId=c)
    assert col >= 0 and vis >= 0
    body = p.createMultiBody(0.2, col, vis, basePosition=(0, 0, 0.01), baseInertialFramePosition=(0, 0, m.extent()[2] / 2),
                             physicsClientId=c)
    tex = p.loadTexture(texture, physicsClientId=c)
    p.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=(1, 1, 1, 1), physicsClientId=c)
    return body, m


@pytest.mark.parametrize("category", CATEGORIES)
def test_object_settles_renders_and_lifts_in_pybullet(category: str, client: int, texture_png: str) -> None:
    c = client
    body, m = _object_body(c, category, texture_png)
    _, _, height = m.extent()
    for _ in range(2 * HZ):
        p.stepSimulation(physicsClientId=c)
    lin, ang = p.getBaseVelocity(body, physicsClientId=c)
    assert np.linalg.norm(lin) < 0.01 and np.linalg.norm(ang) < 0.1, (lin, ang)
    lo, hi = p.getAABB(body, -1, physicsClientId=c)
    assert -0.005 < lo[2] < 0.005, lo                                 # on the plane, not through it
    assert hi[2] - lo[2] == pytest.approx(height, abs=max(0.006, 0.08 * height))   # upright, as made
    (x, y, _), _ = p.getBasePositionAndOrientation(body, physicsClientId=c)
    assert math.hypot(x, y) < 0.02

    eye = (0.35, -0.35, 0.3)
    view = p.computeViewMatrix(eye, (0, 0, height / 2), (0, 0, 1))
    proj = p.computeProjectionMatrixFOV(50, 1, 0.05, 3)
    w, h, rgb, _, seg = p.getCameraImage(128, 128, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=c)
    seg = np.reshape(seg, (h, w))
    pixels = np.reshape(rgb, (h, w, 4))[..., :3][seg == body]
    assert len(pixels) >= 30, len(pixels)
    assert (pixels.max(axis=1) < 30).mean() < 0.02                   # textured and lit, no black faces

    top = hi[2]
    hand_half = (0.01, 0.01, 0.005)
    hand = p.createMultiBody(0, p.createCollisionShape(p.GEOM_BOX, halfExtents=hand_half, physicsClientId=c), -1,
                             basePosition=(x, y, top + hand_half[2]), physicsClientId=c)
    hand_pos, hand_orn = p.getBasePositionAndOrientation(hand, physicsClientId=c)
    obj_pos, obj_orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
    inv_pos, inv_orn = p.invertTransform(hand_pos, hand_orn)
    rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, obj_pos, obj_orn)
    p.createConstraint(hand, -1, body, -1, p.JOINT_FIXED, (0, 0, 0), rel_pos, (0, 0, 0), rel_orn, physicsClientId=c)
    z0 = obj_pos[2]
    for i in range(1, HZ + 1):
        p.resetBasePositionAndOrientation(hand, (x, y, top + hand_half[2] + 0.3 * i / HZ), hand_orn, physicsClientId=c)
        p.stepSimulation(physicsClientId=c)
    for _ in range(HZ // 4):
        p.stepSimulation(physicsClientId=c)
    lifted, _ = p.getBasePositionAndOrientation(body, physicsClientId=c)
    assert lifted[2] - z0 == pytest.approx(0.3, abs=0.01)
    assert math.hypot(lifted[0] - x, lifted[1] - y) < 0.01
