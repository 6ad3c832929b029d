"""The pure, seeded layout of a scene: rooms, walls and doorways, receptacles, objects, the
episode and the robot's start.

A scene is 2–4 rooms on a grid of cells (each 3.6–5.2 m a side) with wall boxes and doorway
gaps of 1.0–1.3 m, furnished with receptacles (see `designs`) kept clear of the doorways and of
each other, with objects of the scene's split (see `catalogue`) on their tops and on open floor.
The episode: the target object lies on a source receptacle; the task is to move it to a
different goal receptacle — ``Move {object} from the {source} to the {goal}.``

:func:`generate_layout` uses no PyBullet: deterministic data that compares equal for equal
inputs, drawn from ``numpy.random.default_rng(SeedSequence([SPLIT_SALT[split], seed]))``
(:func:`scene_rng`), so the seed spaces of the splits are disjoint streams; the scene id is
``f"{split}-{seed:06d}"``. Every receptacle and room is reachable by the robot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import cv2
import numpy as np

from owmm_logs.agent.prompt import task_instruction

from ..occupancy import OccupancyGrid
from .catalogue import SPLITS, ObjectSpec, check_split
from .designs import (
    FLOOR_FINISHES,
    RECEPTACLE_DESIGNS,
    ROOM_TYPES,
    WALL_FINISHES,
    Design,
    Finish,
    draw,
)
from .naming import object_name, receptacle_phrasings
from .variety import DEFAULT_VARIETY, Variety

SPLIT_SALT = {"train": 0x0A11CE, "test": 0x7E57ED}

WALL_THICKNESS = 0.1
WALL_HEIGHT = 2.4
DOOR_WIDTH_RANGE = (1.0, 1.3)
CELL_SIZE_RANGE = (3.6, 5.2)
ROBOT_RADIUS = 0.3
#: Free space kept between receptacles so the base can pass and approach.
RECEPTACLE_GAP = 0.8
#: Depth of the strip along a receptacle's front edge where objects are placed (arm reach).
FRONT_STRIP = 0.38


FLOOR = -1
"""`ObjectLayout.receptacle` of an object lying on the floor."""
FLOOR_DISTRACTOR_CLEARANCE_M = 0.9          # open floor only: no passage narrows
LOOKALIKE_NEAR_M = 0.35                     # look-alikes stand this close to the target, where they fit

_HALF_PI = math.pi / 2


@dataclass(frozen=True)
class RoomLayout:
    name: str                                   # e.g. "kitchen"
    bounds: tuple[float, float, float, float]   # x0, y0, x1, y1 (wall centre lines)
    floor: Finish
    floor_seed: int                             # the floor texture's seed


@dataclass(frozen=True)
class WallLayout:
    center: tuple[float, float, float]
    half: tuple[float, float, float]

    @property
    def aabb(self) -> tuple[float, float, float, float, float, float]:
        (x, y, z), (hx, hy, hz) = self.center, self.half
        return (x - hx, y - hy, z - hz, x + hx, y + hy, z + hz)


@dataclass(frozen=True)
class DoorLayout:
    center: tuple[float, float]
    along: str                                  # "x": the wall runs along x, "y": along y
    width: float


@dataclass(frozen=True)
class ReceptacleLayout:
    design: Design
    name: str
    room: str
    x: float
    y: float
    yaw: float                                  # a multiple of π/2
    texture_seed: int = 0                       # its parts' textures
    names: tuple[str, ...] = ()                 # its phrasings (`naming`); `name` is the first

    @property
    def kind(self) -> str:
        return self.design.kind

    def _rot(self) -> tuple[float, float]:
        return (round(math.cos(self.yaw)), round(math.sin(self.yaw)))

    def to_world(self, lx: float, ly: float) -> tuple[float, float]:
        c, s = self._rot()
        return (self.x + c * lx - s * ly, self.y + s * lx + c * ly)

    def _half_world(self, hx: float, hy: float) -> tuple[float, float]:
        c, _ = self._rot()
        return (hx, hy) if abs(c) == 1 else (hy, hx)

    @property
    def footprint(self) -> tuple[float, float, float, float]:
        hx, hy = self._half_world(*self.design.half)
        return (self.x - hx, self.y - hy, self.x + hx, self.y + hy)

    @property
    def aabb(self) -> tuple[float, float, float, float, float, float]:
        x0, y0, x1, y1 = self.footprint
        return (x0, y0, 0.0, x1, y1, self.design.height)

    @property
    def surface_rect(self) -> tuple[float, float, float, float, float]:
        """World (xmin, ymin, xmax, ymax, z) of the top surface."""
        cx, cy, hx, hy, z = self.design.surface
        wx, wy = self.to_world(cx, cy)
        hxw, hyw = self._half_world(hx, hy)
        return (wx - hxw, wy - hyw, wx + hxw, wy + hyw, z)


@dataclass(frozen=True)
class ObjectLayout:
    key: str
    name: str
    receptacle: int                             # index into SceneLayout.receptacles; FLOOR: on the floor
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Lighting:
    """The scene's light, as PyBullet's renderers take it: a direction towards the light,
    its colour and the ambient / diffuse / specular coefficients."""
    direction: tuple[float, float, float]
    colour: tuple[float, float, float]
    ambient: float
    diffuse: float
    specular: float


@dataclass(frozen=True)
class EpisodeLayout:
    target: int                                 # index into SceneLayout.objects
    source: int                                 # index into SceneLayout.receptacles
    goal: int
    instruction: str
    source_phrase: str = ""                     # the source's and goal's phrasings in the task
    goal_phrase: str = ""


@dataclass(frozen=True)
class SceneLayout:
    scene_id: str
    split: str
    seed: int
    rooms: tuple[RoomLayout, ...]
    walls: tuple[WallLayout, ...]
    doors: tuple[DoorLayout, ...]
    receptacles: tuple[ReceptacleLayout, ...]
    objects: tuple[ObjectLayout, ...]
    episode: EpisodeLayout
    robot_start: tuple[float, float, float]
    wall: Finish
    wall_seed: int
    ceiling_seed: int
    lighting: Lighting

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (for episode metadata and determinism checks)."""
        return _jsonable(asdict(self))

    def occupancy(self, resolution: float = 0.05) -> OccupancyGrid:
        """The occupancy grid of the furnished layout (without the small objects)."""
        return OccupancyGrid.from_boxes([r.aabb for r in self.receptacles], [r.bounds for r in self.rooms],
                                        resolution, wall_boxes=[w.aabb for w in self.walls])


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(round(float(v), 6))
    if isinstance(v, np.integer):
        return int(v)
    return v


