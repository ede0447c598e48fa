"""Grid maps for path planning: 8-connected A* without corner cutting, octile costs.

A move goes from a free cell to one of its 8 neighbours; a diagonal move also needs both
orthogonal neighbours it passes between to be free (no corner cutting). Moves cost 1 and sqrt 2
cells. Paths run through cell centres, so a path keeps at least cell/2 from every blocked cell.
Cell (x, y) is column x, row y; its centre is ((x + 0.5) cell, (y + 0.5) cell).

The A* kernel is lexicographic over (heavy endpoint contacts, contacts, length): with
`endpoints`, a move that passes so close to another agent's start or goal that a robot parked
there would touch the path (the segment passes within r_i + r_j of the cell centre) is a
contact; each endpoint entry has a tier, 0 (a contact), 1 (a heavy contact, avoided first) or 2
(forbidden). A contact is counted per move and per endpoint the move touches, except endpoints
in the move's own source cell (counted when the path entered it, or unavoidable at the start).

Lengths are compared in fixed point (a move costs 2**40 or round(sqrt 2 * 2**40)), so that ties
are exact and the search is deterministic, compiled or not. The A* kernel is a plain loop that
numba compiles (`@njit(cache=True)`); with NUMBA_DISABLE_JIT=1 it runs as ordinary Python.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

_SCALE = 1 << 40
ORTH = _SCALE
DIAG = round(math.sqrt(2.0) * _SCALE)
_INF = 1 << 62
# The 8 moves: 4 orthogonal, then 4 diagonal.
DX = np.array([1, 0, -1, 0, 1, -1, -1, 1], dtype=np.int64)
DY = np.array([0, 1, 0, -1, 1, 1, -1, -1], dtype=np.int64)


# ----------------------------------------------------------------------------- kernel


@njit(cache=True, inline="always")
def grid_move(free, width, height, ux, uy, k):
    """The cell that move k (DX, DY) from cell (ux, uy) reaches, -1 when the move leaves the
    map, ends on a blocked cell or cuts a corner (module docstring). The caller splits its cell
    once for all 8 moves (a division per move made the distance fields 70 % slower). Every read
    of `free` is made whatever the branch (at the move's target clamped to the map): an array
    read in one branch of an inlined helper costs the caller's loop an incref and a decref per
    call."""
    vx = ux + DX[k]
    vy = uy + DY[k]
    cx = min(max(vx, 0), width - 1)
    cy = min(max(vy, 0), height - 1)
    target = free[cy * width + cx]
    beside = free[uy * width + cx] & free[cy * width + ux]
    if vx != cx or vy != cy or not target or (k >= 4 and not beside):
        return -1
    return vy * width + vx


@njit(cache=True)
def _distance_field(free, width, height, source, dist, pool_cell, pool_next):
    """Exact path lengths in cells (1 and sqrt 2 moves, no corner cutting) from `source` to
    every cell, inf where unreachable: Dial's algorithm with buckets one cell wide, the
    shortest move, so every move goes to a later bucket and a bucket's cells are final when it
    is reached. Three buckets suffice (a move adds less than 2). `pool_*` hold the queue
    entries (at most 8 per cell)."""
    dist[:] = np.inf
    dist[source] = 0.0
    heads = np.full(3, -1, np.int64)
    pool_cell[0] = source
    pool_next[0] = -1
    heads[0] = 0
    size = 1
    diag = math.sqrt(2.0)
    bucket = 0
    empty = 0
    while empty < 3:
        e = heads[bucket % 3]
        heads[bucket % 3] = -1
        empty = empty + 1 if e < 0 else 0
        while e >= 0:
            u = pool_cell[e]
            e = pool_next[e]
            d = dist[u]
            if int(d) != bucket:
                continue  # stale: u was reached by a shorter path in an earlier bucket
            ux, uy = u % width, u // width
            for k in range(8):  # `grid_move`'s rule, its reads short-circuited: the hot loop
                vx, vy = ux + DX[k], uy + DY[k]
                if vx < 0 or vy < 0 or vx >= width or vy >= height:
                    continue
                v = vy * width + vx
                if not free[v] or (
                    k >= 4 and not (free[uy * width + vx] and free[vy * width + ux])
                ):
                    continue
                nd = d + (diag if k >= 4 else 1.0)
                if nd < dist[v]:
                    dist[v] = nd
                    pool_cell[size] = v
                    pool_next[size] = heads[int(nd) % 3]
                    heads[int(nd) % 3] = size
                    size += 1
        bucket += 1


@njit(cache=True)
def _descend(free, width, height, dist, start):
    """A shortest path from `start` down `dist` (a field in cells, finite at start) to its
    zero: at each cell the first neighbour in move order whose distance plus the move's length
    is the cell's own (to rounding)."""
    diag = math.sqrt(2.0)
    cells = [start]
    u = start
    while dist[u] > 1e-9:
        nxt = -1
        ux, uy = u % width, u // width
        for k in range(8):
            v = grid_move(free, width, height, ux, uy, k)
            if v < 0:
                continue
            if abs(dist[v] + (diag if k >= 4 else 1.0) - dist[u]) <= 1e-9 * max(1.0, dist[u]):
                nxt = v
                break
        if nxt < 0:
            break  # rounding left no neighbour on the path (cannot happen for exact fields)
        cells.append(nxt)
        u = nxt
    return np.array(cells, dtype=np.int64)


class DistanceField:
    """Path lengths (m) from one cell to every cell of a map (the exact heuristic of the
    space-time search, and shortest paths by descent), a few milliseconds per field on a
    256 x 256 map. The first fields asked for are kept, up to `cache_bytes`: a routing asks for
    every robot's goal once per round, each round in a new order, so a cache that forgot the
    oldest field would miss on every ask once the goals outnumber its room (3,000 robots on
    warehouse-20-40-10-2-2: 17 s of fields in a 110 s import), where keeping the first ones
    hits on room / goals of the asks."""

    def __init__(self, free: np.ndarray, cell: float = 1.0, cache_bytes: float = 512e6) -> None:
        self.free2d = np.ascontiguousarray(free, dtype=np.bool_)
        self.height, self.width = self.free2d.shape
        self.free = self.free2d.ravel()
        self.cell = float(cell)
        self._pool = (
            np.empty(8 * self.free.size, np.int64),
            np.empty(8 * self.free.size, np.int64),
        )
        self._kept: dict[int, np.ndarray] = {}
        self._room = max(1, int(cache_bytes // (4 * self.free.size)))

    def shortest_path(self, start: int, goal: int) -> np.ndarray:
        """Cells of a shortest path start -> goal (empty if there is none): down the goal's
        field, the first neighbour in move order that keeps on a shortest path."""
        dist = self._exact(int(goal))  # the descent needs exact sums (the cache is rounded)
        self._keep(int(goal), dist)
        if not np.isfinite(dist[start]):
            return np.zeros(0, np.int64)
        descend: Any = _descend  # a numba dispatcher
        return descend(self.free, self.width, self.height, dist / self.cell, int(start))

    def from_cell(self, source: int) -> np.ndarray:
        """Metres from `source` to every cell (inf where unreachable), to single precision and
        never above the exact length. Moves are symmetric, so this is also every cell's
        distance *to* `source`."""
        kept = self._kept.get(int(source))
        if kept is None:
            kept = self._keep(int(source), self._exact(int(source)))
        return kept.astype(np.float64)

    def _exact(self, source: int) -> np.ndarray:
        exact = np.empty(self.free.size)
        field: Any = _distance_field  # a numba dispatcher: its signature is not visible
        field(self.free, self.width, self.height, source, exact, *self._pool)
        if self.cell != 1.0:
            exact *= self.cell
        return exact

    def _keep(self, source: int, exact: np.ndarray) -> np.ndarray:
        """Keep a field in single precision, rounded down (still a lower bound)."""
        kept = exact.astype(np.float32)
        up = kept > exact
        kept[up] = np.nextafter(kept[up], np.float32(0.0))
        if len(self._kept) < self._room or source in self._kept:
            self._kept[source] = kept
        return kept


@njit(cache=True)
def _octile(x0, y0, x1, y1, orth, diag):
    dx = abs(x1 - x0)
    dy = abs(y1 - y0)
    lo = min(dx, dy)
    return diag * lo + orth * (max(dx, dy) - lo)


@njit(cache=True)
def _cell_contacts(cell, agent, reach, ep_ptr, ep_agent, ep_radius, ep_tier):
    """(heavy, soft, forbidden) contacts with the other agents' endpoints in `cell` whose
    radius plus the robot's exceeds `reach` (the distance of that cell's centre to the move)."""
    heavy = 0
    soft = 0
    for k in range(ep_ptr[cell], ep_ptr[cell + 1]):
        if ep_agent[k] != agent and ep_radius[k] > reach:
            t = ep_tier[k]
            if t == 2:
                return 0, 0, True
            if t == 1:
                heavy += 1
            else:
                soft += 1
    return heavy, soft, False


@njit(cache=True)
def _move_contacts(
    ux, uy, dx, dy, width, agent, radius, corner, ep_ptr, ep_agent, ep_radius, ep_tier
):
    """(heavy, soft) endpoint contacts of the move from (ux, uy) by (dx, dy); heavy -1 when
    the move touches a forbidden endpoint. Endpoints in the source cell do not count."""
    # endpoints in the target cell: distance 0, every one counts
    heavy, soft, banned = _cell_contacts(
        (uy + dy) * width + ux + dx, agent, -1.0, ep_ptr, ep_agent, ep_radius, ep_tier
    )
    if banned:
        return -1, 0
    if dx != 0 and dy != 0:  # the two cells the diagonal passes between: distance `corner`
        for w in (uy * width + ux + dx, (uy + dy) * width + ux):
            h, c, banned = _cell_contacts(
                w, agent, corner - radius, ep_ptr, ep_agent, ep_radius, ep_tier
            )
            if banned:
                return -1, 0
            heavy += h
            soft += c
    return heavy, soft


@njit(cache=True, inline="always")
def _fixed_point(cells):
    """A distance in cells as the A* kernel's fixed-point lengths, rounded down far enough to
    stay a lower bound (DIAG differs from sqrt 2 x _SCALE by half a unit per diagonal); 0 where
    unreachable. Read per node: converting a whole field per search cost as much as the search."""
    if not math.isfinite(cells):
        return 0
    return max(int(math.floor(cells * _SCALE) - (1 << 24)), 0)


@njit(cache=True)
def _astar(
    free,
    width,
    height,
    start,
    goal,
    agent,
    radius,
    corner,
    avoid,
    ep_ptr,
    ep_agent,
    ep_radius,
    ep_tier,
    dxs,
    dys,
    orth,
    diag,
    g_h,
    g_c,
    g_l,
    parent,
    pdir,
    seen,
    done,
    straight,
    gen,
    to_goal,
):
    """Cells of the lexicographically cheapest path start -> goal (empty if unreachable) and its
    cost: (heavy contacts, contacts, fixed-point length). `free` is the flattened map; an
    endpoint entry's tier is 0 (a contact), 1 (a heavy contact) or 2 (forbidden). The length's
    heuristic is the octile distance, or `to_goal` (the goal's distance field in cells, read
    in fixed point rounded down; an empty array for none), which is exact where no obstacle is in the way.

    The per-cell arrays g_h .. straight are reused between calls: a cell's entries count only
    once `seen` holds this call's generation `gen` (so no O(cells) reset per search); `done`
    holds the generation in which the cell was closed."""
    gx = goal % width
    gy = goal // width
    if seen[start] != gen:
        seen[start] = gen
        parent[start] = -1
        pdir[start] = -1
        straight[start] = False
    g_h[start] = 0
    g_c[start] = 0
    g_l[start] = 0
    exact = len(to_goal) > 0
    h0 = (
        _fixed_point(to_goal[start])
        if exact
        else _octile(start % width, start // width, gx, gy, orth, diag)
    )
    heap = [(0, 0, h0, h0, start)]
    while len(heap) > 0:
        item = heapq.heappop(heap)
        u = item[4]
        if done[u] == gen:
            continue
        done[u] = gen
        if u == goal:
            break
        ux = u % width
        uy = u // width
        for d in range(8):
            dx = dxs[d]
            dy = dys[d]
            vx = ux + dx
            vy = uy + dy
            if vx < 0 or vy < 0 or vx >= width or vy >= height:
                continue
            v = vy * width + vx
            if not free[v] or done[v] == gen:
                continue
            if d >= 4 and (not free[uy * width + vx] or not free[vy * width + ux]):
                continue  # no corner cutting
            if seen[v] != gen:
                seen[v] = gen
                g_h[v] = _INF
                g_c[v] = _INF
                g_l[v] = _INF
                parent[v] = -1
                pdir[v] = -1
                straight[v] = False
            hv = g_h[u]
            cv = g_c[u]
            if avoid:
                extra_h, extra_c = _move_contacts(
                    ux,
                    uy,
                    dx,
                    dy,
                    width,
                    agent,
                    radius,
                    corner,
                    ep_ptr,
                    ep_agent,
                    ep_radius,
                    ep_tier,
                )
                if extra_h < 0:
                    continue
                hv += extra_h
                cv += extra_c
            lv = g_l[u] + (diag if d >= 4 else orth)
            if hv < g_h[v] or (hv == g_h[v] and (cv < g_c[v] or (cv == g_c[v] and lv < g_l[v]))):
                g_h[v] = hv
                g_c[v] = cv
                g_l[v] = lv
                parent[v] = u
                pdir[v] = d
                straight[v] = pdir[u] == d
                h = _fixed_point(to_goal[v]) if exact else _octile(vx, vy, gx, gy, orth, diag)
                heapq.heappush(heap, (hv, cv, lv + h, h, v))
            elif (
                hv == g_h[v] and cv == g_c[v] and lv == g_l[v] and pdir[u] == d and not straight[v]
            ):
                parent[v] = u  # same cost: prefer going straight on (fewer path vertices)
                pdir[v] = d
                straight[v] = True
    if done[goal] != gen:
        return np.zeros(0, dtype=np.int64), -1, -1, -1
    count = 1
    v = goal
    while v != start:
        v = parent[v]
        count += 1
    cells = np.empty(count, dtype=np.int64)
    v = goal
    for k in range(count - 1, -1, -1):
        cells[k] = v
        v = parent[v]
    return cells, g_h[goal], g_c[goal], g_l[goal]


# ----------------------------------------------------------------------------- planner


@dataclass
class Endpoints:
    """Start and goal cells of every agent, bucketed by cell (CSR arrays for the kernel)."""

    ptr: np.ndarray  # (cells + 1,) int64
    agent: np.ndarray  # (2n,) int64, owner of each entry
    radius: np.ndarray  # (2n,) float64
    entry: np.ndarray  # (n, 2) int64: entry index of agent a's start (0) and goal (1)

    @classmethod
    def build(cls, n_cells: int, starts: np.ndarray, goals: np.ndarray, radii: np.ndarray):
        n = len(starts)
        cells = np.concatenate([starts, goals]).astype(np.int64)
        owner = np.concatenate([np.arange(n), np.arange(n)]).astype(np.int64)
        order = np.lexsort((np.arange(2 * n), cells))  # stable by cell
        entry = np.empty(2 * n, dtype=np.int64)
        entry[order] = np.arange(2 * n)
        counts = np.bincount(cells, minlength=n_cells)
        ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(
            ptr=ptr,
            agent=owner[order],
            radius=np.asarray(radii, dtype=float)[owner[order]],
            entry=np.column_stack([entry[:n], entry[n:]]),
        )


_NO_FIELD = np.zeros(0)


class GridPlanner:
    """A* on one map; `free` is the (height, width) bool array, `cell` the cell size (m).
    Searches share scratch arrays: one planner per thread."""

    def __init__(self, free: np.ndarray, cell: float = 1.0) -> None:
        self.free2d = np.ascontiguousarray(free, dtype=np.bool_)
        self.height, self.width = self.free2d.shape
        self.free = self.free2d.ravel()
        self.cell = float(cell)
        self._no_endpoints = Endpoints.build(
            self.free.size, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        )
        # A* scratch arrays, reused by every search (see _astar)
        self._bufs = [np.zeros(self.free.size, dtype=np.int64) for _ in range(7)]
        self._straight = np.zeros(self.free.size, dtype=np.bool_)
        self._gen = 0

    def index(self, x: int, y: int) -> int:
        return int(y) * self.width + int(x)

    def xy(self, cells: np.ndarray) -> np.ndarray:
        """(k, 2) integer cell coordinates (x, y) of flat cell indices."""
        cells = np.asarray(cells, dtype=np.int64)
        return np.column_stack([cells % self.width, cells // self.width])

    def search(
        self,
        start: int,
        goal: int,
        agent: int = -1,
        radius: float = 0.0,
        endpoints: Endpoints | None = None,
        tier: np.ndarray | None = None,
        to_goal: np.ndarray | None = None,
    ) -> tuple[np.ndarray, int, int, int]:
        """(cells, heavy contacts, contacts, fixed-point length); cells is empty when the goal
        is unreachable. Without `endpoints` this is plain A*; `tier` gives every endpoint entry
        0 (a contact), 1 (a heavy contact, avoided first) or 2 (forbidden), default all 0.
        `to_goal`: the goal's distance field (m, `DistanceField.from_cell`), a better heuristic
        than the octile distance on maps with obstacles."""
        avoid = endpoints is not None
        ep = endpoints if endpoints is not None else self._no_endpoints
        if tier is None:
            tier = np.zeros(len(ep.agent), dtype=np.int8)
        self._gen += 1
        astar: Any = _astar  # a numba dispatcher: its call signature is not visible to mypy
        return astar(
            self.free,
            self.width,
            self.height,
            int(start),
            int(goal),
            int(agent),
            float(radius) / self.cell,
            math.sqrt(0.5),
            avoid,
            ep.ptr,
            ep.agent,
            ep.radius / self.cell,
            np.asarray(tier, dtype=np.int8),
            DX,
            DY,
            ORTH,
            DIAG,
            *self._bufs,
            self._straight,
            self._gen,
            _NO_FIELD if to_goal is None else to_goal / self.cell,
        )

    def components(self) -> np.ndarray:
        """Label of every cell's connected component under the moves (-1 for blocked cells)."""
        h, w = self.height, self.width
        f = self.free2d
        rows, cols = [], []
        idx = np.arange(h * w).reshape(h, w)
        for dx, dy in ((1, 0), (0, 1), (1, 1), (-1, 1)):
            ys = slice(0, h - dy)
            xs = slice(max(0, -dx), w - max(0, dx))
            xt = slice(max(0, dx), w - max(0, -dx))
            a = f[ys, xs] & f[dy:, xt]
            if dx and dy:  # no corner cutting
                a &= f[ys, xt] & f[dy:, xs]
            rows.append(idx[ys, xs][a])
            cols.append(idx[dy:, xt][a])
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        graph = coo_matrix((np.ones(len(r), dtype=np.int8), (r, c)), shape=(h * w, h * w))
        _, labels = connected_components(graph, directed=False)
        labels = labels.astype(np.int64)
        labels[~self.free] = -1
        return labels

    def points(self, cells: np.ndarray) -> np.ndarray:
        """Polyline through the cell centres (metres), collinear points merged."""
        xy = self.xy(cells)
        if len(xy) > 2:
            step = np.diff(xy, axis=0)
            turn = np.any(step[1:] != step[:-1], axis=1)
            keep = np.concatenate([[True], turn, [True]])
            xy = xy[keep]
        return (xy + 0.5) * self.cell


def path_length(cells_xy: np.ndarray, cell: float) -> float:
    """Length (m) of a path given by its (k, 2) cell coordinates."""
    step = np.abs(np.diff(np.asarray(cells_xy, dtype=np.int64), axis=0))
    diag = np.minimum(step[:, 0], step[:, 1])
    orth = np.maximum(step[:, 0], step[:, 1]) - diag
    return float((orth.sum() + math.sqrt(2.0) * diag.sum()) * cell)
