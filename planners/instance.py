"""The problem model and the `stsf-instance/1` file format (DESIGN §3-4).

Every robot is a disc (in 3-D a sphere) of radius r moving forward along a polyline path at speed
<= vmax with |acceleration| <= amax, starting at rest at t = 0 and parking at its goal. Path points
are [x, y] or [x, y, z]; an instance is all 2-D or all 3-D. Obstacles and the free-space grid are
2-D polygons and cells, so only 2-D instances have them. A 3-D instance may declare an
`airspace` (DESIGN §15): its drones may be given other paths in free space, and a leg's speed
limit follows from its direction (`direction_speed_limit`); a drone on a path of several legs
stops at every vertex (`Robot.leg_vmax`). Loading validates the file and fails with an
`InputError` that names the file and the offending field.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import shapely

from .geometry import norm, parse_point
from .obstacles import clearance_violations, obstacles_to_list, parse_obstacles
from .workspace import GridSpace, grid_obstacle_mismatch, parse_grid

INSTANCE_FORMAT = "stsf-instance/1"


class InputError(ValueError):
    """Bad input: the message is one line naming the file and the field."""


@dataclass(frozen=True, eq=False)
class Robot:
    """One robot. `path` is a (k, 2) or (k, 3) float array without repeated consecutive
    points. `leg_vmax` (k - 1 speeds, their largest `vmax`) marks a robot that flies its path leg
    by leg: the speed limit of segment s is leg_vmax[s] and it is at rest at every vertex (an
    airspace drone on a path of several legs, DESIGN §15); None: vmax on the whole path, the
    vertices passed at speed."""

    id: str
    radius: float
    vmax: float
    amax: float
    path: np.ndarray
    leg_vmax: np.ndarray | None = None
    cumulative_length: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        path = np.asarray(self.path, dtype=float)
        if path.ndim != 2 or path.shape[1] not in (2, 3):
            raise ValueError(f"robot {self.id!r}: path must be (k, 2) or (k, 3), got {path.shape}")
        object.__setattr__(self, "path", path)
        object.__setattr__(self, "cumulative_length", _cumulative_length(path))
        if self.leg_vmax is not None:
            legs = np.asarray(self.leg_vmax, dtype=float)
            if legs.shape != (len(path) - 1,) or not np.all(legs > 0):
                raise ValueError(f"robot {self.id!r}: leg_vmax must be one speed > 0 a segment")
            if not math.isclose(float(legs.max()), self.vmax, rel_tol=1e-12):
                raise ValueError(f"robot {self.id!r}: vmax must be the largest of leg_vmax")
            object.__setattr__(self, "leg_vmax", legs)

    @property
    def stops(self) -> np.ndarray:
        """Arc lengths of the interior vertices where the robot is at rest (a leg-by-leg
        robot's, `leg_vmax`); empty for a robot that passes its vertices at speed."""
        if self.leg_vmax is None:
            return np.zeros(0)
        return self.cumulative_length[1:-1]

    @property
    def dim(self) -> int:
        """2 for a planar path, 3 for a path in space."""
        return int(self.path.shape[1])

    @property
    def tau(self) -> float:
        """Moving-average window of the realizer (DESIGN §6): time to reach vmax from rest."""
        return self.vmax / self.amax

    @property
    def length(self) -> float:
        return float(self.cumulative_length[-1])

    @property
    def start(self) -> np.ndarray:
        return self.path[0]

    @property
    def goal(self) -> np.ndarray:
        return self.path[-1]

    def min_travel_time(self) -> float:
        """Minimum rest-to-rest time alone on the path (DESIGN §10: the static bound is their
        max); leg by leg for a robot that stops at its vertices (`leg_vmax`)."""
        if self.leg_vmax is None:
            return rest_to_rest_time(self.length, self.vmax, self.amax)
        legs = np.diff(self.cumulative_length)
        return sum(
            rest_to_rest_time(float(d), float(v), self.amax)
            for d, v in zip(legs, self.leg_vmax, strict=True)
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "radius": self.radius,
            "vmax": self.vmax,
            "amax": self.amax,
            "path": [[float(c) for c in point] for point in self.path],
        }


def direction_speed_limit(
    delta: np.ndarray,
    horizontal_speed: float | np.ndarray,
    vertical_speed: float | np.ndarray,
    cap: float | np.ndarray | None = None,
) -> np.ndarray:
    """The largest speed along each 3-D direction `delta` (n, 3), not necessarily unit, that
    keeps the horizontal speed <= horizontal_speed and the vertical speed <= vertical_speed:
    min(V_h / |u_xy|, V_v / |u_z|) of the unit direction u (a limit whose component is zero
    does not bind), and at most `cap` if given. The one rule of a drone's speed limit: a
    transition's straight line (benchmarks/instances/show.py) and every leg of an airspace
    drone's path (`Airspace`)."""
    u = np.asarray(delta, dtype=float).reshape(-1, 3)
    u = u / np.maximum(norm(u), 1e-300)[:, None]
    horizontal = np.hypot(u[:, 0], u[:, 1])
    vertical = np.abs(u[:, 2])
    with np.errstate(divide="ignore", over="ignore"):
        speed = np.minimum(
            np.where(horizontal > 0, horizontal_speed / horizontal, np.inf),
            np.where(vertical > 0, vertical_speed / vertical, np.inf),
        )
    if cap is not None:
        speed = np.minimum(speed, cap)
    return speed


AIRSPACE_KEYS = ("horizontal_speed", "vertical_speed", "speed")


@dataclass(frozen=True)
class Airspace:
    """The free space of a 3-D instance (field `airspace`, DESIGN §4/§15): drones may fly other
    paths than the instance's (same start and goal), and every leg's speed limit follows from
    its direction by `direction_speed_limit` (at most `speed` if given). A drone's `vmax` is
    the largest limit of its path's legs; on a path of several legs it stops at every vertex."""

    horizontal_speed: float
    vertical_speed: float
    speed: float | None = None

    def leg_speeds(self, path: np.ndarray) -> np.ndarray:
        """The speed limit of every segment of `path` (k, 3)."""
        path = np.asarray(path, dtype=float)
        return direction_speed_limit(
            np.diff(path, axis=0), self.horizontal_speed, self.vertical_speed, self.speed
        )

    def robot(self, rid: str, radius: float, amax: float, path: np.ndarray) -> Robot:
        """A drone on `path`: one leg flies at its limit, several legs leg by leg."""
        legs = self.leg_speeds(path)
        vmax = float(legs.max())
        return Robot(
            rid, radius, vmax, amax, np.asarray(path, dtype=float), legs if len(legs) > 1 else None
        )

    def to_dict(self) -> dict[str, float]:
        out = {"horizontal_speed": self.horizontal_speed, "vertical_speed": self.vertical_speed}
        return out if self.speed is None else {**out, "speed": self.speed}


def rest_to_rest_time(length, vmax, amax):
    """Fastest rest-to-rest time over `length` under speed and acceleration limits (floats, or
    arrays element by element)."""
    if np.ndim(length) or np.ndim(vmax) or np.ndim(amax):
        length, vmax, amax = np.broadcast_arrays(
            *(np.asarray(x, float) for x in (length, vmax, amax))
        )
        cruise = length >= vmax * vmax / amax
        return np.where(cruise, length / vmax + vmax / amax, 2.0 * np.sqrt(length / amax))
    if length >= vmax * vmax / amax:
        return length / vmax + vmax / amax
    return 2.0 * math.sqrt(length / amax)


def _cumulative_length(path: np.ndarray) -> np.ndarray:
    seg = norm(np.diff(path, axis=0))
    return np.concatenate([[0.0], np.cumsum(seg)])


@dataclass(frozen=True, eq=False)
class Instance:
    """A named list of robots plus free-form metadata (family, seed, generator parameters),
    static obstacles (shapely polygons) that every robot's path keeps its radius away from and,
    optionally, the free space robots may be re-routed in (`grid`, planners/workspace.py, in
    2-D; `airspace` in 3-D; without either the paths are fixed). All robots have paths of one
    dimension (`dim`); obstacles and grid exist only in 2-D, an airspace only in 3-D."""

    name: str
    robots: tuple[Robot, ...]
    meta: dict[str, Any] = field(default_factory=dict)
    obstacles: tuple[shapely.Polygon, ...] = ()
    grid: GridSpace | None = None
    # robot ids in the order a path planner routed them (highest priority first: each path
    # avoids the ones before it), a hint for priority planners; None if the paths were given
    priority: tuple[str, ...] | None = None
    # how the paths were chosen (a path mode of `stsf.paths`: congestion, avoid-endpoints,
    # shortest), None if given: a planner does not route them anew the same way
    routing: str | None = None
    airspace: Airspace | None = None

    def __post_init__(self) -> None:
        _check_dimensions(self.robots, self.obstacles, self.grid, InputError, self.airspace)

    @property
    def reroutable(self) -> bool:
        """Whether planners may give robots other paths (a `grid` or an `airspace`)."""
        return self.grid is not None or self.airspace is not None

    @property
    def n(self) -> int:
        return len(self.robots)

    @property
    def dim(self) -> int:
        """2 for a planar instance, 3 for one in space (every robot has paths of this dim)."""
        return self.robots[0].dim if self.robots else 2

    def index_of(self, robot_id: str) -> int:
        return self._index[robot_id]

    @property
    def _index(self) -> dict[str, int]:
        cached = self.__dict__.get("_index_cache")
        if cached is None:
            cached = {r.id: k for k, r in enumerate(self.robots)}
            object.__setattr__(self, "_index_cache", cached)
        return cached

    def static_bound(self) -> float:
        """max over robots of the rest-to-rest time alone: no planner can beat it (on fixed
        paths; a planner that re-routes can go below it by taking shorter paths)."""
        return max(r.min_travel_time() for r in self.robots)

    def straight_line_bound(self) -> float:
        """max over robots of the rest-to-rest time along the straight line from start to goal:
        a lower bound on R_A whatever paths the robots take (for planners that re-route)."""
        if self.airspace is None:
            return max(
                rest_to_rest_time(float(norm(r.goal - r.start)), r.vmax, r.amax)
                for r in self.robots
            )
        ends = np.array([r.goal - r.start for r in self.robots])
        speeds = direction_speed_limit(
            ends, self.airspace.horizontal_speed, self.airspace.vertical_speed, self.airspace.speed
        )
        return max(
            rest_to_rest_time(float(norm(e)), float(v), r.amax)
            for e, v, r in zip(ends, speeds, self.robots, strict=True)
        )

    def priority_order(self) -> list[int] | None:
        """The robot indices in the order of `priority` (files written before it was a field
        keep it in `meta["priority"]`), or None if there is none or it is not a permutation."""
        ids = self.priority if self.priority is not None else self.meta.get("priority")
        if not isinstance(ids, list | tuple) or len(ids) != self.n:
            return None
        try:
            order = [self.index_of(str(i)) for i in ids]
        except KeyError:
            return None
        return order if len(set(order)) == self.n else None

    def with_paths(self, paths: Mapping[int, np.ndarray]) -> Instance:
        """The same instance with the paths of some robots (by index) replaced; in an
        airspace, each new path with the speed limits of its legs."""
        robots = list(self.robots)
        for k, path in paths.items():
            r = robots[k]
            if self.airspace is not None:
                robots[k] = self.airspace.robot(r.id, r.radius, r.amax, path)
            else:
                robots[k] = Robot(r.id, r.radius, r.vmax, r.amax, np.asarray(path, dtype=float))
        return dataclasses.replace(self, robots=tuple(robots))

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "format": INSTANCE_FORMAT,
            "name": self.name,
            "robots": [r.to_dict() for r in self.robots],
        }
        if self.obstacles:
            data["obstacles"] = obstacles_to_list(self.obstacles)
        if self.grid is not None:
            data["grid"] = self.grid.to_dict()
        if self.priority is not None:
            data["priority"] = list(self.priority)
        if self.routing is not None:
            data["routing"] = self.routing
        if self.airspace is not None:
            data["airspace"] = self.airspace.to_dict()
        data["meta"] = copy.deepcopy(self.meta)  # the document is the caller's to edit
        return data

    def check_obstacles(self, source: str = "<instance>") -> None:
        """Raise `InputError` (naming `source`, the robot and the point) if a path comes closer
        to an obstacle than its robot's radius, or leaves the grid."""
        radii = [r.radius for r in self.robots]
        found = clearance_violations(
            [r.path for r in self.robots], radii, self.obstacles, self.grid, limit=1
        )
        if found:
            bad = self.robots[found[0].robot]
            raise InputError(f"{source}: {found[0].describe(bad.id, bad.radius)}")

    def check(self, source: str = "<instance>") -> None:
        """What loading a document of this instance would check beyond its fields (an
        importer's instance is checked here, not by a round trip through JSON): no two robots
        overlap at their starts or goals, the grid's blocked cells are exactly the obstacles,
        every path keeps its radius from them. `InputError` naming `source` otherwise."""

        def fail(msg: str) -> InputError:
            return InputError(f"{source}: {msg}")

        _check_endpoint_overlaps(list(self.robots), fail)
        if self.grid is not None:
            _check_grid_covered(self.grid, self.obstacles, fail)
        self.check_obstacles(source)

    @classmethod
    def from_dict(cls, data: Any, source: str = "<instance>") -> Instance:
        """Build and validate an instance; raises `InputError` naming `source` and the field."""
        return _parse_instance(data, source)

    def save(self, target: str | Path) -> None:
        write_json(self.to_dict(), target)

    @classmethod
    def load(cls, source: str | Path) -> Instance:
        """Load from a file path, or from standard input when `source` is '-'."""
        return load_document(source, cls.from_dict)


