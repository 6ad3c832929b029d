"""Names that need the picture: objects named by what tells them apart, receptacles by where
they stand.

An object's name is its category noun with some of its attributes — size, colour, pattern,
material, in that order ("small striped ceramic mug") — chosen per scene: the attributes are
tried in a drawn order, colour last, until no other object of the scene fits the name; colour
is said up front only sometimes (:data:`COLOUR_UP_FRONT`), and for the task's object only where
another object of its colour stands beside it. So a name picks out one object of its scene,
and a colour word is neither always there nor enough: every scene also holds an object of the
target's colour and one of its category, beside it where they fit.

A receptacle has several phrasings, as the paper's rewritten labels do ("the low oak coffee
table by the door"): its design's name with a height word where it is unusually low or tall,
and a place — its room, a doorway it stands by, the wall it stands against, a corner, the
middle of the room, or the furniture next to it. Only phrasings no other receptacle of the
scene shares are kept; the first is the receptacle's name, an episode's task uses a drawn one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .catalogue import ObjectSpec

if TYPE_CHECKING:   # layout imports this module: its types are for the checker only
    from .layout import DoorLayout, ReceptacleLayout, RoomLayout

COLOUR_UP_FRONT = 0.25
"""The chance that an object's name says its colour before anything else is tried."""
NEAR_DOOR_M = 1.2
NEXT_TO_M = 1.3
_ATTRIBUTES = ("size", "colour", "pattern", "material")


def _attrs(o: ObjectSpec) -> dict[str, str]:
    # a plain or middle-sized object can be told apart by that too ("the plain mug")
    return {"size": o.size_word or "medium-sized", "colour": o.colour, "pattern": o.pattern_word or "plain",
            "material": o.material}


def _text(o: ObjectSpec, said: set[str]) -> str:
    a = _attrs(o)
    words = [a[k] for k in _ATTRIBUTES if k in said and a[k]]
    return " ".join([*words, o.noun])


def _fits(other: ObjectSpec, o: ObjectSpec, said: set[str]) -> bool:
    """Whether `other` could be the object named by `o`'s attributes `said`."""
    if other.noun != o.noun:
        return False
    a, b = _attrs(o), _attrs(other)
    return all(a[k] == b[k] for k in said if a[k])


def object_name(o: ObjectSpec, others: Sequence[ObjectSpec], rng: np.random.Generator,
                colour_up_front: bool = True) -> str | None:
    """The name of `o` among `others` (the scene's other objects), or None when no name
    made of its attributes tells it apart. `colour_up_front` False: its colour is said only
    where nothing else tells it apart."""
    a = _attrs(o)
    said: set[str] = set()
    draw = rng.random()
    if a["colour"] and colour_up_front and draw < COLOUR_UP_FRONT:
        said.add("colour")
    order = [k for k in ("size", "pattern", "material") if a[k]]
    order = [order[i] for i in rng.permutation(len(order))] + (["colour"] if "colour" not in said else [])
    for key in [None, *order]:
        if key is not None:
            said.add(key)
        if not any(_fits(x, o, said) for x in others):
            return _text(o, said)
    return None


def _near_walls(footprint: tuple[float, float, float, float], bounds: tuple[float, float, float, float],
                margin: float = 0.25) -> list[str]:
    x0, y0, x1, y1 = footprint
    bx0, by0, bx1, by1 = bounds
    sides = []
    if x0 - bx0 < margin:
        sides.append("west")
    if bx1 - x1 < margin:
        sides.append("east")
    if y0 - by0 < margin:
        sides.append("south")
    if by1 - y1 < margin:
        sides.append("north")
    return sides


_TALL = {"table": 0.77, "desk": 0.75, "coffee_table": 0.44, "shelf": 1.0, "bookcase": 1.25, "dresser": 0.95,
         "cabinet": 0.9, "stool": 0.72, "side_table": 0.63, "nightstand": 0.58, "tv_stand": 0.53,
         "sideboard": 0.84}
