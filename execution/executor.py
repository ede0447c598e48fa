"""The live execution hook (DESIGN §16): progress reports in, which robot may go how far out.

An `Executor` holds a plan's dependencies as arcs: robot B may move beyond arc g only once
robot A has reported arc h. A fleet manager calls `report(robot, arc, time)` whenever a robot
says where it is; the answer lists the robots whose permission changed, each with the arc it
may now move up to (`until`) and how many of its actions it may start (`actions`). A robot must
be able to stop at its `until`: it moves only at a speed from which it can brake before it
(v^2 / (2 amax) <= until - arc), which is what keeps a robot that is not released out of the
box it waits for. The delay simulator (`execution.simulate`) drives the same object.

Policy `reorder` (`Executor.reordering`) goes beyond the graph: when a robot j waits at a gate
for a robot i that has not reached the boxes of that pair (a tie group: a connected conflict,
whose boxes must all be passed in one order), the order of the group may switch to j first.
Conditions, all checked when j reports that it waits or when i is held (`hold`):
- i can still stop before the group: the arc it cannot stop before (`committed`) is at most
  the group's first arc on i's path, and the reversed order is one the flags allow (a side
  holding its robot's goal is never first, one holding its start never second);
- j's way through the group is free: no gate of another pair before the group's last arc on
  j's path is closed;
- nobody gets later: j, leaving now at full speed, clears the group (+ tau) before i could
  reach it even if it left at once (or at the end of its hold).
The reversed dependencies (i waits at its first arc of the group until j has reached its last
arcs) start at a robot whose way to them is free, so they close no cycle; no robot is inside
the group, so no box is entered in the wrong order. Each group switches once at most.
"""

from __future__ import annotations

import heapq
import math
from bisect import bisect_left
from dataclasses import dataclass

import numpy as np

from ..planners.instance import Instance
from .dependencies import DependencyGraph, Passings, pareto_front


@dataclass(frozen=True)
class Permission:
    """Robot `robot` may move up to arc `until` (it must be able to stop there) and may start
    its first `actions` actions of the dependency graph."""

    robot: str
    until: float
    actions: int


