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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .conflicts import ConflictModel
from .instance import Instance

KNOT_MERGE_SECONDS = 1e-9


@dataclass(frozen=True, eq=False)
class TimingModel:
    """Per-robot checkpoint data in flat arrays (robot r owns [offset[r], offset[r+1]))."""

    checkpoints: tuple[np.ndarray, ...]
    vmax: np.ndarray
    tau: np.ndarray
    travel: tuple[np.ndarray, ...]  # per robot: L_k / V for every checkpoint segment
    offset: np.ndarray  # flat index of each robot's checkpoint 0 (length n + 1)

    @classmethod
    def build(cls, instance: Instance, conflicts: ConflictModel) -> TimingModel:
        vmax = np.array([r.vmax for r in instance.robots])
        tau = np.array([r.tau for r in instance.robots])
        travel = tuple(np.diff(c) / v for c, v in zip(conflicts.checkpoints, vmax, strict=True))
        sizes = np.array([len(c) for c in conflicts.checkpoints])
        offset = np.concatenate([[0], np.cumsum(sizes)])
        return cls(conflicts.checkpoints, vmax, tau, travel, offset)

    @property
    def n(self) -> int:
        return len(self.checkpoints)

    def no_wait(self, r: int, depart: float) -> np.ndarray:
        """Schedule of robot r leaving its start at `depart` and never waiting."""
        return depart + np.concatenate([[0.0], np.cumsum(self.travel[r][:-1])])

    def arrivals(self, r: int, dep: np.ndarray) -> np.ndarray:
        """arr[k] for every checkpoint (arr[0] = 0)."""
        return np.concatenate([[0.0], dep + self.travel[r]])

    def arrival(self, r: int, dep: np.ndarray) -> float:
        """Real arrival at the goal: ideal arrival plus tau."""
        return float(dep[-1] + self.travel[r][-1] + self.tau[r])

    def flat_times(self, schedule: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Flat (dep, arr) over all checkpoints; dep at a goal is its arrival (never used)."""
        dep = np.empty(self.offset[-1])
        arr = np.empty(self.offset[-1])
        for r, d in enumerate(schedule):
            o = self.offset[r]
            a = self.arrivals(r, d)
            arr[o : self.offset[r + 1]] = a
            dep[o : self.offset[r + 1] - 1] = d
            dep[self.offset[r + 1] - 1] = a[-1]
        return dep, arr


def box_windows(
    conflicts: ConflictModel, timing: TimingModel, schedule: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Occupancy windows (entry, padded exit), each (B, 2): the real robot of a side can be
    inside the box only during (entry, exit)."""
    dep, arr = timing.flat_times(schedule)
    base = timing.offset[conflicts.robot]
    entry = np.where(conflicts.start, 0.0, dep[base + conflicts.k_lo])
    exit_ = np.where(conflicts.goal, np.inf, arr[base + conflicts.k_hi])
    return entry, exit_ + timing.tau[conflicts.robot]


def violated_boxes(
    conflicts: ConflictModel,
    timing: TimingModel,
    schedule: list[np.ndarray],
    tol: float = 1e-9,
) -> np.ndarray:
    """Indices of boxes whose disjunction the schedule breaks (neither robot clears first)."""
    if conflicts.n_boxes == 0:
        return np.zeros(0, dtype=np.int64)
    entry, exit_ = box_windows(conflicts, timing, schedule)
    i_first = exit_[:, 0] <= entry[:, 1] + tol
    j_first = exit_[:, 1] <= entry[:, 0] + tol
    return np.flatnonzero(~(i_first | j_first))


def realize(checkpoints: np.ndarray, dep: np.ndarray, vmax: float, tau: float) -> np.ndarray:
    """Knots [t, d, v] of the moving-average realization of an ideal schedule.

    Between knots the acceleration is constant; the first knot is [0, 0, 0] and the last is at
    rest at the goal, tau after the ideal arrival.
    """
    dep, arr = _normalize(dep, np.diff(checkpoints) / vmax)
    # Ideal breakpoints: (0, 0), then per checkpoint k: departure dep[k]; arrival arr[k] at c[k+1].
    times = np.empty(2 * len(dep) + 1)
    pos = np.empty_like(times)
    times[0], pos[0] = 0.0, 0.0
    times[1::2], pos[1::2] = dep, checkpoints[:-1]
    times[2::2], pos[2::2] = arr, checkpoints[1:]
    # Only where the ideal speed changes (a wait begins or ends) does the real acceleration
    # change: a checkpoint passed without waiting is no breakpoint of d*, so it makes no knot.
    # (Map paths have hundreds of checkpoints; this keeps solution files small.)
    through = np.zeros(len(times), dtype=bool)
    through[2:-1:2] = arr[:-1] == dep[1:]  # arrival at c[k+1] and departure from it coincide
    through[3::2] = through[2:-1:2]
    times, pos = times[~through], pos[~through]
    # Then drop repeated times (a departure at t = 0, checkpoints closer than rounding): only
    # after the pass-throughs, or a wait right behind a vanishing segment would lose its start.
    keep = np.ones(len(times), dtype=bool)
    keep[1:] = np.diff(times) > 0.0
    times, pos = times[keep], pos[keep]
    end = times[-1] + tau

    # t = 0 is a kink of d* only if the robot leaves at once (d* = 0 before, and while it waits).
    kinks = times if pos[1] > 0.0 or len(times) < 2 else times[1:]
    knots_t = np.unique(np.concatenate([times, kinks + tau]))
    knots_t = _merge_close(knots_t)
    ideal_now = np.interp(knots_t, times, pos, left=0.0, right=pos[-1])
    ideal_before = np.interp(knots_t - tau, times, pos, left=0.0, right=pos[-1])
    v = np.clip((ideal_now - ideal_before) / tau, 0.0, vmax)
    d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(knots_t))])
    knots = np.column_stack([knots_t, d, v])
    knots[-1] = (end, checkpoints[-1], 0.0)
    knots[0] = (0.0, 0.0, 0.0)
    return knots


def _normalize(dep: np.ndarray, travel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Departures no earlier than arrivals, and waits shorter than KNOT_MERGE_SECONDS dropped.

    Solvers return departures with rounding noise: a negative wait is impossible (the robot is
    not there yet) and a wait of 1e-12 s would put two kinks of the speed profile so close that
    merging their knots would bend the profile over the whole next interval. Dropping such a
    wait moves that departure earlier by less than KNOT_MERGE_SECONDS.
    """
    dep = np.asarray(dep, dtype=float)
    arr = dep + travel
    wait = dep - np.concatenate([[0.0], arr[:-1]])
    if np.all((wait == 0.0) | (wait >= KNOT_MERGE_SECONDS)):
        return dep, arr
    dep = dep.copy()
    here = 0.0  # arrival at the current checkpoint
    for k in range(len(dep)):
        if dep[k] - here < KNOT_MERGE_SECONDS:
            dep[k] = here
        arr[k] = here = dep[k] + travel[k]
    return dep, arr


def _merge_close(t: np.ndarray) -> np.ndarray:
    """Drop knots closer than KNOT_MERGE_SECONDS to the previous one; keep the first and last."""
    keep = np.ones(len(t), dtype=bool)
    keep[1:] = np.diff(t) >= KNOT_MERGE_SECONDS
    keep[-1] = True
    kept = np.flatnonzero(keep)
    if len(kept) >= 3 and t[kept[-1]] - t[kept[-2]] < KNOT_MERGE_SECONDS:
        keep[kept[-2]] = False
    return t[keep]
