"""What one `stsf-lns` run keeps: its plans, operator statistics and the state its phases share.

The planner object holds parameters only; everything of a run lives in a `SearchState` that the
phases (lns/phases.py) read and write in turn.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ...milp.model import DisjunctiveModel, order_bound
from ...planners.base import Clock, Halt, PhaseRecord, PlanResult, Termination
from ...planners.problem import Problem
from ...planners.stopping import LossGuard, Progress

if TYPE_CHECKING:
    from ..evolution import OrderingEvolution
    from ..pts import PTS
    from .policy import LNSPolicy

OPERATORS = ("evolve", "cpsat")


class LNSSettings(Protocol):
    """What the phases read of `LNSPlanner`: its parameters, and the three steps of the driver
    they call back (a protocol, so that the phases need not import the planner that runs them)."""

    time_limit: float | None
    threads: int
    slice_factor: float | None
    memory_limit: float | None
    stop: str
    seed: int
    whole_decisions: int
    cpsat_size: int
    max_cpsat_size: int
    move_time_limit: float
    max_moves: int | None
    tick: float
    reroute: bool
    routes: bool
    reroute_size: int
    loss_cap: float | None
    policy: LNSPolicy

    def search(
        self, problem: Problem, clock: Clock, routed_anew: bool, early: PlanResult | None = None
    ) -> PlanResult: ...

    def compacts(self, problem: Problem) -> bool: ...

    def routed_anew(self, problem: Problem, clock: Clock) -> PlanResult | None: ...


class LNSHalt(enum.StrEnum):
    """How stsf-lns's own phases end its search (beside the stopping rule's `Halt`s)."""

    MOVE_EXCEEDS_GAP = "a move costs more than the gap"  # its rule: stopped
    REROUTED = "rerouted"  # its re-routing phase changed paths (a search goes on)
    MODEL_BUILD_FAILED = "model build failed"  # the start plan is returned as it is
    START_BREAKS_BOX = "start plan breaks a box"  # likewise
    BOX_MODEL_NEXT = "box model next"  # the route plan is not final: the box model's search

    @property
    def termination(self) -> Termination:
        stopped = self is LNSHalt.MOVE_EXCEEDS_GAP
        return Termination.STOPPED if stopped else Termination.CONVERGED


@dataclass
class OrderedSchedule:
    """A box-feasible schedule with its orders and the numbers the search compares."""

    schedule: list[np.ndarray]
    direction: np.ndarray
    arrival: np.ndarray  # real arrival per robot
    actuation_time: float
    total: float  # sum of arrivals (tie-break)

    def better_than(self, other: OrderedSchedule, tolerance: float) -> bool:
        """Lower R_A, or R_A within `tolerance` (relative) and a lower sum of arrivals."""
        slack = tolerance * max(1.0, other.actuation_time)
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
class ModelSearch:
    """The search on the disjunctive model of the current paths (phases 1-2)."""

    problem: Problem
    model: DisjunctiveModel
    rng: np.random.Generator
    plan: OrderedSchedule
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


@dataclass
class SearchState:
    """One run of the box model's search, shared by its phases (lns/phases.py)."""

    problem: Problem  # the models of the instance's paths (phase 0 schedules on them)
    clock: Clock
    policy: LNSPolicy
    routed_anew: bool  # the paths are a routing of the run itself (no second routing)
    rerouting: bool  # paths may change: the planner re-routes and the instance has a grid
    early: PlanResult | None  # a plan from before the model (the route plan)
    stats: dict[str, Any]
    pts: PTS
    evolution: OrderingEvolution
    progress: Progress = field(default_factory=Progress)
    trace: list[tuple[float, float]] = field(default_factory=list)
    ops: dict[str, OperatorStats] = field(default_factory=dict)
    schedule: list[np.ndarray] | None = None  # the best schedule before the model exists
    candidate: PlanResult | None = None  # a discrete or route plan the search has to beat
    fallback: PlanResult | None = None  # ... once it is known to be worth beating
    halt: Halt | str | None = None  # why the current phase ended the search (None: go on)
    paths_best: float = math.inf  # phase 0's R_A: the horizon and the loss cap are of it
    guard: LossGuard | None = None
    search: ModelSearch | None = None
    first_gap: float = 0.0
    result: PlanResult | None = None  # set by the phase that ends the run
    phases: list[PhaseRecord] = field(default_factory=list)  # the phases run, as they end

    def note(self, actuation_time: float) -> None:
        """A new best R_A: recorded in the progress and the trace; a model's order bound then
        forces more boxes and may raise the lower bound."""
        now = self.clock.elapsed()
        if self.progress.record(now, actuation_time):
            self.trace.append((now, actuation_time))
            model = self.search.model if self.search is not None else None
            if model is not None:
                self.progress.raise_bound(order_bound(model, upper=actuation_time))
