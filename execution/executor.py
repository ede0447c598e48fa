"""The live execution hook (DESIGN §16): progress reports in, which robot may go how far out.

An `Executor` holds a plan's dependencies as gates: robot B may move beyond arc g only once
robot A has reported arc h. A fleet manager calls `report(robot, arc, time)` whenever a robot
says where it is; the answer lists the robots whose permission changed, each with the arc it
may now move up to (`until`) and how many of its actions it may start (`actions`). A robot must
be able to stop at its `until`: it moves only at a speed from which it can brake before it
(v^2 / (2 amax) <= until - arc). That is what keeps a robot that is not released out of the box
it waits for. The delay simulator (`execution.simulate`) drives the same object: its state is a
tuple of arrays (`Gates`) and the same compiled functions answer both.

Policy `reorder` (`Executor.reordering`) goes beyond the graph: when a robot j waits at a gate
for a robot i that has not reached the boxes of that pair (a tie group: overlapping boxes of
one pair, which must all be passed in one order), the group's order may switch to j first.
Conditions, checked when j reports that it waits and when i is held (`hold`):
- i can still stop before the group: the furthest arc it may be committed to (the arc it could
  not stop before at its last report, plus vmax times the time since, within its permission)
  is at most the group's first arc on i's path; and the flags allow j first (a side holding
  its robot's goal is never first, one holding its start never second);
- all or none: with it go every group with a closed gate on j's way through it (up to the
  last arc on j's path of the groups taken so far, `try_switch`), each passing the test
  above; then nothing holds j up to that arc;
- it pays: j, let go now, reaches the group's last arc on its path (the rest-to-rest profile
  from its gate) within SWITCH_AHEAD times the time i needs at the least to reach the group's
  first arc on its own (leaving at once, or at the end of its hold, at vmax) plus
  SWITCH_PASS times i's own passage through the group at vmax (a timing rule, not a safety
  one: i may wait a little so that j does not wait long).
The reversed dependencies (i waits at its arcs of the group until j has reached its arcs) are
all there from the start, dormant; switching wakes them and retires the group's others. Their
source, j, needs no one else to reach them (its way is free), so they close no cycle; no
robot is inside the group, so no box is entered in the wrong order. A group switches once at most.
"""

from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..milp.model import possible_orders
from ..planners.instance import Instance
from .dependencies import DependencyGraph, Passings, pareto_front
from .kernels import _advance_all, hold, report


@dataclass(frozen=True)
class Permission:
    """Robot `robot` may move up to arc `until` (it must be able to stop there) and may start
    its first `actions` actions of the dependency graph."""

    robot: str
    until: float
    actions: int


class Gates(NamedTuple):
    """The executor's state (arrays; `Executor` and the simulator's compiled loop share it).
    Dependency e: robot dst[e] may not pass g[e] until robot src[e] has reported h[e]."""

    src: np.ndarray
    h: np.ndarray
    dst: np.ndarray
    g: np.ndarray
    alive: np.ndarray  # bool: holds (a dormant reversed one, or one retired by a switch: not)
    met: np.ndarray  # bool: its source reported h
    met_time: np.ndarray
    group: np.ndarray  # tie group, -1: none (policy dependencies)
    watch_ptr: np.ndarray  # per source robot its dependencies by h: watch[ptr[r]:ptr[r + 1]]
    watch: np.ndarray
    watch_pos: np.ndarray  # next one to look at
    gate_ptr: np.ndarray  # per target robot its distinct gate arcs, ascending
    gate_arc: np.ndarray
    gate_open: np.ndarray  # live dependencies not met, per gate
    dep_gate: np.ndarray
    gate_dep_ptr: np.ndarray  # per gate its dependencies
    gate_dep: np.ndarray
    first_open: np.ndarray  # per robot its first gate with gate_open > 0 (gate_ptr[r + 1]: none)
    limit: np.ndarray  # per robot the arc it may move up to
    length: np.ndarray
    vmax: np.ndarray
    tau: np.ndarray
    progress: np.ndarray  # last reported arc
    committed: np.ndarray  # arc it could not stop before, at its last report
    reported: np.ndarray  # time of its last report
    hold_until: np.ndarray
    clock: np.ndarray  # [latest time reported]
    counts: np.ndarray  # [groups switched, stamp of the last `try_switch`]
    changed: np.ndarray  # robots whose limit changed (a list: changed[:n_changed[0]])
    is_changed: np.ndarray
    n_changed: np.ndarray
    group_robot: np.ndarray  # (groups, 2)
    group_first: np.ndarray  # (groups, 2) the group's first arc on each side's path
    group_last: np.ndarray  # (groups, 2) its last arc
    group_may_lead: np.ndarray  # (groups, 2) bool: side d's robot may clear it first
    group_switched: np.ndarray
    group_mark: np.ndarray  # the stamp of the `try_switch` that chose the group
    group_dep_ptr: np.ndarray
    group_dep: np.ndarray


