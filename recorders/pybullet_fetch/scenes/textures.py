"""Seeded procedural textures for floors, walls, ceilings, furniture and objects (numpy + OpenCV).

A :class:`TextureSpec` names a material (its structure: planks, tiles, weave, veins, ...), a base
colour, a seed and an optional pattern overlaid in an accent colour; :func:`render_texture` turns
it into one square RGB tile that covers :attr:`TextureSpec.tile_m` metres (meshes carry UVs in
metres divided by ``tile_m`` and the renderer wraps UVs, so the tile repeats).

Every feature is exactly periodic on the tile, so repeats are seamless: noise is band-limited in
the Fourier domain at integer frequencies (cycles per tile, drawn independently of the image size,
so a spec looks the same at 64 px and at 512 px), sines have integer frequencies, and plank,
tile, cell and pattern grids have an integer count per tile with wrapped distances. Shading is a
deviation field ``d`` applied to the colour field (darken by ``c * (1 + d)`` where ``d < 0``,
lighten towards white where ``d > 0``), so black and white surfaces keep structure too.

All randomness is ``numpy.random.default_rng(spec.seed)`` (spawned into a material and a pattern
stream): the same spec gives the same pixels on every run. Colours are rounded to 4 decimals,
as in :meth:`TextureSpec.key`, so specs with equal keys render the same image. This module's
source is part of every cached file's key (``asset_cache.generator_digest``): an edit here
never reads a PNG written by the older code.
"""

from __future__ import annotations

import math
import operator
import pathlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from owmm_logs.images import encode_png

from .asset_cache import cached_file

__all__ = ["MATERIALS", "PATTERNS", "TILE_M", "TextureError", "TextureSpec", "render_texture", "texture_file",
           "texture_png"]

MATERIALS: tuple[str, ...] = ("wood", "tiles", "carpet", "plaster", "fabric", "metal", "painted", "stone",
                              "ceramic", "plastic", "leather", "paper")
PATTERNS: tuple[str, ...] = ("plain", "striped", "dotted", "checked", "speckled", "floral")

#: Metres one texture image covers, per material.
TILE_M: dict[str, float] = {
    "wood": 0.6,      # 4 planks of 15 cm across, two butt joints per plank along
    "tiles": 0.6,     # 2 x 2 tiles of 30 cm
    "carpet": 0.5,
    "plaster": 1.0,
    "fabric": 0.3,
    "metal": 0.5,
    "painted": 1.0,
    "stone": 0.8,     # marble slab veins
    "ceramic": 0.15,
    "plastic": 0.15,
    "leather": 0.4,   # 16 x 16 grain cells of 2.5 cm
    "paper": 0.2,
}

_MIN_SIZE, _MAX_SIZE = 32, 512
Array = np.ndarray


class TextureError(ValueError):
    """A texture spec that cannot be rendered: unknown material or pattern, bad size, seed or colour."""


def _colour(name: str, value: object) -> tuple[float, float, float]:
    try:
        rgb = tuple(float(c) for c in value)  # type: ignore[attr-defined]  # untrusted spec value: a non-iterable raises TypeError, caught below
    except (TypeError, ValueError):
        raise TextureError(f"{name} must be three numbers in 0..1, got {value!r}") from None
    if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):  # also rejects NaN
        raise TextureError(f"{name} must be three numbers in 0..1, got {value!r}")
    return (rgb[0], rgb[1], rgb[2])


def _r4(x: float) -> float:
    return round(x, 4) + 0.0  # + 0.0 turns -0.0 into 0.0


