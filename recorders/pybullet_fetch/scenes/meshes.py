"""Procedural triangle meshes with metric UVs, written as OBJ files PyBullet loads.

TinyRenderer wraps texture coordinates (it keeps the fractional part), so a UV here is a length
in metres divided by the texture's tile size ``tile_m``: a texture keeps its real-world scale
on every face, whatever the part's size. A TinyRenderer that keeps ``modf``'s negative
fraction reads a negative UV outside the texture (black; bullet3's model.cpp once did), so
every mesh's UVs are shifted by whole tiles to be >= 0 (invisible under wrapping).

Shapes are built from a few generators — :func:`box_mesh`, :func:`cylinder_mesh`,
:func:`revolve` (lathed profiles: bottles, bowls, fruit), :func:`extrude` (polygons), a loft of
rings and a swept tube (handles, spouts, a banana) — combined by :func:`merge`.
Every mesh is closed with outward (counter-clockwise) faces; parts of a composite may overlap.
Each generator gives every band its own vertices, and :meth:`Mesh.to_obj` smooths normals
across bands that meet at under 50° (a sphere looks round, a box keeps its edges).

:func:`object_mesh` makes a graspable household object of one of :data:`OBJECT_CATEGORIES`,
resting on z = 0 and centred on x = y = 0, every one with a top a suction cup can hold;
PyBullet makes a convex hull of the OBJ for collision. :func:`mesh_file` caches the OBJ.
"""

from __future__ import annotations

import itertools
import math
import pathlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..vectors import Point
from .asset_cache import cached_file

