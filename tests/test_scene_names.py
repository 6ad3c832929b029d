"""Scenes a model has to look at: names that need the picture, look-alikes beside the target,
receptacle phrasings, held-out splits, lighting, and the same pixels for the same seed.

The layout seeds were drawn at random when this test was written (from 60989 and 60025), not
tuned on."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from owmm_logs.vlm.baseline import colour_word
from recorders.pybullet_fetch.scenes import (
    FLOOR,
    OBJECTS_BY_KEY,
    generate_layout,
    make_scene,
    objects_of_split,
    scene_assets,
)
from recorders.pybullet_fetch.scenes.catalogue import COLOURS
from recorders.pybullet_fetch.scenes.layout import ROBOT_RADIUS
from recorders.pybullet_fetch.scenes.naming import COLOUR_UP_FRONT

SEEDS = {"train": range(60989, 61029), "test": range(60025, 60065)}


def _layouts(split: str) -> list:
    return [generate_layout(split, s) for s in SEEDS[split]]


@pytest.fixture(scope="module")
def layouts() -> dict[str, list]:
    return {split: _layouts(split) for split in SEEDS}


def _words(name: str) -> set[str]:
    return set(name.split())


@pytest.mark.parametrize("split", sorted(SEEDS))
def test_each_name_picks_out_one_object_of_its_scene(layouts, split: str) -> None:
    for lay in layouts[split]:
        names = [o.name for o in lay.objects]
        assert len(names) == len(set(names)), lay.scene_id
        for o in lay.objects:
            spec = OBJECTS_BY_KEY[o.key]
            assert o.name.endswith(spec.noun), (o.name, spec.noun)
            said = _words(o.name[: -len(spec.noun)])
            for other in lay.objects:
                if other is o or OBJECTS_BY_KEY[other.key].noun != spec.noun:
                    continue
                x = OBJECTS_BY_KEY[other.key]
                theirs = {x.size_word or "medium-sized", x.colour, x.pattern_word or "plain", x.material} - {""}
                assert not said <= theirs, (lay.scene_id, o.name, other.key)   # some word is not theirs


@pytest.mark.parametrize("split", sorted(SEEDS))
def test_the_target_has_look_alikes_and_its_colour_is_said_only_sometimes(layouts, split: str) -> None:
    said_colour = 0
    for lay in layouts[split]:
        target = OBJECTS_BY_KEY[lay.objects[0].key]
        others = [OBJECTS_BY_KEY[o.key] for o in lay.objects[1:]]
        assert any(o.category == target.category for o in others), lay.scene_id
        assert any(o.colour == target.colour and o.category != target.category for o in others) or \
            not [s for s in objects_of_split(split) if s.colour == target.colour and s.category != target.category]
        name = lay.objects[0].name
        if target.colour in _words(name[: -len(target.noun)]):     # (an orange is not named by its colour)
            said_colour += 1
            t = lay.objects[0]
            # a colour said up front always has another object of that colour beside the target
            # (or the name needed it: the same-category look-alike differs in nothing else)
            beside = [o for o in lay.objects[1:] if OBJECTS_BY_KEY[o.key].colour == target.colour
                      and o.receptacle == t.receptacle and math.hypot(o.x - t.x, o.y - t.y) < 0.7]
            alike = [OBJECTS_BY_KEY[o.key] for o in lay.objects[1:] if OBJECTS_BY_KEY[o.key].category == target.category]
            needed = any((a.material, a.pattern, a.size_word) == (target.material, target.pattern, target.size_word)
                         for a in alike)
            assert beside or needed, (lay.scene_id, lay.episode.instruction)
    share = said_colour / len(layouts[split])
    assert 0.05 <= share <= 2 * COLOUR_UP_FRONT, share


def test_names_are_not_mostly_colours(layouts) -> None:
    names = [o.name for split in SEEDS for lay in layouts[split] for o in lay.objects]
    with_colour = sum(colour_word(n) is not None for n in names)
    assert with_colour / len(names) < 0.5
    assert set(COLOURS) >= {w for n in names if (w := colour_word(n))}


@pytest.mark.parametrize("split", sorted(SEEDS))
def test_receptacles_have_unique_phrasings_and_the_task_uses_them(layouts, split: str) -> None:
    several = total = 0
    for lay in layouts[split]:
        seen: set[str] = set()
        for r in lay.receptacles:
            assert r.names and r.name == r.names[0]
            assert not seen & set(r.names), (lay.scene_id, r.names)
            seen |= set(r.names)
            several += len(r.names) >= 2
            total += 1
        ep = lay.episode
        assert ep.source_phrase in lay.receptacles[ep.source].names
        assert ep.goal_phrase in lay.receptacles[ep.goal].names
        assert ep.instruction == f"Move {lay.objects[0].name} from the {ep.source_phrase} to the {ep.goal_phrase}."
    assert several / total >= 0.8


def test_splits_hold_out_instances_textures_and_layouts(layouts) -> None:
    inst = {s: {o.key for lay in layouts[s] for o in lay.objects} for s in SEEDS}
    assert not inst["train"] & inst["test"]
    # the catalogue itself: each instance in exactly one split, and no third split
    train, test = ({o.key for o in objects_of_split(s)} for s in ("train", "test"))
    assert not train & test and train | test == set(OBJECTS_BY_KEY)
    with pytest.raises(ValueError):
        generate_layout("val", 0)
    for s in SEEDS:
        assert inst[s] <= {o.key for o in objects_of_split(s)}
        for lay in layouts[s]:
            seeds = [lay.wall_seed, lay.ceiling_seed, *(r.floor_seed for r in lay.rooms),
                     *(r.texture_seed for r in lay.receptacles)]
            assert all(t % 2 == ("train", "test").index(s) for t in seeds), lay.scene_id
    # categories are shared: a held-out instance is a new object of a kind seen in training
    cats = {s: {OBJECTS_BY_KEY[k].category for k in inst[s]} for s in SEEDS}
    assert len(cats["train"] & cats["test"]) >= 20


def test_light_varies_between_scenes(layouts) -> None:
    lights = {lay.lighting for s in SEEDS for lay in layouts[s]}
    assert len(lights) == sum(len(v) for v in layouts.values())
    for light in lights:
        assert light.direction[2] > 0.5                 # from above
        assert 0.5 <= light.ambient <= 0.8 and 0.3 <= light.diffuse <= 0.6


def test_floor_objects_stand_apart_and_clear_of_the_robot_s_start(layouts) -> None:
    """The target and its look-alikes are on receptacles; the floor distractors lie ≥ 1 m
    from one another and leave the robot room to start (see `layout.generate_layout`)."""
    floors = 0
    for s in SEEDS:
        for lay in layouts[s]:
            assert lay.objects[0].receptacle != FLOOR
            on_floor = [(o.x, o.y) for o in lay.objects if o.receptacle == FLOOR]
            floors += len(on_floor)
            for i, a in enumerate(on_floor):
                assert all(math.dist(a, b) >= 1.0 for b in on_floor[i + 1:]), lay.scene_id
                assert math.dist(a, lay.robot_start[:2]) >= ROBOT_RADIUS + 0.3 - 0.03, lay.scene_id
    assert floors >= 10                                  # there are floor distractors to check


def _render(split: str, seed: int) -> tuple[bytes, dict]:
    scene = make_scene(split, seed)
    try:
        x, y, yaw = scene.robot_start
        view = p.computeViewMatrix((x, y, 1.1), (x + math.cos(yaw), y + math.sin(yaw), 0.8), (0, 0, 1),
                                   physicsClientId=scene.client)
        proj = p.computeProjectionMatrixFOV(90, 1.0, 0.05, 20.0, physicsClientId=scene.client)
        _, _, rgba, _, _ = p.getCameraImage(96, 96, view, proj, renderer=p.ER_TINY_RENDERER,
                                            physicsClientId=scene.client)
        return np.asarray(rgba, np.uint8).tobytes(), scene_assets(scene)
    finally:
        p.disconnect(scene.client)


def test_same_seed_same_pixels_from_a_fresh_asset_cache(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path / "a"))
    first, assets = _render("test", 60025)
    monkeypatch.setenv("OWMM_CACHE_DIR", str(tmp_path / "b"))
    second, again = _render("test", 60025)
    assert first == second and assets == again
    assert len(assets["textures"]) >= 8                  # floors, walls, ceiling, furniture, objects
    pixels = np.frombuffer(first, np.uint8).reshape(96, 96, 4)[:, :, :3].astype(float)
    assert pixels.std() > 10                             # not a flat picture
    other, other_assets = _render("train", 60989)
    assert not set(assets["textures"]) & set(other_assets["textures"])