_LOW = {"table": 0.74, "desk": 0.0, "coffee_table": 0.41, "shelf": 0.9, "bookcase": 1.15, "dresser": 0.85,
        "cabinet": 0.83, "stool": 0.65, "side_table": 0.57, "nightstand": 0.54, "tv_stand": 0.47,
        "sideboard": 0.79}


def _height_word(kind: str, height: float) -> str:
    if kind in _TALL and height >= _TALL[kind]:
        return "tall"
    if kind in _LOW and height <= _LOW[kind]:
        return "low"
    return ""


def receptacle_phrasings(receptacles: Sequence[ReceptacleLayout], rooms: Sequence[RoomLayout],
                         doors: Sequence[DoorLayout]) -> list[tuple[str, ...]]:
    """The phrasings of each receptacle (`layout.ReceptacleLayout`) of a scene, none shared
    with another receptacle; each tuple is non-empty (the room phrasing with the design's
    name is made unique by a number as a last resort)."""
    bounds = {r.name: r.bounds for r in rooms}
    cands = [_candidate_names(r, _places(i, receptacles, bounds[r.room], doors))
             for i, r in enumerate(receptacles)]
    return _unshared(cands)


def _places(i: int, receptacles: Sequence[ReceptacleLayout], room_bounds: tuple[float, float, float, float],
            doors: Sequence[DoorLayout]) -> list[str]:
    """Where receptacle `i` stands, in words: its room, by a door, its wall (corner, middle),
    next to another kind of furniture."""
    r = receptacles[i]
    places = [f"in the {r.room}"]
    if _by_a_door(r.footprint, doors):
        places.append("by the door")
    places.append(_wall_place(_near_walls(r.footprint, room_bounds), r.room))
    neighbour = _next_to(i, receptacles)
    if neighbour:
        places.append(f"next to the {neighbour}")
    return places


def _by_a_door(footprint: tuple[float, float, float, float], doors: Sequence[DoorLayout]) -> bool:
    fx0, fy0, fx1, fy1 = footprint
    cx, cy = (fx0 + fx1) / 2, (fy0 + fy1) / 2
    return any(math.hypot(d.center[0] - cx, d.center[1] - cy) < NEAR_DOOR_M + max(fx1 - fx0, fy1 - fy0) / 2
               for d in doors)


def _wall_place(walls: list[str], room: str) -> str:
    if len(walls) >= 2:
        return "in the corner"
    if len(walls) == 1:
        return f"against the {walls[0]} wall"
    return f"in the middle of the {room}"


def _next_to(i: int, receptacles: Sequence[ReceptacleLayout]) -> str:
    """The noun of the furniture nearest to receptacle `i` in its room, within `NEXT_TO_M`,
    when it is another kind; "" otherwise."""
    r = receptacles[i]
    near = sorted((_gap(r.footprint, q.footprint), j) for j, q in enumerate(receptacles)
                  if j != i and q.room == r.room)
    if near and near[0][0] < NEXT_TO_M:
        other = receptacles[near[0][1]].design.noun
        if other != r.design.noun:
            return other
    return ""


def _candidate_names(r: ReceptacleLayout, places: list[str]) -> list[str]:
    """Receptacle `r`'s phrasings before the shared ones are dropped: its design's name with
    each place (and its height word, if any), then the bare name."""
    base = r.design.name
    tall = _height_word(r.kind, r.design.height)
    names = [f"{base} {p}" for p in places]
    if tall:
        names.insert(1, f"{tall} {base} {places[0]}")
        names.append(f"{tall} {base}")
    names.append(base)
    return names


def _unshared(cands: list[list[str]]) -> list[tuple[str, ...]]:
    """Each receptacle's phrasings that no other one has; the first, numbered, where none is left."""
    counts: dict[str, int] = {}
    for names in cands:
        for n in set(names):
            counts[n] = counts.get(n, 0) + 1
    out = []
    for i, names in enumerate(cands):
        kept = tuple(n for n in names if counts[n] == 1)
        out.append(kept or (f"{names[0]} number {i + 1}",))
    return out


def _gap(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> float:
    dx = max(b[0] - a[2], a[0] - b[2], 0.0)
    dy = max(b[1] - a[3], a[1] - b[3], 0.0)
    return math.hypot(dx, dy)
