"""The shared timing model (DESIGN §6): ideal schedules, occupancy windows, the realizer.

Ideal motion. Each path is cut at checkpoints (every box end, 0 and D). Between checkpoints the
ideal robot moves at exactly V; it waits only *at* checkpoints. A schedule is the departure time
`dep[k]` from every checkpoint k < m; arrivals follow: arr[0] = 0, arr[k+1] = dep[k] + L_k / V.

Realization. With tau = V / A the real trajectory is the moving average of the ideal one over the
last tau seconds, d(t) = (1/tau) * integral_{t-tau}^{t} d*(s) ds. It respects 0 <= v <= V and
|a| <= A, starts and ends at rest, and d(t) lies between d*(t - tau) and d*(t): the real robot at
time t is somewhere the ideal robot was during [t - tau, t].

Occupancy and correctness. On a box side (a, b) the ideal robot is strictly inside during
(dep(a), arr(b)) -- from 0 if the side holds the start, forever if it holds the goal -- so the real
robot can be inside only during (dep(a), arr(b) + tau). If for every box the padded windows of the
two robots do not overlap,

    arr_i(b_i) + tau_i <= dep_j(a_j)   or   arr_j(b_j) + tau_j <= dep_i(a_i),

then no two real robots are ever inside the same box together; since every obstacle point lies in
the interior of some box (open cover), the realized trajectories never collide.

Legs (DESIGN §15). A robot that flies its path leg by leg (`Robot.leg_vmax`, an airspace drone
on a path of several legs) moves at each leg's own speed, and its ideal robot dwells tau =
vmax / A at every vertex (a checkpoint: `Robot.stops`), vmax its fastest leg. A window of tau
seconds then never holds motion on two legs, so the real robot is on the leg whose motion the
window holds, at most at that leg's speed, and at rest at every vertex; |a| <= vmax / tau = A.
The dwell is folded into the travel time of the segment that ends at the vertex (`travel`; the
realizer gets the motion without it, `moving`): the ideal robot arrives there, in the model,
when it may leave, so every window, row and search that reads checkpoint times stays as it is
and only over-approximates the dwell.

Cruise bounds (DESIGN §6). The padding assumes the first robot may stop the moment it leaves.
Because the ideal speed is at most V, a window-average also satisfies d(t) >= d*(t) - V tau / 2
and d(t) <= d*(t - tau) + V tau / 2, so a checkpoint c behind a side's start a, or beyond its end
b, bounds the real robot too: entry >= dep(c) + g(a - c) and exit <= arr(c) + h(c - b), with
g(x) = x/V + tau/2 and h(x) = tau/2 - x/V once x >= V tau / 2 (closer: g = sqrt(2 tau x / V),
h = tau - sqrt(2 tau x / V)). For a robot that passes at full speed this is tau/2 on either side
instead of tau on one: robots that follow each other at speed keep half the gap. Every bound
holds for every schedule, so a schedule whose windows stay apart under the tighter of the two
bounds per side (`tight_windows`) is collision-free by the argument above.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .conflicts import ConflictModel
from .geometry import lazy_njit
from .instance import Instance, Robot

KNOT_MERGE_SECONDS = 1e-9


@dataclass(frozen=True, eq=False)
class TimingModel:
    """Per-robot checkpoint data in flat arrays (robot r owns [offset[r], offset[r+1]))."""

    checkpoints: tuple[np.ndarray, ...]
    vmax: np.ndarray
    tau: np.ndarray
    # per robot: L_k / V for every checkpoint segment, plus tau where the segment ends at a
    # leg's end (a stop: module docstring)
    travel: tuple[np.ndarray, ...]
    offset: np.ndarray  # flat index of each robot's checkpoint 0 (length n + 1)
    # per robot: the motion alone, L_k / V_k (the realizer's); `travel` itself without stops
    moving: tuple[np.ndarray, ...] = ()
    legs: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (n,) by leg
    # Built on first use (planners call no_wait and flat_times thousands of times at scale):
    _no_wait_base: list = field(default_factory=list, init=False, repr=False)
    _flat: tuple | None = field(default=None, init=False, repr=False)

    @classmethod
    def build(cls, instance: Instance, conflicts: ConflictModel) -> TimingModel:
        vmax = np.array([r.vmax for r in instance.robots])
        tau = np.array([r.tau for r in instance.robots])
        moving = tuple(np.diff(c) / v for c, v in zip(conflicts.checkpoints, vmax, strict=True))
        travel = moving
        legs = np.array([r.leg_vmax is not None for r in instance.robots], dtype=bool)
        if legs.any():
            per_leg = [
                leg_travel(robot, c) if has_legs else (m, m)
                for robot, c, m, has_legs in zip(
                    instance.robots, conflicts.checkpoints, moving, legs, strict=True
                )
            ]
            moving, travel = tuple(p[0] for p in per_leg), tuple(p[1] for p in per_leg)
        sizes = np.array([len(c) for c in conflicts.checkpoints])
        offset = np.concatenate([[0], np.cumsum(sizes)])
        return cls(conflicts.checkpoints, vmax, tau, travel, offset, moving, legs)

    @property
    def n(self) -> int:
        return len(self.checkpoints)

    @property
    def departure_offset(self) -> np.ndarray:
        """Flat index of each robot's departure 0 among all departures (a robot departs from
        every checkpoint but its goal), length n + 1."""
        return self.offset - np.arange(self.n + 1)

    def no_wait(self, r: int, depart: float) -> np.ndarray:
        """Schedule of robot r leaving its start at `depart` and never waiting."""
        if not self._no_wait_base:
            self._no_wait_base.extend([None] * self.n)
        base = self._no_wait_base[r]
        if base is None:
            base = self._no_wait_base[r] = np.concatenate([[0.0], np.cumsum(self.travel[r][:-1])])
        return depart + base

    def arrivals(self, r: int, dep: np.ndarray) -> np.ndarray:
        """arr[k] for every checkpoint (arr[0] = 0)."""
        return np.concatenate([[0.0], dep + self.travel[r]])

    def arrival(self, r: int, dep: np.ndarray) -> float:
        """Real arrival at the goal: ideal arrival plus tau."""
        return float(dep[-1] + self.travel[r][-1] + self.tau[r])

    def flat_times(self, schedule: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Flat (dep, arr) over all checkpoints; dep at a goal is its arrival (never used)."""
        flat = self._flat
        if flat is None:
            total = int(self.offset[-1])
            inner = np.ones(total, dtype=bool)  # checkpoints other than a start
            inner[self.offset[:-1]] = False
            moving = np.ones(total, dtype=bool)  # checkpoints other than a goal
            moving[self.offset[1:] - 1] = False
            flat_travel = np.concatenate(self.travel) if self.n else np.zeros(0)
            ends = np.cumsum([len(t) for t in self.travel]) - 1
            flat = (inner, moving, flat_travel, ends)
            object.__setattr__(self, "_flat", flat)
        inner, moving, flat_travel, ends = flat
        d = np.concatenate([np.asarray(x, dtype=float) for x in schedule])
        a = d + flat_travel  # each robot's dep + travel, as `arrivals`
        dep = np.empty(self.offset[-1])
        arr = np.empty(self.offset[-1])
        arr[~inner] = 0.0
        arr[inner] = a
        dep[moving] = d
        dep[~moving] = a[ends]
        return dep, arr


