"""Discrete multi-agent path finding on a grid's free cells: LaCAM with PIBT as its generator.

A plan gives every agent a cell per timestep (4-connected moves or waits), no two agents in one
cell and no two swapping along an edge; following and rotations are allowed. It is what
`stsf-lns` falls back to when no ordering schedules the instance's paths and routing every
robot anew leaves a precedence cycle (goals in the only doorway of a room): a discrete plan
lets robots step aside and come back, which fixed paths cannot.

- PIBT (Okumura et al., AIJ 2022): one timestep at a time, agents in priority order (those far
  from their goals and waiting longest first) take the free neighbour closest to their goal; an
  agent in the way is asked to move first (priority inheritance), and backtracks when it
  cannot. Priorities grow while an agent is away from its goal, so every agent gets its turn.
  With LaCAM*'s swap (Okumura, IJCAI 2023; on by default, as in LaCAM3): two agents that must
  pass each other in a corridor back up together to the next branch, where one steps aside.
- LaCAM (Okumura, AAAI 2023): a depth-first search over configurations whose successors PIBT
  generates under constraints (some agents' next cells fixed), each node expanding its
  constraints lazily, one agent deeper at a time. PIBT alone can cycle for ever in tight
  spots; LaCAM's search is complete: it finds a plan whenever one exists, within `max_nodes`.

Flat cell indices (y * width + x); distances by breadth-first search from each goal (scipy).
LaCAM is pure Python, fast enough for the small dense maps where it is needed (200 agents in a
32 x 32 room: well under a second when PIBT's first try succeeds). The refinement's space-time
A* is compiled with numba over dense arrays (the reservation table and per-search scratch;
1879 searches of 350 groups there in 0.8 s, half what numba's typed dicts took, and 22 x
faster than the Python loop before them), so the same 3 s refine about twice as far.
"""

from __future__ import annotations

import heapq
import random
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit, types
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

UNREACHABLE = np.iinfo(np.int32).max
NEVER = np.iinfo(np.int64).max  # the arrival of a cell that is nobody's goal
# A refinement's space-time search gives up after this many expansions per cell: at 4 the
# agent that arrives last often found no path in a crowded room (room-32-32-4 at 200 agents,
# scenario 3: stuck at a makespan of 102-110 on two seeds out of five; at 16, 73-75).
EXPANSIONS_PER_CELL = 16


def neighbours(free: np.ndarray) -> list[list[int]]:
    """4-connected free neighbours of every flat cell (empty lists for blocked cells)."""
    height, width = free.shape
    out: list[list[int]] = [[] for _ in range(height * width)]
    for y, x in zip(*np.nonzero(free), strict=True):
        c = int(y) * width + int(x)
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            xx, yy = int(x) + dx, int(y) + dy
            if 0 <= xx < width and 0 <= yy < height and free[yy, xx]:
                out[c].append(yy * width + xx)
    return out


def goal_distances(adjacency: list[list[int]], goals: Sequence[int]) -> np.ndarray:
    """Steps from every cell to each goal, (agents, cells) int32, UNREACHABLE where none."""
    rows = [c for c, nbrs in enumerate(adjacency) for _ in nbrs]
    cols = [d for nbrs in adjacency for d in nbrs]
    n = len(adjacency)
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    unique, index = np.unique(np.asarray(goals, dtype=np.int64), return_inverse=True)
    dist = shortest_path(graph, unweighted=True, indices=unique)
    dist[~np.isfinite(dist)] = UNREACHABLE
    return dist.astype(np.int32)[index]


@dataclass
class _Constraint:
    """Agent `who` moves to `where` next; the chain to the root fixes `depth` agents."""

    parent: _Constraint | None
    who: int
    where: int
    depth: int

    def fixed(self) -> list[tuple[int, int]]:
        out, node = [], self
        while node is not None and node.parent is not None:
            out.append((node.who, node.where))
            node = node.parent
        return out


@dataclass
class _Node:
    config: tuple[int, ...]
    parent: _Node | None
    priority: list[float]
    order: list[int]
    tree: deque = field(default_factory=deque)


