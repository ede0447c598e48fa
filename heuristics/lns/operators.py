"""The moves of `stsf-lns` and the plans they produce on the disjunctive model.

- the paper's ordering evolution (heuristics/evolution.py, stsf-n's own) as an operator.
- `cpsat_move`: a neighbourhood of robots re-optimised exactly by CP-SAT, the others fixed.
- `neighbourhood`: the robots a CP-SAT move frees.
- `plan_of` / `retimed`: a schedule's passing orders, every robot as early as they allow.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from ortools.sat.python import cp_model

from ...milp.cpsat import HINTED_PARAMS, NeighbourhoodModel, charge_search, new_solver
from ...milp.model import (
    DisjunctiveModel,
    ProvenInfeasible,
    directions_from_waits,
    earliest_schedule,
    waits_from_schedule,
)
from ...milp.orders import schedule_of_motion
from ...planners.base import WORK_RATES, Clock
from ...planners.problem import Problem
from .state import ModelSearch, OrderedSchedule


def plan_of(
    model: DisjunctiveModel, schedule: list[np.ndarray], tol: float
) -> OrderedSchedule | None:
    """The earliest schedule of `schedule`'s orders, as an OrderedSchedule (None if it breaks a box)."""
    direction = directions_from_waits(model, waits_from_schedule(model, schedule), tol)
    if direction is None:
        return None
    return retimed(model, direction, tol)


def retimed(model: DisjunctiveModel, direction: np.ndarray, tol: float) -> OrderedSchedule | None:
    """The earliest schedule of the orders `direction` (None if it breaks a box)."""
    schedule = earliest_schedule(model, direction, tol)
    if schedule is None:
        return None
    problem = model.problem
    arrival = np.array([problem.timing.arrival(r, d) for r, d in enumerate(schedule)])
    return OrderedSchedule(schedule, direction, arrival, float(arrival.max()), float(arrival.sum()))


def hint_plan(
    model: DisjunctiveModel, hint, stats: dict[str, Any], tol: float
) -> OrderedSchedule | None:
    """The earliest schedule of the hint's passing orders as an OrderedSchedule (None if it has none)."""
    schedule, orders = schedule_of_motion(model, hint)
    stats["hint"] = {**orders.counts(), "scheduled": schedule is not None}
    if schedule is None:
        return None
    plan = plan_of(model, schedule, tol)
    if plan is not None:
        stats["hint"]["R_A"] = plan.actuation_time
    return plan


def hint_start(problem: Problem, stats: dict[str, Any], tol: float) -> list[np.ndarray] | None:
    """The hint's schedule (its passing orders, retimed), or None: a start where no priority
    ordering schedules the paths."""
    # No horizon: a compacted hint (`stsf import mapf-plan --solution`) ends before any plan of
    # the box model with its orders could, and a horizon at its end would forbid them.
    try:
        model = DisjunctiveModel.build(problem, horizon=None, tie_boxes=True)
    except ProvenInfeasible:
        return None
    plan = hint_plan(model, problem.hint, stats, tol)
    return None if plan is None else plan.schedule


def cpsat_move(
    search: ModelSearch,
    free: np.ndarray,
    limit: float,
    tick: float,
    seed: int,
    tol,
    quick_share,
    clock: Clock,
):
    """Re-optimise the robots `free` exactly with CP-SAT, the others' waits fixed: (candidate
    plan or None, whether the move proved its optimum well within its limit). On a work clock
    the limit and the time taken are CP-SAT's deterministic time."""
    model, plan = search.model, search.plan
    sub = NeighbourhoodModel(model, plan.direction, free, tick)
    if sub.empty:
        return None, True
    work = clock.counts_work
    solver = new_solver(1, seed, max(limit, 0.01), HINTED_PARAMS, work=work)
    status = solver.solve(sub.cp)
    charge_search(clock, solver)
    took = WORK_RATES.cpsat_deterministic * solver.deterministic_time if work else solver.wall_time
    quick = status == cp_model.OPTIMAL and took < quick_share * limit
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None, quick
    return retimed(model, sub.directions(solver, plan.direction), tol), quick


def neighbourhood(search: ModelSearch, size: int) -> np.ndarray:
    """The robots that set R_A, those that delay them (tight rows backwards), their conflict
    partners closest in time, then a random share; `size` robots in all."""
    n = search.problem.instance.n
    size = min(max(size, 2), n)
    plan = search.plan
    latest = np.flatnonzero(plan.arrival >= plan.actuation_time - 1e-9)
    chosen = dict.fromkeys(int(r) for r in search.rng.permutation(latest))
    for r in delaying_robots(search, list(chosen), 3 * size):
        chosen.setdefault(r)
    picked = list(chosen)[: max(1, int(math.ceil(0.7 * size)))]
    chosen = dict.fromkeys(picked)
    # partners of the chosen robots, the ones with the latest arrivals first (near in time)
    near = np.unique(np.concatenate([search.partners[r] for r in chosen] or [[]])).astype(int)
    near = [r for r in near[np.argsort(-plan.arrival[near], kind="stable")] if r not in chosen]
    for r in near[: max(0, size - len(chosen) - max(1, size // 5))]:
        chosen.setdefault(int(r))
    rest = np.setdiff1d(np.arange(n), list(chosen))
    extra = search.rng.permutation(rest)[: max(0, size - len(chosen))]
    for r in extra:
        chosen.setdefault(int(r))
    return np.array(list(chosen)[:size], dtype=np.int64)


def delaying_robots(search: ModelSearch, seeds: list[int], limit: int) -> list[int]:
    """Robots reached backwards from `seeds` along rows that hold with equality in the current
    plan (the critical paths that set their arrivals), nearest first."""
    model, plan = search.model, search.plan
    w = waits_from_schedule(model, plan.schedule)
    rows = model.rows
    chosen = plan.direction[rows.box] == rows.direction
    slack = w[rows.after] - w[rows.before] - rows.lag
    tight = chosen & (slack <= 1e-6)
    before, after = rows.before[tight], rows.after[tight]
    robot_of = model.var_robot
    # robot-level graph: robot of `after` is delayed by robot of `before`
    delayed_by: dict[int, set[int]] = {}
    for b, a in zip(robot_of[before].tolist(), robot_of[after].tolist(), strict=True):
        if a != b:
            delayed_by.setdefault(a, set()).add(b)
    order: list[int] = []
    seen = set(seeds)
    frontier = list(seeds)
    while frontier and len(order) < limit:
        nxt = []
        for r in frontier:
            for q in sorted(delayed_by.get(r, ())):
                if q not in seen:
                    seen.add(q)
                    order.append(q)
                    nxt.append(q)
        frontier = nxt
    return order


def merge_traces(first, second):
    """Two (time, best R_A) traces as one, keeping only improvements."""
    merged = []
    for when, value in sorted([*first, *second]):
        if not merged or value < merged[-1][1]:
            merged.append((when, value))
    return merged
