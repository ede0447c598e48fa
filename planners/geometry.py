"""Vectorized plane geometry: points along polylines, segment distances, stadium intervals."""

from __future__ import annotations

import math

import numpy as np

_PARALLEL = 1e-15


def point_at(path: np.ndarray, cumlen: np.ndarray, d: np.ndarray | float) -> np.ndarray:
    """Points at arc lengths `d` (clipped to the path) along a polyline."""
    d = np.clip(np.asarray(d, dtype=float), 0.0, cumlen[-1])
    k = np.clip(np.searchsorted(cumlen, d, side="right") - 1, 0, len(path) - 2)
    seg = cumlen[k + 1] - cumlen[k]
    frac = (d - cumlen[k]) / seg
    return path[k] + frac[..., None] * (path[k + 1] - path[k])


def point_segment_distance(p: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Euclidean distance from points `p` to segments [q0, q1] (all broadcast, shape (..., 2))."""
    w = q1 - q0
    ww = np.einsum("...k,...k->...", w, w)
    t = np.einsum("...k,...k->...", p - q0, w) / np.where(ww > 0, ww, 1.0)
    t = np.clip(t, 0.0, 1.0)
    closest = q0 + t[..., None] * w
    return np.hypot(*np.moveaxis(p - closest, -1, 0))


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
    """Interval of s with |p0 + s u - centre| < radius (u unit); empty gives lo > hi."""
    rel = p0 - centre
    beta = np.einsum("...k,...k->...", u, rel)
    gamma = np.einsum("...k,...k->...", rel, rel) - radius * radius
    disc = beta * beta - gamma
    root = np.sqrt(np.where(disc > 0, disc, 0.0))
    lo = np.where(disc > 0, -beta - root, np.inf)
    hi = np.where(disc > 0, -beta + root, -np.inf)
    return lo, hi


def stadium_interval(
    p0: np.ndarray, u: np.ndarray, q0: np.ndarray, q1: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact open interval of s where the point p0 + s*u lies within `radius` of segment [q0, q1].

    `u` must be a unit vector. The set of points within R of a segment (a stadium: a strip and two
    discs) is convex, so its intersection with a line is one open interval, returned *unclipped*
    as (lo, hi); an empty intersection gives lo = +inf, hi = -inf. Callers clip to the segment and
    read start/goal containment off the raw ends (lo < 0 means the point at s = 0 is inside).
    """
    w = q1 - q0
    m = np.hypot(*np.moveaxis(w, -1, 0))
    w = w / m[..., None]
    normal = np.stack([-w[..., 1], w[..., 0]], axis=-1)
    rel = p0 - q0
    a_lo, a_hi = _linear_band(
        np.einsum("...k,...k->...", w, rel), np.einsum("...k,...k->...", w, u), 0.0, m
    )
    b_lo, b_hi = _linear_band(
        np.einsum("...k,...k->...", normal, rel),
        np.einsum("...k,...k->...", normal, u),
        -radius,
        radius,
    )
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


def parse_point(point, where: str, fail) -> tuple[float, float]:
    """A finite [x, y] pair from JSON; `fail(message)` builds the error to raise."""
    if (
        not isinstance(point, list | tuple)
        or len(point) != 2
        or any(isinstance(c, bool) or not isinstance(c, int | float) for c in point)
    ):
        raise fail(f"{where} must be a pair of numbers [x, y], got {point!r}")
    if not all(math.isfinite(float(c)) for c in point):
        raise fail(f"{where} must be finite, got {point!r}")
    return float(point[0]), float(point[1])


def path_lines(paths) -> np.ndarray:
    """One shapely LineString per polyline (paths may have different numbers of points)."""
    import shapely

    paths = [np.asarray(path, dtype=float) for path in paths]
    sizes = [len(path) for path in paths]
    return shapely.linestrings(
        np.concatenate(paths), indices=np.repeat(np.arange(len(paths)), sizes)
    )
