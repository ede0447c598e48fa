"""The stopping rules of anytime planners (planners/stopping.py)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.planners.base import Halt
from stsf.planners.stopping import (
    DEFAULT_EXPLORE,
    LossGuard,
    Progress,
    check_stop,
    lemma1_predicts_gain,
    rt_decision,
    rt_halt,
)


def progress_of(history, lower_bound=0.0, piece_ends=()):
    p = Progress(lower_bound=lower_bound)
    for when, value in history:
        p.record(when, value)
    for end in piece_ends:
        p.piece_done(0.01, end)
    return p


def test_check_stop_names_the_choices():
    assert check_stop("rt") == "rt"
    with pytest.raises(ValueError, match="lemma1, rt, limit"):
        check_stop("soon")


def test_rounding_noise_is_no_improvement():
    p = progress_of([(0.1, 100.0)])
    assert not p.record(0.2, 100.0 - 1e-12)
    assert p.record(0.3, 99.0)
    assert len(p.history) == 2


def test_stops_at_once_when_the_bound_is_met():
    p = progress_of([(0.0, 50.0)], lower_bound=50.0)
    assert not rt_decision(p, 0.001, piece=1e-6).go_on
    assert rt_decision(p, 0.001, piece=1e-6).reason == "bound met"


def test_a_piece_costlier_than_the_gap_is_not_worth_it():
    p = progress_of([(0.0, 10.0)], lower_bound=9.5)
    assert not rt_decision(p, 0.0, piece=0.6).go_on


def test_explores_a_share_of_the_gap_before_the_first_improvement():
    p = progress_of([(1.0, 100.0)], lower_bound=60.0)  # gap 40 s: budget 2 s
    assert rt_decision(p, 1.0 + 1.9, piece=0.05).go_on
    assert rt_decision(p, 1.0 + 1.9, piece=0.05).reason == "exploring"
    assert not rt_decision(p, 1.0 + 2.1, piece=0.05).go_on
    p.explore_gap = 80.0  # a new kind of search given its run's first gap: budget 4 s
    assert rt_decision(p, 1.0 + 3.9, piece=0.05).go_on


def test_after_an_improvement_waits_a_share_of_its_size():
    # an improvement of 5 s at t = 2: patience 0.25 s
    p = progress_of([(1.0, 100.0), (2.0, 95.0)], lower_bound=0.0, piece_ends=[1.5, 2.0])
    assert rt_decision(p, 2.15, piece=0.05).go_on
    later = progress_of([(1.0, 100.0), (2.0, 95.0)], piece_ends=[1.5, 2.0, 2.6, 3.2, 3.8, 4.4, 5.0])
    # at t = 5 the last half (3 s) and the last pieces hold no improvement: stop
    assert not rt_decision(later, 5.0, piece=0.05).go_on


def test_patience_is_set_by_the_largest_recent_improvement():
    """A small step right after big ones does not cut the wait for the next big one short."""
    history = [(0.0, 1000.0), (1.0, 900.0), (2.0, 800.0), (3.0, 799.0)]
    p = progress_of(history, piece_ends=[0.5 * k for k in range(1, 16)])
    # the largest of the last three gains is 100 s: patience 5 s after t = 3
    assert rt_decision(p, 7.9, piece=0.05).reason == "patience"
    later = progress_of(history, piece_ends=[0.5 * k for k in range(1, 41)])
    assert not rt_decision(later, 20.0, piece=0.05).go_on


def test_goes_on_while_improvements_keep_coming_fast():
    history = [(0.0, 200.0)] + [(0.1 * k, 200.0 - 3.0 * k) for k in range(1, 20)]
    p = progress_of(history, piece_ends=[0.1 * k for k in range(1, 20)])
    decision = rt_decision(p, 1.95, piece=0.1)
    assert decision.go_on


def test_a_plateau_as_long_as_the_run_ends_it_whatever_came_before():
    # a huge early drop, then nothing for as long again: the rate rule must not live on it
    p = progress_of([(0.0, 1000.0), (0.5, 600.0)], piece_ends=[0.1 * k for k in range(1, 200)])
    assert not rt_decision(p, 60.0, piece=0.1).go_on


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(0.01, 10.0), min_size=1, max_size=12),
    st.lists(st.floats(0.0, 20.0), min_size=1, max_size=12),
    st.floats(0.0, 0.9),
)
def test_rt_never_goes_on_long_after_the_last_improvement(steps, gains, bound_share):
    """Whatever the history, a flat stretch longer than the rule's patience, its exploration
    budget and the whole run so far ends the run (no weak bound keeps it going for ever)."""
    t, value = 0.0, 1000.0
    history = [(t, value)]
    for dt, g in zip(steps, gains, strict=False):
        t, value = t + dt, value - g
        history.append((t, value))
    p = progress_of(history, lower_bound=bound_share * value)
    first = p.history[0][0]
    values = [v for _, v in p.history[-4:]]
    stake = (
        p.gap
        if len(p.history) == 1
        else max(a - b for a, b in zip(values, values[1:], strict=False))
    )
    flat = max(DEFAULT_EXPLORE * stake, 2 * (p.history[-1][0] - first)) + 1.0
    now = p.history[-1][0] + flat
    assert not rt_decision(p, now, piece=0.01).go_on


def test_lemma1_is_the_papers_rule():
    # flat after one iteration: the fit predicts no gain, so a second iteration is the last
    assert lemma1_predicts_gain([400.0], 1e9)
    assert not lemma1_predicts_gain([400.0, 400.0], 0.001)
    assert lemma1_predicts_gain([400.0, 300.0], 0.001)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0.0, 50.0),
    st.floats(1.0, 1000.0),
    st.floats(0.0, 0.05),
    st.lists(st.tuples(st.floats(0.001, 20.0), st.floats(0.0, 30.0)), max_size=30),
)
def test_the_loss_guard_bounds_the_response_time(start, reference, share, pieces):
    """Pieces started only while the guard allows them (each taking what it was expected to,
    gaining what it gains) end with R_T <= (1 + share) x the reference's R_T."""
    guard = LossGuard(share, start, reference)
    now, best = start, reference
    for seconds, gain in pieces:
        if not guard.allows(now, best, seconds):
            break
        now, best = now + seconds, max(best - gain, 0.0)
        assert guard.allowance(now, best) >= 0.0
    assert now + best <= (1.0 + share) * (start + reference) + 1e-9


