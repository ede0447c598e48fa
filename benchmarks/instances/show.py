"""Drone-show transitions (issue 16): formations, assignment, drone limits, the instance.

A transition flies every drone of one formation along a straight line to a point of the next
formation. The toolkit then chooses *when* each drone moves (the scheduling problem on fixed
paths), where Skybrush Studio's automatic transitions fly every drone at once.

- Formations (`formation_points`): `grid` (a take-off grid on the ground, z = 0), `sphere`
  (a Fibonacci lattice), `cube` (a lattice), `torus` and `text` (in the vertical x-z plane,
  facing an audience along y), `helix` (one strand around the vertical axis) and `random` (a
  jittered lattice in a box). Neighbouring points are at least `spacing` apart in every one; the
  air formations are centred above the ground grid with their lowest point at `altitude`.
- Assignment (`assign`): `optimal` minimises the total squared distance (which keeps straight
  paths apart): scipy's exact `linear_sum_assignment`, warm-started by auction prices (10,000
  drones in about 17 s of CPU instead of more than half an hour); `fixed` sends drone i to
  point i.
- Limits: Skybrush Studio's safety-check defaults (sbstudio/plugin/model/safety_check.py):
  proximity 3 m (radius 1.5 m), horizontal speed 10 m/s, vertical speed 2 m/s, acceleration
  4 m/s^2. A drone's vmax along its line is the largest speed that keeps both speed limits for
  the line's direction (the hub's `direction_speed_limit`). Where every drone has the same
  limits the instance declares them as its `airspace` (DESIGN §15): planners may then give
  drones other paths, each leg under the limit of its own direction.
- `transition_instance` builds the instance from two point sets (the `show` family and the
  Skybrush import both use it); `show_params_class` and `build_show` are the family.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from ...planners.geometry import norm
from ...planners.instance import Airspace, InputError, Instance, Robot, direction_speed_limit
from ..errors import GenerationError
from .lettering import text_points

FORMATIONS = ("grid", "sphere", "cube", "torus", "helix", "text", "random")
AIR_FORMATIONS = tuple(f for f in FORMATIONS if f != "grid")
ASSIGNMENTS = ("optimal", "fixed")

# Skybrush Studio's safety-check defaults.
SKYBRUSH_PROXIMITY = 3.0  # m: the safety distance, so a drone is a sphere of radius 1.5 m
SKYBRUSH_VMAX_H = 10.0  # m/s horizontal
SKYBRUSH_VMAX_V = 2.0  # m/s vertical
SKYBRUSH_AMAX = 4.0  # m/s^2
DEFAULT_RADIUS = SKYBRUSH_PROXIMITY / 2.0
# Default spacing of the air formations: sqrt(2) x the safety distance 2 r_max, rounded up to
# SPACING_STEP. Under the least-squares assignment the common-time transition (DESIGN §15, CAPT)
# keeps drones spacing / sqrt(2) apart, so at this spacing it never lets two touch; at the
# safety distance + 0.5 m (the default before) no schedule along the lines came near the static
# bound (R_A / bound 1.31-1.42 at 100 drones, CP-SAT optima with boxes a twentieth long).
SPACING_FACTOR = math.sqrt(2.0)
SPACING_STEP = 0.05  # m
# The take-off grid is laid out wider than the air formations by default: drones that land on
# a grid at the air spacing pass low over their neighbours' spots, and the return home
# (text -> grid, fixed) then has precedence cycles (109 drones in cycles at N = 1000 with the
# grid at 3.5 m, none at 5.25 m; at N = 5000 one at 1.5 x 4.25 m, none at 2 x).
GRID_SPACING_FACTOR = 2.0
DEFAULT_ALTITUDE = 10.0  # lowest point of an air formation, m above the ground grid
# A drone whose start and target coincide still needs a path of positive length (the model
# has none of zero length): it hops this far up, and stays an obstacle for everyone else.
STATIONARY_HOP = 1e-3
REDRAW_ROUNDS = 50  # draws of a `random` formation until its transition has no cycle
SPACING_TOL = 1e-9  # relative: coordinates read from text files round


# ----------------------------------------------------------------------------- formations


def min_spacing(points: np.ndarray) -> float:
    """The smallest distance between two of the points (inf for fewer than two)."""
    if len(points) < 2:
        return math.inf
    dist, _ = cKDTree(points).query(points, k=2)
    return float(dist[:, 1].min())


def _scaled(points: np.ndarray, spacing: float) -> np.ndarray:
    """Curved shapes: scale so that the closest two points are exactly `spacing` apart."""
    closest = min_spacing(points)
    return points if not math.isfinite(closest) else points * (spacing / closest)


def _grid(n: int, s: float) -> np.ndarray:
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    k = np.arange(n)
    x = (k % cols - (cols - 1) / 2.0) * s
    y = (k // cols - (rows - 1) / 2.0) * s
    return np.column_stack([x, y, np.zeros(n)])


def _sphere(n: int, s: float) -> np.ndarray:
    k = np.arange(n)
    z = 1.0 - 2.0 * (k + 0.5) / n
    rho = np.sqrt(1.0 - z * z)
    angle = math.pi * (3.0 - math.sqrt(5.0)) * k  # the golden angle
    return _scaled(np.column_stack([rho * np.cos(angle), rho * np.sin(angle), z]), s)


def _cube(n: int, s: float) -> np.ndarray:
    """The lattice a x a x c, a the smallest side with a^3 >= n, filled layer by layer from
    the bottom (the top layer may be partial)."""
    a = max(1, round(n ** (1.0 / 3.0)))
    while a**3 < n:
        a += 1
    while a > 1 and (a - 1) ** 3 >= n:
        a -= 1
    k = np.arange(n)
    return np.column_stack([k % a, (k // a) % a, k // (a * a)]).astype(float) * s


def _torus(n: int, s: float) -> np.ndarray:
    """A ring of major radius 2.5 x its tube radius, standing in the x-z plane; rings of the
    tube staggered by half a step, n points taken evenly from the full lattice."""
    tube = max(3, math.ceil(math.sqrt(n / 1.5)))
    ring = max(3, math.ceil(n / tube))
    major, minor = 2.5, 1.0
    u = 2.0 * math.pi * np.repeat(np.arange(ring), tube) / ring
    v = (
        2.0
        * math.pi
        * (np.tile(np.arange(tube), ring) + 0.5 * (np.repeat(np.arange(ring), tube) % 2))
    )
    v = v / tube
    pts = np.column_stack(
        [
            (major + minor * np.cos(v)) * np.cos(u),
            minor * np.sin(v),
            (major + minor * np.cos(v)) * np.sin(u),
        ]
    )
    pick = np.unique(np.round(np.linspace(0, len(pts) - 1, n)).astype(int))
    return _scaled(pts[pick], s)


def _helix(n: int, s: float) -> np.ndarray:
    """One strand around the vertical axis: points `s` apart along it, turns 2 s apart, the
    height about three radii."""
    radius = max(s * math.sqrt(n / (3.0 * math.pi)), s)
    theta = np.arange(n) * s / radius
    pitch = 2.0 * s
    pts = np.column_stack(
        [radius * np.cos(theta), radius * np.sin(theta), pitch * theta / (2.0 * math.pi)]
    )
    return _scaled(pts, s)


def _text(n: int, s: float, text: str) -> np.ndarray:
    flat = text_points(text, n)  # integer lattice: neighbours 1 apart
    return np.column_stack([flat[:, 0], np.zeros(n), flat[:, 1]]) * s


def _random(n: int, s: float, rng: np.random.Generator) -> np.ndarray:
    """n cells of a lattice of pitch 1.5 s drawn at random (about half of the box's cells),
    each point jittered inside its cell by at most 0.25 s per axis: two points differ by at
    least one cell along some axis, so they are at least s apart."""
    pitch = 1.5 * s
    a = math.ceil((2.0 * n) ** (1.0 / 3.0))
    c = math.ceil(2.0 * n / (a * a))
    cells = rng.choice(a * a * c, size=n, replace=False)
    lattice = np.column_stack([cells % a, (cells // a) % a, cells // (a * a)]).astype(float)
    jitter = rng.uniform(-0.25 * s, 0.25 * s, size=(n, 3))
    return lattice * pitch + jitter


def formation_points(
    name: str,
    n: int,
    spacing: float,
    altitude: float = DEFAULT_ALTITUDE,
    text: str = "STSF",
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """The n points (n, 3) of a formation, neighbours at least `spacing` apart: the ground grid
    centred on the origin at z = 0, the air formations centred above it, lowest point at
    `altitude`. `random` draws with `rng`; the others are fixed by (name, n, spacing)."""
    if name == "grid":
        return _grid(n, spacing)
    if name == "sphere":
        pts = _sphere(n, spacing)
    elif name == "cube":
        pts = _cube(n, spacing)
    elif name == "torus":
        pts = _torus(n, spacing)
    elif name == "helix":
        pts = _helix(n, spacing)
    elif name == "text":
        pts = _text(n, spacing, text)
    elif name == "random":
        pts = _random(n, spacing, rng if rng is not None else np.random.default_rng(0))
    else:
        raise GenerationError(f"unknown formation {name!r} (known: {', '.join(FORMATIONS)})")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2] - altitude])
    return pts - centre


# ----------------------------------------------------------------------------- assignment


def assign(starts: np.ndarray, targets: np.ndarray, assignment: str = "optimal") -> np.ndarray:
    """The target index of every drone, -1 for a drone that takes no part (a formation of
    fewer points than drones): `optimal` minimises the total squared distance over the drones
    that take part, whichever they are; `fixed` is the identity (drone i goes to point i, the
    drones beyond the last point take no part).

    `optimal` is scipy's `linear_sum_assignment` (exact) on the dense n x n float64 cost
    matrix (8 n^2 bytes: 800 MB at 10,000 drones; float64 because scipy copies anything else
    to it), columns of cost 0 standing for the places of the drones that take no part. On show
    formations its augmenting paths are long (every drone of a grid shifts towards a sphere):
    230 s at 5,000 drones. So it is warm-started: a few rounds of auction (`_auction_duals`)
    give near-optimal dual prices, and the cost is reduced by them, c_ij + u_i + v_j, which
    changes no assignment's rank (row and column constants add the same to every assignment)
    but leaves scipy almost nothing to search. The result is scipy's exact optimum either way;
    the auction only decides how fast it comes."""
    n, m = len(starts), len(targets)
    if m > n:
        raise ValueError(f"{m} points for {n} drones: a formation needs a drone per point")
    if assignment == "fixed":
        return np.where(np.arange(n) < m, np.arange(n), -1)
    if assignment != "optimal":
        raise ValueError(f"unknown assignment {assignment!r} (known: {', '.join(ASSIGNMENTS)})")
    a = np.asarray(starts, dtype=float)
    b = np.asarray(targets, dtype=float)
    # |a|^2 + |b|^2 - 2 a.b, in place: one n x n array at the peak (an (n, n, 3) difference
    # array would be three); the columns beyond m stay 0
    cost = np.zeros((n, n))
    part = cost[:, :m]
    np.matmul(a, b.T, out=part)
    part *= -2.0
    part += np.einsum("ij,ij->i", a, a)[:, None]
    part += np.einsum("ij,ij->i", b, b)[None, :]
    if len(cost) >= AUCTION_MIN_DRONES:
        spread = float(cost.max() - cost.min())
        if spread > 0:
            rows, cols = _auction_kernel()(
                cost,
                spread / 20.0,
                spread * AUCTION_EPS_END,
                AUCTION_FACTOR,
                AUCTION_BIDS_PER_DRONE * len(cost),
            )
            cost += rows[:, None]
            cost += cols[None, :]
    _, target = linear_sum_assignment(cost)
    return np.where(target < m, target, -1)


AUCTION_MIN_DRONES = 200  # below this scipy alone takes milliseconds
AUCTION_EPS_END = 1e-7  # last bid increment, relative to the cost spread
AUCTION_FACTOR = 5.0  # epsilon-scaling step
AUCTION_BIDS_PER_DRONE = 1000  # bid budget (measured: about 50 per drone at 5,000)


_KERNEL: list[Any] = []


def _auction_kernel() -> Any:
    """`_auction_duals` compiled by numba (imported here: only optimal assignments need it)."""
    if not _KERNEL:
        from numba import njit

        _KERNEL.append(njit(cache=True)(_auction_duals))
    return _KERNEL[0]


def _auction_duals(cost, eps_start, eps_end, factor, max_bids):  # pragma: no cover (numba)
    """Dual prices of the assignment problem min sum c_i,sigma(i) by the forward auction
    (Bertsekas; Gauss-Seidel bids, epsilon-scaling from eps_start down to eps_end): each
    unassigned drone i bids for its best target j (largest -c_ij - p_j), raising p_j by the
    margin over its second best plus eps. Returns (u, p), u_i = max_j (-c_ij - p_j): then
    c_ij + u_i + p_j >= 0 everywhere and is within eps of 0 on the auction's assignment.
    The bid budget bounds the time; prices are useful (and the final solve exact) at any
    stop."""
    n = cost.shape[0]
    prices = np.zeros(n)
    owner = np.full(n, -1, np.int64)
    queue = np.empty(n, np.int64)
    eps = eps_start
    bids = 0
    while True:
        owner[:] = -1
        for i in range(n):
            queue[i] = i
        head, size = 0, n  # a ring of the unassigned drones
        while size > 0 and bids < max_bids:
            i = queue[head]
            head = (head + 1) % n
            size -= 1
            best, second, jbest = -np.inf, -np.inf, 0
            for j in range(n):
                value = -cost[i, j] - prices[j]
                if value > best:
                    second, best, jbest = best, value, j
                elif value > second:
                    second = value
            prices[jbest] += (best - second + eps) if second > -np.inf else eps
            previous = owner[jbest]
            owner[jbest] = i
            if previous >= 0:
                queue[(head + size) % n] = previous
                size += 1
            bids += 1
        if eps <= eps_end or bids >= max_bids:
            break
        eps = max(eps / factor, eps_end)
    profit = np.empty(n)
    for i in range(n):
        top = -np.inf
        for j in range(n):
            top = max(top, -cost[i, j] - prices[j])
        profit[i] = top
    return profit, prices


# ----------------------------------------------------------------------------- checks


def spacing_violation(points: np.ndarray, radii: np.ndarray) -> tuple[int, int, float, int] | None:
    """The closest pair (i, j, distance, number of pairs too close) of points nearer than
    r_i + r_j, or None when every pair keeps its safety distance."""
    if len(points) < 2:
        return None
    reach = 2.0 * float(np.max(radii))
    pairs = cKDTree(points).query_pairs(reach * (1.0 + 1e-6), output_type="ndarray")
    if not len(pairs):
        return None
    i, j = pairs[:, 0], pairs[:, 1]
    dist = norm(points[i] - points[j])
    safety = radii[i] + radii[j]
    bad = np.flatnonzero(dist < safety * (1.0 - SPACING_TOL))
    if not len(bad):
        return None
    worst = bad[np.argmin(dist[bad] / safety[bad])]
    a, b = sorted((int(i[worst]), int(j[worst])))
    return a, b, float(dist[worst]), len(bad)


def check_formation(
    points: np.ndarray, names: Sequence[str], radii: np.ndarray, source: str
) -> None:
    """Raise `InputError` (naming `source`, the two drones and their distance) unless every
    point is finite and every two are at least their safety distance r_i + r_j apart."""
    points = np.asarray(points, dtype=float)
    bad = np.flatnonzero(~np.all(np.isfinite(points), axis=1))
    if len(bad):
        raise InputError(f"{source}: drone {names[bad[0]]!r} has a non-finite coordinate")
    found = spacing_violation(points, np.asarray(radii, dtype=float))
    if found is not None:
        i, j, dist, count = found
        more = f" ({count} pairs too close)" if count > 1 else ""
        raise InputError(
            f"{source}: drones {names[i]!r} and {names[j]!r} are {dist:.6g} m apart, closer "
            f"than their safety distance {radii[i] + radii[j]:.6g} m{more}"
        )


# ----------------------------------------------------------------------------- instance


IDLE_MODES = ("hold", "park", "land")


def transition_instance(
    name: str,
    ids: Sequence[str],
    starts: np.ndarray,
    targets: np.ndarray,
    *,
    assignment: str = "optimal",
    radius: float | np.ndarray = DEFAULT_RADIUS,
    vmax_h: float | np.ndarray = SKYBRUSH_VMAX_H,
    vmax_v: float | np.ndarray = SKYBRUSH_VMAX_V,
    amax: float | np.ndarray = SKYBRUSH_AMAX,
    vmax: float | None = None,
    sources: tuple[str, str] = ("from", "to"),
    target_names: Sequence[str] | None = None,
    meta: Mapping[str, Any] | None = None,
    fixed_paths: bool = False,
    idle: str = "hold",
    idle_points: np.ndarray | None = None,
    idle_spots: np.ndarray | None = None,
) -> tuple[Instance, np.ndarray]:
    """The transition of drones `ids` at `starts` (n, 3) to the points `targets` (m, 3), m <=
    n: both formations checked (`InputError` naming `sources[0]` or `sources[1]`), the targets
    assigned (`assign`: with m < n it picks the drones that take part), one straight segment
    per drone at its `direction_speed_limit`. A drone that takes no part holds its place
    (`idle` "hold") or flies to its own point of `idle_points` (n, 3), or to a spot of
    `idle_spots` (s, 3, assigned by least squares among the idle drones): a parking layer
    ("park") or the ground ("land"). Per-drone values (arrays in drone order) or one value for
    all; `target_names` name the target points in messages. Unless `fixed_paths`, an instance
    whose drones share their speed limits declares them as its `airspace` (planners may
    re-route its drones). Returns the instance and the target index of every drone (-1: idle).
    meta["show"] gets the assignment, the limits and the idle drones (besides `meta`'s own)."""
    starts = np.asarray(starts, dtype=float).reshape(-1, 3)
    targets = np.asarray(targets, dtype=float).reshape(-1, 3)
    n = len(starts)
    if n == 0:
        raise InputError(f"{sources[0]}: no drones")
    if len(targets) > n:
        raise InputError(
            f"{sources[1]}: {len(targets)} points, but {sources[0]} has only {n} drones: a "
            "formation needs a drone for every point"
        )
    radii = np.broadcast_to(np.asarray(radius, dtype=float), (n,))
    check_formation(starts, ids, radii, sources[0])
    # before the assignment, with the smallest radius: a pair too close for it is too close
    # whoever flies there (exact when all radii are equal); after it, drone by drone
    names = list(target_names) if target_names is not None else [f"point {k}" for k in range(n)]
    check_formation(targets, names, np.full(len(targets), radii.min()), sources[1])
    target = assign(starts, targets, assignment)
    goals = _goals(starts, targets, target, idle, idle_points, idle_spots, sources[1])
    check_formation(goals, ids, radii, sources[1])
    still = np.all(goals == starts, axis=1)
    goals[still, 2] += STATIONARY_HOP
    speeds = direction_speed_limit(goals - starts, vmax_h, vmax_v, vmax)
    accel = np.broadcast_to(np.asarray(amax, dtype=float), (n,))
    robots = tuple(
        Robot(
            str(ids[k]),
            float(radii[k]),
            float(speeds[k]),
            float(accel[k]),
            np.array([starts[k], goals[k]]),
        )
        for k in range(n)
    )
    show = dict((meta or {}).get("show", {}))
    show.setdefault("assignment", assignment)
    show.setdefault("limits", _limits(radius, vmax_h, vmax_v, amax, vmax))
    if still.any():
        show["stationary"] = [str(ids[int(k)]) for k in np.flatnonzero(still)]
    if np.any(target < 0):
        show["idle"] = {
            "mode": idle,
            "drones": [str(ids[int(k)]) for k in np.flatnonzero(target < 0)],
        }
    full = {**(meta or {}), "show": show}
    airspace = None if fixed_paths else shared_airspace(vmax_h, vmax_v, vmax)
    return Instance(name=name, robots=robots, meta=full, airspace=airspace), target


def _goals(starts, targets, target, idle: str, idle_points, idle_spots, source: str):
    """Every drone's goal: its target point, or where it goes when it takes no part: its own
    point of `idle_points`, or the spot of `idle_spots` the least-squares assignment among the
    idle drones gives it (as a formation's points are assigned, so their lines keep apart)."""
    if idle not in IDLE_MODES:
        raise ValueError(f"unknown idle mode {idle!r} (known: {', '.join(IDLE_MODES)})")
    goals = targets[np.maximum(target, 0)].copy()
    spare = target < 0
    if not spare.any():
        return goals
    if idle == "hold":
        goals[spare] = starts[spare]
        return goals
    if idle_spots is not None:
        spots = np.asarray(idle_spots, dtype=float).reshape(-1, 3)
        if len(spots) < spare.sum():
            raise InputError(f"{source}: {spare.sum()} idle drones, {len(spots)} spots to go to")
        cost = ((starts[spare][:, None, :] - spots[None, :, :]) ** 2).sum(axis=2)
        _, spot = linear_sum_assignment(cost)
        goals[spare] = spots[spot]
        return goals
    if idle_points is None:
        raise InputError(f"{source}: idle mode {idle!r} needs the points the idle drones go to")
    goals[spare] = np.asarray(idle_points, dtype=float).reshape(-1, 3)[spare]
    return goals


def _limits(radius, vmax_h, vmax_v, amax, vmax) -> dict[str, Any]:
    return {
        "radius": _span(radius),
        "vmax_h": _span(vmax_h),
        "vmax_v": _span(vmax_v),
        "amax": _span(amax),
        **({"vmax": float(vmax)} if vmax is not None else {}),
    }


def shared_airspace(
    vmax_h: float | np.ndarray, vmax_v: float | np.ndarray, cap: float | None
) -> Airspace | None:
    """The airspace of drones whose horizontal and vertical limits are all the same (None when
    they differ: an airspace declares its limits once, for every drone)."""
    h, v = np.unique(np.asarray(vmax_h, dtype=float)), np.unique(np.asarray(vmax_v, dtype=float))
    if len(h) != 1 or len(v) != 1:
        return None
    return Airspace(float(h[0]), float(v[0]), None if cap is None else float(cap))


def _span(value: float | np.ndarray) -> float | list[float]:
    """One value, or [min, max] of per-drone values."""
    arr = np.asarray(value, dtype=float)
    lo, hi = float(arr.min()), float(arr.max())
    return lo if lo == hi else [lo, hi]


def precedence_cycle(instance: Instance) -> list[str] | None:
    """The drones of a cycle of the precedence graph (DESIGN §7), or None if it is acyclic."""
    from ...planners.precedence import PrecedenceGraph, endpoint_precedence_edges

    edges = endpoint_precedence_edges(
        [r.path for r in instance.robots], np.array([r.radius for r in instance.robots])
    )
    cycle = PrecedenceGraph.from_edges(instance.n, edges).find_cycle()
    return None if cycle is None else [instance.robots[k].id for k in cycle]


# ----------------------------------------------------------------------------- the family

# name, type, default, help: `from` is a Python keyword, so the dataclass is built from this
# table (generate.py's parameter handling reads dataclass fields and their defaults).
_FIELDS: tuple[tuple[str, type, Any], ...] = (
    ("from", str, "grid"),  # formation the drones start in
    ("to", str, "sphere"),  # formation they fly to
    ("assignment", str, "optimal"),  # optimal | fixed
    ("history", str, ""),  # formations flown before FROM, comma-separated, the first first
    ("spacing", float, None),  # closest points of a formation, m (default sqrt(2) x 2 r_max)
    ("grid_spacing", float, None),  # the take-off grid's spacing, m (default 2 x spacing)
    ("altitude", float, DEFAULT_ALTITUDE),  # lowest point of an air formation, m
    ("text", str, "STSF"),  # the word of `text`
    ("radius", tuple, (DEFAULT_RADIUS, DEFAULT_RADIUS)),
    ("vmax_h", tuple, (SKYBRUSH_VMAX_H, SKYBRUSH_VMAX_H)),
    ("vmax_v", tuple, (SKYBRUSH_VMAX_V, SKYBRUSH_VMAX_V)),
    ("amax", tuple, (SKYBRUSH_AMAX, SKYBRUSH_AMAX)),
    ("fixed_paths", bool, False),  # straight lines only (no airspace: drones are not re-routed)
)


def show_params_class() -> type:
    """The `show` family's parameters (fields `from`, `to`, ... as `--param KEY=VALUE`)."""

    class ShowParams:
        """Parameters of the `show` family (see `show_params_class`)."""

        vmax_h: tuple[float, float]  # declared for the `vmax` property; all come from _FIELDS
        vmax_v: tuple[float, float]

        def __init__(self, **values: Any) -> None:
            for key, _kind, default in _FIELDS:
                setattr(self, key, values.pop(key, default))
            if values:
                raise TypeError(f"unknown show parameter(s): {', '.join(values)}")

        def __repr__(self) -> str:
            inner = ", ".join(f"{key}={getattr(self, key)!r}" for key, _, _ in _FIELDS)
            return f"ShowParams({inner})"

        @property
        def vmax(self) -> tuple[float, float]:
            """The fastest a drone may fly along any line, hypot(vmax_h, vmax_v): what the
            generator's range check of `vmax` sees."""
            h, v = self.vmax_h, self.vmax_v
            return (math.hypot(h[0], v[0]), math.hypot(h[1], v[1]))

    ShowParams.__annotations__ = {key: kind for key, kind, _ in _FIELDS}
    for key, _kind, default in _FIELDS:
        setattr(ShowParams, key, default)
    return dataclasses.dataclass(init=False, repr=False, eq=False)(ShowParams)


ShowParams = show_params_class()


def _chain(p: Any) -> list[str]:
    history = [h.strip() for h in str(p.history).split(",") if h.strip()]
    chain = [*history, str(getattr(p, "from")), str(p.to)]
    for name in chain:
        if name not in FORMATIONS:
            raise GenerationError(f"unknown formation {name!r} (known: {', '.join(FORMATIONS)})")
    for a, b in zip(chain, chain[1:], strict=False):
        if a == b:
            raise GenerationError(f"formation {a!r} follows itself: nothing to fly")
    if p.assignment not in ASSIGNMENTS:
        raise GenerationError(
            f"parameter 'assignment': {p.assignment!r} (known: {', '.join(ASSIGNMENTS)})"
        )
    return chain


def show_spacing(p: Any) -> tuple[float, float]:
    """The spacing of the air formations (the parameter, or sqrt(2) x the safety distance 2 r_max
    rounded up to 5 cm) and of the take-off grid (the parameter, or 2 x the air spacing)."""
    safety = 2.0 * p.radius[1]
    default = math.ceil(SPACING_FACTOR * safety / SPACING_STEP - 1e-9) * SPACING_STEP
    spacing = default if p.spacing is None else float(p.spacing)
    grid = GRID_SPACING_FACTOR * spacing if p.grid_spacing is None else float(p.grid_spacing)
    for key, value in (("spacing", spacing), ("grid_spacing", grid)):
        if not value >= safety:
            raise GenerationError(
                f"parameter {key!r}: {value:g} m is below the safety distance 2 x max radius "
                f"({safety:g} m): neighbouring drones would touch"
            )
    return spacing, grid


def show_label(p: Any) -> str:
    """`show-grid-sphere` (plus `-fixed` for the fixed assignment); a history comes first."""
    parts = ["show", *_chain(p)]
    return "-".join(parts + (["fixed"] if p.assignment == "fixed" else []))


def build_show(
    n: int, rng: np.random.Generator, p: Any, allow: bool
) -> tuple[list[Robot], dict[str, Any]]:
    """The `show` family (generate.py's builder interface): drones start at FROM where they
    arrived by flying the history chain (optimal assignment each time, from history[0], listed
    in history[0]'s order: take-off order when it is the grid) and fly to TO."""
    chain = _chain(p)
    spacing, grid_spacing = show_spacing(p)
    if not p.altitude >= 0:
        raise GenerationError(f"parameter 'altitude' must be >= 0, got {p.altitude}")
    for key in ("vmax_h", "vmax_v"):
        lo, hi = getattr(p, key)  # ranges checked like generate.py's radius, vmax, amax
        if not (lo > 0 and math.isfinite(hi)):
            raise GenerationError(f"parameter {key!r} must be a positive range, got {lo},{hi}")
    width = len(str(n - 1))
    ids = [f"d{k:0{width}d}" for k in range(n)]
    show: dict[str, Any] = {
        "from": chain[-2],
        "to": chain[-1],
        "history": chain[:-2],
        "assignment": p.assignment,
        "spacing": spacing,
        "grid_spacing": grid_spacing,
        "altitude": float(p.altitude),
    }
    if "text" in chain:
        show["text"] = p.text
    # Only `random` depends on the seed: a transition with a precedence cycle is redrawn (as
    # the other families redraw), one without `random` is refused.
    rounds = REDRAW_ROUNDS if "random" in chain and not allow else 1
    for attempt in range(rounds):
        cache: dict[str, np.ndarray] = {}

        def points(name: str, cache: dict[str, np.ndarray] = cache) -> np.ndarray:
            if name not in cache:  # a formation met twice is the same (the return home)
                s = grid_spacing if name == "grid" else spacing
                cache[name] = formation_points(name, n, s, p.altitude, p.text, rng)
            return cache[name]

        positions = points(chain[0])
        for name in chain[1:-1]:
            positions = points(name)[assign(positions, points(name), "optimal")]
        radius = rng.uniform(p.radius[0], p.radius[1], size=n)
        vmax_h = rng.uniform(p.vmax_h[0], p.vmax_h[1], size=n)
        vmax_v = rng.uniform(p.vmax_v[0], p.vmax_v[1], size=n)
        amax = rng.uniform(p.amax[0], p.amax[1], size=n)
        try:
            instance, _ = transition_instance(
                "show",
                ids,
                positions,
                points(chain[-1]),
                assignment=p.assignment,
                radius=radius,
                vmax_h=vmax_h,
                vmax_v=vmax_v,
                amax=amax,
                sources=(f"formation {chain[-2]}", f"formation {chain[-1]}"),
                meta={"show": {**show, **({"redraw_rounds": attempt} if attempt else {})}},
                fixed_paths=bool(p.fixed_paths),
            )
        except InputError as exc:
            raise GenerationError(str(exc)) from None
        cycle = None if allow else precedence_cycle(instance)
        if cycle is None:
            break
    else:
        assert cycle is not None  # the loop ended without a break: the last draw had one
    own = _accepted(instance, cycle, chain)
    derived = {
        "spacing": spacing,
        "grid_spacing": grid_spacing,
        "name": show_label(p),
        "meta": own,
        "airspace": instance.airspace,
    }
    return list(instance.robots), derived


def _accepted(instance: Instance, cycle: list[str] | None, chain: list[str]) -> dict[str, Any]:
    """The instance's own meta; a precedence cycle is refused unless the instance is in an
    airspace (where the planner gives drones other paths: meta names the cycle)."""
    if cycle is not None and instance.airspace is None:
        shown = ", ".join(cycle[:8]) + (f" (+{len(cycle) - 8} more)" if len(cycle) > 8 else "")
        raise GenerationError(
            f"the transition {chain[-2]} -> {chain[-1]} has a precedence cycle through drones "
            f"{shown}: try a larger spacing, grid_spacing or altitude, or --allow-deadlocks "
            "(or leave fixed_paths out)"
        )
    own: dict[str, Any] = {"show": instance.meta["show"]}
    if cycle is not None:
        own.update(sequentially_feasible=False, cycle_robots=cycle)
    return own


def meta_colors(instance: Instance) -> dict[str, tuple[int, int, int]] | None:
    """The formation colours of `meta.colors` (robot id -> [R, G, B], numbers 0..255, rounded
    to integers), checked; None when the field is absent or empty. A malformed field or entry
    is an `InputError` naming the field and the robot."""
    colors = instance.meta.get("colors") if isinstance(instance.meta, dict) else None
    if colors is None or (isinstance(colors, dict) and not colors):
        return None
    where = f"instance {instance.name!r}: field 'meta.colors'"
    if not isinstance(colors, dict):
        raise InputError(f"{where} must map robot ids to [R, G, B] (0..255)")
    table: dict[str, tuple[int, int, int]] = {}
    for robot in instance.robots:
        rgb = colors.get(robot.id)
        if rgb is None:
            continue
        ok = (
            isinstance(rgb, list | tuple)
            and len(rgb) == 3
            and all(isinstance(c, int | float) and not isinstance(c, bool) for c in rgb)
            and all(0 <= c <= 255 for c in rgb)
        )
        if not ok:
            raise InputError(f"{where}, robot {robot.id!r}: {rgb!r} is not [R, G, B] in 0..255")
        table[robot.id] = (round(rgb[0]), round(rgb[1]), round(rgb[2]))
    return table


__all__ = [
    "ASSIGNMENTS",
    "FORMATIONS",
    "IDLE_MODES",
    "ShowParams",
    "assign",
    "build_show",
    "check_formation",
    "formation_points",
    "meta_colors",
    "transition_instance",
]
