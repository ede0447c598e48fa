"""Whole drone shows (issue 29): a storyboard in, every transition planned, one timeline out.

A storyboard is a TOML file (read with the standard library's `tomllib`; docs/cli.md has the
reference): the take-off grid, the scenes in order (a Skybrush static CSV file or one of the
generator's shapes, each held for a time, each with its assignment and what the drones do
that the scene has no point for), the landing (every drone back to its own take-off spot, or
straight down where it is) and the limits. Paths in it are relative to its own folder.

`read_storyboard` checks everything before anything is planned: a bad value is an `InputError`
of one line that names the file, the step (`takeoff`, `scene 2`, `landing`, `limits`) and the
field. `plan_show` plans the transitions one after another with a given planner, every drone
in every one (a drone that holds while others move is an obstacle of that transition), and
verifies each plan; a step without a valid plan is a `ShowError` naming the step and the
drones. `ShowPlan.timeline` joins the steps and the holds into one plan of the whole show (an
airspace instance whose paths are every drone's legs one after another, and its
trajectories), and `ShowPlan.colors_at` gives every drone's colour at any time: a scene's
colour from the start of the transition into it, black for a drone that takes no part.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...planners.base import PlanResult
from ...planners.instance import Airspace, InputError, Instance, read_text
from ...planners.trajectory import Trajectory
from ...planners.verify import followed_instance, verify
from .show import (
    AIR_FORMATIONS,
    ASSIGNMENTS,
    DEFAULT_ALTITUDE,
    GRID_SPACING_FACTOR,
    IDLE_MODES,
    SKYBRUSH_AMAX,
    SKYBRUSH_PROXIMITY,
    SKYBRUSH_VMAX_H,
    SKYBRUSH_VMAX_V,
    SPACING_FACTOR,
    SPACING_STEP,
    check_formation,
    formation_points,
    transition_instance,
)
from .skybrush import WHITE, read_static_csv

LANDINGS = ("home", "in place")
TOP_KEYS = ("name", "fps", "park_altitude", "limits", "takeoff", "scene", "landing")
LIMIT_KEYS = ("safety_distance", "horizontal_speed", "vertical_speed", "acceleration")
TAKEOFF_KEYS = ("drones", "spacing", "file")
SCENE_KEYS = (
    "name",
    "file",
    "shape",
    "points",
    "spacing",
    "altitude",
    "text",
    "seed",
    "hold",
    "assignment",
    "idle",
)
LANDING_KEYS = ("mode",)
BLACK = (0, 0, 0)


class ShowError(RuntimeError):
    """A step of a show has no valid plan (the message names the step and the drones)."""


@dataclass(frozen=True)
class Limits:
    safety_distance: float = SKYBRUSH_PROXIMITY
    horizontal_speed: float = SKYBRUSH_VMAX_H
    vertical_speed: float = SKYBRUSH_VMAX_V
    acceleration: float = SKYBRUSH_AMAX

    @property
    def radius(self) -> float:
        return self.safety_distance / 2.0

    @property
    def airspace(self) -> Airspace:
        return Airspace(self.horizontal_speed, self.vertical_speed)


@dataclass(frozen=True)
class Scene:
    """One formation of the show and how the drones get there."""

    label: str  # "scene 2 ('heart')", for messages
    name: str
    points: np.ndarray  # (m, 3)
    colors: np.ndarray | None  # (m, 3) ints, or None (white)
    hold: float
    assignment: str
    idle: str


@dataclass(frozen=True)
class Storyboard:
    source: str
    name: str
    fps: float
    limits: Limits
    ids: list[str]  # the fleet, in take-off order
    takeoff: np.ndarray  # (n, 3) take-off spots
    takeoff_colors: np.ndarray | None
    scenes: list[Scene]
    landing: str
    park_altitude: float | None

    @property
    def n(self) -> int:
        return len(self.ids)


# ----------------------------------------------------------------------------- reading


def read_storyboard(path: str | Path) -> Storyboard:
    """Read and check a storyboard (module docstring); `InputError` names the file, the step
    and the field."""
    source = str(path)
    try:
        data = tomllib.loads(read_text(path))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: not a TOML storyboard: {exc}") from None
    _known(data, TOP_KEYS, source, "storyboard")
    folder = Path(path).parent
    limits = _limits(_table(data, "limits", source), source)
    ids, takeoff, takeoff_colors = _takeoff(_table(data, "takeoff", source), limits, folder, source)
    raw_scenes = data.get("scene", [])
    if not isinstance(raw_scenes, list) or not raw_scenes:
        raise InputError(f"{source}: no [[scene]]: a show needs at least one formation")
    park = _optional_number(data, "park_altitude", source, "storyboard")
    scenes = [
        _scene(raw, k + 1, len(ids), limits, folder, source, park)
        for k, raw in enumerate(raw_scenes)
    ]
    landing = _table(data, "landing", source)
    _known(landing, LANDING_KEYS, source, "landing")
    mode = landing.get("mode", "home")
    if mode not in LANDINGS:
        raise InputError(
            f"{source}: landing: field 'mode' must be one of {', '.join(map(repr, LANDINGS))}, "
            f"got {mode!r}"
        )
    fps = _optional_number(data, "fps", source, "storyboard")
    if fps is not None and not 0 < fps <= 1000:
        raise InputError(f"{source}: storyboard: field 'fps' must be in (0, 1000], got {fps!r}")
    name = data.get("name", Path(path).stem)
    if not isinstance(name, str) or not name:
        raise InputError(f"{source}: storyboard: field 'name' must be a non-empty string")
    return Storyboard(
        source, name, fps or 24.0, limits, ids, takeoff, takeoff_colors, scenes, mode, park
    )


def _table(data: dict, key: str, source: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise InputError(f"{source}: {key}: must be a table [{key}]")
    return value


def _known(table: dict, keys: Sequence[str], source: str, where: str) -> None:
    unknown = sorted(set(table) - set(keys))
    if unknown:
        raise InputError(
            f"{source}: {where}: unknown field {unknown[0]!r} (known: {', '.join(keys)})"
        )


def _optional_number(table: dict, key: str, source: str, where: str) -> float | None:
    if key not in table:
        return None
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{source}: {where}: field {key!r} must be a number, got {value!r}")
    return float(value)


def _positive(table: dict, key: str, source: str, where: str, default: float) -> float:
    value = _optional_number(table, key, source, where)
    if value is None:
        return default
    if not value > 0:
        raise InputError(f"{source}: {where}: field {key!r} must be > 0, got {value!r}")
    return value


def _limits(table: dict, source: str) -> Limits:
    _known(table, LIMIT_KEYS, source, "limits")
    values = {
        key: _positive(table, key, source, "limits", getattr(Limits, key)) for key in LIMIT_KEYS
    }
    return Limits(**values)


def default_spacing(limits: Limits) -> float:
    """The air formations' spacing by default: sqrt(2) x the safety distance, rounded up to
    5 cm (as the show family's, DESIGN §15)."""
    steps = math.ceil(SPACING_FACTOR * limits.safety_distance / SPACING_STEP - 1e-9)
    return steps * SPACING_STEP


def _takeoff(table: dict, limits: Limits, folder: Path, source: str) -> tuple:
    """The fleet: names, take-off spots (on the ground) and colours."""
    _known(table, TAKEOFF_KEYS, source, "takeoff")
    if "file" in table:
        if "drones" in table or "spacing" in table:
            raise InputError(f"{source}: takeoff: field 'file' goes without 'drones' and 'spacing'")
        formation = _read_csv(table["file"], folder, source, "takeoff")
        radii = np.full(len(formation.names), limits.radius)
        _checked(formation.points, formation.names, radii, source, "takeoff", "file")
        return formation.names, formation.points, formation.colors
    drones = table.get("drones")
    if isinstance(drones, bool) or not isinstance(drones, int) or drones < 1:
        raise InputError(
            f"{source}: takeoff: field 'drones' must be a whole number >= 1, got {drones!r}"
        )
    spacing = _positive(
        table, "spacing", source, "takeoff", GRID_SPACING_FACTOR * default_spacing(limits)
    )
    if spacing < limits.safety_distance:
        raise InputError(
            f"{source}: takeoff: field 'spacing' {spacing:g} m is below the safety distance "
            f"{limits.safety_distance:g} m"
        )
    width = len(str(drones - 1))
    ids = [f"d{k:0{width}d}" for k in range(drones)]
    return ids, formation_points("grid", drones, spacing), None


def _read_csv(value: Any, folder: Path, source: str, where: str):
    if not isinstance(value, str) or not value:
        raise InputError(f"{source}: {where}: field 'file' must be a file name")
    try:
        return read_static_csv(folder / value)
    except InputError as exc:
        raise InputError(f"{source}: {where}: field 'file': {exc}") from None


def _checked(points, names, radii, source: str, where: str, key: str) -> None:
    try:
        check_formation(points, names, radii, "")
    except InputError as exc:
        raise InputError(f"{source}: {where}: field {key!r}{exc}") from None


def _scene(raw: Any, k: int, fleet: int, limits: Limits, folder, source, park) -> Scene:
    """One [[scene]] table, checked (module docstring)."""
    if not isinstance(raw, dict):
        raise InputError(f"{source}: scene {k}: must be a table [[scene]]")
    name = raw.get("name", raw.get("shape", Path(str(raw.get("file", f"scene-{k}"))).stem))
    where = f"scene {k} ({name!r})"
    _known(raw, SCENE_KEYS, source, where)
    if not isinstance(name, str) or not name:
        raise InputError(f"{source}: scene {k}: field 'name' must be a non-empty string")
    hold = _optional_number(raw, "hold", source, where)
    if hold is None or hold < 0:
        raise InputError(
            f"{source}: {where}: field 'hold' must be a number of seconds >= 0, got {raw.get('hold')!r}"
        )
    assignment = raw.get("assignment", "optimal")
    idle = raw.get("idle", "hold")
    for key, value, known in (("assignment", assignment, ASSIGNMENTS), ("idle", idle, IDLE_MODES)):
        if value not in known:
            raise InputError(
                f"{source}: {where}: field {key!r} must be one of {', '.join(known)}, got {value!r}"
            )
    if idle == "park" and park is None:
        raise InputError(
            f"{source}: {where}: field 'idle' is 'park', but the storyboard names no park_altitude"
        )
    points, colors = _scene_points(raw, fleet, limits, folder, source, where)
    if len(points) > fleet:
        key = "file" if "file" in raw else "points"
        raise InputError(
            f"{source}: {where}: field {key!r}: {len(points)} points, but the fleet has only "
            f"{fleet} drones"
        )
    return Scene(where, name, points, colors, float(hold), assignment, idle)


def _scene_points(raw: dict, fleet: int, limits: Limits, folder, source, where) -> tuple:
    """A scene's points and colours: a Skybrush CSV file, or a shape of the generator."""
    radii = None
    if "file" in raw:
        extra = sorted(set(raw) & {"shape", "points", "spacing", "altitude", "text", "seed"})
        if extra:
            raise InputError(f"{source}: {where}: field 'file' goes without {extra[0]!r}")
        formation = _read_csv(raw["file"], folder, source, where)
        radii = np.full(len(formation.names), limits.radius)
        _checked(formation.points, formation.names, radii, source, where, "file")
        return formation.points, formation.colors
    shape = raw.get("shape")
    if shape not in AIR_FORMATIONS:
        raise InputError(
            f"{source}: {where}: field 'shape' must be one of {', '.join(AIR_FORMATIONS)} "
            f"(or give a 'file'), got {shape!r}"
        )
    count = raw.get("points", fleet)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise InputError(
            f"{source}: {where}: field 'points' must be a whole number >= 1, got {count!r}"
        )
    if count > fleet:
        return np.zeros((count, 3)), None  # refused by the caller, naming the field
    spacing = _positive(raw, "spacing", source, where, default_spacing(limits))
    if spacing < limits.safety_distance:
        raise InputError(
            f"{source}: {where}: field 'spacing' {spacing:g} m is below the safety distance "
            f"{limits.safety_distance:g} m"
        )
    altitude = _optional_number(raw, "altitude", source, where)
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise InputError(f"{source}: {where}: field 'seed' must be a whole number, got {seed!r}")
    text = raw.get("text", "STSF")
    try:
        points = formation_points(
            shape,
            count,
            spacing,
            DEFAULT_ALTITUDE if altitude is None else altitude,
            str(text),
            np.random.default_rng(seed),
        )
    except ValueError as exc:  # the generator's GenerationError
        key = "text" if shape == "text" else "points"
        raise InputError(f"{source}: {where}: field {key!r}: {exc}") from None
    return points, None


# ----------------------------------------------------------------------------- planning


@dataclass
class Step:
    """One transition of the show and its plan."""

    label: str  # "takeoff -> scene 1 ('sphere')"
    instance: Instance
    result: PlanResult
    target: np.ndarray  # target point of every drone (-1: idle)
    hold: float  # seconds the formation is held after it
    colors: np.ndarray  # (n, 3) every drone's colour from the step's start
    min_separation: float | None = None
    straight_line_bound: float = 0.0

    @property
    def actuation_time(self) -> float:
        return float(self.result.actuation_time or 0.0)


@dataclass
class ShowPlan:
    storyboard: Storyboard
    steps: list[Step] = field(default_factory=list)

    @property
    def starts(self) -> list[float]:
        """Every step's start on the show's clock."""
        out, t = [], 0.0
        for step in self.steps:
            out.append(t)
            t += step.actuation_time + step.hold
        return out

    @property
    def duration(self) -> float:
        return self.starts[-1] + self.steps[-1].actuation_time if self.steps else 0.0

    def colors_at(self, times: np.ndarray, drones: slice = slice(None)) -> np.ndarray:
        """(F, n, 3) every drone's colour at each time (of the drones in `drones`)."""
        starts = np.array(self.starts)
        which = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(starts) - 1)
        table = np.stack([step.colors[drones] for step in self.steps])
        return table[which]

    def timeline(self) -> tuple[Instance, list[Trajectory]]:
        """The whole show as one plan (module docstring)."""
        return _timeline(self)


