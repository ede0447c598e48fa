"""Airspace instances (issue 29): speed limits by leg, drones at rest at every vertex, the
timing model's dwell, the verifier's leg checks, flights on exact motions and 3-D path choice."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.heuristics.airspace import (
    GROUND,
    REPAIRS,
    WAYPOINT_SHARES,
    PathChooser,
    _flown,
    _layer_graph,
    _Reroute,
    airspace_plan,
    choose_paths,
    glide_paths,
    landing_path,
    layer_levels,
    layer_spacing,
    layered_paths,
    side_step_path,
    waypoint_paths,
)
from stsf.heuristics.flights import Flights, fastest_knots, flight_slice_factor, time_to_reach
from stsf.heuristics.lns import LNSPlanner
from stsf.heuristics.stsf import STSFSingle
from stsf.planners.base import Clock
from stsf.planners.geometry import point_segment_distance
from stsf.planners.instance import Airspace, InputError, Instance, direction_speed_limit
from stsf.planners.problem import Problem
from stsf.planners.trajectory import Trajectory, evaluate_distance
from stsf.planners.verify import verify

AIR = Airspace(10.0, 2.0)


def drones(paths, radius=1.5, amax=4.0, airspace=AIR) -> Instance:
    robots = tuple(
        airspace.robot(f"d{k}", radius, amax, np.asarray(p, dtype=float))
        for k, p in enumerate(paths)
    )
    return Instance("air", robots, {}, airspace=airspace)


DOGLEG = [[0.0, 0.0, 20.0], [15.0, 0.0, 4.0], [15.0, 0.0, 0.0]]


def test_direction_speed_limit_is_the_rule_of_every_leg():
    legs = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, -9.0], [10.0, 0.0, 10.0]])
    assert direction_speed_limit(legs, 10.0, 2.0).tolist() == pytest.approx(
        [10.0, 2.0, 2.0 * np.sqrt(2.0)]
    )
    drone = AIR.robot("a", 1.5, 4.0, np.array(DOGLEG))
    assert drone.leg_vmax.tolist() == pytest.approx(
        direction_speed_limit(np.diff(DOGLEG, axis=0), 10.0, 2.0).tolist()
    )
    assert drone.vmax == drone.leg_vmax.max() and drone.stops.tolist() == [
        pytest.approx(np.hypot(15.0, 16.0))
    ]
    # alone: rest to rest on every leg
    straight = AIR.robot("b", 1.5, 4.0, np.array(DOGLEG[:2]))
    vertical = AIR.robot("c", 1.5, 4.0, np.array(DOGLEG[1:]))
    assert straight.leg_vmax is None and vertical.vmax == 2.0
    assert drone.min_travel_time() == pytest.approx(
        straight.min_travel_time() + vertical.min_travel_time()
    )


def test_airspace_field_round_trip_and_bad_input():
    inst = drones([DOGLEG, [[30.0, 0.0, 10.0], [30.0, 0.0, 0.0]]])
    data = inst.to_dict()
    assert data["airspace"] == {"horizontal_speed": 10.0, "vertical_speed": 2.0}
    again = Instance.from_dict(data)
    assert again.airspace == AIR and again.robots[0].leg_vmax.tolist() == pytest.approx(
        inst.robots[0].leg_vmax.tolist()
    )
    bad = {**data, "airspace": {"horizontal_speed": 10, "vertical": 2}}
    with pytest.raises(InputError, match="field 'airspace': unknown key 'vertical'"):
        Instance.from_dict(bad, "f.json")
    slow = {**data, "robots": [{**data["robots"][1], "vmax": 1.5}]}
    with pytest.raises(InputError, match=r"robots\[0\] \(id 'd1'\): field 'vmax' is 1.5"):
        Instance.from_dict(slow, "f.json")
    flat = {
        "format": "stsf-instance/1",
        "robots": [{"id": "a", "radius": 1, "vmax": 1, "amax": 1, "path": [[0, 0], [1, 0]]}],
        "airspace": {"horizontal_speed": 1, "vertical_speed": 1},
    }
    with pytest.raises(InputError, match="field 'airspace'.*3-D"):
        Instance.from_dict(flat, "f.json")


def test_timing_model_folds_the_dwell_into_the_leg_that_ends_at_a_stop():
    inst = drones([DOGLEG, [[15.0, 3.0, 20.0], [0.0, 3.0, 4.0], [0.0, 3.0, 0.0]]])
    problem = Problem.build(inst)
    robot, timing = inst.robots[0], problem.timing
    c = timing.checkpoints[0]
    assert robot.stops[0] in c  # every vertex is a checkpoint
    ends = np.isin(c[1:], robot.stops)
    assert np.allclose(timing.travel[0] - timing.moving[0], np.where(ends, robot.tau, 0.0))
    # the realized plan of a schedule keeps both leg limits and rests at the vertex
    result = STSFSingle().solve(problem, Clock())
    report = verify(inst, result.trajectories)
    assert report.valid, report.errors


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(0.5, 30)),
        min_size=3,
        max_size=5,
    ),
    st.lists(st.floats(0.0, 3.0), min_size=8, max_size=8),
)
def test_realized_leg_motion_keeps_every_leg_limit(points, waits):
    """Any schedule of the timing model, realized, keeps each leg's own speed limit, rests at
    every vertex and keeps |a| <= amax (the dwell argument of DESIGN §15)."""
    path = np.array(points)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 0.5])
    path = path[keep]
    if len(path) < 2:
        return
    inst = drones([path])
    problem = Problem.build(inst)
    timing = problem.timing
    dep = timing.no_wait(0, waits[0])
    for k in range(1, len(dep)):  # waits at some checkpoints, the dwell always
        arrive = dep[k - 1] + timing.travel[0][k - 1]
        dep[k] = max(dep[k] + sum(waits[1 : 1 + k % 7]) * (k % 2), arrive)
    report = verify(inst, problem.realize([dep]))
    assert report.valid, report.errors


def test_verifier_checks_leg_limits_and_rest_at_vertices():
    inst = drones([DOGLEG])
    robot = inst.robots[0]
    # one rest-to-rest profile over the whole path at the fast leg's speed: too fast on the
    # vertical leg and through the vertex at speed
    line = AIR.robot("x", 1.5, 4.0, np.array([[0.0, 0, 0], [robot.length, 0, 0]]))
    line = type(line)("x", 1.5, robot.vmax, 4.0, line.path)
    from stsf.heuristics.synchronized import rest_to_rest_knots

    report = verify(inst, [Trajectory("d0", rest_to_rest_knots(line))])
    assert not report.valid
    assert any("vertex 1" in e for e in report.errors)
    assert any("above the limit" in e and "leg 2" in e for e in report.errors)
    # flown leg by leg it is valid
    flights = Flights(inst)
    assert verify(inst, flights.trajectories(flights.schedule([0]))).valid


def test_other_paths_are_allowed_in_an_airspace_only():
    inst = drones([[[0.0, 0.0, 10.0], [10.0, 0.0, 0.0]]])
    path = np.array([[0.0, 0.0, 10.0], [10.0, 0.0, 4.0], [10.0, 0.0, 0.0]])
    moved = inst.with_paths({0: path})
    flights = Flights(moved)
    (t,) = flights.trajectories(flights.schedule([0]))
    plan = [Trajectory(t.id, t.knots, path)]
    assert verify(inst, plan).valid
    fixed = Instance("fixed", inst.robots, {})
    report = verify(fixed, plan)
    assert not report.valid and "'grid' or 'airspace'" in report.errors[0]


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 40.0), st.floats(1.0, 12.0), st.floats(0.5, 5.0), st.floats(0.0, 1.0))
def test_time_to_reach_inverts_the_fastest_motion(length, speed, amax, share):
    if length < 1e-3:
        return
    drone = AIR.robot("a", 1.0, amax, np.array([[0.0, 0, 0], [length, 0, 0]]))
    drone = type(drone)("a", 1.0, speed, amax, drone.path)
    (knots,) = fastest_knots(drone)
    assert knots[-1, 0] == pytest.approx(drone.min_travel_time())
    t = time_to_reach(knots, np.array([share * length]))
    assert evaluate_distance(knots, t)[0] == pytest.approx(share * length, abs=1e-6)


def random_paths(rng, n, legs):
    paths = []
    for _ in range(n):
        points = rng.uniform([-10, -10, 2], [10, 10, 14], size=(legs + 1, 3))
        paths.append(points)
    return paths


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 7), st.integers(1, 3))
def test_flights_are_collision_free(seed, n, legs):
    """Earliest flights in priority order over the fine box cover never let two drones touch
    (exact windows, hovers at the vertices), whatever the paths, and keep every leg's limit."""
    rng = np.random.default_rng(seed)
    paths = random_paths(rng, n, legs)
    starts = np.array([p[0] for p in paths])
    goals = np.array([p[-1] for p in paths])
    for ends in (starts, goals):  # start and goal spots at least 3 m apart
        gap = np.linalg.norm(ends[:, None] - ends[None], axis=2) + 100 * np.eye(n)
        if gap.min() < 3.0:
            return
    inst = drones(paths, radius=1.0)
    flights = Flights(inst)
    try:
        order = flights.initial_order()
    except ValueError:  # a precedence cycle: no order schedules these paths
        return
    plan = flights.trajectories(flights.schedule(order))
    report = verify(inst, plan)
    assert report.valid, report.errors


