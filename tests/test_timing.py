"""The shared timing model: realizer limits, "somewhere it was", occupancy windows, soundness."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from stsf.planners.problem import Problem
from stsf.planners.timing import (
    box_windows,
    cruise_bounds,
    realize,
    tight_windows,
    violated_boxes,
)
from stsf.planners.trajectory import evaluate_distance
from stsf.planners.verify import verify

from .helpers import instance, robot, robot_pairs


def ideal_distance(checkpoints, dep, vmax, t):
    """d*(t) of an ideal schedule, computed independently of the realizer."""
    arr = dep + np.diff(checkpoints) / vmax
    times = np.concatenate([[0.0], np.column_stack([dep, arr]).ravel()])
    pos = np.concatenate([[0.0], np.column_stack([checkpoints[:-1], checkpoints[1:]]).ravel()])
    return np.interp(t, times, pos, left=0.0, right=checkpoints[-1])


@st.composite
def ideal_schedules(draw, vanishing: bool = True):
    # 1e-15: checkpoints that coincide up to rounding (box ends of neighbouring slices)
    gap = st.floats(1e-6, 5.0) | st.just(1e-15) if vanishing else st.floats(1e-6, 5.0)
    gaps = draw(st.lists(gap, min_size=1, max_size=8))
    assume(sum(gaps) > 1e-6)
    checkpoints = np.concatenate([[0.0], np.cumsum(gaps)])
    waits = np.array(
        draw(
            st.lists(
                st.sampled_from([0.0, 0.0, 1e-10, 0.3, 2.0, 17.0]),
                min_size=len(gaps),
                max_size=len(gaps),
            )
        )
    )
    vmax = draw(st.floats(0.05, 2.0))
    amax = draw(st.floats(0.05, 2.0))
    travel = np.diff(checkpoints) / vmax
    dep = np.cumsum(waits + np.concatenate([[0.0], travel[:-1]]))
    return checkpoints, dep, vmax, amax


@settings(max_examples=300, deadline=None)
@given(ideal_schedules(vanishing=False))  # a 1e-15 m drive may leave a knot of no consequence
def test_realizer_emits_knots_only_where_the_acceleration_changes(case):
    """Compact solutions: a checkpoint passed without waiting makes no knot, and the knots left
    describe the same motion as the dense realization (every ideal breakpoint a knot)."""
    checkpoints, dep, vmax, amax = case
    tau = vmax / amax
    knots = realize(checkpoints, dep, vmax, tau)
    t, v = knots[:, 0], knots[:, 2]
    acc = np.diff(v) / np.diff(t)
    assert np.all(np.abs(np.diff(acc)) > 1e-6 * amax)  # every interior knot is a kink
    waits = np.count_nonzero(
        dep - np.concatenate([[0.0], (dep + np.diff(checkpoints) / vmax)[:-1]]) > 0
    )
    assert len(knots) <= 4 * (waits + 1)
    dense_t = np.linspace(0, t[-1], 2001)
    ideal = ideal_distance(checkpoints, dep, vmax, dense_t)
    lagged = ideal_distance(checkpoints, dep, vmax, dense_t - tau)
    d = evaluate_distance(knots, dense_t)
    assert np.all(d <= ideal + 1e-9) and np.all(d >= lagged - 1e-9)


def test_a_wait_behind_a_vanishing_segment_keeps_its_knots():
    """Found by stsf-lns on a map: a robot passes checkpoint 1 and waits at checkpoint 2, which
    lies 1e-15 m further on; dropping the pass-through and then the repeated time removed the
    start of the wait, and the realized robot drove slowly through it instead."""
    checkpoints = np.array([0.0, 2.0, 2.0 + 1e-15, 4.0])
    vmax, tau = 1.0, 1.0
    dep = np.array([0.0, 2.0, 5.0])  # passes c[1] at t = 2, waits at c[2] until t = 5
    knots = realize(checkpoints, dep, vmax, tau)
    t = np.linspace(0, knots[-1, 0], 4001)
    d = evaluate_distance(knots, t)
    assert np.all(d >= ideal_distance(checkpoints, dep, vmax, t - tau) - 1e-9)
    assert np.allclose(evaluate_distance(knots, [3.0, 5.0]), [2.0, 2.0])


def test_a_robot_that_never_waits_has_four_knots():
    checkpoints = np.cumsum(np.concatenate([[0.0], np.full(200, 0.37)]))
    vmax, tau = 0.8, 1.6
    dep = np.concatenate([[0.0], np.cumsum(np.diff(checkpoints) / vmax)[:-1]])
    knots = realize(checkpoints, dep, vmax, tau)
    assert len(knots) == 4
    assert np.allclose(knots[1], [tau, 0.5 * vmax * tau, vmax])
    assert np.allclose(knots[-1], [checkpoints[-1] / vmax + tau, checkpoints[-1], 0.0])


@settings(max_examples=300, deadline=None)
@given(ideal_schedules())
def test_realizer_respects_limits_and_lags_the_ideal_motion(case):
    checkpoints, dep, vmax, amax = case
    tau = vmax / amax
    knots = realize(checkpoints, dep, vmax, tau)
    length = checkpoints[-1]
    one = instance(robot("r", [[0, 0], [length, 0]], vmax=vmax, amax=amax))
    report = verify(one, [_traj(knots)])
    assert report.valid, report.errors
    ideal_arrival = dep[-1] + (checkpoints[-1] - checkpoints[-2]) / vmax
    assert np.isclose(knots[-1, 0], ideal_arrival + tau)
    t = np.linspace(0, knots[-1, 0] + 1, 4001)
    d = evaluate_distance(knots, t)
    assert np.all(d <= ideal_distance(checkpoints, dep, vmax, t) + 1e-9)
    assert np.all(d >= ideal_distance(checkpoints, dep, vmax, t - tau) - 1e-9)


def _traj(knots):
    from stsf.planners.trajectory import Trajectory

    return Trajectory("r", knots)


@st.composite
def scheduled_pairs(draw):
    inst = draw(robot_pairs())
    problem = Problem.build(inst)
    assume(problem.conflicts.n_boxes > 0)
    schedule = []
    for r in range(2):
        travel = problem.timing.travel[r]
        waits = draw(
            st.lists(
                st.sampled_from([0.0, 0.0, 0.5, 3.0, 11.0]),
                min_size=len(travel),
                max_size=len(travel),
            )
        )
        start = draw(st.sampled_from([0.0, 1.0, 20.0]))
        dep = start + np.cumsum(np.array(waits) + np.concatenate([[0.0], travel[:-1]]))
        schedule.append(dep)
    return inst, problem, schedule


def windows_of(problem, schedule, bounds: str):
    """Occupancy windows under the padded bounds, the cruise bounds or the tighter of both."""
    m, t = problem.conflicts, problem.timing
    if bounds == "padded":
        return box_windows(m, t, schedule)
    if bounds == "cruise":
        return box_windows(m, t, schedule, cruise_bounds(m, t))
    return tight_windows(m, t, schedule, cruise_bounds(m, t))


@settings(max_examples=150, deadline=None)
@given(scheduled_pairs(), st.sampled_from(["padded", "cruise", "tight"]))
def test_real_robot_is_inside_a_box_only_during_its_window(case, bounds):
    """Occupancy comes from the ideal trajectory itself: waiting mid-range keeps its real times;
    the cruise bounds (V tau / 2 behind and beyond the side) hold for every schedule too."""
    inst, problem, schedule = case
    trajectories = problem.realize(schedule)
    entry, exit_ = windows_of(problem, schedule, bounds)
    m = problem.conflicts
    for side in (0, 1):
        r = m.robot[0, side]
        knots = trajectories[r].knots
        t = np.concatenate([np.linspace(0, knots[-1, 0] + 5, 6000), knots[:, 0]])
        d = evaluate_distance(knots, t)
        length = inst.robots[r].length
        for box in range(m.n_boxes):
            lo, hi = m.lo[box, side], m.hi[box, side]
            # 1e-9 m: the knots' own rounding, far below the verifier's tolerance
            inside = ((d > lo + 1e-9) | (m.start[box, side] & (d <= 1e-9))) & (
                (d < hi - 1e-9) | (m.goal[box, side] & (d >= length - 1e-9))
            )
            times = t[inside]
            assert np.all(times >= entry[box, side] - 1e-9)
            assert np.all(times <= exit_[box, side] + 1e-9)


def shift_until_clear(problem, schedule, mover: int, bounds: str = "padded"):
    """Delay robot `mover` by the smallest candidate shift that meets every disjunction."""
    entry, exit_ = windows_of(problem, schedule, bounds)
    cruise = None if bounds == "padded" else cruise_bounds(problem.conflicts, problem.timing)
    other = 1 - mover
    needed = exit_[:, other] - entry[:, mover]  # shift making the other robot go first
    needed = np.unique(needed[np.isfinite(needed) & (needed > 0)])
    # a few mixed orders (some boxes each way) and the all-other-first shift last
    candidates = np.concatenate([[0.0], needed[:: max(1, len(needed) // 8)], needed[-1:]])
    for delta in candidates:
        trial = list(schedule)
        trial[mover] = schedule[mover] + delta
        if len(violated_boxes(problem.conflicts, problem.timing, trial, cruise=cruise)) == 0:
            return trial
    return None


@settings(max_examples=150, deadline=None)
@given(scheduled_pairs(), st.sampled_from([0, 1]), st.sampled_from(["padded", "tight"]))
def test_schedules_meeting_every_disjunction_never_collide(case, mover, bounds):
    """The whole correctness argument of DESIGN §6, end to end through the verifier, for the
    padded windows and for the tighter of padded and cruise bounds per side."""
    inst, problem, schedule = case
    schedule = shift_until_clear(problem, schedule, mover, bounds)
    assume(schedule is not None)
    report = verify(inst, problem.realize(schedule))
    assert report.valid, report.errors


def _first_time_at(trajectory, arc: float, horizon: float) -> float:
    """When the realized motion first reaches arc length `arc` (bisection on d(t))."""
    lo, hi = 0.0, horizon
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(trajectory.distance(mid)) < arc else (lo, mid)
    return hi


def test_waiting_inside_a_box_moves_its_exit_to_the_real_departure():
    """b waits 30 s on its way through a's conflict range: b's window on a's path must end when
    b's disc really leaves a's path (read off the realized motion, not the timing model) or
    within tau after, 30 s later than without the wait."""
    inst = instance(robot("a", [[0, 0], [10, 0]]), robot("b", [[5, -5], [5, 5]]))
    problem = Problem.build(inst, slice_factor=None)
    timing = problem.timing
    checkpoints = timing.checkpoints[1]
    no_wait = timing.no_wait(1, 0.0)
    waiting = no_wait.copy()
    entry = int(np.searchsorted(checkpoints, 5.0)) - 1  # the checkpoint before a's path
    assert 4.0 < checkpoints[entry] < 5.0
    waiting[entry:] += 30.0  # b waits 30 s there, then crosses a's path
    _, exit_plain = box_windows(problem.conflicts, timing, [timing.no_wait(0, 0.0), no_wait])
    _, exit_wait = box_windows(problem.conflicts, timing, [timing.no_wait(0, 0.0), waiting])
    # b's disc (radius 0.3) overlaps a's path (radius 0.3) while |y| < 0.6, i.e. until arc 5.6
    trajectory = problem.realize([timing.no_wait(0, 0.0), waiting])[1]
    leaves = _first_time_at(trajectory, 5.0 + 0.6, trajectory.arrival)
    # the window holds the real motion, which lags the ideal schedule by at most tau
    assert leaves - 1e-6 <= exit_wait[0, 1] <= leaves + timing.tau[1] + 1e-6
    assert exit_wait[0, 1] - exit_plain[0, 1] == pytest.approx(30.0, abs=1e-6)


def test_cruise_bounds_halve_the_gap_of_a_robot_that_follows_at_speed():
    """Two robots on one lane, the second 1 m behind and parking short of the first one's goal,
    both at full speed: the padded windows want it about tau later than the cruise bounds do
    (tau/2 on either side instead of tau on one)."""
    lead = robot("lead", path=[[0.0, 0.0], [12.0, 0.0]], vmax=1.0, amax=1.0)
    follow = robot("follow", path=[[-1.0, 0.0], [9.0, 0.0]], vmax=1.0, amax=1.0)
    inst = instance(lead, follow)
    problem = Problem.build(inst)
    m, t = problem.conflicts, problem.timing
    assert m.n_boxes > 0
    cruise = cruise_bounds(m, t)

    def earliest_follow(cruise_or_none):
        for delay in np.arange(0.0, 20.0, 0.01):
            schedule = [t.no_wait(0, 0.0), t.no_wait(1, delay)]
            if not len(violated_boxes(m, t, schedule, cruise=cruise_or_none)):
                return delay
        raise AssertionError("no delay clears")

    padded, tight = earliest_follow(None), earliest_follow(cruise)
    assert tight < padded
    assert padded - tight == pytest.approx(t.tau[0], abs=0.02)
    schedule = [t.no_wait(0, 0.0), t.no_wait(1, tight)]
    assert verify(inst, problem.realize(schedule)).valid
