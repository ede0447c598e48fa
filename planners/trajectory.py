"""Trajectories as knots [t, d, v] with constant acceleration between knots (DESIGN §4)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Distance along the path over time; parked at the last knot's d after its time. `path` is
    the polyline the robot follows when a planner re-routed it (None: the instance's path)."""

    id: str
    knots: np.ndarray  # (K, 3): t strictly increasing, d, v
    path: np.ndarray | None = None  # (k, 2) or (k, 3) polyline, or None

    @property
    def arrival(self) -> float:
        return float(self.knots[-1, 0])

    def distance(self, t: np.ndarray | float) -> np.ndarray:
        """d(t), vectorized; 0 before t = 0 and the final d after the last knot."""
        return evaluate_distance(self.knots, t)

    def to_list(self) -> list[list[float]]:
        return [[float(t), float(d), float(v)] for t, d, v in self.knots]


def actuation_time(trajectories: Iterable[Trajectory]) -> float | None:
    """R_A of a plan: its latest arrival (DESIGN §10); None when there is no motion at all, so
    that an empty plan is never mistaken for an instant one."""
    return max((t.arrival for t in trajectories), default=None)


def evaluate_distance(knots: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Piecewise-quadratic evaluation of d(t) from knots."""
    t = np.asarray(t, dtype=float)
    kt, kd, kv = knots[:, 0], knots[:, 1], knots[:, 2]
    k = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 1)
    nxt = np.minimum(k + 1, len(kt) - 1)
    span = kt[nxt] - kt[k]
    acc = np.where(span > 0, (kv[nxt] - kv[k]) / np.where(span > 0, span, 1.0), 0.0)
    dt = np.clip(t - kt[k], 0.0, np.where(nxt > k, span, 0.0))
    d = kd[k] + kv[k] * dt + 0.5 * acc * dt * dt
    return np.where(t <= kt[0], kd[0], np.where(t >= kt[-1], kd[-1], d))


def reach_times(knots: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """First time d(t) >= s for every s of `arcs` (inf where the robot never gets there), exact
    on the quadratic pieces: 0 for s <= d(0)."""
    kt, kd, kv = _monotone(knots)
    arcs = np.asarray(arcs, dtype=float)
    k = np.searchsorted(kd, arcs, side="left") - 1  # last knot with d < s
    return _crossing(kt, kd, kv, arcs, k, never=arcs > kd[-1], before=k < 0)


def leave_times(knots: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """Last time d(t) <= s for every s of `arcs`: the moment the robot moves beyond s (inf where
    it never does, -inf for s < d(0)), exact on the quadratic pieces."""
    kt, kd, kv = _monotone(knots)
    arcs = np.asarray(arcs, dtype=float)
    k = np.searchsorted(kd, arcs, side="right") - 1  # last knot with d <= s
    out = _crossing(kt, kd, kv, arcs, k, never=arcs >= kd[-1], before=k < 0)
    return np.where(k < 0, -np.inf, out)


def _monotone(knots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Knot columns with d made non-decreasing (rounding noise in written files)."""
    return knots[:, 0], np.maximum.accumulate(knots[:, 1]), knots[:, 2]


def _crossing(kt, kd, kv, arcs, k, never, before) -> np.ndarray:
    """The time d reaches `arcs` inside knot interval k (constant acceleration there)."""
    k = np.clip(k, 0, len(kt) - 2) if len(kt) > 1 else np.zeros_like(k)
    if len(kt) < 2:
        return np.where(never, np.inf, kt[0])
    span = kt[k + 1] - kt[k]
    acc = np.where(span > 0, (kv[k + 1] - kv[k]) / np.where(span > 0, span, 1.0), 0.0)
    gap = np.maximum(arcs - kd[k], 0.0)
    disc = np.sqrt(np.maximum(kv[k] * kv[k] + 2.0 * acc * gap, 0.0))
    denom = kv[k] + disc
    dt = np.where(denom > 0, 2.0 * gap / np.where(denom > 0, denom, 1.0), 0.0)
    t = kt[k] + np.minimum(dt, span)
    return np.where(never, np.inf, np.where(before, kt[0], t))
