"""Room and receptacle designs of the procedural homes.

A receptacle is built from primitive shapes (:class:`Part`) in its own frame; its
:class:`Design` (20 kinds: table, counter, shelf, sofa, bed, …) carries a top surface, a
placement rule and a descriptive name such as "white 2-seater sofa". A design function draws
its dimensions, colours and name from the scene's generator (:func:`draw`: rounded, so that
layouts compare and print exactly). Room types say which receptacle kinds a room may hold
and the colour of its floor.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Rgba = tuple[float, float, float, float]


def colour(r: float, g: float, b: float, a: float = 1.0) -> Rgba:
    return (r, g, b, a)


@dataclass(frozen=True)
class Finish:
    """What a part is made of: its base colour and the texture material that draws it."""
    rgba: Rgba
    material: str


def _finishes(material: str, table: dict[str, Rgba]) -> dict[str, Finish]:
    return {k: Finish(v, material) for k, v in table.items()}


WOODS = _finishes("wood", {"oak": colour(0.72, 0.53, 0.33), "walnut": colour(0.42, 0.27, 0.16), "pine": colour(0.86, 0.72, 0.50),
         "cherry": colour(0.58, 0.25, 0.16), "white": colour(0.92, 0.92, 0.90), "black": colour(0.13, 0.13, 0.14),
         "gray": colour(0.52, 0.53, 0.55)})
FABRICS = _finishes("fabric", {"gray": colour(0.50, 0.51, 0.53), "blue": colour(0.20, 0.30, 0.60), "beige": colour(0.85, 0.78, 0.62),
           "green": colour(0.30, 0.50, 0.32), "red": colour(0.62, 0.16, 0.15), "white": colour(0.93, 0.93, 0.91),
           })
FABRICS["brown leather"] = Finish(colour(0.40, 0.23, 0.13), "leather")
STONES = _finishes("stone", {"marble": colour(0.90, 0.90, 0.87), "granite": colour(0.33, 0.33, 0.35), "white": colour(0.95, 0.95, 0.95),
          "black": colour(0.10, 0.10, 0.11), "sand-colored": colour(0.82, 0.74, 0.58)})
SHEETS = _finishes("fabric", {"blue": colour(0.30, 0.45, 0.75), "white": colour(0.95, 0.95, 0.95), "gray": colour(0.6, 0.6, 0.62),
          "green": colour(0.45, 0.65, 0.45), "pink": colour(0.90, 0.62, 0.70)})
DARK = Finish(colour(0.08, 0.08, 0.09), "painted")
METAL = Finish(colour(0.70, 0.71, 0.73), "metal")
LINEN = Finish(colour(0.95, 0.95, 0.93), "fabric")
PILLOW = Finish(colour(0.97, 0.97, 0.97), "fabric")


def _darker(c: Finish, f: float = 0.75) -> Finish:
    r = c.rgba
    return Finish((r[0] * f, r[1] * f, r[2] * f, r[3]), c.material)


@dataclass(frozen=True)
class Part:
    """One primitive of a receptacle, in its local frame (origin on the floor at the centre
    of the footprint, +x = the front, the side facing the room)."""
    shape: str                                  # "box" | "cylinder"
    size: tuple[float, ...]                     # box: half extents; cylinder: (radius, half length)
    pos: tuple[float, float, float]
    rgba: Rgba
    material: str = "painted"                   # a texture material (`textures.MATERIALS`)


@dataclass(frozen=True)
class Design:
    kind: str
    name: str
    parts: tuple[Part, ...]
    half: tuple[float, float]                   # footprint half extents (x = depth, y = width)
    height: float                               # overall height
    surface: tuple[float, float, float, float, float]   # local (cx, cy, hx, hy, z) of the top
    placement: str                              # "wall" | "centre" | "any"

    @property
    def noun(self) -> str:
        """What the receptacle is called without its attributes ("coffee table")."""
        return self.kind.replace("_", " ")


def _box(x, y, z, hx, hy, hz, f: Finish) -> Part:
    return Part("box", (hx, hy, hz), (x, y, z), f.rgba, f.material)


def _cyl(x, y, z, r, hz, f: Finish) -> Part:
    return Part("cylinder", (r, hz), (x, y, z), f.rgba, f.material)


def _pick(rng: np.random.Generator, table: dict[str, Finish]) -> tuple[str, Finish]:
    key = list(table)[int(rng.integers(len(table)))]
    return key, table[key]


def draw(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A uniform draw from [lo, hi), rounded to 3 decimals (mm, mrad)."""
    return float(round(rng.uniform(lo, hi), 3))


def _legs(hx, hy, h, t, inset, rgba) -> list[Part]:
    return [_box(sx * (hx - inset), sy * (hy - inset), h / 2, t, t, h / 2, rgba)
            for sx in (-1, 1) for sy in (-1, 1)]


