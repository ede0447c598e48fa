"""Path planning on grid maps: 8-connected A* without corner cutting, octile costs.

A move goes from a free cell to one of its 8 neighbours; a diagonal move also needs both
orthogonal neighbours it passes between to be free (no corner cutting). Moves cost 1 and sqrt 2
cells. Paths run through cell centres, so a path keeps at least cell/2 from every blocked cell.

Two modes:

- `shortest`: plain A*.
- `avoid-endpoints`: every agent's path avoids the other agents' start and goal cells, and
  every move that passes so close to another agent's start or goal that a robot parked there
  would touch the path (the segment passes within r_i + r_j of the cell centre), wherever
  another route exists. The cost is lexicographic: first the number of such contacts, then the
  length (A* over the pair with the heuristic (0, octile distance), which stays consistent).
  A contact is counted per move and per endpoint the move touches, except endpoints in the
  move's own source cell (counted when the path entered it, or unavoidable at the start).
  After that, every remaining cycle of the precedence graph (edges from geometry,
  `endpoint_precedence_edges`; cycles as the strongly connected components of
  scipy.sparse.csgraph) is broken by re-routing robots of the cycle around the starts or goals
  that put them on it (those endpoints become forbidden, or heavy contacts avoided first):
  * a cycle of at most SMALL_CYCLE robots: every re-route of one robot around one endpoint
    of another robot of the cycle is tried, the cheapest is taken;
  * a larger one (or a small one where that fails): an order of its robots is chosen
    greedily, each next robot one whose path can avoid the starts of the robots still waiting
    and the goals of the robots gone before (it is re-routed if need be), so that the edges
    inside the cycle all follow the order.
  Re-routes keep off the starts of the cycle's descendants and the goals of its ancestors
  where they can, so that they close no new cycle. One repair per cycle per round, at most
  `repair_rounds` rounds (fewer once STALE_ROUNDS rounds bring no fewer robots on cycles);
  the paths of the round with the fewest robots on cycles are kept.

Lengths are compared in fixed point (a move costs 2**40 or round(sqrt 2 * 2**40)), so that ties
are exact and the search is deterministic, compiled or not. The A* kernel is a plain loop that
numba compiles (`@njit(cache=True)`); with NUMBA_DISABLE_JIT=1 it runs as ordinary Python.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

MODES = ("avoid-endpoints", "shortest")
DEFAULT_REPAIR_ROUNDS = 20

_SCALE = 1 << 40
ORTH = _SCALE
DIAG = round(math.sqrt(2.0) * _SCALE)
_INF = 1 << 62
# The 8 moves: 4 orthogonal, then 4 diagonal.
DX = np.array([1, 0, -1, 0, 1, -1, -1, 1], dtype=np.int64)
DY = np.array([0, 1, 0, -1, 1, 1, -1, -1], dtype=np.int64)


# ----------------------------------------------------------------------------- kernel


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
):
    """Cells of the lexicographically cheapest path start -> goal (empty if unreachable) and its
    cost: (heavy contacts, contacts, fixed-point length). `free` is the flattened map; an
    endpoint entry's tier is 0 (a contact), 1 (a heavy contact) or 2 (forbidden).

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
    h0 = _octile(start % width, start // width, gx, gy, orth, diag)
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
                h = _octile(vx, vy, gx, gy, orth, diag)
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
    ) -> tuple[np.ndarray, int, int, int]:
        """(cells, heavy contacts, contacts, fixed-point length); cells is empty when the goal
        is unreachable. Without `endpoints` this is plain A*; `tier` gives every endpoint entry
        0 (a contact), 1 (a heavy contact, avoided first) or 2 (forbidden), default all 0."""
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


@dataclass
class GridPaths:
    """Paths of every agent: `cells[a]` the flat cell indices, `points[a]` the merged polyline
    in metres; `lengths` and `shortest_lengths` in metres."""

    cells: list[np.ndarray]
    points: list[np.ndarray]
    lengths: np.ndarray
    shortest_lengths: np.ndarray
    repair_rounds: int  # rounds of cycle repair used
    cycle: list[int]  # agents still on a cycle of the precedence graph (sorted)
    rerouted: list[int] = field(default_factory=list)  # agents re-routed by the repair (sorted)


class Unreachable(ValueError):
    """Agent `agent`'s goal cannot be reached from its start."""

    def __init__(self, agent: int) -> None:
        super().__init__(f"agent {agent}: the goal is not reachable from the start")
        self.agent = agent