def _csr(keys: np.ndarray, n: int, by: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entries grouped by `keys` (0..n-1), ascending `by` within a key: (ptr, entries)."""
    order = np.lexsort((by, keys)).astype(np.int64)
    ptr = np.searchsorted(keys[order], np.arange(n + 1)).astype(np.int64)
    return ptr, order


def build_gates(instance: Instance, src, h, dst, g, alive, group, groups=None) -> Gates:
    """The state of an executor of these dependencies (see `Gates`)."""
    n, m = instance.n, len(src)
    src, dst = np.asarray(src, np.int64), np.asarray(dst, np.int64)
    h, g = np.asarray(h, np.float64), np.asarray(g, np.float64)
    watch_ptr, watch = _csr(src, n, h)
    key = np.lexsort((g, dst))
    fresh = np.r_[True, (dst[key][1:] != dst[key][:-1]) | (g[key][1:] != g[key][:-1])]
    dep_gate = np.empty(m, np.int64)
    dep_gate[key] = np.cumsum(fresh) - 1
    gate_arc = g[key][fresh]
    gate_owner = dst[key][fresh]
    gate_ptr = np.searchsorted(gate_owner, np.arange(n + 1)).astype(np.int64)
    gate_dep_ptr = np.searchsorted(dep_gate[key], np.arange(len(gate_arc) + 1)).astype(np.int64)
    gate_open = np.bincount(dep_gate[alive], minlength=len(gate_arc)).astype(np.int64)
    length = np.array([r.length for r in instance.robots])
    if groups is None:
        groups = (
            np.zeros((0, 2), np.int64),
            np.zeros((0, 2)),
            np.zeros((0, 2)),
            np.zeros((0, 2), bool),
        )
    n_groups = len(groups[0])
    group = np.asarray(group, np.int64)
    if n_groups:
        group_dep_ptr, group_dep = _csr(group, n_groups, np.arange(m))
    else:
        group_dep_ptr, group_dep = np.zeros(1, np.int64), np.zeros(0, np.int64)
    state = Gates(
        *(
            np.ascontiguousarray(x)
            for x in (
                src,
                h,
                dst,
                g,
                np.asarray(alive, bool).copy(),
                np.zeros(m, bool),
                np.full(m, np.inf),
                group,
                watch_ptr,
                watch,
                watch_ptr[:-1].copy(),
                gate_ptr,
                gate_arc,
                gate_open,
                dep_gate,
                gate_dep_ptr,
                key.astype(np.int64),
                gate_ptr[:-1].copy(),
                length.copy(),
                length,
                np.array([r.vmax for r in instance.robots]),
                np.array([r.tau for r in instance.robots]),
                np.zeros(n),
                np.zeros(n),
                np.zeros(n),
                np.full(n, -np.inf),
                np.zeros(1),
                np.zeros(2, np.int64),
                np.zeros(n, np.int64),
                np.zeros(n, bool),
                np.zeros(1, np.int64),
                np.asarray(groups[0], np.int64),
                np.asarray(groups[1], float),
                np.asarray(groups[2], float),
                np.asarray(groups[3], bool),
                np.zeros(n_groups, bool),
                np.zeros(n_groups, np.int64),
                group_dep_ptr,
                group_dep,
            )
        )
    )
    _advance_all(state)
    state.is_changed[:] = False
    state.n_changed[0] = 0
    return state


class Executor:
    """Dependencies as gates (module docstring); robots by id or by index."""

    def __init__(self, graph: DependencyGraph, instance: Instance) -> None:
        src, h, dst, g = graph.gate_arcs()
        self._init(
            graph,
            build_gates(instance, src, h, dst, g, np.ones(len(src), bool), np.full(len(src), -1)),
            "dependencies",
        )

    @classmethod
    def reordering(cls, graph: DependencyGraph, passings: Passings) -> Executor:
        """An executor of policy `reorder`: per tie group the dependencies of both orders
        (those implied by another of the same group and order dropped), the plan's awake."""
        self = cls.__new__(cls)
        self._init(graph, _reorder_gates(passings), "reorder")
        return self

    def _init(self, graph: DependencyGraph, state: Gates, policy: str) -> None:
        self.graph, self.state, self.policy = graph, state, policy
        self._bounds = [b.tolist() for b in graph.bounds]
        self.ids = graph.ids
        self.index = {rid: k for k, rid in enumerate(self.ids)}

    def copy(self) -> Executor:
        """An executor of the same dependencies in the state this one is in (a fresh one to
        execute again, when taken before the first report)."""
        other = Executor.__new__(Executor)
        other._init(self.graph, Gates(*(a.copy() for a in self.state)), self.policy)
        return other

    def robot(self, robot: str | int) -> int:
        return robot if isinstance(robot, int) else self.index[robot]

    @property
    def switched(self) -> int:
        return int(self.state.counts[0])

    def permission(self, robot: str | int) -> Permission:
        r = self.robot(robot)
        until = float(self.state.limit[r])
        return Permission(self.ids[r], until, bisect_left(self._bounds[r], until))

    def report(
        self, robot: str | int, arc: float, time: float, committed: float | None = None
    ) -> list[Permission]:
        """Robot `robot` is at `arc` (metres along its path) at `time`; `committed` is the arc it
        could not stop before (default `arc`: at rest). The permissions that changed."""
        r = self.robot(robot)
        reported = float(arc) if committed is None else float(committed)
        report(self.state, r, float(arc), reported, float(time), self.policy == "reorder")
        return self._changed()

    def hold(self, robot: str | int, arc: float, time: float, until: float) -> list[Permission]:
        """Robot `robot` stops at `arc` (it will not pass it) and is held there until `until`;
        under `reorder` the robots that wait for it may be let through first. The permissions
        that changed."""
        hold(
            self.state,
            self.robot(robot),
            float(arc),
            float(time),
            float(until),
            self.policy == "reorder",
        )
        return self._changed()

    def waits_for(self, robot: str | int) -> list[str]:
        """The robots whose progress the gate at the robot's `until` waits for."""
        st, r = self.state, self.robot(robot)
        k = st.first_open[r]
        if k >= st.gate_ptr[r + 1]:
            return []
        deps = st.gate_dep[st.gate_dep_ptr[k] : st.gate_dep_ptr[k + 1]]
        who = {int(st.src[e]) for e in deps if st.alive[e] and not st.met[e]}
        return [self.ids[q] for q in sorted(who)]

    def _changed(self) -> list[Permission]:
        st = self.state
        robots = sorted(int(q) for q in st.changed[: st.n_changed[0]])
        st.is_changed[robots] = False
        st.n_changed[0] = 0
        return [self.permission(q) for q in robots]


def _reorder_gates(passings: Passings) -> Gates:
    """Both orders of every tie group: the plan's awake, the other dormant where the flags
    allow it and the plan passed the whole group in one order."""
    p = passings
    b = np.arange(p.n_boxes)
    first = p.first
    rows = []
    for d in (0, 1):
        rows.append(
            (
                p.robot[b, d],
                p.hi[b, d],
                p.robot[b, 1 - d],
                p.lo[b, 1 - d],
                np.full(p.n_boxes, d),
                first == d,
            )
        )
    src, h, dst, g, lead, awake = (np.concatenate(parts) for parts in zip(*rows, strict=True))
    box = np.concatenate([b, b])
    group = p.group[box]
    n_groups = int(p.group.max()) + 1 if p.n_boxes else 0
    allowed = possible_orders(p)
    may_lead = np.ones((n_groups, 2), bool)
    np.logical_and.at(may_lead[:, 0], p.group, allowed[:, 0])
    np.logical_and.at(may_lead[:, 1], p.group, allowed[:, 1])
    head = _group_head(p.group, n_groups)
    plan_lead = first[head]
    one_order = np.ones(n_groups, bool)
    np.logical_and.at(one_order, p.group, first == plan_lead[p.group])
    # the other order exists only where it may be taken
    possible = awake | (may_lead[group, lead] & one_order[group])
    keep = possible & pareto_front(group * 2 + lead, h, g)
    robots = p.robot[head]
    first_arc = np.full((n_groups, 2), np.inf)
    last_arc = np.full((n_groups, 2), -np.inf)
    for d in (0, 1):
        np.minimum.at(first_arc[:, d], p.group, p.lo[:, d])
        np.maximum.at(last_arc[:, d], p.group, p.hi[:, d])
    lead_ok = may_lead & one_order[:, None]
    lead_ok[np.arange(n_groups), plan_lead] = False  # the plan's order is already awake
    return build_gates(
        p.instance,
        src[keep],
        h[keep],
        dst[keep],
        g[keep],
        awake[keep],
        group[keep],
        (robots, first_arc, last_arc, lead_ok),
    )


def _group_head(group: np.ndarray, n_groups: int) -> np.ndarray:
    """A box of every group."""
    head = np.zeros(n_groups, np.int64)
    head[group[::-1]] = np.arange(len(group))[::-1]
    return head
