"""Compiled kernels of the individual-robot planner (see safe_interval.py for the method).

PTS runs the single-robot search once per robot per ordering; in plain Python it cost about
3 microseconds per checkpoint step plus some thirty numpy calls per robot, i.e. seconds per
STSF run at a few hundred robots (numbers in docs/results.md). These functions are plain Python
loops that numba compiles (eagerly, at import, with an on-disk cache); with NUMBA_DISABLE_JIT=1
they run as ordinary Python.

The search sweeps along the robot's chain keeping only the windows of the sides under the
robot that still lie ahead of it in time: where everyone crosses one spot (the `crossing`
family) most windows are behind the robot by the time it gets there (89 % measured at 300
robots), and building every place's window list up front cost three times as much.

Times are ideal-motion times (DESIGN §6). A window (lo, hi) is open: the robot may not be
inside the box side during lo < t < hi.
"""

from __future__ import annotations

import numpy as np
from numba import njit

INF = np.inf


@njit(
    "Tuple((float64[::1], float64[::1]))(boolean[::1], int64[::1], int64[::1], boolean[::1], "
    "boolean[::1], float64[::1], float64[::1], float64[::1], float64)",
    cache=True,
)
def side_windows(
    active,
    partner_lo,
    partner_hi,
    partner_start,
    partner_goal,
    partner_tau,
    dep_flat,
    arr_flat,
    tau,
):
    """Forbidden window of every side of the robot: (E_j - tau, X_j) for an active partner j,
    where E_j is j's entry (0 if its side holds its start) and X_j its padded exit (inf if its
    side holds its goal); NaN for sides whose partner is not planned."""
    n = len(active)
    lo = np.full(n, np.nan)
    hi = np.full(n, np.nan)
    for s in range(n):
        if active[s]:
            entry = 0.0 if partner_start[s] else dep_flat[partner_lo[s]]
            lo[s] = entry - tau
            hi[s] = INF if partner_goal[s] else arr_flat[partner_hi[s]] + partner_tau[s]
    return lo, hi


@njit(cache=True)
def _sort_by_arrival(lo, hi, parent, left_at, arrival, latest):
    """Insertion sort of the states lo..hi-1 by arrival (a checkpoint holds a few)."""
    for i in range(lo + 1, hi):
        p, d, a, e = parent[i], left_at[i], arrival[i], latest[i]
        k = i - 1
        while k >= lo and arrival[k] > a:
            parent[k + 1] = parent[k]
            left_at[k + 1] = left_at[k]
            arrival[k + 1] = arrival[k]
            latest[k + 1] = latest[k]
            k -= 1
        parent[k + 1], left_at[k + 1], arrival[k + 1], latest[k + 1] = p, d, a, e


@njit(cache=True)
def _grown(values, size):
    out = np.empty(size, dtype=values.dtype)
    out[: len(values)] = values
    return out


@njit(cache=True)
def _checkpoint_window_end(act_lo, act_hi, act_b, act_goal, cnt, c, last, t):
    """Latest time a robot that reached compressed checkpoint c at t may stay there: the start
    of the next window of a side strictly containing c (or holding the goal, at the last one).
    Windows are sorted by start; reached states are never inside one."""
    for w in range(cnt):
        if (act_b[w] > c or (act_goal[w] and c == last)) and act_hi[w] > t:
            return act_lo[w] if act_lo[w] >= t else t
    return INF