_CREASE_COS = math.cos(math.radians(50.0))   # normals of faces meeting at a smaller angle are averaged


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh: positions (metres), texture coordinates and counter-clockwise faces.

    One index addresses a vertex's position, UV and normal alike. Object meshes rest on z = 0
    and are centred on x = y = 0 (their AABB centre); receptacle parts (:func:`box_mesh`,
    :func:`cylinder_mesh`) are centred on the origin. The arrays are read-only.
    """

    vertices: np.ndarray   # float64 (N, 3)
    uvs: np.ndarray        # float64 (N, 2)
    faces: np.ndarray      # int64 (M, 3)

    def __post_init__(self) -> None:
        v = np.array(self.vertices, dtype=np.float64).reshape(-1, 3)
        uv = np.array(self.uvs, dtype=np.float64).reshape(-1, 2)
        f = np.array(self.faces, dtype=np.int64).reshape(-1, 3)
        if len(uv) != len(v):
            raise MeshError(f"mesh has {len(v)} vertices but {len(uv)} UVs")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise MeshError("mesh face indices out of range")
        for name, arr in (("vertices", v), ("uvs", uv), ("faces", f)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def extent(self) -> tuple[float, float, float]:
        """The size of the axis-aligned bounding box (x, y, z), metres."""
        if not len(self.vertices):
            return (0.0, 0.0, 0.0)
        size = self.vertices.max(axis=0) - self.vertices.min(axis=0)
        return (float(size[0]), float(size[1]), float(size[2]))

    def to_obj(self) -> bytes:
        """Wavefront OBJ text: ``v``, ``vt``, ``vn`` (per-vertex normals from the faces) and
        ``f v/vt/vn`` lines, floats as ``%.5f``; equal meshes give equal bytes."""
        normals = _vertex_normals(self.vertices, self.faces)
        lines = [f"# procedural mesh: {len(self.vertices)} vertices, {len(self.faces)} triangles\n"]
        lines += [f"v {x:.5f} {y:.5f} {z:.5f}\n" for x, y, z in _tidy(self.vertices)]
        lines += [f"vt {u:.5f} {v:.5f}\n" for u, v in _tidy(self.uvs)]
        lines += [f"vn {x:.5f} {y:.5f} {z:.5f}\n" for x, y, z in _tidy(normals)]
        lines += [f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}\n" for a, b, c in (self.faces + 1).tolist()]
        return "".join(lines).encode("ascii")


class MeshError(ValueError):
    """A mesh cannot be made: an unknown category or dimension, or a bad size (the message
    names it)."""


# --------------------------------------------------------------------------- low-level helpers

def _tidy(a: np.ndarray) -> list[list[float]]:
    """Rows rounded to the OBJ's precision, without negative zeros (stable text)."""
    return (np.round(a, 5) + 0.0).tolist()


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, averaged over vertices at one position whose normals are
    within the crease angle (band seams are smooth, sharp edges stay sharp)."""
    n = np.zeros_like(v)
    if len(f):
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        for j in range(3):
            np.add.at(n, f[:, j], fn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    unit = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    _, inverse = np.unique(np.round(v, 9), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    cuts = np.flatnonzero(np.diff(inverse[order])) + 1
    out = n.copy()
    for group in np.split(order, cuts):
        if len(group) > 1:
            close = (unit[group] @ unit[group].T) > _CREASE_COS
            out[group] = close.astype(np.float64) @ n[group]
    length = np.linalg.norm(out, axis=1, keepdims=True)
    out = np.divide(out, length, out=np.zeros_like(out), where=length > 0)
    out[length[:, 0] == 0] = (0.0, 0.0, 1.0)
    return out


def _positive(name: str, value: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise MeshError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x) or x <= 0:
        raise MeshError(f"{name} must be a positive finite number, got {value!r}")
    return x


def _segments(segments: int) -> int:
    if isinstance(segments, bool) or not isinstance(segments, (int, np.integer)) or segments < 3:
        raise MeshError(f"segments must be an integer >= 3, got {segments!r}")
    return int(segments)


class _Parts:
    """Vertex / UV / face arrays gathered piece by piece."""

    def __init__(self) -> None:
        self.v: list[np.ndarray] = []
        self.uv: list[np.ndarray] = []
        self.f: list[np.ndarray] = []
        self.n = 0

    def add(self, v: np.ndarray, uv: np.ndarray, f: Sequence[Sequence[int]] | np.ndarray) -> None:
        v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(f, dtype=np.int64).reshape(-1, 3)
        if len(f):   # drop degenerate triangles (poles, collapsed rings)
            area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
            f = f[area > 1e-14]
        self.v.append(v)
        self.uv.append(np.asarray(uv, dtype=np.float64).reshape(-1, 2))
        self.f.append(f + self.n)
        self.n += len(v)

    def strip(self, ring_a: np.ndarray, ring_b: np.ndarray, uv_a: np.ndarray, uv_b: np.ndarray) -> None:
        """Quads between two rings of K+1 points (the last closes a loop by repeating the first),
        ring_b one step along the stacking direction, both counter-clockwise about it."""
        k = len(ring_a) - 1
        i = np.arange(k)
        a, b, c, d = i, i + 1, i + k + 1, i + k + 2
        faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
        self.add(np.concatenate([ring_a, ring_b]), np.concatenate([uv_a, uv_b]), faces)

    def fan(self, ring: np.ndarray, uv: np.ndarray, centre: np.ndarray, centre_uv: np.ndarray, up: bool) -> None:
        """A cap of triangles from `centre` to a ring of K+1 points (facing along the stacking
        direction when `up`, against it otherwise)."""
        k = len(ring) - 1
        i = np.arange(k) + 1
        c = np.zeros(k, dtype=np.int64)
        faces = np.stack([c, i, i + 1], 1) if up else np.stack([c, i + 1, i], 1)
        self.add(np.vstack([centre, ring]), np.vstack([centre_uv, uv]), faces)

    def mesh(self) -> Mesh:
        v = np.concatenate(self.v) if self.v else np.zeros((0, 3))
        uv = np.concatenate(self.uv) if self.uv else np.zeros((0, 2))
        f = np.concatenate(self.f) if self.f else np.zeros((0, 3), dtype=np.int64)
        return _mesh(v, uv, f)


def _mesh(v: np.ndarray, uv: np.ndarray, f: np.ndarray) -> Mesh:
    """A Mesh with its UVs moved by whole tiles to be >= 0 (TinyRenderer draws negatives black)."""
    uv = np.asarray(uv, dtype=np.float64)
    if len(uv):
        uv = uv - np.floor(uv.min(axis=0))
    return Mesh(v, uv, f)


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


def _xf(mesh: Mesh, scale: Sequence[float] = (1.0, 1.0, 1.0), rot: np.ndarray | None = None,
        move: Sequence[float] = (0.0, 0.0, 0.0)) -> Mesh:
    """`mesh` scaled (positive factors), then rotated (a proper rotation), then moved: faces
    keep facing out."""
    v = mesh.vertices * np.asarray(scale, dtype=np.float64)
    if rot is not None:
        v = v @ rot.T
    return Mesh(v + np.asarray(move, dtype=np.float64), mesh.uvs, mesh.faces)


def _rest(mesh: Mesh) -> Mesh:
    """`mesh` moved to rest on z = 0 with its AABB centred on x = y = 0."""
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return Mesh(mesh.vertices + shift, mesh.uvs, mesh.faces)


def _plane_uv(points: np.ndarray, normal: np.ndarray, tile_m: float) -> np.ndarray:
    """Metric UVs of points on a plane with `normal`: their in-plane coordinates / tile."""
    normal = normal / (np.linalg.norm(normal) or 1.0)
    ref = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(ref, normal)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    return np.stack([points @ e1, points @ e2], 1) / tile_m


# --------------------------------------------------------------------------- generators

def box_mesh(half: tuple[float, float, float], tile_m: float) -> Mesh:
    """A box of half extents `half`, centred on the origin: 6 faces, 24 vertices. Each face's
    UVs are its two in-plane coordinates / `tile_m` (plus whole tiles), so a texture keeps its
    metric scale on every face."""
    hx, hy, hz = (_positive(f"half[{i}]", h) for i, h in enumerate(half))
    tile_m = _positive("tile_m", tile_m)
    h = np.array([hx, hy, hz])
    verts: list[np.ndarray] = []
    uvs: list[tuple[float, float]] = []
    faces: list[tuple[int, int, int]] = []
    for axis in range(3):
        b, c = (axis + 1) % 3, (axis + 2) % 3   # e_b x e_c = e_axis
        for sign in (1.0, -1.0):
            u_ax, v_ax = (b, c) if sign > 0 else (c, b)   # keeps (u x v) pointing out
            base = len(verts)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis] = sign * h[axis]
                p[u_ax] = du * h[u_ax]
                p[v_ax] = dv * h[v_ax]
                verts.append(p)
                uvs.append((p[u_ax] / tile_m, p[v_ax] / tile_m))
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return _mesh(np.array(verts), np.array(uvs), np.array(faces))


def cylinder_mesh(radius: float, half_length: float, tile_m: float, segments: int = 24) -> Mesh:
    """A closed cylinder along z, centred on the origin. Side UVs: u = arc length / `tile_m`,
    v = z / `tile_m` (plus whole tiles); caps: planar x, y / `tile_m`."""
    r = _positive("radius", radius)
    h = _positive("half_length", half_length)
    return _revolve([(0.0, -h), (r, -h), (r, h), (0.0, h)], tile_m, segments, v_from_z=True)


def revolve(profile: Sequence[tuple[float, float]], tile_m: float, segments: int = 24) -> Mesh:
    """A profile of (radius, z) points, bottom to top, revolved about the z axis.

    An end whose radius is not 0 is closed by a flat disc. Hollow shapes (bowl, mug) go up the
    outside and back down the inside to radius 0 (a wall with a thickness). A profile whose last
    point equals its first is a closed loop (a ring, e.g. a roll of tape) and gets no discs.
    UVs: u = arc length around the profile's widest circle / `tile_m` (a cylindrical map:
    narrower rings are squeezed, as a label is), v = length along the profile / `tile_m`;
    flat (horizontal) bands are mapped by x, y / `tile_m`. Coordinates are kept as given.
    """
    return _revolve(profile, tile_m, segments)


def _revolve(profile: Sequence[tuple[float, float]], tile_m: float, segments: int = 24, phase: float = 0.0,
             v_from_z: bool = False) -> Mesh:
    tile_m = _positive("tile_m", tile_m)
    segments = _segments(segments)
    pts = np.asarray(profile, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise MeshError("profile must be a sequence of at least 2 (radius, z) points")
    if not np.isfinite(pts).all() or (pts[:, 0] < 0).any():
        raise MeshError("profile radii must be finite and >= 0")
    loop = len(pts) > 2 and np.allclose(pts[0], pts[-1])
    if not loop:
        if pts[0, 0] > 0:
            pts = np.vstack([[0.0, pts[0, 1]], pts])
        if pts[-1, 0] > 0:
            pts = np.vstack([pts, [0.0, pts[-1, 1]]])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12])
    pts = pts[keep]
    if len(pts) < 2:
        raise MeshError("profile has no length")
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    theta = phase + 2 * math.pi * np.arange(segments + 1) / segments
    cos, sin = np.cos(theta), np.sin(theta)
    arc = (theta - phase) * float(pts[:, 0].max())
    parts = _Parts()

    def ring(r: float, z: float) -> np.ndarray:
        return np.stack([r * cos, r * sin, np.full_like(cos, z)], 1)

    for i in range(len(pts) - 1):
        (r0, z0), (r1, z1) = pts[i], pts[i + 1]
        a, b = ring(r0, z0), ring(r1, z1)
        if abs(z1 - z0) < 1e-12:   # a flat band (a cap, a rim): planar mapping
            uv_a, uv_b = a[:, :2] / tile_m, b[:, :2] / tile_m
        else:
            va, vb = (z0, z1) if v_from_z else (along[i], along[i + 1])
            uv_a = np.stack([arc, np.full_like(arc, va)], 1) / tile_m
            uv_b = np.stack([arc, np.full_like(arc, vb)], 1) / tile_m
        parts.strip(a, b, uv_a, uv_b)
    return parts.mesh()


def _clean_polygon(outline: Sequence[tuple[float, float]]) -> np.ndarray:
    pts = np.asarray(outline, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.isfinite(pts).all():
        raise MeshError("outline must be at least 3 finite (x, y) points")
    changed = True
    while changed and len(pts) >= 3:   # drop repeated and collinear points
        changed = False
        prev, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
        cross = (pts[:, 0] - prev[:, 0]) * (nxt[:, 1] - pts[:, 1]) - (pts[:, 1] - prev[:, 1]) * (nxt[:, 0] - pts[:, 0])
        scale = np.linalg.norm(pts - prev, axis=1) * np.linalg.norm(nxt - pts, axis=1)
        bad = np.abs(cross) <= 1e-9 * np.maximum(scale, 1e-30)
        if bad.any():
            pts = np.delete(pts, int(np.flatnonzero(bad)[0]), axis=0)
            changed = True
    if len(pts) < 3:
        raise MeshError("outline has no area")
    area = 0.5 * float(np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1]))
    return pts if area > 0 else pts[::-1].copy()


def _ear_clip(pts: np.ndarray) -> list[tuple[int, int, int]]:
    """Counter-clockwise triangles covering a simple counter-clockwise polygon."""
    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    idx = list(range(len(pts)))
    tris: list[tuple[int, int, int]] = []
    while len(idx) > 3:
        for m in range(len(idx)):
            i, j, k = idx[m - 1], idx[m], idx[(m + 1) % len(idx)]
            a, b, c = pts[i], pts[j], pts[k]
            if cross(a, b, c) <= 1e-15:
                continue
            inside = any(cross(a, b, pts[q]) >= 0 and cross(b, c, pts[q]) >= 0 and cross(c, a, pts[q]) >= 0
                         for q in idx if q not in (i, j, k))
            if not inside:
                tris.append((i, j, k))
                idx.pop(m)
                break
        else:
            raise MeshError("outline is not a simple polygon")
    tris.append((idx[0], idx[1], idx[2]))
    return tris


def extrude(outline: Sequence[tuple[float, float]], height: float, tile_m: float) -> Mesh:
    """A simple polygon in the xy plane (counter-clockwise; a clockwise one is turned round)
    extruded from z = 0 to z = `height`, its caps ear-clipped. Side UVs: u = length along the
    outline / `tile_m`, v = z / `tile_m`; caps: x, y / `tile_m`. Coordinates are kept as given."""
    h = _positive("height", height)
    tile_m = _positive("tile_m", tile_m)
    pts = _clean_polygon(outline)
    n = len(pts)
    parts = _Parts()
    along = 0.0
    for i in range(n):
        p0, p1 = pts[i], pts[(i + 1) % n]
        length = float(np.linalg.norm(p1 - p0))
        v = np.array([[*p0, 0.0], [*p1, 0.0], [*p1, h], [*p0, h]])
        uv = np.array([[along, 0.0], [along + length, 0.0], [along + length, h], [along, h]]) / tile_m
        parts.add(v, uv, [(0, 1, 2), (0, 2, 3)])
        along += length
    tris = np.array(_ear_clip(pts), dtype=np.int64)
    for z, faces in ((h, tris), (0.0, tris[:, ::-1])):
        v = np.column_stack([pts, np.full(n, z)])
        parts.add(v, pts / tile_m, faces)
    return parts.mesh()


def merge(*meshes: Mesh) -> Mesh:
    """The meshes as one (parts may overlap), moved to rest on z = 0, centred on x = y = 0."""
    if not meshes:
        raise MeshError("merge needs at least one mesh")
    parts = _Parts()
    for m in meshes:
        parts.add(m.vertices, m.uvs, m.faces)
    return _rest(parts.mesh())


def _loft(rings: Sequence[np.ndarray], tile_m: float, caps: bool = True, loop: bool = False) -> Mesh:
    """Bands between rings of equal point count (each counter-clockwise about the stacking
    direction), optionally capped by fans from the end rings' centres, or joined end to start
    when `loop`. UVs: u = length around the ring, v = distance between ring centres, / tile."""
    parts = _Parts()
    rings = [np.vstack([r, r[:1]]) for r in (np.asarray(r, dtype=np.float64) for r in rings)]
    if loop:
        rings = [*rings, rings[0]]
    centres = [r[:-1].mean(axis=0) for r in rings]
    v_at = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(centres, axis=0), axis=1))])

    def uv(ring: np.ndarray, v: float) -> np.ndarray:
        u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ring, axis=0), axis=1))])
        return np.stack([u, np.full_like(u, v)], 1) / tile_m

    for i in range(len(rings) - 1):
        parts.strip(rings[i], rings[i + 1], uv(rings[i], v_at[i]), uv(rings[i + 1], v_at[i + 1]))
    if caps and not loop:
        for ring, centre, up, nxt in ((rings[0], centres[0], False, centres[1]), (rings[-1], centres[-1], True, centres[-2])):
            normal = np.zeros(3)   # Newell's normal of the ring, pointing along the stacking direction
            for p, q in itertools.pairwise(ring):
                normal += np.cross(p - centre, q - centre)
            if not np.linalg.norm(normal):
                normal = centre - nxt if up else nxt - centre
            pts = np.vstack([centre, ring])
            puv = _plane_uv(pts, normal, tile_m)
            parts.fan(ring, puv[1:], centre, puv[:1], up)
    return parts.mesh()


def _tube(path: Sequence[Sequence[float]], radii: float | Point, tile_m: float, sides: int = 8,
          up: Sequence[float] = (0.0, 0.0, 1.0), loop: bool = False, sit: bool = False) -> Mesh:
    """A tube swept along `path` (points in a plane with normal `up`), `radii` per point,
    capped at both ends unless it is a closed `loop`. A ring has a flat face towards -`up`;
    with `sit` each ring is raised along `up` so that face lies on the path's plane."""
    pts = np.asarray(path, dtype=np.float64)
    r = np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(pts),))
    normal = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    if loop:
        tangent = np.roll(pts, -1, axis=0) - np.roll(pts, 1, axis=0)
    else:
        tangent = np.gradient(pts, axis=0)
    phase = (1.5 * math.pi - math.pi / sides) % (2 * math.pi / sides)
    phi = phase + 2 * math.pi * np.arange(sides) / sides
    rings = []
    for p, t, radius in zip(pts, tangent, r):
        t = t / np.linalg.norm(t)
        n2 = normal - (normal @ t) * t
        n2 /= np.linalg.norm(n2)
        n1 = np.cross(n2, t)
        lift = radius * math.cos(math.pi / sides) * normal if sit else 0.0
        rings.append(p + lift + radius * (np.outer(np.cos(phi), n1) + np.outer(np.sin(phi), n2)))
    return _loft(rings, tile_m, caps=not loop, loop=loop)


