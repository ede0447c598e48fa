"""STSF planners: `stsf-1`, `stsf-n` and `stsf-k` (DESIGN §8).

Every iteration runs PTS on one priority ordering. The first ordering comes from eqs. (4)-(6)
within a topological order of the precedence graph; each next one raises B_max (the robot that
sets R_A) above H(B_max). The framework halts when H(B_max) is empty, when an ordering repeats,
or when the stopping rule (`stop`, planners/stopping.py) says another iteration will not pay:
`lemma1` (the paper's Lemma 1, the default of `stsf-n`), `rt` (expected R_A gain against R_C
cost from the improvement history and the gap to the lower bound) or `limit` (`stsf-k`). An ordering that leaves a robot unschedulable (possible only when the
precedence graph has a cycle or an ordering violates it) is repaired by moving that robot above
the planned robots that block it, then PTS is retried.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..planners.base import (
    Clock,
    Halt,
    Planner,
    PlanResult,
    Status,
    Termination,
    invalid_schedule_result,
)
from ..planners.problem import Problem
from ..planners.stopping import (
    STOP_RULES,
    Progress,
    check_stop,
    lemma1_predicts_gain,
    rt_decision,
)
from .evolution import OrderingEvolution
from .ordering import EvolutionHalt, default_iteration_cap
from .pts import PTS


@dataclass(kw_only=True, eq=False)
class STSFPlanner(Planner):
    """The STSF framework; subclasses fix the iteration policy. The evolution's parameters
    are declared here; a subclass that fixes one redeclares it with `init=False`."""

    policy = "adaptive"
    stop_rules = STOP_RULES

    max_iterations: int | None = None  # None: default_iteration_cap(n)
    keep_topological: bool = False
    stop: str = "lemma1"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.max_iterations is not None and self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations!r}")
        self.stop = check_stop(self.stop)

    def _iteration_cap(self, n: int) -> int:
        if self.max_iterations is not None:
            return self.max_iterations
        return default_iteration_cap(n)

    def _continue(self, best: list[float], progress: Progress, now: float) -> tuple[bool, str]:
        """Asked after every iteration: try another ordering? (and the halt reason if not)"""
        if self.stop == "limit":
            return True, ""
        if self.stop == "rt":
            decision = rt_decision(progress, now)
            return decision.go_on, decision.reason
        return lemma1_predicts_gain(best, progress.mean_piece), Halt.LEMMA1

    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        evolution = OrderingEvolution(
            problem, PTS(problem), clock, keep_topological=self.keep_topological
        )
        stats = {"acyclic": problem.precedence.topological_order() is not None}
        if not evolution.first(repairs=True):
            return self._no_plan(problem, evolution, stats)
        trace: list[tuple[float, float]] = []
        progress = Progress(lower_bound=problem.instance.static_bound())
        best_schedule, best_iteration = evolution.pts.schedules(), 1
        cap = self._iteration_cap(problem.instance.n)
        halt: Halt | EvolutionHalt = Halt.ITERATION_LIMIT
        while True:
            k = len(evolution.best)
            now = clock.elapsed()
            trace.append((now, evolution.best[-1]))
            progress.record(now, evolution.best[-1])
            progress.pieces, progress.piece_seconds = k, evolution.seconds
            progress.piece_ends.append(now)
            if k >= cap:
                break
            go_on, reason = self._continue(evolution.best, progress, now)
            if not go_on:
                halt = Halt(reason)
                break
            if clock.expired():
                halt = Halt.TIME_LIMIT
                break
            actuation_time = evolution.step()
            if actuation_time is None:
                halt = evolution.halt or EvolutionHalt.EVOLUTION_ENDED
                break
            if actuation_time < evolution.best[-2]:
                best_schedule, best_iteration = evolution.pts.schedules(), len(evolution.best)
        stats.update(repairs=evolution.repairs, replanned=evolution.replanned)
        return self._result(
            problem,
            best_schedule,
            evolution.best,
            best_iteration,
            trace,
            evolution.seconds,
            stats,
            halt,
        )

    def _no_plan(self, problem: Problem, evolution: OrderingEvolution, stats) -> PlanResult:
        assert evolution.failed is not None  # the first ordering did not schedule
        b = evolution.failed.blocked
        ids = problem.instance.robots
        blockers = ", ".join(repr(ids[r].id) for r in b.robots) or "none found"
        return PlanResult(
            Status.NO_SOLUTION,
            Termination.FAILED,
            stats={
                **stats,
                "repairs": evolution.repairs,
                "replanned": evolution.replanned,
                "blocked_robot": ids[b.robot].id,
                "blocked_by": [ids[r].id for r in b.robots],
                "blocking_boxes": b.boxes,
            },
            message=f"robot {ids[b.robot].id!r} cannot be scheduled (blocked by {blockers}) "
            "and repairing the ordering failed",
        )

    def _result(
        self,
        problem,
        schedule,
        best,
        best_iteration,
        trace,
        iteration_seconds,
        stats,
        halt: Halt,
    ) -> PlanResult:
        invalid = invalid_schedule_result(problem, schedule, stats, "STSF")
        if invalid is not None:
            return invalid
        stats.update(
            iterations=len(best),
            best_iteration=best_iteration,
            halt=halt,
            initial_actuation_time=best[0],
            mean_iteration_seconds=iteration_seconds / len(best),
            policy=self.policy,
        )
        return PlanResult(
            Status.OPTIMAL if halt is Halt.BOUND_MET else Status.FEASIBLE,
            halt.termination,
            trajectories=problem.realize(schedule),
            lower_bound=problem.instance.static_bound(),
            stats=stats,
            trace=trace,
            schedule=schedule,
        )


@dataclass(kw_only=True, eq=False)
class STSFSingle(STSFPlanner):
    """`stsf-1`: PTS once, on the initial ordering."""

    policy = "single"
    stop_rules = ()  # one ordering: no stopping rule
    # fixed at one ordering: not parameters of this planner
    max_iterations: int | None = field(default=1, init=False, repr=False)
    keep_topological: bool = field(default=False, init=False, repr=False)
    stop: str = field(default="lemma1", init=False, repr=False)

    def _iteration_cap(self, n: int) -> int:
        return 1


@dataclass(kw_only=True, eq=False)
class STSFAdaptive(STSFPlanner):
    """`stsf-n`: ordering evolution with Lemma-1 adaptive stopping."""

    policy = "adaptive"


@dataclass(kw_only=True, eq=False)
class STSFFixed(STSFPlanner):
    """`stsf-k`: exactly K iterations unless a halting property ends the evolution first."""

    policy = "fixed"
    iterations: int = 10  # the parameter here, instead of `max_iterations`
    max_iterations: int | None = field(default=None, init=False, repr=False)
    stop: str = "limit"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {self.iterations!r}")

    def _iteration_cap(self, n: int) -> int:
        return self.iterations
