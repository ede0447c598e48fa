"""`stsf diagram INSTANCE SOLUTION --pair I J -o out.png`: the coordination diagram of two robots.

The plane is (d_I, d_J), the distances along both paths in metres. The conflict boxes of the pair
(DESIGN §5, from `build_conflict_model`) are rectangles; boxes that contain a robot's start or goal
are hatched. The schedule is the curve (d_I(t), d_J(t)), coloured by time: it runs from (0, 0) to
(D_I, D_J), monotone in both coordinates, and a valid plan passes around every box, never
through one (one robot leaves its side of the box before the other enters).

A pair without any box is drawn anyway, with a note: the diagram is still a true picture (both
robots are free everywhere), and a user scanning pairs learns more from it than from an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...planners.base import Solution
from ...planners.conflicts import DEFAULT_SLICE_FACTOR, ConflictModel, build_conflict_model
from ...planners.instance import InputError, Instance, Robot
from ...planners.trajectory import Trajectory
from ...planners.verify import followed_instance
from .animate import (
    draw_obstacles,
    load_plan,
    set_workspace_view,
    y_axis_down,
)

if TYPE_CHECKING:  # matplotlib loads only when drawing, not whenever the CLI parser is built
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

BOX_STYLE = {"facecolor": "#f2b8b5", "edgecolor": "#b03a2e", "linewidth": 0.6}
START_STYLE = {"facecolor": "#cfe8cf", "edgecolor": "#1e7b1e", "hatch": "////", "linewidth": 1.0}
GOAL_STYLE = {"facecolor": "#e0d0ee", "edgecolor": "#6c3483", "hatch": "\\\\\\\\", "linewidth": 1.0}


class RobotError(InputError):
    """A robot given on the command line is not in the instance."""


def resolve_robot(instance: Instance, key: str | int) -> int:
    """Index of a robot given by id, or else by index (ids win when they look like numbers)."""
    text = str(key)
    try:
        return instance.index_of(text)
    except KeyError:
        pass
    try:
        index = int(text)
    except ValueError:
        index = None
    if index is not None and 0 <= index < instance.n:
        return index
    ids = [r.id for r in instance.robots]
    sample = ", ".join(ids[:3]) + (", ..." if len(ids) > 3 else "")
    raise RobotError(
        f"unknown robot {text!r}: not an id of instance {instance.name!r} ({sample}) "
        f"nor an index 0..{instance.n - 1}"
    )


@dataclass
class PairBoxes:
    """The boxes of one robot pair with robot I's side in column 0."""

    lo: np.ndarray  # (B, 2) [d_I, d_J]
    hi: np.ndarray
    start: np.ndarray  # (B, 2) bool: the side contains that robot's start
    goal: np.ndarray

    def __len__(self) -> int:
        return len(self.lo)


def pair_boxes(model: ConflictModel, i: int, j: int) -> PairBoxes:
    """Boxes between robots i and j, oriented so that column 0 is robot i."""
    a, b = min(i, j), max(i, j)
    mask = (model.robot[:, 0] == a) & (model.robot[:, 1] == b)
    cols = [0, 1] if i < j else [1, 0]
    return PairBoxes(
        lo=model.lo[mask][:, cols],
        hi=model.hi[mask][:, cols],
        start=model.start[mask][:, cols],
        goal=model.goal[mask][:, cols],
    )


def busiest_pair(model: ConflictModel) -> tuple[int, int] | None:
    """The robot pair with the most boxes (None without any box): the default --pair."""
    if model.n_boxes == 0:
        return None
    pairs, counts = np.unique(model.robot, axis=0, return_counts=True)
    i, j = pairs[int(np.argmax(counts))]
    return int(i), int(j)


