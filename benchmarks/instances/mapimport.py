"""MovingAI grid maps as instances: `import_movingai` and the `stsf import movingai` command.

A map cell (column x, row y) becomes the square [x, x + 1] x [y, y + 1] scaled by the cell size
`cell` (metres), with its centre at ((x + 0.5) cell, (y + 0.5) cell); the y axis points down, as
the map file is drawn (`meta.y_axis = "down"`, for plots). Blocked cells become the instance's
obstacles: the row runs of blocked cells as rectangles, merged by `shapely.union_all` and split
into polygons. Robots `a0, a1, ...` follow the agents of the scenario (its first N agents, or N
of them after a seeded shuffle) or, without a scenario, N seeded random pairs of free cells (all
2N cells distinct, each goal reachable from its start). Paths come from `stsf.paths.plan_paths`:
8-connected moves without corner cutting, collinear points merged; `congestion` (the default)
routes the robots one after another through space and time around the ones before it,
`avoid-endpoints` keeps off the other agents' starts and goals where it can, both repair
precedence cycles by re-routing; `shortest` is plain A*. The instance carries the map as its
free-space field `grid`, so that planners may re-route robots.

A path through cell centres keeps exactly cell/2 from the blocked cells, so a radius above
cell/2 cannot fit and is refused. Everything is deterministic given the seed.
"""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from ...paths.congestion import DEFAULT_ROUNDS
from ...paths.grid import GridPlanner
from ...paths.planning import (
    DEFAULT_MODE,
    DEFAULT_REPAIR_ROUNDS,
    MODES,
    GridPaths,
    crowded_fleet,
    plan_paths,
)
from ...planners.instance import InputError, Instance, Robot
from ...planners.workspace import GridSpace
from ..errors import ParameterError
from .movingai import GridMap, Scenario, ScenarioAgent, check_agents, read_map, read_scenario

Range = float | tuple[float, float]


@dataclass
class MapImport:
    """The result of an import: the instance with the map, the scenario and the path planner's
    output it came from. What the instance records (the robots still on a precedence cycle,
    the repair rounds) is read from its `meta`, the lengths from the paths."""

    instance: Instance
    seconds: float  # wall-clock import time (reading, planning, obstacles, checks)
    grid: GridMap
    scenario: Scenario | None
    grid_paths: GridPaths  # cells, polylines, lengths, re-routed robots

    @property
    def cycle_robots(self) -> list[str]:
        """Ids of the robots still on a precedence cycle (sorted by index)."""
        return list(self.instance.meta["cycle_robots"])

    @property
    def repair_rounds(self) -> int:
        return int(self.instance.meta["repair_rounds"])

    @property
    def path_lengths(self) -> np.ndarray:
        """Length of every robot's path, metres (agent order)."""
        return self.grid_paths.lengths

    @property
    def shortest_lengths(self) -> np.ndarray:
        """Plain-A* length of every agent, whatever the path mode, metres."""
        return self.grid_paths.shortest_lengths

    @property
    def acyclic(self) -> bool:
        """Sequentially feasible: the precedence graph of the paths has no cycle."""
        return not self.cycle_robots


def _rng(seed: int, purpose: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(purpose.encode())]))


def _check_range(value: Range, what: str) -> tuple[float, float]:
    lo, hi = (value, value) if isinstance(value, int | float) else tuple(value)
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise ParameterError(f"must be > 0 (or a range 0 < LO <= HI), got {value!r}", what)
    return lo, hi


