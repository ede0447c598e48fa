"""Priority-based trajectory scheduling (paper Alg. 1) with incremental replanning.

Robots are planned one by one in priority order, each by the exact single-robot planner against
the ideal schedules of the robots above it. A robot's schedule depends only on which of its
conflict partners are above it and on their schedules, so after a priority change a robot is
replanned only if that input changed: the robots above the first changed position are never
replanned, and below it only those reached by a change through shared boxes. The result is
exactly the schedule a from-scratch run would produce (the single-robot planner is
deterministic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..planners.base import WORK_RATES
from ..planners.geometry import load_kernels
from ..planners.problem import Problem
from .safe_interval import Blocked, forbidden_windows, robot_sides, schedule_within

# numba is imported here anyway (chain_search compiles at import): load the hub's kernels
# (broad phase, checkpoints, realizer) too, outside every plan's R_C (~0.3 s CPU a process).
load_kernels()


@dataclass
class PTSOutcome:
    ok: bool
    actuation_time: float  # R_A of the ordering (inf if a robot failed)
    replanned: int  # robots whose single-robot planner ran in this pass
    blocked: Blocked | None = None
    sides: int = 0  # box sides of the replanned robots: with `replanned`, the pass's work

    @property
    def work_seconds(self) -> float:
        """The pass's nominal cost on a work clock (`WORK_RATES`)."""
        return WORK_RATES.pts_robot * self.replanned + WORK_RATES.pts_side * self.sides