def scene_rng(split: str, seed: int) -> np.random.Generator:
    """The generator of scene `seed` of `split` (disjoint streams per split)."""
    check_split(split)
    return np.random.default_rng(np.random.SeedSequence([SPLIT_SALT[split], int(seed)]))


def _grid_cells(rng, n: int) -> list[tuple[int, int]]:
    cells = [(0, 0)]
    while len(cells) < n:
        frontier = sorted({(r + dr, c + dc) for r, c in cells for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
                           if 0 <= r + dr < 2 and 0 <= c + dc < 3} - set(cells))
        cells.append(frontier[int(rng.integers(len(frontier)))])
    return sorted(cells)


def _walls_and_doors(rng, cells, xs, ys):
    t, h = WALL_THICKNESS, WALL_HEIGHT
    cellset = set(cells)
    # shared edges: a spanning tree gets doors, others a door with probability 0.35
    shared = sorted({tuple(sorted([a, b])) for a in cells for b in cells
                     if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1})
    order = list(rng.permutation(len(shared)))
    parent = {c: c for c in cells}

    def find(c):
        while parent[c] != c:
            parent[c] = parent[parent[c]]
            c = parent[c]
        return c
    door_edges = set()
    for i in order:
        a, b = shared[i]
        if find(a) != find(b):
            parent[find(a)] = find(b)
            door_edges.add((a, b))
        elif rng.random() < 0.35:
            door_edges.add((a, b))
    walls: list[WallLayout] = []
    doors: list[DoorLayout] = []

    def segment(along: str, fixed: float, lo: float, hi: float):
        if hi - lo <= 1e-6:
            return
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        if along == "x":
            walls.append(WallLayout((mid, fixed, h / 2), (half, t / 2, h / 2)))
        else:
            walls.append(WallLayout((fixed, mid, h / 2), (t / 2, half, h / 2)))

    def edge(along, fixed, lo, hi, door: bool):
        lo_e, hi_e = lo - t / 2, hi + t / 2
        if not door:
            segment(along, fixed, lo_e, hi_e)
            return
        w = draw(rng, *DOOR_WIDTH_RANGE)
        centre = draw(rng, lo + 0.45 + w / 2, hi - 0.45 - w / 2)
        segment(along, fixed, lo_e, centre - w / 2)
        segment(along, fixed, centre + w / 2, hi_e)
        doors.append(DoorLayout((centre, fixed) if along == "x" else (fixed, centre), along, w))

    for (r, c) in cells:
        x0, x1, y0, y1 = xs[c], xs[c + 1], ys[r], ys[r + 1]
        # bottom (y0) and left (x0) edges: shared with lower neighbours or outer
        for (nb, along, fixed, lo, hi) in (((r - 1, c), "x", y0, x0, x1), ((r, c - 1), "y", x0, y0, y1)):
            if nb in cellset:
                edge(along, fixed, lo, hi, tuple(sorted([nb, (r, c)])) in door_edges)
            else:
                edge(along, fixed, lo, hi, False)
        # top and right edges: only outer ones (shared ones are the neighbour's bottom/left)
        for (nb, along, fixed, lo, hi) in (((r + 1, c), "x", y1, x0, x1), ((r, c + 1), "y", x1, y0, y1)):
            if nb not in cellset:
                edge(along, fixed, lo, hi, False)
    return tuple(walls), tuple(doors)