def check_robot_parameters(cell: float, radius: Range, vmax: Range, amax: Range) -> float:
    """The cell size as a float, once cell, radius, vmax and amax are valid values or ranges
    and the widest robot fits a cell: paths through cell centres keep only cell/2 from blocked
    cells and from robots in neighbouring cells. `ParameterError` otherwise."""
    if not (isinstance(cell, int | float) and math.isfinite(cell) and cell > 0):
        raise ParameterError(f"must be > 0, got {cell!r}", "cell")
    cell = float(cell)
    r_hi = _check_range(radius, "radius")[1]
    if r_hi > cell / 2 + 1e-12:
        raise ParameterError(
            f"{r_hi:g} m does not fit: paths through cell centres keep only cell/2 = "
            f"{cell / 2:g} m from blocked cells (and from robots in neighbouring cells)",
            "radius",
        )
    _check_range(vmax, "vmax")
    _check_range(amax, "amax")
    return cell


def draw_values(value: Range, n: int, seed: int, what: str) -> np.ndarray:
    lo, hi = _check_range(value, what)
    if lo == hi:
        return np.full(n, lo)
    return _rng(seed, what).uniform(lo, hi, n)


def range_meta(value: Range) -> float | list[float]:
    if isinstance(value, int | float):
        return float(value)
    return [float(v) for v in value]


def is_range(value: Range) -> bool:
    return not isinstance(value, int | float) and float(value[0]) != float(value[1])


def blocked_polygons(free: np.ndarray, cell: float = 1.0) -> tuple[shapely.Polygon, ...]:
    """The blocked cells as polygons: row runs as rectangles, merged with shapely.union_all,
    split into polygons (collinear vertices dropped), sorted by their lowest corner."""
    blocked = ~np.asarray(free, dtype=bool)
    h, w = blocked.shape
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = blocked
    step = np.diff(padded, axis=1)
    ys, x0 = np.nonzero(step == 1)
    _, x1 = np.nonzero(step == -1)
    if not len(ys):
        return ()
    boxes = shapely.box(x0 * cell, ys * cell, x1 * cell, (ys + 1) * cell)
    merged = shapely.union_all(boxes)
    parts = shapely.get_parts(merged)
    parts = shapely.simplify(parts, 0.0)  # drop collinear vertices left by the union
    parts = [p for p in parts if isinstance(p, shapely.Polygon) and not p.is_empty]
    bounds = np.array([p.bounds for p in parts])
    order = np.lexsort((bounds[:, 0], bounds[:, 1]))
    return tuple(parts[k] for k in order)


