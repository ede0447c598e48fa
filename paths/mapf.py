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

Both run compiled (numba, `@njit(cache=True)`) over dense arrays of the free cells' graph
(`FreeGraph`): the search keeps its configurations, priorities and orders in (nodes, agents)
int32 arrays, its lazy constraints in a pool of rows, the explored configurations in an
open-addressing hash table, and PIBT's priority inheritance runs on an explicit stack (no
recursion: a chain of 10,000 pushed agents is as deep as that). Ties are broken by a
Park-Miller generator in integer arithmetic, so a run is the same compiled or under
NUMBA_DISABLE_JIT=1 (where the kernels run as ordinary, slow, Python).

Memory. The goal distances are one breadth-first search per goal over the free cells
(`DistanceTable`, compiled): (agents, free cells) uint16 (int32 on graphs of 65,535 cells or
more), 2 bytes per agent and cell: 10,000 agents on warehouse-20-40-10-2-2 (38,756 free cells)
take 0.78 GB, where the float64 table over all 55,760 cells took 4.5 GB. Every search node holds
12 bytes per agent. `memory_limit` bounds both: a table above it is refused (ValueError, before
anything is allocated), and a search whose nodes would pass it stops without a plan.

The refinement (`refine`, MAPF-LNS) replans groups by a compiled space-time A* over dense
arrays (the reservation table, (timesteps, free cells) int32, zero where empty, and
per-search scratch); what it does per group in Python is O(agents) numpy work. A search looks
only for a path the group could keep (within the makespan, and within the steps the group's
old paths leave when the makespan cannot drop) and gives up after min(16 per cell of the grid,
160 per timestep of the makespan) expansions, so a group's cost follows its agents' paths, not
the map's area.
"""

from __future__ import annotations

import heapq
import math
import random
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit, types

NEVER = np.iinfo(np.int64).max  # the arrival of a cell that is nobody's goal
# A refinement's space-time search gives up after this many expansions per cell of the grid: at 4
# the agent that arrives last often found no path in a crowded room (room-32-32-4 at 200 agents,
# scenario 3: stuck at a makespan of 102-110 on two seeds out of five; at 16, 73-75).
EXPANSIONS_PER_CELL = 16
# ... and after this many per timestep of its horizon, where that is fewer: on large maps a
# search that cannot find a path swept 16 expansions per cell first (warehouse-20-40-10-2-2 at
# 10,000 agents: 1.4 s a search, most of a refinement's time). 160 per timestep is the cap
# above on room-32-32-4 at 200 agents (makespan ~100, 1,024 cells).
EXPANSIONS_PER_STEP = 160
# What `lacam` may hold by default: its goal-distance table and its search nodes (a sixth of
# this machine's 24 GiB; 10,000 agents on warehouse-20-40-10-2-2 need 0.78 GB of table and
# 0.12 MB per node).
MEMORY_LIMIT = 4 << 30
# Search nodes allocated at first (at most 4 MB of configurations; the arrays double as needed).
FIRST_NODES = 4096


# ----------------------------------------------------------------------------- graph, distances

_I32 = types.int32[::1]
_I64 = types.int64[::1]
_I32_2D = types.int32[:, ::1]
_I64_2D = types.int64[:, ::1]
_DIST_TYPES = (types.uint16[:, ::1], types.int32[:, ::1])


@dataclass(frozen=True)
class FreeGraph:
    """The 4-connected graph of a grid's free cells: vertex v is flat cell `cell[v]` (y * width
    + x), `vertex[c]` the vertex of flat cell c (-1: blocked); neighbours in CSR form, each
    vertex's in the order +x, -x, +y, -y."""

    width: int
    cell: np.ndarray  # (V,) int64
    vertex: np.ndarray  # (height * width,) int32
    indptr: np.ndarray  # (V + 1,) int32
    indices: np.ndarray  # (edges,) int32

    @classmethod
    def of(cls, free: np.ndarray) -> FreeGraph:
        free = np.asarray(free, dtype=bool)
        height, width = free.shape
        cell = np.flatnonzero(free.ravel()).astype(np.int64)
        vertex = np.full(free.size, -1, dtype=np.int32)
        vertex[cell] = np.arange(len(cell), dtype=np.int32)
        x, y = cell % width, cell // width
        columns = []
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            xx, yy = x + dx, y + dy
            inside = (xx >= 0) & (xx < width) & (yy >= 0) & (yy < height)
            nb = np.full(len(cell), -1, dtype=np.int32)
            nb[inside] = vertex[(yy * width + xx)[inside]]
            columns.append(nb)
        nbs = np.column_stack(columns) if len(cell) else np.zeros((0, 4), np.int32)
        indptr = np.r_[0, np.cumsum((nbs >= 0).sum(axis=1))].astype(np.int32)
        return cls(width, cell, vertex, indptr, np.ascontiguousarray(nbs[nbs >= 0]))

    @property
    def size(self) -> int:
        return len(self.cell)

    def vertices(self, cells: Sequence[int] | np.ndarray) -> np.ndarray:
        """The vertices of flat cells, int32 (-1 for a blocked cell)."""
        return self.vertex[np.asarray(cells, dtype=np.int64)]


def distance_dtype(vertices: int) -> type:
    """The dtype of a goal-distance table on a graph of `vertices` vertices: uint16 while every
    distance (at most vertices - 1) and the mark of an unreachable vertex fit."""
    return np.uint16 if vertices < np.iinfo(np.uint16).max else np.int32


def distance_table_bytes(agents: int, vertices: int) -> int:
    """Bytes of the goal-distance table of `agents` agents on a graph of `vertices` vertices."""
    return agents * vertices * np.dtype(distance_dtype(vertices)).itemsize


class TableTooLarge(MemoryError):
    """The goal-distance table would not fit in the memory limit: refused before it is made."""


