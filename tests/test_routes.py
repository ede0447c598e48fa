"""Route plans on the reservation table (heuristics/routes.py, DESIGN §13): the geometric lemma
behind them, plans that verify in continuous time, and the import's routes reproduced."""

from __future__ import annotations

import itertools
import math

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from stsf.benchmarks.instances.mapimport import import_movingai
from stsf.benchmarks.instances.movingai import vendored_map
from stsf.heuristics.routes import (
    RouteHalt,
    RoutePolicy,
    RouteTable,
    improve,
    improve_latest,
    lockstep_plan,
    not_applicable,
)
from stsf.planners.base import Clock
from stsf.planners.stopping import Progress
from stsf.planners.verify import verify

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
REACH = math.sqrt(0.5)  # the widest safety distance the reservation model allows (cell 1)


def _moves(side: int = 4) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Every move of the 8-connected grid of side x side cells (each once)."""
    out = []
    for x, y in itertools.product(range(side), repeat=2):
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
            if 0 <= x + dx < side and 0 <= y + dy < side:
                out.append(((x, y), (x + dx, y + dy)))
    return out


def _block(move) -> tuple[int, int] | None:
    """The 2 x 2 block a diagonal move crosses (None for an orthogonal one)."""
    (x0, y0), (x1, y1) = move
    return (min(x0, x1), min(y0, y1)) if x0 != x1 and y0 != y1 else None


def _edge_blocks(move) -> set[tuple[int, int]]:
    """Blocks whose edge an orthogonal move runs along."""
    (x0, y0), (x1, y1) = move
    if x0 != x1 and y0 != y1:
        return set()
    if y0 == y1:
        return {(min(x0, x1), y0 - 1), (min(x0, x1), y0)}
    return {(x0 - 1, min(y0, y1)), (x0, min(y0, y1))}


def _separated_by_blocks(a, b) -> bool:
    """Whether the block reservations of two moves exclude each other (DESIGN §13): two
    diagonals of one block, or a diagonal and a move along an edge of its block."""
    ba, bb = _block(a), _block(b)
    if ba is not None and ba == bb:
        return True
    return (ba is not None and ba in _edge_blocks(b)) or (bb is not None and bb in _edge_blocks(a))


def test_moves_that_share_no_reservation_stay_a_diagonal_half_apart():
    """The lemma of the reservation model: two points on moves of the grid closer than
    cell / sqrt 2 are on moves whose block reservations exclude each other, or both within that
    distance of one cell centre along their moves (each robot then holds that cell widened by
    its reach), or on one orthogonal move (which the presences keep to one robot at a time:
    `test_no_two_robots_are_on_one_move_at_once`). Checked exhaustively on a 4 x 4 grid."""
    s = np.linspace(0.0, 1.0, 241)
    for a, b in itertools.combinations_with_replacement(_moves(), 2):
        if _separated_by_blocks(a, b) or a == b:
            continue
        pa = np.asarray(a[0]) + s[:, None] * (np.asarray(a[1]) - np.asarray(a[0]))
        pb = np.asarray(b[0]) + s[:, None] * (np.asarray(b[1]) - np.asarray(b[0]))
        gap = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
        covered = np.zeros_like(gap, dtype=bool)
        for u in {a[0], a[1]} & {b[0], b[1]}:  # a centre both moves touch
            near_a = np.linalg.norm(pa - np.asarray(u), axis=1) < REACH + 1e-12
            near_b = np.linalg.norm(pb - np.asarray(u), axis=1) < REACH + 1e-12
            covered |= near_a[:, None] & near_b[None, :]
        assert gap[~covered].min(initial=np.inf) >= REACH - 1e-9, (a, b)


@st.composite
def maps(draw):
    """A small map (as MovingAI text) with its free cells connected enough for a few robots."""
    side = draw(st.integers(6, 9))
    bits = draw(st.lists(st.integers(0, 9), min_size=side * side, max_size=side * side))
    rows = [
        "".join("@" if b == 0 else "." for b in bits[y * side : (y + 1) * side])
        for y in range(side)
    ]
    return side, rows


def _write_map(tmp_path, side: int, rows: list[str]):
    path = tmp_path / "scene.map"
    path.write_text(f"type octile\nheight {side}\nwidth {side}\nmap\n" + "\n".join(rows) + "\n")
    return path


@SETTINGS
@given(maps(), st.integers(2, 8), st.integers(1, 1000))
def test_route_plans_keep_every_pair_apart(tmp_path_factory, scene, n, seed):
    """Schedules of the import's paths and re-routing moves on them verify in continuous time,
    for robots of mixed radius (up to the model's limit), speed and acceleration."""
    side, rows = scene
    free = sum(row.count(".") for row in rows)
    if free < 2 * n + 2:
        return
    path = _write_map(tmp_path_factory.mktemp("routes"), side, rows)
    try:
        inst = import_movingai(
            path, agents=n, seed=seed, radius=(0.1, 0.35), vmax=(0.5, 1.5), amax=(0.5, 2.0)
        ).instance
    except ValueError:
        return  # pairs that cannot be drawn on this map (too few connected cells)
    assert not_applicable(inst) is None
    table = RouteTable(inst)
    plan = table.schedule(table.order())
    if plan is None:
        return
    event("scheduled")
    report = verify(inst, table.trajectories(plan))
    assert report.valid, report.errors[:3] + report.collisions[:3]
    _no_two_robots_on_one_move_at_once(plan)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        moved = table.reroute(plan, table.neighbourhood(plan, 2, rng))
        if moved is not None:
            plan = moved
    report = verify(inst, table.trajectories(plan))
    assert report.valid, report.errors[:3] + report.collisions[:3]


def _no_two_robots_on_one_move_at_once(plan) -> None:
    """The case the lemma leaves to the presences: no two ideal robots are ever between the same
    two cell centres at once (a robot leaves a centre only once it can be present in the next
    cell, padded after the one before it, so followers keep a cell apart and head-on moves on
    one edge never start)."""
    spans: dict[tuple[int, int], list[tuple[float, float]]] = {}
    for route in plan.routes:
        for k in range(len(route.cells) - 1):
            edge = tuple(sorted((int(route.cells[k]), int(route.cells[k + 1]))))
            spans.setdefault(edge, []).append((route.depart[k], route.arrive[k + 1]))
    for edge, times in spans.items():
        times.sort()
        for (_, end), (begin, _) in itertools.pairwise(times):
            assert begin >= end - 1e-9, edge


def test_following_the_imported_paths_gives_the_imports_routes():
    """The import's congestion routing times each route as `follow` times its cells, so the
    route plan of its paths in its order is its own routing, robot by robot."""
    imported = import_movingai(
        vendored_map("warehouse-10-20-10-2-1"),
        vendored_map("warehouse-10-20-10-2-1-random-1.scen"),
        agents=120,
    )
    routed = imported.grid_paths.congestion
    table = RouteTable(imported.instance)
    assert table.order() == routed.order.tolist()
    plan = table.schedule(table.order())
    assert plan is not None and not plan.rerouted
    for ours, theirs in zip(plan.routes, routed.timed, strict=True):
        assert np.array_equal(ours.cells, theirs.cells)
        assert np.allclose(ours.arrive, theirs.arrive) and np.allclose(ours.depart, theirs.depart)


def test_improvement_stops_when_the_robots_that_set_r_a_cannot_gain():
    """A plan whose latest robots never wait on shortest paths cannot gain by re-routing: the
    run ends before any move."""
    inst = import_movingai(
        vendored_map("warehouse-10-20-10-2-1"),
        vendored_map("warehouse-10-20-10-2-1-random-1.scen"),
        agents=10,
    ).instance
    table = RouteTable(inst)
    plan = table.schedule(table.order())
    assert plan is not None and not table.improvable(plan)
    progress = Progress(lower_bound=inst.straight_line_bound())
    progress.record(0.0, plan.actuation_time)
    kept, search = improve(table, plan, Clock(), progress, RoutePolicy(), np.random.default_rng(0))
    assert kept is plan and search.moves == 0


def test_wide_robots_are_not_for_the_reservation_model():
    inst = import_movingai(
        vendored_map("empty-16-16"),
        vendored_map("empty-16-16-random-1.scen"),
        agents=4,
        radius=0.4,
    ).instance
    assert "too wide" in not_applicable(inst)


def _lockstep_case(agents: int = 20):
    """A discrete plan of the vendored warehouse-10-20-10-2-1 map (LaCAM, unrefined), its table
    and its lockstep motion."""
    from stsf.heuristics.lockstep import lockstep_motion
    from stsf.heuristics.reroute import discrete_routes

    inst = import_movingai(
        vendored_map("warehouse-10-20-10-2-1"),
        vendored_map("warehouse-10-20-10-2-1-random-1.scen"),
        agents=agents,
    ).instance
    routes = discrete_routes(inst, 30.0)
    assert routes is not None
    table = RouteTable(routes.instance)
    motion = lockstep_motion(routes.instance, routes.arcs, routes.step)
    assert motion is not None
    return routes, table, motion


def test_a_lockstep_plan_as_timed_routes_is_the_same_motion():
    """`lockstep_plan` gives the lockstep execution's ideal motion as timed routes: realized by
    the route table, every robot moves exactly as in lockstep."""
    routes, table, motion = _lockstep_case()
    plan = lockstep_plan(table, routes.arcs, routes.step)
    assert plan is not None and not plan.rerouted
    for ours, theirs in zip(table.trajectories(plan), motion, strict=True):
        assert np.allclose(ours.knots, theirs.knots)
    assert math.isclose(plan.actuation_time, max(t.arrival for t in motion))


def test_the_latest_robots_routed_alone_against_a_lockstep_plan_arrive_earlier_and_verify():
    """The robots that set a lockstep plan's R_A walk 4-connected paths: routed anew one by one
    against the others' lockstep motion (diagonals allowed) they arrive earlier (here down to
    the paths' static bound: 210 -> 161.5 s), and the whole motion, the others' untouched,
    verifies in continuous time."""
    routes, table, motion = _lockstep_case()
    plan = lockstep_plan(table, routes.arcs, routes.step)
    assert plan is not None
    progress = Progress(lower_bound=routes.instance.straight_line_bound())
    kept, search = improve_latest(table, plan, Clock(), progress, RoutePolicy(stop="limit"))
    assert search.accepted > 0 and kept.actuation_time < plan.actuation_time
    assert search.halt in (RouteHalt.NO_BETTER_ROUTES, RouteHalt.NOT_REROUTABLE)
    moved = table.trajectories(kept)
    untouched = [r for r in range(len(moved)) if r not in kept.rerouted]
    for r in untouched[:10]:
        assert np.allclose(moved[r].knots, motion[r].knots)
    report = verify(routes.instance, moved)
    assert report.valid, report.errors[:3] + report.collisions[:3]
