"""Compiled kernels of the individual-robot planner (see safe_interval.py for the method).

PTS runs the single-robot search once per robot per ordering; in plain Python it cost about
3 microseconds per checkpoint step plus some thirty numpy calls per robot, i.e. seconds per
STSF run at a few hundred robots (numbers in the README). These functions are plain Python
loops that numba compiles (eagerly, at import, with an on-disk cache); with NUMBA_DISABLE_JIT=1
they run as ordinary Python.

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
def _windows_by_place(k_lo, k_hi, start, goal, lo, hi, active, marks):
    """Merged windows per place of the compressed chain, sorted by start: flat (lo, hi, ptr),
    place p owning [ptr[p], ptr[p+1]); segment j is place 2j+1, checkpoint j place 2j.

    A side [k_lo, k_hi] covers the segments between them, the checkpoints strictly inside, and
    checkpoint 0 / the last checkpoint if it holds the start / the goal. Sides are dealt into
    places in order of their window's start (a counting sort), then overlapping windows merge
    (one robot's occupancies of consecutive slices overlap).
    """
    size = 2 * len(marks) - 1
    last = size - 1
    sides = np.flatnonzero(active)
    sides = sides[np.argsort(lo[sides])]
    a = np.empty(len(sides), dtype=np.int64)
    b = np.empty(len(sides), dtype=np.int64)
    ptr = np.zeros(size + 1, dtype=np.int64)
    for i in range(len(sides)):
        s = sides[i]
        a[i] = 2 * np.searchsorted(marks, k_lo[s]) + 1
        b[i] = 2 * np.searchsorted(marks, k_hi[s])
        for p in range(a[i], b[i]):
            ptr[p + 1] += 1
        if start[s]:
            ptr[1] += 1
        if goal[s]:
            ptr[last + 1] += 1
    for p in range(size):
        ptr[p + 1] += ptr[p]
    fill = ptr[:-1].copy()
    w_lo = np.empty(ptr[size])
    w_hi = np.empty(ptr[size])
    for i in range(len(sides)):
        s = sides[i]
        for p in range(a[i], b[i]):
            w_lo[fill[p]], w_hi[fill[p]] = lo[s], hi[s]
            fill[p] += 1
        if start[s]:
            w_lo[fill[0]], w_hi[fill[0]] = lo[s], hi[s]
            fill[0] += 1
        if goal[s]:
            w_lo[fill[last]], w_hi[fill[last]] = lo[s], hi[s]
            fill[last] += 1
    # merge overlapping windows inside every place, compacting the arrays
    n = 0
    merged_ptr = np.zeros(size + 1, dtype=np.int64)
    for p in range(size):
        first = n
        for w in range(ptr[p], ptr[p + 1]):
            if n > first and w_lo[w] < w_hi[n - 1]:
                if w_hi[w] > w_hi[n - 1]:
                    w_hi[n - 1] = w_hi[w]
            else:
                w_lo[n], w_hi[n] = w_lo[w], w_hi[w]
                n += 1
        merged_ptr[p + 1] = n
    return w_lo[:n], w_hi[:n], merged_ptr


@njit(cache=True)
def _window_end(w_lo, w_hi, ptr, p, t):
    """Latest time a robot that reached place p (a checkpoint) at t may stay there: the next
    window's start. Reached states are never inside a window."""
    for w in range(ptr[p], ptr[p + 1]):
        if w_hi[w] > t:
            return w_lo[w] if w_lo[w] >= t else t
    return INF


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
def _search(seg_travel, w_lo, w_hi, ptr):
    """Earliest arrival over (checkpoint, free interval) states of the compressed chain.

    Returns (failed_at, dep, waited): failed_at = -1 on success, else the compressed segment the
    robot could not cross (its number of segments: nowhere to park for ever); dep[j] is the
    departure from checkpoint j and waited[j] whether the robot waited there.
    """
    n_seg = len(seg_travel)
    dep = np.zeros(n_seg)
    waited = np.zeros(n_seg, dtype=np.bool_)
    for w in range(ptr[0], ptr[1]):
        if w_lo[w] < 0.0 < w_hi[w]:  # a planned robot enters a box around the start too soon
            return 0, dep, waited
    cap = n_seg + len(w_lo) + 2  # a checkpoint holds at most (its windows + 1) states
    parent = np.empty(cap, dtype=np.int64)
    left_at = np.empty(cap)  # departure from the parent's checkpoint
    arrival = np.empty(cap)
    latest = np.empty(cap)  # latest departure from this state's checkpoint
    parent[0], left_at[0], arrival[0] = -1, 0.0, 0.0
    latest[0] = _window_end(w_lo, w_hi, ptr, 0, 0.0)
    cur_lo, cur_hi, count = 0, 1, 1
    for j in range(n_seg):
        length = seg_travel[j]
        w0, w1 = ptr[2 * j + 1], ptr[2 * j + 2]
        nxt = 2 * j + 2
        new_lo = count
        if ptr[nxt] == ptr[nxt + 1]:
            # The next checkpoint is never forbidden: only the earliest arrival there matters.
            # The earliest feasible departure grows with the arrival, so the first state that
            # can leave at all gives it.
            for st in range(cur_lo, cur_hi):
                d = arrival[st]
                for w in range(w0, w1):
                    if w_hi[w] <= d:
                        continue
                    if d + length <= w_lo[w]:
                        break
                    d = w_hi[w]
                if d <= latest[st] and d < INF:  # never "leave at infinity"
                    parent[count], left_at[count] = st, d
                    arrival[count], latest[count] = d + length, INF
                    count += 1
                    break
        else:
            for st in range(cur_lo, cur_hi):
                d = arrival[st]  # earliest departure into each free gap, up to latest[st]
                for w in range(w0, w1 + 1):
                    if w < w1:
                        if w_hi[w] <= d:
                            continue
                        fits = d + length <= w_lo[w]
                    else:
                        fits = True  # after the last window
                    if d > latest[st] or d == INF:
                        break
                    if fits:
                        at = d + length
                        end = _window_end(w_lo, w_hi, ptr, nxt, at)
                        k = new_lo  # one state per free interval of the next checkpoint
                        while k < count and latest[k] != end:
                            k += 1
                        if k == count:
                            parent[k], left_at[k], arrival[k], latest[k] = st, d, at, end
                            count += 1
                        elif at < arrival[k]:
                            parent[k], left_at[k], arrival[k] = st, d, at
                    if w < w1:
                        d = w_hi[w]
            _sort_by_arrival(new_lo, count, parent, left_at, arrival, latest)
        if count == new_lo:
            return j, dep, waited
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
    w_lo, w_hi, ptr = _windows_by_place(k_lo, k_hi, start, goal, lo, hi, active, marks)
    failed_at, dep_c, waited = _search(seg_travel, w_lo, w_hi, ptr)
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
