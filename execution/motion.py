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

from typing import NamedTuple

import numpy as np

from ..planners.timing import realize
from .kernels import D, T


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
