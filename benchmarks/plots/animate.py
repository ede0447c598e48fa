"""`stsf animate INSTANCE SOLUTION -o out.gif`: the robots of a solution moving along their paths.

Paths are thin lines, robots discs of their real radius (in data units), goals hollow circles
of the same radius, and a clock shows the plan time t. Playback is compressed so that the whole
plan (0 to R_A) takes `duration` seconds at `fps` frames per second. Positions of every robot at
every frame are computed up front with numpy; each frame then only moves the offsets of one
EllipseCollection (and recolours it), so a thousand robots stay cheap.

Disc colours: moving, waiting (standing still before its goal), parked at its goal. Obstacles
(map instances) are filled polygons, one compound path drawn once as static background; a map
instance (`meta.y_axis == "down"`) is drawn as its map file, row 0 at the top.

3-D instances (drone shows) have two views (`view=`):
- `projections` (the default): the front view (x-z, seen from -y: a word in a vertical plane
  reads as written) and the top view (x-y) side by side, equal scale, one EllipseCollection per
  view drawn in depth order (nearer drones on top), the ground z = 0 as a line in the front view;
- `perspective`: one mplot3d view from a fixed camera (front, a little above and to the side),
  the ground grid at z = 0; one 3-D scatter whose projection is redone per frame.
Drones are drawn in their formation colours (`meta["colors"]`, robot id -> [R, G, B] 0..255) on
a night background when the instance has them, else in the state colours. A drone keeps its
real size (radius in data units) unless that is below a few pixels of the view, then the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ...planners.base import Solution
from ...planners.geometry import point_at
from ...planners.instance import InputError, Instance
from ...planners.trajectory import Trajectory, actuation_time, evaluate_distance
from ...planners.verify import followed_instance
from ..errors import ParameterError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# matplotlib is imported where it draws: every `stsf` command imports this module to build
# its parser, and only `stsf animate` should pay for loading matplotlib.

STATE_COLORS = np.array(
    [
        [0.12, 0.47, 0.71, 0.9],  # moving
        [1.00, 0.50, 0.05, 0.9],  # waiting
        [0.55, 0.55, 0.55, 0.7],  # parked at its goal
    ]
)
STATE_NAMES = ("moving", "waiting", "parked")
MOVING, WAITING, PARKED = 0, 1, 2
TRAIL_SECONDS = 1.0  # playback seconds of path shown behind each robot with --trail


class PlanError(InputError):
    """The solution cannot be shown for this instance (no plan, other robots, other paths)."""


def load_plan(instance: Instance, solution: Solution) -> list[Trajectory]:
    """The solution's trajectories in the instance's robot order, checked against the instance.

    Raises `PlanError` when the solution holds no plan or does not belong to the instance.
    """
    if not solution.status.has_plan or not solution.trajectories:
        raise PlanError(f"the solution holds no plan (status {solution.status.value})")
    by_id = {t.id: t for t in solution.trajectories}
    ids = [r.id for r in instance.robots]
    missing = [i for i in ids if i not in by_id]
    extra = sorted(set(by_id) - set(ids))
    if missing or extra:
        what = []
        if missing:
            what.append(f"robots without a trajectory: {_some(missing)}")
        if extra:
            what.append(f"trajectories of unknown robots: {_some(extra)}")
        raise PlanError(
            f"the solution (for {solution.instance or 'an unnamed instance'!r}) does not match "
            f"instance {instance.name!r}: " + "; ".join(what)
        )
    trajectories = [by_id[i] for i in ids]
    try:
        followed = followed_instance(instance, trajectories)
    except InputError as exc:
        raise PlanError(f"the solution does not match instance {instance.name!r}: {exc}") from None
    for robot, traj in zip(followed.robots, trajectories, strict=True):
        end = float(traj.knots[-1, 1])
        if abs(end - robot.length) > 1e-6 * max(1.0, robot.length):
            raise PlanError(
                f"the solution does not match instance {instance.name!r}: robot {robot.id!r} "
                f"ends at d = {end:.6g} m but its path is {robot.length:.6g} m long"
            )
    return trajectories


def _some(names: list[str], limit: int = 5) -> str:
    shown = ", ".join(repr(n) for n in names[:limit])
    return shown + (f" (+{len(names) - limit} more)" if len(names) > limit else "")


def name_mismatch_warning(instance: Instance, solution: Solution) -> str | None:
    """A warning when the solution names another instance (ids and lengths matched anyway)."""
    if solution.instance and solution.instance != instance.name:
        return f"solution is for {solution.instance!r}, instance is {instance.name!r}"
    return None


# ----------------------------------------------------------------------------- motion


def speed(knots: np.ndarray, t: np.ndarray) -> np.ndarray:
    """v(t) from knots (linear between knots, 0 before the start and after the last knot)."""
    t = np.asarray(t, dtype=float)
    kt, kv = knots[:, 0], knots[:, 2]
    if len(kt) < 2:
        return np.zeros_like(t)
    k = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 2)
    span = kt[k + 1] - kt[k]
    v = kv[k] + (kv[k + 1] - kv[k]) * np.clip((t - kt[k]) / span, 0.0, 1.0)
    return np.where((t < kt[0]) | (t >= kt[-1]), 0.0, v)


@dataclass
class Motion:
    """Positions and states of all robots at the frame times."""

    times: np.ndarray  # (F,)
    positions: np.ndarray  # (F, n, dim): dim 2, or 3 for an instance in space
    states: np.ndarray  # (F, n) MOVING / WAITING / PARKED


def sample_motion(instance: Instance, trajectories: list[Trajectory], times: np.ndarray) -> Motion:
    times = np.asarray(times, dtype=float)
    n = instance.n
    positions = np.empty((len(times), n, instance.dim))
    states = np.empty((len(times), n), dtype=np.int8)
    for r, (robot, traj) in enumerate(zip(instance.robots, trajectories, strict=True)):
        d = evaluate_distance(traj.knots, times)
        positions[:, r] = point_at(robot.path, robot.cumulative_length, d)
        moving = speed(traj.knots, times) > 1e-3 * robot.vmax
        states[:, r] = np.where(times >= traj.arrival, PARKED, np.where(moving, MOVING, WAITING))
    return Motion(times, positions, states)


# ----------------------------------------------------------------------------- drawing

OBSTACLE_STYLE = {"facecolor": "#4d4d4d", "edgecolor": "none", "linewidth": 0.0}


def obstacle_path(instance: Instance):
    """All obstacles of `instance` as one compound matplotlib Path (None without obstacles).

    Every ring is one closed sub-path; the polygons are oriented (exteriors counter-clockwise,
    holes clockwise), so holes stay empty whatever the fill rule. One path is one draw call,
    however many polygons a map has."""
    import shapely
    from matplotlib.path import Path as MplPath

    if not instance.obstacles:
        return None
    polygons = shapely.orient_polygons(np.asarray(instance.obstacles, dtype=object))
    rings = shapely.get_rings(polygons)
    coords, ring_of = shapely.get_coordinates(rings, return_index=True)
    codes = np.full(len(coords), MplPath.LINETO, dtype=MplPath.code_type)
    first = np.r_[0, np.flatnonzero(np.diff(ring_of)) + 1]
    codes[first] = MplPath.MOVETO
    codes[np.r_[first[1:] - 1, len(coords) - 1]] = MplPath.CLOSEPOLY
    return MplPath(coords, codes)


def draw_obstacles(ax: Axes, instance: Instance, zorder: float = 0.5, **style):
    """Filled obstacle polygons (holes respected) as one PathPatch; None without obstacles."""
    from matplotlib.patches import PathPatch

    path = obstacle_path(instance)
    if path is None:
        return None
    patch = PathPatch(path, zorder=zorder, **{**OBSTACLE_STYLE, **style})
    ax.add_patch(patch)
    return patch


def y_axis_down(instance: Instance) -> bool:
    """Map instances are drawn as their map file: row 0 at the top (`meta.y_axis == "down"`)."""
    return isinstance(instance.meta, dict) and instance.meta.get("y_axis") == "down"


def set_workspace_view(ax: Axes, instance: Instance, points: np.ndarray, pad: float) -> None:
    """Limits around `points` (and the obstacles, the whole map), equal aspect, y down for
    map instances."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    if instance.obstacles:
        import shapely

        bounds = shapely.total_bounds(np.asarray(instance.obstacles, dtype=object))
        lo, hi = np.minimum(lo, bounds[:2]), np.maximum(hi, bounds[2:])
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    if y_axis_down(instance):
        ax.invert_yaxis()
    ax.set_aspect("equal")


