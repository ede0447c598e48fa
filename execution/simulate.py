"""The delay simulator (DESIGN §16): a plan executed in continuous time under holds.

Policies: `clock` (execution.clock: the plan's timetable, nobody reacts), `dependencies` (the
plan's dependency graph, driven through an `Executor`: every robot goes as far and as fast as
its permission lets it, so what is simulated is what a fleet manager running the executor
would see) and `reorder` (the same with `Executor.reordering`, whose tie groups may switch).

Under `dependencies` and `reorder` each robot's motion is the timing model's (`motion`): an
ideal robot at vmax that stops at once at the arc it may not pass (its permission, its next
hold, its goal), and the real robot, its moving average over tau, which brakes at amax and
comes to rest tau later. Events, in time order: an ideal robot arrives where it stops; a real
robot reaches the next arc that the executor watches on its path (then it reports there, and
the robots it releases move on); a hold ends. A held robot's ideal robot stops at the hold's
arc and waits tau + the hold, so the real robot is at rest there for the whole hold; the
executor is told (`Executor.hold`) when its ideal robot stops there.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from ..planners.base import Solution, Status
from ..planners.instance import InputError, Instance
from ..planners.trajectory import Trajectory
from . import kernels
from .clock import held_knots
from .delays import Hold, hold_records
from .dependencies import DependencyGraph, Passings, check_plan, graph_of, read_passings
from .events import Holds, Log, new_loop
from .executor import Executor
from .motion import knots_of, new_motion

POLICIES = ("clock", "dependencies", "reorder")


class LegsNotSimulated(ValueError):
    """The simulator moves each robot under one speed limit along its whole path; a plan whose
    robots fly leg by leg (`Robot.leg_vmax`: airspace detours, at rest at every vertex) would
    come out breaking those limits, so it is refused rather than executed wrongly."""


@dataclass
class Execution:
    """An executed plan: trajectories (instance robot order, with the plan's paths), the holds
    applied, and per robot when it waited for whom (`waits`, gathered when first asked for)."""

    policy: str
    trajectories: list[Trajectory]
    delays: list[dict[str, Any]]
    wait_source: Callable[[], dict[str, list[dict[str, Any]]]] | None = None
    stats: dict[str, Any] = field(default_factory=dict)

    @cached_property
    def waits(self) -> dict[str, list[dict[str, Any]]]:
        return {} if self.wait_source is None else self.wait_source()

    @property
    def actuation_time(self) -> float:
        return max(t.arrival for t in self.trajectories)

    def to_solution(self, plan: Solution) -> Solution:
        """An `stsf-solution/1` of the execution, with `delays` and `waits` beside the plan's
        fields (the plan's planner and R_C; R_A the executed one)."""
        stats = dict(self.stats)
        stats.update(planned_actuation_time=plan.actuation_time, plan_planner=plan.planner)
        return Solution(
            instance=plan.instance,
            planner=f"{plan.planner}+{self.policy}",
            status=Status.FEASIBLE,
            computation_time=plan.computation_time,
            actuation_time=self.actuation_time,
            lower_bound=None,
            trajectories=self.trajectories,
            stats=stats,
            extras={"policy": self.policy, "delays": self.delays, "waits": self.waits},
        )


def simulate(
    instance: Instance,
    trajectories: list[Trajectory],
    holds: list[Hold],
    policy: str = "dependencies",
    passings: Passings | None = None,
    graph: DependencyGraph | None = None,
    executor: Executor | None = None,
) -> Execution:
    """Execute the plan `trajectories` (instance robot order) under `holds` and `policy`.
    `passings` (from `read_passings`) may be given to reuse one reading of the plan's orders
    over many simulations (the time to read them is not the simulator's); `graph`, under
    `dependencies`, is the graph to execute instead of the plan's own (a loaded file: its
    paths must be the plan's); `executor`, one of `policy` built on this plan before any
    report, is copied and used (the time to build it is not the simulator's either)."""
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r} (known: {', '.join(POLICIES)})")
    followed = passings.instance if passings is not None else check_plan(instance, trajectories)
    refuse_legs(followed)
    began = time.perf_counter()
    if policy == "clock":
        return _clock(instance, trajectories, holds, began)
    if executor is not None:
        if executor.policy != policy:
            raise ValueError(f"the executor is one of policy {executor.policy!r}, not {policy!r}")
        executor = executor.copy()
    elif graph is not None and policy == "dependencies":
        _check_graph_paths(graph, followed)
        executor = Executor(graph, followed)
    else:
        if passings is None:
            passings = read_passings(instance, trajectories)
        if policy == "dependencies":
            executor = Executor(graph_of(passings), passings.instance)
        else:
            executor = Executor.reordering(graph_of(passings, reduce=False), passings)
        followed = passings.instance
    prepared = time.perf_counter()
    execution = _Run(executor, followed, holds)
    execution.run()
    executed = execution.trajectories(trajectories)
    stats = {
        "simulation_seconds": time.perf_counter() - prepared,
        "graph_seconds": prepared - began,
        "events": execution.n_events,
        "dependencies": len(executor.state.src),
        "switched_groups": executor.switched,
    }
    return Execution(
        policy,
        executed,
        hold_records(instance, execution.applied_holds()),
        execution.wait_records,
        stats,
    )


def _check_graph_paths(graph: DependencyGraph, followed: Instance) -> None:
    """A loaded graph's actions must cover the paths the plan follows."""
    for r, robot in enumerate(followed.robots):
        if abs(graph.bounds[r][-1] - robot.length) > 1e-6 * max(1.0, robot.length):
            raise InputError(
                f"the dependency graph's actions of robot {robot.id!r} cover "
                f"{graph.bounds[r][-1]:.6g} m, the plan's path is {robot.length:.6g} m long"
            )


def _clock(instance, trajectories, holds, began) -> Execution:
    knots = [t.knots for t in trajectories]
    applied = []
    for hold in holds:  # sorted by robot and arc: each on the plan its earlier holds left
        r = hold.robot
        knots[r], start = held_knots(knots[r], instance.robots[r].amax, hold.arc, hold.duration)
        applied.append((hold, start))
    executed = [Trajectory(t.id, k, t.path) for t, k in zip(trajectories, knots, strict=True)]
    stats = {"simulation_seconds": time.perf_counter() - began}
    return Execution("clock", executed, hold_records(instance, applied), None, stats)


def refuse_legs(followed: Instance) -> None:
    """`LegsNotSimulated` when a robot of the instance the plan follows flies leg by leg."""
    legs = [robot.id for robot in followed.robots if robot.leg_vmax is not None]
    if legs:
        more = f" (+{len(legs) - 3} more)" if len(legs) > 3 else ""
        raise LegsNotSimulated(
            f"robots {', '.join(legs[:3])}{more} fly their paths leg by leg (leg_vmax: airspace "
            "detours); the simulator moves a robot under one speed limit and does not execute "
            "such plans yet (their dependency graph is valid: stsf export dependencies)"
        )


class _Run:
    """A dependency execution: the compiled event loop (`kernels.run`) on the executor's state."""

    def __init__(self, executor: Executor, instance: Instance, holds: list[Hold]) -> None:
        self.ex = executor
        self.instance = instance
        st = executor.state
        n = instance.n
        self.holds = holds
        robot = np.array([h.robot for h in holds], dtype=np.int64)
        self.hl = Holds(
            np.searchsorted(robot, np.arange(n + 1)).astype(np.int64),
            np.array([h.arc for h in holds], dtype=float),
            np.array([h.duration for h in holds], dtype=float),
            np.full(len(holds), np.nan),
        )
        room = 2 * (np.diff(st.gate_ptr) + np.diff(self.hl.ptr)) + 6
        self.motion = new_motion(st.vmax, st.tau, st.length, room)
        self.log = Log(np.zeros((int(room.sum()), 5)), np.zeros(1, dtype=np.int64))
        capacity = 4 * (len(st.gate_arc) + len(st.src) + n + len(holds)) + 64
        self.loop = new_loop(n, capacity, executor.policy == "reorder")

    @property
    def n_events(self) -> int:
        return int(self.loop.counters[kernels.EVENTS])

    def run(self) -> None:
        if not kernels.run(self.ex.state, self.motion, self.loop, self.hl, self.log):
            # the graph is acyclic and holds end: cannot happen
            raise RuntimeError("the execution stopped with robots short of their goals")

    def trajectories(self, plan: list[Trajectory]) -> list[Trajectory]:
        return [Trajectory(t.id, knots_of(self.motion, r), t.path) for r, t in enumerate(plan)]

    def applied_holds(self) -> list[tuple[Hold, float]]:
        return [(h, float(s)) for h, s in zip(self.holds, self.hl.start, strict=True)]

    def wait_records(self) -> dict[str, list[dict[str, Any]]]:
        """Per robot id the waits of its ideal robot at a gate: arc, from, until, and for whom
        (the robots whose dependencies at that gate were met, or retired by a switch, after
        the wait began)."""
        st = self.ex.state
        rows = self.log.rows[: self.log.count[0]]
        rows = rows[rows[:, 4] > rows[:, 3]]
        gate = rows[:, 1].astype(np.int64)
        first, last = st.gate_dep_ptr[gate], st.gate_dep_ptr[gate + 1]
        row_of = np.repeat(np.arange(len(rows)), last - first)
        deps = st.gate_dep[
            np.repeat(first - np.cumsum(np.r_[0, (last - first)[:-1]]), last - first)
            + np.arange(len(row_of))
        ]
        late = (st.met[deps] & (st.met_time[deps] >= rows[row_of, 3])) | (
            ~st.alive[deps] & ~st.met[deps]
        )
        who: list[set[str]] = [set() for _ in range(len(rows))]
        ids = [r.id for r in self.instance.robots]
        for k, q in zip(row_of[late].tolist(), st.src[deps[late]].tolist(), strict=True):
            who[k].add(ids[q])
        out: dict[str, list[dict[str, Any]]] = {}
        for k, (robot, _, arc, t0, t1) in enumerate(rows.tolist()):
            out.setdefault(ids[int(robot)], []).append(
                {"arc": arc, "from": t0, "until": t1, "for": sorted(who[k])}
            )
        return out


def simulation_speed(execution: Execution) -> float:
    """How many times faster than real time the simulation ran (executed R_A / its time)."""
    seconds = execution.stats.get("simulation_seconds", 0.0)
    return execution.actuation_time / seconds if seconds > 0 else np.inf
