"""What an export's scenes are made of, per split (stats.json ``scene_variety``).

Each episode record of a simulated log carries ``scene_assets`` (its layout id, its objects'
instances, categories and names, its receptacles' kinds and phrasings, its textures); the
export counts the distinct ones per split and how many of them both splits share. A held-out
test split shares no instance, texture or layout with train.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

FIELDS = ("object_categories", "object_instances", "object_names", "receptacle_categories",
          "receptacle_names", "textures", "layouts")
HELD_OUT = ("object_instances", "textures", "layouts")
"""What a test split must not share with train."""


class SceneVariety:
    """Distinct scene assets per split, filled one episode record at a time."""

    def __init__(self) -> None:
        self.by_split: dict[str, dict[str, set[str]]] = {}

    def add(self, split: str, assets: Mapping[str, Any] | None) -> None:
        """Count an episode's ``scene_assets`` (logs without them count nothing)."""
        if not isinstance(assets, Mapping):
            return
        sets = self.by_split.setdefault(str(split), {f: set() for f in FIELDS})
        for o in assets.get("objects") or ():
            sets["object_instances"].add(str(o.get("instance")))
            sets["object_categories"].add(str(o.get("category")))
            sets["object_names"].add(str(o.get("name")))
        for r in assets.get("receptacles") or ():
            sets["receptacle_categories"].add(str(r.get("kind")))
            sets["receptacle_names"].update(str(n) for n in r.get("names") or ())
        sets["textures"].update(str(t) for t in assets.get("textures") or ())
        if assets.get("layout"):
            sets["layouts"].add(str(assets["layout"]))

    def merge(self, other: SceneVariety) -> None:
        for split, sets in other.by_split.items():
            mine = self.by_split.setdefault(split, {f: set() for f in FIELDS})
            for f in FIELDS:
                mine[f] |= sets[f]

    def to_json(self) -> dict[str, Any]:
        """``{"splits": {split: {field: count}}, "train_test_overlap": {field: count}}``
        (the overlap only where both splits were exported)."""
        out: dict[str, Any] = {"splits": {s: {f: len(sets[f]) for f in FIELDS}
                                          for s, sets in sorted(self.by_split.items())}}
        if "train" in self.by_split and "test" in self.by_split:
            a, b = self.by_split["train"], self.by_split["test"]
            out["train_test_overlap"] = {f: len(a[f] & b[f]) for f in HELD_OUT}
        return out
