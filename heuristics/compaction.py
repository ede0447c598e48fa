"""Handover compaction: a plan moved earlier where robots pass each other at speed.

The timing model pads the window of the robot that clears a box first by tau (DESIGN §6): it
may stop the moment it leaves. The cruise bounds (`planners.timing.cruise_bounds`) hold too, and
are tighter by up to tau per handover for robots that keep moving, which is how robots follow
each other through the aisles of a dense map. Compaction keeps the plan's passing order at every
box and takes, per box side, whichever bound is tighter in the current plan; those are
difference constraints between checkpoint departures, which the plan meets, so their least
solution (label correcting: the rows may now point backwards in time, so no topological order
exists) is a plan no later anywhere. Then the sides choose again, for a few rounds (while a
round gains more R_A than it costs), in the latest plan that keeps every robot's arrival and the
same rows: in the least plan a robot that must give way hurries to the box and stops at its
edge, so its padded bound is the tighter one there and the cruise bound is never tried, while in
the latest plan it leaves later and comes at speed (two robots crossing at right angles in a
discrete plan: 0.5 s saved; LaCAM3's 82-step plan on room-32-32-4 at 200 agents executes in
98.0 s instead of 107.1 s). Every round's plan is checked box by box
under the tighter bounds; the verifier checks the motion itself.

This schedules beyond the box model that the exact planners optimise, so their bounds are not
bounds of a compacted plan; planners apply it only where the instance's paths may change.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ..milp.model import longest_paths, rows_by_source
from ..planners.base import WORK_RATES, Clock
from ..planners.problem import Problem
from ..planners.timing import (
    HandoverBounds,
    box_windows,
    clears_first,
    cruise_bounds,
    padded_bounds,
    tighter,
    violated_boxes,
)

ROUNDS = 8  # rounds of choosing the bounds at most; fewer once a round gains less R_A than it
# costs R_C (each gained less than the last where measured; 4-6 rounds were taken)
TOLERANCE = 1e-9  # seconds, as the LNS checks its boxes


def compact(
    problem: Problem, schedule: list[np.ndarray], rounds: int = ROUNDS, clock: Clock | None = None
) -> tuple[list[np.ndarray], dict[str, Any]]:
    """The compacted schedule (the given one if compaction gains nothing) and its statistics.
    A round's cost is read on `clock` (the run's; the wall clock without one): a work clock
    charges it a sweep over the boxes."""
    clock = Clock() if clock is None else clock
    conflicts, timing = problem.conflicts, problem.timing
    before = problem.actuation_time(schedule)
    stats: dict[str, Any] = {"R_A_before": before, "rounds": 0}
    if conflicts.n_boxes == 0:
        return schedule, {**stats, "R_A": before}
    cruise = cruise_bounds(conflicts, timing)
    windows = _windows(problem, schedule, cruise)
    if first_to_clear(windows[0], windows[1]) is None:  # breaks a box of the model: not ours
        return schedule, {**stats, "R_A": before}
    best, best_time = schedule, before
    ceiling_plan = schedule
    for _ in range(max(rounds, 0)):
        began = clock.elapsed()
        clock.charge(WORK_RATES.model_box * conflicts.n_boxes)
        rows = _rows_kept(problem, windows, cruise)
        if rows is None:
            break
        earlier = _least_schedule(problem, ceiling_plan, rows)
        after = None if earlier is None else _windows(problem, earlier, cruise)
        if after is None or first_to_clear(*_tighter(after)) is None:
            stats["failed"] = True  # not expected: the current plan meets every row
            break
        actuation_time = problem.actuation_time(earlier)
        if not actuation_time < best_time - TOLERANCE:
            break
        gain = best_time - actuation_time
        best, best_time = earlier, actuation_time
        # the next bounds are chosen where robots leave as late as they can
        later = _latest_schedule(problem, earlier, rows)
        ceiling_plan = earlier if later is None else later
        windows = after if later is None else _windows(problem, later, cruise)
        stats["rounds"] += 1
        if gain < clock.elapsed() - began:  # R_T: another round would not pay either
            break
    return best, {**stats, "R_A": best_time}


def _windows(problem: Problem, schedule: list[np.ndarray], cruise: HandoverBounds):
    """(entry, exit) under the padded bounds, then under the cruise bounds, each (B, 2)."""
    conflicts, timing = problem.conflicts, problem.timing
    return (
        *box_windows(conflicts, timing, schedule),
        *box_windows(conflicts, timing, schedule, cruise),
    )


def _tighter(windows) -> tuple[np.ndarray, np.ndarray]:
    return tighter(windows[:2], windows[2:])


def first_to_clear(entry: np.ndarray, exit_: np.ndarray) -> np.ndarray | None:
    """Per box the side whose robot clears it before the other enters (0 where both do), or
    None if some box has neither (as `violated_boxes` decides)."""
    first_ok = clears_first(entry, exit_, TOLERANCE)
    if not first_ok.any(axis=1).all():
        return None
    return np.where(first_ok[:, 0], 0, 1)


Rows = tuple[np.ndarray, np.ndarray, np.ndarray]  # (source, target, weight) of `_rows_kept`


def _rows_kept(problem: Problem, windows, cruise: HandoverBounds) -> Rows | None:
    """(source, target, weight) over flat departure indices: per box, the row of the order the
    plan of `windows` keeps, with each side's tighter bound in it; None if a box keeps none."""
    conflicts = problem.conflicts
    entry_p, exit_p, entry_c, exit_c = windows
    cruise_in, cruise_out = entry_c > entry_p, exit_c < exit_p
    first = first_to_clear(*_tighter(windows))
    if first is None:
        return None
    boxes = np.arange(conflicts.n_boxes)
    return _rows_of(problem, first, cruise, cruise_out[boxes, first], cruise_in[boxes, 1 - first])


