"""The Fetch arm's reachable workspace, and the "green points" of a head-camera view.

The OWMM-VLM authors have an ego-image variant (``arm_workspace_rgb``) that draws the
points of the view the arm can reach in green. This module computes those points from
our own model (``fetch.urdf``, as parsed by `robot.parse_urdf_joints`), not from theirs:

* **The workspace** is the set of gripper_link positions (the point `planning.arm.solve_ik`
  puts on its target) over the torso lift and the seven arm joints within their URDF
  limits, with the base standing still — how the robot manipulates. It is estimated once
  per process from seeded forward-kinematics samples (`WORKSPACE_SAMPLES` of them, a fixed
  seed, float64), dropping the configurations whose arm passes through the robot's own body
  (the base, the torso column and the head, from the URDF's visual shapes, plus a margin
  for the arm's thickness), below the floor or behind the torso's back (no manipulation
  pose wraps the arm round behind the robot, and the head camera cannot see there), and
  stored as a boolean voxel grid in the base_link frame (`VOXEL_SIZE` cells, closed once
  to fill the sampling holes). Same numpy, same machine: the same grid, bit for bit.
  `solve_ik` ignores self-collision, so it reaches a little more (behind the torso, into
  the body); within the grid it agrees (tests/test_arm_workspace.py checks samples).
* **The green points** of a view are a regular grid of pixels (every 16 px at 512², the
  spacing scaled with the width) whose depth is valid and whose back-projected surface
  point lies in a reachable voxel. Only the grid pixels are back-projected, so a frame
  costs well under a millisecond once the grid is built.

    ws = arm_workspace()                                # built on first use, then cached
    px = green_points(depth, sim.intrinsics, sim.camera_pose(), sim.base_pose(),
                      exclude=(seg == sim.robot.body_id))
    # px: (N, 2) int (col, row), sorted by row then column

Drawing and counting the points (pure numpy / OpenCV) live in `owmm_logs.agent.green_points`.
"""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from owmm_logs.geometry import Intrinsics, invert, planar_pose

from .robot import (
    ARM_JOINTS,
    EE_LINK,
    TORSO_JOINT,
    URDF_PATH,
    BasePose,
    UrdfJoint,
    parse_urdf_joints,
)
from .vectors import as_xyz

#: The joints sampled, in this order (the torso first, as `planning.arm.ARM_CHAIN`).
WORKSPACE_JOINTS = (TORSO_JOINT,) + ARM_JOINTS
#: Forward-kinematics samples and their seed.
WORKSPACE_SAMPLES = 400_000
WORKSPACE_SEED = 0x0A2B
#: Edge of a voxel of the grid (m).
VOXEL_SIZE = 0.04
#: Clearance kept between the arm's axis and the robot's body (≈ the arm links' radius), m.
BODY_MARGIN = 0.05
#: The links whose visual shapes make the body the arm must not pass through.
BODY_LINKS = ("base_link", "torso_fixed_link", "torso_lift_link", "bellows_link",
              "head_pan_link", "head_tilt_link")
#: Green-point grid spacing at a 512-pixel-wide image (scaled with the width).
GRID_SPACING_512 = 16

_CHUNK = 32768      # samples per forward-kinematics batch (cache-sized)


# --- kinematics ------------------------------------------------------------------------------
def _chain(joints: dict[str, UrdfJoint], tip: str = EE_LINK) -> list[UrdfJoint]:
    by_child = {j.child: j for j in joints.values()}
    chain, link = [], tip
    while link in by_child:
        chain.append(by_child[link])
        link = by_child[link].parent
    return chain[::-1]


