"""The disjunctive scheduling model of DESIGN §9, described once for both exact back ends.

Variables. Robot r's ideal schedule is written as departures dep[k] = c[k] + w[k], where c[k] is
the no-wait departure time from checkpoint k (cumulative travel L/V) and w[k] >= 0 the total
time waited before leaving k. The travel-time chain dep[k+1] >= dep[k] + L_k/V becomes
w[k+1] >= w[k]: exact, constant free, so integer back ends round nothing along a path. Only
the waits that some constraint reads are variables ("kept"); a wait in between is squeezed
between its kept neighbours and is filled in afterwards (`schedule_from_waits`).

Disjunction. For a box with sides (i, j), "i first" means arr_i(b_i) + tau_i <= dep_j(a_j), i.e.
c_i[k_hi] + w_i[k_hi - 1] + tau_i <= c_j[k_lo] + w_j[k_lo]: one row

    w[after] - w[before] >= lag,      lag = c_i[k_hi] + tau_i - c_j[k_lo]

(before = i's wait before it leaves its last checkpoint inside the box, after = j's wait at its
entry). A side holding its robot's goal never exits and a side holding its start has entry 0, so
such a side forces the order; a box forced both ways proves the instance infeasible before any
solver runs. Makespan: M >= c_r[m] + tau_r + w_r[m - 1] for every robot; minimise M. R_A of the
realized plan equals M (the real arrival is the ideal one plus tau).

Horizon. Every row is only needed for schedules no worse than a known one, so M <= H with H the
heuristic's R_A; that bounds every wait (w <= H - finish_r), gives each row a tight big-M, fixes
boxes whose one order cannot fit in H and drops rows that always hold. Without any plan, H is
the *safe horizon* max_r finish_r + sum_b max(0, lag_b): for a fixed feasible order the earliest
schedule takes, at every wait, the longest path of rows into it, and a simple path uses each
box at most once, so some optimal schedule (the earliest one of an optimal order) lies within H.

Tying (option `tie_boxes`). Two boxes of the same robot pair whose ranges overlap on both sides
(the slices of one conflict, or a conflict continued across a polyline vertex) must be passed in
the same order: if i went first in A and j first in B, then
exit_i(A) + tau_i <= entry_j(A) < exit_j(B) <= exit_j(B) + tau_j <= entry_i(B) < exit_i(A),
where the strict steps hold because each overlapping range is entered before the other is left.
So one decision per connected group of overlapping boxes is a valid cut, and a group forced both
ways is again an infeasibility proof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit

from ..planners.problem import Problem

FREE = -1  # direction of a box the solver decides
I_FIRST, J_FIRST = 0, 1  # direction = the side whose robot clears the box first
HORIZON_SLACK = 1e-6  # relative slack on a heuristic's R_A, so that its own schedule fits


@dataclass(frozen=True, eq=False)
class Rows:
    """Disjunction rows w[after] - w[before] >= lag, each active when `decision` takes `when`.

    `decision == -1` marks an unconditional row (a forced order). For a conditional row the
    inequality may be relaxed by `big_m` when the decision takes the other value.
    """

    box: np.ndarray
    direction: np.ndarray
    before: np.ndarray
    after: np.ndarray
    lag: np.ndarray
    decision: np.ndarray
    when: np.ndarray  # bool: the row holds when the decision is True ("i first") or False
    big_m: np.ndarray

    def __len__(self) -> int:
        return len(self.box)


@dataclass(frozen=True, eq=False)
class DisjunctiveModel:
    """Everything both back ends need, as flat numpy arrays (see the module docstring)."""

    problem: Problem
    tie_boxes: bool
    horizon: float
    horizon_source: str
    # kept wait variables, sorted by (robot, checkpoint)
    var_robot: np.ndarray
    var_checkpoint: np.ndarray
    robot_vars: np.ndarray  # (n + 1,) robot r owns variables robot_vars[r]:robot_vars[r + 1]
    last_var: np.ndarray  # (n,) wait before leaving the last checkpoint
    finish: np.ndarray  # (n,) real arrival of robot r without waiting: c_r[m] + tau_r
    wait_ub: np.ndarray  # (V,) H - finish of the variable's robot
    chain_before: np.ndarray
    chain_after: np.ndarray
    # per box and direction: the row "w[after] - w[before] >= lag" (-1 where impossible)
    before: np.ndarray  # (B, 2)
    after: np.ndarray  # (B, 2)
    lag: np.ndarray  # (B, 2) seconds
    delta: np.ndarray  # (B, 2) dep[after] - dep[before] the row demands (travel + tau > 0)
    allowed: np.ndarray  # (B, 2) bool: the order is possible within the horizon
    direction: np.ndarray  # (B,) FREE, I_FIRST or J_FIRST (flags, tying, horizon)
    group: np.ndarray  # (B,) tie group (each box alone without tying)
    decision: np.ndarray  # (B,) binary deciding a free box, -1 otherwise
    n_decisions: int
    rows: Rows
    stats: dict = field(default_factory=dict)

    @property
    def n_vars(self) -> int:
        return len(self.var_robot)

    @property
    def n_boxes(self) -> int:
        return len(self.direction)

    @property
    def no_wait_bound(self) -> float:
        """The latest robot alone, never waiting, in the timing model (D/V + tau on a path
        without stops): the bound the orders' search starts from. It is at least the static
        bound (`Instance.static_bound()`, the rest-to-rest time, DESIGN §10), equal to it on
        paths of at least V^2/A and above it on shorter ones, where the realizer's stop
        takes tau whatever the length."""
        return float(self.finish.max()) if len(self.finish) else 0.0

    @cached_property
    def edge_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(first edge per source variable, target, box, column) of every chain edge (box -1)
        and every allowed box row, sorted by source once, for the longest-path schedules
        (`earliest_waits` selects rows in the compiled loop instead of sorting per call)."""
        boxes, cols = np.nonzero(self.allowed)
        src = np.concatenate([self.chain_before, self.before[boxes, cols]])
        dst = np.concatenate([self.chain_after, self.after[boxes, cols]])
        box = np.concatenate([np.full(len(self.chain_before), -1), boxes]).astype(np.int64)
        col = np.concatenate([np.zeros(len(self.chain_before), dtype=np.int64), cols])
        order = np.argsort(src, kind="stable")
        first_edge = np.searchsorted(src[order], np.arange(self.n_vars + 1)).astype(np.int64)
        return first_edge, dst[order].astype(np.int64), box[order], col[order].astype(np.int64)

    def direction_rows_of(
        self, direction: np.ndarray, only: np.ndarray | None = None
    ) -> np.ndarray:
        """(B, 2) bool: the rows an order per box asks for (the allowed row of its direction)."""
        chosen = np.zeros((self.n_boxes, 2), dtype=bool)
        chosen[np.arange(self.n_boxes), direction] = True
        chosen &= self.allowed
        if only is not None:
            chosen &= np.asarray(only, dtype=bool)[:, None]
        return chosen

    @cached_property
    def lower_bound(self) -> float:
        """The model's own bound on the optimal R_A: the no-wait bound, raised by the orders
        of the boxes (`order_bound` below the horizon)."""
        return order_bound(self)

    @classmethod
    def build(
        cls, problem: Problem, horizon: float | None = None, tie_boxes: bool = True
    ) -> DisjunctiveModel:
        """The model of `problem` restricted to plans with R_A <= `horizon` (None: the safe horizon).

        Raises ProvenInfeasible if the flags (or the horizon) already rule out every schedule.
        """
        return _build(problem, horizon, tie_boxes)