def test_the_loss_guard_lends_what_the_search_gained():
    guard = LossGuard(0.01, start=2.0, reference=98.0)  # R_T 100: 1 s allowed at first
    assert guard.allowance(2.0, 98.0) == pytest.approx(1.0)
    assert not guard.allows(2.0, 98.0, 1.5)
    assert guard.allows(2.0, 97.0, 1.5)  # a 1 s gain pays for 1 s more
    assert guard.allowance(3.0, 98.0) == pytest.approx(0.0)


def test_lemma1_counts_only_drops_below_a_better_plan_known_from_elsewhere():
    # the fit predicts 225 next: a drop from 300, but none below a plan of 200 known already
    assert lemma1_predicts_gain([400.0, 300.0], 0.001, incumbent=250.0)
    assert not lemma1_predicts_gain([400.0, 300.0], 0.001, incumbent=200.0)
    assert lemma1_predicts_gain([400.0], 1e9, incumbent=1.0)  # nothing to fit yet


def test_rt_halt_is_the_rules_stop_as_a_halt():
    progress = Progress(lower_bound=10.0)
    assert rt_halt(progress, 0.0) is None  # no plan yet: go on
    progress.record(1.0, 14.0)
    assert rt_halt(progress, 1.0, piece=5.0) is Halt.PIECE_EXCEEDS_GAP
    assert rt_halt(progress, 1.0, piece=0.01) is None  # exploring
