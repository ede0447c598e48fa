"""When an anytime planner should stop: the `stop` parameter of every anytime planner.

A planner improves its plan in pieces (an STSF ordering, an LNS step, a stretch of an exact
solver's search) and asks its rule after each piece whether to do another:

- `lemma1`: the paper's Lemma 1, exactly as `stsf-n` has always applied it (`lemma1_predicts_gain`).
- `limit`: run until the time or iteration limit.
- `rt`: minimise R_T = R_C + R_A directly (`rt_decision`): stop when the gap to the proven bound
  is closed or a piece costs more than it; otherwise go on while exploring (a share `explore` of
  the first gap), while patient (`explore` x the last improvements) or while R_A still falls
  faster than `RATE_BIAS` seconds per second over the last half of the pieces.

A search that first runs another planner's search to its own end (`stsf-lns` runs `stsf-n`'s
ordering evolution to its Lemma-1 stop) can cap what its later phases may lose against that
point with a `LossGuard`: whatever the rule predicts, R_T never ends more than a share above
the reference's.

The derivation of `rt`, and the measurements behind its constants, are in docs/DESIGN.md §14.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .base import Halt

STOP_RULES = ("lemma1", "rt", "limit")
DEFAULT_EXPLORE = 0.05
EXPLORE_CAP = 0.25  # never explore for more than this share of what can still be gained
MIN_PIECES = 3  # the rate window spans at least this many of the last pieces
RECENT_GAINS = 3  # the stake of a flat stretch: the largest of the last improvements
RATE_BIAS = 2.0  # a window's mean rate over the marginal rate at its end (diminishing returns)
OPTIMAL_TOL = 1e-9  # relative: R_A within this of the bound counts as proven optimal


def check_stop(stop: str, rules: Sequence[str] = STOP_RULES) -> str:
    """Validate a `stop` parameter against the rules a planner takes (ValueError naming them)."""
    if stop not in rules:
        raise ValueError(f"stop must be one of {', '.join(rules)}, got {stop!r}")
    return stop


@dataclass
class Progress:
    """The improvement history of one run: (wall seconds, best R_A) at every improvement, the
    best proven lower bound, and how many pieces were done and what they cost."""

    lower_bound: float = 0.0
    history: list[tuple[float, float]] = field(default_factory=list)
    # A search whose first improvements say little about later ones (an exact solver: setup,
    # then small steps right before big ones) explores for a share of its first gap whatever
    # it finds meanwhile; other searches (the ordering evolution) only until they improve.
    guaranteed_exploration: bool = False
    # the gap whose share is explored (default: the gap at the first plan); a planner that
    # starts a new kind of search mid-run passes its run's first gap
    explore_gap: float | None = None
    # when the search's own work begins, if later than its first plan (an exact solver whose
    # model is built after it was handed a plan): exploration is counted from then, since the
    # build is paid whatever the search finds (random-32-32-10-a60: 0.3 s of 0.76 s)
    search_start: float | None = None
    pieces: int = 0
    piece_seconds: float = 0.0
    piece_ends: list[float] = field(default_factory=list)  # wall time at the end of each piece

    @property
    def best(self) -> float:
        return self.history[-1][1] if self.history else math.inf

    @property
    def first_time(self) -> float:
        return self.history[0][0] if self.history else 0.0

    def record(self, now: float, actuation_time: float) -> bool:
        """Note the best R_A at time `now`; True if it improved (by more than rounding noise)."""
        if actuation_time < self.best - OPTIMAL_TOL * max(1.0, abs(actuation_time)):
            self.history.append((float(now), float(actuation_time)))
            return True
        return False

    def piece_done(self, seconds: float, now: float | None = None) -> None:
        self.pieces += 1
        self.piece_seconds += float(seconds)
        if now is not None:
            self.piece_ends.append(float(now))

    def raise_bound(self, bound: float | None) -> None:
        if bound is not None and math.isfinite(bound):
            self.lower_bound = max(self.lower_bound, float(bound))

    @property
    def mean_piece(self) -> float:
        return self.piece_seconds / self.pieces if self.pieces else 0.0

    def best_at(self, t: float) -> float:
        """Best R_A known at time t (inf before the first plan)."""
        best = math.inf
        for when, value in self.history:
            if when > t:
                break
            best = value
        return best

    @property
    def gap(self) -> float:
        return self.best - self.lower_bound

    def proven_optimal(self) -> bool:
        return bool(self.history) and self.gap <= OPTIMAL_TOL * max(1.0, self.best)


@dataclass(frozen=True)
class Decision:
    go_on: bool
    reason: str  # a `Halt` when the rule says stop; why it goes on otherwise


def rt_decision(
    progress: Progress, now: float, piece: float | None = None, explore: float = DEFAULT_EXPLORE
) -> Decision:
    """The `rt` rule (module docstring): go on while the next piece is expected to pay."""
    if not progress.history:
        return Decision(True, "no plan yet")
    if progress.proven_optimal():
        return Decision(False, Halt.BOUND_MET)
    cost = progress.mean_piece if piece is None else float(piece)
    gap = progress.gap
    if cost >= gap:
        return Decision(False, Halt.PIECE_EXCEEDS_GAP)
    spent = now - progress.first_time
    first_gap = progress.history[0][1] - progress.lower_bound
    if progress.explore_gap is not None:
        first_gap = max(first_gap, progress.explore_gap)
    exploring = progress.guaranteed_exploration or len(progress.history) == 1
    budget = min(explore * first_gap, EXPLORE_CAP * gap)
    explored = now - max(progress.first_time, progress.search_start or -math.inf)
    if exploring and explored + cost <= budget:
        return Decision(True, "exploring")
    last_time = progress.history[-1][0]
    if len(progress.history) > 1:
        values = [value for _, value in progress.history[-RECENT_GAINS - 1 :]]
        stake = min(max(a - b for a, b in zip(values, values[1:], strict=False)), gap)
        if now - last_time + cost <= explore * stake:
            return Decision(True, "patience")
    window = 0.5 * spent
    ends = [t for t in progress.piece_ends if t >= progress.first_time]
    if ends:  # pieces: the last half of them, at least MIN_PIECES (one slow piece with a big
        # gain must not stretch the window over the many quick ones that follow it)
        count = max(MIN_PIECES, (len(ends) + 1) // 2)
        window = now - ends[-count - 1] if len(ends) > count else spent
    window = min(window, spent)
    if window > 0 and progress.best_at(now - window) - progress.best > RATE_BIAS * window:
        return Decision(True, "improving")
    return Decision(False, Halt.RT)


def rt_halt(progress: Progress, now: float, piece: float | None = None) -> Halt | None:
    """`rt_decision` as a search loop asks it before its next piece: the halt, or None while
    the rule goes on."""
    decision = rt_decision(progress, now, piece)
    return None if decision.go_on else Halt(decision.reason)


@dataclass(frozen=True)
class LossGuard:
    """A cap on the response time lost against a reference point of the same run.

    At the reference (wall time `start`, best R_A `reference`) the run could have stopped with
    R_T_ref = start + reference. Later computation is allowed while it stays within `share` x
    R_T_ref plus what R_A has fallen since, so that R_T at any stop is at most
    (1 + share) x R_T_ref: a piece is started only if it fits in the allowance.
    """

    share: float
    start: float
    reference: float

    def allowance(self, now: float, best: float) -> float:
        """Seconds of computation still allowed at `now` with best R_A `best`."""
        gained = max(self.reference - best, 0.0)
        return self.share * (self.start + self.reference) + gained - (now - self.start)

    def allows(self, now: float, best: float, piece: float) -> bool:
        """Whether a piece expected to take `piece` seconds fits in the allowance."""
        return piece < self.allowance(now, best)


def lemma1_predicts_gain(
    best_actuation_times: Sequence[float],
    iteration_seconds: float,
    incumbent: float = math.inf,
) -> bool:
    """Lemma 1: try iteration k+1 only if the predicted drop of R_A exceeds its computation.

    log R_A^(j) = a + b j is fitted by least squares over j = 1..k (R_A^(j) is the best R_A of
    the first j iterations); R_A^(k+1) is predicted from the fit and R_C^(k+1) - R_C^(k) is the
    mean iteration time. With a single iteration there is nothing to fit: keep going.
    `incumbent`: R_A of a better plan known from elsewhere; only a drop below it counts.
    """
    k = len(best_actuation_times)
    if k < 2:
        return True
    j = np.arange(1, k + 1, dtype=float)
    b, a = np.polyfit(j, np.log(np.asarray(best_actuation_times, dtype=float)), 1)
    predicted = math.exp(a + b * (k + 1))
    return min(best_actuation_times[-1], incumbent) - predicted > iteration_seconds