def infeasibility_from_flags(problem: Problem, tie_boxes: bool = True) -> str:
    """Why the start/goal flags alone make `problem` infeasible ("" if they do not)."""
    possible = possible_orders(problem.conflicts)
    group = tie_groups(problem.conflicts) if tie_boxes else np.arange(problem.conflicts.n_boxes)
    _, contradiction = _propagate(possible, group)
    return _flag_reason(problem, int(contradiction[0]), tie_boxes) if len(contradiction) else ""


def horizon_from_actuation_time(actuation_time: float) -> float:
    """Horizon that a schedule of this R_A satisfies despite rounding."""
    return actuation_time * (1.0 + HORIZON_SLACK) + HORIZON_SLACK


# ----------------------------------------------------------------------------- building


class ProvenInfeasible(Exception):
    """No schedule exists (within the model's horizon); the message says why."""


def _build(problem: Problem, horizon: float | None, tie_boxes: bool) -> DisjunctiveModel:
    conflicts = problem.conflicts
    possible = possible_orders(conflicts)
    group = tie_groups(conflicts) if tie_boxes else np.arange(conflicts.n_boxes)
    by_flags, contradiction = _propagate(possible, group)
    if len(contradiction):
        raise ProvenInfeasible(_flag_reason(problem, int(contradiction[0]), tie_boxes))

    timing = problem.timing
    finish = np.array([timing.arrival(r, timing.no_wait(r, 0.0)) for r in range(timing.n)])
    var, before, after, lag, delta = _variables_and_rows(problem, possible)
    source = "given"
    if horizon is None:
        horizon, source = safe_horizon(finish, lag, possible), "safe"
    wait_ub = np.maximum(horizon - finish[var["robot"]], 0.0)

    # within the horizon: an order whose row cannot fit is out, a row that always holds is idle
    fits = possible & (lag <= np.where(possible, wait_ub[np.maximum(after, 0)], 0.0) + 1e-9)
    direction, contradiction = _propagate(fits, group)
    if len(contradiction):
        raise ProvenInfeasible(
            f"no schedule with R_A <= {horizon:.6g} s ({source} horizon) exists: "
            f"box {int(contradiction[0])} fits neither order"
        )
    always = fits & (lag + np.where(fits, wait_ub[np.maximum(before, 0)], 0.0) <= 0.0)
    direction = _settle_unconstrained(direction, group, fits, always)
    decision = _decisions(direction, group)
    chain_before = np.flatnonzero(var["robot"][1:] == var["robot"][:-1])
    return DisjunctiveModel(
        problem=problem,
        tie_boxes=tie_boxes,
        horizon=float(horizon),
        horizon_source=source,
        var_robot=var["robot"],
        var_checkpoint=var["checkpoint"],
        robot_vars=var["robot_vars"],
        last_var=var["robot_vars"][1:] - 1,
        finish=finish,
        wait_ub=wait_ub,
        chain_before=chain_before,
        chain_after=chain_before + 1,
        before=before,
        after=after,
        lag=lag,
        delta=delta,
        allowed=fits,
        direction=direction,
        group=group,
        decision=decision,
        n_decisions=int(decision.max() + 1) if len(decision) else 0,
        rows=_rows(direction, decision, fits, always, before, after, lag, wait_ub),
        stats={
            "forced_by_flags": int(np.sum(by_flags != FREE)),
            "forced": int(np.sum(direction != FREE)),
            "tie_groups": int(len(np.unique(group))),
            "redundant_rows": int(np.sum(always)),
        },
    )


