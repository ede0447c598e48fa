"""What both exact planners do around their solver: heuristic, horizon, retiming, honest results.

1. Flags: a box (or tie group) forced both ways proves infeasibility; report it at once.
2. Heuristic: the warm-start planner `heuristic` (a planner object; the registry's `milp` and
   `cpsat` take stsf-1, built from its name) runs on the same Problem and clock (its time is
   part of R_C). If it finds no plan, `sequential` is tried (always feasible on an acyclic
   precedence graph); with neither, the model uses the safe horizon (milp/model.py) and starts
   cold, so an infeasibility the solver then proves is real.
3. Retiming: the heuristic plan fixes an order per box; the earliest schedule of that order
   (longest paths) is feasible and never later, usually much earlier. Its R_A is the
   horizon (big-M) and it is the warm start.
4. The back end solves the model and returns its orders; they are retimed the same way, which
   removes solver tolerances (HiGHS's 1e-6) and tick rounding (CP-SAT) from the plan. The
   schedule is re-checked box by box before it is returned; if that ever failed, the retimed
   heuristic plan is returned instead and `stats["fallback"]` says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..planners.base import Clock, Halt, Planner, PlanResult, Status, Termination
from ..planners.problem import Problem
from ..planners.sequential import SequentialPlanner
from ..planners.stopping import Progress, check_stop, rt_halt
from ..planners.timing import violated_boxes
from .model import (
    FREE,
    DisjunctiveModel,
    ProvenInfeasible,
    directions_from_waits,
    earliest_schedule,
    horizon_from_actuation_time,
    infeasibility_from_flags,
    waits_from_schedule,
)

BOX_TOLERANCE = 1e-9  # s: violated_boxes tolerance for returned plans
ORDER_TOLERANCE = 1e-6  # s: reading an order off a solver's (toleranced) waits
POSTPROCESS_RESERVE = 0.05  # s kept back from the solver for retiming and realizing
RT_POLL_SECONDS = 0.02  # how often the rt rule is asked during a search

Stats = dict[str, Any]  # a run's statistics (PlanResult.stats), filled as it goes


@dataclass
class Incumbent:
    """A verified-by-boxes schedule and where it came from."""

    schedule: list[np.ndarray]
    actuation_time: float
    source: str


@dataclass
class SolverOutcome:
    """What a back end reports about one solve."""

    status: str  # the back end's own status name
    proven_optimal: bool = False
    proven_infeasible: bool = False
    time_limit_hit: bool = False
    stopped: bool = False  # the stopping rule (stop="rt") ended the search
    directions: np.ndarray | None = None  # order per box of its best solution
    waits: np.ndarray | None = None  # its kept waits, seconds (to recover an order)
    objective: float | None = None  # its incumbent R_A, seconds
    bound: float | None = None  # proven lower bound on the continuous R_A, seconds
    stats: dict[str, Any] = field(default_factory=dict)


class Trace:
    """Anytime trace: (wall seconds since plan start, best R_A so far), improvements only; with
    the stopping rule `stop` ("limit" or "rt", planners/stopping.py) that the back end asks."""

    def __init__(self, clock: Clock, stop: str = "limit", lower_bound: float = 0.0) -> None:
        self.clock = clock
        self.points: list[tuple[float, float]] = []
        self.stop = stop
        self.progress = Progress(lower_bound=lower_bound)
        self.halt: Halt | None = None  # why the rule stopped the solver

    def record(self, actuation_time: float, at: float | None = None) -> None:
        when = self.clock.elapsed() if at is None else at
        if not self.points or actuation_time < self.points[-1][1]:
            self.points.append((when, float(actuation_time)))
        self.progress.record(when, float(actuation_time))

    def raise_bound(self, bound: float | None) -> None:
        self.progress.raise_bound(bound)

    def should_stop(self, piece: float) -> bool:
        """The `rt` rule, asked every `piece` seconds of search; never stops under `limit`."""
        if self.stop != "rt" or self.halt is not None:
            return self.halt is not None
        self.halt = rt_halt(self.progress, self.clock.elapsed(), piece)
        return self.halt is not None


def _name_of(planner: Planner | None) -> str | None:
    """A warm start's name in the stats: its registry name, else its class's name."""
    if planner is None:
        return None
    return planner.name or type(planner).__name__


@dataclass(kw_only=True, eq=False)
class ExactPlanner(Planner):
    """Shared driver of the MILP and CP-SAT planners; back ends implement `solve_model`."""

    exact = True
    solver_name = ""
    stop_rules = ("limit", "rt")  # limit: to the time limit or a proof; rt: planners/stopping.py

    gap: float | None = 1e-4
    heuristic: Planner | None = None  # the warm start (module docstring, step 2)
    tie_boxes: bool = True
    verbose: bool = False
    stop: str = "limit"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_stop(self.stop, self.stop_rules)
        if self.gap is not None and not self.gap >= 0:
            raise ValueError(f"gap must be >= 0 or None, got {self.gap!r}")
        if self.heuristic is not None and not isinstance(self.heuristic, Planner):
            raise ValueError(f"heuristic must be a planner (or None), got {self.heuristic!r}")
        self.tie_boxes = bool(self.tie_boxes)
        self.verbose = bool(self.verbose)

    # ------------------------------------------------------------------ back-end interface

    def solver_version(self) -> str:
        raise NotImplementedError

    def solve_model(
        self, model: DisjunctiveModel, incumbent: Incumbent | None, trace: Trace, stats: Stats
    ) -> SolverOutcome:
        """Solve `model` within `trace.clock.remaining()`; record incumbents in `trace`."""
        raise NotImplementedError

    def horizon(self, problem: Problem, incumbent: Incumbent) -> float:
        """Makespan bound of the model given the (retimed) incumbent."""
        return horizon_from_actuation_time(incumbent.actuation_time)

    # ------------------------------------------------------------------ the driver

    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        return self._solve(problem, clock, None)

    def solve_from(
        self,
        problem: Problem,
        clock: Clock,
        schedule: list[np.ndarray],
        explore_gap: float | None = None,
    ) -> PlanResult:
        """Like `solve`, with `schedule` (a box-feasible ideal schedule another planner found on
        the same clock) as the warm start and horizon instead of running the heuristic;
        `explore_gap` is the caller's run's gap for the stopping rule's exploration budget."""
        return self._solve(problem, clock, schedule, explore_gap)

    def _solve(
        self,
        problem: Problem,
        clock: Clock,
        given: list[np.ndarray] | None,
        explore_gap: float | None = None,
    ) -> PlanResult:
        stats: dict[str, Any] = {
            "boxes": problem.conflicts.n_boxes,
            "solver": self.solver_name,
            "solver_version": self.solver_version(),
            "tie_boxes": self.tie_boxes,
            "threads": self.threads,
            "gap_limit": self.gap,
        }
        trace = Trace(clock, self.stop, problem.instance.static_bound())
        trace.progress.explore_gap = explore_gap
        trace.progress.guaranteed_exploration = True
        stats["stop"] = self.stop
        reason = infeasibility_from_flags(problem, self.tie_boxes)
        if reason:
            stats["infeasible_by"] = "flags"
            return PlanResult(Status.INFEASIBLE, Termination.PROVEN, stats=stats, message=reason)

        if given is None:
            incumbent = self._heuristic_incumbent(problem, clock, trace, stats)
        else:
            stats["heuristic"] = stats["heuristic_used"] = "given"
            actuation_time = problem.actuation_time(given)
            trace.record(actuation_time)
            incumbent = self._retimed(
                problem, Incumbent(given, actuation_time, "given"), trace, stats
            )
        t0 = clock.elapsed()
        try:
            model = self._final_model(problem, incumbent, stats)
        except ProvenInfeasible as exc:
            if incumbent is not None:  # the incumbent fits its own horizon: numerical trouble
                stats["fallback"] = f"model build failed despite a known plan: {exc}"
                return _incumbent_result(problem, incumbent, trace, stats)
            stats["infeasible_by"] = "safe horizon"
            return PlanResult(Status.INFEASIBLE, Termination.PROVEN, stats=stats, message=str(exc))
        stats.update(_model_stats(model))
        stats["model_build_seconds"] = clock.elapsed() - t0
        trace.raise_bound(model.lower_bound)
        if clock.remaining() <= POSTPROCESS_RESERVE:
            outcome = SolverOutcome(status="not run: no time left", time_limit_hit=True)
            stats["solver_seconds"] = 0.0
        elif trace.should_stop(RT_POLL_SECONDS):  # e.g. the heuristic already met the bound
            outcome = SolverOutcome(status=f"not run: {trace.halt}")
            stats["solver_seconds"] = 0.0
        else:
            t1 = clock.elapsed()
            outcome = self.solve_model(model, incumbent, trace, stats)
            # the back end's own model construction is building, not solving
            backend_build = stats.get("backend_build_seconds", 0.0)
            stats["model_build_seconds"] += backend_build
            stats["solver_seconds"] = clock.elapsed() - t1 - backend_build
        if trace.halt is not None:
            stats["halt"] = trace.halt
            if trace.progress.proven_optimal():  # R_A meets a proven lower bound
                outcome.proven_optimal = True
                outcome.bound = max(outcome.bound or 0.0, trace.progress.lower_bound)
            else:
                outcome.stopped = not outcome.proven_optimal
        return self._result(model, incumbent, outcome, trace, stats)

    def _heuristic_incumbent(
        self, problem: Problem, clock: Clock, trace: Trace, stats: dict[str, Any]
    ) -> Incumbent | None:
        """The heuristic's plan (or sequential's), retimed to the earliest schedule of its order."""
        heuristics: list[Planner] = [] if self.heuristic is None else [self.heuristic]
        if heuristics and not isinstance(self.heuristic, SequentialPlanner):
            heuristics.append(SequentialPlanner())  # always schedules an acyclic instance
        stats["heuristic"] = _name_of(self.heuristic)
        for heuristic in heuristics:
            name = _name_of(heuristic)
            t0 = clock.elapsed()
            result = heuristic.solve(problem, clock)
            stats.setdefault("heuristic_seconds", 0.0)
            stats["heuristic_seconds"] += clock.elapsed() - t0
            schedule = result.schedule
            if schedule is None or not result.status.has_plan:
                stats.setdefault("heuristic_failures", []).append(
                    f"{name}: {result.status.value} {result.message}".strip()
                )
                continue
            if len(violated_boxes(problem.conflicts, problem.timing, schedule, BOX_TOLERANCE)):
                stats.setdefault("heuristic_failures", []).append(
                    f"{name}: its schedule breaks boxes of the model"
                )
                continue
            actuation_time = problem.actuation_time(schedule)
            stats["heuristic_used"] = name
            stats["heuristic_R_A"] = actuation_time
            trace.record(actuation_time)
            return self._retimed(problem, Incumbent(schedule, actuation_time, name), trace, stats)
        stats["heuristic_used"] = None
        return None

    def _retimed(
        self, problem: Problem, incumbent: Incumbent, trace: Trace, stats: dict[str, Any]
    ) -> Incumbent:
        try:
            model = DisjunctiveModel.build(
                problem, horizon_from_actuation_time(incumbent.actuation_time), self.tie_boxes
            )
        except ProvenInfeasible:  # cannot hold for a plan that fits its own horizon
            return incumbent
        schedule = _retime_schedule(model, waits_from_schedule(model, incumbent.schedule))
        if schedule is None:
            return incumbent
        actuation_time = problem.actuation_time(schedule)
        stats["retimed_heuristic_R_A"] = actuation_time
        if (
            actuation_time >= incumbent.actuation_time
        ):  # already the earliest schedule of its orders
            return incumbent
        trace.record(actuation_time)
        return Incumbent(schedule, actuation_time, incumbent.source + " retimed")

    def _final_model(
        self, problem: Problem, incumbent: Incumbent | None, stats: dict[str, Any]
    ) -> DisjunctiveModel:
        horizon = None if incumbent is None else self.horizon(problem, incumbent)
        model = DisjunctiveModel.build(problem, horizon, self.tie_boxes)
        stats["horizon"] = model.horizon
        stats["horizon_source"] = "safe" if incumbent is None else incumbent.source
        return model

    def _result(
        self,
        model: DisjunctiveModel,
        incumbent: Incumbent | None,
        outcome: SolverOutcome,
        trace: Trace,
        stats: dict[str, Any],
    ) -> PlanResult:
        problem = model.problem
        stats["solver_status"] = outcome.status
        stats.update(outcome.stats)
        if outcome.proven_infeasible:
            if incumbent is None:
                return PlanResult(
                    Status.INFEASIBLE,
                    Termination.PROVEN,
                    stats=stats,
                    trace=trace.points,
                    message=f"{self.solver_name} proved the model infeasible",
                )
            stats["fallback"] = f"{self.solver_name} claimed infeasible despite a known plan"

        solved = self._solver_schedule(model, outcome, stats)
        best = incumbent
        if solved is not None and (best is None or solved.actuation_time <= best.actuation_time):
            best = solved
        if best is None:
            return PlanResult(
                Status.NO_SOLUTION,
                Termination.TIME_LIMIT if outcome.time_limit_hit else Termination.FAILED,
                stats=stats,
                trace=trace.points,
                message=f"{self.solver_name} found no schedule ({outcome.status})",
            )
        trace.record(best.actuation_time)
        bound = model.lower_bound
        if outcome.bound is not None and math.isfinite(outcome.bound):
            bound = max(bound, outcome.bound)
        bound = min(bound, best.actuation_time)  # a tolerance above R_A is the solver's noise
        # "optimal" is the solver's proof (within its gap) for a plan at least as good as its own
        optimal = outcome.proven_optimal and (
            outcome.objective is None
            or best.actuation_time <= horizon_from_actuation_time(outcome.objective)
        )
        stats["R_A_solver"] = outcome.objective
        stats["gap"] = (
            (best.actuation_time - bound) / best.actuation_time if best.actuation_time > 0 else 0.0
        )
        stats["plan_source"] = best.source
        if optimal:
            status, termination = Status.OPTIMAL, Termination.PROVEN
        else:
            status = Status.FEASIBLE
            if outcome.stopped:
                termination = Termination.STOPPED
            elif outcome.time_limit_hit:
                termination = Termination.TIME_LIMIT
            else:
                termination = Termination.ERROR
        return PlanResult(
            status,
            termination,
            trajectories=problem.realize(best.schedule),
            lower_bound=bound,
            stats=stats,
            trace=trace.points,
            message=""
            if optimal or outcome.time_limit_hit or outcome.stopped
            else f"solver: {outcome.status}",
            schedule=best.schedule,
        )

    def _solver_schedule(
        self, model: DisjunctiveModel, outcome: SolverOutcome, stats: dict[str, Any]
    ) -> Incumbent | None:
        """The solver's orders retimed exactly; None (and why in stats) if unusable."""
        candidates = []
        if outcome.directions is not None:
            candidates.append(outcome.directions)
        if outcome.waits is not None:
            candidates.append(directions_from_waits(model, outcome.waits, ORDER_TOLERANCE))
        if not candidates:
            return None
        for direction in candidates:
            if direction is None or np.any(direction == FREE):
                continue
            schedule = earliest_schedule(model, direction, BOX_TOLERANCE)
            if schedule is not None:
                return Incumbent(schedule, model.problem.actuation_time(schedule), self.solver_name)
        stats["fallback"] = f"the {self.solver_name} solution could not be retimed into a plan"
        return None


