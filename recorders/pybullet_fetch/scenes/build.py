"""Building a layout in PyBullet: :class:`Scene`, the built scene.

:func:`build_scene` puts a :class:`~.layout.SceneLayout` into a PyBullet client and returns a
:class:`Scene` that knows every body's id, name, kind, pose, AABB and the receptacle surfaces;
:func:`make_scene` generates and builds scene `seed` of `split`. A receptacle is one static
multibody (one body id in segmentation); objects are set down on their surface
(:func:`set_down`, also used when the robot releases one).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p
import pybullet_data

from owmm_logs.geometry import make_transform, rpy_to_quat

from ..occupancy import OccupancyGrid
from ..vectors import Point
from .asset_cache import asset_key
from .catalogue import OBJECTS_BY_KEY, ObjectSpec
from .designs import CEILING, Part
from .layout import (
    FLOOR,
    WALL_HEIGHT,
    ReceptacleLayout,
    RoomLayout,
    SceneLayout,
    generate_layout,
)
from .meshes import box_mesh, cylinder_mesh, mesh_file
from .textures import TextureSpec, texture_file
from .variety import DEFAULT_VARIETY, Variety

OBJECT_MASS_KG = 0.2


@dataclass(frozen=True)
class Surface:
    """The top surface of a receptacle: an axis-aligned rectangle at height `z` (map)."""
    receptacle_id: int
    name: str
    xmin: float
    ymin: float
    xmax: float
    ymax: float
    z: float

    @property
    def center(self) -> np.ndarray:
        return np.array([(self.xmin + self.xmax) / 2, (self.ymin + self.ymax) / 2, self.z])

    @property
    def half_extents(self) -> tuple[float, float]:
        return ((self.xmax - self.xmin) / 2, (self.ymax - self.ymin) / 2)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return (self.xmin - margin <= x <= self.xmax + margin) and (self.ymin - margin <= y <= self.ymax + margin)

    def distance(self, point: Point) -> float:
        """3-D distance from `point` to the surface rectangle."""
        x, y, z = (float(v) for v in point[:3])
        dx = max(self.xmin - x, x - self.xmax, 0.0)
        dy = max(self.ymin - y, y - self.ymax, 0.0)
        return math.sqrt(dx * dx + dy * dy + (z - self.z) ** 2)


@dataclass(frozen=True)
class BodyInfo:
    """A body of the scene; `pose` and `aabb` are as built (see Scene.pose / Scene.aabb)."""
    body_id: int
    name: str
    kind: str
    category: str                       # "floor" | "ceiling" | "wall" | "receptacle" | "object"
    pose: np.ndarray                    # 4×4 in the map
    aabb: tuple[tuple[float, float, float], tuple[float, float, float]]
    room: str = ""


@dataclass(frozen=True)
class EpisodeSpec:
    target_object_id: int
    source_receptacle_id: int
    goal_receptacle_id: int
    object_name: str
    source_name: str
    goal_name: str
    instruction: str


class Scene:
    """A layout built into a PyBullet client."""

    def __init__(self, client: int, layout: SceneLayout) -> None:
        self.client = client
        self.layout = layout
        self.bodies: dict[int, BodyInfo] = {}
        self.floor_ids: list[int] = []
        self.ceiling_ids: list[int] = []
        self.texture_keys: tuple[str, ...] = ()
        self.wall_ids: list[int] = []
        self.receptacle_ids: list[int] = []
        self.object_ids: list[int] = []
        self.surfaces: dict[int, Surface] = {}
        self._build()
        ep = layout.episode
        tid, sid, gid = self.object_ids[ep.target], self.receptacle_ids[ep.source], self.receptacle_ids[ep.goal]
        self.episode = EpisodeSpec(tid, sid, gid, self.bodies[tid].name, ep.source_phrase or self.bodies[sid].name,
                                   ep.goal_phrase or self.bodies[gid].name, ep.instruction)

    # ---- facts ---------------------------------------------------------------------------
    @property
    def scene_id(self) -> str:
        return self.layout.scene_id

    @property
    def split(self) -> str:
        return self.layout.split

    @property
    def seed(self) -> int:
        return self.layout.seed

    @property
    def instruction(self) -> str:
        return self.episode.instruction

    @property
    def robot_start(self) -> tuple[float, float, float]:
        return self.layout.robot_start

    @property
    def rooms(self) -> tuple[RoomLayout, ...]:
        return self.layout.rooms

    def receptacles(self) -> list[BodyInfo]:
        return [self.bodies[i] for i in self.receptacle_ids]

    def objects(self) -> list[BodyInfo]:
        return [self.bodies[i] for i in self.object_ids]

    def pose(self, body_id: int) -> np.ndarray:
        """Current 4×4 map pose of a body (its base frame)."""
        pos, orn = p.getBasePositionAndOrientation(body_id, physicsClientId=self.client)
        return make_transform(pos, orn)

    def aabb(self, body_id: int) -> tuple[np.ndarray, np.ndarray]:
        """Current AABB of a body (all its links)."""
        lo, hi = _body_aabb(self.client, body_id)
        return np.asarray(lo), np.asarray(hi)

    def position(self, body_id: int) -> np.ndarray:
        """Centre of the body's current AABB."""
        lo, hi = self.aabb(body_id)
        return (lo + hi) / 2

    def surface_below(self, x: float, y: float, z_top: float = 3.0) -> tuple[int, Surface | None]:
        """The receptacle surface containing (x, y) with the highest top ≤ `z_top`."""
        best: tuple[int, Surface | None] = (-1, None)
        for rid, s in self.surfaces.items():
            if s.contains(x, y) and s.z <= z_top and (best[1] is None or s.z > best[1].z):
                best = (rid, s)
        return best

    def geometry_boxes(self, categories=("wall", "receptacle", "object")) -> list[tuple[float, ...]]:
        out = []
        for b in self.bodies.values():
            if b.category in categories:
                lo, hi = self.aabb(b.body_id)
                out.append((*lo, *hi))
        return out

    def occupancy(self, resolution: float = 0.05) -> OccupancyGrid:
        """The 2-D occupancy grid of the scene's geometry (AABBs below robot height)."""
        walls = self.geometry_boxes(("wall",))
        boxes = self.geometry_boxes(("receptacle", "object"))
        return OccupancyGrid.from_boxes(boxes, [r.bounds for r in self.layout.rooms], resolution,
                                        wall_boxes=walls)

    # ---- building ----------------------------------------------------------------------------
    def _add(self, body_id: int, name: str, kind: str, category: str, room: str = "") -> None:
        lo, hi = _body_aabb(self.client, body_id)
        self.bodies[body_id] = BodyInfo(body_id, name, kind, category, self.pose(body_id),
                                        (tuple(lo), tuple(hi)), room)

    def _build(self) -> None:
        c = self.client
        lay = self.layout
        tex = TextureLoader(c)
        wall_tex = TextureSpec(lay.wall.material, lay.wall.rgba[:3], lay.wall_seed, size=256)
        ceiling_tex = TextureSpec(CEILING.material, CEILING.rgba[:3], lay.ceiling_seed, size=256)
        for room in lay.rooms:
            x0, y0, x1, y1 = room.bounds
            centre, half = ((x0 + x1) / 2, (y0 + y1) / 2), ((x1 - x0) / 2, (y1 - y0) / 2)
            floor_tex = TextureSpec(room.floor.material, room.floor.rgba[:3], room.floor_seed, size=256)
            bid = _static_box(c, (*centre, -0.01), (*half, 0.01), tex, floor_tex)
            self.floor_ids.append(bid)
            self._add(bid, f"{room.name} floor", "floor", "floor", room.name)
            bid = _static_box(c, (*centre, WALL_HEIGHT + 0.01), (*half, 0.01), tex, ceiling_tex)
            self.ceiling_ids.append(bid)
            self._add(bid, f"{room.name} ceiling", "ceiling", "ceiling", room.name)
        for i, w in enumerate(lay.walls):
            bid = _static_box(c, w.center, w.half, tex, wall_tex)
            self.wall_ids.append(bid)
            self._add(bid, f"wall {i}", "wall", "wall")
        for r in lay.receptacles:
            bid = build_receptacle(c, r, tex)
            self.receptacle_ids.append(bid)
            self._add(bid, r.name, r.kind, "receptacle", r.room)
            x0, y0, x1, y1, z = r.surface_rect
            self.surfaces[bid] = Surface(bid, r.name, x0, y0, x1, y1, z)
        for o in lay.objects:
            spec = OBJECTS_BY_KEY[o.key]
            z_top = 0.0 if o.receptacle == FLOOR else self.surfaces[self.receptacle_ids[o.receptacle]].z
            bid = build_object(c, spec, o.x, o.y, z_top, o.yaw, tex)
            self.object_ids.append(bid)
            self._add(bid, o.name, o.key, "object")
        self.texture_keys = tex.keys


