"""`synchronized` (Skybrush-style synchronised transitions) and the minimum separation that the
verifier measures for every plan (issue 16)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment, minimize_scalar

from stsf.benchmarks.cli import main
from stsf.benchmarks.harness.sweep import SweepSpec, run_sweep
from stsf.benchmarks.plots.report import summary_table
from stsf.benchmarks.result_rows import load_results
from stsf.heuristics.synchronized import SynchronizedPlanner, common_time_plan
from stsf.planners.base import Clock, Status, Termination
from stsf.planners.geometry import point_at
from stsf.planners.instance import Instance, Robot
from stsf.planners.problem import Problem
from stsf.planners.registry import get_spec, make_planner, planner_names
from stsf.planners.verify import (
    _check_kinematics,
    _positions_at,
    collides_at_samples,
    min_separation,
    verify,
)

from .helpers import polylines
from .test_verify import clearance_at, random_motions

# Skybrush Studio's safety-check defaults: proximity 3 m, 4 m/s^2 (speed along a line: 10 m/s)
RADIUS, VMAX, AMAX = 1.5, 10.0, 4.0
TOL = 1e-6


def drone(rid: str, path, radius=RADIUS, vmax=VMAX, amax=AMAX) -> Robot:
    return Robot(rid, radius, vmax, amax, np.asarray(path, dtype=float))


def show(*robots: Robot) -> Instance:
    return Instance("show", tuple(robots), {})


# (path, radius, vmax, amax) of a robot
robot_specs = st.tuples(
    polylines(max_points=4), st.floats(0.05, 1.0), st.floats(0.05, 3.0), st.floats(0.05, 3.0)
)


def instance_of(robots) -> Instance:
    return Instance("k", tuple(Robot(f"r{k}", r, v, a, p) for k, (p, r, v, a) in enumerate(robots)))


def plan(inst: Instance):
    result = make_planner("synchronized").plan(inst)
    return result, verify(inst, result.to_solution(inst, "synchronized"))


# ----------------------------------------------------------------------------- an independent model


def rest_to_rest(t: np.ndarray, length: float, vmax: float, amax: float) -> np.ndarray:
    """Distance along the path of the fastest rest-to-rest motion at time t (written apart from
    the planner: accelerate, cruise if there is room, brake)."""
    t = np.asarray(t, dtype=float)
    if length >= vmax**2 / amax:
        ramp, tau = vmax / amax, length / vmax + vmax / amax
        accel = 0.5 * amax * t**2
        cruise = 0.5 * vmax * ramp + vmax * (t - ramp)
        brake = length - 0.5 * amax * (tau - t) ** 2
        d = np.where(t < ramp, accel, np.where(t < tau - ramp, cruise, brake))
    else:
        tau = 2.0 * np.sqrt(length / amax)
        d = np.where(t < tau / 2, 0.5 * amax * t**2, length - 0.5 * amax * (tau - t) ** 2)
    return np.where(t >= tau, length, np.maximum(d, 0.0)), tau


def independent_min_ratio(inst: Instance) -> float:
    """min over pairs and time of distance / (r_i + r_j) for straight one-segment paths, every
    robot stretched to the slowest one's time: dense sampling, then a bounded refinement."""
    taus = [rest_to_rest(0.0, r.length, r.vmax, r.amax)[1] for r in inst.robots]
    T = max(taus)

    def position(k: int, t):
        r = inst.robots[k]
        d, _ = rest_to_rest(np.asarray(t) * taus[k] / T, r.length, r.vmax, r.amax)
        return r.path[0] + np.multiply.outer(d / r.length, r.path[-1] - r.path[0])

    best = np.inf
    grid = np.linspace(0.0, T, 20001)
    for i in range(inst.n):
        for j in range(i + 1, inst.n):
            reach = inst.robots[i].radius + inst.robots[j].radius

            def ratio(t, i=i, j=j, reach=reach):
                return np.linalg.norm(position(i, t) - position(j, t), axis=-1) / reach

            k = int(np.argmin(ratio(grid)))
            lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
            fine = minimize_scalar(
                ratio, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12}
            )
            best = min(best, float(ratio(grid[k])), float(fine.fun))
    return best


ROTATION = np.linalg.qr(np.array([[2.0, 1.0, 0.5], [0.3, 1.5, -1.0], [1.0, -0.7, 2.0]]))[0]


