"""`stsf animate INSTANCE SOLUTION -o out.gif`: the robots of a solution moving along their paths.

Paths are thin lines, robots discs of their real radius (in data units), goals hollow circles
of the same radius, and a clock shows the plan time t. Playback is compressed so that the whole
plan (0 to R_A) takes `duration` seconds at `fps` frames per second. Positions of every robot at
every frame are computed up front with numpy; each frame then only moves the offsets of one
EllipseCollection (and recolours it), so a thousand robots stay cheap.

Disc colours: moving, waiting (standing still before its goal), parked at its goal. Obstacles
(map instances) are filled polygons, one compound path drawn once as static background; a map
instance (`meta.y_axis == "down"`) is drawn as its map file, row 0 at the top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stsf.planners.base import Solution
from stsf.planners.geometry import point_at
from stsf.planners.instance import InputError, Instance
from stsf.planners.trajectory import Trajectory, evaluate_distance
from stsf.planners.verify import followed_instance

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
    positions: np.ndarray  # (F, n, 2)
    states: np.ndarray  # (F, n) MOVING / WAITING / PARKED


def sample_motion(instance: Instance, trajectories: list[Trajectory], times: np.ndarray) -> Motion:
    times = np.asarray(times, dtype=float)
    n = instance.n
    positions = np.empty((len(times), n, 2))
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
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch
        from matplotlib.transforms import offset_copy

        self.ax, self.motion, self.trail_frames = ax, motion, trail_frames
        radii = np.array([r.radius for r in instance.robots])
        paths = [r.path for r in instance.robots]
        # Obstacles are static background: drawn once with the rest of the figure, then blitted.
        self.obstacles = draw_obstacles(ax, instance)
        ax.add_collection(LineCollection(paths, colors="#b0b0b0", linewidths=0.6, zorder=1))
        goals = np.array([r.goal for r in instance.robots])
        ax.add_collection(
            EllipseCollection(
                2 * radii,
                2 * radii,
                np.zeros(len(radii)),
                units="xy",
                offsets=goals,
                offset_transform=ax.transData,
                facecolors="none",
                edgecolors="#555555",
                linewidths=0.6,
                linestyles="--",
                zorder=2,
            )
        )
        self.trail = None
        if trail_frames:
            self.trail = LineCollection([], colors="#1f77b4", linewidths=1.2, alpha=0.5, zorder=3)
            ax.add_collection(self.trail)
        self.discs = EllipseCollection(
            2 * radii,
            2 * radii,
            np.zeros(len(radii)),
            units="xy",
            offsets=motion.positions[0],
            offset_transform=ax.transData,
            edgecolors="black",
            linewidths=0.4,
            zorder=4,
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
        ax.legend(
            handles=[
                Line2D(
                    [],
                    [],
                    marker="o",
                    linestyle="",
                    markerfacecolor=STATE_COLORS[k],
                    markeredgecolor="black",
                    label=STATE_NAMES[k],
                )
                for k in (MOVING, WAITING, PARKED)
            ]
            + [
                Line2D(
                    [],
                    [],
                    marker="o",
                    linestyle="",
                    markerfacecolor="none",
                    markeredgecolor="#555555",
                    label="goal",
                )
            ]
            + ([Patch(label="obstacle", **OBSTACLE_STYLE)] if self.obstacles is not None else []),
            loc="upper center",
            # A fixed distance below the axes (clear of the x label), whatever their height.
            bbox_to_anchor=(0.5, 0.0),
            bbox_transform=offset_copy(ax.transAxes, ax.figure, y=-36, units="points"),
            ncol=5 if self.obstacles is not None else 4,
            fontsize=8,
            frameon=False,
        )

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


def frame_count(fps: float, duration: float) -> int:
    """Frames of an animation of `duration` playback seconds: one per 1/fps s, at least 2."""
    return max(2, round(fps * duration))


def _title(instance: Instance, solution: Solution, r_a: float) -> str:
    planner = f", {solution.planner}" if solution.planner else ""
    return f"{instance.name}: {instance.n} robots{planner}, R_A = {r_a:.1f} s"


def _figure(size: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size, size), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def snapshot(
    instance: Instance, solution: Solution, t: float, ax: Axes | None = None, size: float = 7.0
) -> Figure:
    """One still frame of the animation at plan time `t` (clipped to [0, R_A])."""
    trajectories = load_plan(instance, solution)
    instance = followed_instance(instance, trajectories)  # re-routed robots on their paths
    r_a = max(tr.arrival for tr in trajectories)
    times = np.array([0.0, min(max(t, 0.0), r_a)])
    motion = sample_motion(instance, trajectories, times)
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
) -> int:
    """Write a GIF of the solution to `out`; return the number of frames.

    Frame k shows plan time t_k = R_A * k / (frames - 1), so the plan plays in `duration` s.
    """
    from matplotlib.animation import FuncAnimation
    from matplotlib.figure import Figure

    from .gif_writer import BlittingPillowWriter, StillCanvas

    trajectories = load_plan(instance, solution)
    instance = followed_instance(instance, trajectories)  # re-routed robots on their paths
    r_a = max(tr.arrival for tr in trajectories)
    frames = frame_count(fps, duration)
    motion = sample_motion(instance, trajectories, np.linspace(0.0, r_a, frames))
    fig = Figure(figsize=(size, _height(instance, size)), dpi=dpi, layout="constrained")
    StillCanvas(fig)
    ax = fig.subplots()
    trail_frames = max(1, round(TRAIL_SECONDS * fps)) if trail else 0
    speedup = r_a / duration if duration > 0 else 1.0
    title = _title(instance, solution, r_a) + f" (playback x{_speedup(speedup)})"
    scene = Scene(ax, instance, motion, title, trail_frames)
    # Render everything that never changes once (layout included, then frozen); every frame
    # only redraws the moving artists over that background.
    scene.show(0)
    moving = scene.dynamic()
    for artist in moving:
        artist.set_animated(True)
    fig.canvas.draw()
    fig.set_layout_engine("none")
    writer = BlittingPillowWriter(fps, fig.canvas.copy_from_bbox(fig.bbox), moving, STATE_COLORS)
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
