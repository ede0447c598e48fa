"""Policy `clock`: every robot keeps its planned timetable, a held one as well as it can.

A robot without a hold follows its planned trajectory as it is. A held robot follows it until
it must brake for the hold (the first moment d + v^2 / (2 amax) reaches the hold's arc), brakes
at amax to rest there, stays for the hold, then accelerates at amax until its speed meets the
speed its plan has at the same arc (in the phase plane (d, v) the plan's curve lies below the
curve of full acceleration from the hold once it has met it, since the plan's acceleration is
at most amax), and from there follows its plan later by the delay it has: it never leaves
before its planned time, and it makes the delay up in its planned waits. Others do not react:
that is what the policy is for, to show what an unmanaged delay does.
"""

from __future__ import annotations

import math

import numpy as np

from ..planners.trajectory import leave_times, reach_times

MERGE_TOL = 1e-12


def held_knots(knots: np.ndarray, amax: float, arc: float, duration: float):
    """(knots, start): the trajectory `knots` (rows [t, d, v]) with a hold of `duration` at `arc`,
    and the time the robot comes to rest there."""
    if arc >= knots[-1, 1]:  # at the goal: parked there anyway
        return knots, float(reach_times(knots, np.array([arc]))[0])
    before, start = _braked(knots, amax, arc)
    resume = start + duration
    tail = _resumed(knots, amax, arc, resume)
    out = np.array(before + tail)
    keep = np.r_[True, np.diff(out[:, 0]) > 1e-12]
    return out[keep], start


def _braked(knots: np.ndarray, amax: float, arc: float) -> tuple[list[list[float]], float]:
    """The knots up to the rest at `arc` (braking at amax from the last moment it can) and
    the time of that rest."""
    if arc <= 0.0:
        return [[0.0, 0.0, 0.0]], 0.0
    t, d, v = knots[:, 0], knots[:, 1], knots[:, 2]
    b = d + v * v / (2.0 * amax)  # where it would stop, braking now; non-decreasing
    k = int(np.searchsorted(b, arc, side="left")) - 1  # last knot that could still stop short
    k = max(min(k, len(t) - 2), 0)
    span = t[k + 1] - t[k]
    a = (v[k + 1] - v[k]) / span if span > 0 else 0.0
    factor = 1.0 + a / amax
    x = max(arc - b[k], 0.0) / factor if factor > 1e-12 else 0.0
    dt = _cover(x, v[k], a) if factor > 1e-12 else span
    dt = min(max(dt, 0.0), span)
    tb, vb = t[k] + dt, v[k] + a * dt
    db = d[k] + v[k] * dt + 0.5 * a * dt * dt
    vb = max(vb, 0.0)
    prefix = knots[: k + 1].tolist()
    if tb > prefix[-1][0]:
        prefix.append([tb, db, vb])
    if vb <= 0.0:
        return prefix, tb
    start = tb + vb / amax
    prefix.append([start, arc, 0.0])
    return prefix, start


def _cover(x: float, v: float, a: float) -> float:
    """Smallest dt >= 0 with v dt + a dt^2 / 2 = x."""
    disc = math.sqrt(max(v * v + 2.0 * a * x, 0.0))
    denom = v + disc
    return 2.0 * x / denom if denom > 0 else math.inf


def _resumed(knots: np.ndarray, amax: float, arc: float, resume: float) -> list[list[float]]:
    """From rest at `arc` at `resume`: full acceleration until the plan's phase curve, then the
    plan later by the delay, the delay shrinking in the plan's waits."""
    t, d, v = knots[:, 0], knots[:, 1], knots[:, 2]
    # the plan's points from where it passes `arc` on
    t_arc = float(reach_times(knots, np.array([arc]))[0])
    k = int(np.searchsorted(t, t_arc, side="right"))
    v_arc = float(np.interp(t_arc, t, v))
    pts_d = np.r_[arc, d[k:]]
    pts_v = np.r_[v_arc, v[k:]]
    gap = 2.0 * amax * (pts_d - arc) - pts_v * pts_v  # >= 0: full acceleration has met the plan
    m = int(np.argmax(gap >= -MERGE_TOL))
    if m == 0:
        d_m = arc
    else:
        g0, g1 = gap[m - 1], gap[m]
        d_m = pts_d[m - 1] + (pts_d[m] - pts_d[m - 1]) * (-g0) / (g1 - g0)
    v_m = math.sqrt(max(2.0 * amax * (d_m - arc), 0.0))
    t_plan = float(leave_times(knots, np.array([d_m]))[0])
    if not math.isfinite(t_plan):  # merges at the goal: the plan arrives there
        t_plan = float(t[-1])
    # accelerate at once, or later if that would meet the plan before its time
    depart = max(resume, t_plan - v_m / amax)
    delay = depart + v_m / amax - t_plan
    start = [[resume, arc, 0.0], [depart, arc, 0.0]]
    if v_m > 0.0:
        start.append([depart + v_m / amax, d_m, v_m])
    return start + _shifted(knots, t_plan, delay)


def _shifted(knots: np.ndarray, after: float, delay: float) -> list[list[float]]:
    """The plan's knots after time `after`, later by `delay`, which shrinks by every wait of
    the plan (a robot at rest in its plan leaves at its planned time or at once if later)."""
    out: list[list[float]] = []
    rows = knots[knots[:, 0] > after + MERGE_TOL]
    prev = None
    for t, d, v in rows.tolist():
        if prev is not None and v == 0.0 and prev[2] == 0.0 and d == prev[1]:
            waited = t - prev[0]
            delay = max(delay - waited, 0.0)
        out.append([t + delay, d, v])
        prev = (t, d, v)
    return out
