"""The Planner interface, plan results and the `stsf-solution/1` format (DESIGN §4, §10).

A planner is configured in its constructor (parameters only, like a scikit-learn estimator) and
`plan(instance)` returns a `PlanResult`; all state of a run lives in the result. `status` says
what the solution is (optimal / feasible / infeasible / no_solution); `termination` says why the
planner stopped (converged, time_limit, iteration_limit, infeasible, failed, ...).
"""

from __future__ import annotations

import enum
import inspect
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .conflicts import DEFAULT_SLICE_FACTOR, default_memory_limit
from .geometry import parse_point
from .instance import InputError, Instance, check_document, jsonable, load_document, write_json
from .problem import Problem
from .trajectory import Trajectory, actuation_time

SOLUTION_FORMAT = "stsf-solution/1"


def response_time(computation_time: float | None, actuation_time: float | None) -> float | None:
    """R_T = R_C + R_A, the response time (DESIGN §1); None when either is unknown."""
    if computation_time is None or actuation_time is None:
        return None
    return computation_time + actuation_time


class Status(enum.StrEnum):
    OPTIMAL = "optimal"  # R_A proven minimal for the timing model
    FEASIBLE = "feasible"  # a valid plan, optimality not proven
    INFEASIBLE = "infeasible"  # proven: no schedule exists in the timing model
    NO_SOLUTION = "no_solution"  # the planner found no plan (and proved nothing)

    @property
    def has_plan(self) -> bool:
        return self in (Status.OPTIMAL, Status.FEASIBLE)


class Termination(enum.StrEnum):
    """Why a run stopped (what it found is its `Status`; Pyomo's split of termination
    condition and solution status)."""

    CONVERGED = "converged"  # the algorithm ran to its own end
    PROVEN = "proven"  # the status is proven: optimal (within the gap) or infeasible
    TIME_LIMIT = "time_limit"
    ITERATION_LIMIT = "iteration_limit"
    STOPPED = "stopped"  # a stopping rule (rt, lemma1) judged more computation not worth it
    CYCLE = "cycle"  # the precedence graph has a cycle the planner cannot handle
    FAILED = "failed"  # gave up without a plan
    ERROR = "error"


class Halt(enum.StrEnum):
    """Why an anytime search ended by its limits or its stopping rule (`stats["halt"]`;
    planners/stopping.py); `termination` maps it to the result's `Termination`. A planner's
    own ends (an ordering evolution that repeats, a phase of its search) are enums of its own
    module with the same `termination` property. The values are the words the results files
    have always held."""

    ITERATION_LIMIT = "iteration limit"
    MOVE_LIMIT = "move limit"
    TIME_LIMIT = "time limit"
    BOUND_MET = "bound met"  # R_A meets a proven lower bound
    LEMMA1 = "lemma 1"  # the paper's rule predicts no gain worth an iteration
    RT = "rt: expected gain below cost"
    PIECE_EXCEEDS_GAP = "a piece costs more than the gap"
    LOSS_CAP = "rt: loss cap reached"  # LossGuard's share of R_T spent

    @property
    def termination(self) -> Termination:
        return _HALT_TERMINATION.get(self, Termination.CONVERGED)


_HALT_TERMINATION = {
    Halt.ITERATION_LIMIT: Termination.ITERATION_LIMIT,
    Halt.MOVE_LIMIT: Termination.ITERATION_LIMIT,
    Halt.TIME_LIMIT: Termination.TIME_LIMIT,
    Halt.BOUND_MET: Termination.PROVEN,
    Halt.LEMMA1: Termination.STOPPED,
    Halt.RT: Termination.STOPPED,
    Halt.PIECE_EXCEEDS_GAP: Termination.STOPPED,
    Halt.LOSS_CAP: Termination.STOPPED,
}