def load_instance(source: str | Path) -> Instance:
    """Load and validate an `stsf-instance/1` file (a path, or '-' for standard input)."""
    return Instance.load(source)


# ----------------------------------------------------------------------------- JSON helpers


def source_name(source: str | Path) -> str:
    """How messages name an input: its path, or <stdin> for '-'."""
    return "<stdin>" if str(source) == "-" else str(source)


def read_text(source: str | Path) -> str:
    """The text of a UTF-8 file, or of stdin for '-'; a file that cannot be read is a one-line
    `InputError` naming it (every reader of the toolkit's input files goes through here)."""
    name = source_name(source)
    try:
        return sys.stdin.read() if str(source) == "-" else Path(source).read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{name}: cannot read file: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise InputError(f"{name}: not a UTF-8 text file") from None


def read_json(source: str | Path) -> Any:
    """Read JSON from a path or '-' (stdin); errors become one-line `InputError`s."""
    name = source_name(source)
    text = read_text(source)
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{name}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except ValueError as exc:  # NaN / Infinity literals
        raise InputError(f"{name}: {exc}") from None


_Document = TypeVar("_Document")


def load_document(source: str | Path, parse: Callable[[Any, str], _Document]) -> _Document:
    """`parse` (a reader's from_dict) of the JSON of a path or '-' (stdin), given the name its
    messages use for it."""
    return parse(read_json(source), source_name(source))