def rotated(points, shift=(5.0, -3.0, 20.0)) -> np.ndarray:
    """Points of a planar configuration (x, y) moved into a tilted plane in space."""
    pts = np.column_stack([np.asarray(points, dtype=float), np.zeros(len(points))])
    return pts @ ROTATION.T + np.asarray(shift)


# ----------------------------------------------------------------------------- analytic cases


@pytest.mark.parametrize("offset", [0.0, 1.0, 2.4])
def test_a_head_on_swap_collides_with_the_offset_as_its_separation(offset):
    """Two drones swap along parallel lines `offset` apart: same length, same limits, so the
    same profile (a trapezoid: T/2 is inside its cruise, not at a knot), and they pass each
    other at T/2 exactly `offset` apart."""
    inst = show(
        drone("a", rotated([[0, 0], [60, 0]])), drone("b", rotated([[60, offset], [0, offset]]))
    )
    result, report = plan(inst)
    assert result.status is Status.FEASIBLE and result.termination is Termination.CONVERGED
    assert not report.valid and report.collisions
    assert report.min_separation == pytest.approx(offset / (2 * RADIUS), abs=1e-9)
    i, j, t = report.closest
    assert {i, j} == {"a", "b"} and t == pytest.approx(result.actuation_time / 2, rel=1e-9)


def test_a_synchronised_diagonal_cross_keeps_one_over_root_two():
    """Skybrush's D / sqrt(2): formations with spacing D = the safety distance, the relative
    position turning from (D, 0) to (0, D) along two crossing diagonals of equal length."""
    D = 2 * RADIUS
    a_path = rotated([[D, 0], [5 + D / 2, 5 + D / 2]], shift=(0, 0, 0))
    b_path = rotated([[0, 0], [5 + D / 2, 5 - D / 2]], shift=(0, 0, 0))
    inst = show(drone("a", a_path), drone("b", b_path))
    # Independently: one common profile sigma(t), so rel = d0 + sigma (d1 - d0), at best D/sqrt(2).
    d0, d1 = a_path[0] - b_path[0], a_path[1] - b_path[1]
    sigma = np.clip(-np.dot(d0, d1 - d0) / np.dot(d1 - d0, d1 - d0), 0, 1)
    analytic = np.linalg.norm(d0 + sigma * (d1 - d0)) / D
    assert analytic == pytest.approx(1 / np.sqrt(2), abs=1e-12)
    _, report = plan(inst)
    assert not report.valid
    assert report.min_separation == pytest.approx(analytic, abs=1e-9)
    assert f"{report.min_separation:.2f}" == "0.71"


def test_crossing_lines_of_different_lengths_meet_at_their_midpoints():
    """Every stretched profile is symmetric in time, so two straight paths that cross at their
    midpoints, `h` apart vertically, are passed by both at T/2: separation h / (r_i + r_j)."""
    h = 1.2
    inst = show(
        drone("a", [[0, 0, 10], [40, 0, 10]]), drone("b", [[20, -6, 10 + h], [20, 6, 10 + h]])
    )
    result, report = plan(inst)
    assert not report.valid
    assert report.min_separation == pytest.approx(h / (2 * RADIUS), abs=1e-9)
    assert report.closest[2] == pytest.approx(result.actuation_time / 2, rel=1e-9)


def test_an_asymmetric_crossing_matches_an_independent_computation():
    inst = show(
        drone("a", [[0, 0, 0], [30, 4, 2]]),
        drone("b", [[18, -9, 1], [12, 8, 1]], radius=1.0, vmax=6.0, amax=2.0),
        drone("c", [[5, 3, 0], [6, 2, 1]], radius=0.5, vmax=3.0, amax=3.0),
    )
    _, report = plan(inst)
    expected = independent_min_ratio(inst)
    assert 0.5 < expected < 0.99  # a and b, trapezoids of different shapes, come too close
    assert report.min_separation == pytest.approx(expected, abs=1e-7)
    assert not report.valid and set(report.closest[:2]) == {"a", "b"}


# ----------------------------------------------------------------------------- valid plans


def test_robots_far_apart_get_a_valid_plan_arriving_together():
    inst = show(
        drone("a", [[0, 0, 0], [50, 0, 10]]),
        drone("b", [[0, 20, 0], [3, 20, 0]]),  # short: a triangle profile, stretched a lot
        drone("c", [[0, 40, 0], [10, 40, 5], [10, 60, 5]], vmax=4.0),  # a polyline
    )
    result, report = plan(inst)
    T = inst.static_bound()
    assert report.valid, report.errors
    assert [t.arrival for t in result.trajectories] == [T] * 3
    assert result.actuation_time == pytest.approx(T) and result.lower_bound == T
    # No two paths come within the safety distance: nobody goes below 1, nothing is measured.
    assert report.pairs_checked == 0 and report.min_separation is None
    assert "min separation > 1" in report.separation_text()