def _incumbent_result(
    problem: Problem, incumbent: Incumbent, trace: Trace, stats: dict[str, Any]
) -> PlanResult:
    trace.record(incumbent.actuation_time)
    stats["plan_source"] = incumbent.source
    return PlanResult(
        Status.FEASIBLE,
        Termination.ERROR,
        trajectories=problem.realize(incumbent.schedule),
        lower_bound=problem.instance.static_bound(),
        stats=stats,
        trace=trace.points,
        message=stats.get("fallback", ""),
        schedule=incumbent.schedule,
    )


def _retime_schedule(model: DisjunctiveModel, w: np.ndarray) -> list[np.ndarray] | None:
    direction = directions_from_waits(model, w, BOX_TOLERANCE)
    if direction is None:
        return None
    return earliest_schedule(model, direction, BOX_TOLERANCE)


def _model_stats(model: DisjunctiveModel) -> dict[str, Any]:
    rows = model.rows
    conditional = int(np.sum(rows.decision >= 0))
    return {
        "variables": model.n_vars + model.n_decisions + 1,
        "binaries": model.n_decisions,
        "constraints": len(model.chain_before) + len(rows) + len(model.finish),
        "disjunction_rows": len(rows),
        "conditional_rows": conditional,
        **{f"model_{k}": v for k, v in model.stats.items()},
    }
