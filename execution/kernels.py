"""The compiled core of the executor and of the simulator (numba), in one module.

The executor's gates (`report`, `hold`, the `reorder` switch), the robots' motion (ideal robots
and where the real ones are, `real_reach`) and the event loop (`run`) are documented in
execution/executor.py, execution/motion.py and execution/events.py, whose state tuples these
functions take. They live in one file because numba's on-disk cache keys a kernel on the file
that defines it: a kernel compiled into one in another file keeps its old copy there after an
edit. Small kernels take the arrays they use, not a state tuple: a call that passes a tuple of
40 arrays costs 40 reference counts (measured: 250 ns a call, against 2 ns for the work).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# motion rows and robot columns (execution.motion)
T, D, AREA = 0, 1, 2
VMAX, TAU, LENGTH = 0, 1, 2
# loop states, events, robot columns and counters (execution.events)
MOVING, WAITING, HELD, DONE = range(4)
ARRIVE, REACH, HOLD_END = range(3)
STATE, VERSION, NEXT_HOLD, OPEN_WAIT, WATCH = range(5)
SIZE, SEQ, EVENTS, REORDER = range(4)
SWITCH_AHEAD, SWITCH_PASS = 1.5, 0.5


# ----------------------------------------------------------------------------- gates


@njit(cache=True)
def _mark(q, changed, is_changed, n_changed):  # pragma: no cover - compiled
    if not is_changed[q]:
        is_changed[q] = True
        changed[n_changed[0]] = q
        n_changed[0] += 1


@njit(cache=True)
def _advance(
    q, first_open, gate_ptr, gate_open, gate_arc, length, limit, changed, is_changed, n_changed
):  # pragma: no cover - compiled
    """Robot q's first open gate and limit, from its current first open gate on."""
    k, end = first_open[q], gate_ptr[q + 1]
    while k < end and gate_open[k] == 0:
        k += 1
    first_open[q] = k
    new_limit = gate_arc[k] if k < end else length[q]
    if new_limit != limit[q]:
        limit[q] = new_limit
        _mark(q, changed, is_changed, n_changed)


@njit(cache=True, inline="always")
def _advance_robot(st, q):  # pragma: no cover - compiled
    """`_advance` on the executor's state (inlined where called: no tuple passes a call)."""
    _advance(
        q,
        st.first_open,
        st.gate_ptr,
        st.gate_open,
        st.gate_arc,
        st.length,
        st.limit,
        st.changed,
        st.is_changed,
        st.n_changed,
    )


@njit(cache=True)
def _advance_all(st):  # pragma: no cover - compiled
    for q in range(len(st.limit)):
        _advance_robot(st, q)


@njit(cache=True)
def _close(st, e):  # pragma: no cover - compiled
    """Dependency e holds its gate no more (met, or retired by a switch)."""
    q, k = st.dst[e], st.dep_gate[e]
    st.gate_open[k] -= 1
    if st.gate_open[k] == 0 and k == st.first_open[q]:
        _advance_robot(st, q)


@njit(cache=True)
def report(st, r, arc, committed, now, reorder):  # pragma: no cover - compiled
    """Robot r is at `arc` at `now` (it could not stop before `committed`): release what waits
    for it; under `reorder`, if it is stopped at its gate, try to switch what holds it."""
    st.clock[0] = max(st.clock[0], now)
    st.progress[r] = max(st.progress[r], arc)
    st.committed[r] = max(st.committed[r], committed)
    st.reported[r] = now
    watch, h, alive, met, met_time = st.watch, st.h, st.alive, st.met, st.met_time
    dst, dep_gate, gate_open, first_open = st.dst, st.dep_gate, st.gate_open, st.first_open
    k, end = st.watch_pos[r], st.watch_ptr[r + 1]
    while k < end and h[watch[k]] <= arc:
        e = watch[k]
        k += 1
        if alive[e] and not met[e]:
            met[e] = True
            met_time[e] = now
            q, gate = dst[e], dep_gate[e]
            gate_open[gate] -= 1
            if gate_open[gate] == 0 and gate == first_open[q]:
                _advance_robot(st, q)
    st.watch_pos[r] = k
    if reorder and st.committed[r] >= st.limit[r] and st.limit[r] < st.length[r]:
        try_switch(st, r)


