"""The steps of the seeded scene layout (recorders/pybullet_fetch/scenes/layout.py), each on
its own: the rooms' grid, the receptacles' spots and names, the navigability tests, the
objects, their names and the robot's start. (That the whole draws exactly as before is
pinned by tests/test_sim_scene.py and tests/test_scene_variety.py.)"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from recorders.pybullet_fetch.occupancy import OccupancyGrid
from recorders.pybullet_fetch.scenes import layout as L
from recorders.pybullet_fetch.scenes.designs import (
    RECEPTACLE_DESIGNS,
    ROOM_TYPES,
    Design,
)
from recorders.pybullet_fetch.scenes.variety import DEFAULT_VARIETY, Variety


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _room(name: str = "kitchen", bounds: tuple[float, float, float, float] = (0.0, 0.0, 4.0, 5.0)) -> L.RoomLayout:
    return L.RoomLayout(name, bounds, L.FLOOR_FINISHES[name][0], 0)


def _design(kind: str = "table", **changes: Any) -> Design:
    """A drawn design of `kind` with the fields a test sets."""
    return replace(RECEPTACLE_DESIGNS[kind](_rng(1)), **changes)


def _inside(fp: tuple[float, float, float, float], rect: tuple[float, float, float, float], margin: float) -> bool:
    return (fp[0] >= rect[0] + margin - 1e-9 and fp[1] >= rect[1] + margin - 1e-9
            and fp[2] <= rect[2] - margin + 1e-9 and fp[3] <= rect[3] - margin + 1e-9)


# --- rooms ------------------------------------------------------------------------------------
def test_cell_edges_start_at_zero_and_step_by_a_cell_size() -> None:
    edges = L._cell_edges(_rng(), 3)
    assert len(edges) == 4 and edges[0] == 0.0
    lo, hi = L.CELL_SIZE_RANGE
    assert all(lo - 1e-3 <= b - a <= hi + 1e-3 for a, b in zip(edges, edges[1:]))


@pytest.mark.parametrize("seed", range(8))
def test_draw_cells_gives_connected_rooms_on_the_grid_and_its_edges(seed: int) -> None:
    cells, xs, ys = L._draw_cells(_rng(seed))
    assert 2 <= len(cells) <= 4 and len(set(cells)) == len(cells)
    assert all(0 <= r < 2 and 0 <= c < 3 for r, c in cells)
    assert len(xs) == 2 + max(c for _, c in cells) and len(ys) == 2 + max(r for r, _ in cells)
    for cell in cells[1:]:     # every room touches another one
        assert any(abs(cell[0] - o[0]) + abs(cell[1] - o[1]) == 1 for o in cells if o != cell)


def test_draw_rooms_gives_each_cell_a_room_of_its_own_type() -> None:
    cells, xs, ys = [(0, 0), (0, 1), (1, 1)], [0.0, 4.0, 8.5], [0.0, 4.2, 9.0]
    rooms = L._draw_rooms(_rng(), "train", cells, xs, ys)
    assert [r.bounds for r in rooms] == [(0.0, 0.0, 4.0, 4.2), (4.0, 0.0, 8.5, 4.2), (4.0, 4.2, 8.5, 9.0)]
    assert len({r.name for r in rooms}) == 3 and all(r.name in ROOM_TYPES for r in rooms)
    assert all(r.floor in L.FLOOR_FINISHES[r.name] and r.floor_seed % 2 == 0 for r in rooms)   # train: even


# --- receptacles ------------------------------------------------------------------------------
def test_door_keepouts_cover_both_sides_of_each_doorway() -> None:
    along_x = L._door_keepouts([L.DoorLayout((2.0, 0.0), "x", 1.0)])
    along_y = L._door_keepouts([L.DoorLayout((0.0, 2.0), "y", 1.0)])
    assert along_x == [pytest.approx((1.25, -1.1, 2.75, 1.1))]
    assert along_y == [pytest.approx((-1.1, 1.25, 1.1, 2.75))]


def test_interior_is_the_floor_inside_the_walls() -> None:
    t = L.WALL_THICKNESS / 2
    assert L._interior(_room()) == pytest.approx((t, t, 4.0 - t, 5.0 - t))


def test_room_kinds_are_distinct_allowed_kinds_of_the_room() -> None:
    variety = Variety(receptacle_kinds=5, furniture_per_room=(2, 3))
    allowed = variety.receptacle_kind_set()
    assert allowed is not None
    for seed in range(10):
        kinds = L._room_kinds(_rng(seed), _room("living room"), DEFAULT_VARIETY)
        assert len(set(kinds)) == len(kinds) and set(kinds) <= set(ROOM_TYPES["living room"])
        limited = L._room_kinds(_rng(seed), _room("kitchen"), variety)
        assert set(limited) <= allowed & set(ROOM_TYPES["kitchen"]) and len(limited) <= 3


def test_named_design_redraws_then_qualifies_a_taken_name(monkeypatch: pytest.MonkeyPatch) -> None:
    fixed = _design("table", name="oak table")
    monkeypatch.setitem(RECEPTACLE_DESIGNS, "table", lambda rng: fixed)
    assert L._named_design(_rng(), "table", _room(), set()) == (fixed, "oak table")
    assert L._named_design(_rng(), "table", _room(), {"oak table"}) == (fixed, "oak table in the kitchen")
    assert L._named_design(_rng(), "table", _room(), {"oak table", "oak table in the kitchen"}) is None


def test_wall_spots_stand_against_a_wall_inside_the_room() -> None:
    inner = L._interior(_room())
    design = _design("cabinet")
    spots = [L._wall_spot(_rng(seed), design, inner) for seed in range(30)]
    assert any(s is not None for s in spots)
    for spot in filter(None, spots):
        x, y, yaw = spot
        fp = L.ReceptacleLayout(design, "c", "kitchen", x, y, yaw).footprint
        assert _inside(fp, inner, 0.0)
        assert min(fp[0] - inner[0], fp[1] - inner[1], inner[2] - fp[2], inner[3] - fp[3]) == pytest.approx(0.01)
    assert L._wall_spot(_rng(), _design("cabinet", half=(0.3, 9.0)), inner) is None   # wider than any wall


def test_centre_spots_keep_0_9_m_from_the_walls_or_do_not_exist() -> None:
    inner = L._interior(_room())
    design = _design("table")
    for seed in range(20):
        spot = L._centre_spot(_rng(seed), design, inner)
        assert spot is not None
        fp = L.ReceptacleLayout(design, "t", "kitchen", *spot).footprint
        assert _inside(fp, inner, 0.9)
    assert L._centre_spot(_rng(), design, (0.0, 0.0, 1.5, 1.5)) is None


def test_spot_follows_the_design_placement_rule() -> None:
    inner = L._interior(_room())
    centre, wall = _design("table", placement="centre"), _design("table", placement="wall")
    assert L._spot(_rng(3), centre, inner) == L._centre_spot(_rng(3), centre, inner)
    assert L._spot(_rng(3), wall, inner) == L._wall_spot(_rng(3), wall, inner)
    anywhere = _design("table", placement="any")
    rng = _rng(3)
    first = rng.random()                                       # "any" draws the mode first
    expect = (L._wall_spot if first < 0.6 else L._centre_spot)(rng, anywhere, inner)
    assert L._spot(_rng(3), anywhere, inner) == expect


def test_fits_keeps_the_gap_to_placed_receptacles_and_clear_doorways() -> None:
    design = _design("table", half=(0.5, 0.5))
    a = L.ReceptacleLayout(design, "a", "kitchen", 2.0, 2.0, 0.0)
    assert L._fits(a, [], [])
    near = L.ReceptacleLayout(design, "b", "kitchen", 2.0 + 1.0 + L.RECEPTACLE_GAP - 0.05, 2.0, 0.0)
    far = L.ReceptacleLayout(design, "b", "kitchen", 2.0 + 1.0 + L.RECEPTACLE_GAP + 0.05, 2.0, 0.0)
    assert not L._fits(near, [a], []) and L._fits(far, [a], [])
    assert not L._fits(a, [], [(2.4, 0.0, 3.0, 5.0)]) and L._fits(a, [], [(2.6, 0.0, 3.0, 5.0)])


def test_first_fit_gives_a_fitting_placement_or_none() -> None:
    room = _room()
    inner = L._interior(room)
    design = _design("table")
    cand = L._first_fit(_rng(), design, "t", room, inner, "test", [], [])
    assert cand is not None and cand.name == "t" and cand.texture_seed % 2 == 1          # test: odd
    blocker = L.ReceptacleLayout(_design("table", half=(2.0, 2.5)), "x", "kitchen", 2.0, 2.5, 0.0)
    assert L._first_fit(_rng(), design, "t", room, inner, "test", [blocker], []) is None


def test_place_receptacles_gives_unique_names_and_records_them() -> None:
    rooms = (_room("kitchen", (0.0, 0.0, 5.0, 5.0)), _room("bedroom", (5.0, 0.0, 10.0, 5.0)))
    taken: set[str] = set()
    recs = L._place_receptacles(_rng(2), rooms, [], taken, "train")
    assert recs and len({r.name for r in recs}) == len(recs) and taken == {r.name for r in recs}
    for r in recs:
        assert all(L._rect_gap(r.footprint, q.footprint) >= L.RECEPTACLE_GAP for q in recs if q is not r)


# --- navigability -----------------------------------------------------------------------------
def _two_rooms(door: bool) -> tuple[OccupancyGrid, list[L.RoomLayout]]:
    rooms = [_room("kitchen", (0.0, 0.0, 4.0, 4.0)), _room("bedroom", (4.0, 0.0, 6.0, 4.0))]
    walls = [(3.95, 0.0, 0.0, 4.05, 4.0, 2.4)] if not door else [(3.95, 0.0, 0.0, 4.05, 1.5, 2.4),
                                                                  (3.95, 2.7, 0.0, 4.05, 4.0, 2.4)]
    return OccupancyGrid.from_boxes([], [r.bounds for r in rooms], 0.05, wall_boxes=walls), rooms


def test_main_component_is_the_largest_free_space_and_must_reach_every_room() -> None:
    grid, rooms = _two_rooms(door=False)
    main = L._main_free_component(grid)
    assert main is not None and main.any()
    x, y = grid.cell_to_world(*np.argwhere(main)[0])
    assert x < 4.0                                              # the larger room, on the left
    assert not L._reaches_every_room(grid, main, rooms)
    grid, rooms = _two_rooms(door=True)
    main = L._main_free_component(grid)
    assert main is not None and L._reaches_every_room(grid, main, rooms)


def test_main_component_is_none_without_free_space() -> None:
    grid = OccupancyGrid.from_boxes([(0.0, 0.0, 0.0, 1.0, 1.0, 1.0)], [(0.0, 0.0, 1.0, 1.0)], 0.05)
    assert L._main_free_component(grid) is None


# --- objects ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scene() -> L.SceneLayout:
    return L.generate_layout("train", 5)


def test_episode_objects_put_the_target_first_on_the_source(scene: L.SceneLayout) -> None:
    recs = list(scene.receptacles)
    specs = DEFAULT_VARIETY.objects("train")
    for seed in range(6):
        out = L._place_episode_objects(_rng(seed), recs, specs, DEFAULT_VARIETY)
        if out is None:
            continue
        source, goal, placed = out
        assert source != goal and placed[0][1] == source
        assert len({sp.key for sp, *_ in placed}) == len(placed)           # no spec twice
        assert len(placed) - 1 <= DEFAULT_VARIETY.distractors[1]
        for _spec, ri, x, y in placed:
            x0, y0, x1, y1, _ = recs[ri].surface_rect
            assert x0 <= x <= x1 and y0 <= y <= y1


def test_lookalikes_go_beside_the_target_where_they_fit(scene: L.SceneLayout) -> None:
    recs = list(scene.receptacles)
    specs = DEFAULT_VARIETY.objects("train")
    target = specs[0]
    source = max(range(len(recs)), key=lambda i: recs[i].design.surface[2] * recs[i].design.surface[3])
    cx, cy = recs[source].to_world(*recs[source].design.surface[:2])
    placed: list[L._Placed] = [(target, source, cx, cy)]
    taken: dict[int, list[tuple[float, float, float]]] = {i: [] for i in range(len(recs))}
    taken[source].append((cx, cy, target.radius))
    alike = next(s for s in specs if s.key != target.key and s.radius <= 0.05)
    L._place_lookalikes(_rng(), recs, taken, placed, [alike])
    assert len(placed) == 2 and placed[1][0] == alike and placed[1][1] == source
    assert math.hypot(placed[1][2] - cx, placed[1][3] - cy) <= L.LOOKALIKE_NEAR_M + alike.radius


def test_distractors_take_at_most_n_and_only_where_they_fit(scene: L.SceneLayout) -> None:
    recs = list(scene.receptacles)
    specs = list(DEFAULT_VARIETY.objects("train"))
    taken: dict[int, list[tuple[float, float, float]]] = {i: [] for i in range(len(recs))}
    placed: list[L._Placed] = []
    L._place_distractors(_rng(), recs, taken, placed, specs, 3)
    assert 0 < len(placed) <= 3 and sum(len(t) for t in taken.values()) == len(placed)
    L._place_distractors(_rng(), recs, taken, placed, specs, 0)
    assert len(placed) <= 3


def test_floor_distractors_lie_on_open_floor_apart_and_are_new(scene: L.SceneLayout) -> None:
    grid = scene.occupancy()
    main = L._main_free_component(grid)
    assert main is not None
    specs = DEFAULT_VARIETY.objects("train")
    variety = Variety(floor_distractors=(3, 3))
    placed: list[L._Placed] = [(specs[0], 0, 0.0, 0.0)]
    floor = L._place_floor_distractors(_rng(), grid, main, variety, specs, placed)
    assert len(floor) == len(placed) - 1 <= 3
    assert all(ri == L.FLOOR for _, ri, _, _ in placed[1:]) and specs[0] not in [sp for sp, *_ in placed[1:]]
    for i, (fx, fy, _) in enumerate(floor):
        assert all(math.hypot(fx - gx, fy - gy) >= 1.0 for gx, gy, _ in floor[:i])
        r, c = grid.world_to_cell(fx, fy)
        assert main[r, c] and grid.clearance()[r, c] >= L.FLOOR_DISTRACTOR_CLEARANCE_M
    assert L._place_floor_distractors(_rng(), grid, np.zeros_like(main), variety, specs, placed) == []


def test_a_lookalike_beside_the_target_is_one_of_its_colour_on_the_source() -> None:
    specs = DEFAULT_VARIETY.objects("train")
    target = specs[0]
    same = next(s for s in specs if s.colour == target.colour and s.key != target.key)
    other = next(s for s in specs if s.colour != target.colour)
    assert L._target_has_lookalike_beside([(target, 1, 0.0, 0.0), (same, 1, 0.1, 0.0)])
    assert not L._target_has_lookalike_beside([(target, 1, 0.0, 0.0), (same, 2, 0.1, 0.0)])       # elsewhere
    assert not L._target_has_lookalike_beside([(target, 1, 0.0, 0.0), (same, 1, 2.0, 0.0)])       # far
    assert not L._target_has_lookalike_beside([(target, 1, 0.0, 0.0), (other, 1, 0.1, 0.0)])


def test_name_objects_gives_unique_names_and_fails_without_a_target_name(monkeypatch: pytest.MonkeyPatch) -> None:
    specs = DEFAULT_VARIETY.objects("train")
    placed: list[L._Placed] = [(specs[0], 0, 0.0, 0.0), (specs[1], 1, 1.0, 1.0), (specs[2], L.FLOOR, 2.0, 2.0)]
    objects = L._name_objects(_rng(), placed)
    assert objects is not None and len({o.name for o in objects}) == len(objects) == 3
    assert [o.key for o in objects] == [s.key for s, *_ in placed] and objects[2].receptacle == L.FLOOR
    monkeypatch.setattr(L, "object_name", lambda spec, others, rng, colour_up_front=True:
                        None if spec is specs[0] else spec.key)
    assert L._name_objects(_rng(), placed) is None
    monkeypatch.setattr(L, "object_name", lambda spec, others, rng, colour_up_front=True: "same")
    assert L._name_objects(_rng(), placed) is None                                   # names clash


def test_robot_start_is_a_free_cell_clear_of_the_floor_objects(scene: L.SceneLayout) -> None:
    grid = scene.occupancy()
    main = L._main_free_component(grid)
    assert main is not None
    fx, fy = grid.cell_to_world(*np.argwhere(main)[len(np.argwhere(main)) // 2])
    for seed in range(5):
        start = L._robot_start(_rng(seed), grid, main, [(float(fx), float(fy), 0.05)])
        assert start is not None and -math.pi <= start[2] <= math.pi
        assert math.hypot(start[0] - fx, start[1] - fy) >= L.ROBOT_RADIUS + 0.3 - 1e-3
        r, c = grid.world_to_cell(start[0], start[1])
        assert main[r, c]
    assert L._robot_start(_rng(), grid, np.zeros_like(main), []) is None