def _variables_and_rows(problem: Problem, possible: np.ndarray):
    """The kept waits (those some possible row reads, and every robot's last) and both rows of
    every box as variable indices (-1 where the order is impossible), lags and deltas."""
    n = problem.timing.n
    dep_offset = problem.timing.departure_offset
    base = _no_wait_departures(problem)
    before_key, after_key, lag, delta = _row_keys(problem, dep_offset, base, possible)
    keys = np.sort(np.concatenate([before_key[possible], after_key[possible], dep_offset[1:] - 1]))
    # distinct by sort (np.unique of millions of int64 keys takes its hash path: 45x slower)
    keys = keys[np.r_[True, keys[1:] != keys[:-1]]]
    robot = np.searchsorted(dep_offset, keys, side="right") - 1
    var = {
        "robot": robot,
        "checkpoint": keys - dep_offset[robot],
        "robot_vars": np.searchsorted(robot, np.arange(n + 1)),
    }
    before = np.where(possible, np.searchsorted(keys, before_key), -1)
    after = np.where(possible, np.searchsorted(keys, after_key), -1)
    return var, before, after, lag, delta


def _no_wait_departures(problem: Problem) -> np.ndarray:
    """c[k] for every departure checkpoint, flat; the same arithmetic as TimingModel.no_wait."""
    timing = problem.timing
    parts = [timing.no_wait(r, 0.0) for r in range(timing.n)]
    return np.concatenate(parts) if parts else np.zeros(0)