@dataclass
class DiscretePlan:
    """A discrete plan: `cells[t, k]` is agent k's flat cell at timestep t."""

    cells: np.ndarray  # (T + 1, N) int64
    nodes: int  # configurations LaCAM generated
    seconds: float

    @property
    def makespan(self) -> int:
        return len(self.cells) - 1


class _Generator:
    """PIBT: the next configuration from one, some agents' next cells fixed."""

    def __init__(self, adjacency, dist: np.ndarray, rng: random.Random, swap: bool) -> None:
        self.adjacency, self.dist, self.rng, self.swap = adjacency, dist, rng, swap

    def next(self, config: tuple[int, ...], order: list[int], fixed) -> tuple[int, ...] | None:
        n = len(config)
        nxt = [-1] * n
        taken: dict[int, int] = {}
        for who, where in fixed:
            if where in taken:
                return None
            nxt[who], taken[where] = where, who
        now = {c: k for k, c in enumerate(config)}
        for who, where in fixed:  # no two fixed agents swap
            k = now.get(where)
            if k is not None and k != who and nxt[k] == config[who]:
                return None
        for i in order:
            if nxt[i] == -1 and not self._pibt(i, config, nxt, taken, now):
                return None
        return tuple(nxt)

    def _pibt(self, i: int, config, nxt: list[int], taken, now) -> bool:
        here = config[i]
        candidates = [*self.adjacency[here], here]
        self.rng.shuffle(candidates)  # ties broken at random
        row = self.dist[i]
        candidates.sort(key=lambda c: row[c])
        puller = self._swap_partner(i, config, nxt, now, candidates[0]) if self.swap else None
        if puller is not None:
            candidates.reverse()  # step back, pulling the partner along
        for rank, c in enumerate(candidates):
            if c in taken:
                continue
            k = now.get(c)
            if k is not None and k != i and nxt[k] == here:
                continue  # no swap (with the agent that pushed this one, or one already moved)
            nxt[i], taken[c] = c, i
            # an agent in the way (k, set whenever pushed) moves first; if it cannot, next cell
            pushed = k is not None and k != i and nxt[k] == -1
            if pushed and not self._pibt(k or 0, config, nxt, taken, now):
                continue
            if rank == 0 and puller is not None and nxt[puller] == -1 and here not in taken:
                nxt[puller], taken[here] = here, puller
            return True
        nxt[i], taken[here] = here, i  # stays (an agent that reserved this cell tries another)
        return False

    # The swap of PIBT in LaCAM* (Okumura, IJCAI 2023), as LaCAM3 has it: two agents that must
    # pass each other in a corridor (each wants the other's cell) back up together to the next
    # cell with a third way out, where one steps aside; without it PIBT pushes them to and fro.
    def _swap_partner(self, i: int, config, nxt: list[int], now, best: int) -> int | None:
        """The agent that `i` should pull along while stepping back, or None."""
        here = config[i]
        j = now.get(best)
        if (
            j is not None
            and j != i
            and nxt[j] == -1
            and self._swap_required(i, j, here, config[j], now)
            and self._swap_possible(config[j], here, now)
        ):
            return j
        if best != here:  # clearing the way: an agent behind i must get past it
            for u in self.adjacency[here]:
                k = now.get(u)
                if (
                    k is not None
                    and best != config[k]
                    and self._swap_required(k, i, here, best, now)
                    and self._swap_possible(best, here, now)
                ):
                    return k
        return None

    def _corridor_exits(self, cell: int, behind: int, now) -> tuple[int, int]:
        """(ways on from `cell` other than `behind` and dead-end goals in use, the last one)."""
        ways, last = 0, -1
        for u in self.adjacency[cell]:
            k = now.get(u)
            parked = len(self.adjacency[u]) == 1 and k is not None and self.dist[k][u] == 0
            if u != behind and not parked:
                ways, last = ways + 1, u
        return ways, last

    def _swap_required(self, pusher: int, puller: int, v_pusher: int, v_puller: int, now) -> bool:
        """Whether the pusher, walking towards its goal through the puller's cell, meets no
        branch where the two could pass before the puller would have to move away from its own
        goal."""
        row = self.dist[pusher]
        while row[v_puller] < row[v_pusher]:
            ways, onward = self._corridor_exits(v_puller, v_pusher, now)
            if ways >= 2:
                return False  # they can pass at v_puller
            if ways <= 0:
                break
            v_pusher, v_puller = v_puller, onward
        other = self.dist[puller]
        return bool(
            other[v_pusher] < other[v_puller]
            and (row[v_pusher] == 0 or row[v_puller] < row[v_pusher])
        )

    def _swap_possible(self, v_pusher: int, v_puller: int, now) -> bool:
        """Whether backing up from `v_puller` away from `v_pusher` reaches a branch."""
        origin = v_pusher
        while v_puller != origin:
            ways, onward = self._corridor_exits(v_puller, v_pusher, now)
            if ways >= 2:
                return True
            if ways <= 0:
                return False
            v_pusher, v_puller = v_puller, onward
        return False