def _rounded_rect(hx: float, hy: float, rc: float, n: int = 4, cx: float = 0.0, cy: float = 0.0) -> np.ndarray:
    """A counter-clockwise rounded rectangle of 4 (n + 1) points."""
    rc = min(rc, hx, hy)
    pts = []
    for q, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
        for a in np.linspace(q * math.pi / 2, (q + 1) * math.pi / 2, n + 1):
            pts.append((cx + sx * (hx - rc) + rc * math.cos(a), cy + sy * (hy - rc) + rc * math.sin(a)))
    return np.array(pts)


def _slab(hx: float, hy: float, height: float, rc: float, bevel: float, tile_m: float, n_bevel: int = 2,
          z0: float = 0.0) -> Mesh:
    """A rounded-rectangle block from z0 to z0 + height, its top and bottom edges rounded by
    `bevel` (< `rc`, so the corner arcs stay arcs)."""
    bevel = min(bevel, 0.49 * height, 0.9 * rc)
    levels: list[tuple[float, float]] = []   # (inset, z)
    if bevel > 0:
        for a in np.linspace(0, math.pi / 2, n_bevel + 1):
            levels.append((bevel * (1 - math.sin(a)), bevel * (1 - math.cos(a))))
        levels += [(inset, height - z) for inset, z in reversed(levels)]
    else:
        levels = [(0.0, 0.0), (0.0, height)]
    outlines = [_rounded_rect(hx - d, hy - d, rc - d) for d, _ in levels]
    rings = [np.column_stack([o, np.full(len(o), z0 + z)]) for o, (_, z) in zip(outlines, levels)]
    return _loft(rings, tile_m)


