"""Space-time routing (stsf.paths.spacetime): SIPP routes are legal, respect every reservation,
and are as early as a brute-force search over (cell, time) on a fine time grid (where the search
need not wait for the goal to clear)."""

from __future__ import annotations

import heapq
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stsf.paths.grid import DX, DY, GridPlanner, path_length
from stsf.paths.spacetime import OwnedReservations, SpaceTimeGrid, TimedPath

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def scenes(draw, side=4):
    """A small map, a start/goal pair and up to three other robots' routes (found by SIPP one
    after another, so they are consistent), all on one grid."""
    free = np.array(draw(st.lists(st.booleans(), min_size=side * side, max_size=side * side)))
    free = free.reshape(side, side) | (np.arange(side * side).reshape(side, side) % 3 == 0)
    cells = np.flatnonzero(free.ravel())
    picks = draw(st.lists(st.sampled_from(cells.tolist()), min_size=2, max_size=8, unique=True))
    if len(picks) % 2:
        picks = picks[:-1]
    return free, picks


def legal(free: np.ndarray, path: TimedPath, vmax: float = 1.0) -> None:
    h, w = free.shape
    cells = path.cells
    assert free.ravel()[cells].all()
    for u, v, dep, arr in zip(
        cells[:-1], cells[1:], path.depart[:-1], path.arrive[1:], strict=True
    ):
        dx, dy = v % w - u % w, v // w - u // w
        assert max(abs(dx), abs(dy)) == 1
        if dx and dy:
            assert free[u // w, v % w] and free[v // w, u % w]  # no corner cutting
        move = math.hypot(dx, dy) / vmax
        assert math.isclose(arr - dep, move, abs_tol=1e-9)
    assert np.all(path.depart[:-1] >= path.arrive[:-1] - 1e-12)
    assert path.depart[-1] == math.inf


def move_blocks(grid: SpaceTimeGrid, u: int, v: int) -> list[tuple[str, int]]:
    """(table, block) a move must find clear: a diagonal its block's diagonal and edge use, an
    orthogonal move the diagonal use of the (up to) two blocks beside it."""
    w = grid.width
    ux, uy, vx, vy = u % w, u // w, v % w, v // w
    if ux != vx and uy != vy:
        block = min(uy, vy) * w + min(ux, vx)
        return [("diagonals", block), ("edges", block)]
    if uy == vy:
        beside = [(min(ux, vx), y) for y in (uy - 1, uy) if 0 <= y < grid.height - 1]
    else:
        beside = [(x, min(uy, vy)) for x in (ux - 1, ux) if 0 <= x < w - 1]
    return [("diagonals", y * w + x) for x, y in beside]


def clear_of(grid: SpaceTimeGrid, path: TimedPath, h: float) -> None:
    """Every presence of `path` avoids the reservations of its cells, every move those of the
    blocks beside it."""
    for k, c in enumerate(path.cells):
        lo = -math.inf if k == 0 else path.arrive[k] - h
        hi = path.depart[k] + h
        for rlo, rhi in grid.cells.intervals(int(c)):
            assert hi <= rlo + 1e-9 or rhi <= lo + 1e-9, (int(c), (lo, hi), (rlo, rhi))
    for k in range(len(path.cells) - 1):
        t0, t1 = path.depart[k], path.arrive[k + 1]
        for table, block in move_blocks(grid, int(path.cells[k]), int(path.cells[k + 1])):
            for rlo, rhi in getattr(grid, table).intervals(block):
                assert t1 <= rlo + 1e-9 or rhi <= t0 + 1e-9


def brute_force(grid: SpaceTimeGrid, start: int, goal: int, step: float, horizon: float) -> float:
    """Earliest arrival over (cell, time) states on a time grid of `step` seconds: waits of one
    step, moves rounded up to whole steps (a restriction of the continuous model, so never
    earlier than the true optimum)."""
    m_orth, m_diag, h = grid.move_times(1.0)
    w = grid.width

    def clear(c: int, lo: float, hi: float, table) -> bool:
        return all(hi <= a + 1e-12 or b <= lo + 1e-12 for a, b in table.intervals(c))

    def cell_clear(c: int, lo: float, hi: float) -> bool:
        if c != start and grid.hold[c] > lo:
            return False
        return clear(c, lo, hi, grid.cells)

    steps = {m: math.ceil(m / step - 1e-9) for m in (m_orth, m_diag)}
    limit = int(horizon / step)
    seen = set()
    heap = [(0, start)]
    while heap:
        k, c = heapq.heappop(heap)
        if (k, c) in seen or k > limit:
            continue
        seen.add((k, c))
        t = k * step
        if c == goal and cell_clear(c, t - h, math.inf):
            return t
        if cell_clear(c, t, t + step + h):
            heapq.heappush(heap, (k + 1, c))
        x, y = c % w, c // w
        for d in range(8):
            vx, vy = x + DX[d], y + DY[d]
            if not (0 <= vx < w and 0 <= vy < grid.height) or not grid.free2d[vy, vx]:
                continue
            diag = d >= 4
            if diag and not (grid.free2d[y, vx] and grid.free2d[vy, x]):
                continue
            m = m_diag if diag else m_orth
            t_arr = t + steps[m] * step
            v = vy * w + vx
            if not cell_clear(c, t, t + h) or not cell_clear(v, t_arr - h, t_arr + 1e-9):
                continue
            if not all(
                clear(block, t, t + m, getattr(grid, table))
                for table, block in move_blocks(grid, c, v)
            ):
                continue
            heapq.heappush(heap, (k + steps[m], v))
    return math.inf


def test_alone_the_route_is_a_shortest_path():
    free = np.ones((6, 7), dtype=bool)
    free[1:5, 3] = False
    grid = SpaceTimeGrid(free)
    planner = GridPlanner(free)
    for start, goal in ((0, 41), (14, 20), (36, 6)):
        path = grid.search(start, goal)
        shortest = path_length(planner.xy(planner.search(start, goal)[0]), 1.0)
        assert math.isclose(path.arrival, shortest, abs_tol=1e-9)
        legal(free, path)


@SETTINGS
@given(scenes())
def test_routes_are_legal_clear_and_earliest(scene):
    free, picks = scene
    grid = SpaceTimeGrid(free, pad=0.5)
    *others, start, goal = picks
    for a, b in zip(others[::2], others[1::2], strict=True):
        route = grid.search(a, b)
        if route is not None:
            legal(free, route)
            grid.reserve(route, 1.0)
    path = grid.search(start, goal, horizon=20.0)
    brute = brute_force(grid, start, goal, step=0.05, horizon=20.0)
    if path is None:
        assert brute == math.inf
        return
    legal(free, path)
    m_orth, _, h = grid.move_times(1.0)
    clear_of(grid, path, h)
    assert path.arrival >= grid.distances.from_cell(goal)[start] * m_orth - 1e-9
    # earliest where the search never waits for the goal to clear (its docstring): the goal's
    # last reservation ends before the robot could get there alone
    reserved = grid.cells.intervals(int(goal))
    park = reserved[-1][1] + h if reserved else 0.0
    if park <= grid.distances.from_cell(goal)[start] * m_orth:
        assert path.arrival <= brute + 1e-9


def test_a_crossing_robot_waits_for_the_padded_reservation():
    free = np.ones((3, 3), dtype=bool)
    grid = SpaceTimeGrid(free, pad=1.0)
    first = grid.search(3, 5)  # along the middle row, through the centre at t = 1
    grid.reserve(first, 1.0)
    second = grid.search(1, 7, forbidden=np.array([0, 2, 3, 5, 6, 8]))  # down the middle
    centre = list(second.cells).index(4)
    # the centre is held by the first robot during [1 - 0.5 - 1, 1 + 0.5 + 1] = [-0.5, 2.5]
    assert second.arrive[centre] - 0.5 >= 2.5 - 1e-9
    clear_of(grid, second, 0.5)


def test_a_diagonal_and_a_move_along_its_block_never_overlap():
    # 2 x 2 cells. A diagonal 0 -> 3 during [0, 1.41] and a move 3 -> 2 during [0, 1] share no
    # cell at once (the mover has left cell 3 before the diagonal gets near it), yet at t = 0.9
    # they are 0.38 cell apart, closer than two robots of radius 0.3: the block rules it out.
    free = np.ones((2, 2), dtype=bool)
    grid = SpaceTimeGrid(free, pad=0.0)
    diagonal = grid.search(0, 3)
    assert list(diagonal.cells) == [0, 3]
    assert list(grid.search(3, 2).cells) == [3, 2]  # alone, it goes at once
    grid.reserve(diagonal, 1.0)
    assert grid.search(3, 2) is None  # it cannot leave before the diagonal passes, nor wait
    grid.clear()
    grid.reserve(diagonal, 1.0)
    late = grid.search(1, 2, forbidden=np.array([0, 3]))  # the other diagonal: waits it out
    assert late is None or late.depart[0] >= diagonal.arrive[1] - 1e-9


def test_forbidden_cells_and_holds():
    free = np.ones((3, 5), dtype=bool)
    grid = SpaceTimeGrid(free)
    straight = grid.search(5, 9)
    assert list(straight.cells) == [5, 6, 7, 8, 9]
    around = grid.search(5, 9, forbidden=np.array([7]))
    assert 7 not in around.cells and around.arrival > straight.arrival
    grid.hold[7] = 10.0
    held = grid.search(5, 9, forbidden=np.array([2, 12]))
    assert held.arrive[list(held.cells).index(7)] - 0.5 >= 10.0


def test_restoring_saved_reservations_gives_the_same_searches():
    """`save` and `restore`: reservations made after the save are gone, those before stay, and
    the saved copy is not changed by what follows the restore."""
    free = np.ones((5, 5), dtype=bool)
    grid = SpaceTimeGrid(free, pad=0.5)
    grid.reserve(grid.search(5, 9), 1.0)  # along the second row
    saved = grid.save()
    before = grid.search(2, 22)  # down the middle column, across the reserved row
    grid.reserve(grid.search(10, 14), 1.0)  # the third row too
    blocked = grid.search(2, 22)
    assert blocked.arrival > before.arrival
    for _ in range(2):  # the copy is restored twice: the first restore left it as it was
        grid.restore(saved)
        again = grid.search(2, 22)
        assert np.array_equal(again.cells, before.cells)
        assert np.allclose(again.arrive, before.arrive)
        grid.reserve(grid.search(10, 14), 1.0)


@st.composite
def owned_routes(draw, side=5):
    """Timed walks of up to six owners on an open grid (any 8-connected moves) and two sets of
    owners: the table holds the first, then the second."""
    free = np.ones((side, side), dtype=bool)
    routes = []
    for _ in range(draw(st.integers(2, 6))):
        x, y = draw(st.integers(0, side - 1)), draw(st.integers(0, side - 1))
        cells, times = [y * side + x], [0.0]
        for dx, dy in draw(st.lists(st.sampled_from(list(zip(DX, DY, strict=True))), max_size=6)):
            if 0 <= x + dx < side and 0 <= y + dy < side:
                x, y = x + dx, y + dy
                cells.append(y * side + x)
                times.append(times[-1] + draw(st.sampled_from([1.0, 1.5, 2.5])))
        arrive = np.array(times)
        routes.append(TimedPath(np.array(cells), arrive, np.append(arrive[1:] - 0.5, np.inf)))
    owners = st.sets(st.integers(0, len(routes) - 1))
    return free, routes, draw(owners), draw(owners)


def table_rows(grid: SpaceTimeGrid) -> list[list[list[tuple[float, float]]]]:
    return [[t.intervals(c) for c in range(grid.free.size)] for t in grid._tables()]


@SETTINGS
@given(owned_routes())
def test_owned_reservations_change_to_the_table_of_their_routes(scene):
    """`OwnedReservations.reserve_only` changed in place from one set of owners to another
    gives the table of reserving the second set anew, and `add` the table with one more
    route."""
    free, routes, first, second = scene
    vmax, pad = np.ones(len(routes)), np.full(len(routes), 0.75)
    grid = SpaceTimeGrid(free, radius=0.45)
    owned = OwnedReservations(grid, vmax, pad)
    owned.REBUILD_SHARE = math.inf  # every change in place, however many owners change
    owned.reserve_only({o: routes[o] for o in first})
    owned.reserve_only({o: routes[o] for o in second})
    fresh = SpaceTimeGrid(free, radius=0.45)
    for o in sorted(second):
        fresh.reserve(routes[o], 1.0, pad=0.75)
    assert table_rows(grid) == table_rows(fresh)
    extra = next((o for o in range(len(routes)) if o not in second), None)
    if extra is not None:
        owned.add(extra, routes[extra])
        fresh.reserve(routes[extra], 1.0, pad=0.75)
        assert table_rows(grid) == table_rows(fresh)
        owned.reserve_only({o: routes[o] for o in first})
        again = SpaceTimeGrid(free, radius=0.45)
        for o in sorted(first):
            again.reserve(routes[o], 1.0, pad=0.75)
        assert table_rows(grid) == table_rows(again)