def _random_pairs(
    grid: GridMap, planner: GridPlanner, labels: np.ndarray, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """N pairs of free cells, all 2N distinct, each pair in one connected component."""
    sizes = np.bincount(labels[labels >= 0])
    capacity = int((sizes // 2).sum())
    if n > capacity:
        raise InputError(
            f"{grid.source}: the map's {int(grid.free.sum())} free cells allow at most "
            f"{capacity} random start/goal pairs (each pair within one connected region), "
            f"{n} asked"
        )
    cells = _rng(seed, "pairs").permutation(np.flatnonzero(planner.free))
    pending = np.full(len(sizes), -1, dtype=np.int64)
    starts, goals = [], []
    for c in cells:
        comp = labels[c]
        if pending[comp] < 0:
            pending[comp] = c
            continue
        starts.append(pending[comp])
        goals.append(c)
        pending[comp] = -1
        if len(starts) == n:
            break
    return np.array(starts, dtype=np.int64), np.array(goals, dtype=np.int64)


def _scenario_agents(
    scenario: Scenario, grid: GridMap, n: int, seed: int, shuffle: bool
) -> list[ScenarioAgent]:
    if n > len(scenario):
        raise InputError(
            f"{scenario.source}:{scenario.header_line}: the scenario has {len(scenario)} "
            f"agents, fewer than the {n} asked"
        )
    if shuffle:
        order = _rng(seed, "shuffle").permutation(len(scenario))[:n]
        agents = [scenario.agents[k] for k in order]
    else:
        agents = list(scenario.agents[:n])
    check_agents(scenario, agents, grid)
    return agents


def _name(grid: GridMap, scenario: Scenario | None, n: int, seed: int, seeded: bool, mode: str):
    if scenario is None:
        name = f"{grid.stem}-pairs-a{n}"
        seeded = True
    else:
        stem = scenario.stem
        base = stem if stem.startswith(grid.stem) else f"{grid.stem}-{stem}"
        name = f"{base}-a{n}"
    if seeded:
        name += f"-s{seed}"
    if mode != DEFAULT_MODE:
        name += f"-{mode}"
    return name


def _route_meta(result: GridPaths) -> dict[str, int | float]:
    """What the congestion routing did: its rounds, the round kept and its fallbacks."""
    routes = result.congestion
    if routes is None:
        return {}
    return {
        "path_rounds": routes.rounds,
        "path_round_kept": routes.best_round + 1,
        "path_fallbacks": routes.relaxed,
        "path_expansions": sum(routes.expansions),
    }


def crowded_mode(mode: str, robots: int, free_cells: int) -> str:
    """The path mode used for `mode`: shortest paths instead of congestion routing in a fleet
    too crowded for routing (`paths.planning.crowded_fleet`, where stsf-lns makes no route
    plan either), the start of its large-fleet path (a discrete plan in which robots step
    aside): routing it would only cost import time (at 3,000 robots 41-150 s; at 10,000,
    hours)."""
    crowded = crowded_fleet(robots, free_cells)
    return "shortest" if mode == DEFAULT_MODE and crowded else mode


def import_movingai(
    map_path: str | Path,
    scen_path: str | Path | None = None,
    agents: int | None = None,
    seed: int = 1,
    paths: str = DEFAULT_MODE,
    cell: float = 1.0,
    radius: Range = 0.3,
    vmax: Range = 1.0,
    amax: Range = 1.0,
    shuffle: bool = False,
    repair_rounds: int = DEFAULT_REPAIR_ROUNDS,
    path_rounds: int = DEFAULT_ROUNDS,
    fixed_paths: bool = False,
) -> MapImport:
    """Build an instance from a MovingAI map and, optionally, a scenario.

    `agents` (required) is the number of robots N: the first N agents of the scenario (after a
    seeded shuffle of all its agents if `shuffle`), or N seeded random pairs without one.
    `radius`, `vmax`, `amax`: a value, or a (lo, hi) range drawn uniformly per robot with the
    seed. `fixed_paths` leaves the map's free space out of the instance (no `grid` field), so
    that planners keep these paths. Bad files raise `InputError` ("FILE:LINE: message"), bad
    parameters `ParameterError`.
    """
    t0 = time.perf_counter()
    n = _check_counts(agents, paths, repair_rounds, path_rounds)
    cell = check_robot_parameters(cell, radius, vmax, amax)

    grid = read_map(map_path)
    scenario = read_scenario(scen_path) if scen_path is not None else None
    planner = GridPlanner(grid.free, cell)
    starts, goals = _endpoints(grid, scenario, planner, n, seed, shuffle)
    ranges = {"radius": radius, "vmax": vmax, "amax": amax}
    radii, vmaxs, amaxs = (draw_values(v, n, seed, key) for key, v in ranges.items())
    mode = crowded_mode(paths, n, int(np.count_nonzero(grid.free)))
    result = plan_paths(
        planner, starts, goals, radii, mode, int(repair_rounds), vmaxs, amaxs, int(path_rounds)
    )
    ids = [f"a{k}" for k in range(n)]
    robots = tuple(
        Robot(ids[k], float(radii[k]), float(vmaxs[k]), float(amaxs[k]), result.points[k])
        for k in range(n)
    )
    seeded = scenario is None or shuffle or any(is_range(v) for v in ranges.values())
    routed = result.congestion
    meta = {
        "family": "movingai",
        "map": grid.name,
        "scenario": scenario.name if scenario is not None else None,
        "agents": n,
        "seed": int(seed),
        "shuffle": bool(shuffle) and scenario is not None,
        "paths": mode,
        **({"paths_asked": paths} if mode != paths else {}),
        **_route_meta(result),
        "cell": cell,
        **{key: range_meta(v) for key, v in ranges.items()},
        **_repair_meta(result, ids, int(repair_rounds)),
        "map_size": [grid.width, grid.height],
        "y_axis": "down",
        "fixed_paths": bool(fixed_paths),
    }
    instance = Instance(
        name=_name(grid, scenario, n, seed, seeded, paths) + ("-fixed" if fixed_paths else ""),
        robots=robots,
        meta=meta,
        obstacles=blocked_polygons(grid.free, cell),
        grid=None if fixed_paths else GridSpace(cell, grid.free),
        # the order the paths were routed in: a priority hint for planners
        priority=None if routed is None else tuple(ids[k] for k in routed.order.tolist()),
        routing=mode,
    )
    instance.check_obstacles(grid.source)
    return MapImport(
        instance=instance,
        seconds=time.perf_counter() - t0,
        grid=grid,
        scenario=scenario,
        grid_paths=result,
    )


def _check_counts(agents: int | None, paths: str, repair_rounds: int, path_rounds: int) -> int:
    """The number of robots, once every count and the path mode are known to be valid."""
    if agents is None or isinstance(agents, bool) or int(agents) != agents or agents < 1:
        raise ParameterError(f"must be an integer >= 1, got {agents!r}", "agents")
    if paths not in MODES:
        raise ParameterError(f"must be one of {', '.join(MODES)}, got {paths!r}", "paths")
    if int(repair_rounds) != repair_rounds or repair_rounds < 0:
        raise ParameterError(f"must be >= 0, got {repair_rounds!r}", "repair_rounds")
    if int(path_rounds) != path_rounds or path_rounds < 1:
        raise ParameterError(f"must be >= 1, got {path_rounds!r}", "path_rounds")
    return int(agents)


def _endpoints(
    grid: GridMap, scenario: Scenario | None, planner: GridPlanner, n: int, seed: int, shuffle: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal cells of the N robots: the scenario's agents (each goal reachable from
    its start, else `InputError` naming the line), or seeded random pairs without one."""
    labels = planner.components()
    if scenario is None:
        return _random_pairs(grid, planner, labels, n, seed)
    chosen = _scenario_agents(scenario, grid, n, seed, shuffle)
    starts = np.array([planner.index(*a.start) for a in chosen], dtype=np.int64)
    goals = np.array([planner.index(*a.goal) for a in chosen], dtype=np.int64)
    for a, s, g in zip(chosen, starts, goals, strict=True):
        if labels[s] != labels[g]:
            raise InputError(
                f"{scenario.source}:{a.line}: goal {a.goal} is not reachable from start "
                f"{a.start} on {grid.name}"
            )
    return starts, goals


def _repair_meta(result: GridPaths, ids: list[str], limit: int) -> dict[str, Any]:
    """What the path repair did: its rounds, the robots it re-routed, any cycle it left."""
    cycle_robots = [ids[k] for k in result.cycle]
    return {
        "repair_rounds": int(result.repair_rounds),
        "repair_limit": limit,
        "rerouted_robots": [ids[k] for k in result.rerouted],
        "cycle_robots": cycle_robots,
        "sequentially_feasible": not cycle_robots,
    }


def parse_range(text: str) -> float | tuple[float, float]:
    """`V` or `LO:HI` (both > 0, LO <= HI); `ParameterError` otherwise."""
    lo, sep, hi = text.partition(":")
    try:
        values: tuple[float, ...] = (float(lo), float(hi)) if sep else (float(text),)
    except ValueError:
        raise ParameterError(f"expected a number or a range LO:HI, got {text!r}") from None
    if not all(math.isfinite(v) and v > 0 for v in values) or values[0] > values[-1]:
        raise ParameterError(f"must be > 0 (a range LO:HI needs 0 < LO <= HI): {text!r}")
    return (values[0], values[1]) if sep else values[0]


__all__ = ["MapImport", "blocked_polygons", "import_movingai", "parse_range"]
