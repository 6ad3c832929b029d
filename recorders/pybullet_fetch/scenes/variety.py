"""Scene variety as a knob: how many kinds of receptacle and object a split draws from,
how much furniture a room holds and how many distractor objects a scene carries.

The defaults are the generator's own ranges, and with them every draw is the one it always
made: a default `Variety` gives, seed for seed, the scenes of before. Fewer kinds keep a
fixed prefix of the catalogue (receptacle kinds in `RECEPTACLE_KINDS` order, objects in
catalogue order), so a reduced set is the same set on every machine and every seed — the
paper's diversity ablation (same sample count, fewer objects / scenes) is one spec away.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from .catalogue import CATEGORIES, ObjectSpec, objects_of_split
from .designs import RECEPTACLE_KINDS

FURNITURE_PER_ROOM = (2, 3)        # receptacles drawn per room (inclusive)
DISTRACTORS = (2, 5)               # other objects on receptacles (inclusive)
FLOOR_DISTRACTORS = (1, 3)         # objects lying on open floor (inclusive)


class VarietyError(ValueError):
    """A variety knob out of range."""


def _pair(name: str, value: Any, lo: int) -> tuple[int, int]:
    try:
        a, b = (int(v) for v in value)
    except (TypeError, ValueError):
        raise VarietyError(f"{name} must be two integers [min, max], not {value!r}") from None
    if not lo <= a <= b:
        raise VarietyError(f"{name} must be [min, max] with {lo} <= min <= max, not [{a}, {b}]")
    return a, b


@dataclass(frozen=True)
class Variety:
    receptacle_kinds: int | None = None            # None: every kind
    object_kinds: int | None = None                # per split; None: every kind of the split
    furniture_per_room: tuple[int, int] = FURNITURE_PER_ROOM
    distractors: tuple[int, int] = DISTRACTORS
    floor_distractors: tuple[int, int] = FLOOR_DISTRACTORS

    def __post_init__(self) -> None:
        if self.receptacle_kinds is not None and not 3 <= self.receptacle_kinds <= len(RECEPTACLE_KINDS):
            raise VarietyError(f"receptacle_kinds must be 3 to {len(RECEPTACLE_KINDS)}, not {self.receptacle_kinds}")
        if self.object_kinds is not None and self.object_kinds < 2:
            raise VarietyError(f"object_kinds must be at least 2, not {self.object_kinds}")
        object.__setattr__(self, "furniture_per_room", _pair("furniture_per_room", self.furniture_per_room, 1))
        object.__setattr__(self, "distractors", _pair("distractors", self.distractors, 0))
        object.__setattr__(self, "floor_distractors", _pair("floor_distractors", self.floor_distractors, 0))

    @property
    def is_default(self) -> bool:
        return self == DEFAULT_VARIETY

    def to_json(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_json(cls, value: dict[str, Any]) -> Variety:
        unknown = sorted(set(value) - set(cls.__dataclass_fields__))
        if unknown:
            raise VarietyError(f"unknown variety knob(s): {', '.join(unknown)}")
        # JSON values, checked by __post_init__; lists become the tuples the knobs hold
        knobs: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
        return cls(**knobs)

    def receptacle_kind_set(self) -> frozenset[str] | None:
        return None if self.receptacle_kinds is None else frozenset(RECEPTACLE_KINDS[: self.receptacle_kinds])

    def objects(self, split: str) -> tuple[ObjectSpec, ...]:
        """The instances of `split` a scene draws from: those of the first `object_kinds`
        categories (catalogue order), or all."""
        specs = objects_of_split(split)
        if self.object_kinds is None:
            return specs
        if self.object_kinds > len(CATEGORIES):
            raise VarietyError(f"object_kinds {self.object_kinds}: the catalogue has {len(CATEGORIES)} object kinds")
        keep = {c.key for c in CATEGORIES[: self.object_kinds]}
        return tuple(s for s in specs if s.category in keep)


DEFAULT_VARIETY = Variety()
