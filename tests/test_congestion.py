"""Congestion-aware paths (stsf.paths.congestion, the default path mode of map imports):
legal routes, timed routes that never overlap, an acyclic precedence graph whenever the
endpoint-avoiding paths are acyclic, and schedules that beat those paths on a warehouse."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stsf.benchmarks.instances.mapimport import import_movingai
from stsf.benchmarks.instances.movingai import vendored_map
from stsf.heuristics.pts import PTS
from stsf.paths import GridPlanner, cycle_components, plan_paths
from stsf.paths.spacetime import presence_overlaps, reservation_pad
from stsf.planners.problem import Problem
from stsf.planners.registry import make_planner

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def maps_with_agents(draw):
    side = draw(st.integers(5, 8))
    free = np.array(draw(st.lists(st.booleans(), min_size=side * side, max_size=side * side)))
    free = free.reshape(side, side) | (np.arange(side * side).reshape(side, side) % 4 != 1)
    planner = GridPlanner(free)
    labels = planner.components()
    big = np.bincount(labels[labels >= 0]).argmax()
    cells = np.flatnonzero(labels == big)
    k = draw(st.integers(2, min(8, len(cells) // 2)))
    picks = draw(st.permutations(cells.tolist()))[: 2 * k]
    return free, np.array(picks[:k]), np.array(picks[k:])


@SETTINGS
@given(maps_with_agents())
def test_routes_are_legal_and_acyclic_when_avoiding_is(case):
    free, starts, goals = case
    planner = GridPlanner(free)
    radii = np.full(len(starts), 0.3)
    paths = plan_paths(planner, starts, goals, radii, "congestion")
    width = free.shape[1]
    for a, cells in enumerate(paths.cells):
        assert cells[0] == starts[a] and cells[-1] == goals[a]
        assert free.ravel()[cells].all()
        step = np.abs(np.diff(np.column_stack([cells % width, cells // width]), axis=0))
        assert np.all(step.max(axis=1) == 1)
    avoid = plan_paths(planner, starts, goals, radii, "avoid-endpoints")
    if not avoid.cycle:
        assert not paths.cycle
        assert not cycle_components(paths.points, radii)
    routes = paths.congestion
    assert routes is not None and routes.rounds >= 1 and 0 <= routes.best_round < routes.rounds
    assert sorted(routes.order.tolist()) == list(range(len(starts)))
    # The kept round's timed routes never hold a cell together (fallback paths aside).
    if routes.relaxed == 0:
        for a in range(len(starts)):
            for b in range(a + 1, len(starts)):
                assert not presence_overlaps(routes.timed[a], routes.timed[b], 0.5, 0.5, width)


def test_reservation_pad_covers_the_larger_lag_and_both_reaches():
    # r = 0.3 m on 1 m cells: robots are within r_i + r_j = 0.6 m of a centre 0.1 m beyond
    # their presence there (0.1 s at 1 m/s, 0.2 s at 0.5 m/s); the real robot lags by tau
    pad = reservation_pad(np.array([0.3, 0.3]), np.array([1.0, 0.5]), np.array([1.0, 2.0]), 1.0)
    assert pad == pytest.approx([2.0 + 0.1 + 0.2, 2.0 + 0.2 + 0.2])
    # narrow robots keep just tau (they come no closer than the cells' presences)
    assert reservation_pad(np.array([0.2]), np.array([1.0]), np.array([1.0]), 1.0)[0] == 1.0


def test_congestion_paths_schedule_faster_than_endpoint_avoiding_ones_on_a_warehouse():
    args = (
        vendored_map("warehouse-10-20-10-2-1"),
        vendored_map("warehouse-10-20-10-2-1-random-1.scen"),
    )
    congestion = import_movingai(*args, agents=100).instance
    avoiding = import_movingai(*args, agents=100, paths="avoid-endpoints").instance
    assert congestion.meta["paths"] == "congestion" and congestion.priority_order() is not None
    problem = Problem.build(congestion)
    in_order = PTS(problem)
    assert in_order.run(congestion.priority_order()).ok
    baseline = make_planner("stsf-1").plan(avoiding)
    assert in_order.arrival.max() < 0.9 * baseline.actuation_time
    # no robot waits in the order its path was routed for: R_A is the static bound
    assert in_order.arrival.max() == pytest.approx(congestion.static_bound(), rel=1e-9)
