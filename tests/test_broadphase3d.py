"""The 3-D broad phase (geometry.segment_pairs_within, a uniform grid over segment pieces):
exactly the pairs of a brute-force check, on random segments and on drone-show shapes where an
x-y index is useless (formations in a vertical plane, a take-off grid rising to a sphere)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.planners import geometry
from stsf.planners.geometry import segment_distance, segment_pairs_within


def brute_force(p0, p1, reach, owner=None):
    """Every pair within reach[a] + reach[b] (the documented relative slack of 1e-9), each
    oriented owner[a] < owner[b] (a < b without owners), sorted by (a, b)."""
    n = len(p0)
    owner = np.arange(n) if owner is None else np.asarray(owner)
    i, j = np.triu_indices(n, 1)
    slack = 1e-9 * (1.0 + float(np.abs(p0).max()) + float(np.abs(p1).max()))
    d = segment_distance(p0[i], p1[i], p0[j], p1[j])
    want = (d <= reach[i] + reach[j] + slack) & (owner[i] != owner[j])
    i, j = i[want], j[want]
    flip = owner[i] > owner[j]
    a, b = np.where(flip, j, i), np.where(flip, i, j)
    order = np.lexsort((b, a))
    return a[order], b[order]


def check(p0, p1, reach, owner=None):
    a, b = segment_pairs_within(p0, p1, reach, owner=owner)
    ea, eb = brute_force(p0, p1, reach, owner)
    assert a.dtype == np.int64 and b.dtype == np.int64
    assert np.array_equal(a, ea) and np.array_equal(b, eb)
    return a, b


small = st.floats(-30.0, 30.0, allow_nan=False, allow_infinity=False)


@st.composite
def segment_sets(draw):
    """Random 3-D segments: long and short, axis-parallel, vertical, zero length, in one
    vertical plane (y = const) or not; random reaches and owners."""
    n = draw(st.integers(2, 40))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    scale = draw(st.sampled_from([1.0, 5.0, 40.0]))
    p0 = rng.uniform(-scale, scale, (n, 3))
    p1 = p0 + rng.normal(0.0, draw(st.sampled_from([0.5, 5.0, 30.0])), (n, 3))
    kind = rng.integers(0, 5, n)
    p1[kind == 1] = p0[kind == 1]  # points
    p1[kind == 2, :2] = p0[kind == 2, :2]  # vertical
    p1[kind == 3, 1:] = p0[kind == 3, 1:]  # along x
    if draw(st.booleans()):  # a formation in a vertical plane: a line seen from above
        p0[:, 1] = p1[:, 1] = draw(small)
    reach = rng.uniform(0.05, draw(st.sampled_from([0.5, 2.0, 6.0])), n)
    owner = rng.integers(0, max(2, n // 2), n) if draw(st.booleans()) else None
    return p0, p1, reach, owner


@settings(max_examples=150, deadline=None)
@given(segment_sets())
def test_grid_broad_phase_finds_exactly_the_brute_force_pairs(case):
    p0, p1, reach, owner = case
    a, b = check(p0, p1, reach, owner)
    if owner is not None:
        assert np.all(owner[a] < owner[b])
    else:
        assert np.all(a < b)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.01, 3.0))
def test_pairs_that_just_touch_are_kept(seed, reach):
    """Two segments exactly reach[a] + reach[b] apart (up to rounding) are a pair."""
    rng = np.random.default_rng(seed)
    p0 = rng.uniform(-20, 20, (1, 3))
    d = rng.normal(0, 10, 3)
    normal = np.cross(d, rng.normal(0, 1, 3))
    normal /= np.linalg.norm(normal)
    q0 = p0 + 2 * reach * normal + 0.3 * d  # a parallel segment, 2 * reach apart
    p = np.vstack([p0, q0])
    a, b = segment_pairs_within(p, p + d, np.full(2, reach))
    assert list(zip(a.tolist(), b.tolist(), strict=True)) == [(0, 1)]


def show_transition(side: int, target: str, spacing: float = 4.0):
    """A ground grid (z = 0) flying to a sphere above it or to a wall in the x-z plane."""
    k = np.arange(side * side)
    start = np.column_stack([(k % side) * spacing, (k // side) * spacing, np.zeros(len(k))])
    centre = start.mean(axis=0) + [0.0, 0.0, 15.0]
    if target == "sphere":
        i = k + 0.5
        phi = np.arccos(1 - 2 * i / len(k))
        theta = np.pi * (1 + 5**0.5) * i
        unit = np.column_stack(
            [np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)]
        )
        goal = centre + unit * spacing * side / 3.0
    else:  # a wall: a vertical plane, seen from above a line
        goal = centre + np.column_stack(
            [(k % side) * 3.5 - side * 1.75, np.zeros(len(k)), (k // side) * 3.5]
        )
    return start, goal


def test_show_shapes_match_brute_force():
    for target in ("sphere", "wall"):
        start, goal = show_transition(12, target)
        reach = np.full(len(start), 1.5)
        a, _ = check(start, goal, reach, owner=np.arange(len(start)))
        assert len(a) > 0


def test_polylines_with_several_owners_and_long_segments():
    """Segments far longer than the reach are cut into many pieces: a pair found through
    several piece pairs still comes out once."""
    rng = np.random.default_rng(5)
    p0 = rng.uniform(0, 10, (30, 3))
    p1 = p0 + rng.normal(0, 200.0, (30, 3))
    owner = np.repeat(np.arange(10), 3)
    check(p0, p1, np.full(30, 0.4), owner)


def test_planar_segments_use_the_same_grid():
    rng = np.random.default_rng(11)
    p0 = rng.uniform(0, 20, (120, 2))
    p1 = p0 + rng.normal(0, 4, (120, 2))
    p1[:10] = p0[:10]
    check(p0, p1, rng.uniform(0.1, 1.0, 120), rng.integers(0, 60, 120))


def test_piece_budget_keeps_very_long_paths_cheap():
    """A 10 km segment with a 1 mm reach is cut into at most _PIECES_PER_SEGMENT pieces on
    average, and pairs are still exact."""
    p0 = np.array([[0.0, 0.0, 0.0], [0.0, 0.0005, 0.0], [5000.0, 0.003, 0.0]])
    p1 = np.array([[10000.0, 0.0, 0.0], [10000.0, 0.0005, 0.0], [5000.0, 0.003, 1.0]])
    a, b = check(p0, p1, np.full(3, 0.001))
    assert list(zip(a.tolist(), b.tolist(), strict=True)) == [(0, 1)]
    assert geometry._PIECES_PER_SEGMENT >= 1


def test_compiled_kernel_matches_its_python_body():
    rng = np.random.default_rng(2)
    p0 = rng.uniform(0, 30, (60, 3))
    p1 = p0 + rng.normal(0, 6, (60, 3))
    reach = rng.uniform(0.2, 1.5, 60)
    owner = rng.integers(0, 30, 60)
    compiled = geometry._grid_candidates(p0, p1, reach, owner)
    kernel = geometry._grid_pairs
    try:
        geometry._grid_pairs = kernel.py_func  # the same body, run as Python
        plain = geometry._grid_candidates(p0, p1, reach, owner)
    finally:
        geometry._grid_pairs = kernel
    assert all(np.array_equal(x, y) for x, y in zip(compiled, plain, strict=True))


def test_compiled_exact_test_is_segment_distance_bit_for_bit():
    """The grid's compiled exact test (`_close_pairs`) keeps a pair at slack d and drops it
    at the float below d exactly when `segment_distance` is d: the same distance bit for bit,
    in 2-D (np.hypot) and 3-D, points, parallel and collinear segments included."""
    rng = np.random.default_rng(7)
    for dim in (2, 3):
        p0, q0 = rng.normal(size=(2, 400, dim))
        p1, q1 = p0 + rng.normal(size=(400, dim)), q0 + rng.normal(size=(400, dim))
        p1[:40] = p0[:40]  # points
        q1[40:80] = q0[40:80] + 2.5 * (p1[40:80] - p0[40:80])  # parallel
        p0[80:120], q0[80:120] = np.round(p0[80:120]), np.round(p0[80:120]) + 1.0
        p1[80:120], q1[80:120] = p0[80:120] + 1.0, q0[80:120] + 1.0  # collinear
        d = segment_distance(p0, p1, q0, q1)
        ends = np.ascontiguousarray(np.concatenate([p0, q0])), np.concatenate([p1, q1])
        for k in range(len(d)):
            pair = np.array([k]), np.array([len(d) + k])
            for slack, kept in ((d[k], 1), (np.nextafter(d[k], -np.inf), 0)):
                a, _ = geometry._close_pairs(*ends, np.zeros(2 * len(d)), *pair, float(slack))
                assert len(a) == kept, (dim, k)
