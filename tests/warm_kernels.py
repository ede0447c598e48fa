"""Compile the numba kernels into their on-disk cache, in two processes at once (issue 30).

On a fresh clone numba's cache (`__pycache__`, not in git) is empty, and compiling the kernels
costs about 90 s of one core; pytest-xdist's workers would each compile the same kernels. So
`conftest.py` runs this first when the suite runs in several workers: two processes, each
compiling a disjoint half (the hub, MAPF and the flights; the chain search, the grid searches
and the executor) through small real workloads, so the kernels get the argument types that the
planners give them. The workers then read the kernels from the cache. Nothing here is tested:
a kernel left out is compiled by the test that first needs it, as without this step.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _hub() -> None:
    import stsf.milp.model  # noqa: F401  (eager signatures; imports every hub module)
    from stsf.planners.geometry import load_kernels

    load_kernels()


def _chain_mapf() -> None:
    import stsf.heuristics.chain_search  # noqa: F401  (eager signatures)
    import stsf.paths.mapf  # noqa: F401  (eager signatures)


def _flights_grid() -> None:
    import numpy as np

    from stsf.benchmarks.instances.mapimport import import_movingai
    from stsf.benchmarks.instances.movingai import vendored_map
    from stsf.heuristics.flights import Flights
    from stsf.planners.instance import Airspace, Instance
    from stsf.planners.verify import verify

    air = Airspace(10.0, 2.0)
    paths = ([[0.0, 0, 20], [15, 0, 4], [15, 0, 0]], [[15.0, 0, 20], [0, 0, 4], [0, 0, 0]])
    robots = tuple(air.robot(f"d{k}", 1.5, 4.0, np.asarray(p)) for k, p in enumerate(paths))
    inst = Instance("air", robots, {}, airspace=air)
    flights = Flights(inst)
    verify(inst, flights.trajectories(flights.schedule([0, 1])))
    scen = vendored_map("room-32-32-4-random-1.scen")
    import_movingai(vendored_map("room-32-32-4"), scen, agents=12)
    from stsf.benchmarks.instances.show import AUCTION_MIN_DRONES, assign, formation_points
    from stsf.paths.grid import grid_move

    n = AUCTION_MIN_DRONES + 1  # the auction's warm start
    assign(formation_points("grid", n, 5.25), formation_points("sphere", n, 3.5), "optimal")
    grid_move(np.ones(4, dtype=bool), 2, 2, 0, 0, 0)  # the tests call it from Python too


def _execution() -> None:
    import stsf.heuristics.compaction  # noqa: F401
    from stsf.benchmarks.instances.generate import generate
    from stsf.execution.delays import parse_delays
    from stsf.execution.simulate import simulate
    from stsf.planners.registry import make_planner

    inst = generate("crossing", 6, 1)
    plan = make_planner("stsf-1").plan(inst)
    holds = parse_delays(f"{inst.robots[0].id}@1:2", inst)
    for policy in ("clock", "dependencies", "reorder"):
        simulate(inst, plan.trajectories, holds, policy)


# Two phases of two processes: the kernels compiled at import first (the second phase's
# workloads call the hub's), then those compiled on first call.
PHASES = (
    {"hub": _hub, "chain_mapf": _chain_mapf},
    {"flights_grid": _flights_grid, "execution": _execution},
)
HALVES = {name: run for phase in PHASES for name, run in phase.items()}


def warm() -> tuple[float, list[str]]:
    """Run the phases, each half in its own process; the seconds it took and the halves that
    failed (their kernels are then compiled by the tests)."""
    start = time.perf_counter()
    failed = []
    for phase in PHASES:
        procs = {
            name: subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    f"from tests.warm_kernels import HALVES; HALVES[{name!r}]()",
                ],
                cwd=ROOT,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            for name in phase
        }
        failed += [name for name, proc in procs.items() if proc.wait() != 0]
    return time.perf_counter() - start, failed
