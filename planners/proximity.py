"""The verifier's broad phase (DESIGN §11): which robots can come close, and when.

Two questions, one compiled uniform grid. `box_pairs`: the pairs of boxes in space and time
(x, y, z, t; a 2-D robot has z = 0) of different owners that overlap, the boxes being pieces of
the robots' motions; only those pairs, over their common time, need the exact continuous-time
check. `polyline_pairs_within`: the robot pairs whose paths come within their reach, by the exact
segment distance (what the verifier reports as the pairs it covers).

The grid: a box is entered in every cell it overlaps (cells hashed into a table of about twice
as many buckets as entries); the boxes of one owner query the cells they overlap for boxes of
higher owners (a bucket holds its boxes in owner order, so the scan stops at the first owner
not above). A pair of boxes is reported once, in the cell that holds the lower corner of their
intersection; a pair of robots once, by a mark per robot. The output comes in chunks of about
`PAIRS_PER_CHUNK` pairs, each holding every pair of a range of owners (memory stays bounded however many
pairs there are). Nothing here knows about planners or the conflict model.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from .geometry import kernel_helper, lazy_njit

PAIRS_PER_CHUNK = 1_000_000
_PARALLEL = 1e-15  # as geometry.segment_distance: below it the segments count as parallel


def box_pairs(
    lo: np.ndarray, hi: np.ndarray, owner: np.ndarray, cap: int | None = None
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Chunks of index pairs (p, q), owner[p] < owner[q], of the boxes [lo[p], hi[p]] (shape
    (P, 4): x, y, z, t) that overlap (closed intervals on every axis), each pair once. `owner`
    must be non-decreasing."""
    lo = np.ascontiguousarray(lo, dtype=float)
    hi = np.ascontiguousarray(hi, dtype=float)
    none = np.zeros((0, 3))
    yield from _query_chunks(lo, hi, owner, cap, none, none, np.zeros(0))


def polyline_pairs_within(
    paths: Sequence[np.ndarray], reach: np.ndarray, cap: int | None = None
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Chunks of robot pairs (i, j), i < j, whose polylines (2-D or 3-D) come within
    reach[i] + reach[j], each pair once: the exact segment distance (the closed form of
    `geometry.segment_distance`), with a relative slack of 1e-9 so that rounding never drops a
    pair that touches. Long segments are cut into pieces of a few reaches for the grid."""
    if len(paths) < 2:
        return
    p0 = np.concatenate([p[:-1] for p in paths]).astype(float)
    p1 = np.concatenate([p[1:] for p in paths]).astype(float)
    owner = np.repeat(np.arange(len(paths)), [len(p) - 1 for p in paths])
    if p0.shape[1] < 3:  # the plane is the z = 0 slice of space
        pad = np.zeros((len(p0), 3 - p0.shape[1]))
        p0, p1 = np.hstack([p0, pad]), np.hstack([p1, pad])
    slack = 1e-9 * (1.0 + float(np.abs(p0).max(initial=0.0)) + float(np.abs(p1).max(initial=0.0)))
    reach = np.asarray(reach, dtype=float)
    p0, p1, owner = _cut(p0, p1, owner, 16.0 * float(reach.max()) + slack)
    gap = reach[owner] + slack
    lo = np.hstack([np.minimum(p0, p1) - gap[:, None], np.zeros((len(p0), 1))])
    hi = np.hstack([np.maximum(p0, p1) + gap[:, None], np.zeros((len(p0), 1))])
    yield from _query_chunks(lo, hi, owner, cap, p0, p1, gap)


def _cut(
    p0: np.ndarray, p1: np.ndarray, owner: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The segments cut into pieces of length at most h (a segment of length 0 stays a point)."""
    delta = p1 - p0
    length = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    count = np.maximum(1, np.ceil(length / h)).astype(np.int64)
    seg = np.repeat(np.arange(len(p0)), count)
    k = (np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count))[:, None]
    n = count[seg][:, None]
    q0 = p0[seg] + (k / n) * delta[seg]
    q1 = np.where(k + 1 == n, p1[seg], p0[seg] + ((k + 1) / n) * delta[seg])
    return q0, q1, owner[seg]