class TextureLoader:
    """Loads each texture once per client (`textures.texture_file` caches the PNG on disk)."""

    def __init__(self, client: int) -> None:
        self.client = client
        self._ids: dict[str, int] = {}

    def texture_id(self, spec: TextureSpec) -> int:
        key = spec.key()
        if key not in self._ids:
            self._ids[key] = p.loadTexture(str(texture_file(spec)), physicsClientId=self.client)
        return self._ids[key]

    @property
    def keys(self) -> tuple[str, ...]:
        """The texture specs loaded, sorted."""
        return tuple(sorted(self._ids))

    def apply(self, body_id: int, link: int, spec: TextureSpec) -> None:
        p.changeVisualShape(body_id, link, textureUniqueId=self.texture_id(spec), rgbaColor=(1, 1, 1, 1),
                            physicsClientId=self.client)


def _body_aabb(client: int, body_id: int):
    lo, hi = p.getAABB(body_id, -1, physicsClientId=client)
    lo, hi = list(lo), list(hi)
    for j in range(p.getNumJoints(body_id, physicsClientId=client)):
        a, b = p.getAABB(body_id, j, physicsClientId=client)
        lo = [min(u, v) for u, v in zip(lo, a)]
        hi = [max(u, v) for u, v in zip(hi, b)]
    return lo, hi


