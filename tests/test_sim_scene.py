"""Procedural scenes: determinism, splits, catalogues, structure and the episode spec."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from recorders.pybullet_fetch.scenes import (
    CATEGORIES,
    DOOR_WIDTH_RANGE,
    OBJECT_CATALOGUE,
    RECEPTACLE_DESIGNS,
    RECEPTACLE_KINDS,
    ReceptacleLayout,
    build_object,
    build_receptacle,
    generate_layout,
    make_scene,
)


@pytest.fixture()
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def test_same_seed_same_scene_and_different_seeds_differ():
    a, b = generate_layout("train", 12), generate_layout("train", 12)
    assert a == b and a.to_dict() == b.to_dict()
    dicts = [generate_layout("train", s).to_dict() for s in range(6)]
    for i in range(len(dicts)):
        for j in range(i + 1, len(dicts)):
            assert dicts[i] != dicts[j]
    # the splits draw from disjoint streams: the same number gives another scene
    assert generate_layout("test", 12).to_dict()["receptacles"] != a.to_dict()["receptacles"]
    assert generate_layout("test", 12).scene_id == "test-000012"


def test_built_scene_is_deterministic():
    def describe(scene):
        return [(i, b.name, b.kind, b.category, np.round(b.pose, 6).tolist(), np.round(b.aabb, 6).tolist())
                for i, b in sorted(scene.bodies.items())]
    s1 = make_scene("train", 4)
    s2 = make_scene("train", 4)
    try:
        assert describe(s1) == describe(s2)
        assert s1.episode == s2.episode
    finally:
        p.disconnect(s1.client)
        p.disconnect(s2.client)


def test_catalogues_are_large_enough_and_instances_differ():
    assert len(RECEPTACLE_KINDS) >= 15
    assert len(CATEGORIES) >= 30
    by_cat: dict[str, list] = {}
    for o in OBJECT_CATALOGUE:
        by_cat.setdefault(o.category, []).append(o)
    assert set(by_cat) == {c.key for c in CATEGORIES}
    for cat, insts in by_cat.items():
        assert len(insts) >= 3, cat
        looks = {(o.material, o.colour, o.pattern, o.size_word) for o in insts}
        assert len(looks) >= min(3, len(insts)), cat                   # instances look different
    rng = np.random.default_rng(0)
    for kind, design in RECEPTACLE_DESIGNS.items():
        d = design(rng)
        assert d.kind == kind and len(d.name.split()) >= 2
        assert 0.3 < d.surface[4] < 1.35                       # a top the arm can reach
        assert d.parts


def test_every_receptacle_kind_and_object_builds(client):
    rng = np.random.default_rng(1)
    for k, kind in enumerate(RECEPTACLE_KINDS):
        d = RECEPTACLE_DESIGNS[kind](rng)
        lay = ReceptacleLayout(d, d.name, "test room", 3.0 * k, 0.0, 0.0)
        bid = build_receptacle(client, lay)
        lo, hi = np.array(p.getAABB(bid, -1, physicsClientId=client))
        assert bid >= 0 and lo[2] >= -1e-3
    for k, spec in enumerate(OBJECT_CATALOGUE):
        bid = build_object(client, spec, 3.0 * k, 10.0, 0.5, 0.3)
        lo, hi = np.array(p.getAABB(bid, -1, physicsClientId=client))
        size = hi - lo
        assert lo[2] == pytest.approx(0.5, abs=0.01), spec.key             # rests on the surface
        assert (size > 0.004).all() and (size < 0.35).all(), (spec.key, size)
        assert max(size[:2]) / 2 < spec.radius * 1.6 + 0.02, spec.key       # spacing bound holds


@pytest.mark.parametrize("split,seed", [("train", 0), ("train", 7), ("test", 3)])
def test_scene_structure_and_episode(split, seed):
    scene = make_scene(split, seed)
    try:
        lay = scene.layout
        assert 2 <= len(lay.rooms) <= 4
        assert lay.doors and all(DOOR_WIDTH_RANGE[0] <= d.width <= DOOR_WIDTH_RANGE[1] for d in lay.doors)
        for d in lay.doors:   # a doorway is a gap: no wall covers its centre
            for w in lay.walls:
                x0, y0, _, x1, y1, _ = w.aabb
                assert not (x0 - 1e-9 <= d.center[0] <= x1 + 1e-9 and y0 - 1e-9 <= d.center[1] <= y1 + 1e-9)
        names = [b.name for b in scene.receptacles()]
        assert len(names) >= 3 and len(names) == len(set(names))
        ep = scene.episode
        assert ep.source_receptacle_id != ep.goal_receptacle_id
        assert ep.instruction == f"Move {ep.object_name} from the {ep.source_name} to the {ep.goal_name}."
        # the target lies on the source receptacle's top surface
        lo, hi = scene.aabb(ep.target_object_id)
        src = scene.surfaces[ep.source_receptacle_id]
        assert lo[2] == pytest.approx(src.z, abs=0.01)
        assert src.contains(*(lo[:2] + hi[:2]) / 2)
        assert scene.surface_below(*scene.position(ep.target_object_id)[:2])[0] == ep.source_receptacle_id
        # bodies know their kind, pose and AABB
        for b in scene.bodies.values():
            assert b.pose.shape == (4, 4) and len(b.aabb) == 2 and b.category in ("floor", "ceiling", "wall", "receptacle", "object")
        assert {scene.bodies[i].kind for i in scene.receptacle_ids} <= set(RECEPTACLE_KINDS)
        # the robot starts in free space, inside a room
        x, y, _ = scene.robot_start
        assert any(r.bounds[0] < x < r.bounds[2] and r.bounds[1] < y < r.bounds[3] for r in lay.rooms)
        assert scene.occupancy().inflated_free(0.3)[scene.occupancy().world_to_cell(x, y)]
    finally:
        p.disconnect(scene.client)


def test_scenes_vary_in_layout_and_content():
    kinds, rooms, objects = set(), set(), set()
    for seed in range(25):
        lay = generate_layout("train", seed)
        kinds |= {r.kind for r in lay.receptacles}
        rooms.add(len(lay.rooms))
        objects |= {o.key for o in lay.objects}
    assert rooms == {2, 3, 4}
    assert len(kinds) >= 15
    assert len(objects) >= 20
    assert all(math.isfinite(v) for v in generate_layout("train", 1).robot_start)
