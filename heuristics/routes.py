"""Plans made of timed routes on a map's reservation table: `stsf-lns`'s path for large fleets.

On an instance with a `grid` whose paths run between cell centres, the space-time reservation
table of `stsf.paths.spacetime` is a conflict model of its own (DESIGN §13): a robot reserves
the cells it is present in and the 2 x 2 blocks its moves cross, widened by `reservation_pad`,
and robots whose presences keep out of each other's reservations never touch, as long as every
safety distance is at most cell / sqrt 2. Its size grows with the cells of the routes, not with
the pairs of robots whose paths meet, so it stays small where the box model of §5 grows
quadratically (1,000 robots on warehouse-20-40-10-2-2: 1.4 million boxes, 2.6 million
checkpoints, against one row per cell and block).

- `RouteTable.schedule`: every robot along its own path, in priority order, each as early as the
  robots before it allow (safe-interval search on the chain of its cells): the plan of the
  paths as the import's congestion routing timed them, made exact.
- `RouteTable.reroute`: a large-neighbourhood move. Some robots' reservations are taken out and
  each gets the earliest route against all the others (space-time A*, any path); the plan is
  kept when R_A falls, or stays and the sum of arrivals falls.

A route plan is realized by the shared realizer (DESIGN §6) and verified like every plan.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..paths.grid import GridPlanner
from ..paths.spacetime import (
    OwnedReservations,
    SavedReservations,
    SpaceTimeGrid,
    TimedPath,
    reservation_pad,
    reservations_keep_apart,
)
from ..planners.base import Clock, Halt, Termination
from ..planners.instance import Instance
from ..planners.precedence import PrecedenceGraph, endpoint_precedence_edges
from ..planners.progress_bar import progress_bar
from ..planners.stopping import Progress, rt_halt
from ..planners.timing import realize
from ..planners.trajectory import Trajectory
from .lockstep import lockstep_departures

TIE_TOLERANCE = 1e-9  # relative: R_A within this counts as "not worse"
FIELD_TOLERANCE = 1e-6  # relative: distance fields are kept in single precision


class RouteHalt(enum.StrEnum):
    """Why re-routing ends on its own (of route plans here, and of box-model plans in
    stsf-lns's phase 1b)."""

    NOT_REROUTABLE = "R_A set by robots on shortest routes that never wait"
    NO_BETTER_ROUTES = "no better routes"

    @property
    def termination(self) -> Termination:
        return Termination.CONVERGED


@dataclass(frozen=True)
class RoutePolicy:
    """How route plans are improved (`improve`)."""

    stop: str = "rt"  # the stopping rule (planners/stopping.py): rt or limit
    # robots per move: the one that sets R_A and robots that pass its cells around its time
    # (4 as stsf-lns's re-routing of box-model plans: few enough that each finds room)
    size: int = 4
    tries: int = 8  # moves in a row without a better plan that end the run
    max_moves: int | None = None


@dataclass
class RoutePlan:
    """One timed route per robot (agent order) and the robots whose route left their path."""

    routes: list[TimedPath]
    tau: np.ndarray
    rerouted: frozenset[int] = frozenset()

    @cached_property  # routes are never changed in place: a move makes a new plan
    def arrival(self) -> np.ndarray:
        """Real arrival per robot: the route's ideal arrival plus tau (DESIGN §6)."""
        return np.array([r.arrival for r in self.routes]) + self.tau

    @property
    def actuation_time(self) -> float:
        return float(self.arrival.max(initial=0.0))

    @cached_property
    def stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every route's cells and arrivals one after another, and the robot of each."""
        cells = np.concatenate([r.cells for r in self.routes])
        arrive = np.concatenate([r.arrive for r in self.routes])
        owner = np.repeat(np.arange(len(self.routes)), [len(r.cells) for r in self.routes])
        return cells, arrive, owner

    @property
    def tie_slack(self) -> float:
        """How much later an R_A may be and still count as this plan's (TIE_TOLERANCE)."""
        return TIE_TOLERANCE * max(1.0, float(self.arrival.max()))

    def better_than(self, other: RoutePlan) -> bool:
        """Lower R_A, or the same R_A and a lower sum of arrivals."""
        mine, theirs = self.arrival, other.arrival
        slack = other.tie_slack
        if mine.max() < theirs.max() - slack:
            return True
        return bool(mine.max() <= theirs.max() + slack and mine.sum() < theirs.sum() - slack)


def not_applicable(instance: Instance) -> str | None:
    """Why route plans do not apply to `instance` (None when they do): they need a grid, paths
    between its cell centres and safety distances of at most cell / sqrt 2."""
    grid = instance.grid
    if grid is None:
        return "no grid: the paths are fixed polylines"
    radii = np.array([r.radius for r in instance.robots])
    if not reservations_keep_apart(radii, grid.cell):
        return "robots too wide for the reservation model (r_i + r_j > cell / sqrt 2)"
    for robot in instance.robots:
        if grid.cells_of(robot.path) is None:
            return f"robot {robot.id}: its path does not run between cell centres"
    return None


def shared_cell_pairs(cells: list[np.ndarray]) -> int:
    """Pairs of robots whose paths (flat cell indices) share a cell, counted per cell: what the
    box model of the paths grows with (2.1-3.3 boxes each on the shared maps)."""
    visits = np.bincount(np.concatenate([np.unique(c) for c in cells]))
    return int((visits * (visits - 1) // 2).sum())


def grid_cells(instance: Instance) -> list[np.ndarray] | None:
    """Every robot's path as cells of the instance's grid, None if some path is no grid path
    (or there is no grid)."""
    grid = instance.grid
    if grid is None:
        return None
    cells = [grid.cells_of(r.path) for r in instance.robots]
    return None if any(c is None for c in cells) else [c for c in cells if c is not None]


class RouteTable:
    """The reservation table of one instance's grid, with its robots' paths as cells."""

    def __init__(self, instance: Instance) -> None:
        reason = not_applicable(instance)
        if reason is not None:
            raise ValueError(reason)
        grid = instance.grid
        assert grid is not None
        robots = instance.robots
        self.instance = instance
        self.radii = np.array([r.radius for r in robots])
        self.vmax = np.array([r.vmax for r in robots])
        self.tau = np.array([r.tau for r in robots])
        self.pad = reservation_pad(self.radii, self.vmax, self.tau, grid.cell)
        self.space = SpaceTimeGrid(grid.free, grid.cell, radius=float(self.radii.max()))
        self.owned = OwnedReservations(self.space, self.vmax, self.pad)
        self.planner = GridPlanner(grid.free, grid.cell)
        cells = [grid.cells_of(r.path) for r in robots]
        self.cells: list[np.ndarray] = [c for c in cells if c is not None]

    def order(self) -> list[int]:
        """The instance's priority order (the order its paths were routed in) where it names
        one, else a topological order of its endpoint precedence graph, longest time alone
        first (an order no path of which passes a start still occupied or a goal taken)."""
        given = self.instance.priority_order()
        if given is not None:
            return given
        points = [r.path for r in self.instance.robots]
        graph = PrecedenceGraph.from_edges(
            self.instance.n, endpoint_precedence_edges(points, self.radii)
        )
        alone = [-r.min_travel_time() for r in self.instance.robots]
        order = graph.topological_order(priority=alone)
        return list(np.argsort(alone, kind="stable")) if order is None else list(order)

    def schedule(self, order: list[int]) -> RoutePlan | None:
        """Every robot along its own path in `order`, each as early as the robots before it
        allow; a robot that cannot follow its path behind them (one parks on it for ever) is
        routed anew. A robot not yet planned holds its start as long as it needs to leave it.
        None if some robot finds no route at all."""
        space = self.space
        space.clear()
        space.hold_starts([int(c[0]) for c in self.cells], self.vmax, self.tau)
        routes: list[TimedPath | None] = [None] * len(self.cells)
        for r in progress_bar(order, "timing routes"):
            cells, vmax = self.cells[r], float(self.vmax[r])
            space.hold[cells[0]] = 0.0
            route = space.follow(cells, vmax)
            if route is None:
                route = self._earliest(r)
            if route is None:
                return None
            self.reserve(r, route)
            routes[r] = route
        timed = [route for route in routes if route is not None]
        moved = [r for r, route in enumerate(timed) if len(route.cells) != len(self.cells[r])]
        moved += [
            r
            for r, route in enumerate(timed)
            if r not in moved and not np.array_equal(route.cells, self.cells[r])
        ]
        return RoutePlan(timed, self.tau, frozenset(moved))

    def reroute(self, plan: RoutePlan, robots: list[int]) -> RoutePlan | None:
        """`robots` routed anew, in that order, each by the earliest route against every other
        robot's reservations; None if one of them finds none, or arrives so late that the
        result cannot be `better_than` `plan` (the rest are not searched; the table then
        holds the others and those routed so far)."""
        moving = set(robots)
        self._reserve_all_but(plan, moving)
        routes = list(plan.routes)
        too_late = float(plan.arrival.max()) + plan.tie_slack  # `better_than`'s R_A test
        for r in robots:
            route = self._earliest(r)
            if route is None or route.arrival + self.tau[r] > too_late:
                return None
            self.owned.add(r, route)
            routes[r] = route
        changed = {r for r in robots if not np.array_equal(routes[r].cells, self.cells[r])}
        return RoutePlan(routes, self.tau, frozenset((plan.rerouted - moving) | changed))

    def reserve(self, r: int, route: TimedPath) -> None:
        """Reserve robot r's `route` on the table, padded for that robot."""
        self.space.reserve(route, float(self.vmax[r]), pad=float(self.pad[r]))

    def reserved_except(self, plan: RoutePlan, robots: set[int]) -> SavedReservations:
        """The table holding every robot's route but those of `robots`, saved (`restore`)."""
        self._reserve_all_but(plan, robots)
        return self.space.save()

    def route_alone(self, plan: RoutePlan, r: int) -> RoutePlan | None:
        """Robot r's earliest route against the reservations on the table (which must hold
        every other robot's), in `plan`; None if it finds none."""
        route = self._earliest(r)
        if route is None:
            return None
        routes = list(plan.routes)
        routes[r] = route
        left = not np.array_equal(route.cells, self.cells[r])
        rerouted = (plan.rerouted | {r}) if left else (plan.rerouted - {r})
        return RoutePlan(routes, self.tau, frozenset(rerouted))

    def _reserve_all_but(self, plan: RoutePlan, robots: set[int]) -> None:
        """The table holding every route of `plan` but those of `robots` (and no start holds),
        changed from what it held where that is cheaper (`OwnedReservations`)."""
        self.owned.reserve_only(
            {r: route for r, route in enumerate(plan.routes) if r not in robots}
        )

    def _earliest(self, r: int) -> TimedPath | None:
        """Robot r's earliest route from its start to its goal against the table."""
        cells = self.cells[r]
        return self.space.search(int(cells[0]), int(cells[-1]), float(self.vmax[r]))

    def trajectories(self, plan: RoutePlan) -> list[Trajectory]:
        """The realized motion of every robot; a robot off its instance path carries its route's
        polyline (as re-routed map solutions do, DESIGN §4)."""
        grid = self.instance.grid
        assert grid is not None
        out = []
        for r, (robot, route) in enumerate(zip(self.instance.robots, plan.routes, strict=True)):
            checkpoints, departures = route.motion(grid.width, grid.cell)
            knots = realize(checkpoints, departures, robot.vmax, robot.tau)
            path = self.planner.points(route.cells) if r in plan.rerouted else None
            out.append(Trajectory(robot.id, knots, path))
        return out

    def shared_cell_pairs(self) -> int:
        """`shared_cell_pairs` of the robots' paths."""
        return shared_cell_pairs(self.cells)

    def improvable(self, plan: RoutePlan) -> bool:
        """Could a new route lower R_A? Not when every robot that sets it arrives as early as
        the timing model lets it alone on a shortest grid path: its length (DistanceField) at
        vmax, plus tau."""
        arrival = plan.arrival
        for r in np.flatnonzero(arrival >= arrival.max() - 1e-9).tolist():
            robot = self.instance.robots[r]
            start, goal = int(self.cells[r][0]), int(self.cells[r][-1])
            shortest = float(self.space.distances.from_cell(goal)[start])
            alone = shortest / robot.vmax + robot.tau
            if arrival[r] > alone * (1 + FIELD_TOLERANCE) + 1e-9:
                return True
        return False

    def neighbourhood(self, plan: RoutePlan, size: int, rng: np.random.Generator) -> list[int]:
        """Robots to route anew: one that sets R_A, then robots whose routes pass its cells
        while it is there, nearest in time first, then random ones; `size` in all."""
        arrival = plan.arrival
        latest = np.flatnonzero(arrival >= arrival.max() - 1e-9)
        first = int(rng.choice(latest))
        chosen = [first]
        near = self._passing(plan, first)
        chosen += near[: max(0, size - 1 - size // 4)].tolist()
        rest = np.setdiff1d(np.arange(len(plan.routes)), chosen)
        chosen += rng.permutation(rest)[: max(0, size - len(chosen))].tolist()
        return chosen[:size]

    def _passing(self, plan: RoutePlan, first: int) -> np.ndarray:
        """The robots whose routes pass a cell of robot `first`'s route, nearest first: by the
        least gap between their arrival in such a cell and `first`'s departure from it (its
        last departure where it passes a cell twice), ties by index."""
        route = plan.routes[first]
        last = len(route.cells) - 1 - np.unique(route.cells[::-1], return_index=True)[1]
        on_route = np.zeros(self.space.free.size, dtype=np.bool_)
        leave = np.zeros(self.space.free.size)
        on_route[route.cells[last]] = True
        leave[route.cells[last]] = route.depart[last]
        cells, arrive, owner = plan.stacked
        hit = np.flatnonzero(on_route[cells] & (owner != first))
        owners = owner[hit]  # in order: the routes lie one after another
        if len(owners) == 0:
            return owners
        begins = np.flatnonzero(np.concatenate([[True], owners[1:] != owners[:-1]]))
        met = owners[begins]
        gap = np.minimum.reduceat(np.abs(arrive[hit] - leave[cells[hit]]), begins)
        return met[np.lexsort((met, gap))]


def lockstep_plan(table: RouteTable, arcs: list[np.ndarray], step: float) -> RoutePlan | None:
    """The timed routes of a discrete plan executed in lockstep (heuristics/lockstep.py) on
    the table's instance (robots on the plan's paths, `arcs[k]` robot k's distance along its
    path at every timestep): the same ideal motion of the shared timing model, so the table can
    route some robots anew against the others' lockstep motion. None where a robot's distinct
    positions are not the cells of its path."""
    routes = []
    for r, arc in enumerate(arcs):
        checkpoints, departures = lockstep_departures(arc, step)
        cells = table.cells[r]
        if len(cells) != len(checkpoints):
            return None
        arrive = np.r_[0.0, departures + np.diff(checkpoints) / table.vmax[r]]
        routes.append(TimedPath(cells, arrive, np.r_[departures, np.inf]))
    return RoutePlan(routes, table.tau)


@dataclass
class RouteSearch:
    """What an improvement run of route plans did (`improve`)."""

    moves: int = 0
    accepted: int = 0
    seconds: float = 0.0
    halt: str = ""

    def move_done(self, began: float, clock: Clock, progress: Progress) -> None:
        """Count a move that began at `began` (seconds on `clock`), a piece of the rule's history."""
        spent = clock.elapsed() - began
        self.moves += 1
        self.seconds += spent
        progress.piece_done(spent, clock.elapsed())

    def as_dict(self) -> dict[str, object]:
        return {
            "moves": self.moves,
            "accepted": self.accepted,
            "seconds": round(self.seconds, 6),
            "halt": self.halt,
        }


def improve(
    table: RouteTable,
    plan: RoutePlan,
    clock: Clock,
    progress: Progress,
    policy: RoutePolicy,
    rng: np.random.Generator,
) -> tuple[RoutePlan, RouteSearch]:
    """Re-routing moves (`RouteTable.reroute` on a `neighbourhood`) while R_A can still fall
    by a new route and the stopping rule finds another move worth its cost."""
    search = RouteSearch()
    failed = 0
    while True:
        halt = _halt(table, plan, clock, progress, policy, search)
        if halt is not None:
            search.halt = halt
            return plan, search
        began = clock.elapsed()
        robots = table.neighbourhood(plan, policy.size, rng)
        candidate = table.reroute(plan, robots)
        search.move_done(began, clock, progress)
        if candidate is not None and candidate.better_than(plan):
            plan, failed = candidate, 0
            search.accepted += 1
            progress.record(clock.elapsed(), plan.actuation_time)
        else:
            failed += 1
            if failed >= policy.tries:
                search.halt = RouteHalt.NO_BETTER_ROUTES
                return plan, search


FINISH_POOL = 32  # robots left out of the saved table: the latest, whom the moves re-route


def improve_latest(
    table: RouteTable, plan: RoutePlan, clock: Clock, progress: Progress, policy: RoutePolicy
) -> tuple[RoutePlan, RouteSearch]:
    """Moves of one robot each, the one that sets R_A (the others' motion kept: a plan made
    elsewhere, such as a discrete plan in lockstep), routed anew against all the others while
    it arrives earlier and the stopping rule finds another move worth its cost. The others are
    reserved once, but for the latest FINISH_POOL, which each move reserves again; a move whose
    robot lies outside that pool builds the table again with a pool twice as large. The first
    build is paid whatever the moves find: `progress` (no history yet) starts after it."""
    search, size = RouteSearch(), FINISH_POOL
    pool = _latest(plan, size)
    saved = table.reserved_except(plan, pool)
    progress.record(clock.elapsed(), plan.actuation_time)
    while (halt := _halt(table, plan, clock, progress, policy, search)) is None:
        began = clock.elapsed()
        latest = int(np.argmax(plan.arrival))
        if latest not in pool:
            size *= 2
            pool = _latest(plan, size)
            saved = table.reserved_except(plan, pool)
        table.space.restore(saved)
        for r in pool - {latest}:
            table.reserve(r, plan.routes[r])
        candidate = table.route_alone(plan, latest)
        search.move_done(began, clock, progress)
        if candidate is None or not candidate.better_than(plan):
            halt = RouteHalt.NO_BETTER_ROUTES  # the same robot alone again finds the same
            break
        plan = candidate
        search.accepted += 1
        progress.record(clock.elapsed(), plan.actuation_time)
    search.halt = halt
    return plan, search


def _latest(plan: RoutePlan, size: int) -> set[int]:
    """The `size` robots of `plan` that arrive last."""
    return set(np.argsort(-plan.arrival, kind="stable")[:size].tolist())


def _halt(table, plan, clock, progress, policy, search) -> str | None:
    """Why the improvement run ends before its next move (None: it goes on)."""
    if clock.expired():
        return Halt.TIME_LIMIT
    if policy.max_moves is not None and search.moves >= policy.max_moves:
        return Halt.MOVE_LIMIT
    if progress.proven_optimal():
        return Halt.BOUND_MET
    if not table.improvable(plan):
        return RouteHalt.NOT_REROUTABLE
    if policy.stop == "rt" and search.moves > 0:
        return rt_halt(progress, clock.elapsed())
    return None
