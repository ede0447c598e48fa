"""One robot's ideal motion during a simulated execution, and where its real robot is.

The executed motion is the timing model's (DESIGN §6): an ideal robot that moves at vmax or
waits, and the real robot, its moving average over tau = vmax / amax (the shared realizer,
`planners.timing.realize`, writes its knots at the end). The ideal robot stops at once at an
arc it may not pass; the real one then brakes at amax, at most v^2 / (2 amax) short of the ideal
one (the window average lags it by at least that much), so it never passes an arc the ideal
robot does not pass, and it comes to rest there tau after the ideal one.

The motion is kept as breakpoints (t, d*) of a piecewise linear d* (slopes vmax or 0), with
d* = 0 before t = 0 and constant after the last breakpoint. While the robot moves, the last
breakpoint is its tentative arrival at the arc it is heading for: so the breakpoints are always
the least motion the robot can still have (it stops there unless released further), and the
time its real robot reaches an arc under them (`real_reach`) is the latest it can be.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right

import numpy as np

from ..planners.timing import realize


class IdealMotion:
    """Breakpoints of d* (see the module docstring) and the robot's state."""

    def __init__(self, vmax: float, tau: float, length: float) -> None:
        self.vmax, self.tau, self.length = vmax, tau, length
        self.t = [0.0]
        self.d = [0.0]
        self.area = [0.0]  # integral of d* from 0 to each breakpoint
        self.moving = False

    @property
    def position(self) -> float:
        """Where the ideal robot is heading (moving) or is (waiting)."""
        return self.d[-1]

    def at(self, time: float) -> float:
        """d*(time) (the ideal position; the real robot is behind it)."""
        k = bisect_right(self.t, time) - 1
        if k < 0:
            return 0.0
        if k >= len(self.t) - 1:
            return self.d[-1]
        t0, t1, d0, d1 = self.t[k], self.t[k + 1], self.d[k], self.d[k + 1]
        return d0 + (d1 - d0) * (time - t0) / (t1 - t0)

    def _push(self, time: float, arc: float) -> None:
        t0, d0 = self.t[-1], self.d[-1]
        self.area.append(self.area[-1] + (time - t0) * (d0 + arc) / 2)
        self.t.append(time)
        self.d.append(arc)

    def _pop(self) -> None:
        self.t.pop()
        self.d.pop()
        self.area.pop()

    def depart(self, time: float, target: float) -> float:
        """Leave the arc it waits at, at `time`, for `target`; the tentative arrival time."""
        assert not self.moving and target > self.d[-1]
        if time > self.t[-1]:
            self._push(time, self.d[-1])
        self.moving = True
        return self._head_for(target)

    def retarget(self, target: float) -> float:
        """While moving: head for `target` instead (never behind the ideal robot: the caller
        checks); the new tentative arrival time."""
        assert self.moving
        self._pop()
        return self._head_for(target)

    def _head_for(self, target: float) -> float:
        arrival = self.t[-1] + (target - self.d[-1]) / self.vmax
        self._push(arrival, target)
        return arrival

    def arrive(self) -> None:
        """The tentative arrival happened: the robot now waits there."""
        self.moving = False

    def real_reach(self, arc: float) -> float:
        """The first time the real robot (the moving average of d* over tau) is at `arc` or
        beyond, under the breakpoints as they are (inf if d* stays short of it)."""
        if arc <= 0.0:
            return 0.0
        if arc > self.d[-1]:
            return math.inf
        k = bisect_left(self.d, arc)  # first breakpoint with d* >= arc
        t_star = self.t[k] if k == 0 or self.d[k] == arc else self._ideal_time(k, arc)
        tau = self.tau
        cuts = {t_star, t_star + tau}
        lo, hi = bisect_right(self.t, t_star - tau), bisect_left(self.t, t_star + tau)
        for x in self.t[lo : hi + 1]:
            for c in (x, x + tau):
                if t_star < c < t_star + tau:
                    cuts.add(c)
        points = sorted(cuts)
        before = points[0]
        for u in points[1:]:
            if self.average(u) >= arc:
                return self._solve_piece(before, arc)
            before = u
        return t_star + tau

    def _ideal_time(self, k: int, arc: float) -> float:
        t0, t1, d0, d1 = self.t[k - 1], self.t[k], self.d[k - 1], self.d[k]
        return t0 + (t1 - t0) * (arc - d0) / (d1 - d0)

    def integral(self, time: float) -> float:
        """Integral of d* from 0 to `time`."""
        if time <= 0.0:
            return 0.0
        k = bisect_right(self.t, time) - 1
        return self.area[k] + (time - self.t[k]) * (self.d[k] + self.at(time)) / 2

    def average(self, time: float) -> float:
        """The real robot's arc at `time` under the breakpoints as they are."""
        return (self.integral(time) - self.integral(time - self.tau)) / self.tau

    def _slope(self, time: float) -> float:
        """d*'s slope just after `time`."""
        if time < 0.0:
            return 0.0
        k = bisect_right(self.t, time) - 1
        if k >= len(self.t) - 1:
            return 0.0
        return (self.d[k + 1] - self.d[k]) / (self.t[k + 1] - self.t[k])

    def _solve_piece(self, u0: float, arc: float) -> float:
        """The time in the piece starting at u0 (r quadratic there) where r reaches `arc`."""
        tau = self.tau
        r0 = self.average(u0)
        speed = (self.at(u0) - self.at(u0 - tau)) / tau
        accel = (self._slope(u0) - self._slope(u0 - tau)) / tau
        gap = max(arc - r0, 0.0)
        disc = math.sqrt(max(speed * speed + 2.0 * accel * gap, 0.0))
        denom = speed + disc
        return u0 + (2.0 * gap / denom if denom > 0 else 0.0)

    def knots(self) -> np.ndarray:
        """The real trajectory's knots: the realizer of the rests of d* (checkpoints where it
        waits, departures from them)."""
        cps, deps = [0.0], [0.0]
        for k in range(len(self.t) - 1):
            if self.d[k + 1] == self.d[k] and self.t[k + 1] > self.t[k]:
                if self.d[k] == cps[-1]:
                    deps[-1] = self.t[k + 1]
                else:
                    cps.append(self.d[k])
                    deps.append(self.t[k + 1])
        cps.append(self.length)
        return realize(np.array(cps), np.array(deps), self.vmax, self.tau)