def _part_mesh(shape: str, size: Sequence[float], tile_m: float) -> str:
    """The OBJ file of a box / cylinder part with metric UVs (a texture keeps its scale)."""
    dims = ",".join(f"{v:.4f}" for v in size)
    if shape == "box":
        mesh = box_mesh((size[0], size[1], size[2]), tile_m)
    else:
        mesh = cylinder_mesh(size[0], size[1], tile_m)
    return str(mesh_file(f"{shape}:{dims}:{tile_m:.4f}", mesh))


def _static_box(client, center, half, tex: TextureLoader, spec: TextureSpec) -> int:
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_MESH, fileName=_part_mesh("box", half, spec.tile_m), rgbaColor=(1, 1, 1, 1),
                              physicsClientId=client)
    bid = p.createMultiBody(0, col, vis, basePosition=center, physicsClientId=client)
    tex.apply(bid, -1, spec)
    return bid


def part_texture(part: Part, seed: int) -> TextureSpec:
    """The texture of a receptacle part (parts of one finish share it)."""
    return TextureSpec(part.material, part.rgba[:3], seed, size=128)


def _shape(client, part: Part, tile_m: float, offset: bool = False) -> tuple[int, int]:
    """Collision and visual shape of `part` (placed at its offset when `offset`)."""
    frame = {"collisionFramePosition": part.pos} if offset else {}
    vframe = {"visualFramePosition": part.pos} if offset else {}
    if part.shape == "box":
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=part.size, physicsClientId=client, **frame)
    else:
        r, hz = part.size
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=2 * hz, physicsClientId=client, **frame)
    vis = p.createVisualShape(p.GEOM_MESH, fileName=_part_mesh(part.shape, part.size, tile_m),
                              rgbaColor=(1, 1, 1, 1), physicsClientId=client, **vframe)
    return col, vis


def build_receptacle(client: int, r: ReceptacleLayout, tex: TextureLoader | None = None) -> int:
    """One static multibody: the first part is the base (its frame the receptacle origin on the
    floor), the others fixed links — so the whole receptacle has one body id in segmentation."""
    tex = tex or TextureLoader(client)
    parts = r.design.parts
    specs = [part_texture(part, r.texture_seed) for part in parts]
    base_col, base_vis = _shape(client, parts[0], specs[0].tile_m, offset=True)
    links = [_shape(client, part, spec.tile_m) for part, spec in zip(parts[1:], specs[1:])]
    n = len(links)
    bid = p.createMultiBody(
        baseMass=0, baseCollisionShapeIndex=base_col, baseVisualShapeIndex=base_vis,
        basePosition=(r.x, r.y, 0.0), baseOrientation=rpy_to_quat(0.0, 0.0, r.yaw),
        linkMasses=[0.0] * n, linkCollisionShapeIndices=[c for c, _ in links],
        linkVisualShapeIndices=[v for _, v in links],
        linkPositions=[part.pos for part in parts[1:]], linkOrientations=[(0, 0, 0, 1)] * n,
        linkInertialFramePositions=[(0, 0, 0)] * n, linkInertialFrameOrientations=[(0, 0, 0, 1)] * n,
        linkParentIndices=[0] * n, linkJointTypes=[p.JOINT_FIXED] * n, linkJointAxis=[(0, 0, 1)] * n,
        physicsClientId=client)
    for link, spec in enumerate(specs):
        tex.apply(bid, link - 1, spec)
    return bid


