"""Scene variety knobs: defaults draw exactly the scenes of before; reduced kinds and counts
are what the scenes hold; a non-default variety is part of the log's provenance."""

from __future__ import annotations

import hashlib
import json

import pytest

from recorders.pybullet_fetch.scenes import (RECEPTACLE_KINDS, Variety, VarietyError, generate_layout,
                                             objects_of_split)
from recorders.pybullet_fetch.scenes.layout import FLOOR

# Layout digests of these seeds as the generator drew them before the knobs existed.
PINNED = {("train", 0): "0c1018de0e4eff76", ("train", 7): "b745cd51caab3e55", ("train", 42): "46a4e85d63879d4f",
          ("test", 0): "184a1cfe91945a39", ("test", 1): "db89ff3ad1becdd3", ("test", 42): "c3964c346c618814"}


def _digest(layout) -> str:
    return hashlib.sha256(json.dumps(layout.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


@pytest.mark.parametrize("key", sorted(PINNED))
def test_default_variety_gives_the_same_scenes_as_before(key: tuple[str, int]) -> None:
    assert _digest(generate_layout(*key)) == PINNED[key]
    assert _digest(generate_layout(*key, Variety())) == PINNED[key]


def test_fewer_kinds_and_counts_are_what_the_scenes_hold() -> None:
    v = Variety(receptacle_kinds=8, object_kinds=3, furniture_per_room=(1, 2), distractors=(0, 1),
                floor_distractors=(0, 0))
    allowed_objects = {o.name for o in objects_of_split("train")[:3]}
    for seed in range(6):
        layout = generate_layout("train", seed, v)
        assert {r.kind for r in layout.receptacles} <= set(RECEPTACLE_KINDS[:8])
        assert {o.name for o in layout.objects} <= allowed_objects
        assert not [o for o in layout.objects if o.receptacle == FLOOR]
        on_receptacles = [o for o in layout.objects if o.receptacle != FLOOR]
        assert len(on_receptacles) <= 2                      # the target and at most one distractor
        for room in layout.rooms:
            assert sum(r.room == room.name for r in layout.receptacles) <= 2
    assert _digest(generate_layout("train", 0, v)) != PINNED[("train", 0)]


@pytest.mark.parametrize("kwargs", [{"receptacle_kinds": 2}, {"object_kinds": 1}, {"furniture_per_room": (3, 2)},
                                    {"distractors": (-1, 2)}, {"floor_distractors": "many"}])
def test_knobs_out_of_range_are_refused(kwargs: dict) -> None:
    with pytest.raises(VarietyError):
        Variety(**kwargs)


def test_variety_round_trips_and_names_unknown_knobs() -> None:
    v = Variety(object_kinds=4, distractors=(1, 2))
    assert Variety.from_json(json.loads(json.dumps(v.to_json()))) == v and not v.is_default and Variety().is_default
    with pytest.raises(VarietyError, match="colours"):
        Variety.from_json({"colours": 3})
    with pytest.raises(VarietyError, match="has 10"):
        Variety(object_kinds=11).objects("test")


def test_a_non_default_variety_is_in_the_episode_record(tmp_path) -> None:
    from owmm_logs.reader import EpisodeReader
    from owmm_logs.vlm import load_model
    from recorders.pybullet_fetch.agent_loop import record_episode
    v = Variety(object_kinds=3)
    record_episode("train", 2, load_model("oracle"), tmp_path / "v.mcap", max_steps=2, width=64, height=64, variety=v)
    record_episode("train", 2, load_model("oracle"), tmp_path / "d.mcap", max_steps=2, width=64, height=64)
    with EpisodeReader(tmp_path / "v.mcap") as r:
        assert r.episode.extra["variety"] == v.to_json()
    with EpisodeReader(tmp_path / "d.mcap") as r:
        assert "variety" not in r.episode.extra