def _ellipsoid(radii: Sequence[float], centre: Sequence[float], tile_m: float, rings: int = 8,
               segments: int = 14) -> Mesh:
    rx, ry, rz = radii
    profile = [(rx * math.sin(a), -rz * math.cos(a)) for a in np.linspace(0, math.pi, rings + 1)]
    return _xf(_revolve(profile, tile_m, segments), scale=(1.0, ry / rx, 1.0), move=centre)


def _lying(mesh: Mesh) -> Mesh:
    """A mesh revolved about z turned to lie along +x (made with phase pi / segments, a flat
    facet faces down)."""
    return _xf(mesh, rot=_rot("y", math.pi / 2))


# --------------------------------------------------------------------------- object categories

Dims = dict[str, float]


def _scaled(profile: Sequence[tuple[float, float]], R: float, H: float) -> list[tuple[float, float]]:
    return [(r * R, z * H) for r, z in profile]


def _bowl(d: Dims, t: float) -> Mesh:
    R, H, w = d["radius"], d["height"], d["wall"]
    rf = 0.4 * R
    wb = 0.1 * H + w
    a0 = math.asin(rf / R)
    outer = [(0.0, 0.0), (rf, 0.0)] + [(R * math.sin(a), H - H * math.cos(a)) for a in np.linspace(a0, math.pi / 2, 9)]
    inner = [((R - w) * math.sin(a), H - (H - wb) * math.cos(a)) for a in np.linspace(math.pi / 2, 0, 9)]
    return revolve(outer + inner, t)


def _mug(d: Dims, t: float) -> Mesh:
    R, H, w = d["radius"], d["height"], d["wall"]
    base, bev = 0.1 * H, 0.08 * R
    body = revolve([(0.0, 0.0), (R - bev, 0.0), (R, bev), (R, H), (R - w, H), (R - w, base + bev),
                    (R - w - bev, base), (0.0, base)], t)
    a, b, tr = 0.7 * R, 0.3 * H, 0.13 * R
    path = [(R - w / 2 + a * math.cos(s), 0.0, 0.5 * H + b * math.sin(s)) for s in np.linspace(-math.pi / 2, math.pi / 2, 11)]
    return merge(body, _tube(path, tr, t, sides=8, up=(0, 1, 0)))


def _tapered(R: float, H: float, w: float, rb: float, base: float, t: float, lip: float = 0.0) -> Mesh:
    def r_at(z: float) -> float:
        return rb + (R - rb) * z / H
    bev = 0.1 * rb
    outer = [(0.0, 0.0), (rb - bev, 0.0), (r_at(bev), bev)]
    if lip:
        outer += [(r_at(H - 2 * lip), H - 2 * lip), (R + lip, H - lip), (R, H)]
    else:
        outer += [(R, H)]
    inner = [(R - w, H), (r_at(base + bev) - w, base + bev), (r_at(base) - w - bev, base), (0.0, base)]
    return revolve(outer + inner, t)


