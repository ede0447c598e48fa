"""Handover compaction (heuristics/compaction.py): plans moved earlier under the cruise bounds
keep every box under the tighter bounds, no robot arrives later, and verify in continuous time;
`stsf-lns` compacts where paths may change and nowhere else by default."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.benchmarks.instances.generate import generate
from stsf.benchmarks.instances.mapimport import import_movingai
from stsf.benchmarks.instances.movingai import vendored_map
from stsf.heuristics.compaction import compact, earliest_of_orders, first_to_clear
from stsf.heuristics.ordering import initial_order
from stsf.heuristics.pts import PTS
from stsf.milp.model import DisjunctiveModel, earliest_schedule, longest_paths
from stsf.milp.orders import orders_from_windows
from stsf.planners.instance import Instance
from stsf.planners.problem import Problem
from stsf.planners.registry import make_planner
from stsf.planners.timing import box_windows, cruise_bounds, violated_boxes
from stsf.planners.verify import verify


def pts_plan(problem: Problem) -> list[np.ndarray] | None:
    pts = PTS(problem)
    outcome = pts.run(initial_order(problem))
    return pts.schedules() if outcome.ok else None


def dense_map(agents: int) -> Instance:
    return import_movingai(
        vendored_map("empty-16-16"), vendored_map("empty-16-16-random-1.scen"), agents=agents
    ).instance


@settings(max_examples=25, deadline=None)
@given(
    st.sampled_from(["crossing", "paper", "corridor"]),
    st.integers(4, 24),
    st.integers(0, 10_000),
    st.sampled_from([1.0, 0.25]),
)
def test_compacted_plans_keep_every_box_arrive_no_later_and_verify(family, n, seed, factor):
    inst = generate(family, n, seed)
    problem = Problem.build(inst, slice_factor=factor)
    schedule = pts_plan(problem)
    if schedule is None:
        return
    compacted, stats = compact(problem, schedule)
    before = problem.actuation_time(schedule)
    assert stats["R_A_before"] == before
    assert problem.actuation_time(compacted) == pytest.approx(stats["R_A"])
    assert stats["R_A"] <= before + 1e-9
    cruise = cruise_bounds(problem.conflicts, problem.timing)
    assert not len(violated_boxes(problem.conflicts, problem.timing, compacted, 1e-9, cruise))
    timing = problem.timing
    for r, (dep, earlier) in enumerate(zip(schedule, compacted, strict=True)):
        # no robot arrives later (the checkpoints in between may move: the rounds start from
        # the latest plan that keeps the arrivals)
        assert timing.arrival(r, earlier) <= timing.arrival(r, dep) + 1e-6
    report = verify(inst, problem.realize(compacted))
    assert report.valid, report.errors


@settings(max_examples=25, deadline=None)
@given(
    st.sampled_from(["crossing", "paper", "corridor"]),
    st.integers(2, 20),
    st.integers(0, 10_000),
)
def test_earliest_of_orders_is_the_models_earliest_schedule(family, n, seed):
    """Without the disjunctive model, the same least schedule of a plan's orders."""
    problem = Problem.build(generate(family, n, seed))
    schedule = pts_plan(problem)
    if schedule is None:
        return
    conflicts, timing = problem.conflicts, problem.timing
    windows = box_windows(conflicts, timing, schedule)
    first = first_to_clear(*windows)
    assert first is not None
    ours = earliest_of_orders(problem, first)
    model = DisjunctiveModel.build(problem, horizon=None, tie_boxes=True)
    theirs = earliest_schedule(model, orders_from_windows(model, *windows).direction)
    assert ours is not None and theirs is not None
    assert not len(violated_boxes(conflicts, timing, ours, 1e-9))
    for r, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        assert timing.arrival(r, a) == pytest.approx(timing.arrival(r, b), abs=1e-6)
        assert timing.arrival(r, a) <= timing.arrival(r, schedule[r]) + 1e-6


def test_longest_paths_are_the_least_solution_and_refuse_a_cycle():
    # x1 >= x0 + 2, x2 >= x0 + 1, x2 >= x1 - 5, x3 >= x2 + 0.5
    x = longest_paths(4, np.array([0, 0, 1, 2]), np.array([1, 2, 2, 3]), [2.0, 1.0, -5.0, 0.5])
    assert x.tolist() == [0.0, 2.0, 1.0, 1.5]
    assert longest_paths(3, np.array([0, 1, 2]), np.array([1, 2, 1]), [1.0, 1.0, -3.0]) is None


def test_compaction_moves_a_dense_map_plan_earlier_and_it_verifies():
    inst = dense_map(60)
    problem = Problem.build(inst, slice_factor=0.25)
    schedule = pts_plan(problem)
    assert schedule is not None
    compacted, stats = compact(problem, schedule)
    # robots follow each other at speed on an open 16 x 16 grid: a real gain, not rounding
    assert stats["R_A"] < 0.99 * stats["R_A_before"]
    assert stats["rounds"] >= 1
    # beyond the box model: some padded window is broken, none of the tighter ones
    assert len(violated_boxes(problem.conflicts, problem.timing, compacted))
    report = verify(inst, problem.realize(compacted))
    assert report.valid, report.errors


def test_stsf_lns_compacts_on_maps_only_unless_told():
    inst = dense_map(40)
    # on the import's paths (reroute off: no discrete plan, whose lockstep motion is final)
    result = make_planner("stsf-lns", max_moves=5, reroute=False).plan(inst)
    info = result.stats["compaction"]
    assert result.actuation_time == pytest.approx(info["R_A"])
    assert info["R_A"] <= info["R_A_before"]
    assert result.lower_bound <= result.actuation_time + 1e-9
    assert verify(inst, result.to_solution(inst, "stsf-lns")).valid
    fixed = Instance(inst.name, inst.robots, inst.meta, inst.obstacles)  # no grid: fixed paths
    plain = make_planner("stsf-lns", max_moves=5).plan(fixed)
    assert "compaction" not in plain.stats
    told = make_planner("stsf-lns", max_moves=5, compact=True).plan(fixed)
    assert told.stats["compaction"]["R_A"] <= plain.actuation_time + 1e-9
    assert verify(fixed, told.to_solution(fixed, "stsf-lns")).valid
    off = make_planner("stsf-lns", max_moves=5, reroute=False, compact=False).plan(inst)
    assert "compaction" not in off.stats