def _rows_of(
    problem: Problem,
    first: np.ndarray,
    cruise: HandoverBounds | None = None,
    out: np.ndarray | bool = False,
    into: np.ndarray | bool = False,
) -> Rows:
    """The rows of the order `first` (per box, the side that clears it first): its exit under
    the cruise bound where `out`, its follower's entry under the cruise bound where `into`, the
    padded bounds elsewhere (everywhere without `cruise`)."""
    conflicts, timing = problem.conflicts, problem.timing
    boxes = np.arange(conflicts.n_boxes)
    second = 1 - first
    padded = padded_bounds(conflicts, timing)
    if cruise is None:
        cruise, out, into = padded, False, False
    exit_k = np.where(out, cruise.exit_k[boxes, first], padded.exit_k[boxes, first])
    exit_shift = np.where(out, cruise.exit_shift[boxes, first], padded.exit_shift[boxes, first])
    entry_k = np.where(into, cruise.entry_k[boxes, second], padded.entry_k[boxes, second])
    entry_shift = np.where(
        into, cruise.entry_shift[boxes, second], padded.entry_shift[boxes, second]
    )
    dep_offset = timing.departure_offset
    source = dep_offset[conflicts.robot[boxes, first]] + exit_k - 1
    target = dep_offset[conflicts.robot[boxes, second]] + entry_k
    travel = np.concatenate(timing.travel)
    # arr(exit_k) + exit_shift <= dep(entry_k) + entry_shift, arr(k) = dep(k - 1) + travel
    weight = travel[source] + exit_shift - entry_shift
    return source.astype(np.int64), target.astype(np.int64), weight


def earliest_of_orders(problem: Problem, first: np.ndarray) -> list[np.ndarray] | None:
    """The earliest schedule in which side first[b]'s robot clears every box b before the
    other one enters, under the padded bounds (the rows of the disjunctive model), checked box
    by box; None if those orders close a cycle or the schedule breaks a box. `earliest_schedule`
    without building the model: executing a discrete plan on room-32-32-4 at 200 agents, the
    model and its schedule took 2.6 s."""
    conflicts, timing = problem.conflicts, problem.timing
    if conflicts.n_boxes == 0:
        return [timing.no_wait(r, 0.0) for r in range(timing.n)]
    source, target, weight = _rows_of(problem, np.asarray(first))
    ks = np.flatnonzero(_chained(timing))
    travel = np.concatenate(timing.travel)
    dep = longest_paths(
        len(travel),
        np.concatenate([source, ks]),
        np.concatenate([target, ks + 1]),
        np.concatenate([weight, travel[ks]]),
    )
    if dep is None:
        return None
    schedule = _per_robot(timing, dep)
    if len(violated_boxes(conflicts, timing, schedule, TOLERANCE)):
        return None
    return schedule


def _chained(timing) -> np.ndarray:
    """Per flat departure: whether it has a successor k + 1 on its robot's path."""
    chained = np.ones(int(timing.departure_offset[-1]), dtype=np.bool_)
    chained[timing.departure_offset[1:] - 1] = False
    return chained


def _flat(schedule: list[np.ndarray]) -> np.ndarray:
    return np.concatenate([np.asarray(u, dtype=float) for u in schedule])


def _rank(times: np.ndarray) -> np.ndarray:
    """Each variable's place in the order of `times` (the label correcting's queue order)."""
    rank = np.empty(len(times), dtype=np.int64)
    rank[np.argsort(times, kind="stable")] = np.arange(len(times))
    return rank


