"""Handover compaction: a plan moved earlier where robots pass each other at speed.

The timing model pads the window of the robot that clears a box first by tau (DESIGN §6): it
may stop the moment it leaves. The cruise bounds (`planners.timing.cruise_bounds`) hold too, and
are tighter by up to tau per handover for robots that keep moving, which is how robots follow
each other through the aisles of a dense map. Compaction keeps the plan's passing order at every
box and takes, per box side, whichever bound is tighter in the current plan; those are
difference constraints between checkpoint departures, which the plan meets, so their least
solution (label correcting: the rows may now point backwards in time, so no topological order
exists) is a plan no later anywhere. Then the sides choose again in the new plan, for a few
rounds. Every round's plan is checked box by box under `tight_windows`; the verifier checks the
motion itself.

This schedules beyond the box model that the exact planners optimise, so their bounds are not
bounds of a compacted plan; planners apply it only where the instance's paths may change.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from stsf.planners.problem import Problem
from stsf.planners.timing import (
    HandoverBounds,
    box_windows,
    cruise_bounds,
    violated_boxes,
)

ROUNDS = 4  # rounds of choosing the bounds again (each measured to gain less than the last)
TOLERANCE = 1e-9  # seconds, as the LNS checks its boxes


def compact(
    problem: Problem, schedule: list[np.ndarray], rounds: int = ROUNDS
) -> tuple[list[np.ndarray], dict[str, Any]]:
    """The compacted schedule (the given one if compaction gains nothing) and its statistics."""
    conflicts, timing = problem.conflicts, problem.timing
    before = problem.actuation_time(schedule)
    stats: dict[str, Any] = {"R_A_before": before, "rounds": 0}
    if conflicts.n_boxes == 0 or len(violated_boxes(conflicts, timing, schedule, TOLERANCE)):
        return schedule, {**stats, "R_A": before}
    cruise = cruise_bounds(conflicts, timing)
    best, best_time = schedule, before
    for _ in range(max(rounds, 0)):
        rows = _rows_kept(problem, best, cruise)
        if rows is None:
            break
        earlier = _least_schedule(problem, best, *rows)
        if earlier is None or len(violated_boxes(conflicts, timing, earlier, TOLERANCE, cruise)):
            stats["failed"] = True  # not expected: the current plan meets every row
            break
        actuation_time = problem.actuation_time(earlier)
        if not actuation_time < best_time - TOLERANCE:
            break
        best, best_time = earlier, actuation_time
        stats["rounds"] += 1
    return best, {**stats, "R_A": best_time}


def _rows_kept(problem: Problem, schedule: list[np.ndarray], cruise: HandoverBounds):
    """(source, target, weight) over flat departure indices: per box, the row of the order the
    schedule keeps, with each side's tighter bound in it; None if a box keeps neither order."""
    conflicts, timing = problem.conflicts, problem.timing
    entry_p, exit_p = box_windows(conflicts, timing, schedule)
    entry_c, exit_c = box_windows(conflicts, timing, schedule, cruise)
    cruise_in, cruise_out = entry_c > entry_p, exit_c < exit_p
    entry, exit_ = np.where(cruise_in, entry_c, entry_p), np.where(cruise_out, exit_c, exit_p)
    first_ok = exit_ <= entry[:, ::-1] + TOLERANCE  # column d: side d's robot clears first
    if not first_ok.any(axis=1).all():
        return None
    first = np.where(first_ok[:, 0], 0, 1)
    boxes = np.arange(conflicts.n_boxes)
    second = 1 - first
    tau = timing.tau[conflicts.robot]
    exit_k = np.where(cruise_out, cruise.exit_k, conflicts.k_hi)[boxes, first]
    exit_shift = np.where(cruise_out, cruise.exit_shift, tau)[boxes, first]
    entry_k = np.where(cruise_in, cruise.entry_k, conflicts.k_lo)[boxes, second]
    entry_shift = np.where(cruise_in, cruise.entry_shift, 0.0)[boxes, second]
    dep_offset = _departure_offsets(problem)
    source = dep_offset[conflicts.robot[boxes, first]] + exit_k - 1
    target = dep_offset[conflicts.robot[boxes, second]] + entry_k
    travel = np.concatenate(timing.travel)
    # arr(exit_k) + exit_shift <= dep(entry_k) + entry_shift, arr(k) = dep(k - 1) + travel
    weight = travel[source] + exit_shift - entry_shift
    return source.astype(np.int64), target.astype(np.int64), weight


def _departure_offsets(problem: Problem) -> np.ndarray:
    sizes = np.array([len(t) for t in problem.timing.travel], dtype=np.int64)
    return np.concatenate([[0], np.cumsum(sizes)])


def _least_schedule(
    problem: Problem,
    upper: list[np.ndarray],
    source: np.ndarray,
    target: np.ndarray,
    weight: np.ndarray,
) -> list[np.ndarray] | None:
    """The least departures meeting the travel chains and the rows, or None if the search
    would pass `upper` (a plan that meets them all, so it cannot unless rounding bites)."""
    timing = problem.timing
    dep_offset = _departure_offsets(problem)
    travel = np.concatenate(timing.travel)
    chained = np.ones(len(travel), dtype=np.bool_)  # departure k has a successor k + 1
    chained[dep_offset[1:] - 1] = False
    low = np.concatenate([timing.no_wait(r, 0.0) for r in range(timing.n)])
    order = np.argsort(source, kind="stable")
    first_edge = np.searchsorted(source[order], np.arange(len(travel) + 1)).astype(np.int64)
    ceiling = np.concatenate([np.asarray(u, dtype=float) for u in upper]) + 1e-6
    ok, dep = _label_correcting(
        np.argsort(ceiling, kind="stable"),  # rows mostly run forward in the plan's time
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
    return [dep[dep_offset[r] : dep_offset[r + 1]].copy() for r in range(timing.n)]


@njit(
    "Tuple((boolean, float64[::1]))(int64[::1], float64[::1], boolean[::1], int64[::1], "
    "int64[::1], float64[::1], float64[::1], float64[::1])",
    cache=True,
)
def _label_correcting(first, travel, chained, first_edge, target, weight, low, ceiling):
    """Longest paths from `low` over the chains (k -> k + 1, weight travel) and the rows, by a
    FIFO label-correcting search (the rows may close cycles of non-positive weight) that
    starts with every variable in the order `first`. False if a label passes `ceiling`."""
    n = len(low)
    dep = low.copy()
    queued = np.ones(n, dtype=np.bool_)
    queue = first.copy()
    head, size = 0, n
    while size > 0:
        v = queue[head]
        head = head + 1 if head + 1 < n else 0
        size -= 1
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
                    queue[(head + size) % n] = u
                    size += 1
    return True, dep