def _rect_gap(a, b) -> float:
    """Euclidean gap between two axis-aligned rectangles (x0, y0, x1, y1); 0 if they overlap."""
    dx = max(b[0] - a[2], a[0] - b[2], 0.0)
    dy = max(b[1] - a[3], a[1] - b[3], 0.0)
    return math.hypot(dx, dy)


_Rect = tuple[float, float, float, float]      # x0, y0, x1, y1


def _door_keepouts(doors: Sequence[DoorLayout]) -> list[_Rect]:
    """The rectangle in front of and behind each doorway that furniture must leave free."""
    keepout = []
    for d in doors:
        cx, cy = d.center
        a, b = d.width / 2 + 0.25, 1.1
        keepout.append((cx - a, cy - b, cx + a, cy + b) if d.along == "x" else (cx - b, cy - a, cx + b, cy + a))
    return keepout


def _interior(room: RoomLayout) -> _Rect:
    """The room's floor inside its walls."""
    x0, y0, x1, y1 = room.bounds
    t = WALL_THICKNESS / 2
    return x0 + t, y0 + t, x1 - t, y1 - t


def _room_kinds(rng: np.random.Generator, room: RoomLayout, variety: Variety) -> list[str]:
    """The receptacle kinds to furnish `room` with, in the order they are placed."""
    allowed = variety.receptacle_kind_set()
    kinds = [k for k in ROOM_TYPES[room.name] if allowed is None or k in allowed]
    lo, hi = variety.furniture_per_room
    return [kinds[i] for i in rng.permutation(len(kinds))[: int(rng.integers(lo, hi + 1))]]


def _named_design(rng: np.random.Generator, kind: str, room: RoomLayout,
                  names_taken: set[str]) -> tuple[Design, str] | None:
    """A design of `kind` with a name no receptacle has yet, or None when none is free."""
    # Redrawn up to 4 times, then qualified with the room's name.
    design = RECEPTACLE_DESIGNS[kind](rng)
    if design.name not in names_taken:
        return design, design.name
    for _ in range(4):
        design = RECEPTACLE_DESIGNS[kind](rng)
        if design.name not in names_taken:
            break
    name = design.name if design.name not in names_taken else f"{design.name} in the {room.name}"
    return None if name in names_taken else (design, name)


