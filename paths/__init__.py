"""Path planning on grid maps: the layer that chooses robots' paths, for the map importer and
for planners that re-route robots. Builds on the hub (`stsf.planners`) and nothing above it.

- `grid`: the map as a graph (8-connected A* without corner cutting, endpoint contacts);
- `spacetime`: earliest-arrival routes among other robots' timed routes (SIPP on the grid);
- `congestion`: prioritized space-time routing of all robots (the `congestion` path mode);
- `planning`: a path for every agent in one of the path modes (`plan_paths`, `MODES`);
- `repair`: re-routing until the precedence graph of the paths is acyclic;
- `mapf`: discrete multi-agent path finding (LaCAM with PIBT) for when fixed paths cannot work.
"""

from .congestion import DEFAULT_ROUNDS
from .grid import Endpoints, GridPlanner, path_length
from .planning import (
    DEFAULT_MODE,
    DEFAULT_REPAIR_ROUNDS,
    MODES,
    GridPaths,
    Unreachable,
    plan_paths,
)
from .repair import cycle_agents, cycle_components

__all__ = [
    "DEFAULT_MODE",
    "DEFAULT_REPAIR_ROUNDS",
    "DEFAULT_ROUNDS",
    "MODES",
    "Endpoints",
    "GridPaths",
    "GridPlanner",
    "Unreachable",
    "cycle_agents",
    "cycle_components",
    "path_length",
    "plan_paths",
]
