"""Speed of the execution layer on one plan (issue 28): the dependency graph's build time, the
Executor's time per progress report, and the simulator's speed against real time.

    python examples/analysis/robust_speed.py INSTANCE PLAN [--repeats 5] [--rate 0.05]

- graph: `build_dependencies` from the plan's trajectories (conflict model, passing orders,
  reduction), median of --repeats fresh builds;
- report: every report a fleet manager would send in one execution (each robot at every arc
  the executor watches, in the order the robots get there in the executed plan under
  `dependencies`), through the public `Executor.report`; median and maximum per call;
- simulate: executed R_A / simulator seconds under dependencies and reorder with --rate of the
  robots held 1-10 s (the executor built beforehand, as `stsf bench-robust` does), median.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from stsf.benchmarks.plots.animate import load_plan
from stsf.execution.delays import random_holds
from stsf.execution.dependencies import build_dependencies, graph_of, read_passings
from stsf.execution.executor import Executor
from stsf.execution.simulate import simulate
from stsf.planners.base import Solution
from stsf.planners.instance import Instance
from stsf.planners.trajectory import reach_times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("instance")
    parser.add_argument("plan")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rate", type=float, default=0.05)
    args = parser.parse_args()
    instance = Instance.load(args.instance)
    trajectories = load_plan(instance, Solution.load(args.plan))
    build_dependencies(instance, trajectories)  # compiled kernels loaded outside the clock
    builds = []
    for _ in range(args.repeats):
        began = time.perf_counter()
        graph = build_dependencies(instance, trajectories)
        builds.append(time.perf_counter() - began)
    print(
        f"{instance.name}: {instance.n} robots, {graph.n_dependencies} dependencies, "
        f"{graph.n_actions} actions; graph built in {statistics.median(builds):.3f} s "
        f"(median of {args.repeats}: {', '.join(f'{b:.3f}' for b in builds)})"
    )
    passings = read_passings(instance, trajectories)
    executor = Executor(graph_of(passings), passings.instance)
    executed = simulate(
        instance, trajectories, [], "dependencies", passings=passings, executor=executor
    )
    reports = _reports(executor, executed.trajectories)
    executor.copy().report(*reports[0])  # the first call resolves the compiled kernel's types
    live = executor.copy()
    seconds = []
    for robot, arc, when in reports:
        began = time.perf_counter()
        live.report(robot, arc, when)
        seconds.append(time.perf_counter() - began)
    print(
        f"  report: {len(reports)} reports, median {1e6 * statistics.median(seconds):.1f} us, "
        f"max {1e6 * max(seconds):.1f} us per report"
    )
    reorder = Executor.reordering(graph_of(passings, reduce=False), passings)
    for policy, prepared in (("dependencies", executor), ("reorder", reorder)):
        speed = []
        for seed in range(1, args.repeats + 1):
            holds = random_holds(
                passings.instance,
                0.0,
                1.0,
                10.0,
                seed=seed,
                count=max(1, round(args.rate * instance.n)),
            )
            run = simulate(
                instance, trajectories, holds, policy, passings=passings, executor=prepared
            )
            speed.append(run.actuation_time / run.stats["simulation_seconds"])
        print(
            f"  simulate {policy}: {statistics.median(speed):.0f} x real time "
            f"(median of {args.repeats}: {', '.join(f'{s:.0f}' for s in speed)})"
        )
    return 0


def _reports(executor: Executor, trajectories) -> list[tuple[str, float, float]]:
    """(robot, arc, time) at every arc the executor watches, in the order of the times."""
    st = executor.state
    rows = []
    for r, traj in enumerate(trajectories):
        arcs = np.unique(st.h[st.watch[st.watch_ptr[r] : st.watch_ptr[r + 1]]])
        for arc, when in zip(arcs, reach_times(traj.knots, arcs), strict=True):
            rows.append((float(when), executor.ids[r], float(arc)))
    rows.sort()
    return [(robot, arc, when) for when, robot, arc in rows]


if __name__ == "__main__":
    sys.exit(main())
