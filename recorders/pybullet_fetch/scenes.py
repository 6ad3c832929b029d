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
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pybullet as p
import pybullet_data

from owmm_logs.agent.prompt import task_instruction
from owmm_logs.geometry import make_transform, rpy_to_quat

from .occupancy import OccupancyGrid

SPLITS = ("train", "test")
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

Rgba = tuple[float, float, float, float]


FLOOR = -1
"""`ObjectLayout.receptacle` of an object lying on the floor."""
FLOOR_DISTRACTORS = (1, 4)                  # floor objects per scene: 1 to 3
FLOOR_DISTRACTOR_CLEARANCE_M = 0.9          # open floor only: no passage narrows


def _c(r: float, g: float, b: float, a: float = 1.0) -> Rgba:
    return (r, g, b, a)


WOODS = {"oak": _c(0.72, 0.53, 0.33), "walnut": _c(0.42, 0.27, 0.16), "pine": _c(0.86, 0.72, 0.50),
         "cherry": _c(0.58, 0.25, 0.16), "white": _c(0.92, 0.92, 0.90), "black": _c(0.13, 0.13, 0.14),
         "gray": _c(0.52, 0.53, 0.55)}
FABRICS = {"gray": _c(0.50, 0.51, 0.53), "blue": _c(0.20, 0.30, 0.60), "beige": _c(0.85, 0.78, 0.62),
           "green": _c(0.30, 0.50, 0.32), "red": _c(0.62, 0.16, 0.15), "white": _c(0.93, 0.93, 0.91),
           "brown leather": _c(0.40, 0.23, 0.13)}
STONES = {"marble": _c(0.90, 0.90, 0.87), "granite": _c(0.33, 0.33, 0.35), "white": _c(0.95, 0.95, 0.95),
          "black": _c(0.10, 0.10, 0.11), "sand-colored": _c(0.82, 0.74, 0.58)}
SHEETS = {"blue": _c(0.30, 0.45, 0.75), "white": _c(0.95, 0.95, 0.95), "gray": _c(0.6, 0.6, 0.62),
          "green": _c(0.45, 0.65, 0.45), "pink": _c(0.90, 0.62, 0.70)}
DARK = _c(0.08, 0.08, 0.09)
METAL = _c(0.70, 0.71, 0.73)


def _darker(c: Rgba, f: float = 0.75) -> Rgba:
    return (c[0] * f, c[1] * f, c[2] * f, c[3])


# ================================================================== receptacle designs
@dataclass(frozen=True)
class Part:
    """One primitive of a receptacle, in its local frame (origin on the floor at the centre
    of the footprint, +x = the front, the side facing the room)."""
    shape: str                                  # "box" | "cylinder"
    size: tuple[float, ...]                     # box: half extents; cylinder: (radius, half length)
    pos: tuple[float, float, float]
    rgba: Rgba


@dataclass(frozen=True)
class Design:
    kind: str
    name: str
    parts: tuple[Part, ...]
    half: tuple[float, float]                   # footprint half extents (x = depth, y = width)
    height: float                               # overall height
    surface: tuple[float, float, float, float, float]   # local (cx, cy, hx, hy, z) of the top
    placement: str                              # "wall" | "centre" | "any"


def _box(x, y, z, hx, hy, hz, rgba) -> Part:
    return Part("box", (hx, hy, hz), (x, y, z), rgba)


def _cyl(x, y, z, r, hz, rgba) -> Part:
    return Part("cylinder", (r, hz), (x, y, z), rgba)


def _pick(rng: np.random.Generator, table: dict[str, Rgba]) -> tuple[str, Rgba]:
    key = list(table)[int(rng.integers(len(table)))]
    return key, table[key]


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(round(rng.uniform(lo, hi), 3))


def _legs(hx, hy, h, t, inset, rgba) -> list[Part]:
    return [_box(sx * (hx - inset), sy * (hy - inset), h / 2, t, t, h / 2, rgba)
            for sx in (-1, 1) for sy in (-1, 1)]


def _design_table(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = _u(rng, 0.8, 0.95), _u(rng, 1.2, 1.7), _u(rng, 0.73, 0.78)
    parts = [_box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)] + _legs(d / 2, w / 2, h - 0.04, 0.025, 0.07, _darker(c))
    return Design("table", f"{wood} dining table", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.04, w / 2 - 0.04, h), "centre")


