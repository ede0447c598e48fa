"""The conflict model: exact conflict boxes in coordination space (DESIGN §5).

For robots i and j the obstacle O_ij = {(d_i, d_j) : |l_i(d_i) - l_j(d_j)| < r_i + r_j} is covered
by axis-aligned boxes. Per segment pair the obstacle is convex (a sublevel set of a convex function
of (d_i, d_j)), so its projections are single open intervals that `stadium_interval` gives in
closed form (in the plane and in space alike: in 3-D the robots are spheres and the set within
r_i + r_j of a segment is a capsule instead of a stadium). Long pieces are sliced along their longer range into boxes of about
`slice_factor * (r_i + r_j)`; each slice's other range is again computed exactly. Neighbouring
boxes that split one connected conflict (at slice boundaries and at polyline vertices) are widened
by `eps` so that every obstacle point lies in the *interior* of some box (open cover); the outer
ends of a conflict stay exact, so a box reaches d = 0 (or D) only if the start (goal) really lies
within r_i + r_j of the other path, and exactly those boxes carry a start (goal) flag.

Box arrays have shape (n_boxes, 2): column 0 describes robot i's side, column 1 robot j's side.
Nothing here depends on the dimension except the broad phase: 2-D instances query shapely's
STRtree on the segments as always; 3-D ones use `geometry.segment_pairs_within`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Collection
from dataclasses import dataclass, field

import numpy as np
import shapely

from .geometry import (
    cut_intervals,
    group_by_key,
    kernel_helper,
    lazy_njit,
    norm,
    pair_intervals,
    segment_pairs_within,
)
from .instance import Instance

DEFAULT_SLICE_FACTOR = 1.0
DEFAULT_EPS = 1e-6
# What one box costs a planner that schedules on the model, everything it derives counted
# (checkpoints, timing windows, PTS's tables, the disjunctive model's rows): 1,000 robots on
# warehouse-20-40-10-2-2, 1.42 million boxes, 2.2 GB at the peak of stsf-lns's run.
BYTES_PER_BOX = 1600
# A candidate segment pair before its boxes exist (its exact projections, about 20 arrays).
BYTES_PER_SEGMENT_PAIR = 200


class ModelTooLarge(MemoryError):
    """The conflict model of an instance would not fit in the memory limit: refused before it
    is built, never killed by the operating system halfway."""


def default_memory_limit() -> float:
    """Bytes a run may spend on its models by default: 16 GiB, or three quarters of the
    machine's memory where that is less."""
    import os

    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        physical = 0
    limit = 16 * 1024**3
    return float(min(limit, 0.75 * physical) if physical > 0 else limit)


def check_memory(count: int, each: int, what: str, memory_limit: float | None) -> None:
    """`ModelTooLarge` when `count` items of `each` bytes exceed `memory_limit` (None: none)."""
    if memory_limit is not None and count * each > memory_limit:
        raise ModelTooLarge(
            f"the conflict model would hold {count:,} {what} (about "
            f"{count * each / 1e9:.1f} GB), over the memory limit of {memory_limit / 1e9:.1f} GB"
        )