class Executor:
    """Dependencies as gates (see the module docstring); robots by id or by index."""

    def __init__(self, graph: DependencyGraph, instance: Instance) -> None:
        src, h, dst, g = graph.gate_arcs()
        self._setup(graph, instance, src, h, dst, g, np.full(len(src), -1))

    @classmethod
    def reordering(cls, graph: DependencyGraph, passings: Passings) -> Executor:
        """An executor of policy `reorder`: the dependencies of every tie group kept apart
        (per group, those implied by another of the group dropped, nothing else), so that a
        group's order can switch."""
        src, h, dst, g = passings.arcs()
        keep = pareto_front(passings.group, h, g)
        self = cls.__new__(cls)
        self._setup(
            graph, passings.instance, src[keep], h[keep], dst[keep], g[keep], passings.group[keep]
        )
        self._groups = _Groups(passings)
        return self

    def _setup(self, graph, instance, src, h, dst, g, group) -> None:
        n = instance.n
        self.graph = graph
        self.ids = graph.ids
        self.index = {rid: k for k, rid in enumerate(self.ids)}
        self.length = [r.length for r in instance.robots]
        self.vmax = [r.vmax for r in instance.robots]
        self.tau = [r.tau for r in instance.robots]
        self._bounds = [b.tolist() for b in graph.bounds]
        self._groups = None
        self.src, self.h = src.tolist(), h.tolist()
        self.dst, self.g = dst.tolist(), g.tolist()
        self.group = group.tolist()
        self.alive = [True] * len(self.src)
        self.met = [False] * len(self.src)
        self.progress = [0.0] * n
        self.committed = [0.0] * n
        self.hold_until = [-np.inf] * n
        self.reported = [0.0] * n  # time of each robot's last report
        self.now = 0.0
        self.switched = 0
        self._watch: list[list[tuple[float, int]]] = [[] for _ in range(n)]
        self._gates: list[dict[float, list[int]]] = [{} for _ in range(n)]  # arc -> deps
        self._open: list[dict[float, int]] = [{} for _ in range(n)]  # arc -> unmet count
        self._gate_heap: list[list[float]] = [[] for _ in range(n)]
        for e in range(len(self.src)):
            self._add(e)
        for r in range(n):
            heapq.heapify(self._watch[r])
        self.limit = [self._first_open(r) for r in range(n)]

    # ------------------------------------------------------------------ public

    @property
    def policy(self) -> str:
        return "dependencies" if self._groups is None else "reorder"

    def robot(self, robot: str | int) -> int:
        return robot if isinstance(robot, int) else self.index[robot]

    def permission(self, robot: str | int) -> Permission:
        r = self.robot(robot)
        until = self.limit[r]
        return Permission(self.ids[r], until, bisect_left(self._bounds[r], until))

    def report(
        self, robot: str | int, arc: float, time: float, committed: float | None = None
    ) -> list[Permission]:
        """Robot `robot` is at `arc` (metres along its path) at `time`; `committed` is the arc it
        could not stop before (default `arc`: at rest). The permissions that changed."""
        return [self.permission(q) for q in self.update(self.robot(robot), arc, time, committed)]

    def hold(self, robot: str | int, arc: float, time: float, until: float) -> list[Permission]:
        """Robot `robot` stops at `arc` (it will not pass it) and is held there until `until`;
        under `reorder` the robots that wait for it may be let through first. The permissions
        that changed."""
        return [self.permission(q) for q in sorted(self.held(self.robot(robot), arc, time, until))]

    def held(self, r: int, arc: float, time: float, until: float) -> set[int]:
        """`hold` by robot index: the indices of the robots whose `limit` changed."""
        self.now = max(self.now, time)
        self.committed[r] = max(self.committed[r], arc)
        self.reported[r] = time
        self.hold_until[r] = until
        changed: set[int] = set()
        if self._groups is not None:
            for q in self._waiting_for(r):
                changed |= self._try_switch(q)
        return changed

    def waits_for(self, robot: str | int) -> list[str]:
        """The robots whose progress the gate at the robot's `until` waits for."""
        r = self.robot(robot)
        gate = self.limit[r]
        deps = self._gates[r].get(gate, [])
        who = {self.src[e] for e in deps if self.alive[e] and not self.met[e]}
        return [self.ids[q] for q in sorted(who)]

    def next_watch(self, robot: str | int) -> float:
        """The next arc of this robot whose report would release someone (inf: none)."""
        heap = self._watch[self.robot(robot)]
        while heap and (self.met[heap[0][1]] or not self.alive[heap[0][1]]):
            heapq.heappop(heap)
        return heap[0][0] if heap else np.inf

    # ------------------------------------------------------------------ internal

    def update(self, r: int, arc: float, time: float, committed: float | None = None) -> set[int]:
        """`report` by robot index: the indices of the robots whose `limit` changed."""
        self.now = max(self.now, time)
        self.progress[r] = max(self.progress[r], arc)
        self.committed[r] = max(self.committed[r], arc if committed is None else committed)
        self.reported[r] = time
        changed: set[int] = set()
        heap = self._watch[r]
        while heap and heap[0][0] <= arc:
            _, e = heapq.heappop(heap)
            if self.alive[e] and not self.met[e]:
                self.met[e] = True
                self._close_one(e, changed)
        for q in list(changed):
            self._refresh(q, changed)
        if self._groups is not None and self.committed[r] >= self.limit[r]:
            changed |= self._try_switch(r)
        return changed

    def _add(self, e: int) -> None:
        self._watch[self.src[e]].append((self.h[e], e))
        self._add_gate(self.dst[e], self.g[e], e)

    def _add_gate(self, r: int, gate: float, e: int) -> None:
        self._gates[r].setdefault(gate, []).append(e)
        opened = self._open[r].get(gate, 0)
        self._open[r][gate] = opened + 1
        if opened == 0:
            heapq.heappush(self._gate_heap[r], gate)

    def _close_one(self, e: int, changed: set[int]) -> None:
        """Dependency e no longer holds its gate (met, or dropped by a switch)."""
        q, gate = self.dst[e], self.g[e]
        left = self._open[q][gate] - 1
        self._open[q][gate] = left
        if left == 0 and gate == self.limit[q]:
            changed.add(q)

    def _first_open(self, r: int) -> float:
        heap, open_ = self._gate_heap[r], self._open[r]
        while heap and open_[heap[0]] == 0:
            heapq.heappop(heap)
        return heap[0] if heap else self.length[r]

    def _refresh(self, q: int, changed: set[int]) -> None:
        limit = self._first_open(q)
        if limit == self.limit[q]:
            changed.discard(q)
        self.limit[q] = limit

    def _waiting_for(self, r: int) -> list[int]:
        """Robots stopped at a gate that an unmet dependency on robot r holds."""
        out = []
        for q in range(len(self.limit)):
            if q != r and self.committed[q] >= self.limit[q]:
                deps = self._gates[q].get(self.limit[q], [])
                if any(self.src[e] == r and self.alive[e] and not self.met[e] for e in deps):
                    out.append(q)
        return out

    def _try_switch(self, j: int) -> set[int]:
        """Switch the groups that hold robot j at its gate where `reorder` allows (module
        docstring); the robots whose limit changed."""
        changed: set[int] = set()
        gate = self.limit[j]
        groups = {
            self.group[e]
            for e in self._gates[j].get(gate, [])
            if self.alive[e] and not self.met[e] and self.group[e] >= 0
        }
        for gamma in sorted(groups):
            if self._switchable(gamma, j):
                self._switch(gamma, j, changed)
        for q in changed:
            self.limit[q] = self._first_open(q)
        return changed

    def _furthest_stop(self, i: int) -> float:
        """The furthest arc robot i may be committed to now: where it could not stop before
        at its last report, plus vmax times the time since (not beyond its permission; not at
        all while it is held)."""
        if self.now < self.hold_until[i]:
            return self.committed[i]
        moved = self.vmax[i] * (self.now - self.reported[i])
        return min(self.committed[i] + moved, max(self.limit[i], self.committed[i]))

    def _time_to_reach(self, j: int, arc: float) -> float:
        """An upper bound on the time robot j, stopped at its gate and let go now, takes to
        reach `arc`: from rest (it reported its gate as its arc), the rest-to-rest profile
        of full acceleration; still braking towards it, the ideal time plus tau."""
        x = max(arc - self.committed[j], 0.0)
        v, tau = self.vmax[j], self.tau[j]
        if self.progress[j] < self.committed[j]:
            return x / v + tau
        return math.sqrt(2.0 * tau * x / v) if x < v * tau / 2 else x / v + tau / 2

    def _switchable(self, gamma: int, j: int) -> bool:
        groups = self._groups
        assert groups is not None
        if groups.switched[gamma]:
            return False
        i = groups.other(gamma, j)
        if not groups.reversible(gamma, j):
            return False
        first_i, last_j = groups.first_arc(gamma, i), groups.last_arc(gamma, j)
        if self._furthest_stop(i) > first_i:
            return False
        # j's way through the group: every closed gate before last_j is this group's
        for arc in sorted(a for a, c in self._open[j].items() if c > 0 and a < last_j):
            if any(
                self.alive[e] and not self.met[e] and self.group[e] != gamma
                for e in self._gates[j][arc]
            ):
                return False
        reach_i = (
            max(self.now, self.hold_until[i]) + (first_i - self._furthest_stop(i)) / self.vmax[i]
        )
        return self.now + self._time_to_reach(j, last_j) <= reach_i

    def _switch(self, gamma: int, j: int, changed: set[int]) -> None:
        groups = self._groups
        assert groups is not None
        groups.switched[gamma] = True
        self.switched += 1
        i = groups.other(gamma, j)
        for e in groups.deps_into(gamma, j, self):
            self.alive[e] = False
            self._close_one(e, changed)
        changed.add(j)
        for h, g in groups.reversed_arcs(gamma, j):
            e = len(self.src)
            self.src.append(j)
            self.h.append(h)
            self.dst.append(i)
            self.g.append(g)
            self.group.append(gamma)
            self.alive.append(True)
            self.met.append(False)
            heapq.heappush(self._watch[j], (h, e))
            self._add_gate(i, g, e)
            changed.add(i)


