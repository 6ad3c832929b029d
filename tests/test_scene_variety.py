"""Scene variety knobs: defaults draw exactly the pinned scenes; reduced kinds and counts
are what the scenes hold; a non-default variety is part of the log's provenance."""

from __future__ import annotations

import hashlib
import json

import pytest

from recorders.pybullet_fetch.scenes import (
    CATEGORIES,
    RECEPTACLE_KINDS,
    Variety,
    VarietyError,
    generate_layout,
    objects_of_split,
)
from recorders.pybullet_fetch.scenes.layout import FLOOR

# Layout digests of these seeds as the generator draws them (the textured scenes of issue 26).
PINNED = {('train', 0): "26132cc46960c2b4", ('train', 7): "9771ff080ccfd767", ('train', 42): "6957154e379f4658", ('test', 0): "94a48f375991f9ea", ('test', 1): "0a5002454cb03b13", ('test', 42): "8b4ae3159580df0c"}


def _digest(layout) -> str:
    return hashlib.sha256(json.dumps(layout.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


@pytest.mark.parametrize("key", sorted(PINNED))
def test_default_variety_gives_the_pinned_scenes(key: tuple[str, int]) -> None:
    assert _digest(generate_layout(*key)) == PINNED[key]
    assert _digest(generate_layout(*key, Variety())) == PINNED[key]


def test_fewer_kinds_and_counts_are_what_the_scenes_hold() -> None:
    v = Variety(receptacle_kinds=8, object_kinds=3, furniture_per_room=(1, 2), distractors=(0, 1),
                floor_distractors=(0, 0))
    allowed = {c.key for c in CATEGORIES[:3]}
    allowed_objects = {o.key for o in objects_of_split("train") if o.category in allowed}
    for seed in range(6):
        layout = generate_layout("train", seed, v)
        assert {r.kind for r in layout.receptacles} <= set(RECEPTACLE_KINDS[:8])
        assert {o.key for o in layout.objects} <= allowed_objects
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
    with pytest.raises(VarietyError, match=f"has {len(CATEGORIES)}"):
        Variety(object_kinds=len(CATEGORIES) + 1).objects("test")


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
