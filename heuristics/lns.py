"""`stsf-lns`: large-neighbourhood search on top of STSF, the toolkit's recommended planner.

It starts from `stsf-1`'s plan and improves it anytime. Every step (a *move*) frees the schedules
of a neighbourhood of robots, re-optimises them with every other robot fixed, and keeps the new
plan when R_A does not get worse (ties are kept only when they lower the sum of arrivals, so the
search drifts on plateaus without cycling). Two operators, one per neighbourhood size:

- `evolve`: the paper's ordering evolution, one STSF iteration (B_max raised above H(B_max), PTS
  replans from the first changed position): a large neighbourhood re-optimised by PTS on a new
  ordering. It is what makes `stsf-n` strong on the paper family, and it runs until one of the
  paper's halting properties ends it.
- `cpsat`: a small neighbourhood -- the robots that set R_A, the robots whose windows delay them
  (backwards along the tight rows of the disjunctive model), robots near them in space and time
  (shared boxes), and a random share -- solved exactly by CP-SAT on the shared disjunctive model
  (milp/model.py) with the other robots' schedules as constants.

Before any move, it runs `stsf-n` itself (phase 0: the ordering evolution on PTS's plans to its
Lemma-1 stop, no model built). Under `rt`, what follows is loss-capped (`loss_cap`,
planners/stopping.LossGuard): a piece starts only while the computation since then stays within
that share of phase 0's R_T plus what R_A has fallen since, so the search never ends more than
that share above `stsf-n`'s R_T by what it found nothing with. On a crowded map whose paths may
change, a discrete MAPF plan comes first (phase 0b), and phase 0 then runs only while Lemma 1
predicts a drop below it.

Every candidate plan is *retimed*: its order per box is kept and every robot is moved to the
earliest schedule of those orders (longest paths in the model), which is feasible and never
later. Operators are chosen by their measured improvement per second (adaptive weights), the
neighbourhood sizes adapt to what succeeds (grow after a success or a quick proof, shrink after a
time-out), and the run ends by the stopping rule (`stop`, default `rt`: planners/stopping.py).
When the whole instance is small enough (`whole_decisions`), the neighbourhood is the whole
instance: the result is CP-SAT's own, hinted by `stsf-1` and stopped by the same rule.
Every plan returned goes through the same realizer and the box check; the harness verifies it.

Layering: this module builds on the hub and on `stsf.milp` (the shared model and the CP-SAT
back end); `stsf.milp` never imports `stsf.heuristics`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ortools.sat.python import cp_model

from ..milp.cpsat import HINTED_PARAMS, CPSATPlanner, NeighbourhoodModel, new_solver
from ..milp.model import (
    DisjunctiveModel,
    ProvenInfeasible,
    directions_from_waits,
    earliest_schedule,
    horizon_from_actuation_time,
    order_bound,
    waits_from_schedule,
)
from ..milp.orders import schedule_of_motion
from ..paths.grid import path_length
from ..paths.planning import DEFAULT_MODE
from ..planners.base import (
    Clock,
    Halt,
    Planner,
    PlanResult,
    Solution,
    Status,
    Termination,
    invalid_schedule_result,
)
from ..planners.conflicts import DEFAULT_SLICE_FACTOR
from ..planners.instance import Instance
from ..planners.problem import Problem
from ..planners.stopping import (
    LossGuard,
    Progress,
    check_stop,
    lemma1_predicts_gain,
    rt_decision,
)
from ..planners.trajectory import Trajectory
from ..planners.verify import verify
from .airspace import airspace_plan
from .compaction import compact
from .lockstep import in_lockstep
from .ordering import default_iteration_cap, evolve, initial_order, repair
from .pts import PTS
from .reroute import DiscreteRoutes, Router, discrete_routes, orders_kept, reroute, reroute_all

BOX_TOLERANCE = 1e-9
TIE_TOLERANCE = 1e-9  # relative: R_A within this counts as "not worse"
OPERATORS = ("evolve", "cpsat")
REROUTE_TRIES = 3  # batches of robots a re-routing phase tries in a row without a gain
# stop=rt: after stsf-n's own run (phase 0) the later phases lose at most this share of its R_T
# (half the 0.5 % that issue 14 allows: the other half is timing noise between two runs)
DEFAULT_LOSS_CAP = 0.0025
# Where paths may change, phase 0 waits for its next gain at most as long as it took to the
# last one, and at least this long (s)
PHASE_0_PATIENCE = 1.0
CPSAT_SECONDS_PER_ELEMENT = 2e-5  # building a CP-SAT model (`cpsat_build_seconds`)
# Discrete MAPF plans on maps (phase 0b): tried when phase 0's R_A is at least DISCRETE_TRIGGER x
# the static bound, refined for DISCRETE_SHARE of the gap, at most DISCRETE_SECONDS (also the
# refinement of the plan that replaces paths with a precedence cycle).
DISCRETE_TRIGGER = 1.5
# ... and from DISCRETE_TRIGGER_DENSE x (stsf-1's R_A, before phase 0) where the robots cover at
# least DENSE_SHARE of the free cells: there stepping aside pays even near the bound
# (room-32-32-4 at 50 agents, 7 % of the cells, R_A 1.07-1.35 x the bound: 68.7 -> 51.0 s on
# scenario 1), while on a sparse map new routes for the paths do better (warehouse at 200
# agents, 3.5 %: 178.5 s re-routed against 199.5 s on a discrete plan's paths, scenario 5)
DISCRETE_TRIGGER_DENSE = 1.1
DENSE_SHARE = 0.05
DISCRETE_SHARE = 0.05
DISCRETE_SECONDS = 3.0
DISCRETE_START = "discrete MAPF plan (LaCAM, refined)"
# A discrete plan below this share of phase 0's plan compacted is the result at once; above it
# the search on phase 0's paths goes on, judged against the discrete plan, and the earlier of
# the two is returned (empty-16-16 at 50 agents, scenario 3: phase 0 compacted 24.5 s, the
# discrete plan 23.0 s, the search 20.2 s). The search can gain more (random-64-64-20 at 200
# agents, scenario 4: 120.6 -> 94.8 s against the discrete plan's 97.0 s), but below 0.9 it
# mostly searched in vain for longer than the discrete plan took (random-64-64-20 at 300,
# scenario 1: 17.8 s of R_C for no gain on 113.0 s, against 6.8 s).
DISCRETE_CLEAR = 0.9
DISCRETE_SEARCH_SECONDS = 30.0  # LaCAM's search where no other plan exists (then: no plan)


@dataclass
class Plan:
    """A box-feasible schedule with its orders and the numbers the search compares."""

    schedule: list[np.ndarray]
    direction: np.ndarray
    arrival: np.ndarray  # real arrival per robot
    actuation_time: float
    total: float  # sum of arrivals (tie-break)

    def better_than(self, other: Plan) -> bool:
        slack = TIE_TOLERANCE * max(1.0, other.actuation_time)
        if self.actuation_time < other.actuation_time - slack:
            return True
        return (
            self.actuation_time <= other.actuation_time + slack and self.total < other.total - slack
        )


@dataclass
class OperatorStats:
    weight: float = 0.0  # smoothed R_A gain per second
    moves: int = 0
    accepted: int = 0
    improved: int = 0
    seconds: float = 0.0
    gain: float = 0.0
    first_move_seconds: float = 0.0  # what a first move is expected to cost (the loss cap)

    @property
    def expected_seconds(self) -> float:
        """The mean cost of a move so far; `first_move_seconds` before the first."""
        return self.seconds / self.moves if self.moves else self.first_move_seconds

    def record(self, seconds: float, accepted: bool, gain: float) -> None:
        """One move: its cost, whether its plan was kept and what R_A it gained; the weight is
        the smoothed gain per second (seconds of R_A per second of computation)."""
        self.moves += 1
        self.seconds += seconds
        if accepted:
            self.accepted += 1
        if gain > 0:
            self.improved += 1
            self.gain += gain
        rate = max(gain, 0.0) / max(seconds, 1e-6)
        self.weight = rate if self.moves == 1 else 0.7 * self.weight + 0.3 * rate

    def as_dict(self) -> dict[str, Any]:
        return {
            "moves": self.moves,
            "accepted": self.accepted,
            "improved": self.improved,
            "seconds": round(self.seconds, 6),
            "gain": round(self.gain, 6),
        }


@dataclass
class _Search:
    """Everything one run keeps (the planner itself stays parameters only)."""

    problem: Problem
    model: DisjunctiveModel
    rng: np.random.Generator
    plan: Plan
    sides: list
    partners: list[np.ndarray]
    ops: dict[str, OperatorStats] = field(default_factory=dict)
    sizes: dict[str, float] = field(default_factory=dict)
    guard: LossGuard | None = None  # stop=rt: the cap on R_T lost after phase 0

    def within_cap(self, now: float, piece: float) -> bool:
        """Whether a piece of `piece` seconds fits in the loss cap (always, without one)."""
        return self.guard is None or self.guard.allows(now, self.plan.actuation_time, piece)

    def allowance(self, now: float) -> float:
        """Seconds the loss cap still allows (inf without one)."""
        if self.guard is None:
            return math.inf
        return self.guard.allowance(now, self.plan.actuation_time)


def cpsat_build_seconds(model: DisjunctiveModel) -> float:
    """What building the CP-SAT model of the whole instance is expected to take: 13-20 us per
    variable, chain, row and decision on this machine (four map, crossing and paper instances;
    warehouse at 50 agents, fixed paths: 0.55 s, against a loss-cap allowance of 0.66 s)."""
    size = model.n_vars + len(model.chain_before) + len(model.rows) + model.n_decisions
    return CPSAT_SECONDS_PER_ELEMENT * size


class LNSPlanner(Planner):
    """Large-neighbourhood search from `stsf-1`'s plan (module docstring)."""

    name = "stsf-lns"
    requires = ("ortools",)
    accepts_hint = True
    stop_rules = ("rt", "limit")  # lemma1 is stsf-n's rule

    def __init__(
        self,
        time_limit: float | None = None,
        threads: int = 1,
        slice_factor: float | None = DEFAULT_SLICE_FACTOR,
        stop: str = "rt",
        seed: int = 0,
        whole_decisions: int = 1000,
        cpsat_size: int = 8,
        max_cpsat_size: int = 40,
        move_time_limit: float = 1.0,
        max_moves: int | None = None,
        tick: float = 1e-3,
        reroute: bool = True,
        reroute_size: int = 4,
        loss_cap: float | None = DEFAULT_LOSS_CAP,
        compact: bool | None = None,
    ) -> None:
        super().__init__(time_limit=time_limit, threads=threads, slice_factor=slice_factor)
        self.stop = check_stop(stop, self.stop_rules)
        if whole_decisions < 0 or not 2 <= cpsat_size <= max_cpsat_size:
            raise ValueError("need whole_decisions >= 0 and 2 <= cpsat_size <= max_cpsat_size")
        if not move_time_limit > 0 or not tick > 0:
            raise ValueError("move_time_limit and tick must be > 0")
        if max_moves is not None and max_moves < 0:
            raise ValueError(f"max_moves must be >= 0, got {max_moves!r}")
        if reroute_size < 1:
            raise ValueError(f"reroute_size must be >= 1, got {reroute_size!r}")
        if loss_cap is not None and not loss_cap >= 0:
            raise ValueError(f"loss_cap must be >= 0 or None, got {loss_cap!r}")
        self.seed = int(seed)
        self.whole_decisions = int(whole_decisions)
        self.cpsat_size = int(cpsat_size)
        self.max_cpsat_size = int(max_cpsat_size)
        self.move_time_limit = float(move_time_limit)
        self.max_moves = max_moves
        self.tick = float(tick)
        self.reroute = bool(reroute)
        self.reroute_size = int(reroute_size)
        self.loss_cap = None if loss_cap is None else float(loss_cap)
        # handover compaction of the final plan (heuristics/compaction.py); None: where the
        # instance's paths may change (a free-space field), not in the paper's fixed-path setting
        self.compact = None if compact is None else bool(compact)

    # ------------------------------------------------------------------ driver

    def plan(
        self, instance: Instance, hint: Solution | Sequence[Trajectory] | None = None
    ) -> PlanResult:
        """A synchronised plan (the synchronized or the common-time one) when it is safe, tried
        before any conflict model is built (it needs none); else, in an airspace, the flights
        of the airspace phase; else the search of `solve`."""
        clock = Clock(self.time_limit)
        synchronized = _synchronized_if_safe(instance, self.stop)
        if synchronized is None and self.reroute and hint is None and instance.airspace:
            # the airspace phase (heuristics/airspace.py): paths chosen, drones flown on them
            synchronized = airspace_plan(instance, clock, self.stop)
        if synchronized is None:
            return super().plan(instance, hint)
        synchronized.computation_time = clock.elapsed()
        return synchronized

    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        return _no_later_than_hint(problem, self._solve(problem, clock, routed_anew=False))

    def _solve(
        self,
        problem: Problem,
        clock: Clock,
        routed_anew: bool,
    ) -> PlanResult:
        from .stsf import STSFSingle

        stats: dict[str, Any] = {"stop": self.stop}
        pts = PTS(problem)
        evolution = _Evolution(problem, pts)
        start_schedule = evolution.start()  # stsf-1's plan, and the evolution's PTS state
        stats["start"] = evolution.started
        if start_schedule is None and problem.hint is not None:
            # no ordering schedules these paths at once, but the hint may (a MAPF plan's paths)
            start_schedule = _hint_start(problem, stats)
            if start_schedule is not None:
                stats["start"] = "hint"
        if start_schedule is None:  # the initial ordering needs repairs: stsf-1 does them
            start = STSFSingle().solve(problem, clock)
            if not start.status.has_plan or start.schedule is None:
                if self.reroute and problem.instance.grid is not None and not routed_anew:
                    anew = self._routed_anew(problem, clock)
                    if anew is not None:
                        return anew
                start.stats.update(stats, lns="no start plan")
                return start
            start_schedule = start.schedule
        progress = Progress(lower_bound=problem.instance.static_bound())
        trace: list[tuple[float, float]] = []

        model: DisjunctiveModel | None = None
        searches: list[_Search] = []  # the search, once it exists (its model follows the paths)

        def note(actuation_time: float) -> None:
            now = clock.elapsed()
            if progress.record(now, actuation_time):
                trace.append((now, actuation_time))
                current = searches[0].model if searches else model
                if current is not None:  # a better plan lets the order bound force more boxes
                    progress.raise_bound(order_bound(current, upper=actuation_time))

        note(problem.actuation_time(start_schedule))
        # a first CP-SAT move is expected to run to its limit: clamped to the loss cap's
        # allowance, it still overran it (random-64-64-20 at 100 agents, fixed paths, scenario
        # 2: 0.96 s for a limit of 0.17 s, setting up its model)
        ops = {name: OperatorStats() for name in OPERATORS}
        ops["cpsat"].first_move_seconds = self.move_time_limit
        # Phase 0b, far above the bound on a map: a discrete MAPF plan's paths. Where robots
        # are dense, before phase 0, which then stops once Lemma 1 predicts no drop below it.
        dense = self._dense(problem)
        discrete = None
        if dense and self._discrete_pays(problem, progress, routed_anew):
            discrete = self._discrete_plan(problem, progress, clock, trace, stats)
        incumbent = math.inf if discrete is None else discrete.actuation_time
        # Phase 0: stsf-n's own run, the ordering evolution to its Lemma-1 stop, on PTS's plans
        # as they are (no model yet): what follows starts where stsf-n would have stopped.
        # Where paths may change, phase 0 also ends once it waited for a gain as long as it
        # took to the last one: stsf-n's stop is kept whole only where stsf-lns is held to it
        # (fixed paths). (Warehouse at 200 agents, endpoint-avoiding paths, scenario 1: stsf-n's
        # run took 373 s for 631 -> 625 s of R_A; a discrete plan then gave 199 s.)
        patience = self.stop == "rt" and self.reroute and problem.instance.grid is not None
        start_schedule, halt = self._stsf_n_phase(
            evolution, start_schedule, ops["evolve"], clock, note, incumbent, patience
        )
        stats["phase_0_halt"] = halt
        if not dense and halt is None and self._discrete_pays(problem, progress, routed_anew):
            # sparse: after phase 0 (cut short by a discrete plan, it left the re-routing that
            # wins there a plan too late: warehouse at 100 agents, avoid-endpoints, scenario 4,
            # 203.0 s on the discrete plan against 184.25 s re-routed)
            discrete = self._discrete_plan(problem, progress, clock, trace, stats)
        fallback = None  # a discrete plan the search on these paths has to beat
        if discrete is not None and discrete.actuation_time < progress.best:
            # against phase 0's plan compacted: far below it, the discrete plan is the result;
            # a little below, the search on phase 0's paths goes on, judged against it
            ours = self._compacted_actuation_time(problem, start_schedule)
            stats["discrete"]["phase_0_compacted"] = ours
            if discrete.actuation_time < ours:
                discrete.stats["phase_0"] = {
                    "R_A": progress.best,
                    "R_A_compacted": ours,
                    "orderings": len(evolution.best),
                    "halt": halt,
                }
                if discrete.actuation_time < DISCRETE_CLEAR * ours:
                    return discrete
                fallback = discrete
        paths_best = progress.best  # phase 0's: the horizon and the loss cap are of its paths
        if fallback is not None:
            note(fallback.actuation_time)  # the search counts only what beats the fallback
        guard = None  # against phase 0's plan: stsf-n's, or the first plan where it had none
        if self.stop == "rt" and self.loss_cap is not None:
            guard = LossGuard(self.loss_cap, clock.elapsed(), paths_best)
            stats["loss_cap"] = {
                "share": self.loss_cap,
                "start": guard.start,
                "R_A": guard.reference,
            }
        # Stop here unless the paths may change (re-routing can beat the bound of these paths)
        # or a hint waits to be tried: both need the model.
        rerouting = self.reroute and problem.instance.grid is not None
        if halt is None and not rerouting and progress.proven_optimal():
            halt = Halt.BOUND_MET
        if halt is None and guard is not None and not rerouting and problem.hint is None:
            build = problem.conflicts.build_seconds  # the disjunctive model costs about as much
            if not guard.allows(clock.elapsed(), progress.best, build):
                halt = Halt.LOSS_CAP
        if halt is not None:
            stats["operators"] = {name: op.as_dict() for name, op in ops.items()}
            result = self._result(problem, start_schedule, trace, stats, halt, clock, progress)
            return _earlier(self._followed(result, problem, problem.instance, rerouting), fallback)
        try:
            model = DisjunctiveModel.build(
                problem, horizon_from_actuation_time(paths_best), tie_boxes=True
            )
        except ProvenInfeasible:  # cannot hold for a plan that fits its own horizon
            return _earlier(
                self._result(problem, start_schedule, trace, stats, Halt.MODEL_BUILD_FAILED, clock),
                fallback,
            )
        stats["decisions"] = model.n_decisions
        progress.raise_bound(model.lower_bound)
        first = _plan_of(model, start_schedule)
        if first is None:
            result = self._result(
                problem, start_schedule, trace, stats, Halt.START_BREAKS_BOX, clock
            )
            return _earlier(result, fallback)
        if problem.hint is not None:  # a plan to start from: its passing orders, retimed
            hinted = _hint_plan(model, problem.hint, stats)
            if hinted is not None and hinted.better_than(first):
                first, stats["start"] = hinted, "hint"
                # the run improves the hint's plan, not stsf-n's: the rt rule alone judges it
                guard = None
                stats.pop("loss_cap", None)
        search = _Search(
            problem=problem,
            model=model,
            rng=np.random.default_rng(self.seed),
            plan=first,
            sides=pts.sides,
            partners=pts.partners,
            ops=ops,
            sizes={"cpsat": float(self.cpsat_size)},
            guard=guard,
        )
        searches.append(search)
        note(first.actuation_time)
        # Phase 1: the ordering evolution, plans retimed, while the rt rule finds it pays.
        halt = self._improve(search, evolution, clock, progress, note, ("evolve",))
        stats["phase_1_halt"] = halt
        first_gap = progress.history[0][1] - progress.lower_bound
        if rerouting:
            search.ops["reroute"] = OperatorStats()
        if rerouting and halt not in (Halt.TIME_LIMIT, Halt.MOVE_LIMIT):
            # Phase 1b: new routes for the robots that set R_A (paths may change here). Not
            # loss-capped: stsf-n cannot change paths, and one new route can save more than
            # the whole cap (warehouse-10-20-10-2-1, 200 agents: 250 -> 184 s); the rt rule
            # judges it, and the cap starts again from where it ends.
            evolution, halt_b = self._reroute_phase(search, evolution, clock, note)
            stats["reroute_halt"] = halt_b
            if search.guard is not None:
                search.guard = LossGuard(
                    search.guard.share, clock.elapsed(), search.plan.actuation_time
                )
                if halt is Halt.LOSS_CAP:  # phase 1's cap: the new one allows phase 2 again
                    halt = None
            if search.problem is not problem:  # the paths changed: the bounds of the new ones
                progress.lower_bound = search.problem.instance.static_bound()
                progress.raise_bound(search.model.lower_bound)
                progress.raise_bound(order_bound(search.model, upper=search.plan.actuation_time))
                halt = Halt.REROUTED
        final = (Halt.BOUND_MET, Halt.TIME_LIMIT, Halt.MOVE_LIMIT, Halt.LOSS_CAP)
        whole = search.model.n_decisions <= self.whole_decisions
        # the CP-SAT model is built before its clock runs: it has to fit in the cap (warehouse
        # at 50 agents, fixed paths, scenario 1: 0.55 s against 0.66 s allowed)
        if (
            whole
            and halt not in final
            and not search.within_cap(clock.elapsed(), cpsat_build_seconds(search.model))
        ):
            halt = Halt.LOSS_CAP
        if halt not in final:
            # Phase 2, exact re-optimisation, with its own exploration budget: a new kind of
            # search is judged on its own prospects, not on the evolution's last plateau. The
            # whole instance when it is small (an exact search: its budget is a share of the
            # run's first gap, kept whatever it finds), else CP-SAT neighbourhoods. Not after
            # phase 1 reached the loss cap: a first CP-SAT move has no cost to check against
            # it (warehouse at 200 agents, fixed paths, scenario 5: 1.15 s past the cap).
            if whole:
                result = self._whole(search, clock, first_gap, trace, stats)
                if result.status.has_plan and result.schedule is not None:
                    result.stats["operators"] = {n: op.as_dict() for n, op in search.ops.items()}
                    return _earlier(
                        self._followed(result, problem, search.problem.instance, rerouting),
                        fallback,
                    )
            phase = Progress(lower_bound=progress.lower_bound)
            phase.record(clock.elapsed(), search.plan.actuation_time)

            def note_both(actuation_time: float) -> None:
                note(actuation_time)
                phase.record(clock.elapsed(), actuation_time)

            halt = self._improve(search, evolution, clock, phase, note_both, OPERATORS)
        stats["operators"] = {name: op.as_dict() for name, op in search.ops.items()}
        stats["evolution_halt"] = evolution.halt
        stats["moves"] = sum(op.moves for op in search.ops.values())
        result = self._result(
            search.problem, search.plan.schedule, trace, stats, halt, clock, progress
        )
        return _earlier(
            self._followed(result, problem, search.problem.instance, rerouting), fallback
        )

    def _routed_anew(self, problem: Problem, clock: Clock) -> PlanResult | None:
        """No plan on these paths (a cycle no ordering gets round): every robot routed anew,
        first as the congestion mode of the import routes them, then, if that leaves no plan
        either, on the paths of a discrete MAPF plan (robots step aside; its passing orders
        give the start). None if neither gives a plan."""
        meta = problem.instance.meta
        # an import that routed them so already and reports the cycle it left: not again
        again = not (meta.get("paths") == DEFAULT_MODE and meta.get("cycle_robots"))
        anew = reroute_all(problem, self.slice_factor) if again else None
        if anew is not None:
            result = self._solve(anew, clock, routed_anew=True)
            if result.status.has_plan:
                result.stats["routed_anew"] = "congestion"
                return self._followed(result, problem, anew.instance, True)
        limit = min(DISCRETE_SEARCH_SECONDS, max(clock.remaining(), 0.0))
        routes = discrete_routes(problem, limit, refine_seconds=DISCRETE_SECONDS)
        return None if routes is None else self._executed(problem, routes, clock, [])

    def _discrete_plan(
        self, problem: Problem, progress: Progress, clock: Clock, trace, stats
    ) -> PlanResult | None:
        """Phase 0b: a discrete MAPF plan refined for DISCRETE_SHARE of the gap (at most
        DISCRETE_SECONDS), executed; None if none was found."""
        budget = min(DISCRETE_SHARE * progress.gap, DISCRETE_SECONDS)
        began = clock.elapsed()
        routes = discrete_routes(problem, budget, refine_seconds=budget)
        result = None if routes is None else self._executed(problem, routes, clock, trace)
        if result is None or result.actuation_time is None:
            return None
        stats["discrete"] = {
            "R_A": result.actuation_time,
            "execution": result.stats["execution"],
            "makespan": routes.plan.makespan,
            "refine_seconds": budget,
            "seconds": clock.elapsed() - began,
        }
        return result

    def _executed(
        self, problem: Problem, routes: DiscreteRoutes, clock: Clock, trace
    ) -> PlanResult | None:
        """A discrete plan's execution, on the plan's paths: in lockstep (`lockstep_motion`: R_A
        is its makespan times a timestep plus tau) where that keeps every pair apart at one
        timestep per cell at vmax; else the earlier of the lockstep motion with a timestep of
        tau (`stretched_step`) and the execution through the box model (its passing orders,
        each robot as early as they allow, compacted). None if neither executes it. No search
        on its paths: on room-32-32-4 (100 and 200 agents, six instances) and empty-16-16 (100,
        two) it never changed the compacted R_A of the box model's execution, for 0.1-3 s of
        R_C."""
        stats: dict[str, Any] = {"stop": self.stop, "start": DISCRETE_START}
        stats["routed_anew"] = "discrete MAPF plan"
        lockstep = in_lockstep(routes.instance, routes.arcs)
        if lockstep is None or lockstep.stretched:
            executed = orders_kept(routes, self.slice_factor)
            if executed is not None:
                actuation_time = executed.problem.actuation_time(executed.schedule)
                result = self._result(
                    executed.problem,
                    executed.schedule,
                    [*trace, (clock.elapsed(), actuation_time)],
                    {**stats, "execution": "orders kept"},
                    Halt.RT,
                    clock,
                )
                if lockstep is None or result.actuation_time <= lockstep.actuation_time:
                    return self._followed(result, problem, executed.problem.instance, True)
        if lockstep is None:
            return None
        stats.update(execution="lockstep", step=lockstep.step, halt=Halt.RT)
        bound = routes.instance.static_bound()
        result = PlanResult(
            Status.FEASIBLE,
            Halt.RT.termination,
            trajectories=lockstep.trajectories,
            lower_bound=bound,
            stats=stats,
            trace=[*trace, (clock.elapsed(), lockstep.actuation_time)],
        )
        _bounded_by(result, bound)
        return self._followed(result, problem, routes.instance, True)

    def _discrete_pays(self, problem: Problem, progress: Progress, routed_anew: bool) -> bool:
        """Whether to try a discrete MAPF plan's paths: the paths may change, and the best plan
        so far (stsf-1's where robots are dense, phase 0's elsewhere) is at least
        DISCRETE_TRIGGER x the static bound of its paths (robots wait most of the time: dense
        rooms and small open maps, where stepping aside beats waiting), or
        DISCRETE_TRIGGER_DENSE x where the robots are dense on the map; not from a hint (on
        LaCAM3's room-32-32-4 plan at 200 agents it took 17 s and lost to the hint's 98.0 s)."""
        grid = problem.instance.grid
        if not self.reroute or grid is None or routed_anew or problem.hint is not None:
            return False  # a hint is the plan to improve, on its paths
        trigger = DISCRETE_TRIGGER_DENSE if self._dense(problem) else DISCRETE_TRIGGER
        return progress.best >= trigger * problem.instance.static_bound()

    @staticmethod
    def _dense(problem: Problem) -> bool:
        """Robots on at least DENSE_SHARE of the free cells of the instance's grid."""
        grid = problem.instance.grid
        return grid is not None and problem.instance.n >= DENSE_SHARE * np.count_nonzero(grid.free)

    def _stsf_n_phase(
        self,
        evolution: _Evolution,
        schedule: list[np.ndarray],
        op: OperatorStats,
        clock,
        note,
        incumbent: float = math.inf,
        patience: bool = False,
    ) -> tuple[list[np.ndarray], Halt | None]:
        """stsf-n's run: one PTS run per new ordering while the evolution lives and Lemma 1
        predicts a gain (below `incumbent`, a plan known from elsewhere) and, with `patience`,
        while the last gain is no longer ago than the phase took to reach it (at least
        PHASE_0_PATIENCE s). Returns the best PTS schedule and why it ended, when that ends the
        whole search (the clock, the move limit); None when the search goes on."""
        best = evolution.best[-1] if evolution.best else math.inf
        began_phase = last_gain = clock.elapsed()
        while evolution.stsf_n_running() and evolution.predicts_gain_below(incumbent):
            if clock.expired():
                return schedule, Halt.TIME_LIMIT
            if self.max_moves is not None and op.moves >= self.max_moves:
                return schedule, Halt.MOVE_LIMIT
            waited = clock.elapsed() - last_gain
            if patience and waited > max(last_gain - began_phase, PHASE_0_PATIENCE):
                return schedule, None
            began = time.perf_counter()
            actuation_time = evolution.step()
            gain = 0.0
            if actuation_time is not None and actuation_time < best:
                schedule, gain, best = (
                    evolution.pts.schedules(),
                    best - actuation_time,
                    actuation_time,
                )
            op.record(time.perf_counter() - began, gain > 0, gain)
            if gain > 0:
                note(best)
                last_gain = clock.elapsed()
        return schedule, None

    def _reroute_phase(self, search: _Search, evolution, clock: Clock, note):
        """Re-routing moves (heuristics/reroute.py) while they lower R_A and the `rt` rule, with
        its own history, finds them worth their cost (a new model each): the robots that set
        R_A, then the ones that wait longest, `reroute_size` at a time. Returns the evolution
        (rebuilt on the new paths when a move was kept) and why the phase ended."""
        router = Router(search.problem)
        op = search.ops["reroute"]
        instance = search.problem.instance
        phase = Progress(lower_bound=instance.straight_line_bound())
        phase.record(clock.elapsed(), search.plan.actuation_time)
        cost = search.problem.conflicts.build_seconds  # a move builds a model of this size
        failed = 0  # moves in a row that found nothing better (each tries the next robots)
        while True:
            if clock.expired():
                return evolution, Halt.TIME_LIMIT
            if self.max_moves is not None and op.moves >= self.max_moves:
                return evolution, Halt.MOVE_LIMIT
            if op.moves == 0 and cost > search.plan.actuation_time - phase.lower_bound:
                return evolution, Halt.MOVE_EXCEEDS_GAP
            if not _reroutable(search, router):
                return evolution, Halt.NOT_REROUTABLE
            if self.stop == "rt" and op.moves > 0:
                decision = rt_decision(phase, clock.elapsed())
                if not decision.go_on:
                    return evolution, Halt(decision.reason)
            began = time.perf_counter()
            moved = reroute(
                search.problem,
                search.plan.schedule,
                self._reroute_robots(search, failed),
                router,
            )
            candidate, model = None, None
            if moved is not None:
                try:
                    model = DisjunctiveModel.build(
                        moved.problem, horizon_from_actuation_time(search.plan.actuation_time), True
                    )
                    candidate = _plan_of(model, moved.schedule)
                except ProvenInfeasible:
                    candidate = None
            spent = time.perf_counter() - began
            op.moves += 1
            op.seconds += spent
            phase.piece_done(spent, clock.elapsed())
            slack = TIE_TOLERANCE * max(1.0, search.plan.actuation_time)
            if (
                candidate is None
                or model is None
                or candidate.actuation_time >= search.plan.actuation_time - slack
            ):
                failed += 1  # a new model is kept only for a lower R_A, never for a tie
                if failed >= REROUTE_TRIES:
                    return evolution, "no better routes"
                continue
            failed = 0
            op.accepted += 1
            op.improved += 1
            op.gain += search.plan.actuation_time - candidate.actuation_time
            pts = PTS(moved.problem)
            search.problem, search.model, search.plan = moved.problem, model, candidate
            search.sides, search.partners = pts.sides, pts.partners
            evolution = _Evolution(moved.problem, pts, order=evolution.order)
            evolution.pts.run(evolution.order)
            note(candidate.actuation_time)
            phase.record(clock.elapsed(), candidate.actuation_time)

    def _reroute_robots(self, search: _Search, skip: int = 0) -> list[int]:
        """The robots that set R_A, then those that wait longest: `reroute_size` of them, after
        the first `skip` such batches (those were tried without gain)."""
        plan, instance = search.plan, search.problem.instance
        alone = np.array([r.min_travel_time() for r in instance.robots])
        latest = np.flatnonzero(plan.arrival >= plan.actuation_time - 1e-9)
        waiting = np.argsort(-(plan.arrival - alone), kind="stable")
        ranked = list(dict.fromkeys([*latest.tolist(), *waiting.tolist()]))
        k = self.reroute_size
        return ranked[skip * k : (skip + 1) * k] or ranked[:k]

    @staticmethod
    def _followed(
        result: PlanResult, original: Problem, final: Instance, rerouting: bool
    ) -> PlanResult:
        """The result as the robots follow it: re-routed robots' trajectories carry their paths;
        when paths may change, the bound (and so `optimal`) holds for any paths."""
        if final is not original.instance:
            for k, (old, new) in enumerate(
                zip(original.instance.robots, final.robots, strict=True)
            ):
                t = result.trajectories[k] if result.trajectories else None
                if t is not None and t.path is None and new.path is not old.path:
                    result.trajectories[k] = Trajectory(t.id, t.knots, new.path)
            result.stats["rerouted"] = [t.id for t in result.trajectories if t.path is not None]
        if rerouting and result.status.has_plan:
            _bounded_by(result, original.instance.straight_line_bound())
        return result

    def _improve(
        self, search: _Search, evolution, clock: Clock, progress: Progress, note, allowed
    ) -> Halt:
        """Moves of the `allowed` operators until the stopping rule (on `progress`) says stop."""
        moves = 0
        while True:
            if "evolve" in allowed and len(allowed) == 1 and not evolution.alive:
                return Halt.EVOLUTION_ENDED
            if progress.proven_optimal():
                return Halt.BOUND_MET
            if clock.expired():
                return Halt.TIME_LIMIT
            if self.max_moves is not None and moves >= self.max_moves:
                return Halt.MOVE_LIMIT
            if self.stop == "rt" and moves > 0:
                decision = rt_decision(progress, clock.elapsed())
                if not decision.go_on:
                    return Halt(decision.reason)
            name = self._choose(search, evolution, allowed)
            if not search.within_cap(clock.elapsed(), search.ops[name].expected_seconds):
                return Halt.LOSS_CAP
            began = time.perf_counter()
            before = search.plan.actuation_time
            candidate, quick = self._move(name, search, evolution, clock)
            spent = time.perf_counter() - began
            moves += 1
            progress.piece_done(spent, clock.elapsed())
            accepted = candidate is not None and candidate.better_than(search.plan)
            gain = 0.0
            if accepted:
                search.plan = candidate
                gain = before - candidate.actuation_time
                note(search.plan.actuation_time)
            search.ops[name].record(spent, accepted, gain)
            if name == "cpsat":
                self._resize(search, accepted or quick)

    def _choose(self, search: _Search, evolution, allowed) -> str:
        """Operator by its smoothed R_A gain per second (each keeps a floor share, so one that
        has not paid yet is still tried now and then); evolve first while it is alive."""
        names = [n for n in allowed if n != "evolve" or evolution.alive]
        if evolution.alive and search.ops["evolve"].moves < 2:
            return "evolve"
        if len(names) == 1:
            return names[0]
        rates = np.array([search.ops[n].weight for n in names])
        share = 0.1 + 0.9 * rates / max(rates.sum(), 1e-12)
        return names[int(search.rng.choice(len(names), p=share / share.sum()))]

    def _resize(self, search: _Search, grow: bool) -> None:
        """CP-SAT neighbourhoods grow after a success or a quick proof, shrink after a time-out."""
        size = search.sizes["cpsat"]
        size = size * 1.25 + 1 if grow else size * 0.8
        n = search.problem.instance.n
        search.sizes["cpsat"] = float(np.clip(size, 3, min(n, self.max_cpsat_size)))

    def _move(self, name: str, search: _Search, evolution, clock: Clock):
        """(candidate plan or None, whether an exact move finished well within its limit)."""
        if name == "evolve":
            if evolution.step() is None:
                return None, False
            return _plan_of(search.model, evolution.pts.schedules()), False
        free = self._neighbourhood(search, int(round(search.sizes["cpsat"])))
        limit = min(self.move_time_limit, clock.remaining(), search.allowance(clock.elapsed()))
        limit = max(limit, 0.0)
        moves = sum(op.moves for op in search.ops.values())
        return _cpsat_move(search, free, limit, self.tick, self.seed + moves)

    # ------------------------------------------------------------------ neighbourhoods

    def _neighbourhood(self, search: _Search, size: int) -> np.ndarray:
        """The robots that set R_A, those that delay them (tight rows backwards), their conflict
        partners closest in time, then a random share; `size` robots in all."""
        n = search.problem.instance.n
        size = min(max(size, 2), n)
        plan = search.plan
        latest = np.flatnonzero(plan.arrival >= plan.actuation_time - 1e-9)
        chosen = dict.fromkeys(int(r) for r in search.rng.permutation(latest))
        for r in _delaying_robots(search, list(chosen), 3 * size):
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

    # ------------------------------------------------------------------ results

    def _whole(self, search: _Search, clock: Clock, explore_gap, trace, stats) -> PlanResult:
        """The whole instance is the neighbourhood: CP-SAT hinted by the best plan so far, under
        the same stopping rule (with its own exploration budget) and within the loss cap's
        allowance at its start (a clock of its own that ends there)."""
        exact = CPSATPlanner(
            threads=self.threads,
            heuristic=None,
            stop=self.stop,
            tick=self.tick,
            seed=self.seed,
            cpsat_params=HINTED_PARAMS,
        )
        capped = clock
        allowance = search.allowance(clock.elapsed())
        if allowance < clock.remaining():
            capped = Clock(clock.elapsed() + max(allowance, 0.0), start=clock.start)
        result = exact.solve_from(search.problem, capped, search.plan.schedule, explore_gap)
        capped_it = capped is not clock and not clock.expired()  # the cap, not the run's limit
        if capped_it and result.termination is Termination.TIME_LIMIT:
            result.termination, result.stats["halt"] = Termination.STOPPED, Halt.LOSS_CAP
        result.stats.update(stats, lns="whole instance (CP-SAT)")
        result.trace = _merge_traces(trace, result.trace)
        return self._compacted(search.problem, result, clock)

    def _result(self, problem, schedule, trace, stats, halt, clock, progress=None) -> PlanResult:
        invalid = invalid_schedule_result(problem, schedule, stats, "LNS", BOX_TOLERANCE)
        if invalid is not None:
            return invalid
        stats["halt"] = halt
        bound = problem.instance.static_bound()
        if progress is not None:
            bound = max(bound, progress.lower_bound)
        actuation_time = problem.actuation_time(schedule)
        if actuation_time <= bound * (1 + 1e-9) + 1e-9:
            status, termination = Status.OPTIMAL, Termination.OPTIMAL
        else:
            status, termination = Status.FEASIBLE, halt.termination
        result = PlanResult(
            status,
            termination,
            trajectories=problem.realize(schedule),
            lower_bound=min(bound, actuation_time),
            stats=stats,
            trace=trace,
            schedule=schedule,
        )
        return self._compacted(problem, result, clock)

    def _compacted_actuation_time(self, problem: Problem, schedule: list[np.ndarray]) -> float:
        """R_A of `schedule` as `_compacted` would return it."""
        if not self._compacts(problem):
            return problem.actuation_time(schedule)
        return compact(problem, schedule)[1]["R_A"]

    def _compacts(self, problem: Problem) -> bool:
        return problem.instance.grid is not None if self.compact is None else self.compact

    def _compacted(self, problem: Problem, result: PlanResult, clock: Clock) -> PlanResult:
        """The result after handover compaction, where it applies. The model's bounds (its
        orders, CP-SAT's proof) are bounds of the box model only: the static bound remains."""
        if not self._compacts(problem) or not result.status.has_plan or result.schedule is None:
            return result
        schedule, result.stats["compaction"] = compact(problem, result.schedule)
        actuation_time = result.stats["compaction"]["R_A"]
        if schedule is not result.schedule:
            result.schedule = schedule
            result.trajectories = problem.realize(schedule)
            result.trace = [*result.trace, (clock.elapsed(), actuation_time)]
        bound = problem.instance.static_bound()
        result.lower_bound = min(bound, actuation_time)  # not the box model's bounds
        _bounded_by(result, bound)
        return result