@pytest.mark.parametrize("dim", [2, 3])
def test_the_separation_counts_pairs_whose_paths_stay_apart(dim):
    """a and c fly side by side 1.5 safety distances apart (their paths never come within the
    safety distance, so the collision check skips them); b crosses both paths far from them.
    The minimum is a-c's 1.5, not the checked pairs' larger values."""
    paths = {
        "a": [[0, 0, 0], [30, 0, 0]],
        "c": [[0, 4.5, 0], [30, 4.5, 0]],
        "b": [[2, -20, 0], [2, 20, 0]],
    }
    inst = show(*(drone(rid, np.array(path)[:, :dim]) for rid, path in paths.items()))
    _, report = plan(inst)
    assert report.valid and report.pairs_checked == 2
    assert report.min_separation == pytest.approx(1.5, abs=1e-9)
    assert set(report.closest[:2]) == {"a", "c"}


@settings(max_examples=60, deadline=None)
@given(st.lists(robot_specs, min_size=1, max_size=4))
def test_the_plan_keeps_the_speed_and_acceleration_limits(robots):
    inst = instance_of(robots)
    result = make_planner("synchronized").plan(inst)
    T = inst.static_bound()
    for robot, traj in zip(inst.robots, result.trajectories, strict=True):
        errors: list[str] = []
        assert _check_kinematics(robot, traj.knots, TOL, errors) and errors == []
        t, d, v = traj.knots.T
        assert np.all(np.diff(t) > 1e-9) and v.max() <= robot.vmax * (1 + 1e-12)
        assert np.all(np.abs(np.diff(v)) <= robot.amax * np.diff(t) * (1 + 1e-9))
        assert d[-1] == robot.length and traj.arrival == T


# ----------------------------------------------------------------------------- the property

coord = st.floats(0.0, 12.0, allow_nan=False, allow_infinity=False)
point3 = st.tuples(coord, coord, coord)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(
        st.tuples(point3, point3, st.floats(0.2, 1.0), st.floats(0.5, 5.0), st.floats(0.5, 4.0)),
        min_size=2,
        max_size=4,
    )
)
def test_random_3d_transitions_arrive_together_and_separation_matches_collisions(drones):
    assume(all(np.linalg.norm(np.subtract(s, g)) > 0.1 for s, g, *_ in drones))
    inst = Instance(
        "r",
        tuple(
            Robot(f"d{k}", r, v, a, np.array([s, g])) for k, (s, g, r, v, a) in enumerate(drones)
        ),
    )
    result, report = plan(inst)
    T = max(r.min_travel_time() for r in inst.robots)
    assert all(t.arrival == T for t in result.trajectories)  # exactly T, every robot
    assert report.actuation_time == pytest.approx(T, rel=1e-12)
    collided = bool(report.collisions)
    assert report.valid == (not collided)  # kinematics always hold
    sep = np.inf if report.min_separation is None else report.min_separation
    reach = min(r.radius for r in inst.robots) * 2
    if collided:  # a sample more than tol inside: the exact minimum is below it
        assert sep < 1.0
    else:  # certified clearance >= -tol everywhere
        assert sep >= 1.0 - 2 * TOL / reach
    if sep < 1.0 - 2 * TOL / reach:
        assert collided


@settings(max_examples=60, deadline=None)
@given(random_motions())
def test_the_separation_of_any_motion_is_the_dense_minimum(case):
    """Any plan (2-D polylines, waits at checkpoints, realized profiles): the exact minimum is
    never above a dense sample of the distance and within the sample's resolution of it."""
    inst, trajectories = case
    report = verify(inst, trajectories)
    reach = sum(r.radius for r in inst.robots)
    if report.min_separation is None:  # paths apart: the sampled ratio must say so too
        assert report.pairs_checked == 0
        return
    horizon = max(t.arrival for t in trajectories)
    grid = np.linspace(0, horizon, 20001)
    ratio = (clearance_at(inst, trajectories, grid) + reach) / reach
    k = int(np.argmin(ratio))
    fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)], 2001)
    sampled = min(ratio[k], ((clearance_at(inst, trajectories, fine) + reach) / reach).min())
    # Never above a sample; below the smallest sample by at most what the robots can close
    # between two grid samples (the distance is Lipschitz with vmax_a + vmax_b).
    lipschitz = sum(r.vmax for r in inst.robots) / reach
    assert report.min_separation <= sampled + 1e-9  # up to rounding
    assert sampled - report.min_separation <= lipschitz * (grid[1] - grid[0]) / 2 + 1e-12
    t = report.closest[2]
    at = (clearance_at(inst, trajectories, np.array([t]))[0] + reach) / reach
    assert at == pytest.approx(report.min_separation, abs=1e-9)


