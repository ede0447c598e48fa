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

import argparse
import math
import sys
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from stsf.benchmarks.errors import UsageError
from stsf.paths import (
    DEFAULT_MODE,
    DEFAULT_REPAIR_ROUNDS,
    DEFAULT_ROUNDS,
    MODES,
    GridPaths,
    GridPlanner,
    plan_paths,
)
from stsf.planners.instance import InputError, Instance, Robot, write_json
from stsf.planners.workspace import GridSpace

from .movingai import GridMap, Scenario, ScenarioAgent, check_agents, read_map, read_scenario

Range = float | tuple[float, float]


@dataclass
class MapImport:
    """The result of an import. Lengths in metres, one entry per robot (agent order);
    `shortest_lengths` is the plain-A* length of every agent, whatever the path mode."""

    instance: Instance
    cycle_robots: list[str]  # ids of robots still on a precedence cycle (sorted by index)
    repair_rounds: int  # rounds of cycle repair used
    path_lengths: np.ndarray
    shortest_lengths: np.ndarray
    seconds: float  # wall-clock import time (reading, planning, obstacles, checks)
    grid: GridMap
    scenario: Scenario | None
    grid_paths: GridPaths  # cells, polylines, lengths, re-routed robots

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
        raise UsageError(f"import movingai: --{what} must be > 0 (or a range 0 < LO <= HI)")
    return lo, hi


def _draw(value: Range, n: int, seed: int, what: str) -> np.ndarray:
    lo, hi = _check_range(value, what)
    if lo == hi:
        return np.full(n, lo)
    return _rng(seed, what).uniform(lo, hi, n)


def _meta_value(value: Range) -> float | list[float]:
    if isinstance(value, int | float):
        return float(value)
    return [float(v) for v in value]