def possible_orders(conflicts) -> np.ndarray:
    """(B, 2): may side d's robot go first? Not if it parks inside (goal) or the other robot
    starts inside (its entry is t = 0)."""
    start, goal = conflicts.start, conflicts.goal
    return np.column_stack([~goal[:, 0] & ~start[:, 1], ~goal[:, 1] & ~start[:, 0]])


def tie_groups(conflicts) -> np.ndarray:
    """Connected groups of boxes of one robot pair that overlap (open ranges) on both sides.

    Boxes are swept per robot pair in the order of their side-0 start; only boxes whose side-0
    ranges overlap are compared. (Comparing all pairs of a robot pair's boxes cost 6.3 s on
    Paris_1_256 with 300 robots, whose street-long conflicts hold hundreds of boxes each.)
    """
    nb = conflicts.n_boxes
    if nb == 0:
        return np.zeros(0, dtype=np.int64)
    pair_key = conflicts.robot[:, 0].astype(np.int64) * conflicts.n_robots + conflicts.robot[:, 1]
    lo, hi = conflicts.lo, conflicts.hi
    order = np.lexsort((lo[:, 0], pair_key))
    sorted_key = pair_key[order]
    pair_start = np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]])
    pair_end = np.r_[pair_start[1:], nb]
    parent = _overlap_union_find(
        pair_start.astype(np.int64),
        pair_end.astype(np.int64),
        np.ascontiguousarray(lo[order, 0]),
        np.ascontiguousarray(hi[order, 0]),
        np.ascontiguousarray(lo[order, 1]),
        np.ascontiguousarray(hi[order, 1]),
    )
    label = np.empty(nb, dtype=np.int64)
    label[order] = parent
    return np.unique(label, return_inverse=True)[1].reshape(-1).astype(np.int64)


@njit(
    "int64[::1](int64[::1], int64[::1], float64[::1], float64[::1], float64[::1], float64[::1])",
    cache=True,
)
def _overlap_union_find(pair_start, pair_end, lo0, hi0, lo1, hi1):
    """Root (in sorted positions) of every box's component; boxes sorted by (pair, lo0)."""
    n = len(lo0)
    parent = np.arange(n)
    for p in range(len(pair_start)):
        for i in range(pair_start[p], pair_end[p]):
            j = i + 1
            while j < pair_end[p] and lo0[j] < hi0[i]:
                if lo1[j] < hi1[i] and lo1[i] < hi1[j]:
                    a, b = i, j
                    while parent[a] != a:
                        parent[a] = parent[parent[a]]
                        a = parent[a]
                    while parent[b] != b:
                        parent[b] = parent[parent[b]]
                        b = parent[b]
                    if a != b:
                        parent[max(a, b)] = min(a, b)
                j += 1
    for i in range(n):  # flatten
        r = i
        while parent[r] != r:
            r = parent[r]
        parent[i] = r
    return parent