def _discs(ax: Axes, radii: np.ndarray, centres: np.ndarray, **style):
    """Robot-sized circles at `centres`, in data units."""
    from matplotlib.collections import EllipseCollection

    style = {"linewidths": 0.6, "zorder": 2, **style}
    return EllipseCollection(
        2 * radii,
        2 * radii,
        np.zeros(len(radii)),
        units="xy",
        offsets=centres,
        offset_transform=ax.transData,
        **style,
    )


def _state_legend(ax: Axes, obstacles: bool) -> None:
    """The robot states' colours, goals and obstacles, a fixed distance below the axes (clear
    of the x label, whatever their height)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.transforms import offset_copy

    def marker(label: str, face: str, edge: str) -> Line2D:
        return Line2D(
            [], [], marker="o", linestyle="", markerfacecolor=face, markeredgecolor=edge,
            label=label,
        )  # fmt: skip

    handles = [marker(STATE_NAMES[k], STATE_COLORS[k], "black") for k in (MOVING, WAITING, PARKED)]
    handles.append(marker("goal", "none", "#555555"))
    if obstacles:
        handles.append(Patch(label="obstacle", **OBSTACLE_STYLE))
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        bbox_transform=offset_copy(ax.transAxes, ax.figure, y=-36, units="points"),
        ncol=len(handles),
        fontsize=8,
        frameon=False,
    )


class Scene:
    """Artists of one animation; `show(k)` moves everything to frame k without redrawing."""

    def __init__(
        self,
        ax: Axes,
        instance: Instance,
        motion: Motion,
        title: str,
        trail_frames: int = 0,
    ) -> None:
        from matplotlib.collections import EllipseCollection, LineCollection

        self.ax, self.motion, self.trail_frames = ax, motion, trail_frames
        radii = np.array([r.radius for r in instance.robots])
        paths = [r.path for r in instance.robots]
        # Obstacles are static background: drawn once with the rest of the figure, then blitted.
        self.obstacles = draw_obstacles(ax, instance)
        ax.add_collection(LineCollection(paths, colors="#b0b0b0", linewidths=0.6, zorder=1))
        goals = np.array([r.goal for r in instance.robots])
        ax.add_collection(
            _discs(ax, radii, goals, facecolors="none", edgecolors="#555555", linestyles="--")
        )
        self.trail = None
        if trail_frames:
            self.trail = LineCollection([], colors="#1f77b4", linewidths=1.2, alpha=0.5, zorder=3)
            ax.add_collection(self.trail)
        self.discs: EllipseCollection = _discs(
            ax, radii, motion.positions[0], edgecolors="black", linewidths=0.4, zorder=4
        )
        ax.add_collection(self.discs)
        # Clock and legend sit outside the field so that they never hide a robot.
        self.clock = ax.text(
            0.0,
            1.01,
            "",
            transform=ax.transAxes,
            va="bottom",
            ha="left",
            family="monospace",
            fontsize=9,
        )
        step = motion.times[1] - motion.times[0] if len(motion.times) > 1 else 1.0
        self.clock_digits = max(1, min(6, math.ceil(-math.log10(step)) + 1)) if step > 0 else 1
        self.r_a = float(motion.times[-1])
        pts = np.concatenate(paths)
        margin = radii.max() + 0.02 * float(np.ptp(pts, axis=0).max())
        set_workspace_view(ax, instance, pts, margin)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]" + (" (down, as the map file)" if y_axis_down(instance) else ""))
        ax.set_title(title, fontsize=10, pad=16)
        _state_legend(ax, self.obstacles is not None)

    def dynamic(self) -> list:
        """The artists that change from frame to frame."""
        return [a for a in (self.trail, self.discs, self.clock) if a is not None]

    def show(self, k: int) -> list:
        m = self.motion
        self.discs.set_offsets(m.positions[k])
        self.discs.set_facecolor(STATE_COLORS[m.states[k]])
        if self.trail is not None:
            lo = max(0, k - self.trail_frames)
            self.trail.set_segments(list(np.swapaxes(m.positions[lo : k + 1], 0, 1)))
        counts = np.bincount(m.states[k], minlength=3)
        self.clock.set_text(
            f"t = {m.times[k]:.{self.clock_digits}f} s of {self.r_a:.1f} s   "
            f"moving {counts[MOVING]}, waiting {counts[WAITING]}, parked {counts[PARKED]}"
        )
        return self.dynamic()


# ----------------------------------------------------------------------------- 3-D: drone shows

VIEWS = ("projections", "perspective")
NIGHT = "#0b0f17"  # background of views with formation colours: a show is seen at night
# The fixed camera of the perspective: mostly from the front (-y, as the front projection), a
# little above the ground and to the side, so that vertical formations read and depth shows.
CAMERA = {"elev": 14.0, "azim": -72.0, "roll": 0.0}
OUTLINED = 300  # drones drawn with an outline in the state colours, at most
MIN_DRONE = 1 / 200  # smallest drawn drone diameter, as a fraction of the view's extent
# (name, horizontal axis, vertical axis, depth axis, sign): a projection draws its drones in
# the order of sign * depth, so that the nearer ones come last, on top.
PROJECTIONS = (
    ("front", 0, 2, 1, -1.0),  # seen from -y: larger y is farther
    ("top", 0, 1, 2, 1.0),  # seen from above: higher is nearer
)
AXIS_NAMES = "xyz"


def resolve_view(instance: Instance, view: str | None) -> str | None:
    """The view a 3-D instance is drawn in (`projections` unless given); None in 2-D.

    Raises `ParameterError` for an unknown view or a view asked of a 2-D instance."""
    if view is not None and view not in VIEWS:
        raise ParameterError(f"unknown view {view!r} (one of {', '.join(VIEWS)})", "view")
    if instance.dim != 3:
        if view is not None:
            raise ParameterError(
                f"views are for 3-D instances; {instance.name!r} is 2-D (drawn in its plane)",
                "view",
            )
        return None
    return view or VIEWS[0]


def formation_colors(instance: Instance) -> np.ndarray | None:
    """RGBA in 0..1 per robot (instance order) from `meta["colors"]` (`show.meta_colors`: its
    checks and errors), None when absent or empty. Robots without an entry are drawn grey."""
    from ..instances.show import meta_colors

    table = meta_colors(instance)
    if table is None:
        return None
    out = np.tile([0.6, 0.6, 0.6, 1.0], (instance.n, 1))
    for k, robot in enumerate(instance.robots):
        if robot.id in table:
            out[k, :3] = np.asarray(table[robot.id], dtype=float) / 255.0
    return out


@dataclass
class Palette:
    """Colours of a 3-D scene: the drones' (formation or state), background and lines."""

    formation: np.ndarray | None  # (n, 4) fixed colours, or None: state colours
    background: str
    lines: str
    goals: str
    ground: str
    edge: str
    edge_width: float

    @classmethod
    def of(cls, instance: Instance) -> Palette:
        formation = formation_colors(instance)
        if formation is not None:
            # LEDs at night: no outline, which would darken a small drone.
            return cls(formation, NIGHT, "#4a5468", "#7d8799", "#8c7a5b", "none", 0.0)
        # Outlines separate overlapping drones of one state colour, but they double the cost of
        # drawing a frame: only up to OUTLINED drones.
        width = 0.3 if instance.n <= OUTLINED else 0.0
        return cls(None, "white", "#b8b8b8", "#666666", "#8c7a5b", "black", width)

    def drones(self, states: np.ndarray) -> np.ndarray:
        return self.formation if self.formation is not None else STATE_COLORS[states]

    def swatches(self) -> np.ndarray:
        """Colours the GIF palette must hold beyond frame 0's: the state colours, or a few
        formation colours (many are left to the first frame, where every drone is drawn)."""
        if self.formation is None:
            return STATE_COLORS
        unique = np.unique(np.round(self.formation, 3), axis=0)
        return unique if len(unique) <= 4 else np.zeros((0, 4))

    def legend(self) -> list:
        from matplotlib.lines import Line2D

        goal = Line2D(
            [],
            [],
            marker="o",
            linestyle="",
            markerfacecolor="none",
            markeredgecolor=self.goals,
            label="goal",
        )
        if self.formation is not None:
            sample = self.formation[len(self.formation) // 2]
            drone = Line2D(
                [],
                [],
                marker="o",
                linestyle="",
                markerfacecolor=sample,
                markeredgecolor="none",
                label="drone (formation colour)",
            )
            return [drone, goal]
        return [
            Line2D(
                [],
                [],
                marker="o",
                linestyle="",
                markerfacecolor=STATE_COLORS[k],
                markeredgecolor=self.edge,
                label=STATE_NAMES[k],
            )
            for k in (MOVING, WAITING, PARKED)
        ] + [goal]


def _clock_text(motion: Motion, k: int, r_a: float, digits: int) -> str:
    counts = np.bincount(motion.states[k], minlength=3)
    return (
        f"t = {motion.times[k]:.{digits}f} s of {r_a:.1f} s   "
        f"moving {counts[MOVING]}, waiting {counts[WAITING]}, parked {counts[PARKED]}"
    )


def _clock_digits(motion: Motion) -> int:
    step = motion.times[1] - motion.times[0] if len(motion.times) > 1 else 1.0
    return max(1, min(6, math.ceil(-math.log10(step)) + 1)) if step > 0 else 1


def _bounds(instance: Instance) -> tuple[np.ndarray, np.ndarray, float]:
    """Lower and upper corner of everything drawn (the ground z = 0 included) and the margin."""
    pts = np.concatenate([r.path for r in instance.robots])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    lo[2], hi[2] = min(lo[2], 0.0), max(hi[2], 0.0)
    radius = max(r.radius for r in instance.robots)
    return lo, hi, radius + 0.03 * float(max(np.ptp(pts, axis=0).max(), 1.0))


def projections_size(instance: Instance, size: float) -> tuple[float, float]:
    """Figure (width, height) in inches for the two projections at width about 1.5 x `size`:
    both panels share the x scale, so the height follows the taller of z and y spans."""
    lo, hi, pad = _bounds(instance)
    span = hi - lo + 2 * pad
    aspect = max(span[2], span[1]) / span[0]
    width = 1.5 * size
    panel = (width - 0.9) / 2
    return width, min(1.2 * size, max(0.45 * size, panel * aspect + 1.9))


class _Scene3D:
    """What both 3-D scenes keep of the plan: its motion, palette, R_A and clock width."""

    def _begin(self, instance: Instance, motion: Motion, trail_frames: int):
        """Set the shared state; return the instance's bounds (lo, hi, pad)."""
        self.motion, self.trail_frames = motion, trail_frames
        self.palette = Palette.of(instance)
        self.r_a = float(motion.times[-1])
        self.clock_digits = _clock_digits(motion)
        return _bounds(instance)

    def _finish(self, fig: Figure, title: str) -> None:
        """The title above and the palette's legend below the views."""
        fig.suptitle(title, fontsize=10)
        fig.legend(
            handles=self.palette.legend(),
            loc="outside lower center",
            ncol=4,
            fontsize=8,
            frameon=False,
        )


class ProjectionScene(_Scene3D):
    """Front (x-z) and top (x-y) projections side by side; `show(k)` moves to frame k.

    Each view has one EllipseCollection of every drone (real size, or the floor), re-ordered
    per frame by depth; `order[view][m]` is the robot drawn at offset m of that view."""

    def __init__(
        self, fig: Figure, instance: Instance, motion: Motion, title: str, trail_frames: int = 0
    ) -> None:
        from matplotlib.collections import EllipseCollection, LineCollection

        lo, hi, pad = self._begin(instance, motion, trail_frames)
        floor = MIN_DRONE * float(np.ptp(np.vstack([lo, hi]), axis=0).max())
        self.widths = np.maximum(2 * np.array([r.radius for r in instance.robots]), floor)
        self.uniform = bool(np.all(self.widths == self.widths[0]))
        paths = [r.path for r in instance.robots]
        goals = np.array([r.goal for r in instance.robots])
        axes = fig.subplots(1, 2, sharex=True)
        self.axes = dict(zip((p[0] for p in PROJECTIONS), axes, strict=True))
        self.discs, self.trails, self.order = {}, {}, {}
        for (name, h, v, _, _), ax in zip(PROJECTIONS, axes, strict=True):
            ax.set_facecolor(self.palette.background)
            ax.add_collection(
                LineCollection(
                    [p[:, [h, v]] for p in paths],
                    colors=self.palette.lines,
                    linewidths=0.4,
                    alpha=0.6,
                    zorder=1,
                )
            )
            if name == "front":
                ax.axhline(0.0, color=self.palette.ground, linewidth=1.2, zorder=1.5)
            ax.add_collection(
                EllipseCollection(
                    self.widths,
                    self.widths,
                    np.zeros(instance.n),
                    units="xy",
                    offsets=goals[:, [h, v]],
                    offset_transform=ax.transData,
                    facecolors="none",
                    edgecolors=self.palette.goals,
                    linewidths=0.4,
                    zorder=2,
                )
            )
            if trail_frames:
                self.trails[name] = LineCollection(
                    [], colors="#1f77b4", linewidths=1.0, alpha=0.5, zorder=3
                )
                ax.add_collection(self.trails[name])
            self.discs[name] = EllipseCollection(
                self.widths,
                self.widths,
                np.zeros(instance.n),
                units="xy",
                offsets=motion.positions[0][:, [h, v]],
                offset_transform=ax.transData,
                edgecolors=self.palette.edge,
                linewidths=self.palette.edge_width,
                zorder=4,
            )
            ax.add_collection(self.discs[name])
            ax.set_xlim(lo[h] - pad, hi[h] + pad)
            ax.set_ylim(lo[v] - pad, hi[v] + pad)
            ax.set_aspect("equal")
            ax.set_xlabel(f"{AXIS_NAMES[h]} [m]")
            ax.set_ylabel(f"{AXIS_NAMES[v]} [m]")
        self.axes["front"].set_title("front (x-z, seen from -y)", fontsize=9, pad=16)
        self.axes["top"].set_title("top (x-y, seen from above)", fontsize=9, pad=16)
        self.clock = self.axes["front"].text(
            0.0,
            1.01,
            "",
            transform=self.axes["front"].transAxes,
            va="bottom",
            ha="left",
            family="monospace",
            fontsize=8,
        )
        self._finish(fig, title)

    def dynamic(self) -> list:
        """The artists that change from frame to frame."""
        return [*self.trails.values(), *self.discs.values(), self.clock]

    def show(self, k: int) -> list:
        m = self.motion
        pos = m.positions[k]
        colours = self.palette.drones(m.states[k])
        for name, h, v, depth, sign in PROJECTIONS:
            order = np.argsort(sign * pos[:, depth], kind="stable")
            self.order[name] = order
            discs = self.discs[name]
            discs.set_offsets(pos[order][:, [h, v]])
            discs.set_facecolor(colours[order])
            if not self.uniform:
                discs.set_widths(self.widths[order])
                discs.set_heights(self.widths[order])
            if name in self.trails:
                lo = max(0, k - self.trail_frames)
                self.trails[name].set_segments(
                    list(np.swapaxes(m.positions[lo : k + 1][:, :, [h, v]], 0, 1))
                )
        self.clock.set_text(_clock_text(m, k, self.r_a, self.clock_digits))
        return self.dynamic()


class PerspectiveScene(_Scene3D):
    """One mplot3d view from the fixed camera `CAMERA`; `show(k)` moves to frame k.

    One 3-D scatter of every drone: mplot3d sorts it by depth when it projects; the projection
    is redone here per frame because blitting draws the scatter without the axes."""

    def __init__(
        self, fig: Figure, instance: Instance, motion: Motion, title: str, trail_frames: int = 0
    ) -> None:
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        lo, hi, pad = self._begin(instance, motion, trail_frames)
        lo, hi = lo - pad, hi + pad
        lo[2] = 0.0 if lo[2] + pad >= 0.0 else lo[2]  # the ground is the floor of the box
        # Our zorders, not mplot3d's per-collection depth: drones over their paths and goals.
        ax = fig.add_subplot(projection="3d", computed_zorder=False)
        self.ax = ax
        ax.view_init(**CAMERA)
        ax.set_proj_type("persp", focal_length=0.4)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo)  # equal scale on the three axes
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_pane_color(self.palette.background)
        ax.set_facecolor(self.palette.background if self.palette.formation is not None else "white")
        ax.grid(False)  # the ground grid below is the reference; axis grids clutter a show
        ax.tick_params(labelsize=7, pad=0)
        ax.set_xlabel("x [m]", fontsize=8, labelpad=-2)
        ax.set_ylabel("y [m]", fontsize=8, labelpad=-2)
        ax.set_zlabel("z [m]", fontsize=8, labelpad=-2)
        # The ground grid z = 0: static lines, drawn once.
        xs, ys = np.linspace(lo[0], hi[0], 11), np.linspace(lo[1], hi[1], 11)
        grid = [[(x, ys[0], 0.0), (x, ys[-1], 0.0)] for x in xs]
        grid += [[(xs[0], y, 0.0), (xs[-1], y, 0.0)] for y in ys]
        ax.add_collection3d(
            Line3DCollection(
                grid, colors=self.palette.ground, linewidths=0.5, alpha=0.7, zorder=0.5
            ),
            autolim=False,  # the limits are set above, from the instance
        )
        paths = [r.path for r in instance.robots]
        ax.add_collection3d(
            Line3DCollection(paths, colors=self.palette.lines, linewidths=0.4, alpha=0.5, zorder=1),
            autolim=False,
        )
        # Marker size in points: the drone's diameter at the view's scale (the box fills about
        # 70 % of the axes width), at least the floor.
        extent = float(np.ptp(np.vstack([lo, hi]), axis=0).max())
        box_points = 0.7 * fig.get_figwidth() * 72.0
        diameter = np.maximum(2 * np.array([r.radius for r in instance.robots]), MIN_DRONE * extent)
        self.sizes = (diameter * box_points / extent) ** 2
        goals = np.array([r.goal for r in instance.robots])
        ax.scatter(
            goals[:, 0],
            goals[:, 1],
            goals[:, 2],
            s=self.sizes,
            facecolors="none",
            edgecolors=self.palette.goals,
            linewidths=0.4,
            depthshade=False,
            zorder=2,
        )
        self.trail = None
        if trail_frames:
            self.trail = Line3DCollection([], colors="#1f77b4", linewidths=1.0, alpha=0.5, zorder=3)
            ax.add_collection3d(self.trail, autolim=False)
        start = motion.positions[0]
        self.drones = ax.scatter(
            start[:, 0],
            start[:, 1],
            start[:, 2],
            s=self.sizes,
            c=self.palette.drones(motion.states[0]),
            edgecolors=self.palette.edge,
            linewidths=self.palette.edge_width,
            depthshade=False,
            zorder=4,
        )
        self.clock = ax.text2D(
            0.0, 1.0, "", transform=ax.transAxes, family="monospace", fontsize=8, va="bottom"
        )
        self._finish(fig, title)

    def dynamic(self) -> list:
        return [a for a in (self.trail, self.drones, self.clock) if a is not None]

    def show(self, k: int) -> list:
        m = self.motion
        pos = m.positions[k]
        self.drones._offsets3d = (pos[:, 0], pos[:, 1], pos[:, 2])
        if self.palette.formation is None:
            self.drones.set_facecolor(STATE_COLORS[m.states[k]])
        if self.trail is not None:
            lo = max(0, k - self.trail_frames)
            self.trail.set_segments(list(np.swapaxes(m.positions[lo : k + 1], 0, 1)))
        if getattr(self.ax, "M", None) is not None:
            # After the first full draw the camera is fixed: project here, since a blitted
            # frame draws the scatter alone (Axes3D.draw, which projects, does not run).
            self.drones.do_3d_projection()
            if self.trail is not None:
                self.trail.do_3d_projection()
        self.clock.set_text(_clock_text(m, k, self.r_a, self.clock_digits))
        return self.dynamic()


