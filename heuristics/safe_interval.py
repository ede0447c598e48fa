"""The individual-robot planner (paper Alg. 2): exact earliest arrival along one path.

Given the ideal schedules of higher-priority robots, every box shared with a planned robot j
forbids robot i to be inside its side of the box during the open window (E_j - tau_i, X_j), where
(E_j, X_j) is j's padded occupancy (DESIGN §6). "Inside" means travelling any checkpoint segment of
the side, waiting at a checkpoint strictly inside it, waiting at the start if the side holds the
start, or being parked at the goal if it holds the goal.

The search is safe-interval path planning on a chain: a state is (checkpoint, free interval of
that checkpoint) with the earliest arrival in it. Arriving earlier in the same free interval
never hurts (the robot can wait there), so keeping only the earliest arrival per state is exact
for the timing model. Segments without any forbidden window are crossed in one jump, and the
robot waits only just before the segment that needs it (equivalent: nothing constrains the run).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

INF = float("inf")


@dataclass
class RobotSides:
    """Static data of every box side of one robot, with its partner's side (from the Problem)."""

    robot: int
    box: np.ndarray  # box index
    k_lo: np.ndarray  # own checkpoint indices
    k_hi: np.ndarray
    start: np.ndarray  # own flags
    goal: np.ndarray
    partner: np.ndarray  # partner robot
    partner_lo: np.ndarray  # flat index (TimingModel.offset) of the partner's k_lo
    partner_hi: np.ndarray  # flat index of the partner's k_hi
    partner_start: np.ndarray
    partner_goal: np.ndarray
    partner_tau: np.ndarray


def robot_sides(problem, r: int) -> RobotSides:
    m, t = problem.conflicts, problem.timing
    boxes, side = m.boxes_of(r)
    other = 1 - side
    partner = m.robot[boxes, other]
    base = t.offset[partner]
    return RobotSides(
        robot=r,
        box=boxes,
        k_lo=m.k_lo[boxes, side],
        k_hi=m.k_hi[boxes, side],
        start=m.start[boxes, side],
        goal=m.goal[boxes, side],
        partner=partner,
        partner_lo=base + m.k_lo[boxes, other],
        partner_hi=base + m.k_hi[boxes, other],
        partner_start=m.start[boxes, other],
        partner_goal=m.goal[boxes, other],
        partner_tau=t.tau[partner],
    )


@dataclass
class Blocked:
    """Why a robot has no schedule: the planned robots and boxes whose windows it cannot pass."""

    robot: int
    checkpoint: int  # furthest checkpoint the search reached
    robots: list[int] = field(default_factory=list)
    boxes: list[int] = field(default_factory=list)


def forbidden_windows(
    sides: RobotSides, active: np.ndarray, dep_flat: np.ndarray, arr_flat: np.ndarray, tau: float
):
    """Windows (lo, hi) that active partners forbid on this robot's sides, and their masks."""
    sel = np.flatnonzero(active)
    entry = np.where(sides.partner_start[sel], 0.0, dep_flat[sides.partner_lo[sel]])
    exit_ = np.where(
        sides.partner_goal[sel], INF, arr_flat[sides.partner_hi[sel]] + sides.partner_tau[sel]
    )
    return sel, entry - tau, exit_


def _windows_by_place(
    k_lo: np.ndarray,
    k_hi: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    n_segments: int,
) -> tuple[_Windows, _Windows]:
    """Windows per segment and per checkpoint of the compressed chain.

    A side [k_lo, k_hi] covers segments k_lo..k_hi-1 and the checkpoints strictly inside, plus
    checkpoint 0 if it holds the start and the last checkpoint if it holds the goal.
    """
    count = k_hi - k_lo
    first = np.cumsum(count) - count
    seg = np.repeat(k_lo, count) + (np.arange(count.sum()) - np.repeat(first, count))
    inner = count - 1
    first_in = np.cumsum(inner) - inner
    ck = np.repeat(k_lo + 1, inner) + (np.arange(inner.sum()) - np.repeat(first_in, inner))
    ck = np.concatenate(
        [ck, np.zeros(start.sum(), dtype=ck.dtype), np.full(goal.sum(), n_segments, dtype=ck.dtype)]
    )
    ck_lo = np.concatenate([np.repeat(lo, inner), lo[start], lo[goal]])
    ck_hi = np.concatenate([np.repeat(hi, inner), hi[start], hi[goal]])
    return (
        _Windows(seg, np.repeat(lo, count), np.repeat(hi, count), n_segments),
        _Windows(ck, ck_lo, ck_hi, n_segments + 1),
    )