def plan_show(
    storyboard: Storyboard,
    planner: Any,
    progress: Callable[[Step], None] | None = None,
) -> ShowPlan:
    """Plan and verify every transition of the show with `planner` (a `Planner`), in order;
    `progress` is called after each. `ShowError` names a step without a valid plan."""
    show = ShowPlan(storyboard)
    positions = storyboard.takeoff.copy()
    previous = _takeoff_colors(storyboard)
    targets = [*storyboard.scenes, None]  # None: the landing
    label_from = "takeoff"
    for k, scene in enumerate(targets):
        label = f"{label_from} -> {scene.label if scene else 'landing'}"
        instance, target, colors = _transition(storyboard, k + 1, positions, scene, previous)
        result = planner.plan(instance)
        step = Step(label, instance, result, target, scene.hold if scene else 0.0, colors)
        _verified(step)
        show.steps.append(step)
        if progress is not None:
            progress(step)
        positions = np.array([r.goal for r in instance.robots])
        previous = colors
        label_from = scene.label if scene else "landing"
    return show


def _takeoff_colors(storyboard: Storyboard) -> np.ndarray:
    if storyboard.takeoff_colors is not None:
        return np.asarray(storyboard.takeoff_colors, dtype=int)
    return np.tile(np.array(WHITE, dtype=int), (storyboard.n, 1))


