"""The passing order per box of a given motion (a discrete MAPF plan, a hint), for the
disjunctive model of `milp.model`.

A box's order says which robot clears the box first. Any motion along the paths (not only an
ideal schedule of the timing model) has one wherever its two robots are never inside the box
together: robot i clears first if it leaves its side before j enters j's side. So an order per
box can be read off a motion given, per box side, the time its robot enters (the last time it
is at or before the side's start) and leaves (the first time it is at or beyond the side's end),
with the timing model's conventions: a side holding its robot's start is entered at -inf (the
robot is inside from t = 0), one holding its goal is left at +inf (it parks inside).

The orders must then be those the model can schedule: one order per tie group (overlapping
boxes of one pair, see `milp.model`), and only orders the model allows. `earliest_schedule` of
the result is the earliest ideal schedule that keeps those orders (each robot as early as they
and its speed allow); `order_cycle` names the robots when the orders close a cycle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from ..planners.conflicts import ConflictModel
from .model import FREE, I_FIRST, J_FIRST, DisjunctiveModel, _propagate

# Why a box gets no order (`Orders.refused`).
ORDERED = 0
TOGETHER = 1  # both robots inside the box at once: neither clears it before the other enters
SPLIT = 2  # its tie group was passed in both orders (each box alone is fine)
FORBIDDEN = 3  # the motion's order is one the model rules out (flags, horizon)
REASONS = {TOGETHER: "together", SPLIT: "split", FORBIDDEN: "forbidden"}


@dataclass(frozen=True, eq=False)
class Orders:
    """An order per box read off a motion, or why some boxes have none."""

    direction: np.ndarray  # (B,) int8, I_FIRST or J_FIRST (meaningful where refused == 0)
    refused: np.ndarray  # (B,) int8: ORDERED, TOGETHER, SPLIT or FORBIDDEN
    entry: np.ndarray  # (B, 2) the windows the orders were read from
    exit: np.ndarray

    @property
    def realisable(self) -> bool:
        """Every box has an order the model can schedule (a cycle is still possible)."""
        return not bool(np.any(self.refused))

    def refused_boxes(self) -> np.ndarray:
        return np.flatnonzero(self.refused)

    def refused_pairs(self, conflicts: ConflictModel) -> list[tuple[int, int, int]]:
        """(i, j, first refused box) per robot pair with a refused box, in box order."""
        boxes = self.refused_boxes()
        seen: dict[tuple[int, int], int] = {}
        for b in boxes:
            key = (int(conflicts.robot[b, 0]), int(conflicts.robot[b, 1]))
            seen.setdefault(key, int(b))
        return [(i, j, b) for (i, j), b in seen.items()]

    def overlap(self, box: int) -> tuple[float, float]:
        """The time interval both robots were inside `box` (empty for a SPLIT box)."""
        return (float(self.entry[box].max()), float(self.exit[box].min()))

    def counts(self) -> dict[str, int]:
        out = {"boxes": int(len(self.refused)), "ordered": int(np.sum(self.refused == ORDERED))}
        out.update({name: int(np.sum(self.refused == code)) for code, name in REASONS.items()})
        return out


def passage_times(
    conflicts: ConflictModel, times: list[np.ndarray], arcs: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """(entry, exit), each (B, 2), of every box side for a motion given per robot by samples
    (times[r], arcs[r]): strictly increasing times, non-decreasing arc lengths, linear in
    between, parked at the last arc length afterwards and at the first one before.

    entry = the last time the robot is at or before the side's start (-inf for a side holding
    its start), exit = the first time it is at or beyond the side's end (+inf for a side
    holding its goal, or one it never reaches)."""
    entry = np.empty((conflicts.n_boxes, 2))
    exit_ = np.empty((conflicts.n_boxes, 2))
    for r in range(conflicts.n_robots):
        boxes, side = conflicts.boxes_of(r)
        if not len(boxes):
            continue
        t = np.asarray(times[r], dtype=float)
        s = np.asarray(arcs[r], dtype=float)
        entry[boxes, side] = _last_time_at_most(t, s, conflicts.lo[boxes, side])
        exit_[boxes, side] = _first_time_at_least(t, s, conflicts.hi[boxes, side])
    entry[conflicts.start] = -np.inf
    exit_[conflicts.goal] = np.inf
    return entry, exit_


def trajectory_passage_times(
    conflicts: ConflictModel, trajectories
) -> tuple[np.ndarray, np.ndarray]:
    """`passage_times` of trajectories (knots [t, d, v], in robot order) computed exactly on
    their quadratic pieces instead of from samples: entry = the last time the robot is at or
    before the side's start, exit = the first time it is at or beyond its end."""
    entry, exit_ = arc_passage_times(
        trajectories,
        conflicts.robot.reshape(-1),
        conflicts.lo.reshape(-1),
        conflicts.hi.reshape(-1),
    )
    entry, exit_ = entry.reshape(-1, 2), exit_.reshape(-1, 2)
    entry[conflicts.start] = -np.inf
    exit_[conflicts.goal] = np.inf
    return entry, exit_