# ----------------------------------------------------------------------------- the planner's place


def test_registered_with_its_capabilities():
    assert "synchronized" in planner_names()
    cls = get_spec("synchronized").load()
    assert cls is SynchronizedPlanner
    assert cls.stop_rules == () and not cls.accepts_hint and not cls.exact and cls.requires == ()
    assert cls.collision_free is False


def test_solve_on_a_built_problem_gives_the_same_plan():
    inst = show(drone("a", [[0, 0, 0], [20, 0, 0]]), drone("b", [[20, 1, 0], [0, 1, 0]]))
    planned = make_planner("synchronized").plan(inst)
    solved = SynchronizedPlanner().solve(Problem.build(inst), Clock())
    for p, s in zip(planned.trajectories, solved.trajectories, strict=True):
        assert p.id == s.id and np.array_equal(p.knots, s.knots)
    assert planned.computation_time is not None and planned.computation_time >= 0


def test_stsf_verify_prints_the_separation(tmp_path, capsys):
    inst = show(drone("a", [[0, 0, 5], [20, 0, 5]]), drone("b", [[20, 1.5, 5], [0, 1.5, 5]]))
    inst_file, sol_file = tmp_path / "i.json", tmp_path / "s.json"
    inst.save(inst_file)
    make_planner("synchronized").plan(inst).to_solution(inst, "synchronized").save(sol_file)
    assert main(["verify", str(inst_file), str(sol_file)]) == 1
    out = capsys.readouterr().out
    assert out.startswith("invalid: robots 'a' and 'b' collide")
    assert "min separation 0.5000 of the safety distance (robots 'a' and 'b' at t = " in out


def test_a_sweep_with_synchronized_writes_the_column(tmp_path):
    """Crossing instances (everyone meets in the middle) make synchronized plans invalid rows
    that still say how close the robots came; stsf-1's rows keep the safety distance."""
    out = tmp_path / "sync.csv"
    spec = SweepSpec(
        planners=["synchronized", "stsf-1"], families=["crossing"], robots=[5], time_limit=30
    )
    rows = {r["planner"]: r for r in run_sweep(spec, out, workers=2, progress=False)}
    sync, stsf = rows["synchronized"], rows["stsf-1"]
    assert sync["status"] == "feasible" and sync["valid"] is False
    assert sync["message"].startswith("invalid plan:") and "collide" in sync["message"]
    assert 0.0 <= sync["min_separation"] < 1.0
    assert stsf["valid"] is True and stsf["min_separation"] >= 1.0 - 1e-6
    on_file = {r["planner"]: r for r in load_results(out)}
    assert on_file["synchronized"]["min_separation"] == sync["min_separation"]
    assert isinstance(on_file["stsf-1"]["min_separation"], float)
    assert load_results(out.with_suffix(".jsonl"))[0]["min_separation"] is not None
    table = summary_table(list(rows.values()))
    header = next(line for line in table.splitlines() if line.startswith("| family"))
    assert "min sep (median)" in header and "min sep (min)" in header
    cells = next(line for line in table.splitlines() if "| synchronized" in line).split("|")
    assert f"{sync['min_separation']:.3f}" in [c.strip() for c in cells]


# ----------------------------------------------------------------------------- the common-time plan