def leg_travel(robot: Robot, checkpoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(moving, travel) of a leg-by-leg robot's checkpoint segments (every vertex of its path
    is a checkpoint): L_k / V of the leg that holds segment k, and that plus tau where the
    segment ends at a vertex (the dwell, module docstring)."""
    assert robot.leg_vmax is not None
    middle = 0.5 * (checkpoints[1:] + checkpoints[:-1])
    leg = np.searchsorted(robot.cumulative_length, middle, side="right") - 1
    leg = np.clip(leg, 0, len(robot.leg_vmax) - 1)
    moving = np.diff(checkpoints) / robot.leg_vmax[leg]
    ends = np.isin(checkpoints[1:], robot.stops)
    return moving, moving + np.where(ends, robot.tau, 0.0)


# Cruise bounds are made this much more conservative than exact, so that rounding in the
# square roots never lets two robots overlap by a hair.
CRUISE_MARGIN_SECONDS = 1e-9


@dataclass(frozen=True, eq=False)
class HandoverBounds:
    """Per box side (B, 2): its robot can be inside only after dep(entry_k) + entry_shift and
    before arr(exit_k) + exit_shift (checkpoint indices on that robot's path)."""

    entry_k: np.ndarray
    entry_shift: np.ndarray
    exit_k: np.ndarray
    exit_shift: np.ndarray


def padded_bounds(conflicts: ConflictModel, timing: TimingModel) -> HandoverBounds:
    """The timing model's own windows: (dep(a), arr(b) + tau)."""
    return HandoverBounds(
        conflicts.k_lo,
        np.zeros(conflicts.k_lo.shape),
        conflicts.k_hi,
        timing.tau[conflicts.robot].astype(float),
    )


def cruise_bounds(conflicts: ConflictModel, timing: TimingModel) -> HandoverBounds:
    """The cruise bounds of every side (module docstring): from the last checkpoint at least
    V tau / 2 behind the side's start (else the path's start) and the first one at least
    V tau / 2 beyond its end (else the goal). A leg-by-leg robot (its speed is not one V) keeps
    its padded bounds."""
    shape = conflicts.k_lo.shape
    entry_k, exit_k = np.zeros(shape, dtype=np.int64), np.zeros(shape, dtype=np.int64)
    entry_shift, exit_shift = np.zeros(shape), np.zeros(shape)
    for r in range(conflicts.n_robots):
        boxes, side = conflicts.boxes_of(r)
        if not len(boxes):
            continue
        if len(timing.legs) and timing.legs[r]:
            entry_k[boxes, side] = conflicts.k_lo[boxes, side]
            exit_k[boxes, side] = conflicts.k_hi[boxes, side]
            exit_shift[boxes, side] = timing.tau[r]
            continue
        cp, v, tau = timing.checkpoints[r], float(timing.vmax[r]), float(timing.tau[r])
        reach = v * tau / 2
        lo, hi = conflicts.lo[boxes, side], conflicts.hi[boxes, side]
        e = np.maximum(np.searchsorted(cp, lo - reach, side="right") - 1, 0)
        behind = np.maximum(lo - cp[e], 0.0)
        entry_k[boxes, side] = e
        entry_shift[boxes, side] = np.where(
            behind >= reach, behind / v + tau / 2, np.sqrt(2 * tau * behind / v)
        )
        x = np.minimum(np.searchsorted(cp, hi + reach, side="left"), len(cp) - 1)
        beyond = np.maximum(cp[x] - hi, 0.0)
        exit_k[boxes, side] = x
        exit_shift[boxes, side] = np.where(
            beyond >= reach, tau / 2 - beyond / v, tau - np.sqrt(2 * tau * beyond / v)
        )
    return HandoverBounds(
        entry_k, entry_shift - CRUISE_MARGIN_SECONDS, exit_k, exit_shift + CRUISE_MARGIN_SECONDS
    )


def box_windows(
    conflicts: ConflictModel,
    timing: TimingModel,
    schedule: list[np.ndarray],
    bounds: HandoverBounds | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Occupancy windows (entry, exit), each (B, 2): the real robot of a side can be inside the
    box only during (entry, exit). Default bounds: the padded ones of the timing model."""
    dep, arr = timing.flat_times(schedule)
    base = timing.offset[conflicts.robot]
    if bounds is None:
        entry = np.where(conflicts.start, 0.0, dep[base + conflicts.k_lo])
        exit_ = np.where(conflicts.goal, np.inf, arr[base + conflicts.k_hi])
        return entry, exit_ + timing.tau[conflicts.robot]
    entry = np.where(conflicts.start, 0.0, dep[base + bounds.entry_k] + bounds.entry_shift)
    exit_ = np.where(conflicts.goal, np.inf, arr[base + bounds.exit_k] + bounds.exit_shift)
    return entry, exit_


def tight_windows(
    conflicts: ConflictModel,
    timing: TimingModel,
    schedule: list[np.ndarray],
    cruise: HandoverBounds,
) -> tuple[np.ndarray, np.ndarray]:
    """Occupancy windows under the tighter of the padded and the `cruise` bound per side (the
    model's `cruise_bounds`, computed once by the caller)."""
    return tighter(
        box_windows(conflicts, timing, schedule), box_windows(conflicts, timing, schedule, cruise)
    )


def tighter(
    padded: tuple[np.ndarray, np.ndarray], cruise: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """The tighter of two (entry, exit) windows per side: the later entry, the earlier exit."""
    return np.maximum(padded[0], cruise[0]), np.minimum(padded[1], cruise[1])


def clears_first(entry: np.ndarray, exit_: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """(B, 2) bool: side d's robot leaves the box before the other one enters (within `tol`)."""
    return exit_ <= entry[:, ::-1] + tol


def violated_boxes(
    conflicts: ConflictModel,
    timing: TimingModel,
    schedule: list[np.ndarray],
    tol: float = 1e-9,
    cruise: HandoverBounds | None = None,
) -> np.ndarray:
    """Indices of boxes whose disjunction the schedule breaks (neither robot clears first);
    given `cruise` bounds, under `tight_windows` instead of the padded windows."""
    if conflicts.n_boxes == 0:
        return np.zeros(0, dtype=np.int64)
    if cruise is None:
        entry, exit_ = box_windows(conflicts, timing, schedule)
    else:
        entry, exit_ = tight_windows(conflicts, timing, schedule, cruise)
    return np.flatnonzero(~clears_first(entry, exit_, tol).any(axis=1))


def realize(
    checkpoints: np.ndarray,
    dep: np.ndarray,
    vmax: float,
    tau: float,
    moving: np.ndarray | None = None,
) -> np.ndarray:
    """Knots [t, d, v] of the moving-average realization of an ideal schedule.

    Between knots the acceleration is constant; the first knot is [0, 0, 0] and the last is at
    rest at the goal, tau after the ideal arrival. `moving`: the ideal robot's time on every
    checkpoint segment (a leg-by-leg robot's, `TimingModel.moving`; default L_k / vmax).
    Compiled (`_realize_knots`): a plan of 10,000 drones realizes 10,000 schedules, and the
    numpy version spent ~0.4 ms a robot in call overhead.
    """
    c = np.ascontiguousarray(checkpoints, dtype=np.float64)
    travel = np.diff(c) / float(vmax) if moving is None else moving
    return _realize_knots(
        c,
        np.ascontiguousarray(dep, dtype=np.float64),
        np.ascontiguousarray(travel, dtype=np.float64),
        float(vmax),
        float(tau),
    )


@lazy_njit("float64[:, ::1](float64[::1], float64[::1], float64[::1], float64, float64)")
def _realize_knots(c, dep_in, travel, vmax, tau):  # pragma: no cover - compiled
    """The realizer's loops in one function (numba compiles it). Every float operation is the
    one the numpy version did, in the same order (np.interp's formula and special cases
    included), so the knots are bit-identical to it; tests/test_timing.py compares the compiled
    kernel with this function run as Python. `travel`: the time on each checkpoint segment."""
    m = len(dep_in)

    # Departures no earlier than arrivals, and waits shorter than KNOT_MERGE_SECONDS dropped.
    # Solvers return departures with rounding noise: a negative wait is impossible (the robot
    # is not there yet) and a wait of 1e-12 s would put two kinks of the speed profile so close
    # that merging their knots would bend the profile over the whole next interval. Dropping
    # such a wait moves that departure earlier by less than KNOT_MERGE_SECONDS.
    dep = dep_in.copy()
    arr = np.empty(m)
    for k in range(m):
        arr[k] = dep[k] + travel[k]
    clean = True
    for k in range(m):
        wait = dep[k] - (arr[k - 1] if k > 0 else 0.0)
        if not (wait == 0.0 or wait >= KNOT_MERGE_SECONDS):
            clean = False
    if not clean:
        here = 0.0  # arrival at the current checkpoint
        for k in range(m):
            if dep[k] - here < KNOT_MERGE_SECONDS:
                dep[k] = here
            here = dep[k] + travel[k]
            arr[k] = here

    # Ideal breakpoints: (0, 0), then per checkpoint k: departure dep[k]; arrival arr[k] at
    # c[k+1]. Only where the ideal speed changes (a wait begins or ends) does the real
    # acceleration change: a checkpoint passed without waiting is no breakpoint of d*, so it
    # makes no knot (map paths have hundreds of checkpoints; this keeps solution files small).
    size = 2 * m + 1
    all_t = np.empty(size)
    all_p = np.empty(size)
    all_t[0] = 0.0
    all_p[0] = 0.0
    through = np.zeros(size, dtype=np.bool_)
    for k in range(m):
        all_t[1 + 2 * k] = dep[k]
        all_p[1 + 2 * k] = c[k]
        all_t[2 + 2 * k] = arr[k]
        all_p[2 + 2 * k] = c[k + 1]
        if k < m - 1 and arr[k] == dep[k + 1]:  # arrival at c[k+1] and departure coincide
            through[2 + 2 * k] = True
            through[3 + 2 * k] = True
    mid_t = np.empty(size)
    mid_p = np.empty(size)
    n_mid = 0
    for i in range(size):
        if not through[i]:
            mid_t[n_mid] = all_t[i]
            mid_p[n_mid] = all_p[i]
            n_mid += 1
    # Then drop repeated times (a departure at t = 0, checkpoints closer than rounding): only
    # after the pass-throughs, or a wait right behind a vanishing segment would lose its start.
    times = np.empty(n_mid)
    pos = np.empty(n_mid)
    n_t = 0
    for i in range(n_mid):
        if i == 0 or mid_t[i] - mid_t[i - 1] > 0.0:
            times[n_t] = mid_t[i]
            pos[n_t] = mid_p[i]
            n_t += 1
    times = times[:n_t]
    pos = pos[:n_t]
    end = times[-1] + tau

    # t = 0 is a kink of d* only if the robot leaves at once (d* = 0 before, and while it waits).
    skip = 0 if pos[1] > 0.0 or n_t < 2 else 1
    cand = np.empty(2 * n_t - skip)
    cand[:n_t] = times
    for i in range(skip, n_t):
        cand[n_t + i - skip] = times[i] + tau
    cand = np.sort(cand)
    uniq = np.empty(len(cand))
    n_u = 0
    for i in range(len(cand)):
        if i == 0 or cand[i] != cand[i - 1]:
            uniq[n_u] = cand[i]
            n_u += 1
    # Drop knots closer than KNOT_MERGE_SECONDS to the previous one; keep the first and last.
    keep = np.ones(n_u, dtype=np.bool_)
    for i in range(1, n_u):
        keep[i] = uniq[i] - uniq[i - 1] >= KNOT_MERGE_SECONDS
    keep[n_u - 1] = True
    last, second, n_kept = -1, -1, 0
    for i in range(n_u):
        if keep[i]:
            second, last = last, i
            n_kept += 1
    if n_kept >= 3 and uniq[last] - uniq[second] < KNOT_MERGE_SECONDS:
        keep[second] = False
    knots_t = np.empty(n_u)
    n_k = 0
    for i in range(n_u):
        if keep[i]:
            knots_t[n_k] = uniq[i]
            n_k += 1

    # The real speed: (d*(t) - d*(t - tau)) / tau at every knot, d* by np.interp's rule.
    knots = np.empty((n_k, 3))
    for i in range(n_k):
        now = before = 0.0
        for which in range(2):
            x = knots_t[i] if which == 0 else knots_t[i] - tau
            if x < times[0]:
                y = 0.0
            elif x >= times[n_t - 1]:  # right = d*(end), np.interp's value at and after it
                y = pos[n_t - 1]
            else:
                lo, hi = 0, n_t - 1  # times[lo] <= x < times[hi]
                while hi - lo > 1:
                    mid = (lo + hi) // 2
                    if times[mid] <= x:
                        lo = mid
                    else:
                        hi = mid
                if times[lo] == x:
                    y = pos[lo]
                else:
                    slope = (pos[lo + 1] - pos[lo]) / (times[lo + 1] - times[lo])
                    y = slope * (x - times[lo]) + pos[lo]
                    if np.isnan(y):
                        y = slope * (x - times[lo + 1]) + pos[lo + 1]
                        if np.isnan(y) and pos[lo] == pos[lo + 1]:
                            y = pos[lo]
            if which == 0:
                now = y
            else:
                before = y
        v = (now - before) / tau
        v = v if v > 0.0 else 0.0  # np.clip: x > lo ? x : lo, then x < hi ? x : hi
        v = v if v < vmax else vmax
        knots[i, 0] = knots_t[i]
        knots[i, 2] = v
    d = 0.0
    for i in range(1, n_k):
        step = 0.5 * (knots[i, 2] + knots[i - 1, 2]) * (knots_t[i] - knots_t[i - 1])
        d = step if i == 1 else d + step
        knots[i, 1] = d
    knots[n_k - 1, 0] = end
    knots[n_k - 1, 1] = c[-1]
    knots[n_k - 1, 2] = 0.0
    knots[0, 0] = 0.0
    knots[0, 1] = 0.0
    knots[0, 2] = 0.0
    return knots