def drone_scene(
    fig: Figure,
    instance: Instance,
    motion: Motion,
    title: str,
    view: str,
    trail_frames: int = 0,
) -> ProjectionScene | PerspectiveScene:
    """The scene of a 3-D instance in `view` (see `resolve_view`) on an empty figure."""
    scene = ProjectionScene if view == "projections" else PerspectiveScene
    return scene(fig, instance, motion, title, trail_frames)


def drone_figure_size(instance: Instance, view: str, size: float) -> tuple[float, float]:
    if view == "projections":
        return projections_size(instance, size)
    return size, 0.85 * size


def frame_count(fps: float, duration: float) -> int:
    """Frames of an animation of `duration` playback seconds: one per 1/fps s, at least 2."""
    return max(2, round(fps * duration))


def _title(instance: Instance, solution: Solution, r_a: float) -> str:
    planner = f", {solution.planner}" if solution.planner else ""
    return f"{instance.name}: {instance.n} robots{planner}, R_A = {r_a:.1f} s"


def _figure(size: float, height: float | None = None) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size, size if height is None else height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def snapshot(
    instance: Instance,
    solution: Solution,
    t: float,
    ax: Axes | None = None,
    size: float = 7.0,
    view: str | None = None,
) -> Figure:
    """One still frame of the animation at plan time `t` (clipped to [0, R_A]).

    A 3-D instance is drawn in `view` (`projections` unless given, see `resolve_view`) on a
    figure of its own: its views need their own axes, so `ax` must be left out."""
    trajectories = load_plan(instance, solution)
    instance = followed_instance(instance, trajectories)  # re-routed robots on their paths
    view = resolve_view(instance, view)
    r_a = actuation_time(trajectories) or 0.0
    times = np.array([0.0, min(max(t, 0.0), r_a)])
    motion = sample_motion(instance, trajectories, times)
    if view is not None:
        if ax is not None:
            raise ParameterError(
                "a 3-D instance is drawn on a figure of its own (its views need their own "
                "axes): leave ax out",
                "ax",
            )
        fig = _figure(*drone_figure_size(instance, view, size))
        scene3d = drone_scene(fig, instance, motion, _title(instance, solution, r_a), view)
        scene3d.r_a = r_a
        scene3d.show(1)
        return fig
    if ax is None:
        fig = _figure(size)
        ax = fig.subplots()
    else:
        fig = ax.figure
    scene = Scene(ax, instance, motion, _title(instance, solution, r_a))
    scene.r_a = r_a
    scene.show(1)
    return fig


