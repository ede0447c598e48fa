"""Vectorized geometry in the plane and in space: points along polylines, point-to-segment and
segment-to-segment distances, the closed-form conflict interval of a line and a segment, and the
broad phase that finds the segment pairs that may come close.

Everything here works on the last axis of its arrays, so 2-D ([x, y]) and 3-D ([x, y, z]) points
go through the same functions. Where a 3-D formula would round 2-D numbers differently, the 2-D
case keeps its own code path (the 2-D regression references were made with it): `norm` uses
`np.hypot` in 2-D and `stadium_interval` keeps the strip-plus-discs form there.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

_PARALLEL = 1e-15


def norm(v: np.ndarray) -> np.ndarray:
    """Euclidean length along the last axis (np.hypot in 2-D, for bit-identical 2-D results)."""
    v = np.asarray(v, dtype=float)
    if v.shape[-1] == 2:
        return np.hypot(v[..., 0], v[..., 1])
    return np.sqrt(np.einsum("...k,...k->...", v, v))


def point_at(path: np.ndarray, cumlen: np.ndarray, d: np.ndarray | float) -> np.ndarray:
    """Points at arc lengths `d` (clipped to the path) along a polyline (any dimension)."""
    d = np.clip(np.asarray(d, dtype=float), 0.0, cumlen[-1])
    k = np.clip(np.searchsorted(cumlen, d, side="right") - 1, 0, len(path) - 2)
    seg = cumlen[k + 1] - cumlen[k]
    frac = (d - cumlen[k]) / seg
    return path[k] + frac[..., None] * (path[k + 1] - path[k])


def point_segment_distance(p: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Euclidean distance from points `p` to segments [q0, q1] (all broadcast, shape (..., dim))."""
    w = q1 - q0
    ww = np.einsum("...k,...k->...", w, w)
    t = np.einsum("...k,...k->...", p - q0, w) / np.where(ww > 0, ww, 1.0)
    t = np.clip(t, 0.0, 1.0)
    closest = q0 + t[..., None] * w
    return norm(p - closest)


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Euclidean distance between segments [p0, p1] and [q0, q1] (broadcast, shape (..., dim)).

    Closed form (the closest points of the two lines, clamped to the segments: the distance is a
    convex function of the two parameters, so clamping one and re-solving the other is exact).
    Zero-length segments are points.
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("...k,...k->...", d1, d1)
    e = np.einsum("...k,...k->...", d2, d2)
    b = np.einsum("...k,...k->...", d1, d2)
    c = np.einsum("...k,...k->...", d1, r)
    f = np.einsum("...k,...k->...", d2, r)
    denom = a * e - b * b
    safe_a = np.where(a > 0, a, 1.0)
    safe_e = np.where(e > 0, e, 1.0)
    # s on the first segment: the line-line closest point, clamped (0 when parallel or a point)
    s = np.where(denom > _PARALLEL * a * e, (b * f - c * e) / np.where(denom > 0, denom, 1.0), 0.0)
    s = np.where(a > 0, np.clip(s, 0.0, 1.0), 0.0)
    # t for that s; a point as second segment forces the re-solve below (t = 0, s projected)
    t = np.where(e > 0, (b * s + f) / safe_e, -np.inf)
    # t out of [0, 1]: clamp it and re-solve s for the clamped t
    t_clamped = np.clip(t, 0.0, 1.0)
    s = np.where(
        t == t_clamped, s, np.where(a > 0, np.clip((b * t_clamped - c) / safe_a, 0.0, 1.0), 0.0)
    )
    gap = r + s[..., None] * d1 - t_clamped[..., None] * d2
    return norm(gap)


def _linear_band(c: np.ndarray, k: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float):
    """Interval of s with lo < c + k*s < hi (open), as (s_lo, s_hi); empty gives s_lo >= s_hi."""
    flat = np.abs(k) < _PARALLEL
    safe_k = np.where(flat, 1.0, k)
    r1 = (lo - c) / safe_k
    r2 = (hi - c) / safe_k
    s_lo = np.minimum(r1, r2)
    s_hi = np.maximum(r1, r2)
    inside = (c > lo) & (c < hi)
    s_lo = np.where(flat, np.where(inside, -np.inf, np.inf), s_lo)
    s_hi = np.where(flat, np.where(inside, np.inf, -np.inf), s_hi)
    return s_lo, s_hi


