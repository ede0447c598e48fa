"""STSF: the exact single-robot planner, incremental PTS, the priority policy, the planners."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from stsf.benchmarks.instances.generate import generate
from stsf.heuristics.ordering import evolve, initial_order
from stsf.heuristics.pts import PTS
from stsf.heuristics.safe_interval import earliest_arrival
from stsf.planners.base import Status
from stsf.planners.problem import Problem
from stsf.planners.registry import make_planner
from stsf.planners.stopping import lemma1_predicts_gain
from stsf.planners.timing import box_windows, violated_boxes
from stsf.planners.verify import verify

from .helpers import instance, robot, run_matches_fresh_pts

FAMILIES = ["paper", "formation", "crossing", "corridor"]


# ----------------------------------------------------------------------------- single robot


def brute_force_arrival(problem: Problem, schedule: list, r: int, step: float) -> float:
    """Earliest ideal arrival of robot r on a time grid, from the box windows of the planned
    robots (box_windows), independently of the safe-interval code: the robot may leave a
    checkpoint on arrival or at any multiple of `step`."""
    m, t = problem.conflicts, problem.timing
    planned = [k for k, dep in enumerate(schedule) if dep is not None and k != r]
    full = [dep if dep is not None else t.no_wait(k, 0.0) for k, dep in enumerate(schedule)]
    entry, exit_ = box_windows(m, t, full)
    forbid = []  # (k_lo, k_hi, start, goal, lo, hi) for every side of r with a planned partner
    for box in range(m.n_boxes):
        for side in (0, 1):
            if m.robot[box, side] == r and m.robot[box, 1 - side] in planned:
                o = 1 - side
                forbid.append(
                    (
                        m.k_lo[box, side],
                        m.k_hi[box, side],
                        m.start[box, side],
                        m.goal[box, side],
                        entry[box, o] - t.tau[r],
                        exit_[box, o],
                    )
                )
    last = len(t.checkpoints[r]) - 1

    # The windows that constrain moving along segment k and waiting at checkpoint k.
    on_segment = [[] for _ in range(last + 1)]
    at_checkpoint = [[] for _ in range(last + 1)]
    for kl, kh, s, g, lo, hi in forbid:
        for k in range(kl, kh):
            on_segment[k].append((lo, hi))
        for k in range(kl + 1, kh):
            at_checkpoint[k].append((lo, hi))
        if s and kl == 0:
            at_checkpoint[0].append((lo, hi))
        if g and kh == last:
            at_checkpoint[last].append((lo, hi))

    def free(windows, a: float, b: float) -> bool:
        return not any(a < hi and b > lo for lo, hi in windows)  # closed [a, b] vs open (lo, hi)

    # After the last finite window has closed nothing changes any more: waiting past that
    # instant cannot open a way that leaving right then does not, so it bounds the search.
    settled = max((hi for *_, hi in forbid if math.isfinite(hi)), default=0.0) + step
    heap, seen = [(0.0, 0)], set()
    while heap:
        now, k = heapq.heappop(heap)
        key = (k, round(now, 9))
        if key in seen:
            continue
        seen.add(key)
        if k == last:
            if free(at_checkpoint[k], now, 1e12):
                return now
            continue
        length = t.travel[r][k]
        if free(on_segment[k], now, now + length):
            heapq.heappush(heap, (now + length, k + 1))
        later = (math.floor(now / step + 1e-9) + 1) * step
        if now < settled and free(at_checkpoint[k], now, later):
            heapq.heappush(heap, (later, k))
    return math.inf


def _earliest(pts, problem, pos, q):
    """Robot q's earliest departures behind the robots placed before it in `pos`."""
    sides = pts.sides[q]
    return earliest_arrival(
        sides,
        pos[sides.partner] < pos[q],
        pts.dep_flat,
        pts.arr_flat,
        problem.timing.travel[q],
        float(problem.timing.tau[q]),
    )


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(FAMILIES), st.integers(3, 5), st.integers(1, 500), st.data())
def test_single_robot_planner_matches_brute_force(family, n, seed, data):
    inst = generate(family, n, seed)
    problem = Problem.build(inst)
    pts = PTS(problem)
    order = data.draw(st.permutations(range(n)))  # any order: deadlines may make it fail
    last = order[-1]
    schedule = [None] * n
    pos = np.empty(n, dtype=np.int64)
    pos[np.asarray(order)] = np.arange(n)
    for q in order[:-1]:
        dep, _ = _earliest(pts, problem, pos, q)
        assume(dep is not None)
        pts._store(q, dep)
        schedule[q] = dep
    dep, blocked = _earliest(pts, problem, pos, last)
    step = 0.2  # coarse enough to keep the grid search to seconds, fine enough to be telling
    brute = brute_force_arrival(problem, schedule, last, step)
    if dep is None:
        assert brute == math.inf, "the exact planner missed a schedule"
        assert blocked is not None and blocked.robot == last
        return
    exact = problem.timing.arrivals(last, dep)[-1]
    assert exact <= brute + 1e-9, "the brute force found an earlier arrival"
    assert brute <= exact + 10 * step, "discretisation alone cannot explain the gap"
    schedule[last] = dep
    full = [d if d is not None else problem.timing.no_wait(k, 1e7) for k, d in enumerate(schedule)]
    assert len(violated_boxes(problem.conflicts, problem.timing, full)) == 0