class _Windows:
    """Merged, disjoint open windows per place, sorted by start, in flat Python lists:
    place p owns lo[ptr[p]:ptr[p+1]] and hi[ptr[p]:ptr[p+1]].

    Overlapping windows merge (one robot's occupancies of consecutive slices of a conflict
    overlap), which keeps the lists short for the search.
    """

    def __init__(self, place: np.ndarray, lo: np.ndarray, hi: np.ndarray, size: int) -> None:
        if len(place) == 0:
            self.lo, self.hi, self.ptr = [], [], [0] * (size + 1)
            return
        order = np.lexsort((lo, place))
        place, lo, hi = place[order], lo[order], hi[order]
        first = np.ones(len(place), dtype=bool)
        first[1:] = place[1:] != place[:-1]
        # running maximum of hi within each place (places hold few windows: a padded 2-D scan)
        group = np.cumsum(first) - 1
        slot = np.arange(len(place)) - np.flatnonzero(first)[group]
        grid = np.full((group[-1] + 1, slot.max() + 1), -np.inf)
        grid[group, slot] = hi
        reach = np.maximum.accumulate(grid, axis=1)[group, slot]
        opens = first.copy()
        opens[1:] |= lo[1:] >= reach[:-1]  # starts after every earlier window has ended
        starts = np.flatnonzero(opens)
        ends = np.append(starts[1:], len(place)) - 1
        self.lo = lo[starts].tolist()
        self.hi = reach[ends].tolist()
        self.ptr = np.searchsorted(place[starts], np.arange(size + 1)).tolist()


def earliest_arrival(
    sides: RobotSides,
    active: np.ndarray,
    dep_flat: np.ndarray,
    arr_flat: np.ndarray,
    travel: np.ndarray,
    tau: float,
) -> tuple[np.ndarray | None, Blocked | None]:
    """Earliest-arrival ideal schedule (departures per checkpoint) of one robot, or why not.

    `active[s]` says whether the partner of side s is already planned (higher priority);
    `dep_flat`/`arr_flat` hold the planned robots' checkpoint times (TimingModel layout).
    """
    windows = forbidden_windows(sides, active, dep_flat, arr_flat, tau)
    return schedule_within(sides, windows, travel)