def _wall_spot(rng: np.random.Generator, design: Design, inner: _Rect) -> tuple[float, float, float] | None:
    """(x, y, yaw) backed against a random wall, or None when the design does not fit along it."""
    ix0, iy0, ix1, iy1 = inner
    hx, hy = design.half
    side = int(rng.integers(4))
    yaw = (0.0, math.pi, _HALF_PI, -_HALF_PI)[side]
    if side in (0, 1):   # against the x0 / x1 wall, spanning y
        lo, hi = iy0 + hy + 0.05, iy1 - hy - 0.05
        if hi < lo:
            return None
        y = draw(rng, lo, hi)
        x = ix0 + hx + 0.01 if side == 0 else ix1 - hx - 0.01
    else:                # against the y0 / y1 wall, spanning x
        lo, hi = ix0 + hy + 0.05, ix1 - hy - 0.05
        if hi < lo:
            return None
        x = draw(rng, lo, hi)
        y = iy0 + hx + 0.01 if side == 2 else iy1 - hx - 0.01
    return x, y, yaw


def _centre_spot(rng: np.random.Generator, design: Design, inner: _Rect) -> tuple[float, float, float] | None:
    """(x, y, yaw) free-standing, 0.9 m from the walls, or None when the room is too small."""
    ix0, iy0, ix1, iy1 = inner
    hx, hy = design.half
    yaw = (0.0, _HALF_PI)[int(rng.integers(2))]
    ex, ey = (hx, hy) if yaw == 0.0 else (hy, hx)
    lo_x, hi_x = ix0 + ex + 0.9, ix1 - ex - 0.9
    lo_y, hi_y = iy0 + ey + 0.9, iy1 - ey - 0.9
    if hi_x < lo_x or hi_y < lo_y:
        return None
    return draw(rng, lo_x, hi_x), draw(rng, lo_y, hi_y), yaw


def _spot(rng: np.random.Generator, design: Design, inner: _Rect) -> tuple[float, float, float] | None:
    """A candidate (x, y, yaw) by the design's placement rule ("any": a wall 60 % of the time)."""
    mode = design.placement
    if mode == "any":
        mode = "wall" if rng.random() < 0.6 else "centre"
    return _wall_spot(rng, design, inner) if mode == "wall" else _centre_spot(rng, design, inner)


def _fits(cand: ReceptacleLayout, placed: Sequence[ReceptacleLayout], keepout: Sequence[_Rect]) -> bool:
    """Whether `cand` keeps `RECEPTACLE_GAP` from every placed receptacle and the doorways free."""
    fp = cand.footprint
    if any(_rect_gap(fp, q.footprint) < RECEPTACLE_GAP for q in placed):
        return False
    return not any(_rect_gap(fp, k) <= 0.0 for k in keepout)


def _place_receptacles(rng: np.random.Generator, rooms: Sequence[RoomLayout], doors: Sequence[DoorLayout],
                       names_taken: set[str], split: str,
                       variety: Variety = DEFAULT_VARIETY) -> list[ReceptacleLayout]:
    """Furnish each room: per kind drawn, a uniquely named design at the first of 25 spots
    that fits (none: the kind is left out). Adds the names used to `names_taken`."""
    placed: list[ReceptacleLayout] = []
    keepout = _door_keepouts(doors)
    for room in rooms:
        inner = _interior(room)
        for kind in _room_kinds(rng, room, variety):
            named = _named_design(rng, kind, room, names_taken)
            if named is None:
                continue
            cand = _first_fit(rng, *named, room, inner, split, placed, keepout)
            if cand is not None:
                placed.append(cand)
                names_taken.add(cand.name)
    return placed


def _first_fit(rng: np.random.Generator, design: Design, name: str, room: RoomLayout, inner: _Rect, split: str,
               placed: Sequence[ReceptacleLayout], keepout: Sequence[_Rect]) -> ReceptacleLayout | None:
    """The first of up to 25 drawn placements of `design` that fits, or None."""
    for _attempt in range(25):
        spot = _spot(rng, design, inner)
        if spot is None:
            continue
        x, y, yaw = spot
        cand = ReceptacleLayout(design, name, room.name, x, y, float(yaw), texture_seed(rng, split))
        if _fits(cand, placed, keepout):
            return cand
    return None