@dataclass(frozen=True)
class DistanceTable:
    """Steps from every vertex of a `FreeGraph` to each agent's goal: `rows[k, v]`,
    `far` where the goal cannot be reached (one breadth-first search per goal, compiled)."""

    rows: np.ndarray  # (agents, V) uint16 or int32
    far: int

    @classmethod
    def of(
        cls, graph: FreeGraph, goals: np.ndarray, memory_limit: int = MEMORY_LIMIT
    ) -> DistanceTable:
        """The table for goal vertices `goals`; `TableTooLarge` when it would take more than
        `memory_limit` bytes (nothing allocated)."""
        need = distance_table_bytes(len(goals), graph.size)
        if need > memory_limit:
            raise TableTooLarge(
                f"the goal-distance table of {len(goals)} agents x {graph.size} free cells "
                f"needs {_size(need)}, above the memory limit of {_size(memory_limit)}"
            )
        dtype = distance_dtype(graph.size)
        rows = np.empty((len(goals), graph.size), dtype=dtype)
        far = int(np.iinfo(dtype).max)
        _bfs_rows(graph.indptr, graph.indices, np.asarray(goals, dtype=np.int32), rows, far)
        return cls(rows, far)


def _size(nbytes: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= scale:
            return f"{nbytes / scale:.2f} {unit}"
    return f"{nbytes} bytes"


# One search per goal, in the run's one thread (DESIGN §10: every run is single-threaded, so
# that its R_C is comparable with the peers' and with the other planners').
@njit([types.void(_I32, _I32, _I32, d, types.int64) for d in _DIST_TYPES], cache=True)
def _bfs_rows(indptr, indices, goals, rows, far):
    """rows[k]: breadth-first distances from goals[k] (far where unreachable)."""
    for k in range(len(goals)):
        queue = np.empty(rows.shape[1], dtype=np.int32)
        row = rows[k]
        row[:] = far
        row[goals[k]] = 0
        queue[0] = goals[k]
        head, tail = 0, 1
        while head < tail:
            v = queue[head]
            head += 1
            d = np.int64(row[v]) + 1
            for e in range(indptr[v], indptr[v + 1]):
                u = indices[e]
                if row[u] == far:
                    row[u] = d
                    queue[tail] = u
                    tail += 1


# ----------------------------------------------------------------------------- PIBT

# Rows of the per-agent scratch of PIBT ((5, agents) int32): the next vertex (-1: undecided),
# the candidate being tried, the number of candidates, the swap partner (-1: none), and the
# explicit stack of priority inheritance.
_NEXT, _TRYING, _CHOICES, _PARTNER, _FRAMES = range(5)
# Rows of the per-vertex scratch ((2, V) int32): the agent there now, the one that reserved it.
_NOW, _TAKEN = range(2)
_MODULUS = 2147483647  # Park-Miller: x -> 48271 x mod (2^31 - 1), exact in int64
_TIE = 2147483648  # a candidate's key: its distance * _TIE + a random tie-breaker


@njit(cache=True)
def _draw(counters):
    """The next number of the search's Park-Miller generator (its state: counters[_RNG])."""
    x = (counters[_RNG] * 48271) % _MODULUS
    counters[_RNG] = x
    return x


@njit(cache=True)
def _exits(cell, behind, goals, indptr, indices, now):
    """(ways on from `cell` other than `behind` and dead ends whose agent is at its goal there,
    the last such way)."""
    ways = 0
    last = -1
    for e in range(indptr[cell], indptr[cell + 1]):
        u = indices[e]
        if u == behind:
            continue
        k = now[u]
        if indptr[u + 1] - indptr[u] == 1 and k >= 0 and goals[k] == u:
            continue
        ways += 1
        last = u
    return ways, last


@njit(cache=True)
def _swap_required(pusher, puller, v_pusher, v_puller, goals, indptr, indices, dist, now):
    """Whether the pusher, walking towards its goal through the puller's cell, meets no branch
    where the two could pass before the puller would have to move away from its own goal."""
    while dist[pusher, v_puller] < dist[pusher, v_pusher]:
        ways, onward = _exits(v_puller, v_pusher, goals, indptr, indices, now)
        if ways >= 2:
            return False  # they can pass at v_puller
        if ways <= 0:
            break
        v_pusher, v_puller = v_puller, onward
    return dist[puller, v_pusher] < dist[puller, v_puller] and (
        dist[pusher, v_pusher] == 0 or dist[pusher, v_puller] < dist[pusher, v_pusher]
    )


@njit(cache=True)
def _swap_possible(v_pusher, v_puller, goals, indptr, indices, now):
    """Whether backing up from `v_puller` away from `v_pusher` reaches a branch."""
    origin = v_pusher
    for _ in range(len(now)):  # each vertex at most once
        if v_puller == origin:
            return False
        ways, onward = _exits(v_puller, v_pusher, goals, indptr, indices, now)
        if ways >= 2:
            return True
        if ways <= 0:
            return False
        v_pusher, v_puller = v_puller, onward
    return False


@njit(cache=True)
def _swap_partner(i, best, config, goals, indptr, indices, dist, now, nxt):
    """The agent that `i` should pull along while stepping back (LaCAM*'s swap, as LaCAM3 has
    it: two agents that must pass each other in a corridor back up together to the next cell
    with a third way out, where one steps aside), or -1."""
    here = config[i]
    j = now[best]
    if (
        j >= 0
        and j != i
        and nxt[j] < 0
        and _swap_required(i, j, here, config[j], goals, indptr, indices, dist, now)
        and _swap_possible(config[j], here, goals, indptr, indices, now)
    ):
        return j
    if best != here:  # clearing the way: an agent behind i must get past it
        for e in range(indptr[here], indptr[here + 1]):
            k = now[indices[e]]
            if (
                k >= 0
                and best != config[k]
                and _swap_required(k, i, here, best, goals, indptr, indices, dist, now)
                and _swap_possible(best, here, goals, indptr, indices, now)
            ):
                return k
    return -1


@njit(cache=True)
def _candidates(i, config, pibt):
    """Agent i's next vertices in the order PIBT tries them: closest to its goal first, ties at
    random; reversed when it pulls a swap partner along. `pibt`: what PIBT reads and writes
    (`_lacam_steps` makes it)."""
    goals, indptr, indices, dist, agents, cells, choice, key, counters, swap = pibt
    here = config[i]
    m = 0
    for e in range(indptr[here], indptr[here + 1]):
        choice[i, m] = indices[e]
        m += 1
    choice[i, m] = here
    m += 1
    for a in range(m):
        key[a] = np.int64(dist[i, choice[i, a]]) * _TIE + _draw(counters)
    for a in range(1, m):  # insertion sort of at most 5
        b = a
        while b > 0 and key[b - 1] > key[b]:
            key[b - 1], key[b] = key[b], key[b - 1]
            choice[i, b - 1], choice[i, b] = choice[i, b], choice[i, b - 1]
            b -= 1
    agents[_CHOICES, i] = m
    agents[_TRYING, i] = 0
    agents[_PARTNER, i] = -1
    if swap:
        partner = _swap_partner(
            i, choice[i, 0], config, goals, indptr, indices, dist, cells[_NOW], agents[_NEXT]
        )
        if partner >= 0:
            agents[_PARTNER, i] = partner
            for a in range(m // 2):
                choice[i, a], choice[i, m - 1 - a] = choice[i, m - 1 - a], choice[i, a]


@njit(cache=True)
def _pull_partner(i, here, agents, taken):
    """After i took its first choice: its swap partner (if any, undecided) follows into `here`."""
    partner = agents[_PARTNER, i]
    if agents[_TRYING, i] == 0 and partner >= 0 and agents[_NEXT, partner] < 0 and taken[here] < 0:
        agents[_NEXT, partner] = here
        taken[here] = partner


@njit(cache=True)
def _pibt(root, config, pibt):
    """PIBT's step for agent `root` (and every agent it pushes): whether it found a next vertex.
    Priority inheritance runs on the explicit stack agents[_FRAMES]: an agent in the way of the
    one on top is pushed and decides first; if it cannot move, the one on top tries its next
    candidate, and an agent out of candidates stays (and the agent that reserved its vertex
    tries another)."""
    agents, cells, choice = pibt[4], pibt[5], pibt[6]  # as `_lacam_steps` makes it
    nxt, trying, frames = agents[_NEXT], agents[_TRYING], agents[_FRAMES]
    now, taken = cells[_NOW], cells[_TAKEN]
    depth = 0
    frames[0] = root
    result = False
    pushed = True  # the top frame is new: its candidates are still to be drawn
    returned = False  # the frame above the top one just finished with `result`
    while depth >= 0:
        i = frames[depth]
        here = config[i]
        if pushed:
            _candidates(i, config, pibt)
        elif returned:
            returned = False
            if result:  # the pushed agent moved: i keeps the vertex it reserved
                _pull_partner(i, here, agents, taken)
                depth -= 1
                returned = True
                continue
            trying[i] += 1
        pushed = False
        result = False
        while trying[i] < agents[_CHOICES, i]:
            u = choice[i, trying[i]]
            j = now[u]
            if taken[u] >= 0 or (j >= 0 and j != i and nxt[j] == here):
                trying[i] += 1  # reserved, or a swap with an agent that already moved
                continue
            taken[u] = i
            nxt[i] = u
            if j >= 0 and j != i and nxt[j] < 0:
                depth += 1
                frames[depth] = j
                pushed = True
            else:
                result = True
            break
        if pushed:
            continue
        if result:
            _pull_partner(i, here, agents, taken)
        else:
            taken[here] = i
            nxt[i] = here
        depth -= 1
        returned = True
    return result


@njit(cache=True)
def _successor(config, order, c, pool, pibt):
    """PIBT's next configuration (in agents[_NEXT]) from `config` with the agents fixed by
    constraint c and its ancestors: whether there is one."""
    n = len(config)
    agents, cells = pibt[4], pibt[5]  # as `_lacam_steps` makes it
    nxt, now, taken = agents[_NEXT], cells[_NOW], cells[_TAKEN]
    for k in range(n):
        nxt[k] = -1
        now[config[k]] = k
    ok = True
    walk = c
    while ok and pool[walk, _WHO] >= 0:
        who, where = pool[walk, _WHO], pool[walk, _WHERE]
        if taken[where] >= 0:
            ok = False
        else:
            nxt[who] = where
            taken[where] = who
        walk = pool[walk, _UP]
    walk = c
    while ok and pool[walk, _WHO] >= 0:  # no two fixed agents swap
        who, where = pool[walk, _WHO], pool[walk, _WHERE]
        k = now[where]
        if k >= 0 and k != who and nxt[k] == config[who]:
            ok = False
        walk = pool[walk, _UP]
    for rank in range(n):
        if not ok:
            break
        i = order[rank]
        if nxt[i] < 0 and not _pibt(i, config, pibt):
            ok = False
    for k in range(n):
        now[config[k]] = -1
        if nxt[k] >= 0:
            taken[nxt[k]] = -1
    return ok


# ----------------------------------------------------------------------------- LaCAM

# Columns of a search node's row in `meta` ((nodes, 5) int64): its parent node, the first and
# last of its queued constraints (-1: none), how many agents are away from their goals, and
# the hash of its configuration.
_PARENT, _HEAD, _TAIL, _AWAY, _HASH = range(5)
# Columns of a constraint's row in `pool` ((constraints, 5) int64): the constraint it extends
# (-1: a node's root, which fixes nobody), the agent it fixes and the vertex, how many agents
# the chain to the root fixes, and the next constraint in its node's queue (-1: the last).
_UP, _WHO, _WHERE, _DEPTH, _QUEUED = range(5)
# Entries of `counters` (int64): nodes stored, constraints stored, the depth-first stack's
# size, PIBT calls, the random state, the node found.
_NODES, _CONSTRAINTS, _STACK, _CALLS, _RNG, _FOUND = range(6)
# What `_lacam_steps` stopped at.
FOUND, EXHAUSTED, FULL, PAUSED = range(4)


@njit(cache=True)
def _config_hash(config):
    """A 62-bit hash of a configuration (two polynomial hashes, exact in int64)."""
    a = np.int64(0)
    b = np.int64(0)
    for k in range(len(config)):
        c = np.int64(config[k]) + 1
        a = (a * 1000003 + c) % _MODULUS
        b = (b * 998244353 + c) % 2147483629
    return a * 2147483648 + b


@njit(cache=True)
def _slot(table, key):
    return (key ^ (key >> 31)) & (len(table) - 1)


@njit(cache=True)
def _lookup(table, meta, configs, key, config):
    """The node whose configuration is `config` (hash `key`), or -1."""
    s = _slot(table, key)
    while table[s] >= 0:
        node = table[s]
        if meta[node, _HASH] == key:
            same = True
            for k in range(len(config)):
                if configs[node, k] != config[k]:
                    same = False
                    break
            if same:
                return node
        s = (s + 1) & (len(table) - 1)
    return -1


@njit(cache=True)
def _insert(table, key, node):
    s = _slot(table, key)
    while table[s] >= 0:
        s = (s + 1) & (len(table) - 1)
    table[s] = node


@njit(types.void(_I64, _I64_2D, types.int64), cache=True)
def _rehash(table, meta, count):
    """The hash table anew for nodes 0 .. count - 1 (after it grew)."""
    table[:] = -1
    for node in range(count):
        _insert(table, meta[node, _HASH], node)


@njit(cache=True)
def _add_node(parent, config, configs, orders, elapsed, meta, pool, table, counters, goals, d0):
    """A new search node with `config`, child of `parent` (-1: the root): its priorities (the
    timesteps each agent has been away from its goal, ties by its distance at the start), its
    order, and its root constraint queued."""
    node = counters[_NODES]
    n = configs.shape[1]
    keys = np.empty(n, dtype=np.int64)
    away = 0
    for k in range(n):
        configs[node, k] = config[k]
        waited = 0
        if parent >= 0 and configs[parent, k] != goals[k]:
            waited = elapsed[parent, k] + 1
        elapsed[node, k] = waited
        keys[k] = -(np.int64(waited) * 2147483648 + d0[k])
        if config[k] != goals[k]:
            away += 1
    order = np.argsort(keys, kind="mergesort")
    for k in range(n):
        orders[node, k] = order[k]
    root = counters[_CONSTRAINTS]
    pool[root, _UP] = -1
    pool[root, _WHO] = -1
    pool[root, _WHERE] = -1
    pool[root, _DEPTH] = 0
    pool[root, _QUEUED] = -1
    counters[_CONSTRAINTS] = root + 1
    key = _config_hash(config)
    meta[node, _PARENT] = parent
    meta[node, _HEAD] = root
    meta[node, _TAIL] = root
    meta[node, _AWAY] = away
    meta[node, _HASH] = key
    _insert(table, key, node)
    counters[_NODES] = node + 1
    return node


@njit(cache=True)
def _branch(node, c, who, here, meta, pool, counters, indptr, indices):
    """Queue at `node` the constraints that extend c by agent `who`'s next vertex: each of
    `here` and its neighbours, in random order."""
    first = counters[_CONSTRAINTS]
    m = indptr[here + 1] - indptr[here] + 1
    for a in range(m):
        r = first + a
        pool[r, _UP] = c
        pool[r, _WHO] = who
        pool[r, _WHERE] = here if a == 0 else indices[indptr[here] + a - 1]
        pool[r, _DEPTH] = pool[c, _DEPTH] + 1
        pool[r, _QUEUED] = r + 1 if a < m - 1 else -1
    for a in range(m - 1, 0, -1):
        b = first + _draw(counters) % (a + 1)
        pool[first + a, _WHERE], pool[b, _WHERE] = pool[b, _WHERE], pool[first + a, _WHERE]
    if meta[node, _TAIL] >= 0:
        pool[meta[node, _TAIL], _QUEUED] = first
    else:
        meta[node, _HEAD] = first
    meta[node, _TAIL] = first + m - 1
    counters[_CONSTRAINTS] = first + m


_SEARCH_ARGS = (
    _I32_2D,  # configs
    _I32_2D,  # orders
    _I32_2D,  # elapsed
    _I64_2D,  # meta
    _I64_2D,  # pool
    _I64,  # stack
    _I64,  # table
    _I64,  # counters
    _I32,  # goals
    _I32,  # d0
    _I32,  # indptr
    _I32,  # indices
)


@njit(
    [
        types.int64(*_SEARCH_ARGS, d, _I32_2D, _I32_2D, _I32_2D, _I64, types.boolean, types.int64)
        for d in _DIST_TYPES
    ],
    cache=True,
)
def _lacam_steps(
    configs,
    orders,
    elapsed,
    meta,
    pool,
    stack,
    table,
    counters,
    goals,
    d0,
    indptr,
    indices,
    dist,
    agents,
    cells,
    choice,
    key,
    swap,
    calls,
):
    """LaCAM's depth-first search for at most `calls` PIBT calls: FOUND (the node in
    counters[_FOUND]), EXHAUSTED (no plan exists), FULL (an array must grow first) or PAUSED.
    Each step is whole, so the caller can grow the arrays or stop between two calls."""
    n = configs.shape[1]
    # what PIBT reads (the graph, the goals and their distances) and writes (its scratch)
    pibt = (goals, indptr, indices, dist, agents, cells, choice, key, counters, swap)
    while calls > 0:
        top = counters[_STACK]
        if top == 0:
            return EXHAUSTED
        if (
            counters[_NODES] + 1 > configs.shape[0]
            or counters[_CONSTRAINTS] + 7 > pool.shape[0]
            or top + 1 > len(stack)
            or 2 * (counters[_NODES] + 1) > len(table)
        ):
            return FULL
        node = stack[top - 1]
        if meta[node, _AWAY] == 0:
            counters[_FOUND] = node
            return FOUND
        c = meta[node, _HEAD]
        if c < 0:  # every constraint of this node tried
            counters[_STACK] = top - 1
            continue
        meta[node, _HEAD] = pool[c, _QUEUED]
        if meta[node, _HEAD] < 0:
            meta[node, _TAIL] = -1
        depth = pool[c, _DEPTH]
        if depth < n:  # expand lazily: one more agent's next vertex fixed
            who = orders[node, depth]
            _branch(node, c, who, configs[node, who], meta, pool, counters, indptr, indices)
        calls -= 1
        counters[_CALLS] += 1
        config = configs[node]
        if not _successor(config, orders[node], c, pool, pibt):
            continue
        nxt = agents[_NEXT]
        known = _lookup(table, meta, configs, _config_hash(nxt), nxt)
        if known < 0:
            known = _add_node(
                node, nxt, configs, orders, elapsed, meta, pool, table, counters, goals, d0
            )
        stack[top] = known  # a known one is revisited (LaCAM*'s re-insertion), not skipped
        counters[_STACK] = top + 1
    return PAUSED


@njit(types.void(*_SEARCH_ARGS[:-2], _I32), cache=True)
def _lacam_root(configs, orders, elapsed, meta, pool, stack, table, counters, goals, d0, starts):
    """The search's first node (the starts), on the stack."""
    stack[0] = _add_node(
        -1, starts, configs, orders, elapsed, meta, pool, table, counters, goals, d0
    )
    counters[_STACK] = 1


@dataclass
class DiscretePlan:
    """A discrete plan: `cells[t, k]` is agent k's flat cell at timestep t."""

    cells: np.ndarray  # (T + 1, N) int64
    nodes: int  # configurations LaCAM generated (PIBT calls)
    seconds: float
    groups: int = 0  # groups `refine` replanned
    # LaCAM's goal distances, for `refine` to reuse (it drops them: 0.78 GB at 10,000 agents)
    distances: DistanceTable | None = field(default=None, repr=False, compare=False)

    @property
    def makespan(self) -> int:
        return len(self.cells) - 1


class _Search:
    """LaCAM's arrays (see `_lacam_steps`), grown by doubling while they fit `memory_limit`
    bytes together with the distance table."""

    def __init__(self, graph: FreeGraph, table: DistanceTable, starts, goals, seed: int) -> None:
        n = len(starts)
        nodes = max(16, min(FIRST_NODES, (1 << 20) // max(n, 1)))
        self.configs = np.empty((nodes, n), dtype=np.int32)
        self.orders = np.empty((nodes, n), dtype=np.int32)
        self.elapsed = np.empty((nodes, n), dtype=np.int32)
        self.meta = np.empty((nodes, 5), dtype=np.int64)
        self.pool = np.empty((8 * nodes, 5), dtype=np.int64)
        self.stack = np.empty(2 * nodes, dtype=np.int64)
        self.table = np.full(1 << (4 * nodes - 1).bit_length(), -1, dtype=np.int64)  # a power of 2
        self.counters = np.zeros(6, dtype=np.int64)
        self.counters[_RNG] = seed % (_MODULUS - 1) + 1
        self.goals, self.graph, self.dist = goals, graph, table.rows
        self.d0 = table.rows[np.arange(n), starts].astype(np.int32)
        self.agents = np.full((5, n), -1, dtype=np.int32)
        self.cells = np.full((2, graph.size), -1, dtype=np.int32)
        self.choice = np.empty((n, 5), dtype=np.int32)
        self.key = np.empty(5, dtype=np.int64)
        _lacam_root(*self._arrays()[:10], starts)

    def _arrays(self) -> tuple:
        return (
            self.configs, self.orders, self.elapsed, self.meta, self.pool, self.stack,
            self.table, self.counters, self.goals, self.d0, self.graph.indptr, self.graph.indices,
        )  # fmt: skip

    def steps(self, calls: int, swap: bool) -> int:
        return int(
            _lacam_steps(
                *self._arrays(),
                self.dist,
                self.agents,
                self.cells,
                self.choice,
                self.key,
                swap,
                calls,
            )  # fmt: skip
        )

    def nbytes(self) -> int:
        held = (self.configs, self.orders, self.elapsed, self.meta, self.pool, self.stack)
        return sum(a.nbytes for a in held) + self.table.nbytes + self.dist.nbytes

    def grow(self, memory_limit: int) -> bool:
        """Double the arrays that are full; False when that would pass `memory_limit`."""
        used = int(self.counters[_NODES])
        full = []
        if used + 1 > len(self.configs):
            full += ["configs", "orders", "elapsed", "meta"]
        if self.counters[_CONSTRAINTS] + 7 > len(self.pool):
            full.append("pool")
        if self.counters[_STACK] + 1 > len(self.stack):
            full.append("stack")
        if 2 * (used + 1) > len(self.table):
            full.append("table")
        if self.nbytes() + sum(getattr(self, name).nbytes for name in full) > memory_limit:
            return False
        for name in full:
            if name == "table":
                self.table = np.full(2 * len(self.table), -1, dtype=np.int64)
                _rehash(self.table, self.meta, used)
            else:
                setattr(self, name, _doubled(getattr(self, name)))
        return True

    def cells_to(self, node: int) -> np.ndarray:
        """The plan's flat cells from the root to `node`, (T + 1, N) int64."""
        chain = []
        while node >= 0:
            chain.append(node)
            node = int(self.meta[node, _PARENT])
        return self.graph.cell[self.configs[chain[::-1]]]


def _doubled(a: np.ndarray) -> np.ndarray:
    grown = np.empty((2 * len(a), *a.shape[1:]), dtype=a.dtype)
    grown[: len(a)] = a
    return grown


def lacam(
    free: np.ndarray,
    starts: Sequence[int],
    goals: Sequence[int],
    seed: int = 0,
    max_nodes: int = 200_000,
    time_limit: float | None = None,
    swap: bool = True,
    memory_limit: int = MEMORY_LIMIT,
) -> DiscretePlan | None:
    """A discrete plan from `starts` to `goals` (flat cells of `free`, (height, width) bool), or
    None when none was found within `max_nodes` configurations, `time_limit` seconds or
    `memory_limit` bytes of search (or some goal is unreachable from its start). `swap`: PIBT
    with LaCAM*'s swap (LaCAM3's default). ValueError when the goal-distance table alone
    would pass `memory_limit`."""
    began = time.perf_counter()
    starts_, goals_ = np.asarray(starts, dtype=np.int64), np.asarray(goals, dtype=np.int64)
    n = len(starts_)
    if len(np.unique(starts_)) < n or len(np.unique(goals_)) < n:
        raise ValueError("starts and goals must be distinct cells")
    graph = FreeGraph.of(free)
    start_v, goal_v = graph.vertices(starts_), graph.vertices(goals_)
    if np.any(start_v < 0) or np.any(goal_v < 0):
        return None
    table = DistanceTable.of(graph, goal_v, memory_limit)
    if np.any(table.rows[np.arange(n), start_v] == table.far):
        return None
    search = _Search(graph, table, start_v, goal_v, seed)
    chunk = max(1, 1_000_000 // max(n, 1))  # PIBT calls between two looks at the clock
    while True:
        left = max_nodes - int(search.counters[_CALLS])
        status = search.steps(min(chunk, left), swap) if left > 0 else PAUSED
        if status == FOUND:
            cells = search.cells_to(int(search.counters[_FOUND]))
            calls = int(search.counters[_CALLS])
            return DiscretePlan(cells, calls, time.perf_counter() - began, distances=table)
        if status == EXHAUSTED or (status == FULL and not search.grow(memory_limit)):
            return None
        if left <= 0 or (time_limit is not None and time.perf_counter() - began > time_limit):
            return None


# ----------------------------------------------------------------------------- refinement


class _Reservations:
    """Who is where when, for every agent of a plan but the ones being replanned: 1 + the agent
    at each (timestep, vertex) (0: nobody; timesteps beyond the table are free), each goal held
    for ever from its agent's arrival, and the space-time searches' scratch arrays. Dense int32
    arrays, which the compiled search reads directly (a typed dict of the same entries made
    each search three times slower); zero where empty, so that a new one costs no writes."""

    def __init__(self, paths: list[np.ndarray], vertices: int) -> None:
        self.vertices = vertices
        longest = max(map(len, paths), default=1)
        self.at = np.zeros((longest, vertices), dtype=np.int32)
        self.parked = np.full(vertices, NEVER, dtype=np.int64)  # vertex -> its agent's arrival
        self.parent = np.empty(0, dtype=np.int32)  # per (t, vertex) of a search: its parent
        self.seen = np.empty(0, dtype=np.int32)  # per (t, vertex): the search that reached it
        self.searches = 0
        self.expanded = np.zeros(1, dtype=np.int64)  # states the searches expanded: their work
        for k, path in enumerate(paths):
            self.add(k, path)

    def add(self, k: int, path: np.ndarray) -> None:
        if len(path) > len(self.at):  # room for the longer path, and some more
            grown = np.zeros((2 * len(path), self.vertices), dtype=np.int32)
            grown[: len(self.at)] = self.at
            self.at = grown
        _reserve(self.at, path, k + 1)
        self.parked[path[-1]] = len(path) - 1

    def remove(self, path: np.ndarray) -> None:
        _reserve(self.at, path, 0)
        self.parked[path[-1]] = NEVER

    def visitors(self, path: np.ndarray) -> np.ndarray:
        """The agents whose paths share a vertex with `path` (it included, if reserved)."""
        seen = self.at[:, path].ravel()
        return np.unique(seen[seen > 0]) - 1

    def scratch(self, horizon: int) -> int:
        """A new search's id, the scratch arrays sized for `horizon` timesteps."""
        size = (horizon + 2) * self.vertices
        if len(self.seen) < size:
            self.parent = np.empty(size, dtype=np.int32)
            self.seen = np.zeros(size, dtype=np.int32)
            self.searches = 0
        self.searches += 1
        return self.searches


# The kernels compile (or load from numba's disk cache) when this module is imported, not inside
# a planner's R_C.
@njit(types.void(_I32_2D, _I32, types.int64), cache=True)
def _reserve(at, path, k):
    """Entry k at path[t] at every timestep t (1 + an agent; 0 releases those entries)."""
    for t in range(len(path)):
        at[t, path[t]] = k


@njit(
    _I32(
        types.int64,
        types.int64,
        _I32,
        _I32,
        _I64,
        _I32_2D,
        _I64,
        types.int64,
        types.int64,
        _I32,
        _I32,
        types.int64,
        _I64,
    ),  # fmt: skip
    cache=True,
)
def _space_time_search(
    start, goal, indptr, indices, h, at, parked, horizon, budget, parent, seen, search, spent
):
    """Kernel of `_space_time_path`: the vertices of the path, or an empty array. `parent`
    (the vertex a state was reached from) and `seen` are scratch arrays per (t, vertex) key;
    an entry counts only if `seen` holds `search`. spent[0] counts the states expanded."""
    vertices = len(h)
    steps = at.shape[0]
    free_after = -1  # the last timestep someone else is at the goal
    for t in range(steps - 1, -1, -1):  # the whole table, whatever the horizon
        if at[t, goal] > 0:
            free_after = t
            break
    if free_after >= horizon:  # the goal is not free again before the horizon
        return np.empty(0, dtype=np.int32)
    heap = [(max(h[start], free_after + 1), 0, start)]  # ties: the later state first
    seen[start] = search
    parent[start] = -1
    while len(heap) and budget > 0:
        budget -= 1
        spent[0] += 1
        _, negative_t, c = heapq.heappop(heap)
        t = -negative_t
        if c == goal and t > free_after:
            out = np.empty(t + 1, dtype=np.int32)
            v = c
            for step in range(t, -1, -1):
                out[step] = v
                v = parent[step * vertices + v]
            return out
        if t >= horizon:
            continue
        for j in range(indptr[c], indptr[c + 1] + 1):
            d = indices[j] if j < indptr[c + 1] else c  # the neighbours, then a wait
            key = (t + 1) * vertices + d
            if seen[key] == search or t + 1 >= parked[d]:
                continue
            if t + 1 < steps and at[t + 1, d] > 0:
                continue
            if d != c and t + 1 < steps:  # a swap with the agent coming the other way
                other = at[t, d]
                if other > 0 and at[t + 1, c] == other:
                    continue
            seen[key] = search
            parent[key] = c
            heapq.heappush(heap, (max(t + 1 + h[d], free_after + 1), -(t + 1), d))
    return np.empty(0, dtype=np.int32)


def _space_time_path(
    start: int,
    goal: int,
    graph: FreeGraph,
    h: np.ndarray,
    taken: _Reservations,
    horizon: int,
    budget: int,
) -> np.ndarray | None:
    """The shortest path (vertices) from `start` to `goal` among the reservations (A* over
    (timestep, vertex), waits allowed, no vertex or swap conflict, the goal reached once nobody
    passes it any more), or None within `horizon` timesteps or `budget` expansions (a search
    that fails would otherwise sweep the whole space-time up to the horizon). `h`: the
    distances to `goal`, int64."""
    search = taken.scratch(horizon)
    path = _space_time_search(
        start,
        goal,
        graph.indptr,
        graph.indices,
        h,
        taken.at,
        taken.parked,
        horizon,
        budget,
        taken.parent,
        taken.seen,
        search,
        taken.expanded,
    )
    return path if len(path) else None


def refine(
    free: np.ndarray,
    plan: DiscretePlan,
    time_limit: float,
    seed: int = 0,
    group: int = 8,
    rounds: int | None = None,
    work: int | None = None,
    pays: float | None = None,
    total_limit: float = math.inf,
    cpu_limit: float = math.inf,
) -> DiscretePlan:
    """A plan of lower `plan_cost` (its makespan, then its sum of costs): large-neighbourhood
    search (MAPF-LNS, Li et al., IJCAI 2021, as LaCAM3 refines its plans) that replans `group`
    agents at a time, one after another, by space-time A* against everyone else, and keeps the
    new paths when the cost drops. Half the groups start from an agent that arrives last
    (replanned first, so that it gets the room the others leave), the rest from one picked by
    its delay (steps over its own shortest path); each group adds agents that share cells with
    the first, then random ones. At most `rounds` groups and `work` expanded states of the
    searches (None: until `time_limit`, which stays a cap): a budget of work gives the same
    plan on a busy machine as on an idle one. With `pays` (timesteps), the search goes on past
    `work` in further chunks of `work` states while it pays (`_next_chunk_pays`), each chunk
    within `time_limit` seconds and `cpu_limit` seconds of this thread's CPU time (a cap that
    other processes' load does not move: at a load of 7 on two cores a 12 s wall cap ended
    room-32-32-4's refinement at 78-79 steps, where it reaches 63-66), all within
    `total_limit` seconds."""
    began = time.perf_counter()
    graph = FreeGraph.of(free)
    vertex_plan = graph.vertex[plan.cells]
    n = vertex_plan.shape[1]
    goals = vertex_plan[-1]
    table = plan.distances  # LaCAM's, if it came from there (the same goals)
    if table is None or table.rows.shape != (n, graph.size):
        table = DistanceTable.of(graph, goals, memory_limit=NEVER)
    dist = table.rows
    paths = _trimmed_paths(vertex_plan)
    lengths = np.array([len(p) for p in paths], dtype=np.int64)
    shortest = dist[np.arange(n), vertex_plan[0]].astype(np.int64)
    taken = _Reservations(paths, graph.size)
    rng = random.Random(seed)
    size = min(group, n)
    done = 0
    chunk_began, chunk_work, chunk_cost = began, 0, _plan_lengths_cost(lengths)
    chunk_cpu = time.thread_time()
    gains: list[tuple[int, int]] = []  # what each chunk of `work` cut: makespan, sum of costs
    while (
        time.perf_counter() - chunk_began < time_limit
        and time.perf_counter() - began < total_limit
        and time.thread_time() - chunk_cpu < cpu_limit
        and n > 1
    ):
        if rounds is not None and done >= rounds:
            break
        if work is not None and taken.expanded[0] - chunk_work >= work:
            cost = _plan_lengths_cost(lengths)
            gains.append((chunk_cost[0] - cost[0], chunk_cost[1] - cost[1]))
            if pays is None or not _next_chunk_pays(gains, pays):
                break
            chunk_began, chunk_work = time.perf_counter(), int(taken.expanded[0])
            chunk_cpu = time.thread_time()
            chunk_cost = cost
        done += 1
        first = _group_leader(lengths, shortest, rng)
        chosen = _group(first, taken.visitors(paths[first]), n, size, rng)
        old = {k: paths[k] for k in chosen}
        rest = int(np.delete(lengths, sorted(chosen)).max(initial=0))
        for k in chosen:
            taken.remove(paths[k])
        order = [first, *rng.sample(sorted(chosen - {first}), len(chosen) - 1)]
        new = _replanned(order, old, rest, goals, graph, dist, shortest, taken, free.size)
        if new is not None and _cost(new, rest) < _cost(old, rest):
            old = new
        for k in chosen:
            paths[k] = old[k]
            lengths[k] = len(old[k])
            taken.add(k, paths[k])
    cells = graph.cell[_padded(paths, int(lengths.max()))]
    seconds = plan.seconds + time.perf_counter() - began
    return DiscretePlan(cells, plan.nodes, seconds, plan.groups + done)


def _replanned(
    order: list[int],
    old: dict[int, np.ndarray],
    rest: int,
    goals: np.ndarray,
    graph: FreeGraph,
    dist: np.ndarray,
    shortest: np.ndarray,
    taken: _Reservations,
    cells: int,
) -> dict[int, np.ndarray] | None:
    """New paths for the agents of `order`, one after another against `taken` (the others'
    longest path is `rest` timesteps), or None once one is not found within the length the
    group could keep: none longer than the makespan, and, where the group cannot lower the
    makespan, within the steps its old paths leave (the new ones must sum to fewer). Searches
    for paths that could never be kept were most of a refinement's time at 10,000 agents.
    `cells`: the grid's, for a search's budget (EXPANSIONS_PER_CELL, EXPANSIONS_PER_STEP)."""
    longest = max(rest, *map(len, old.values()))
    budget = min(EXPANSIONS_PER_CELL * cells, EXPANSIONS_PER_STEP * longest)
    steps = None if max(map(len, old.values())) > rest else sum(map(len, old.values())) - 1
    least = {k: int(shortest[k]) + 1 for k in order}  # each path's fewest timesteps
    left = sum(least.values())
    new: dict[int, np.ndarray] = {}
    for k in order:
        left -= least[k]
        allowed = longest if steps is None else min(longest, steps - left)
        path = None
        if allowed >= least[k]:
            start, h = int(old[k][0]), dist[k].astype(np.int64)
            path = _space_time_path(start, int(goals[k]), graph, h, taken, allowed - 1, budget)
        if path is None:
            break
        new[k] = path
        taken.add(k, path)
        if steps is not None:
            steps -= len(path)
    for path in new.values():
        taken.remove(path)
    return new if len(new) == len(order) else None


def _group(first: int, near: np.ndarray, n: int, size: int, rng: random.Random) -> set[int]:
    """A refinement group: `first`, up to half of `size` agents drawn from `near` (those that
    share cells with it), then random agents."""
    others = [int(k) for k in near if k != first]
    rng.shuffle(others)
    chosen = {first, *others[: size // 2]}
    while len(chosen) < size:
        chosen.add(rng.randrange(n))
    return chosen


def _group_leader(lengths: np.ndarray, shortest: np.ndarray, rng: random.Random) -> int:
    """The agent a refinement group starts from: half the time one that arrives last, else one
    drawn with weight 1 + its delay (`lengths`: each path's timesteps, arrival included)."""
    if rng.random() < 0.5:
        return int(rng.choice(np.flatnonzero(lengths == lengths.max())))
    weights = np.cumsum(lengths - shortest)  # 1 + the delay of each
    return int(np.searchsorted(weights, rng.random() * weights[-1], side="right"))


def _next_chunk_pays(gains: list[tuple[int, int]], pays: float) -> bool:
    """The rt rule for another chunk of `refine` (`gains`: each chunk's cuts of the makespan
    and of the sum of costs). It costs `pays` timesteps of R_A (its nominal seconds) and is
    expected to cut the sum of costs by what the last two chunks did on average, which comes
    to makespan at the rate it did over all chunks so far. The makespan falls in bursts, the
    sum of costs steadily: on den520d at 3,000 agents chunks of 3 s cut the makespan by 25, 1,
    12, 4, 0, 1, 1, 3, 5, 0, 0, 0, 1, 28, 1, 11 timesteps (576 -> 483; LaCAM3's 60 s plan:
    488), and a mean of the last two makespan cuts stopped after the seventh, at 532. Chunks
    that cut nothing never pay, so the refinement ends."""
    makespan = sum(g for g, _ in gains)
    costs = sum(c for _, c in gains)
    recent = sum(c for _, c in gains[-2:]) / len(gains[-2:])
    if makespan <= 0 or costs <= 0 or recent <= 0:
        return False
    return makespan / costs * recent >= pays


def _plan_lengths_cost(lengths: np.ndarray) -> tuple[int, int]:
    """(makespan, sum of costs) of paths of these lengths (timesteps, arrival included)."""
    return int(lengths.max()), int(lengths.sum())


def _cost(paths: dict[int, np.ndarray], rest: int) -> tuple[int, int]:
    """What a group's paths make of `plan_cost`: the makespan (the others' longest path is
    `rest` timesteps) and the group's steps."""
    return max(rest, *map(len, paths.values())) - 1, sum(map(len, paths.values()))


def _arrivals(cells: np.ndarray) -> np.ndarray:
    """The timestep at which each agent of a plan ((T + 1, N)) last arrives at its goal."""
    away = cells != cells[-1]
    last = len(cells) - 1 - np.argmax(away[::-1], axis=0)  # the last timestep away
    return np.where(away.any(axis=0), last + 1, 0)


def _trimmed_paths(cells: np.ndarray) -> list[np.ndarray]:
    """Each agent's path up to its arrival (the waits at the goal after it dropped), int32."""
    arrive = _arrivals(cells)
    return [np.ascontiguousarray(cells[: a + 1, k], dtype=np.int32) for k, a in enumerate(arrive)]


def _padded(paths: list[np.ndarray], steps: int) -> np.ndarray:
    """(steps, N): each path, then its last vertex repeated."""
    out = np.empty((steps, len(paths)), dtype=np.int64)
    for k, p in enumerate(paths):
        out[: len(p), k] = p
        out[len(p) :, k] = p[-1]
    return out


def shared_cells(cells: np.ndarray) -> int:
    """Pairs of agents whose paths share a cell, summed over the cells: what the box model of a
    plan's paths grows with (every pair of traversals of a corridor conflicts along it)."""
    n = cells.shape[1]
    visits = np.unique(cells.astype(np.int64) * n + np.arange(n)) // n  # (cell, agent) once
    per_cell = np.bincount(visits)
    return int((per_cell * (per_cell - 1) // 2).sum())


def plan_cost(cells: np.ndarray) -> tuple[int, int]:
    """What `refine` lowers, in this order: the makespan (a plan executed in lockstep arrives
    then, `stsf.heuristics.lockstep`) and the sum of costs."""
    return len(cells) - 1, sum_of_costs(cells)


def sum_of_costs(cells: np.ndarray) -> int:
    """Timesteps until each agent last arrives at its goal, summed."""
    return int(_arrivals(cells).sum())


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
    n = cells.shape[1]
    occupant = np.full(flat.size, -1, dtype=np.int64)
    agents = np.arange(n)
    for t in range(1, len(cells)):
        a, b = cells[t - 1], cells[t]
        dx = np.abs(a % width - b % width)
        dy = np.abs(a // width - b // width)
        if np.any(dx + dy > 1):
            return f"step {t}: a move longer than one cell"
        if len(np.unique(b)) < len(b):
            return f"step {t}: two agents in one cell"
        occupant[a] = agents
        j = occupant[b]  # who was at agent k's next cell
        swapped = np.flatnonzero((j >= 0) & (j != agents) & (b[np.maximum(j, 0)] == a))
        occupant[a] = -1
        if len(swapped):
            k, j = int(swapped[0]), int(j[swapped[0]])
            return f"step {t}: agents {min(j, k)} and {max(j, k)} swap"
    return ""