def test_side_step_keeps_its_distance_from_the_point():
    path = np.array([[0.0, 0.0, 10.0], [20.0, 0.0, 10.0]])
    for point in (np.array([10.0, 0.0, 10.0]), np.array([10.0, 1.0, 9.0])):
        steps = side_step_path(path, 0, point, 3.0)
        assert len(steps) >= 3  # away, two sides, up, down: those that work
        for step in steps:
            assert len(step) == 3
            near = point_segment_distance(point[None], step[:-1], step[1:])
            assert near.min() >= 3.0


def swap_through_goals() -> Instance:
    """Two drones whose lines each pass the other's goal, head-on: a precedence cycle on the
    straight lines (each must pass before the other parks)."""
    return drones(
        [
            [[0.0, 0.0, 10.0], [20.0, 0.0, 10.0]],
            [[30.0, 0.5, 10.0], [10.0, 0.5, 10.0]],
        ]
    )


def test_a_cycle_is_broken_by_a_side_step_and_flies():
    inst = swap_through_goals()
    choice = choose_paths(inst)
    assert choice.acyclic and "side step" in choice.counts()
    result = airspace_plan(inst, Clock())
    assert result is not None and result.status.has_plan
    assert result.lower_bound == pytest.approx(inst.straight_line_bound())
    assert any(t.path is not None for t in result.trajectories)
    assert verify(inst, result.trajectories).valid


