"""`stsf animate` and `stsf report` on 3-D instances (drone shows): views, colours, positions."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from stsf.benchmarks.cli import main
from stsf.benchmarks.errors import ParameterError
from stsf.benchmarks.plots import animate
from stsf.planners.instance import Instance, Robot
from stsf.planners.registry import build_planner

# Twelve saturated colours, far apart, so that a pixel names its drone.
COLOURS = [
    [230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200],
    [245, 130, 48], [145, 30, 180], [70, 240, 240], [240, 50, 230],
    [210, 245, 60], [250, 190, 212], [0, 128, 128], [170, 110, 40],
]  # fmt: skip


def wall_show(colours: bool = True) -> Instance:
    """Twelve drones from a ground grid (z = 0) to a vertical wall (a 4 x 3 word-like plane at
    y = 15), straight lines, the show limits (radius 1.5, vmax 2, amax 4)."""
    robots, colors = [], {}
    for k in range(12):
        start = [5.0 * (k % 4), 5.0 * (k // 4), 0.0]
        goal = [5.0 * (k % 4), 15.0, 10.0 + 5.0 * (k // 4)]
        rid = f"d{k:02d}"
        robots.append(Robot(rid, 1.5, 2.0, 4.0, np.array([start, goal])))
        colors[rid] = COLOURS[k]
    meta = {"family": "show-test", "colors": colors} if colours else {"family": "show-test"}
    return Instance("wall-n12", tuple(robots), meta)


@pytest.fixture(scope="module")
def show(tmp_path_factory):
    folder = tmp_path_factory.mktemp("show")
    inst = wall_show()
    assert inst.dim == 3
    solution = build_planner("stsf-1").plan(inst).to_solution(inst, "stsf-1")
    inst_file, sol_file = folder / "wall.json", folder / "wall-sol.json"
    inst.save(inst_file)
    solution.save(sol_file)
    return inst, solution, str(inst_file), str(sol_file)


def position(robot: Robot, knots: np.ndarray, t: float) -> np.ndarray:
    """Where a drone on a one-segment path is at time t, from the knots (constant acceleration
    between knots, parked after the last): an independent reading of DESIGN §4."""
    d = float(knots[-1, 1])
    for (t0, d0, v0), (t1, _, v1) in zip(knots[:-1], knots[1:], strict=True):
        if t0 <= t < t1:
            a = (v1 - v0) / (t1 - t0)
            d = d0 + v0 * (t - t0) + 0.5 * a * (t - t0) ** 2
            break
    start, goal = robot.path[0], robot.path[-1]
    return start + (goal - start) * d / np.linalg.norm(goal - start)


def pixel(fig, ax, xy) -> np.ndarray:
    """RGB of the rendered figure at data point `xy` of a 2-D axes."""
    buffer = np.asarray(fig.canvas.buffer_rgba())
    x, y = ax.transData.transform(xy)
    return buffer[int(round(buffer.shape[0] - y)), int(round(x)), :3].astype(int)


# ----------------------------------------------------------------------------- the GIF


@pytest.mark.parametrize("view", ["projections", "perspective"])
def test_gif_frames_size_and_formation_colours(show, tmp_path, capsys, view):
    inst, _, inst_file, sol_file = show
    gif = tmp_path / f"{view}.gif"
    args = ["animate", inst_file, sol_file, "-o", str(gif), "--fps", "4", "--duration", "2"]
    assert main([*args, "--view", view]) == 0
    assert "8 frames" in capsys.readouterr().err
    width, height = animate.drone_figure_size(inst, view, 7.0)
    with Image.open(gif) as image:
        assert image.format == "GIF" and image.n_frames == 8
        assert image.size == (round(80 * width), round(80 * height))
        image.seek(7)
        last = np.asarray(image.convert("RGB")).astype(int)
    # Every drone's formation colour survives the GIF palette (all are in view at the wall).
    for colour in COLOURS:
        assert (np.abs(last - colour).max(axis=2) <= 8).sum() >= 4, colour


def test_projections_are_the_default_view_of_3d(show, tmp_path):
    inst, solution, _, _ = show
    out = tmp_path / "default.gif"
    assert animate.animate(inst, solution, out, fps=2, duration=1, dpi=40) == 2
    width, height = animate.projections_size(inst, 7.0)
    with Image.open(out) as image:
        assert image.size == (round(40 * width), round(40 * height))


# ----------------------------------------------------------------------------- the views


@pytest.fixture(scope="module")
def projection_scene(show):
    """A projection scene over 41 frames of the plan, built once."""
    inst, solution, _, _ = show
    trajectories = animate.load_plan(inst, solution)
    r_a = max(t.arrival for t in trajectories)
    motion = animate.sample_motion(inst, trajectories, np.linspace(0.0, r_a, 41))
    fig = animate._figure(*animate.projections_size(inst, 7.0))
    return animate.ProjectionScene(fig, inst, motion, "wall"), trajectories


@settings(max_examples=25, deadline=None)
@given(k=st.integers(0, 40))
def test_drawn_positions_are_the_3d_positions_at_the_frame_time(show, projection_scene, k):
    inst, _, _, _ = show
    scene, trajectories = projection_scene
    scene.show(k)
    t = scene.motion.times[k]
    expected = np.array(
        [position(r, tr.knots, t) for r, tr in zip(inst.robots, trajectories, strict=True)]
    )
    front = scene.discs["front"].get_offsets()
    top = scene.discs["top"].get_offsets()
    # Offset m of a view is robot order[view][m] (drawn far to near).
    assert np.allclose(front, expected[scene.order["front"]][:, [0, 2]], atol=1e-6)
    assert np.allclose(top, expected[scene.order["top"]][:, [0, 1]], atol=1e-6)
    # Depth order: the front view draws larger y first, the top view lower z first.
    assert np.all(np.diff(expected[scene.order["front"], 1]) <= 1e-12)
    assert np.all(np.diff(expected[scene.order["top"], 2]) >= -1e-12)


def test_face_colours_are_the_meta_colours(projection_scene):
    scene, _ = projection_scene
    scene.show(20)
    meta = np.array(COLOURS) / 255.0
    for view in ("front", "top"):
        faces = scene.discs[view].get_facecolor()
        assert np.allclose(faces[:, :3], meta[scene.order[view]])


def test_rendered_pixels_are_the_drones_colours(show):
    """At the end every drone is on the wall: in the front view each one's centre pixel is its
    colour; in the top view the highest drone of each column is drawn on top."""
    inst, solution, _, _ = show
    r_a = solution.actuation_time
    fig = animate.snapshot(inst, solution, t=r_a)
    fig.canvas.draw()
    front, top = fig.axes[0], fig.axes[1]
    assert (front.get_ylabel(), top.get_ylabel()) == ("z [m]", "y [m]")
    for k, robot in enumerate(inst.robots):
        x, y, z = robot.goal
        assert np.abs(pixel(fig, front, (x, z)) - COLOURS[k]).max() <= 3, robot.id
        if k >= 8:  # the top row of the wall
            assert np.abs(pixel(fig, top, (x, y)) - COLOURS[k]).max() <= 3, robot.id


def test_perspective_draws_the_nearest_drone_in_its_colour(show):
    from mpl_toolkits.mplot3d import proj3d
    from mpl_toolkits.mplot3d.art3d import Path3DCollection

    inst, solution, _, _ = show
    fig = animate.snapshot(inst, solution, t=solution.actuation_time, view="perspective")
    fig.canvas.draw()
    ax = fig.axes[0]
    assert ax.name == "3d" and (ax.elev, ax.azim) == (
        animate.CAMERA["elev"],
        animate.CAMERA["azim"],
    )
    drones = [c for c in ax.collections if isinstance(c, Path3DCollection)][-1]  # goals first
    assert np.allclose(np.column_stack(drones._offsets3d), [r.goal for r in inst.robots])
    nearest = int(np.asarray(drones._z_markers_idx)[-1])  # drawn last
    x, y, z = inst.robots[nearest].goal
    px, py, _ = proj3d.proj_transform(x, y, z, ax.get_proj())
    assert np.abs(pixel(fig, ax, (px, py)) - COLOURS[nearest]).max() <= 3


def test_without_meta_colours_drones_take_the_state_colours(show):
    _, solution, _, _ = show
    inst = wall_show(colours=False)
    trajectories = animate.load_plan(inst, solution)
    motion = animate.sample_motion(inst, trajectories, np.array([0.0, 5.0]))
    scene = animate.ProjectionScene(animate._figure(10, 6), inst, motion, "wall")
    scene.show(1)
    for view in ("front", "top"):
        faces = scene.discs[view].get_facecolor()
        assert np.allclose(faces, animate.STATE_COLORS[motion.states[1][scene.order[view]]])
    assert (motion.states[1] == animate.MOVING).any()


def test_snapshot_in_3d_has_the_clock_and_both_views(show):
    inst, solution, _, _ = show
    fig = animate.snapshot(inst, solution, t=3.0)
    front, top = fig.axes[:2]
    assert front.get_xlabel() == "x [m]" and top.get_xlabel() == "x [m]"
    assert front.texts[0].get_text().startswith("t = 3.0")
    # The ground z = 0 is in view of the front projection, below every start.
    assert front.get_ylim()[0] < 0.0
    with pytest.raises(ParameterError, match="figure of its own"):
        animate.snapshot(inst, solution, t=1.0, ax=front)
    with pytest.raises(ParameterError, match="unknown view"):
        animate.snapshot(inst, solution, t=1.0, view="side")


# ----------------------------------------------------------------------------- errors


def test_view_of_a_2d_instance_is_a_one_line_error(tmp_path, capsys):
    from stsf.benchmarks.instances.generate import generate

    inst = generate("paper", 3, 1)
    solution = build_planner("sequential").plan(inst).to_solution(inst, "sequential")
    inst.save(tmp_path / "i.json")
    solution.save(tmp_path / "s.json")
    gif = tmp_path / "a.gif"
    args = ["animate", str(tmp_path / "i.json"), str(tmp_path / "s.json"), "-o", str(gif)]
    assert main([*args, "--view", "perspective"]) == 2
    err = capsys.readouterr().err
    assert "--view" in err and "3-D" in err and len(err.strip().splitlines()) == 1
    assert not gif.exists()


@pytest.mark.parametrize(
    "colors, fragment",
    [({"d00": [300, 0, 0]}, "robot 'd00'"), ({"d03": "red"}, "robot 'd03'"), ([1, 2], "must map")],
)
def test_malformed_meta_colours_are_a_one_line_error(show, tmp_path, capsys, colors, fragment):
    inst, _, _, sol_file = show
    data = json.loads(json.dumps(inst.to_dict()))  # a copy: to_dict shares the meta dict
    data["meta"]["colors"] = colors
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    gif = tmp_path / "a.gif"
    assert main(["animate", str(bad), sol_file, "-o", str(gif)]) == 2
    err = capsys.readouterr().err
    assert "meta.colors" in err and fragment in err and len(err.strip().splitlines()) == 1
    assert not gif.exists()


# ----------------------------------------------------------------------------- the report


def wall_part(n: int, name: str, family: str = "show-test") -> Instance:
    """The first n drones of the wall show under another name."""
    return Instance(name, wall_show().robots[:n], {"family": family, "seed": 1})


def in_process_rows(instances: list[Instance], planners: list[str]) -> list[dict]:
    """Result rows as the harness fills them, from runs in this process (fast)."""
    from stsf.benchmarks.result_rows import fill_from_record, new_row, utc_now
    from stsf.planners.run import run_and_verify

    rows = []
    for inst in instances:
        for name in planners:
            identity = {
                "instance": inst.name,
                "family": inst.meta["family"],
                "n_robots": inst.n,
                "seed": inst.meta.get("seed"),
                "planner": name,
                "static_bound": inst.static_bound(),
                "time_limit": 20.0,
                "threads": 1,
            }
            row = new_row(identity, utc_now())
            fill_from_record(row, run_and_verify(build_planner(name), inst))
            rows.append(row)
    return rows


def test_report_figures_of_3d_rows_per_show_transition(tmp_path):
    """Fig. 5 over N on 3-D rows; a show sweep's transitions are panels of their own (the
    family column says only `show`), named by the instance name without size and seed."""
    from stsf.benchmarks.plots.report import fig5, group_rows, write_report

    instances = [
        wall_part(4, "show-grid-wall-n4-s1", "show"),
        wall_part(8, "show-grid-wall-n8-s1", "show"),
        wall_part(6, "show-grid-sphere-n6-s1+from=grid+spacing=5+to=sphere", "show"),
    ]
    rows = in_process_rows(instances, ["stsf-1", "sequential"])
    assert all(r["valid"] for r in rows)
    assert {g.family for g in group_rows(rows)} == {"show-grid-wall", "show-grid-sphere+spacing=5"}
    fig = fig5(rows)
    titles = sorted(ax.get_title() for ax in fig.axes)
    assert titles == ["family: show-grid-sphere+spacing=5", "family: show-grid-wall"]
    wall = next(ax for ax in fig.axes if ax.get_title() == "family: show-grid-wall")
    assert [t.get_text() for t in wall.get_xticklabels()] == ["4", "8"]
    written = {p.name for p in write_report(rows, tmp_path / "report", formats=("png",))}
    assert {"fig5-response-time.png", "profile-response-time.png", "summary.md"} <= written
    # Other families keep one cell per size, whatever their instance names.
    paper = [dict(r, family="paper") for r in rows]
    assert {g.family for g in group_rows(paper)} == {"paper"}


@pytest.mark.slow
def test_report_on_a_tiny_3d_sweep(tmp_path):
    from stsf.benchmarks.harness.sweep import SweepSpec, run_sweep
    from stsf.benchmarks.plots.report import fig5, write_report

    folder = tmp_path / "instances"
    folder.mkdir()
    for n in (4, 8):
        wall_part(n, f"wall-n{n}-s1").save(folder / f"wall-n{n}.json")
    spec = SweepSpec(planners=["stsf-1"], instances=folder, time_limit=20)
    rows = run_sweep(spec, tmp_path / "results.csv", workers=1, progress=False)
    assert [r["n_robots"] for r in rows] == [4, 8] and all(r["valid"] for r in rows)
    written = write_report(rows, tmp_path / "report", formats=("png",))
    names = {p.name for p in written}
    assert {"fig5-response-time.png", "summary.md"} <= names
    ax = fig5(rows).axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["4", "8"]
    assert ax.get_title() == "family: show-test"
    heights = sorted(p.get_height() for p in ax.patches)
    assert heights[-1] > 0  # R_A bars drawn


@pytest.mark.parametrize("view", ["projections", "perspective"])
def test_trails_in_3d(show, tmp_path, view):
    inst, solution, _, _ = show
    out = tmp_path / "trail.gif"
    assert animate.animate(inst, solution, out, fps=3, duration=1, trail=True, dpi=40, view=view)
    with Image.open(out) as image:
        assert image.n_frames == 3