def lacam(
    free: np.ndarray,
    starts: Sequence[int],
    goals: Sequence[int],
    seed: int = 0,
    max_nodes: int = 200_000,
    time_limit: float | None = None,
    swap: bool = True,
) -> DiscretePlan | None:
    """A discrete plan from `starts` to `goals` (flat cells of `free`, (height, width) bool), or
    None when none was found within `max_nodes` configurations or `time_limit` seconds (or some
    goal is unreachable from its start). `swap`: PIBT with LaCAM*'s swap (LaCAM3's default)."""
    began = time.perf_counter()
    starts, goals = [int(c) for c in starts], [int(c) for c in goals]
    n = len(starts)
    if len(set(starts)) < n or len(set(goals)) < n:
        raise ValueError("starts and goals must be distinct cells")
    adjacency = neighbours(free)
    dist = goal_distances(adjacency, goals)
    if any(dist[k, starts[k]] == UNREACHABLE for k in range(n)):
        return None
    rng = random.Random(seed)
    generator = _Generator(adjacency, dist, rng, swap)
    target = tuple(goals)
    first = [float(dist[k, starts[k]]) / (dist.shape[1] + 1) for k in range(n)]  # tie-break
    root = _Node(tuple(starts), None, first, _order(first))
    root.tree.append(_Constraint(None, -1, -1, 0))
    open_: list[_Node] = [root]
    explored = {root.config: root}
    nodes = 0
    while open_:
        if nodes >= max_nodes:
            return None
        if time_limit is not None and time.perf_counter() - began > time_limit:
            return None
        node = open_[-1]
        if node.config == target:
            return DiscretePlan(_cells(node), nodes, time.perf_counter() - began)
        if not node.tree:
            open_.pop()
            continue
        constraint = node.tree.popleft()
        if constraint.depth < n:  # expand lazily: one more agent's next cell fixed
            who = node.order[constraint.depth]
            here = node.config[who]
            options = [here, *adjacency[here]]
            rng.shuffle(options)
            for where in options:
                node.tree.append(_Constraint(constraint, who, where, constraint.depth + 1))
        config = generator.next(node.config, node.order, constraint.fixed())
        nodes += 1
        if config is None:
            continue
        known = explored.get(config)
        if known is not None:
            open_.append(known)  # revisit it (LaCAM*'s re-insertion) rather than skip
            continue
        priority = [
            p + 1.0 if node.config[k] != goals[k] else p - int(p)
            for k, p in enumerate(node.priority)
        ]
        child = _Node(config, node, priority, _order(priority))
        child.tree.append(_Constraint(None, -1, -1, 0))
        explored[config] = child
        open_.append(child)
    return None