def _approach_ok(grid: OccupancyGrid, free: np.ndarray, rec: ReceptacleLayout, reach: float = 0.8) -> np.ndarray:
    """Free cells (of mask `free`) whose centre lies within `reach` of the surface rectangle."""
    x0, y0, x1, y1, _ = rec.surface_rect
    rows, cols = np.nonzero(free)
    if rows.size == 0:
        return np.zeros(0, dtype=bool)
    xy = grid.cells_to_world(np.stack([rows, cols], 1))
    dx = np.maximum(np.maximum(x0 - xy[:, 0], xy[:, 0] - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - xy[:, 1], xy[:, 1] - y1), 0.0)
    return np.hypot(dx, dy) <= reach


def _place_objects_on(rng, rec: ReceptacleLayout, specs: Sequence[ObjectSpec], taken: list[tuple[float, float, float]],
                      near: tuple[float, float] | None = None):
    """Sample a position on `rec`'s top for each spec (within `LOOKALIKE_NEAR_M` of `near`
    when given); None where it does not fit."""
    cx, cy, hx, hy, _ = rec.design.surface
    out = []
    for spec in specs:
        r = spec.radius
        lx_hi = cx + hx - r
        lx_lo = max(cx - hx + r, cx + hx - FRONT_STRIP) if rec.design.placement != "centre" else cx - hx + r
        ly_lo, ly_hi = cy - hy + r, cy + hy - r
        pos = None
        if lx_hi >= lx_lo and ly_hi >= ly_lo:
            for _ in range(30):
                lx, ly = draw(rng, lx_lo, lx_hi), draw(rng, ly_lo, ly_hi)
                wx, wy = rec.to_world(lx, ly)
                if near is not None and math.hypot(wx - near[0], wy - near[1]) > LOOKALIKE_NEAR_M + r:
                    continue
                if all(math.hypot(wx - tx, wy - ty) >= r + tr + 0.04 for tx, ty, tr in taken):
                    pos = (wx, wy)
                    taken.append((wx, wy, r))
                    break
        out.append(pos)
    return out


def generate_layout(split: str, seed: int, variety: Variety = DEFAULT_VARIETY) -> SceneLayout:
    """The layout of scene `seed` of `split` (pure and deterministic); `variety` bounds
    its kinds and counts (the default draws exactly as it always did)."""
    rng = scene_rng(split, seed)
    for _attempt in range(50):
        layout = _try_layout(rng, split, int(seed), variety)
        if layout is not None:
            return layout
    raise RuntimeError(f"could not generate a scene for split={split!r} seed={seed}"
                       + ("" if variety.is_default else f" with variety {variety.to_json()}"))


