"""`milp`: the disjunctive model (milp/model.py) as a big-M MILP in Pyomo, solved by HiGHS.

Variables: the kept waits w >= 0 (bounded by the horizon), one binary y per free decision
(y = 1: the box's robot i goes first) and R_A, M. Rows of a decided box are plain; the
two rows of a free box are relaxed by their own big-M when y points the other way.

HiGHS is reached through Pyomo's persistent interface (`pyomo.contrib.solver`, name "highs").
Pitfalls handled here (DESIGN §9):
- it raises on a time limit unless `raise_exception_on_nonoptimal_result=False`, and on a
  missing solution unless `load_solutions=False`; both are off, results are read explicitly;
- it has no gap field: the gap comes from `incumbent_objective` and `objective_bound`;
- HiGHS fixes its thread pool once per process; a later solve with another thread count
  would silently return `unknown`, so the global scheduler is reset when the count changes;
- HiGHS can overrun its time limit (long root separation rounds do not check it): the wall
  time is measured, not taken from HiGHS, and interrupt callbacks stop it where they can;
- the Pyomo interface (6.10) offers neither a MIP start nor a solution callback. Both go
  through the highspy object it holds after `set_instance` (`_solver_model`, with its column
  map): `setSolution` for the start and `cbMipImprovingSolution` for the anytime trace. If a
  Pyomo release renames them, the solve runs cold and the trace keeps only the heuristic's and
  the final incumbent (`stats["mip_start"]` says so).
"""

from __future__ import annotations

import logging
import math
from contextlib import contextmanager
from typing import Any

import highspy
import numpy as np
import pyomo
import pyomo.environ as pyo
from pyomo.contrib.solver.common.factory import SolverFactory
from pyomo.contrib.solver.common.results import SolutionStatus, TerminationCondition

from ..planners.base import WORK_RATES, Clock
from . import exact
from .exact import ExactPlanner, Incumbent, SolverOutcome, Stats, Trace
from .model import I_FIRST, J_FIRST, DisjunctiveModel, directions_from_waits, waits_from_schedule

# the model is built once and never edited: skip Pyomo's change detection before the solve
_NO_AUTO_UPDATES = {
    "check_for_new_or_removed_constraints": False,
    "check_for_new_or_removed_vars": False,
    "check_for_new_or_removed_params": False,
    "check_for_new_objective": False,
    "update_constraints": False,
    "update_vars": False,
    "update_parameters": False,
    "update_named_expressions": False,
    "update_objective": False,
}

_threads_of_process: int | None = None  # HiGHS's global scheduler, once started


class MILPPlanner(ExactPlanner):
    """Big-M MILP of the disjunctive model, HiGHS through Pyomo (DESIGN §9)."""

    name = "milp"
    requires = ("pyomo", "highspy")
    solver_name = "highs"

    def solver_version(self) -> str:
        v = (highspy.HIGHS_VERSION_MAJOR, highspy.HIGHS_VERSION_MINOR, highspy.HIGHS_VERSION_PATCH)
        return f"HiGHS {'.'.join(map(str, v))} via Pyomo {pyomo.version.version}"

    def solve_model(
        self, model: DisjunctiveModel, incumbent: Incumbent | None, trace: Trace, stats: Stats
    ) -> SolverOutcome:
        clock = trace.clock
        t0 = clock.elapsed()
        pyomo_model = build_pyomo_model(model)
        opt = SolverFactory("highs")
        opt.set_instance(pyomo_model)  # loads the rows into HiGHS (part of the build)
        stats["backend_build_seconds"] = clock.elapsed() - t0
        stats["mip_start"] = _give_mip_start(opt, pyomo_model, model, incumbent)
        work = _HighsWork(clock)
        _subscribe_trace(opt, trace, work)
        deadline = _Deadline(clock, trace, work)
        deadline.subscribe(opt)
        _use_thread_count(self.threads, stats)

        options: dict[str, Any] = {
            "threads": self.threads,
            "raise_exception_on_nonoptimal_result": False,
            "load_solutions": False,
            "auto_updates": _NO_AUTO_UPDATES,
            "tee": self.verbose,
        }
        if self.gap is not None:
            options["rel_gap"] = self.gap
        limit = clock.remaining() - exact.POSTPROCESS_RESERVE
        if math.isfinite(limit) and not clock.counts_work:  # a work clock: _Deadline's limit
            options["time_limit"] = max(limit, 0.0)
        stats["solver_time_limit"] = options.get("time_limit")
        with _quiet_about_interrupts():
            results = opt.solve(pyomo_model, **options)
        outcome = _outcome(results, pyomo_model, model, stats)
        if deadline.fired:
            outcome.time_limit_hit = True
            outcome.status = "interrupted at the time limit"
        elif trace.halt is not None:
            outcome.status = f"interrupted by the stopping rule ({trace.halt})"
        return outcome


