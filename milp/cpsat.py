"""`cpsat`: the disjunctive model (milp/model.py) in OR-Tools CP-SAT, in integer ticks.

Waits are integers of `tick` seconds (1 ms by default). Every row constant (the lag of a box
order, a robot's no-wait finish) is rounded *up*, so any integer-feasible schedule is feasible
in the continuous model; the chains w[k+1] >= w[k] have no constant and need no rounding. A free
box is one Boolean per tie group with its two rows as enforcement-literal constraints.

Bound honesty. Rounding up makes the integer model a restriction, so its bound is not a bound
of the continuous model. From a continuous optimum w* (R_A M*) one gets an integer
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
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from ortools.sat.python import cp_model

from ..planners.base import WORK_RATES, Clock
from ..planners.problem import Problem
from .exact import (
    POSTPROCESS_RESERVE,
    RT_POLL_SECONDS,
    ExactPlanner,
    Incumbent,
    SolverOutcome,
    Stats,
    Trace,
)
from .model import (
    I_FIRST,
    J_FIRST,
    DisjunctiveModel,
    ProvenInfeasible,
    directions_from_waits,
    earliest_waits,
    horizon_from_actuation_time,
    rounding_path_bound,
    waits_from_schedule,
)

DEFAULT_TICK = 1e-3
# Presolve and probing cost more than they save when the search starts from a complete feasible
# hint (DESIGN §9, CP-SAT from a hint): stsf-lns re-optimises with them off. So does the
# transitive closure of the precedences CP-SAT computes before its search (on
# random-32-32-10-a60's whole instance 0.6-1.5 s of a 0.25 s solve to the same optimum).
HINTED_PARAMS: dict[str, Any] = {
    "cp_model_presolve": False,
    "cp_model_probing_level": 0,
    "transitive_precedences_work_limit": 0,
}


def ticks_up(seconds: np.ndarray, tick: float) -> np.ndarray:
    """Smallest integers k with k * tick >= seconds (exactly, in floating point)."""
    k = np.ceil(np.asarray(seconds, dtype=float) / tick)
    k = k + (k * tick < seconds)
    return k.astype(np.int64)


def new_solver(
    threads: int,
    seed: int,
    time_limit: float | None = None,
    params: Mapping[str, Any] | None = None,
    gap: float | None = None,
    verbose: bool = False,
    work: bool = False,
) -> cp_model.CpSolver:
    """A CP-SAT solver with its parameters set (`params` by CP-SAT's own names, last). With
    `work` (a work clock) the time limit is one of CP-SAT's deterministic time, which does
    not depend on the machine's load (with one worker)."""
    solver = cp_model.CpSolver()
    p = solver.parameters
    p.num_workers = threads
    p.random_seed = seed
    p.log_search_progress = verbose
    if gap is not None:
        p.relative_gap_limit = gap
    if time_limit is not None and math.isfinite(time_limit) and work:
        p.max_deterministic_time = max(time_limit, 0.0) / WORK_RATES.cpsat_deterministic
    elif time_limit is not None and math.isfinite(time_limit):
        p.max_time_in_seconds = max(time_limit, 0.0)
    for key, value in (params or {}).items():
        setattr(p, key, value)
    return solver


def add_rows(
    cp: cp_model.CpModel,
    model: DisjunctiveModel,
    lag: np.ndarray,
    w: Mapping[int, Any],
    decision_var: Callable[[int], Any],
    fixed: np.ndarray | None = None,
) -> None:
    """The chains and rows of `model` as CP-SAT constraints over the integer waits `w` (variable
    index -> IntVar; `lag` the rounded-up row constants per box order). A variable missing from
    `w` is fixed at `fixed[v]` ticks: a row with both ends fixed already holds and is left out, a
    row with one fixed end becomes a bound on the other. The row of a free box is enforced by
    the Boolean `decision_var(d)` of its decision (its negation for the other order)."""

    def wait(v: int) -> Any:
        return w[v] if v in w else int(fixed[v])  # type: ignore[index]

    for a, b in zip(model.chain_after.tolist(), model.chain_before.tolist(), strict=True):
        if a in w or b in w:
            cp.add(wait(a) >= wait(b))
    rows = model.rows
    select = np.arange(len(rows.after))
    if fixed is not None:
        free = np.zeros(model.n_vars, dtype=bool)
        free[list(w)] = True
        select = np.flatnonzero(free[rows.after] | free[rows.before])
    row_lag = lag[rows.box[select], rows.direction[select]].tolist()
    for after, before, constant, decision, when in zip(
        rows.after[select].tolist(),
        rows.before[select].tolist(),
        row_lag,
        rows.decision[select].tolist(),
        rows.when[select].tolist(),
        strict=True,
    ):
        row = cp.add(wait(after) - wait(before) >= constant)
        if decision >= 0:
            y = decision_var(decision)
            row.only_enforce_if(y if when else ~y)


@dataclass(kw_only=True, eq=False)
class CPSATPlanner(ExactPlanner):
    """The disjunctive model in CP-SAT with integer ticks (DESIGN §9)."""

    name = "cpsat"
    requires = ("ortools",)
    solver_name = "cp-sat"

    tick: float = DEFAULT_TICK
    seed: int = 0
    cpsat_params: dict[str, Any] | None = None  # CP-SAT's own parameters, by name

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.tick > 0:
            raise ValueError(f"tick must be > 0, got {self.tick!r}")
        self.tick = float(self.tick)
        self.seed = int(self.seed)
        self.cpsat_params = dict(self.cpsat_params or {})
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
                problem, horizon_from_actuation_time(incumbent.actuation_time), self.tie_boxes
            )
        except ProvenInfeasible:  # cannot hold for a plan within its own horizon
            return horizon_from_actuation_time(incumbent.actuation_time)
        hint = _tick_schedule(probe, incumbent, self.tick)
        if hint is None:
            return horizon_from_actuation_time(incumbent.actuation_time)
        ticks = int(np.max(ticks_up(probe.finish, self.tick) + hint[probe.last_var]))
        return horizon_from_actuation_time(max(incumbent.actuation_time, ticks * self.tick))

    def solve_model(
        self, model: DisjunctiveModel, incumbent: Incumbent | None, trace: Trace, stats: Stats
    ) -> SolverOutcome:
        clock = trace.clock
        t0 = clock.elapsed()
        tick_model = TickModel(model, self.tick)
        hinted = tick_model.add_hints(incumbent)
        stats["backend_build_seconds"] = clock.elapsed() - t0
        stats["tick"] = self.tick
        stats["hint"] = hinted

        limit = clock.remaining() - POSTPROCESS_RESERVE
        solver = new_solver(
            self.threads,
            self.seed,
            limit,
            self.cpsat_params,
            self.gap,
            self.verbose,
            work=clock.counts_work,
        )
        if math.isfinite(limit):
            stats["solver_time_limit"] = max(limit, 0.0)
        callback = _TraceCallback(tick_model, trace)
        trace.progress.search_start = clock.elapsed()  # exploration starts with the search
        if trace.stop == "rt":  # the bound is what lets the rule stop at a proven optimum
            solver.best_bound_callback = lambda bound: trace.raise_bound(tick_model.bound(bound))
        with _RuleWatchdog(solver, trace):
            status = solver.solve(tick_model.cp, callback)
        callback.charge(solver.deterministic_time)
        return tick_model.outcome(solver, status, stats)


