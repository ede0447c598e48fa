"""`sequential`: the feasibility certificate of generated instances."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.benchmarks.instances.generate import generate
from stsf.planners.base import Status, Termination
from stsf.planners.registry import make_planner
from stsf.planners.verify import verify

from .helpers import instance, robot

families = st.sampled_from(["paper", "formation", "crossing", "corridor"])


@settings(max_examples=40, deadline=None)
@given(families, st.integers(2, 30), st.integers(1, 10_000))
def test_every_sequential_plan_verifies(family, n, seed):
    inst = generate(family, n, seed)
    result = make_planner("sequential").plan(inst)
    assert result.status is Status.FEASIBLE
    report = verify(inst, result.to_solution(inst, "sequential"))
    assert report.valid, report.errors
    # one at a time: R_A is the sum of every robot's solo time (arrival = D/V + tau)
    solo = sum(r.length / r.vmax + r.tau for r in inst.robots)
    assert np.isclose(result.actuation_time, solo)
    assert result.lower_bound <= result.actuation_time


def test_cycle_gives_no_solution_and_names_it():
    # a head-on swap along one line: each start lies on the other's path
    inst = instance(robot("a", [[0, 0], [10, 0]]), robot("b", [[10, 0.1], [0, 0.1]]))
    result = make_planner("sequential").plan(inst)
    assert result.status is Status.NO_SOLUTION
    assert result.termination is Termination.CYCLE
    assert set(result.stats["cycle"]) == {"a", "b"}
    assert "a" in result.message and "b" in result.message
    assert result.to_solution(inst, "sequential").trajectories == []
