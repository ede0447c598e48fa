"""When an anytime planner should stop: the `stop` parameter of every anytime planner.

A planner improves its plan in pieces (an STSF ordering, an LNS step, a stretch of an exact
solver's search) and asks its rule after each piece whether to do another. Three rules:

- `lemma1`: the paper's Lemma 1, exactly as `stsf-n` has always applied it (a least-squares fit of
  log R_A over the iteration index predicts the next R_A; stop unless the predicted drop exceeds
  the mean iteration time). Kept so that the paper stays reproducible.
- `limit`: run until the time or iteration limit.
- `rt`: minimise R_T = R_C + R_A directly (derivation below).

Derivation of `rt`. After t seconds of computation the best plan has R_A = f(t) and R_T = t + f(t).
Another piece costing c seconds is worth doing exactly when it is expected to lower R_A by more
than c, i.e. when the rate of improvement r (seconds of R_A per second of computation) over the
next piece exceeds 1. Two facts bound r:

1. The history. Anytime searches improve with diminishing returns, and improvements arrive
   irregularly: a piece without improvement says little, a long plateau says a lot. The rate is
   therefore measured over the *last half* of the run since the first plan (at t0):
   r_hist = (f(t - h) - f(t)) / h, with h the time the last half of the pieces took (at least
   `MIN_PIECES` of them), or (t - t0) / 2 for a continuous search (an exact solver). The window
   grows with the run, so one flat piece after a drop does not end the run, while a plateau as
   long as everything before it does (the rate over it is zero); counting pieces rather than
   seconds keeps one slow piece with a big gain from carrying many quick useless ones after it
   (Paris_1_256, 300 pairs: a 7.5 s first evolution step, then 0.2 s steps). A mean over a
   window overstates the rate at its end when returns diminish: for f = a + b / t by a factor 2 (by 1.7 for
   f = a + b / sqrt(t)), so the marginal rate is taken as r_hist / 2, and the test is
   r_hist > 2. (With the plain r_hist > 1 a whole-instance CP-SAT run on crossing-40 went on
   for 138 s at break-even, its R_T no better than its first plan's.)
2. The bound. No piece can lower R_A below the best proven lower bound LB, so the expected gain
   is at most gap = f(t) - LB; the run stops at once when the gap closes (R_A proven optimal),
   and when a piece costs more than the whole gap.

3. The stake. Improvements also arrive after flat stretches (an ordering evolution finds a
   better ordering after dozens of useless ones; CP-SAT needs its presolve and first search
   before its first improvement). Waiting W seconds for an improvement of size g pays iff W < g,
   so the rule is willing to spend a share `explore` (5 %) of what is at stake: before its first
   improvement a run explores for `explore` x its first gap (the gap at its first plan), and
   after every improvement it waits `explore` x the largest of its last three improvements (no
   more than the gap: one small step right after big ones does not cut the patience short).
   This pays whenever the next improvement has at least a 5 % chance of being as large as
   the last, and bounds the waste of a run that finds nothing to 5 % of its first gap. No
   exploration lasts longer than a quarter of the current gap (`EXPLORE_CAP`): no search can
   gain more than the gap, so a budget set on an earlier, larger gap shrinks with it. An exact
   solver's first improvements say little about the next ones (on random-32-32-10-a60 CP-SAT
   finds 56.73 -> 56.42 s after half a second and the optimum 53.48 s 60 ms later), so for it
   the exploration budget holds whatever it finds meanwhile (`guaranteed_exploration`). A
   planner that switches to another kind of search mid-run (stsf-lns: from the ordering
   evolution to CP-SAT) gives the new search the run's first gap (`Progress.explore_gap`).

Together: stop when the gap is closed or a piece costs more than the gap; otherwise go on while
the time since the first plan is within `explore` x the first gap, while the time since the
last improvement is within `explore` x its size, or while r_hist > 2 (each with the next piece).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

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
    pieces: int = 0
    piece_seconds: float = 0.0
    piece_ends: list[float] = field(default_factory=list)  # wall time at the end of each piece

    @property
    def best(self) -> float:
        return self.history[-1][1] if self.history else math.inf

    @property
    def first_time(self) -> float:
        return self.history[0][0] if self.history else 0.0

    def record(self, now: float, makespan: float) -> bool:
        """Note the best R_A at time `now`; True if it improved (by more than rounding noise)."""
        if makespan < self.best - OPTIMAL_TOL * max(1.0, abs(makespan)):
            self.history.append((float(now), float(makespan)))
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
    reason: str


def rt_decision(
    progress: Progress, now: float, piece: float | None = None, explore: float = DEFAULT_EXPLORE
) -> Decision:
    """The `rt` rule (module docstring): go on while the next piece is expected to pay."""
    if not progress.history:
        return Decision(True, "no plan yet")
    if progress.proven_optimal():
        return Decision(False, "bound met")
    cost = progress.mean_piece if piece is None else float(piece)
    gap = progress.gap
    if cost >= gap:
        return Decision(False, "a piece costs more than the gap")
    spent = now - progress.first_time
    first_gap = progress.history[0][1] - progress.lower_bound
    if progress.explore_gap is not None:
        first_gap = max(first_gap, progress.explore_gap)
    exploring = progress.guaranteed_exploration or len(progress.history) == 1
    budget = min(explore * first_gap, EXPLORE_CAP * gap)
    if exploring and spent + cost <= budget:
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
    return Decision(False, "rt: expected gain below cost")


def lemma1_predicts_gain(best_makespans: Sequence[float], iteration_seconds: float) -> bool:
    """Lemma 1: try iteration k+1 only if the predicted drop of R_A exceeds its computation.

    log R_A^(j) = a + b j is fitted by least squares over j = 1..k (R_A^(j) is the best R_A of
    the first j iterations); R_A^(k+1) is predicted from the fit and R_C^(k+1) - R_C^(k) is the
    mean iteration time. With a single iteration there is nothing to fit: keep going.
    """
    k = len(best_makespans)
    if k < 2:
        return True
    j = np.arange(1, k + 1, dtype=float)
    b, a = np.polyfit(j, np.log(np.asarray(best_makespans, dtype=float)), 1)
    predicted = math.exp(a + b * (k + 1))
    return best_makespans[-1] - predicted > iteration_seconds