@njit(cache=True)
def hold(st, r, arc, now, until, reorder):  # pragma: no cover - compiled
    """Robot r stops at `arc` and is held there until `until`; under `reorder` the robots
    stopped at a gate it holds may go first."""
    st.clock[0] = max(st.clock[0], now)
    st.committed[r] = max(st.committed[r], arc)
    st.reported[r] = now
    st.hold_until[r] = until
    if not reorder:
        return
    for q in range(len(st.limit)):
        if q == r or st.committed[q] < st.limit[q] or st.limit[q] >= st.length[q]:
            continue
        k = st.first_open[q]
        for x in range(st.gate_dep_ptr[k], st.gate_dep_ptr[k + 1]):
            e = st.gate_dep[x]
            if st.src[e] == r and st.alive[e] and not st.met[e]:
                try_switch(st, q)
                break


@njit(cache=True)
def try_switch(st, j):  # pragma: no cover - compiled
    """Switch, all or none, the groups that hold robot j at its gate and every group with a
    closed gate on j's way through them, where `reorder` allows each (`_switchable`): then
    nothing else holds j up to the last arc of them on its path."""
    k0, end = st.first_open[j], st.gate_ptr[j + 1]
    if k0 >= end:
        return
    st.counts[1] += 1
    stamp = st.counts[1]
    reach = -math.inf
    k = k0
    while k < end and (k == k0 or st.gate_arc[k] < reach):
        for x in range(st.gate_dep_ptr[k], st.gate_dep_ptr[k + 1]):
            e = st.gate_dep[x]
            if not st.alive[e] or st.met[e]:
                continue
            gamma = st.group[e]
            if gamma < 0:
                return
            if st.group_mark[gamma] != stamp:
                if not _switchable(st, gamma, j):
                    return
                st.group_mark[gamma] = stamp
                side = 0 if st.group_robot[gamma, 0] == j else 1
                reach = max(reach, st.group_last[gamma, side])
        k += 1
    k = k0
    while k < end and (k == k0 or st.gate_arc[k] < reach):
        for x in range(st.gate_dep_ptr[k], st.gate_dep_ptr[k + 1]):
            gamma = st.group[st.gate_dep[x]]
            if gamma >= 0 and st.group_mark[gamma] == stamp and not st.group_switched[gamma]:
                _switch(st, gamma, j)
        k += 1


@njit(cache=True)
def _furthest_stop(st, i):  # pragma: no cover - compiled
    if st.clock[0] < st.hold_until[i]:
        return st.committed[i]
    moved = st.vmax[i] * (st.clock[0] - st.reported[i])
    return min(st.committed[i] + moved, max(st.limit[i], st.committed[i]))


@njit(cache=True)
def _time_to_reach(st, j, arc):  # pragma: no cover - compiled
    """At most how long robot j, stopped at its gate and let go now, takes to reach `arc`:
    from rest the rest-to-rest profile; still braking towards the gate, vmax plus tau."""
    x = max(arc - st.committed[j], 0.0)
    v, tau = st.vmax[j], st.tau[j]
    if st.progress[j] < st.committed[j]:
        return x / v + tau
    if x < v * tau / 2:
        return math.sqrt(2.0 * tau * x / v)
    return x / v + tau / 2


@njit(cache=True)
def _switchable(st, gamma, j):  # pragma: no cover - compiled
    if st.group_switched[gamma]:
        return False
    side = 0 if st.group_robot[gamma, 0] == j else 1
    i = st.group_robot[gamma, 1 - side]
    if not st.group_may_lead[gamma, side]:
        return False
    first_i, last_j = st.group_first[gamma, 1 - side], st.group_last[gamma, side]
    stop_i = _furthest_stop(st, i)
    if stop_i > first_i:
        return False
    reach_i = max(st.clock[0], st.hold_until[i]) + (first_i - stop_i) / st.vmax[i]
    pass_i = (st.group_last[gamma, 1 - side] - first_i) / st.vmax[i]
    ahead = reach_i - st.clock[0]
    return _time_to_reach(st, j, last_j) <= SWITCH_AHEAD * ahead + SWITCH_PASS * pass_i