def _reject_constant(token: str) -> float:
    raise ValueError(f"non-finite number {token} is not allowed")


def check_document(data: Any, fmt: str, source: str) -> Callable[[str], InputError]:
    """The check every reader of a JSON document starts with: `data` is an object of format
    `fmt` (else an `InputError` naming `source`). Returns the reader's `fail`: the message
    as an `InputError` naming `source`."""

    def fail(msg: str) -> InputError:
        return InputError(f"{source}: {msg}")

    if not isinstance(data, dict):
        raise fail("top level must be a JSON object")
    if data.get("format") != fmt:
        raise fail(f"field 'format' must be {fmt!r}, got {data.get('format')!r}")
    return fail


def jsonable(value: Any) -> Any:
    """`value` (dicts, lists, tuples, numpy scalars, enums) as JSON can hold it: keys as
    strings, enums by their value, non-finite floats as null."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, enum.Enum):
        return value.value
    return value


def write_json(data: Any, target: str | Path) -> None:
    """Write JSON to a path (atomically, via a temporary file) or to stdout for '-'."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    if str(target) == "-":
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
        return
    path = Path(target)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text + "\n", encoding="utf-8")
    tmp.replace(path)


# ----------------------------------------------------------------------------- validation


def _parse_instance(data: Any, source: str) -> Instance:
    fail = check_document(data, INSTANCE_FORMAT, source)
    name = data.get("name", Path(source).stem if not source.startswith("<") else "instance")
    if not isinstance(name, str) or not name:
        raise fail("field 'name' must be a non-empty string")
    robots_data = data.get("robots")
    if not isinstance(robots_data, list):
        raise fail("field 'robots' must be a list")
    if not robots_data:
        raise fail("field 'robots' is empty: an instance needs at least one robot")
    meta = data.get("meta", {})
    if not isinstance(meta, dict):
        raise fail("field 'meta' must be an object")

    robots: list[Robot] = []
    seen: dict[str, int] = {}
    for k, rd in enumerate(robots_data):
        robot = _parse_robot(rd, k, fail)
        if robot.id in seen:
            raise fail(f"robots[{k}]: duplicate id {robot.id!r} (also robots[{seen[robot.id]}])")
        seen[robot.id] = k
        robots.append(robot)
    _check_dimensions(
        robots,
        ("obstacles",) if data.get("obstacles", []) != [] else (),
        data.get("grid"),
        fail,
        data.get("airspace"),
    )
    airspace = None
    if "airspace" in data:
        airspace = _parse_airspace(data["airspace"], fail)
        robots = _airspace_robots(robots, airspace, fail)
    obstacles = parse_obstacles(data["obstacles"], fail) if "obstacles" in data else ()
    grid = parse_grid(data["grid"], fail) if "grid" in data else None
    instance = Instance(
        name=name,
        robots=tuple(robots),
        meta=meta,
        obstacles=obstacles,
        grid=grid,
        priority=_parse_priority(data.get("priority"), seen, fail),
        routing=_parse_routing(data.get("routing"), fail),
        airspace=airspace,
    )
    instance.check(source)
    return instance