def _disc_interval(p0: np.ndarray, u: np.ndarray, centre: np.ndarray, radius: np.ndarray):
    """Interval of s with |p0 + s u - centre| < radius (u unit); empty gives lo > hi.
    A disc in 2-D, a ball in 3-D."""
    rel = p0 - centre
    beta = np.einsum("...k,...k->...", u, rel)
    gamma = np.einsum("...k,...k->...", rel, rel) - radius * radius
    disc = beta * beta - gamma
    root = np.sqrt(np.where(disc > 0, disc, 0.0))
    lo = np.where(disc > 0, -beta - root, np.inf)
    hi = np.where(disc > 0, -beta + root, -np.inf)
    return lo, hi


def _cylinder_interval(rel: np.ndarray, u: np.ndarray, w: np.ndarray, radius: np.ndarray):
    """Interval of s where rel + s u is closer than `radius` to the line through 0 along the
    unit vector w (an infinite cylinder); empty gives lo >= hi.

    The perpendicular part rel_perp + s u_perp moves along a line in the plane normal to w; with
    k = |u_perp| and e = u_perp / k, it is the disc interval of that line in the parameter
    k s, solved with the squared distance of the line from the axis computed directly (no
    cancellation between beta^2 and |rel_perp|^2)."""
    rel_perp = rel - np.einsum("...k,...k->...", w, rel)[..., None] * w
    u_perp = u - np.einsum("...k,...k->...", w, u)[..., None] * w
    k = norm(u_perp)
    flat = k < _PARALLEL
    e = u_perp / np.where(flat, 1.0, k)[..., None]
    beta = np.einsum("...k,...k->...", e, rel_perp)
    miss = rel_perp - beta[..., None] * e  # closest point of the perpendicular line to the axis
    disc = radius * radius - np.einsum("...k,...k->...", miss, miss)
    root = np.sqrt(np.where(disc > 0, disc, 0.0))
    safe_k = np.where(flat, 1.0, k)
    lo = np.where(disc > 0, (-beta - root) / safe_k, np.inf)
    hi = np.where(disc > 0, (-beta + root) / safe_k, -np.inf)
    inside = np.einsum("...k,...k->...", rel_perp, rel_perp) < radius * radius
    lo = np.where(flat, np.where(inside, -np.inf, np.inf), lo)
    hi = np.where(flat, np.where(inside, np.inf, -np.inf), hi)
    return lo, hi