def plan_paths(
    planner: GridPlanner,
    starts: np.ndarray,
    goals: np.ndarray,
    radii: np.ndarray,
    mode: str = "avoid-endpoints",
    repair_rounds: int = DEFAULT_REPAIR_ROUNDS,
) -> GridPaths:
    """Plan a path for every agent (flat start/goal cell indices, radii in metres)."""
    if mode not in MODES:
        raise ValueError(f"unknown path mode {mode!r} (modes: {', '.join(MODES)})")
    starts = np.asarray(starts, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64)
    radii = np.asarray(radii, dtype=float)
    n = len(starts)
    shortest_cells = []
    for a in range(n):
        cells = planner.search(starts[a], goals[a])[0]
        if len(cells) == 0:
            raise Unreachable(a)
        shortest_cells.append(cells)
    shortest = np.array([path_length(planner.xy(c), planner.cell) for c in shortest_cells])
    if mode == "shortest":
        points = [planner.points(c) for c in shortest_cells]
        return GridPaths(
            shortest_cells, points, shortest.copy(), shortest, 0, cycle_agents(points, radii)
        )

    state = _State(planner, starts, goals, radii)
    for a in range(n):
        state.set_path(a, planner.search(starts[a], goals[a], a, radii[a], state.endpoints)[0])
    first = list(state.cells)
    rounds, comps = _repair(state, repair_rounds)
    cycle = sorted(a for comp in comps for a in comp)
    rerouted = [a for a in range(n) if first[a] is not state.cells[a]]
    return GridPaths(state.cells, state.points, state.lengths, shortest, rounds, cycle, rerouted)


# ----------------------------------------------------------------------------- repair

# Cycles of up to this many robots are first repaired one contact at a time (every candidate
# re-route tried, the cheapest taken); larger ones, and small ones where that fails, by choosing
# an order of their robots and re-routing the robots whose paths disagree with it.
SMALL_CYCLE = 4
# Candidate robots re-planned per step of the order repair before settling for the best so far.
ORDER_TRIALS = 16
# Stop repairing after this many rounds without fewer robots on cycles.
STALE_ROUNDS = 3
START, GOAL = 0, 1


class _State:
    """Current paths and, for every robot, the endpoints its path touches."""

    def __init__(self, planner, starts, goals, radii) -> None:
        self.planner = planner
        self.starts, self.goals, self.radii = starts, goals, radii
        self.n = len(starts)
        self.endpoints = Endpoints.build(planner.free.size, starts, goals, radii)
        self.cells: list[np.ndarray] = [np.zeros(0, np.int64)] * self.n
        self.points: list[np.ndarray] = [np.zeros((0, 2))] * self.n
        self.lengths = np.zeros(self.n)
        self.touch: list[list[tuple[int, int]]] = [[] for _ in range(self.n)]
        self.forbid: list[set[int]] = [set() for _ in range(self.n)]
        centre = (planner.xy(np.concatenate([starts, goals])) + 0.5) * planner.cell
        self._ep_points = shapely.points(centre)  # starts, then goals
        self._ep_radius = np.concatenate([radii, radii])
        self._ep_tree = shapely.STRtree(self._ep_points)

    def set_path(self, a: int, cells: np.ndarray) -> None:
        self.cells[a] = cells
        self.points[a] = self.planner.points(cells)
        self.lengths[a] = path_length(self.planner.xy(cells), self.planner.cell)
        self.touch[a] = self.touches(a, self.points[a])

    def snapshot(self):
        return (list(self.cells), list(self.points), self.lengths.copy(), list(self.touch))

    def restore(self, snap) -> None:
        cells, points, lengths, touch = snap
        self.cells, self.points = list(cells), list(points)
        self.lengths, self.touch = lengths.copy(), list(touch)

    def touches(self, a: int, points: np.ndarray) -> list[tuple[int, int]]:
        """(owner, START|GOAL) of every other robot's endpoint that the path comes closer to
        than the two radii (the geometry of `endpoint_precedence_edges`)."""
        line = shapely.LineString(points)
        r = self.radii[a]
        near = self._ep_tree.query(line, predicate="dwithin", distance=r + self.radii.max())
        dist = shapely.distance(self._ep_points[near], line)
        near = near[dist < self._ep_radius[near] + r]
        owner, kind = near % self.n, near // self.n
        return sorted((int(o), int(k)) for o, k in zip(owner, kind, strict=True) if o != a)

    def successors(self) -> list[set[int]]:
        """Successor sets of the precedence graph of the current paths (from the touches)."""
        succ: list[set[int]] = [set() for _ in range(self.n)]
        for j in range(self.n):
            for o, k in self.touch[j]:
                if k == START:
                    succ[o].add(j)  # j's path over o's start: o leaves first
                else:
                    succ[j].add(o)  # j's path over o's goal: j passes first
        return succ

    def replan(self, a: int, tier: np.ndarray) -> tuple[np.ndarray, int, int]:
        cells, heavy, contacts, _ = self.planner.search(
            self.starts[a], self.goals[a], a, self.radii[a], self.endpoints, tier
        )
        return cells, heavy, contacts

    def unavoidable(self, a: int, owner: int, kind: int) -> bool:
        """The endpoint lies in robot a's own start or goal cell: no route avoids it."""
        cell = (self.starts if kind == START else self.goals)[owner]
        return cell == self.starts[a] or cell == self.goals[a]


