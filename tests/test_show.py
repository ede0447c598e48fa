"""The drone-show family (benchmarks/instances/show.py): formations, limits, assignment, the
return home, and the family through `stsf generate` and the bench's instance preparation."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.generate import GenerationError, generate
from stsf.benchmarks.instances.show import (
    AIR_FORMATIONS,
    FORMATIONS,
    assign,
    formation_points,
    min_spacing,
)
from stsf.planners.instance import Instance, direction_speed_limit


def line_vmax(starts, goals, vh, vv, cap=None):
    return direction_speed_limit(np.asarray(goals) - np.asarray(starts), vh, vv, cap)


def show(n: int, seed: int = 1, **params) -> Instance:
    return generate("show", n, seed, **params)


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from(FORMATIONS),
    st.integers(1, 300),
    st.floats(3.0, 8.0),
    st.floats(0.0, 50.0),
)
def test_formations_keep_their_spacing_and_place(name, n, spacing, altitude):
    pts = formation_points(name, n, spacing, altitude, rng=np.random.default_rng(n))
    assert pts.shape == (n, 3) and np.all(np.isfinite(pts))
    assert min_spacing(pts) >= spacing * (1 - 1e-9)
    if name == "grid":
        assert np.all(pts[:, 2] == 0)
    else:  # above the ground grid, centred on it
        assert pts[:, 2].min() == pytest.approx(altitude, abs=1e-9)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert (lo[:2] + hi[:2]) / 2 == pytest.approx([0.0, 0.0], abs=1e-9)


def test_text_is_a_word_in_a_vertical_plane():
    pts = formation_points("text", 200, 3.5, text="STSF")
    assert np.ptp(pts[:, 1]) == 0 and np.ptp(pts[:, 0]) > np.ptp(pts[:, 2]) > 0


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda u: np.linalg.norm(u) > 1e-3),
    st.floats(1.0, 20.0),
    st.floats(0.5, 5.0),
)
def test_line_vmax_keeps_both_speed_limits_and_reaches_one(u, vh, vv):
    u = np.asarray(u) / np.linalg.norm(u)
    v = float(line_vmax(np.zeros((1, 3)), u[None] * 7.0, vh, vv)[0])
    horizontal, vertical = v * np.hypot(u[0], u[1]), v * abs(u[2])
    assert horizontal <= vh * (1 + 1e-12) and vertical <= vv * (1 + 1e-12)
    assert max(horizontal / vh, vertical / vv) == pytest.approx(1.0)


def test_line_vmax_of_level_and_vertical_lines():
    starts = np.zeros((2, 3))
    goals = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, -9.0]])
    assert line_vmax(starts, goals, 10.0, 2.0).tolist() == [10.0, 2.0]
    assert line_vmax(starts, goals, 10.0, 2.0, cap=5.0).tolist() == [5.0, 2.0]


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 6), st.integers(0, 10_000))
def test_optimal_assignment_minimises_total_squared_distance(n, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0, 10, (n, 3)), rng.uniform(0, 10, (n, 3))
    got = assign(a, b, "optimal")
    cost = lambda perm: float(((a - b[list(perm)]) ** 2).sum())  # noqa: E731
    best = min(cost(p) for p in itertools.permutations(range(n)))
    assert sorted(got.tolist()) == list(range(n))
    assert cost(got) == pytest.approx(best)
    assert assign(a, b, "fixed").tolist() == list(range(n))


@pytest.mark.parametrize("to", ["sphere", "text", "torus"])
def test_warm_started_assignment_is_scipys_optimum(to):
    """Above AUCTION_MIN_DRONES the auction's prices reduce the cost before scipy solves it:
    the total must be scipy's own optimum on the plain cost."""
    from scipy.optimize import linear_sum_assignment

    from stsf.benchmarks.instances.show import AUCTION_MIN_DRONES

    n = AUCTION_MIN_DRONES + 50
    a, b = formation_points("grid", n, 5.25), formation_points(to, n, 3.5)
    cost = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    rows, cols = linear_sum_assignment(cost)
    got = assign(a, b, "optimal")
    assert sorted(got.tolist()) == list(range(n))
    assert cost[np.arange(n), got].sum() == pytest.approx(cost[rows, cols].sum(), rel=1e-12)


