"""Where robots may go: the optional free-space field `grid` of `stsf-instance/1`.

An instance whose robots may be re-routed (one imported from a grid map) says where they may
go with a grid of square cells:

    "grid": {"cell": 1.0, "rows": ["..@@", "...."]}

`rows[y][x]` is cell (column x, row y): `.` free, `@` blocked. Cell (x, y) is the square
[x cell, (x + 1) cell] x [y cell, (y + 1) cell] with its centre at ((x + 0.5) cell, (y + 0.5)
cell); row 0 is the first string (on a map, the top line: y grows down). The region a robot may
use is the grid's rectangle [0, width cell] x [0, height cell] minus the instance's obstacles,
which must cover the blocked cells: a path keeps at least its robot's radius from every
obstacle and from the rectangle's edge. Instances without the field have fixed paths (every
generated family, the paper's setting); the hub knows nothing else of grids. Path planning on
the grid lives in `stsf.paths`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

FREE, BLOCKED = ".", "@"


class FreeCells:
    """The shape of a `free[y, x]` cell array (rows y, columns x): a grid map's and the hub's."""

    free: np.ndarray  # (height, width) bool

    @property
    def height(self) -> int:
        return int(self.free.shape[0])

    @property
    def width(self) -> int:
        return int(self.free.shape[1])


@dataclass(frozen=True, eq=False)
class GridSpace(FreeCells):
    """A grid of square cells of side `cell` (metres); `free[y, x]` True where cell (x, y) is
    free. Origin at (0, 0), x along columns, y along rows."""

    cell: float
    free: np.ndarray  # (height, width) bool

    def __post_init__(self) -> None:
        object.__setattr__(self, "free", np.ascontiguousarray(self.free, dtype=bool))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the grid's rectangle in metres."""
        return 0.0, 0.0, self.width * self.cell, self.height * self.cell

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """(k, 2) integer (x, y) of the cells holding `points` (k, 2), clipped to the grid."""
        xy = np.floor(np.asarray(points, dtype=float) / self.cell).astype(np.int64)
        return np.clip(xy, 0, [self.width - 1, self.height - 1])

    def centre(self, xy: np.ndarray) -> np.ndarray:
        """Centres (metres) of integer cells (k, 2) given as (x, y)."""
        return (np.asarray(xy, dtype=float) + 0.5) * self.cell

    def cells_of(self, points: np.ndarray) -> np.ndarray | None:
        """Flat cell indices (y * width + x) along a polyline through cell centres whose every
        segment is a run of 8-connected unit moves (the paths a grid path planner writes);
        None for any other polyline (a point off the centres, a segment at another angle, a
        point off the grid)."""
        xy = np.asarray(points, dtype=float) / self.cell - 0.5
        grid_xy = np.rint(xy)
        if xy.ndim != 2 or xy.shape[1] != 2 or np.abs(xy - grid_xy).max() > 1e-9:
            return None
        grid_xy = grid_xy.astype(np.int64)
        steps = np.diff(grid_xy, axis=0)
        count = np.abs(steps).max(axis=1)
        diagonal = (steps[:, 0] != 0) & (steps[:, 1] != 0)
        if np.any(count == 0) or np.any(diagonal & (np.abs(steps[:, 0]) != np.abs(steps[:, 1]))):
            return None
        unit = steps // count[:, None]
        segment = np.repeat(np.arange(len(count)), count)  # the segment of every cell but the first
        along = np.arange(len(segment)) - np.repeat(np.cumsum(count) - count, count) + 1
        cells_xy = np.concatenate([grid_xy[:1], grid_xy[segment] + unit[segment] * along[:, None]])
        if cells_xy.min() < 0 or cells_xy[:, 0].max() >= self.width:
            return None
        if cells_xy[:, 1].max() >= self.height:
            return None
        return cells_xy[:, 1] * self.width + cells_xy[:, 0]

    def clears(self, cells: np.ndarray) -> bool:
        """Whether a robot of radius at most cell / 2 moving through these cells' centres keeps
        clear of every blocked cell and of the grid's edge: every cell free, and both cells
        beside every diagonal move (it passes their corner; a path keeps cell / 2 from any
        other cell)."""
        free = self.free.ravel()
        if not free[cells].all():
            return False
        x, y = cells % self.width, cells // self.width
        diagonal = (np.diff(x) != 0) & (np.diff(y) != 0)
        side_a = y[:-1][diagonal] * self.width + x[1:][diagonal]
        side_b = y[1:][diagonal] * self.width + x[:-1][diagonal]
        return bool(free[side_a].all() and free[side_b].all())

    def to_dict(self) -> dict[str, Any]:
        rows = np.where(self.free, ord(FREE), ord(BLOCKED)).astype(np.uint8)
        return {"cell": self.cell, "rows": [bytes(row).decode("ascii") for row in rows]}

    def frame(self) -> shapely.Polygon:
        """The outside of the grid's rectangle near it, as a polygon with the rectangle as a hole
        (wider than any robot), for clearance queries against the rectangle's edge."""
        xmin, ymin, xmax, ymax = self.extent
        margin = max(xmax - xmin, ymax - ymin) + 1.0
        outer = shapely.box(xmin - margin, ymin - margin, xmax + margin, ymax + margin)
        return shapely.Polygon(outer.exterior.coords, [shapely.box(*self.extent).exterior.coords])