@njit(cache=True)
def _switch(st, gamma, j):  # pragma: no cover - compiled
    st.group_switched[gamma] = True
    st.counts[0] += 1
    for x in range(st.group_dep_ptr[gamma], st.group_dep_ptr[gamma + 1]):
        e = st.group_dep[x]
        if st.dst[e] == j and st.alive[e]:  # the order that held j retires
            st.alive[e] = False
            if not st.met[e]:
                _close(st, e)
    for x in range(st.group_dep_ptr[gamma], st.group_dep_ptr[gamma + 1]):
        e = st.group_dep[x]
        if st.src[e] == j and not st.alive[e]:  # j first: the other robot waits
            st.alive[e] = True
            q, k = st.dst[e], st.dep_gate[e]
            st.gate_open[k] += 1
            if k < st.first_open[q]:
                st.first_open[q] = k
                st.limit[q] = st.gate_arc[k]
                _mark(q, st.changed, st.is_changed, st.n_changed)


# ----------------------------------------------------------------------------- motion


@njit(cache=True)
def position(mo, r):  # pragma: no cover - compiled
    """Where the ideal robot is heading (moving) or is (waiting)."""
    return mo.points[mo.offset[r] + mo.count[r] - 1, D]


@njit(cache=True)
def _put_point(p, k, time, arc):  # pragma: no cover - compiled
    """Breakpoint k after breakpoint k - 1."""
    p[k, AREA] = p[k - 1, AREA] + (time - p[k - 1, T]) * (p[k - 1, D] + arc) / 2
    p[k, T] = time
    p[k, D] = arc


@njit(cache=True)
def depart(mo, r, time, target):  # pragma: no cover - compiled
    """Leave the arc it waits at, at `time`, for `target`; the tentative arrival time."""
    p, k = mo.points, mo.offset[r] + mo.count[r] - 1
    if time > p[k, T]:
        _put_point(p, k + 1, time, p[k, D])
        mo.count[r] += 1
        k += 1
    arrival = p[k, T] + (target - p[k, D]) / mo.robot[r, VMAX]
    _put_point(p, k + 1, arrival, target)
    mo.count[r] += 1
    return arrival


@njit(cache=True)
def retarget(mo, r, target):  # pragma: no cover - compiled
    """While moving: head for `target` instead (never behind the ideal robot)."""
    p, k = mo.points, mo.offset[r] + mo.count[r] - 1
    arrival = p[k - 1, T] + (target - p[k - 1, D]) / mo.robot[r, VMAX]
    _put_point(p, k, arrival, target)
    return arrival


@njit(cache=True)
def _last_at_or_before(p, lo, hi, time):  # pragma: no cover - compiled
    """Index of the last breakpoint in [lo, hi) with t <= time (lo - 1 if none)."""
    a, b = lo, hi
    while a < b:
        mid = (a + b) // 2
        if p[mid, T] <= time:
            a = mid + 1
        else:
            b = mid
    return a - 1


@njit(cache=True)
def _at(p, lo, hi, time):  # pragma: no cover - compiled
    k = _last_at_or_before(p, lo, hi, time)
    if k < lo:
        return 0.0
    if k >= hi - 1:
        return p[hi - 1, D]
    return p[k, D] + (p[k + 1, D] - p[k, D]) * (time - p[k, T]) / (p[k + 1, T] - p[k, T])


@njit(cache=True)
def _integral(p, lo, hi, time):  # pragma: no cover - compiled
    if time <= 0.0:
        return 0.0
    k = _last_at_or_before(p, lo, hi, time)
    return p[k, AREA] + (time - p[k, T]) * (p[k, D] + _at(p, lo, hi, time)) / 2


@njit(cache=True)
def _average(p, lo, hi, tau, time):  # pragma: no cover - compiled
    return (_integral(p, lo, hi, time) - _integral(p, lo, hi, time - tau)) / tau


@njit(cache=True)
def _slope(p, lo, hi, time):  # pragma: no cover - compiled
    """d*'s slope just after `time`."""
    if time < 0.0:
        return 0.0
    k = _last_at_or_before(p, lo, hi, time)
    if k >= hi - 1:
        return 0.0
    return (p[k + 1, D] - p[k, D]) / (p[k + 1, T] - p[k, T])