def termination_of(halt: object) -> Termination:
    """The result's termination for a halt reason: a `Halt`, a planner's own halt enum (its
    `termination`), a `Halt`'s value, or a phase's own words (its search's end: CONVERGED)."""
    termination = getattr(halt, "termination", None)
    if isinstance(termination, Termination):
        return termination
    try:
        return Halt(str(halt)).termination
    except ValueError:
        return Termination.CONVERGED


@dataclass(frozen=True)
class PhaseRecord:
    """One phase of a run: its name, R_C when it ended (seconds since `plan()` began) and the
    best R_A found by then (None: no plan yet)."""

    name: str
    computation_time: float
    actuation_time: float | None

    def as_list(self) -> list[Any]:
        return [self.name, float(self.computation_time), jsonable(self.actuation_time)]


@dataclass
class PlanResult:
    """What one `plan()` call produced."""

    status: Status
    termination: Termination
    trajectories: list[Trajectory] = field(default_factory=list)
    computation_time: float | None = None  # R_C, seconds inside plan()
    lower_bound: float | None = None  # proven lower bound on R_A, if any
    stats: dict[str, Any] = field(default_factory=dict)
    trace: list[tuple[float, float]] = field(default_factory=list)  # (wall s, best R_A)
    message: str = ""
    schedule: list[np.ndarray] | None = None  # ideal departures per robot (for warm starts)
    phases: list[PhaseRecord] = field(default_factory=list)  # in the order they ran

    @property
    def actuation_time(self) -> float | None:
        """R_A: the latest arrival; None without a plan."""
        return actuation_time(self.trajectories)

    @property
    def response_time(self) -> float | None:
        return response_time(self.computation_time, self.actuation_time)

    def to_solution(self, instance: Instance, planner: str) -> Solution:
        stats = dict(self.stats)
        stats.setdefault("termination", self.termination.value)
        if self.trace:
            stats.setdefault("trace", [[float(w), float(r)] for w, r in self.trace])
        if self.message:
            stats.setdefault("message", self.message)
        if self.phases:
            stats.setdefault("phases", [phase.as_list() for phase in self.phases])
        return Solution(
            instance=instance.name,
            planner=planner,
            status=self.status,
            computation_time=self.computation_time,
            actuation_time=self.actuation_time,
            lower_bound=self.lower_bound,
            trajectories=list(self.trajectories) if self.status.has_plan else [],
            stats=stats,
        )