def schedule_curve(
    trajectories: list[Trajectory], i: int, j: int, samples: int = 2000
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, d_i(t), d_j(t)) from t = 0 until both have arrived, knot times included exactly."""
    ti, tj = trajectories[i], trajectories[j]
    end = max(ti.arrival, tj.arrival)
    t = np.unique(np.concatenate([np.linspace(0.0, end, samples), ti.knots[:, 0], tj.knots[:, 0]]))
    t = t[(t >= 0.0) & (t <= end)]
    return t, ti.distance(t), tj.distance(t)


def coordination_diagram(
    instance: Instance,
    solution: Solution,
    i: int | str,
    j: int | str,
    ax: Axes | None = None,
    model: ConflictModel | None = None,
    slice_factor: float | None = DEFAULT_SLICE_FACTOR,
    workspace: bool | None = None,
) -> Figure:
    """Draw the coordination diagram of robots i and j (ids or indices); return the figure.

    `model` reuses a conflict model already built for `instance` (else one is built with
    `slice_factor`, which should match the planner's). `workspace` adds a panel with the two
    paths in the plane, over the obstacles and drawn as the map file for map instances (y
    down); default: for instances with obstacles or a y-down map, and only when this function
    makes the figure (not into a given `ax`).
    """
    trajectories = load_plan(instance, solution)
    instance = followed_instance(instance, trajectories)  # re-routed robots on their paths
    i, j = resolve_robot(instance, i), resolve_robot(instance, j)
    if i == j:
        raise RobotError(f"a pair needs two different robots, got {instance.robots[i].id!r} twice")
    if model is None:
        model = build_conflict_model(instance, slice_factor=slice_factor)
    boxes = pair_boxes(model, i, j)
    ri, rj = instance.robots[i], instance.robots[j]
    ratio = max(ri.length, rj.length) / min(ri.length, rj.length)
    equal = ratio < 4.0  # same metres on both axes (a 45° line = equal speeds) unless too skewed
    if workspace is None:
        workspace = ax is None and (bool(instance.obstacles) or y_axis_down(instance))
    fig, ax, space_ax = _diagram_axes(ax, ri, rj, equal, workspace)
    kinds = _draw_boxes(ax, boxes)
    t, di, dj = schedule_curve(trajectories, i, j)
    _draw_schedule(fig, ax, t, di, dj, ri, rj)
    pad_i, pad_j = 0.02 * ri.length, 0.02 * rj.length
    ax.set_xlim(-pad_i, ri.length + pad_i)
    ax.set_ylim(-pad_j, rj.length + pad_j)
    if equal:
        ax.set_aspect("equal")
    ax.set_xlabel(f"d_{ri.id}: distance along the path of {ri.id} [m] (D = {ri.length:.2f} m)")
    ax.set_ylabel(f"d_{rj.id}: distance along the path of {rj.id} [m] (D = {rj.length:.2f} m)")
    ax.set_title(
        f"Coordination diagram of {ri.id} and {rj.id} in {instance.name}\n"
        f"{len(boxes)} conflict boxes; schedule of {solution.planner or 'the solution'}",
        fontsize=10,
    )
    ax.grid(alpha=0.25)
    if len(boxes) == 0:
        ax.text(
            0.5,
            0.5,
            "no conflict boxes: these paths never come\n"
            f"within r_i + r_j = {ri.radius + rj.radius:.2f} m of each other",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=10,
            bbox={"facecolor": "white", "edgecolor": "#999999"},
        )
    handles = _diagram_legend(kinds, ri.id, rj.id)
    ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.9)
    if space_ax is not None:
        draw_pair_workspace(space_ax, instance, i, j)
    return fig


def _diagram_axes(ax: Axes | None, ri: Robot, rj: Robot, equal: bool, workspace: bool):
    """(figure, diagram axes, workspace axes or None): a figure sized to the plot's aspect (so
    an equal-aspect plot does not float in white) unless `ax` is given."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if ax is not None:
        if workspace:
            raise ValueError("workspace=True needs a figure of its own (ax=None)")
        return ax.figure, ax, None
    wi, wj = (ri.length, rj.length) if equal else (1.0, 1.0)
    scale = 6.0 / max(wi, wj)
    width, height = wi * scale + 3.2, wj * scale + 1.6
    space_ax = None
    if workspace:
        fig = Figure(figsize=(width + max(5.0, height), height), layout="constrained")
        ax, space_ax = fig.subplots(1, 2, width_ratios=[width, max(5.0, height)])
    else:
        fig = Figure(figsize=(width, height), layout="constrained")
        ax = fig.subplots()
    FigureCanvasAgg(fig)
    return fig, ax, space_ax


