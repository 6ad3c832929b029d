"""The object catalogue: 37 kinds of graspable objects (pybullet_data assets and coloured
primitives, each with a descriptive name such as "yellow toy duck").

A fixed partition of the catalogue makes the object splits (as in the paper, test objects never
appear in training scenes): :data:`OBJECT_CATALOGUE` entries carry ``split="train"`` (27 kinds)
or ``split="test"`` (10 kinds); a scene of split S only uses objects of split S.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .designs import Rgba, colour

SPLITS = ("train", "test")


@dataclass(frozen=True)
class ObjectSpec:
    """A kind of graspable object.

    `source` is "urdf" (a pybullet_data URDF, `file`, scaled by `scale`), "mesh" (a
    pybullet_data OBJ used as visual and convex collision shape) or "primitive" (`shape` with
    `dims`: sphere (r,), box (hx, hy, hz), cylinder (r, half length), capsule (r, half length)).
    `rpy` is the resting orientation before the random yaw; `rgba`, when set, recolours.
    `size` is the approximate resting AABB extent (x, y, z) in metres, for spacing.
    """
    key: str
    name: str
    split: str
    source: str
    size: tuple[float, float, float]
    file: str = ""
    scale: float = 1.0
    shape: str = ""
    dims: tuple[float, ...] = ()
    rgba: Rgba | None = None
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass: float = 0.2

    @property
    def radius(self) -> float:
        """Half the footprint diagonal: a yaw-free bound for spacing objects on a surface."""
        return 0.5 * math.hypot(self.size[0], self.size[1])


_HALF_PI = math.pi / 2


def _prim(key, name, split, shape, dims, rgba, rpy=(0.0, 0.0, 0.0), mass=0.2) -> ObjectSpec:
    if shape == "sphere":
        size = (2 * dims[0],) * 3
    elif shape == "box":
        size = (2 * dims[0], 2 * dims[1], 2 * dims[2])
    elif rpy[0] or rpy[1]:   # cylinder / capsule lying on its side (axis along y)
        length = 2 * dims[1] + (2 * dims[0] if shape == "capsule" else 0)
        size = (2 * dims[0], length, 2 * dims[0])
    else:
        length = 2 * dims[1] + (2 * dims[0] if shape == "capsule" else 0)
        size = (2 * dims[0], 2 * dims[0], length)
    return ObjectSpec(key, name, split, "primitive", size, shape=shape, dims=tuple(dims), rgba=rgba,
                      rpy=rpy, mass=mass)


def _urdf(key, name, split, file, scale, size, rgba=None, rpy=(0.0, 0.0, 0.0)) -> ObjectSpec:
    return ObjectSpec(key, name, split, "urdf", size, file=file, scale=scale, rgba=rgba, rpy=rpy)


def _mesh(key, name, split, file, scale, size, rgba, rpy=(0.0, 0.0, 0.0)) -> ObjectSpec:
    return ObjectSpec(key, name, split, "mesh", size, file=file, scale=scale, rgba=rgba, rpy=rpy)


_LYING = (_HALF_PI, 0.0, 0.0)   # cylinder/capsule axis from z to y
OBJECT_CATALOGUE: tuple[ObjectSpec, ...] = (
    # ---- train (27) ----
    _prim("red_apple", "red apple", "train", "sphere", (0.04,), colour(0.80, 0.08, 0.08)),
    _prim("green_apple", "green apple", "train", "sphere", (0.04,), colour(0.45, 0.75, 0.20)),
    _prim("orange", "orange", "train", "sphere", (0.042,), colour(1.00, 0.55, 0.00)),
    _prim("tennis_ball", "tennis ball", "train", "sphere", (0.033,), colour(0.80, 0.95, 0.20)),
    _prim("soda_can", "red soda can", "train", "cylinder", (0.033, 0.06), colour(0.85, 0.10, 0.12)),
    _prim("water_bottle", "blue water bottle", "train", "cylinder", (0.035, 0.11), colour(0.35, 0.60, 0.95)),
    _prim("cereal_box", "yellow cereal box", "train", "box", (0.035, 0.095, 0.13), colour(0.95, 0.75, 0.10)),
    _prim("book", "blue hardcover book", "train", "box", (0.08, 0.11, 0.02), colour(0.10, 0.20, 0.60)),
    _prim("tissue_box", "white tissue box", "train", "box", (0.06, 0.11, 0.05), colour(0.96, 0.96, 0.98)),
    _prim("sponge", "yellow kitchen sponge", "train", "box", (0.035, 0.05, 0.02), colour(1.00, 0.90, 0.20)),
    _prim("banana", "banana", "train", "capsule", (0.02, 0.06), colour(0.98, 0.85, 0.25), rpy=_LYING),
    _prim("remote", "black tv remote", "train", "box", (0.025, 0.09, 0.012), colour(0.06, 0.06, 0.07)),
    _prim("phone", "black smartphone", "train", "box", (0.037, 0.075, 0.005), colour(0.15, 0.15, 0.17)),
    _prim("candle", "white candle", "train", "cylinder", (0.03, 0.05), colour(0.97, 0.95, 0.88)),
    _prim("coffee_can", "brown coffee can", "train", "cylinder", (0.05, 0.07), colour(0.42, 0.26, 0.14)),
    _prim("pill_bottle", "orange pill bottle", "train", "cylinder", (0.02, 0.035), colour(0.95, 0.50, 0.10)),
    _prim("soap_bar", "pink soap bar", "train", "box", (0.03, 0.045, 0.015), colour(0.95, 0.60, 0.70)),
    _prim("carrot", "carrot", "train", "capsule", (0.018, 0.06), colour(0.95, 0.45, 0.05), rpy=_LYING),
    _urdf("mug", "red coffee mug", "train", "objects/mug.urdf", 1.0, (0.088, 0.128, 0.106)),
    _urdf("toy_duck", "yellow toy duck", "train", "duck_vhacd.urdf", 1.0, (0.083, 0.058, 0.077),
          rpy=(_HALF_PI, 0.0, 0.0)),
    _urdf("lego", "yellow lego brick", "train", "lego/lego.urdf", 2.0, (0.068, 0.068, 0.05)),
    _urdf("jenga", "wooden jenga block", "train", "jenga/jenga.urdf", 1.0, (0.15, 0.05, 0.03)),
    _urdf("cube", "small white cube", "train", "cube_small.urdf", 1.0, (0.05, 0.05, 0.05)),
    _urdf("soccer_ball", "mini soccer ball", "train", "soccerball.urdf", 0.1, (0.1, 0.1, 0.1)),
    _urdf("green_block", "green wooden block", "train", "block.urdf", 1.5, (0.15, 0.027, 0.027)),
    _urdf("blue_toy", "blue plastic toy", "train", "random_urdfs/000/000.urdf", 1.0, (0.096, 0.126, 0.038),
          rgba=colour(0.10, 0.25, 0.90)),
    _urdf("domino", "white domino tile", "train", "domino/domino.urdf", 2.0, (0.012, 0.05, 0.102)),
    # ---- test (10) ----
    _urdf("teddy_bear", "pink teddy bear", "test", "teddy_vhacd.urdf", 1.0, (0.084, 0.071, 0.101),
          rgba=colour(0.95, 0.55, 0.65), rpy=(_HALF_PI, 0.0, 0.0)),
    _prim("lemon", "yellow lemon", "test", "sphere", (0.034,), colour(0.98, 0.92, 0.15)),
    _prim("ketchup", "red ketchup bottle", "test", "cylinder", (0.03, 0.09), colour(0.72, 0.05, 0.05)),
    _urdf("purple_toy", "purple plastic toy", "test", "random_urdfs/001/001.urdf", 1.0,
          (0.099, 0.128, 0.039), rgba=colour(0.50, 0.15, 0.65)),
    _prim("cucumber", "cucumber", "test", "capsule", (0.022, 0.07), colour(0.20, 0.45, 0.15), rpy=_LYING),
    _prim("rubber_ball", "blue rubber ball", "test", "sphere", (0.04,), colour(0.15, 0.35, 0.85)),
    _mesh("bunny", "white ceramic bunny", "test", "bunny.obj", 0.07, (0.065, 0.1, 0.1),
          colour(0.95, 0.95, 0.93), rpy=(_HALF_PI, 0.0, 0.0)),
    _mesh("shape_sorter", "green shape sorter", "test", "toys/shape_sorter.obj", 0.25, (0.1, 0.1, 0.1),
          colour(0.2, 0.7, 0.3)),
    _prim("juice_carton", "orange juice carton", "test", "box", (0.035, 0.035, 0.1), colour(1.0, 0.6, 0.1)),
    _prim("toothpaste", "white toothpaste tube", "test", "box", (0.02, 0.08, 0.015), colour(0.96, 0.96, 0.96)),
)
OBJECTS_BY_KEY = {o.key: o for o in OBJECT_CATALOGUE}


def objects_of_split(split: str) -> tuple[ObjectSpec, ...]:
    """The catalogue's objects of `split`."""
    check_split(split)
    return tuple(o for o in OBJECT_CATALOGUE if o.split == split)


def check_split(split: str) -> None:
    """Raise ValueError unless `split` is one of :data:`SPLITS`."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, not {split!r}")
