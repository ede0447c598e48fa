"""Re-routing robots of a plan on an instance whose free space is known (its `grid` field).

A move of `stsf-lns`: some robots (those that set R_A, or wait longest) get new routes by the
earliest-arrival space-time search of `stsf.paths.spacetime` against the motion of every other
robot in the current plan, then the plan is made exact again on the new paths:

1. the new instance and its conflict, timing and precedence models (`Problem.with_paths`:
   only the boxes of pairs with a re-routed robot are computed; inside R_C);
2. every other robot keeps its motion: its first arrival at each checkpoint of the new model
   is the old one and it leaves each checkpoint as late as that allows (a wait at a checkpoint
   that no longer exists moves back to the checkpoint before it). Entries into boxes come no
   earlier and exits no later than before, so every box between two unchanged robots still
   holds in the same order;
3. the re-routed robots are planned by the exact single-robot planner against all of them.

The caller retimes the result (earliest schedule of its orders) and keeps it when R_A drops.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..paths.grid import GridPlanner
from ..paths.mapf import DiscretePlan, TableTooLarge, lacam, plan_path, refine
from ..paths.planning import DEFAULT_MODE, plan_paths
from ..paths.spacetime import SpaceTimeGrid, TimedPath, reservation_pad
from ..planners.instance import Instance
from ..planners.problem import Problem
from ..planners.timing import TimingModel
from ..planners.workspace import GridSpace
from .lockstep import plan_step
from .pts import PTS

# The refinement's budget is work, the states its searches expand, so that its plan is the
# same on a busy machine as on an idle one (room-32-32-4 at 200 agents gave 64-87 steps when
# it had 3 s of wall time): this many a nominal second (4.6 M/s on room-32-32-4 at 200 agents,
# 2.9 M/s on empty-16-16 at 100, at a load of 3 on this machine), and at most REFINE_CPU_CAP
# times its nominal seconds of CPU time (large maps, where a search costs more; CPU time, not
# wall time, so that other processes' load does not cut it short either).
REFINE_EXPANSIONS_PER_SECOND = 4e6
REFINE_CPU_CAP = 4.0


@dataclass
class Rerouted:
    problem: Problem  # the models of the instance with the new paths
    schedule: list[np.ndarray]  # a box-feasible schedule on them
    robots: list[int]  # the robots whose paths changed


class Router:
    """The grid of one instance as a graph and as a space-time reservation table."""

    def __init__(self, problem: Problem) -> None:
        grid = problem.instance.grid
        if grid is None:
            raise ValueError("the instance has no free-space field 'grid': paths are fixed")
        robots = problem.instance.robots
        self.planner = GridPlanner(grid.free, grid.cell)
        self.space = SpaceTimeGrid(grid.free, grid.cell, radius=max(r.radius for r in robots))
        radii = np.array([r.radius for r in robots])
        self.vmax = np.array([r.vmax for r in robots])
        self.pad = reservation_pad(
            radii, self.vmax, self.vmax / [r.amax for r in robots], grid.cell
        )
        self._cells: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}

    def cells(self, problem: Problem) -> list[np.ndarray | None]:
        """Cells of every robot's path (None where a path is not a grid path), kept per robot
        while its path stays the same (re-routing changes a few paths at a time: computing
        all 200 again each time took 0.9 s of 10.7 on warehouse at 200 agents)."""
        grid = problem.instance.grid
        assert grid is not None
        out = []
        for k, robot in enumerate(problem.instance.robots):
            known = self._cells.get(k)
            if known is None or known[0] is not robot.path:
                known = (robot.path, grid.cells_of(robot.path))
                self._cells[k] = known
            out.append(known[1])
        return out


def timed_route(
    timing: TimingModel, schedule: np.ndarray, r: int, cells: np.ndarray, cell: float, width: int
) -> TimedPath:
    """Robot r's cells with the times of its ideal motion (`schedule`): it is present in a cell
    from when its centre comes within half a move of the cell's centre until it leaves that far
    (waits between centres included); stored as arrive/depart half a cell inside that span, the
    form `SpaceTimeGrid.reserve` widens again."""
    xy = np.column_stack([cells % width, cells // width])
    step = np.hypot(*np.diff(xy, axis=0).T) * cell
    s = np.concatenate([[0.0], np.cumsum(step)])
    half_in = np.concatenate([[0.0], step / 2])
    half_out = np.append(step / 2, 0.0)
    checkpoints, dep, v = timing.checkpoints[r], np.asarray(schedule), float(timing.vmax[r])
    h = 0.5 * cell / v
    enter = _first_time(checkpoints, dep, v, s - half_in)
    leave = _last_time(checkpoints, dep, v, s + half_out)
    enter[0] = 0.0
    leave[-1] = np.inf
    return TimedPath(cells, enter + h, np.maximum(leave - h, enter + h))


def _first_time(c: np.ndarray, dep: np.ndarray, v: float, s: np.ndarray) -> np.ndarray:
    """First time the ideal motion reaches arc length s (0 at s <= 0)."""
    j = np.clip(np.searchsorted(c, s, side="left") - 1, 0, len(dep) - 1)
    return np.where(s <= 0.0, 0.0, dep[j] + (s - c[j]) / v)


def _last_time(c: np.ndarray, dep: np.ndarray, v: float, s: np.ndarray) -> np.ndarray:
    """Last time the ideal motion is at arc length s (inf at the goal)."""
    j = np.clip(np.searchsorted(c, s, side="right") - 1, 0, len(dep) - 1)
    t = dep[j] + (s - c[j]) / v
    return np.where(s >= c[-1], np.inf, t)


def carried_schedule(old: TimingModel, r: int, dep: np.ndarray, new: TimingModel) -> np.ndarray:
    """Robot r's motion on the checkpoints of `new` (same path): first arrivals kept, each
    departure as late as they allow (module docstring, step 2)."""
    arrive = _first_time(
        old.checkpoints[r], np.asarray(dep), float(old.vmax[r]), new.checkpoints[r]
    )
    return arrive[1:] - new.travel[r]


def reroute(
    problem: Problem,
    schedule: list[np.ndarray],
    robots: list[int],
    router: Router,
) -> Rerouted | None:
    """New routes for `robots` against the others' motion and the exact plan on them (module
    docstring); None if no route changes or a re-routed robot cannot be scheduled."""
    grid = problem.instance.grid
    assert grid is not None
    cells = router.cells(problem)
    movable = [r for r in robots if cells[r] is not None]
    if not movable:
        return None
    space, timing = router.space, problem.timing
    space.clear()
    for q, c in enumerate(cells):
        if c is not None and q not in movable:
            space.reserve(
                timed_route(timing, schedule[q], q, c, grid.cell, grid.width),
                router.vmax[q],
                router.pad[q],
            )
    changed: dict[int, np.ndarray] = {}
    for r in movable:
        old = cells[r]
        assert old is not None
        route = space.search(old[0], old[-1], router.vmax[r])
        if route is None:
            continue
        space.reserve(route, router.vmax[r], router.pad[r])
        if not np.array_equal(route.cells, old):
            changed[r] = route.cells
    if not changed:
        return None
    paths = {r: router.planner.points(c) for r, c in changed.items()}
    new = problem.with_paths(paths)
    pts = PTS(new)
    for q in range(new.instance.n):
        if q not in changed:
            pts.fix(q, carried_schedule(timing, q, schedule[q], new.timing))
    for r in changed:
        if not pts.insert(r):
            return None
    return Rerouted(new, pts.schedules(), sorted(changed))


def endpoint_cells(instance: Instance) -> tuple[GridSpace, list[int], list[int]] | None:
    """The instance's grid and every robot's start and goal cell on it (flat indices), or None
    when some path is not a grid path."""
    grid = instance.grid
    assert grid is not None
    cells = [grid.cells_of(r.path) for r in instance.robots]
    if any(c is None for c in cells):
        return None
    starts = [int(c[0]) for c in cells if c is not None]
    return grid, starts, [int(c[-1]) for c in cells if c is not None]


def reroute_all(problem: Problem, slice_factor: float | None) -> Problem | None:
    """The models of the instance with every robot routed anew by congestion-aware space-time
    routing (`stsf.paths`, the default path mode of map imports), the routing order as its
    priority hint; None if some path is not a grid path. For instances whose own paths give no
    plan to start from (a precedence cycle no ordering gets round)."""
    located = endpoint_cells(problem.instance)
    if located is None:
        return None
    grid, starts, goals = located
    instance, robots = problem.instance, problem.instance.robots
    routed = plan_paths(
        GridPlanner(grid.free, grid.cell),
        np.array(starts),
        np.array(goals),
        np.array([r.radius for r in robots]),
        vmax=np.array([r.vmax for r in robots]),
        amax=np.array([r.amax for r in robots]),
    )
    moved = dataclasses.replace(
        instance.with_paths(dict(enumerate(routed.points))),
        priority=None
        if routed.congestion is None
        else tuple(robots[k].id for k in routed.congestion.order.tolist()),
        routing=DEFAULT_MODE,
    )
    return Problem.build(moved, slice_factor=slice_factor)


@dataclass
class DiscreteRoutes:
    """A discrete MAPF plan on an instance's grid, as paths: the instance with every robot on
    its plan path, and each robot's distance along it at every timestep."""

    instance: Instance
    arcs: list[np.ndarray]
    plan: DiscretePlan

    @property
    def step(self) -> float:
        """Seconds per timestep (`plan_step`: the plan's longest move at its robot's vmax)."""
        return plan_step(self.instance, self.arcs)