def test_defaults_are_skybrush_limits_and_the_instance_says_so():
    inst = show(30, **{"from": "grid", "to": "sphere"})
    assert inst.name == "show-grid-sphere-n30-s1" and inst.dim == 3
    meta = inst.meta["show"]
    assert (meta["from"], meta["to"], meta["assignment"], meta["history"]) == (
        "grid",
        "sphere",
        "optimal",
        [],
    )
    assert meta["limits"] == {"radius": 1.5, "vmax_h": 10.0, "vmax_v": 2.0, "amax": 4.0}
    for r in inst.robots:
        assert r.radius == 1.5 and r.amax == 4.0 and len(r.path) == 2
        assert r.vmax == pytest.approx(float(line_vmax(r.path[:1], r.path[1:], 10.0, 2.0)[0]))
    assert inst.airspace is not None and inst.airspace.to_dict() == {
        "horizontal_speed": 10.0,
        "vertical_speed": 2.0,
    }
    # same arguments, same instance
    again = show(30, **{"from": "grid", "to": "sphere"})
    assert json.dumps(again.to_dict()) == json.dumps(inst.to_dict())


def test_ranges_are_drawn_per_drone():
    inst = show(40, **{"from": "random", "to": "cube", "radius": "1.2,1.5", "amax": "2,4"})
    radii = np.array([r.radius for r in inst.robots])
    assert radii.min() >= 1.2 and radii.max() <= 1.5 and np.ptp(radii) > 0
    assert inst.meta["show"]["limits"]["radius"][0] >= 1.2


def test_the_return_home_flies_each_drone_to_its_own_take_off_spot():
    n = 60
    up = show(n, **{"from": "grid", "to": "sphere"})
    across = show(n, **{"history": "grid", "from": "sphere", "to": "text"})
    home = show(
        n, **{"history": "grid,sphere", "from": "text", "to": "grid", "assignment": "fixed"}
    )
    assert home.name == "show-grid-sphere-text-grid-fixed-n60-s1"
    ids = [r.id for r in up.robots]
    assert [r.id for r in across.robots] == ids == [r.id for r in home.robots]
    for a, b, c in zip(up.robots, across.robots, home.robots, strict=True):
        assert np.array_equal(b.start, a.goal)  # drone order: take-off order
        assert np.array_equal(c.start, b.goal)
        assert np.array_equal(c.goal, a.start)  # home: its own spot


@pytest.mark.parametrize(
    "params, message",
    [
        ({"from": "grid", "to": "grid"}, "follows itself"),
        ({"from": "blob"}, "unknown formation"),
        ({"spacing": "2.5"}, "below the safety distance"),
        ({"assignment": "greedy"}, "assignment"),
        ({"vmax_h": "0,1"}, "positive range"),
        ({"colour": "red"}, "unknown parameter"),
    ],
)
def test_bad_parameters_are_generation_errors(params, message):
    with pytest.raises(GenerationError, match=message):
        generate("show", 10, 1, **params)


def test_every_air_formation_is_reachable_from_the_grid():
    for to in AIR_FORMATIONS:
        inst = show(50, **{"from": "grid", "to": to})
        assert inst.n == 50 and inst.static_bound() > 0


def test_generate_command_writes_the_show(tmp_path, capsys):
    out = tmp_path / "home.json"
    args = ["generate", "show", "-n", "30", "--history", "grid,sphere", "--from", "text"]
    assert main([*args, "--to", "grid", "--assignment", "fixed", "-o", str(out)]) == 0
    inst = Instance.load(out)
    assert inst.name == "show-grid-sphere-text-grid-fixed-n30-s1"
    assert inst.meta["show"]["history"] == ["grid", "sphere"]
    assert main(["generate", "paper", "-n", "3", "--from", "grid"]) == 2
    bad = tmp_path / "bad.json"
    assert main(["generate", "show", "-n", "5", "--to", "nothing", "-o", str(bad)]) == 2
    assert not bad.exists()
    assert "unknown formation" in capsys.readouterr().err


def test_the_bench_prepares_show_instances_from_string_parameters():
    from stsf.benchmarks.harness.executors import Job  # noqa: F401  (the worker rebuilds them)
    from stsf.benchmarks.instances.families import generated_instances

    prepared = generated_instances(["show"], [20], [1], {"from": "grid", "to": "sphere"})
    assert len(prepared) == 1
    assert prepared[0].name == "show-grid-sphere-n20-s1+from=grid+to=sphere"
    assert prepared[0].static_bound > 0
