"""The robots' motion during a simulated execution: ideal robots, and where the real ones are.

The executed motion is the timing model's (DESIGN §6): an ideal robot that moves at vmax or
waits, and the real robot, its moving average over tau = vmax / amax (the shared realizer,
`planners.timing.realize`, writes its knots at the end). The ideal robot stops at once at an
arc it may not pass; the real one then brakes at amax and is at least v^2 / (2 amax) short of
the ideal one (a window average of a motion at speed <= vmax lags it by at least that), so it
never passes an arc the ideal robot does not pass, and comes to rest there tau later.

Each robot's d* is kept as breakpoints (t, d*) of a piecewise linear function (slopes vmax or
0), d* = 0 before t = 0 and constant after the last breakpoint. While the robot moves, the last
breakpoint is its tentative arrival at the arc it heads for: the breakpoints are always the
least motion the robot can still have (it stops there unless let further), so the time its
real robot reaches an arc under them (`real_reach`) is the latest it can be, and exact unless
the robot is let further before then. All robots' breakpoints are rows [t, d*, integral of d*
from 0] of one array (`Motion.points`), robot r's from offset[r], count[r] of them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ..planners.timing import realize

T, D, AREA = 0, 1, 2
VMAX, TAU, LENGTH = 0, 1, 2


class Motion(NamedTuple):
    points: np.ndarray  # (capacity, 3): t, d*, integral of d*
    offset: np.ndarray
    count: np.ndarray
    robot: np.ndarray  # (n, 3): vmax, tau, path length


def new_motion(vmax: np.ndarray, tau: np.ndarray, length: np.ndarray, room: np.ndarray) -> Motion:
    """Every robot at rest at 0 at t = 0, with space for room[r] breakpoints."""
    offset = np.concatenate([[0], np.cumsum(room)[:-1]]).astype(np.int64)
    robot = np.ascontiguousarray(np.column_stack([vmax, tau, length]), dtype=float)
    return Motion(np.zeros((int(np.sum(room)), 3)), offset, np.ones(len(room), np.int64), robot)


def knots_of(mo: Motion, r: int) -> np.ndarray:
    """Robot r's real trajectory: the realizer of the rests of d* (checkpoints where it waits,
    departures from them)."""
    lo, n = int(mo.offset[r]), int(mo.count[r])
    t, d = mo.points[lo : lo + n, T], mo.points[lo : lo + n, D]
    rest = (np.diff(d) == 0) & (np.diff(t) > 0)
    cps, deps = [0.0], [0.0]
    for k in np.flatnonzero(rest):
        if d[k] == cps[-1]:
            deps[-1] = float(t[k + 1])
        else:
            cps.append(float(d[k]))
            deps.append(float(t[k + 1]))
    vmax, tau, length = mo.robot[r]
    cps.append(float(length))
    return realize(np.array(cps), np.array(deps), float(vmax), float(tau))


@njit(cache=True)
def position(mo, r):  # pragma: no cover - compiled
    """Where the ideal robot is heading (moving) or is (waiting)."""
    return mo.points[mo.offset[r] + mo.count[r] - 1, D]


@njit(cache=True)
def _push(p, k, time, arc):  # pragma: no cover - compiled
    """Breakpoint k after breakpoint k - 1."""
    p[k, AREA] = p[k - 1, AREA] + (time - p[k - 1, T]) * (p[k - 1, D] + arc) / 2
    p[k, T] = time
    p[k, D] = arc


@njit(cache=True)
def depart(mo, r, time, target):  # pragma: no cover - compiled
    """Leave the arc it waits at, at `time`, for `target`; the tentative arrival time."""
    p, k = mo.points, mo.offset[r] + mo.count[r] - 1
    if time > p[k, T]:
        _push(p, k + 1, time, p[k, D])
        mo.count[r] += 1
        k += 1
    arrival = p[k, T] + (target - p[k, D]) / mo.robot[r, VMAX]
    _push(p, k + 1, arrival, target)
    mo.count[r] += 1
    return arrival


@njit(cache=True)
def retarget(mo, r, target):  # pragma: no cover - compiled
    """While moving: head for `target` instead (never behind the ideal robot)."""
    p, k = mo.points, mo.offset[r] + mo.count[r] - 1
    arrival = p[k - 1, T] + (target - p[k - 1, D]) / mo.robot[r, VMAX]
    _push(p, k, arrival, target)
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
    return _solve_piece(p, lo, hi, tau, points[a - 1], arc)


@njit(cache=True)
def _solve_piece(p, lo, hi, tau, u0, arc):  # pragma: no cover - compiled
    """The time in the piece from u0 on (the average quadratic there) it reaches `arc`."""
    r0 = _average(p, lo, hi, tau, u0)
    speed = (_at(p, lo, hi, u0) - _at(p, lo, hi, u0 - tau)) / tau
    accel = (_slope(p, lo, hi, u0) - _slope(p, lo, hi, u0 - tau)) / tau
    gap = max(arc - r0, 0.0)
    disc = math.sqrt(max(speed * speed + 2.0 * accel * gap, 0.0))
    denom = speed + disc
    return u0 + (2.0 * gap / denom if denom > 0 else 0.0)
