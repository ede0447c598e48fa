"""`stsf animate` and `stsf diagram`: GIF frames, the coordination diagram, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.generate import generate
from stsf.benchmarks.plots import animate, diagram
from stsf.planners.base import PlanResult, Solution, Status, Termination
from stsf.planners.conflicts import build_conflict_model
from stsf.planners.registry import get_spec, make_planner

from .helpers import instance as make_instance
from .helpers import robot


def _planner() -> str:
    """A planner whose robots move concurrently when installed, else the sequential baseline."""
    return "stsf-n" if get_spec("stsf-n").is_installed() else "sequential"


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """A small paper instance, its plan and both as files."""
    folder = tmp_path_factory.mktemp("solved")
    inst = generate("paper", 12, 2)
    name = _planner()
    solution = make_planner(name).plan(inst).to_solution(inst, name)
    inst_file, sol_file = folder / "inst.json", folder / "sol.json"
    inst.save(inst_file)
    solution.save(sol_file)
    return inst, solution, str(inst_file), str(sol_file)


def test_gif_has_one_frame_per_fps_times_duration(solved, tmp_path, capsys):
    _, _, inst_file, sol_file = solved
    gif = tmp_path / "plan.gif"
    code = main(["animate", inst_file, sol_file, "-o", str(gif), "--fps", "6", "--duration", "2.5"])
    assert code == 0
    assert "15 frames" in capsys.readouterr().err
    with Image.open(gif) as image:
        assert image.format == "GIF" and image.n_frames == 15
        assert image.size == (560, 560)
        image.seek(0)
        first = np.asarray(image.convert("RGB"))
        image.seek(14)
        last = np.asarray(image.convert("RGB"))
    assert (first != last).any()  # robots moved (and the clock advanced)


def test_gif_with_trail(solved, tmp_path):
    inst, solution, _, _ = solved
    gif = tmp_path / "trail.gif"
    assert animate.animate(inst, solution, gif, fps=4, duration=2, trail=True, dpi=50) == 8
    with Image.open(gif) as image:
        assert image.n_frames == 8 and image.size == (350, 350)


def test_motion_starts_at_starts_and_ends_parked_at_goals(solved):
    inst, solution, _, _ = solved
    trajectories = animate.load_plan(inst, solution)
    r_a = max(t.arrival for t in trajectories)
    motion = animate.sample_motion(inst, trajectories, np.array([0.0, r_a]))
    starts = np.array([r.start for r in inst.robots])
    goals = np.array([r.goal for r in inst.robots])
    assert np.allclose(motion.positions[0], starts) and np.allclose(motion.positions[1], goals)
    assert (motion.states[1] == animate.PARKED).all()
    assert (motion.states[0] != animate.PARKED).all()


def test_snapshot_is_a_still_frame(solved):
    inst, solution, _, _ = solved
    fig = animate.snapshot(inst, solution, t=50.0)
    assert fig.axes[0].get_xlabel() == "x [m]"
    assert fig.axes[0].texts[0].get_text().startswith("t = 50.0 s")


# ----------------------------------------------------------------------------- diagram


def test_diagram_png_and_monotone_curve_outside_the_boxes(solved, tmp_path, capsys):
    inst, solution, inst_file, sol_file = solved
    model = build_conflict_model(inst)
    i, j = diagram.busiest_pair(model)
    out = tmp_path / "pair.png"
    ids = [inst.robots[i].id, inst.robots[j].id]
    assert main(["diagram", inst_file, sol_file, "--pair", *ids, "-o", str(out)]) == 0
    assert f"{ids[0]} vs {ids[1]}" in capsys.readouterr().err
    with Image.open(out) as image:
        assert image.width > 500 and image.height > 500

    trajectories = animate.load_plan(inst, solution)
    t, di, dj = diagram.schedule_curve(trajectories, i, j)
    assert (np.diff(t) > 0).all()
    assert (np.diff(di) >= -1e-12).all() and (np.diff(dj) >= -1e-12).all()
    assert (di[0], dj[0]) == (0.0, 0.0)
    assert di[-1] == pytest.approx(inst.robots[i].length)
    assert dj[-1] == pytest.approx(inst.robots[j].length)
    # A valid plan never has both robots inside one box: the curve misses every box interior.
    boxes = diagram.pair_boxes(model, i, j)
    assert len(boxes) > 0
    pts = np.column_stack([di, dj])
    inside = (pts[:, None, :] > boxes.lo[None] + 1e-6) & (pts[:, None, :] < boxes.hi[None] - 1e-6)
    assert not inside.all(axis=2).any()


def test_diagram_by_index_orients_the_axes(solved):
    inst, solution, _, _ = solved
    model = build_conflict_model(inst)
    i, j = diagram.busiest_pair(model)
    fig = diagram.coordination_diagram(inst, solution, str(j), str(i), model=model)
    ax = fig.axes[0]
    assert inst.robots[j].id in ax.get_xlabel() and inst.robots[i].id in ax.get_ylabel()
    forward, backward = diagram.pair_boxes(model, i, j), diagram.pair_boxes(model, j, i)
    assert np.array_equal(forward.lo, backward.lo[:, ::-1])
    assert np.array_equal(forward.start, backward.start[:, ::-1])


def test_default_pair_is_the_busiest(solved, tmp_path, capsys):
    inst, _, inst_file, sol_file = solved
    i, j = diagram.busiest_pair(build_conflict_model(inst))
    assert main(["diagram", inst_file, sol_file, "-o", str(tmp_path / "d.png")]) == 0
    assert f"{inst.robots[i].id} vs {inst.robots[j].id}" in capsys.readouterr().err


@pytest.fixture
def far_apart(tmp_path):
    """Two robots on parallel lanes 10 m apart: no conflict box at all."""
    inst = make_instance(robot("a", [[0, 0], [5, 0]]), robot("b", [[0, 10], [5, 10]]), name="far")
    solution = make_planner("sequential").plan(inst).to_solution(inst, "sequential")
    inst_file, sol_file = tmp_path / "far.json", tmp_path / "far-sol.json"
    inst.save(inst_file)
    solution.save(sol_file)
    return str(inst_file), str(sol_file)


def test_pair_without_conflicts_is_drawn_with_a_note(far_apart, tmp_path, capsys):
    inst_file, sol_file = far_apart
    out = tmp_path / "far.png"
    assert main(["diagram", inst_file, sol_file, "--pair", "a", "b", "-o", str(out)]) == 0
    assert out.exists() and "share no conflict box" in capsys.readouterr().err
    # Without --pair there is no pair worth a default.
    assert main(["diagram", inst_file, sol_file, "-o", str(tmp_path / "x.png")]) == 2
    assert "give --pair" in capsys.readouterr().err


# ----------------------------------------------------------------------------- errors


def _no_plan(tmp_path, inst_name: str) -> str:
    path = tmp_path / "none.json"
    empty = PlanResult(Status.INFEASIBLE, Termination.PROVEN)
    Solution(inst_name, "milp", empty.status, 1.0, None, None, []).save(path)
    return str(path)


def _other_instance_solution(tmp_path) -> str:
    other = generate("paper", 5, 9)
    path = tmp_path / "other.json"
    make_planner("sequential").plan(other).to_solution(other, "sequential").save(path)
    return str(path)


@pytest.mark.parametrize(
    "command, case, fragment",
    [
        ("diagram", "unknown id", "unknown robot 'zz'"),
        ("diagram", "index out of range", "unknown robot '12'"),
        ("diagram", "same robot twice", "two different robots"),
        ("diagram", "no plan", "holds no plan (status infeasible)"),
        ("diagram", "other instance", "does not match instance"),
        ("diagram", "bad suffix", "use a .png"),
        ("animate", "no plan", "holds no plan"),
        ("animate", "other instance", "does not match instance"),
        ("animate", "not a gif", "only GIF output"),
        ("animate", "zero fps", "--fps must be > 0"),
    ],
)
def test_picture_errors_are_one_line_exit_2(solved, tmp_path, capsys, command, case, fragment):
    inst, _, inst_file, sol_file = solved
    out = str(tmp_path / ("d.png" if command == "diagram" else "a.gif"))
    pair = ["--pair", inst.robots[0].id, inst.robots[1].id] if command == "diagram" else []
    cases = {
        "unknown id": lambda: [sol_file, "--pair", inst.robots[0].id, "zz", "-o", out],
        "index out of range": lambda: [sol_file, "--pair", "0", "12", "-o", out],
        "same robot twice": lambda: [sol_file, "--pair", "0", inst.robots[0].id, "-o", out],
        "no plan": lambda: [_no_plan(tmp_path, inst.name), *pair, "-o", out],
        "other instance": lambda: [_other_instance_solution(tmp_path), *pair, "-o", out],
        "bad suffix": lambda: [sol_file, *pair, "-o", str(tmp_path / "d.gif")],
        "not a gif": lambda: [sol_file, "-o", str(tmp_path / "a.mp4")],
        "zero fps": lambda: [sol_file, "-o", out, "--fps", "0"],
    }
    assert main([command, inst_file, *cases[case]()]) == 2
    err = capsys.readouterr().err
    assert fragment in err and len(err.strip().splitlines()) == 1
    assert not Path(out).exists()


def test_same_ids_but_other_paths_is_a_mismatch(solved, tmp_path, capsys):
    inst, solution, _, sol_file = solved
    data = inst.to_dict()
    data["robots"][0]["path"][-1] = [x + 1.0 for x in data["robots"][0]["path"][-1]]
    moved = tmp_path / "moved.json"
    moved.write_text(json.dumps(data))
    assert main(["animate", str(moved), sol_file, "-o", str(tmp_path / "a.gif")]) == 2
    assert "path is" in capsys.readouterr().err


@pytest.mark.slow
def test_a_thousand_robots_animate(tmp_path):
    inst = generate("paper", 1000, 1)
    solution = make_planner("sequential").plan(inst).to_solution(inst, "sequential")
    assert animate.animate(inst, solution, tmp_path / "big.gif", fps=10, duration=4) == 40
    assert (tmp_path / "big.gif").read_bytes()[:6] in (b"GIF87a", b"GIF89a")


# ----------------------------------------------------------------------------- map instances


@pytest.fixture(scope="module")
def solved_map(tmp_path_factory):
    """A small vendored map instance (obstacles with holes, y axis down), solved, as files."""
    from stsf.benchmarks.instances.mapimport import import_movingai
    from stsf.benchmarks.instances.movingai import vendored_map

    folder = tmp_path_factory.mktemp("map")
    inst = import_movingai(
        vendored_map("room-32-32-4"), vendored_map("room-32-32-4-random-1.scen"), agents=12
    ).instance
    assert inst.obstacles and inst.meta["y_axis"] == "down"
    solution = make_planner("stsf-1").plan(inst).to_solution(inst, "stsf-1")
    inst_file, sol_file = folder / "map.json", folder / "map-sol.json"
    inst.save(inst_file)
    solution.save(sol_file)
    return inst, solution, str(inst_file), str(sol_file)


def test_obstacle_path_keeps_holes():
    import shapely
    from matplotlib.path import Path as MplPath

    ring = shapely.Polygon([(0, 0), (4, 0), (4, 4), (0, 4)], [[(1, 1), (1, 3), (3, 3), (3, 1)]])
    other = shapely.box(6, 0, 7, 1)
    inst = generate("paper", 2, 1)
    from dataclasses import replace

    with_holes = replace(inst, obstacles=(ring, other))
    path = animate.obstacle_path(with_holes)
    assert (path.codes == MplPath.MOVETO).sum() == 3  # two exteriors and one hole
    assert (path.codes == MplPath.CLOSEPOLY).sum() == 3
    assert animate.obstacle_path(inst) is None
    # Rendered: the ring is filled, its hole and the outside are not.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    animate.draw_obstacles(ax, with_holes, facecolor="black")
    ax.set_xlim(0, 8)
    ax.set_ylim(0, 4)
    ax.set_axis_off()
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba())[:, :, :3]

    def colour(x: float, y: float) -> int:  # data -> pixel (row 0 at the top)
        return int(pixels[int((1 - y / 4) * 99), int(x / 8 * 199)].mean())

    assert colour(0.5, 0.5) < 50 and colour(6.5, 0.5) < 50  # filled
    assert colour(2.0, 2.0) > 200 and colour(5.0, 3.0) > 200  # the hole, the outside


def test_animate_and_snapshot_draw_a_map_with_row_0_at_the_top(solved_map, tmp_path, capsys):
    from matplotlib.patches import PathPatch

    inst, solution, inst_file, sol_file = solved_map
    gif = tmp_path / "map.gif"
    assert (
        main(["animate", inst_file, sol_file, "-o", str(gif), "--fps", "4", "--duration", "1"]) == 0
    )
    assert "4 frames" in capsys.readouterr().err
    with Image.open(gif) as image:
        assert image.n_frames == 4
        frame = np.asarray(image.convert("RGB"))
    grey = np.abs(frame.astype(int) - [0x4D, 0x4D, 0x4D]).max(axis=2) <= 8
    assert grey.sum() > 2000  # the obstacles are drawn (filled, in every frame)
    fig = animate.snapshot(inst, solution, t=5.0)
    ax = fig.axes[0]
    patches = [p for p in ax.patches if isinstance(p, PathPatch)]
    assert len(patches) == 1  # every obstacle in one static path
    assert ax.yaxis_inverted() and not ax.xaxis_inverted()
    y0, y1 = sorted(ax.get_ylim())
    assert y0 <= 0.0 and y1 >= 32.0  # the whole map is in view
    # Generated instances keep y up and no obstacle patch.
    plain = generate("paper", 3, 1)
    sol = make_planner("sequential").plan(plain).to_solution(plain, "sequential")
    ax = animate.snapshot(plain, sol, t=1.0).axes[0]
    assert not ax.yaxis_inverted() and not ax.patches


def test_diagram_of_a_map_adds_the_workspace_panel(solved_map, tmp_path, capsys):
    from matplotlib.patches import PathPatch

    inst, solution, inst_file, sol_file = solved_map
    out = tmp_path / "map-pair.png"
    assert main(["diagram", inst_file, sol_file, "-o", str(out)]) == 0
    assert " boxes" in capsys.readouterr().err and out.stat().st_size > 0
    i, j = diagram.busiest_pair(build_conflict_model(inst))
    fig = diagram.coordination_diagram(inst, solution, i, j)
    main_ax = fig.axes[0]
    space = next(ax for ax in fig.axes if ax.get_title().startswith("Paths of"))
    assert not main_ax.yaxis_inverted()  # the (d_I, d_J) plane is not a map
    assert space.yaxis_inverted() and any(isinstance(p, PathPatch) for p in space.patches)
    # Paper instances keep the single panel unless asked.
    assert all(not ax.get_title().startswith("Paths of") for ax in fig.axes[:1])


def test_obstacles_are_static_background(solved_map):
    """Obstacles are drawn once with the background; frames redraw only the moving artists."""
    inst, solution, _, _ = solved_map
    trajectories = animate.load_plan(inst, solution)
    motion = animate.sample_motion(inst, trajectories, np.array([0.0, 1.0]))
    fig = animate._figure(4.0)
    scene = animate.Scene(fig.subplots(), inst, motion, "t")
    assert scene.obstacles is not None and scene.obstacles not in scene.dynamic()
    assert scene.obstacles not in scene.show(1)