def animate(
    instance: Instance,
    solution: Solution,
    out: str | Path,
    fps: float = 20.0,
    duration: float = 20.0,
    trail: bool = False,
    dpi: int = 80,
    size: float = 7.0,
    view: str | None = None,
) -> int:
    """Write a GIF of the solution to `out`; return the number of frames.

    Frame k shows plan time t_k = R_A * k / (frames - 1), so the plan plays in `duration` s.
    A 3-D instance is drawn in `view` (`projections` unless given, see `resolve_view`).
    """
    from matplotlib.animation import FuncAnimation
    from matplotlib.figure import Figure

    from .gif_writer import BlittingPillowWriter, StillCanvas

    trajectories = load_plan(instance, solution)
    instance = followed_instance(instance, trajectories)  # re-routed robots on their paths
    view = resolve_view(instance, view)
    r_a = actuation_time(trajectories) or 0.0
    frames = frame_count(fps, duration)
    motion = sample_motion(instance, trajectories, np.linspace(0.0, r_a, frames))
    trail_frames = max(1, round(TRAIL_SECONDS * fps)) if trail else 0
    speedup = r_a / duration if duration > 0 else 1.0
    title = _title(instance, solution, r_a) + f" (playback x{_speedup(speedup)})"
    scene: Scene | ProjectionScene | PerspectiveScene
    if view is None:
        fig = Figure(figsize=(size, _height(instance, size)), dpi=dpi, layout="constrained")
        StillCanvas(fig)
        scene = Scene(fig.subplots(), instance, motion, title, trail_frames)
        swatches, backdrop = STATE_COLORS, "white"
    else:
        fig = Figure(figsize=drone_figure_size(instance, view, size), dpi=dpi, layout="constrained")
        StillCanvas(fig)
        scene = drone_scene(fig, instance, motion, title, view, trail_frames)
        swatches, backdrop = scene.palette.swatches(), scene.palette.background
    # Render everything that never changes once (layout included, then frozen); every frame
    # only redraws the moving artists over that background.
    scene.show(0)
    moving = scene.dynamic()
    for artist in moving:
        artist.set_animated(True)
    fig.canvas.draw()
    fig.set_layout_engine("none")
    writer = BlittingPillowWriter(
        fps, fig.canvas.copy_from_bbox(fig.bbox), moving, swatches, backdrop
    )
    anim = FuncAnimation(fig, scene.show, frames=frames, blit=False, repeat=False)
    anim.save(str(out), writer=writer, dpi=dpi)
    return frames


def _height(instance: Instance, size: float) -> float:
    """Figure height for width `size`: square, except for a map (obstacles) wider than tall,
    whose frames would otherwise be mostly empty."""
    if not instance.obstacles:
        return size
    import shapely

    x0, y0, x1, y1 = shapely.total_bounds(np.asarray(instance.obstacles, dtype=object))
    pts = np.concatenate([r.path for r in instance.robots])
    lo = np.minimum(pts.min(axis=0), [x0, y0])
    hi = np.maximum(pts.max(axis=0), [x1, y1])
    aspect = float((hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-9))
    return min(size, max(0.4 * size, 0.8 * size * aspect + 1.6))


def _speedup(factor: float) -> str:
    return f"{factor:.0f}" if factor >= 10 else f"{factor:.2g}"
