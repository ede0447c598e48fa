"""Flights: drones on their fastest leg-by-leg motions, scheduled by when they leave each vertex
(DESIGN §15).

A drone's *flight* is its fastest rest-to-rest motion along each leg of its path (accelerate at
amax, cruise at the leg's speed limit, brake to rest at the leg's end: `fastest_knots`), with a
hover of any length at every vertex, its start included. A schedule is the departure time from
every vertex. Nothing is idealised: the motion between departures is fixed, so the times at
which the drone is inside a box side are exact, not padded by tau as in the timing model of
DESIGN §6, and two drones may follow each other at speed as closely as the boxes allow.

Correctness is the argument of §6 with exact windows: on the shared box cover (a finer one,
FLIGHT_SLICE_FACTOR: a box reaches at most that share of the safety distance beyond the
obstacle), if for every box the times its two drones are inside their sides do not overlap, no
two drones are ever in the same box together, and as every obstacle point lies in the interior
of a box, they never touch. The windows of a side follow from the schedule: entry at the
departure from the vertex before it plus the time the leg's motion takes to reach the side's
start, exit likewise at its end; a side that holds a vertex also covers the hover there.

The search (`Flights.schedule`) is prioritized: drones one by one in a topological order of
the precedence graph (DESIGN §7: every drone can then wait at its start, so every one is
scheduled), the drones with the longest flights first; each gets its earliest arrival against
the drones before it by safe-interval search on the chain of its vertices (a state is a vertex
and a safe hover interval there, with the earliest arrival in it: hovering is always allowed,
so arriving earlier in the same interval never hurts). `Flights.evolve` then raises the drone
that arrives last above the drones that delay it, as the paper's ordering evolution does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..planners.conflicts import build_conflict_model, update_conflict_model
from ..planners.geometry import kernel_helper, lazy_njit
from ..planners.instance import Instance, Robot
from ..planners.precedence import PrecedenceGraph, precedence_edges
from ..planners.trajectory import Trajectory
from .synchronized import rest_to_rest_knots

# Boxes a quarter of the safety distance long: on the return home of 1,000 generated drones
# (text -> grid, fixed) R_A 87.3 s at 1 (the timing model's default), 77.9 s (the static
# bound) at 0.25; over eight design transitions of 200-1,000 drones 0.25 beat 0.5 on seven
# (1.001 / 1.018 x the bound, 1.129 / 1.245, 1.069 / 1.183, ...). Beyond LARGE_FLEET drones
# half as many boxes (0.5): the return home of 20,000 has 11 million at 0.25.
FLIGHT_SLICE_FACTOR = 0.25
LARGE_FLEET = 5000
LARGE_SLICE_FACTOR = 0.5


def flight_slice_factor(n: int) -> float:
    """The box length of the flights of n drones, in safety distances."""
    return FLIGHT_SLICE_FACTOR if n <= LARGE_FLEET else LARGE_SLICE_FACTOR


WINDOW_MARGIN = 1e-6  # s added to every window on both sides (rounding in the inverse times)
KNOT_GAP = 1e-9  # hovers shorter than this are dropped (DESIGN §6: near-duplicate knots)
INF = math.inf


def fastest_knots(robot: Robot) -> list[np.ndarray]:
    """The fastest rest-to-rest motion along every leg of the robot's path (knots [t, d, v] from
    the leg's start, d along the leg): one leg at vmax for a robot that passes its vertices at
    speed, else each leg at its own limit (`Robot.leg_vmax`)."""
    if robot.leg_vmax is None:
        return [rest_to_rest_knots(robot)]
    out = []
    for leg, speed in zip(np.diff(robot.cumulative_length), robot.leg_vmax, strict=True):
        line = Robot("leg", robot.radius, float(speed), robot.amax, np.array([[0.0, 0], [leg, 0]]))
        out.append(rest_to_rest_knots(line))
    return out


def time_to_reach(knots: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The first time the motion of `knots` (constant acceleration between knots, d rising)
    reaches each distance of `d`; 0 at or before the start, the last knot's time at or after
    its end."""
    knots = np.ascontiguousarray(knots, dtype=np.float64)
    d = np.ascontiguousarray(np.atleast_1d(d), dtype=np.float64)
    zero = np.zeros(len(d), dtype=np.int64)
    legs = (np.zeros(1), np.array([0, len(knots)], dtype=np.int64))
    _, times = _kernels()[0](
        zero, d, zero, np.ones(len(d), np.int64), *legs, knots[:, 0], knots[:, 1], knots[:, 2], True
    )
    return times


