"""Procedural scene textures: every material and pattern renders, deterministically, with real
structure around its base colour and seamless repeats; bad specs are refused by name; the
cached PNG is the rendered image and PyBullet's TinyRenderer draws it on a mesh."""

from __future__ import annotations

import hashlib
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
import pytest

from recorders.pybullet_fetch.scenes import textures
from recorders.pybullet_fetch.scenes.textures import (
    MATERIALS,
    PATTERNS,
    TILE_M,
    TextureError,
    TextureSpec,
    render_texture,
    texture_file,
    texture_png,
)

REPO = Path(__file__).resolve().parent.parent
BASE = (0.55, 0.45, 0.35)
ACCENT = (0.1, 0.2, 0.8)
NEAR_UNIFORM = ("painted", "plaster")


@pytest.mark.parametrize("pattern", PATTERNS)
@pytest.mark.parametrize("material", MATERIALS)
def test_every_material_and_pattern_renders_an_rgb_square(material: str, pattern: str) -> None:
    img = render_texture(TextureSpec(material, BASE, 3, pattern, ACCENT, size=64))
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
    assert img.flags.c_contiguous


@pytest.mark.parametrize("size", [32, 128, 512])
def test_every_allowed_size_renders(size: int) -> None:
    for material in ("wood", "leather", "fabric"):
        img = render_texture(TextureSpec(material, BASE, 1, "floral", ACCENT, size=size))
        assert img.shape == (size, size, 3) and img.dtype == np.uint8


def test_render_and_png_are_deterministic() -> None:
    for material in MATERIALS:
        spec = TextureSpec(material, BASE, 11, "speckled", ACCENT)
        again = TextureSpec(material, BASE, 11, "speckled", ACCENT)
        assert np.array_equal(render_texture(spec), render_texture(again))
        assert texture_png(spec) == texture_png(again)


def test_render_is_the_same_in_a_fresh_process() -> None:
    cases = [(m, PATTERNS[i % len(PATTERNS)]) for i, m in enumerate(MATERIALS)]
    here = [hashlib.sha256(render_texture(TextureSpec(m, BASE, 5, pat, ACCENT)).tobytes()).hexdigest()
            for m, pat in cases]
    code = ("import hashlib\n"
            "from recorders.pybullet_fetch.scenes.textures import TextureSpec, render_texture\n"
            f"for m, pat in {cases!r}:\n"
            f"    img = render_texture(TextureSpec(m, {BASE!r}, 5, pat, {ACCENT!r}))\n"
            "    print(hashlib.sha256(img.tobytes()).hexdigest())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120,
                         check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == here


@pytest.mark.parametrize("material", MATERIALS)
def test_different_seeds_give_different_textures(material: str) -> None:
    a = render_texture(TextureSpec(material, BASE, 1))
    b = render_texture(TextureSpec(material, BASE, 2))
    assert not np.array_equal(a, b)
    assert np.abs(a.astype(int) - b.astype(int)).mean() > 0.3


def test_patterns_do_not_change_the_material_stream() -> None:
    # The same seed gives the same grain under any pattern: off the pattern the pixels agree.
    plain = render_texture(TextureSpec("wood", BASE, 4))
    dotted = render_texture(TextureSpec("wood", BASE, 4, "dotted", ACCENT))
    same = np.all(plain == dotted, axis=2)
    assert 0.3 < same.mean() < 1.0


@pytest.mark.parametrize("material", MATERIALS)
def test_each_material_has_structure_around_its_base_colour(material: str) -> None:
    img = render_texture(TextureSpec(material, BASE, 7, size=128)).astype(float)
    std = img.reshape(-1, 3).std(axis=0)
    mean = img.reshape(-1, 3).mean(axis=0) / 255.0
    if material in NEAR_UNIFORM:
        assert np.all(std > 0.3) and np.all(std < 8.0), std
    else:
        assert np.all(std > 2.0), std
    assert np.all(np.abs(mean - np.array(BASE)) < 0.08), (mean, BASE)
    # Channel order is RGB: a red base stays red.
    red = render_texture(TextureSpec(material, (0.8, 0.15, 0.1), 7)).reshape(-1, 3).mean(axis=0)
    assert red[0] > red[1] > red[2] - 1 and red[0] > 2 * red[2]


@pytest.mark.parametrize("material", MATERIALS)
def test_black_and_white_surfaces_keep_structure(material: str) -> None:
    least = 0.1 if material in NEAR_UNIFORM else 0.5
    for rgb in ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)):
        assert render_texture(TextureSpec(material, rgb, 2)).std() > least, rgb