def test_crossing_robot_waits_exactly_until_the_other_has_cleared(crossing_pair):
    """a (first) crosses b's path at full speed; its side of the one box is [4.4, 5.6] m, so b
    may not be inside its own side [4.4, 5.6] during (4.4/0.15 - tau_b, 5.6/0.15 + tau_a) =
    (28.33, 38.33) s. b would reach 4.4 m at 29.33 s, so it waits there until 38.33 s, then
    drives 5.6 m to its goal: ideal arrival 38.33 + 37.33 s, real arrival one tau later."""
    problem = Problem.build(crossing_pair, slice_factor=None)
    pts = PTS(problem)
    assert pts.run([0, 1]).ok
    dep_b = pts.schedule[1]
    k = int(np.searchsorted(problem.timing.checkpoints[1], 4.4 - 1e-9))
    assert dep_b[k] == pytest.approx(5.6 / 0.15 + 1.0)
    assert problem.timing.arrival(1, dep_b) == pytest.approx(5.6 / 0.15 + 1.0 + 5.6 / 0.15 + 1.0)
    assert pts.arrival[0] == pytest.approx(10 / 0.15 + 1.0)


def test_blocked_robot_names_its_blockers():
    # b's path passes over a's start right away: with b planned first, a can never leave
    inst = instance(robot("a", [[0, 0.3], [0, 10]]), robot("b", [[-0.7, 0], [10, 0]]))
    problem = Problem.build(inst)
    pts = PTS(problem)
    outcome = pts.run([1, 0])
    assert not outcome.ok
    assert outcome.blocked.robot == 0 and outcome.blocked.robots == [1]
    assert outcome.blocked.boxes
    assert pts.run([0, 1]).ok  # the precedence graph's order works


def test_a_robot_parked_for_ever_in_the_way_blocks_instead_of_waiting_for_ever():
    # b parks at (5, 0.2), inside a's lane, after 32 s: a cannot pass before that, and waiting
    # does not help (b never leaves), so a has no schedule -- not an infinite one
    inst = instance(robot("a", [[0, 0], [10, 0]]), robot("b", [[5, 5], [5, 0.2]]))
    problem = Problem.build(inst)
    outcome = PTS(problem).run([1, 0])
    assert not outcome.ok and outcome.blocked.robots == [1]
    fine = PTS(problem).run([0, 1])
    assert fine.ok and np.isfinite(fine.actuation_time)