def parse_grid(raw: Any, fail: Callable[[str], Exception]) -> GridSpace:
    """The `grid` field; `fail(message)` builds the error to raise."""
    if not isinstance(raw, dict):
        raise fail("field 'grid' must be an object {'cell': size, 'rows': [strings]}")
    cell = raw.get("cell")
    if isinstance(cell, bool) or not isinstance(cell, int | float) or not math.isfinite(cell):
        raise fail(f"field 'grid': 'cell' must be a finite number, got {cell!r}")
    if not cell > 0:
        raise fail(f"field 'grid': 'cell' must be > 0, got {cell!r}")
    rows = raw.get("rows")
    if not isinstance(rows, list) or not rows or not all(isinstance(r, str) for r in rows):
        raise fail("field 'grid': 'rows' must be a non-empty list of strings")
    width = len(rows[0])
    if width == 0:
        raise fail("field 'grid': rows[0] is empty")
    for y, row in enumerate(rows):
        if len(row) != width:
            raise fail(f"field 'grid': rows[{y}] has {len(row)} cells, rows[0] has {width}")
        bad = set(row) - {FREE, BLOCKED}
        if bad:
            raise fail(
                f"field 'grid': rows[{y}] column {min(row.index(c) for c in bad)}: unknown cell "
                f"{sorted(bad)[0]!r} (free {FREE!r}, blocked {BLOCKED!r})"
            )
    free = np.array([[c == FREE for c in row] for row in rows], dtype=bool)
    return GridSpace(cell=float(cell), free=free)


def grid_obstacle_mismatch(
    grid: GridSpace, obstacles: tuple[shapely.Polygon, ...]
) -> tuple[int, int, bool] | None:
    """(x, y, blocked) of the first cell whose centre the obstacles classify differently from
    the grid (a blocked cell outside every obstacle, or a free one inside one), else None."""
    ys, xs = np.mgrid[0 : grid.height, 0 : grid.width]
    xy = np.column_stack([xs.ravel(), ys.ravel()])
    inside = np.zeros(len(xy), dtype=bool)
    centres = grid.centre(xy)
    # per obstacle, the centres in its bounds against the prepared polygon: 35x faster than a
    # tree query of one point object per cell (brc202d, 255,000 cells: 0.14 s against 5.0 s)
    for polygon, (x0, y0, x1, y1) in zip(obstacles, shapely.bounds(list(obstacles)), strict=True):
        near = np.flatnonzero(
            (centres[:, 0] >= x0) & (centres[:, 0] <= x1)
            & (centres[:, 1] >= y0) & (centres[:, 1] <= y1)
        )  # fmt: skip
        shapely.prepare(polygon)
        inside[near[shapely.contains_xy(polygon, centres[near, 0], centres[near, 1])]] = True
    wrong = np.flatnonzero(inside == grid.free.ravel())
    if not len(wrong):
        return None
    x, y = (int(v) for v in xy[wrong[0]])
    return x, y, not bool(grid.free[y, x])
