"""Seeded procedural homes for the Fetch simulator, and the episode each one poses.

A scene is 2–4 rooms on a grid of cells (each 3.6–5.2 m a side) with textured floors, walls and
ceilings, doorway gaps of 1.0–1.3 m and a light of its own (direction, colour, intensity),
furnished with receptacles (20 kinds: table, counter, shelf, sofa, bed, …, built from parts of
wood, stone, fabric, leather, metal or paint, each with a top surface and several descriptive
phrasings such as "low oak coffee table by the door") and graspable objects: instances of
38 categories (procedural meshes — mug, bowl, shoe, plush toy, … — and pybullet_data's
textured models), each of one size, material, colour and pattern. Every scene holds, beside
the target, an object of its category and one of its colour; names say what tells an object
apart (`naming`), its colour only sometimes.

Textures are procedural (`textures`: wood grain, tiles, carpet, plaster, fabric, metal, …) and
meshes carry UVs in metres (`meshes`), so a texture keeps its real scale; both are generated
at a scene's build and cached on disk by their spec (`asset_cache`).

Splits (as in the paper's unseen split, test holds out instances, textures and layouts):

* **objects**: of each category's instances the first three are ``train``, the other two
  ``test`` (`catalogue`); a scene of split S only uses instances of split S;
* **textures**: a scene texture's seed is even in train and odd in test; an object's texture
  belongs to its instance;
* **scenes**: ``make_scene(split, seed)`` draws everything from
  ``numpy.random.default_rng(SeedSequence([SPLIT_SALT[split], seed]))``, so the seed spaces of
  the splits are disjoint streams; the scene id is ``f"{split}-{seed:06d}"``.

Each episode record lists what its scene is made of (`scene_assets`), so an export can count
the variety per split and check the hold-out (stats.json ``scene_variety``).

Generation is two-stage: :func:`generate_layout` is pure (no PyBullet, deterministic data that
compares equal for equal inputs), :func:`build_scene` puts a layout into a PyBullet client and
returns a :class:`Scene` that knows every body's id, name, kind, pose, AABB and the
receptacle surfaces. The episode: the target object lies on a source receptacle; the task is
to move it to a different goal receptacle — ``Move {object} from the {source} to the {goal}.``

Modules: `designs` (receptacle designs, finishes, room types), `catalogue` (object categories,
instances and their splits), `naming` (object names and receptacle phrasings), `textures` and
`meshes` (procedural assets), `asset_cache` (their files), `layout` (the pure, seeded layout),
`build` (a layout built in PyBullet), `variety` (the knobs on kinds and counts).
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
    scene_assets,
    set_down,
)
from .catalogue import (
    CATEGORIES,
    OBJECT_CATALOGUE,
    OBJECTS_BY_KEY,
    SPLITS,
    Category,
    ObjectSpec,
    check_split,
    objects_of_split,
)
from .designs import (
    RECEPTACLE_DESIGNS,
    RECEPTACLE_KINDS,
    ROOM_TYPES,
    Design,
    Part,
    Rgba,
)
from .layout import (
    DOOR_WIDTH_RANGE,
    FLOOR,
    SPLIT_SALT,
    DoorLayout,
    EpisodeLayout,
    Lighting,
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
    "BodyInfo", "CATEGORIES", "Category", "Lighting", "DEFAULT_VARIETY", "DOOR_WIDTH_RANGE", "Design", "DoorLayout", "EpisodeLayout", "EpisodeSpec", "FLOOR",
    "OBJECTS_BY_KEY", "OBJECT_CATALOGUE", "ObjectLayout", "ObjectSpec", "Part", "RECEPTACLE_DESIGNS",
    "RECEPTACLE_KINDS", "ROOM_TYPES", "ReceptacleLayout", "Rgba", "RoomLayout", "SPLITS", "SPLIT_SALT",
    "Scene", "SceneLayout", "Surface", "WallLayout", "build_object", "build_receptacle", "build_scene",
    "check_split", "generate_layout",
    "make_scene", "objects_of_split", "scene_assets", "scene_rng", "set_down", "Variety", "VarietyError",
]
