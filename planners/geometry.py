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
_COMPILED_ROWS = 4096  # 2-D rows from which the compiled `_stadium_kernel` pays for its call


class _LazyKernel:
    """A numba kernel compiled (or read from numba's disk cache) on its first call, so that
    importing the hub does not import numba; `py_func` is the plain-Python function."""

    def __init__(self, py_func: Callable, signature: str) -> None:
        self.py_func = py_func
        self.signature = signature
        self._compiled: Callable | None = None
        self.__doc__ = py_func.__doc__
        _KERNELS.append(self)

    def load(self) -> Callable:
        if self._compiled is None:
            from numba import njit

            _compile_helpers(self.py_func.__globals__)
            self._compiled = njit(self.signature, cache=True)(self.py_func)
        return self._compiled

    def __call__(self, *args):
        return (self._compiled or self.load())(*args)


_KERNELS: list[_LazyKernel] = []
_HELPERS: dict[str, list[Callable]] = {}  # per module: the plain functions its kernels call


def lazy_njit(signature: str) -> Callable[[Callable], _LazyKernel]:
    """Decorator of the hub's compiled kernels (numba signature string, cached on disk)."""
    return lambda py_func: _LazyKernel(py_func, signature)


def kernel_helper(py_func: Callable) -> Callable:
    """Decorator of a plain function that the `lazy_njit` kernels of its module share: when the
    first of them compiles, the module's name for it becomes its compiled version (inlined
    into the kernels). Only kernels of the same file may call it: numba's disk cache of a
    kernel is keyed on the kernel's file, so it would keep a stale copy of another file's."""
    _HELPERS.setdefault(py_func.__module__, []).append(py_func)
    return py_func


def _compile_helpers(module: dict) -> None:
    from numba import njit

    for helper in _HELPERS.get(module["__name__"], ()):
        if module.get(helper.__name__) is helper:
            module[helper.__name__] = njit(cache=True, inline="always")(helper)


def load_kernels() -> None:
    """Compile (or read from the cache) every kernel of the hub's imported modules now:
    planners that import numba anyway call it at import, so R_C does not pay for it."""
    for kernel in _KERNELS:
        kernel.load()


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
    out = norm(gap)
    # (Nearly) parallel segments take s = 0 above, exact only when they are exactly parallel:
    # there the minimum is at an endpoint of one of them, so take the best of the four.
    near = (denom <= _PARALLEL * a * e) & (a > 0) & (e > 0)
    if np.any(near):
        shape = np.shape(out)
        p0, p1, q0, q1 = (
            np.broadcast_to(x, (*shape, x.shape[-1])).reshape(-1, x.shape[-1])
            for x in (p0, p1, q0, q1)
        )
        m = np.broadcast_to(near, shape).reshape(-1)
        p0, p1, q0, q1 = p0[m], p1[m], q0[m], q1[m]
        ends = np.minimum(
            np.minimum(point_segment_distance(p0, q0, q1), point_segment_distance(p1, q0, q1)),
            np.minimum(point_segment_distance(q0, p0, p1), point_segment_distance(q1, p0, p1)),
        )
        flat = np.array(out, dtype=float).reshape(-1)
        flat[m] = np.minimum(flat[m], ends)
        out = flat.reshape(shape)
    return out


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
    if np.shape(q0)[-1] == 3:
        return _capsule_intervals(p0, u, q0, q1, radius, _capsule_kernel)
    rows = np.broadcast_shapes(
        np.shape(p0)[:-1], np.shape(u)[:-1], np.shape(q0)[:-1], np.shape(q1)[:-1], np.shape(radius)
    )
    if math.prod(rows) >= _COMPILED_ROWS:
        return _capsule_intervals(p0, u, q0, q1, radius, _stadium_kernel)
    w = q1 - q0
    m = norm(w)
    w = w / m[..., None]
    rel = p0 - q0
    a_lo, a_hi = _linear_band(
        np.einsum("...k,...k->...", w, rel), np.einsum("...k,...k->...", w, u), 0.0, m
    )
    normal = np.stack([-w[..., 1], w[..., 0]], axis=-1)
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