def _data_path(rel: str) -> str:
    return str(Path(pybullet_data.getDataPath()) / rel)


def build_object(client: int, spec: ObjectSpec, x: float, y: float, z_surface: float, yaw: float,
                 tex: TextureLoader | None = None) -> int:
    """One graspable object instance `spec`, resting at (x, y) on a surface at height
    `z_surface`, turned by `yaw` about the world z; its body id."""
    # orientation: resting rpy, then the random yaw about the world z
    q_rest = rpy_to_quat(*spec.rpy)
    q_yaw = rpy_to_quat(0.0, 0.0, yaw)
    _, orn = p.multiplyTransforms((0, 0, 0), q_yaw, (0, 0, 0), q_rest)
    if spec.asset:
        bid = p.loadURDF(_data_path(spec.asset), basePosition=(x, y, z_surface + 0.5), baseOrientation=orn,
                         globalScaling=spec.asset_scale, physicsClientId=client)
    else:
        tex = tex or TextureLoader(client)
        path = str(mesh_file(f"object:{spec.key}:{spec.scale:.4f}", spec.mesh()))
        col = p.createCollisionShape(p.GEOM_MESH, fileName=path, physicsClientId=client)
        vis = p.createVisualShape(p.GEOM_MESH, fileName=path, rgbaColor=(1, 1, 1, 1), physicsClientId=client)
        bid = p.createMultiBody(OBJECT_MASS_KG, col, vis, basePosition=(x, y, z_surface + 0.5),
                                baseOrientation=orn, physicsClientId=client)
        tex.apply(bid, -1, spec.texture())
    p.changeDynamics(bid, -1, lateralFriction=1.0, rollingFriction=0.001, spinningFriction=0.001,
                     physicsClientId=client)
    set_down(client, bid, z_surface)
    return bid


def set_down(client: int, body_id: int, z_surface: float, clearance: float = 0.001) -> None:
    """Move `body_id` vertically so that its AABB bottom rests on height `z_surface`."""
    lo, _ = _body_aabb(client, body_id)
    pos, orn = p.getBasePositionAndOrientation(body_id, physicsClientId=client)
    p.resetBasePositionAndOrientation(body_id, (pos[0], pos[1], pos[2] - lo[2] + z_surface + clearance), orn,
                                      physicsClientId=client)
    p.resetBaseVelocity(body_id, (0, 0, 0), (0, 0, 0), physicsClientId=client)


def scene_assets(scene: Scene) -> dict[str, Any]:
    """What a built scene is made of, for its episode record (the split it was held out for
    is checked on these): its layout id, its objects (instance, category, name), its
    receptacles (kind, phrasings) and its textures (cache keys, sorted)."""
    lay = scene.layout
    return {"layout": lay.scene_id, "split": lay.split,
            "objects": [{"instance": o.key, "category": OBJECTS_BY_KEY[o.key].category, "name": o.name}
                        for o in lay.objects],
            "receptacles": [{"kind": r.kind, "names": list(r.names)} for r in lay.receptacles],
            "textures": [asset_key("tex", k) for k in scene.texture_keys]}


def build_scene(layout: SceneLayout, client: int | None = None) -> Scene:
    """Build `layout` into PyBullet client `client` (a new DIRECT client when None)."""
    if client is None:
        client = p.connect(p.DIRECT)
        p.setGravity(0, 0, -9.81, physicsClientId=client)
    return Scene(client, layout)


def make_scene(split: str, seed: int, client: int | None = None, variety: Variety = DEFAULT_VARIETY) -> Scene:
    """Scene `seed` of `split`, built (deterministic: same inputs, same layout and body ids in
    a fresh client)."""
    return build_scene(generate_layout(split, seed, variety), client)
