"""Closed-form geometry against brute force."""

from __future__ import annotations

import numpy as np
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from stsf.planners.geometry import group_by_key, point_segment_distance, stadium_interval

from .helpers import points


@settings(max_examples=300, deadline=None)
@given(points, st.floats(0, 2 * np.pi), points, points, st.floats(0.05, 3.0))
def test_stadium_interval_matches_sampling(p0, angle, q0, q1, radius):
    p0, q0, q1 = (np.array(x, dtype=float) for x in (p0, q0, q1))
    assume(np.hypot(*(q1 - q0)) > 1e-3)
    u = np.array([np.cos(angle), np.sin(angle)])
    lo, hi = stadium_interval(p0, u, q0, q1, np.array(radius))
    s = np.linspace(-15, 15, 3001)
    pts = p0 + s[:, None] * u
    dist = point_segment_distance(pts, q0, q1)
    inside = (s > lo) & (s < hi)
    clearly_in = dist < radius - 1e-7
    clearly_out = dist > radius + 1e-7
    assert np.all(inside[clearly_in])
    assert not np.any(inside[clearly_out])


@settings(max_examples=200, deadline=None)
@given(points, points, points)
def test_point_segment_distance_matches_shapely(p, q0, q1):
    assume(np.hypot(q1[0] - q0[0], q1[1] - q0[1]) > 1e-6)
    ours = point_segment_distance(np.array(p), np.array(q0), np.array(q1))
    theirs = shapely.distance(shapely.Point(p), shapely.LineString([q0, q1]))
    assert abs(float(ours) - theirs) < 1e-9


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 6), st.lists(st.integers(0, 5), max_size=40), st.randoms())
def test_group_by_key_is_a_stable_sort_of_the_items_by_key(size, raw, rnd):
    keys = np.array([k % size for k in raw], dtype=np.int64)
    order = np.arange(len(keys), dtype=np.int64)
    rnd.shuffle(order)  # the items in any order: ties keep it
    start, items = group_by_key(keys, size, order)
    want = order[np.argsort(keys[order], kind="stable")]
    assert np.array_equal(items, want)
    assert np.array_equal(start, np.searchsorted(keys[want], np.arange(size + 1)))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 60))
def test_the_compiled_2d_stadium_interval_is_bit_identical_to_the_numpy_form(seed, rows):
    """Large 2-D calls take `_stadium_kernel` (small ones the numpy form): the same bits,
    parallel lines, end discs and misses included."""
    from stsf.planners.geometry import _capsule_intervals, _stadium_kernel

    rng = np.random.default_rng(seed)
    p0, q0 = rng.normal(size=(rows, 2)) * 4, rng.normal(size=(rows, 2)) * 4
    q1 = q0 + rng.normal(size=(rows, 2)) * 3
    u = rng.normal(size=(rows, 2))
    u[::3] = q1[::3] - q0[::3]  # parallel to the segment
    u /= np.hypot(u[:, 0], u[:, 1])[:, None]
    radius = rng.uniform(0.05, 3.0, rows)
    numpy_form = stadium_interval(p0, u, q0, q1, radius)  # fewer rows than _COMPILED_ROWS
    compiled = _capsule_intervals(p0, u, q0, q1, radius, _stadium_kernel)
    for a, b in zip(numpy_form, compiled, strict=True):
        assert np.array_equal(a, b)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.sampled_from([2, 3]))
def test_cut_intervals_are_stadium_intervals_of_the_gathered_rows(seed, rows, dim):
    """`cut_intervals` (the conflict model's slices, by segment index) gives the bits of
    `stadium_interval` on the rows gathered first, in 2-D and 3-D."""
    from stsf.planners.geometry import cut_intervals

    rng = np.random.default_rng(seed)
    p0 = rng.normal(size=(8, dim)) * 4
    u = rng.normal(size=(8, dim))
    u[::3] = u[1::3]  # some parallel segments
    u /= np.sqrt((u * u).sum(axis=1))[:, None]
    line, cut = rng.integers(0, 8, rows), rng.integers(0, 8, rows)
    x0 = rng.uniform(0, 3, rows)
    x1 = x0 + rng.uniform(0.01, 2, rows)
    radius = rng.uniform(0.05, 3.0, rows)
    got = cut_intervals(p0, u, line, cut, x0, x1, radius)
    want = stadium_interval(
        p0[line],
        u[line],
        p0[cut] + x0[:, None] * u[cut],
        p0[cut] + x1[:, None] * u[cut],
        radius,
    )
    for a, b in zip(got, want, strict=True):
        assert np.array_equal(a, b)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.sampled_from([2, 3]))
def test_pair_intervals_are_stadium_intervals_of_both_sides(seed, rows, dim):
    """`pair_intervals` (the conflict model's convex pieces, by segment index) gives the bits
    of `stadium_interval` of each side's line against the other side's segment, gathered
    first, in 2-D and 3-D."""
    from stsf.planners.geometry import pair_intervals

    rng = np.random.default_rng(seed)
    p0 = rng.normal(size=(8, dim)) * 4
    p1 = p0 + rng.normal(size=(8, dim)) * 3
    p1[::3] = p0[::3] + (p1[1::3] - p0[1::3])[: len(p1[::3])]  # some parallel segments
    u = (p1 - p0) / np.sqrt(((p1 - p0) ** 2).sum(axis=1))[:, None]
    a, b = rng.integers(0, 8, rows), rng.integers(0, 8, rows)
    radius = rng.uniform(0.05, 3.0, rows)
    got = pair_intervals(p0, u, p1, a, b, radius)
    want = (
        *stadium_interval(p0[a], u[a], p0[b], p1[b], radius),
        *stadium_interval(p0[b], u[b], p0[a], p1[a], radius),
    )
    for x, y in zip(got, want, strict=True):
        assert np.array_equal(x, y)
