"""`cpsat`: the disjunctive model (milp/model.py) in OR-Tools CP-SAT, in integer ticks.

Waits are integers of `tick` seconds (1 ms by default). Every row constant (the lag of a box
order, a robot's no-wait finish) is rounded *up*, so any integer-feasible schedule is feasible
in the continuous model; the chains w[k+1] >= w[k] have no constant and need no rounding. A free
box is one Boolean per tie group with its two rows as enforcement-literal constraints.

Bound honesty. Rounding up makes the integer model a restriction, so its bound is not a bound
of the continuous model. From a continuous optimum w* (makespan M*) one gets an integer
solution w_int = ceil(w* / tick) + p, where p counts the rows on the longest path into each
wait: each row loses less than one tick to rounding and p pays it back, chains stay monotone.
So OPT_int <= M* / tick + P + 2 (P = most rows on any path, plus one tick each for the finish
constant and for rounding the wait), and the reported lower bound is

    max(model bound, tick * (CP-SAT bound - P - 2)),

with P <= min(#boxes, horizon / min row delta) (`rounding_path_bound`). `optimal` means
proven optimal for the tick model (within `gap`); the plan, retimed in continuous time, is
then within `stats["rounding_slack"]` of the continuous optimum. A smaller tick tightens it.
CP-SAT's parallel search is not deterministic: use threads=1 and a fixed seed to
reproduce a run.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np
from ortools.sat.python import cp_model

from stsf.planners.base import Clock
from stsf.planners.conflicts import DEFAULT_SLICE_FACTOR
from stsf.planners.problem import Problem

from .exact import (
    POSTPROCESS_RESERVE,
    RT_POLL_SECONDS,
    ExactPlanner,
    Incumbent,
    SolverOutcome,
    Trace,
)
from .model import (
    I_FIRST,
    J_FIRST,
    DisjunctiveModel,
    ProvenInfeasible,
    directions_from_waits,
    earliest_waits,
    horizon_from_makespan,
    rounding_path_bound,
    waits_from_schedule,
)

DEFAULT_TICK = 1e-3


def ticks_up(seconds: np.ndarray, tick: float) -> np.ndarray:
    """Smallest integers k with k * tick >= seconds (exactly, in floating point)."""
    k = np.ceil(np.asarray(seconds, dtype=float) / tick)
    k = k + (k * tick < seconds)
    return k.astype(np.int64)


class CPSATPlanner(ExactPlanner):
    """The disjunctive model in CP-SAT with integer ticks (DESIGN §9)."""

    name = "cpsat"
    requires = ("ortools",)
    solver_name = "cp-sat"

    def __init__(
        self,
        time_limit: float | None = None,
        threads: int = 1,
        slice_factor: float | None = DEFAULT_SLICE_FACTOR,
        gap: float | None = 1e-4,
        heuristic: str | None = "stsf-1",
        tie_boxes: bool = True,
        verbose: bool = False,
        tick: float = DEFAULT_TICK,
        seed: int = 0,
        stop: str = "limit",
        cpsat_params: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(
            time_limit, threads, slice_factor, gap, heuristic, tie_boxes, verbose, stop
        )
        if not tick > 0:
            raise ValueError(f"tick must be > 0, got {tick!r}")
        self.tick = float(tick)
        self.seed = int(seed)
        self.cpsat_params = dict(cpsat_params or {})
        probe = cp_model.CpSolver().parameters
        for key in self.cpsat_params:
            if not hasattr(probe, key):
                raise ValueError(f"cpsat_params: CP-SAT has no parameter {key!r}")

    def solver_version(self) -> str:
        import ortools

        return f"OR-Tools CP-SAT {ortools.__version__}"

    def horizon(self, problem: Problem, incumbent: Incumbent) -> float:
        """Large enough for the incumbent's order rescheduled in rounded-up ticks (the hint)."""
        try:
            probe = DisjunctiveModel.build(
                problem, horizon_from_makespan(incumbent.makespan), self.tie_boxes
            )
        except ProvenInfeasible:  # cannot hold for a plan within its own horizon
            return horizon_from_makespan(incumbent.makespan)
        hint = _tick_schedule(probe, incumbent, self.tick)
        if hint is None:
            return horizon_from_makespan(incumbent.makespan)
        ticks = int(np.max(ticks_up(probe.finish, self.tick) + hint[probe.last_var]))
        return horizon_from_makespan(max(incumbent.makespan, ticks * self.tick))

    def solve_model(
        self,
        model: DisjunctiveModel,
        incumbent: Incumbent | None,
        clock: Clock,
        trace: Trace,
        stats: dict[str, Any],
    ) -> SolverOutcome:
        t0 = clock.elapsed()
        tick_model = TickModel(model, self.tick)
        hinted = tick_model.add_hints(incumbent)
        stats["backend_build_seconds"] = clock.elapsed() - t0
        stats["tick"] = self.tick
        stats["hint"] = hinted

        solver = cp_model.CpSolver()
        params = solver.parameters
        params.num_workers = self.threads
        params.random_seed = self.seed
        params.log_search_progress = self.verbose
        if self.gap is not None:
            params.relative_gap_limit = self.gap
        for key, value in self.cpsat_params.items():
            setattr(params, key, value)
        limit = clock.remaining() - POSTPROCESS_RESERVE
        if math.isfinite(limit):
            params.max_time_in_seconds = max(limit, 0.0)
            stats["solver_time_limit"] = params.max_time_in_seconds
        callback = _TraceCallback(tick_model, trace)
        if trace.stop == "rt":  # the bound is what lets the rule stop at a proven optimum
            solver.best_bound_callback = lambda bound: trace.raise_bound(tick_model.bound(bound))
        with _RuleWatchdog(solver, trace):
            status = solver.solve(tick_model.cp, callback)
        return tick_model.outcome(solver, status, stats)