def _design_table(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = draw(rng, 0.8, 0.95), draw(rng, 1.2, 1.7), draw(rng, 0.73, 0.78)
    parts = [_box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)] + _legs(d / 2, w / 2, h - 0.04, 0.025, 0.07, _darker(c))
    return Design("table", f"{wood} dining table", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.04, w / 2 - 0.04, h), "centre")


def _design_counter(rng):
    stone, c = _pick(rng, STONES)
    wood, body = _pick(rng, WOODS)
    d, w, h = 0.6, draw(rng, 1.4, 2.2), 0.92
    parts = [_box(-0.01, 0, (h - 0.04) / 2, d / 2 - 0.01, w / 2, (h - 0.04) / 2, body),
             _box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)]
    n = max(2, int(w / 0.55))
    for i in range(1, n):
        parts.append(_box(d / 2 - 0.015, -w / 2 + i * w / n, 0.45, 0.006, 0.006, 0.36, _darker(body, 0.6)))
    return Design("counter", f"{stone} kitchen counter", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


def _design_shelf(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.36, draw(rng, 0.8, 1.2), draw(rng, 0.85, 1.05)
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
    d, w = 2.0, draw(rng, 1.4, 1.7)
    parts = [_box(0, 0, 0.15, d / 2, w / 2, 0.15, wc),
             _box(0.01, 0, 0.4, d / 2 - 0.03, w / 2 - 0.03, 0.1, LINEN),
             _box(0.2, 0, 0.505, d / 2 - 0.22, w / 2 - 0.02, 0.006, c),
             _box(-d / 2 + 0.04, 0, 0.5, 0.04, w / 2, 0.5, _darker(wc)),
             _box(-d / 2 + 0.3, 0, 0.55, 0.15, w / 2 - 0.2, 0.05, PILLOW)]
    size = "queen" if w >= 1.55 else "double"
    return Design("bed", f"{size} bed with {sheet} sheets", tuple(parts), (d / 2, w / 2), 1.0,
                  (0.25, 0, d / 2 - 0.3, w / 2 - 0.08, 0.51), "wall")


def _design_cabinet(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.45, draw(rng, 0.6, 1.0), draw(rng, 0.8, 0.95)
    parts = [_box(0, 0, h / 2, d / 2, w / 2, h / 2, c)]
    for sy in (-1, 1):
        parts.append(_box(d / 2 + 0.005, sy * w / 4, h / 2, 0.005, w / 4 - 0.02, h / 2 - 0.05, _darker(c, 0.85)))
        parts.append(_box(d / 2 + 0.015, sy * 0.04, h * 0.6, 0.01, 0.01, 0.06, METAL))
    return Design("cabinet", f"{wood} storage cabinet", tuple(parts), (d / 2 + 0.02, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


def _design_desk(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.65, draw(rng, 1.1, 1.5), 0.75
    parts = [_box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)]
    parts += [_box(0, sy * (w / 2 - 0.02), (h - 0.04) / 2, d / 2 - 0.02, 0.02, (h - 0.04) / 2, _darker(c))
              for sy in (-1, 1)]
    parts.append(_box(-d / 2 + 0.03, 0, h * 0.6, 0.01, w / 2 - 0.04, h * 0.25, _darker(c)))
    return Design("desk", f"{wood} office desk", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


def _design_stool(rng):
    wood, c = _pick(rng, WOODS)
    r, h = 0.18, draw(rng, 0.62, 0.75)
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
    d, w, h = 0.5, draw(rng, 1.0, 1.4), draw(rng, 0.8, 1.0)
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
    d, w, h = 0.4, 0.45, draw(rng, 0.52, 0.6)
    parts = [_box(0, 0, h / 2, d / 2, w / 2, h / 2, c),
             _box(d / 2 + 0.005, 0, h * 0.72, 0.005, w / 2 - 0.03, h * 0.14, _darker(c, 0.85)),
             _box(d / 2 + 0.015, 0, h * 0.72, 0.01, 0.04, 0.01, METAL)]
    return Design("nightstand", f"{wood} nightstand", tuple(parts), (d / 2 + 0.02, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "wall")


def _design_bench(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.4, draw(rng, 1.2, 1.6), 0.46
    parts = [_box(0, 0, h - 0.025, d / 2, w / 2, 0.025, c)]
    parts += [_box(0, sy * (w / 2 - 0.1), (h - 0.05) / 2, d / 2 - 0.03, 0.025, (h - 0.05) / 2, _darker(c))
              for sy in (-1, 1)]
    return Design("bench", f"{wood} bench", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "any")


def _design_tv_stand(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.45, draw(rng, 1.4, 1.8), draw(rng, 0.45, 0.55)
    parts = [_box(0, 0, h / 2, d / 2, w / 2, h / 2, c),
             _box(d / 2 + 0.005, 0, h / 2, 0.005, w / 2 - 0.04, h / 2 - 0.05, _darker(c, 0.8)),
             _box(-d / 2 + 0.08, 0, h + 0.04, 0.04, 0.12, 0.04, DARK),
             _box(-d / 2 + 0.08, 0, h + 0.4, 0.02, 0.55, 0.32, DARK)]
    return Design("tv_stand", f"{wood} tv stand", tuple(parts), (d / 2 + 0.02, w / 2), h + 0.72,
                  (0.06, 0, d / 2 - 0.1, w / 2 - 0.03, h), "wall")


def _design_coffee_table(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = draw(rng, 0.55, 0.7), draw(rng, 1.0, 1.3), draw(rng, 0.4, 0.46)
    parts = [_box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)] + _legs(d / 2, w / 2, h - 0.04, 0.025, 0.05, _darker(c))
    parts.append(_box(0, 0, 0.1, d / 2 - 0.05, w / 2 - 0.05, 0.01, _darker(c)))
    return Design("coffee_table", f"{wood} coffee table", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.03, w / 2 - 0.03, h), "centre")


def _design_kitchen_island(rng):
    stone, c = _pick(rng, STONES)
    wood, body = _pick(rng, WOODS)
    d, w, h = draw(rng, 0.85, 1.0), draw(rng, 1.5, 2.0), 0.92
    parts = [_box(0, 0, (h - 0.04) / 2, d / 2 - 0.08, w / 2 - 0.08, (h - 0.04) / 2, body),
             _box(0, 0, h - 0.02, d / 2, w / 2, 0.02, c)]
    return Design("kitchen_island", f"{stone} kitchen island", tuple(parts), (d / 2, w / 2), h,
                  (0, 0, d / 2 - 0.04, w / 2 - 0.04, h), "centre")


_BOOK_COLOURS = tuple(Finish(c, "paper") for c in (
    colour(0.7, 0.1, 0.1), colour(0.1, 0.3, 0.6), colour(0.9, 0.8, 0.2), colour(0.2, 0.5, 0.3),
    colour(0.9, 0.9, 0.85), colour(0.3, 0.2, 0.4)))


def _design_bookcase(rng):
    wood, c = _pick(rng, WOODS)
    d, w, h = 0.34, draw(rng, 0.8, 1.0), draw(rng, 1.1, 1.3)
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
    r, h = 0.25, draw(rng, 0.55, 0.65)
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
    d, w, h = 0.45, draw(rng, 1.4, 1.8), draw(rng, 0.78, 0.85)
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
#: Room type → the floors it may have (drawn per scene).
FLOOR_FINISHES: dict[str, tuple[Finish, ...]] = {
    "kitchen": (Finish(colour(0.85, 0.85, 0.82), "tiles"), Finish(colour(0.72, 0.66, 0.56), "tiles"),
                Finish(colour(0.55, 0.56, 0.58), "stone"), Finish(colour(0.80, 0.72, 0.60), "tiles")),
    "living room": (Finish(colour(0.62, 0.47, 0.32), "wood"), Finish(colour(0.45, 0.30, 0.18), "wood"),
                    Finish(colour(0.70, 0.66, 0.58), "carpet"), Finish(colour(0.50, 0.52, 0.55), "carpet")),
    "bedroom": (Finish(colour(0.70, 0.60, 0.50), "carpet"), Finish(colour(0.60, 0.62, 0.70), "carpet"),
                Finish(colour(0.76, 0.60, 0.42), "wood")),
    "office": (Finish(colour(0.45, 0.47, 0.50), "carpet"), Finish(colour(0.35, 0.40, 0.52), "carpet"),
               Finish(colour(0.66, 0.52, 0.36), "wood")),
    "dining room": (Finish(colour(0.55, 0.40, 0.28), "wood"), Finish(colour(0.78, 0.74, 0.68), "tiles"),
                    Finish(colour(0.70, 0.52, 0.34), "wood")),
}
#: The walls a scene may have (one drawn per scene).
WALL_FINISHES: tuple[Finish, ...] = (
    Finish(colour(0.93, 0.91, 0.86), "plaster"), Finish(colour(0.85, 0.88, 0.90), "painted"),
    Finish(colour(0.90, 0.86, 0.80), "plaster"), Finish(colour(0.86, 0.90, 0.84), "painted"),
    Finish(colour(0.80, 0.74, 0.66), "plaster"), Finish(colour(0.74, 0.80, 0.86), "plaster"),
    Finish(colour(0.93, 0.89, 0.78), "painted"))
CEILING = Finish(colour(0.96, 0.96, 0.95), "plaster")
