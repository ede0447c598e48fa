"""Space-time routing on a grid: the earliest arrival of one robot among others' timed paths.

The model (an approximation of the hub's timing model, used to *choose* paths; the schedule
itself is computed exactly afterwards). A robot moves between cell centres at its vmax (a move
takes `cell / vmax`, a diagonal one sqrt 2 times that) and may wait at centres. While its
centre is within half a move of a cell's centre it is *present* in that cell: from `arrive - h`
to `depart + h`, h = half the time of an orthogonal move. A planned robot *reserves* every cell
of its timed path for its presence widened by `pad` seconds on both sides (the timing model
pads every box exit by tau = vmax / amax, 1 s by default; following and crossing robots then
keep about 2 s apart, which pad = 1 s on each of two presences reproduces); it reserves its
goal from its arrival for ever and its start from t = -inf. Two robots never hold one cell at
once. Moves that pass close without sharing a cell are ruled out through the 2 x 2 blocks of
cells: a diagonal move passes the centre of its block, 0.5 cell from each of the block's four
edges, so it conflicts with the other diagonal and with a move along any edge of that block
(not with a robot standing at a corner, sqrt 0.5 cell away). So a diagonal move holds its
block's *diagonal* resource and needs the block's *edge* resource clear; an orthogonal move
holds the edge resource of the two blocks on its sides and needs their diagonal resource clear
(two moves along parallel edges, a cell apart, never conflict). When the robots are wide enough
to touch a robot in the two cells a diagonal passes between (r_i + r_j > cell / sqrt 2), the
diagonal holds those two cells too.

`SpaceTimeGrid.search` is safe-interval path planning (SIPP; Phillips and Likhachev, ICRA
2011): a state is (cell, free interval of that cell) with the earliest arrival in it; arriving
earlier in the same free interval never hurts, since the robot can wait there, so one label per
state is exact for this model. Searches end at the goal in its last free interval (the robot
parks for ever). The kernel is compiled with numba; scratch arrays are reused across searches.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from .grid import DX, DY

INF = math.inf
DEFAULT_PAD = 1.0  # seconds added on both sides of every reservation (tau of the default robot)


@dataclass(frozen=True)
class TimedPath:
    """Cells (flat indices) of a route and, per cell, the arrival and departure times (s);
    the last departure is inf (parked)."""

    cells: np.ndarray
    arrive: np.ndarray
    depart: np.ndarray

    @property
    def arrival(self) -> float:
        return float(self.arrive[-1])


# ----------------------------------------------------------------------------- kernels


@njit(cache=True)
def _insert(lo_arr, hi_arr, count, c, lo, hi):
    """Insert [lo, hi] into row c (sorted, disjoint intervals), merging overlaps; False when the
    row is full (the caller grows the table and retries)."""
    n = count[c]
    i = 0
    while i < n and hi_arr[c, i] < lo:
        i += 1
    j = i
    while j < n and lo_arr[c, j] <= hi:
        lo = min(lo, lo_arr[c, j])
        hi = max(hi, hi_arr[c, j])
        j += 1
    removed = j - i
    new_n = n - removed + 1
    if new_n > lo_arr.shape[1]:
        return False
    if removed == 0:
        for k in range(n, i, -1):
            lo_arr[c, k] = lo_arr[c, k - 1]
            hi_arr[c, k] = hi_arr[c, k - 1]
    elif removed > 1:
        shift = removed - 1
        for k in range(i + 1, new_n):
            lo_arr[c, k] = lo_arr[c, k + shift]
            hi_arr[c, k] = hi_arr[c, k + shift]
    lo_arr[c, i] = lo
    hi_arr[c, i] = hi
    count[c] = new_n
    return True


@njit(cache=True)
def _reserve_path(
    cells,
    arrive,
    depart,
    h,
    pad,
    width,
    height,
    sides,
    c_lo,
    c_hi,
    c_n,
    d_lo,
    d_hi,
    d_n,
    e_lo,
    e_hi,
    e_n,
):
    """`SpaceTimeGrid.reserve` on the three tables (cells, block diagonals, block edges): -1
    when done, else the index of the table that filled up (the caller grows it and retries)."""
    for k in range(len(cells)):
        lo = -INF if k == 0 else arrive[k] - h - pad
        if not _insert(c_lo, c_hi, c_n, cells[k], lo, depart[k] + h + pad):
            return 0
    for k in range(len(cells) - 1):
        u, v = cells[k], cells[k + 1]
        ux, uy, vx, vy = u % width, u // width, v % width, v // width
        t0, t1 = depart[k] - pad, arrive[k + 1] + pad
        if ux != vx and uy != vy:
            if not _insert(d_lo, d_hi, d_n, min(uy, vy) * width + min(ux, vx), t0, t1):
                return 1
            if sides:
                if not _insert(c_lo, c_hi, c_n, uy * width + vx, t0, t1):
                    return 0
                if not _insert(c_lo, c_hi, c_n, vy * width + ux, t0, t1):
                    return 0
        elif uy == vy:
            x = min(ux, vx)
            for y in (uy - 1, uy):
                if 0 <= y < height - 1 and not _insert(e_lo, e_hi, e_n, y * width + x, t0, t1):
                    return 2
        else:
            y = min(uy, vy)
            for x in (ux - 1, ux):
                if 0 <= x < width - 1 and not _insert(e_lo, e_hi, e_n, y * width + x, t0, t1):
                    return 2
    return -1


@njit(cache=True)
def _free_interval(lo_arr, hi_arr, count, c, k):
    """The k-th free interval (start, end) of row c: the gaps between its reservations."""
    start = -INF if k == 0 else hi_arr[c, k - 1]
    end = INF if k == count[c] else lo_arr[c, k]
    return start, end


@njit(cache=True)
def _first_free(lo_arr, hi_arr, count, c, t, duration):
    """Earliest t' >= t with [t', t' + duration] clear of row c's reservations."""
    for k in range(count[c]):
        if hi_arr[c, k] <= t:
            continue
        if lo_arr[c, k] >= t + duration:
            return t
        t = hi_arr[c, k]
    return t


@njit(cache=True)
def _sipp(
    free,
    width,
    height,
    start,
    goal,
    forbidden,
    forbid_mark,
    m_orth,
    m_diag,
    h,
    sides,
    c_lo,
    c_hi,
    c_n,
    d_lo,
    d_hi,
    d_n,
    e_lo,
    e_hi,
    e_n,
    hold,
    best,
    mark,
    closed,
    parent,
    leave,
    gen,
    horizon,
):
    """Earliest-arrival route start -> goal, parked at the goal for ever (see the module
    docstring). Returns (cells, arrive, depart), empty arrays if there is none before
    `horizon`. A cell v with forbidden[v] == forbid_mark is never entered (except the goal);
    hold[v] > 0 keeps v closed until then (another robot's start: it is leaving)."""
    stride = c_lo.shape[1] + 1  # state id = cell * stride + free-interval index
    k0 = 0
    while k0 < c_n[start] and c_hi[start, k0] <= 0.0:
        k0 += 1
    s0, e0 = _free_interval(c_lo, c_hi, c_n, start, k0)
    if s0 > 0.0 or e0 < h:  # someone holds the start at t = 0: no way out
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    sid = start * stride + k0
    mark[sid] = gen
    best[sid] = 0.0
    parent[sid] = -1
    leave[sid] = 0.0
    gx = goal % width
    gy = goal // width
    heap = [(0.0, -0.0, sid)]  # ties of f: the deeper state first
    found = -1
    while len(heap) > 0:
        _, minus_g, sid = heapq.heappop(heap)
        g = -minus_g
        if closed[sid] == gen or g > best[sid]:
            continue
        closed[sid] = gen
        u = sid // stride
        su, eu = _free_interval(c_lo, c_hi, c_n, u, sid % stride)
        if u == goal and eu == INF:
            found = sid
            break
        if g > horizon:
            continue
        ux = u % width
        uy = u // width
        for d in range(8):
            vx = ux + DX[d]
            vy = uy + DY[d]
            if vx < 0 or vy < 0 or vx >= width or vy >= height:
                continue
            v = vy * width + vx
            if not free[v] or (forbidden[v] == forbid_mark and v != goal):
                continue
            diagonal = d >= 4
            a1 = uy * width + vx  # the two cells a diagonal passes between
            a2 = vy * width + ux
            if diagonal and (not free[a1] or not free[a2]):
                continue  # no corner cutting
            m = m_diag if diagonal else m_orth
            if diagonal:  # the block crossed; its edge moves must be clear
                blk1 = min(uy, vy) * width + min(ux, vx)
                blk2 = -1
            elif uy == vy:  # a horizontal edge: the blocks above and below it
                blk1 = (uy - 1) * width + min(ux, vx) if uy > 0 else -1
                blk2 = uy * width + min(ux, vx) if uy < height - 1 else -1
            else:  # a vertical edge: the blocks left and right of it
                blk1 = min(uy, vy) * width + ux - 1 if ux > 0 else -1
                blk2 = min(uy, vy) * width + ux if ux < width - 1 else -1
            for kv in range(c_n[v] + 1):
                sv, ev = _free_interval(c_lo, c_hi, c_n, v, kv)
                if sv == INF:
                    break  # after a reservation for ever (a parked robot): nothing is free
                if v != start and hold[v] > sv:
                    if ev <= hold[v]:
                        continue
                    sv = hold[v]
                t_dep = max(g, sv + h - m)
                if t_dep + h > eu:
                    break  # later free intervals of v only need a later departure
                while True:  # the blocks (and the side cells of wide robots) must be clear
                    t2 = t_dep
                    if diagonal:
                        t2 = _first_free(d_lo, d_hi, d_n, blk1, t2, m)
                        t2 = _first_free(e_lo, e_hi, e_n, blk1, t2, m)
                        if sides:
                            t2 = _first_free(c_lo, c_hi, c_n, a1, t2, m)
                            t2 = _first_free(c_lo, c_hi, c_n, a2, t2, m)
                    else:
                        if blk1 >= 0:
                            t2 = _first_free(d_lo, d_hi, d_n, blk1, t2, m)
                        if blk2 >= 0:
                            t2 = _first_free(d_lo, d_hi, d_n, blk2, t2, m)
                    if t2 == t_dep or t2 + h > eu:
                        t_dep = t2
                        break
                    t_dep = t2
                if t_dep + h > eu:
                    break
                t_arr = t_dep + m
                if t_arr - h < sv or t_arr + h > ev:
                    continue
                vid = v * stride + kv
                if mark[vid] != gen or t_arr < best[vid]:
                    mark[vid] = gen
                    best[vid] = t_arr
                    parent[vid] = sid
                    leave[vid] = t_dep
                    dx = abs(gx - vx)
                    dy = abs(gy - vy)
                    lo = min(dx, dy)
                    heapq.heappush(
                        heap, (t_arr + m_diag * lo + m_orth * (dx + dy - 2 * lo), -t_arr, vid)
                    )
    if found < 0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    count = 1
    s = found
    while parent[s] >= 0:
        s = parent[s]
        count += 1
    cells = np.empty(count, np.int64)
    arrive = np.empty(count)
    depart = np.empty(count)
    s = found
    k = count - 1
    next_leave = INF
    while s >= 0:
        cells[k] = s // stride
        arrive[k] = best[s]
        depart[k] = next_leave
        next_leave = leave[s]
        s = parent[s]
        k -= 1
    arrive[0] = 0.0
    return cells, arrive, depart


# ----------------------------------------------------------------------------- tables


class _Intervals:
    """Per row (a cell, or a 2 x 2 block by its top-left cell) sorted disjoint reserved
    intervals, in fixed-width arrays that double when a row fills up."""

    def __init__(self, rows: int, width: int = 16) -> None:
        self.lo = np.zeros((rows, width))
        self.hi = np.zeros((rows, width))
        self.count = np.zeros(rows, dtype=np.int64)

    @property
    def width(self) -> int:
        return int(self.lo.shape[1])

    def grow(self) -> None:
        """Double the width of every row."""
        grown = 2 * self.width
        for name in ("lo", "hi"):
            old = getattr(self, name)
            new = np.zeros((len(old), grown))
            new[:, : old.shape[1]] = old
            setattr(self, name, new)

    def clear(self) -> None:
        self.count[:] = 0

    def intervals(self, row: int) -> list[tuple[float, float]]:
        return [(float(self.lo[row, k]), float(self.hi[row, k])) for k in range(self.count[row])]


class SpaceTimeGrid:
    """Reservations of timed paths on one grid, and searches against them (module docstring).

    `free` is the (height, width) bool map, `cell` the cell size (m), `pad` the reservation
    padding (s), `radius` the largest robot radius (m; decides whether diagonal moves touch the
    cells they pass between). One instance per thread: searches share scratch arrays."""

    def __init__(
        self, free: np.ndarray, cell: float = 1.0, pad: float = DEFAULT_PAD, radius: float = 0.3
    ) -> None:
        self.free2d = np.ascontiguousarray(free, dtype=np.bool_)
        self.height, self.width = self.free2d.shape
        self.free = self.free2d.ravel()
        self.cell = float(cell)
        self.pad = float(pad)
        self.sides = 2.0 * radius > self.cell * math.sqrt(0.5)
        size = self.free.size
        self.cells = _Intervals(size)
        self.diagonals = _Intervals(size)  # per block (by its top-left cell): diagonal moves
        self.edges = _Intervals(size)  # per block: moves along its edges
        self.hold = np.zeros(size)  # cells held from t = 0 (starts of robots not yet planned)
        self._forbidden = np.zeros(size, dtype=np.int64)
        self._forbid_mark = 0
        self._gen = 0
        self._stride = 0
        self._scratch: tuple[np.ndarray, ...] = ()

    def move_times(self, vmax: float) -> tuple[float, float, float]:
        """(orthogonal move, diagonal move, h) in seconds at speed `vmax`."""
        m = self.cell / vmax
        return m, math.sqrt(2.0) * m, 0.5 * m

    def reserve(self, path: TimedPath, vmax: float, pad: float | None = None) -> None:
        """Reserve the cells (and the blocks beside its moves) of a robot's timed path, padded
        by `pad` seconds (default: the grid's)."""
        h = self.move_times(vmax)[2]
        pad = self.pad if pad is None else float(pad)
        tables = (self.cells, self.diagonals, self.edges)
        while True:
            # Inserting merges overlaps, so a retry after a table grew re-adds nothing twice.
            full = _reserve_path(
                path.cells,
                path.arrive,
                path.depart,
                h,
                pad,
                self.width,
                self.height,
                self.sides,
                *(a for t in tables for a in (t.lo, t.hi, t.count)),
            )
            if full < 0:
                return
            tables[full].grow()

    def clear(self) -> None:
        self.cells.clear()
        self.diagonals.clear()
        self.edges.clear()
        self.hold[:] = 0.0

    def search(
        self,
        start: int,
        goal: int,
        vmax: float = 1.0,
        forbidden: np.ndarray | None = None,
        horizon: float = INF,
    ) -> TimedPath | None:
        """The earliest-arrival timed path from `start` to `goal` (flat cell indices) against
        the reservations, never entering a `forbidden` cell other than the goal; None if there
        is none (arriving before `horizon`)."""
        m_orth, m_diag, h = self.move_times(vmax)
        self._forbid_mark += 1
        if forbidden is not None and len(forbidden):
            self._forbidden[np.asarray(forbidden, dtype=np.int64)] = self._forbid_mark
        stride = self.cells.width + 1
        if stride != self._stride:  # the cell table grew: scratch per (cell, interval) state
            states = self.free.size * stride
            self._scratch = (
                np.zeros(states),
                np.zeros(states, dtype=np.int64),
                np.zeros(states, dtype=np.int64),
                np.zeros(states, dtype=np.int64),
                np.zeros(states),
            )
            self._stride = stride
            self._gen = 0
        self._gen += 1
        sipp: Any = _sipp  # a numba dispatcher: its call signature is not visible to mypy
        cells, arrive, depart = sipp(
            self.free,
            self.width,
            self.height,
            int(start),
            int(goal),
            self._forbidden,
            self._forbid_mark,
            m_orth,
            m_diag,
            h,
            self.sides,
            self.cells.lo,
            self.cells.hi,
            self.cells.count,
            self.diagonals.lo,
            self.diagonals.hi,
            self.diagonals.count,
            self.edges.lo,
            self.edges.hi,
            self.edges.count,
            self.hold,
            *self._scratch[:3],
            self._scratch[3],
            self._scratch[4],
            self._gen,
            float(horizon),
        )
        if len(cells) == 0:
            return None
        return TimedPath(cells, arrive, depart)


def presence_overlaps(
    a: TimedPath, b: TimedPath, h_a: float, h_b: float, width: int
) -> list[tuple[int, float]]:
    """(cell, time) where the presences of two timed paths overlap (a cell held by both at once,
    unpadded): the conflicts the reservations rule out. For tests and diagnostics."""
    found = []
    held: dict[int, list[tuple[float, float]]] = {}
    for k, c in enumerate(b.cells):
        lo = -INF if k == 0 else b.arrive[k] - h_b
        held.setdefault(int(c), []).append((lo, b.depart[k] + h_b))
    for k, c in enumerate(a.cells):
        lo = -INF if k == 0 else a.arrive[k] - h_a
        hi = a.depart[k] + h_a
        for blo, bhi in held.get(int(c), []):
            if lo < bhi and blo < hi:
                found.append((int(c), max(lo, blo)))
    return found


__all__ = ["DEFAULT_PAD", "SpaceTimeGrid", "TimedPath", "presence_overlaps"]
