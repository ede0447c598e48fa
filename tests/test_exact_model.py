"""The shared disjunctive model (milp/model.py): retiming, tie groups, horizons, tick rounding."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.benchmarks.instances.generate import generate
from stsf.milp.cpsat import ticks_up
from stsf.milp.model import (
    FREE,
    DisjunctiveModel,
    directions_from_waits,
    earliest_waits,
    horizon_from_actuation_time,
    infeasibility_from_flags,
    schedule_from_waits,
    waits_from_schedule,
)
from stsf.planners.base import Clock
from stsf.planners.problem import Problem
from stsf.planners.registry import make_planner
from stsf.planners.timing import violated_boxes

from .helpers import instance, robot

families = st.sampled_from(["paper", "formation", "crossing", "corridor"])


def sequential_schedule(problem: Problem, priority=None) -> list[np.ndarray]:
    """One robot at a time in a (random) topological order: always feasible."""
    order = problem.precedence.topological_order(priority)
    schedule, t = [None] * problem.timing.n, 0.0
    for r in order:
        schedule[r] = problem.timing.no_wait(r, t)
        t = problem.timing.arrival(r, schedule[r])
    return schedule


def retimed(model: DisjunctiveModel, schedule: list[np.ndarray]) -> list[np.ndarray]:
    direction = directions_from_waits(model, waits_from_schedule(model, schedule), 1e-9)
    assert direction is not None and not np.any(direction == FREE)
    w = earliest_waits(model, direction)
    assert w is not None
    return schedule_from_waits(model, w)


@settings(max_examples=25, deadline=None)
@given(families, st.integers(2, 25), st.integers(1, 10_000), st.integers(0, 2**31))
def test_retiming_a_feasible_order_is_feasible_and_never_later(family, n, seed, order_seed):
    problem = Problem.build(generate(family, n, seed))
    priority = np.random.default_rng(order_seed).permutation(n)
    schedule = sequential_schedule(problem, priority)
    actuation_time = problem.actuation_time(schedule)
    for tie in (True, False):
        model = DisjunctiveModel.build(problem, horizon_from_actuation_time(actuation_time), tie)
        better = retimed(model, schedule)
        assert len(violated_boxes(problem.conflicts, problem.timing, better)) == 0
        assert problem.actuation_time(better) <= actuation_time + 1e-9
        for r in range(n):  # earliest schedule: never a departure later than the original's
            assert np.all(better[r] <= schedule[r] + 1e-9)


@settings(max_examples=25, deadline=None)
@given(families, st.integers(2, 25), st.integers(1, 10_000), st.integers(0, 2**31))
def test_every_feasible_schedule_passes_each_tie_group_in_one_order(family, n, seed, order_seed):
    """The tie lemma, checked on feasible schedules with overlapping motion (retimed orders)."""
    problem = Problem.build(generate(family, n, seed))
    priority = np.random.default_rng(order_seed).permutation(n)
    loose = DisjunctiveModel.build(problem, None, tie_boxes=False)
    schedule = retimed(loose, sequential_schedule(problem, priority))
    tied = DisjunctiveModel.build(problem, None, tie_boxes=True)
    w = waits_from_schedule(tied, schedule)
    assert directions_from_waits(tied, w, 1e-9) is not None


def test_tie_groups_join_the_slices_of_one_conflict():
    problem = Problem.build(instance(robot("a", [[0, 0], [10, 0]]), robot("b", [[-1, 0], [9, 0]])))
    conflicts = problem.conflicts
    assert conflicts.n_boxes > 10 and len(np.unique(conflicts.conflict)) == 1
    tied = DisjunctiveModel.build(problem, None, tie_boxes=True)
    loose = DisjunctiveModel.build(problem, None, tie_boxes=False)
    assert len(np.unique(tied.group)) == 1
    assert len(np.unique(loose.group)) == conflicts.n_boxes
    # the flags at both ends force "a first" on the whole group
    assert np.all(tied.direction == 0) and tied.n_decisions == 0


def test_flag_contradictions_are_found_before_solving():
    swap = Problem.build(instance(robot("a", [[0, 0], [10, 0]]), robot("b", [[10, 0.1], [0, 0.1]])))
    assert "flags" in infeasibility_from_flags(swap, tie_boxes=True)
    assert infeasibility_from_flags(swap, tie_boxes=False) == ""  # no single box says it
    crossing = Problem.build(instance(robot("a", [[0, 5], [10, 5]]), robot("b", [[5, 0], [5, 10]])))
    assert infeasibility_from_flags(crossing, tie_boxes=True) == ""


@settings(max_examples=20, deadline=None)
@given(families, st.integers(2, 8), st.integers(1, 10_000))
def test_safe_horizon_is_above_the_optimum(family, n, seed):
    inst = generate(family, n, seed)
    problem = Problem.build(inst)
    model = DisjunctiveModel.build(problem, None, tie_boxes=True)
    optimum = make_planner("cpsat", heuristic="sequential").solve(problem, Clock())
    assert optimum.status.has_plan
    assert optimum.actuation_time <= model.horizon + 1e-9
    # the bound holds for the earliest schedule of every feasible order, e.g. sequential's
    earliest = retimed(model, sequential_schedule(problem))
    assert problem.actuation_time(earliest) <= model.horizon + 1e-9


def test_waits_and_schedules_round_trip():
    problem = Problem.build(generate("corridor", 12, 4))
    schedule = sequential_schedule(problem)
    model = DisjunctiveModel.build(problem, None, tie_boxes=False)
    w = waits_from_schedule(model, schedule)
    again = schedule_from_waits(model, w)
    # checkpoints no constraint reads may move, the ones the model keeps may not
    for r in range(problem.timing.n):
        kept = model.var_checkpoint[model.robot_vars[r] : model.robot_vars[r + 1]]
        assert np.allclose(again[r][kept], schedule[r][kept])
    assert np.isclose(
        problem.actuation_time(again), problem.actuation_time(schedule), rtol=0, atol=1e-9
    )
    assert len(violated_boxes(problem.conflicts, problem.timing, again)) == 0


@given(st.floats(-1e4, 1e4, allow_nan=False), st.sampled_from([1e-3, 1e-4, 0.01, 0.125, 1 / 3]))
def test_ticks_round_up_exactly(seconds, tick):
    k = int(ticks_up(np.array([seconds]), tick)[0])
    assert k * tick >= seconds
    assert (k - 1) * tick < seconds + 1e-9 * max(1.0, abs(seconds))


@pytest.mark.parametrize("family", ["paper", "corridor", "crossing", "formation"])
def test_tie_groups_match_the_all_pairs_definition(family):
    """The sweep finds exactly the connected groups of same-pair boxes overlapping on both
    sides that comparing every pair of a robot pair's boxes finds."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from stsf.milp.model import tie_groups
    from stsf.planners.problem import Problem

    c = Problem.build(generate(family, 25, 3)).conflicts
    a, b = np.triu_indices(c.n_boxes, 1)
    same = np.all(c.robot[a] == c.robot[b], axis=1)
    a, b = a[same], b[same]
    overlap = np.all((c.lo[a] < c.hi[b]) & (c.lo[b] < c.hi[a]), axis=1)
    graph = coo_matrix((np.ones(overlap.sum()), (a[overlap], b[overlap])), shape=(c.n_boxes,) * 2)
    expected = connected_components(graph, directed=False)[1]
    found = tie_groups(c)
    pairs = set(zip(found.tolist(), expected.tolist(), strict=True))
    assert len(pairs) == len(set(found.tolist())) == len(set(expected.tolist()))
