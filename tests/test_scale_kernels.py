"""The compiled kernels behind the scale targets (issue 16) compute what the Python they were
written from computes: the realizer (bit-identical knots), the per-robot checkpoint sort (the
np.lexsort result), and PTS's skip of unchanged robots (the schedules of a full test)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.heuristics.ordering import initial_order
from stsf.heuristics.pts import PTS
from stsf.planners import conflicts, timing
from stsf.planners.problem import Problem

from .helpers import instance, robot, run_matches_fresh_pts


@st.composite
def schedules(draw):
    """Checkpoints, departures with waits (long, tiny, negative noise), vmax and tau."""
    m = draw(st.integers(1, 12))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    steps = rng.choice(np.array([1e-13, 1e-3, 0.5, 2.0, 7.0]), m)
    checkpoints = np.concatenate([[0.0], np.cumsum(steps)])
    vmax = draw(st.sampled_from([0.15, 1.0, 10.0]))
    tau = draw(st.sampled_from([0.01, 1.0, 2.5]))
    travel = np.diff(checkpoints) / vmax
    waits = rng.choice(np.array([0.0, 0.0, 1e-12, -1e-12, 5e-10, 0.3, 4.0]), m)
    dep = np.empty(m)
    here = draw(st.sampled_from([0.0, 0.0, 1.5]))
    for k in range(m):
        dep[k] = here + waits[k]
        here = dep[k] + travel[k]
    return checkpoints, dep, vmax, tau


@settings(max_examples=300, deadline=None)
@given(schedules())
def test_compiled_realizer_is_bit_identical_to_its_python_body(case):
    checkpoints, dep, vmax, tau = case
    compiled = timing.realize(checkpoints, dep, vmax, tau)
    plain = timing._realize_knots.py_func(
        checkpoints, dep.copy(), np.diff(checkpoints) / float(vmax), float(vmax), float(tau)
    )
    assert compiled.shape == plain.shape
    assert np.array_equal(compiled.view(np.int64), plain.view(np.int64))
    assert compiled[0].tolist() == [0.0, 0.0, 0.0]
    assert compiled[-1, 1] == checkpoints[-1] and compiled[-1, 2] == 0.0


def lexsort_reference(n, owner, values):
    """The np.lexsort formulation the kernel replaced."""
    order = np.lexsort((values, owner))
    r_sorted, v_sorted = owner[order], values[order]
    new = np.ones(len(order), dtype=bool)
    new[1:] = (r_sorted[1:] != r_sorted[:-1]) | (v_sorted[1:] != v_sorted[:-1])
    uid = np.cumsum(new) - 1
    inverse = np.empty(len(order), dtype=np.int64)
    inverse[order] = uid
    start_of = np.searchsorted(r_sorted[new], np.arange(n + 1))
    return v_sorted[new], start_of, inverse - start_of[owner]


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 8), st.integers(0, 60), st.integers(0, 2**31 - 1))
def test_distinct_per_robot_is_the_lexsort_result(n, size, seed):
    rng = np.random.default_rng(seed)
    owner = np.concatenate([rng.integers(0, n, size), np.arange(n)]).astype(np.int64)
    # few distinct values, so ties are common; -0.0 and 0.0 tie (the first in input order wins)
    values = rng.choice(np.array([-0.0, 0.0, 0.5, 1.0, 1.0 + 1e-15, 3.0]), len(owner))
    got = conflicts.distinct_per_robot(n, owner, values.astype(np.float64))
    want = lexsort_reference(n, owner, values)
    assert np.array_equal(got[0].view(np.int64), want[0].view(np.int64))  # -0.0 is not 0.0
    assert np.array_equal(got[1], want[1])
    assert np.array_equal(got[2], want[2])


def crossing_instance(n: int, seed: int):
    """n robots on random straight lines in a small field: many shared boxes."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0, 2 * np.pi, n) + np.arange(n) * (2 * np.pi / n)
    starts = np.column_stack([np.cos(angle), np.sin(angle)]) * 6.0
    goals = -starts[rng.permutation(n)] * 0.9
    return instance(
        *(robot(f"r{k}", [starts[k], goals[k]], radius=0.3, vmax=1.0, amax=1.0) for k in range(n))
    )


@settings(max_examples=25, deadline=None)
@given(st.integers(4, 9), st.integers(0, 10_000), st.lists(st.integers(0, 10_000), max_size=6))
def test_incremental_pts_equals_a_fresh_run_on_every_ordering(n, seed, shuffles):
    """PTS skips robots whose partners above and their schedules did not change; after any
    sequence of orderings its schedules are those of a fresh PTS on the last one."""
    problem = Problem.build(crossing_instance(n, seed))
    pts = PTS(problem)
    order = initial_order(problem)
    for s in [None, *shuffles]:
        if s is not None:
            order = list(np.random.default_rng(s).permutation(n))
        if not run_matches_fresh_pts(pts, problem, order):
            return