def schedule_within(
    sides: RobotSides, windows: tuple[np.ndarray, np.ndarray, np.ndarray], travel: np.ndarray
) -> tuple[np.ndarray | None, Blocked | None]:
    """The search itself, given the forbidden windows (sides, lo, hi) of `forbidden_windows`.

    Only the ends of active sides matter, so the chain is compressed to them: a run of
    segments under the same windows is one segment (waiting inside it is never better than
    waiting before it), which keeps the search proportional to the planned conflicts.
    """
    m = len(travel)  # segments; checkpoints 0..m
    sel, lo, hi = windows
    k_lo, k_hi = sides.k_lo[sel], sides.k_hi[sel]
    marks = np.unique(np.concatenate([[0, m], k_lo, k_hi]))
    n_seg = len(marks) - 1
    cum = np.concatenate([[0.0], np.cumsum(travel)])
    seg_travel = np.diff(cum[marks]).tolist()
    seg_w, ck_w = _windows_by_place(
        np.searchsorted(marks, k_lo),
        np.searchsorted(marks, k_hi),
        sides.start[sel],
        sides.goal[sel],
        lo,
        hi,
        n_seg,
    )
    s_lo, s_hi, s_ptr = seg_w.lo, seg_w.hi, seg_w.ptr
    c_lo, c_hi, c_ptr = ck_w.lo, ck_w.hi, ck_w.ptr

    def window_end(j: int, t: float) -> float:
        """Latest time a robot that reached checkpoint j at t may stay: the next window's start
        (reached states are never inside a window)."""
        for w in range(c_ptr[j], c_ptr[j + 1]):
            if c_hi[w] > t:
                return c_lo[w] if c_lo[w] >= t else t
        return INF

    for w in range(c_ptr[0], c_ptr[1]):
        if c_lo[w] < 0.0 < c_hi[w]:  # a planned robot enters a box around the start too soon
            return None, _blocked(sides, sel, hi, 0)
    # back pointers per checkpoint j: (state at j-1, departure from j-1, arrival at j)
    parents: list[list[tuple[int, float, float]]] = [[(-1, 0.0, 0.0)]]
    states = [(0.0, window_end(0, 0.0), 0)]  # (arrival, latest departure, index in parents[j])
    for j in range(n_seg):
        length = seg_travel[j]
        w0, w1 = s_ptr[j], s_ptr[j + 1]
        if c_ptr[j + 1] == c_ptr[j + 2]:
            # The next checkpoint is never forbidden: only the earliest arrival there matters.
            # The earliest feasible departure grows with the arrival, so the first state that
            # can leave at all gives it.
            for a, latest, node in states:  # noqa: B007 -- `node` is used after the break
                d = a
                for w in range(w0, w1):
                    if s_hi[w] <= d:
                        continue
                    if d + length <= s_lo[w]:
                        break
                    d = s_hi[w]
                if d <= latest and d < INF:  # never "leave at infinity"
                    break
            else:
                return None, _blocked(sides, sel, hi, int(marks[j]))
            parents.append([(node, d, d + length)])
            states = [(d + length, INF, 0)]
            continue
        best: dict[float, tuple[float, int, float]] = {}  # window end -> (arrival, state, dep)
        for a, latest, node in states:
            d = a  # earliest departure into each free gap of the segment, up to `latest`
            for w in range(w0, w1 + 1):
                if w < w1:
                    if s_hi[w] <= d:
                        continue
                    fits = d + length <= s_lo[w]
                else:
                    fits = True  # after the last window
                if d > latest or d == INF:
                    break
                if fits:
                    arrival = d + length
                    end = window_end(j + 1, arrival)
                    if end not in best or arrival < best[end][0]:
                        best[end] = (arrival, node, d)
                if w < w1:
                    d = s_hi[w]
        if not best:
            return None, _blocked(sides, sel, hi, int(marks[j]))
        ranked = sorted(best.items(), key=lambda kv: kv[1][0]) if len(best) > 1 else best.items()
        here = []
        states = []
        for end, (arrival, node, d) in ranked:
            states.append((arrival, end, len(here)))
            here.append((node, d, arrival))
        parents.append(here)
    final = [s for s in states if s[1] == INF]  # parked for ever: the unbounded free interval
    if not final:
        return None, _blocked(sides, sel, hi, m)
    return _reconstruct(parents, final[0][2], marks, travel), None


def _reconstruct(parents, leaf: int, marks: np.ndarray, travel: np.ndarray) -> np.ndarray:
    """Departures per original checkpoint along the winning chain of states.

    Between waits the robot drives on: those departures are accumulated in order with the same
    additions the timing model uses (arr = dep + travel), so a robot that does not wait has a
    wait of exactly 0 instead of rounding noise.
    """
    n_seg = len(marks) - 1
    dep_c = np.empty(n_seg)
    waited = np.zeros(n_seg, dtype=bool)
    node = leaf
    for j in range(n_seg, 0, -1):
        node, d, _ = parents[j][node]
        dep_c[j - 1] = d
        waited[j - 1] = d > parents[j - 1][node][2]  # left later than it arrived
    dep = np.empty(len(travel))
    begin = [0] + [int(marks[j]) for j in np.flatnonzero(waited) if j > 0]
    for a, b in zip(begin, [*begin[1:], len(travel)], strict=True):
        j = int(np.searchsorted(marks, a))
        run = np.concatenate([[dep_c[j]], travel[a : b - 1]])
        dep[a:b] = np.cumsum(run)
    return dep


def _blocked(sides, sel, hi, k) -> Blocked:
    """Report the planned robots and boxes whose windows stop the robot near checkpoint k.

    Windows that can never be waited out are the cause: the robot's start inside a box a
    planned robot enters (a deadline from t = 0) and a planned robot parked for ever in a box.
    """
    covers = (sides.k_lo[sel] <= k) & (k <= sides.k_hi[sel])
    deadline = sides.start[sel] | (hi == INF)
    pick = np.flatnonzero(covers & deadline)
    if len(pick) == 0:
        pick = np.flatnonzero(deadline)
    if len(pick) == 0:
        pick = np.flatnonzero(covers)
    return Blocked(
        robot=sides.robot,
        checkpoint=int(k),
        robots=sorted({int(r) for r in sides.partner[sel][pick]}),
        boxes=sorted({int(b) for b in sides.box[sel][pick]}),
    )