def arc_passage_times(
    trajectories, robot: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per row, of trajectory `robot[row]`: the last time it is at or before arc `lo[row]`
    and the first time it is at or beyond arc `hi[row]`: `planners.trajectory`'s
    `leave_times` and `reach_times` bit for bit (a test checks it), all rows in one compiled
    pass instead of two calls a robot (0.37 s -> 0.05 s for 1.45 M boxes)."""
    knots = [t.knots for t in trajectories]
    ptr = np.concatenate([[0], np.cumsum([len(k) for k in knots])]).astype(np.int64)
    table = np.concatenate(knots) if knots else np.zeros((0, 3))
    columns = (np.ascontiguousarray(table[:, c], dtype=np.float64) for c in range(3))
    return _passages(
        *columns,
        ptr,
        np.ascontiguousarray(robot, dtype=np.int64),
        np.ascontiguousarray(lo, dtype=np.float64),
        np.ascontiguousarray(hi, dtype=np.float64),
    )


@njit(cache=True)
def _passages(kt, kd, kv, ptr, owner, lo, hi):  # pragma: no cover - compiled
    """Per box side e (robot owner[e], knots ptr[r]:ptr[r + 1]): the last time d <= lo[e]
    and the first time d >= hi[e], as `leave_times` and `reach_times` compute them."""
    kd = kd.copy()
    for r in range(len(ptr) - 1):  # d non-decreasing (`planners.trajectory._monotone`)
        for k in range(ptr[r] + 1, ptr[r + 1]):
            kd[k] = max(kd[k], kd[k - 1])
    entry = np.empty(len(owner))
    exit_ = np.empty(len(owner))
    for e in range(len(owner)):
        a, b = ptr[owner[e]], ptr[owner[e] + 1]
        k = _count_below(kd, a, b, lo[e], True) - 1  # last knot with d <= lo
        if k < 0:
            entry[e] = -np.inf
        else:
            entry[e] = _crossing_at(kt, kd, kv, a, b, lo[e], k, lo[e] >= kd[b - 1])
        k = _count_below(kd, a, b, hi[e], False) - 1  # last knot with d < hi
        never = hi[e] > kd[b - 1]
        if k < 0 and not never:
            exit_[e] = kt[a]
        else:
            exit_[e] = _crossing_at(kt, kd, kv, a, b, hi[e], k, never)
    return entry, exit_


@njit(cache=True, inline="always")
def _count_below(kd, a, b, value, equal):  # pragma: no cover - compiled
    """How many of kd[a:b] are below `value` (or equal to it, `equal`): np.searchsorted's
    'right' (equal) or 'left' index."""
    lo_, hi_ = a, b
    while lo_ < hi_:
        mid = (lo_ + hi_) // 2
        if kd[mid] < value or (equal and kd[mid] == value):
            lo_ = mid + 1
        else:
            hi_ = mid
    return lo_ - a


@njit(cache=True, inline="always")
def _crossing_at(kt, kd, kv, a, b, arc, k, never):  # pragma: no cover - compiled
    """`planners.trajectory._crossing` of one arc on knots a:b (k >= 0: not before them)."""
    if never:
        return np.inf
    if b - a < 2:
        return kt[a]
    k = a + min(k, b - a - 2)
    span = kt[k + 1] - kt[k]
    acc = (kv[k + 1] - kv[k]) / span if span > 0 else 0.0
    gap = max(arc - kd[k], 0.0)
    disc = np.sqrt(max(kv[k] * kv[k] + 2.0 * acc * gap, 0.0))
    denom = kv[k] + disc
    dt = 2.0 * gap / denom if denom > 0 else 0.0
    return kt[k] + min(dt, span)


def _last_time_at_most(t: np.ndarray, s: np.ndarray, value: np.ndarray) -> np.ndarray:
    p = np.searchsorted(s, value, side="right") - 1  # last sample with s <= value
    out = np.full(len(value), np.inf)  # at or before `value` for ever (it never gets past)
    inside = (p >= 0) & (p < len(s) - 1)
    p_in = p[inside]
    frac = (value[inside] - s[p_in]) / (s[p_in + 1] - s[p_in])
    out[inside] = t[p_in] + frac * (t[p_in + 1] - t[p_in])
    out[p < 0] = -np.inf  # already beyond `value` at the first sample
    return out


def _first_time_at_least(t: np.ndarray, s: np.ndarray, value: np.ndarray) -> np.ndarray:
    q = np.searchsorted(s, value, side="left")  # first sample with s >= value
    out = np.full(len(value), np.inf)  # never gets there
    inside = (q > 0) & (q < len(s))
    q_in = q[inside]
    frac = (value[inside] - s[q_in - 1]) / (s[q_in] - s[q_in - 1])
    out[inside] = t[q_in - 1] + frac * (t[q_in] - t[q_in - 1])
    out[q == 0] = t[0]
    return out


def orders_from_windows(
    model: DisjunctiveModel, entry: np.ndarray, exit_: np.ndarray, tol: float = 1e-9
) -> Orders:
    """The order of every box under occupancy windows (entry, exit) (B, 2): side d's robot
    goes first if exit[d] <= entry[other] (within `tol`). Refused: boxes that neither robot
    clears before the other enters, boxes whose only order the model forbids, and tie groups
    passed in both orders. A box (group) ordered both ways (zero-length windows) takes the
    model's own direction if it has one, else I_FIRST. A refused box takes its group's order
    when other boxes of the group have one, else the order in which the two robots entered
    it (a guess the schedule then tests; FORBIDDEN boxes: the side the model allows)."""
    first = np.column_stack([exit_[:, 0] <= entry[:, 1] + tol, exit_[:, 1] <= entry[:, 0] + tol])
    usable = first & model.allowed
    refused = np.zeros(model.n_boxes, dtype=np.int8)
    refused[~first.any(axis=1)] = TOGETHER
    refused[first.any(axis=1) & ~usable.any(axis=1)] = FORBIDDEN
    # a refused box takes no side in its group: only ordered boxes can split a group
    direction, split = _propagate(usable | (refused != ORDERED)[:, None], model.group)
    refused[split[refused[split] == ORDERED]] = SPLIT
    either = direction == FREE
    own = model.direction
    direction = np.where(either, np.where(own == FREE, I_FIRST, own), direction)
    entered = np.where(entry[:, 0] <= entry[:, 1], I_FIRST, J_FIRST)
    allowed = model.allowed[np.arange(model.n_boxes), entered]
    guess = np.where(own != FREE, own, np.where(allowed, entered, I_FIRST + J_FIRST - entered))
    direction = np.where((refused == ORDERED) | ~either, direction, guess).astype(np.int8)
    return Orders(direction=direction, refused=refused, entry=entry, exit=exit_)


def order_cycle(model: DisjunctiveModel, direction: np.ndarray) -> np.ndarray:
    """Boxes whose row (of the order `direction` selects) lies on a cycle of rows and travel
    chains, sorted; empty if the orders are acyclic (then `earliest_waits` has a solution).

    Orders read off a real motion never close a cycle: along every row and chain the motion's
    own time of the variable grows (strictly along a row: a robot leaves its last checkpoint
    inside a box before it exits, and exits before the other one enters), so this names the
    robots when orders from elsewhere (hints, edits) do."""
    first_edge, dst, box, col = model.edge_table
    src = np.repeat(np.arange(model.n_vars), np.diff(first_edge))
    keep = model.direction_rows_of(np.asarray(direction, dtype=np.int8))
    use = (box < 0) | keep[np.maximum(box, 0), col]
    graph = csr_matrix(
        (np.ones(int(use.sum()), dtype=np.int8), (src[use], dst[use])),
        shape=(model.n_vars, model.n_vars),
    )
    _, label = connected_components(graph, directed=True, connection="strong")
    on_cycle = use & (box >= 0) & (label[src] == label[dst])
    return np.unique(box[on_cycle])


def motion_samples(
    trajectories, per_interval: int = 4
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(times, arcs) per robot of trajectories (knots [t, d, v], quadratic between knots),
    sampled at every knot and `per_interval` points inside each knot interval, for
    `passage_times` (which interpolates linearly between samples)."""
    from ..planners.trajectory import evaluate_distance

    times, arcs = [], []
    for traj in trajectories:
        kt = traj.knots[:, 0]
        inner = kt[:-1, None] + np.diff(kt)[:, None] * (
            np.arange(1, per_interval + 1) / (per_interval + 1)
        )
        t = np.unique(np.concatenate([kt, inner.ravel()]))
        times.append(t)
        arcs.append(np.maximum.accumulate(evaluate_distance(traj.knots, t)))
    return times, arcs


def schedule_of_motion(
    model: DisjunctiveModel, trajectories
) -> tuple[list[np.ndarray] | None, Orders]:
    """The earliest ideal schedule that keeps the passing orders of a motion (a hint's
    trajectories, in robot order), or None when those orders close a cycle or break a box, and
    the orders read off it. A box the motion's robots were inside together takes the default
    order; the schedule decides whether that works."""
    from .model import earliest_schedule

    problem = model.problem
    times, arcs = motion_samples(trajectories)
    orders = orders_from_windows(model, *passage_times(problem.conflicts, times, arcs))
    return earliest_schedule(model, orders.direction), orders


__all__ = [
    "FORBIDDEN",
    "I_FIRST",
    "J_FIRST",
    "ORDERED",
    "REASONS",
    "SPLIT",
    "TOGETHER",
    "Orders",
    "order_cycle",
    "orders_from_windows",
    "motion_samples",
    "passage_times",
    "trajectory_passage_times",
    "arc_passage_times",
    "schedule_of_motion",
]
