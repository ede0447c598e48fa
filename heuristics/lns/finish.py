"""How a run of `stsf-lns` turns into its result: a schedule into a plan (handover compaction
on maps, the last step of the phase list), bounds that hold beyond the box model, and the choice
between the search's plan and the plans it had to beat (a discrete plan, the route plan, a
hint)."""

from __future__ import annotations

import math

import numpy as np

from ...planners.base import (
    Clock,
    Halt,
    PlanResult,
    Status,
    Termination,
    invalid_schedule_result,
    termination_of,
)
from ...planners.instance import Instance
from ...planners.problem import Problem
from ...planners.stopping import Progress
from ...planners.trajectory import actuation_time
from ...planners.verify import verify
from ..compaction import compact


def scheduled_result(
    problem: Problem,
    schedule: list[np.ndarray],
    trace,
    stats: dict,
    halt: Halt | str,
    clock: Clock,
    compacts: bool,
    tol: float,
    progress: Progress | None = None,
) -> PlanResult:
    """The plan of a box-feasible schedule (`optimal` where it meets the best bound), handover
    compacted where `compacts`; a no-plan result if the schedule breaks a box."""
    invalid = invalid_schedule_result(problem, schedule, stats, "LNS", tol)
    if invalid is not None:
        return invalid
    stats["halt"] = halt
    bound = problem.instance.static_bound()
    if progress is not None:
        bound = max(bound, progress.lower_bound)
    actuation_time = problem.actuation_time(schedule)
    if actuation_time <= bound * (1 + 1e-9) + 1e-9:
        status, termination = Status.OPTIMAL, Termination.PROVEN
    else:
        status, termination = Status.FEASIBLE, termination_of(halt)
    result = PlanResult(
        status,
        termination,
        trajectories=problem.realize(schedule),
        lower_bound=min(bound, actuation_time),
        stats=stats,
        trace=trace,
        schedule=schedule,
    )
    return compacted(problem, result, clock) if compacts else result


def compacted(problem: Problem, result: PlanResult, clock: Clock) -> PlanResult:
    """The result after handover compaction (heuristics/compaction.py). The model's bounds (its
    orders, CP-SAT's proof) are bounds of the box model only: the static bound remains."""
    if not result.status.has_plan or result.schedule is None:
        return result
    schedule, result.stats["compaction"] = compact(problem, result.schedule, clock=clock)
    actuation_time = result.stats["compaction"]["R_A"]
    if schedule is not result.schedule:
        result.schedule = schedule
        result.trajectories = problem.realize(schedule)
        result.trace = [*result.trace, (clock.elapsed(), actuation_time)]
    bound = problem.instance.static_bound()
    result.lower_bound = min(bound, actuation_time)  # not the box model's bounds
    bounded_by(result, bound)
    return result


def compacted_actuation_time(
    problem: Problem, schedule: list[np.ndarray], compacts: bool, clock: Clock
) -> float:
    """R_A of `schedule` as `compacted` would return it (its rounds timed on `clock`)."""
    if not compacts:
        return problem.actuation_time(schedule)
    return compact(problem, schedule, clock=clock)[1]["R_A"]


def bounded_by(result: PlanResult, bound: float) -> None:
    """Lower the result's bound to `bound` (one that holds beyond the model the search proved
    things in); `optimal` only if R_A meets it."""
    result.lower_bound = bound if result.lower_bound is None else min(result.lower_bound, bound)
    actuation_time = result.actuation_time
    if actuation_time is not None and actuation_time > bound * (1 + 1e-9) + 1e-9:
        if result.status is Status.OPTIMAL:
            result.status = Status.FEASIBLE
        if result.termination is Termination.PROVEN:
            result.termination = Termination.CONVERGED


def followed(
    result: PlanResult, original: Instance, final: Instance, rerouting: bool
) -> PlanResult:
    """The result as the robots follow it: re-routed robots' trajectories carry their paths
    (`final` is the instance the plan was made on, `original` the one asked for); when paths
    may change, the bound (and so `optimal`) holds for any paths."""
    from ...planners.trajectory import Trajectory

    if final is not original:
        for k, (old, new) in enumerate(zip(original.robots, final.robots, strict=True)):
            t = result.trajectories[k] if result.trajectories else None
            if t is not None and t.path is None and new.path is not old.path:
                result.trajectories[k] = Trajectory(t.id, t.knots, new.path)
        result.stats["rerouted"] = [t.id for t in result.trajectories if t.path is not None]
    if rerouting and result.status.has_plan:
        bounded_by(result, original.straight_line_bound())
    return result


def earlier_plan(a: PlanResult | None, b: PlanResult | None) -> PlanResult | None:
    """The one of two candidate plans (either may be missing) that arrives first."""
    if a is None or b is None:
        return a if b is None else b
    return a if (a.actuation_time or math.inf) <= (b.actuation_time or math.inf) else b


def earlier(result: PlanResult, fallback: PlanResult | None) -> PlanResult:
    """The result, or `fallback` (a discrete or route plan) where that arrives no later."""
    if fallback is None or (result.actuation_time or math.inf) < fallback.actuation_time:
        return result
    fallback.stats["search_on_phase_0_paths"] = result.actuation_time
    return fallback


def no_later_than_hint(problem: Problem, result: PlanResult) -> PlanResult:
    """The result, or the hint itself where it arrives earlier and verifies: the search reads
    the hint's passing orders off its motion and retimes them, and a compacted hint (`stsf
    import mapf-plan --solution`) can end slightly before any retiming of what was read
    (LaCAM3's room-32-32-4 plan at 200 agents: 98.0 s executed, 98.4 s retimed)."""
    hint = problem.hint
    hint_end = actuation_time(hint or ())
    end = math.inf if hint_end is None else hint_end
    if hint is None or (result.actuation_time or math.inf) <= end + 1e-9:
        return result
    report = verify(problem.instance, hint)
    if not report.valid:
        return result
    stats = {**result.stats, "kept_hint": {"R_A_search": result.actuation_time}}
    return PlanResult(
        Status.FEASIBLE,
        Termination.CONVERGED,
        trajectories=list(hint),
        lower_bound=result.lower_bound,
        stats=stats,
        trace=result.trace,
    )
