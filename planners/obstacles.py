"""Static obstacles of an instance: polygons that no robot disc may touch.

`stsf-instance/1` holds them in an optional field `obstacles`: a list of polygons, each a list of
rings `[[x, y], ...]`, the first the outer boundary and the rest holes (GeoJSON Polygon
coordinates; a ring may be given closed or open). Robots never leave their paths, so a robot is
clear of every obstacle at every time exactly when its path keeps a distance of at least its
radius from every obstacle: a static check, done once when an instance is loaded and again by
the verifier. Spatial queries use shapely (an STRtree over the polygons, `dwithin`, exact
`distance`), never an all-pairs loop.

Obstacles are planar, and so is this module: a 3-D instance has no obstacles (loading refuses
them), and asking for the clearance of 3-D paths from obstacles is an error.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely

from .geometry import parse_point, path_lines

if TYPE_CHECKING:
    from .workspace import GridSpace

EDGE = -1  # `ClearanceViolation.obstacle` of a path too close to the edge of the instance's grid

# A path may touch an obstacle's inflated boundary up to this rounding slack (metres): paths
# through cell centres sit exactly at a multiple of the cell size from blocked cells.
CLEARANCE_TOL = 1e-9


@dataclass(frozen=True)
class ClearanceViolation:
    robot: int  # index into the robots (paths)
    obstacle: int  # index into the obstacles, or EDGE for the edge of the grid
    point: tuple[float, float]  # point of the path closest to the obstacle
    distance: float  # distance from the path to the obstacle (negative: outside the grid)

    def describe(self, robot_id: str, radius: float) -> str:
        x, y = self.point
        what = "the edge of the grid" if self.obstacle == EDGE else f"obstacles[{self.obstacle}]"
        where = "outside the grid" if self.distance < 0 else f"{self.distance:.6g} m from {what}"
        return (
            f"robots[{self.robot}] (id {robot_id!r}): path at ({x:.6g}, {y:.6g}) is {where}, "
            f"less than its radius {radius:.6g} m"
        )


def parse_obstacles(raw: Any, fail: Callable[[str], Exception]) -> tuple[shapely.Polygon, ...]:
    """Polygons of the `obstacles` field; `fail(message)` builds the error to raise."""
    if not isinstance(raw, list):
        raise fail("field 'obstacles' must be a list of polygons (lists of rings)")
    polygons = []
    for k, rings in enumerate(raw):
        where = f"obstacles[{k}]"
        if not isinstance(rings, list) or not rings:
            raise fail(f"{where}: must be a non-empty list of rings [[x, y], ...]")
        coords = [_ring(ring, f"{where}[{m}]", fail) for m, ring in enumerate(rings)]
        polygon = shapely.Polygon(coords[0], coords[1:])
        if not polygon.is_valid:
            reason = shapely.is_valid_reason(polygon)
            raise fail(f"{where}: not a valid polygon ({reason})")
        if polygon.is_empty or not polygon.area > 0:
            raise fail(f"{where}: the polygon is empty (zero area)")
        polygons.append(polygon)
    return tuple(polygons)


def _ring(ring: Any, where: str, fail) -> np.ndarray:
    if not isinstance(ring, list):
        raise fail(f"{where}: a ring must be a list of points [x, y]")
    points = [parse_point(pt, f"{where}[{p}]:", fail, dims=(2,)) for p, pt in enumerate(ring)]
    if len(points) >= 2 and points[0] == points[-1]:
        points.pop()  # closed as in GeoJSON
    if len(set(points)) < 3:
        raise fail(f"{where}: a ring needs at least 3 distinct points")
    return np.asarray(points)


def obstacles_to_list(polygons: Sequence[shapely.Polygon]) -> list[list[list[list[float]]]]:
    """GeoJSON Polygon coordinates (closed rings) of every obstacle."""

    def ring(coords) -> list[list[float]]:
        return [[float(x), float(y)] for x, y in np.asarray(coords)[:, :2]]

    return [[ring(p.exterior.coords), *(ring(h.coords) for h in p.interiors)] for p in polygons]


def _clear_grid_paths(paths, radius: np.ndarray, grid: GridSpace) -> np.ndarray:
    """Robots whose paths run between free cell centres of the grid with radius at most
    cell / 2: clear by construction (`GridSpace.clears`; the obstacles of an instance with a
    grid are its blocked cells), so not measured (10,000 robots on a warehouse: 17 s)."""
    clear = []
    for k, path in enumerate(paths):
        if radius[k] <= 0.5 * grid.cell + CLEARANCE_TOL:
            cells = grid.cells_of(path)
            if cells is not None and grid.clears(cells):
                clear.append(k)
    return np.array(clear, dtype=np.int64)


def _rest(violation: ClearanceViolation) -> tuple:
    return violation.obstacle, violation.point, violation.distance


def clearance_violations(
    paths: Sequence[np.ndarray],
    radii: Sequence[float] | np.ndarray,
    obstacles: Sequence[shapely.Polygon],
    grid: GridSpace | None = None,
    limit: int | None = None,
) -> list[ClearanceViolation]:
    """Paths that come closer to an obstacle than their robot's radius (with a `grid`, also to
    the edge of its rectangle: robots stay on the grid). Plain data: polylines, radii, polygons.
    Planar paths only when there are obstacles or a grid (ValueError for 3-D paths then)."""
    barriers = list(obstacles)
    if grid is not None:
        barriers.append(grid.frame())
    if not barriers or not len(paths):
        return []
    if any(np.shape(path)[-1] != 2 for path in paths):
        raise ValueError("obstacles and grids are 2-D: paths in 3-D cannot be checked against them")
    radius = np.asarray(radii, dtype=float)
    clear = _clear_grid_paths(paths, radius, grid) if grid is not None else np.zeros(0, int)
    if len(clear):  # only the other paths are measured; robot indices stay the caller's
        keep = np.setdiff1d(np.arange(len(paths)), clear)
        inner = clearance_violations([paths[k] for k in keep], radius[keep], obstacles, grid, limit)
        return [ClearanceViolation(int(keep[v.robot]), *_rest(v)) for v in inner]
    lines = path_lines(paths)
    tree = shapely.STRtree(barriers)
    robot, obstacle = tree.query(lines, predicate="dwithin", distance=radius)
    if len(robot) == 0:
        return []
    dist = shapely.distance(lines[robot], np.asarray(barriers, dtype=object)[obstacle])
    bad = np.flatnonzero(dist < radius[robot] - CLEARANCE_TOL)
    bad = bad[np.lexsort((obstacle[bad], robot[bad]))]
    if limit is not None:
        bad = bad[:limit]
    found = []
    for k in bad:
        r, o = int(robot[k]), int(obstacle[k])
        line = shapely.shortest_line(lines[r], barriers[o])
        x, y = line.coords[0]
        distance = float(dist[k])
        if o == len(obstacles):  # the grid's frame: a path point outside the rectangle is at 0
            o = EDGE
            if not shapely.box(*grid.extent).covers(lines[r]):  # type: ignore[union-attr]
                distance = -1.0
        found.append(ClearanceViolation(r, o, (float(x), float(y)), distance))
    return found