@pytest.mark.parametrize("pattern", [pat for pat in PATTERNS if pat != "plain"])
def test_patterns_draw_in_the_accent_colour(pattern: str) -> None:
    img = render_texture(TextureSpec("painted", BASE, 3, pattern, ACCENT)).astype(float) / 255.0
    to_accent = np.linalg.norm(img - np.array(ACCENT), axis=2)
    to_base = np.linalg.norm(img - np.array(BASE), axis=2)
    share = (to_accent < to_base).mean()
    assert 0.005 < share < 0.8, share
    plain = render_texture(TextureSpec("painted", BASE, 3, "plain", ACCENT)).astype(float) / 255.0
    plain_share = (np.linalg.norm(plain - np.array(ACCENT), axis=2) < np.linalg.norm(plain - np.array(BASE), axis=2))
    assert plain_share.sum() == 0


@pytest.mark.parametrize("pattern", ["plain", "striped", "dotted", "floral", "speckled"])
@pytest.mark.parametrize("material", MATERIALS)
def test_textures_repeat_without_visible_seams(material: str, pattern: str) -> None:
    """Every feature is periodic on the tile, so the last row/column runs on into the first."""
    img = render_texture(TextureSpec(material, BASE, 9, pattern, ACCENT)).astype(float)
    for axis in (0, 1):
        steps = np.abs(np.diff(img, axis=axis, append=np.take(img, [0], axis=axis)))
        per_line = steps.mean(axis=tuple(a for a in range(3) if a != axis))
        wrap, inside = per_line[-1], per_line[:-1]
        # The step across the repeat is no outlier: like a step inside (a stripe's edge may fall on it).
        assert wrap <= 1.25 * inside.max() + 1.0, (axis, wrap, inside.max())
        if pattern == "plain":  # no sharp pattern edges: like a typical step inside
            assert wrap <= 3.0 * np.median(inside) + 2.0, (axis, wrap, np.median(inside))


@pytest.mark.parametrize(("kwargs", "named"), [
    ({"material": "wod"}, "'wod'"),
    ({"material": ""}, "''"),
    ({"pattern": "zigzag"}, "'zigzag'"),
    ({"size": 100}, "100"),
    ({"size": 16}, "16"),
    ({"size": 1024}, "1024"),
    ({"size": 0}, "0"),
    ({"size": 128.0}, "128.0"),
    ({"seed": -1}, "-1"),
    ({"seed": 1.5}, "1.5"),
    ({"rgb": (1.2, 0.0, 0.0)}, "1.2"),
    ({"rgb": (0.5, 0.5)}, "(0.5, 0.5)"),
    ({"accent": (0.0, float("nan"), 0.0)}, "nan"),
])
def test_bad_specs_raise_texture_error_naming_the_value(kwargs: dict, named: str) -> None:
    fields = {"material": "wood", "rgb": BASE, "seed": 0, **kwargs}
    with pytest.raises(TextureError, match=re.escape(named)):
        TextureSpec(**fields)
    assert issubclass(TextureError, ValueError)


def test_key_names_every_field_with_floats_to_four_decimals() -> None:
    spec = TextureSpec("stone", (0.123456, 0.5, 1), 42, "checked", (0, 0.25, 0.99999), 256)
    key = spec.key()
    assert key == ("material=stone;rgb=0.1235,0.5000,1.0000;seed=42;pattern=checked;"
                   "accent=0.0000,0.2500,1.0000;size=256")
    assert spec.rgb == (0.123456, 0.5, 1.0) and isinstance(spec.rgb, tuple)
    near = TextureSpec("stone", (0.12346, 0.5, 1), 42, "checked", (0, 0.25, 1), 256)
    assert near.key() == key
    assert np.array_equal(render_texture(near), render_texture(spec))  # equal keys, equal images
    others = [TextureSpec("wood", (0.123456, 0.5, 1), 42, "checked", (0, 0.25, 1), 256),
              TextureSpec("stone", (0.2, 0.5, 1), 42, "checked", (0, 0.25, 1), 256),
              TextureSpec("stone", (0.123456, 0.5, 1), 43, "checked", (0, 0.25, 1), 256),
              TextureSpec("stone", (0.123456, 0.5, 1), 42, "dotted", (0, 0.25, 1), 256),
              TextureSpec("stone", (0.123456, 0.5, 1), 42, "checked", (0, 0.3, 1), 256),
              TextureSpec("stone", (0.123456, 0.5, 1), 42, "checked", (0, 0.25, 1), 128)]
    assert len({key, *(o.key() for o in others)}) == 7