@dataclass(frozen=True, eq=False)
class ConflictModel:
    """Boxes, their flags and the checkpoints they induce on every path."""

    n_robots: int
    robot: np.ndarray  # (B, 2) int: robot index of each side (robot[:, 0] < robot[:, 1])
    lo: np.ndarray  # (B, 2) float: side start, arc length along that robot's path
    hi: np.ndarray  # (B, 2) float: side end
    start: np.ndarray  # (B, 2) bool: side contains its robot's start (lo == 0, start in O)
    goal: np.ndarray  # (B, 2) bool: side contains its robot's goal (hi == D, goal in O)
    conflict: np.ndarray  # (B,) int: id of the convex obstacle piece the box slices
    checkpoints: tuple[np.ndarray, ...]  # per robot: sorted box ends plus 0 and D
    k_lo: np.ndarray  # (B, 2) int: checkpoint index of lo on that robot's path
    k_hi: np.ndarray  # (B, 2) int: checkpoint index of hi
    slice_factor: float
    eps: float
    build_seconds: float = 0.0
    _boxes_of: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    # (B, 2) int: the segment of its robot's path each side lies on (index along the path)
    segment: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_boxes(self) -> int:
        return len(self.conflict)

    def boxes_of(self, r: int) -> tuple[np.ndarray, np.ndarray]:
        """(box indices, side of robot r in each) for every box involving robot r."""
        ptr, entries = self.box_index()
        e = entries[ptr[r] : ptr[r + 1]]
        return e >> 1, e & 1

    def box_index(self) -> tuple[np.ndarray, np.ndarray]:
        """The CSR index robot -> entries (box << 1 | side), ascending box order: robot r's
        are entries[ptr[r] : ptr[r + 1]]. Built on the first call (readers of the boxes
        alone, the dependency graph, never pay for it)."""
        if self._boxes_of is None:
            object.__setattr__(self, "_boxes_of", _robot_box_index(self.n_robots, self.robot))
        assert self._boxes_of is not None
        return self._boxes_of

    def pairs(self) -> np.ndarray:
        """Distinct robot pairs (i, j) that share at least one box."""
        if self.n_boxes == 0:
            return np.zeros((0, 2), dtype=np.int64)
        # One int64 key per pair, sorted and deduplicated: the rows np.unique(axis=0) gave,
        # in its order. (np.unique itself hashes integers in numpy 2.4: 80x slower than a sort
        # at 850k keys, measured.)
        key = np.sort(self.robot[:, 0].astype(np.int64) * self.n_robots + self.robot[:, 1])
        key = key[np.concatenate([[True], key[1:] != key[:-1]])]
        return np.column_stack([key // self.n_robots, key % self.n_robots])


def build_conflict_model(
    instance: Instance,
    slice_factor: float | None = DEFAULT_SLICE_FACTOR,
    eps: float = DEFAULT_EPS,
    memory_limit: float | None = None,
    boxes_only: bool = False,
    robot_pairs: np.ndarray | None = None,
) -> ConflictModel:
    """Compute the box cover of every robot pair of `instance`.

    `slice_factor=None` keeps one box per convex piece (the paper's bounding box per segment pair).
    `memory_limit` (bytes): `ModelTooLarge` once the candidate segment pairs, or the boxes
    they slice into, would need more (counted before they are made, `BYTES_PER_BOX` each).
    `boxes_only`: the boxes without the checkpoints (`checkpoints` empty, `k_lo`/`k_hi`
    (0, 2)), for readers of the boxes alone (the dependency graph); in 2-D its broad phase is
    `segment_pairs_within` (the same segment pairs as the STRtree, in another order: the
    STRtree's order is kept where it fixes the 2-D references' box order). `robot_pairs`
    ((P, 2) robot indices, i < j): the boxes of these pairs only.
    """
    t0 = time.perf_counter()
    seg = _Segments(instance)
    a, b = _candidate_segment_pairs(seg, instance, grid=boxes_only)
    if robot_pairs is not None:
        wanted = np.asarray(robot_pairs, dtype=np.int64).reshape(-1, 2)
        key = seg.robot[a].astype(np.int64) * instance.n + seg.robot[b]
        mine = np.isin(key, wanted[:, 0] * instance.n + wanted[:, 1])
        a, b = a[mine], b[mine]
    check_memory(len(a), BYTES_PER_SEGMENT_PAIR, "segment pairs", memory_limit)
    path_boxes = _pair_boxes(seg, a, b, slice_factor, eps, memory_limit)
    model = _assemble(instance, path_boxes, slice_factor, eps, checkpoints=not boxes_only)
    object.__setattr__(model, "build_seconds", time.perf_counter() - t0)
    return model


def update_conflict_model(
    previous: ConflictModel, instance: Instance, changed: Collection[int]
) -> ConflictModel:
    """The conflict model of `instance`, whose paths are those `previous` was built on except
    for the robots `changed` (a re-routing move): boxes between two unchanged robots depend on
    their two paths alone and are kept; only pairs with a changed robot are computed. The
    boxes are those of `build_conflict_model` in another order (same slice factor and eps)."""
    t0 = time.perf_counter()
    slice_factor = None if math.isinf(previous.slice_factor) else previous.slice_factor
    moved = np.zeros(instance.n, dtype=bool)
    moved[list(changed)] = True
    seg = _Segments(instance)
    a, b = _candidate_segment_pairs(seg, instance, only=moved)
    new = _pair_boxes(seg, a, b, slice_factor, previous.eps)
    keep = ~moved[previous.robot[:, 0]] & ~moved[previous.robot[:, 1]]
    kept_conflict = previous.conflict[keep]
    first_new = int(kept_conflict[-1]) + 1 if len(kept_conflict) else 0
    assert previous.segment is not None  # every model is assembled with its segments
    merged = _PathBoxes(
        robot=np.concatenate([previous.robot[keep], new.robot]),
        lo=np.concatenate([previous.lo[keep], new.lo]),
        hi=np.concatenate([previous.hi[keep], new.hi]),
        start=np.concatenate([previous.start[keep], new.start]),
        goal=np.concatenate([previous.goal[keep], new.goal]),
        conflict=np.concatenate([kept_conflict, new.conflict + first_new]),
        segment=np.concatenate([previous.segment[keep], new.segment]),
        path_length=new.path_length,
    )
    model = _assemble(instance, merged, slice_factor, previous.eps)
    object.__setattr__(model, "build_seconds", time.perf_counter() - t0)
    return model


def _pair_boxes(seg, a, b, slice_factor, eps, memory_limit=None) -> _PathBoxes:
    """The sliced boxes of the convex pieces of segment pairs (a, b), in path coordinates."""
    radius = seg.radius[a] + seg.radius[b]
    # Exact projections of the convex piece of each segment pair.
    lo_a, hi_a, lo_b, hi_b = pair_intervals(seg.p0, seg.u, seg.p1, a, b, radius)
    ca_lo, ca_hi = np.maximum(lo_a, 0.0), np.minimum(hi_a, seg.length[a])
    cb_lo, cb_hi = np.maximum(lo_b, 0.0), np.minimum(hi_b, seg.length[b])
    keep = (ca_lo < ca_hi) & (cb_lo < cb_hi)
    a, b, radius = a[keep], b[keep], radius[keep]
    raw = [lo_a[keep], hi_a[keep], lo_b[keep], hi_b[keep]]
    clipped = [ca_lo[keep], ca_hi[keep], cb_lo[keep], cb_hi[keep]]
    return _slice_pieces(seg, a, b, radius, raw, clipped, slice_factor, eps, memory_limit)


class _Segments:
    """All path segments of an instance, flattened into arrays (points of any dimension)."""

    def __init__(self, instance: Instance) -> None:
        robots = instance.robots
        # all path points in one array: segment k of robot r joins points k and k + 1 of its
        # path, the last point of a path starts no segment
        points = np.concatenate([robot.path for robot in robots])
        sizes = np.array([len(robot.path) for robot in robots], dtype=np.int64)
        begins = np.zeros(len(points), dtype=bool)
        begins[np.cumsum(sizes)[:-1]] = True
        starts = ~np.roll(begins, -1)  # every point but the last of its path
        starts[-1:] = False
        self.p0 = points[starts]
        self.p1 = points[np.roll(starts, 1)]
        counts = sizes - 1
        self.robot = np.repeat(np.arange(len(robots)), counts)
        self.offset = np.concatenate([robot.cumulative_length[:-1] for robot in robots])
        ends = np.cumsum(counts)
        self.first = np.zeros(len(self.p0), dtype=bool)
        self.first[ends - counts] = True
        self.last = np.zeros(len(self.p0), dtype=bool)
        self.last[ends - 1] = True
        self.index = np.arange(len(self.p0)) - np.repeat(ends - counts, counts)  # along its path
        delta = self.p1 - self.p0
        self.length = norm(delta)
        self.u = delta / self.length[:, None]
        radii = np.array([r.radius for r in instance.robots])
        self.radius = radii[self.robot]
        self.path_length = np.array([r.length for r in instance.robots])


def _candidate_segment_pairs(
    seg: _Segments, instance: Instance, only: np.ndarray | None = None, grid: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Segment pairs of different robots whose distance may be below r_i + r_j, robot of the
    first < robot of the second; with `only` (a mask over robots) just the pairs with a robot
    of the mask. 2-D: an STRtree query on the segments (its pair order fixes the box order of
    the 2-D references); 3-D, or `grid`: `segment_pairs_within` (a 3-D grid, exact segment
    distance; 6x faster than the STRtree on 1,000 robots' 30k segments, the same pairs),
    sorted by segment index."""
    if instance.dim != 2 or grid:
        if only is None:
            return segment_pairs_within(seg.p0, seg.p1, seg.radius, owner=seg.robot)
        # the robots outside `only` as one owner: the grid never pairs them among themselves
        # (at 20,000 drones 1.5 s instead of 4 s to re-route half of them)
        owner = np.where(only[seg.robot], seg.robot, -1)
        a, b = segment_pairs_within(seg.p0, seg.p1, seg.radius, owner=owner)
        flip = seg.robot[a] > seg.robot[b]
        a, b = np.where(flip, b, a), np.where(flip, a, b)
        order = np.lexsort((b, a))
        return a[order], b[order]
    lines = shapely.linestrings(np.stack([seg.p0, seg.p1], axis=1))
    tree = shapely.STRtree(lines)
    r_max = max(r.radius for r in instance.robots)
    if only is None:
        a, b = tree.query(lines, predicate="dwithin", distance=seg.radius + r_max)
        keep = seg.robot[a] < seg.robot[b]
        return a[keep], b[keep]
    query = np.flatnonzero(only[seg.robot])
    q, b = tree.query(lines[query], predicate="dwithin", distance=seg.radius[query] + r_max)
    a = query[q]
    ra, rb = seg.robot[a], seg.robot[b]
    # a pair of two robots of the mask comes up from both sides: keep it once
    keep = (ra != rb) & ~(only[rb] & (ra > rb))
    a, b = a[keep], b[keep]
    flip = seg.robot[a] > seg.robot[b]
    return np.where(flip, b, a), np.where(flip, a, b)


@dataclass
class _PathBoxes:
    """Boxes in path coordinates (the fields of `ConflictModel` they become), before the
    checkpoints; `conflict` is non-decreasing."""

    robot: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    conflict: np.ndarray
    segment: np.ndarray  # (B, 2) index of each side's segment along its robot's path
    path_length: np.ndarray  # per robot


def _slice_pieces(
    seg, a, b, radius, raw, clipped, slice_factor, eps, memory_limit=None
) -> _PathBoxes:
    """Cut every convex piece into slices along its longer range, recompute the other exactly
    (`ModelTooLarge` first where the slices would exceed `memory_limit`), and put the boxes in
    path coordinates with their flags and eps widening: two compiled passes over the slices
    around `cut_intervals` (the rows of the pieces that are sliced, `_cut_rows`; then every
    box's sides, `_sliced_sides`), no per-slice arrays in between."""
    len_a, len_b = clipped[1] - clipped[0], clipped[3] - clipped[2]
    along_a = len_a >= len_b
    longest = np.maximum(len_a, len_b)
    if slice_factor is None:
        count = np.ones(len(a), dtype=np.int64)
    else:
        count = np.maximum(1, np.ceil(longest / (slice_factor * radius) - 1e-9).astype(np.int64))
    total = int(count.sum())
    check_memory(total, BYTES_PER_BOX, "boxes", memory_limit)
    floats = [np.ascontiguousarray(x, dtype=np.float64) for x in (*clipped, *raw)]
    a, b = a.astype(np.int64, copy=False), b.astype(np.int64, copy=False)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    rows = int(count[count > 1].sum())
    line, cut = np.empty(rows, dtype=np.int64), np.empty(rows, dtype=np.int64)
    x0, x1, r = np.empty(rows), np.empty(rows), np.empty(rows)
    _cut_rows(line, cut, x0, x1, r, count, along_a, a, b, radius, *floats[:4])
    short_lo, short_hi = cut_intervals(seg.p0, seg.u, line, cut, x0, x1, r)
    # the outputs allocated here: numpy asks for huge pages for large arrays, numba does not
    # (with `_segment_of`'s, 7,000 of 82,000 page faults of a 1,000-robot graph build)
    # robot, lo, hi, start, goal, conflict, segment: the fields of `_PathBoxes` in order
    fields = [
        np.empty((total, 2), dtype=np.int64),
        np.empty((total, 2)),
        np.empty((total, 2)),
        np.empty((total, 2), dtype=bool),
        np.empty((total, 2), dtype=bool),
        np.empty(total, dtype=np.int64),
        np.empty((total, 2), dtype=np.int64),
    ]
    kept = _sliced_sides(
        *fields,
        count,
        along_a,
        a,
        b,
        *floats,
        short_lo,
        short_hi,
        np.ascontiguousarray(seg.length, dtype=np.float64),
        seg.first,
        seg.last,
        seg.robot.astype(np.int64, copy=False),
        seg.index.astype(np.int64, copy=False),
        np.ascontiguousarray(seg.offset, dtype=np.float64),
        np.ascontiguousarray(seg.path_length, dtype=np.float64),
        float(eps),
    )
    # Canonical order: robot[:, 0] < robot[:, 1] holds by construction of the candidate pairs.
    out: list[np.ndarray] = [x[:kept] if kept < total else x for x in fields]
    return _PathBoxes(*out, path_length=seg.path_length)  # type: ignore[misc]


@kernel_helper
def _slice_ends(lo, hi, n, k):  # pragma: no cover - compiled
    """[x0, x1] of slice k of the n equal slices of [lo, hi] (the last one ends at hi)."""
    step = (hi - lo) / n
    x0 = lo + k * step
    x1 = hi if k == n - 1 else lo + (k + 1) * step
    return x0, x1


@lazy_njit(
    "void(int64[::1], int64[::1], float64[::1], float64[::1], float64[::1], int64[::1], "
    "boolean[::1], int64[::1], int64[::1], float64[::1], float64[::1], float64[::1], "
    "float64[::1], float64[::1])"
)
def _cut_rows(
    line, cut, x0, x1, r, count, along_a, a, b, radius, ca_lo, ca_hi, cb_lo, cb_hi
):  # pragma: no cover - compiled
    """`cut_intervals`' rows, written into line ... r: per slice of a piece cut in more than
    one, in slice order, the segment of its short side (the line), that of its long side (the
    one cut), the slice's ends on it and the piece's combined radius."""
    x = 0
    for p in range(len(count)):
        n = count[p]
        if n == 1:
            continue
        lo, hi = (ca_lo[p], ca_hi[p]) if along_a[p] else (cb_lo[p], cb_hi[p])
        for k in range(n):
            x0[x], x1[x] = _slice_ends(lo, hi, n, k)
            line[x], cut[x] = (b[p], a[p]) if along_a[p] else (a[p], b[p])
            r[x] = radius[p]
            x += 1


@lazy_njit(
    "int64(int64[:, ::1], float64[:, ::1], float64[:, ::1], boolean[:, ::1], boolean[:, ::1], "
    "int64[::1], int64[:, ::1], int64[::1], boolean[::1], int64[::1], int64[::1], "
    "float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], "
    "float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], boolean[::1], "
    "boolean[::1], int64[::1], int64[::1], float64[::1], float64[::1], float64)"
)
def _sliced_sides(
    robot,
    lo,
    hi,
    start,
    goal,
    conflict,
    segment,
    count,
    along_a,
    a,
    b,
    ca_lo,
    ca_hi,
    cb_lo,
    cb_hi,
    ra_lo,
    ra_hi,
    rb_lo,
    rb_hi,
    short_lo,
    short_hi,
    length,
    first,
    last,
    owner,
    index,
    offset,
    path_length,
    eps,
):  # pragma: no cover - compiled
    """The boxes of every slice (slice k of n of piece p; the short side recomputed, row by
    row of `_cut_rows`, where n > 1, the piece's own projection otherwise), side by side,
    written into robot ... segment; returns how many were written (a slice thinner than
    rounding noise can leave an empty short side: no box). A side's segment coordinates are
    its slice's ends (long side; the piece's raw projection at its outer ends) or its clipped
    short range (short side); it holds its robot's start (goal) where its segment is the
    path's first (last) and the raw projection passes its end; it is widened by `eps` where
    the obstacle continues into a neighbouring box (an internal slice boundary, or a polyline
    vertex it is clipped at), then put in path coordinates and clipped to the path. The
    numpy form's operations in its order: bit-identical."""
    m = 0
    row = 0
    seg = np.empty(2, dtype=np.int64)
    s_lo, s_hi = np.empty(2), np.empty(2)
    r_lo, r_hi = np.empty(2), np.empty(2)
    inner_lo, inner_hi = np.empty(2, dtype=np.bool_), np.empty(2, dtype=np.bool_)
    for p in range(len(count)):
        n = count[p]
        d = 0 if along_a[p] else 1  # the long side's column
        seg[0], seg[1] = a[p], b[p]
        if along_a[p]:
            lo_p, hi_p, raw_lo, raw_hi = ca_lo[p], ca_hi[p], ra_lo[p], ra_hi[p]
            piece_lo, piece_hi = rb_lo[p], rb_hi[p]
        else:
            lo_p, hi_p, raw_lo, raw_hi = cb_lo[p], cb_hi[p], rb_lo[p], rb_hi[p]
            piece_lo, piece_hi = ra_lo[p], ra_hi[p]
        for k in range(n):
            x0, x1 = _slice_ends(lo_p, hi_p, n, k)
            short_raw_lo, short_raw_hi = piece_lo, piece_hi
            if n > 1:
                short_raw_lo, short_raw_hi = short_lo[row], short_hi[row]
                row += 1
            sl = max(short_raw_lo, 0.0)
            sh = min(short_raw_hi, length[seg[1 - d]])
            if not sl < sh:
                continue
            s_lo[d], s_lo[1 - d] = x0, sl
            s_hi[d], s_hi[1 - d] = x1, sh
            r_lo[d], r_lo[1 - d] = (raw_lo if k == 0 else x0), short_raw_lo
            r_hi[d], r_hi[1 - d] = (raw_hi if k == n - 1 else x1), short_raw_hi
            inner_lo[d], inner_lo[1 - d] = k > 0, False
            inner_hi[d], inner_hi[1 - d] = k < n - 1, False
            for side in range(2):
                g = seg[side]
                seg_len = length[g]
                start[m, side] = first[g] and r_lo[side] < 0.0
                goal[m, side] = last[g] and r_hi[side] > seg_len
                widen_lo = inner_lo[side] or (r_lo[side] <= 0.0 and not first[g])
                widen_hi = inner_hi[side] or (r_hi[side] >= seg_len and not last[g])
                r = owner[g]
                robot[m, side] = r
                segment[m, side] = index[g]
                full = path_length[r]
                x = offset[g] + s_lo[side] - (eps if widen_lo else 0.0)
                y = offset[g] + s_hi[side] + (eps if widen_hi else 0.0)
                x = x if x >= 0.0 else 0.0  # np.maximum(x, 0.0), signed zeros and all
                y = y if y <= full else full  # np.minimum(y, full)
                lo[m, side] = 0.0 if start[m, side] else x
                hi[m, side] = full if goal[m, side] else y
            conflict[m] = p
            m += 1
    return m


def _assemble(instance, boxes: _PathBoxes, slice_factor, eps, checkpoints=True) -> ConflictModel:
    """Checkpoints (unless not `checkpoints`) and dense conflict ids."""
    n = instance.n
    robot, lo, hi = boxes.robot, boxes.lo, boxes.hi
    stops = [r.stops for r in instance.robots]  # a leg-by-leg robot's vertices (timing.py)
    if checkpoints:
        points, k_lo, k_hi = _checkpoints(n, robot, lo, hi, boxes.path_length, stops)
    else:
        points, k_lo, k_hi = (), np.zeros((0, 2), np.int64), np.zeros((0, 2), np.int64)
    # dense ids of the pieces left (boxes.conflict is non-decreasing: np.unique's inverse)
    new_piece = np.ones(len(boxes.conflict), dtype=bool)
    new_piece[1:] = boxes.conflict[1:] != boxes.conflict[:-1]
    conflict = np.cumsum(new_piece) - 1
    return ConflictModel(
        n_robots=n,
        robot=robot,
        lo=lo,
        hi=hi,
        start=boxes.start,
        goal=boxes.goal,
        conflict=conflict.reshape(-1),
        checkpoints=points,
        k_lo=k_lo,
        k_hi=k_hi,
        slice_factor=float("inf") if slice_factor is None else float(slice_factor),
        eps=eps,
        segment=boxes.segment,
    )


def _checkpoints(n, robot, lo, hi, path_len, stops):
    """Per robot: the sorted distinct box ends plus 0, D and its `stops`; box ends as checkpoint
    indices."""
    nb = len(robot)
    all_robot = np.concatenate([robot[:, 0], robot[:, 1], robot[:, 0], robot[:, 1]])
    owners = np.repeat(np.arange(n), [len(s) for s in stops])
    all_robot = np.concatenate([all_robot, np.arange(n), np.arange(n), owners]).astype(np.int64)
    values = np.concatenate([lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1], np.zeros(n), path_len, *stops])
    uniq_value, start_of, local = distinct_per_robot(n, all_robot, values.astype(np.float64))
    checkpoints = tuple(uniq_value[start_of[r] : start_of[r + 1]] for r in range(n))
    k_lo = np.stack([local[:nb], local[nb : 2 * nb]], 1)
    k_hi = np.stack([local[2 * nb : 3 * nb], local[3 * nb : 4 * nb]], 1)
    return checkpoints, k_lo, k_hi


def distinct_per_robot(
    n: int, owner: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct values of each robot in ascending order (flat, robot r's from
    start_of[r]), and each value's index among its robot's. Equal values keep the first in
    input order (a stable sort, as np.lexsort((values, owner)) was: -0.0 and 0.0 tie), so
    the result is the lexsort one; a counting sort by robot and a sort per robot are faster.
    """
    count, grouped = group_by_key(owner, n, np.arange(len(values), dtype=np.int64))
    return _distinct_of_groups(values, count, grouped)


@lazy_njit("Tuple((float64[::1], int64[::1], int64[::1]))(float64[::1], int64[::1], int64[::1])")
def _distinct_of_groups(values, count, grouped):  # pragma: no cover - compiled
    """`distinct_per_robot` once the values are grouped by robot (robot r's are
    grouped[count[r] : count[r + 1]], in input order)."""
    n = len(count) - 1
    total = len(values)
    uniq = np.empty(total)
    start_of = np.zeros(n + 1, dtype=np.int64)
    local = np.empty(total, dtype=np.int64)
    m = 0
    for r in range(n):
        start_of[r] = m
        members = grouped[count[r] : count[r + 1]]
        order = np.argsort(values[members], kind="mergesort")
        k = -1
        for i in range(len(order)):
            e = members[order[i]]
            if k < 0 or values[e] != uniq[m - 1]:
                uniq[m] = values[e]
                m += 1
                k += 1
            local[e] = k
    start_of[n] = m
    return uniq[:m].copy(), start_of, local


def _robot_box_index(n, robot):
    """CSR index robot -> entries (box << 1 | side), ascending box order."""
    owners = np.ascontiguousarray(robot.reshape(-1), dtype=np.int64)  # entry e = 2*box + side
    return group_by_key(owners, n, np.arange(len(owners), dtype=np.int64))