def _parse_priority(raw: Any, ids: dict[str, int], fail) -> tuple[str, ...] | None:
    """The optional field `priority`: every robot id once."""
    if raw is None:
        return None
    if not isinstance(raw, list) or sorted(map(str, raw)) != sorted(ids) or len(raw) != len(ids):
        raise fail("field 'priority' must list every robot id exactly once")
    return tuple(str(r) for r in raw)


def _parse_routing(raw: Any, fail) -> str | None:
    """The optional field `routing`: the name of the path mode that chose the paths."""
    if raw is not None and (not isinstance(raw, str) or not raw):
        raise fail("field 'routing' must be the name of a path mode (a non-empty string)")
    return raw


def _check_grid_covered(grid: GridSpace, obstacles, fail) -> None:
    """The obstacles cover exactly the grid's blocked cells (cell centres are checked)."""
    mismatch = grid_obstacle_mismatch(grid, obstacles)
    if mismatch is not None:
        x, y, blocked = mismatch
        raise fail(
            f"field 'grid': cell ({x}, {y}) is "
            + (
                "blocked but its centre is in no obstacle"
                if blocked
                else "free but its centre is inside an obstacle"
            )
            + " (the obstacles must cover exactly the blocked cells)"
        )


def finite_number(text: str, field: str, error: type[Exception] = InputError) -> float:
    """The finite number `text` spells (a field of a text input, `field` its name in the
    messages); else `error` saying what it is not."""
    try:
        value = float(text)
    except ValueError:
        raise error(f"{field} is not a number: {text!r}") from None
    if not math.isfinite(value):
        raise error(f"{field} must be finite, got {text!r}")
    return value


