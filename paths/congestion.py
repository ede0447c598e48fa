"""Congestion-aware paths: prioritized space-time routing, the default path mode of map imports.

A path is chosen for what it costs in time among the others, not for its length alone: the
robots are routed one after another in a priority order, each by the earliest-arrival search of
`spacetime` against the timed routes of the robots before it. A route that would meet another
robot head-on in a one-lane aisle, cross a busy junction at the wrong moment or queue behind a
stream is late in that search, so it goes round: contraflow and vertex load are paid in the
currency the schedule pays them in, seconds of waiting, and only where the robots really meet
(a lane used both ways at different times is fine). Unplanned robots hold their start cells
for the time they need to leave (h + tau + one move).

Endpoint rules keep the precedence graph of the paths acyclic (DESIGN §7), so the instance stays
sequentially feasible: a robot never passes the start of a robot below it in the order (that one
would have to leave first) nor the goal of a robot above it (that one would have to wait for
it); it may pass the starts of robots above it (gone already) and the goals of robots below it
(they arrive later). The order is a topological order of the precedence graph of `fallback`
paths (the `avoid-endpoints` ones, repaired: each touches the fewest endpoints it can), so every
robot's fallback path keeps the rules and some route always exists; a robot that finds no
route in time keeps its fallback path. Where a robot's search fails under the rules, its
fallback path is taken (timed without waits).

Order: by the time alone on the shortest path, longest first (the robots that set R_A
choose first), shifted by `beta` seconds per shortest path of another robot through the robot's
goal (it parks late) minus through its start (it leaves early). Rounds: the first routes in a
topological order by that key (acyclic by construction); each next one in the plain order of
the key, now the last round's arrivals, latest first, where a robot with no route under the
rules may break the ones its fallback path breaks. The round with the earliest last arrival
among those whose paths are acyclic is kept. One round by default (`DEFAULT_ROUNDS`: where a
later round was kept, the plans were no earlier for it); when more are asked for, another runs
only while the last arrival is later than the longest robot alone by more than a round costs
(counted in expanded states, a deterministic measure of its time): at 3,000 robots a round
takes tens of seconds; and only after a round that was kept (maze-128-128-2 at 200 robots: the
second round arrived at 3,170 s against the first's 1,554 s, the third ran 23 s for a cyclic
set of paths).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..planners.precedence import PrecedenceGraph
from ..planners.progress_bar import progress_bar
from .grid import DistanceField, GridPlanner, path_length
from .repair import cycle_components
from .spacetime import SpaceTimeGrid, TimedPath, reservation_pad

# One round by default. Of 74 imports with three rounds (the 67 of the shared LaCAM3 table;
# maze-128-128-2 at 200, brc202d at 200 and 400, Paris_1_256 at 400 and 1,000 on other pairs,
# den520d and warehouse-20-40-10-2-2 at 1,000) a later round was kept on 3
# (warehouse-10-20-10-2-1 random-3 at 100 and 200 agents, empty-16-16 random-5 at 50), and there
# stsf-lns's plans from the first round's paths were as early or earlier (165.2 s against 167.0,
# 172.8 against 191.3, 21.0 both); the later rounds cost up to 3.5 x the first's expansions
# (maze-128-128-2 at 200: a second round arriving at 2,124.6 s against 1,553.8 s).
DEFAULT_ROUNDS = 1
DEFAULT_BETA = 1.0  # seconds of priority per shortest path through a robot's goal (or start)
# What a round costs, measured in the states its searches expand, so that the number of rounds
# does not depend on the machine: about 2 us each (warehouse-20-40-10-2-2, 1,000 robots)
SECONDS_PER_EXPANSION = 2e-6
# A robot's searches in a later round expand at most this many times what its searches took in
# the round before (and at least ROUND_BUDGET_FLOOR states): in an order against the precedence
# graph, searches that find no route under the rules spent the whole per-map budget
# (maze-128-128-2 at 200 robots: 197 failed searches, 30 s of a 46 s import).
ROUND_BUDGET_FACTOR = 4
ROUND_BUDGET_FLOOR = 2000


@dataclass
class CongestionRoutes:
    """Cells of every robot's route and the timed routes they came from (agent order)."""

    cells: list[np.ndarray]
    timed: list[TimedPath]
    order: np.ndarray  # priority order of the kept round (highest first)
    rounds: int  # rounds run
    best_round: int  # the round kept (0-based)
    actuation_times: list[float] = field(default_factory=list)  # R_A per round
    relaxed: int = 0  # robots that found no route in time: their fallback path (kept round)
    expansions: list[int] = field(default_factory=list)  # states the searches expanded per round