def _bounded_by(result: PlanResult, bound: float) -> None:
    """Lower the result's bound to `bound` (one that holds beyond the model the search proved
    things in); `optimal` only if R_A meets it."""
    result.lower_bound = bound if result.lower_bound is None else min(result.lower_bound, bound)
    actuation_time = result.actuation_time
    if actuation_time is not None and actuation_time > bound * (1 + 1e-9) + 1e-9:
        if result.status is Status.OPTIMAL:
            result.status = Status.FEASIBLE
        if result.termination is Termination.OPTIMAL:
            result.termination = Termination.CONVERGED


# ----------------------------------------------------------------------------- plans


def _plan_of(model: DisjunctiveModel, schedule: list[np.ndarray]) -> Plan | None:
    """The earliest schedule of `schedule`'s orders, as a Plan (None if it breaks a box)."""
    direction = directions_from_waits(model, waits_from_schedule(model, schedule), BOX_TOLERANCE)
    if direction is None:
        return None
    return _retimed(model, direction)


def _hint_plan(model: DisjunctiveModel, hint, stats: dict[str, Any]) -> Plan | None:
    """The earliest schedule of the hint's passing orders as a Plan (None if it has none)."""
    schedule, orders = schedule_of_motion(model, hint)
    stats["hint"] = {**orders.counts(), "scheduled": schedule is not None}
    if schedule is None:
        return None
    plan = _plan_of(model, schedule)
    if plan is not None:
        stats["hint"]["R_A"] = plan.actuation_time
    return plan