@dataclass
class Solution:
    """A `stsf-solution/1` document."""

    instance: str
    planner: str
    status: Status
    computation_time: float | None
    actuation_time: float | None
    lower_bound: float | None
    trajectories: list[Trajectory]
    stats: dict[str, Any] = field(default_factory=dict)
    # top-level keys beyond the format's own (an executed plan's `delays`, `waits`), kept
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def response_time(self) -> float | None:
        return response_time(self.computation_time, self.actuation_time)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": SOLUTION_FORMAT,
            "instance": self.instance,
            "planner": self.planner,
            "status": self.status.value,
            "computation_time": self.computation_time,
            "actuation_time": self.actuation_time,
            "response_time": self.response_time,
            "lower_bound": self.lower_bound,
            "trajectories": [_trajectory_dict(t) for t in self.trajectories],
            "stats": jsonable(self.stats),
            **{k: jsonable(v) for k, v in self.extras.items() if k not in _SOLUTION_KEYS},
        }

    def save(self, target: str | Path) -> None:
        write_json(self.to_dict(), target)

    @classmethod
    def load(cls, source: str | Path) -> Solution:
        return load_document(source, cls.from_dict)

    @classmethod
    def from_dict(cls, data: Any, source: str = "<solution>") -> Solution:
        fail = check_document(data, SOLUTION_FORMAT, source)
        try:
            status = Status(data.get("status", ""))
        except ValueError:
            raise fail(f"field 'status' must be one of {[s.value for s in Status]}") from None
        times = {}
        for key in ("computation_time", "actuation_time", "lower_bound"):
            value = data.get(key)
            if value is not None and (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
            ):
                raise fail(f"field {key!r} must be a finite number or null, got {value!r}")
            times[key] = None if value is None else float(value)
        raw = data.get("trajectories", [])
        if not isinstance(raw, list):
            raise fail("field 'trajectories' must be a list")
        trajectories = []
        for k, td in enumerate(raw):
            if not isinstance(td, dict) or not isinstance(td.get("id"), str | int):
                raise fail(f"trajectories[{k}]: needs an 'id'")
            knots = td.get("knots")
            try:
                arr = np.asarray(knots, dtype=float)
            except (TypeError, ValueError):
                raise fail(
                    f"trajectories[{k}] (id {td['id']!r}): 'knots' must be [t, d, v] rows"
                ) from None
            if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) < 1:
                raise fail(f"trajectories[{k}] (id {td['id']!r}): 'knots' must be [t, d, v] rows")
            if not np.all(np.isfinite(arr)):
                raise fail(f"trajectories[{k}] (id {td['id']!r}): knots must be finite")
            path = None
            if "path" in td:
                where = f"trajectories[{k}] (id {td['id']!r}): 'path'"
                raw_path = td["path"]
                if not isinstance(raw_path, list) or len(raw_path) < 2:
                    raise fail(f"{where} must be a list of at least 2 points [x, y]")
                path = np.array(
                    [parse_point(pt, f"{where}[{m}]", fail) for m, pt in enumerate(raw_path)]
                )
            trajectories.append(Trajectory(id=str(td["id"]), knots=arr, path=path))
        stats = data.get("stats", {})
        return cls(
            instance=str(data.get("instance", "")),
            planner=str(data.get("planner", "")),
            status=status,
            trajectories=trajectories,
            stats=stats if isinstance(stats, dict) else {},
            extras={k: v for k, v in data.items() if k not in _SOLUTION_KEYS},
            **times,
        )


_SOLUTION_KEYS = frozenset(
    ("format", "instance", "planner", "status", "computation_time", "actuation_time")
    + ("response_time", "lower_bound", "trajectories", "stats")
)


def _trajectory_dict(t: Trajectory) -> dict[str, Any]:
    data: dict[str, Any] = {"id": t.id, "knots": t.to_list()}
    if t.path is not None:
        data["path"] = [[float(c) for c in point] for point in t.path]
    return data


CLOCKS = ("wall", "work")  # values of a planner's `clock` parameter


@dataclass(frozen=True)
class WorkRates:
    """Nominal seconds per unit of measured work: what a `work` clock charges. Measured on the
    2-core development machine (DESIGN §12, deterministic quality checks), so that a run under
    the work clock stops where a run on that machine, unloaded, would stop on average."""

    pts_robot: float = 2.0e-5  # PTS: one robot planned in one pass
    pts_side: float = 7.0e-7  # PTS: one box side of a planned robot
    model_box: float = 1.5e-5  # the conflict and timing models: one box
    cpsat_deterministic: float = 10.0  # CP-SAT: one unit of its deterministic time
    lp_iteration: float = 2.0e-5  # HiGHS: one simplex iteration of its MIP search


WORK_RATES = WorkRates()


class WorkMeter:
    """The reading of a `work` clock: the nominal seconds of work charged so far."""

    def __init__(self) -> None:
        self.seconds = 0.0

    def __call__(self) -> float:
        return self.seconds