# ----------------------------------------------------------------------------- PTS


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(FAMILIES), st.integers(2, 40), st.integers(1, 10_000), st.randoms())
def test_pts_on_any_topological_order_never_fails(family, n, seed, rnd):
    inst = generate(family, n, seed)
    problem = Problem.build(inst)
    keys = [rnd.random() for _ in range(n)]
    order = problem.precedence.topological_order(priority=keys)
    outcome = PTS(problem).run(order)
    assert outcome.ok
    pts = PTS(problem)
    pts.run(order)
    schedule = pts.schedules()
    assert len(violated_boxes(problem.conflicts, problem.timing, schedule)) == 0
    assert np.isclose(outcome.actuation_time, problem.actuation_time(schedule))


@pytest.mark.parametrize("family, seed", [("paper", 3), ("corridor", 2), ("formation", 5)])
def test_incremental_replanning_equals_replanning_from_scratch(family, seed):
    problem = Problem.build(generate(family, 60, seed))
    incremental = PTS(problem)
    order = initial_order(problem)
    checked = 0
    for _ in range(12):
        if not run_matches_fresh_pts(incremental, problem, order):
            break
        checked += 1
        b_max = incremental.bottleneck(order)
        new = evolve(order, b_max, incremental.partners[b_max])
        if new is None:
            break
        order = new
    assert checked >= 2


# ----------------------------------------------------------------------------- policy


@pytest.mark.parametrize(
    "a0, rate, cost", [(500.0, -0.05, 0.5), (400.0, -0.2, 2.0), (300.0, -0.01, 0.5)]
)
def test_lemma1_stops_where_the_closed_form_says(a0, rate, cost):
    sequence = [a0 * math.exp(rate * k) for k in range(1, 400)]
    # exact fit: predicted drop at k is a0 e^{rate k} (1 - e^{rate}); stop once it is <= cost
    expected = next(
        k for k in range(2, 400) if a0 * math.exp(rate * k) * (1 - math.exp(rate)) <= cost
    )
    stop = next(k for k in range(1, 400) if not lemma1_predicts_gain(sequence[:k], cost))
    assert stop == expected


def test_lemma1_keeps_going_with_one_point():
    assert lemma1_predicts_gain([400.0], 1e9)


# ----------------------------------------------------------------------------- planners


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(FAMILIES), st.integers(2, 30), st.integers(1, 10_000))
def test_stsf_plans_verify_and_never_lose_to_simpler_planners(family, n, seed):
    inst = generate(family, n, seed)
    results = {name: make_planner(name).plan(inst) for name in ("sequential", "stsf-1", "stsf-n")}
    for name, result in results.items():
        assert result.status is Status.FEASIBLE, (name, result.message)
        report = verify(inst, result.to_solution(inst, name))
        assert report.valid, (name, report.errors)
    ra = {name: r.actuation_time for name, r in results.items()}
    assert ra["stsf-n"] <= ra["stsf-1"] + 1e-9
    assert ra["stsf-1"] <= ra["sequential"] + 1e-9
    assert ra["stsf-n"] >= inst.static_bound() - 1e-9
    trace = results["stsf-n"].trace
    assert len(trace) == results["stsf-n"].stats["iterations"]
    assert all(b[1] <= a[1] for a, b in zip(trace, trace[1:], strict=False))
    assert trace[-1][1] == pytest.approx(ra["stsf-n"])


def test_stsf_k_runs_k_iterations_unless_halted():
    inst = generate("paper", 120, 3)
    result = make_planner("stsf-k", iterations=4).plan(inst)
    stats = result.stats
    assert stats["iterations"] == 4 or stats["halt"] in ("H(B_max) empty", "ordering repeated")
    assert len(result.trace) == stats["iterations"]
    assert make_planner("stsf-1").plan(inst).stats["iterations"] == 1


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_cyclic_instances_get_a_valid_plan_or_an_honest_no(seed):
    inst = generate("paper", 60, seed, allow_deadlocks=True, field=30)
    result = make_planner("stsf-n").plan(inst)
    if result.status.has_plan:
        assert verify(inst, result.to_solution(inst, "stsf-n")).valid
    else:
        assert result.status is Status.NO_SOLUTION and result.message