def test_tile_sizes_per_material() -> None:
    assert set(TILE_M) == set(MATERIALS)
    for material in MATERIALS:
        tile = TextureSpec(material, BASE, 0).tile_m
        assert tile == TILE_M[material] and 0.05 <= tile <= 2.0
    assert TextureSpec("tiles", BASE, 0).tile_m == pytest.approx(0.6)
    assert TextureSpec("ceramic", BASE, 0).tile_m < TextureSpec("wood", BASE, 0).tile_m


def test_texture_file_is_written_once_and_holds_the_pixels(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path))
    spec = TextureSpec("tiles", BASE, 3, "floral", ACCENT)
    path = texture_file(spec)
    assert path.is_file() and path.suffix == ".png" and tmp_path in path.parents
    stamp = path.stat().st_mtime_ns

    def no_rewrite(_spec: TextureSpec) -> bytes:
        raise AssertionError("the cached file was made again")

    monkeypatch.setattr(textures, "texture_png", no_rewrite)
    assert texture_file(TextureSpec("tiles", BASE, 3, "floral", ACCENT)) == path
    assert path.stat().st_mtime_ns == stamp
    monkeypatch.undo()
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path))
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert bgr is not None
    assert np.array_equal(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), render_texture(spec))
    assert path.read_bytes() == texture_png(spec)
    other = texture_file(TextureSpec("tiles", BASE, 4, "floral", ACCENT))
    assert other != path and other.is_file()


_QUAD_OBJ = """# a 2 m square in z = 0, UVs repeating the texture 3 times each way
v -1 -1 0
v 1 -1 0
v 1 1 0
v -1 1 0
vt 0 0
vt 3 0
vt 3 3
vt 0 3
vn 0 0 1
f 1/1/1 2/2/1 3/3/1
f 1/1/1 3/3/1 4/4/1
"""


def _render_quad(client: int, body: int) -> np.ndarray:
    view = p.computeViewMatrix([0, 0, 1.2], [0, 0, 0], [0, 1, 0], physicsClientId=client)
    proj = p.computeProjectionMatrixFOV(60, 1.0, 0.1, 10, physicsClientId=client)
    _, _, rgba, _, seg = p.getCameraImage(96, 96, view, proj, renderer=p.ER_TINY_RENDERER,
                                          physicsClientId=client)
    rgb = np.asarray(rgba, np.uint8).reshape(96, 96, 4)[..., :3]
    assert np.all(np.asarray(seg).reshape(96, 96)[16:80, 16:80] == body)  # the quad fills the middle
    return rgb[16:80, 16:80].astype(float)


def test_pybullet_draws_the_texture_on_a_mesh(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path / "cache"))
    obj = tmp_path / "quad.obj"
    obj.write_text(_QUAD_OBJ)
    path = texture_file(TextureSpec("wood", BASE, 2, "checked", ACCENT, size=64))
    client = p.connect(p.DIRECT)
    try:
        shape = p.createVisualShape(p.GEOM_MESH, fileName=str(obj), physicsClientId=client)
        body = p.createMultiBody(0, baseVisualShapeIndex=shape, physicsClientId=client)
        bare = _render_quad(client, body)
        tex = p.loadTexture(str(path), physicsClientId=client)
        assert tex >= 0
        p.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
        drawn = _render_quad(client, body)
    finally:
        p.disconnect(client)
    assert drawn.std() > 0 and drawn.reshape(-1, 3).std(axis=0).min() > 5.0
    assert drawn.std() > bare.std() + 5.0