def discrete_routes(
    instance: Instance,
    time_limit: float | None = None,
    refine_seconds: float = 0.0,
    refine_while_paying: bool = False,
) -> DiscreteRoutes | None:
    """Every robot on the path of a discrete MAPF plan (`stsf.paths.mapf.lacam`, then `refine`d
    for `refine_seconds` of nominal work: robots may step aside and come back, so goals in
    doorways are no cycle); each path is its cells with waits dropped. With
    `refine_while_paying` the refinement goes on in chunks of that work while they pay under
    the rt rule (a timestep of the slowest robot costs cell / vmax of R_A), within
    `time_limit` in all. None when some path is not a grid path or no plan is found in
    `time_limit`."""
    located = endpoint_cells(instance)
    if located is None:
        return None
    grid, starts, goals = located
    try:
        plan = lacam(grid.free, starts, goals, time_limit=time_limit)
    except TableTooLarge:  # no discrete route here: the caller plans without one
        return None
    if plan is None:
        return None
    if refine_seconds > 0:  # a budget of work, capped in CPU time
        work = int(REFINE_EXPANSIONS_PER_SECOND * refine_seconds)
        step = grid.cell / min(r.vmax for r in instance.robots)
        pays = refine_seconds / step if refine_while_paying else None
        left = math.inf if time_limit is None else max(time_limit - plan.seconds, 0.0)
        cap = REFINE_CPU_CAP * refine_seconds
        plan = refine(grid.free, plan, left, work=work, pays=pays, total_limit=left, cpu_limit=cap)
    paths, arcs = {}, []
    for k in range(instance.n):
        xy = np.column_stack([plan.cells[:, k] % grid.width, plan.cells[:, k] // grid.width])
        paths[k], arc = plan_path(xy, grid.cell)
        arcs.append(arc)
    moved = instance.with_paths(paths)
    arcs = [
        a * (r.length / a[-1]) if a[-1] > 0 else a for a, r in zip(arcs, moved.robots, strict=True)
    ]
    return DiscreteRoutes(moved, arcs, plan)
