"""`sequential`: robots move strictly one at a time in a topological order of the precedence graph.

Each robot leaves its start when the previous one has parked (its real arrival, padding
included) and then drives through without waiting. Every box is then cleared by the earlier
robot before the later one enters, and the topological order makes every start/goal flag agree,
so the plan is valid whenever the precedence graph is acyclic. It is the feasibility certificate
of generated instances and the upper-bound baseline.
"""

from __future__ import annotations

import numpy as np

from .base import (
    Clock,
    Planner,
    PlanResult,
    Status,
    Termination,
    cycle_result,
    invalid_schedule_result,
)
from .problem import Problem


class SequentialPlanner(Planner):
    name = "sequential"

    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        instance = problem.instance
        order = problem.precedence.topological_order()
        stats: dict = {}
        if order is None:
            return cycle_result(problem, stats)
        schedule: list[np.ndarray] = [np.empty(0)] * instance.n  # every entry is set below
        parked = 0.0  # when the previous robot has parked
        for r in order:
            schedule[r] = problem.timing.no_wait(r, parked)
            parked = problem.timing.arrival(r, schedule[r])
        invalid = invalid_schedule_result(problem, schedule, stats, "sequential")
        if invalid is not None:  # cannot happen on an acyclic graph
            return invalid
        return PlanResult(
            Status.FEASIBLE,
            Termination.CONVERGED,
            trajectories=problem.realize(schedule),
            lower_bound=instance.static_bound(),
            schedule=schedule,
            stats={**stats, "order": [instance.robots[r].id for r in order]},
        )