def _query_chunks(lo, hi, owner, cap, p0, p1, gap) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Build the grid of the boxes once, then query it owner range by owner range."""
    if len(lo) < 2:
        return
    cap = PAIRS_PER_CHUNK if cap is None else cap
    owner = np.ascontiguousarray(owner, dtype=np.int64)
    first = np.searchsorted(owner, np.arange(int(owner[-1]) + 2)).astype(np.int64)
    cell, origin = _cell_size(lo, hi), lo.min(axis=0)
    start, entries = _grid_build(lo, hi, cell, origin)
    # the scan reads the boxes in bucket order: copies laid out so, for memory locality
    by_bucket = (entries, owner[entries], lo[entries], hi[entries])
    at = 0
    while at < len(first) - 1:
        a, b, at = _grid_query(
            lo, hi, owner, first, cell, origin, start, *by_bucket, at, int(cap), p0, p1, gap
        )
        if len(a):
            yield a, b


def _cell_size(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Cells as wide as the widest box in space (so a box spans at most two per axis), and
    twice the median duration of the boxes that last, but at least 1/1024 of the longest (a
    long wait spans many cells, never more than about a thousand)."""
    extent = hi - lo
    side = max(float(extent[:, :3].max()), 1e-9)
    lasting = extent[:, 3][extent[:, 3] > 0]
    if not len(lasting):
        return np.array([side, side, side, 1.0])
    step = max(2.0 * float(np.median(lasting)), float(lasting.max()) / 1024.0)
    return np.array([side, side, side, step])


@kernel_helper
def _box_cells(lo, hi, p, cell, origin, c0, c1):  # pragma: no cover - compiled
    """How many grid cells box p overlaps; c0 and c1 get its first and last cell per axis."""
    count = 1
    for d in range(4):
        c0[d] = np.int64(np.floor((lo[p, d] - origin[d]) / cell[d]))
        c1[d] = np.int64(np.floor((hi[p, d] - origin[d]) / cell[d]))
        count *= c1[d] - c0[d] + 1
    return count


@kernel_helper
def _cell_bucket(c0, c1, x, mask, here):  # pragma: no cover - compiled
    """The bucket of the x-th cell of the range c0 .. c1 (the last axis counts fastest), for
    x = 0, 1, ... in turn: `here` holds the cell of the call before and gets this one."""
    if x == 0:
        for d in range(4):
            here[d] = c0[d]
    else:
        d = 3
        while here[d] == c1[d]:
            here[d] = c0[d]
            d -= 1
        here[d] += 1
    return (
        (here[0] * 73856093) ^ (here[1] * 19349663) ^ (here[2] * 83492791) ^ (here[3] * 50331653)
    ) & mask


@lazy_njit(
    "Tuple((int64[::1], int64[::1]))(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1])"
)
def _grid_build(lo, hi, cell, origin):  # pragma: no cover - compiled
    """(bucket starts, entries): box p is entered in the bucket of every cell it overlaps, in
    the order of p (so a bucket lists its boxes in owner order)."""
    n = lo.shape[0]
    c0 = np.empty(4, dtype=np.int64)
    c1 = np.empty(4, dtype=np.int64)
    here = np.empty(4, dtype=np.int64)
    total = np.int64(0)
    for p in range(n):
        total += _box_cells(lo, hi, p, cell, origin, c0, c1)
    size = 1
    while size < 2 * total:
        size *= 2
    mask = size - 1
    start = np.zeros(size + 1, dtype=np.int64)
    entries = np.empty(total, dtype=np.int64)
    last = np.empty(size, dtype=np.int64)  # the last box entered in a bucket: never twice
    for sweep in range(2):
        last[:] = -1
        if sweep == 1:
            for c in range(size):
                start[c + 1] += start[c]
            fill = start[:-1].copy()
        for p in range(n):
            for x in range(_box_cells(lo, hi, p, cell, origin, c0, c1)):
                key = _cell_bucket(c0, c1, x, mask, here)
                if last[key] == p:
                    continue
                last[key] = p
                if sweep == 0:
                    start[key + 1] += 1
                else:
                    entries[fill[key]] = p
                    fill[key] += 1
    return start, entries[: start[size]].copy()