@dataclass(frozen=True)
class TextureSpec:
    """What a texture is made of; validated on construction (raises :class:`TextureError`).

    `material` is one of :data:`MATERIALS`, `rgb` the base colour (0..1 each), `seed` a
    non-negative int for the variation inside the material (grain, tile jitter, noise),
    `pattern` one of :data:`PATTERNS` drawn in the `accent` colour, `size` the square image side
    in pixels (a power of two, 32..512).
    """

    material: str
    rgb: tuple[float, float, float]
    seed: int
    pattern: str = "plain"
    accent: tuple[float, float, float] = (1.0, 1.0, 1.0)
    size: int = 128

    def __post_init__(self) -> None:
        if self.material not in MATERIALS:
            raise TextureError(f"unknown material {self.material!r}; expected one of {', '.join(MATERIALS)}")
        if self.pattern not in PATTERNS:
            raise TextureError(f"unknown pattern {self.pattern!r}; expected one of {', '.join(PATTERNS)}")
        size = self.size
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not (
                _MIN_SIZE <= size <= _MAX_SIZE and size & (size - 1) == 0):
            raise TextureError(f"bad texture size {size!r}: must be a power of two in {_MIN_SIZE}..{_MAX_SIZE}")
        try:
            seed = operator.index(self.seed)
        except TypeError:
            raise TextureError(f"bad texture seed {self.seed!r}: must be a non-negative int") from None
        if isinstance(self.seed, bool) or seed < 0:
            raise TextureError(f"bad texture seed {self.seed!r}: must be a non-negative int")
        object.__setattr__(self, "seed", int(seed))
        object.__setattr__(self, "size", int(size))
        object.__setattr__(self, "rgb", _colour("rgb", self.rgb))
        object.__setattr__(self, "accent", _colour("accent", self.accent))

    def key(self) -> str:
        """Canonical text of every field (floats rounded to 4 decimals): the cache file's name."""
        def col(c: tuple[float, float, float]) -> str:
            return ",".join(f"{_r4(x):.4f}" for x in c)
        return (f"material={self.material};rgb={col(self.rgb)};seed={self.seed};pattern={self.pattern};"
                f"accent={col(self.accent)};size={self.size}")

    @property
    def tile_m(self) -> float:
        """Metres of surface one image covers (per material, see :data:`TILE_M`)."""
        return TILE_M[self.material]


# ---------------------------------------------------------------------------------------------
# Periodic building blocks. Coordinates u (columns) and v (rows) run over [0, 1) at pixel centres.


@lru_cache(maxsize=8)
def _grid(n: int) -> tuple[Array, Array]:
    t = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(t, t)
    u.flags.writeable = False
    v.flags.writeable = False
    return u, v


