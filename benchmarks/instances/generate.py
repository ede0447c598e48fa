"""Instance generator (DESIGN §12): reproducible from (family, n, seed, parameters).

Families
- `paper`: the paper's Fig. 5 setting: random starts and goals in a square field (50 m up to 240
  robots, then grown to keep the paper's density), straight paths of about 25 m on average,
  heterogeneous radius (mean 0.30 m), vmax (mean 0.15 m/s) and amax (mean 0.15 m/s^2).
- `formation`: random starts, goals on a pattern (grid, circle, ring, text), assigned by minimum
  total squared distance (scipy's linear_sum_assignment), which keeps straight paths apart.
- `crossing`: starts evenly spaced on a circle, goals (nearly) antipodal: everyone meets in the
  middle.
- `corridor`: a street grid with one lane per direction; L-shaped polyline paths, so robots follow
  each other along lanes and cross at junctions.
- `show`: drone-show transitions in 3-D between formations (show.py).

Generated instances are sequentially feasible (acyclic precedence graph, DESIGN §7) unless
`allow_deadlocks` is set: a robot whose start or goal would close a cycle is redrawn.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from ...planners.geometry import point_segment_distance
from ...planners.instance import Instance, Robot
from ..argtypes import parse_boolean
from ..errors import GenerationError
from .lettering import text_points
from .show import ShowParams, build_show

GENERATOR_VERSION = 1
# Start/goal-to-path distances within this of r_i + r_j count as touching when the generator
# decides precedence edges: a conservative superset of the conflict model's flags.
EDGE_MARGIN = 1e-9


@dataclass
class Kinematics:
    radius: tuple[float, float] = (0.2, 0.4)
    vmax: tuple[float, float] = (0.10, 0.20)
    amax: tuple[float, float] = (0.10, 0.20)
    clearance: float = 0.1  # extra gap between two starts (and two goals)

    def draw(self, rng: np.random.Generator) -> tuple[float, float, float]:
        return (
            float(rng.uniform(*self.radius)),
            float(rng.uniform(*self.vmax)),
            float(rng.uniform(*self.amax)),
        )


@dataclass
class PaperParams(Kinematics):
    field: float | None = None  # side in m; default 50, grown as 50*sqrt(n/240) beyond 240


@dataclass
class FormationParams(Kinematics):
    field: float | None = None  # as for `paper`
    pattern: str = "grid"  # grid | circle | ring | text
    spacing: float = 1.5  # distance between neighbouring goals, m
    text: str = "STSF"


@dataclass
class CrossingParams(Kinematics):
    jitter: float = 0.2  # random angular offset, as a fraction of the spacing


@dataclass
class CorridorParams(Kinematics):
    blocks: int | None = None  # streets per direction; default grows with n
    block: float = 10.0  # distance between streets, m
    lane: float = 1.0  # distance between the two lanes of a street, m


# ----------------------------------------------------------------------------- incremental builder


class _Builder:
    """Adds robots one by one, keeping starts and goals apart and the precedence graph acyclic."""

    def __init__(self, kin: Kinematics, allow_deadlocks: bool) -> None:
        self.kin = kin
        self.allow_deadlocks = allow_deadlocks
        self.robots: list[Robot] = []
        self.starts = np.zeros((0, 2))
        self.goals = np.zeros((0, 2))
        self.radii = np.zeros(0)
        self.seg_p0 = np.zeros((0, 2))
        self.seg_p1 = np.zeros((0, 2))
        self.seg_owner = np.zeros(0, dtype=np.int64)
        self.seg_ww = np.zeros(0)
        self.succ: list[set[int]] = []
        self.pred: list[set[int]] = []

    @property
    def n(self) -> int:
        return len(self.robots)

    def endpoints_clear(self, point: np.ndarray, radius: float, which: str) -> bool:
        pts = self.starts if which == "start" else self.goals
        if not len(pts):
            return True
        gap = np.hypot(*(pts - point).T) - (self.radii + radius)
        return bool(np.all(gap >= self.kin.clearance))

    def _near_paths(self, point: np.ndarray, radius: float) -> np.ndarray:
        """Existing robots whose path passes within r + r_k of `point`."""
        if not self.n:
            return np.zeros(0, dtype=np.int64)
        rel = point - self.seg_p0
        w = self.seg_p1 - self.seg_p0
        t = np.clip((rel[:, 0] * w[:, 0] + rel[:, 1] * w[:, 1]) / self.seg_ww, 0.0, 1.0)
        gap = rel - t[:, None] * w
        reach = self.radii[self.seg_owner] + radius + EDGE_MARGIN
        near = gap[:, 0] ** 2 + gap[:, 1] ** 2 < reach * reach
        return np.unique(self.seg_owner[near])

    def _near_new_path(self, path: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
        if not self.n:
            return np.zeros(0, dtype=np.int64)
        dist = np.min(
            point_segment_distance(points[:, None, :], path[None, :-1], path[None, 1:]), axis=1
        )
        return np.flatnonzero(dist < self.radii + radius + EDGE_MARGIN)

    def edges_for(self, path: np.ndarray, radius: float) -> tuple[set[int], set[int]]:
        """(robots that must go before the new one, robots that must go after it)."""
        before = set(self._near_paths(path[-1], radius).tolist())  # new goal on k's path
        after = set(self._near_paths(path[0], radius).tolist())  # new start on k's path
        before |= set(self._near_new_path(path, self.starts, radius).tolist())
        after |= set(self._near_new_path(path, self.goals, radius).tolist())
        return before, after

    def closes_cycle(self, before: set[int], after: set[int]) -> bool:
        if not before or not after:
            return False
        if before & after:
            return True
        seen = set(after)
        stack = list(after)
        while stack:
            for w in self.succ[stack.pop()]:
                if w in before:
                    return True
                if w not in seen:
                    seen.add(w)
                    stack.append(w)
        return False

    def try_add(self, robot_id: str, path: np.ndarray, kin: tuple[float, float, float]) -> bool:
        radius = kin[0]
        path = np.asarray(path, dtype=float)
        if len(path) < 2 or np.any(np.hypot(*np.diff(path, axis=0).T) == 0):
            return False
        if not (
            self.endpoints_clear(path[0], radius, "start")
            and self.endpoints_clear(path[-1], radius, "goal")
        ):
            return False
        before, after = self.edges_for(path, radius)
        if not self.allow_deadlocks and self.closes_cycle(before, after):
            return False
        self.add(robot_id, path, kin, before, after)
        return True

    def add(self, robot_id, path, kin, before, after) -> None:
        radius, vmax, amax = kin
        k = self.n
        self.robots.append(Robot(robot_id, radius, vmax, amax, path))
        self.starts = np.vstack([self.starts, path[0]])
        self.goals = np.vstack([self.goals, path[-1]])
        self.radii = np.append(self.radii, radius)
        self.seg_p0 = np.vstack([self.seg_p0, path[:-1]])
        self.seg_p1 = np.vstack([self.seg_p1, path[1:]])
        self.seg_owner = np.append(self.seg_owner, np.full(len(path) - 1, k))
        self.seg_ww = np.append(self.seg_ww, np.sum(np.diff(path, axis=0) ** 2, axis=1))
        self.succ.append(set(after))
        self.pred.append(set(before))
        for b in before:
            self.succ[b].add(k)
        for a in after:
            self.pred[a].add(k)


def _place(
    builder: _Builder,
    n: int,
    draw: Callable[[int], np.ndarray],
    rng: np.random.Generator,
    max_attempts: int = 2000,
) -> None:
    for k in range(n):
        for _ in range(max_attempts):
            kin = builder.kin.draw(rng)
            if builder.try_add(f"r{k}", draw(k), kin):
                break
        else:
            raise GenerationError(
                f"could not place robot {k} after {max_attempts} draws: the field is too "
                f"crowded for {n} robots (enlarge it or use fewer robots)"
            )


def _default_field(n: int, field_side: float | None) -> float:
    if field_side is not None:
        return float(field_side)
    return 50.0 * max(1.0, math.sqrt(n / 240.0))


# ----------------------------------------------------------------------------- families


def _paper(
    n: int, rng: np.random.Generator, p: PaperParams, allow: bool
) -> tuple[list[Robot], dict[str, Any]]:
    side = _default_field(n, p.field)
    margin = p.radius[1]
    builder = _Builder(p, allow)

    def draw(_k: int) -> np.ndarray:
        return rng.uniform(margin, side - margin, size=(2, 2))

    _place(builder, n, draw, rng)
    return builder.robots, {"field": side}


def _pattern_points(p: FormationParams, n: int) -> np.ndarray:
    s = p.spacing
    if p.pattern == "grid":
        cols = math.ceil(math.sqrt(n))
        idx = np.arange(n)
        pts = np.column_stack([idx % cols, idx // cols]).astype(float) * s
    elif p.pattern == "circle":
        radius = max(n * s / (2 * math.pi), s)
        ang = 2 * math.pi * np.arange(n) / n
        pts = radius * np.column_stack([np.cos(ang), np.sin(ang)])
    elif p.pattern == "ring":
        inner = n // 2
        outer = n - inner
        r_out = max(outer * s / (2 * math.pi), 2 * s)
        r_in = max(r_out - 2 * s, inner * s / (2 * math.pi))
        r_out = max(r_out, r_in + 2 * s)
        a_out = 2 * math.pi * np.arange(outer) / max(outer, 1)
        a_in = 2 * math.pi * (np.arange(inner) + 0.5) / max(inner, 1)
        pts = np.vstack(
            [
                r_out * np.column_stack([np.cos(a_out), np.sin(a_out)]),
                r_in * np.column_stack([np.cos(a_in), np.sin(a_in)]),
            ]
        )
    elif p.pattern == "text":
        pts = text_points(p.text, n) * s
    else:
        raise GenerationError(f"unknown formation pattern {p.pattern!r} (grid, circle, ring, text)")
    return pts - pts.mean(axis=0)


def _formation(
    n: int, rng: np.random.Generator, p: FormationParams, allow: bool
) -> tuple[list[Robot], dict[str, Any]]:
    pattern = _pattern_points(p, n)
    extent = float(np.max(np.abs(pattern))) * 2.0 + 4.0 * p.radius[1]
    side = _default_field(n, p.field)
    if p.field is None:
        side = max(side, extent)  # the field grows to hold a large pattern
    elif extent > side:
        raise GenerationError(
            f"formation pattern {p.pattern!r} with {n} goals needs a {extent:.0f} m field"
        )
    goals = pattern + side / 2.0
    if p.spacing < 2 * p.radius[1] + p.clearance:
        raise GenerationError(
            f"formation spacing {p.spacing} m is below 2 * max radius + clearance "
            f"({2 * p.radius[1] + p.clearance} m): goals would overlap"
        )
    margin = p.radius[1]
    kins = [p.draw(rng) for _ in range(n)]
    radii = np.array([k[0] for k in kins])
    starts = np.zeros((n, 2))
    placed = np.zeros(n, dtype=bool)
    todo = list(range(n))
    for _round in range(200):
        placed[todo] = False
        for k in todo:  # draw starts apart from the ones already placed
            for _ in range(2000):
                cand = rng.uniform(margin, side - margin, size=2)
                gaps = np.hypot(*(starts[placed] - cand).T) - radii[placed] - radii[k]
                if np.all(gaps >= p.clearance):
                    starts[k] = cand
                    placed[k] = True
                    break
            else:
                raise GenerationError(f"could not place {n} starts in a {side:g} m field")
        cost = ((starts[:, None, :] - goals[None, :, :]) ** 2).sum(axis=2)
        _, assign = linear_sum_assignment(cost)
        builder = _Builder(p, allow_deadlocks=True)
        for k in range(n):
            path = np.array([starts[k], goals[assign[k]]])
            before, after = builder.edges_for(path, radii[k])
            builder.add(f"r{k}", path, kins[k], before, after)
        cycle = None if allow else _find_cycle(builder.succ)
        if cycle is None:
            return builder.robots, {"field": side, "redraw_rounds": _round}
        todo = sorted(set(cycle))
    raise GenerationError(
        "could not draw starts without a precedence cycle for this formation; "
        "try another seed, a larger spacing, or --allow-deadlocks"
    )


def _find_cycle(succ: list[set[int]]) -> list[int] | None:
    from ...planners.precedence import PrecedenceGraph

    edges = np.array([(u, v) for u, vs in enumerate(succ) for v in vs], dtype=np.int64)
    return PrecedenceGraph.from_edges(len(succ), edges.reshape(-1, 2)).find_cycle()


def _crossing(
    n: int, rng: np.random.Generator, p: CrossingParams, allow: bool
) -> tuple[list[Robot], dict[str, Any]]:
    spacing = 2.0 * (2.0 * p.radius[1] + p.clearance)  # goals fall between two starts
    ring = max(n * spacing / (2 * math.pi), 3.0 * spacing)
    step = 2 * math.pi / n
    # Antipodal goals fall between two starts for odd n; for even n shift them by half a step.
    goal_shift = math.pi + (step / 2 if n % 2 == 0 else 0.0)
    builder = _Builder(p, allow)
    centre = np.array([ring, ring]) + 1.0

    def draw(k: int) -> np.ndarray:
        a = k * step + rng.uniform(-p.jitter, p.jitter) * step / 2
        b = a + goal_shift
        return centre + ring * np.array([[math.cos(a), math.sin(a)], [math.cos(b), math.sin(b)]])

    _place(builder, n, draw, rng, max_attempts=200)
    return builder.robots, {"circle_radius": ring}


def _corridor(
    n: int, rng: np.random.Generator, p: CorridorParams, allow: bool
) -> tuple[list[Robot], dict[str, Any]]:
    blocks = p.blocks if p.blocks is not None else max(3, math.ceil(math.sqrt(n / 4.0)))
    half = p.lane / 2.0
    size = blocks * p.block
    builder = _Builder(p, allow)

    def draw(_k: int) -> np.ndarray:
        ys = p.block * rng.integers(0, blocks + 1)
        xs = rng.uniform(0, size)
        xg = p.block * rng.integers(0, blocks + 1)
        yg = rng.uniform(0, size)
        lane_y = ys - half if xg >= xs else ys + half  # drive on the right
        lane_x = xg + half if yg >= lane_y else xg - half
        pts = [(xs, lane_y), (lane_x, lane_y), (lane_x, yg)]
        path = [pts[0]] + [q for prev, q in zip(pts, pts[1:], strict=False) if q != prev]
        return np.array(path) + p.lane

    _place(builder, n, draw, rng)
    return builder.robots, {"blocks": blocks, "field": size + 2 * p.lane}


FAMILIES: dict[str, tuple[Callable, type]] = {
    "paper": (_paper, PaperParams),
    "formation": (_formation, FormationParams),
    "crossing": (_crossing, CrossingParams),
    "corridor": (_corridor, CorridorParams),
    "show": (build_show, ShowParams),  # drone-show transitions in 3-D (show.py)
}


def _family(family: str):
    try:
        return FAMILIES[family]
    except KeyError:
        raise GenerationError(f"unknown family {family!r} (known: {', '.join(FAMILIES)})") from None


def _coerce(params_cls: type, overrides: dict[str, Any]):
    fields = {f.name: f for f in dataclasses.fields(params_cls)}
    defaults = dataclasses.asdict(params_cls())
    values: dict[str, Any] = {}
    for key, raw in overrides.items():
        if key not in fields:
            raise GenerationError(
                f"unknown parameter {key!r} for this family (known: {', '.join(fields)})"
            )
        default = defaults[key]
        value: tuple[float, ...] | str | bool | int | float
        try:
            if isinstance(default, tuple):
                parts = raw.split(",") if isinstance(raw, str) else list(raw)
                value = tuple(float(x) for x in parts)
                if len(value) == 1:
                    value = (value[0], value[0])
                if len(value) != 2 or value[0] > value[1]:
                    raise ValueError
            elif isinstance(default, bool):
                value = parse_boolean(raw)
            elif isinstance(default, str):
                value = str(raw)
            elif isinstance(default, int) or (default is None and key == "blocks"):
                value = int(raw)
            else:
                value = float(raw)
        except (TypeError, ValueError):
            raise GenerationError(f"parameter {key!r}: cannot use {raw!r}") from None
        values[key] = value
    params = params_cls(**values)
    for key in ("radius", "vmax", "amax"):
        lo, hi = getattr(params, key)
        if not (lo > 0 and math.isfinite(hi)):
            raise GenerationError(f"parameter {key!r} must be a positive range, got {lo},{hi}")
    return params


def generate(
    family: str,
    n: int,
    seed: int,
    allow_deadlocks: bool = False,
    **params: Any,
) -> Instance:
    """Generate instance `family-n{n}-s{seed}`; same arguments, same instance."""
    if n < 1:
        raise GenerationError(f"--robots must be >= 1, got {n}")
    builder, params_cls = _family(family)
    p = _coerce(params_cls, params)
    seq = np.random.SeedSequence([int(seed), zlib.crc32(family.encode()), int(n)])
    rng = np.random.default_rng(seq)
    robots, derived = builder(n, rng, p, allow_deadlocks)
    # A builder may name its instances (show-grid-sphere-...) and add top-level meta.
    label, own_meta = derived.pop("name", family), derived.pop("meta", {})
    airspace = derived.pop("airspace", None)
    name = f"{label}-n{n}-s{seed}" + ("-deadlocks" if allow_deadlocks else "")
    resolved = {**dataclasses.asdict(p), **derived}
    meta = {
        "family": family,
        "seed": int(seed),
        "n_robots": n,
        "sequentially_feasible": not allow_deadlocks,
        "generator": {"version": GENERATOR_VERSION, "params": resolved},
        **own_meta,
    }
    return Instance(name=name, robots=tuple(robots), meta=meta, airspace=airspace)


__all__ = ["FAMILIES", "GenerationError", "generate"]