@njit(cache=True)
def at(mo, r, time):  # pragma: no cover - compiled
    """d*(time): the ideal position (the real robot is behind it)."""
    lo = mo.offset[r]
    return _at(mo.points, lo, lo + mo.count[r], time)


@njit(cache=True)
def average(mo, r, time):  # pragma: no cover - compiled
    """The real robot's arc at `time` under the breakpoints as they are."""
    lo = mo.offset[r]
    return _average(mo.points, lo, lo + mo.count[r], mo.robot[r, TAU], time)


@njit(cache=True)
def real_reach(mo, r, arc):  # pragma: no cover - compiled
    """The first time the real robot is at `arc` or beyond under the breakpoints as they are
    (inf if d* stays short of it). It lies within tau after d* gets there (the window average
    is at least d* tau earlier); between the breakpoints of d* and those shifted by tau the
    average is quadratic, so the piece where it crosses `arc` is found and solved."""
    if arc <= 0.0:
        return 0.0
    p, lo = mo.points, mo.offset[r]
    hi = lo + mo.count[r]
    if arc > p[hi - 1, D]:
        return math.inf
    k, b = lo, hi - 1  # first breakpoint with d* >= arc (d* is non-decreasing)
    while k < b:
        mid = (k + b) // 2
        if p[mid, D] < arc:
            k = mid + 1
        else:
            b = mid
    if p[k, D] == arc or k == lo:
        t_star = p[k, T]
    else:
        t_star = p[k - 1, T] + (p[k, T] - p[k - 1, T]) * (arc - p[k - 1, D]) / (
            p[k, D] - p[k - 1, D]
        )
    tau = mo.robot[r, TAU]
    first = max(_last_at_or_before(p, lo, hi, t_star - tau), lo)
    cuts = np.empty(2 * (hi - first) + 2)
    n = 0
    cuts[n] = t_star
    n += 1
    for x in range(first, hi):
        for c in (p[x, T], p[x, T] + tau):
            if t_star < c < t_star + tau:
                cuts[n] = c
                n += 1
    cuts[n] = t_star + tau
    n += 1
    points = np.sort(cuts[:n])
    a, b = 1, n - 1  # the first cut at which the (non-decreasing) average reaches arc
    while a < b:
        mid = (a + b) // 2
        if _average(p, lo, hi, tau, points[mid]) >= arc:
            b = mid
        else:
            a = mid + 1
    return _solve_piece(p, lo, hi, tau, points[a - 1], points[a], arc)


@njit(cache=True)
def _solve_piece(p, lo, hi, tau, u0, u1, arc):  # pragma: no cover - compiled
    """The time in the piece [u0, u1] (the average quadratic there) it reaches `arc`. The
    slopes are read at the piece's middle: at u0 - tau rounding may fall just before a
    breakpoint that exactly starts the piece, into the segment before it."""
    r0 = _average(p, lo, hi, tau, u0)
    speed = (_at(p, lo, hi, u0) - _at(p, lo, hi, u0 - tau)) / tau
    mid = (u0 + u1) / 2
    accel = (_slope(p, lo, hi, mid) - _slope(p, lo, hi, mid - tau)) / tau
    gap = max(arc - r0, 0.0)
    disc = math.sqrt(max(speed * speed + 2.0 * accel * gap, 0.0))
    denom = speed + disc
    return u0 + (2.0 * gap / denom if denom > 0 else 0.0)


# ----------------------------------------------------------------------------- event loop


@njit(cache=True)
def run(st, mo, lp, hl, log):  # pragma: no cover - compiled
    """Execute until every robot has arrived; whether all did."""
    n = len(st.limit)
    limit, state, version = st.limit, lp.robot[:, STATE], lp.robot[:, VERSION]
    reorder = lp.counters[REORDER] == 1
    for r in range(n):
        if hl.ptr[r + 1] > hl.ptr[r] and hl.arc[hl.ptr[r]] <= 0.0:
            _start_hold(st, mo, lp, hl, log, r, 0.0, 0.0)
        else:
            _go(limit, st.first_open, _watches(st), mo, lp, hl, log, r, 0.0)
    while lp.counters[SIZE] > 0:
        when, kind, r, v = _pop(lp.heap_t, lp.heap, lp.counters)
        if (kind == ARRIVE and v != version[r]) or (kind == REACH and v != lp.robot[r, WATCH]):
            continue
        lp.now[0] = when
        lp.counters[EVENTS] += 1
        if kind == ARRIVE:
            _arrive(st, mo, lp, hl, log, r, when)
        elif kind == REACH:
            report(st, r, lp.watching[r], at(mo, r, when), when, reorder)
            _apply_all(st, mo, lp, hl, log, when)
            _watch(_watches(st), mo, lp, r)
        else:
            lp.robot[r, NEXT_HOLD] += 1
            state[r] = WAITING
            _go(limit, st.first_open, _watches(st), mo, lp, hl, log, r, when)
            if state[r] == WAITING and reorder:
                _report_waiting(st, mo, lp, hl, log, r, when)
    return np.all(state == DONE)