def _try_layout(rng: np.random.Generator, split: str, seed: int,
                variety: Variety = DEFAULT_VARIETY) -> SceneLayout | None:
    """One attempt at the layout of scene `seed` (see the module doc); None when it fails a
    rule (too few reachable receptacles, an unreachable room, no place or name for an object)."""
    cells, xs, ys = _draw_cells(rng)
    rooms = _draw_rooms(rng, split, cells, xs, ys)
    walls, doors = _walls_and_doors(rng, cells, xs, ys)
    wall = WALL_FINISHES[int(rng.integers(len(WALL_FINISHES)))]
    wall_seed, ceiling_seed = texture_seed(rng, split), texture_seed(rng, split)
    lighting = _lighting(rng)
    recs = _place_receptacles(rng, rooms, doors, set(), split, variety)
    if len(recs) < 3:
        return None
    # navigability: the robot's free space (inflated) must be one component reaching every receptacle
    grid = OccupancyGrid.from_boxes([r.aabb for r in recs], [r.bounds for r in rooms], 0.05,
                                    wall_boxes=[w.aabb for w in walls])
    main = _main_free_component(grid)
    if main is None or not _reaches_every_room(grid, main, rooms):
        return None
    recs = [r for r in recs if _approach_ok(grid, main, r).any()]
    if len(recs) < 3:
        return None
    # the episode: target on a source receptacle, a different goal receptacle
    recs = [replace(r, name=n[0], names=n) for r, n in zip(recs, receptacle_phrasings(recs, rooms, doors))]
    specs = variety.objects(split)
    episode = _place_episode_objects(rng, recs, specs, variety)
    if episode is None:
        return None
    source, goal, placed = episode
    floor_taken = _place_floor_distractors(rng, grid, main, variety, specs, placed)
    objects = _name_objects(rng, placed)
    if objects is None:
        return None
    start = _robot_start(rng, grid, main, floor_taken)
    if start is None:
        return None
    phrase = [r.names[int(rng.integers(len(r.names)))] for r in (recs[source], recs[goal])]
    instruction = task_instruction(objects[0].name, phrase[0], phrase[1])
    return SceneLayout(
        scene_id=f"{split}-{seed:06d}", split=split, seed=seed, rooms=rooms, walls=walls, doors=doors,
        receptacles=tuple(recs), objects=tuple(objects),
        episode=EpisodeLayout(target=0, source=source, goal=goal, instruction=instruction,
                              source_phrase=phrase[0], goal_phrase=phrase[1]),
        robot_start=start, wall=wall, wall_seed=wall_seed, ceiling_seed=ceiling_seed, lighting=lighting)


def _draw_cells(rng: np.random.Generator) -> tuple[list[tuple[int, int]], list[float], list[float]]:
    """The rooms' grid cells (2–4 of a 2×3 grid) and the x and y edges of the grid's columns and rows."""
    n_rooms = int(rng.integers(2, 5))
    cells = _grid_cells(rng, n_rooms)
    n_cols = 1 + max(c for _, c in cells)
    n_rows = 1 + max(r for r, _ in cells)
    return cells, _cell_edges(rng, n_cols), _cell_edges(rng, n_rows)


def _cell_edges(rng: np.random.Generator, n: int) -> list[float]:
    """The n + 1 edges, from 0, of `n` cells of random sizes in `CELL_SIZE_RANGE`."""
    edges = [0.0]
    for _ in range(n):
        edges.append(round(edges[-1] + draw(rng, *CELL_SIZE_RANGE), 3))
    return edges


def _draw_rooms(rng: np.random.Generator, split: str, cells: Sequence[tuple[int, int]], xs: Sequence[float],
                ys: Sequence[float]) -> tuple[RoomLayout, ...]:
    """A room of a distinct type per cell, with its floor finish and texture seed."""
    types = list(ROOM_TYPES)
    room_types = [types[i] for i in rng.permutation(len(types))[:len(cells)]]
    return tuple(RoomLayout(rt, (xs[c], ys[r], xs[c + 1], ys[r + 1]),
                            FLOOR_FINISHES[rt][int(rng.integers(len(FLOOR_FINISHES[rt])))], texture_seed(rng, split))
                 for rt, (r, c) in zip(room_types, cells))


def _main_free_component(grid: OccupancyGrid) -> np.ndarray | None:
    """The largest connected component of the robot's inflated free space, or None without any."""
    free = grid.inflated_free(ROBOT_RADIUS + 0.02)
    n_lab, labels = _components(free)
    if n_lab <= 1:
        return None
    sizes = np.bincount(labels[free])
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def _reaches_every_room(grid: OccupancyGrid, main: np.ndarray, rooms: Sequence[RoomLayout]) -> bool:
    """Whether the free-space component `main` enters every room."""
    for room in rooms:
        x0, y0, x1, y1 = room.bounds
        if not main[grid._slices(x0, y0, x1, y1, inclusive=False)].any():
            return False
    return True


_Placed = tuple[ObjectSpec, int, float, float]   # spec, receptacle index (FLOOR: on the floor), x, y


