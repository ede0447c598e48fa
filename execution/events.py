"""The simulator's compiled event loop (execution.simulate), on an executor's own state.

Events, in time order: an ideal robot arrives where it stops (its permission, its next hold,
its goal); a real robot reaches the next arc the executor watches on its path, and reports
there (`executor.report`), which lets others move on; a hold ends. A held robot's ideal robot
stops at the hold's arc and waits tau + the hold, so that the real robot is at rest there for
the whole hold; the executor is told (`executor.hold`) when its ideal robot stops. Under
`reorder` a robot that stops at a gate first has the robots it waits for report where they
are, then reports itself (the executor may switch their order then).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .executor import hold, report
from .motion import LENGTH, TAU, at, average, depart, position, real_reach, retarget

MOVING, WAITING, HELD, DONE = range(4)
ARRIVE, REACH, HOLD_END = range(3)


class Holds(NamedTuple):
    """Robot r's holds at [ptr[r], ptr[r + 1]), by arc; `start`: when each began (nan: not)."""

    ptr: np.ndarray
    arc: np.ndarray
    duration: np.ndarray
    start: np.ndarray


class Log(NamedTuple):
    """Wait records (rows: robot, gate, arc, from, until) and how many there are."""

    rows: np.ndarray
    count: np.ndarray


class Loop(NamedTuple):
    """The loop's own state: per robot [state, version of its pending events (older ones are
    stale), next hold, open wait record] and the arc it reports next; the event heap (times,
    rows [sequence, kind, robot, version]) ordered by (time, sequence); counters [heap size,
    sequence, events handled, reorder?]; the time now."""

    robot: np.ndarray
    watching: np.ndarray
    heap_t: np.ndarray
    heap: np.ndarray
    counters: np.ndarray
    now: np.ndarray


STATE, VERSION, NEXT_HOLD, OPEN_WAIT = range(4)
SIZE, SEQ, EVENTS, REORDER = range(4)


def new_loop(n: int, capacity: int, reorder: bool) -> Loop:
    robot = np.zeros((n, 4), np.int64)
    robot[:, STATE] = WAITING
    robot[:, OPEN_WAIT] = -1
    return Loop(
        robot,
        np.full(n, np.inf),
        np.zeros(capacity),
        np.zeros((capacity, 4), np.int64),
        np.array([0, 0, 0, int(reorder)], np.int64),
        np.zeros(1),
    )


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
        if kind != HOLD_END and v != version[r]:
            continue
        lp.now[0] = when
        lp.counters[EVENTS] += 1
        if kind == ARRIVE:
            _arrive(st, mo, lp, hl, log, r, when)
        elif kind == REACH:
            report(st, r, lp.watching[r], at(mo, r, when), when, reorder)
            _apply(
                st.changed,
                st.is_changed,
                st.n_changed,
                limit,
                st.first_open,
                _watches(st),
                mo,
                lp,
                hl,
                log,
                when,
            )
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


@njit(cache=True)
def _apply_all(st, mo, lp, hl, log, now):  # pragma: no cover - compiled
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
    if arc < math.inf:
        when = real_reach(mo, r, arc)
        if when < math.inf:
            _push(
                lp.heap_t,
                lp.heap,
                lp.counters,
                max(when, lp.now[0]),
                REACH,
                r,
                lp.robot[r, VERSION],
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