class TickModel:
    """The CP-SAT model of a DisjunctiveModel: integer waits, Booleans, rounded-up rows."""

    def __init__(self, model: DisjunctiveModel, tick: float) -> None:
        self.model, self.tick = model, tick
        self.lag = ticks_up(model.lag, tick)  # (B, 2): every box order, for hints
        self.finish = ticks_up(model.finish, tick)
        wait_ub = np.floor(model.wait_ub / tick).astype(np.int64)  # stays within the horizon
        cp = cp_model.CpModel()
        w = [cp.new_int_var(0, int(u), "") for u in wait_ub]
        y = [cp.new_bool_var("") for _ in range(model.n_decisions)]
        # the tick model is a restriction, so its optimum is no lower than the continuous bound
        lower = max(int(self.finish.max()), int(math.floor(model.lower_bound / tick)))
        upper = max(lower, int(np.max(self.finish + wait_ub[model.last_var])))
        actuation_time = cp.new_int_var(lower, upper, "R_A")
        add_rows(cp, model, self.lag, dict(enumerate(w)), y.__getitem__)
        for last, finish in zip(model.last_var.tolist(), self.finish.tolist(), strict=True):
            cp.add(actuation_time >= w[last] + finish)
        cp.minimize(actuation_time)
        self.cp, self.w, self.y, self.actuation_time = cp, w, y, actuation_time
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
        self.cp.add_hint(self.actuation_time, int(np.max(self.finish + hint[self.model.last_var])))
        return "complete"

    def bound(self, tick_bound: float) -> float:
        """A lower bound on the continuous R_A from a bound of the tick model (module
        docstring: lowered by the most rounding a path within the horizon can hold)."""
        if self._slack_rows is None:
            self._slack_rows = rounding_path_bound(self.model, self.model.horizon)
        return self.tick * (tick_bound - self._slack_rows - 2)

    def real_actuation_time(self, last_waits: list[int]) -> float:
        """R_A of a tick solution read as continuous departures c + tick * w."""
        return float(np.max(self.model.finish + self.tick * np.asarray(last_waits, dtype=float)))

    def outcome(self, solver, status, stats: dict[str, Any]) -> SolverOutcome:
        stats["cpsat_wall_seconds"] = solver.wall_time
        stats["cpsat_deterministic_time"] = solver.deterministic_time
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
        outcome.objective = self.real_actuation_time(w_ticks[self.model.last_var].tolist())
        stats["tick_objective"] = solver.objective_value * self.tick
        return outcome