def _transition(storyboard: Storyboard, k: int, positions, scene: Scene | None, previous):
    """The instance of step k into `scene` (None: the landing), the targets and the colours."""
    sb, limits = storyboard, storyboard.limits
    home = storyboard.takeoff
    if scene is None:
        points = home if sb.landing == "home" else positions * [1.0, 1.0, 0.0] + home * [0, 0, 1]
        assignment, idle, idle_points = "fixed", "hold", None
        where = "landing"
    else:
        points, assignment, idle, where = scene.points, scene.assignment, scene.idle, scene.label
        idle_points = home.copy()  # the parking layer: the take-off spots, raised
        if idle == "park":
            idle_points[:, 2] = sb.park_altitude
    try:
        instance, target = transition_instance(
            f"{sb.name}-step{k}-{scene.name if scene else 'landing'}",
            sb.ids,
            positions,
            points,
            assignment=assignment,
            radius=limits.radius,
            vmax_h=limits.horizontal_speed,
            vmax_v=limits.vertical_speed,
            amax=limits.acceleration,
            sources=(f"{sb.source}: step {k}: the drones' places", f"{sb.source}: {where}"),
            meta={"show": {"storyboard": sb.name, "step": k}},
            idle=idle,
            idle_spots=idle_points,
        )
    except InputError as exc:
        raise ShowError(str(exc)) from None
    colors = previous if scene is None else _scene_colors(scene, target)
    return instance, target, colors


