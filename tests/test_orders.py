"""milp/orders.py: the compiled passage times are `planners.trajectory`'s, bit for bit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.milp.orders import arc_passage_times
from stsf.planners.trajectory import Trajectory, leave_times, reach_times


def _trajectory(rng: np.random.Generator, pieces: int) -> Trajectory:
    """Knots of constant acceleration between them, with rests, and d's rounding noise."""
    dt = rng.uniform(0.05, 3.0, pieces)
    v = rng.uniform(0.0, 2.0, pieces + 1) * (rng.random(pieces + 1) > 0.3)
    v[0] = v[-1] = 0.0
    d = np.concatenate([[0.0], np.cumsum((v[:-1] + v[1:]) / 2 * dt)])
    inner = max(pieces - 1, 0)
    d[1 : 1 + inner] += rng.normal(0.0, 1e-12, inner) * (rng.random(inner) < 0.2)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    return Trajectory("r", np.column_stack([t, d, v]))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), robots=st.integers(1, 5))
def test_arc_passage_times_are_leave_and_reach_times_bit_for_bit(seed, robots):
    rng = np.random.default_rng(seed)
    trajectories = [_trajectory(rng, int(rng.integers(0, 6))) for _ in range(robots)]
    lo_parts, hi_parts, owners = [], [], []
    for r, traj in enumerate(trajectories):
        end = float(traj.knots[-1, 1])
        # arcs anywhere, on the knots exactly, before the start and beyond the end
        arcs = np.concatenate([rng.uniform(-1.0, end + 1.0, 20), traj.knots[:, 1], [0.0, end]])
        lo_parts.append(arcs)
        hi_parts.append(rng.permutation(arcs))
        owners.append(np.full(len(arcs), r))
    owner = np.concatenate(owners)
    lo, hi = np.concatenate(lo_parts), np.concatenate(hi_parts)
    leave, reach = arc_passage_times(trajectories, owner, lo, hi)
    for r, traj in enumerate(trajectories):
        mine = owner == r
        expected_leave = leave_times(traj.knots, lo[mine])
        expected_reach = reach_times(traj.knots, hi[mine])
        assert np.array_equal(leave[mine].view(np.uint64), expected_leave.view(np.uint64))
        assert np.array_equal(reach[mine].view(np.uint64), expected_reach.view(np.uint64))
