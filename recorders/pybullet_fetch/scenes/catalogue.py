"""The object catalogue: categories of household objects, several instances each, and the split
every instance belongs to.

A **category** (:class:`Category`) is a shape — a procedural mesh of `meshes` (mug, bowl, shoe,
plush toy, …) or a textured model pybullet_data ships (toy duck, soccer ball, …) — with the
materials, colours and patterns its instances may have. An **instance** (:class:`ObjectSpec`)
is one object: a category at one size, in one material, colour and pattern, with its own
texture (its seed is part of the instance). Instances are fixed data: they are drawn once from
a constant seed, so every machine has the same catalogue.

Splits hold instances out, as the paper's unseen split does: of each category's
:data:`INSTANCES_PER_CATEGORY` instances the first :data:`TRAIN_INSTANCES` are ``train`` and
the rest ``test``; a scene of split S only uses instances of split S, so no test object (its
shape at that size, its material, its texture) is ever seen in training. Names are not fixed
here: a scene names each object from its attributes (`naming`), mentioning what tells it apart
from the other objects present, its colour only sometimes.
"""

from __future__ import annotations

import functools
import zlib
from dataclasses import dataclass

import numpy as np

from recorders.choices import SPLITS

from .meshes import OBJECT_CATEGORIES, Mesh, object_mesh
from .textures import TextureSpec

INSTANCES_PER_CATEGORY = 5
TRAIN_INSTANCES = 3
CATALOGUE_SALT = 0xCA7A10

#: Colour words of the catalogue and their RGB (0–1).
COLOURS: dict[str, tuple[float, float, float]] = {
    "red": (0.78, 0.10, 0.10), "orange": (0.95, 0.50, 0.08), "yellow": (0.95, 0.82, 0.15),
    "green": (0.22, 0.58, 0.22), "teal": (0.10, 0.55, 0.55), "blue": (0.15, 0.32, 0.80),
    "purple": (0.48, 0.20, 0.62), "pink": (0.95, 0.55, 0.68), "white": (0.93, 0.93, 0.91),
    "black": (0.10, 0.10, 0.11), "gray": (0.52, 0.53, 0.55), "brown": (0.45, 0.28, 0.15),
    "beige": (0.86, 0.78, 0.62),
}
#: A material word of a name → the texture material that draws it.
MATERIAL_TEXTURES = {"ceramic": "ceramic", "metal": "metal", "plastic": "plastic", "wooden": "wood",
                     "leather": "leather", "fabric": "fabric", "knitted": "fabric", "cardboard": "paper",
                     "paper": "paper", "rubber": "plastic", "": "plastic"}
#: A pattern of a texture → the word a name uses for it ("" for plain).
PATTERN_WORDS = {"plain": "", "striped": "striped", "dotted": "polka-dot", "checked": "checkered",
                 "speckled": "speckled", "floral": "floral"}

_ALL = tuple(COLOURS)
_BRIGHT = ("red", "orange", "yellow", "green", "teal", "blue", "purple", "pink", "white", "black")
_PATTERNED = ("plain", "plain", "striped", "dotted", "checked", "speckled", "floral")


@dataclass(frozen=True)
class Category:
    """A kind of object: its shape (`key` in `meshes.OBJECT_CATEGORIES`, or a pybullet_data
    URDF `asset`), the noun names use, and what its instances may be made of."""
    key: str
    noun: str
    materials: tuple[str, ...]
    colours: tuple[str, ...] = _ALL
    patterns: tuple[str, ...] = _PATTERNED
    asset: str = ""                                    # pybullet_data URDF (its own textures)
    asset_size: tuple[float, float, float] = (0.0, 0.0, 0.0)   # resting AABB at `asset_scale`
    asset_scale: float = 1.0                           # the URDF's scale at instance size 1
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # resting orientation of an asset


_HALF_PI = float(np.pi / 2)
_FRUIT = ("plain", "speckled")