class _Groups:
    """Per tie group of a plan's boxes: its two robots, its arcs on each, and the dependencies
    of the reversed order."""

    def __init__(self, passings: Passings) -> None:
        group = passings.group
        n_groups = int(group.max()) + 1 if len(group) else 0
        order = np.argsort(group, kind="stable")
        self._ptr = np.searchsorted(group[order], np.arange(n_groups + 1))
        self._order = order
        self.p = passings
        self.robots = passings.robot[order[self._ptr[:-1]]] if n_groups else np.zeros((0, 2), int)
        self.switched = [False] * n_groups

    def boxes(self, gamma: int) -> np.ndarray:
        return self._order[self._ptr[gamma] : self._ptr[gamma + 1]]

    def other(self, gamma: int, r: int) -> int:
        a, b = self.robots[gamma]
        return int(b if a == r else a)

    def side(self, gamma: int, r: int) -> int:
        return 0 if self.robots[gamma][0] == r else 1

    def first_arc(self, gamma: int, r: int) -> float:
        return float(self.p.lo[self.boxes(gamma), self.side(gamma, r)].min())

    def last_arc(self, gamma: int, r: int) -> float:
        return float(self.p.hi[self.boxes(gamma), self.side(gamma, r)].max())

    def reversible(self, gamma: int, j: int) -> bool:
        """May j clear every box of the group first? Not if a side of j holds its goal or a
        side of the other robot holds its start."""
        b = self.boxes(gamma)
        s = self.side(gamma, j)
        return not (self.p.goal[b, s].any() or self.p.start[b, 1 - s].any())

    def deps_into(self, gamma: int, j: int, ex: Executor) -> list[int]:
        """The group's live dependencies with j waiting."""
        return [
            e
            for arc, deps in ex._gates[j].items()
            for e in deps
            if ex.group[e] == gamma and ex.alive[e]
        ]

    def reversed_arcs(self, gamma: int, j: int) -> list[tuple[float, float]]:
        """(arc j must reach, arc the other robot waits at) of the reversed order, those
        implied by another dropped."""
        b = self.boxes(gamma)
        s = self.side(gamma, j)
        h, g = self.p.hi[b, s], self.p.lo[b, 1 - s]
        keep = pareto_front(np.zeros(len(b), dtype=np.int64), h, g)
        return list(zip(h[keep].tolist(), g[keep].tolist(), strict=True))