def _noise(rng: np.random.Generator, n: int, lo: float, hi: int, beta: float = 1.0,
           ax: float = 1.0, ay: float = 1.0) -> Array:
    """Periodic noise with unit std, frequencies |(ax kx, ay ky)| in [lo, hi] cycles per tile,
    amplitude falling as 1/f**beta. Coefficients are drawn for a (2hi+1) x (hi+1) grid whatever
    `n` is, so low-frequency noise is the same surface at every image size."""
    h = int(hi)
    draw = rng.standard_normal((2, 2 * h + 1, h + 1))
    hc = min(h, n // 2 - 1)
    ky = np.arange(-hc, hc + 1)[:, None]
    kx = np.arange(hc + 1)[None, :]
    r = np.hypot(kx * ax, ky * ay)
    amp = np.where((r >= lo) & (r <= hi), 1.0 / np.maximum(r, 1.0) ** beta, 0.0)
    spec = np.zeros((n, n // 2 + 1), complex)
    sub = (draw[0] + 1j * draw[1])[h - hc:h + hc + 1, :hc + 1]
    spec[np.arange(-hc, hc + 1) % n, :hc + 1] = sub * amp
    f = np.fft.irfft2(spec, s=(n, n))
    f -= f.mean()
    s = f.std()
    return f / s if s > 0 else f


def _white(rng: np.random.Generator, n: int, blur: bool = False) -> Array:
    """Per-pixel noise with unit std (periodic: a 2x2 wrapped box blur when `blur`)."""
    w = rng.standard_normal((n, n))
    if blur:
        w = w + np.roll(w, 1, 0)
        w = w + np.roll(w, 1, 1)
        w /= w.std()
    return w


def _wrapdist(x: Array) -> Array:
    """Distance of x to the nearest integer."""
    return np.abs(x - np.round(x))


def _line(dist: Array, half_width: float, n: int) -> Array:
    """Antialiased 0..1 mask of points within `half_width` (tile units) of a line."""
    return np.clip((half_width - dist) * n + 0.5, 0.0, 1.0)


def _shade(c: Array, d: Array) -> Array:
    """Colour field `c` (n x n x 3) shaded by deviation `d`: darker below 0, towards white above."""
    d = np.clip(d, -1.0, 1.0)
    lighten = np.maximum(d, 0.0)[..., None]
    return c * (1.0 + np.minimum(d, 0.0)[..., None] - lighten) + lighten


# ---------------------------------------------------------------------------------------------
# Materials: each takes the colour field, the material stream and the size, returns float RGB.


def _wood(c: Array, rng: np.random.Generator, n: int) -> Array:
    u, v = _grid(n)
    planks = 4
    pv = v * planks
    p = np.floor(pv).astype(np.intp)
    j1 = rng.uniform(0.0, 1.0, planks)
    j2 = (j1 + rng.uniform(0.35, 0.65, planks)) % 1.0
    a, b = j1[p], j2[p]
    seg = 2 * p + (((u - a) % 1.0) < ((b - a) % 1.0))
    tone = rng.normal(0.0, 0.08, 2 * planks)
    phase = rng.uniform(0.0, 1.0, 2 * planks)
    rings = planks * int(rng.integers(3, 7))
    warp = _noise(rng, n, 1, 6, beta=1.5)
    streak = _noise(rng, n, 2, 64, ax=8.0)            # fibres: long along the plank (u)
    g = np.sin(2 * np.pi * (rings * v + 0.45 * warp + 0.08 * streak + phase[seg]))
    late = (0.5 + 0.5 * g) ** 6                       # narrow dark late-wood lines
    d = tone[seg] + 0.05 * g - 0.16 * late + 0.05 * streak + 0.02 * _white(rng, n)
    half = max(0.0015 / 0.6, 0.6 / n)
    seam = np.maximum(_line(_wrapdist(pv) / planks, half, n),
                      _line(np.minimum(_wrapdist(u - a), _wrapdist(u - b)), half, n))
    return _shade(c, d - 0.45 * seam)


def _tiles(c: Array, rng: np.random.Generator, n: int) -> Array:
    u, v = _grid(n)
    k = 2
    ti = np.floor(u * k).astype(np.intp)
    tj = np.floor(v * k).astype(np.intp)
    jitter = rng.normal(0.0, 0.05, (k, k))
    dist = np.minimum(_wrapdist(u * k), _wrapdist(v * k)) / k
    half = max(0.0025 / 0.6, 0.75 / n)
    grout = _line(dist, half, n)
    bevel = np.exp(-np.maximum(dist - half, 0.0) / (2.5 * half))
    d = jitter[tj, ti] + 0.03 * _noise(rng, n, 1, 8) + 0.015 * _white(rng, n) - 0.08 * bevel
    out = _shade(c, d)
    gcol = _shade(0.45 * c + 0.35, 0.04 * _white(rng, n))
    g = grout[..., None]
    return out * (1.0 - g) + gcol * g


def _carpet(c: Array, rng: np.random.Generator, n: int) -> Array:
    d = 0.11 * _white(rng, n, blur=True) + 0.06 * _noise(rng, n, 1, 6) + 0.03 * _noise(rng, n, 6, 24)
    return _shade(c, d)


def _plaster(c: Array, rng: np.random.Generator, n: int) -> Array:
    d = 0.022 * _noise(rng, n, 1, 10, beta=1.2) + 0.008 * _white(rng, n, blur=True)
    return _shade(c, d)


def _fabric(c: Array, rng: np.random.Generator, n: int) -> Array:
    u, v = _grid(n)
    k = min(int(rng.integers(60, 90)), n // 4)        # threads per tile
    weave = np.sin(2 * np.pi * k * u) * np.sin(2 * np.pi * k * v)
    threads = 0.5 * (np.cos(4 * np.pi * k * u) + np.cos(4 * np.pi * k * v))
    slub = _noise(rng, n, 1, 8)
    d = 0.10 * weave - 0.04 * threads + 0.05 * slub + 0.035 * _white(rng, n)
    return _shade(c, d)


def _metal(c: Array, rng: np.random.Generator, n: int) -> Array:
    u, v = _grid(n)
    brushed = _noise(rng, n, 1, n // 2, beta=0.3, ax=24.0)   # streaks along u
    sheen = np.cos(2 * np.pi * (u + v) + rng.uniform(0, 2 * np.pi))
    d = 0.07 * brushed + 0.08 * sheen + 0.03 * _noise(rng, n, 1, 4)
    return _shade(c, d)


def _painted(c: Array, rng: np.random.Generator, n: int) -> Array:
    d = 0.012 * _noise(rng, n, 2, 24) + 0.007 * _white(rng, n, blur=True)
    return _shade(c, d)


def _stone(c: Array, rng: np.random.Generator, n: int) -> Array:
    u, v = _grid(n)
    fa, fb = int(rng.integers(1, 3)), int(rng.integers(-2, 3))
    warp = _noise(rng, n, 1, 5, beta=1.2)
    fine = _noise(rng, n, 3, 20, beta=1.0)
    s1 = np.sin(2 * np.pi * (fa * u + fb * v) + 1.3 * warp + 0.12 * fine)
    s2 = np.sin(2 * np.pi * (fb * u - 2 * v) + 1.6 * _noise(rng, n, 1, 6) + 0.2 * fine)
    veins = np.exp(-(s1 / 0.09) ** 2)
    thin = np.exp(-(s2 / 0.05) ** 2)
    cloud = _noise(rng, n, 1, 8, beta=1.3)
    d = 0.06 * cloud - 0.32 * veins - 0.16 * thin + 0.015 * _white(rng, n)
    return _shade(c, d)


def _ceramic(c: Array, rng: np.random.Generator, n: int) -> Array:
    v = _grid(n)[1]
    glaze = np.cos(2 * np.pi * v + rng.uniform(0, 2 * np.pi))
    d = 0.025 * _noise(rng, n, 1, 5) + 0.03 * glaze + 0.008 * _white(rng, n)
    return _shade(c, d)


def _plastic(c: Array, rng: np.random.Generator, n: int) -> Array:
    d = 0.025 * _noise(rng, n, 1, 6) + 0.02 * _noise(rng, n, 16, max(n // 2, 17), beta=0.0)
    return _shade(c, d)


def _leather(c: Array, rng: np.random.Generator, n: int) -> Array:
    u, v = _grid(n)
    g = 16                                             # cells per tile (divides every size), one point each
    b = n // g
    pts = rng.uniform(0.1, 0.9, (2, g, g))
    cell = np.arange(g, dtype=float)
    ub = u.reshape(g, b, g, b)                         # [cell row, y, cell col, x]
    vb = v.reshape(g, b, g, b)
    f1 = np.full(ub.shape, 9.0)
    f2 = np.full(ub.shape, 9.0)
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            near = np.roll(pts, (-dj, -di), axis=(1, 2))   # near[:, j, i] = point of cell (j + dj, i + di)
            px = (cell[None, :] + di + near[0]) / g
            py = (cell[:, None] + dj + near[1]) / g
            dd = (ub - px[:, None, :, None]) ** 2 + (vb - py[:, None, :, None]) ** 2
            f2 = np.minimum(f2, np.maximum(f1, dd))
            f1 = np.minimum(f1, dd)
    f1 = np.sqrt(f1).reshape(n, n) * g
    f2 = np.sqrt(f2).reshape(n, n) * g
    crease = np.exp(-(f2 - f1) / 0.12)
    d = -0.22 * crease + 0.05 * (0.5 - f1) + 0.04 * _noise(rng, n, 2, 12) + 0.03 * _white(rng, n)
    return _shade(c, d)


def _paper(c: Array, rng: np.random.Generator, n: int) -> Array:
    fx = _noise(rng, n, 4, n // 2, beta=0.4, ax=4.0)
    fy = _noise(rng, n, 4, n // 2, beta=0.4, ay=4.0)
    d = 0.03 * fx + 0.03 * fy + 0.02 * _white(rng, n) + 0.02 * _noise(rng, n, 1, 6)
    return _shade(c, d)


_MATERIAL_FN: dict[str, Callable[[Array, np.random.Generator, int], Array]] = {
    "wood": _wood, "tiles": _tiles, "carpet": _carpet, "plaster": _plaster, "fabric": _fabric,
    "metal": _metal, "painted": _painted, "stone": _stone, "ceramic": _ceramic, "plastic": _plastic,
    "leather": _leather, "paper": _paper,
}
assert tuple(_MATERIAL_FN) == MATERIALS


# ---------------------------------------------------------------------------------------------
# Patterns: a 0..1 mask of the accent colour, and a mask of rosette centres (floral only).


def _fold(canvas: Array, pad: int, n: int) -> Array:
    """Wrap a canvas of side n + 2 pad back onto the n x n tile (max of overlapping parts)."""
    rows = canvas[pad:pad + n].copy()
    np.maximum(rows[:pad], canvas[pad + n:], out=rows[:pad])
    np.maximum(rows[n - pad:], canvas[:pad], out=rows[n - pad:])
    out = rows[:, pad:pad + n].copy()
    np.maximum(out[:, :pad], rows[:, pad + n:], out=out[:, :pad])
    np.maximum(out[:, n - pad:], rows[:, :pad], out=out[:, n - pad:])
    return out


def _pattern(name: str, rng: np.random.Generator, n: int) -> tuple[Array | None, Array | None]:
    if name == "plain":
        return None, None
    u, v = _grid(n)
    if name == "striped":
        k = int(rng.integers(3, 7))
        w = float(rng.uniform(0.2, 0.5))
        x = u if rng.integers(2) else v
        dc = _wrapdist(x * k - w / 2)
        return np.clip((w / 2 - dc) / k * n + 0.5, 0.0, 1.0), None
    if name == "checked":
        k = int(rng.choice((2, 4, 8)))                 # divides every size: edges on pixel edges
        return ((np.floor(u * k) + np.floor(v * k)) % 2).astype(float), None
    if name == "dotted":
        k = int(rng.choice((4, 5, 6, 8)))
        r = float(rng.uniform(0.15, 0.32)) / k
        dist = np.hypot(_wrapdist(u * k - 0.5), _wrapdist(v * k - 0.5)) / k
        return np.clip((max(r, 0.8 / n) - dist) * n + 0.5, 0.0, 1.0), None
    if name == "speckled":
        count = int(rng.integers(90, 200))
        xy = rng.uniform(0.0, 1.0, (count, 2))
        radius = np.maximum(rng.uniform(0.004, 0.014, count) * n, 0.9)
        level = rng.uniform(0.6, 1.0, count)
        pad = math.ceil(radius.max()) + 2
        canvas = np.zeros((n + 2 * pad, n + 2 * pad), np.float32)
        s = 16                                         # 4 fractional bits for cv2's shift
        for (x, y), rad, lv in zip(xy * n + pad - 0.5, radius, level, strict=True):
            cv2.circle(canvas, (round(x * s), round(y * s)), round(rad * s), float(lv), -1, cv2.LINE_AA, 4)
        return _fold(canvas, pad, n).astype(float), None
    # floral: five-petal rosettes on a grid, each turned by its own angle
    k = int(rng.choice((3, 4, 5)))
    rot = rng.uniform(0.0, 2 * np.pi, (k, k))
    size = float(rng.uniform(0.32, 0.44)) / k
    ci, cj = np.floor(u * k).astype(np.intp), np.floor(v * k).astype(np.intp)
    dx, dy = (u * k - ci - 0.5) / k, (v * k - cj - 0.5) / k
    r = np.hypot(dx, dy)
    theta = np.arctan2(dy, dx) - rot[cj, ci]
    edge = size * (0.3 + 0.7 * np.abs(np.cos(2.5 * theta)) ** 0.8)
    petals = np.clip((edge - r) * n + 0.5, 0.0, 1.0)
    centre = np.clip((max(0.22 * size, 0.8 / n) - r) * n + 0.5, 0.0, 1.0)
    return petals, centre


# ---------------------------------------------------------------------------------------------


def render_texture(spec: TextureSpec) -> np.ndarray:
    """The texture of `spec` as a uint8 (size, size, 3) **RGB** array; pure and deterministic."""
    n = spec.size
    mat_rng, pat_rng = np.random.default_rng(spec.seed).spawn(2)
    rgb = np.array([_r4(x) for x in spec.rgb])
    accent = np.array([_r4(x) for x in spec.accent])
    colour = np.broadcast_to(rgb, (n, n, 3))
    mask, centre = _pattern(spec.pattern, pat_rng, n)
    if mask is not None:
        colour = colour + (accent - rgb) * mask[..., None]
    if centre is not None:
        colour = colour + ((0.5 * rgb + 0.5 * accent) * 0.7 - colour) * centre[..., None]
    out = _MATERIAL_FN[spec.material](colour, mat_rng, n)
    return (np.clip(out, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def texture_png(spec: TextureSpec) -> bytes:
    """PNG bytes of :func:`render_texture` (deterministic for a given OpenCV build; level 6:
    a texture is written once and read by every episode)."""
    return encode_png(render_texture(spec), level=6)


def texture_file(spec: TextureSpec) -> pathlib.Path:
    """The texture's PNG in the asset cache (written once per :meth:`TextureSpec.key`)."""
    return cached_file("tex", spec.key(), ".png", lambda: texture_png(spec))