CATEGORIES: tuple[Category, ...] = (
    Category("bowl", "bowl", ("ceramic", "wooden", "plastic", "metal")),
    Category("mug", "mug", ("ceramic", "metal", "plastic")),
    Category("cup", "cup", ("paper", "plastic", "ceramic")),
    Category("glass", "tumbler", ("plastic", "metal", "ceramic")),
    Category("bottle", "bottle", ("plastic", "metal")),
    Category("wine_bottle", "wine bottle", ("",), colours=("green", "brown", "black", "teal"), patterns=("plain",)),
    Category("can", "can", ("metal",)),
    Category("jar", "jar", ("ceramic", "plastic")),
    Category("vase", "vase", ("ceramic", "metal")),
    Category("plate", "plate", ("ceramic", "plastic", "wooden")),
    Category("pot", "cooking pot", ("metal", "ceramic")),
    Category("teapot", "teapot", ("ceramic", "metal")),
    Category("candle", "candle", ("",), colours=("white", "beige", "red", "purple", "teal"), patterns=("plain", "striped")),
    Category("fruit_apple", "apple", ("",), colours=("red", "green", "yellow"), patterns=_FRUIT),
    Category("fruit_orange", "orange", ("",), colours=("orange",), patterns=_FRUIT),
    Category("fruit_lemon", "lemon", ("",), colours=("yellow", "green"), patterns=_FRUIT),
    Category("fruit_pear", "pear", ("",), colours=("green", "yellow", "brown"), patterns=_FRUIT),
    Category("banana", "banana", ("",), colours=("yellow", "green"), patterns=_FRUIT),
    Category("box", "box", ("cardboard", "wooden", "plastic")),
    Category("cereal_box", "cereal box", ("cardboard",)),
    Category("book", "book", ("paper", "leather")),
    Category("remote", "remote control", ("plastic",), colours=("black", "gray", "white", "blue")),
    Category("phone", "phone", ("plastic", "metal"), colours=("black", "white", "gray", "blue", "pink")),
    Category("soap_bar", "bar of soap", ("",), colours=("white", "pink", "green", "beige", "teal")),
    Category("sponge", "sponge", ("",), colours=("yellow", "green", "blue", "pink", "orange")),
    Category("tissue_box", "tissue box", ("cardboard",)),
    Category("toothpaste", "toothpaste tube", ("plastic",), colours=("white", "red", "blue", "green")),
    Category("shoe", "shoe", ("leather", "fabric", "rubber")),
    Category("plush_toy", "plush toy", ("knitted", "fabric")),
    Category("toy_car", "toy car", ("plastic", "metal", "wooden"), colours=_BRIGHT),
    Category("spray_bottle", "spray bottle", ("plastic",)),
    Category("flashlight", "flashlight", ("metal", "plastic"), colours=("black", "gray", "red", "blue", "yellow")),
    Category("rubber_duck", "rubber duck", ("rubber",), colours=("yellow", "pink", "blue", "white", "orange")),
    Category("dice", "die", ("wooden", "plastic"), colours=("white", "red", "black", "green")),
    Category("kettle", "kettle", ("metal", "plastic", "ceramic")),
    Category("tape_roll", "roll of tape", ("paper", "plastic"), colours=("beige", "gray", "blue", "red", "yellow")),
    Category("computer_mouse", "computer mouse", ("plastic",), colours=("black", "white", "gray", "blue", "pink")),
    # textured models pybullet_data ships (scale varies per instance; colour is their own)
    Category("toy_duck", "toy duck", ("",), colours=("yellow",), patterns=("plain",), asset="duck_vhacd.urdf",
             asset_size=(0.083, 0.058, 0.077), rpy=(_HALF_PI, 0.0, 0.0)),
    Category("soccer_ball", "soccer ball", ("",), colours=("white",), patterns=("plain",), asset="soccerball.urdf",
             asset_size=(0.1, 0.1, 0.1), asset_scale=0.1),
    Category("jenga", "wooden block", ("",), colours=("beige",), patterns=("plain",), asset="jenga/jenga.urdf",
             asset_size=(0.15, 0.05, 0.03)),
    Category("domino", "domino tile", ("",), colours=("white",), patterns=("plain",), asset="domino/domino.urdf",
             asset_size=(0.012, 0.05, 0.102), asset_scale=2.0),
)
CATEGORIES_BY_KEY = {c.key: c for c in CATEGORIES}
_ASSET_SCALES = (1.0, 0.8, 1.3, 0.9, 1.2)          # instance i of an asset category
_PALETTE = (0, 0, 1, 2, 2)                         # instance i's colour: the category's k-th drawn


def size_word(scale: float) -> str:
    """The word a name says for an instance's scale: "small", "large", or "" (middle-sized);
    the uniqueness of a category's instances is checked on the same word."""
    return "small" if scale < 0.9 else ("large" if scale > 1.12 else "")