def _number(rd: dict, key: str, where: str, fail) -> float:
    if key not in rd:
        raise fail(f"{where}: missing field {key!r}")
    value = rd[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fail(f"{where}: field {key!r} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise fail(f"{where}: field {key!r} must be finite, got {value!r}")
    return value


def _parse_robot(rd: Any, k: int, fail) -> Robot:
    where = f"robots[{k}]"
    if not isinstance(rd, dict):
        raise fail(f"{where}: must be an object")
    rid = rd.get("id")
    if isinstance(rid, int) and not isinstance(rid, bool):
        rid = str(rid)
    if not isinstance(rid, str) or not rid:
        raise fail(f"{where}: field 'id' must be a non-empty string")
    where = f"robots[{k}] (id {rid!r})"
    values = {}
    for key in ("radius", "vmax", "amax"):
        values[key] = _number(rd, key, where, fail)
        if values[key] <= 0:
            raise fail(f"{where}: field {key!r} must be > 0, got {values[key]!r}")
    if "path" not in rd:
        raise fail(f"{where}: missing field 'path'")
    raw = rd["path"]
    if not isinstance(raw, list) or len(raw) < 2:
        raise fail(f"{where}: field 'path' must be a list of at least 2 points [x, y] or [x, y, z]")
    path = _path_array(raw, where, fail)
    path = _drop_repeated_points(path)
    if len(path) < 2:
        raise fail(f"{where}: field 'path' has zero length")
    return Robot(
        id=rid, radius=values["radius"], vmax=values["vmax"], amax=values["amax"], path=path
    )


def _path_array(raw: list, where: str, fail) -> np.ndarray:
    """The points of a path as a (k, 2) or (k, 3) array. Points of plain numbers, all of one
    dimension, take one conversion (10,000 robots' paths load in a fraction of a second);
    anything else goes point by point, so that the error names the first bad one."""
    if all(
        type(pt) is list and len(pt) in (2, 3) and all(type(c) in (int, float) for c in pt)
        for pt in raw
    ):
        try:
            array = np.array(raw, dtype=float)
        except ValueError:  # points of different dimensions
            array = None
        if array is not None and array.ndim == 2 and np.isfinite(array).all():
            return array
    points = [parse_point(pt, f"{where}: path[{p}]", fail) for p, pt in enumerate(raw)]
    for p, point in enumerate(points):
        if len(point) != len(points[0]):
            raise fail(
                f"{where}: path[{p}] has {len(point)} coordinates but path[0] has "
                f"{len(points[0])}: a path is all [x, y] or all [x, y, z]"
            )
    return np.asarray(points, dtype=float)


def _drop_repeated_points(path: np.ndarray) -> np.ndarray:
    """Remove zero-length segments; they carry no geometry and would divide by zero."""
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(np.diff(path, axis=0) != 0.0, axis=1)
    return path[keep]


def _parse_airspace(raw: Any, fail) -> Airspace:
    """Field `airspace`: {"horizontal_speed": V_h, "vertical_speed": V_v[, "speed": cap]}."""
    if not isinstance(raw, dict):
        raise fail("field 'airspace' must be an object {horizontal_speed, vertical_speed}")
    unknown = sorted(set(raw) - set(AIRSPACE_KEYS))
    if unknown:
        raise fail(
            f"field 'airspace': unknown key {unknown[0]!r} (known: {', '.join(AIRSPACE_KEYS)})"
        )
    values: dict[str, float] = {}
    for key in AIRSPACE_KEYS:
        if key == "speed" and key not in raw:
            continue
        values[key] = _number(raw, key, "field 'airspace'", fail)
        if values[key] <= 0:
            raise fail(f"field 'airspace': {key!r} must be > 0, got {values[key]!r}")
    return Airspace(**values)


def _airspace_robots(robots: list[Robot], airspace: Airspace, fail) -> list[Robot]:
    """The robots with the airspace's speed limits on their legs; a robot's `vmax` must be the
    largest of them (to 1e-9, relative: what a file rounds)."""
    out = []
    for k, r in enumerate(robots):
        drone = airspace.robot(r.id, r.radius, r.amax, r.path)
        if not math.isclose(r.vmax, drone.vmax, rel_tol=1e-9):
            raise fail(
                f"robots[{k}] (id {r.id!r}): field 'vmax' is {r.vmax!r}, but the airspace's "
                f"speed limit along its path is {drone.vmax!r}"
            )
        out.append(drone)
    return out


def _check_dimensions(
    robots: Sequence[Robot], obstacles: Sequence[Any], grid: Any, fail, airspace: Any = None
) -> None:
    """An instance is all 2-D or all 3-D (the robot that differs is named); obstacles and a
    grid, which are 2-D polygons and cells, go only with a 2-D instance, an airspace (speed
    limits by horizontal and vertical direction) only with a 3-D one."""
    if not robots:
        return
    dims = np.array([r.dim for r in robots])
    other = np.flatnonzero(dims != dims[0])
    if len(other):
        k = int(other[0])
        raise fail(
            f"robots[{k}] (id {robots[k].id!r}): its path is {dims[k]}-D but robots[0] "
            f"(id {robots[0].id!r}) has a {dims[0]}-D path: an instance is all 2-D ([x, y]) or "
            "all 3-D ([x, y, z])"
        )
    if dims[0] == 3 and len(obstacles):
        raise fail("field 'obstacles': obstacles are 2-D polygons; a 3-D instance cannot have them")
    if dims[0] == 3 and grid is not None:
        raise fail("field 'grid': the free space is a 2-D grid; a 3-D instance cannot have one")
    if dims[0] == 2 and airspace is not None:
        raise fail("field 'airspace': speed limits by vertical direction need a 3-D instance")


def _check_endpoint_overlaps(robots: list[Robot], fail) -> None:
    """Two robots that overlap at their starts (or at their goals) can never be scheduled."""
    from scipy.spatial import cKDTree

    radii = np.array([r.radius for r in robots])
    for label, pts in (
        ("starts", np.array([r.start for r in robots])),
        ("goals", np.array([r.goal for r in robots])),
    ):
        if len(robots) < 2:
            return
        pairs = cKDTree(pts).query_pairs(2.0 * radii.max(), output_type="ndarray")
        if len(pairs) == 0:
            continue
        i, j = pairs[:, 0], pairs[:, 1]
        dist = norm(pts[i] - pts[j])
        bad = np.flatnonzero(dist < radii[i] + radii[j])
        if len(bad):
            a, b = sorted((int(i[bad[0]]), int(j[bad[0]])))
            raise fail(
                f"robots[{a}] (id {robots[a].id!r}) and robots[{b}] (id {robots[b].id!r}) "
                f"overlap at their {label} (distance {dist[bad[0]]:.6g} < "
                f"{radii[a] + radii[b]:.6g}): the instance can never be solved"
            )