def _place_episode_objects(rng: np.random.Generator, recs: Sequence[ReceptacleLayout], specs: Sequence[ObjectSpec],
                           variety: Variety) -> tuple[int, int, list[_Placed]] | None:
    """(source, goal, objects on receptacles, target first), or None when the target does not fit."""
    order = [int(i) for i in rng.permutation(len(recs))]
    source, goal = order[0], order[1]
    target_spec = specs[int(rng.integers(len(specs)))]
    taken: dict[int, list[tuple[float, float, float]]] = {i: [] for i in range(len(recs))}
    (tpos,) = _place_objects_on(rng, recs[source], [target_spec], taken[source])
    if tpos is None:
        return None
    placed: list[_Placed] = [(target_spec, source, tpos[0], tpos[1])]
    # the distractors: first look-alikes beside the target, one of its category and one of
    # its colour (a name, not a colour or a shape, tells the target apart), then any
    others = [s for s in specs if s.key != target_spec.key]
    n_distract = int(rng.integers(variety.distractors[0], variety.distractors[1] + 1))
    _place_lookalikes(rng, recs, taken, placed, _lookalikes(rng, target_spec, others)[:n_distract])
    used = {sp.key for sp, *_ in placed}
    rest = [s for s in others if s.key not in used]
    _place_distractors(rng, recs, taken, placed, rest, max(0, n_distract - (len(placed) - 1)))
    return source, goal, placed


def _place_lookalikes(rng: np.random.Generator, recs: Sequence[ReceptacleLayout],
                      taken: dict[int, list[tuple[float, float, float]]], placed: list[_Placed],
                      lookalikes: Sequence[ObjectSpec]) -> None:
    """Place each look-alike beside the target, else on the source, else on any receptacle."""
    source, tpos = placed[0][1], (placed[0][2], placed[0][3])
    for alike in lookalikes:
        for ri, near in ((source, tpos), (source, None), *[(int(i), None) for i in rng.permutation(len(recs))]):
            (pos,) = _place_objects_on(rng, recs[ri], [alike], taken[ri], near)
            if pos is not None:
                placed.append((alike, ri, pos[0], pos[1]))
                break


def _place_distractors(rng: np.random.Generator, recs: Sequence[ReceptacleLayout],
                       taken: dict[int, list[tuple[float, float, float]]], placed: list[_Placed],
                       rest: Sequence[ObjectSpec], n: int) -> None:
    """Up to `n` of `rest`, in random order, each on a random receptacle where it fits."""
    for i in rng.permutation(len(rest))[:n]:
        spec = rest[int(i)]
        ri = int(rng.integers(len(recs)))
        (pos,) = _place_objects_on(rng, recs[ri], [spec], taken[ri])
        if pos is not None:
            placed.append((spec, ri, pos[0], pos[1]))


def _place_floor_distractors(rng: np.random.Generator, grid: OccupancyGrid, main: np.ndarray, variety: Variety,
                             specs: Sequence[ObjectSpec], placed: list[_Placed]) -> list[tuple[float, float, float]]:
    """Add objects on wide-open floor, 1 m apart, to `placed`; returns their (x, y, radius)."""
    # Distractors on the way: objects lying on open floor, where the robot drives by them
    # (only where the floor is wide open, so that no passage closes).
    clear = grid.clearance()
    open_rows, open_cols = np.nonzero(main & (clear >= FLOOR_DISTRACTOR_CLEARANCE_M))
    floor_taken: list[tuple[float, float, float]] = []
    if not open_rows.size:
        return floor_taken
    lo, hi = variety.floor_distractors
    used = {sp.key for sp, *_ in placed}
    rest = [s for s in specs if s.key not in used]      # (the target is among `used`)
    for i in rng.permutation(len(rest))[:int(rng.integers(lo, hi + 1))]:
        spec = rest[int(i)]
        k = int(rng.integers(open_rows.size))
        fx, fy = (float(v) for v in grid.cell_to_world(open_rows[k], open_cols[k]))
        if all(math.hypot(fx - tx, fy - ty) >= 1.0 for tx, ty, _ in floor_taken):
            floor_taken.append((fx, fy, spec.radius))
            placed.append((spec, FLOOR, round(fx, 3), round(fy, 3)))
    return floor_taken