@dataclass(frozen=True, eq=False)
class _Sides:
    """Every box side (B, 2) as a window of the schedule: entry = dep[leg_lo] + off_lo (-inf
    with a start flag), exit = dep[leg_hi] + off_hi (inf with a goal flag)."""

    leg_lo: np.ndarray
    off_lo: np.ndarray
    leg_hi: np.ndarray
    off_hi: np.ndarray


class Flights:
    """The flights of an instance's drones on its paths (module docstring): the box cover, each
    drone's fastest leg motions, and the windows of every box side."""

    def __init__(
        self,
        instance: Instance,
        slice_factor: float | None = None,
        previous: Flights | None = None,
    ) -> None:
        """The flights of `instance` on boxes of `slice_factor` (default
        `flight_slice_factor`); with `previous` (the flights of the same drones on other
        paths) its box cover is updated rather than rebuilt: only the pairs of a drone whose
        path changed are computed (`update_conflict_model`)."""
        self.instance = instance
        if previous is None:
            factor = flight_slice_factor(instance.n) if slice_factor is None else slice_factor
            self.conflicts = build_conflict_model(instance, slice_factor=factor)
        else:
            changed = [
                k
                for k, (a, b) in enumerate(
                    zip(previous.instance.robots, instance.robots, strict=True)
                )
                if a.path.shape != b.path.shape or not np.array_equal(a.path, b.path)
            ]
            self.conflicts = update_conflict_model(previous.conflicts, instance, changed)
        # the motions of drones on the same paths as in `previous` are its own
        kept: list = [None] * instance.n
        if previous is not None:
            moved = set(changed)
            kept = [None if k in moved else m for k, m in enumerate(previous.motions)]
        self.motions: list[list[np.ndarray]] = [
            fastest_knots(r) if mine is None else mine
            for r, mine in zip(instance.robots, kept, strict=True)
        ]
        self.durations = [np.array([m[-1, 0] for m in motion]) for motion in self.motions]
        self.vertices = [
            r.cumulative_length if r.leg_vmax is not None else r.cumulative_length[[0, -1]]
            for r in instance.robots
        ]
        self.alone = np.array([float(d.sum()) for d in self.durations])
        sizes = [len(d) for d in self.durations]
        self.leg_offset = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.sides = self._sides()
        self._kernel_args = self._flat_arrays()
        self.precedence = PrecedenceGraph.from_edges(instance.n, precedence_edges(self.conflicts))

    @property
    def n(self) -> int:
        return self.instance.n

    def _sides(self) -> _Sides:
        """Every side's leg and time offsets, for all drones at once: the legs and knots of
        every drone concatenated, each side's ends looked up in its drone's legs and its leg's
        knots (`_side_offsets`, compiled: a show of 20,000 drones has 22 million side ends)."""
        cm = self.conflicts
        sizes = np.array([len(m) for m in self.motions], dtype=np.int64)
        first = np.concatenate([[0], np.cumsum(sizes)])[:-1].astype(np.int64)
        leg_start = np.concatenate([v[:-1] for v in self.vertices]).astype(np.float64)
        knots = [k for motion in self.motions for k in motion]
        ptr = np.concatenate([[0], np.cumsum([len(k) for k in knots])]).astype(np.int64)
        flat = np.concatenate(knots)
        kt, kd, kv = (np.ascontiguousarray(flat[:, c]) for c in range(3))
        robot = np.ascontiguousarray(cm.robot.reshape(-1), dtype=np.int64)
        shape = cm.lo.shape
        out = []
        for ends, at_start in ((cm.lo, True), (cm.hi, False)):
            d = np.ascontiguousarray(ends.reshape(-1), dtype=np.float64)
            leg, off = _kernels()[0](robot, d, first, sizes, leg_start, ptr, kt, kd, kv, at_start)
            out += [leg.reshape(shape), off.reshape(shape)]
        return _Sides(out[0], out[1], out[2], out[3])

    def _flat_arrays(self) -> tuple:
        """What `_earliest_kernel` reads after (r, planned, dep): the box index, the boxes'
        robots and flags, the sides' legs and offsets, the drones' first legs and every leg's
        duration, contiguous."""
        cm, s = self.conflicts, self.sides
        ptr, entries = cm.box_index()
        flat = [np.asarray(ptr, dtype=np.int64), entries, cm.robot, cm.start, cm.goal]
        flat += [s.leg_lo, s.off_lo, s.leg_hi, s.off_hi, self.leg_offset]
        flat.append(np.concatenate(self.durations).astype(np.float64))
        return tuple(np.ascontiguousarray(a) for a in flat)

    # ------------------------------------------------------------------ windows

    def windows(self, boxes: np.ndarray, side: np.ndarray, dep: np.ndarray) -> tuple:
        """(entry, exit) of the given sides under the flat departures `dep` (`leg_offset`)."""
        cm, s = self.conflicts, self.sides
        base = self.leg_offset[cm.robot[boxes, side]]
        entry = dep[base + s.leg_lo[boxes, side]] + s.off_lo[boxes, side]
        exit_ = dep[base + s.leg_hi[boxes, side]] + s.off_hi[boxes, side]
        entry = np.where(cm.start[boxes, side], -INF, entry)
        exit_ = np.where(cm.goal[boxes, side], INF, exit_)
        return entry, exit_

    # ------------------------------------------------------------------ one drone

    def earliest(self, r: int, planned: np.ndarray, dep: np.ndarray) -> np.ndarray:
        """Departures per vertex of drone r with the earliest arrival against the drones
        `planned` (a mask) flying the flat departures `dep`; ValueError when none exists (only
        against drones that break the precedence order). Compiled (`_earliest_kernel`: the
        numpy form spent 0.2 ms a drone on its calls, 4 s a pass at 20,000 drones)."""
        planned = np.ascontiguousarray(planned, dtype=np.bool_)
        dep = np.ascontiguousarray(dep, dtype=np.float64)
        out, failed = _earliest_kernel(r, planned, dep, *self._kernel_args, WINDOW_MARGIN)
        if failed >= 0:
            where = "its start" if failed == 0 else f"vertex {failed}"
            raise ValueError(f"drone {r} finds no safe hover interval at {where}")
        return out

    # ------------------------------------------------------------------ all drones

    def initial_order(self, cycles: bool = False) -> list[int]:
        """A topological order of the precedence graph, the drones with the longest flight
        after them first: a drone's key is the longest flight among itself and every drone
        that has to wait for it (its descendants), so a drone that others wait for goes as
        early as the one it holds up. A graph with a cycle is a ValueError, or with `cycles`
        the order of its graph without the edges inside strongly connected components (a
        drone of a cycle may then find no schedule: `schedule` raises)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        graph = self.precedence
        if graph.topological_order() is None:
            if not cycles:
                raise ValueError("the precedence graph has a cycle")
            edges = np.array([(u, v) for u in range(self.n) for v in graph.successors[u]])
            matrix = coo_matrix((np.ones(len(edges)), edges.T), shape=(self.n, self.n))
            _, label = connected_components(matrix, directed=True, connection="strong")
            across = edges[label[edges[:, 0]] != label[edges[:, 1]]]
            graph = PrecedenceGraph.from_edges(self.n, across)
        plain = graph.topological_order()
        assert plain is not None
        key = self.alone.copy()
        for r in reversed(plain):
            for s in graph.successors[r]:
                key[r] = max(key[r], key[s])
        priority = list(zip((-key).tolist(), (-self.alone).tolist(), strict=True))
        order = graph.topological_order(priority=priority)
        assert order is not None
        return order

    def schedule(
        self, order: Sequence[int], dep: np.ndarray | None = None, first: int = 0
    ) -> np.ndarray:
        """Flat departures (`leg_offset`) of every drone, planned in `order` from position
        `first` on (the drones before it keep `dep`'s)."""
        dep = np.zeros(self.leg_offset[-1]) if dep is None else dep.copy()
        planned = np.zeros(self.n, dtype=bool)
        planned[list(order[:first])] = True
        for r in order[first:]:
            dep[self.leg_offset[r] : self.leg_offset[r + 1]] = self.earliest(r, planned, dep)
            planned[r] = True
        return dep

    def schedule_repaired(self, order: Sequence[int], repairs: int) -> tuple[list[int], np.ndarray]:
        """`schedule` of `order` where a drone that finds no flight (one of a precedence cycle,
        planned after drones it must go before) is moved, up to `repairs` times, to just
        before the first planned drone it has a precedence edge with, and the drones from
        there on planned again: (the order flown, its departures); ValueError when a drone
        still finds none."""
        order = list(order)
        dep = np.zeros(self.leg_offset[-1])
        planned = np.zeros(self.n, dtype=bool)
        graph = self.precedence
        at, moves = 0, 0
        while at < len(order):
            r = order[at]
            try:
                dep[self.leg_offset[r] : self.leg_offset[r + 1]] = self.earliest(r, planned, dep)
            except ValueError:
                linked = [order.index(q) for q in (*graph.predecessors[r], *graph.successors[r])]
                before = [p for p in linked if p < at]
                if moves >= repairs or not before:
                    raise
                moves += 1
                to = min(before)
                order.insert(to, order.pop(at))
                planned[order[to:]] = False
                at = to
                continue
            planned[r] = True
            at += 1
        return order, dep

    def arrivals(self, dep: np.ndarray) -> np.ndarray:
        """Every drone's arrival at its goal."""
        last = self.leg_offset[1:] - 1
        return dep[last] + np.array([float(d[-1]) for d in self.durations])

    def delayed_by(self, r: int, dep: np.ndarray, planned: np.ndarray) -> list[int]:
        """The planned drones whose windows drone r's schedule waits for: partners of the sides
        it enters right after they leave (within 1e-6 s)."""
        cm = self.conflicts
        boxes, side = cm.boxes_of(r)
        other = 1 - side
        partner = cm.robot[boxes, other]
        keep = planned[partner]
        boxes, side, other, partner = boxes[keep], side[keep], other[keep], partner[keep]
        mine, _ = self.windows(boxes, side, dep)
        _, theirs = self.windows(boxes, other, dep)
        tight = np.abs(mine - theirs) <= 10 * WINDOW_MARGIN
        return sorted(set(partner[tight].tolist()))

    def trajectories(self, dep: np.ndarray) -> list[Trajectory]:
        """The realized flights: knots of every leg's motion at its departure, at rest between."""
        out = []
        for r, robot in enumerate(self.instance.robots):
            rows = [np.zeros((1, 3))]
            last = 0.0
            for k, motion in enumerate(self.motions[r]):
                leave = float(dep[self.leg_offset[r] + k])
                if leave - last > KNOT_GAP:
                    rows.append(np.array([[leave, self.vertices[r][k], 0.0]]))
                else:
                    leave = last
                leg = motion[1:].copy()
                leg[:, 0] += leave
                leg[:, 1] += self.vertices[r][k]
                rows.append(leg)
                last = float(leg[-1, 0])
            knots = np.vstack(rows)
            knots[-1, 1] = robot.length
            out.append(Trajectory(robot.id, knots))
        return out


@kernel_helper
def _vertex_chain(durations, h_ptr, h_lo, h_hi, l_ptr, l_lo, l_hi):  # pragma: no cover
    """Safe-interval search on a chain of legs (numba). Hover regions (h_*) and forbidden
    departures (l_*) are open intervals sorted per vertex / per leg. Returns the departures and
    -1, or (zeros, the vertex where the search died)."""
    legs = len(durations)
    # safe hover intervals per vertex: closed, in [0, inf)
    s_ptr = np.zeros(legs + 2, np.int64)
    s_lo = np.empty(len(h_lo) + legs + 1)
    s_hi = np.empty(len(h_lo) + legs + 1)
    m = 0
    for v in range(legs + 1):
        s_ptr[v] = m
        at = 0.0
        for q in range(h_ptr[v], h_ptr[v + 1]):
            lo, hi = h_lo[q], h_hi[q]
            if not hi > lo:
                continue
            if lo > at:
                s_lo[m], s_hi[m] = at, lo
                m += 1
            if hi > at:
                at = hi
        if at < np.inf:
            s_lo[m], s_hi[m] = at, np.inf
            m += 1
    s_ptr[legs + 1] = m
    # forbidden departures per leg, merged (disjoint, ascending)
    f_ptr = np.zeros(legs + 1, np.int64)
    f_lo = np.empty(len(l_lo))
    f_hi = np.empty(len(l_lo))
    m = 0
    for k in range(legs):
        f_ptr[k] = m
        for q in range(l_ptr[k], l_ptr[k + 1]):
            lo, hi = l_lo[q], l_hi[q]
            if not hi > lo:
                continue
            if m > f_ptr[k] and lo < f_hi[m - 1]:
                f_hi[m - 1] = max(f_hi[m - 1], hi)
            else:
                f_lo[m], f_hi[m] = lo, hi
                m += 1
    f_ptr[legs] = m
    dep = np.zeros(legs)
    if s_ptr[1] == s_ptr[0] or s_lo[s_ptr[0]] > 0.0:
        return dep, 0
    total = s_ptr[legs + 1]
    arrive = np.full(total, np.inf)
    leave = np.zeros(total)
    parent = np.full(total, -1, np.int64)
    arrive[s_ptr[0]] = 0.0
    for v in range(legs):
        d = durations[v]
        for i in range(s_ptr[v], s_ptr[v + 1]):
            a = arrive[i]
            if a == np.inf:
                continue
            top = s_hi[i]
            for j in range(s_ptr[v + 1], s_ptr[v + 2]):
                if s_hi[j] < a + d:
                    continue
                if s_lo[j] - d > top:
                    break
                t = max(a, s_lo[j] - d)
                hi = min(top, s_hi[j] - d)
                # the first free departure at or after t: at most one forbidden interval to skip
                lo_k, hi_k = f_ptr[v], f_ptr[v + 1]
                while lo_k < hi_k:  # first merged interval ending after t
                    mid = (lo_k + hi_k) // 2
                    if f_hi[mid] <= t:
                        lo_k = mid + 1
                    else:
                        hi_k = mid
                if lo_k < f_ptr[v + 1] and f_lo[lo_k] < t:
                    t = f_hi[lo_k]
                if t <= hi and t + d < arrive[j]:
                    arrive[j], leave[j], parent[j] = t + d, t, i
        reached = False
        for j in range(s_ptr[v + 1], s_ptr[v + 2]):
            if arrive[j] < np.inf:
                reached = True
        if not reached:
            return dep, v + 1
    end = s_ptr[legs + 1] - 1
    if end < s_ptr[legs] or s_hi[end] < np.inf or arrive[end] == np.inf:
        return dep, legs
    j = end
    for v in range(legs, 0, -1):
        dep[v - 1] = leave[j]
        j = parent[j]
    return dep, -1


@kernel_helper
def _by_vertex(key, lo, hi, count, keys):  # pragma: no cover - compiled
    """The first `count` intervals sorted by key, then lo, and the start of every key's run
    (keys + 1 pointers); ties in lo in any order (every use merges them)."""
    ptr = np.zeros(keys + 1, np.int64)
    for q in range(count):
        ptr[key[q] + 1] += 1
    for v in range(keys):
        ptr[v + 1] += ptr[v]
    fill = ptr[:-1].copy()
    out_lo = np.empty(count)
    out_hi = np.empty(count)
    for q in range(count):
        out_lo[fill[key[q]]] = lo[q]
        out_hi[fill[key[q]]] = hi[q]
        fill[key[q]] += 1
    for v in range(keys):
        run = np.argsort(out_lo[ptr[v] : ptr[v + 1]])
        out_lo[ptr[v] : ptr[v + 1]] = out_lo[ptr[v] : ptr[v + 1]][run]
        out_hi[ptr[v] : ptr[v + 1]] = out_hi[ptr[v] : ptr[v + 1]][run]
    return ptr, out_lo, out_hi


@lazy_njit(
    "Tuple((float64[::1], int64))(int64, boolean[::1], float64[::1], int64[::1], int64[::1], "
    "int64[:, ::1], boolean[:, ::1], boolean[:, ::1], int64[:, ::1], float64[:, ::1], "
    "int64[:, ::1], float64[:, ::1], int64[::1], float64[::1], float64)"
)
def _earliest_kernel(
    r,
    planned,
    dep,
    box_ptr,
    box_entries,
    robot,
    start,
    goal,
    leg_lo,
    off_lo,
    leg_hi,
    off_hi,
    leg_offset,
    durations,
    margin,
):  # pragma: no cover - compiled
    """`Flights.earliest` compiled: the windows of the planned partners in drone r's boxes
    (grown by `margin`); a side of r inside one leg forbids the departures from that leg's
    vertex that would put r in it during the partner's window, a side that holds vertices (its
    start, its goal, a joint) forbids hovering there while r would then be inside it during
    that window; then the safe-interval search on its chain (`_vertex_chain`). (departures,
    -1), or (zeros, the vertex where the search died)."""
    g0 = leg_offset[r]
    legs = leg_offset[r + 1] - g0
    cum = np.zeros(legs + 1)  # no-wait arrival per vertex
    for k in range(legs):
        cum[k + 1] = cum[k] + durations[g0 + k]
    e0, e1 = box_ptr[r], box_ptr[r + 1]
    h_key = np.empty((e1 - e0) * (legs + 1), np.int64)
    h_lo = np.empty((e1 - e0) * (legs + 1))
    h_hi = np.empty((e1 - e0) * (legs + 1))
    l_key = np.empty(e1 - e0, np.int64)
    l_lo = np.empty(e1 - e0)
    l_hi = np.empty(e1 - e0)
    nh = 0
    nl = 0
    for e in box_entries[e0:e1]:
        box, side = e >> 1, e & 1
        other = 1 - side
        partner = robot[box, other]
        if not planned[partner]:
            continue
        base = leg_offset[partner]
        p_lo = -np.inf
        if not start[box, other]:
            p_lo = dep[base + leg_lo[box, other]] + off_lo[box, other]
        p_hi = np.inf
        if not goal[box, other]:
            p_hi = dep[base + leg_hi[box, other]] + off_hi[box, other]
        p_lo, p_hi = p_lo - margin, p_hi + margin
        k_lo, k_hi = leg_lo[box, side], leg_hi[box, side]
        o_lo, o_hi = off_lo[box, side], off_hi[box, side]
        st, gl = start[box, side], goal[box, side]
        if not st and not gl and k_lo == k_hi:  # inside one leg: forbidden departures
            l_key[nl], l_lo[nl], l_hi[nl] = k_lo, p_lo - o_hi, p_hi - o_lo
            nl += 1
            continue
        first = 0 if st else k_lo + 1
        last = legs if gl else k_hi
        for v in range(first, last + 1):  # holds vertices: forbidden hovers there
            into = np.inf if st else cum[v] - cum[k_lo] - o_lo
            out = np.inf if gl else cum[k_hi] - cum[v] + o_hi
            h_key[nh], h_lo[nh], h_hi[nh] = v, p_lo - out, p_hi + into
            nh += 1
    hp, hl, hh = _by_vertex(h_key, h_lo, h_hi, nh, legs + 1)
    lp, ll, lh = _by_vertex(l_key, l_lo, l_hi, nl, legs)
    return _vertex_chain(durations[g0 : g0 + legs].copy(), hp, hl, hh, lp, ll, lh)


def _side_offsets(robot, d, first, count, leg_start, ptr, kt, kd, kv, at_start):  # pragma: no cover
    """Per distance d along robot's path: the leg that holds it (the leg starting at it when
    `at_start`, a side's start; else the one ending at it, a side's end) and the first time
    that leg's motion (knots kt, kd, kv from ptr[g] to ptr[g + 1], constant acceleration
    between them) reaches it. Compiled by numba (`_kernels`)."""
    n = len(d)
    legs = np.empty(n, np.int64)
    times = np.empty(n)
    for e in range(n):
        r = robot[e]
        lo, hi = first[r], first[r] + count[r] - 1
        g = lo
        while g < hi and (leg_start[g + 1] < d[e] or (at_start and leg_start[g + 1] == d[e])):
            g += 1
        legs[e] = g - lo
        x = d[e] - leg_start[g]
        a, b = ptr[g], ptr[g + 1] - 1
        if x <= kd[a]:
            times[e] = kt[a]
            continue
        if x >= kd[b]:
            times[e] = kt[b]
            continue
        k = a
        while k < b - 1 and kd[k + 1] < x:
            k += 1
        acc = (kv[k + 1] - kv[k]) / (kt[k + 1] - kt[k])
        into = max(x - kd[k], 0.0)
        if abs(acc) > 1e-12:
            root = np.sqrt(max(kv[k] * kv[k] + 2.0 * acc * into, 0.0))
            t = (root - kv[k]) / acc
        else:
            t = into / max(kv[k], 1e-300)
        times[e] = min(kt[k] + max(t, 0.0), kt[k + 1])
    return legs, times


_COMPILED: list = []


def _kernels() -> list:
    """`_side_offsets` compiled by numba (on first use, cached on disk)."""
    if not _COMPILED:
        from numba import njit

        _COMPILED.append(njit(cache=True)(_side_offsets))
    return _COMPILED


__all__ = [
    "FLIGHT_SLICE_FACTOR",
    "Flights",
    "fastest_knots",
    "flight_slice_factor",
    "time_to_reach",
]