class _Reservations:
    """Who is where when, for every agent of a plan but the ones being replanned: the agent at
    each (timestep, cell) (-1: nobody; timesteps beyond the table are free), each goal held for
    ever from its agent's arrival, and the space-time searches' scratch arrays. Dense arrays,
    which the compiled search reads directly (a typed dict of the same entries made each search
    three times slower)."""

    def __init__(self, paths: list[list[int]], cells: int) -> None:
        self.cells = cells
        self.at = np.full((max(map(len, paths), default=1), cells), -1, dtype=np.int64)
        self.parked = np.full(cells, NEVER, dtype=np.int64)  # cell -> its agent's arrival
        self.parent = np.empty(0, dtype=np.int64)  # per (t, cell) of a search: its parent
        self.seen = np.empty(0, dtype=np.int64)  # per (t, cell): the search that reached it
        self.searches = 0
        for k, path in enumerate(paths):
            self.add(k, path)

    def add(self, k: int, path: list[int]) -> None:
        if len(path) > len(self.at):  # room for the longer path, and some more
            grown = np.full((2 * len(path), self.cells), -1, dtype=np.int64)
            grown[: len(self.at)] = self.at
            self.at = grown
        _reserve(self.at, np.asarray(path, dtype=np.int64), k)
        self.parked[path[-1]] = len(path) - 1

    def remove(self, path: list[int]) -> None:
        _reserve(self.at, np.asarray(path, dtype=np.int64), -1)
        self.parked[path[-1]] = NEVER

    def scratch(self, horizon: int) -> int:
        """A new search's id, the scratch arrays sized for `horizon` timesteps."""
        size = (horizon + 2) * self.cells
        if len(self.seen) < size:
            self.parent = np.empty(size, dtype=np.int64)
            self.seen = np.full(size, -1, dtype=np.int64)
        self.searches += 1
        return self.searches


# The kernels compile (or load from numba's disk cache) when this module is imported, not inside
# a planner's R_C.
_TABLE = types.int64[:, ::1]
_CELLS = types.int64[::1]


@njit(types.void(_TABLE, _CELLS, types.int64), cache=True)
def _reserve(at, path, k):
    """Agent k at path[t] at every timestep t; k = -1 releases those entries."""
    for t in range(len(path)):
        at[t, path[t]] = k


@njit(
    _CELLS(
        types.int64,
        types.int64,
        _CELLS,
        _CELLS,
        _CELLS,
        _TABLE,
        _CELLS,
        types.int64,
        types.int64,
        _CELLS,
        _CELLS,
        types.int64,
    ),
    cache=True,
)
def _space_time_search(
    start, goal, indptr, indices, h, at, parked, horizon, budget, parent, seen, search
):
    """Kernel of `_space_time_path`: the cells of the path, or an empty array. `parent` and
    `seen` are scratch arrays per (t, cell) key; an entry counts only if `seen` holds `search`."""
    cells = len(h)
    steps = at.shape[0]
    free_after = -1  # the last timestep someone else is at the goal
    for t in range(min(horizon + 1, steps - 1), -1, -1):
        if at[t, goal] >= 0:
            free_after = t
            break
    heap = [(max(h[start], free_after + 1), 0, start)]  # ties: the later state first
    seen[start] = search
    parent[start] = -1
    while len(heap) and budget > 0:
        budget -= 1
        _, negative_t, c = heapq.heappop(heap)
        t = -negative_t
        if c == goal and t > free_after:
            out = np.empty(t + 1, dtype=np.int64)
            key = t * cells + c
            for step in range(t, -1, -1):
                out[step] = key % cells
                key = parent[key]
            return out
        if t >= horizon:
            continue
        for j in range(indptr[c], indptr[c + 1] + 1):
            d = indices[j] if j < indptr[c + 1] else c  # the neighbours, then a wait
            key = (t + 1) * cells + d
            if seen[key] == search or t + 1 >= parked[d]:
                continue
            if t + 1 < steps and at[t + 1, d] >= 0:
                continue
            if d != c and t + 1 < steps:  # a swap with the agent coming the other way
                other = at[t, d]
                if other >= 0 and at[t + 1, c] == other:
                    continue
            seen[key] = search
            parent[key] = t * cells + c
            heapq.heappush(heap, (max(t + 1 + h[d], free_after + 1), -(t + 1), d))
    return np.empty(0, dtype=np.int64)