def _capsule_intervals(p0, u, q0, q1, radius, compiled) -> tuple[np.ndarray, np.ndarray]:
    """`stadium_interval` (broadcast like it) by a compiled kernel, `_capsule_kernel` in 3-D,
    `_stadium_kernel` in 2-D: the numpy form made some thirty temporaries of every pair (4.9 s
    for the 5.7 million box slices of a return home of 20,000 drones, 0.3 s compiled)."""
    dim = np.shape(q0)[-1]
    shape = np.broadcast_shapes(
        np.shape(p0)[:-1], np.shape(u)[:-1], np.shape(q0)[:-1], np.shape(q1)[:-1], np.shape(radius)
    )

    def flat(x: np.ndarray, last: tuple[int, ...] = (dim,)) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (*shape, *last):  # a broadcast view is read-only: copied
            x = np.broadcast_to(x, (*shape, *last)).copy()
        return np.ascontiguousarray(x.reshape(-1, *last))

    r = flat(radius, ()).reshape(-1)
    lo, hi = compiled(flat(p0), flat(u), flat(q0), flat(q1), r)
    return lo.reshape(shape), hi.reshape(shape)


@kernel_helper
def _dot3(ax, ay, az, bx, by, bz):  # pragma: no cover - compiled
    # in the order numpy's einsum sums three products (measured): 3-D boxes stay bit-identical
    return (ax * bx + az * bz) + ay * by


@kernel_helper
def _ball(rx, ry, rz, ux, uy, uz, rr):  # pragma: no cover - compiled
    """Interval of s with |rel + s u| < sqrt(rr) (u unit), empty as (inf, -inf)."""
    return _roots(_dot3(ux, uy, uz, rx, ry, rz), _dot3(rx, ry, rz, rx, ry, rz), rr)


@kernel_helper
def _roots(beta, rel2, rr):  # pragma: no cover - compiled
    """s with s^2 + 2 beta s + rel2 < rr (|rel + s u|^2 with beta = u.rel, rel2 = |rel|^2)."""
    disc = beta * beta - (rel2 - rr)
    if disc > 0:
        root = np.sqrt(disc)
        return -beta - root, -beta + root
    return np.inf, -np.inf


@kernel_helper
def _joined(a_lo, a_hi, b_lo, b_hi, d0_lo, d0_hi, d1_lo, d1_hi):  # pragma: no cover - compiled
    """(a met with b) joined with the end pieces d0 and d1, in this order of operations (the
    numpy forms' order: bit-identical to them); empty as (inf, -inf)."""
    lo, hi = max(a_lo, b_lo), min(a_hi, b_hi)
    if lo >= hi:
        lo, hi = np.inf, -np.inf
    lo, hi = min(min(lo, d0_lo), d1_lo), max(max(hi, d0_hi), d1_hi)
    if lo >= hi:
        lo, hi = np.inf, -np.inf
    return lo, hi