class NeighbourhoodModel:
    """The CP-SAT model of the waits of the robots `free`, the others' waits fixed (stsf-lns).

    All waits start at the earliest tick schedule of the orders `direction` (rows rounded up);
    the fixed robots keep them, the free robots get them as a complete feasible hint. A row
    with one end fixed bounds the free end (`add_rows`: the integer model stays a restriction of
    the continuous one); the decision of a box between a free and a fixed robot stays a
    Boolean. R_A is at least every fixed robot's arrival; minimise it. `directions`
    reads the orders back; the caller retimes them exactly. `empty` when nothing is free (or
    the orders do not schedule).
    """

    def __init__(
        self, model: DisjunctiveModel, direction: np.ndarray, free: np.ndarray, tick: float
    ) -> None:
        self.model = model
        self.y: dict[int, Any] = {}
        self.empty = True
        n = model.problem.instance.n
        is_free = np.zeros(n, dtype=bool)
        is_free[free] = True
        var_free = is_free[model.var_robot]
        lag = ticks_up(model.lag, tick)
        finish = ticks_up(model.finish, tick)
        now = earliest_waits(model, direction, lag)
        if now is None or not var_free.any():
            return
        self.empty = False
        cp = self.cp = cp_model.CpModel()
        arrival = finish + now[model.last_var]
        upper = int(arrival.max())
        free_vars = np.flatnonzero(var_free)
        ub = upper - finish[model.var_robot[free_vars]]
        w = {
            int(v): cp.new_int_var(0, max(int(u), 0), "")
            for v, u in zip(free_vars, ub, strict=True)
        }

        def decision_var(d: int) -> Any:
            if d not in self.y:
                self.y[d] = cp.new_bool_var("")
            return self.y[d]

        add_rows(cp, model, lag, w, decision_var, fixed=now)
        fixed_latest = int(arrival[~is_free].max()) if (~is_free).any() else 0
        lower = max(fixed_latest, int(finish[is_free].max()))
        actuation_time = cp.new_int_var(lower, max(lower, upper), "R_A")
        for r in np.flatnonzero(is_free).tolist():
            cp.add(actuation_time >= w[int(model.last_var[r])] + int(finish[r]))
        cp.minimize(actuation_time)
        self.boxes_of_decision = _boxes_of_decisions(model, list(self.y))
        for v, var in w.items():
            cp.add_hint(var, int(now[v]))
        for d, var in self.y.items():
            cp.add_hint(var, bool(direction[self.boxes_of_decision[d][0]] == I_FIRST))
        cp.add_hint(actuation_time, max(lower, int(arrival[is_free].max())))

    def directions(self, solver: cp_model.CpSolver, direction: np.ndarray) -> np.ndarray:
        """`direction` with the solved decisions' boxes set to the solver's orders."""
        new = direction.copy()
        for decision, var in self.y.items():
            new[self.boxes_of_decision[decision]] = (
                I_FIRST if solver.boolean_value(var) else J_FIRST
            )
        return new


def _boxes_of_decisions(model: DisjunctiveModel, decisions: list[int]) -> dict[int, np.ndarray]:
    """The boxes of each decision in `decisions` (a tie group shares one)."""
    if not decisions:
        return {}
    boxes = np.flatnonzero(np.isin(model.decision, decisions))
    boxes = boxes[np.argsort(model.decision[boxes], kind="stable")]
    cuts = np.flatnonzero(np.diff(model.decision[boxes])) + 1
    return {int(model.decision[group[0]]): group for group in np.split(boxes, cuts)}


def charge_search(clock: Clock, solver: cp_model.CpSolver) -> None:
    """Charge a finished search's deterministic time to a work clock (a wall clock ignores it)."""
    clock.charge(WORK_RATES.cpsat_deterministic * solver.deterministic_time)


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
        self.charged = 0.0  # CP-SAT's deterministic time charged to a work clock so far

    def charge(self, deterministic_time: float) -> None:
        """Advance a work clock to CP-SAT's deterministic time (a wall clock ignores it)."""
        if deterministic_time > self.charged:
            rate = WORK_RATES.cpsat_deterministic
            self.trace.clock.charge(rate * (deterministic_time - self.charged))
            self.charged = deterministic_time

    def on_solution_callback(self) -> None:
        self.charge(self.deterministic_time)
        last = [self.value(v) for v in self.tick_model.last_w]
        self.trace.record(self.tick_model.real_actuation_time(last))
        if self.trace.stop == "rt":
            self.trace.raise_bound(self.tick_model.bound(self.best_objective_bound))
            if self.trace.should_stop(RT_POLL_SECONDS):
                self.stop_search()


class _RuleWatchdog:
    """Asks the stopping rule every RT_POLL_SECONDS while CP-SAT searches (it releases the GIL)
    and stops the search when the rule says so; does nothing under stop="limit", nor on a work
    clock (which only CP-SAT's solutions move: the rule is asked at each one)."""

    def __init__(self, solver: cp_model.CpSolver, trace: Trace) -> None:
        self.solver, self.trace = solver, trace
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> _RuleWatchdog:
        if self.trace.stop == "rt" and not self.trace.clock.counts_work:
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