def _space_time_path(
    start: int,
    goal: int,
    adjacency: tuple[np.ndarray, np.ndarray],
    h: np.ndarray,
    taken: _Reservations,
    horizon: int,
) -> list[int] | None:
    """The shortest path from `start` to `goal` among the reservations (A* over (timestep,
    cell), waits allowed, no vertex or swap conflict, the goal reached once nobody passes it any
    more), or None within `horizon` timesteps or EXPANSIONS_PER_CELL x cells expansions (a
    search that fails would otherwise sweep the whole space-time up to the horizon).
    `adjacency` is the CSR form (indptr, indices) of `neighbours`."""
    indptr, indices = adjacency
    search = taken.scratch(horizon)
    path = _space_time_search(
        start,
        goal,
        indptr,
        indices,
        h,
        taken.at,
        taken.parked,
        horizon,
        EXPANSIONS_PER_CELL * len(h),
        taken.parent,
        taken.seen,
        search,
    )
    return path.tolist() if len(path) else None


def refine(
    free: np.ndarray,
    plan: DiscretePlan,
    time_limit: float,
    seed: int = 0,
    group: int = 8,
    rounds: int | None = None,
) -> DiscretePlan:
    """A plan of lower `plan_cost` (its makespan, then its sum of costs): large-neighbourhood
    search (MAPF-LNS, Li et al., IJCAI 2021, as LaCAM3 refines its plans) that replans `group`
    agents at a time, one after another, by space-time A* against everyone else, and keeps the
    new paths when the cost drops. Half the groups start from an agent that arrives last
    (replanned first, so that it gets the room the others leave), the rest from one picked by
    its delay (steps over its own shortest path); each group adds agents that share cells with
    the first, then random ones. At most `rounds` groups (None: until `time_limit`)."""
    began = time.perf_counter()
    n = plan.cells.shape[1]
    goals = [int(c) for c in plan.cells[-1]]
    adjacency = neighbours(free)
    dist = goal_distances(adjacency, goals).astype(np.int64)
    csr = (
        np.cumsum([0, *map(len, adjacency)]).astype(np.int64),
        np.array([d for nbrs in adjacency for d in nbrs], dtype=np.int64),
    )
    paths = [_trimmed(plan.cells[:, k].tolist()) for k in range(n)]
    taken = _Reservations(paths, free.size)
    rng = random.Random(seed)
    shortest = [int(dist[k, paths[k][0]]) for k in range(n)]
    size = min(group, n)
    done = 0
    while time.perf_counter() - began < time_limit and n > 1:
        if rounds is not None and done >= rounds:
            break
        done += 1
        first = _group_leader(paths, shortest, rng)
        chosen = {first}
        cells = set(paths[first])
        near = [k for k in range(n) if k != first and not cells.isdisjoint(paths[k])]
        rng.shuffle(near)
        chosen.update(near[: size // 2])
        while len(chosen) < size:
            chosen.add(rng.randrange(n))
        old = {k: paths[k] for k in chosen}
        for k in chosen:
            taken.remove(paths[k])
        horizon = max(len(p) for p in paths) + 2 * int(np.sqrt(free.size))
        new: dict[int, list[int]] = {}
        for k in [first, *rng.sample(sorted(chosen - {first}), len(chosen) - 1)]:
            path = _space_time_path(paths[k][0], goals[k], csr, dist[k], taken, horizon)
            if path is None:
                break
            new[k] = path
            taken.add(k, path)
        for k in new:
            taken.remove(new[k])
        if len(new) == len(chosen):
            rest = max((len(p) for k, p in enumerate(paths) if k not in chosen), default=0)
            if _cost(new, rest) < _cost(old, rest):
                old = new
        for k in chosen:
            paths[k] = old[k]
            taken.add(k, paths[k])
    steps = max(len(p) for p in paths)
    cells = np.array([[p[min(t, len(p) - 1)] for p in paths] for t in range(steps)])
    return DiscretePlan(
        cells.astype(np.int64), plan.nodes, plan.seconds + time.perf_counter() - began
    )


def _group_leader(paths: list[list[int]], shortest: list[int], rng: random.Random) -> int:
    """The agent a refinement group starts from: half the time one that arrives last, else one
    drawn with weight 1 + its delay."""
    if rng.random() < 0.5:
        longest = max(map(len, paths))
        return rng.choice([k for k, p in enumerate(paths) if len(p) == longest])
    delay = [len(p) - 1 - shortest[k] for k, p in enumerate(paths)]
    return rng.choices(range(len(paths)), weights=[d + 1 for d in delay])[0]


def _cost(paths: dict[int, list[int]], rest: int) -> tuple[int, int]:
    """What a group's paths make of `plan_cost`: the makespan (the others' longest path is
    `rest` timesteps) and the group's steps."""
    return max(rest, *map(len, paths.values())) - 1, sum(map(len, paths.values()))


def _trimmed(path: list[int]) -> list[int]:
    """A path up to its arrival (the waits at the goal after it dropped)."""
    end = len(path)
    while end > 1 and path[end - 1] == path[end - 2]:
        end -= 1
    return path[:end]


def shared_cells(cells: np.ndarray) -> int:
    """Pairs of agents whose paths share a cell, summed over the cells: what the box model of a
    plan's paths grows with (every pair of traversals of a corridor conflicts along it)."""
    visits = np.zeros(int(cells.max()) + 1, dtype=np.int64)
    for k in range(cells.shape[1]):
        visits[np.unique(cells[:, k])] += 1
    return int((visits * (visits - 1) // 2).sum())


def plan_cost(cells: np.ndarray) -> tuple[int, int]:
    """What `refine` lowers, in this order: the makespan (a plan executed in lockstep arrives
    then, `stsf.heuristics.lockstep`) and the sum of costs."""
    return len(cells) - 1, sum_of_costs(cells)


def sum_of_costs(cells: np.ndarray) -> int:
    """Timesteps until each agent last arrives at its goal, summed."""
    total = 0
    for k in range(cells.shape[1]):
        away = np.flatnonzero(cells[:, k] != cells[-1, k])
        total += int(away[-1]) + 1 if len(away) else 0
    return total


def _order(priority: list[float]) -> list[int]:
    return sorted(range(len(priority)), key=lambda k: -priority[k])


def _cells(node: _Node) -> np.ndarray:
    configs = []
    walk: _Node | None = node
    while walk is not None:
        configs.append(walk.config)
        walk = walk.parent
    return np.array(configs[::-1], dtype=np.int64)


def plan_path(cells: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """(polyline, arc length per timestep) of one agent's cells (T + 1, 2): waits dropped,
    collinear points merged (points where the step changes, reversals included)."""
    moved = np.r_[True, np.any(cells[1:] != cells[:-1], axis=1)]
    distinct = cells[moved]
    index = np.cumsum(moved) - 1  # distinct position of every timestep
    step = np.diff(distinct, axis=0)
    length = np.r_[0.0, np.cumsum(np.hypot(step[:, 0], step[:, 1]))] * cell
    keep = np.r_[True, np.any(step[1:] != step[:-1], axis=1), True]
    return (distinct[keep] + 0.5) * cell, length[index]


def check_plan_moves(free: np.ndarray, cells: np.ndarray) -> str:
    """'' when every step of a plan ((T + 1, N) flat cells) keeps to free cells, moves to a
    4-neighbour or waits, puts no two agents in one cell and swaps no two; else what breaks."""
    height, width = free.shape
    flat = free.ravel()
    if not flat[cells].all():
        return "a cell is blocked"
    for t in range(1, len(cells)):
        a, b = cells[t - 1], cells[t]
        dx = np.abs(a % width - b % width)
        dy = np.abs(a // width - b // width)
        if np.any(dx + dy > 1):
            return f"step {t}: a move longer than one cell"
        if len(np.unique(b)) < len(b):
            return f"step {t}: two agents in one cell"
        where = {int(c): k for k, c in enumerate(a)}
        for k in range(len(b)):
            j = where.get(int(b[k]))
            if j is not None and j != k and b[j] == a[k]:
                return f"step {t}: agents {min(j, k)} and {max(j, k)} swap"
    return ""