# A safe common-time plan this close to the static bound ends the search under the rt rule: a
# search could gain at most this share of R_A, less than building the conflict model costs.
COMMON_TIME_SHARE = 0.01


def _synchronized_if_safe(instance: Instance, stop: str = "rt") -> PlanResult | None:
    """A synchronised plan (everyone departs at 0, all arrive together, no waits) that keeps
    every pair apart, else None. First the synchronized baseline's (each robot's own profile
    stretched to the static bound: optimal when safe), then the common-time plan (every robot
    at the same fraction of its path: CAPT's motion, safe on formations spaced sqrt(2) x the
    safety distance under the least-squares assignment), taken when it arrives at the static
    bound or, under the rt rule, within COMMON_TIME_SHARE of it. Formations that expand or lift
    often pass (a ground grid to a sphere); crossings never do, and the exact separation check
    (the verifier's) costs a fraction of the conflict model's build."""
    from .synchronized import common_time_plan, synchronized_plan

    if any(r.leg_vmax is not None for r in instance.robots):
        return None  # both profiles run along a whole path at one speed limit
    static = instance.static_bound()
    plan = synchronized_plan(instance)
    if _keeps_apart(instance, plan):
        plan.status, plan.termination = Status.OPTIMAL, Termination.OPTIMAL
        plan.stats.update(start="synchronized", halt=Halt.BOUND_MET)
        return plan
    plan = common_time_plan(instance)
    arrival = float(plan.stats["arrival"])
    optimal = arrival <= static * (1.0 + 1e-12)
    if not (optimal or (stop == "rt" and arrival <= static * (1.0 + COMMON_TIME_SHARE))):
        return None
    if not _keeps_apart(instance, plan):
        return None
    halt = Halt.BOUND_MET if optimal else Halt.RT
    plan.status = Status.OPTIMAL if optimal else Status.FEASIBLE
    plan.termination = halt.termination
    plan.stats.update(start="common-time", halt=halt)
    return plan