@kernel_helper
def _capsule_row(ox, oy, oz, ux, uy, uz, ax, ay, az, bx, by, bz, r):  # pragma: no cover
    """The open interval of s where o + s u (u unit) lies within r of the segment [a, b],
    i.e. inside its capsule: the slab 0 < w.(x - a) < |b - a| met with the infinite cylinder
    around the axis w (the perpendicular part rel_perp + s u_perp moves along a line in the
    plane normal to w; with k = |u_perp| and e = u_perp / k, a disc interval in the parameter
    k s, solved with the squared distance of that line from the axis computed directly, with
    no cancellation between beta^2 and |rel_perp|^2), joined with the balls at both ends;
    unclipped, empty as (inf, -inf). Scalar arithmetic (no arrays of three per row)."""
    wx, wy, wz = bx - ax, by - ay, bz - az
    m = np.sqrt(_dot3(wx, wy, wz, wx, wy, wz))
    wx, wy, wz = wx / m, wy / m, wz / m
    rx, ry, rz = ox - ax, oy - ay, oz - az
    rr = r * r
    c, k = _dot3(wx, wy, wz, rx, ry, rz), _dot3(wx, wy, wz, ux, uy, uz)
    a_lo, a_hi = _band(c, k, 0.0, m)  # the slab along w
    px, py, pz = rx - c * wx, ry - c * wy, rz - c * wz  # the cylinder: rel_perp
    vx, vy, vz = ux - k * wx, uy - k * wy, uz - k * wz  # u_perp
    kk = np.sqrt(_dot3(vx, vy, vz, vx, vy, vz))
    if kk < _PARALLEL:
        inside = _dot3(px, py, pz, px, py, pz) < rr
        b_lo, b_hi = (-np.inf, np.inf) if inside else (np.inf, -np.inf)
    else:
        ex, ey, ez = vx / kk, vy / kk, vz / kk
        beta = _dot3(ex, ey, ez, px, py, pz)
        mx, my, mz = px - beta * ex, py - beta * ey, pz - beta * ez
        disc = rr - _dot3(mx, my, mz, mx, my, mz)
        b_lo, b_hi = np.inf, -np.inf
        if disc > 0:
            root = np.sqrt(disc)
            b_lo, b_hi = (-beta - root) / kk, (-beta + root) / kk
    d0_lo, d0_hi = _ball(rx, ry, rz, ux, uy, uz, rr)
    sx, sy, sz = ox - bx, oy - by, oz - bz
    d1_lo, d1_hi = _ball(sx, sy, sz, ux, uy, uz, rr)
    return _joined(a_lo, a_hi, b_lo, b_hi, d0_lo, d0_hi, d1_lo, d1_hi)


@lazy_njit(
    "Tuple((float64[::1], float64[::1]))(float64[:, ::1], float64[:, ::1], float64[:, ::1], "
    "float64[:, ::1], float64[::1])"
)
def _capsule_kernel(p0, u, q0, q1, radius):  # pragma: no cover - compiled
    """Per row: `_capsule_row` of p0 + s u (u unit) and the segment [q0, q1]."""
    n = p0.shape[0]
    out_lo = np.empty(n)
    out_hi = np.empty(n)
    for i in range(n):
        out_lo[i], out_hi[i] = _capsule_row(
            p0[i, 0], p0[i, 1], p0[i, 2], u[i, 0], u[i, 1], u[i, 2],
            q0[i, 0], q0[i, 1], q0[i, 2], q1[i, 0], q1[i, 1], q1[i, 2], radius[i],
        )  # fmt: skip
    return out_lo, out_hi


@kernel_helper
def _band(c, k, lo, hi):  # pragma: no cover - compiled
    """`_linear_band` of one row."""
    if abs(k) < _PARALLEL:
        return (-np.inf, np.inf) if c > lo and c < hi else (np.inf, -np.inf)
    r1, r2 = (lo - c) / k, (hi - c) / k
    return min(r1, r2), max(r1, r2)


@kernel_helper
def _disc(rx, ry, ux, uy, rr):  # pragma: no cover - compiled
    """`_disc_interval` of one row: s with |rel + s u| < sqrt(rr), empty as (inf, -inf)."""
    return _roots(ux * rx + uy * ry, rx * rx + ry * ry, rr)


@kernel_helper
def _stadium_row(px, py, ux, uy, ax, ay, bx, by, r):  # pragma: no cover - compiled
    """`stadium_interval` of one 2-D row (p0 + s u, the segment [a, b]), the numpy form's
    operations in its order (the strip of the segment's slab and its normal band, joined with
    the discs at both ends): bit-identical to it."""
    wx, wy = bx - ax, by - ay
    m = np.hypot(wx, wy)
    wx, wy = wx / m, wy / m
    rx, ry = px - ax, py - ay
    a_lo, a_hi = _band(wx * rx + wy * ry, wx * ux + wy * uy, 0.0, m)
    b_lo, b_hi = _band(-wy * rx + wx * ry, -wy * ux + wx * uy, -r, r)
    rr = r * r
    d0_lo, d0_hi = _disc(rx, ry, ux, uy, rr)
    d1_lo, d1_hi = _disc(px - bx, py - by, ux, uy, rr)
    return _joined(a_lo, a_hi, b_lo, b_hi, d0_lo, d0_hi, d1_lo, d1_hi)