def _draw_boxes(ax: Axes, boxes) -> set[str]:
    """The pair's conflict boxes, those holding a start or a goal apart; the kinds drawn."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Rectangle

    rects: dict[str, list] = {"box": [], "start": [], "goal": []}
    for k in range(len(boxes)):
        rect = Rectangle(tuple(boxes.lo[k]), *(boxes.hi[k] - boxes.lo[k]))
        kind = "start" if boxes.start[k].any() else "goal" if boxes.goal[k].any() else "box"
        rects[kind].append(rect)
    styles = {"box": BOX_STYLE, "start": START_STYLE, "goal": GOAL_STYLE}
    for kind, shapes in rects.items():
        if shapes:
            collection = PatchCollection(shapes, match_original=False, zorder=2, **styles[kind])
            ax.add_collection(collection)
    return {kind for kind, shapes in rects.items() if shapes}


def _draw_schedule(fig, ax: Axes, t, di, dj, ri: Robot, rj: Robot) -> None:
    """The schedule's curve (d_i, d_j) coloured by time, from both starts to both goals."""
    from matplotlib.collections import LineCollection

    points = np.column_stack([di, dj])
    curve = LineCollection(
        np.stack([points[:-1], points[1:]], axis=1), cmap="viridis", linewidths=2.2, zorder=3
    )
    curve.set_array(0.5 * (t[:-1] + t[1:]))
    ax.add_collection(curve)
    fig.colorbar(curve, ax=ax, label="time t [s]", shrink=0.85)
    ax.plot([0.0], [0.0], "o", color="black", zorder=4)
    ax.plot([ri.length], [rj.length], "s", color="black", zorder=4)


def _diagram_legend(kinds: set[str], id_i: str, id_j: str) -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(label="conflict box", **BOX_STYLE)]
    if "start" in kinds:
        handles.append(Patch(label="box holding a start", **START_STYLE))
    if "goal" in kinds:
        handles.append(Patch(label="box holding a goal", **GOAL_STYLE))
    return handles + [
        Line2D([], [], color="#3b528b", linewidth=2.2, label=f"schedule (d_{id_i}, d_{id_j})"),
        Line2D([], [], marker="o", linestyle="", color="black", label="both at their starts"),
        Line2D([], [], marker="s", linestyle="", color="black", label="both parked"),
    ]


PAIR_COLORS = ("#1f77b4", "#d62728")


def draw_pair_workspace(ax: Axes, instance: Instance, i: int, j: int) -> None:
    """The plane: obstacles, every path faintly, the paths of robots i and j in colour with
    their starts (circles) and goals (squares); y down for map instances."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .animate import OBSTACLE_STYLE

    obstacles = draw_obstacles(ax, instance)
    ax.add_collection(
        LineCollection([r.path for r in instance.robots], colors="#cccccc", linewidths=0.5)
    )
    handles = []
    for k, colour in zip((i, j), PAIR_COLORS, strict=True):
        robot = instance.robots[k]
        ax.plot(*robot.path.T, color=colour, linewidth=2.0, zorder=3)
        ax.plot(*robot.start, "o", color=colour, markersize=6, zorder=4)
        ax.plot(*robot.goal, "s", color=colour, markersize=6, zorder=4)
        handles.append(Line2D([], [], color=colour, linewidth=2.0, label=f"path of {robot.id}"))
    handles += [
        Line2D([], [], marker="o", linestyle="", color="#444444", label="start"),
        Line2D([], [], marker="s", linestyle="", color="#444444", label="goal"),
    ]
    if obstacles is not None:
        handles.append(Patch(label="obstacle", **OBSTACLE_STYLE))
    points = np.concatenate([r.path for r in instance.robots])
    pad = 0.02 * float(np.ptp(points, axis=0).max()) + max(r.radius for r in instance.robots)
    set_workspace_view(ax, instance, points, pad)
    down = y_axis_down(instance)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]" + (" (down, as the map file)" if down else ""))
    ax.set_title(f"Paths of {instance.robots[i].id} and {instance.robots[j].id}", fontsize=10)
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)