class Clock:
    """Clock of one plan() call: R_C so far and what is left of the time limit.

    `now` is what it reads (seconds): the wall clock by default, a test's clock, or a
    `WorkMeter` (`work_clock`): then time passes only by the work the planner charges
    (`charge`), so every decision that reads the clock, and the time limit, are the same on
    a busy machine as on an idle one."""

    def __init__(
        self,
        time_limit: float | None = None,
        start: float | None = None,
        now: Callable[[], float] | None = None,
    ) -> None:
        self.now = _wall_seconds if now is None else now
        self.start = self.now() if start is None else start
        self.time_limit = time_limit

    def elapsed(self) -> float:
        return self.now() - self.start

    def remaining(self) -> float:
        """Seconds left before the time limit (inf without one)."""
        if self.time_limit is None:
            return math.inf
        return self.time_limit - self.elapsed()

    def expired(self) -> bool:
        return self.remaining() <= 0

    @property
    def counts_work(self) -> bool:
        """Whether this clock advances by charged work only (a `work` clock)."""
        return isinstance(self.now, WorkMeter)

    def charge(self, seconds: float) -> None:
        """Work done, in nominal seconds (`WORK_RATES`): advances a work clock; a wall clock
        runs by itself and ignores it."""
        if isinstance(self.now, WorkMeter):
            self.now.seconds += max(float(seconds), 0.0)

    def capped(self, time_limit: float) -> Clock:
        """The same clock with another time limit (counted from the same start)."""
        return Clock(time_limit, start=self.start, now=self.now)


def _wall_seconds() -> float:
    return time.perf_counter()  # looked up at each call: a test may slow the machine down


def new_clock(kind: str, time_limit: float | None = None) -> Clock:
    """A clock of `kind` (`CLOCKS`): "wall", or "work" (deterministic: the regression check)."""
    if kind == "wall":
        return Clock(time_limit)
    if kind == "work":
        return Clock(time_limit, start=0.0, now=WorkMeter())
    raise ValueError(f"clock must be one of {', '.join(CLOCKS)}, got {kind!r}")


def model_seconds(problem: Problem, clock: Clock) -> float:
    """What building the conflict and timing models of `problem` cost on `clock`: the measured
    seconds, or on a work clock its nominal work."""
    if clock.counts_work:
        return WORK_RATES.model_box * problem.conflicts.n_boxes
    return problem.conflicts.build_seconds


def _hint_trajectories(
    instance: Instance, hint: Solution | Sequence[Trajectory] | None
) -> list[Trajectory] | None:
    """The hint's trajectories in robot order; `InputError` if it does not cover the robots."""
    if hint is None:
        return None
    trajectories = hint.trajectories if isinstance(hint, Solution) else list(hint)
    by_id = {t.id: t for t in trajectories}
    missing = [r.id for r in instance.robots if r.id not in by_id]
    if missing or len(by_id) != instance.n:
        raise InputError(
            f"the hint does not match instance {instance.name!r}: "
            + (f"no trajectory for robot {missing[0]!r}" if missing else "other robots")
        )
    return [by_id[r.id] for r in instance.robots]


def invalid_schedule_result(
    problem: Problem, schedule: list[np.ndarray], stats: dict[str, Any], who: str, tol: float = 1e-9
) -> PlanResult | None:
    """A NO_SOLUTION/ERROR result if `schedule` breaks a box of the model, else None: a planner
    never hands out an invalid plan, whatever went wrong inside it."""
    from .timing import violated_boxes

    broken = violated_boxes(problem.conflicts, problem.timing, schedule, tol)
    if not len(broken):
        return None
    return PlanResult(
        Status.NO_SOLUTION,
        Termination.ERROR,
        stats=stats,
        message=f"internal error: {len(broken)} boxes violated by the {who} schedule",
    )


def cycle_result(problem: Problem, stats: dict[str, Any] | None = None) -> PlanResult:
    """The no-plan answer of a priority planner on a cyclic precedence graph, naming a cycle."""
    cycle = problem.precedence.find_cycle() or []
    ids = [problem.instance.robots[r].id for r in cycle]
    return PlanResult(
        Status.NO_SOLUTION,
        Termination.CYCLE,
        stats={**(stats or {}), "cycle": ids},
        message=f"the precedence graph has a cycle: {' -> '.join(ids)}",
    )