def test_stsf_lns_flies_an_airspace_cycle_that_straight_lines_cannot():
    inst = swap_through_goals()
    fixed = Instance("fixed", inst.robots, {})
    assert not LNSPlanner(time_limit=5).plan(fixed).status.has_plan
    result = LNSPlanner(time_limit=5).plan(inst)
    assert result.status.has_plan and result.stats["start"] == "airspace flights"
    assert verify(inst, result.trajectories).valid


def test_landing_approach_ends_vertically_above_the_goal():
    path = landing_path(np.array([0.0, 0.0, 20.0]), np.array([10.0, 5.0, 0.0]), 3.6)
    assert path[1].tolist() == [10.0, 5.0, 3.6] and path[2].tolist() == [10.0, 5.0, 0.0]
    assert landing_path(np.array([0.0, 0.0, 2.0]), np.array([10.0, 5.0, 0.0]), 3.6) is None


def test_a_glide_crosses_at_the_horizontal_limit_then_drops():
    start, goal = np.array([0.0, 0.0, 40.0]), np.array([30.0, 40.0, 0.0])  # 50 m across
    glides = glide_paths(start, goal, 0.2)
    assert [kind for _, kind in glides] == ["glide", "glide"]
    over_goal, at_start = (path for path, _ in glides)
    assert over_goal[1].tolist() == pytest.approx([30.0, 40.0, 30.0])  # 10 m down on 50 m
    assert at_start[1].tolist() == pytest.approx([0.0, 0.0, 10.0])
    speeds = direction_speed_limit(np.diff(over_goal, axis=0), 10.0, 2.0)
    assert speeds.tolist() == pytest.approx([10.0 / np.cos(np.arctan(0.2)), 2.0])
    assert glide_paths(start, np.array([300.0, 0.0, 0.0]), 0.2) == []  # a shallow line
    assert glide_paths(start, np.array([0.0, 0.0, 0.0]), 0.2) == []  # straight down