def _keeps_apart(instance: Instance, plan: PlanResult) -> bool:
    """Whether no two robots of the plan ever touch: a sampled check first (it finds most
    collisions at a fraction of the cost), then the verifier's exact one."""
    from ..planners.verify import collides_at_samples, min_separation

    if collides_at_samples(instance, plan.trajectories):
        return False
    return min_separation(instance, plan.trajectories) >= 1.0


def _earlier(result: PlanResult, fallback: PlanResult | None) -> PlanResult:
    """The result, or `fallback` (a discrete plan) where that arrives no later."""
    if fallback is None or (result.actuation_time or math.inf) < fallback.actuation_time:
        return result
    fallback.stats["search_on_phase_0_paths"] = result.actuation_time
    return fallback


def _motion_end(trajectories) -> float:
    """When the last robot of a motion (a hint's) arrives; inf without one."""
    return max((t.arrival for t in trajectories or ()), default=math.inf)


def _no_later_than_hint(problem: Problem, result: PlanResult) -> PlanResult:
    """The result, or the hint itself where it arrives earlier and verifies: the search reads
    the hint's passing orders off its motion and retimes them, and a compacted hint (`stsf
    import mapf-plan --solution`) can end slightly before any retiming of what was read
    (LaCAM3's room-32-32-4 plan at 200 agents: 98.0 s executed, 98.4 s retimed)."""
    hint = problem.hint
    end = _motion_end(hint)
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


