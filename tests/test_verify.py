"""The verifier against brute-force dense sampling, and its kinematic checks."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.planners.geometry import point_at
from stsf.planners.problem import Problem
from stsf.planners.timing import realize
from stsf.planners.trajectory import Trajectory, evaluate_distance
from stsf.planners.verify import verify

from .helpers import instance, robot, robot_pairs


def clearance_at(inst, trajectories, t):
    a, b = inst.robots
    pa = point_at(a.path, a.cumulative_length, evaluate_distance(trajectories[0].knots, t))
    pb = point_at(b.path, b.cumulative_length, evaluate_distance(trajectories[1].knots, t))
    return np.hypot(*(pa - pb).T) - (a.radius + b.radius)


@st.composite
def random_motions(draw):
    inst = draw(robot_pairs())
    trajectories = []
    for r in inst.robots:
        c = r.cumulative_length
        c = np.unique(np.concatenate([c, np.linspace(0, c[-1], draw(st.integers(2, 6)))]))
        travel = np.diff(c) / r.vmax
        waits = draw(st.lists(st.floats(0, 20), min_size=len(travel), max_size=len(travel)))
        dep = np.cumsum(np.array(waits) + np.concatenate([[0.0], travel[:-1]]))
        trajectories.append(Trajectory(r.id, realize(c, dep, r.vmax, r.tau)))
    return inst, trajectories


@settings(max_examples=200, deadline=None)
@given(random_motions())
def test_verifier_agrees_with_dense_sampling(case):
    inst, trajectories = case
    report = verify(inst, trajectories)
    horizon = max(t.arrival for t in trajectories)
    t = np.concatenate(
        [np.linspace(0, horizon, 20001), trajectories[0].knots[:, 0], trajectories[1].knots[:, 0]]
    )
    brute = clearance_at(inst, trajectories, t).min()
    if brute < -2e-6:
        assert not report.valid
    if report.valid:
        assert brute >= -2e-6
    else:
        hit = report.collisions[0]
        assert clearance_at(inst, trajectories, np.array([hit.time]))[0] < -1e-6


def test_crossing_at_the_same_instant_collides(crossing_pair):
    problem = Problem.build(crossing_pair)
    both_go = [problem.timing.no_wait(0, 0.0), problem.timing.no_wait(1, 0.0)]
    report = verify(crossing_pair, problem.realize(both_go))
    assert not report.valid
    assert {report.collisions[0].robot_i, report.collisions[0].robot_j} == {"a", "b"}
    # at the same speed both reach the centre at t = 5/0.15 + tau/2 or so
    assert 25 < report.collisions[0].time < 45


def test_one_after_the_other_is_valid(crossing_pair):
    problem = Problem.build(crossing_pair)
    first = problem.timing.no_wait(0, 0.0)
    later = problem.timing.no_wait(1, problem.timing.arrival(0, first))
    report = verify(crossing_pair, problem.realize([first, later]))
    assert report.valid, report.errors
    assert report.pairs_checked == 1


def _straight(vmax=0.15, amax=0.15):
    return instance(robot("a", [[0, 0], [3, 0]], vmax=vmax, amax=amax))


def _knots(rows):
    return [Trajectory("a", np.array(rows, dtype=float))]


def test_kinematic_violations_are_reported():
    inst = _straight()
    ok = realize(np.array([0.0, 3.0]), np.array([0.0]), 0.15, 1.0)
    assert verify(inst, _knots(ok)).valid
    too_fast = ok.copy()
    too_fast[:, 0] /= 2
    too_fast[:, 2] *= 2
    errors = " ".join(verify(inst, _knots(too_fast)).errors)
    assert "speed" in errors and "acceleration" in errors
    truncated = " ".join(verify(inst, _knots(ok[:-1])).errors)
    assert "ends at d" in truncated and "rest" in truncated
    short = ok.copy()
    short[-1, 1] = 2.5
    assert any("ends at d" in e or "inconsistent" in e for e in verify(inst, _knots(short)).errors)
    moving = ok.copy()
    moving[-1, 2] = 0.1
    assert any("rest" in e for e in verify(inst, _knots(moving)).errors)
    late_start = ok.copy()
    late_start[0] = [0.0, 0.5, 0.0]
    assert any("start at rest" in e for e in verify(inst, _knots(late_start)).errors)
    backwards = ok[[0, 2, 1, 3]]
    assert any("increase" in e for e in verify(inst, _knots(backwards)).errors)


def test_missing_unknown_and_duplicate_robots(crossing_pair):
    problem = Problem.build(crossing_pair)
    sched = [problem.timing.no_wait(0, 0.0), problem.timing.no_wait(1, 100.0)]
    a, b = problem.realize(sched)
    assert "no trajectory" in verify(crossing_pair, [a]).errors[0]
    ghost = Trajectory("ghost", a.knots)
    assert any("unknown" in e for e in verify(crossing_pair, [a, b, ghost]).errors)
    assert any("two trajectories" in e for e in verify(crossing_pair, [a, b, a]).errors)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([1.0, 1.3]))
def test_min_separation_below_is_exact_under_its_bound(seed, below):
    """`min_separation(..., below=s)` measures only the windows of reach s: the exact minimum
    where it is below s, and at least s where the exact one is (synchronised crossings, most
    of which collide)."""
    from stsf.heuristics.synchronized import synchronized_plan
    from stsf.planners.verify import min_separation

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 8))
    paths = [rng.uniform(0, 6, size=(2, 2)) for _ in range(n)]
    inst = instance(
        *(robot(f"r{k}", p, radius=0.3, vmax=1.0, amax=1.0) for k, p in enumerate(paths))
    )
    plan = synchronized_plan(inst).trajectories
    exact = min_separation(inst, plan)
    quick = min_separation(inst, plan, below=below)
    if exact < below:
        assert quick == exact
    else:
        assert quick >= below