@njit(cache=True)
def _sweep_search(seg_travel, side_a, side_b, side_lo, side_hi, side_start, side_goal):
    """Earliest arrival over (checkpoint, free interval) states, sweeping along the chain.

    Side s covers compressed segments side_a[s]..side_b[s]-1 and the checkpoints strictly
    inside, plus checkpoint 0 if it holds the start and the last one if it holds the goal. The
    windows of the sides covering the current segment are kept sorted by start; a window that
    ended before the earliest state's arrival can never matter again (the robot only moves on
    in time) and is dropped, so the work follows the windows still ahead of the robot.

    Returns (failed_at, dep, waited): failed_at = -1 on success, else the compressed segment the
    robot could not cross (n_seg: nowhere to park for ever); dep[j] is the departure from
    checkpoint j and waited[j] whether the robot waited there.
    """
    n_seg = len(seg_travel)
    last = n_seg
    n_sides = len(side_a)
    dep = np.zeros(n_seg)
    waited = np.zeros(n_seg, dtype=np.bool_)
    by_start = np.argsort(side_a, kind="mergesort")
    # Windows under the robot, copied out of the side arrays: reading them contiguously in the
    # gap loop is 12-15 % faster on `crossing` than going through side indices (measured).
    act_lo = np.empty(n_sides)
    act_hi = np.empty(n_sides)
    act_b = np.empty(n_sides, dtype=np.int64)
    act_goal = np.empty(n_sides, dtype=np.bool_)
    cnt = 0
    nxt_side = 0
    # checkpoint 0: only the start windows apply
    latest0 = INF
    for s in range(n_sides):
        if side_start[s]:
            if side_lo[s] < 0.0 < side_hi[s]:  # a planned robot enters too soon: no way out
                return 0, dep, waited
            if side_hi[s] > 0.0 and side_lo[s] < latest0:
                latest0 = side_lo[s] if side_lo[s] >= 0.0 else 0.0
    cap = 2 * n_seg + 2 * n_sides + 2  # grown below if a checkpoint holds more states
    parent = np.empty(cap, dtype=np.int64)
    left_at = np.empty(cap)
    arrival = np.empty(cap)
    latest = np.empty(cap)
    parent[0], left_at[0], arrival[0], latest[0] = -1, 0.0, 0.0, latest0
    cur_lo, cur_hi, count = 0, 1, 1
    for j in range(n_seg):
        earliest = arrival[cur_lo]  # states are sorted by arrival
        # drop windows of sides that ended at checkpoint j or that are behind the robot
        keep = 0
        for w in range(cnt):
            if act_b[w] > j and act_hi[w] > earliest:
                act_lo[keep], act_hi[keep] = act_lo[w], act_hi[w]
                act_b[keep], act_goal[keep] = act_b[w], act_goal[w]
                keep += 1
        cnt = keep
        # add the sides that start here (insertion by window start)
        while nxt_side < n_sides and side_a[by_start[nxt_side]] == j:
            s = by_start[nxt_side]
            nxt_side += 1
            if side_hi[s] <= earliest:
                continue
            k = cnt
            while k > 0 and act_lo[k - 1] > side_lo[s]:
                act_lo[k], act_hi[k] = act_lo[k - 1], act_hi[k - 1]
                act_b[k], act_goal[k] = act_b[k - 1], act_goal[k - 1]
                k -= 1
            act_lo[k], act_hi[k], act_b[k], act_goal[k] = (
                side_lo[s],
                side_hi[s],
                side_b[s],
                side_goal[s],
            )
            cnt += 1
        if count + cnt + 2 > cap:  # the next checkpoint gets at most one state per free gap
            cap = 2 * (count + cnt + 2)
            parent = _grown(parent, cap)
            left_at = _grown(left_at, cap)
            arrival = _grown(arrival, cap)
            latest = _grown(latest, cap)
        length = seg_travel[j]
        new_lo = count
        for st in range(cur_lo, cur_hi):
            d = arrival[st]  # earliest departure into each free gap, up to latest[st]
            for w in range(cnt + 1):
                if w < cnt:
                    if act_hi[w] <= d:
                        continue
                    fits = d + length <= act_lo[w]
                else:
                    fits = True  # after the last window
                if d > latest[st] or d == INF:
                    break
                if fits:
                    at = d + length
                    end = _checkpoint_window_end(
                        act_lo, act_hi, act_b, act_goal, cnt, j + 1, last, at
                    )
                    k = new_lo  # one state per free interval of the next checkpoint
                    while k < count and latest[k] != end:
                        k += 1
                    if k == count:
                        parent[k], left_at[k], arrival[k], latest[k] = st, d, at, end
                        count += 1
                    elif at < arrival[k]:
                        parent[k], left_at[k], arrival[k] = st, d, at
                    if end == INF:
                        break  # the next checkpoint is free from here on: later gaps are worse
                if w < cnt:
                    d = act_hi[w]
        if count == new_lo:
            return j, dep, waited
        _sort_by_arrival(new_lo, count, parent, left_at, arrival, latest)
        cur_lo, cur_hi = new_lo, count
    leaf = -1
    for st in range(cur_lo, cur_hi):
        if latest[st] == INF:  # parked for ever: the unbounded free interval
            leaf = st
    if leaf < 0:
        return n_seg, dep, waited
    node = leaf
    for j in range(n_seg, 0, -1):
        p = parent[node]
        dep[j - 1] = left_at[node]
        waited[j - 1] = left_at[node] > arrival[p]  # left later than it arrived
        node = p
    return -1, dep, waited


@njit(
    "Tuple((int64, float64[::1]))(int64[::1], int64[::1], boolean[::1], boolean[::1], "
    "float64[::1], float64[::1], boolean[::1], float64[::1])",
    cache=True,
)
def plan_chain(k_lo, k_hi, start, goal, lo, hi, active, travel):
    """Earliest-arrival departures of one robot from every checkpoint, given the windows of
    its sides (only active ones count).

    Only the ends of active sides matter, so the chain is compressed to them: between two such
    ends the robot is under one set of windows, and waiting inside is never better than waiting
    before. Returns (failed_at, dep): failed_at = -1 on success, else the (original) checkpoint
    near which the search died.
    """
    m = len(travel)
    n_active = 0
    for s in range(len(active)):
        n_active += active[s]
    ends = np.empty(2 * n_active + 2, dtype=np.int64)
    ends[0], ends[1] = 0, m
    n = 2
    for s in range(len(active)):
        if active[s]:
            ends[n], ends[n + 1] = k_lo[s], k_hi[s]
            n += 2
    marks = np.unique(ends)
    n_seg = len(marks) - 1
    seg_travel = np.zeros(n_seg)
    for j in range(n_seg):
        for k in range(marks[j], marks[j + 1]):
            seg_travel[j] += travel[k]
    sel = np.flatnonzero(active)
    failed_at, dep_c, waited = _sweep_search(
        seg_travel,
        np.searchsorted(marks, k_lo[sel]),
        np.searchsorted(marks, k_hi[sel]),
        lo[sel],
        hi[sel],
        start[sel],
        goal[sel],
    )
    dep = np.empty(m)
    if failed_at >= 0:
        return marks[min(failed_at, n_seg)], dep
    # Between waits the robot drives on: accumulate those departures with the same additions
    # the timing model uses (arr = dep + travel), so "no wait" is a wait of exactly 0.
    j = 0
    for k in range(m):
        if k == marks[j]:
            if k == 0 or waited[j]:
                dep[k] = dep_c[j]
            else:
                dep[k] = dep[k - 1] + travel[k - 1]
            j += 1
        else:
            dep[k] = dep[k - 1] + travel[k - 1]
    return -1, dep
