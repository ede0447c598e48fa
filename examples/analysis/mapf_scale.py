"""The discrete route alone at scale (issue 27): LaCAM with PIBT (`stsf.paths.mapf.lacam`) on the
first N start/goal pairs of a scenario, then optionally `refine` for some seconds.

    python examples/analysis/mapf_scale.py MAP SCEN N [--refine SECONDS] [--seed S]

Prints one line of `key=value` fields: the seconds to the first plan (distance table and search,
inside the process: run it under GNU time for its whole wall time and peak memory), its makespan
and sum of costs, the configurations LaCAM generated, and after `--refine` the refined makespan,
the groups replanned and the refined sum of costs. Every plan is checked (`check_plan_moves`, the start and goal
rows); a plan that fails the check exits 1.
"""

from __future__ import annotations

import argparse
import sys
import time

from stsf.benchmarks.instances.movingai import read_map, read_scenario
from stsf.paths.mapf import check_plan_moves, lacam, refine, sum_of_costs


def checked(free, cells, starts: list[int], goals: list[int]) -> str:
    """'' when the plan is valid and runs from `starts` to `goals`, else what breaks."""
    broken = check_plan_moves(free, cells)
    if not broken and (cells[0].tolist() != starts or cells[-1].tolist() != goals):
        broken = "the plan does not run from the starts to the goals"
    return broken


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("map")
    parser.add_argument("scen")
    parser.add_argument("agents", type=int)
    parser.add_argument("--refine", type=float, default=0.0, help="seconds of refinement")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit", type=float, default=600.0)
    args = parser.parse_args()
    grid = read_map(args.map)
    agents = read_scenario(args.scen).agents[: args.agents]
    starts = [a.start[1] * grid.width + a.start[0] for a in agents]
    goals = [a.goal[1] * grid.width + a.goal[0] for a in agents]
    began = time.perf_counter()
    plan = lacam(grid.free, starts, goals, seed=args.seed, time_limit=args.time_limit)
    first = time.perf_counter() - began
    fields = [f"agents={len(agents)}", f"first_plan_s={first:.3f}"]
    if plan is None:
        print(" ".join([*fields, "plan=none"]))
        return 1
    fields += [f"makespan={plan.makespan}", f"soc={sum_of_costs(plan.cells)}"]
    fields.append(f"nodes={plan.nodes}")
    broken = checked(grid.free, plan.cells, starts, goals)
    if not broken and args.refine > 0:
        began = time.perf_counter()
        better = refine(grid.free, plan, args.refine, seed=args.seed)
        fields += [f"refine_s={time.perf_counter() - began:.3f}"]
        fields += [f"refined_makespan={better.makespan}", f"groups={better.groups}"]
        fields += [f"refined_soc={sum_of_costs(better.cells)}"]
        broken = checked(grid.free, better.cells, starts, goals)
    print(" ".join([*fields, f"valid={not broken}"]))
    if broken:
        print(f"mapf_scale: {broken}", file=sys.stderr)
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
