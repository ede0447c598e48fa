"""Grid path planning (stsf.paths: grid, planning, repair): property tests on random small grids.

Checked against plain Dijkstra (scipy.sparse.csgraph) on the move graph: `shortest` paths are
shortest; `avoid-endpoints` paths avoid every endpoint contact when a route without any exists,
and are then exactly as long as the shortest such route.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from stsf.benchmarks.instances.mapimport import blocked_polygons
from stsf.benchmarks.instances.movingai import read_map, read_scenario, vendored_map
from stsf.paths import GridPlanner, cycle_components, path_length, plan_paths
from stsf.paths.grid import DX, DY, grid_move
from stsf.paths.repair import RepairState
from stsf.planners.precedence import PrecedenceGraph, endpoint_precedence_edges

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ----------------------------------------------------------------------------- helpers


def moves(free: np.ndarray):
    """Every legal move (u, v, dx, dy) of the map, u and v flat cell indices."""
    h, w = free.shape
    out = []
    for y in range(h):
        for x in range(w):
            if not free[y, x]:
                continue
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    vx, vy = x + dx, y + dy
                    if (dx, dy) == (0, 0) or not (0 <= vx < w and 0 <= vy < h):
                        continue
                    if not free[vy, vx]:
                        continue
                    if dx and dy and not (free[y, vx] and free[vy, x]):
                        continue
                    out.append((y * w + x, vy * w + vx, dx, dy))
    return out


def dijkstra_length(free, start, goal, allowed=None, cell=1.0) -> float:
    """Shortest path length start -> goal over the moves (those with allowed(u, v) True)."""
    h, w = free.shape
    rows, cols, cost = [], [], []
    for u, v, dx, dy in moves(free):
        if allowed is None or allowed(u, v):
            rows.append(u)
            cols.append(v)
            cost.append(math.sqrt(2.0) * cell if dx and dy else cell)
    graph = coo_matrix((cost, (rows, cols)), shape=(h * w, h * w)).tocsr()
    return float(dijkstra(graph, indices=start)[goal])


def seg_point_distance(p, a, b) -> float:
    p, a, b = (np.asarray(v, dtype=float) for v in (p, a, b))
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.hypot(*(p - (a + t * ab))))


@st.composite
def grid_problems(draw, max_agents=5):
    """A random small map and agents with distinct starts, distinct goals, each goal reachable
    and different from its start; radii in [0.1, 0.5] (cell 1)."""
    w = draw(st.integers(3, 9))
    h = draw(st.integers(2, 8))
    density = draw(st.sampled_from([0.0, 0.1, 0.2, 0.3]))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    free = rng.random((h, w)) >= density
    planner = GridPlanner(free)
    labels = planner.components()
    cells = np.flatnonzero(free)
    assume(len(cells) >= 4)
    k = draw(st.integers(1, max_agents))
    starts, goals = [], []
    for _ in range(k):
        options = [
            (s, g)
            for s in cells
            for g in cells
            if s != g and labels[s] == labels[g] and s not in starts and g not in goals
        ]
        if not options:
            break
        s, g = options[int(rng.integers(len(options)))]
        starts.append(int(s))
        goals.append(int(g))
    assume(starts)
    radii = rng.uniform(0.1, 0.5, len(starts)) if draw(st.booleans()) else np.full(len(starts), 0.3)
    return free, np.array(starts), np.array(goals), radii


def check_path(free, cells, points, start, goal, cell=1.0):
    h, w = free.shape
    xy = np.column_stack([cells % w, cells // w])
    assert cells[0] == start and cells[-1] == goal
    assert np.all(free[xy[:, 1], xy[:, 0]]), "the path enters a blocked cell"
    step = np.diff(xy, axis=0)
    assert np.all(np.abs(step).max(axis=1) == 1), "consecutive cells are not neighbours"
    for (x, y), (dx, dy) in zip(xy[:-1], step, strict=True):
        if dx and dy:
            assert free[y, x + dx] and free[y + dy, x], "the path cuts a corner"
    # the polyline: through the cell centres, collinear points merged
    sx, sy = start % w, start // w
    gx, gy = goal % w, goal // w
    np.testing.assert_allclose(points[0], [(sx + 0.5) * cell, (sy + 0.5) * cell])
    np.testing.assert_allclose(points[-1], [(gx + 0.5) * cell, (gy + 0.5) * cell])
    if len(points) > 2:
        d = np.diff(points, axis=0)
        cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
        same_way = (d[:-1] * d[1:]).sum(axis=1) > 0
        assert not np.any((np.abs(cross) < 1e-12) & same_way), "collinear points not merged"
    assert math.isclose(shapely.LineString(points).length, path_length(xy, cell), rel_tol=1e-12)
    octile = (
        max(abs(gx - sx), abs(gy - sy)) + (math.sqrt(2) - 1) * min(abs(gx - sx), abs(gy - sy))
    ) * cell
    assert path_length(xy, cell) >= octile - 1e-9


# ----------------------------------------------------------------------------- properties


@SETTINGS
@given(grid_problems())
def test_paths_are_legal_and_clear_of_obstacles(problem):
    free, starts, goals, radii = problem
    planner = GridPlanner(free)
    polygons = blocked_polygons(free)
    for mode in ("shortest", "avoid-endpoints"):
        result = plan_paths(planner, starts, goals, radii, mode)
        for a in range(len(starts)):
            check_path(free, result.cells[a], result.points[a], starts[a], goals[a])
            line = shapely.LineString(result.points[a])
            for poly in polygons:
                assert line.distance(poly) >= 0.5 - 1e-9 >= radii[a] - 1e-9


@SETTINGS
@given(grid_problems())
def test_shortest_mode_is_shortest(problem):
    free, starts, goals, radii = problem
    result = plan_paths(GridPlanner(free), starts, goals, radii, "shortest")
    for a in range(len(starts)):
        expected = dijkstra_length(free, starts[a], goals[a])
        assert math.isclose(result.lengths[a], expected, rel_tol=1e-12)
        assert math.isclose(result.shortest_lengths[a], expected, rel_tol=1e-12)


@SETTINGS
@given(grid_problems())
def test_distance_fields_and_their_shortest_paths_are_exact(problem):
    """Dial's field from a goal gives every cell's shortest length (against scipy's Dijkstra),
    and the descent down it a legal path of exactly that length, also when asked from the
    cache again."""
    from stsf.paths.grid import DistanceField

    free, starts, goals, _ = problem
    fields = DistanceField(free, cache_bytes=free.size * 8)  # room for one field
    for start, goal in zip(starts, goals, strict=True):
        expected = dijkstra_length(free, start, goal)
        for _ in range(2):
            cells = fields.shortest_path(int(start), int(goal))
            kept = fields.from_cell(int(goal))[start]  # single precision, never above
            assert expected * (1 - 1e-6) <= kept <= expected
            h, w = free.shape
            xy = np.column_stack([cells % w, cells // w])
            check_path(free, cells, GridPlanner(free).points(cells), start, goal)
            assert math.isclose(path_length(xy, 1.0), expected, rel_tol=1e-12)


@SETTINGS
@given(grid_problems())
def test_grid_endpoint_edges_are_the_geometric_ones(problem):
    """For robots narrower than cell / (2 sqrt 2), the precedence edges read off the cells a
    path visits are exactly the ones of the geometry (shapely, `endpoint_precedence_edges`)."""
    from stsf.paths.repair import grid_endpoint_edges

    free, starts, goals, _ = problem
    radii = np.full(len(starts), 0.3)
    result = plan_paths(GridPlanner(free), starts, goals, radii, "shortest")
    expected = endpoint_precedence_edges(result.points, radii)
    assert np.array_equal(grid_endpoint_edges(result.cells), expected)


@SETTINGS
@given(grid_problems())
def test_avoid_endpoints_against_dijkstra(problem):
    """Without repair, an agent's path touches no other agent's start or goal whenever a route
    that touches none exists, and is then as long as the shortest such route; when its plain
    shortest path touches nothing, both modes give the same length."""
    free, starts, goals, radii = problem
    h, w = free.shape
    n = len(starts)
    planner = GridPlanner(free)
    avoid = plan_paths(planner, starts, goals, radii, "avoid-endpoints", repair_rounds=0)
    short = plan_paths(planner, starts, goals, radii, "shortest")
    centre = {c: ((c % w) + 0.5, (c // w) + 0.5) for c in range(h * w)}
    for a in range(n):
        others = [
            (centre[int(c)], radii[j])
            for j in range(n)
            if j != a
            for c in (starts[j], goals[j])
            if c != starts[a]  # an endpoint in the agent's own start cell is unavoidable
        ]

        def touches(u, v, a=a, others=others):
            return any(
                seg_point_distance(p, centre[u], centre[v]) < radii[a] + r for p, r in others
            )

        def path_touches(cells, touches=touches):
            return any(touches(int(u), int(v)) for u, v in zip(cells[:-1], cells[1:], strict=True))

        free_route = dijkstra_length(free, starts[a], goals[a], lambda u, v: not touches(u, v))
        if math.isfinite(free_route):
            assert not path_touches(avoid.cells[a]), f"agent {a} touches an endpoint needlessly"
            assert math.isclose(avoid.lengths[a], free_route, rel_tol=1e-12)
        assert avoid.lengths[a] >= short.lengths[a] - 1e-9
        if not path_touches(short.cells[a]):
            assert math.isclose(avoid.lengths[a], short.lengths[a], rel_tol=1e-12)


@SETTINGS
@given(grid_problems(max_agents=8))
def test_repair_reports_exactly_the_robots_on_cycles(problem):
    free, starts, goals, radii = problem
    planner = GridPlanner(free)
    for mode in ("shortest", "avoid-endpoints"):
        result = plan_paths(planner, starts, goals, radii, mode)
        edges = endpoint_precedence_edges(result.points, radii)
        graph = PrecedenceGraph.from_edges(len(starts), edges)
        assert (graph.topological_order() is None) == bool(result.cycle)
        on_cycle = sorted(a for c in cycle_components(result.points, radii) for a in c)
        assert result.cycle == on_cycle
        again = plan_paths(planner, starts, goals, radii, mode)  # deterministic
        assert all(np.array_equal(x, y) for x, y in zip(result.cells, again.cells, strict=True))


@SETTINGS
@given(grid_problems(max_agents=8))
def test_touches_give_the_hub_precedence_edges(problem):
    free, starts, goals, radii = problem
    planner = GridPlanner(free)
    result = plan_paths(planner, starts, goals, radii, "shortest")
    state = RepairState(planner, starts, goals, radii)
    for a in range(len(starts)):
        state.set_path(a, result.cells[a])
    mine = sorted((u, v) for u, vs in enumerate(state.successors()) for v in vs)
    hub = sorted(map(tuple, endpoint_precedence_edges(result.points, radii).tolist()))
    assert mine == hub


@SETTINGS
@given(
    st.integers(1, 12),
    st.integers(1, 12),
    st.integers(0, 2**31 - 1),
    st.sampled_from([0.5, 1.0, 2.5]),
)
def test_blocked_polygons_cover_exactly_the_blocked_cells(w, h, seed, cell):
    free = np.random.default_rng(seed).random((h, w)) >= 0.4
    polygons = blocked_polygons(free, cell)
    assert all(p.is_valid and p.area > 0 for p in polygons)
    cells = [
        shapely.box(x * cell, y * cell, (x + 1) * cell, (y + 1) * cell)
        for y, x in np.argwhere(~free)
    ]
    union = shapely.union_all(polygons) if polygons else shapely.Polygon()
    expected = shapely.union_all(cells) if cells else shapely.Polygon()
    assert union.symmetric_difference(expected).area < 1e-9
    assert math.isclose(sum(p.area for p in polygons), (~free).sum() * cell * cell)


# ----------------------------------------------------------------------------- fixed cases


def test_official_scenario_optimal_lengths_match_astar():
    """The official scenario's optimal_length column is the octile shortest path without
    corner cutting: plain A* must reproduce it for every agent."""
    grid = read_map(vendored_map("random-32-32-10"))
    scen = read_scenario(vendored_map("random-32-32-10-random-1.scen"))
    planner = GridPlanner(grid.free)
    for agent in scen.agents:
        cells = planner.search(planner.index(*agent.start), planner.index(*agent.goal))[0]
        assert math.isclose(path_length(planner.xy(cells), 1.0), agent.optimal, abs_tol=1e-6)


def test_unreachable_goal_and_corner_rule():
    free = np.array([[True, False], [False, True]])  # only a diagonal, which cuts two corners
    planner = GridPlanner(free)
    assert len(planner.search(0, 3)[0]) == 0
    labels = planner.components()
    assert labels[0] != labels[3] and labels[1] == labels[2] == -1


def test_grid_move_is_the_move_rule():
    """Every move of every cell of a random map: off the map, onto a blocked cell and across a
    blocked corner give -1, any other the neighbour (the reads near the border stay inside)."""
    rng = np.random.default_rng(7)
    free = rng.random((5, 7)) < 0.7
    h, w = free.shape
    flat = free.ravel()
    for u in range(h * w):
        x, y = u % w, u // w
        for k in range(8):
            vx, vy = x + int(DX[k]), y + int(DY[k])
            inside = 0 <= vx < w and 0 <= vy < h
            legal = inside and free[vy, vx] and (k < 4 or (free[y, vx] and free[vy, x]))
            assert grid_move(flat, w, h, u % w, u // w, k) == (vy * w + vx if legal else -1)


def test_straight_runs_are_one_segment():
    free = np.ones((5, 9), dtype=bool)
    planner = GridPlanner(free, cell=2.0)
    result = plan_paths(planner, [planner.index(0, 2)], [planner.index(8, 2)], [0.3], "shortest")
    np.testing.assert_allclose(result.points[0], [[1.0, 5.0], [17.0, 5.0]])
    assert result.lengths[0] == pytest.approx(16.0)


def test_the_distance_cache_keeps_its_first_fields_when_asked_in_cycles():
    """A routing asks for every goal once per round: with more goals than room, the first
    fields stay (an oldest-out cache would recompute every one of them each round)."""
    from stsf.paths.grid import DistanceField

    free = np.ones((4, 5), dtype=bool)
    fields = DistanceField(free, cache_bytes=free.size * 8)  # room for two fields
    computed = []
    exact = fields._exact
    fields._exact = lambda source: computed.append(source) or exact(source)
    for _ in range(3):
        for goal in (0, 7, 13):
            assert fields.from_cell(goal)[goal] == 0.0
    assert computed == [0, 7, 13, 13, 13]
