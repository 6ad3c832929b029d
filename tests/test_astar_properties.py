"""The base planner's A* against a brute-force shortest path (Dijkstra, written here) on
small random grids: the same cells reachable, and an optimal path where there is one."""

from __future__ import annotations

import heapq
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from recorders.pybullet_fetch.occupancy import FREE, OCCUPIED, OccupancyGrid
from recorders.pybullet_fetch.planning import BasePlanner

RADIUS = 0.1          # under half a cell: the free mask is the grid's free cells
BAND = 0.35           # BasePlanner's default clearance band

Cell = tuple[int, int]


def step_cost(pen: np.ndarray, u: Cell, v: Cell) -> float:
    """The planner's documented cost of a move: its length (1 or √2 cells) times the mean
    clearance penalty of the two cells."""
    diagonal = u[0] != v[0] and u[1] != v[1]
    return (math.sqrt(2.0) if diagonal else 1.0) * 0.5 * (pen[u] + pen[v])


def moves(free: np.ndarray, u: Cell) -> list[Cell]:
    """The 8-neighbours of `u` the robot may move to: free, and no corner cut past an obstacle."""
    out = []
    rows, cols = free.shape
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            v = (u[0] + dr, u[1] + dc)
            if (dr, dc) == (0, 0) or not (0 <= v[0] < rows and 0 <= v[1] < cols) or not free[v]:
                continue
            if dr and dc and not (free[u[0], v[1]] and free[v[0], u[1]]):
                continue
            out.append(v)
    return out


def dijkstra(free: np.ndarray, pen: np.ndarray, start: Cell, goal: Cell) -> float | None:
    """The least cost from `start` to `goal`, or None when `goal` cannot be reached."""
    if not (free[start] and free[goal]):
        return None
    best = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == goal:
            return d
        if d > best[u]:
            continue
        for v in moves(free, u):
            nd = d + step_cost(pen, u, v)
            if nd < best.get(v, math.inf):
                best[v] = nd
                heapq.heappush(heap, (nd, v))
    return None


@st.composite
def grids(draw: st.DrawFn) -> tuple[np.ndarray, Cell, Cell, float]:
    """A random grid (mostly free, so that paths are common and long), a start and a goal
    (free cells mostly, any cell sometimes) and a clearance weight."""
    rows, cols = draw(st.integers(1, 16)), draw(st.integers(1, 16))
    density = draw(st.floats(0.5, 0.95))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    free = rng.random((rows, cols)) < density
    open_cells = [(int(r), int(c)) for r, c in zip(*np.nonzero(free))]
    any_cell = st.tuples(st.integers(0, rows - 1), st.integers(0, cols - 1))
    cell = st.sampled_from(open_cells) | any_cell if open_cells else any_cell
    return free, draw(cell), draw(cell), draw(st.sampled_from([0.0, 1.0, 3.0]))


@settings(max_examples=300, deadline=None)
@given(grids())
def test_astar_finds_a_shortest_path_whenever_one_exists(case: tuple[np.ndarray, Cell, Cell, float]) -> None:
    free, start, goal, weight = case
    grid = OccupancyGrid(np.where(free, FREE, OCCUPIED).astype(np.int8), 1.0, (0.0, 0.0))
    planner = BasePlanner(grid, radius=RADIUS, clearance_weight=weight, clearance_band=BAND)
    assert np.array_equal(planner.free, free)
    pen = 1.0 + weight * (1.0 - np.clip((grid.clearance() - RADIUS) / BAND, 0.0, 1.0))

    best = dijkstra(free, pen, start, goal)
    path = planner.astar(start, goal)
    if best is None:
        assert path is None
        return
    assert path is not None and path[0] == start and path[-1] == goal
    cells = [(int(r), int(c)) for r, c in path]
    for u, v in zip(cells, cells[1:]):
        assert v in moves(free, u), (u, v)
    cost = sum(step_cost(pen, u, v) for u, v in zip(cells, cells[1:]))
    assert math.isclose(cost, best, rel_tol=1e-9, abs_tol=1e-9), (cost, best)
