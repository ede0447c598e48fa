"""`LNSPlanner`: the parameters of `stsf-lns` and the driver that runs its phases in order."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ...paths.planning import DEFAULT_MODE
from ...planners.base import (
    Clock,
    PhaseRecord,
    Planner,
    PlanResult,
    Solution,
    model_seconds,
    new_clock,
)
from ...planners.conflicts import BYTES_PER_BOX, ModelTooLarge, default_memory_limit
from ...planners.instance import Instance
from ...planners.problem import Problem
from ...planners.stopping import check_stop
from ...planners.trajectory import Trajectory
from .. import routes
from ..airspace import airspace_plan
from ..evolution import OrderingEvolution
from ..pts import PTS
from ..reroute import discrete_routes, reroute_all
from .discrete import executed
from .early import route_plan, synchronized_if_safe
from .finish import earlier_plan, followed, no_later_than_hint
from .phases import PIPELINE, finish
from .policy import DEFAULT_LOSS_CAP, LNSPolicy
from .state import SearchState


@dataclass(kw_only=True, eq=False)
class LNSPlanner(Planner):
    """Large-neighbourhood search from `stsf-1`'s plan (the package docstring)."""

    name = "stsf-lns"
    requires = ("ortools",)
    accepts_hint = True
    stop_rules = ("rt", "limit")  # lemma1 is stsf-n's rule

    stop: str = "rt"
    seed: int = 0
    whole_decisions: int = 1000
    cpsat_size: int = 8
    max_cpsat_size: int = 40
    move_time_limit: float = 1.0
    max_moves: int | None = None
    tick: float = 1e-3
    reroute: bool = True
    reroute_size: int = 4
    loss_cap: float | None = DEFAULT_LOSS_CAP
    # handover compaction of the final plan (heuristics/compaction.py); None: where the
    # instance's paths may change (a free-space field), not in the paper's fixed-path setting
    compact: bool | None = None
    # on maps, timed routes on the reservation table first (heuristics/routes.py)
    routes: bool = True
    policy: LNSPolicy = LNSPolicy()  # None: these defaults
    # the clock every decision reads (seconds; default the wall clock): tests drive the rt
    # rule with a clock of their own
    timer: Callable[[], float] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.timer is not None and self.clock != "wall":
            raise ValueError("timer replaces the wall clock: it needs clock='wall'")
        self.stop = check_stop(self.stop, self.stop_rules)
        if self.whole_decisions < 0 or not 2 <= self.cpsat_size <= self.max_cpsat_size:
            raise ValueError("need whole_decisions >= 0 and 2 <= cpsat_size <= max_cpsat_size")
        if not self.move_time_limit > 0 or not self.tick > 0:
            raise ValueError("move_time_limit and tick must be > 0")
        if self.max_moves is not None and self.max_moves < 0:
            raise ValueError(f"max_moves must be >= 0, got {self.max_moves!r}")
        if self.reroute_size < 1:
            raise ValueError(f"reroute_size must be >= 1, got {self.reroute_size!r}")
        if self.loss_cap is not None and not self.loss_cap >= 0:
            raise ValueError(f"loss_cap must be >= 0 or None, got {self.loss_cap!r}")
        self.seed = int(self.seed)
        self.whole_decisions = int(self.whole_decisions)
        self.cpsat_size = int(self.cpsat_size)
        self.max_cpsat_size = int(self.max_cpsat_size)
        self.move_time_limit = float(self.move_time_limit)
        self.tick = float(self.tick)
        self.reroute = bool(self.reroute)
        self.reroute_size = int(self.reroute_size)
        self.loss_cap = None if self.loss_cap is None else float(self.loss_cap)
        self.compact = None if self.compact is None else bool(self.compact)
        self.routes = bool(self.routes)
        if self.policy is None:
            self.policy = LNSPolicy()

    # ------------------------------------------------------------------ driver

    def plan(
        self, instance: Instance, hint: Solution | Sequence[Trajectory] | None = None
    ) -> PlanResult:
        """The phases in order: a synchronised plan where it is safe, in an airspace the
        flights of the airspace phase, the route plan on maps, then the box model's search
        (`PIPELINE`), all on one clock (R_C)."""
        if self.timer is None:
            clock = new_clock(self.clock, self.time_limit)
        else:
            clock = Clock(self.time_limit, now=self.timer)
        phases: list[PhaseRecord] = []
        synchronized = synchronized_if_safe(instance, self.stop, self.policy)
        if synchronized is not None:
            return _ended(synchronized, phases, "synchronized", clock)
        if self.reroute and hint is None and instance.airspace:
            # the airspace phase (heuristics/airspace.py): paths chosen, drones flown on them
            flown = airspace_plan(instance, clock, self.stop)
            if flown is not None:
                return _ended(flown, phases, "airspace flights", clock)
        routed, final = self._route_plan(instance, clock) if hint is None else (None, False)
        if routed is not None:
            phases.append(PhaseRecord("route plan", clock.elapsed(), routed.actuation_time))
            if final:
                return _ended(routed, phases, "", clock)
        if hint is None and not self._box_model_fits(instance):
            beyond = earlier_plan(routed, self._discrete_without_model(instance, clock))
            if beyond is None:  # building the model only to refuse it took minutes at 10,000
                raise ModelTooLarge(
                    f"the box model of these paths would not fit in the memory limit of "
                    f"{self._memory_limit() / 1e9:.1f} GB (see --memory-limit), and no discrete "
                    f"MAPF plan was found in {clock.elapsed():.0f} s"
                )
            return _ended(beyond, phases, "discrete plan (no box model)", clock)
        try:
            problem = self.build_problem(instance, hint)
            clock.charge(model_seconds(problem, clock))
        except ModelTooLarge as exc:
            if routed is None:
                raise
            routed.stats["box_model"] = str(exc)
            return _ended(routed, phases, "", clock)
        phases.append(PhaseRecord("box model", clock.elapsed(), None))
        result = self.search(problem, clock, routed_anew=False, early=routed)
        result.phases = phases + result.phases
        return self.finished(no_later_than_hint(problem, result), problem, clock)

    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        return no_later_than_hint(problem, self.search(problem, clock, routed_anew=False))

    def search(
        self,
        problem: Problem,
        clock: Clock,
        routed_anew: bool,
        early: PlanResult | None = None,
    ) -> PlanResult:
        """The box model's search, phase after phase (lns/phases.py). `early` is a plan from
        before it (the route plan): like a discrete plan, the search has to beat it, and it is
        returned where it arrives first."""
        pts = PTS(problem)
        state = SearchState(
            problem=problem,
            clock=clock,
            policy=self.policy,
            routed_anew=routed_anew,
            rerouting=self.reroute and problem.instance.grid is not None,
            early=early,
            stats={"stop": self.stop},
            pts=pts,
            evolution=OrderingEvolution(problem, pts, clock),
        )
        for phase in PIPELINE:
            if not phase.applies(self, state):
                continue
            phase.run(self, state)
            if phase.searches:
                best = state.progress.best
                if state.result is not None and state.result.actuation_time is not None:
                    best = min(best, state.result.actuation_time)
                ra = None if math.isinf(best) else best
                state.phases.append(PhaseRecord(phase.name, clock.elapsed(), ra))
            if state.result is not None:
                return _with_final_plan(state.result, state.phases, clock)
        return _with_final_plan(finish(self, state), state.phases, clock)

    def _memory_limit(self) -> float:
        return default_memory_limit() if self.memory_limit is None else self.memory_limit

    def _box_model_fits(self, instance: Instance) -> bool:
        """Whether the box model of a map instance's paths is expected to fit in the memory
        limit (`boxes_per_shared_cell` boxes per pair of robots sharing a cell); instances
        without a grid are built and refused by the model itself if they do not fit."""
        cells = routes.grid_cells(instance) if self.reroute else None
        if cells is None:
            return True
        boxes = self.policy.boxes_per_shared_cell * routes.shared_cell_pairs(cells)
        return boxes * BYTES_PER_BOX <= self._memory_limit()

    def _discrete_without_model(self, instance: Instance, clock: Clock) -> PlanResult | None:
        """A discrete MAPF plan executed, where the box model of the paths would not fit: the
        large-fleet path (LaCAM with PIBT, refined while that pays; in lockstep where that
        keeps every pair apart). It is the only plan there, so LaCAM searches for the rest of
        the time limit (at 10,000 robots its first plan took 30-50 s of a loaded machine, past
        the `discrete_search_seconds` of a fallback). None if none is found."""
        remaining = clock.remaining()
        limit = None if math.isinf(remaining) else max(remaining, 0.0)
        return self._discrete_executed(instance, clock, limit)

    def _discrete_executed(
        self, instance: Instance, clock: Clock, limit: float | None
    ) -> PlanResult | None:
        """LaCAM's plan of `instance` (searched for at most `limit` s), refined while that pays
        (within `limit` in all) and executed; None if none is found. Refined for a fixed
        budget instead, room-32-32-4 at 200 agents ended at 69-79 steps against LaCAM3's
        70-85; refined while paying at 63-71 (the R_T about the same: the last chunks cost
        about what they cut)."""
        plan = discrete_routes(
            instance, limit, self.policy.discrete_seconds, refine_while_paying=True
        )
        return None if plan is None else executed(self, instance, plan, clock, [])

    def compacts(self, problem: Problem) -> bool:
        """Whether the final plan is handover-compacted: the `compact` option, by default on
        instances whose paths may change."""
        return problem.instance.grid is not None if self.compact is None else self.compact

    def routed_anew(self, problem: Problem, clock: Clock) -> PlanResult | None:
        """No plan on these paths (a cycle no ordering gets round): every robot routed anew,
        first as the congestion mode of the import routes them, then, if that leaves no plan
        either, on the paths of a discrete MAPF plan (robots step aside; its passing orders
        give the start). None if neither gives a plan."""
        # paths routed so already (and left with a cycle, or there would be a plan): not again
        again = problem.instance.routing != DEFAULT_MODE
        anew = reroute_all(problem, self.slice_factor) if again else None
        if anew is not None:
            result = self.search(anew, clock, routed_anew=True)
            if result.status.has_plan:
                result.stats["routed_anew"] = "congestion"
                return followed(result, problem.instance, anew.instance, True)
        limit = min(self.policy.discrete_search_seconds, max(clock.remaining(), 0.0))
        return self._discrete_executed(problem.instance, clock, limit)

    def _route_plan(self, instance: Instance, clock: Clock) -> tuple[PlanResult | None, bool]:
        """The route plan on maps where re-routing is allowed and robots are not too crowded
        for it (`LNSPolicy.crowded_fleet`; lns/early.py)."""
        if not (self.routes and self.reroute) or instance.grid is None:
            return None, False
        if self.policy.crowded_fleet(instance.n, int(np.count_nonzero(instance.grid.free))):
            return None, False
        search = routes.RoutePolicy(self.stop, self.reroute_size, max_moves=self.max_moves)
        return route_plan(instance, clock, self.policy, search, self.seed, self._memory_limit())


def _ended(result: PlanResult, phases: list[PhaseRecord], name: str, clock: Clock) -> PlanResult:
    """A result that ends the run before the box model's search, with its R_C and phases (the
    last one named `name` unless it is already recorded)."""
    result.computation_time = clock.elapsed()
    if name:
        phases.append(PhaseRecord(name, result.computation_time, result.actuation_time))
    result.phases = phases
    return result


def _with_final_plan(result: PlanResult, phases: list[PhaseRecord], clock: Clock) -> PlanResult:
    """The result with the phases run, and a last one where the plan returned differs from the
    search's best (compacted, or the fallback that arrives first)."""
    last = phases[-1].actuation_time if phases else None
    ra = result.actuation_time
    if ra is not None and (last is None or abs(ra - last) > 1e-9 * max(1.0, ra)):
        phases.append(PhaseRecord("final plan", clock.elapsed(), ra))
    result.phases = phases
    return result