def stadium_interval(
    p0: np.ndarray, u: np.ndarray, q0: np.ndarray, q1: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact open interval of s where the point p0 + s*u lies within `radius` of segment [q0, q1].

    `u` must be a unit vector. The set of points within R of a segment is convex -- in 2-D a
    stadium (a strip and two discs), in 3-D a capsule (a cylinder |perp| < R with the axial
    coordinate in [0, m], and two balls) -- so its intersection with a line is one open interval,
    returned *unclipped* as (lo, hi); an empty intersection gives lo = +inf, hi = -inf. Callers
    clip to the segment and read start/goal containment off the raw ends (lo < 0 means the point
    at s = 0 is inside). Points of any dimension (last axis); 2-D keeps the strip form.
    """
    w = q1 - q0
    m = norm(w)
    w = w / m[..., None]
    rel = p0 - q0
    a_lo, a_hi = _linear_band(
        np.einsum("...k,...k->...", w, rel), np.einsum("...k,...k->...", w, u), 0.0, m
    )
    if w.shape[-1] == 2:
        normal = np.stack([-w[..., 1], w[..., 0]], axis=-1)
        b_lo, b_hi = _linear_band(
            np.einsum("...k,...k->...", normal, rel),
            np.einsum("...k,...k->...", normal, u),
            -radius,
            radius,
        )
    else:
        b_lo, b_hi = _cylinder_interval(rel, u, w, radius)
    strip_lo = np.maximum(a_lo, b_lo)
    strip_hi = np.minimum(a_hi, b_hi)
    strip_empty = strip_lo >= strip_hi
    strip_lo = np.where(strip_empty, np.inf, strip_lo)
    strip_hi = np.where(strip_empty, -np.inf, strip_hi)
    d0_lo, d0_hi = _disc_interval(p0, u, q0, radius)
    d1_lo, d1_hi = _disc_interval(p0, u, q1, radius)
    lo = np.minimum(np.minimum(strip_lo, d0_lo), d1_lo)
    hi = np.maximum(np.maximum(strip_hi, d0_hi), d1_hi)
    empty = lo >= hi
    return np.where(empty, np.inf, lo), np.where(empty, -np.inf, hi)


def parse_point(
    point: object,
    where: str,
    fail: Callable[[str], Exception],
    dims: tuple[int, ...] = (2, 3),
) -> tuple[float, ...]:
    """A finite point [x, y] or [x, y, z] from JSON (`dims`: the numbers of coordinates
    allowed; obstacles allow only 2); `fail(message)` builds the error to raise."""
    if (
        not isinstance(point, list | tuple)
        or len(point) not in dims
        or any(isinstance(c, bool) or not isinstance(c, int | float) for c in point)
    ):
        if dims == (2,):
            raise fail(f"{where} must be a pair of numbers [x, y], got {point!r}")
        raise fail(f"{where} must be a point of numbers [x, y] or [x, y, z], got {point!r}")
    if not all(math.isfinite(float(c)) for c in point):
        raise fail(f"{where} must be finite, got {point!r}")
    return tuple(float(c) for c in point)


def path_lines(paths) -> np.ndarray:
    """One shapely LineString per polyline (paths may have different numbers of points).

    Planar only: shapely measures distances in x-y and would silently ignore z, so 3-D paths
    are refused (ValueError); 3-D callers use `segment_pairs_within` and `segment_distance`.
    """
    import shapely

    paths = [np.asarray(path, dtype=float) for path in paths]
    if any(path.shape[-1] != 2 for path in paths):
        raise ValueError("path_lines builds planar geometries: 3-D paths have none")
    sizes = [len(path) for path in paths]
    return shapely.linestrings(
        np.concatenate(paths), indices=np.repeat(np.arange(len(paths)), sizes)
    )


def segment_pairs_within(
    p0: np.ndarray, p1: np.ndarray, reach: np.ndarray, owner: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Every pair (a, b) of segments [p0[k], p1[k]] (2-D or 3-D, zero length allowed: a point)
    whose distance is at most reach[a] + reach[b], sorted by (a, b) with a < b.

    With `owner`, only pairs of segments of different owners, oriented owner[a] < owner[b] and
    sorted by (a, b). The broad phase is shapely's STRtree over the x-y projections (`dwithin`
    reach[a] + max reach: projecting never increases a distance, so this is a superset in 3-D
    too; measured fastest on show-like 3-D transitions, see tests/test_3d.py); the pairs are
    then filtered by the exact `segment_distance`, with a relative slack of 1e-9 so that rounding
    never drops a pair that touches.
    """
    import shapely

    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    reach = np.broadcast_to(np.asarray(reach, dtype=float), (len(p0),))
    empty = np.zeros(0, dtype=np.int64)
    if len(p0) < 2:
        return empty, empty
    geoms = np.empty(len(p0), dtype=object)
    point = np.all(p0[:, :2] == p1[:, :2], axis=1)  # a degenerate planar line has no envelope
    geoms[point] = shapely.points(p0[point, :2])
    geoms[~point] = shapely.linestrings(np.stack([p0[~point, :2], p1[~point, :2]], axis=1))
    slack = 1e-9 * (1.0 + float(np.abs(p0).max()) + float(np.abs(p1).max()))
    tree = shapely.STRtree(geoms)
    a, b = tree.query(geoms, predicate="dwithin", distance=reach + reach.max() + 2 * slack)
    if owner is None:
        keep = a < b
    else:
        owner = np.asarray(owner)
        keep = owner[a] < owner[b]
    a, b = a[keep], b[keep]
    close = segment_distance(p0[a], p1[a], p0[b], p1[b]) <= reach[a] + reach[b] + slack
    a, b = a[close], b[close]
    order = np.lexsort((b, a))
    return a[order].astype(np.int64), b[order].astype(np.int64)
