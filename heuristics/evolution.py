"""The paper's ordering evolution (DESIGN §8): the one engine of `stsf-n` and `stsf-lns`.

PTS plans the robots one by one in a priority ordering. Each next ordering raises B_max (the
robot that sets R_A) above the higher-priority robots that share boxes with it (H(B_max)) and
pushes those down by one (`ordering.evolve`); PTS replans from the first changed position. An
ordering that leaves a robot unschedulable is repaired by moving it above the robots that block
it (`ordering.repair`), at most 4 n + 10 times in a run. The evolution ends by the paper's
halting properties (H(B_max) empty, an ordering repeated) or when repairs fail; a planner's
stopping rule (Lemma 1, rt, a limit) ends it earlier. Orderings are timed on the run's clock:
Lemma 1 reads their mean time.
"""

from __future__ import annotations

import math

import numpy as np

from ..planners.base import Clock
from ..planners.problem import Problem
from ..planners.stopping import lemma1_predicts_gain
from .ordering import Ancestors, EvolutionHalt, default_iteration_cap, evolve, initial_order, repair
from .pts import PTS, PTSOutcome


class OrderingEvolution:
    """One run of the evolution on `problem` (module docstring); `keep_topological` lifts the
    ancestors of B_max with it (`stsf-k`'s option), so every ordering stays topological."""

    def __init__(
        self,
        problem: Problem,
        pts: PTS,
        clock: Clock,
        order: list[int] | None = None,
        keep_topological: bool = False,
    ) -> None:
        self.problem, self.pts, self.clock = problem, pts, clock
        self.order = initial_order(problem) if order is None else list(order)
        self.seen = {tuple(self.order)}
        self.ancestors = Ancestors(problem.precedence) if keep_topological else None
        self.alive = True
        self.halt: EvolutionHalt | None = None
        self.repairs = 0
        self.replanned = 0  # robots PTS planned, over every ordering
        self.best: list[float] = []  # best R_A after each ordering (stsf-n's iterations)
        self.seconds = 0.0  # spent in PTS, repairs included
        self.stsf_n_stopped = False  # stsf-n's own stop (Lemma 1 or its iteration cap)
        self.started = ""
        self.failed: PTSOutcome | None = None  # the last PTS run that left a robot unscheduled

    # ------------------------------------------------------------------ orderings

    def first(self, repairs: bool = False) -> bool:
        """PTS on the initial ordering; with `repairs`, repaired until it schedules (stsf-n).
        False (halt set) when it does not."""
        began = self.clock.elapsed()
        ok = self._scheduled(self.order, repairs)
        self.seconds += self.clock.elapsed() - began
        if ok:
            self._record(float(self.pts.arrival.max()))
        elif self.halt is None:
            self._stop(EvolutionHalt.INITIAL_UNSCHEDULABLE)
        return ok

    def step(self) -> float | None:
        """PTS on the next ordering (repaired where it needs to be): its R_A, its plan in
        `pts.schedules()`; None once the evolution has ended (`halt` says why)."""
        if not self.alive:
            return None
        began = self.clock.elapsed()
        try:
            ran = self._next()
        finally:
            self.seconds += self.clock.elapsed() - began
        if not ran:
            return None
        actuation_time = float(self.pts.arrival.max())
        self._record(actuation_time)
        return actuation_time

    def _next(self) -> bool:
        b_max = self.pts.bottleneck(self.order)
        lift = self.ancestors(b_max) if self.ancestors is not None else None
        new = evolve(self.order, b_max, self.pts.partners[b_max], lift)
        if new is None:
            return self._stop(EvolutionHalt.ORDERING_EXHAUSTED)
        return self._scheduled(new, repairs=True)

    def _scheduled(self, new: list[int], repairs: bool) -> bool:
        """PTS on `new`, repaired while it fails (if `repairs`); the ordering kept when it
        schedules. A repeated ordering or a failed repair ends the evolution."""
        first = new is self.order
        while True:
            if not first:
                if tuple(new) in self.seen:
                    return self._stop(EvolutionHalt.ORDERING_REPEATED)
                self.seen.add(tuple(new))
            first = False
            outcome = self.pts.run(new)
            self.clock.charge(outcome.work_seconds)
            self.replanned += outcome.replanned
            if outcome.ok:
                self.order = new
                return True
            self.failed = outcome
            if not repairs:
                return False
            self.repairs += 1
            fixed = repair(new, outcome.blocked.robot, outcome.blocked.robots)
            if fixed is None or self.repairs > 4 * self.problem.instance.n + 10:
                return self._stop(EvolutionHalt.REPAIR_FAILED)
            new = fixed

    def _stop(self, why: EvolutionHalt) -> bool:
        self.alive, self.halt = False, why
        return False

    # ------------------------------------------------------------------ stsf-n's stop

    def _record(self, actuation_time: float) -> None:
        self.best.append(min(actuation_time, self.best[-1]) if self.best else actuation_time)
        if not self.stsf_n_stopped:
            capped = len(self.best) >= default_iteration_cap(self.problem.instance.n)
            self.stsf_n_stopped = capped or not lemma1_predicts_gain(self.best, self.mean_seconds)

    @property
    def mean_seconds(self) -> float:
        """Mean time of an ordering so far (repairs included): Lemma 1's predicted cost."""
        return self.seconds / len(self.best) if self.best else 0.0

    def stsf_n_running(self) -> bool:
        """Would stsf-n still be running? Neither its Lemma 1 (same fit, same times) nor its
        iteration limit has said stop after any of these orderings: Lemma 1 is asked after
        every one, as stsf-n asks it, because a fit asked only later can say go on again (a
        long plateau after early drops keeps the fitted line below the best), which ran
        stsf-lns to its time limit on a 300-agent map where stsf-n stopped after 1.5 s."""
        return self.alive and bool(self.best) and not self.stsf_n_stopped

    def predicts_gain_below(self, incumbent: float) -> bool:
        """Lemma 1 against a plan of R_A `incumbent` from elsewhere (always, without one)."""
        if math.isinf(incumbent) or not self.best:
            return True
        return lemma1_predicts_gain(self.best, self.mean_seconds, incumbent)

    # ------------------------------------------------------------------ stsf-lns's start

    def start(self) -> list[np.ndarray] | None:
        """PTS on the initial ordering (stsf-1's plan) or, when the instance names the order its
        paths were routed in (`Instance.priority_order`) and PTS does better in that one, on
        it; None if neither schedules without repairs (stsf-lns then asks stsf-1 for them)."""
        self.started = "initial ordering"
        began = self.clock.elapsed()
        ok = self._scheduled(self.order, repairs=False)
        self.seconds += self.clock.elapsed() - began
        hint = self.problem.instance.priority_order()
        if hint is not None and hint != self.order:
            other = PTS(self.problem)
            outcome = other.run(hint)
            self.clock.charge(outcome.work_seconds)
            if outcome.ok and (not ok or outcome.actuation_time < self.pts.arrival.max()):
                self.pts, self.order, ok = other, hint, True
                self.seen.add(tuple(hint))
                self.started = "priority order of the instance"
        if not ok:
            self._stop(EvolutionHalt.INITIAL_UNSCHEDULABLE)
            return None
        self._record(float(self.pts.arrival.max()))
        return self.pts.schedules()