def _is_range(value: Range) -> bool:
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
            f"--agents {n} asked"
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
            f"agents, fewer than --agents {n}"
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
    }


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
    that planners keep these paths. Bad files raise `InputError` ("FILE:LINE: message"), bad parameters `UsageError`.
    """
    t0 = time.perf_counter()
    if agents is None or isinstance(agents, bool) or int(agents) != agents or agents < 1:
        raise UsageError(f"import movingai: --agents must be an integer >= 1, got {agents!r}")
    n = int(agents)
    if paths not in MODES:
        raise UsageError(
            f"import movingai: --paths must be one of {', '.join(MODES)}, got {paths!r}"
        )
    if not (isinstance(cell, int | float) and math.isfinite(cell) and cell > 0):
        raise UsageError(f"import movingai: --cell must be > 0, got {cell!r}")
    if int(repair_rounds) != repair_rounds or repair_rounds < 0:
        raise UsageError(f"import movingai: --repair-rounds must be >= 0, got {repair_rounds!r}")
    if int(path_rounds) != path_rounds or path_rounds < 1:
        raise UsageError(f"import movingai: --path-rounds must be >= 1, got {path_rounds!r}")
    cell = float(cell)
    r_lo, r_hi = _check_range(radius, "radius")
    if r_hi > cell / 2 + 1e-12:
        raise UsageError(
            f"import movingai: --radius {r_hi:g} m does not fit: paths through cell centres keep "
            f"only cell/2 = {cell / 2:g} m from blocked cells (and from robots in neighbouring "
            f"cells)"
        )
    _check_range(vmax, "vmax")
    _check_range(amax, "amax")

    grid = read_map(map_path)
    scenario = read_scenario(scen_path) if scen_path is not None else None
    planner = GridPlanner(grid.free, cell)
    labels = planner.components()
    if scenario is None:
        starts, goals = _random_pairs(grid, planner, labels, n, seed)
    else:
        chosen = _scenario_agents(scenario, grid, n, seed, shuffle)
        starts = np.array([planner.index(*a.start) for a in chosen], dtype=np.int64)
        goals = np.array([planner.index(*a.goal) for a in chosen], dtype=np.int64)
        for a, s, g in zip(chosen, starts, goals, strict=True):
            if labels[s] != labels[g]:
                raise InputError(
                    f"{scenario.source}:{a.line}: goal {a.goal} is not reachable from start "
                    f"{a.start} on {grid.name}"
                )
    radii = _draw(radius, n, seed, "radius")
    vmaxs = _draw(vmax, n, seed, "vmax")
    amaxs = _draw(amax, n, seed, "amax")
    result = plan_paths(
        planner, starts, goals, radii, paths, int(repair_rounds), vmaxs, amaxs, int(path_rounds)
    )
    ids = [f"a{k}" for k in range(n)]
    robots = tuple(
        Robot(ids[k], float(radii[k]), float(vmaxs[k]), float(amaxs[k]), result.points[k])
        for k in range(n)
    )
    seeded = scenario is None or shuffle or any(_is_range(v) for v in (radius, vmax, amax))
    cycle_robots = [ids[k] for k in result.cycle]
    routed = result.congestion
    meta = {
        "family": "movingai",
        "map": grid.name,
        "scenario": scenario.name if scenario is not None else None,
        "agents": n,
        "seed": int(seed),
        "shuffle": bool(shuffle) and scenario is not None,
        "paths": paths,
        **_route_meta(result),
        "cell": cell,
        "radius": _meta_value(radius),
        "vmax": _meta_value(vmax),
        "amax": _meta_value(amax),
        "repair_rounds": int(result.repair_rounds),
        "repair_limit": int(repair_rounds),
        "rerouted_robots": [ids[k] for k in result.rerouted],
        "cycle_robots": cycle_robots,
        "sequentially_feasible": not cycle_robots,
        "map_size": [grid.width, grid.height],
        "y_axis": "down",
        "fixed_paths": bool(fixed_paths),
    }
    if routed is not None:  # the order the paths were routed in: a priority hint for planners
        meta["priority"] = [ids[k] for k in routed.order.tolist()]
    instance = Instance(
        name=_name(grid, scenario, n, seed, seeded, paths) + ("-fixed" if fixed_paths else ""),
        robots=robots,
        meta=meta,
        obstacles=blocked_polygons(grid.free, cell),
        grid=None if fixed_paths else GridSpace(cell, grid.free),
    )
    instance.check_obstacles(grid.source)
    return MapImport(
        instance=instance,
        cycle_robots=cycle_robots,
        repair_rounds=int(result.repair_rounds),
        path_lengths=result.lengths,
        shortest_lengths=result.shortest_lengths,
        seconds=time.perf_counter() - t0,
        grid=grid,
        scenario=scenario,
        grid_paths=result,
    )


# ----------------------------------------------------------------------------- command line


def value_or_range(text: str) -> float | tuple[float, float]:
    """`V` or `LO:HI` (both > 0, LO <= HI)."""
    lo, sep, hi = text.partition(":")
    try:
        values: tuple[float, ...] = (float(lo), float(hi)) if sep else (float(text),)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number or a range LO:HI, got {text!r}"
        ) from None
    if not all(math.isfinite(v) and v > 0 for v in values) or values[0] > values[-1]:
        raise argparse.ArgumentTypeError(
            f"must be > 0 (a range LO:HI needs 0 < LO <= HI): {text!r}"
        )
    return (values[0], values[1]) if sep else values[0]


def add_command(sub) -> None:
    from stsf.benchmarks.argtypes import positive_float, positive_int

    imp = sub.add_parser("import", help="import instances from other formats (movingai)")
    kinds = imp.add_subparsers(dest="source", required=True, parser_class=type(imp))
    p = kinds.add_parser(
        "movingai",
        help="a MovingAI grid map (.map) with a scenario (.scen) or random pairs",
        description="Build an stsf-instance/1 from a MovingAI map: robots on cell centres, "
        "8-connected paths without corner cutting, blocked cells as obstacles.",
    )
    p.add_argument("map", metavar="MAP", help="the .map file")
    p.add_argument("--scen", metavar="FILE", help="scenario (.scen); default: random pairs")
    p.add_argument("--agents", "-n", type=positive_int, required=True, metavar="N")
    p.add_argument("--seed", "-s", type=int, default=1, metavar="S")
    p.add_argument(
        "--shuffle",
        action="store_true",
        help="take N agents of the scenario after a seeded shuffle",
    )
    p.add_argument(
        "--paths",
        choices=MODES,
        default=DEFAULT_MODE,
        help=f"path mode (default {DEFAULT_MODE}: space-time routing around the other robots)",
    )
    p.add_argument(
        "--path-rounds",
        type=int,
        default=DEFAULT_ROUNDS,
        metavar="K",
        help=f"rounds of congestion routing, each in a new order (default {DEFAULT_ROUNDS})",
    )
    p.add_argument("--cell", type=positive_float, default=1.0, metavar="M", help="cell size (m)")
    for flag, default, unit in (("radius", 0.3, "m"), ("vmax", 1.0, "m/s"), ("amax", 1.0, "m/s^2")):
        p.add_argument(
            f"--{flag}",
            type=value_or_range,
            default=default,
            metavar="V|LO:HI",
            help=f"robot {flag} in {unit} (default {default}); LO:HI draws it per robot",
        )
    p.add_argument(
        "--repair-rounds",
        type=int,
        default=DEFAULT_REPAIR_ROUNDS,
        metavar="K",
        help=f"rounds of precedence-cycle repair (default {DEFAULT_REPAIR_ROUNDS})",
    )
    p.add_argument(
        "--fixed-paths",
        action="store_true",
        help="write no free-space field (grid): planners keep these paths",
    )
    p.add_argument("-o", "--output", metavar="FILE", help="output file (default: stdout)")
    p.set_defaults(func=cmd_import_movingai)
    from .mapfplan import add_import_kind

    add_import_kind(kinds)


def cmd_import_movingai(args: argparse.Namespace) -> int:
    if args.output and args.output != "-" and Path(args.output).is_dir():
        raise UsageError(f"{args.output}: is a directory")
    if args.repair_rounds < 0:
        raise UsageError(f"import movingai: --repair-rounds must be >= 0, got {args.repair_rounds}")
    result = import_movingai(
        args.map,
        args.scen,
        agents=args.agents,
        seed=args.seed,
        paths=args.paths,
        cell=args.cell,
        radius=args.radius,
        vmax=args.vmax,
        amax=args.amax,
        shuffle=args.shuffle,
        repair_rounds=args.repair_rounds,
        path_rounds=args.path_rounds,
        fixed_paths=args.fixed_paths,
    )
    instance = result.instance
    data = instance.to_dict()
    Instance.from_dict(data, f"<import of {args.map}>")  # what is written loads as it is
    if result.cycle_robots:
        ids = result.cycle_robots
        shown = ", ".join(ids[:20]) + (f", ... ({len(ids)} robots)" if len(ids) > 20 else "")
        how = (
            "with shortest paths (--paths avoid-endpoints keeps off other agents' starts and goals)"
            if args.paths == "shortest"
            else f"after {result.repair_rounds} rounds of repair"
        )
        print(
            f"stsf: import movingai: warning: {instance.name}: the precedence graph has a cycle "
            f"{how}, through robots {shown}: no schedule exists along these paths",
            file=sys.stderr,
        )
    write_json(data, args.output or "-")
    ratio = result.path_lengths.sum() / result.shortest_lengths.sum()
    print(
        f"{'wrote ' + args.output + ': ' if args.output and args.output != '-' else ''}"
        f"{instance.name}, {instance.n} robots, {len(instance.obstacles)} obstacles, "
        f"paths {args.paths} (total length {ratio:.4f} x shortest), "
        f"{'acyclic' if result.acyclic else 'CYCLE'}, {result.seconds:.2f} s",
        file=sys.stderr,
    )
    return 0


__all__ = ["MapImport", "blocked_polygons", "import_movingai", "value_or_range"]