def _reach(succ: list[set[int]], sources: list[int]) -> np.ndarray:
    """Robots reachable from `sources` (included)."""
    seen = np.zeros(len(succ), dtype=bool)
    stack = list(sources)
    seen[stack] = True
    while stack:
        for w in succ[stack.pop()]:
            if not seen[w]:
                seen[w] = True
                stack.append(w)
    return seen


def _strong_components(succ: list[set[int]]) -> list[list[int]]:
    """Strongly connected components with more than one robot, sorted by their first robot."""
    n = len(succ)
    rows = [u for u in range(n) for _ in succ[u]]
    cols = [v for u in range(n) for v in succ[u]]
    return _components_of_edges(n, np.asarray(rows, dtype=np.int64), np.asarray(cols, np.int64))


def _components_of_edges(n: int, rows: np.ndarray, cols: np.ndarray) -> list[list[int]]:
    """Strongly connected components with more than one of the n nodes of the edges
    rows[k] -> cols[k] (sorted lists, sorted by their first node)."""
    if len(rows) == 0:
        return []
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), (n, n))
    _, labels = connected_components(graph, directed=True, connection="strong")
    sizes = np.bincount(labels)
    comps: dict[int, list[int]] = {}
    for a in np.flatnonzero(sizes[labels] > 1):
        comps.setdefault(int(labels[a]), []).append(int(a))
    return sorted(comps.values(), key=lambda c: c[0])


def _repair(state: _State, max_rounds: int) -> tuple[int, list[list[int]]]:
    """Break the cycles of the precedence graph by re-routing robots of each cycle, for at most
    `max_rounds` rounds (fewer when STALE_ROUNDS rounds in a row do not lower the number of
    robots on cycles); keeps the paths of the round with the fewest robots on cycles. Returns
    the rounds used and the components still on cycles."""
    best, best_count, stale, rounds = None, None, 0, 0
    while True:
        comps = cycle_components(state.points, state.radii)  # the hub's edges
        count = sum(len(c) for c in comps)
        if best_count is None or count < best_count:
            best, best_count, stale = (state.snapshot(), comps), count, 0
        else:
            stale += 1
        if not comps or rounds >= max_rounds or stale >= STALE_ROUNDS:
            break
        rounds += 1
        todo = [c[0] for c in comps]
        while todo:
            head = todo.pop(0)
            succ = state.successors()
            current = [c for c in _strong_components(succ) if head in c]
            if not current:
                continue  # already broken by an earlier re-route of this round
            comp = current[0]
            todo = [h for h in todo if h not in comp]
            pred: list[set[int]] = [set() for _ in range(state.n)]
            for u, vs in enumerate(succ):
                for v in vs:
                    pred[v].add(u)
            inside = np.zeros(state.n, dtype=bool)
            inside[comp] = True
            desc = _reach(succ, comp) & ~inside
            anc = _reach(pred, comp) & ~inside
            # Contacts outside the component that would close a new cycle: the start of a
            # descendant (it would have to leave first) or the goal of an ancestor.
            tier = np.zeros(2 * state.n, dtype=np.int8)
            tier[state.endpoints.entry[desc, START]] = 1
            tier[state.endpoints.entry[anc, GOAL]] = 1
            if len(comp) <= SMALL_CYCLE and _reroute_one(state, comp, tier):
                continue
            _order_repair(state, comp, tier)
    assert best is not None  # the first round always records one
    state.restore(best[0])  # the current paths when they are the best
    return rounds, best[1]