def congestion_routes(
    planner: GridPlanner,
    starts: np.ndarray,
    goals: np.ndarray,
    radii: np.ndarray,
    vmax: np.ndarray,
    tau: np.ndarray,
    shortest_cells: list[np.ndarray],
    fallback: list[np.ndarray],
    precedence: PrecedenceGraph,
    rounds: int = DEFAULT_ROUNDS,
    beta: float = DEFAULT_BETA,
    distances: DistanceField | None = None,
) -> CongestionRoutes:
    """Route every robot (module docstring). `shortest_cells` are the plain A* paths,
    `fallback` the endpoint-avoiding ones and `precedence` their precedence graph; `distances`
    the goals' distance fields if made already."""
    shortest = np.array([path_length(planner.xy(c), planner.cell) for c in shortest_cells])
    through = np.zeros(planner.free.size)
    for path in shortest_cells:
        through[path[1:-1]] += 1
    key = -(shortest / vmax + tau) + beta * (through[goals] - through[starts])
    grid = SpaceTimeGrid(
        planner.free2d, planner.cell, radius=float(np.max(radii)), distances=distances
    )
    alone = float(np.max(shortest / vmax + tau))  # nobody can arrive earlier than this
    best: CongestionRoutes | None = None
    actuation_times: list[float] = []
    expansions: list[int] = []
    budgets = None  # the first round's searches: the grid's own budget
    for round_ in range(max(rounds, 1)):
        safe = round_ == 0  # in a topological order of `precedence`: acyclic by construction
        order = _order(precedence, key) if safe else np.argsort(key, kind="stable")
        timed, relaxed, spent = _route_in_order(
            planner, grid, starts, goals, radii, vmax, tau, order, fallback, safe, budgets
        )
        budgets = np.maximum(ROUND_BUDGET_FACTOR * spent, ROUND_BUDGET_FLOOR)
        expansions.append(int(spent.sum()))
        arrival = np.array([t.arrival for t in timed]) + tau
        actuation_times.append(float(arrival.max()))
        cells = [t.cells for t in timed]
        points = [planner.points(c) for c in cells]
        acyclic = safe or not cycle_components(points, radii, cells, planner.cell)
        improved = acyclic and (best is None or actuation_times[-1] < best.actuation_times[0])
        if improved:
            best = CongestionRoutes(cells, timed, order, 0, round_, [actuation_times[-1]], relaxed)
        elif round_ > 0:
            break  # a round that kept nothing: the next one starts from its order, no better
        if actuation_times[-1] <= alone * (1 + 1e-9):
            break  # as early as the longest robot alone: no round can do better
        if actuation_times[-1] - alone <= SECONDS_PER_EXPANSION * expansions[-1]:
            break  # another round would cost more than it could gain (counted in work)
        key = -arrival  # the latest robots choose first next time
    assert best is not None  # round 0 is always kept
    best.rounds, best.actuation_times = len(actuation_times), actuation_times
    best.expansions = expansions
    return best


def _order(precedence: PrecedenceGraph, key: np.ndarray) -> np.ndarray:
    """A topological order by `key` (smallest first); on a cyclic graph, of its condensation."""
    order = precedence.topological_order(priority=key.tolist())
    if order is None:
        order = precedence.condensation_order(key.tolist())
    return np.asarray(order, dtype=np.int64)


def _route_in_order(
    planner, grid, starts, goals, radii, vmax, tau, order, fallback, safe, budgets=None
):
    """Timed routes in `order`, how many robots fell back, and the states each robot's
    searches expanded. When the order is `safe` (a topological order of the fallback paths'
    precedence graph) a robot that finds no route takes its fallback path; otherwise it first
    may break the rules its fallback path breaks. `budgets`: expansions per robot and search."""
    n = len(starts)
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    pad = reservation_pad(radii, vmax, tau, planner.cell)
    grid.clear()
    grid.hold_starts(starts.tolist(), vmax, tau)
    timed: list[TimedPath] = [TimedPath(np.zeros(0, np.int64), np.zeros(0), np.zeros(0))] * n
    relaxed = 0
    spent = np.zeros(n, dtype=np.int64)
    for a in progress_bar(order.tolist(), "routing robots"):
        grid.hold[starts[a]] = 0.0
        forbidden = np.concatenate([starts[rank > rank[a]], goals[rank < rank[a]]])
        forbidden = forbidden[(forbidden != starts[a]) & (forbidden != goals[a])]
        budget = None if budgets is None else int(budgets[a])
        began = grid.expanded[0]
        route = grid.search(starts[a], goals[a], vmax[a], forbidden, budget=budget)
        if route is None and not safe:
            allowed = forbidden[~np.isin(forbidden, fallback[a])]
            route = grid.search(starts[a], goals[a], vmax[a], allowed, budget=budget)
        spent[a] = grid.expanded[0] - began
        if route is None:  # boxed in for now: the fallback path (in a safe order, it keeps them)
            relaxed += 1
            route = _untimed(planner, fallback[a], vmax[a])
        grid.reserve(route, vmax[a], pad=pad[a])
        timed[a] = route
    return timed, relaxed, spent


def _untimed(planner: GridPlanner, cells: np.ndarray, vmax: float) -> TimedPath:
    """A route along `cells` without waits from t = 0."""
    step = np.hypot(*np.diff(planner.xy(cells), axis=0).T) * planner.cell / vmax
    arrive = np.concatenate([[0.0], np.cumsum(step)])
    return TimedPath(cells, arrive, np.append(arrive[:-1], np.inf))
