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

import heapq
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..planners.base import Solution, Status
from ..planners.instance import InputError, Instance
from ..planners.trajectory import Trajectory
from .clock import held_knots
from .delays import Hold, hold_records
from .dependencies import DependencyGraph, Passings, check_plan, graph_of, read_passings
from .executor import Executor
from .motion import IdealMotion

POLICIES = ("clock", "dependencies", "reorder")
MOVING, WAITING, HELD, DONE = range(4)
ARRIVE, REACH, HOLD_END = range(3)


@dataclass
class Execution:
    """An executed plan: trajectories (instance robot order, with the plan's paths), the holds
    applied, and per robot when it waited for whom."""

    policy: str
    trajectories: list[Trajectory]
    delays: list[dict[str, Any]]
    waits: dict[str, list[dict[str, Any]]]
    stats: dict[str, Any] = field(default_factory=dict)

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
) -> Execution:
    """Execute the plan `trajectories` (instance robot order) under `holds` and `policy`.
    `passings` (from `read_passings`) may be given to reuse one reading of the plan's orders
    over many simulations (the time to read them is not the simulator's); `graph`, under
    `dependencies`, is the graph to execute instead of the plan's own (a loaded file: its
    paths must be the plan's)."""
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r} (known: {', '.join(POLICIES)})")
    began = time.perf_counter()
    if policy == "clock":
        return _clock(instance, trajectories, holds, began)
    if graph is not None and policy == "dependencies":
        followed = check_plan(instance, trajectories)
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
    run = _Run(executor, followed, holds)
    run.run()
    executed = [
        Trajectory(t.id, m.knots(), t.path) for t, m in zip(trajectories, run.motion, strict=True)
    ]
    stats = {
        "simulation_seconds": time.perf_counter() - began,
        "events": run.n_events,
        "dependencies": len(executor.src),
        "switched_groups": executor.switched,
    }
    return Execution(
        policy, executed, hold_records(instance, run.applied), run.wait_records(), stats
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
    return Execution("clock", executed, hold_records(instance, applied), {}, stats)


class _Run:
    """The event loop of a dependency execution (module docstring)."""

    def __init__(self, executor: Executor, instance: Instance, holds: list[Hold]) -> None:
        self.ex = executor
        self.instance = instance
        n = instance.n
        self.motion = [IdealMotion(r.vmax, r.tau, r.length) for r in instance.robots]
        self.holds: list[list[Hold]] = [[] for _ in range(n)]
        for h in holds:
            self.holds[h.robot].append(h)
        self.next_hold = [0] * n
        self.state = [WAITING] * n
        self.version = [0] * n
        self.watching = [math.inf] * n
        self.events: list[tuple[float, int, int, int, int]] = []
        self.seq = 0
        self.n_events = 0
        self.applied: list[tuple[Hold, float]] = []
        self.waits: list[list[list[Any]]] = [[] for _ in range(n)]
        self.now = 0.0

    def target(self, r: int) -> float:
        """Where robot r's ideal robot stops: its permission, its next hold, its goal."""
        stop = min(self.ex.limit[r], self.motion[r].length)
        if self.next_hold[r] < len(self.holds[r]):
            stop = min(stop, self.holds[r][self.next_hold[r]].arc)
        return stop

    def push(self, when: float, kind: int, r: int) -> None:
        self.seq += 1
        heapq.heappush(self.events, (when, self.seq, kind, r, self.version[r]))

    def run(self) -> None:
        for r in range(len(self.motion)):
            if self.holds[r] and self.holds[r][0].arc <= 0.0:
                self._start_hold(r, 0.0, 0.0)
            else:
                self._go(r, 0.0)
        while self.events:
            when, _, kind, r, version = heapq.heappop(self.events)
            if kind != HOLD_END and version != self.version[r]:
                continue
            self.now = when
            self.n_events += 1
            if kind == ARRIVE:
                self._arrive(r, when)
            elif kind == REACH:
                self._reach(r, when)
            else:
                self._hold_end(r, when)
        stuck = [self.instance.robots[r].id for r, s in enumerate(self.state) if s != DONE]
        if stuck:  # the graph is acyclic and holds end: cannot happen
            raise RuntimeError(f"execution stopped with robots short of their goals: {stuck[:5]}")

    def _go(self, r: int, now: float) -> None:
        """Robot r moves on if its stop moved: depart, or head for the new stop."""
        m = self.motion[r]
        stop = self.target(r)
        if self.state[r] == MOVING:
            if stop == m.position:
                return
            arrival = m.retarget(stop)
        elif self.state[r] == WAITING:
            if stop <= m.position:
                self._begin_wait(r, now)
                return
            self._end_wait(r, now)
            arrival = m.depart(now, stop)
            self.state[r] = MOVING
        else:
            return
        self.version[r] += 1
        self.push(arrival, ARRIVE, r)
        self._watch(r)

    def _watch(self, r: int) -> None:
        """Schedule robot r's report at the next arc the executor watches on its path."""
        arc = self.ex.next_watch(r)
        self.watching[r] = arc
        if math.isfinite(arc):
            when = self.motion[r].real_reach(arc)
            if math.isfinite(when):
                self.push(max(when, self.now), REACH, r)

    def _arrive(self, r: int, now: float) -> None:
        m = self.motion[r]
        m.arrive()
        self.state[r] = WAITING
        at = m.position
        if at >= m.length:
            self.state[r] = DONE
            return
        if self.next_hold[r] < len(self.holds[r]) and self.holds[r][self.next_hold[r]].arc == at:
            self._start_hold(r, now, now + m.tau)
            return
        self._begin_wait(r, now)
        if self.ex.policy == "reorder":
            self._report_waiting(r, now)

    def _start_hold(self, r: int, now: float, rest: float) -> None:
        """Robot r's ideal robot stops at its hold's arc at `now`; the real one is at rest there
        from `rest` for the hold's duration."""
        hold = self.holds[r][self.next_hold[r]]
        self.state[r] = HELD
        self.applied.append((hold, rest))
        until = rest + hold.duration
        heapq.heappush(self.events, (until, -1, HOLD_END, r, 0))
        self._apply(self.ex.held(r, hold.arc, now, until), now)

    def _reach(self, r: int, now: float) -> None:
        arc = self.watching[r]
        changed = self.ex.update(r, arc, now, self.motion[r].at(now))
        self._apply(changed, now)
        self._watch(r)

    def _hold_end(self, r: int, now: float) -> None:
        self.next_hold[r] += 1
        self.state[r] = WAITING
        self._go(r, now)
        if self.state[r] == WAITING and self.ex.policy == "reorder":
            self._report_waiting(r, now)

    def _report_waiting(self, r: int, now: float) -> None:
        """Under `reorder`: the robots r waits for report where they are, then r reports that
        it waits (the executor may switch their order)."""
        for rid in self.ex.waits_for(r):
            q = self.ex.index[rid]
            m = self.motion[q]
            self._apply(self.ex.update(q, m.average(now), now, m.at(now)), now)
        m = self.motion[r]
        self._apply(self.ex.update(r, m.average(now), now, m.position), now)

    def _apply(self, changed, now: float) -> None:
        for q in changed:
            if self.state[q] in (MOVING, WAITING):
                self._go(q, now)

    # ---------------------------------------------------------------- wait records

    def _begin_wait(self, r: int, now: float) -> None:
        if self.waits[r] and self.waits[r][-1][2] is None:
            return
        self.waits[r].append([self.motion[r].position, now, None, self.ex.waits_for(r)])

    def _end_wait(self, r: int, now: float) -> None:
        if self.waits[r] and self.waits[r][-1][2] is None:
            record = self.waits[r][-1]
            if now > record[1]:
                record[2] = now
            else:
                self.waits[r].pop()

    def wait_records(self) -> dict[str, list[dict[str, Any]]]:
        """Per robot id the waits of its ideal robot at a gate: arc, from, until, for whom."""
        out = {}
        for r, records in enumerate(self.waits):
            done = [w for w in records if w[2] is not None]
            if done:
                out[self.instance.robots[r].id] = [
                    {"arc": a, "from": t0, "until": t1, "for": who} for a, t0, t1, who in done
                ]
        return out


def simulation_speed(execution: Execution) -> float:
    """How many times faster than real time the simulation ran (executed R_A / its time)."""
    seconds = execution.stats.get("simulation_seconds", 0.0)
    return execution.actuation_time / seconds if seconds > 0 else np.inf