def _skew(axis: Sequence[float]) -> np.ndarray:
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def arm_link_positions(q: np.ndarray, urdf_path: str | Path = URDF_PATH) -> dict[str, np.ndarray]:
    """Forward kinematics, vectorised: the base_link positions of every link of the chain
    base_link → … → gripper_link for the configurations `q` (N × 8: torso lift, then the
    seven `ARM_JOINTS`). Returns link name → (N, 3). Joint values are used as given (not
    clamped). Same transforms as `UrdfJoint.transform`, i.e. as the PyBullet model."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    if q.shape[1] != len(WORKSPACE_JOINTS):
        raise ValueError(f"q must be N×{len(WORKSPACE_JOINTS)} ({', '.join(WORKSPACE_JOINTS)})")
    chain = _chain(parse_urdf_joints(urdf_path))
    out: dict[str, list[np.ndarray]] = {j.child: [] for j in chain}
    for start in range(0, len(q), _CHUNK):
        for name, pos in _fk_batch(chain, q[start:start + _CHUNK]).items():
            out[name].append(pos)
    return {name: (np.concatenate(parts) if parts else np.zeros((0, 3))) for name, parts in out.items()}


def _fk_batch(chain: Sequence[UrdfJoint], q: np.ndarray) -> dict[str, np.ndarray]:
    """Positions of every child link of `chain` for the configurations `q`.

    The rotation is kept as its three columns, (n, 3) each: a joint origin adds
    ``R · t`` and mixes the columns by its (constant) rotation; a revolute joint about a
    coordinate axis turns just the other two columns (general axes: Rodrigues)."""
    n = len(q)
    cols = [np.zeros((n, 3)) for _ in range(3)]
    for k in range(3):
        cols[k][:, k] = 1.0
    pos = np.zeros((n, 3))
    out = {}
    for j in chain:
        o = j.origin
        for k in range(3):
            if o[k, 3] != 0.0:
                pos = pos + cols[k] * o[k, 3]
        if not np.allclose(o[:3, :3], np.eye(3), atol=1e-12):
            cols = [sum((cols[i] * o[i, k] for i in range(3)), np.zeros((n, 3))) for k in range(3)]
        if j.type != "fixed":
            qi = q[:, WORKSPACE_JOINTS.index(j.name)]
            ax = np.asarray(j.axis, float)
            ax = ax / np.linalg.norm(ax)
            if j.type == "prismatic":
                pos = pos + sum(cols[k] * ax[k] for k in range(3) if ax[k] != 0.0) * qi[:, None]
            else:
                aligned = np.flatnonzero(np.abs(ax) > 1 - 1e-12)
                if len(aligned) == 1:            # about ±x, ±y or ±z: turn the other two columns
                    a = int(aligned[0])
                    b, c = (a + 1) % 3, (a + 2) % 3
                    ang = qi * np.sign(ax[a])
                    cs, sn = np.cos(ang)[:, None], np.sin(ang)[:, None]
                    cols[b], cols[c] = cols[b] * cs + cols[c] * sn, cols[c] * cs - cols[b] * sn
                else:                             # Rodrigues: R · (I + sin q K + (1 − cos q) K²)
                    k1 = _skew(ax)
                    k2 = k1 @ k1
                    sn, omc = np.sin(qi), 1.0 - np.cos(qi)
                    m = np.eye(3)[None] + sn[:, None, None] * k1 + omc[:, None, None] * k2
                    cols = [sum((cols[i] * m[:, i, k][:, None] for i in range(3)), np.zeros((n, 3)))
                            for k in range(3)]
        out[j.child] = pos
    return out


def joint_ranges(urdf_path: str | Path = URDF_PATH) -> np.ndarray:
    """(8, 2) sampling ranges of `WORKSPACE_JOINTS`: the URDF limits, [-π, π] for continuous
    joints."""
    joints = parse_urdf_joints(urdf_path)
    rows = []
    for n in WORKSPACE_JOINTS:
        j = joints[n]
        if j.type == "continuous" or j.lower is None or j.upper is None:
            rows.append((-math.pi, math.pi))
        else:
            rows.append((j.lower, j.upper))
    return np.array(rows, float)


# --- the robot's own body ----------------------------------------------------------------------
def _required(el: ET.Element, key: str) -> str:
    """Attribute `key` of URDF geometry element `el`."""
    v = el.get(key)
    if v is None:
        raise ValueError(f"URDF <{el.tag}> has no {key!r}")
    return v


@dataclass(frozen=True)
class _Solid:
    """An axis-aligned box (or vertical cylinder) of the body in base_link at torso 0;
    `lift` is how far it rises per metre of torso lift (1: on the torso, 0: fixed)."""
    centre: tuple[float, float, float]
    half: tuple[float, float, float]       # box half extents; cylinder: (r, r, half length)
    cylinder: bool
    lift: float


def _body_solids(urdf_path: str | Path = URDF_PATH) -> list[_Solid]:
    """The visual boxes and cylinders of `BODY_LINKS` (head at pan = tilt = 0), axis-aligned
    in base_link: the joints above them have no rotation (rpy 0), which is checked."""
    joints = parse_urdf_joints(urdf_path)
    by_child = {j.child: j for j in joints.values()}

    def link_offset(link: str, torso: float) -> np.ndarray:
        t = np.eye(4)
        chain = []
        while link in by_child:
            chain.append(by_child[link])
            link = by_child[link].parent
        for j in chain[::-1]:
            if max(abs(a) for a in j.rpy) > 1e-6:
                raise ValueError(f"body joint {j.name} is rotated; the workspace body model assumes not")
            q = torso if j.name in (TORSO_JOINT, "bellows_joint") else 0.0
            t = t @ j.transform(q)
        return t[:3, 3]

    root = ET.parse(str(urdf_path)).getroot()
    solids = []
    for link in root.iter("link"):
        name = link.get("name")
        if name not in BODY_LINKS:
            continue
        at0, at1 = link_offset(name, 0.0), link_offset(name, 1.0)
        for vis in link.findall("visual"):
            origin = vis.find("origin")
            xyz = np.array([float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            geom = vis.find("geometry")
            shape = geom[0] if geom is not None and len(geom) else None
            if shape is None or max(abs(a) for a in rpy) > 1e-6:
                continue
            centre = as_xyz(at0 + xyz)
            lift = float(at1[2] - at0[2])
            if shape.tag == "box":
                sx, sy, sz = (float(v) for v in _required(shape, "size").split())
                solids.append(_Solid(centre, (sx / 2, sy / 2, sz / 2), False, lift))
            elif shape.tag == "cylinder":
                r, h = float(_required(shape, "radius")), float(_required(shape, "length"))
                solids.append(_Solid(centre, (r, r, h / 2), True, lift))
    return solids


def _inside_body(points: np.ndarray, torso: np.ndarray, solids: Sequence[_Solid], margin: float) -> np.ndarray:
    """Whether each point (N, 3, base_link) lies within `margin` of the body at torso lift
    `torso` (N,): the exact test on the solids (see `_BodyGrid` for the fast one)."""
    hit = np.zeros(len(points), bool)
    for s in solids:
        cx, cy, cz = s.centre
        hx, hy, hz = s.half
        dz = np.abs(points[:, 2] - (cz + s.lift * torso)) <= hz + margin
        if s.cylinder:
            inside = dz & (np.hypot(points[:, 0] - cx, points[:, 1] - cy) <= hx + margin)
        else:
            inside = dz & (np.abs(points[:, 0] - cx) <= hx + margin) & (np.abs(points[:, 1] - cy) <= hy + margin)
        hit |= inside
    return hit


class _BodyGrid:
    """`_inside_body` as two lookup grids of `res` cells — the fixed solids in base_link and
    the ones riding the torso in torso-lift coordinates — so a probe costs two gathers."""

    def __init__(self, solids: Sequence[_Solid], margin: float, res: float = 0.01) -> None:
        self.res = res
        fixed = [s for s in solids if abs(s.lift) < 0.5]
        lifting = [s for s in solids if abs(s.lift) >= 0.5]
        self.parts = [self._grid(fixed, margin), self._grid(lifting, margin)]

    def _grid(self, solids: Sequence[_Solid], margin: float):
        if not solids:
            return None
        lo = np.min([np.subtract(s.centre, s.half) for s in solids], axis=0) - margin - self.res
        hi = np.max([np.add(s.centre, s.half) for s in solids], axis=0) + margin + self.res
        shape = np.ceil((hi - lo) / self.res).astype(int)
        axes = [lo[k] + (np.arange(shape[k]) + 0.5) * self.res for k in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        occ = _inside_body(centres, np.zeros(len(centres)), solids, margin).reshape(tuple(shape))
        return lo, occ

    def inside(self, points: np.ndarray, torso: np.ndarray) -> np.ndarray:
        hit = np.zeros(len(points), bool)
        for part, dz in zip(self.parts, (0.0, 1.0)):
            if part is None:
                continue
            lo, occ = part
            # the grids have an empty border: clipping an outside point onto it reads False
            flat = np.zeros(len(points), np.int64)
            for k in range(3):
                c = points[:, k] - lo[k] - (torso if (dz and k == 2) else 0.0)
                i = np.clip(np.floor(c * (1.0 / self.res)), 0, occ.shape[k] - 1).astype(np.int64)
                flat = flat * occ.shape[k] + i
            hit |= occ.ravel()[flat]
        return hit


def _torso_back(solids: Sequence[_Solid]) -> float:
    """x (base_link) of the back of the torso column: the arm stays in front of it (it may
    not wrap round behind the robot, which no manipulation pose does and no view shows)."""
    torso = [s for s in solids if not s.cylinder and s.centre[2] - s.half[2] > 0.3]
    return min(s.centre[0] - s.half[0] for s in torso) if torso else -math.inf


# --- the voxel grid ----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ArmWorkspace:
    """The reachable gripper positions as a voxel grid in base_link: cell (i, j, k) covers
    ``origin + voxel · [i, i+1) × [j, j+1) × [k, k+1)``."""
    origin: np.ndarray          # (3,) m, base_link
    voxel: float                # m
    occupied: np.ndarray        # bool (nx, ny, nz)
    samples: int                # forward-kinematics samples drawn
    kept: int                   # of which collision-free

    @property
    def volume_m3(self) -> float:
        return float(self.occupied.sum()) * self.voxel ** 3

    def contains(self, points_base: np.ndarray) -> np.ndarray:
        """Whether each point (N, 3, base_link frame) lies in a reachable voxel."""
        pts = np.asarray(points_base, float).reshape(-1, 3)
        idx = np.floor((pts - self.origin) / self.voxel)
        shape = np.array(self.occupied.shape)
        ok = np.all(np.isfinite(idx), axis=1) & np.all(idx >= 0, axis=1) & np.all(idx < shape, axis=1)
        out = np.zeros(len(pts), bool)
        i = idx[ok].astype(np.int64)
        out[ok] = self.occupied[i[:, 0], i[:, 1], i[:, 2]]
        return out

    def contains_map(self, points_map: np.ndarray, base_pose) -> np.ndarray:
        """Whether each map point (N, 3) is reachable from base pose (x, y, yaw)."""
        t = invert(_base_matrix(base_pose))
        pts = np.asarray(points_map, float).reshape(-1, 3)
        return self.contains(pts @ t[:3, :3].T + t[:3, 3])


def _base_matrix(base_pose) -> np.ndarray:
    if isinstance(base_pose, BasePose):
        return base_pose.matrix()
    x, y, yaw = (float(v) for v in base_pose)
    return planar_pose(x, y, yaw)


def _shifted(g: np.ndarray, combine, identity: bool) -> np.ndarray:
    """`combine` (or: dilation, and: erosion) of `g` over each cell's 3×3×3 neighbourhood;
    cells outside the grid count as empty."""
    p = np.pad(g, 1, constant_values=False)
    out = np.full_like(g, identity)
    nx, ny, nz = g.shape
    for dx in range(3):
        for dy in range(3):
            for dz in range(3):
                out = combine(out, p[dx:dx + nx, dy:dy + ny, dz:dz + nz])
    return out


def _close(grid: np.ndarray) -> np.ndarray:
    """Binary closing (3×3×3 dilation, then erosion): fills one-voxel sampling holes.
    The grid is padded first so that its border is not eroded away."""
    g = np.pad(grid, 1)
    g = _shifted(g, np.logical_or, False)
    g = _shifted(g, np.logical_and, True)
    return g[1:-1, 1:-1, 1:-1]


def build_arm_workspace(samples: int = WORKSPACE_SAMPLES, seed: int = WORKSPACE_SEED,
                        voxel: float = VOXEL_SIZE, margin: float = BODY_MARGIN,
                        urdf_path: str | Path = URDF_PATH) -> ArmWorkspace:
    """Estimate the workspace (uncached; see `arm_workspace`)."""
    rng = np.random.default_rng(int(seed))
    ranges = joint_ranges(urdf_path)
    q = ranges[:, 0] + (ranges[:, 1] - ranges[:, 0]) * rng.random((int(samples), len(WORKSPACE_JOINTS)))
    chain = _chain(parse_urdf_joints(urdf_path))
    names = [j.child for j in chain]
    arm = names[names.index("shoulder_lift_link"):]     # from the shoulder-lift axis to the gripper
    solids = _body_solids(urdf_path)
    x_back = _torso_back(solids)
    body = _BodyGrid(solids, margin)
    tips, kept = [], 0
    for start in range(0, len(q), _CHUNK):
        qc = q[start:start + _CHUNK]
        links = _fk_batch(chain, qc)
        # the arm's joints and the midpoints of its links: above the floor, in front of the
        # torso's back, clear of the body
        probes = []
        for a, b in itertools.pairwise(arm):
            probes += [(links[a] + links[b]) / 2, links[b]]
        ok = np.ones(len(qc), bool)
        for pt in probes:
            ok &= (pt[:, 2] >= 0.0) & (pt[:, 0] >= x_back)
            ok &= ~body.inside(pt, qc[:, 0])
        kept += int(ok.sum())
        tips.append(links[EE_LINK][ok])
    tip = np.concatenate(tips) if tips else np.zeros((0, 3))
    lo = np.floor(tip.min(axis=0) / voxel) * voxel - voxel if len(tip) else np.zeros(3)
    hi = np.ceil(tip.max(axis=0) / voxel) * voxel + voxel if len(tip) else np.zeros(3)
    shape = np.maximum(np.round((hi - lo) / voxel).astype(int), 1)
    grid = np.zeros(tuple(shape), bool)
    if len(tip):
        idx = np.clip(np.floor((tip - lo) / voxel).astype(np.int64), 0, shape - 1)
        grid[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        grid = _close(grid)
    grid.setflags(write=False)
    lo.setflags(write=False)
    return ArmWorkspace(origin=lo, voxel=float(voxel), occupied=grid, samples=int(samples), kept=int(kept))


@lru_cache(maxsize=1)
def arm_workspace() -> ArmWorkspace:
    """The workspace of our Fetch with the default parameters, built once per process."""
    return build_arm_workspace()


# --- green points -------------------------------------------------------------------------------
def grid_spacing(width: int) -> int:
    """Pixels between grid points: `GRID_SPACING_512` at 512 px wide, scaled (at least 1)."""
    return max(1, round(GRID_SPACING_512 * int(width) / 512))


def pixel_grid(width: int, height: int, spacing: int | None = None) -> np.ndarray:
    """The candidate pixels (N, 2) int (col, row): every `spacing` px, the first at
    spacing // 2, in row-major order."""
    s = grid_spacing(width) if spacing is None else max(1, int(spacing))
    cols = np.arange(s // 2, int(width), s)
    rows = np.arange(s // 2, int(height), s)
    cc, rr = np.meshgrid(cols, rows)
    return np.stack([cc.ravel(), rr.ravel()], axis=1).astype(np.int64)


def green_points(depth_m: np.ndarray, intrinsics: Intrinsics, T_map_camera: np.ndarray,
                 base_pose, *, exclude: np.ndarray | None = None,
                 workspace: ArmWorkspace | None = None, spacing: int | None = None) -> np.ndarray:
    """The green points of a head-camera view: the grid pixels (see `pixel_grid`) with a
    valid depth (finite, > 0) whose surface point — pixel centre back-projected along the
    optical axis, ROS optical frame, `T_map_camera` the optical frame in the map — lies in
    the arm's workspace from `base_pose` (x, y, yaw or `BasePose`).

    `exclude` (H×W bool, optional) drops pixels, e.g. ``seg == robot.body_id`` so that the
    robot's own arm seen in the view is not painted. Returns (N, 2) int64 (col, row),
    sorted by row then column; the same inputs give the same array.
    """
    depth = np.asarray(depth_m)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    h, w = intrinsics.height, intrinsics.width
    if depth.shape != (h, w):
        raise ValueError(f"depth is {depth.shape[1:2] + depth.shape[:1]} (W, H) but the intrinsics are {(w, h)}")
    t_map_cam = np.asarray(T_map_camera, float)
    if t_map_cam.shape != (4, 4):
        raise ValueError("T_map_camera must be 4×4")
    ws = workspace if workspace is not None else arm_workspace()
    px = pixel_grid(w, h, spacing)
    cols, rows = px[:, 0], px[:, 1]
    z = depth[rows, cols].astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(z) & (z > 0.0)
    if exclude is not None:
        ex = np.asarray(exclude, bool)
        if ex.shape != (h, w):
            raise ValueError("exclude must be an H×W mask")
        ok &= ~ex[rows, cols]
    px, z = px[ok], z[ok]
    if not len(px):
        return np.zeros((0, 2), np.int64)
    u, v = px[:, 0] + 0.5, px[:, 1] + 0.5
    p_cam = np.stack([(u - intrinsics.cx) / intrinsics.fx * z, (v - intrinsics.cy) / intrinsics.fy * z, z], axis=1)
    t_base_cam = invert(_base_matrix(base_pose)) @ t_map_cam
    p_base = p_cam @ t_base_cam[:3, :3].T + t_base_cam[:3, 3]
    return np.ascontiguousarray(px[ws.contains(p_base)])
