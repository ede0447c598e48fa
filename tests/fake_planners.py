"""Misbehaving planners for the harness tests. They live in an importable module because every
benchmark job runs in a separate process that imports its planner by target string."""

from __future__ import annotations

import os
import time

from stsf.planners.base import Clock, Planner, PlanResult, Status, Termination
from stsf.planners.problem import Problem

FAKE_TARGETS = {
    "fake-raise": "tests.fake_planners:RaisingPlanner",
    "fake-hang": "tests.fake_planners:HangingPlanner",
    "fake-die": "tests.fake_planners:DyingPlanner",
    "fake-collide": "tests.fake_planners:CollidingPlanner",
}


class RaisingPlanner(Planner):
    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        raise RuntimeError("boom: a deliberate planner failure")


class HangingPlanner(Planner):
    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        while True:  # ignores its time limit, like a solver stuck in C code
            time.sleep(0.05)


class DyingPlanner(Planner):
    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        os._exit(7)  # the process vanishes without a result, like a segfault


class CollidingPlanner(Planner):
    """Everyone leaves at t = 0 without waiting: kinematically fine, but robots collide."""

    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        n = problem.instance.n
        schedule = [problem.timing.no_wait(r, 0.0) for r in range(n)]
        return PlanResult(
            Status.FEASIBLE,
            Termination.CONVERGED,
            trajectories=problem.realize(schedule),
            schedule=schedule,
        )