@lazy_njit(
    "Tuple((float64[::1], float64[::1]))(float64[:, ::1], float64[:, ::1], float64[:, ::1], "
    "float64[:, ::1], float64[::1])"
)
def _stadium_kernel(p0, u, q0, q1, radius):  # pragma: no cover - compiled
    """`stadium_interval` in 2-D, row by row (`_stadium_row`), without the numpy form's
    temporaries (2-D boxes of 1,000 robots: 1.5 million slices recomputed)."""
    n = p0.shape[0]
    out_lo = np.empty(n)
    out_hi = np.empty(n)
    for i in range(n):
        out_lo[i], out_hi[i] = _stadium_row(
            p0[i, 0], p0[i, 1], u[i, 0], u[i, 1], q0[i, 0], q0[i, 1], q1[i, 0], q1[i, 1], radius[i]
        )
    return out_lo, out_hi


def cut_intervals(
    p0: np.ndarray,
    u: np.ndarray,
    line: np.ndarray,
    cut: np.ndarray,
    x0: np.ndarray,
    x1: np.ndarray,
    radius: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per row: `stadium_interval` of the line of segment `line` (p0[line] + s u[line]) and
    the piece [x0, x1] of segment `cut` (p0[cut] + x u[cut]), without gathering the rows'
    points first (a conflict model's 1.4 million slices: 0.3 s of copies). `p0`, `u`: (S, dim)
    start points and unit directions of the segments; the same bits as `stadium_interval`."""
    args = (
        np.ascontiguousarray(p0, dtype=np.float64),
        np.ascontiguousarray(u, dtype=np.float64),
        np.ascontiguousarray(line, dtype=np.int64),
        np.ascontiguousarray(cut, dtype=np.int64),
        *(np.ascontiguousarray(x, dtype=np.float64) for x in (x0, x1, radius)),
    )
    return _cut_kernel(*args)


@lazy_njit(
    "Tuple((float64[::1], float64[::1]))(float64[:, ::1], float64[:, ::1], int64[::1], "
    "int64[::1], float64[::1], float64[::1], float64[::1])"
)
def _cut_kernel(p0, u, line, cut, x0, x1, radius):  # pragma: no cover - compiled
    """`cut_intervals` row by row: `_capsule_row` in 3-D, `_stadium_row` in 2-D."""
    n = len(line)
    out_lo = np.empty(n)
    out_hi = np.empty(n)
    space = p0.shape[1] == 3
    for i in range(n):
        s, c = line[i], cut[i]
        ax, ay = p0[c, 0] + x0[i] * u[c, 0], p0[c, 1] + x0[i] * u[c, 1]
        bx, by = p0[c, 0] + x1[i] * u[c, 0], p0[c, 1] + x1[i] * u[c, 1]
        if space:
            az, bz = p0[c, 2] + x0[i] * u[c, 2], p0[c, 2] + x1[i] * u[c, 2]
            out_lo[i], out_hi[i] = _capsule_row(
                p0[s, 0], p0[s, 1], p0[s, 2], u[s, 0], u[s, 1], u[s, 2],
                ax, ay, az, bx, by, bz, radius[i],
            )  # fmt: skip
        else:
            out_lo[i], out_hi[i] = _stadium_row(
                p0[s, 0], p0[s, 1], u[s, 0], u[s, 1], ax, ay, bx, by, radius[i]
            )
    return out_lo, out_hi


def pair_intervals(
    p0: np.ndarray, u: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per segment pair (a[k], b[k]) (indices into the segments' start points `p0`, unit
    directions `u` and end points `p1`, (S, dim)): `stadium_interval` of the line of a
    against the segment b, then of the line of b against the segment a, as (lo_a, hi_a,
    lo_b, hi_b), without gathering the rows' points first (the same bits)."""
    args = (
        *(np.ascontiguousarray(x, dtype=np.float64) for x in (p0, u, p1)),
        *(np.ascontiguousarray(x, dtype=np.int64) for x in (a, b)),
        np.ascontiguousarray(radius, dtype=np.float64),
    )
    return _pair_kernel(*args)


@lazy_njit(
    "UniTuple(float64[::1], 4)(float64[:, ::1], float64[:, ::1], float64[:, ::1], int64[::1], "
    "int64[::1], float64[::1])"
)
def _pair_kernel(p0, u, p1, a, b, radius):  # pragma: no cover - compiled
    """`pair_intervals` row by row: `_capsule_row` in 3-D, `_stadium_row` in 2-D."""
    n = len(a)
    out = [np.empty(n) for _ in range(4)]
    space = p0.shape[1] == 3
    for k in range(n):
        for side in range(2):
            s, c = (a[k], b[k]) if side == 0 else (b[k], a[k])
            if space:
                lo, hi = _capsule_row(
                    p0[s, 0], p0[s, 1], p0[s, 2], u[s, 0], u[s, 1], u[s, 2],
                    p0[c, 0], p0[c, 1], p0[c, 2], p1[c, 0], p1[c, 1], p1[c, 2], radius[k],
                )  # fmt: skip
            else:
                lo, hi = _stadium_row(
                    p0[s, 0], p0[s, 1], u[s, 0], u[s, 1], p0[c, 0], p0[c, 1], p1[c, 0], p1[c, 1],
                    radius[k],
                )  # fmt: skip
            out[2 * side][k], out[2 * side + 1][k] = lo, hi
    return out[0], out[1], out[2], out[3]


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
    sorted by (a, b). The broad phase is a uniform 3-D grid over short pieces of the segments
    (`_grid_candidates`, compiled); the candidates are then filtered by the exact
    `segment_distance`, with a relative slack of 1e-9 so that rounding never drops a pair that
    touches. The result depends only on that exact test, not on the broad phase.

    Why a 3-D grid: an x-y index (shapely's STRtree) sees a formation in a vertical plane as a
    line and a take-off grid rising to a sphere as one crowded disc; on grid -> sphere at 5,000
    drones it returned 8x the close pairs and took 4-6 s, this grid 0.13 s of CPU (issue 16).
    """
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    reach = np.broadcast_to(np.asarray(reach, dtype=float), (len(p0),))
    empty = np.zeros(0, dtype=np.int64)
    if len(p0) < 2:
        return empty, empty
    owner = np.arange(len(p0)) if owner is None else np.asarray(owner)
    slack = 1e-9 * (1.0 + float(np.abs(p0).max()) + float(np.abs(p1).max()))
    a, b = _grid_candidates(p0, p1, reach + 2 * slack, owner)
    ends = [np.ascontiguousarray(x, dtype=np.float64) for x in (p0, p1)]
    # `segment_distance`'s test, sorted by (a, b); `reach` copied (a broadcast is read-only)
    return _close_pairs(*ends, reach.astype(np.float64), a, b, slack)


@lazy_njit(
    "Tuple((int64[::1], int64[::1]))(float64[:, ::1], float64[:, ::1], float64[::1], "
    "int64[::1], int64[::1], float64)"
)
def _close_pairs(p0, p1, reach, a, b, slack):  # pragma: no cover - compiled
    """The candidate pairs (a, b) with `segment_distance` <= reach[a] + reach[b] + slack
    (`_segment_gap`, bit for bit), sorted by (a, b): the grid emits them by ascending a, so
    each run of one a is sorted by b (a full sort if they come otherwise). One pass, no
    gathered copies of the candidates' end points (0.2 s -> 0.02 s on 485 k candidates)."""
    n = len(a)
    planar = p0.shape[1] == 2
    keep = np.empty(n, dtype=np.bool_)
    for x in range(n):
        i, j = a[x], b[x]
        gap = _segment_gap(_row(p0, i), _row(p1, i), _row(p0, j), _row(p1, j), planar)
        keep[x] = gap <= reach[i] + reach[j] + slack
    out_a, out_b = a[keep], b[keep]
    m = len(out_a)
    for x in range(1, m):
        if out_a[x] < out_a[x - 1]:
            order = np.argsort(out_a * (np.max(out_b) + 1) + out_b, kind="mergesort")
            return out_a[order], out_b[order]
    x = 0
    while x < m:
        y = x + 1
        while y < m and out_a[y] == out_a[x]:
            y += 1
        out_b[x:y] = np.sort(out_b[x:y])
        x = y
    return out_a, out_b


@kernel_helper
def _row(points, i):  # pragma: no cover - compiled
    """Point i of (n, 2) or (n, 3) `points` as (x, y, z), z = 0 in the plane."""
    return (points[i, 0], points[i, 1], points[i, 2] if points.shape[1] == 3 else 0.0)


@kernel_helper
def _minus(p, q):  # pragma: no cover - compiled
    return (p[0] - q[0], p[1] - q[1], p[2] - q[2])


@kernel_helper
def _dot(p, q, planar):  # pragma: no cover - compiled
    """p . q summed as numpy's einsum sums two or three products."""
    if planar:
        return p[0] * q[0] + p[1] * q[1]
    return _dot3(p[0], p[1], p[2], q[0], q[1], q[2])


@kernel_helper
def _length(p, planar):  # pragma: no cover - compiled
    """`norm` of one point: np.hypot in the plane, the root of einsum's sum in space."""
    return np.hypot(p[0], p[1]) if planar else np.sqrt(_dot(p, p, planar))


@kernel_helper
def _point_gap(p, q0, q1, planar):  # pragma: no cover - compiled
    """`point_segment_distance` of one point, in its operations' order."""
    w = _minus(q1, q0)
    ww = _dot(w, w, planar)
    t = _dot(_minus(p, q0), w, planar) / (ww if ww > 0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    closest = (q0[0] + t * w[0], q0[1] + t * w[1], q0[2] + t * w[2])
    return _length(_minus(p, closest), planar)


@kernel_helper
def _segment_gap(p0, p1, q0, q1, planar):  # pragma: no cover - compiled
    """`segment_distance` of one pair of segments ((x, y, z) ends), in its operations'
    order (a test checks it bit for bit)."""
    d1, d2, r = _minus(p1, p0), _minus(q1, q0), _minus(p0, q0)
    a, e, b = _dot(d1, d1, planar), _dot(d2, d2, planar), _dot(d1, d2, planar)
    c, f = _dot(d1, r, planar), _dot(d2, r, planar)
    denom = a * e - b * b
    s = 0.0
    if denom > _PARALLEL * a * e:
        s = (b * f - c * e) / (denom if denom > 0 else 1.0)
    s = min(max(s, 0.0), 1.0) if a > 0 else 0.0
    t = (b * s + f) / e if e > 0 else -np.inf
    tc = min(max(t, 0.0), 1.0)
    if t != tc:
        s = min(max((b * tc - c) / a, 0.0), 1.0) if a > 0 else 0.0
    gap = (
        r[0] + s * d1[0] - tc * d2[0],
        r[1] + s * d1[1] - tc * d2[1],
        r[2] + s * d1[2] - tc * d2[2],
    )
    out = _length(gap, planar)
    if denom <= _PARALLEL * a * e and a > 0 and e > 0:
        ends = min(
            min(_point_gap(p0, q0, q1, planar), _point_gap(p1, q0, q1, planar)),
            min(_point_gap(q0, p0, p1, planar), _point_gap(q1, p0, p1, planar)),
        )
        out = min(out, ends)
    return out


# Pieces of about this many reaches long are binned into the grid: shorter pieces fit their
# boxes more tightly around a slanted segment, longer ones make fewer entries (measured on
# grid -> sphere at 5,000 and grid -> text at 1,000 drones: 8 reaches was fastest of 4-16).
_PIECE_REACHES = 8.0
# Cell side in widest boxes: smaller cells scan less volume around a box but more cells.
_CELL_BOXES = 1.0
# At most this many pieces per segment on average (very long paths with small radii).
_PIECES_PER_SEGMENT = 64


def _grid_candidates(
    p0: np.ndarray, p1: np.ndarray, reach: np.ndarray, owner: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Segment pairs (a, b), owner[a] < owner[b], each once, whose pieces' boxes, grown by
    their reach, overlap: a superset of the pairs within reach[a] + reach[b].

    Each segment is cut into pieces of length <= h; a piece's axis-aligned box grown by its
    segment's reach is binned by its lower corner into cubic cells (a hash of the cell), and
    each piece scans the cells that can hold the lower corner of a box overlapping its own
    (at most `widest` below it, the largest box side). Exact: any two boxes that overlap are
    compared."""
    if p0.shape[1] < 3:  # the plane is the z = 0 slice of space
        pad = np.zeros((len(p0), 3 - p0.shape[1]))
        p0, p1 = np.hstack([p0, pad]), np.hstack([p1, pad])
    delta = p1 - p0
    length = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    h = max(
        _PIECE_REACHES * float(reach.max()), float(length.sum()) / (_PIECES_PER_SEGMENT * len(p0))
    )
    count = (
        np.maximum(1, np.ceil(length / h)).astype(np.int64) if h > 0 else np.ones(len(p0), np.int64)
    )
    first = np.concatenate([[0], np.cumsum(count)])
    seg = np.repeat(np.arange(len(p0)), count)
    k = np.arange(len(seg)) - first[seg]
    q0 = p0[seg] + (k / count[seg])[:, None] * delta[seg]
    q1 = np.where(
        (k + 1 == count[seg])[:, None],
        p1[seg],
        p0[seg] + ((k + 1) / count[seg])[:, None] * delta[seg],
    )
    grow = reach[seg][:, None]
    lo = np.minimum(q0, q1) - grow
    hi = np.maximum(q0, q1) + grow
    # A box overlapping box p has its lower corner within `widest` below p's: the cells of
    # that range are scanned (rounding is monotone, so the computed range holds them).
    widest = float((hi - lo).max()) * (1.0 + 1e-12)
    cell = max(_CELL_BOXES * widest, 1e-300)
    origin = lo.min(axis=0)
    own = np.ascontiguousarray(owner, dtype=np.int64)
    return _grid_pairs(lo, hi, seg, first, own, widest, cell, origin)


@kernel_helper
def _grouped(keys, size, order):  # pragma: no cover - compiled
    """Counting sort of the items `order` by their keys (keys[p] in 0 .. size - 1), stable in
    the order given: (start, items), the items of key c at items[start[c] : start[c + 1]]."""
    start = np.zeros(size + 1, dtype=np.int64)
    for p in order:
        start[keys[p] + 1] += 1
    for c in range(size):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(len(order), dtype=np.int64)
    for p in order:
        items[fill[keys[p]]] = p
        fill[keys[p]] += 1
    return start, items


# `_grouped` for callers in Python (kernels of other files cannot share its compiled code)
group_by_key = lazy_njit("Tuple((int64[::1], int64[::1]))(int64[::1], int64, int64[::1])")(_grouped)


@lazy_njit(
    "Tuple((int64[::1], int64[::1]))(float64[:, ::1], float64[:, ::1], int64[::1], "
    "int64[::1], int64[::1], float64, float64, float64[::1])"
)
def _grid_pairs(lo, hi, seg, first, owner, widest, cell, origin):  # pragma: no cover - compiled
    """Plain-Python body of the kernel (numba compiles it; see `_grid_candidates`).

    The pieces are laid out bucket by bucket (a hash of the cell), by owner inside a bucket,
    so the scan of a neighbouring cell reads memory in order and stops at the first piece
    whose owner is not above the querying segment's."""
    n_pieces = lo.shape[0]
    n_seg = len(first) - 1
    size = 1
    while size < 2 * n_pieces:
        size *= 2
    mask = size - 1
    ci = np.empty((n_pieces, 3), dtype=np.int64)
    bucket = np.empty(n_pieces, dtype=np.int64)
    for p in range(n_pieces):
        for d in range(3):
            ci[p, d] = np.int64(np.floor((lo[p, d] - origin[d]) / cell))
        bucket[p] = ((ci[p, 0] * 73856093) ^ (ci[p, 1] * 19349663) ^ (ci[p, 2] * 83492791)) & mask
    piece_owner = np.empty(n_pieces, dtype=np.int64)
    for p in range(n_pieces):
        piece_owner[p] = owner[seg[p]]
    start, placed = _grouped(bucket, size, np.argsort(piece_owner, kind="mergesort"))
    b_lo = np.empty((n_pieces, 3))
    b_hi = np.empty((n_pieces, 3))
    b_seg = np.empty(n_pieces, dtype=np.int64)
    b_own = np.empty(n_pieces, dtype=np.int64)
    for e in range(n_pieces):
        p = placed[e]
        b_lo[e] = lo[p]
        b_hi[e] = hi[p]
        b_seg[e] = seg[p]
        b_own[e] = piece_owner[p]
    mark = np.full(n_seg, -1, dtype=np.int64)
    cap = 4 * n_seg + 16
    out_a = np.empty(cap, dtype=np.int64)
    out_b = np.empty(cap, dtype=np.int64)
    m = 0
    for s in range(n_seg):
        own = owner[s]
        for p in range(first[s], first[s + 1]):
            x0, y0, z0 = lo[p, 0], lo[p, 1], lo[p, 2]
            x1, y1, z1 = hi[p, 0], hi[p, 1], hi[p, 2]
            # cells that can hold the lower corner of a box overlapping this one
            gx0 = np.int64(np.floor((x0 - widest - origin[0]) / cell))
            gy0 = np.int64(np.floor((y0 - widest - origin[1]) / cell))
            gz0 = np.int64(np.floor((z0 - widest - origin[2]) / cell))
            gx1 = np.int64(np.floor((x1 - origin[0]) / cell))
            gy1 = np.int64(np.floor((y1 - origin[1]) / cell))
            gz1 = np.int64(np.floor((z1 - origin[2]) / cell))
            for gx in range(gx0, gx1 + 1):
                for gy in range(gy0, gy1 + 1):
                    for gz in range(gz0, gz1 + 1):
                        key = ((gx * 73856093) ^ (gy * 19349663) ^ (gz * 83492791)) & mask
                        for e in range(start[key + 1] - 1, start[key] - 1, -1):
                            if b_own[e] <= own:
                                break
                            if (
                                x0 > b_hi[e, 0]
                                or b_lo[e, 0] > x1
                                or y0 > b_hi[e, 1]
                                or b_lo[e, 1] > y1
                                or z0 > b_hi[e, 2]
                                or b_lo[e, 2] > z1
                            ):
                                continue
                            t = b_seg[e]
                            if mark[t] == s:
                                continue
                            mark[t] = s
                            if m == cap:
                                cap *= 2
                                grown_a = np.empty(cap, dtype=np.int64)
                                grown_b = np.empty(cap, dtype=np.int64)
                                grown_a[:m] = out_a[:m]
                                grown_b[:m] = out_b[:m]
                                out_a, out_b = grown_a, grown_b
                            out_a[m] = s
                            out_b[m] = t
                            m += 1
    return out_a[:m].copy(), out_b[:m].copy()
