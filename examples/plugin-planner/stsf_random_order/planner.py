"""`random-order`: prioritized planning on random topological orderings, from public pieces only.

The robots are ordered at random within a topological order of the precedence graph
(`problem.precedence`), and planned one by one in that order. Each robot drives its path without
ever stopping and waits only at its start: it leaves at the earliest time at which, for every
conflict box it shares with an already planned robot, one of the two clears the box before the
other enters (the disjunction of the timing model, DESIGN §6). With `orders=K` it tries K random
orderings (within the time limit) and keeps the best.

Everything used here is the hub's public model: the conflict boxes (`problem.conflicts`), the
ideal timing model (`problem.timing`), `violated_boxes` as a final check, and
`problem.realize(schedule)`, which turns the ideal schedule into real trajectories that respect
every speed and acceleration limit.
"""

from __future__ import annotations

import numpy as np

from stsf import Clock, Planner, PlanResult, Problem, Status, Termination
from stsf.planners import cycle_result, violated_boxes


class RandomOrderPlanner(Planner):
    """Prioritized planning on random topological orderings; robots wait only at their start."""

    def __init__(
        self,
        seed: int = 0,
        orders: int = 1,
        time_limit: float | None = None,
        threads: int = 1,
    ) -> None:
        super().__init__(time_limit=time_limit, threads=threads)
        if orders < 1:
            raise ValueError(f"orders must be >= 1, got {orders!r}")
        self.seed = int(seed)
        self.orders = int(orders)

    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        instance = problem.instance
        rng = np.random.default_rng(self.seed)
        best: list[np.ndarray] | None = None
        best_actuation_time = np.inf
        trace: list[tuple[float, float]] = []
        termination = Termination.CONVERGED
        tried = 0
        for _ in range(self.orders):
            if tried and clock.expired():
                termination = Termination.TIME_LIMIT
                break
            # Random keys: among the robots whose predecessors are placed, the smallest key
            # goes next, so the order is a uniformly shuffled topological order.
            order = problem.precedence.topological_order(priority=rng.permutation(instance.n))
            if order is None:
                return cycle_result(problem)
            tried += 1
            schedule = plan_in_order(problem, order)
            if schedule is None:
                continue
            actuation_time = problem.actuation_time(schedule)
            if actuation_time < best_actuation_time:
                best, best_actuation_time = schedule, actuation_time
            trace.append((clock.elapsed(), best_actuation_time))
        if best is None:
            return PlanResult(
                Status.NO_SOLUTION,
                Termination.FAILED,
                stats={"orders": tried},
                message=f"no robot order of {tried} tried could be scheduled",
            )
        broken = violated_boxes(problem.conflicts, problem.timing, best)
        if len(broken):  # never hand out an invalid plan
            return PlanResult(
                Status.NO_SOLUTION,
                Termination.ERROR,
                message=f"internal error: {len(broken)} boxes violated",
            )
        return PlanResult(
            Status.FEASIBLE,
            termination,
            trajectories=problem.realize(best),
            lower_bound=instance.static_bound(),
            stats={"orders": tried, "iterations": tried},
            trace=trace,
            schedule=best,
        )


def plan_in_order(problem: Problem, order: list[int]) -> list[np.ndarray] | None:
    """No-wait schedules, each robot leaving at its earliest safe time given those before it.

    For a box side (checkpoints a..b) of robot q that leaves at t0 without stopping, the ideal
    robot is inside during (t0 + c[a], t0 + c[b]) with c the no-wait arrival offsets, so the real
    one is inside during (entry, exit) = (t0 + c[a], t0 + c[b] + tau) -- from 0 if the side holds
    q's start, forever if it holds q's goal. Against a planned partner's window (E, X), q must
    clear first (exit <= E) or enter after it (X <= entry): t0 is forbidden exactly in the open
    interval (E - c[b] - tau, X - c[a]).
    """
    conflicts, timing = problem.conflicts, problem.timing
    entry = np.full(conflicts.robot.shape, np.nan)  # windows of planned robots, per box side
    exit_ = np.full(conflicts.robot.shape, np.nan)
    schedule: list[np.ndarray] = [np.empty(0)] * timing.n
    for q in order:
        boxes, side = conflicts.boxes_of(q)
        offsets = timing.no_wait(q, 0.0)  # departure from each checkpoint when leaving at 0
        c = np.append(offsets, offsets[-1] + timing.travel[q][-1])  # arrival offsets
        k_lo, k_hi = conflicts.k_lo[boxes, side], conflicts.k_hi[boxes, side]
        start, goal = conflicts.start[boxes, side], conflicts.goal[boxes, side]
        tau = float(timing.tau[q])
        partner_entry, partner_exit = entry[boxes, 1 - side], exit_[boxes, 1 - side]
        planned = ~np.isnan(partner_entry)
        lo = np.where(goal, -np.inf, partner_entry - c[k_hi] - tau)[planned]
        hi = np.where(start, np.inf, partner_exit - c[k_lo])[planned]
        t0 = earliest_outside(lo, hi)
        if not np.isfinite(t0):
            return None
        schedule[q] = timing.no_wait(q, t0)
        entry[boxes, side] = np.where(start, 0.0, t0 + c[k_lo])
        exit_[boxes, side] = np.where(goal, np.inf, t0 + c[k_hi] + tau)
    return schedule


def earliest_outside(lo: np.ndarray, hi: np.ndarray) -> float:
    """The smallest t >= 0 in no open interval (lo[i], hi[i]); inf if there is none."""
    t = 0.0
    for k in np.argsort(lo, kind="stable"):
        if lo[k] >= t:
            break  # this and every later interval start at or after t
        if t < hi[k]:
            t = float(hi[k])
    return t
