"""Lockstep execution of discrete plans (heuristics/lockstep.py): every robot keeps the plan's
timesteps, realized by the shared moving average and checked exactly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import label

from stsf.benchmarks.instances.mapimport import blocked_polygons
from stsf.heuristics.lockstep import (
    Lockstep,
    in_lockstep,
    lockstep_departures,
    lockstep_motion,
    stretched_step,
)
from stsf.paths.mapf import lacam, plan_path
from stsf.planners.instance import Instance, Robot
from stsf.planners.verify import min_separation, verify
from stsf.planners.workspace import GridSpace


def _plan_instance(free, cells, radius=0.3, vmax=1.0, amax=1.0):
    """The instance of a discrete plan ((T + 1, N) flat cells) on grid `free`, 1 m cells, and
    every robot's distance along its path at each timestep."""
    width = free.shape[1]
    robots, arcs = [], []
    for k in range(cells.shape[1]):
        xy = np.column_stack([cells[:, k] % width, cells[:, k] // width])
        path, arc = plan_path(xy, 1.0)
        robots.append(Robot(f"a{k}", radius, vmax, amax, path))
        arcs.append(arc)
    grid = GridSpace(1.0, free)
    instance = Instance("plan", tuple(robots), {}, blocked_polygons(free, 1.0), grid)
    return instance, arcs


@st.composite
def dense_plans(draw):
    """A LaCAM plan of up to 12 agents on a small random grid (starts and goals on up to all
    its free cells: following, corners and rotations are common)."""
    height, width = draw(st.integers(3, 7)), draw(st.integers(3, 7))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    free = rng.random((height, width)) > draw(st.floats(0.0, 0.25))
    labels, count = label(free)
    if count == 0:
        free[:] = True
        labels, count = label(free)
    region = np.flatnonzero(labels.ravel() == 1 + int(np.argmax(np.bincount(labels.ravel())[1:])))
    n = draw(st.integers(2, max(2, min(12, len(region) // 2))))
    if len(region) < 2 * n:
        return None
    ends = rng.choice(region, 2 * n, replace=False)  # 2n distinct cells, as map imports draw
    plan = lacam(free, ends[:n], ends[n:])
    return None if plan is None or plan.makespan == 0 else (free, plan.cells)


@settings(max_examples=60, deadline=None)
@given(dense_plans())
def test_lockstep_keeps_every_valid_plan_apart_at_the_defaults(case):
    """Cells of 1 m, r 0.3 m, 1 m/s, 1 m/s^2 (tau one timestep): the realized robots stay at
    least 1/sqrt(2) m apart, and the motion verifies, obstacles included."""
    if case is None:
        return
    free, cells = case
    instance, arcs = _plan_instance(free, cells)
    motion = lockstep_motion(instance, arcs, 1.0)
    assert motion is not None
    report = verify(instance, motion)
    assert report.valid, report.errors
    assert min_separation(instance, motion) * 0.6 >= 1 / np.sqrt(2) - 1e-9
    # the last move ends at the makespan, then tau to come to rest
    assert max(t.arrival for t in motion) == pytest.approx(len(cells) - 1 + 1.0)


def test_departures_are_the_last_timestep_at_each_position():
    checkpoints, departures = lockstep_departures(np.array([0.0, 0.0, 1.0, 2.0, 2.0, 2.0, 3.0]), 2)
    assert checkpoints.tolist() == [0.0, 1.0, 2.0, 3.0]
    assert departures.tolist() == [2.0, 4.0, 10.0]  # steps 1, 2 and 5, two seconds each


def test_two_robots_turning_a_corner_one_cell_apart_keep_it():
    """The box model refuses this (its corner box covers the diagonal); in lockstep the
    follower keeps the plan's cell behind, 1/sqrt(2) m at the corner."""
    free = np.ones((3, 3), dtype=bool)
    # a0: (1,0) (2,0) (2,1) (2,2); a1 one step behind from (0,0): x is the column, y the row
    path = [1, 2, 5, 8]
    cells = np.array([[path[1 + t] if t < 3 else 8, path[t]] for t in range(4)])
    cells = np.vstack([[1, 0], cells[:-1], [8, 5]])
    instance, arcs = _plan_instance(free, cells)
    motion = lockstep_motion(instance, arcs, 1.0)
    assert motion is not None
    assert min_separation(instance, motion) * 0.6 == pytest.approx(1 / np.sqrt(2))


def test_a_longer_tau_needs_a_longer_timestep():
    """At tau = 4 timesteps robots that start and stop at different times lag by different
    amounts and touch; `stretched_step` gives the timestep of tau, where they do not."""
    free = np.ones((3, 3), dtype=bool)
    # a0 goes up the middle column from the start; a1 waits beside the centre and crosses it
    # the step after a0 left it: a0, at speed, lags its ideal motion by up to 2 m, a1 barely
    cells = np.array([[7, 5], [4, 5], [1, 4], [1, 3]])
    instance, arcs = _plan_instance(free, cells, amax=0.25)
    assert stretched_step(instance, 1.0) == pytest.approx(4.0)
    assert lockstep_motion(instance, arcs, 1.0) is None
    slow = lockstep_motion(instance, arcs, 4.0)
    assert slow is not None and verify(instance, slow).valid
    taken = in_lockstep(instance, arcs)  # the plan's timestep: 1 s
    assert taken is not None and taken.stretched and taken.step == pytest.approx(4.0)
    # the last move starts at timestep 2 (8 s), takes 1 s, then tau
    assert taken.actuation_time == pytest.approx(8.0 + 1.0 + 4.0)
    default, _ = _plan_instance(free, cells)
    assert stretched_step(default, 1.0) is None


def test_a_move_longer_than_a_timestep_is_refused():
    free = np.ones((1, 3), dtype=bool)
    instance, arcs = _plan_instance(free, np.array([[0], [1], [2]]), vmax=0.5)
    with pytest.raises(ValueError, match="a move takes longer than a timestep"):
        lockstep_motion(instance, arcs, 1.0)


def test_an_execution_without_motion_has_no_actuation_time():
    from stsf.heuristics.execute import Execution, _earlier

    # R_A is planners.trajectory.actuation_time's everywhere: None where nothing moves, and
    # any motion comes before none when the lockstep motion and the orders kept are compared
    assert Execution(reason="refused").actuation_time is None
    assert Lockstep([], 1.0, stretched=False).actuation_time is None
    assert _earlier(3.0, None) and _earlier(3.0, 4.0)
    assert not _earlier(None, 4.0) and not _earlier(None, None) and not _earlier(4.0, 4.0)