def _hint_start(problem: Problem, stats: dict[str, Any]) -> list[np.ndarray] | None:
    """The hint's schedule (its passing orders, retimed), or None: a start where no priority
    ordering schedules the paths."""
    # No horizon: a compacted hint (`stsf import mapf-plan --solution`) ends before any plan of
    # the box model with its orders could, and a horizon at its end would forbid them.
    try:
        model = DisjunctiveModel.build(problem, horizon=None, tie_boxes=True)
    except ProvenInfeasible:
        return None
    plan = _hint_plan(model, problem.hint, stats)
    return None if plan is None else plan.schedule


def _retimed(model: DisjunctiveModel, direction: np.ndarray) -> Plan | None:
    schedule = earliest_schedule(model, direction, BOX_TOLERANCE)
    if schedule is None:
        return None
    problem = model.problem
    arrival = np.array([problem.timing.arrival(r, d) for r, d in enumerate(schedule)])
    return Plan(schedule, direction, arrival, float(arrival.max()), float(arrival.sum()))


def _reroutable(search: _Search, router: Router) -> bool:
    """Could a new route lower R_A? Not when every robot that sets it waits nowhere and its path
    is as short as a grid path can be (its arrival is then its time alone on a shortest one)."""
    plan, instance = search.plan, search.problem.instance
    cells = router.cells(search.problem)
    for r in np.flatnonzero(plan.arrival >= plan.actuation_time - 1e-9).tolist():
        robot = instance.robots[r]
        if cells[r] is None or plan.arrival[r] > robot.min_travel_time() + 1e-6:
            return True
        shortest = router.planner.search(cells[r][0], cells[r][-1])[0]
        if path_length(router.planner.xy(shortest), router.planner.cell) < robot.length - 1e-6:
            return True
    return False