def _target_has_lookalike_beside(placed: Sequence[_Placed]) -> bool:
    """Whether an object of the target's colour stands beside it on its source."""
    # Then every name puts the colour up front.
    target, source, tx, ty = placed[0]
    return any(sp.colour == target.colour and ri == source
               and math.hypot(x - tx, y - ty) <= LOOKALIKE_NEAR_M + sp.radius for sp, ri, x, y in placed[1:])


def _name_objects(rng: np.random.Generator, placed: Sequence[_Placed]) -> list[ObjectLayout] | None:
    """The objects with names telling them apart, or None when the target has none or names clash."""
    # An object (not the target) without such a name is left out.
    objects = []
    present = [sp for sp, *_ in placed]
    beside = _target_has_lookalike_beside(placed)
    for j, (spec, ri, x, y) in enumerate(placed):
        name = object_name(spec, present[:j] + present[j + 1:], rng, colour_up_front=j > 0 or beside)
        if name is None:
            if j == 0:
                return None
            continue
        objects.append(ObjectLayout(spec.key, name, ri, x, y, draw(rng, -math.pi, math.pi)))
    if len({o.name for o in objects}) != len(objects):
        return None
    return objects


def _robot_start(rng: np.random.Generator, grid: OccupancyGrid, main: np.ndarray,
                 floor_taken: Sequence[tuple[float, float, float]]) -> tuple[float, float, float] | None:
    """The robot's start (x, y, yaw) on a free cell clear of the floor objects, or None."""
    rows, cols = np.nonzero(main & grid.inflated_free(ROBOT_RADIUS + 0.1))
    if floor_taken and rows.size:
        xy = grid.cells_to_world(np.stack([rows, cols], 1))
        keep = np.all([np.hypot(xy[:, 0] - fx, xy[:, 1] - fy) >= ROBOT_RADIUS + 0.3 for fx, fy, _ in floor_taken],
                      axis=0)
        rows, cols = rows[keep], cols[keep]
    if rows.size == 0:
        return None
    k = int(rng.integers(rows.size))
    sx, sy = grid.cell_to_world(rows[k], cols[k])
    return (round(float(sx), 3), round(float(sy), 3), draw(rng, -math.pi, math.pi))


def texture_seed(rng: np.random.Generator, split: str) -> int:
    """A texture seed of `split`: train seeds are even, test seeds odd, so no scene texture of
    one split is ever drawn in the other."""
    return 2 * int(rng.integers(1, 2 ** 30)) + SPLITS.index(split)


def _lighting(rng: np.random.Generator) -> Lighting:
    az, el = draw(rng, -math.pi, math.pi), draw(rng, 0.6, 1.35)
    warm = draw(rng, -1.0, 1.0)    # < 0 cool daylight, > 0 warm lamp light
    col = (1.0, round(1.0 - 0.06 * max(warm, 0.0) + 0.02 * min(warm, 0.0), 3),
           round(1.0 - 0.16 * max(warm, 0.0) - 0.0 * min(warm, 0.0), 3))
    return Lighting((round(math.cos(el) * math.cos(az), 3), round(math.cos(el) * math.sin(az), 3),
                     round(math.sin(el), 3)), col, draw(rng, 0.55, 0.75), draw(rng, 0.35, 0.55),
                    draw(rng, 0.02, 0.08))


def _lookalikes(rng: np.random.Generator, target: ObjectSpec, others: Sequence[ObjectSpec]) -> list[ObjectSpec]:
    """One object of the target's category (of its colour too, where the split has one) and
    one of its colour of another category, where the split has them."""
    out = []
    same_cat = [o for o in others if o.category == target.category]
    same_cat = [o for o in same_cat if o.colour == target.colour] or same_cat    # its colour, where one is
    if same_cat:
        out.append(same_cat[int(rng.integers(len(same_cat)))])
    same_col = [o for o in others if o.colour == target.colour and o.category != target.category]
    if same_col:
        out.append(same_col[int(rng.integers(len(same_col)))])
    return out


def _components(mask: np.ndarray) -> tuple[int, np.ndarray]:
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    return int(n), labels