@njit(cache=True)
def _target(limit, mo, lp, hl, r):  # pragma: no cover - compiled
    """Where robot r's ideal robot stops: its permission, its next hold, its goal."""
    stop = min(limit[r], mo.robot[r, LENGTH])
    k = hl.ptr[r] + lp.robot[r, NEXT_HOLD]
    if k < hl.ptr[r + 1]:
        stop = min(stop, hl.arc[k])
    return stop


@njit(cache=True)
def _watches(st):  # pragma: no cover - compiled
    """What `_watch` reads of the executor's state."""
    return st.watch_pos, st.watch_ptr, st.watch, st.alive, st.met, st.h


@njit(cache=True)
def _go(limit, first_open, watches, mo, lp, hl, log, r, now):  # pragma: no cover - compiled
    """Robot r moves on if its stop moved: depart, or head for the new stop."""
    stop = _target(limit, mo, lp, hl, r)
    state = lp.robot[r, STATE]
    if state == MOVING:
        if stop == position(mo, r):
            return
        arrival = retarget(mo, r, stop)
    elif state == WAITING:
        if stop <= position(mo, r):
            _begin_wait(first_open, mo, lp, log, r, now)
            return
        _end_wait(lp, log, r, now)
        arrival = depart(mo, r, now, stop)
        lp.robot[r, STATE] = MOVING
    else:
        return
    lp.robot[r, VERSION] += 1
    _push(lp.heap_t, lp.heap, lp.counters, arrival, ARRIVE, r, lp.robot[r, VERSION])
    _watch(watches, mo, lp, r)


@njit(cache=True)
def _apply(
    changed, is_changed, n_changed, limit, first_open, watches, mo, lp, hl, log, now
):  # pragma: no cover - compiled
    """Robots whose permission changed move on."""
    count = n_changed[0]
    robots = changed[:count].copy()
    for x in range(count):
        is_changed[robots[x]] = False
    n_changed[0] = 0
    for x in range(count):
        q = robots[x]
        if lp.robot[q, STATE] == MOVING or lp.robot[q, STATE] == WAITING:
            _go(limit, first_open, watches, mo, lp, hl, log, q, now)


@njit(cache=True, inline="always")
def _apply_all(st, mo, lp, hl, log, now):  # pragma: no cover - compiled
    """`_apply` on the executor's state (inlined where called: no tuple passes a call)."""
    _apply(
        st.changed,
        st.is_changed,
        st.n_changed,
        st.limit,
        st.first_open,
        _watches(st),
        mo,
        lp,
        hl,
        log,
        now,
    )


@njit(cache=True)
def _watch(watches, mo, lp, r):  # pragma: no cover - compiled
    """Schedule robot r's report at the next arc the executor watches on its path."""
    watch_pos, watch_ptr, watch, alive, met, h = watches
    arc = math.inf
    for k in range(watch_pos[r], watch_ptr[r + 1]):
        e = watch[k]
        if alive[e] and not met[e]:
            arc = h[e]
            break
    lp.watching[r] = arc
    lp.robot[r, WATCH] += 1  # a report event pushed before (if any) is stale now
    if arc < math.inf:
        when = real_reach(mo, r, arc)
        if when < math.inf:
            _push(
                lp.heap_t, lp.heap, lp.counters, max(when, lp.now[0]), REACH, r, lp.robot[r, WATCH]
            )