def build_pyomo_model(model: DisjunctiveModel):
    """The Pyomo ConcreteModel of `model` (rules over plain lists: one Python expression per row)."""
    rows = model.rows
    m = pyo.ConcreteModel(name="stsf-disjunctive")
    wait_ub = model.wait_ub.tolist()
    m.w = pyo.Var(range(model.n_vars), bounds=lambda _, v: (0.0, wait_ub[v]))
    m.y = pyo.Var(range(model.n_decisions), domain=pyo.Binary)
    m.actuation_time = pyo.Var(bounds=(model.lower_bound, model.horizon))
    w, y = m.w, m.y

    chain_before, chain_after = model.chain_before.tolist(), model.chain_after.tolist()
    m.chain = pyo.Constraint(
        range(len(chain_before)), rule=lambda _, k: w[chain_after[k]] >= w[chain_before[k]]
    )

    before, after, lag = rows.before.tolist(), rows.after.tolist(), rows.lag.tolist()
    decision, when, big_m = rows.decision.tolist(), rows.when.tolist(), rows.big_m.tolist()

    def disjunction(_, k):
        gap = w[after[k]] - w[before[k]]
        if decision[k] < 0:
            return gap >= lag[k]
        if when[k]:  # holds when y = 1 ("i first"), relaxed by big-M when y = 0
            return gap - big_m[k] * y[decision[k]] >= lag[k] - big_m[k]
        return gap + big_m[k] * y[decision[k]] >= lag[k]

    m.disjunction = pyo.Constraint(range(len(before)), rule=disjunction)

    last, finish = model.last_var.tolist(), model.finish.tolist()
    m.arrival = pyo.Constraint(
        range(len(last)), rule=lambda _, r: m.actuation_time >= w[last[r]] + finish[r]
    )
    m.objective = pyo.Objective(expr=m.actuation_time, sense=pyo.minimize)
    return m


def _give_mip_start(opt, pyomo_model, model: DisjunctiveModel, incumbent: Incumbent | None) -> str:
    """Hand the incumbent to HiGHS as a MIP start; returns what happened."""
    if incumbent is None:
        return "none (no heuristic plan)"
    highs = getattr(opt, "_solver_model", None)
    columns = getattr(opt, "_pyomo_var_to_solver_var_map", None)
    if highs is None or columns is None:
        return "unavailable in this Pyomo version"
    w = waits_from_schedule(model, incumbent.schedule)
    direction = directions_from_waits(model, w, 1e-9)
    if direction is None:
        return "rejected: the incumbent breaks a box"
    values = np.zeros(highs.getNumCol())
    for v, var in pyomo_model.w.items():
        values[columns[id(var)]] = w[v]
    y_value = np.zeros(model.n_decisions)
    free = model.decision >= 0
    y_value[model.decision[free]] = direction[free] == I_FIRST
    for g, var in pyomo_model.y.items():
        values[columns[id(var)]] = y_value[g]
    values[columns[id(pyomo_model.actuation_time)]] = min(incumbent.actuation_time, model.horizon)
    start = highspy.HighsSolution()
    start.col_value = values.tolist()
    return "given" if highs.setSolution(start) == highspy.HighsStatus.kOk else "refused"