def wall_home(cols: int, rows: int, seed: int) -> Instance:
    """A vertical wall (3.2 m pitch) back to a staggered grid on the ground, drones to
    their spots in random order: steep lines, each passing the starts below it."""
    n = cols * rows
    starts = [[3.2 * (k % cols), 0.0, 12.0 + 3.2 * (k // cols)] for k in range(n)]
    side = int(np.ceil(np.sqrt(n)))
    spots = [
        [4.0 * (k % side) + 2.0 * ((k // side) % 2), 3.5 * (k // side) - 8, 0.0] for k in range(n)
    ]
    order = np.random.default_rng(seed).permutation(n)
    return drones([[s, spots[p]] for s, p in zip(starts, order, strict=True)])


def test_a_wall_going_home_glides_out_of_its_columns():
    """The straight lines queue down the wall's columns; the glides leave them sideways."""
    inst = wall_home(3, 6, 1)
    result = airspace_plan(inst, Clock(), "limit")
    tried = result.stats["tried"]
    assert result.stats["detours"] == "glides" and "glide" in result.stats["paths"]
    assert tried["glides"] < min(tried[kind] for kind in ("ends", "none", "all"))
    assert verify(inst, result.trajectories).valid


def test_return_home_lands_over_the_spots_it_passed():
    """A row landing on a row of spots in reverse order from a low altitude: the lines pass
    the other spots low, so the straight lines have a precedence cycle; detours (side steps
    here: a landing approach would outlast the bound) break it and every drone lands."""
    n = 6
    starts = [[4.0 * k, 0.0, 6.0] for k in range(n)]
    goals = [[4.0 * (n - 1 - k) + 0.5, 0.5, 0.0] for k in range(n)]
    inst = drones([[s, g] for s, g in zip(starts, goals, strict=True)])
    with pytest.raises(ValueError, match="cycle"):
        Flights(inst).initial_order()
    result = airspace_plan(inst, Clock())
    assert result is not None and verify(inst, result.trajectories).valid
    assert sum(result.stats["paths"].values()) >= 2  # detours: no cycle is left


def scramble(cols: int, rows: int, seed: int, z: float = 10.0) -> Instance:
    """Every drone's goal another drone's start, all at one altitude on a 4 m grid."""
    rng = np.random.default_rng(seed)
    points = [[4.0 * (k % cols), 4.0 * (k // cols), z] for k in range(cols * rows)]
    goals = [points[j] for j in rng.permutation(len(points))]
    return drones([[s, g] for s, g in zip(points, goals, strict=True) if s != g])


def test_a_scramble_in_one_plane_flies():
    """The precedence graph is the permutation's cycles whatever the paths; still a plan (the
    shared layers where the detour sets leave drones without a flight)."""
    inst = scramble(4, 3, 3)
    result = airspace_plan(inst, Clock())
    assert result is not None and verify(inst, result.trajectories).valid


def test_shared_layers_keep_meeting_columns_apart_and_fly():
    inst = scramble(6, 5, 2, z=12.0)
    height = layer_spacing(inst)
    # a drone hovering over a column is outside the boxes of a drone at rest at its foot
    assert height > 3.0 * (1 + flight_slice_factor(inst.n))
    levels = layer_levels(inst, height)
    assert levels.max() > 12.0 and levels.min() < 12.0 and levels.min() >= GROUND + height
    assert np.diff(np.sort(levels)).min() == pytest.approx(height)
    paths = layered_paths(inst, height)
    assert len(paths) == inst.n
    starts = np.array([r.start for r in inst.robots])
    goals = np.array([r.goal for r in inst.robots])
    for k, path in paths.items():
        assert path.shape == (4, 3) and path[1][2] == path[2][2] and path[1][2] in levels
        assert path[1][:2].tolist() == starts[k][:2].tolist()
        assert path[2][:2].tolist() == goals[k][:2].tolist()
    _, _, both = _layer_graph(starts, goals, np.full(inst.n, 1.5))
    assert all(paths[i][1][2] != paths[j][1][2] for i in range(inst.n) for j in both[i])
    flown = _flown(PathChooser(inst), "layers", None, REPAIRS)
    assert flown is not None
    trajectories = [
        Trajectory(t.id, t.knots, paths[k])
        for k, t in enumerate(flown.flights.trajectories(flown.dep))
    ]
    assert verify(inst, trajectories).valid


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_endpoints_near_a_segment_match_brute_force(seed):
    from stsf.heuristics.airspace import _Endpoints

    rng = np.random.default_rng(seed)
    paths = [rng.uniform(0, 30, size=(2, 3)) for _ in range(25)]
    inst = drones(paths, radius=1.0)
    points = np.array([p for r in inst.robots for p in (r.start, r.goal)])
    a, b = rng.uniform(0, 30, size=(4, 3)), rng.uniform(0, 30, size=(4, 3))
    reach = rng.uniform(0.5, 4.0)
    seg, found = _Endpoints(inst).pairs(a, b, reach, 0)
    got = set(zip(seg.tolist(), found.tolist(), strict=True))
    want = {
        (i, p)
        for i in range(4)
        for p in range(len(points))
        if p // 2 != 0 and point_segment_distance(points[p], a[i], b[i]) < reach
    }
    assert got == want


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 12), st.integers(1, 3))
def test_path_choice_contacts_are_the_precedence_graphs(seed, n, legs):
    """The path choice finds the straight lines' contacts with its endpoint tree: the same
    arrays as `endpoint_contacts`, in its order (the cycles' side steps follow that order)."""
    from stsf.heuristics.airspace import PathChooser
    from stsf.planners.precedence import endpoint_contacts

    rng = np.random.default_rng(seed)
    radius = float(rng.uniform(0.5, 3.0))
    inst = drones(random_paths(rng, n, legs), radius=radius)
    got = PathChooser(inst).contacts
    want = endpoint_contacts([r.path for r in inst.robots], np.full(n, radius))
    assert len(want[0]) or n < 4  # the test sees contacts
    for mine, theirs in zip(got, want, strict=True):
        assert mine.dtype == theirs.dtype and mine.tolist() == theirs.tolist()


def test_a_drone_of_a_cycle_that_finds_no_flight_is_moved_before_the_drone_it_must_precede():
    inst = scramble(5, 4, 0, z=12.0)
    paths = layered_paths(inst, layer_spacing(inst))
    flights = Flights(inst.with_paths(paths))
    order = flights.initial_order(cycles=True)
    with pytest.raises(ValueError, match="no safe hover interval"):
        flights.schedule(order)
    with pytest.raises(ValueError):
        flights.schedule_repaired(order, 0)
    repaired, dep = flights.schedule_repaired(order, 64)
    assert sorted(repaired) == sorted(order) and repaired != order
    trajectories = [
        Trajectory(t.id, t.knots, paths[k]) for k, t in enumerate(flights.trajectories(dep))
    ]
    assert verify(inst, trajectories).valid


def test_waypoints_bend_the_line_off_it_at_each_share():
    start, goal = np.array([0.0, 0.0, 30.0]), np.array([40.0, 30.0, 0.0])
    paths = waypoint_paths(start, goal, [4.0, 7.0])
    assert len(paths) == len(WAYPOINT_SHARES) * 4 * 2
    line = goal - start
    for path in paths:
        assert path.shape == (3, 3) and path[0].tolist() == start.tolist()
        assert path[2].tolist() == goal.tolist()
        share = float(np.dot(path[1] - start, line) / np.dot(line, line))
        assert min(abs(share - s) for s in WAYPOINT_SHARES) < 1e-9
        off = path[1] - (start + share * line)
        assert float(np.linalg.norm(off)) == pytest.approx(4.0) or float(
            np.linalg.norm(off)
        ) == pytest.approx(7.0)
    sideways = [p for p in paths if abs(p[1][2] - (30.0 - 30.0 * 0.2)) < 1e-9]
    assert len(sideways) == 4  # at share 0.2: both sides, two offsets, at the line's altitude
    assert len(waypoint_paths(start, np.array([0.0, 0.0, 0.0]), [4.0])) == 12  # vertical line


@pytest.mark.parametrize("kind", ["none", "layers"])
def test_rerouting_the_chain_of_waits_arrives_earlier_and_verifies(kind):
    """A wall going home on straight lines (waypoints) and a scramble on shared layers
    (other layers): drones of the latest one's chain of waits moved, the plan no later."""
    inst = wall_home(3, 6, 1) if kind == "none" else scramble(6, 5, 2, z=12.0)
    chooser = PathChooser(inst)
    before = _flown(chooser, kind, None, REPAIRS if kind == "layers" else 0)
    reroute = _Reroute(chooser, before, 0.0)
    after = reroute.run(Clock(), "limit")
    assert reroute.moves >= 1 and after.actuation_time < before.actuation_time - 1.0
    wanted = "waypoint" if kind == "none" else "altitude layer"
    moved = [
        k
        for k, path in after.choice.paths.items()
        if k not in before.choice.paths or not np.array_equal(path, before.choice.paths[k])
    ]
    assert moved and all(after.choice.kinds[k] == wanted for k in moved)
    assert all(len(after.choice.paths[k]) == (3 if kind == "none" else 4) for k in moved)
    for k in moved:  # each new path's flight alone within its set's reach
        alone = after.flights.alone[k]
        assert alone <= inst.straight_line_bound() * (1 if kind == "none" else 2) + 1e-9
    trajectories = [
        Trajectory(t.id, t.knots, after.choice.paths.get(k))
        for k, t in enumerate(after.flights.trajectories(after.dep))
    ]
    assert verify(inst, trajectories).valid