@njit(cache=True)
def _arrive(st, mo, lp, hl, log, r, now):  # pragma: no cover - compiled
    lp.robot[r, STATE] = WAITING
    here = position(mo, r)
    if here >= mo.robot[r, LENGTH]:
        lp.robot[r, STATE] = DONE
        return
    k = hl.ptr[r] + lp.robot[r, NEXT_HOLD]
    if k < hl.ptr[r + 1] and hl.arc[k] == here:
        _start_hold(st, mo, lp, hl, log, r, now, now + mo.robot[r, TAU])
        return
    _begin_wait(st.first_open, mo, lp, log, r, now)
    if lp.counters[REORDER] == 1:
        _report_waiting(st, mo, lp, hl, log, r, now)


@njit(cache=True)
def _start_hold(st, mo, lp, hl, log, r, now, rest):  # pragma: no cover - compiled
    """Robot r's ideal robot stops at its hold's arc at `now`; the real one is at rest there
    from `rest` for the hold's duration."""
    k = hl.ptr[r] + lp.robot[r, NEXT_HOLD]
    lp.robot[r, STATE] = HELD
    hl.start[k] = rest
    until = rest + hl.duration[k]
    _push(lp.heap_t, lp.heap, lp.counters, until, HOLD_END, r, -1)
    hold(st, r, hl.arc[k], now, until, lp.counters[REORDER] == 1)
    _apply_all(st, mo, lp, hl, log, now)


@njit(cache=True)
def _report_waiting(st, mo, lp, hl, log, r, now):  # pragma: no cover - compiled
    """The robots robot r waits for report where they are, then r reports its wait."""
    k = st.first_open[r]
    if k < st.gate_ptr[r + 1]:
        for x in range(st.gate_dep_ptr[k], st.gate_dep_ptr[k + 1]):
            e = st.gate_dep[x]
            if st.alive[e] and not st.met[e]:
                q = st.src[e]
                report(st, q, average(mo, q, now), at(mo, q, now), now, True)
    report(st, r, average(mo, r, now), position(mo, r), now, True)
    _apply_all(st, mo, lp, hl, log, now)


@njit(cache=True)
def _begin_wait(first_open, mo, lp, log, r, now):  # pragma: no cover - compiled
    if lp.robot[r, OPEN_WAIT] >= 0:
        return
    x = log.count[0]
    log.rows[x, 0] = r
    log.rows[x, 1] = first_open[r]
    log.rows[x, 2] = position(mo, r)
    log.rows[x, 3] = now
    log.rows[x, 4] = math.nan
    lp.robot[r, OPEN_WAIT] = x
    log.count[0] += 1


@njit(cache=True)
def _end_wait(lp, log, r, now):  # pragma: no cover - compiled
    x = lp.robot[r, OPEN_WAIT]
    if x >= 0:
        log.rows[x, 4] = now
        lp.robot[r, OPEN_WAIT] = -1


@njit(cache=True)
def _push(heap_t, heap, counters, when, kind, r, version):  # pragma: no cover - compiled
    k = counters[SIZE]
    counters[SEQ] += 1
    seq = counters[SEQ]
    while k > 0:
        parent = (k - 1) // 2
        if heap_t[parent] < when or (heap_t[parent] == when and heap[parent, 0] < seq):
            break
        heap_t[k] = heap_t[parent]
        heap[k] = heap[parent]
        k = parent
    heap_t[k] = when
    heap[k, 0], heap[k, 1], heap[k, 2], heap[k, 3] = seq, kind, r, version
    counters[SIZE] += 1


@njit(cache=True)
def _pop(heap_t, heap, counters):  # pragma: no cover - compiled
    when, kind, robot, version = heap_t[0], heap[0, 1], heap[0, 2], heap[0, 3]
    counters[SIZE] -= 1
    last = counters[SIZE]
    t, seq = heap_t[last], heap[last, 0]
    k = 0
    while True:
        child = 2 * k + 1
        if child >= last:
            break
        other = child + 1
        if other < last and (
            heap_t[other] < heap_t[child]
            or (heap_t[other] == heap_t[child] and heap[other, 0] < heap[child, 0])
        ):
            child = other
        if t < heap_t[child] or (t == heap_t[child] and seq < heap[child, 0]):
            break
        heap_t[k] = heap_t[child]
        heap[k] = heap[child]
        k = child
    if last > 0:
        heap_t[k] = heap_t[last]
        heap[k] = heap[last]
    return when, kind, robot, version