def _propagate(allowed: np.ndarray, group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Direction per box from what each allows, shared within a tie group.

    Returns (direction, boxes of groups that allow no order).
    """
    if len(group) == 0:
        return np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int64)
    n_groups = int(group.max()) + 1
    # a group allows an order only if all its boxes do
    group_allows = np.ones((n_groups, 2), dtype=bool)
    np.logical_and.at(group_allows[:, 0], group, allowed[:, 0])
    np.logical_and.at(group_allows[:, 1], group, allowed[:, 1])
    ga = group_allows[group]
    direction = np.full(len(group), FREE, dtype=np.int8)
    direction[ga[:, 0] & ~ga[:, 1]] = I_FIRST
    direction[~ga[:, 0] & ga[:, 1]] = J_FIRST
    return direction, np.flatnonzero(~ga[:, 0] & ~ga[:, 1])


def _row_keys(problem: Problem, dep_offset, base, possible):
    """Flat departure indices and lags of both rows of every box (meaningless where impossible)."""
    conflicts, timing = problem.conflicts, problem.timing
    robot, k_lo, k_hi = conflicts.robot, conflicts.k_lo, conflicts.k_hi
    exit_key = dep_offset[robot] + np.maximum(k_hi - 1, 0)  # wait read at the side's exit
    entry_key = dep_offset[robot] + k_lo
    travel = np.concatenate(timing.travel) if timing.n else np.zeros(0)
    exit_base = base[exit_key] + travel[exit_key]  # c[k_hi]: no-wait arrival at the exit
    tau = timing.tau[robot]
    before_key = exit_key  # column d: side d's robot goes first and exits
    after_key = entry_key[:, ::-1]  # ... and the other side's robot enters
    lag = exit_base + tau - base[after_key]
    delta = travel[exit_key] + tau
    return before_key, after_key, np.where(possible, lag, 0.0), delta


def safe_horizon(finish: np.ndarray, lag: np.ndarray, possible: np.ndarray) -> float:
    """An upper bound on the optimal R_A of any feasible instance (module docstring)."""
    worst = np.where(possible, np.maximum(lag, 0.0), 0.0).max(axis=1) if len(lag) else lag
    return float(finish.max() + worst.sum()) if len(finish) else 0.0


def _settle_unconstrained(direction, group, fits, always):
    """A free group none of whose rows can bind needs no decision: take an order that holds."""
    free = direction == FREE
    binding = fits & ~always
    n_groups = int(group.max()) + 1 if len(group) else 0
    group_binds = np.zeros(n_groups, dtype=bool)
    np.logical_or.at(group_binds, group, binding.any(axis=1))
    idle = free & ~group_binds[group]
    settled = direction.copy()
    settled[idle] = np.where(always[idle, 0], I_FIRST, J_FIRST)
    return settled


def _decisions(direction: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Index of the binary of every free box (one per free tie group), -1 for the others."""
    decision = np.full(len(direction), -1, dtype=np.int64)
    free = direction == FREE
    if free.any():
        _, decision[free] = np.unique(group[free], return_inverse=True)
    return decision


def _rows(direction, decision, fits, always, before, after, lag, wait_ub) -> Rows:
    """The constraints: one row per box and order that is allowed, can bind and is needed."""
    d = np.arange(2)[None, :]
    needed = fits & ~always & ((direction[:, None] == FREE) | (direction[:, None] == d))
    box, col = np.nonzero(needed)
    conditional = direction[box] == FREE
    big_m = lag[box, col] + wait_ub[before[box, col]]
    return Rows(
        box=box,
        direction=col.astype(np.int8),
        before=before[box, col],
        after=after[box, col],
        lag=lag[box, col],
        decision=np.where(conditional, decision[box], -1),
        when=col == I_FIRST,
        big_m=np.where(conditional, big_m, 0.0),
    )


def _flag_reason(problem: Problem, box: int, tie_boxes: bool) -> str:
    c = problem.conflicts
    ids = [problem.instance.robots[int(r)].id for r in c.robot[box]]
    what = "its tie group of overlapping boxes" if tie_boxes else "the box"
    return (
        f"infeasible: the start/goal flags force both orders on {what} of robots "
        f"{ids[0]!r} and {ids[1]!r} (box {box}): each must clear it before the other"
    )


# ----------------------------------------------------------------------------- schedules


def waits_from_schedule(model: DisjunctiveModel, schedule: list[np.ndarray]) -> np.ndarray:
    """Kept waits w = dep - c of a schedule (rounding noise below zero clipped)."""
    timing = model.problem.timing
    w = np.empty(model.n_vars)
    for r in range(timing.n):
        s = slice(model.robot_vars[r], model.robot_vars[r + 1])
        k = model.var_checkpoint[s]
        w[s] = np.asarray(schedule[r])[k] - timing.no_wait(r, 0.0)[k]
    w = np.maximum(w, 0.0)
    for r in range(timing.n):  # chain noise: waits never decrease along a path
        s = slice(model.robot_vars[r], model.robot_vars[r + 1])
        w[s] = np.maximum.accumulate(w[s])
    return w


def schedule_from_waits(model: DisjunctiveModel, w: np.ndarray) -> list[np.ndarray]:
    """Departures per robot: each wait between two kept ones is taken at the later one."""
    timing = model.problem.timing
    schedule = []
    for r in range(timing.n):
        s = slice(model.robot_vars[r], model.robot_vars[r + 1])
        kept_k = model.var_checkpoint[s]
        m = len(timing.travel[r])
        idx = np.searchsorted(kept_k, np.arange(m), side="right") - 1
        w_full = np.where(idx >= 0, np.asarray(w, dtype=float)[s][np.maximum(idx, 0)], 0.0)
        schedule.append(timing.no_wait(r, 0.0) + w_full)
    return schedule


def directions_from_waits(model: DisjunctiveModel, w: np.ndarray, tol: float) -> np.ndarray | None:
    """An order per box that `w` satisfies (within `tol`), the same for every tie group.

    None if some box (or tie group) is satisfied in neither order.
    """
    holds = np.zeros((model.n_boxes, 2), dtype=bool)
    ok = model.allowed
    b, d = np.nonzero(ok)
    holds[b, d] = w[model.after[b, d]] - w[model.before[b, d]] >= model.lag[b, d] - tol
    fixed = model.direction != FREE
    holds[fixed] = False
    holds[fixed, model.direction[fixed]] = True
    direction, unsatisfied = _propagate(holds, model.group)
    if len(unsatisfied):
        return None
    # a box (group) satisfied both ways may take either; prefer "i first"
    return np.where(direction == FREE, I_FIRST, direction).astype(np.int8)


def earliest_waits(
    model: DisjunctiveModel,
    direction: np.ndarray,
    lag: np.ndarray | None = None,
    only: np.ndarray | None = None,
) -> np.ndarray | None:
    """The componentwise smallest waits meeting every chain and the row of each box's order.

    `lag` overrides the row constants (CP-SAT passes its rounded ticks; the result then has
    their dtype); `only` (bool per box) keeps the rows of those boxes alone. Longest paths in
    topological order; None if the rows close a cycle.
    """
    lag = model.lag if lag is None else lag
    first_edge, dst, box, col = model.edge_table
    keep = model.direction_rows_of(direction, only)
    w = np.zeros(model.n_vars, dtype=lag.dtype)
    done = _longest_paths_of_rows(
        first_edge, dst, box, col, np.ascontiguousarray(lag), np.ascontiguousarray(keep), w
    )
    return w if done == model.n_vars else None


@njit(
    [
        "int64(int64[::1], int64[::1], int64[::1], int64[::1], float64[:, ::1], boolean[:, ::1], "
        "float64[::1])",
        "int64(int64[::1], int64[::1], int64[::1], int64[::1], int64[:, ::1], boolean[:, ::1], "
        "int64[::1])",
    ],
    cache=True,
)
def _longest_paths_of_rows(first_edge, dst, box, col, lag, keep, w):
    """Longest paths (Kahn) over the chain edges (box -1) and the rows `keep` selects of the
    source-sorted edge table; `w` is filled in place and the count of variables reached is
    returned (fewer than all: a cycle). Compiled, and the table is sorted once per model,
    because every LNS move retimes a plan (0.12 s a call in Python at 240 robots)."""
    n = len(w)
    indegree = np.zeros(n, dtype=np.int64)
    for e in range(len(dst)):
        if box[e] < 0 or keep[box[e], col[e]]:
            indegree[dst[e]] += 1
    stack = np.empty(n, dtype=np.int64)
    top = 0
    for v in range(n):
        if indegree[v] == 0:
            stack[top] = v
            top += 1
    done = 0
    while top > 0:
        top -= 1
        v = stack[top]
        done += 1
        wv = w[v]
        for e in range(first_edge[v], first_edge[v + 1]):
            b = box[e]
            if b >= 0 and not keep[b, col[e]]:
                continue
            u = dst[e]
            candidate = wv + (lag[b, col[e]] if b >= 0 else 0)
            if candidate > w[u]:
                w[u] = candidate
            indegree[u] -= 1
            if indegree[u] == 0:
                stack[top] = u
                top += 1
    return done


def longest_paths(
    n: int, source: np.ndarray, target: np.ndarray, weight: np.ndarray
) -> np.ndarray | None:
    """Longest paths from 0 to each of `n` variables over the edges source -> target (x[target]
    >= x[source] + weight), or None if the edges close a cycle: the least solution of those
    difference constraints when it exists. The compiled loop of `earliest_waits`, on edges of
    the caller's own rather than a model's rows."""
    order, first_edge = rows_by_source(source, n)
    edges = len(order)
    x = np.zeros(n, dtype=np.float64)
    done = _longest_paths_of_rows(
        first_edge,
        np.ascontiguousarray(np.asarray(target, dtype=np.int64)[order]),
        np.arange(edges, dtype=np.int64),
        np.zeros(edges, dtype=np.int64),
        np.ascontiguousarray(np.asarray(weight, dtype=np.float64)[order].reshape(-1, 1)),
        np.ones((edges, 1), dtype=np.bool_),
        x,
    )
    return x if done == n else None


def rows_by_source(source: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Edges grouped by their source among `n` variables, in their given order within a source
    (a counting sort: an argsort of a million rows took a fifth of a compaction round on
    room-32-32-4 at 200 agents): (order, first_edge), the edges of variable v being
    order[first_edge[v] : first_edge[v + 1]]."""
    source = np.ascontiguousarray(source, dtype=np.int64)
    first_edge = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(source, minlength=n), out=first_edge[1:])
    return _counting_order(source, first_edge), first_edge


@njit("int64[::1](int64[::1], int64[::1])", cache=True)
def _counting_order(source, first_edge):
    order = np.empty(len(source), dtype=np.int64)
    at = first_edge[:-1].copy()
    for e in range(len(source)):
        order[at[source[e]]] = e
        at[source[e]] += 1
    return order


def earliest_schedule(
    model: DisjunctiveModel, direction: np.ndarray, tol: float = 1e-9
) -> list[np.ndarray] | None:
    """The earliest schedule of an order per box (`earliest_waits`), checked box by box;
    None if the orders close a cycle or the schedule breaks a box (beyond `tol` seconds)."""
    from ..planners.timing import violated_boxes

    w = earliest_waits(model, direction)
    if w is None:
        return None
    schedule = schedule_from_waits(model, w)
    problem = model.problem
    if len(violated_boxes(problem.conflicts, problem.timing, schedule, tol)):
        return None
    return schedule


def order_bound(model: DisjunctiveModel, upper: float | None = None, rounds: int = 4) -> float:
    """A lower bound on the optimal R_A from the orders of the boxes, cheap and exact.

    1. Forced orders (flags, tying, orders that cannot fit below `upper`, default the horizon)
       hold in every schedule no worse than `upper`, so the earliest schedule of their rows
       alone is a componentwise lower bound L on every such schedule's waits.
    2. Every free tie group takes one of its two orders, and in order d the robot that goes
       second arrives no earlier than finish + max(L[its last wait], L[the first robot's exit
       wait] + lag): so each group bounds R_A by the cheaper of its two orders, and
       R_A is at least the largest such bound over all groups.
    3. An order that would cost more than `upper` is impossible below it: the group is forced
       the other way, which raises L; repeat (`rounds` times at most).

    On corridor and paper instances the forced orders chain robots behind parked ones
    (corridor-120 seed 1: 1128.5 s, proving stsf-1 optimal; the static bound is 905.7 s); on
    map instances two robots meeting head-on in a street make step 2 tight (Paris_1_256 with
    100 random pairs: 484.2 s against a best plan of 485.9 s; the static bound is 368.0 s).
    """
    if model.n_boxes == 0:
        return model.no_wait_bound
    upper = model.horizon if upper is None else min(float(upper), model.horizon)
    robots = model.problem.conflicts.robot
    second = robots[:, ::-1]  # order d: side d's robot clears first, the other one waits
    last_second = model.last_var[second]
    finish_second = model.finish[second]
    before = np.maximum(model.before, 0)
    group = model.group
    n_groups = int(group.max()) + 1
    direction = model.direction.copy()
    bound = model.no_wait_bound
    for _ in range(max(1, rounds)):
        forced = direction != FREE
        w = earliest_waits(model, np.where(forced, direction, I_FIRST).astype(np.int8), only=forced)
        if w is None:  # the forced orders close a cycle: nothing beats `upper`
            return upper
        bound = max(bound, float(np.max(model.finish + w[model.last_var])))
        cost = np.where(
            model.allowed,
            finish_second + np.maximum(w[last_second], w[before] + model.lag),
            np.inf,
        )
        group_cost = np.full((n_groups, 2), -np.inf)
        np.maximum.at(group_cost[:, 0], group, cost[:, 0])
        np.maximum.at(group_cost[:, 1], group, cost[:, 1])
        free_groups = np.unique(group[~forced])
        if len(free_groups) == 0:
            break
        cheaper = group_cost[free_groups].min(axis=1)
        if not np.all(np.isfinite(cheaper)):
            return upper
        bound = max(bound, float(cheaper.max()))
        too_costly = group_cost > upper * (1.0 + 1e-12) + 1e-9
        flip = np.full(n_groups, -1, dtype=np.int8)
        one_out = too_costly[free_groups]
        if np.any(one_out.all(axis=1)):  # both orders cost too much: nothing beats `upper`
            return upper
        take = one_out.any(axis=1)
        if not take.any():
            break
        flip[free_groups[take]] = np.where(one_out[take, 0], J_FIRST, I_FIRST)
        newly = (direction == FREE) & (flip[group] >= 0)
        direction[newly] = flip[group[newly]]
    return min(bound, upper)


def rounding_path_bound(model: DisjunctiveModel, upper_bound: float) -> int:
    """Most rows any path of an order with R_A <= `upper_bound` can use.

    Along a path each row raises the departure time by its delta = travel + tau > 0 and every
    departure precedes R_A, so a path holds at most upper_bound / min delta rows; it
    also holds at most one row per box.
    """
    boxes_with_rows = len(np.unique(model.rows.box))
    if boxes_with_rows == 0:
        return 0
    delta = model.delta[model.rows.box, model.rows.direction]
    return int(min(boxes_with_rows, math.floor(upper_bound / float(delta.min()))))
