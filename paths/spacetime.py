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
parks for ever). A state is expanded once (no re-opening): where the goal is reserved late the
key waits for it (`_sipp`), and a state may then be closed with a label later than its
earliest, so such a route can arrive later than the earliest one, or be missed where only an
early passage gets through; a search that ends with nothing before its budget runs out is run
again with re-opening, which is exact. Re-opening every search made it exact everywhere at
2.5-5x the expansions (den520d at 1,000 robots 12.3 M against 5.0 M; warehouse-20-40-10-2-2
at 3,000: an import of 203-270 s against 72 s), and the routes it chose were not better: the
plans' R_A at 1,000 robots on warehouse-20-40-10-2-2, Paris_1_256 and den520d were the same to
the millisecond, and at 3,000 on the warehouse 668 s against 422 s without it. The kernel is
compiled with numba; scratch arrays are reused across searches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from .grid import DX, DY, DistanceField, grid_move

INF = math.inf
DEFAULT_PAD = 1.0  # seconds added on both sides of every reservation (tau of the default robot)
# A search gives up (no route) after this many expansions per free cell of the map: a robot
# whose route would take more is routed otherwise by its caller. Routes of 400 robots on
# maze-128-128-2 took 3.6 expansions per cell of the route (median); a search that finds no
# route expands every state it can reach (51,000 there, half the routing's time in a tenth
# of its searches).
SEARCH_EXPANSIONS_PER_CELL = 8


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

    def motion(self, width: int, cell: float) -> tuple[np.ndarray, np.ndarray]:
        """The ideal motion of the route in the hub's timing model (DESIGN §6): checkpoints
        (metres along the route, one per cell) and the departure from each but the last."""
        step = np.hypot(
            *np.diff(np.column_stack([self.cells % width, self.cells // width]), axis=0).T
        )
        return np.concatenate([[0.0], np.cumsum(step) * cell]), self.depart[:-1]


def reservation_pad(radii: np.ndarray, vmax: np.ndarray, tau: np.ndarray, cell: float):
    """Seconds each robot's reservations are widened by on both sides (DESIGN §13). Two robots
    closer than r_i + r_j on a grid of moves between cell centres are either within r_i + r_j
    of one cell's centre along their paths or on crossing moves of one 2 x 2 block (when r_i +
    r_j <= cell / sqrt 2). A robot is within that reach of a centre for (reach - cell / 2) / v
    longer than it is present there, and the real robot lags its ideal motion by at most tau;
    so robots that keep their presences out of each other's widened reservations keep apart
    when every pad covers the larger tau plus both robots' extra reach. The other robot is
    taken as the widest and the slowest."""
    reach = np.maximum(radii + np.max(radii) - 0.5 * cell, 0.0)
    return np.max(tau) + reach * (1.0 / vmax + 1.0 / np.min(vmax))


def reservations_keep_apart(radii: np.ndarray, cell: float) -> bool:
    """Whether the reservation model keeps every pair apart (`reservation_pad`): any two
    robots' safety distance r_i + r_j is at most cell / sqrt 2, the distance between moves of
    neighbouring blocks that no reservation separates (parallel diagonals)."""
    return bool(2.0 * np.max(radii) <= cell * math.sqrt(0.5) + 1e-12)


# ----------------------------------------------------------------------------- kernels


class Table(NamedTuple):
    """A reservation table as the kernels see it: per row (a cell, or a 2 x 2 block by its
    top-left cell) sorted disjoint reserved intervals [lo, hi] = bounds[:, slot], stored in a
    pool where row c holds rows[COUNT, c] intervals from slot rows[START, c], with room for
    rows[CAPACITY, c]; `used[0]` pool slots are taken. A full row moves to the end of the pool
    with twice its room, so that one busy cell does not widen every row (a dense cells x
    widest-row array took 2-3 GB and half the import's time on brc202d at 400 robots). The
    search kernels unpack it once and hand the helpers its two arrays: numba increfs and
    decrefs every array of a tuple passed to an inlined helper, 12 atomic operations per call
    with six 1-D arrays, which it does not prune in the loops (that made `_follow` 3x and
    `_sipp` 1.3x slower)."""

    bounds: np.ndarray
    rows: np.ndarray
    used: np.ndarray


START, CAPACITY, COUNT = 0, 1, 2  # the rows of Table.rows
BEST, LEAVE = 0, 1  # the columns of a search's state times (`_sipp`)
MARK, CLOSED, PARENT, CELL = 0, 1, 2, 3  # the columns of its state marks


@njit(cache=True)
def _move_row(t, c, n):
    """Move full row c (n intervals) to the end of the pool with twice its room; False when the
    pool has no room for it."""
    bounds, rows = t.bounds, t.rows
    room = max(2 * rows[CAPACITY, c], 1)
    moved = t.used[0]
    if moved + room > bounds.shape[1]:
        return False
    base = rows[START, c]
    for k in range(n):
        bounds[0, moved + k] = bounds[0, base + k]
        bounds[1, moved + k] = bounds[1, base + k]
    rows[START, c] = moved
    rows[CAPACITY, c] = room
    t.used[0] = moved + room
    return True


@njit(cache=True)
def _insert(t, c, lo, hi):
    """Insert [lo, hi] into row c, merging overlaps; False when the row is full and the pool
    has no room to move it (the caller grows the pool and retries)."""
    bounds, rows = t.bounds, t.rows
    n = rows[COUNT, c]
    base = rows[START, c]
    i, b = 0, n
    while i < b:  # the first interval that ends at or after lo (rows are sorted, disjoint)
        mid = (i + b) // 2
        if bounds[1, base + mid] < lo:
            i = mid + 1
        else:
            b = mid
    j = i
    while j < n and bounds[0, base + j] <= hi:
        lo = min(lo, bounds[0, base + j])
        hi = max(hi, bounds[1, base + j])
        j += 1
    removed = j - i
    new_n = n - removed + 1
    if new_n > rows[CAPACITY, c]:  # only when nothing merged: move the row to twice the room
        if not _move_row(t, c, n):
            return False
        base = rows[START, c]
    if removed == 0:
        for k in range(n, i, -1):
            bounds[0, base + k] = bounds[0, base + k - 1]
            bounds[1, base + k] = bounds[1, base + k - 1]
    elif removed > 1:
        shift = removed - 1
        for k in range(i + 1, new_n):
            bounds[0, base + k] = bounds[0, base + k + shift]
            bounds[1, base + k] = bounds[1, base + k + shift]
    bounds[0, base + i] = lo
    bounds[1, base + i] = hi
    rows[COUNT, c] = new_n
    return True


@njit(cache=True)
def _path_entries(cells, arrive, depart, h, pad, width, height, sides, size):
    """The reservations of a timed path (`SpaceTimeGrid.reserve`) as entries (key, lo, hi),
    key = table * size + row for the tables 0 (cells), 1 (block diagonals), 2 (block edges)."""
    n = len(cells)
    keys = np.empty(n + 3 * max(n - 1, 0), np.int64)
    lo = np.empty(len(keys))
    hi = np.empty(len(keys))
    for k in range(n):
        keys[k] = cells[k]
        lo[k] = -INF if k == 0 else arrive[k] - h - pad
        hi[k] = depart[k] + h + pad
    e = n
    for k in range(n - 1):
        u, v = cells[k], cells[k + 1]
        ux, uy, vx, vy = u % width, u // width, v % width, v // width
        first = e
        if ux != vx and uy != vy:
            keys[e] = size + min(uy, vy) * width + min(ux, vx)
            e += 1
            if sides:
                keys[e] = uy * width + vx
                keys[e + 1] = vy * width + ux
                e += 2
        elif uy == vy:
            x = min(ux, vx)
            for y in (uy - 1, uy):
                if 0 <= y < height - 1:
                    keys[e] = 2 * size + y * width + x
                    e += 1
        else:
            y = min(uy, vy)
            for x in (ux - 1, ux):
                if 0 <= x < width - 1:
                    keys[e] = 2 * size + y * width + x
                    e += 1
        lo[first:e] = depart[k] - pad
        hi[first:e] = arrive[k + 1] + pad
    return keys[:e], lo[:e], hi[:e]


@njit(cache=True)
def _insert_entries(keys, lo, hi, size, ct, dt, et):
    """Insert entries (`_path_entries`) into the cell, diagonal and edge tables. -1 when done,
    else the index of the table whose pool filled up (the caller grows it and calls again:
    inserting merges, so nothing is added twice)."""
    for e in range(len(keys)):
        t, row = keys[e] // size, keys[e] % size
        if not _insert(ct if t == 0 else (dt if t == 1 else et), row, lo[e], hi[e]):
            return t
    return -1


@njit(cache=True, inline="always")
def _first_at_or_after(bounds, base, n, a, after):
    """Index of the first of a row's n intervals (from slot `base`) whose lo is at or after a
    (`after`: strictly after)."""
    i, j = 0, n
    while i < j:
        mid = (i + j) // 2
        if bounds[0, base + mid] < a or (after and bounds[0, base + mid] == a):
            i = mid + 1
        else:
            j = mid
    return i


@njit(cache=True)
def _owned_update(keys, lo, hi, adding, start, raw):
    """Insert (`adding`) or remove entries, from index `start` on, in `raw`: a table whose rows
    hold every owner's intervals unmerged, sorted by lo. -1 when done, else the index of the
    entry that found the pool full (the caller grows it and goes on from there)."""
    bounds, rows = raw.bounds, raw.rows
    for e in range(start, len(keys)):
        c, a, b = keys[e], lo[e], hi[e]
        n, base = rows[COUNT, c], rows[START, c]
        i = _first_at_or_after(bounds, base, n, a, adding)
        if adding:
            if n == rows[CAPACITY, c]:
                if not _move_row(raw, c, n):
                    return e
                base = rows[START, c]
            for k in range(n, i, -1):
                bounds[0, base + k] = bounds[0, base + k - 1]
                bounds[1, base + k] = bounds[1, base + k - 1]
            bounds[0, base + i] = a
            bounds[1, base + i] = b
            rows[COUNT, c] = n + 1
            continue
        while i < n and bounds[0, base + i] == a and bounds[1, base + i] != b:
            i += 1
        if i < n and bounds[0, base + i] == a:  # it is there: shift the rest over it
            for k in range(i, n - 1):
                bounds[0, base + k] = bounds[0, base + k + 1]
                bounds[1, base + k] = bounds[1, base + k + 1]
            rows[COUNT, c] = n - 1
    return -1


@njit(cache=True)
def _union_pieces(raw, key, a, b, lo, hi, out):
    """The union of `raw`'s intervals of row `key` that start in [lo, hi] (one merged interval
    of the row and its owners' intervals), without one interval equal to [a, b]: how many
    pieces (overlapping or touching intervals are one), written to `out` if it has room."""
    bounds, base, n = raw.bounds, raw.rows[START, key], raw.rows[COUNT, key]
    k = _first_at_or_after(bounds, base, n, lo, False)
    pieces = 0
    skipped = False
    top = -INF
    while k < n and bounds[0, base + k] <= hi:
        x, y = bounds[0, base + k], bounds[1, base + k]
        k += 1
        if not skipped and x == a and y == b:
            skipped = True
        elif pieces > 0 and x <= top:
            top = max(top, y)
            if pieces <= out.shape[1]:
                out[1, pieces - 1] = top
        else:
            pieces += 1
            top = y
            if pieces <= out.shape[1]:
                out[0, pieces - 1] = x
                out[1, pieces - 1] = y
    return pieces


@njit(cache=True)
def _owned_remove(keys, lo, hi, start, size, raw, ct, dt, et, out):
    """Remove entries, from index `start` on, from `raw` (`_owned_update`) and from the cell,
    diagonal and edge tables (key // size), keeping each of their rows the union of raw's:
    the merged interval that held an entry is made again from the owners' intervals in it.
    -1 when done, else 4 x the index of the entry whose table has no room for the row plus
    that table's index, or 3 when `out` is too small (nothing of that entry is changed yet:
    the caller grows it and goes on from there)."""
    for e in range(start, len(keys)):
        key, a, b = keys[e], lo[e], hi[e]
        t, row = key // size, key % size
        table = ct if t == 0 else (dt if t == 1 else et)
        bounds, rows = table.bounds, table.rows
        n, base = rows[COUNT, row], rows[START, row]
        i, j = 0, n
        while i < j:  # the merged interval that holds [a, b]: the first ending at or after a
            mid = (i + j) // 2
            if bounds[1, base + mid] < a:
                i = mid + 1
            else:
                j = mid
        k = min(i, max(n - 1, 0))  # (i < n: it is held)
        first, last = bounds[0, base + k], bounds[1, base + k]
        pieces = _union_pieces(raw, key, a, b, first, last, out)
        if pieces > out.shape[1]:
            return 4 * e + 3
        if i < n and (pieces != 1 or out[0, 0] != first or out[1, 0] != last):
            new_n = n - 1 + pieces
            while rows[CAPACITY, row] < new_n:
                if not _move_row(table, row, n):
                    return 4 * e + t
                base = rows[START, row]
            if pieces > 1:
                for k in range(n - 1, i, -1):
                    bounds[0, base + k + pieces - 1] = bounds[0, base + k]
                    bounds[1, base + k + pieces - 1] = bounds[1, base + k]
            elif pieces == 0:
                for k in range(i, n - 1):
                    bounds[0, base + k] = bounds[0, base + k + 1]
                    bounds[1, base + k] = bounds[1, base + k + 1]
            for k in range(pieces):
                bounds[0, base + i + k] = out[0, k]
                bounds[1, base + i + k] = out[1, k]
            rows[COUNT, row] = new_n
        if _owned_update(keys[e : e + 1], lo[e : e + 1], hi[e : e + 1], False, 0, raw) >= 0:
            return 4 * e + 3  # never: removing needs no room
    return -1


@njit(cache=True, inline="always")
def _free_interval(bounds, rows, c, k):
    """The k-th free interval (start, end) of row c of a table (`Table`'s bounds and rows):
    the gaps between its reservations."""
    # both reads outside the conditionals (in the row's room, or at its first slot): an array
    # read in only one branch of an inlined helper costs an incref and a decref per call
    base = rows[START, c]
    n = rows[COUNT, c]
    before = bounds[1, base + max(k - 1, 0)]
    after = bounds[0, base + min(k, max(n - 1, 0))]
    begin = -INF if k == 0 else before
    end = INF if k == n else after
    return begin, end


@njit(cache=True, inline="always")
def _first_free(bounds, rows, c, time, duration):
    """Earliest t' >= time with [t', t' + duration] clear of row c's reservations."""
    base = rows[START, c]
    a, b = 0, rows[COUNT, c]
    while a < b:  # the first reservation that ends after `time` (rows are sorted, disjoint)
        mid = (a + b) // 2
        if bounds[1, base + mid] <= time:
            a = mid + 1
        else:
            b = mid
    for k in range(a, rows[COUNT, c]):
        if bounds[0, base + k] >= time + duration:
            return time
        time = bounds[1, base + k]
    return time


@njit(cache=True, inline="always")
def _first_interval_after(bounds, rows, c, time):
    """Index of the first free interval of row c that ends after `time` (binary search)."""
    base = rows[START, c]
    a, b = 0, rows[COUNT, c]
    while a < b:  # the free interval k ends at the start of reservation k (inf for k == count)
        mid = (a + b) // 2
        if bounds[0, base + mid] <= time:
            a = mid + 1
        else:
            b = mid
    return a


@njit(cache=True, inline="always")
def _move_shape(u, v, width, height):
    """`_move_shape_xy` of the move between flat cells u -> v."""
    return _move_shape_xy(u % width, u // width, v % width, v // width, width, height)


@njit(cache=True, inline="always")
def _move_shape_xy(ux, uy, vx, vy, width, height):
    """(diagonal, blk1, blk2, a1, a2) of the move (ux, uy) -> (vx, vy): the 2 x 2 block a
    diagonal crosses (blk1; blk2 = -1) or the blocks on the two sides of an orthogonal edge (-1
    off the grid), and the two cells a diagonal passes between. Cells by their coordinates:
    `_sipp` has them (a division per move and cell cost it a tenth of its time)."""
    diagonal = ux != vx and uy != vy
    a1 = uy * width + vx
    a2 = vy * width + ux
    if diagonal:
        return True, min(uy, vy) * width + min(ux, vx), -1, a1, a2
    if uy == vy:  # a horizontal edge: the blocks above and below it
        blk1 = (uy - 1) * width + min(ux, vx) if uy > 0 else -1
        blk2 = uy * width + min(ux, vx) if uy < height - 1 else -1
        return False, blk1, blk2, a1, a2
    blk1 = min(uy, vy) * width + ux - 1 if ux > 0 else -1  # vertical: left and right of it
    blk2 = min(uy, vy) * width + ux if ux < width - 1 else -1
    return False, blk1, blk2, a1, a2


@njit(cache=True, inline="always")
def _clear_departure(t_dep, h, eu, shape, m, sides, cb, cr, db, dr, eb, er):
    """The earliest departure >= t_dep whose move of m seconds (of `shape`, `_move_shape`)
    finds its blocks (and, for wide robots, the cells a diagonal passes between) clear; stops
    once the robot would have to stay in its cell past `eu` (its presence there ends h after
    it departs). The cell, diagonal and edge tables come as their bounds and rows."""
    diagonal, blk1, blk2, a1, a2 = shape
    while True:
        t2 = t_dep
        if diagonal:
            t2 = _first_free(db, dr, blk1, t2, m)
            t2 = _first_free(eb, er, blk1, t2, m)
            if sides:
                t2 = _first_free(cb, cr, a1, t2, m)
                t2 = _first_free(cb, cr, a2, t2, m)
        else:
            if blk1 >= 0:
                t2 = _first_free(db, dr, blk1, t2, m)
            if blk2 >= 0:
                t2 = _first_free(db, dr, blk2, t2, m)
        if t2 == t_dep or t2 + h > eu:
            return t2
        t_dep = t2


@njit(cache=True, inline="always")
def _next_entry(g, eu, v, kv, start, hold, shape, m, h, sides, cb, cr, db, dr, eb, er):
    """The move into cell v from a state at time g whose free interval ends at eu, into the
    first free interval of v from kv on that it can enter: (that interval, departure,
    arrival), interval -1 when there is none. Another robot's start v != `start` is closed
    until hold[v]. The entry step of `_sipp` and `_follow`, one loop with one exit: returns
    inside the loop made numba incref and decref the six table arrays per call."""
    held = hold[v]
    if v == start:
        held = -INF
    n = cr[COUNT, v]
    t_dep = t_arr = 0.0
    entered = -1
    while entered < 0 and kv <= n:
        sv, ev = _free_interval(cb, cr, v, kv)
        if sv == INF:
            kv = n  # after a reservation for ever (a parked robot): nothing is free
        elif ev > held:  # else all of it before another robot leaves its start v
            t_dep = max(g, max(sv, held) + h - m)
            if t_dep + h <= eu:
                t_dep = _clear_departure(t_dep, h, eu, shape, m, sides, cb, cr, db, dr, eb, er)
            t_arr = t_dep + m
            if t_dep + h > eu:
                kv = n  # later free intervals of v only need a later departure
            elif t_arr - h >= max(sv, held) and t_arr + h <= ev:
                entered = kv
        kv += 1
    return entered, t_dep, t_arr


@njit(cache=True, inline="always")
def _state_id(rows, pool, c, k):
    """The SIPP state of (cell c, free interval k): its pool slot, or past the pool the row's
    last free interval when the row is full (k == capacity)."""
    return rows[START, c] + k if k < rows[CAPACITY, c] else pool + c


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
    ct,
    dt,
    et,
    hold,
    scratch,
    gen,
    horizon,
    to_goal,
    expanded,
    budget,
    reopen,
):
    """Earliest-arrival route start -> goal, parked at the goal for ever (see the module
    docstring). Returns (cells, arrive, depart), empty arrays if there is none before
    `horizon` or within `budget` expansions; expanded[0] counts the states expanded. A cell v
    with forbidden[v] == forbid_mark is never entered (except the goal); hold[v] > 0 keeps v
    closed until then (another robot's start: it is leaving). `scratch` holds per state its
    `times` (BEST arrival, LEAVE: departure from the parent) and `marks` (generation MARK of
    its label, CLOSED, PARENT, CELL), side by side (a search reads them at random: six arrays
    cost six cache misses a state), its row in the open list and the open list.

    A* on (cell, free interval) states: `to_goal` is every cell's path length to the goal in
    moves of m_orth seconds, so the key max(t + to_goal * m_orth, park) bounds the arrival from
    below, where `park` is the earliest a robot can stay at the goal for ever (after its last
    reservation). Ties go to the state nearest the goal: a robot that must wait for its goal
    to clear then waits near it instead of the search exploring the whole map meanwhile.
    Without that wait (park at or before the arrival) the key is consistent and a state's
    first label popped is its earliest, so the route is the earliest; with it, ties in the key
    may close a state with a later label, which is kept unless `reopen` (module docstring):
    then a state reached earlier after it was expanded is opened again, and the arrival is
    the earliest."""
    times, marks, at, keys, ids, full = scratch
    full[0] = 0
    cb, cr, _ = ct  # the arrays, not the tuples, in the loops (`Table`)
    db, dr, _ = dt
    eb, er, _ = et
    pool = cb.shape[1]
    k0 = 0
    while k0 < cr[COUNT, start] and cb[1, cr[START, start] + k0] <= 0.0:
        k0 += 1
    s0, e0 = _free_interval(cb, cr, start, k0)
    if s0 > 0.0 or e0 < h:  # someone holds the start at t = 0: no way out
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    sid = _state_id(cr, pool, start, k0)
    marks[sid, MARK] = gen
    times[sid, BEST] = 0.0
    marks[sid, PARENT] = -1
    times[sid, LEAVE] = 0.0
    marks[sid, CELL] = start
    n_goal = cr[COUNT, goal]
    park = cb[1, cr[START, goal] + n_goal - 1] + h if n_goal > 0 else 0.0
    # ties: nearest the goal, then by cell and interval (the same routes whatever the layout)
    # the open list: a binary heap of the open states, row i of `keys` (key, tie) and `ids`
    # ((cell, interval) as one number, state) its i-th entry and at[state] its row (`full`
    # when it runs out of rows); written out here, not numba's heapq (it increfs its list per
    # call, and so do helpers taking arrays: a tenth of the search's time). A state's label
    # only falls, so its row only moves up; it pops where a heap of every label it had would
    # pop its earliest.
    keys[0, 0] = max(to_goal[start] * m_orth, park)
    keys[0, 1] = to_goal[start]
    ids[0, 0] = start << 32 | k0
    ids[0, 1] = sid
    at[sid] = 0
    size = 1
    found = -1
    while size > 0:
        sid = ids[0, 1]  # pop: the last entry goes down from the root
        size -= 1
        key, tie, order = keys[size, 0], keys[size, 1], ids[size, 0]
        i = 0
        while 2 * i + 1 < size:
            c = 2 * i + 1
            if c + 1 < size and (
                keys[c + 1, 0] < keys[c, 0]
                or (
                    keys[c + 1, 0] == keys[c, 0]
                    and (
                        keys[c + 1, 1] < keys[c, 1]
                        or (keys[c + 1, 1] == keys[c, 1] and ids[c + 1, 0] < ids[c, 0])
                    )
                )
            ):
                c += 1
            if not (
                keys[c, 0] < key
                or (
                    keys[c, 0] == key
                    and (keys[c, 1] < tie or (keys[c, 1] == tie and ids[c, 0] < order))
                )
            ):
                break
            keys[i, 0], keys[i, 1] = keys[c, 0], keys[c, 1]
            ids[i, 0], ids[i, 1] = ids[c, 0], ids[c, 1]
            at[ids[i, 1]] = i
            i = c
        keys[i, 0], keys[i, 1], ids[i, 0], ids[i, 1] = key, tie, order, ids[size, 1]
        at[ids[i, 1]] = i
        if marks[sid, CLOSED] == gen:
            continue
        marks[sid, CLOSED] = gen
        expanded[0] += 1
        budget -= 1
        if budget < 0:
            break  # found stays -1: no route within the budget
        g = times[sid, BEST]
        u = marks[sid, CELL]
        ku = sid - cr[START, u] if sid < pool else cr[COUNT, u]
        su, eu = _free_interval(cb, cr, u, ku)
        if u == goal and eu == INF:
            found = sid
            break
        if g > horizon:
            continue
        ux, uy = u % width, u // width
        for d in range(8):
            v = grid_move(free, width, height, ux, uy, d)
            if v < 0 or (forbidden[v] == forbid_mark and v != goal):
                continue
            shape = _move_shape_xy(ux, uy, ux + DX[d], uy + DY[d], width, height)
            m = m_diag if shape[0] else m_orth
            kv = _first_interval_after(cb, cr, v, g + m - h)
            held = -INF if v == start else hold[v]
            n = cr[COUNT, v]
            while True:
                # v's intervals whose state is closed, or labelled no later than this move
                # could reach it, are passed over before the blocks are looked at (most are,
                # where u is free for long: the move could wait for any later interval of v)
                while kv <= n:
                    vid = _state_id(cr, pool, v, kv)
                    if marks[vid, CLOSED] != gen or reopen:
                        if marks[vid, MARK] != gen:
                            break
                        sv = -INF if kv == 0 else cb[1, cr[START, v] + kv - 1]
                        if max(g, max(sv, held) + h - m) + m < times[vid, BEST]:
                            break
                    kv += 1
                kv, t_dep, t_arr = _next_entry(
                    g, eu, v, kv, start, hold, shape, m, h, sides, cb, cr, db, dr, eb, er
                )
                if kv < 0:
                    break
                vid = _state_id(cr, pool, v, kv)
                if (marks[vid, CLOSED] != gen or reopen) and (
                    marks[vid, MARK] != gen or t_arr < times[vid, BEST]
                ):
                    opened = marks[vid, MARK] == gen and marks[vid, CLOSED] != gen
                    if not opened and size == keys.shape[0]:
                        full[0] = 1  # no room for another open state: the caller gives it
                        size = -1  # more and searches again (nothing is returned)
                        break
                    marks[vid, MARK] = gen
                    times[vid, BEST] = t_arr
                    marks[vid, PARENT] = sid
                    times[vid, LEAVE] = t_dep
                    marks[vid, CELL] = v
                    marks[vid, CLOSED] = gen - 1  # opened again (with `reopen`)
                    key = max(t_arr + to_goal[v] * m_orth, park)
                    tie, order = to_goal[v], v << 32 | kv
                    if opened:  # in the heap: its row moves up from where it is
                        i = at[vid]
                    else:  # a new row at the end
                        i = size
                        size += 1
                    while i > 0:  # rows above it that come after it move down
                        up = (i - 1) >> 1
                        if not (
                            key < keys[up, 0]
                            or (
                                key == keys[up, 0]
                                and (
                                    tie < keys[up, 1] or (tie == keys[up, 1] and order < ids[up, 0])
                                )
                            )
                        ):
                            break
                        keys[i, 0], keys[i, 1] = keys[up, 0], keys[up, 1]
                        ids[i, 0], ids[i, 1] = ids[up, 0], ids[up, 1]
                        at[ids[i, 1]] = i
                        i = up
                    keys[i, 0], keys[i, 1], ids[i, 0], ids[i, 1] = key, tie, order, vid
                    at[vid] = i
                kv += 1
            if size < 0:
                break
    if found < 0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    count = 1
    s = found
    while marks[s, PARENT] >= 0:
        s = marks[s, PARENT]
        count += 1
    cells = np.empty(count, np.int64)
    arrive = np.empty(count)
    depart = np.empty(count)
    s = found
    k = count - 1
    next_leave = INF
    while s >= 0:
        cells[k] = marks[s, CELL]
        arrive[k] = times[s, BEST]
        depart[k] = next_leave
        next_leave = times[s, LEAVE]
        s = marks[s, PARENT]
        k -= 1
    arrive[0] = 0.0
    return cells, arrive, depart


@njit(cache=True)
def _follow(cells, width, height, m_orth, m_diag, h, sides, ct, dt, et, hold, horizon):
    """Earliest arrival along the fixed cell sequence `cells`, parked at its last cell for
    ever: safe-interval search on a chain, the same model and moves as `_sipp`. A state is
    (position k on the chain, free interval of cells[k]); edges go from k to k + 1 only, so one
    sweep over k in order is exact. Returns (arrive, depart) per position, empty arrays if the
    chain cannot be followed (arriving before `horizon`)."""
    cb, cr, _ = ct  # the arrays, not the tuples, in the loops (`Table`)
    db, dr, _ = dt
    eb, er, _ = et
    count = len(cells)
    offset = np.empty(count + 1, np.int64)
    offset[0] = 0
    for k in range(count):
        offset[k + 1] = offset[k] + cr[COUNT, cells[k]] + 1
    best = np.full(offset[count], INF)
    leave = np.zeros(offset[count])
    parent = np.full(offset[count], -1, np.int64)
    start = cells[0]
    k0 = _first_interval_after(cb, cr, start, 0.0)
    s0, e0 = _free_interval(cb, cr, start, k0)
    if s0 > 0.0 or e0 < h:  # someone holds the start at t = 0: no way out
        return np.zeros(0), np.zeros(0)
    best[k0] = 0.0
    for k in range(count - 1):
        u, v = cells[k], cells[k + 1]
        shape = _move_shape(u, v, width, height)
        m = m_diag if shape[0] else m_orth
        held = -INF if v == start else hold[v]
        n = cr[COUNT, v]
        for j in range(cr[COUNT, u] + 1):
            g = best[offset[k] + j]
            if g == INF or g > horizon:
                continue
            su, eu = _free_interval(cb, cr, u, j)
            kv = _first_interval_after(cb, cr, v, g + m - h)
            while True:
                while kv <= n:  # intervals labelled no later than this move reaches them
                    sv = -INF if kv == 0 else cb[1, cr[START, v] + kv - 1]
                    if max(g, max(sv, held) + h - m) + m < best[offset[k + 1] + kv]:
                        break
                    kv += 1
                kv, t_dep, t_arr = _next_entry(
                    g, eu, v, kv, start, hold, shape, m, h, sides, cb, cr, db, dr, eb, er
                )
                if kv < 0:
                    break
                vid = offset[k + 1] + kv
                if t_arr < best[vid]:
                    best[vid] = t_arr
                    parent[vid] = j
                    leave[vid] = t_dep
                kv += 1
    last = offset[count - 1] + cr[COUNT, cells[count - 1]]  # the goal's last free interval
    if best[last] == INF:
        return np.zeros(0), np.zeros(0)
    arrive = np.empty(count)
    depart = np.empty(count)
    j = cr[COUNT, cells[count - 1]]
    next_leave = INF
    for k in range(count - 1, -1, -1):
        sid = offset[k] + j
        arrive[k] = best[sid]
        depart[k] = next_leave
        next_leave = leave[sid]
        j = parent[sid]
    arrive[0] = 0.0
    return arrive, depart


# ----------------------------------------------------------------------------- tables


class _Intervals:
    """A reservation table (`Table`): rows of their own room in one pool. When the pool fills
    up, and when the table is cleared, the rows are laid out again in row order, so that a
    search's states of neighbouring cells stay near each other in memory (rows moved to the
    end of the pool one by one made the searches 25 % slower on maze-128-128-2)."""

    def __init__(self, rows: int, capacity: int = 4) -> None:
        layout = np.zeros((3, rows), dtype=np.int64)
        layout[START] = np.arange(rows) * capacity
        layout[CAPACITY] = capacity
        self.table = Table(
            bounds=np.zeros((2, 2 * rows * capacity)),
            rows=layout,
            used=np.array([rows * capacity], dtype=np.int64),
        )

    def grow(self) -> None:
        """Lay the rows out again in a pool with room for twice their capacity."""
        t = self.table
        capacity, count = t.rows[CAPACITY], t.rows[COUNT]
        starts = _row_starts(capacity)
        room = max(2 * int(capacity.sum()), t.bounds.shape[1])
        taken = np.flatnonzero(count)
        counts = count[taken]
        within = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        old = np.repeat(t.rows[START, taken], counts) + within
        new = np.repeat(starts[taken], counts) + within
        bounds = np.zeros((2, room))
        bounds[:, new] = t.bounds[:, old]
        t.rows[START] = starts[:-1]
        self.table = t._replace(bounds=bounds, used=starts[-1:].copy())

    def clear(self) -> None:
        """No reservations; rows keep their room (the next round reserves about as much)."""
        t = self.table
        t.rows[COUNT] = 0
        t.rows[START] = _row_starts(t.rows[CAPACITY])[:-1]
        t.used[0] = int(t.rows[CAPACITY].sum())

    def intervals(self, row: int) -> list[tuple[float, float]]:
        t = self.table
        base = int(t.rows[START, row])
        return [
            (float(t.bounds[0, base + k]), float(t.bounds[1, base + k]))
            for k in range(t.rows[COUNT, row])
        ]


def _row_starts(capacity: np.ndarray) -> np.ndarray:
    """Where each row starts when the rows lie in order, and (last) the pool slots they take."""
    return np.concatenate([[0], np.cumsum(capacity)]).astype(np.int64)


class Entries(NamedTuple):
    """Reservations as entries: per entry the row's key (table * cells + row; tables 0 cells,
    1 block diagonals, 2 block edges) and the reserved interval [lo, hi]."""

    keys: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


class SavedReservations(NamedTuple):
    """`SpaceTimeGrid.save`'s copy: the cell, diagonal and edge tables and the start holds."""

    tables: tuple[Table, ...]
    hold: np.ndarray


class SpaceTimeGrid:
    """Reservations of timed paths on one grid, and searches against them (module docstring).

    `free` is the (height, width) bool map, `cell` the cell size (m), `pad` the reservation
    padding (s), `radius` the largest robot radius (m; decides whether diagonal moves touch the
    cells they pass between), `distances` the goals' distance fields to share (made here if
    none). One instance per thread: searches share scratch arrays."""

    def __init__(
        self,
        free: np.ndarray,
        cell: float = 1.0,
        pad: float = DEFAULT_PAD,
        radius: float = 0.3,
        distances: DistanceField | None = None,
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
        self._scratch: tuple[np.ndarray, ...] = (np.zeros(0),) + self._open_list(1 << 15)
        # the goals' distance fields (the search's heuristic), shared with whoever made them
        self.distances = DistanceField(self.free2d, self.cell) if distances is None else distances
        self.expanded = np.zeros(1, np.int64)  # states the searches expanded (their work)
        self.free_cells = int(np.count_nonzero(self.free))
        self.version = 0  # counts the changes of the reservations (`OwnedReservations`)

    def move_times(self, vmax: float) -> tuple[float, float, float]:
        """(orthogonal move, diagonal move, h) in seconds at speed `vmax`."""
        m = self.cell / vmax
        return m, math.sqrt(2.0) * m, 0.5 * m

    def reserve(self, path: TimedPath, vmax: float, pad: float | None = None) -> None:
        """Reserve the cells (and the blocks beside its moves) of a robot's timed path, padded
        by `pad` seconds (default: the grid's)."""
        self.insert(self.entries(path, vmax, pad))

    def entries(self, path: TimedPath, vmax: float, pad: float | None = None) -> Entries:
        """What `reserve` would insert for `path`: one entry per table row and interval."""
        h = self.move_times(vmax)[2]
        pad = self.pad if pad is None else float(pad)
        path_entries: Any = _path_entries  # a numba dispatcher (mypy sees no signature)
        return Entries(
            *path_entries(
                path.cells,
                path.arrive,
                path.depart,
                h,
                pad,
                self.width,
                self.height,
                self.sides,
                self.free.size,
            )
        )

    def insert(self, entries: Entries) -> None:
        """Reserve `entries` (`entries`)."""
        tables = self._tables()
        insert: Any = _insert_entries  # a numba dispatcher (mypy sees no signature)
        while (full := insert(*entries, self.free.size, *(t.table for t in tables))) >= 0:
            tables[full].grow()
        self.version += 1

    def remove_owned(self, entries: Entries, owned: _Intervals) -> None:
        """Take `entries` out of the reservations and out of `owned`, a table of every owner's
        intervals unmerged (`OwnedReservations`) that holds them: each row stays the union of
        the intervals left in `owned`."""
        tables = self._tables()
        remove: Any = _owned_remove  # a numba dispatcher (mypy sees no signature)
        start, out = 0, np.empty((2, 16))
        while (
            full := remove(
                *entries, start, self.free.size, owned.table, *(t.table for t in tables), out
            )
        ) >= 0:
            start, table = divmod(full, 4)
            if table == 3:
                out = np.empty((2, 2 * out.shape[1]))
            else:
                tables[table].grow()
        self.version += 1

    def _reservations(self) -> tuple[Any, ...]:
        """The kernels' view of the reservations, in their argument order: whether diagonals
        hold the two cells they pass between (`sides`), the cell, diagonal and edge tables and
        the start holds."""
        return (self.sides, self.cells.table, self.diagonals.table, self.edges.table, self.hold)

    def follow(
        self, cells: np.ndarray, vmax: float = 1.0, horizon: float = INF
    ) -> TimedPath | None:
        """The earliest timed path along the fixed cells `cells` (flat indices, each a move from
        the one before) against the reservations; None if there is none (before `horizon`)."""
        m_orth, m_diag, h = self.move_times(vmax)
        cells = np.ascontiguousarray(cells, dtype=np.int64)
        follow: Any = _follow  # a numba dispatcher: its call signature is not visible to mypy
        arrive, depart = follow(
            cells,
            self.width,
            self.height,
            m_orth,
            m_diag,
            h,
            *self._reservations(),
            float(horizon),
        )
        if len(arrive) == 0:
            return None
        return TimedPath(cells, arrive, depart)

    def hold_starts(self, starts: list[int], vmax: np.ndarray, tau: np.ndarray) -> None:
        """Robots not yet planned hold their start cells from t = 0 for the time they need to
        leave them (one move, half a move out and tau of acceleration)."""
        for start, v, t in zip(starts, vmax, tau, strict=True):
            m, _, h = self.move_times(float(v))
            self.hold[start] = m + h + float(t)
        self.version += 1

    def clear(self) -> None:
        self.cells.clear()
        self.diagonals.clear()
        self.edges.clear()
        self.hold[:] = 0.0
        self.version += 1

    def save(self) -> SavedReservations:
        """A copy of the reservations and start holds, for `restore`: reserved intervals merge
        and cannot be taken out one robot at a time, so a search against most of a plan
        reserves that part once and goes back to it (a copy of the pools, not a rebuild)."""
        tables = tuple(Table(*(a.copy() for a in t.table)) for t in self._tables())
        return SavedReservations(tables, self.hold.copy())

    def restore(self, saved: SavedReservations) -> None:
        """The reservations as `save` found them (the saved copy stays as it was)."""
        for intervals, table in zip(self._tables(), saved.tables, strict=True):
            intervals.table = Table(*(a.copy() for a in table))
        self.hold[:] = saved.hold
        self.version += 1

    def _tables(self) -> tuple[_Intervals, _Intervals, _Intervals]:
        return self.cells, self.diagonals, self.edges

    @staticmethod
    def _open_list(rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`_sipp`'s open list with room for `rows` open states, and its flag of running out."""
        return np.zeros((rows, 2)), np.zeros((rows, 2), dtype=np.int64), np.zeros(1, np.int64)

    def _sipp(self, start, goal, vmax, horizon, to_goal, budget, reopen) -> tuple[Any, Any, Any]:
        """One run of `_sipp` (`search`), again with twice the open list where it ran out of
        room (the same run: its expansions are counted once)."""
        m_orth, m_diag, h = self.move_times(vmax)
        sipp: Any = _sipp  # a numba dispatcher: its call signature is not visible to mypy
        began = int(self.expanded[0])
        while True:
            self._gen += 1
            found = sipp(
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
                *self._reservations(),
                self._scratch,
                self._gen,
                float(horizon),
                to_goal,
                self.expanded,
                budget,
                reopen,
            )
            if not self._scratch[-1][0]:
                return found
            self.expanded[0] = began
            rows = 2 * len(self._scratch[-3])
            self._scratch = self._scratch[:-3] + self._open_list(rows)

    def search(
        self,
        start: int,
        goal: int,
        vmax: float = 1.0,
        forbidden: np.ndarray | None = None,
        horizon: float = INF,
        budget: int | None = None,
    ) -> TimedPath | None:
        """The earliest-arrival timed path from `start` to `goal` (flat cell indices) against
        the reservations, never entering a `forbidden` cell other than the goal, timed as
        `follow` times its cells; None if there is none (arriving before `horizon`, within
        `budget` expansions, at most SEARCH_EXPANSIONS_PER_CELL per free cell)."""
        self._forbid_mark += 1
        if forbidden is not None and len(forbidden):
            self._forbidden[np.asarray(forbidden, dtype=np.int64)] = self._forbid_mark
        states = self.cells.table.bounds.shape[1] + self.free.size  # `_state_id`
        if states != len(self._scratch[0]):  # the cell table's pool grew
            self._scratch = (  # a state's fields side by side: a search's reads are random
                np.zeros((states, 2)),
                np.zeros((states, 4), dtype=np.int64),
                np.zeros(states, dtype=np.int32),
                *self._scratch[-3:],  # the open list (`_sipp`), as large as it had to be
            )
            self._gen = 0
        to_goal = self.distances.from_cell(int(goal)) / self.cell
        most = SEARCH_EXPANSIONS_PER_CELL * self.free_cells
        budget = most if budget is None else min(int(budget), most)
        for reopen in (False, True):  # re-opening only where the search found nothing
            began = self.expanded[0]
            cells, arrive, depart = self._sipp(start, goal, vmax, horizon, to_goal, budget, reopen)
            if len(cells) or self.expanded[0] - began > budget:
                break  # found, or out of budget (re-opening expands more, never fewer)
        if len(cells) == 0:
            return None
        # its cells timed as `follow` times them (same arrival): where the search had a choice
        # of where to wait, the route waits where a schedule of these cells would, so that
        # following the routed cells again in the same order gives the same routes
        timed = self.follow(cells, vmax)
        return TimedPath(cells, arrive, depart) if timed is None else timed


class OwnedReservations:
    """The routes of owners (robots, by index) reserved on a grid and changed a few owners at a
    time. Reserved intervals merge, so one owner cannot be taken out of a merged row: a second
    table keeps every owner's intervals unmerged, sorted by their start; a change takes the old
    route's entries out of it, each merged interval that held one made again from the owners'
    intervals left in it, and inserts the new one's into both (each row stays the union of its
    owners' intervals: the table reserving them all anew gives; rebuilding every touched row
    whole took 1.3 s of 7.4 on maze-128-128-2 at 400 robots, this 0.4 s). `vmax` and `pad` are per owner. Any other change of the grid
    (`SpaceTimeGrid.version`) makes the next `reserve_only` build both tables from scratch."""

    REBUILD_SHARE = 0.5  # more owners changed than this share: from scratch

    def __init__(self, grid: SpaceTimeGrid, vmax: np.ndarray, pad: np.ndarray) -> None:
        self.grid, self.vmax, self.pad = grid, vmax, pad
        self._held: dict[int, TimedPath] = {}
        self._version = -1  # the grid's version when it held exactly `_held`
        self._owned: _Intervals | None = None  # made at the first build

    def reserve_only(self, routes: dict[int, TimedPath]) -> None:
        """The grid holds exactly `routes` (owner -> route) and no start holds."""
        grid, held = self.grid, self._held
        changed = [o for o in routes.keys() | held.keys() if routes.get(o) is not held.get(o)]
        if grid.version != self._version or len(changed) > self.REBUILD_SHARE * len(routes):
            self._build(routes)
            return
        for o in changed:  # the old routes out, each merged interval made again from the rest
            if o in held:
                grid.remove_owned(self._entries(o, held[o]), self._table())
        for o in changed:
            if o in routes:
                entries = self._entries(o, routes[o])
                grid.insert(entries)
                self._update(entries, True)
        self._held, self._version = dict(routes), grid.version

    def add(self, owner: int, route: TimedPath) -> None:
        """Reserve one more owner's route (one not held yet)."""
        in_step = self.grid.version == self._version and owner not in self._held
        entries = self._entries(owner, route)
        self.grid.insert(entries)
        if in_step:
            self._update(entries, True)
            self._held[owner] = route
            self._version = self.grid.version

    def _build(self, routes: dict[int, TimedPath]) -> None:
        self.grid.clear()
        self._table().clear()
        for owner, route in routes.items():
            entries = self._entries(owner, route)
            self.grid.insert(entries)
            self._update(entries, True)
        self._held, self._version = dict(routes), self.grid.version

    def _table(self) -> _Intervals:
        if self._owned is None:
            self._owned = _Intervals(3 * self.grid.free.size, capacity=2)
        return self._owned

    def _update(self, entries: Entries, adding: bool) -> None:
        owned, start = self._table(), 0
        update: Any = _owned_update  # a numba dispatcher (mypy sees no signature)
        while (start := update(*entries, adding, start, owned.table)) >= 0:
            owned.grow()

    def _entries(self, owner: int, route: TimedPath) -> Entries:
        return self.grid.entries(route, float(self.vmax[owner]), float(self.pad[owner]))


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


__all__ = [
    "DEFAULT_PAD",
    "OwnedReservations",
    "SpaceTimeGrid",
    "TimedPath",
    "presence_overlaps",
    "reservation_pad",
    "reservations_keep_apart",
]