@settings(max_examples=60, deadline=None)
@given(st.lists(robot_specs, min_size=1, max_size=4))
def test_the_common_time_plan_keeps_one_fraction_and_every_limit(robots):
    """Every robot at the same fraction of its path at every instant, within its own limits,
    all arriving at T_beta >= the static bound (= it when one robot sets both limits)."""
    inst = instance_of(robots)
    result = common_time_plan(inst)
    T = result.stats["arrival"]
    assert inst.static_bound() * (1 - 1e-12) <= T
    times = np.linspace(0, T, 257)
    fractions = [
        t.distance(times) / r.length for r, t in zip(inst.robots, result.trajectories, strict=True)
    ]
    assert np.allclose(fractions, fractions[0], atol=1e-9)
    for robot, traj in zip(inst.robots, result.trajectories, strict=True):
        errors: list[str] = []
        assert _check_kinematics(robot, traj.knots, TOL, errors) and errors == []
        assert traj.knots[-1, 1] == robot.length and traj.arrival == T
    if len({(r.vmax / r.length, r.amax / r.length) for r in inst.robots}) == 1:
        assert pytest.approx(inst.static_bound(), rel=1e-12) == T


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 12), st.integers(0, 10_000), st.floats(1.0, 1.6))
def test_least_squares_assignment_with_common_time_keeps_spacing_over_root_two(n, seed, spread):
    """CAPT's guarantee (Turpin, Michael and Kumar 2014): straight lines from the assignment of
    least total squared distance, flown in common time, keep every two drones at least
    min(start spacing, goal spacing) / sqrt(2) apart; checked here by the exact verifier on
    random formations spaced sqrt(2) x the safety distance."""
    rng = np.random.default_rng(seed)
    safety = 2 * RADIUS
    spacing = np.sqrt(2) * safety * (1 + 1e-6)
    starts = spacing * spread * rng.permutation(np.indices((4, 4, 1)).reshape(3, -1).T)[:n]
    goals = spacing * (rng.permutation(np.indices((4, 4, 1)).reshape(3, -1).T)[:n] + [1, 2, 3])
    goals = goals[:, [0, 2, 1]]  # a vertical plane
    cost = ((starts[:, None, :] - goals[None, :, :]) ** 2).sum(axis=2)
    _, column = linear_sum_assignment(cost)
    inst = show(*(drone(f"d{k}", [starts[k], goals[column[k]]]) for k in range(n)))
    result = common_time_plan(inst)
    assert min_separation(inst, result.trajectories) >= 1.0 - 1e-9


@settings(max_examples=60, deadline=None)
@given(random_motions())
def test_a_collision_at_a_sample_is_one_the_exact_check_finds(case):
    inst, trajectories = case
    exact = min_separation(inst, trajectories)
    if collides_at_samples(inst, trajectories):
        assert exact < 1.0
    if not collides_at_samples(inst, trajectories, samples=4001):
        # between two samples a pair closes at most (vmax_a + vmax_b) x half the spacing
        step = max(t.arrival for t in trajectories) / 4000
        vmax = max(r.vmax for r in inst.robots)
        reach = 2 * min(r.radius for r in inst.robots)
        assert exact >= 1.0 - vmax * step / reach - 1e-9


def test_stsf_lns_takes_a_safe_common_time_plan_before_any_search():
    """A fast drone crossing a slow one's line a quarter of the way along: stretched to the slow
    one's time, its own profile (quick at first) meets the slow one near the crossing; at the
    same fraction of their paths they pass 3.7 m apart. stsf-lns returns that plan, optimal."""
    a = drone("a", [[0.0, 0.0, 10.0], [40.0, 0.0, 10.0]])
    b = drone("b", [[10.0, 8.0, 10.0], [10.0, -8.0, 10.0]], vmax=0.8, amax=1.6)
    inst = show(a, b)
    assert min_separation(inst, make_planner("synchronized").plan(inst).trajectories) < 1.0
    common = common_time_plan(inst)
    assert min_separation(inst, common.trajectories) >= 1.0
    result = make_planner("stsf-lns").plan(inst)
    assert result.stats["start"] == "common-time" and result.status is Status.OPTIMAL
    assert result.actuation_time == pytest.approx(inst.static_bound(), rel=1e-12)
    assert verify(inst, result.to_solution(inst, "stsf-lns")).valid


@settings(max_examples=60, deadline=None)
@given(random_motions(), st.floats(-1.0, 2.0))
def test_positions_of_all_robots_at_once_are_each_robots_own(case, beyond):
    """The batched positions (sampled collision check) equal Trajectory.distance + point_at."""
    inst, trajectories = case
    end = max(t.arrival for t in trajectories)
    times = np.concatenate([np.linspace(0, end, 50), [end * beyond, -0.5, end + 3]])
    times = np.concatenate([times, *(t.knots[:, 0] for t in trajectories)])
    batched = _positions_at(inst, trajectories, times)
    for k, (robot, traj) in enumerate(zip(inst.robots, trajectories, strict=True)):
        own = point_at(robot.path, robot.cumulative_length, traj.distance(times))
        assert np.array_equal(batched[:, k], own)