class TickModel:
    """The CP-SAT model of a DisjunctiveModel: integer waits, Booleans, rounded-up rows."""

    def __init__(self, model: DisjunctiveModel, tick: float) -> None:
        self.model, self.tick = model, tick
        rows = model.rows
        self.lag = ticks_up(model.lag, tick)  # (B, 2): every box order, for hints
        self.finish = ticks_up(model.finish, tick)
        wait_ub = np.floor(model.wait_ub / tick).astype(np.int64)  # stays within the horizon
        cp = cp_model.CpModel()
        w = [cp.new_int_var(0, int(u), "") for u in wait_ub]
        y = [cp.new_bool_var("") for _ in range(model.n_decisions)]
        # the tick model is a restriction, so its optimum is no lower than the continuous bound
        lower = max(int(self.finish.max()), int(math.floor(model.lower_bound / tick)))
        upper = max(lower, int(np.max(self.finish + wait_ub[model.last_var])))
        makespan = cp.new_int_var(lower, upper, "makespan")
        for a, b in zip(model.chain_after.tolist(), model.chain_before.tolist(), strict=True):
            cp.add(w[a] >= w[b])
        lags = self.lag[rows.box, rows.direction].tolist()
        for after, before, lag, decision, when in zip(
            rows.after.tolist(),
            rows.before.tolist(),
            lags,
            rows.decision.tolist(),
            rows.when.tolist(),
            strict=True,
        ):
            row = cp.add(w[after] - w[before] >= lag)
            if decision >= 0:
                row.only_enforce_if(y[decision] if when else ~y[decision])
        for last, finish in zip(model.last_var.tolist(), self.finish.tolist(), strict=True):
            cp.add(makespan >= w[last] + finish)
        cp.minimize(makespan)
        self.cp, self.w, self.y, self.makespan = cp, w, y, makespan
        self.last_w = [w[v] for v in model.last_var.tolist()]
        self._slack_rows: int | None = None

    def add_hints(self, incumbent: Incumbent | None) -> str:
        """Hint the incumbent's order, rescheduled in ticks (a complete feasible solution)."""
        if incumbent is None:
            return "none (no heuristic plan)"
        hint = _tick_schedule(self.model, incumbent, self.tick)
        if hint is None:
            return "none (the incumbent's order does not fit the tick model)"
        direction = directions_from_waits(
            self.model, waits_from_schedule(self.model, incumbent.schedule), 1e-9
        )
        for var, value in zip(self.w, hint.tolist(), strict=True):
            self.cp.add_hint(var, value)
        free = self.model.decision >= 0
        y_value = np.zeros(self.model.n_decisions, dtype=bool)
        y_value[self.model.decision[free]] = direction[free] == I_FIRST
        for var, value in zip(self.y, y_value.tolist(), strict=True):
            self.cp.add_hint(var, value)
        self.cp.add_hint(self.makespan, int(np.max(self.finish + hint[self.model.last_var])))
        return "complete"

    def bound(self, tick_bound: float) -> float:
        """A lower bound on the continuous makespan from a bound of the tick model (module
        docstring: lowered by the most rounding a path within the horizon can hold)."""
        if self._slack_rows is None:
            self._slack_rows = rounding_path_bound(self.model, self.model.horizon)
        return self.tick * (tick_bound - self._slack_rows - 2)

    def real_makespan(self, last_waits: list[int]) -> float:
        """R_A of a tick solution read as continuous departures c + tick * w."""
        return float(np.max(self.model.finish + self.tick * np.asarray(last_waits, dtype=float)))

    def outcome(self, solver, status, stats: dict[str, Any]) -> SolverOutcome:
        stats["cpsat_wall_seconds"] = solver.wall_time
        stats["cpsat_branches"] = solver.num_branches
        stats["cpsat_conflicts"] = solver.num_conflicts
        has_solution = status in (cp_model.OPTIMAL, cp_model.FEASIBLE)
        outcome = SolverOutcome(
            status=solver.status_name(status),
            proven_optimal=status == cp_model.OPTIMAL,
            proven_infeasible=status == cp_model.INFEASIBLE,
            time_limit_hit=status in (cp_model.FEASIBLE, cp_model.UNKNOWN),
        )
        if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE, cp_model.UNKNOWN):
            return outcome
        upper = solver.objective_value * self.tick if has_solution else self.model.horizon
        slack_rows = rounding_path_bound(self.model, upper)
        outcome.bound = self.tick * (solver.best_objective_bound - slack_rows - 2)
        stats["tick_bound"] = solver.best_objective_bound * self.tick
        stats["rounding_slack"] = self.tick * (slack_rows + 2)
        if not has_solution:
            return outcome
        values = np.asarray(solver.response_proto.solution, dtype=np.int64)
        w_ticks = values[[v.index for v in self.w]] if self.w else np.zeros(0, dtype=np.int64)
        y = values[[v.index for v in self.y]] if self.y else np.zeros(0, dtype=np.int64)
        direction = self.model.direction.copy()
        free = self.model.decision >= 0
        direction[free] = np.where(y[self.model.decision[free]] == 1, I_FIRST, J_FIRST)
        outcome.directions = direction
        outcome.waits = w_ticks * self.tick
        outcome.objective = self.real_makespan(w_ticks[self.model.last_var].tolist())
        stats["tick_objective"] = solver.objective_value * self.tick
        return outcome


