"""Paths for every agent of a map instance: the path modes of `stsf import movingai`.

- `shortest`: plain A* (`grid.GridPlanner.search`).
- `avoid-endpoints`: every agent's path avoids the other agents' start and goal cells (and moves
  that pass close enough to one that a robot parked there would touch the path) wherever another
  route exists: fewest such contacts first, then shortest. Remaining cycles of the precedence
  graph are then broken by re-routing (`repair`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .grid import GridPlanner, path_length
from .repair import RepairState, cycle_agents, repair_cycles

MODES = ("avoid-endpoints", "shortest")
DEFAULT_REPAIR_ROUNDS = 20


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
    mode: str = "avoid-endpoints",
    repair_rounds: int = DEFAULT_REPAIR_ROUNDS,
) -> GridPaths:
    """Plan a path for every agent (flat start/goal cell indices, radii in metres)."""
    if mode not in MODES:
        raise ValueError(f"unknown path mode {mode!r} (modes: {', '.join(MODES)})")
    starts = np.asarray(starts, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64)
    radii = np.asarray(radii, dtype=float)
    n = len(starts)
    shortest_cells = []
    for a in range(n):
        cells = planner.search(starts[a], goals[a])[0]
        if len(cells) == 0:
            raise Unreachable(a)
        shortest_cells.append(cells)
    shortest = np.array([path_length(planner.xy(c), planner.cell) for c in shortest_cells])
    if mode == "shortest":
        points = [planner.points(c) for c in shortest_cells]
        return GridPaths(
            shortest_cells, points, shortest.copy(), shortest, 0, cycle_agents(points, radii)
        )

    state = RepairState(planner, starts, goals, radii)
    for a in range(n):
        state.set_path(a, planner.search(starts[a], goals[a], a, radii[a], state.endpoints)[0])
    first = list(state.cells)
    rounds, comps = repair_cycles(state, repair_rounds)
    cycle = sorted(a for comp in comps for a in comp)
    rerouted = [a for a in range(n) if first[a] is not state.cells[a]]
    return GridPaths(state.cells, state.points, state.lengths, shortest, rounds, cycle, rerouted)
