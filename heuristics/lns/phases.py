"""The phases of `stsf-lns`'s box-model search, in the order of DESIGN §17's phase list.

Every phase reads and writes one `SearchState`; a phase that ends the run sets `state.result`.

- `StartPlan`: stsf-1's plan (or PTS in the instance's routing order, or a hint's orders).
- `DiscreteBefore`: on a crowded map, a discrete MAPF plan first (phase 0b).
- `StsfN`: phase 0, stsf-n's own run, no model built.
- `DiscreteAfter`: on a sparse map far above the bound, a discrete MAPF plan after phase 0.
- `JudgeCandidate`: a discrete or route plan far better than phase 0's is the result; a little
  better, it is the fallback the search has to beat.
- `LossCap`: from here on, under `rt`, pieces are capped against phase 0's R_T.
- `BuildModel`: the disjunctive model and the first retimed plan (or the hint's).
- `RetimedEvolution`: phase 1, the ordering evolution with every plan retimed.
- `Rerouting`: phase 1b, new routes for the robots that set R_A (maps only).
- `ExactNeighbourhoods`: phase 2, CP-SAT on the whole instance or on neighbourhoods.

`finish` then makes the result: handover compaction on maps, bounds that hold for any paths,
and the earlier of the search's plan and its fallback.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from ...milp.cpsat import HINTED_PARAMS, CPSATPlanner
from ...milp.model import (
    DisjunctiveModel,
    ProvenInfeasible,
    horizon_from_actuation_time,
    order_bound,
)
from ...paths.grid import path_length
from ...planners.base import Halt, PlanResult, Termination, model_seconds
from ...planners.stopping import LossGuard, Progress, rt_halt
from ..evolution import OrderingEvolution
from ..ordering import EvolutionHalt
from ..pts import PTS
from ..reroute import Router, reroute
from ..routes import RouteHalt
from .discrete import dense, discrete_pays, discrete_plan
from .finish import (
    compacted,
    compacted_actuation_time,
    earlier,
    earlier_plan,
    followed,
    scheduled_result,
)
from .operators import (
    cpsat_move,
    hint_plan,
    hint_start,
    merge_traces,
    neighbourhood,
    plan_of,
)
from .state import OPERATORS, LNSHalt, LNSSettings, ModelSearch, OperatorStats, SearchState


class Phase:
    """One step of the search (module docstring)."""

    name: ClassVar[str] = ""
    # a step of the search in the run's phase list (PlanResult.phases); False for the
    # decisions between steps
    searches: ClassVar[bool] = True

    def applies(self, planner: LNSSettings, state: SearchState) -> bool:
        """Whether the phase runs at all on this state (default: always)."""
        return True

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        raise NotImplementedError


class StartPlan(Phase):
    """stsf-1's plan, from the evolution's own PTS state (or PTS in the instance's routing
    order, or the hint's orders where no ordering schedules the paths, or stsf-1 with repairs).
    Without any, the route plan; else the paths routed anew (maps); else no plan."""

    name = "start"

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        from ..stsf import STSFSingle

        problem, stats, tol = state.problem, state.stats, planner.policy.box_tolerance
        schedule = state.evolution.start()
        stats["start"] = state.evolution.started
        if schedule is None and problem.hint is not None:
            # no ordering schedules these paths at once, but the hint may (a MAPF plan's paths)
            schedule = hint_start(problem, stats, tol)
            if schedule is not None:
                stats["start"] = "hint"
        if schedule is None:  # the initial ordering needs repairs: stsf-1 does them
            start = STSFSingle().solve(problem, state.clock)
            if not start.status.has_plan or start.schedule is None:
                state.result = state.early or self._anew(planner, state)
                if state.result is None:
                    start.stats.update(stats, lns="no start plan")
                    state.result = start
                return
            schedule = start.schedule
        state.schedule = schedule
        state.progress = Progress(lower_bound=problem.instance.static_bound())
        state.note(problem.actuation_time(schedule))
        state.ops = {name: OperatorStats() for name in OPERATORS}
        # a first CP-SAT move is expected to run to its limit: clamped to the loss cap's
        # allowance, it still overran it (random-64-64-20 at 100 agents, fixed paths,
        # scenario 2: 0.96 s for a limit of 0.17 s, setting up its model)
        state.ops["cpsat"].first_move_seconds = planner.move_time_limit

    @staticmethod
    def _anew(planner: LNSSettings, state: SearchState) -> PlanResult | None:
        if not (planner.reroute and state.problem.instance.grid is not None):
            return None
        return None if state.routed_anew else planner.routed_anew(state.problem, state.clock)


class DiscreteBefore(Phase):
    """Phase 0b where robots crowd the map: a discrete MAPF plan before phase 0, which then
    runs only while Lemma 1 predicts a drop below it (the candidate)."""

    name = "discrete plan (crowded map)"

    def applies(self, planner: LNSSettings, state: SearchState) -> bool:
        return dense(state.problem.instance, planner.policy.dense_share) and discrete_pays(
            planner, state.problem, state.progress, state.routed_anew
        )

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        plan = discrete_plan(
            planner, state.problem, state.progress, state.clock, state.trace, state.stats
        )
        state.candidate = earlier_plan(plan, state.early)


class StsfN(Phase):
    """Phase 0: stsf-n's own run, one PTS run per new ordering, no model yet, while the
    evolution lives and Lemma 1 predicts a gain (below the candidate's R_A) and, where paths
    may change under rt, while the last gain is no longer ago than the phase took to reach it
    (at least `phase_0_patience`): stsf-n's stop binds stsf-lns only on fixed paths."""

    name = "phase 0: stsf-n"

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        evolution, clock, op = state.evolution, state.clock, state.ops["evolve"]
        patience = planner.stop == "rt" and state.rerouting
        incumbent = math.inf if state.candidate is None else state.candidate.actuation_time
        best = evolution.best[-1] if evolution.best else math.inf
        began_phase = last_gain = clock.elapsed()
        state.halt = None
        while evolution.stsf_n_running() and evolution.predicts_gain_below(incumbent):
            if clock.expired():
                state.halt = Halt.TIME_LIMIT
                break
            if planner.max_moves is not None and op.moves >= planner.max_moves:
                state.halt = Halt.MOVE_LIMIT
                break
            waited = clock.elapsed() - last_gain
            if patience and waited > max(last_gain - began_phase, planner.policy.phase_0_patience):
                break
            began = clock.elapsed()
            actuation_time = evolution.step()
            gain = 0.0
            if actuation_time is not None and actuation_time < best:
                state.schedule, gain, best = (
                    evolution.pts.schedules(),
                    best - actuation_time,
                    actuation_time,
                )
            op.record(clock.elapsed() - began, gain > 0, gain)
            if gain > 0:
                state.note(best)
                last_gain = clock.elapsed()
        state.stats["phase_0_halt"] = state.halt


class DiscreteAfter(Phase):
    """Phase 0b on a sparse map: after phase 0 (cut short by a discrete plan, it left the
    re-routing that wins there a plan too late: warehouse at 100 agents, avoid-endpoints,
    scenario 4, 203.0 s on the discrete plan against 184.25 s re-routed)."""

    name = "discrete plan (sparse map)"

    def applies(self, planner: LNSSettings, state: SearchState) -> bool:
        if dense(state.problem.instance, planner.policy.dense_share) or state.halt is not None:
            return False
        return discrete_pays(planner, state.problem, state.progress, state.routed_anew)

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        plan = discrete_plan(
            planner, state.problem, state.progress, state.clock, state.trace, state.stats
        )
        state.candidate = earlier_plan(plan, state.early)


class JudgeCandidate(Phase):
    """A discrete (or route) plan against phase 0's plan compacted: far below it, it is the
    result; a little below, the search on phase 0's paths goes on, judged against it."""

    name = "candidate"
    searches = False

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        candidate, progress, stats = state.candidate, state.progress, state.stats
        beaten = False  # the candidate is below phase 0's plan compacted
        if candidate is not None and candidate.actuation_time < progress.best:
            ours = compacted_actuation_time(
                state.problem, state.schedule, planner.compacts(state.problem), state.clock
            )
            key = "routes" if candidate is state.early else "discrete"
            stats.setdefault(key, {"R_A": candidate.actuation_time})["phase_0_compacted"] = ours
            beaten = candidate.actuation_time < ours
            if beaten:
                candidate.stats["phase_0"] = {
                    "R_A": progress.best,
                    "R_A_compacted": ours,
                    "orderings": len(state.evolution.best),
                    "halt": state.halt,
                }
                if candidate.actuation_time < planner.policy.discrete_clear * ours:
                    state.result = candidate
                    return
        # the result is the earlier of the search's plan and the candidate, whatever compaction
        # makes of the search's plan (not monotone: a lower R_A in the box model can compact
        # to a later plan); only a candidate below phase 0's plan makes the search count its
        # progress from it
        state.fallback = candidate
        state.paths_best = progress.best  # phase 0's: the horizon and the cap are of its paths
        if beaten:
            state.note(candidate.actuation_time)  # only what beats the fallback counts


class LossCap(Phase):
    """Under rt, what follows is capped against phase 0's R_T (planners/stopping.LossGuard);
    the run ends here when phase 0 ended it, met its bound on fixed paths or the cap leaves no
    room for the model (unless paths may change or a hint waits: both need the model)."""

    name = "loss cap"
    searches = False

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        clock, progress, problem = state.clock, state.progress, state.problem
        if planner.stop == "rt" and planner.loss_cap is not None:
            state.guard = LossGuard(planner.loss_cap, clock.elapsed(), state.paths_best)
            state.stats["loss_cap"] = {
                "share": planner.loss_cap,
                "start": state.guard.start,
                "R_A": state.guard.reference,
            }
        if state.halt is None and not state.rerouting and progress.proven_optimal():
            state.halt = Halt.BOUND_MET
        if (
            state.halt is None
            and state.guard is not None
            and not state.rerouting
            and problem.hint is None
        ):
            build = model_seconds(problem, clock)  # the disjunctive model costs about as much
            if not state.guard.allows(clock.elapsed(), progress.best, build):
                state.halt = Halt.LOSS_CAP
        if state.halt is not None:
            state.stats["operators"] = {name: op.as_dict() for name, op in state.ops.items()}
            result = _result(planner, state, state.problem, state.schedule, state.halt)
            state.result = earlier(
                followed(result, problem.instance, problem.instance, state.rerouting),
                state.fallback,
            )


class BuildModel(Phase):
    """The disjunctive model of the paths (horizon: phase 0's R_A) and the first plan on it,
    phase 0's retimed, or the hint's passing orders retimed where that is better (the run then
    improves the hint, not stsf-n's plan: no loss cap)."""

    name = "model"

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        problem, stats, tol = state.problem, state.stats, planner.policy.box_tolerance
        state.clock.charge(model_seconds(problem, state.clock))  # as the loss cap expects
        try:
            model = DisjunctiveModel.build(
                problem, horizon_from_actuation_time(state.paths_best), tie_boxes=True
            )
        except ProvenInfeasible:  # cannot hold for a plan that fits its own horizon
            state.result = earlier(
                _result(planner, state, problem, state.schedule, LNSHalt.MODEL_BUILD_FAILED, False),
                state.fallback,
            )
            return
        stats["decisions"] = model.n_decisions
        state.progress.raise_bound(model.lower_bound)
        first = plan_of(model, state.schedule, tol)
        if first is None:
            result = _result(
                planner, state, problem, state.schedule, LNSHalt.START_BREAKS_BOX, False
            )
            state.result = earlier(result, state.fallback)
            return
        if problem.hint is not None:  # a plan to start from: its passing orders, retimed
            hinted = hint_plan(model, problem.hint, stats, tol)
            if hinted is not None and hinted.better_than(first, planner.policy.tie_tolerance):
                first, stats["start"] = hinted, "hint"
                state.guard = None
                stats.pop("loss_cap", None)
        state.search = ModelSearch(
            problem=problem,
            model=model,
            rng=np.random.default_rng(planner.seed),
            plan=first,
            sides=state.pts.sides,
            partners=state.pts.partners,
            ops=state.ops,
            sizes={"cpsat": float(planner.cpsat_size)},
            guard=state.guard,
        )
        state.note(first.actuation_time)


class RetimedOrderingEvolution(Phase):
    """Phase 1: the ordering evolution goes on, every plan retimed, while the rt rule finds it
    pays."""

    name = "phase 1: retimed evolution"

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        state.halt = improve(planner, state, state.progress, state.note, ("evolve",))
        state.stats["phase_1_halt"] = state.halt
        state.first_gap = state.progress.history[0][1] - state.progress.lower_bound
        if state.rerouting:
            state.ops["reroute"] = OperatorStats()


class Rerouting(Phase):
    """Phase 1b (paths may change): new routes for the robots that set R_A, then for those that
    wait longest, `reroute_size` at a time, while they lower R_A and the rt rule (with its own
    history) finds them worth their cost. Not loss-capped: stsf-n cannot change paths, and one
    new route can save more than the whole cap (warehouse-10-20-10-2-1 at 200 agents: 250 ->
    184 s); the cap starts again from where it ends."""

    name = "phase 1b: re-routing"

    def applies(self, planner: LNSSettings, state: SearchState) -> bool:
        return state.rerouting and state.halt not in (Halt.TIME_LIMIT, Halt.MOVE_LIMIT)

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        search, progress = state.search, state.progress
        assert search is not None
        state.stats["reroute_halt"] = _reroute_moves(planner, state)
        if search.guard is not None:
            search.guard = LossGuard(
                search.guard.share, state.clock.elapsed(), search.plan.actuation_time
            )
            if state.halt is Halt.LOSS_CAP:  # phase 1's cap: the new one allows phase 2 again
                state.halt = None
        if search.problem is not state.problem:  # the paths changed: the bounds of the new ones
            progress.lower_bound = search.problem.instance.static_bound()
            progress.raise_bound(search.model.lower_bound)
            progress.raise_bound(order_bound(search.model, upper=search.plan.actuation_time))
            state.halt = LNSHalt.REROUTED


class ExactNeighbourhoods(Phase):
    """Phase 2, exact re-optimisation, with its own exploration budget: a new kind of search is
    judged on its own prospects, not on the evolution's last plateau. The whole instance when
    it is small (CP-SAT hinted by the best plan; its model build must fit the cap), else CP-SAT
    neighbourhoods mixed with evolution steps. Not after phase 1 reached the loss cap."""

    name = "phase 2: exact neighbourhoods"
    FINAL: ClassVar[tuple[Halt, ...]] = (
        Halt.BOUND_MET,
        Halt.TIME_LIMIT,
        Halt.MOVE_LIMIT,
        Halt.LOSS_CAP,
    )

    def run(self, planner: LNSSettings, state: SearchState) -> None:
        search, clock = state.search, state.clock
        assert search is not None
        whole = search.model.n_decisions <= planner.whole_decisions
        build = planner.policy.cpsat_seconds_per_element * _cpsat_elements(search.model)
        if whole and state.halt not in self.FINAL and not search.within_cap(clock.elapsed(), build):
            state.halt = Halt.LOSS_CAP
        if state.halt in self.FINAL:
            return
        if whole:
            result = _whole(planner, state)
            if result.status.has_plan and result.schedule is not None:
                result.stats["operators"] = {n: op.as_dict() for n, op in search.ops.items()}
                state.result = earlier(
                    followed(
                        result, state.problem.instance, search.problem.instance, state.rerouting
                    ),
                    state.fallback,
                )
                return
        phase = Progress(lower_bound=state.progress.lower_bound)
        phase.record(clock.elapsed(), search.plan.actuation_time)

        def note_both(actuation_time: float) -> None:
            state.note(actuation_time)
            phase.record(clock.elapsed(), actuation_time)

        state.halt = improve(planner, state, phase, note_both, OPERATORS)


PIPELINE: tuple[Phase, ...] = (
    StartPlan(),
    DiscreteBefore(),
    StsfN(),
    DiscreteAfter(),
    JudgeCandidate(),
    LossCap(),
    BuildModel(),
    RetimedOrderingEvolution(),
    Rerouting(),
    ExactNeighbourhoods(),
)


def finish(planner: LNSSettings, state: SearchState) -> PlanResult:
    """The result of a run that went through every phase (module docstring)."""
    search, stats = state.search, state.stats
    assert search is not None
    stats["operators"] = {name: op.as_dict() for name, op in search.ops.items()}
    stats["evolution_halt"] = state.evolution.halt
    stats["moves"] = sum(op.moves for op in search.ops.values())
    result = _result(planner, state, search.problem, search.plan.schedule, state.halt)
    return earlier(
        followed(result, state.problem.instance, search.problem.instance, state.rerouting),
        state.fallback,
    )


def _result(planner, state, problem, schedule, halt, with_progress: bool = True) -> PlanResult:
    return scheduled_result(
        problem,
        schedule,
        state.trace,
        state.stats,
        halt,
        state.clock,
        planner.compacts(problem),
        planner.policy.box_tolerance,
        state.progress if with_progress else None,
    )


def _cpsat_elements(model: DisjunctiveModel) -> int:
    """What building a CP-SAT model of the whole instance grows with: variables, chains, rows
    and decisions."""
    return model.n_vars + len(model.chain_before) + len(model.rows) + model.n_decisions


# ----------------------------------------------------------------------------- moves


def improve(planner: LNSSettings, state: SearchState, progress: Progress, note, allowed) -> Halt:
    """Moves of the `allowed` operators until the stopping rule (on `progress`) says stop."""
    search, clock, evolution = state.search, state.clock, state.evolution
    assert search is not None
    moves = 0
    while True:
        if "evolve" in allowed and len(allowed) == 1 and not evolution.alive:
            return EvolutionHalt.EVOLUTION_ENDED
        if progress.proven_optimal():
            return Halt.BOUND_MET
        if clock.expired():
            return Halt.TIME_LIMIT
        if planner.max_moves is not None and moves >= planner.max_moves:
            return Halt.MOVE_LIMIT
        if planner.stop == "rt" and moves > 0 and (halt := rt_halt(progress, clock.elapsed())):
            return halt
        name = _choose(planner, search, evolution, allowed)
        if not search.within_cap(clock.elapsed(), search.ops[name].expected_seconds):
            return Halt.LOSS_CAP
        began = clock.elapsed()
        before = search.plan.actuation_time
        candidate, quick = _move(planner, name, state)
        spent = clock.elapsed() - began
        moves += 1
        progress.piece_done(spent, clock.elapsed())
        accepted = candidate is not None and candidate.better_than(
            search.plan, planner.policy.tie_tolerance
        )
        gain = 0.0
        if accepted:
            search.plan = candidate
            gain = before - candidate.actuation_time
            note(search.plan.actuation_time)
        search.ops[name].record(spent, accepted, gain)
        if name == "cpsat":
            _resize(planner, search, accepted or quick)


def _choose(
    planner: LNSSettings, search: ModelSearch, evolution: OrderingEvolution, allowed
) -> str:
    """Operator by its smoothed R_A gain per second (each keeps a floor share, so one that has
    not paid yet is still tried now and then); evolve first while it is alive."""
    names = [n for n in allowed if n != "evolve" or evolution.alive]
    if evolution.alive and search.ops["evolve"].moves < 2:
        return "evolve"
    if len(names) == 1:
        return names[0]
    rates = np.array([search.ops[n].weight for n in names])
    floor = planner.policy.operator_floor
    share = floor + (1 - floor) * rates / max(rates.sum(), 1e-12)
    return names[int(search.rng.choice(len(names), p=share / share.sum()))]


def _resize(planner: LNSSettings, search: ModelSearch, grow: bool) -> None:
    """CP-SAT neighbourhoods grow after a success or a quick proof, shrink after a time-out."""
    policy = planner.policy
    size = search.sizes["cpsat"]
    size = size * policy.grow + 1 if grow else size * policy.shrink
    n = search.problem.instance.n
    limit = min(n, planner.max_cpsat_size)
    search.sizes["cpsat"] = float(np.clip(size, policy.min_cpsat_size, limit))


def _move(planner: LNSSettings, name: str, state: SearchState):
    """(candidate plan or None, whether an exact move finished well within its limit)."""
    search, clock, tol = state.search, state.clock, planner.policy.box_tolerance
    assert search is not None
    if name == "evolve":
        if state.evolution.step() is None:
            return None, False
        return plan_of(search.model, state.evolution.pts.schedules(), tol), False
    free = neighbourhood(search, int(round(search.sizes["cpsat"])))
    limit = min(planner.move_time_limit, clock.remaining(), search.allowance(clock.elapsed()))
    moves = sum(op.moves for op in search.ops.values())
    return cpsat_move(
        search,
        free,
        max(limit, 0.0),
        planner.tick,
        planner.seed + moves,
        tol,
        planner.policy.quick_share,
        clock,
    )


def _whole(planner: LNSSettings, state: SearchState) -> PlanResult:
    """The whole instance is the neighbourhood: CP-SAT hinted by the best plan so far, under
    the same stopping rule (with its own exploration budget) and within the loss cap's
    allowance at its start (a clock of its own that ends there)."""
    search, clock = state.search, state.clock
    assert search is not None
    exact = CPSATPlanner(
        threads=planner.threads,
        heuristic=None,
        stop=planner.stop,
        tick=planner.tick,
        seed=planner.seed,
        cpsat_params=HINTED_PARAMS,
    )
    capped = clock
    allowance = search.allowance(clock.elapsed())
    if allowance < clock.remaining():
        capped = clock.capped(clock.elapsed() + max(allowance, 0.0))
    result = exact.solve_from(search.problem, capped, search.plan.schedule, state.first_gap)
    capped_it = capped is not clock and not clock.expired()  # the cap, not the run's limit
    if capped_it and result.termination is Termination.TIME_LIMIT:
        result.termination, result.stats["halt"] = Termination.STOPPED, Halt.LOSS_CAP
    result.stats.update(state.stats, lns="whole instance (CP-SAT)")
    result.trace = merge_traces(state.trace, result.trace)
    if not planner.compacts(search.problem):
        return result
    return compacted(search.problem, result, clock)


def _reroute_moves(planner: LNSSettings, state: SearchState):
    """Re-routing moves (heuristics/reroute.py) while they lower R_A and the rt rule, with its
    own history, finds them worth their cost (a new model each). The evolution is rebuilt on
    the new paths when a move is kept; returns why the phase ended."""
    search, clock = state.search, state.clock
    assert search is not None
    router = Router(search.problem)
    op = search.ops["reroute"]
    phase = Progress(lower_bound=search.problem.instance.straight_line_bound())
    phase.record(clock.elapsed(), search.plan.actuation_time)
    cost = model_seconds(search.problem, clock)  # a move builds a model of this size
    failed = 0  # moves in a row that found nothing better (each tries the next robots)
    while True:
        halt = _reroute_halt(planner, search, router, op, phase, cost, clock)
        if halt is not None:
            return halt
        began = clock.elapsed()
        moved = reroute(
            search.problem, search.plan.schedule, _reroute_robots(planner, search, failed), router
        )
        candidate, model = _rerouted_plan(planner, search, moved)
        clock.charge(cost)  # a work clock: the move built a model of this size
        spent = clock.elapsed() - began
        op.moves += 1
        op.seconds += spent
        phase.piece_done(spent, clock.elapsed())
        slack = planner.policy.tie_tolerance * max(1.0, search.plan.actuation_time)
        if candidate is None or candidate.actuation_time >= search.plan.actuation_time - slack:
            failed += 1  # a new model is kept only for a lower R_A, never for a tie
            if failed >= planner.policy.reroute_tries:
                return RouteHalt.NO_BETTER_ROUTES
            continue
        failed = 0
        op.accepted += 1
        op.improved += 1
        op.gain += search.plan.actuation_time - candidate.actuation_time
        pts = PTS(moved.problem)
        search.problem, search.model, search.plan = moved.problem, model, candidate
        search.sides, search.partners = pts.sides, pts.partners
        state.evolution = OrderingEvolution(moved.problem, pts, clock, order=state.evolution.order)
        state.evolution.pts.run(state.evolution.order)
        state.note(candidate.actuation_time)
        phase.record(clock.elapsed(), candidate.actuation_time)


def _reroute_halt(planner, search, router, op, phase, cost, clock) -> Halt | None:
    """Why the re-routing phase ends before its next move (None: it goes on)."""
    if clock.expired():
        return Halt.TIME_LIMIT
    if planner.max_moves is not None and op.moves >= planner.max_moves:
        return Halt.MOVE_LIMIT
    if op.moves == 0 and cost > search.plan.actuation_time - phase.lower_bound:
        return LNSHalt.MOVE_EXCEEDS_GAP
    if not _reroutable(search, router):
        return RouteHalt.NOT_REROUTABLE
    if planner.stop == "rt" and op.moves > 0:
        return rt_halt(phase, clock.elapsed())
    return None


def _rerouted_plan(planner, search: ModelSearch, moved):
    """The model of a re-routing move's paths and the retimed plan on it (None, None if the
    move found nothing or its plan cannot be kept)."""
    if moved is None:
        return None, None
    try:
        model = DisjunctiveModel.build(
            moved.problem, horizon_from_actuation_time(search.plan.actuation_time), True
        )
    except ProvenInfeasible:
        return None, None
    return plan_of(model, moved.schedule, planner.policy.box_tolerance), model


def _reroute_robots(planner: LNSSettings, search: ModelSearch, skip: int = 0) -> list[int]:
    """The robots that set R_A, then those that wait longest: `reroute_size` of them, after the
    first `skip` such batches (those were tried without gain)."""
    plan, instance = search.plan, search.problem.instance
    alone = np.array([r.min_travel_time() for r in instance.robots])
    latest = np.flatnonzero(plan.arrival >= plan.actuation_time - 1e-9)
    waiting = np.argsort(-(plan.arrival - alone), kind="stable")
    ranked = list(dict.fromkeys([*latest.tolist(), *waiting.tolist()]))
    k = planner.reroute_size
    return ranked[skip * k : (skip + 1) * k] or ranked[:k]


def _reroutable(search: ModelSearch, router: Router) -> bool:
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