def _tick_schedule(model: DisjunctiveModel, incumbent: Incumbent, tick: float) -> np.ndarray | None:
    """Integer waits of the incumbent's order: the earliest schedule with rounded-up rows."""
    direction = directions_from_waits(model, waits_from_schedule(model, incumbent.schedule), 1e-9)
    if direction is None:
        return None
    return earliest_waits(model, direction, ticks_up(model.lag, tick))


class _TraceCallback(cp_model.CpSolverSolutionCallback):
    """Records (wall time, continuous R_A) of every improving CP-SAT solution."""

    def __init__(self, tick_model: TickModel, trace: Trace) -> None:
        super().__init__()
        self.tick_model, self.trace = tick_model, trace

    def on_solution_callback(self) -> None:
        last = [self.value(v) for v in self.tick_model.last_w]
        self.trace.record(self.tick_model.real_makespan(last))
        if self.trace.stop == "rt":
            self.trace.raise_bound(self.tick_model.bound(self.best_objective_bound))
            if self.trace.should_stop(RT_POLL_SECONDS):
                self.stop_search()


class _RuleWatchdog:
    """Asks the stopping rule every RT_POLL_SECONDS while CP-SAT searches (it releases the GIL)
    and stops the search when the rule says so; does nothing under stop="limit"."""

    def __init__(self, solver: cp_model.CpSolver, trace: Trace) -> None:
        self.solver, self.trace = solver, trace
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> _RuleWatchdog:
        if self.trace.stop == "rt":
            self._thread = threading.Thread(target=self._watch, daemon=True)
            self._thread.start()
        return self

    def _watch(self) -> None:
        while not self._done.wait(RT_POLL_SECONDS):
            if self.trace.should_stop(RT_POLL_SECONDS):
                self.solver.stop_search()
                return

    def __exit__(self, *exc) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join()