def _design_counter(rng):
    stone, c = _pick(rng, STONES)
    wood, body = _pick(rng, WOODS)
    d, w, h = 0.6, _u(rng, 1.4, 2.2), 0.92
    parts = [_box(-0.01, 0, (h - 0.04) / 2, d / 2 - 0.01, w / 2, (h - 0.04) / 2, body),
             _box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)]
    n = max(2, int(w / 0.55))
    for i in range(1, n):
        parts.append(_box(d / 2 - 0.015, -w / 2 + i * w / n, 0.45, 0.006, 0.006, 0.36, _darker(body, 0.6)))
    return Design("counter", f"{stone} kitchen counter", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


def _design_shelf(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.36, _u(rng, 0.8, 1.2), _u(rng, 0.85, 1.05)
    t = 0.018
    parts = [_box(0, sy * (w / 2 - t), h / 2, d / 2, t, h / 2, c) for sy in (-1, 1)]
    parts += [_box(0, 0, z, d / 2, w / 2 - 2 * t, t, c) for z in (0.06, h / 2, h - t)]
    parts.append(_box(-d / 2 + 0.005, 0, h / 2, 0.005, w / 2 - 2 * t, h / 2, _darker(c)))
    return Design("shelf", f"{wood} open shelf", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.05, h), "wall")


def _sofa_parts(c, d, w, seat=0.42):
    return [
        _box(0, 0, seat / 2, d / 2, w / 2, seat / 2, c),                               # base
        _box(0.06, 0, seat + 0.03, d / 2 - 0.16, w / 2 - 0.19, 0.03, _darker(c, 0.92)),  # cushion
        _box(-d / 2 + 0.1, 0, 0.6, 0.1, w / 2, 0.25, c),                               # back
        _box(0, w / 2 - 0.09, 0.55, d / 2, 0.09, 0.13, _darker(c, 0.9)),               # arms
        _box(0, -w / 2 + 0.09, 0.55, d / 2, 0.09, 0.13, _darker(c, 0.9)),
    ]


def _design_sofa(rng):
    fabric, c = _pick(rng, FABRICS)
    n = int(rng.integers(2, 4))
    d, w = 0.9, 0.72 * n + 0.4
    return Design("sofa", f"{fabric} {n}-seater sofa", tuple(_sofa_parts(c, d, w)), (d / 2, w / 2), 0.85,
                  (0.08, 0, d / 2 - 0.2, w / 2 - 0.22, 0.48), "wall")


def _design_armchair(rng):
    fabric, c = _pick(rng, FABRICS)
    d, w = 0.85, 0.9
    return Design("armchair", f"{fabric} armchair", tuple(_sofa_parts(c, d, w)), (d / 2, w / 2), 0.85,
                  (0.08, 0, d / 2 - 0.2, w / 2 - 0.22, 0.48), "wall")


def _design_bed(rng):
    sheet, c = _pick(rng, SHEETS)
    wood, wc = _pick(rng, WOODS)
    d, w = 2.0, _u(rng, 1.4, 1.7)
    parts = [_box(0, 0, 0.15, d / 2, w / 2, 0.15, wc),
             _box(0.01, 0, 0.4, d / 2 - 0.03, w / 2 - 0.03, 0.1, _c(0.95, 0.95, 0.93)),
             _box(0.2, 0, 0.505, d / 2 - 0.22, w / 2 - 0.02, 0.006, c),
             _box(-d / 2 + 0.04, 0, 0.5, 0.04, w / 2, 0.5, _darker(wc)),
             _box(-d / 2 + 0.3, 0, 0.55, 0.15, w / 2 - 0.2, 0.05, _c(0.97, 0.97, 0.97))]
    size = "queen" if w >= 1.55 else "double"
    return Design("bed", f"{size} bed with {sheet} sheets", tuple(parts), (d / 2, w / 2), 1.0,
                  (0.25, 0, d / 2 - 0.3, w / 2 - 0.08, 0.51), "wall")


def _design_cabinet(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.45, _u(rng, 0.6, 1.0), _u(rng, 0.8, 0.95)
    parts = [_box(0, 0, h / 2, d / 2, w / 2, h / 2, c)]
    for sy in (-1, 1):
        parts.append(_box(d / 2 + 0.005, sy * w / 4, h / 2, 0.005, w / 4 - 0.02, h / 2 - 0.05, _darker(c, 0.85)))
        parts.append(_box(d / 2 + 0.015, sy * 0.04, h * 0.6, 0.01, 0.01, 0.06, METAL))
    return Design("cabinet", f"{wood} storage cabinet", tuple(parts), (d / 2 + 0.02, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


def _design_desk(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.65, _u(rng, 1.1, 1.5), 0.75
    parts = [_box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)]
    parts += [_box(0, sy * (w / 2 - 0.02), (h - 0.04) / 2, d / 2 - 0.02, 0.02, (h - 0.04) / 2, _darker(c))
              for sy in (-1, 1)]
    parts.append(_box(-d / 2 + 0.03, 0, h * 0.6, 0.01, w / 2 - 0.04, h * 0.25, _darker(c)))
    return Design("desk", f"{wood} office desk", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


def _design_stool(rng):
    wood, c = _pick(rng, WOODS)
    r, h = 0.18, _u(rng, 0.62, 0.75)
    parts = [_cyl(0, 0, h - 0.025, r, 0.025, c)]
    parts += [_box(sx * 0.1, sy * 0.1, (h - 0.05) / 2, 0.017, 0.017, (h - 0.05) / 2, _darker(c))
              for sx in (-1, 1) for sy in (-1, 1)]
    return Design("stool", f"{wood} bar stool", tuple(parts), (r, r), h, (0, 0, r * 0.62, r * 0.62, h), "any")


def _design_chair(rng):
    wood, c = _pick(rng, WOODS)
    s, h = 0.23, 0.46
    parts = [_box(0, 0, h - 0.02, s, s, 0.02, c)] + _legs(s, s, h - 0.04, 0.02, 0.03, _darker(c))
    parts.append(_box(-s + 0.02, 0, h + 0.24, 0.02, s, 0.22, c))
    return Design("chair", f"{wood} dining chair", tuple(parts), (s, s), h + 0.46,
                  (0.03, 0, s - 0.07, s - 0.03, h), "wall")


def _design_dresser(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.5, _u(rng, 1.0, 1.4), _u(rng, 0.8, 1.0)
    parts = [_box(0, 0, h / 2, d / 2, w / 2, h / 2, c)]
    rows = 3
    for i in range(rows):
        z = 0.08 + (i + 0.5) * (h - 0.12) / rows
        hz = (h - 0.12) / rows / 2 - 0.015
        parts.append(_box(d / 2 + 0.005, 0, z, 0.005, w / 2 - 0.03, hz, _darker(c, 0.85)))
        parts.append(_box(d / 2 + 0.015, 0, z, 0.01, 0.06, 0.01, METAL))
    return Design("dresser", f"{wood} dresser", tuple(parts), (d / 2 + 0.02, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


def _design_nightstand(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.4, 0.45, _u(rng, 0.52, 0.6)
    parts = [_box(0, 0, h / 2, d / 2, w / 2, h / 2, c),
             _box(d / 2 + 0.005, 0, h * 0.72, 0.005, w / 2 - 0.03, h * 0.14, _darker(c, 0.85)),
             _box(d / 2 + 0.015, 0, h * 0.72, 0.01, 0.04, 0.01, METAL)]
    return Design("nightstand", f"{wood} nightstand", tuple(parts), (d / 2 + 0.02, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


def _design_bench(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.4, _u(rng, 1.2, 1.6), 0.46
    parts = [_box(0, 0, h - 0.025, d / 2, w / 2, 0.025, c)]
    parts += [_box(0, sy * (w / 2 - 0.1), (h - 0.05) / 2, d / 2 - 0.03, 0.025, (h - 0.05) / 2, _darker(c))
              for sy in (-1, 1)]
    return Design("bench", f"{wood} bench", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "any")


def _design_tv_stand(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.45, _u(rng, 1.4, 1.8), _u(rng, 0.45, 0.55)
    parts = [_box(0, 0, h / 2, d / 2, w / 2, h / 2, c),
             _box(d / 2 + 0.005, 0, h / 2, 0.005, w / 2 - 0.04, h / 2 - 0.05, _darker(c, 0.8)),
             _box(-d / 2 + 0.08, 0, h + 0.04, 0.04, 0.12, 0.04, DARK),
             _box(-d / 2 + 0.08, 0, h + 0.4, 0.02, 0.55, 0.32, DARK)]
    return Design("tv_stand", f"{wood} tv stand", tuple(parts), (d / 2 + 0.02, w / 2), h + 0.72,
                  (0.06, 0, d / 2 - 0.1, w / 2 - 0.03, h), "wall")


def _design_coffee_table(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = _u(rng, 0.55, 0.7), _u(rng, 1.0, 1.3), _u(rng, 0.4, 0.46)
    parts = [_box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)] + _legs(d / 2, w / 2, h - 0.04, 0.025, 0.05, _darker(c))
    parts.append(_box(0, 0, 0.1, d / 2 - 0.05, w / 2 - 0.05, 0.01, _darker(c)))
    return Design("coffee_table", f"{wood} coffee table", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "centre")


def _design_kitchen_island(rng):
    stone, c = _pick(rng, STONES)
    wood, body = _pick(rng, WOODS)
    d, w, h = _u(rng, 0.85, 1.0), _u(rng, 1.5, 2.0), 0.92
    parts = [_box(0, 0, (h - 0.04) / 2, d / 2 - 0.08, w / 2 - 0.08, (h - 0.04) / 2, body),
             _box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)]
    return Design("kitchen_island", f"{stone} kitchen island", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.04, w / 2 - 0.04, h), "centre")


_BOOK_COLOURS = (_c(0.7, 0.1, 0.1), _c(0.1, 0.3, 0.6), _c(0.9, 0.8, 0.2), _c(0.2, 0.5, 0.3),
                 _c(0.9, 0.9, 0.85), _c(0.3, 0.2, 0.4))


def _design_bookcase(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.34, _u(rng, 0.8, 1.0), _u(rng, 1.1, 1.3)
    t = 0.02
    parts = [_box(0, sy * (w / 2 - t), h / 2, d / 2, t, h / 2, c) for sy in (-1, 1)]
    parts.append(_box(-d / 2 + 0.006, 0, h / 2, 0.006, w / 2 - 2 * t, h / 2, _darker(c)))
    boards = [0.04, h / 3, 2 * h / 3, h - t]
    parts += [_box(0, 0, z, d / 2, w / 2 - 2 * t, t, c) for z in boards]
    for z in boards[:2]:
        y = -w / 2 + 3 * t
        k = 0
        while y < w / 2 - 0.3:
            bw = 0.03 + 0.01 * (k % 3)
            bh = 0.10 + 0.02 * (k % 4)
            parts.append(_box(0.0, y + bw / 2, z + t + bh / 2, d / 2 - 0.05, bw / 2, bh / 2,
                              _BOOK_COLOURS[int(rng.integers(len(_BOOK_COLOURS)))]))
            y += bw + 0.004
            k += 1
            if k >= 6:
                break
    return Design("bookcase", f"{wood} bookcase", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.05, h), "wall")


def _design_side_table(rng):
    wood, c = _pick(rng, WOODS)
    r, h = 0.25, _u(rng, 0.55, 0.65)
    parts = [_cyl(0, 0, h - 0.02, r, 0.02, c), _cyl(0, 0, (h - 0.04) / 2, 0.03, (h - 0.04) / 2, _darker(c)),
             _cyl(0, 0, 0.015, 0.17, 0.015, _darker(c))]
    return Design("side_table", f"round {wood} side table", tuple(parts), (r, r), h,
                  (0, 0, r * 0.66, r * 0.66, h), "any")


def _design_ottoman(rng):
    fabric, c = _pick(rng, FABRICS)
    s, h = 0.3, 0.42
    parts = [_box(0, 0, (h + 0.04) / 2, s, s, (h - 0.04) / 2, c)]
    parts += [_box(sx * (s - 0.04), sy * (s - 0.04), 0.02, 0.02, 0.02, 0.02, DARK) for sx in (-1, 1) for sy in (-1, 1)]
    return Design("ottoman", f"{fabric} ottoman", tuple(parts), (s, s), h, (0, 0, s - 0.03, s - 0.03, h), "any")


def _design_sideboard(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.45, _u(rng, 1.4, 1.8), _u(rng, 0.78, 0.85)
    parts = [_box(0, 0, (h + 0.1) / 2, d / 2, w / 2, (h - 0.1) / 2, c)]
    parts += _legs(d / 2, w / 2, 0.1, 0.02, 0.04, DARK)
    for i in range(3):
        y = -w / 2 + (i + 0.5) * w / 3
        parts.append(_box(d / 2 + 0.005, y, (h + 0.1) / 2, 0.005, w / 6 - 0.02, (h - 0.1) / 2 - 0.04, _darker(c, 0.85)))
    return Design("sideboard", f"{wood} sideboard", tuple(parts), (d / 2 + 0.01, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


#: Receptacle kind → design function (20 kinds).
RECEPTACLE_DESIGNS: dict[str, Callable[[np.random.Generator], Design]] = {
    "table": _design_table, "counter": _design_counter, "shelf": _design_shelf, "sofa": _design_sofa,
    "bed": _design_bed, "cabinet": _design_cabinet, "desk": _design_desk, "stool": _design_stool,
    "chair": _design_chair, "dresser": _design_dresser, "nightstand": _design_nightstand,
    "bench": _design_bench, "tv_stand": _design_tv_stand, "coffee_table": _design_coffee_table,
    "kitchen_island": _design_kitchen_island, "bookcase": _design_bookcase,
    "side_table": _design_side_table, "ottoman": _design_ottoman, "armchair": _design_armchair,
    "sideboard": _design_sideboard,
}
RECEPTACLE_KINDS = tuple(RECEPTACLE_DESIGNS)

ROOM_TYPES: dict[str, tuple[str, ...]] = {
    "kitchen": ("counter", "kitchen_island", "table", "stool", "cabinet", "shelf"),
    "living room": ("sofa", "coffee_table", "tv_stand", "armchair", "bookcase", "side_table", "ottoman"),
    "bedroom": ("bed", "nightstand", "dresser", "desk", "bench", "bookcase"),
    "office": ("desk", "chair", "bookcase", "cabinet", "shelf", "sideboard"),
    "dining room": ("table", "chair", "sideboard", "cabinet", "bench", "stool"),
}
FLOOR_COLOURS = {"kitchen": _c(0.80, 0.80, 0.78), "living room": _c(0.62, 0.47, 0.32),
                 "bedroom": _c(0.70, 0.60, 0.50), "office": _c(0.45, 0.47, 0.50),
                 "dining room": _c(0.55, 0.40, 0.28)}
WALL_COLOURS = (_c(0.93, 0.91, 0.86), _c(0.85, 0.88, 0.90), _c(0.90, 0.86, 0.80), _c(0.86, 0.90, 0.84))


# ================================================================== object catalogue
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
    _prim("red_apple", "red apple", "train", "sphere", (0.04,), _c(0.80, 0.08, 0.08)),
    _prim("green_apple", "green apple", "train", "sphere", (0.04,), _c(0.45, 0.75, 0.20)),
    _prim("orange", "orange", "train", "sphere", (0.042,), _c(1.00, 0.55, 0.00)),
    _prim("tennis_ball", "tennis ball", "train", "sphere", (0.033,), _c(0.80, 0.95, 0.20)),
    _prim("soda_can", "red soda can", "train", "cylinder", (0.033, 0.06), _c(0.85, 0.10, 0.12)),
    _prim("water_bottle", "blue water bottle", "train", "cylinder", (0.035, 0.11), _c(0.35, 0.60, 0.95)),
    _prim("cereal_box", "yellow cereal box", "train", "box", (0.035, 0.095, 0.13), _c(0.95, 0.75, 0.10)),
    _prim("book", "blue hardcover book", "train", "box", (0.08, 0.11, 0.02), _c(0.10, 0.20, 0.60)),
    _prim("tissue_box", "white tissue box", "train", "box", (0.06, 0.11, 0.05), _c(0.96, 0.96, 0.98)),
    _prim("sponge", "yellow kitchen sponge", "train", "box", (0.035, 0.05, 0.02), _c(1.00, 0.90, 0.20)),
    _prim("banana", "banana", "train", "capsule", (0.02, 0.06), _c(0.98, 0.85, 0.25), rpy=_LYING),
    _prim("remote", "black tv remote", "train", "box", (0.025, 0.09, 0.012), _c(0.06, 0.06, 0.07)),
    _prim("phone", "black smartphone", "train", "box", (0.037, 0.075, 0.005), _c(0.15, 0.15, 0.17)),
    _prim("candle", "white candle", "train", "cylinder", (0.03, 0.05), _c(0.97, 0.95, 0.88)),
    _prim("coffee_can", "brown coffee can", "train", "cylinder", (0.05, 0.07), _c(0.42, 0.26, 0.14)),
    _prim("pill_bottle", "orange pill bottle", "train", "cylinder", (0.02, 0.035), _c(0.95, 0.50, 0.10)),
    _prim("soap_bar", "pink soap bar", "train", "box", (0.03, 0.045, 0.015), _c(0.95, 0.60, 0.70)),
    _prim("carrot", "carrot", "train", "capsule", (0.018, 0.06), _c(0.95, 0.45, 0.05), rpy=_LYING),
    _urdf("mug", "red coffee mug", "train", "objects/mug.urdf", 1.0, (0.088, 0.128, 0.106)),
    _urdf("toy_duck", "yellow toy duck", "train", "duck_vhacd.urdf", 1.0, (0.083, 0.058, 0.077),
          rpy=(_HALF_PI, 0.0, 0.0)),
    _urdf("lego", "yellow lego brick", "train", "lego/lego.urdf", 2.0, (0.068, 0.068, 0.05)),
    _urdf("jenga", "wooden jenga block", "train", "jenga/jenga.urdf", 1.0, (0.15, 0.05, 0.03)),
    _urdf("cube", "small white cube", "train", "cube_small.urdf", 1.0, (0.05, 0.05, 0.05)),
    _urdf("soccer_ball", "mini soccer ball", "train", "soccerball.urdf", 0.1, (0.1, 0.1, 0.1)),
    _urdf("green_block", "green wooden block", "train", "block.urdf", 1.5, (0.15, 0.027, 0.027)),
    _urdf("blue_toy", "blue plastic toy", "train", "random_urdfs/000/000.urdf", 1.0, (0.096, 0.126, 0.038),
          rgba=_c(0.10, 0.25, 0.90)),
    _urdf("domino", "white domino tile", "train", "domino/domino.urdf", 2.0, (0.012, 0.05, 0.102)),
    # ---- test (10) ----
    _urdf("teddy_bear", "pink teddy bear", "test", "teddy_vhacd.urdf", 1.0, (0.084, 0.071, 0.101),
          rgba=_c(0.95, 0.55, 0.65), rpy=(_HALF_PI, 0.0, 0.0)),
    _prim("lemon", "yellow lemon", "test", "sphere", (0.034,), _c(0.98, 0.92, 0.15)),
    _prim("ketchup", "red ketchup bottle", "test", "cylinder", (0.03, 0.09), _c(0.72, 0.05, 0.05)),
    _urdf("purple_toy", "purple plastic toy", "test", "random_urdfs/001/001.urdf", 1.0,
          (0.099, 0.128, 0.039), rgba=_c(0.50, 0.15, 0.65)),
    _prim("cucumber", "cucumber", "test", "capsule", (0.022, 0.07), _c(0.20, 0.45, 0.15), rpy=_LYING),
    _prim("rubber_ball", "blue rubber ball", "test", "sphere", (0.04,), _c(0.15, 0.35, 0.85)),
    _mesh("bunny", "white ceramic bunny", "test", "bunny.obj", 0.07, (0.065, 0.1, 0.1),
          _c(0.95, 0.95, 0.93), rpy=(_HALF_PI, 0.0, 0.0)),
    _mesh("shape_sorter", "green shape sorter", "test", "toys/shape_sorter.obj", 0.25, (0.1, 0.1, 0.1),
          _c(0.2, 0.7, 0.3)),
    _prim("juice_carton", "orange juice carton", "test", "box", (0.035, 0.035, 0.1), _c(1.0, 0.6, 0.1)),
    _prim("toothpaste", "white toothpaste tube", "test", "box", (0.02, 0.08, 0.015), _c(0.96, 0.96, 0.96)),
)
OBJECTS_BY_KEY = {o.key: o for o in OBJECT_CATALOGUE}


def objects_of_split(split: str) -> tuple[ObjectSpec, ...]:
    _check_split(split)
    return tuple(o for o in OBJECT_CATALOGUE if o.split == split)


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, not {split!r}")


# ================================================================== layout (pure data)
@dataclass(frozen=True)
class RoomLayout:
    name: str                                   # e.g. "kitchen"
    bounds: tuple[float, float, float, float]   # x0, y0, x1, y1 (wall centre lines)
    floor_rgba: Rgba


@dataclass(frozen=True)
class WallLayout:
    center: tuple[float, float, float]
    half: tuple[float, float, float]
    rgba: Rgba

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
class EpisodeLayout:
    target: int                                 # index into SceneLayout.objects
    source: int                                 # index into SceneLayout.receptacles
    goal: int
    instruction: str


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
    _check_split(split)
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
    colour = WALL_COLOURS[int(rng.integers(len(WALL_COLOURS)))]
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
            walls.append(WallLayout((mid, fixed, h / 2), (half, t / 2, h / 2), colour))
        else:
            walls.append(WallLayout((fixed, mid, h / 2), (t / 2, half, h / 2), colour))

    def edge(along, fixed, lo, hi, door: bool):
        lo_e, hi_e = lo - t / 2, hi + t / 2
        if not door:
            segment(along, fixed, lo_e, hi_e)
            return
        w = _u(rng, *DOOR_WIDTH_RANGE)
        centre = _u(rng, lo + 0.45 + w / 2, hi - 0.45 - w / 2)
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


def _place_receptacles(rng, rooms, doors, names_taken):
    placed: list[ReceptacleLayout] = []
    keepout = []
    for d in doors:
        cx, cy = d.center
        a, b = d.width / 2 + 0.25, 1.1
        keepout.append((cx - a, cy - b, cx + a, cy + b) if d.along == "x" else (cx - b, cy - a, cx + b, cy + a))
    for room in rooms:
        kinds = list(ROOM_TYPES[room.name])
        chosen = [kinds[i] for i in rng.permutation(len(kinds))[: int(rng.integers(2, 4))]]
        x0, y0, x1, y1 = room.bounds
        ix0, iy0, ix1, iy1 = x0 + WALL_THICKNESS / 2, y0 + WALL_THICKNESS / 2, x1 - WALL_THICKNESS / 2, y1 - WALL_THICKNESS / 2
        for kind in chosen:
            design = RECEPTACLE_DESIGNS[kind](rng)
            name = design.name
            if name in names_taken:
                for _ in range(4):
                    design = RECEPTACLE_DESIGNS[kind](rng)
                    if design.name not in names_taken:
                        break
                name = design.name if design.name not in names_taken else f"{design.name} in the {room.name}"
                if name in names_taken:
                    continue
            hx, hy = design.half
            for _attempt in range(25):
                mode = design.placement
                if mode == "any":
                    mode = "wall" if rng.random() < 0.6 else "centre"
                if mode == "wall":
                    side = int(rng.integers(4))
                    yaw = (0.0, math.pi, _HALF_PI, -_HALF_PI)[side]
                    if side in (0, 1):   # against the x0 / x1 wall, spanning y
                        lo, hi = iy0 + hy + 0.05, iy1 - hy - 0.05
                        if hi < lo:
                            continue
                        y = _u(rng, lo, hi)
                        x = ix0 + hx + 0.01 if side == 0 else ix1 - hx - 0.01
                    else:                # against the y0 / y1 wall, spanning x
                        lo, hi = ix0 + hy + 0.05, ix1 - hy - 0.05
                        if hi < lo:
                            continue
                        x = _u(rng, lo, hi)
                        y = iy0 + hx + 0.01 if side == 2 else iy1 - hx - 0.01
                else:
                    yaw = (0.0, _HALF_PI)[int(rng.integers(2))]
                    ex, ey = (hx, hy) if yaw == 0.0 else (hy, hx)
                    lo_x, hi_x = ix0 + ex + 0.9, ix1 - ex - 0.9
                    lo_y, hi_y = iy0 + ey + 0.9, iy1 - ey - 0.9
                    if hi_x < lo_x or hi_y < lo_y:
                        continue
                    x, y = _u(rng, lo_x, hi_x), _u(rng, lo_y, hi_y)
                cand = ReceptacleLayout(design, name, room.name, x, y, float(yaw))
                fp = cand.footprint
                if any(_rect_gap(fp, q.footprint) < RECEPTACLE_GAP for q in placed):
                    continue
                if any(_rect_gap(fp, k) <= 0.0 for k in keepout):
                    continue
                placed.append(cand)
                names_taken.add(name)
                break
    return placed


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


def _place_objects_on(rng, rec: ReceptacleLayout, specs: Sequence[ObjectSpec], taken: list[tuple[float, float, float]]):
    """Sample a position on `rec`'s top for each spec; None where it does not fit."""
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
                lx, ly = _u(rng, lx_lo, lx_hi), _u(rng, ly_lo, ly_hi)
                wx, wy = rec.to_world(lx, ly)
                if all(math.hypot(wx - tx, wy - ty) >= r + tr + 0.04 for tx, ty, tr in taken):
                    pos = (wx, wy)
                    taken.append((wx, wy, r))
                    break
        out.append(pos)
    return out


def generate_layout(split: str, seed: int) -> SceneLayout:
    """The layout of scene `seed` of `split` (pure and deterministic)."""
    rng = scene_rng(split, seed)
    for _attempt in range(50):
        layout = _try_layout(rng, split, int(seed))
        if layout is not None:
            return layout
    raise RuntimeError(f"could not generate a scene for split={split!r} seed={seed}")


def _try_layout(rng, split: str, seed: int) -> SceneLayout | None:
    n_rooms = int(rng.integers(2, 5))
    cells = _grid_cells(rng, n_rooms)
    n_cols = 1 + max(c for _, c in cells)
    n_rows = 1 + max(r for r, _ in cells)
    xs = [0.0]
    for _ in range(n_cols):
        xs.append(round(xs[-1] + _u(rng, *CELL_SIZE_RANGE), 3))
    ys = [0.0]
    for _ in range(n_rows):
        ys.append(round(ys[-1] + _u(rng, *CELL_SIZE_RANGE), 3))
    types = list(ROOM_TYPES)
    room_types = [types[i] for i in rng.permutation(len(types))[:n_rooms]]
    rooms = tuple(RoomLayout(rt, (xs[c], ys[r], xs[c + 1], ys[r + 1]), FLOOR_COLOURS[rt])
                  for rt, (r, c) in zip(room_types, cells))
    walls, doors = _walls_and_doors(rng, cells, xs, ys)
    recs = _place_receptacles(rng, rooms, doors, set())
    if len(recs) < 3:
        return None
    # navigability: the robot's free space (inflated) must be one component reaching every receptacle
    grid = OccupancyGrid.from_boxes([r.aabb for r in recs], [r.bounds for r in rooms], 0.05,
                                    wall_boxes=[w.aabb for w in walls])
    free = grid.inflated_free(ROBOT_RADIUS + 0.02)
    n_lab, labels = _components(free)
    if n_lab <= 1:
        return None
    sizes = np.bincount(labels[free])
    sizes[0] = 0
    main = labels == int(np.argmax(sizes))
    # every room must be reachable
    for room in rooms:
        x0, y0, x1, y1 = room.bounds
        sl = grid._slices(x0, y0, x1, y1, inclusive=False)
        if not main[sl].any():
            return None
    recs = [r for r in recs if _approach_ok(grid, main, r).any()]
    if len(recs) < 3:
        return None
    # the episode: target on a source receptacle, a different goal receptacle
    specs = objects_of_split(split)
    order = [int(i) for i in rng.permutation(len(recs))]
    source, goal = order[0], order[1]
    target_spec = specs[int(rng.integers(len(specs)))]
    taken: dict[int, list] = {i: [] for i in range(len(recs))}
    (tpos,) = _place_objects_on(rng, recs[source], [target_spec], taken[source])
    if tpos is None:
        return None
    objects = [ObjectLayout(target_spec.key, target_spec.name, source, tpos[0], tpos[1],
                            _u(rng, -math.pi, math.pi))]
    others = [s for s in specs if s.name != target_spec.name]
    n_distract = int(rng.integers(2, 6))
    for i in rng.permutation(len(others))[:n_distract]:
        spec = others[int(i)]
        ri = int(rng.integers(len(recs)))
        (pos,) = _place_objects_on(rng, recs[ri], [spec], taken[ri])
        if pos is not None:
            objects.append(ObjectLayout(spec.key, spec.name, ri, pos[0], pos[1], _u(rng, -math.pi, math.pi)))
    # distractors on the way: objects lying on open floor, where the robot drives by them
    # (only where the floor is wide open, so that no passage closes)
    clear = grid.clearance()
    open_rows, open_cols = np.nonzero(main & (clear >= FLOOR_DISTRACTOR_CLEARANCE_M))
    floor_taken: list[tuple[float, float, float]] = []
    if open_rows.size:
        for i in rng.permutation(len(others))[:int(rng.integers(*FLOOR_DISTRACTORS))]:
            spec = others[int(i)]
            k = int(rng.integers(open_rows.size))
            fx, fy = (float(v) for v in grid.cell_to_world(open_rows[k], open_cols[k]))
            if all(math.hypot(fx - tx, fy - ty) >= 1.0 for tx, ty, _ in floor_taken):
                floor_taken.append((fx, fy, spec.radius))
                objects.append(ObjectLayout(spec.key, spec.name, FLOOR, round(fx, 3), round(fy, 3),
                                            _u(rng, -math.pi, math.pi)))
    # robot start: a free cell of the main component, clear of the floor objects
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
    start = (round(float(sx), 3), round(float(sy), 3), _u(rng, -math.pi, math.pi))
    instruction = task_instruction(target_spec.name, recs[source].name, recs[goal].name)
    return SceneLayout(
        scene_id=f"{split}-{seed:06d}", split=split, seed=seed, rooms=rooms, walls=walls, doors=doors,
        receptacles=tuple(recs), objects=tuple(objects),
        episode=EpisodeLayout(target=0, source=source, goal=goal, instruction=instruction),
        robot_start=start)


def _components(mask: np.ndarray) -> tuple[int, np.ndarray]:
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    return int(n), labels


# ================================================================== the built scene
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

    def distance(self, point: Sequence[float]) -> float:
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
    category: str                       # "floor" | "wall" | "receptacle" | "object"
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
        self.wall_ids: list[int] = []
        self.receptacle_ids: list[int] = []
        self.object_ids: list[int] = []
        self.surfaces: dict[int, Surface] = {}
        self._build()
        ep = layout.episode
        tid, sid, gid = self.object_ids[ep.target], self.receptacle_ids[ep.source], self.receptacle_ids[ep.goal]
        self.episode = EpisodeSpec(tid, sid, gid, self.bodies[tid].name, self.bodies[sid].name,
                                   self.bodies[gid].name, ep.instruction)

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

    def by_name(self, name: str) -> BodyInfo:
        for b in self.bodies.values():
            if b.name == name:
                return b
        raise KeyError(name)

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
        for i, room in enumerate(lay.rooms):
            x0, y0, x1, y1 = room.bounds
            bid = _static_box(c, ((x0 + x1) / 2, (y0 + y1) / 2, -0.01), ((x1 - x0) / 2, (y1 - y0) / 2, 0.01),
                              room.floor_rgba)
            self.floor_ids.append(bid)
            self._add(bid, f"{room.name} floor", "floor", "floor", room.name)
        for i, w in enumerate(lay.walls):
            bid = _static_box(c, w.center, w.half, w.rgba)
            self.wall_ids.append(bid)
            self._add(bid, f"wall {i}", "wall", "wall")
        for r in lay.receptacles:
            bid = _build_receptacle(c, r)
            self.receptacle_ids.append(bid)
            self._add(bid, r.name, r.kind, "receptacle", r.room)
            x0, y0, x1, y1, z = r.surface_rect
            self.surfaces[bid] = Surface(bid, r.name, x0, y0, x1, y1, z)
        for o in lay.objects:
            spec = OBJECTS_BY_KEY[o.key]
            z_top = 0.0 if o.receptacle == FLOOR else self.surfaces[self.receptacle_ids[o.receptacle]].z
            bid = _build_object(c, spec, o.x, o.y, z_top, o.yaw)
            self.object_ids.append(bid)
            self._add(bid, o.name, o.key, "object")


def _body_aabb(client: int, body_id: int):
    lo, hi = p.getAABB(body_id, -1, physicsClientId=client)
    lo, hi = list(lo), list(hi)
    for j in range(p.getNumJoints(body_id, physicsClientId=client)):
        a, b = p.getAABB(body_id, j, physicsClientId=client)
        lo = [min(u, v) for u, v in zip(lo, a)]
        hi = [max(u, v) for u, v in zip(hi, b)]
    return lo, hi


def _static_box(client, center, half, rgba) -> int:
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=client)
    return p.createMultiBody(0, col, vis, basePosition=center, physicsClientId=client)


def _shape(client, part: Part, offset: bool = False) -> tuple[int, int]:
    """Collision and visual shape of `part` (placed at its offset when `offset`)."""
    frame = {"collisionFramePosition": part.pos} if offset else {}
    vframe = {"visualFramePosition": part.pos} if offset else {}
    if part.shape == "box":
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=part.size, physicsClientId=client, **frame)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=part.size, rgbaColor=part.rgba,
                                  physicsClientId=client, **vframe)
    else:
        r, hz = part.size
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=2 * hz, physicsClientId=client, **frame)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=2 * hz, rgbaColor=part.rgba,
                                  physicsClientId=client, **vframe)
    return col, vis


def _build_receptacle(client: int, r: ReceptacleLayout) -> int:
    """One static multibody: the first part is the base (its frame the receptacle origin on the
    floor), the others fixed links — so the whole receptacle has one body id in segmentation."""
    parts = r.design.parts
    base_col, base_vis = _shape(client, parts[0], offset=True)
    links = [_shape(client, part) for part in parts[1:]]
    n = len(links)
    return p.createMultiBody(
        baseMass=0, baseCollisionShapeIndex=base_col, baseVisualShapeIndex=base_vis,
        basePosition=(r.x, r.y, 0.0), baseOrientation=rpy_to_quat(0.0, 0.0, r.yaw),
        linkMasses=[0.0] * n, linkCollisionShapeIndices=[c for c, _ in links],
        linkVisualShapeIndices=[v for _, v in links],
        linkPositions=[part.pos for part in parts[1:]], linkOrientations=[(0, 0, 0, 1)] * n,
        linkInertialFramePositions=[(0, 0, 0)] * n, linkInertialFrameOrientations=[(0, 0, 0, 1)] * n,
        linkParentIndices=[0] * n, linkJointTypes=[p.JOINT_FIXED] * n, linkJointAxis=[(0, 0, 1)] * n,
        physicsClientId=client)


def _data_path(rel: str) -> str:
    return str(Path(pybullet_data.getDataPath()) / rel)


def _build_object(client: int, spec: ObjectSpec, x: float, y: float, z_surface: float, yaw: float) -> int:
    # orientation: resting rpy, then the random yaw about the world z
    q_rest = rpy_to_quat(*spec.rpy)
    q_yaw = rpy_to_quat(0.0, 0.0, yaw)
    _, orn = p.multiplyTransforms((0, 0, 0), q_yaw, (0, 0, 0), q_rest)
    if spec.source == "urdf":
        bid = p.loadURDF(_data_path(spec.file), basePosition=(x, y, z_surface + 0.5), baseOrientation=orn,
                         globalScaling=spec.scale, physicsClientId=client)
        if spec.rgba is not None:
            for j in range(-1, p.getNumJoints(bid, physicsClientId=client)):
                p.changeVisualShape(bid, j, rgbaColor=spec.rgba, physicsClientId=client)
    elif spec.source == "mesh":
        scale = [spec.scale] * 3
        col = p.createCollisionShape(p.GEOM_MESH, fileName=_data_path(spec.file), meshScale=scale,
                                     physicsClientId=client)
        vis = p.createVisualShape(p.GEOM_MESH, fileName=_data_path(spec.file), meshScale=scale,
                                  rgbaColor=spec.rgba, physicsClientId=client)
        bid = p.createMultiBody(spec.mass, col, vis, basePosition=(x, y, z_surface + 0.5), baseOrientation=orn,
                                physicsClientId=client)
    else:
        d = spec.dims
        if spec.shape == "sphere":
            col = p.createCollisionShape(p.GEOM_SPHERE, radius=d[0], physicsClientId=client)
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=d[0], rgbaColor=spec.rgba, physicsClientId=client)
        elif spec.shape == "box":
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=d, physicsClientId=client)
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=d, rgbaColor=spec.rgba, physicsClientId=client)
        else:
            geom = p.GEOM_CYLINDER if spec.shape == "cylinder" else p.GEOM_CAPSULE
            col = p.createCollisionShape(geom, radius=d[0], height=2 * d[1], physicsClientId=client)
            vis = p.createVisualShape(geom, radius=d[0], length=2 * d[1], rgbaColor=spec.rgba,
                                      physicsClientId=client)
        bid = p.createMultiBody(spec.mass, col, vis, basePosition=(x, y, z_surface + 0.5), baseOrientation=orn,
                                physicsClientId=client)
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


def build_scene(layout: SceneLayout, client: int | None = None) -> Scene:
    """Build `layout` into PyBullet client `client` (a new DIRECT client when None)."""
    if client is None:
        client = p.connect(p.DIRECT)
        p.setGravity(0, 0, -9.81, physicsClientId=client)
    return Scene(client, layout)


def make_scene(split: str, seed: int, client: int | None = None) -> Scene:
    """Scene `seed` of `split`, built (deterministic: same inputs, same layout and body ids in
    a fresh client)."""
    return build_scene(generate_layout(split, seed), client)