def _cup(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    return _tapered(R, H, d["wall"], 0.72 * R, 0.07 * H, t, lip=0.04 * R)


def _glass(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    return _tapered(R, H, d["wall"], 0.82 * R, 0.12 * H, t)


_BOTTLE = [(0, 0), (0.9, 0), (1, 0.02), (1, 0.6), (0.95, 0.66), (0.8, 0.71), (0.6, 0.75), (0.45, 0.78), (0.4, 0.82),
           (0.4, 0.87), (0.47, 0.875), (0.47, 0.885), (0.42, 0.89), (0.44, 0.895), (0.44, 1), (0, 1)]
_WINE = [(0, 0.03), (0.7, 0), (0.96, 0), (1, 0.012), (1, 0.56), (0.97, 0.62), (0.85, 0.67), (0.62, 0.71), (0.42, 0.75),
         (0.33, 0.8), (0.3, 0.86), (0.3, 0.93), (0.34, 0.935), (0.34, 1), (0, 1)]
_VASE_OUT = [(0, 0), (0.55, 0), (0.6, 0.02), (0.8, 0.1), (0.95, 0.22), (1, 0.33), (0.95, 0.45), (0.78, 0.58),
             (0.55, 0.7), (0.42, 0.8), (0.42, 0.88), (0.5, 0.96), (0.6, 1)]
_APPLE = [(0, 0.05), (0.3, 0), (0.55, 0.04), (0.78, 0.15), (0.93, 0.32), (1, 0.55), (0.98, 0.8), (0.9, 1.05),
          (0.75, 1.28), (0.55, 1.42), (0.35, 1.45), (0.18, 1.38), (0.06, 1.28), (0, 1.25)]
_PEAR = [(0, 0.02), (0.3, 0), (0.6, 0.03), (0.85, 0.1), (0.98, 0.2), (1, 0.3), (0.93, 0.42), (0.75, 0.55),
         (0.58, 0.66), (0.5, 0.75), (0.45, 0.84), (0.36, 0.92), (0.2, 0.98), (0, 1)]


def _bottle(d: Dims, t: float) -> Mesh:
    return revolve(_scaled(_BOTTLE, d["radius"], d["height"]), t)


def _wine_bottle(d: Dims, t: float) -> Mesh:
    return revolve(_scaled(_WINE, d["radius"], d["height"]), t)


def _can(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    e = 0.1 * H
    return revolve([(0.0, 0.1 * e), (0.78 * R, 0.0), (0.88 * R, 0.0), (R, e), (R, H - e), (0.88 * R, H - 0.08 * e),
                    (0.9 * R, H), (0.86 * R, H), (0.84 * R, H - 0.3 * e), (0.0, H - 0.3 * e)], t)


def _jar(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    return revolve([(0.0, 0.0), (0.92 * R, 0.0), (R, 0.05 * H), (R, 0.72 * H), (0.95 * R, 0.78 * H), (0.86 * R, 0.8 * H),
                    (0.86 * R, 0.82 * H), (0.92 * R, 0.82 * H), (0.92 * R, H - 0.02 * H), (0.89 * R, H), (0.0, H)], t)


def _vase(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    w = 0.07 * R
    outer = _scaled(_VASE_OUT, R, H)
    inner = [(0.6 * R - w, H), (0.5 * R - w, 0.96 * H), (0.42 * R - w, 0.88 * H), (0.4 * R - w, 0.85 * H), (0.0, 0.84 * H)]
    return revolve(outer + inner, t)


def _plate(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    return revolve([(0.0, 0.0), (0.55 * R, 0.0), (0.6 * R, 0.1 * H), (0.97 * R, 0.7 * H), (R, 0.85 * H),
                    (0.985 * R, H), (0.82 * R, 0.92 * H), (0.62 * R, 0.35 * H), (0.0, 0.35 * H)], t)


def _pot(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    hb = 0.72 * H
    dome = [((R + 0.03 * R) * math.cos(a), hb + 0.05 * H + 0.09 * H * math.sin(a)) for a in np.linspace(0.0, 1.35, 6)]
    z_knob = dome[-1][1]
    body = revolve([(0.0, 0.0), (R - 0.04 * R, 0.0), (R, 0.04 * R), (R, hb), (1.03 * R, hb), *dome,
                    (0.07 * R, z_knob), (0.07 * R, z_knob + 0.4 * (H - z_knob)), (0.15 * R, z_knob + 0.5 * (H - z_knob)),
                    (0.15 * R, H - 0.01 * H), (0.13 * R, H), (0.0, H)], t)
    hl, hw = 0.38 * R, 0.35 * R
    path = [(R - 0.03 * R + hl * math.cos(s), hw * math.sin(s), hb - 0.16 * H) for s in np.linspace(-math.pi / 2, math.pi / 2, 9)]
    handle = _tube(path, 0.065 * R, t, sides=8, up=(0, 0, 1))
    return merge(body, handle, _xf(handle, rot=_rot("z", math.pi)))


def _kettle(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    body = revolve(_scaled([(0, 0), (0.94, 0), (1, 0.03), (1, 0.18), (0.96, 0.3), (0.85, 0.42), (0.7, 0.5), (0.55, 0.55),
                            (0.5, 0.56), (0.42, 0.6), (0.25, 0.63), (0.1, 0.645), (0.07, 0.66), (0.12, 0.68),
                            (0.12, 0.7), (0.07, 0.72), (0, 0.73)], R, H), t)
    tr = 0.07 * R
    arch = [(0.55 * R * math.cos(s), 0.0, 0.5 * H + (0.5 * H - tr) * math.sin(s)) for s in np.linspace(0, math.pi, 13)]
    spout = [(0.8 * R, 0.0, 0.25 * H), (1.1 * R, 0.0, 0.33 * H), (1.35 * R, 0.0, 0.45 * H), (1.5 * R, 0.0, 0.55 * H)]
    return merge(body, _tube(arch, tr, t, up=(0, 1, 0)),
                 _tube(spout, np.linspace(0.17 * R, 0.08 * R, len(spout)), t, up=(0, 1, 0)))


def _teapot(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    body = revolve(_scaled([(0, 0), (0.55, 0), (0.6, 0.03), (0.8, 0.1), (0.95, 0.22), (1, 0.35), (0.97, 0.48),
                            (0.86, 0.6), (0.68, 0.7), (0.52, 0.75), (0.5, 0.77), (0.4, 0.81), (0.25, 0.84), (0.1, 0.85),
                            (0.1, 0.88), (0.15, 0.92), (0.13, 0.97), (0.07, 0.995), (0, 1)], R, H), t)
    spout = [(0.75 * R, 0.0, 0.3 * H), (1.1 * R, 0.0, 0.38 * H), (1.35 * R, 0.0, 0.52 * H), (1.5 * R, 0.0, 0.68 * H),
             (1.6 * R, 0.0, 0.74 * H)]
    handle = [(-(0.7 * R + 0.6 * R * math.cos(s)), 0.0, 0.42 * H + 0.23 * H * math.sin(s))
              for s in np.linspace(-math.pi / 2, math.pi / 2, 11)]
    return merge(body, _tube(spout, np.linspace(0.16 * R, 0.07 * R, len(spout)), t, up=(0, 1, 0)),
                 _tube(handle, 0.07 * R, t, up=(0, 1, 0)))


def _candle(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    body = revolve([(0.0, 0.0), (R, 0.0), (R, H), (0.85 * R, H - 0.1 * R), (0.5 * R, H - 0.17 * R), (0.0, H - 0.2 * R)], t)
    wick = _xf(cylinder_mesh(0.04 * R, 0.25 * R, t, segments=8), move=(0.0, 0.0, H))
    return merge(body, wick)


def _sphere_profile(R: float, rz: float, base_r: float, steps: int = 12) -> list[tuple[float, float]]:
    a0 = math.asin(min(base_r / R, 0.99))
    return [(0.0, rz * (1 - math.cos(a0)))] + [(R * math.sin(a), rz * (1 - math.cos(a))) for a in np.linspace(a0, math.pi, steps)]


def _apple(d: Dims, t: float) -> Mesh:
    R = d["radius"]
    body = revolve(_scaled(_APPLE, R, R), t)
    stem = _tube([(0.0, 0.0, 1.2 * R), (0.02 * R, 0.0, 1.4 * R), (0.07 * R, 0.0, 1.58 * R)], 0.06 * R, t, sides=6,
                 up=(0, 1, 0))
    return merge(body, stem)


def _orange(d: Dims, t: float) -> Mesh:
    R = d["radius"]
    body = revolve(_sphere_profile(R, 0.93 * R, 0.3 * R, 13), t)
    nub = _xf(cylinder_mesh(0.08 * R, 0.03 * R, t, segments=8), move=(0.0, 0.0, 1.86 * R))
    return merge(body, nub)


def _lemon(d: Dims, t: float) -> Mesh:
    R, L = d["radius"], d["length"]
    s = np.linspace(-1, 1, 15)
    profile = [(R * (1 - x * x) ** 0.8, L / 2 * x) for x in s]
    n = 16
    return _xf(_lying(_revolve(profile, t, n, phase=math.pi / n)), scale=(1.0, 1.0, 0.9))


def _pear(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    body = revolve(_scaled(_PEAR, R, H), t)
    stem = _tube([(0.0, 0.0, 0.96 * H), (0.02 * R, 0.0, H + 0.06 * R), (0.12 * R, 0.0, H + 0.3 * R)], 0.06 * R, t,
                 sides=6, up=(0, 1, 0))
    return merge(body, stem)


def _banana(d: Dims, t: float) -> Mesh:
    L, r = d["length"], d["radius"]
    span = 1.2
    rc = L / span
    a = np.linspace(-span / 2, span / 2, 15)
    path = [(rc * math.sin(x), rc * (1 - math.cos(x)), 0.0) for x in a]
    u = np.linspace(0, 1, len(a))
    radii = r * np.clip(np.sin(math.pi * u) ** 0.45, 0.18, None)
    stem = [(rc * math.sin(a[-1]) + 0.1 * L * math.cos(a[-1]) * f, rc * (1 - math.cos(a[-1])) + 0.1 * L * math.sin(a[-1]) * f,
             0.0) for f in (-0.05, 0.5, 1.0)]
    body = _tube(path, radii, t, sides=6, sit=True)   # lies on its flat underside, the ends down too
    return merge(body, _tube(stem, 0.32 * r, t, sides=6, sit=True))


def _box(d: Dims, t: float) -> Mesh:
    return box_mesh((d["length"] / 2, d["width"] / 2, d["height"] / 2), t)


def _book(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    c, inset = 0.1 * H, 0.02 * W
    cover = box_mesh((L / 2, W / 2, c / 2), t)
    pages = box_mesh((L / 2 - inset, (W - c - inset) / 2, H / 2 - c + 1e-4), t)
    spine = box_mesh((L / 2, c / 2, H / 2), t)
    return merge(_xf(cover, move=(0, 0, c / 2)), _xf(cover, move=(0, 0, H - c / 2)),
                 _xf(pages, move=(0, (c - inset) / 2, H / 2)), _xf(spine, move=(0, -W / 2 + c / 2, H / 2)))


def _remote(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    hb = 0.85 * H
    parts = [_slab(L / 2, W / 2, hb, 0.3 * W, 0.2 * hb, t)]
    button = cylinder_mesh(0.08 * W, 0.15 * H / 2 + 0.001, t, segments=10)
    spots = [(0.34 * L, 0.2 * W)] + [(x * L, y * W) for x in (0.1, 0.0, -0.1, -0.2) for y in (-0.22, 0.0, 0.22)]
    parts += [_xf(button, move=(x, y, hb + 0.075 * H - 0.001)) for x, y in spots]
    return merge(*parts)


def _phone(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    return _slab(L / 2, W / 2, H, 0.16 * W, 0.3 * H, t)


def _soap_bar(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    return _slab(L / 2, W / 2, H, 0.45 * W, 0.45 * H, t, n_bevel=3)


def _sponge(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    foam = _slab(L / 2, W / 2, 0.7 * H, 0.1 * W, 0.03 * W, t)
    pad = _slab(L / 2 - 0.01 * W, W / 2 - 0.01 * W, 0.3 * H + 0.02 * H, 0.09 * W, 0.01 * W, t, z0=0.68 * H)
    return merge(foam, pad)


def _tissue_box(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    box = _xf(box_mesh((L / 2, W / 2, H / 2), t), move=(0, 0, H / 2))
    a = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    rim = _tube([(0.3 * L * math.cos(x), 0.2 * W * math.sin(x), H) for x in a], 0.03 * W, t, sides=6, loop=True)
    tissue = _ellipsoid((0.2 * L, 0.05 * W, 0.3 * H), (0.0, 0.0, H), t, rings=6, segments=12)
    return merge(box, rim, tissue)


def _toothpaste(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    lb = 0.88 * L   # the tube; a cap of 0.12 L before it
    stations = [(0.0, 0.3, 0.3 * W / H), (0.04, 0.85, 1.0), (0.3, 0.9, 1.0), (0.65, 0.95, 0.6), (0.92, 1.0, 0.15),
                (1.0, 1.0, 0.1)]
    k = np.linspace(0, 2 * math.pi, 16, endpoint=False)
    rings = []
    zc = -H / 2 + min(0.85 * W / 2, H / 2)   # the axis at the cap end; further rings sit on the bottom
    for i, (s, fw, fh) in enumerate(stations):
        rw, rh = fw * W / 2, min(fh * H / 2, fw * W / 2)
        yc = zc if i == 0 else -H / 2 + rh
        rings.append(np.column_stack([rw * np.cos(k), rh * np.sin(k) + yc, np.full(len(k), s * lb)]))
    tube = _loft(rings, t)
    cap = _xf(cylinder_mesh(0.22 * W, 0.06 * L + 0.002, t, segments=12), move=(0.0, zc, -0.06 * L))
    # the tube was built along z (width x, height y): turn it to lie along x (width y, height z)
    return _xf(merge(tube, cap), rot=np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]))


def _shoe(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    ang = np.linspace(0, 2 * math.pi, 28, endpoint=False)
    x = L / 2 * np.cos(ang)
    narrow = 0.68 + 0.32 * np.clip((x / L + 0.35) / 0.55, 0, 1) ** 0.7   # a narrower heel
    y = W / 2 * np.sin(ang) * narrow
    sole = 0.1 * H

    def ring(sx: float, sy: float, z: np.ndarray) -> np.ndarray:
        return np.column_stack([sx * x, sy * y, z])

    toe_h = 0.5 * H
    frac = np.clip((x / L + 0.2) / 0.6, 0, 1)
    top = H - (H - toe_h) * (3 * frac ** 2 - 2 * frac ** 3)
    rings = [ring(0.98, 0.97, np.zeros_like(x)), ring(1, 1, np.full_like(x, 0.3 * sole)), ring(1, 1, np.full_like(x, sole))]
    for f, sx, sy in ((0.02, 0.97, 0.95), (0.4, 0.96, 0.93), (0.75, 0.94, 0.86), (0.93, 0.9, 0.74), (1.0, 0.84, 0.6)):
        rings.append(ring(sx, sy, sole + f * (top - sole)))
    return _loft(rings, t)


def _plush_toy(d: Dims, t: float) -> Mesh:
    s = d["height"] / 0.2
    parts = [((0.05, 0.045, 0.062), (0.0, 0.0, 0.062), 8, 14), ((0.042, 0.042, 0.04), (0.005, 0.0, 0.145), 8, 14),
             ((0.018, 0.02, 0.015), (0.042, 0.0, 0.137), 5, 10)]
    for side in (-1, 1):
        parts += [((0.008, 0.014, 0.014), (0.0, side * 0.032, 0.18), 5, 10),
                  ((0.028, 0.017, 0.017), (0.025, side * 0.05, 0.085), 5, 10),
                  ((0.038, 0.02, 0.018), (0.04, side * 0.03, 0.018), 5, 10)]
    return merge(*(_ellipsoid([s * r for r in radii], [s * c for c in centre], t, rings, segs)
                   for radii, centre, rings, segs in parts))


def _toy_car(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    r, ww = 0.24 * H, 0.16 * W
    body = _slab(L / 2, W / 2 - 0.5 * ww, 0.55 * H - 0.55 * r, 0.25 * W, 0.06 * H, t, z0=0.55 * r)
    cabin = _loft([np.column_stack([_rounded_rect(0.3 * L, 0.4 * W, 0.08 * W, cx=-0.06 * L), np.full(20, 0.55 * H - 0.01 * H)]),
                   np.column_stack([_rounded_rect(0.18 * L, 0.33 * W, 0.06 * W, cx=-0.08 * L), np.full(20, H)])], t)
    n = 12
    wheel = _xf(_revolve([(0.0, -ww / 2), (r, -ww / 2), (r, ww / 2), (0.0, ww / 2)], t, n, phase=math.pi / n),
                rot=_rot("x", -math.pi / 2))
    wheels = [_xf(wheel, move=(sx * 0.3 * L, sy * (W / 2 - ww / 2), r)) for sx in (-1, 1) for sy in (-1, 1)]
    return merge(body, cabin, *wheels)


def _spray_bottle(d: Dims, t: float) -> Mesh:
    R, H = d["radius"], d["height"]
    zc = 0.76 * H
    body = revolve([(0.0, 0.0), (0.95 * R, 0.0), (R, 0.03 * R), (R, 0.55 * H), (0.8 * R, 0.6 * H), (0.45 * R, 0.64 * H),
                    (0.45 * R, 0.68 * H), (0.55 * R, 0.68 * H), (0.55 * R, zc), (0.0, zc)], t)
    hh = H - zc
    outline = [(-0.7 * R, 0.0), (0.6 * R, 0.0), (1.5 * R, 0.5 * hh), (1.5 * R, 0.8 * hh), (0.6 * R, hh), (-0.7 * R, hh)]
    head = _xf(extrude(outline, 0.9 * R, t), rot=_rot("x", math.pi / 2), move=(0.0, 0.45 * R, zc - 0.005 * H))
    nozzle = _xf(cylinder_mesh(0.12 * R, 0.15 * R, t, segments=8), rot=_rot("y", math.pi / 2), move=(1.6 * R, 0.0, zc + 0.62 * hh))
    trigger = _xf(box_mesh((0.12 * R, 0.18 * R, 0.35 * hh), t), move=(1.0 * R, 0.0, zc - 0.1 * hh))
    return merge(body, head, nozzle, trigger)


def _flashlight(d: Dims, t: float) -> Mesh:
    R, L = d["radius"], d["length"]
    n = 16
    rh = 1.45 * R
    profile = [(0.0, 0.0), (0.9 * R, 0.0), (R, 0.06 * R), (R, 0.62 * L), (rh, 0.78 * L), (rh, L - 0.1 * R),
               (1.35 * R, L), (1.15 * R, L), (1.1 * R, L - 0.1 * R), (0.0, L - 0.1 * R)]
    body = _revolve(profile, t, n, phase=math.pi / n)
    button = _xf(box_mesh((0.2 * R, 0.3 * R, 0.5 * R), t), move=(-R, 0.0, 0.55 * L))
    lying = _lying(merge(body, button))
    tilt = math.atan2((rh - R) * math.cos(math.pi / n), 0.78 * L - 0.06 * R)   # rests on its tail and head
    return _xf(lying, rot=_rot("y", -tilt))


def _rubber_duck(d: Dims, t: float) -> Mesh:
    s = d["length"] / 0.1
    body = _xf(revolve(_sphere_profile(0.05, 0.03, 0.025, 10), t, 16), scale=(1.0, 0.76, 1.0))
    parts = [body, _ellipsoid((0.024, 0.024, 0.024), (0.022, 0.0, 0.074), t, 8, 14),
             _ellipsoid((0.014, 0.012, 0.005), (0.047, 0.0, 0.07), t, 4, 10),
             _ellipsoid((0.016, 0.012, 0.01), (-0.042, 0.0, 0.05), t, 5, 10)]
    return merge(*(_xf(m, scale=(s, s, s)) for m in parts))


def _dice(d: Dims, t: float) -> Mesh:
    a = d["size"]
    return _slab(a / 2, a / 2, a, 0.16 * a, 0.14 * a, t, n_bevel=3)


def _tape_roll(d: Dims, t: float) -> Mesh:
    R, H, h = d["radius"], d["height"], d["hole"]
    e = 0.04 * H
    return revolve([(h + e, 0.0), (R - e, 0.0), (R, e), (R, H - e), (R - e, H), (h + e, H), (h, H - e), (h, e),
                    (h + e, 0.0)], t)


def _computer_mouse(d: Dims, t: float) -> Mesh:
    L, W, H = d["length"], d["width"], d["height"]
    ang = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    x = L / 2 * np.cos(ang)
    y = W / 2 * np.sin(ang) * (1 - 0.12 * np.cos(ang))
    dome = H * (1 - 0.3 * (x / (L / 2) + 0.15) ** 2)
    foot = 0.08 * H
    rings = [np.column_stack([0.96 * x, 0.96 * y, np.zeros_like(x)]), np.column_stack([x, y, np.full_like(x, foot)])]
    for a in np.linspace(0.3, 1.3, 5):
        rings.append(np.column_stack([math.cos(a) * x, math.cos(a) * y, foot + (dome - foot) * math.sin(a)]))
    return _loft(rings, t)


_Builder = Callable[[Dims, float], Mesh]
_CATEGORIES: dict[str, tuple[Dims, _Builder]] = {
    "banana": ({"length": 0.19, "radius": 0.018}, _banana),
    "book": ({"length": 0.23, "width": 0.155, "height": 0.03}, _book),
    "bottle": ({"radius": 0.035, "height": 0.22}, _bottle),
    "bowl": ({"radius": 0.08, "height": 0.065, "wall": 0.006}, _bowl),
    "box": ({"length": 0.12, "width": 0.08, "height": 0.06}, _box),
    "can": ({"radius": 0.033, "height": 0.122}, _can),
    "candle": ({"radius": 0.03, "height": 0.1}, _candle),
    "cereal_box": ({"length": 0.19, "width": 0.065, "height": 0.28}, _box),
    "computer_mouse": ({"length": 0.11, "width": 0.062, "height": 0.038}, _computer_mouse),
    "cup": ({"radius": 0.04, "height": 0.09, "wall": 0.004}, _cup),
    "dice": ({"size": 0.04}, _dice),
    "flashlight": ({"radius": 0.016, "length": 0.17}, _flashlight),
    "fruit_apple": ({"radius": 0.04}, _apple),
    "fruit_lemon": ({"radius": 0.029, "length": 0.085}, _lemon),
    "fruit_orange": ({"radius": 0.04}, _orange),
    "fruit_pear": ({"radius": 0.035, "height": 0.1}, _pear),
    "glass": ({"radius": 0.036, "height": 0.14, "wall": 0.003}, _glass),
    "jar": ({"radius": 0.045, "height": 0.12}, _jar),
    "kettle": ({"radius": 0.08, "height": 0.2}, _kettle),
    "mug": ({"radius": 0.04, "height": 0.095, "wall": 0.005}, _mug),
    "phone": ({"length": 0.15, "width": 0.072, "height": 0.009}, _phone),
    "plate": ({"radius": 0.12, "height": 0.022}, _plate),
    "plush_toy": ({"height": 0.2}, _plush_toy),
    "pot": ({"radius": 0.09, "height": 0.12}, _pot),
    "remote": ({"length": 0.18, "width": 0.048, "height": 0.022}, _remote),
    "rubber_duck": ({"length": 0.1}, _rubber_duck),
    "shoe": ({"length": 0.26, "width": 0.095, "height": 0.1}, _shoe),
    "soap_bar": ({"length": 0.09, "width": 0.058, "height": 0.028}, _soap_bar),
    "sponge": ({"length": 0.1, "width": 0.068, "height": 0.038}, _sponge),
    "spray_bottle": ({"radius": 0.035, "height": 0.25}, _spray_bottle),
    "tape_roll": ({"radius": 0.05, "height": 0.048, "hole": 0.038}, _tape_roll),
    "teapot": ({"radius": 0.07, "height": 0.14}, _teapot),
    "tissue_box": ({"length": 0.24, "width": 0.12, "height": 0.09}, _tissue_box),
    "toothpaste": ({"length": 0.18, "width": 0.05, "height": 0.032}, _toothpaste),
    "toy_car": ({"length": 0.12, "width": 0.055, "height": 0.05}, _toy_car),
    "vase": ({"radius": 0.055, "height": 0.24}, _vase),
    "wine_bottle": ({"radius": 0.037, "height": 0.3}, _wine_bottle),
}

#: Category -> its default dimensions (metres), sorted by category.
OBJECT_CATEGORIES: dict[str, dict[str, float]] = {k: dict(_CATEGORIES[k][0]) for k in sorted(_CATEGORIES)}

# Relations between dimensions a category needs (each a check and what it says when it fails).
_RELATIONS: dict[str, list[tuple[Callable[[Dims], bool], str]]] = {
    "bowl": [(lambda d: d["wall"] < 0.3 * min(d["radius"], d["height"]), "wall must be < 0.3 x min(radius, height)")],
    "mug": [(lambda d: d["wall"] < 0.3 * d["radius"], "wall must be < 0.3 x radius")],
    "cup": [(lambda d: d["wall"] < 0.3 * d["radius"], "wall must be < 0.3 x radius")],
    "glass": [(lambda d: d["wall"] < 0.3 * d["radius"], "wall must be < 0.3 x radius")],
    "tape_roll": [(lambda d: d["hole"] < 0.9 * d["radius"], "hole must be < 0.9 x radius")],
}


def object_mesh(category: str, dims: Mapping[str, float] | None = None, tile_m: float = 0.15) -> Mesh:
    """A graspable object of `category` (one of :data:`OBJECT_CATEGORIES`), sized by `dims`
    (missing ones take the category's defaults), resting on z = 0 and centred on x = y = 0.

    Dimensions size the main body; a handle, stem, wick, cap or spout adds to it, so use
    :meth:`Mesh.extent` for the object's real size."""
    if category not in _CATEGORIES:
        raise MeshError(f"unknown object category {category!r} (known: {', '.join(OBJECT_CATEGORIES)})")
    defaults, build = _CATEGORIES[category]
    tile_m = _positive("tile_m", tile_m)
    d = dict(defaults)
    for key, value in (dims or {}).items():
        if key not in defaults:
            raise MeshError(f"unknown dimension {key!r} for {category!r} (known: {', '.join(sorted(defaults))})")
        d[key] = _positive(f"{category} {key}", value)
    for ok, message in _RELATIONS.get(category, []):
        if not ok(d):
            raise MeshError(f"{category}: {message}")
    return _rest(build(d, tile_m))


def mesh_file(mesh_key: str, mesh: Mesh) -> pathlib.Path:
    """The cached OBJ file of `mesh`; `mesh_key` must name everything the mesh is made from
    (e.g. category, dimensions and tile size), as equal keys share one file."""
    return cached_file("mesh", mesh_key, ".obj", mesh.to_obj)