@lazy_njit(
    "Tuple((int64[::1], int64[::1], int64))(float64[:, ::1], float64[:, ::1], int64[::1], "
    "int64[::1], float64[::1], float64[::1], int64[::1], int64[::1], int64[::1], "
    "float64[:, ::1], float64[:, ::1], int64, int64, float64[:, ::1], float64[:, ::1], "
    "float64[::1])"
)
def _grid_query(
    lo, hi, owner, first, cell, origin, start, entries, e_own, e_lo, e_hi, at, cap, p0, p1, gap
):  # pragma: no cover - compiled
    """Pairs of the owners from `at` on, until about `cap` are found: (p, q) box pairs, or
    with segments (p0, p1 non-empty) robot pairs (i, j) whose pieces' segments come within
    gap[p] + gap[q]. Returns them and the first owner not queried."""
    segments = p0.shape[0] > 0
    mask = len(start) - 2
    n_owner = len(first) - 1
    mark = np.full(n_owner if segments else 0, -1, dtype=np.int64)
    c0 = np.empty(4, dtype=np.int64)
    c1 = np.empty(4, dtype=np.int64)
    here = np.empty(4, dtype=np.int64)
    out_a = np.empty(max(cap, 16), dtype=np.int64)
    out_b = np.empty(max(cap, 16), dtype=np.int64)
    m = 0

    def point_segment(x, y, z, q0, q1):
        wx, wy, wz = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
        ww = wx * wx + wy * wy + wz * wz
        t = ((x - q0[0]) * wx + (y - q0[1]) * wy + (z - q0[2]) * wz) / ww if ww > 0 else 0.0
        t = min(max(t, 0.0), 1.0)
        dx, dy, dz = x - q0[0] - t * wx, y - q0[1] - t * wy, z - q0[2] - t * wz
        return np.sqrt(dx * dx + dy * dy + dz * dz)

    def segment_distance(a0, a1, b0, b1):
        """geometry.segment_distance of one pair, in scalars."""
        a = e = b = c = f = 0.0
        for k in range(3):
            d1, d2, r = a1[k] - a0[k], b1[k] - b0[k], a0[k] - b0[k]
            a += d1 * d1
            e += d2 * d2
            b += d1 * d2
            c += d1 * r
            f += d2 * r
        denom = a * e - b * b
        s = (b * f - c * e) / denom if denom > _PARALLEL * a * e and denom > 0 else 0.0
        s = min(max(s, 0.0), 1.0) if a > 0 else 0.0
        t = (b * s + f) / e if e > 0 else -np.inf
        tc = min(max(t, 0.0), 1.0)
        if t != tc:
            s = min(max((b * tc - c) / a, 0.0), 1.0) if a > 0 else 0.0
        out = 0.0
        for k in range(3):
            g = a0[k] - b0[k] + s * (a1[k] - a0[k]) - tc * (b1[k] - b0[k])
            out += g * g
        out = np.sqrt(out)
        if denom <= _PARALLEL * a * e and a > 0 and e > 0:
            out = min(
                out,
                point_segment(a0[0], a0[1], a0[2], b0, b1),
                point_segment(a1[0], a1[1], a1[2], b0, b1),
                point_segment(b0[0], b0[1], b0[2], a0, a1),
                point_segment(b1[0], b1[1], b1[2], a0, a1),
            )
        return out

    def grown(a, b, m):
        wider_a = np.empty(2 * m, dtype=np.int64)
        wider_b = np.empty(2 * m, dtype=np.int64)
        wider_a[:m] = a[:m]
        wider_b[:m] = b[:m]
        return wider_a, wider_b

    while at < n_owner and m < cap:
        for p in range(first[at], first[at + 1]):
            for x in range(_box_cells(lo, hi, p, cell, origin, c0, c1)):
                key = _cell_bucket(c0, c1, x, mask, here)
                for e in range(start[key + 1] - 1, start[key] - 1, -1):
                    j = e_own[e]
                    if j <= at:
                        break
                    if segments and mark[j] == at:
                        continue
                    apart = False
                    for d in range(4):
                        if lo[p, d] > e_hi[e, d] or e_lo[e, d] > hi[p, d]:
                            apart = True
                            break
                    if apart:
                        continue
                    if segments:
                        q = entries[e]
                        if segment_distance(p0[p], p1[p], p0[q], p1[q]) > gap[p] + gap[q]:
                            continue
                        mark[j] = at
                        if m == len(out_a):
                            out_a, out_b = grown(out_a, out_b, m)
                        out_a[m] = at
                        out_b[m] = j
                        m += 1
                        continue
                    # once: in the cell of the intersection's lower corner
                    elsewhere = False
                    for d in range(4):
                        corner = max(lo[p, d], e_lo[e, d])
                        if np.int64(np.floor((corner - origin[d]) / cell[d])) != here[d]:
                            elsewhere = True
                    if elsewhere:
                        continue
                    if m == len(out_a):
                        out_a, out_b = grown(out_a, out_b, m)
                    out_a[m] = p
                    out_b[m] = entries[e]
                    m += 1
        at += 1
    return out_a[:m].copy(), out_b[:m].copy(), at