class _HighsWork:
    """Charges a work clock with HiGHS's simplex iterations as its callbacks report them (they
    come at the same points of a one-thread search whatever the machine's load)."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.iterations = 0

    def update(self, event) -> None:
        count = getattr(getattr(event, "data_out", None), "simplex_iteration_count", None)
        if self.clock.counts_work and count is not None and count > self.iterations:
            self.clock.charge(WORK_RATES.lp_iteration * (count - self.iterations))
            self.iterations = int(count)


def _subscribe_trace(opt, trace: Trace, work: _HighsWork) -> None:
    highs = getattr(opt, "_solver_model", None)
    if highs is None or not hasattr(highs, "cbMipImprovingSolution"):
        return  # trace keeps the heuristic's and the final incumbent only

    def on_improving_solution(event) -> None:
        work.update(event)
        trace.record(float(event.data_out.objective_function_value))

    highs.cbMipImprovingSolution.subscribe(on_improving_solution)


class _Deadline:
    """Backstop for HiGHS's own time limit: the simplex, IPM and MIP interrupt callbacks stop it
    once only the post-processing reserve is left. Neither reaches into HiGHS's root cut
    separation, which on the largest models (80 crossing robots: ~30k cuts per round) overran
    a 56 s limit by ~5 s; that overrun is measured into R_C, never hidden. Under stop="rt" the
    MIP interrupt callback also feeds HiGHS's dual bound to the stopping rule and asks it (at
    most every RT_POLL_SECONDS) whether to go on."""

    def __init__(self, clock: Clock, trace: Trace, work: _HighsWork) -> None:
        self.clock, self.trace, self.work = clock, trace, work
        self.fired = False
        self._asked = -math.inf

    def subscribe(self, opt) -> None:
        highs = getattr(opt, "_solver_model", None)
        rule = self.trace.stop == "rt"
        if highs is None or not (rule or math.isfinite(self.clock.remaining())):
            return
        for name in ("cbSimplexInterrupt", "cbIpmInterrupt", "cbMipInterrupt"):
            event = getattr(highs, name, None)
            if event is not None:
                event.subscribe(self.check)

    def check(self, event) -> None:
        self.work.update(event)
        if self.clock.remaining() <= exact.POSTPROCESS_RESERVE:
            self.fired = True
            event.interrupt()
            return
        if self.trace.stop != "rt":
            return
        now = self.clock.elapsed()
        if now - self._asked < exact.RT_POLL_SECONDS:
            return
        self._asked = now
        bound = getattr(getattr(event, "data_out", None), "mip_dual_bound", None)
        if bound is not None and math.isfinite(bound):
            self.trace.raise_bound(float(bound))
        if self.trace.should_stop(exact.RT_POLL_SECONDS):
            event.interrupt()


class _DropInterruptWarning(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "kInterrupt" not in record.getMessage()


@contextmanager
def _quiet_about_interrupts():
    """Pyomo 6.10 warns about HiGHS's (expected) interrupt status; we report it ourselves."""
    logger = logging.getLogger("pyomo.contrib.solver.solvers.highs")
    quiet = _DropInterruptWarning()
    logger.addFilter(quiet)
    try:
        yield
    finally:
        logger.removeFilter(quiet)


def _use_thread_count(threads: int, stats: dict[str, Any]) -> None:
    """Restart HiGHS's global scheduler if this process started it with another count."""
    global _threads_of_process
    if _threads_of_process is not None and _threads_of_process != threads:
        highspy.Highs.resetGlobalScheduler(True)
        stats["highs_scheduler_reset"] = f"{_threads_of_process} -> {threads} threads"
    _threads_of_process = threads


def _outcome(results, pyomo_model, model: DisjunctiveModel, stats: dict[str, Any]) -> SolverOutcome:
    tc = results.termination_condition
    stats["highs_wall_seconds"] = results.timing_info.wall_time
    stats["highs_run_seconds"] = getattr(results.timing_info, "highs_time", None)
    stats["mip_nodes"] = getattr(results.extra_info, "mip_node_count", None)
    log = results.solver_log or ""
    if "MIP start solution is feasible" in log:
        stats["mip_start"] = "accepted"
    elif stats.get("mip_start") == "given" and "MIP start solution is infeasible" in log:
        stats["mip_start"] = "given, judged infeasible by HiGHS"
    outcome = SolverOutcome(
        status=tc.name,
        proven_optimal=tc == TerminationCondition.convergenceCriteriaSatisfied,
        # the model is bounded (M >= its lower bound): "infeasible or unbounded" is infeasible
        proven_infeasible=tc
        in (TerminationCondition.provenInfeasible, TerminationCondition.infeasibleOrUnbounded),
        time_limit_hit=tc == TerminationCondition.maxTimeLimit,
        objective=results.incumbent_objective,
        bound=results.objective_bound,
    )
    if results.solution_status in (SolutionStatus.feasible, SolutionStatus.optimal):
        values = results.solution_loader.get_vars()
        w = np.array([values[pyomo_model.w[v]] for v in range(model.n_vars)])
        y = np.array([values[pyomo_model.y[g]] for g in range(model.n_decisions)])
        outcome.waits = w
        outcome.directions = _directions_from_binaries(model, y)
    return outcome


def _directions_from_binaries(model: DisjunctiveModel, y: np.ndarray) -> np.ndarray:
    direction = model.direction.copy()
    free = model.decision >= 0
    direction[free] = np.where(y[model.decision[free]] > 0.5, I_FIRST, J_FIRST)
    return direction