class PTS:
    """Keeps the schedules of the last ordering so that the next one replans only what changed."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        t = problem.timing
        self.n = t.n
        self.sides = [robot_sides(problem, r) for r in range(self.n)]
        self.partners = _partners(problem.conflicts.pairs(), self.n)
        self.dep_flat = np.zeros(t.offset[-1])
        self.arr_flat = np.zeros(t.offset[-1])
        self.schedule: list[np.ndarray | None] = [None] * self.n
        self.arrival = np.full(self.n, np.inf)
        self.version = np.zeros(self.n, dtype=np.int64)  # bumped when a schedule changes
        self._inputs: list[tuple[np.ndarray, np.ndarray] | None] = [None] * self.n
        self._windows: list[tuple | None] = [None] * self.n  # windows of the last search
        # Which robots `run` must look at: the inputs of q (the partners above it and their
        # versions) can only have changed if a partner's schedule changed since they were
        # stored (`_dirty`) or a partner moved across q in the ordering (`_stored_above`, the
        # above-mask of the stored inputs over q's partner list). The others keep their
        # schedules without a test: at 5,000 drones the per-robot test cost 30 ms a pass.
        sizes = np.array([len(p) for p in self.partners], dtype=np.int64)
        self._ptr = np.concatenate([[0], np.cumsum(sizes)])
        self._flat_owner = np.repeat(np.arange(self.n), sizes)
        self._flat_partner = (
            np.concatenate(self.partners) if self.n else np.zeros(0, dtype=np.int64)
        )
        self._stored_above = np.zeros(len(self._flat_partner), dtype=bool)
        self._dirty = np.ones(self.n, dtype=bool)

    def run(self, order: list[int]) -> PTSOutcome:
        """Schedule every robot in priority `order` (highest first)."""
        pos = np.empty(self.n, dtype=np.int64)
        pos[np.asarray(order)] = np.arange(self.n)
        replanned = sides_planned = 0
        now_above = pos[self._flat_partner] < pos[self._flat_owner]
        moved = np.bincount(
            self._flat_owner[now_above != self._stored_above], minlength=self.n
        ).astype(bool)
        moved_list = moved.tolist()
        dirty = self._dirty
        for q in order:
            if not moved_list[q] and not dirty[q] and self._inputs[q] is not None:
                continue  # same partners above, same versions: the test below would skip
            above = self.partners[q][pos[self.partners[q]] < pos[q]]
            versions = self.version[above]
            known = self._inputs[q]
            if (
                known is not None
                and np.array_equal(known[0], above)
                and np.array_equal(known[1], versions)
            ):
                self._remember(q, known[0], known[1], now_above)  # a false alarm: cleared
                continue
            sides = self.sides[q]
            active = pos[sides.partner] < pos[q]
            tau = float(self.problem.timing.tau[q])
            windows = forbidden_windows(sides, active, self.dep_flat, self.arr_flat, tau)
            if _same_windows(self._windows[q], windows):  # partners changed elsewhere only
                self._remember(q, above, versions, now_above)
                continue
            replanned += 1
            sides_planned += len(sides.partner)
            dep, blocked = schedule_within(sides, active, windows, self.problem.timing.travel[q])
            if dep is None:
                self._inputs[q] = self._windows[q] = None
                return PTSOutcome(False, np.inf, replanned, blocked, sides_planned)
            self._remember(q, above, versions, now_above)
            self._windows[q] = windows
            self._store(q, dep)
        return PTSOutcome(True, float(self.arrival.max()), replanned, None, sides_planned)

    def _remember(self, q: int, above, versions, now_above: np.ndarray) -> None:
        self._inputs[q] = (above, versions)
        self._dirty[q] = False
        lo, hi = self._ptr[q], self._ptr[q + 1]
        self._stored_above[lo:hi] = now_above[lo:hi]

    def _store(self, q: int, dep: np.ndarray) -> None:
        old = self.schedule[q]
        if old is not None and np.array_equal(old, dep):
            return
        t = self.problem.timing
        lo, hi = t.offset[q], t.offset[q + 1]
        arr = t.arrivals(q, dep)
        self.arr_flat[lo:hi] = arr
        self.dep_flat[lo : hi - 1] = dep
        self.dep_flat[hi - 1] = arr[-1]
        self.schedule[q] = dep
        self.arrival[q] = arr[-1] + t.tau[q]
        self.version[q] += 1
        self._dirty[self.partners[q]] = True

    def schedules(self) -> list[np.ndarray]:
        return list(self.schedule)

    def fix(self, q: int, dep: np.ndarray) -> None:
        """Set robot q's schedule from outside (a plan carried over from another model)."""
        self._store(q, np.asarray(dep, dtype=float))

    def insert(self, q: int) -> bool:
        """Plan robot q by the exact single-robot planner against every robot that has a
        schedule (the others it shares boxes with are ignored); False if none exists."""
        sides = self.sides[q]
        active = np.array([self.schedule[p] is not None for p in sides.partner], dtype=bool)
        tau = float(self.problem.timing.tau[q])
        windows = forbidden_windows(sides, active, self.dep_flat, self.arr_flat, tau)
        dep, _ = schedule_within(sides, active, windows, self.problem.timing.travel[q])
        if dep is None:
            return False
        self._store(q, dep)
        return True

    def bottleneck(self, order: list[int]) -> int:
        """B_max: the robot that sets R_A (on ties, the one with the lowest priority)."""
        latest = self.arrival.max()
        return next(r for r in reversed(order) if self.arrival[r] == latest)


def _partners(pairs: np.ndarray, n: int) -> list[np.ndarray]:
    """Per robot, its conflict partners in ascending order (from the distinct robot pairs)."""
    own = np.concatenate([pairs[:, 0], pairs[:, 1]])
    other = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.lexsort((other, own))
    own, other = own[order], other[order]
    ptr = np.searchsorted(own, np.arange(n + 1))
    return [other[ptr[r] : ptr[r + 1]] for r in range(n)]


def _same_windows(old: tuple | None, new: tuple) -> bool:
    """Same windows (NaN marks an unplanned partner, so NaN == NaN here)."""
    return old is not None and all(
        np.array_equal(a, b, equal_nan=True) for a, b in zip(old, new, strict=True)
    )