def _per_robot(timing, dep: np.ndarray) -> list[np.ndarray]:
    offset = timing.departure_offset
    return [dep[offset[r] : offset[r + 1]].copy() for r in range(timing.n)]


def _least_schedule(
    problem: Problem, upper: list[np.ndarray], rows: Rows
) -> list[np.ndarray] | None:
    """The least departures meeting the travel chains and the rows, or None if the search
    would pass `upper` (a plan that meets them all, so it cannot unless rounding bites)."""
    source, target, weight = rows
    timing = problem.timing
    travel = np.concatenate(timing.travel)
    chained = _chained(timing)
    low = np.concatenate([timing.no_wait(r, 0.0) for r in range(timing.n)])
    order, first_edge = rows_by_source(source, len(travel))
    ceiling = _flat(upper) + 1e-6
    ok, dep = _label_correcting(
        _rank(ceiling),
        travel,
        chained,
        first_edge,
        np.ascontiguousarray(target[order]),
        np.ascontiguousarray(weight[order], dtype=np.float64),
        low,
        ceiling,
    )
    if not ok:
        return None
    return _per_robot(timing, dep)


def _latest_schedule(
    problem: Problem, least: list[np.ndarray], rows: Rows
) -> list[np.ndarray] | None:
    """The greatest departures meeting the travel chains and the rows with every robot's last
    departure (so its arrival) where `least` has it: each robot leaves as late as it can and
    then moves on without waiting until a row holds it. None if rounding bites."""
    source, target, weight = rows
    timing = problem.timing
    dep_offset = timing.departure_offset
    travel = np.concatenate(timing.travel)
    n = len(travel)
    flat = _flat(least)
    # negated: x = -dep; dep(t) >= dep(s) + w becomes x(s) >= x(t) + w
    ks = np.flatnonzero(_chained(timing))
    src = np.concatenate([target, ks + 1]).astype(np.int64)
    dst = np.concatenate([source, ks]).astype(np.int64)
    wgt = np.concatenate([weight, travel[ks]]).astype(np.float64)
    low = np.full(n, -1e18)
    last = dep_offset[1:] - 1
    low[last] = -flat[last]
    order, first_edge = rows_by_source(src, n)
    ceiling = -flat + 1e-6
    ok, x = _label_correcting(
        _rank(-flat),  # latest first
        travel,
        np.zeros(n, dtype=np.bool_),
        first_edge,
        np.ascontiguousarray(dst[order]),
        np.ascontiguousarray(wgt[order]),
        low,
        ceiling,
    )
    if not ok:
        return None
    return _per_robot(timing, -x)


@njit(
    "Tuple((boolean, float64[::1]))(int64[::1], float64[::1], boolean[::1], int64[::1], "
    "int64[::1], float64[::1], float64[::1], float64[::1])",
    cache=True,
)
def _label_correcting(rank, travel, chained, first_edge, target, weight, low, ceiling):
    """Longest paths from `low` over the chains (k -> k + 1, weight travel) and the rows (which
    may close cycles of non-positive weight): label correcting that always takes the queued
    variable first in the plan's time order (`rank`). Rows mostly point forward in that order,
    so most variables are taken once (room-32-32-4 at 200 agents, a second round: 1.03 takes a
    variable, against 25 in first-in first-out order). False if a label passes `ceiling`."""
    n = len(low)
    dep = low.copy()
    by_rank = np.empty(n, dtype=np.int64)
    for v in range(n):
        by_rank[rank[v]] = v
    queued = np.ones(n, dtype=np.bool_)
    heap = np.arange(n)  # a binary min-heap of the ranks of queued variables (sorted: a heap)
    size = n
    while size > 0:
        v = by_rank[heap[0]]
        size -= 1
        last, i = heap[size], 0
        while True:  # sift the last entry down from the root
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and heap[c + 1] < heap[c]:
                c += 1
            if heap[c] >= last:
                break
            heap[i] = heap[c]
            i = c
        heap[i] = last
        queued[v] = False
        for e in range(first_edge[v], first_edge[v + 1] + (1 if chained[v] else 0)):
            if e < first_edge[v + 1]:
                u, value = target[e], dep[v] + weight[e]
            else:
                u, value = v + 1, dep[v] + travel[v]
            if value > dep[u] + 1e-12:
                if value > ceiling[u]:
                    return False, dep
                dep[u] = value
                if not queued[u]:
                    queued[u] = True
                    r, i = rank[u], size
                    size += 1
                    while i > 0 and heap[(i - 1) // 2] > r:  # sift up
                        heap[i] = heap[(i - 1) // 2]
                        i = (i - 1) // 2
                    heap[i] = r
    return True, dep