def _scene_colors(scene: Scene, target: np.ndarray) -> np.ndarray:
    """A scene's colour for every drone: its point's (white without colours), black when idle."""
    table = np.asarray(scene.colors, dtype=int) if scene.colors is not None else None
    out = np.tile(np.array(BLACK, dtype=int), (len(target), 1))
    part = target >= 0
    out[part] = WHITE if table is None else table[target[part]]
    return out


def _verified(step: Step) -> None:
    """Verify a step's plan; `ShowError` names the step and the drones when there is none."""
    result, instance = step.result, step.instance
    if not result.status.has_plan:
        why = result.message or str(result.stats.get("lns", result.termination.value))
        blocked = result.stats.get("blocked") or result.stats.get("cycle_robots") or []
        drones = ", ".join(map(str, list(blocked)[:8])) or "(not named by the planner)"
        raise ShowError(f"step {step.label}: no plan ({why}); drones {drones}")
    report = verify(instance, result.trajectories)
    if not report.valid:
        raise ShowError(f"step {step.label}: the plan failed verification: {report.errors[0]}")
    step.min_separation = report.min_separation
    step.straight_line_bound = instance.straight_line_bound()


def _timeline(show: ShowPlan) -> tuple[Instance, list[Trajectory]]:
    """Every drone's legs of every step joined into one path, its knots into one motion (a
    hold is a rest at the end of a step); an airspace instance, since every joint is a vertex
    at which the drone is at rest."""
    sb = show.storyboard
    paths: list[list[np.ndarray]] = [[p[None]] for p in sb.takeoff]
    knots: list[list[np.ndarray]] = [[np.zeros((1, 3))] for _ in range(sb.n)]
    arc = np.zeros(sb.n)
    for start, step in zip(show.starts, show.steps, strict=True):
        followed = followed_instance(step.instance, step.result.trajectories)
        for r, (robot, traj) in enumerate(
            zip(followed.robots, step.result.trajectories, strict=True)
        ):
            paths[r].append(robot.path[1:])
            moving = traj.knots[1:].copy()
            moving[:, 0] += start
            moving[:, 1] += arc[r]
            if start > knots[r][-1][-1, 0] + 1e-9:  # at rest from the last step's end
                knots[r].append(np.array([[start, arc[r], 0.0]]))
            knots[r].append(moving)
            arc[r] += robot.length
    airspace = sb.limits.airspace
    robots, trajectories = [], []
    for r, rid in enumerate(sb.ids):
        path = _joined(np.vstack(paths[r]))
        robots.append(airspace.robot(rid, sb.limits.radius, sb.limits.acceleration, path))
        trajectories.append(Trajectory(rid, np.vstack(knots[r]), path))
    instance = Instance(
        sb.name, tuple(robots), {"show": {"storyboard": sb.name}}, airspace=airspace
    )
    return instance, trajectories


def _joined(path: np.ndarray) -> np.ndarray:
    """A polyline without repeated points (a drone that held its place in a step)."""
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(np.diff(path, axis=0) != 0.0, axis=1)
    return path[keep]


__all__ = [
    "LANDINGS",
    "Limits",
    "Scene",
    "ShowError",
    "ShowPlan",
    "Step",
    "Storyboard",
    "plan_show",
    "read_storyboard",
]