@dataclass(kw_only=True, eq=False)
class Planner(ABC):
    """Base class of every planner: parameters in `__init__`, work in `solve`.

    The built-in planners are keyword-only dataclasses: a field is a constructor parameter,
    declared once in the class that introduces it (these five in every planner), and
    `__post_init__` checks the values (each subclass calls its parent's first). A plugin may
    write its own `__init__` and pass these on to `super().__init__`.

    `plan(instance)` starts the clock, builds the conflict and timing models (inside R_C, cache
    free, DESIGN §10), calls `solve(problem, clock)` and records R_C. A planner that needs another
    planner's plan (a warm start, a horizon) calls that planner's `solve` on the same `Problem`.
    """

    name = ""  # the registry name; make_planner and the harness set it per instance
    requires: ClassVar[tuple[str, ...]] = ()  # importable modules the back end needs
    exact: ClassVar[bool] = False  # proves optimality / infeasibility
    accepts_hint: ClassVar[bool] = False  # starts from `plan(..., hint=...)` (Problem.hint)
    collision_free: ClassVar[bool] = True  # its plans keep every pair apart (the baseline
    # `synchronized` does not: its plans are verified and may be invalid rows)
    stop_rules: ClassVar[tuple[str, ...]] = ()  # values of its `stop` parameter (none: no rule)

    time_limit: float | None = None
    threads: int = 1
    slice_factor: float | None = DEFAULT_SLICE_FACTOR
    # bytes the conflict model may take (None: conflicts.default_memory_limit()); a model
    # that would take more is refused with `ModelTooLarge` before it is built
    memory_limit: float | None = None
    # what R_C and the time limit are counted on (`CLOCKS`): the wall clock, or "work",
    # the charged work only, for quality checks that must not depend on the machine's load
    clock: str = "wall"

    def __post_init__(self) -> None:
        if self.time_limit is not None and not self.time_limit > 0:
            raise ValueError(f"time_limit must be > 0, got {self.time_limit!r}")
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads!r}")
        if self.slice_factor is not None and not self.slice_factor > 0:
            raise ValueError(f"slice_factor must be > 0 or None, got {self.slice_factor!r}")
        if self.memory_limit is not None and not self.memory_limit > 0:
            raise ValueError(f"memory_limit must be > 0 (bytes) or None, got {self.memory_limit!r}")
        new_clock(self.clock)  # ValueError naming the clocks

    def plan(
        self, instance: Instance, hint: Solution | Sequence[Trajectory] | None = None
    ) -> PlanResult:
        """Plan `instance`; `hint` is a plan of it to start from (used by planners that accept
        one, see `accepts_hint`; its trajectories are matched to the robots by id)."""
        clock = new_clock(self.clock, self.time_limit)
        problem = self.build_problem(instance, hint)
        clock.charge(model_seconds(problem, clock))
        return self.finished(self.solve(problem, clock), problem, clock)

    def build_problem(
        self, instance: Instance, hint: Solution | Sequence[Trajectory] | None = None
    ) -> Problem:
        """The conflict, timing and precedence models of `instance` at this planner's slice
        factor, with the hint matched to the robots (inside R_C: call it on the run's clock)."""
        limit = default_memory_limit() if self.memory_limit is None else self.memory_limit
        return Problem.build(
            instance,
            slice_factor=self.slice_factor,
            hint=_hint_trajectories(instance, hint),
            memory_limit=limit,
        )

    def finished(self, result: PlanResult, problem: Problem, clock: Clock) -> PlanResult:
        """The result with its R_C (the clock so far), the model's statistics, and the run as
        one phase where the planner recorded none of its own."""
        result.computation_time = clock.elapsed()
        for key, value in problem.stats().items():
            result.stats.setdefault(key, value)
        if not result.phases:
            name = self.name or type(self).__name__
            result.phases = [PhaseRecord(name, result.computation_time, result.actuation_time)]
        return result

    def get_params(self) -> dict[str, Any]:
        """The constructor's parameters as they are set (scikit-learn's estimator contract):
        the options in effect, defaults included."""
        names = list(inspect.signature(type(self).__init__).parameters)[1:]
        return {name: getattr(self, name) for name in names if hasattr(self, name)}

    @abstractmethod
    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        """Schedule `problem`; respect `clock.remaining()` where the planner has a time limit."""
