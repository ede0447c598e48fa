"""Paths for every agent of a map instance: the path modes of `stsf import movingai`.

- `congestion` (the default): prioritized space-time routing (`congestion`), each robot's
  route the earliest among the timed routes of the robots before it, endpoint rules that keep
  the precedence graph acyclic, a few rounds in new orders; then cycle repair.
- `shortest`: plain A* (`grid.GridPlanner.search`).
- `avoid-endpoints`: every agent's path avoids the other agents' start and goal cells (and moves
  that pass close enough to one that a robot parked there would touch the path) wherever another
  route exists: fewest such contacts first, then shortest. Remaining cycles of the precedence
  graph are then broken by re-routing (`repair`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..planners.precedence import PrecedenceGraph, endpoint_precedence_edges
from .congestion import DEFAULT_ROUNDS, CongestionRoutes, congestion_routes
from .grid import DistanceField, GridPlanner, path_length
from .repair import RepairState, cycle_agents, repair_cycles

MODES = ("congestion", "avoid-endpoints", "shortest")
DEFAULT_MODE = "congestion"
DEFAULT_REPAIR_ROUNDS = 20
# A fleet too crowded for routing, in which most robots cannot follow their paths behind the
# others (a goal on the way): more than CROWDED_ROBOTS robots on more than CROWDED_SHARE of the
# free cells (`crowded_fleet`; the evidence is stsf-lns's policy, heuristics/lns/policy.py).
CROWDED_SHARE = 0.05
CROWDED_ROBOTS = 1000


def crowded_fleet(
    robots: int, free_cells: int, share: float = CROWDED_SHARE, fewest: int = CROWDED_ROBOTS
) -> bool:
    """Whether `robots` on a map of `free_cells` are a fleet too crowded for routing: the map
    import writes shortest paths and stsf-lns makes no route plan there."""
    return robots > fewest and robots > share * free_cells


@dataclass
class GridPaths:
    """Paths of every agent: `cells[a]` the flat cell indices, `points[a]` the merged polyline
    in metres; `lengths` and `shortest_lengths` in metres."""

    cells: list[np.ndarray]
    points: list[np.ndarray]
    lengths: np.ndarray
    shortest_lengths: np.ndarray
    repair_rounds: int  # rounds of cycle repair used
    cycle: list[int]  # agents still on a cycle of the precedence graph (sorted)
    rerouted: list[int] = field(default_factory=list)  # agents re-routed by the repair (sorted)
    congestion: CongestionRoutes | None = None  # the space-time routing (mode congestion)


class Unreachable(ValueError):
    """Agent `agent`'s goal cannot be reached from its start."""

    def __init__(self, agent: int) -> None:
        super().__init__(f"agent {agent}: the goal is not reachable from the start")
        self.agent = agent


def plan_paths(
    planner: GridPlanner,
    starts: np.ndarray,
    goals: np.ndarray,
    radii: np.ndarray,
    mode: str = DEFAULT_MODE,
    repair_rounds: int = DEFAULT_REPAIR_ROUNDS,
    vmax: np.ndarray | None = None,
    amax: np.ndarray | None = None,
    rounds: int = DEFAULT_ROUNDS,
) -> GridPaths:
    """Plan a path for every agent (flat start/goal cell indices; radii in metres, vmax and
    amax per agent, default 1; `rounds` of congestion routing)."""
    if mode not in MODES:
        raise ValueError(f"unknown path mode {mode!r} (modes: {', '.join(MODES)})")
    starts = np.asarray(starts, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64)
    radii = np.asarray(radii, dtype=float)
    n = len(starts)
    vmax = np.ones(n) if vmax is None else np.asarray(vmax, dtype=float)
    amax = np.ones(n) if amax is None else np.asarray(amax, dtype=float)
    # shortest paths: plain A* in the shortest mode; else down each goal's distance field,
    # which the congestion routing's searches take again as their heuristic (kept meanwhile)
    fields = DistanceField(planner.free2d, planner.cell)
    shortest_cells = _shortest_cells(planner, fields, starts, goals, mode)
    shortest = np.array([path_length(planner.xy(c), planner.cell) for c in shortest_cells])
    if mode == "shortest":
        points = [planner.points(c) for c in shortest_cells]
        cycle = cycle_agents(points, radii, shortest_cells, planner.cell)
        return GridPaths(shortest_cells, points, shortest.copy(), shortest, 0, cycle)

    state = RepairState(planner, starts, goals, radii)
    state.set_paths(
        {
            a: planner.search(
                starts[a],
                goals[a],
                a,
                radii[a],
                state.endpoints,
                to_goal=fields.from_cell(goals[a]),
            )[0]
            for a in range(n)
        }
    )
    first = list(state.cells)
    used, comps = repair_cycles(state, repair_rounds)
    routes = None
    if mode == "congestion":
        graph = PrecedenceGraph.from_edges(n, endpoint_precedence_edges(state.points, radii))
        routes = congestion_routes(
            planner, starts, goals, radii, vmax, vmax / amax, shortest_cells, state.cells,
            graph, rounds, distances=fields,
        )  # fmt: skip
        fallback = list(state.cells)
        state.set_paths(
            {a: routes.cells[a] for a in range(n) if routes.cells[a] is not fallback[a]}
        )
        first = list(state.cells)
        more, comps = repair_cycles(state, repair_rounds)
        used += more
    cycle = sorted(a for comp in comps for a in comp)
    rerouted = [a for a in range(n) if first[a] is not state.cells[a]]
    return GridPaths(
        state.cells, state.points, state.lengths, shortest, used, cycle, rerouted, routes
    )


def _shortest_cells(
    planner: GridPlanner, fields: DistanceField, starts: np.ndarray, goals: np.ndarray, mode: str
) -> list[np.ndarray]:
    """Every agent's shortest path (cells); `Unreachable` names the first agent without one."""
    shortest_cells = []
    for a in range(len(starts)):
        if mode == "shortest":
            cells = planner.search(starts[a], goals[a])[0]
        else:
            cells = fields.shortest_path(int(starts[a]), int(goals[a]))
        if len(cells) == 0:
            raise Unreachable(a)
        shortest_cells.append(cells)
    return shortest_cells