@dataclass(frozen=True)
class ObjectSpec:
    """One graspable object instance (see the module docstring).

    `material` is the material word of its name ("" where a category has none, as a fruit),
    `colour` a key of :data:`COLOURS`, `pattern` one of the textures' patterns, `scale` its
    size against the category's default (its `size_word` "small" / "large" / "")."""
    key: str                       # "mug-2"
    category: str
    split: str
    material: str
    colour: str
    pattern: str
    accent: str
    scale: float
    texture_seed: int

    @property
    def noun(self) -> str:
        return CATEGORIES_BY_KEY[self.category].noun

    @property
    def asset(self) -> str:
        return CATEGORIES_BY_KEY[self.category].asset

    @property
    def asset_scale(self) -> float:
        """The URDF's global scaling of an asset instance."""
        return CATEGORIES_BY_KEY[self.category].asset_scale * self.scale

    @property
    def rpy(self) -> tuple[float, float, float]:
        return CATEGORIES_BY_KEY[self.category].rpy

    @property
    def size_word(self) -> str:
        return size_word(self.scale)

    @property
    def pattern_word(self) -> str:
        return PATTERN_WORDS[self.pattern]

    @property
    def rgb(self) -> tuple[float, float, float]:
        return COLOURS[self.colour]

    def texture(self) -> TextureSpec:
        """The instance's own texture (procedural categories)."""
        return TextureSpec(MATERIAL_TEXTURES[self.material], COLOURS[self.colour], self.texture_seed,
                           self.pattern, COLOURS[self.accent], size=128)

    def mesh(self) -> Mesh:
        """The instance's mesh (procedural categories), scaled."""
        return _instance_mesh(self.category, self.scale, self.texture().tile_m)

    @functools.cached_property
    def size(self) -> tuple[float, float, float]:
        """The resting AABB extent (x, y, z) in metres, for spacing."""
        cat = CATEGORIES_BY_KEY[self.category]
        extent = [v * self.scale for v in cat.asset_size] if cat.asset else list(self.mesh().extent())
        x, y, z = (float(round(v, 4)) for v in extent)
        return (x, y, z)

    @property
    def radius(self) -> float:
        """Half the footprint diagonal: a yaw-free bound for spacing objects on a surface."""
        return 0.5 * float(np.hypot(self.size[0], self.size[1]))


@functools.lru_cache(maxsize=512)
def _instance_mesh(category: str, scale: float, tile_m: float) -> Mesh:
    dims = {k: v * scale for k, v in OBJECT_CATEGORIES[category].items()}
    return object_mesh(category, dims, tile_m)


MAX_EXTENT_M = 0.27
"""No instance is wider than this (it must fit a receptacle's front strip and the gripper)."""


@functools.cache
def _max_scale(category: str) -> float:
    """The largest instance scale (≤ 1.25) keeping the footprint diagonal within `MAX_EXTENT_M`."""
    x, y, _ = object_mesh(category).extent()
    return float(min(1.25, max(0.85, MAX_EXTENT_M / float(np.hypot(x, y)))))


def _instances(cat: Category) -> list[ObjectSpec]:
    rng = np.random.default_rng(np.random.SeedSequence([CATALOGUE_SALT, zlib.crc32(cat.key.encode())]))
    out: list[ObjectSpec] = []
    seen: set[tuple[str, str, str, str]] = set()
    # instances of a category share colours (a colour does not tell them apart: their
    # material, pattern or size does); test's colour is one train does not use, where the
    # category has one
    order = [cat.colours[int(k)] for k in rng.permutation(len(cat.colours))]
    palette = [order[k % len(order)] for k in _PALETTE]
    for i in range(INSTANCES_PER_CATEGORY):
        split = "train" if i < TRAIN_INSTANCES else "test"
        colour = palette[i]
        for _ in range(40):   # instances of a category differ in how they look
            material = cat.materials[int(rng.integers(len(cat.materials)))]
            pattern = cat.patterns[int(rng.integers(len(cat.patterns)))]
            scale = _ASSET_SCALES[i] if cat.asset else float(round(rng.uniform(0.8, _max_scale(cat.key)), 3))
            size = size_word(scale)
            if (material, colour, pattern, size) not in seen:
                break
        seen.add((material, colour, pattern, size))
        accent = [c for c in _ALL if c != colour][int(rng.integers(len(_ALL) - 1))]
        out.append(ObjectSpec(f"{cat.key}-{i}", cat.key, split, material, colour, pattern, accent, scale,
                              int(rng.integers(1, 2 ** 31))))
    return out


OBJECT_CATALOGUE: tuple[ObjectSpec, ...] = tuple(o for c in CATEGORIES for o in _instances(c))
OBJECTS_BY_KEY = {o.key: o for o in OBJECT_CATALOGUE}


def objects_of_split(split: str) -> tuple[ObjectSpec, ...]:
    """The catalogue's instances of `split`."""
    check_split(split)
    return tuple(o for o in OBJECT_CATALOGUE if o.split == split)


def check_split(split: str) -> None:
    """Raise ValueError unless `split` is one of :data:`SPLITS`."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, not {split!r}")
