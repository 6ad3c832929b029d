"""A 2-D occupancy grid of a scene, in the layout of ROS nav_msgs/OccupancyGrid.

Cell (row, col) covers ``[ox + col·res, ox + (col+1)·res) × [oy + row·res, oy + (row+1)·res)``
in the map: columns run along x, rows along y, and `origin` is the map point of the corner
of cell (0, 0). Values: 0 free, 100 occupied, -1 unknown (outside every room).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

FREE, OCCUPIED, UNKNOWN = 0, 100, -1


@dataclass
class OccupancyGrid:
    data: np.ndarray                      # int8 (rows, cols)
    resolution: float                     # metres per cell
    origin: tuple[float, float]           # map (x, y) of the corner of cell (0, 0)
    walls: np.ndarray | None = None       # bool (rows, cols): cells occupied by walls
    _dist_cache: dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)

    # ---- construction ------------------------------------------------------------------------
    @classmethod
    def from_boxes(cls, boxes: Iterable[Sequence[float]], rooms: Iterable[Sequence[float]],
                   resolution: float = 0.05, wall_boxes: Iterable[Sequence[float]] = (),
                   z_min: float = 0.03, z_max: float = 1.6) -> OccupancyGrid:
        """Rasterise axis-aligned boxes ``(xmin, ymin, zmin, xmax, ymax, zmax)`` that reach into
        the robot's height band ``[z_min, z_max]``; cells inside `rooms` ``(x0, y0, x1, y1)``
        start free, all others unknown. A cell is occupied when a box overlaps it at all."""
        rooms = [tuple(map(float, r)) for r in rooms]
        if not rooms:
            raise ValueError("an occupancy grid needs at least one room")
        res = float(resolution)
        x0 = min(r[0] for r in rooms) - 2 * res
        y0 = min(r[1] for r in rooms) - 2 * res
        x1 = max(r[2] for r in rooms) + 2 * res
        y1 = max(r[3] for r in rooms) + 2 * res
        cols = int(math.ceil((x1 - x0) / res))
        rows = int(math.ceil((y1 - y0) / res))
        data = np.full((rows, cols), UNKNOWN, dtype=np.int8)
        grid = cls(data, res, (x0, y0))
        for r in rooms:
            grid._fill(r[0], r[1], r[2], r[3], FREE, inclusive=False)
        walls = np.zeros((rows, cols), dtype=bool)
        for b in wall_boxes:
            if b[5] < z_min or b[2] > z_max:
                continue
            sl = grid._slices(b[0], b[1], b[3], b[4], inclusive=True)
            data[sl] = OCCUPIED
            walls[sl] = True
        for b in boxes:
            if b[5] < z_min or b[2] > z_max:
                continue
            data[grid._slices(b[0], b[1], b[3], b[4], inclusive=True)] = OCCUPIED
        grid.walls = walls
        return grid

    def _slices(self, xa: float, ya: float, xb: float, yb: float, inclusive: bool):
        ox, oy = self.origin
        res = self.resolution
        if inclusive:   # every cell the rectangle touches
            c0, c1 = math.floor((xa - ox) / res), math.ceil((xb - ox) / res)
            r0, r1 = math.floor((ya - oy) / res), math.ceil((yb - oy) / res)
        else:           # cells whose centre lies inside
            c0, c1 = math.ceil((xa - ox) / res - 0.5), math.floor((xb - ox) / res - 0.5) + 1
            r0, r1 = math.ceil((ya - oy) / res - 0.5), math.floor((yb - oy) / res - 0.5) + 1
        rows, cols = self.data.shape
        return (slice(max(r0, 0), max(min(r1, rows), 0)), slice(max(c0, 0), max(min(c1, cols), 0)))

    def _fill(self, xa, ya, xb, yb, value, inclusive):
        self.data[self._slices(xa, ya, xb, yb, inclusive)] = value

    # ---- geometry ------------------------------------------------------------------------------
    @property
    def rows(self) -> int:
        return int(self.data.shape[0])

    @property
    def cols(self) -> int:
        return int(self.data.shape[1])

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding map point (x, y) (may lie outside the grid)."""
        return (int(math.floor((y - self.origin[1]) / self.resolution)),
                int(math.floor((x - self.origin[0]) / self.resolution)))

    def cell_to_world(self, row: float, col: float) -> tuple[float, float]:
        """Map (x, y) of the centre of cell (row, col)."""
        return (self.origin[0] + (col + 0.5) * self.resolution,
                self.origin[1] + (row + 0.5) * self.resolution)

    def cells_to_world(self, cells: np.ndarray) -> np.ndarray:
        cells = np.asarray(cells, dtype=float).reshape(-1, 2)
        return np.stack([self.origin[0] + (cells[:, 1] + 0.5) * self.resolution,
                         self.origin[1] + (cells[:, 0] + 0.5) * self.resolution], axis=1)

    def inside(self, row: int, col: int) -> bool:
        return 0 <= row < self.rows and 0 <= col < self.cols

    # ---- planning helpers --------------------------------------------------------------------
    def clearance(self) -> np.ndarray:
        """Metres from each cell centre to the nearest non-free cell (0 on non-free cells)."""
        if "clearance" not in self._dist_cache:
            free = (self.data == FREE).astype(np.uint8)
            padded = np.pad(free, 1, constant_values=0)
            dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
            self._dist_cache["clearance"] = dist.astype(np.float64) * self.resolution
        return self._dist_cache["clearance"]

    def inflated_free(self, radius: float) -> np.ndarray:
        """Cells where a disc of `radius` around the cell centre touches no non-free cell
        (distances are between cell centres, so this errs by at most half a cell)."""
        return self.clearance() > float(radius)

    def to_ros(self) -> dict:
        """Fields of a nav_msgs/OccupancyGrid (info + row-major data)."""
        return {"resolution": self.resolution, "width": self.cols, "height": self.rows,
                "origin": {"position": [self.origin[0], self.origin[1], 0.0],
                           "orientation": [0.0, 0.0, 0.0, 1.0]},
                "data": self.data.reshape(-1).astype(int).tolist()}


def segment_crosses(mask: np.ndarray, grid: OccupancyGrid, a: Sequence[float], b: Sequence[float],
                    step: float | None = None) -> bool:
    """True when the straight segment a→b (map xy) passes a True cell of `mask`."""
    ax, ay = float(a[0]), float(a[1])
    bx, by = float(b[0]), float(b[1])
    length = math.hypot(bx - ax, by - ay)
    step = step or grid.resolution * 0.5
    n = max(2, int(math.ceil(length / step)) + 1)
    t = np.linspace(0.0, 1.0, n)
    xs, ys = ax + (bx - ax) * t, ay + (by - ay) * t
    rows = np.floor((ys - grid.origin[1]) / grid.resolution).astype(int)
    cols = np.floor((xs - grid.origin[0]) / grid.resolution).astype(int)
    ok = (rows >= 0) & (rows < grid.rows) & (cols >= 0) & (cols < grid.cols)
    if not ok.all():
        return True
    return bool(mask[rows, cols].any())
