"""Seeded procedural homes for the Fetch simulator, and the episode each one poses.

A scene is 2–4 rooms on a grid of cells (each 3.6–5.2 m a side) with wall boxes and doorway
gaps of 1.0–1.3 m, furnished with receptacles built from primitive shapes (20 kinds: table,
counter, shelf, sofa, bed, …, each with a top surface and a descriptive name such as "white
2-seater sofa") and graspable objects (37 kinds: pybullet_data assets and coloured primitives,
each with a descriptive name such as "yellow toy duck").

Splits (as in the paper, test objects never appear in training scenes):

* **objects**: a fixed partition of the catalogue, :data:`OBJECT_CATALOGUE` entries carry
  ``split="train"`` (27 kinds) or ``split="test"`` (10 kinds); a scene of split S only uses
  objects of split S;
* **scenes**: ``make_scene(split, seed)`` draws everything from
  ``numpy.random.default_rng(SeedSequence([SPLIT_SALT[split], seed]))``, so the seed spaces of
  the splits are disjoint streams; the scene id is ``f"{split}-{seed:06d}"``.

Generation is two-stage: :func:`generate_layout` is pure (no PyBullet, deterministic data that
compares equal for equal inputs), :func:`build_scene` puts a layout into a PyBullet client and
returns a :class:`Scene` that knows every body's id, name, kind, pose, AABB and the
receptacle surfaces. The episode: the target object lies on a source receptacle; the task is
to move it to a different goal receptacle — ``Move {object} from the {source} to the {goal}.``

Modules: `designs` (receptacle designs, room types), `catalogue` (object kinds and their
splits), `layout` (the pure, seeded layout), `build` (a layout built in PyBullet), `variety` (the
knobs on kinds and counts; defaults as the generator always drew).
"""

from .build import (
    BodyInfo,
    EpisodeSpec,
    Scene,
    Surface,
    build_object,
    build_receptacle,
    build_scene,
    make_scene,
    set_down,
)
from .catalogue import OBJECT_CATALOGUE, OBJECTS_BY_KEY, SPLITS, ObjectSpec, check_split, objects_of_split
from .designs import RECEPTACLE_DESIGNS, RECEPTACLE_KINDS, ROOM_TYPES, Design, Part, Rgba
from .layout import (
    DOOR_WIDTH_RANGE,
    FLOOR,
    SPLIT_SALT,
    DoorLayout,
    EpisodeLayout,
    ObjectLayout,
    ReceptacleLayout,
    RoomLayout,
    SceneLayout,
    WallLayout,
    generate_layout,
    scene_rng,
)
from .variety import DEFAULT_VARIETY, Variety, VarietyError

__all__ = [
    "BodyInfo", "DEFAULT_VARIETY", "DOOR_WIDTH_RANGE", "Design", "DoorLayout", "EpisodeLayout", "EpisodeSpec", "FLOOR",
    "OBJECTS_BY_KEY", "OBJECT_CATALOGUE", "ObjectLayout", "ObjectSpec", "Part", "RECEPTACLE_DESIGNS",
    "RECEPTACLE_KINDS", "ROOM_TYPES", "ReceptacleLayout", "Rgba", "RoomLayout", "SPLITS", "SPLIT_SALT",
    "Scene", "SceneLayout", "Surface", "WallLayout", "build_object", "build_receptacle", "build_scene",
    "check_split", "generate_layout",
    "make_scene", "objects_of_split", "scene_rng", "set_down", "Variety", "VarietyError",
]