def _reroute_one(state: _State, comp: list[int], outside_tier: np.ndarray) -> bool:
    """Re-route one robot of the component around one start or goal of another robot of the
    component that its path touches (that endpoint becomes forbidden for it): every such
    re-route is tried, the one with the fewest contacts that close new cycles, then the fewest
    contacts, then the least added length is taken. False if none exists."""
    members = set(comp)
    best = None
    for robot in comp:
        for owner, kind in state.touch[robot]:
            if owner not in members or state.unavoidable(robot, owner, kind):
                continue
            k = int(state.endpoints.entry[owner, kind])
            tier = outside_tier.copy()
            tier[list(state.forbid[robot] | {k})] = 2
            cells, heavy, contacts = state.replan(robot, tier)
            if len(cells) == 0:
                continue
            extra = path_length(state.planner.xy(cells), state.planner.cell) - state.lengths[robot]
            key = (heavy, contacts, round(extra, 9), robot, owner, kind)
            if best is None or key < best[0]:
                best = (key, robot, k, cells)
    if best is None:
        return False
    _, robot, k, cells = best
    state.forbid[robot].add(k)
    state.set_path(robot, cells)
    return True


def _order_repair(state: _State, comp: list[int], outside_tier: np.ndarray) -> None:
    """Choose an order of the component's robots and re-route those whose paths disagree with
    it: greedily, the next robot is one whose path touches no start of a robot of the
    component still waiting and no goal of one gone before (re-routed around them if need be),
    nor an endpoint outside that would close a new cycle (`outside_tier`); robots whose start
    is in the way of many waiting robots and whose goal is in the way of few go first. When no
    robot can go that way, the one with the fewest such contacts goes."""
    entry = state.endpoints.entry
    waiting = list(comp)
    gone: set[int] = set()
    members = set(comp)
    heavy_outside = outside_tier[entry] == 1  # (n, 2): [robot, START|GOAL]

    def heavy(j: int) -> int:
        count = 0
        for o, k in state.touch[j]:
            if o in members:
                count += (k == START and o not in gone) or (k == GOAL and o in gone)
            else:
                count += bool(heavy_outside[o, k])
        return count

    while waiting:
        touched_start: dict[int, int] = {}
        touched_goal: dict[int, int] = {}
        for r in waiting:
            for o, k in state.touch[r]:
                d = touched_start if k == START else touched_goal
                d[o] = d.get(o, 0) + 1
        order = sorted(waiting, key=lambda j: (touched_goal.get(j, 0) - touched_start.get(j, 0), j))
        tier = outside_tier.copy()
        tier[entry[waiting, START]] = 1
        if gone:
            tier[entry[sorted(gone), GOAL]] = 1
        # (heavy contacts left, rank, robot, new cells or None)
        best: tuple[int, int, int, np.ndarray | None] | None = None
        trials = 0
        for rank, j in enumerate(order):
            h = heavy(j)
            candidate: tuple[int, int, int, np.ndarray | None] = (h, rank, j, None)
            if h > 0 and trials < ORDER_TRIALS:
                trials += 1
                trial, h_new, _ = state.replan(j, tier)
                if len(trial) and h_new < h:
                    candidate = (h_new, rank, j, trial)
            if best is None or candidate[:2] < best[:2]:
                best = candidate
            if best[0] == 0:
                break
        assert best is not None  # `order` is never empty here
        _, _, chosen, cells = best
        if cells is not None:
            state.set_path(chosen, cells)
            state.forbid[chosen].clear()
        gone.add(chosen)
        waiting.remove(chosen)


# ----------------------------------------------------------------------------- precedence cycles


class _PathsView:
    """The little of an Instance that `endpoint_precedence_edges` reads."""

    class _R:
        __slots__ = ("path", "radius", "start", "goal")

        def __init__(self, path: np.ndarray, radius: float) -> None:
            self.path, self.radius = path, radius
            self.start, self.goal = path[0], path[-1]

    def __init__(self, points: list[np.ndarray], radii: np.ndarray) -> None:
        self.robots = [self._R(p, float(r)) for p, r in zip(points, radii, strict=True)]


def precedence_edges(points: list[np.ndarray], radii: np.ndarray) -> np.ndarray:
    """Edges (u, v), u must go first, of the paths (`endpoint_precedence_edges`)."""
    from stsf.planners.precedence import endpoint_precedence_edges

    return endpoint_precedence_edges(_PathsView(points, radii))


def cycle_components(points: list[np.ndarray], radii: np.ndarray) -> list[list[int]]:
    """Strongly connected components with more than one robot (sorted lists, sorted by their
    first robot): the robots on a cycle of the precedence graph."""
    n = len(points)
    edges = precedence_edges(points, radii)
    return _components_of_edges(n, edges[:, 0], edges[:, 1])


def cycle_agents(points: list[np.ndarray], radii: np.ndarray) -> list[int]:
    return sorted(a for comp in cycle_components(points, radii) for a in comp)


__all__ = [
    "DEFAULT_REPAIR_ROUNDS",
    "MODES",
    "GridPaths",
    "GridPlanner",
    "Unreachable",
    "cycle_components",
    "path_length",
    "plan_paths",
]
