"""The individual-robot planner (paper Alg. 2): exact earliest arrival along one path.

Given the ideal schedules of higher-priority robots, every box shared with a planned robot j
forbids robot i to be inside its side of the box during the open window (E_j - tau_i, X_j), where
(E_j, X_j) is j's padded occupancy (DESIGN §6). "Inside" means travelling any checkpoint segment of
the side, waiting at a checkpoint strictly inside it, waiting at the start if the side holds the
start, or being parked at the goal if it holds the goal.

The search is safe-interval path planning on a chain: a state is (checkpoint, free interval of
that checkpoint) with the earliest arrival in it. Arriving earlier in the same free interval
never hurts (the robot can wait there), so keeping only the earliest arrival per state is exact
for the timing model; the robot may wait at its start. The loops live in `chain_search` (compiled).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .chain_search import plan_chain, side_windows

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

    def arr(x, dtype):
        return np.ascontiguousarray(x, dtype=dtype)

    return RobotSides(
        robot=r,
        box=boxes,
        k_lo=arr(m.k_lo[boxes, side], np.int64),
        k_hi=arr(m.k_hi[boxes, side], np.int64),
        start=arr(m.start[boxes, side], np.bool_),
        goal=arr(m.goal[boxes, side], np.bool_),
        partner=partner,
        partner_lo=arr(base + m.k_lo[boxes, other], np.int64),
        partner_hi=arr(base + m.k_hi[boxes, other], np.int64),
        partner_start=arr(m.start[boxes, other], np.bool_),
        partner_goal=arr(m.goal[boxes, other], np.bool_),
        partner_tau=arr(t.tau[partner], np.float64),
    )


@dataclass
class Blocked:
    """Why a robot has no schedule: the planned robots and boxes whose windows it cannot pass."""

    robot: int
    checkpoint: int  # near where the search died
    robots: list[int] = field(default_factory=list)
    boxes: list[int] = field(default_factory=list)


def forbidden_windows(
    sides: RobotSides, active: np.ndarray, dep_flat: np.ndarray, arr_flat: np.ndarray, tau: float
) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per side: the window an active partner forbids; NaN where it is not planned.

    `active[s]` says whether the partner of side s is already planned (higher priority);
    `dep_flat`/`arr_flat` hold the planned robots' checkpoint times (TimingModel layout).
    """
    return side_windows(
        np.ascontiguousarray(active),
        sides.partner_lo,
        sides.partner_hi,
        sides.partner_start,
        sides.partner_goal,
        sides.partner_tau,
        dep_flat,
        arr_flat,
        float(tau),
    )


def schedule_within(
    sides: RobotSides,
    active: np.ndarray,
    windows: tuple[np.ndarray, np.ndarray],
    travel: np.ndarray,
) -> tuple[np.ndarray | None, Blocked | None]:
    """Earliest-arrival departures per checkpoint given the windows, or why there are none."""
    lo, hi = windows
    active = np.ascontiguousarray(active)
    failed_at, dep = plan_chain(
        sides.k_lo, sides.k_hi, sides.start, sides.goal, lo, hi, active, travel
    )
    if failed_at >= 0:
        return None, _blocked(sides, active, hi, int(failed_at))
    return dep, None


def earliest_arrival(
    sides: RobotSides,
    active: np.ndarray,
    dep_flat: np.ndarray,
    arr_flat: np.ndarray,
    travel: np.ndarray,
    tau: float,
) -> tuple[np.ndarray | None, Blocked | None]:
    """Earliest-arrival ideal schedule (departures per checkpoint) of one robot, or why not."""
    windows = forbidden_windows(sides, active, dep_flat, arr_flat, tau)
    return schedule_within(sides, active, windows, travel)


def _blocked(sides: RobotSides, active: np.ndarray, hi: np.ndarray, k: int) -> Blocked:
    """Report the planned robots and boxes whose windows stop the robot near checkpoint k.

    Windows that can never be waited out are the cause: the robot's start inside a box a
    planned robot enters (a deadline from t = 0) and a planned robot parked for ever in a box.
    """
    sel = np.flatnonzero(active)
    covers = (sides.k_lo[sel] <= k) & (k <= sides.k_hi[sel])
    deadline = sides.start[sel] | (hi[sel] == INF)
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