def _delaying_robots(search: _Search, seeds: list[int], limit: int) -> list[int]:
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


# ----------------------------------------------------------------------------- operators


class _Evolution:
    """The paper's ordering evolution as an LNS operator: one PTS run per new ordering."""

    def __init__(self, problem: Problem, pts: PTS, order: list[int] | None = None) -> None:
        self.problem, self.pts = problem, pts
        self.order = initial_order(problem) if order is None else list(order)
        self.seen = {tuple(self.order)}
        self.alive = True
        self.halt: Halt | None = None
        self.repairs = 0
        self.started = ""
        self.best: list[float] = []  # best PTS R_A after each ordering (stsf-n's iterations)
        self.seconds = 0.0  # spent in PTS
        self.stsf_n_stopped = False

    def start(self) -> list[np.ndarray] | None:
        """PTS on the initial ordering (stsf-1's plan) or, when the instance names the order its
        paths were routed in (`Instance.priority_order`) and PTS does better in that one, on
        it; None if neither schedules without repairs."""
        self.started = "initial ordering"
        began = time.perf_counter()
        ok = self.pts.run(self.order).ok
        self.seconds += time.perf_counter() - began
        hint = self.problem.instance.priority_order()
        if hint is not None and hint != self.order:
            other = PTS(self.problem)
            outcome = other.run(hint)
            if outcome.ok and (not ok or outcome.actuation_time < self.pts.arrival.max()):
                self.pts, self.order, ok = other, hint, True
                self.seen.add(tuple(hint))
                self.started = "priority order of the instance"
        if not ok:
            return self._stop(Halt.INITIAL_UNSCHEDULABLE)
        self._record(float(self.pts.arrival.max()))
        return self.pts.schedules()

    def stsf_n_running(self) -> bool:
        """Would stsf-n still be running? Neither its Lemma 1 (same fit, same times) nor its
        iteration limit has said stop after any of these orderings: Lemma 1 is asked after
        every one (`_record`), as stsf-n asks it, because a fit asked only later can say go on
        again (a long plateau after early drops keeps the fitted line below the best), which
        ran stsf-lns to its time limit on a 300-agent map where stsf-n stopped after 1.5 s."""
        return self.alive and bool(self.best) and not self.stsf_n_stopped

    def predicts_gain_below(self, incumbent: float) -> bool:
        """Lemma 1 against a plan of R_A `incumbent` from elsewhere (always, without one)."""
        if math.isinf(incumbent) or not self.best:
            return True
        return lemma1_predicts_gain(self.best, self.seconds / len(self.best), incumbent)

    def _record(self, actuation_time: float) -> None:
        self.best.append(min(actuation_time, self.best[-1]) if self.best else actuation_time)
        if not self.stsf_n_stopped:
            mean = self.seconds / len(self.best)
            capped = len(self.best) >= default_iteration_cap(self.problem.instance.n)
            self.stsf_n_stopped = capped or not lemma1_predicts_gain(self.best, mean)

    def step(self) -> float | None:
        """PTS on the next ordering: its R_A (its plan: `pts.schedules()`), None if it ended."""
        began = time.perf_counter()
        try:
            ran = self._step()
        finally:
            self.seconds += time.perf_counter() - began
        if not ran:
            return None
        actuation_time = float(self.pts.arrival.max())
        self._record(actuation_time)
        return actuation_time

    def _step(self) -> bool:
        pts = self.pts
        b_max = pts.bottleneck(self.order)
        new = evolve(self.order, b_max, pts.partners[b_max])
        if new is None:
            self._stop(Halt.ORDERING_EXHAUSTED)
            return False
        while True:
            if tuple(new) in self.seen:
                self._stop(Halt.ORDERING_REPEATED)
                return False
            self.seen.add(tuple(new))
            outcome = pts.run(new)
            if outcome.ok:
                self.order = new
                return True
            self.repairs += 1
            fixed = repair(new, outcome.blocked.robot, outcome.blocked.robots)
            if fixed is None or self.repairs > 4 * self.problem.instance.n + 10:
                self._stop(Halt.REPAIR_FAILED)
                return False
            new = fixed

    def _stop(self, why: Halt) -> None:
        self.alive, self.halt = False, why
        return None


def _cpsat_move(search: _Search, free: np.ndarray, limit: float, tick: float, seed: int):
    """Re-optimise the robots `free` exactly with CP-SAT, the others' waits fixed."""
    model, plan = search.model, search.plan
    sub = NeighbourhoodModel(model, plan.direction, free, tick)
    if sub.empty:
        return None, True
    solver = new_solver(1, seed, max(limit, 0.01), HINTED_PARAMS)
    status = solver.solve(sub.cp)
    quick = status == cp_model.OPTIMAL and solver.wall_time < 0.25 * limit
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None, quick
    return _retimed(model, sub.directions(solver, plan.direction)), quick


def _merge_traces(first, second):
    merged = []
    for when, value in sorted([*first, *second]):
        if not merged or value < merged[-1][1]:
            merged.append((when, value))
    return merged
