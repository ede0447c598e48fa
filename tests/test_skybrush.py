"""Skybrush Studio files (benchmarks/instances/skybrush.py): static formations in (`stsf import
skybrush`), zipped-CSV shows out (`stsf export skybrush`), checked against the solution."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.skybrush import (
    CSV_HEADER,
    import_skybrush,
    read_show_zip,
    read_static_csv,
    sample_times_ms,
)
from stsf.planners.base import Solution
from stsf.planners.geometry import point_at
from stsf.planners.instance import InputError, Instance
from stsf.planners.trajectory import evaluate_distance


def grid_csv(path: Path, n: int = 16, spacing: float = 4.0, colors: bool = True, header=True):
    cols = int(np.ceil(np.sqrt(n)))
    lines = ["Name,x_m,y_m,z_m,Red,Green,Blue"] if header else []
    for k in range(n):
        row = f"Drone {k + 1},{(k % cols) * spacing},{(k // cols) * spacing},0"
        lines.append(row + (f",{k * 10 % 256},{k * 7 % 256},200" if colors else ""))
    path.write_text("\n".join(lines) + "\n")
    return path


def ring_csv(path: Path, n: int = 16, radius: float = 15.0, names=None, reverse=False):
    order = range(n - 1, -1, -1) if reverse else range(n)
    lines = []
    for k in order:
        a = 2 * np.pi * k / n
        name = names[k] if names else f"Drone {k + 1}"
        lines.append(f"{name},{6 + radius * np.cos(a):.4f},6,{20 + radius * np.sin(a):.4f},9,8,7")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_static_csv_with_and_without_header_and_colours(tmp_path):
    with_all = read_static_csv(grid_csv(tmp_path / "a.csv"))
    assert with_all.names[:2] == ["Drone 1", "Drone 2"] and with_all.points.shape == (16, 3)
    assert with_all.colors is not None and with_all.colors[1].tolist() == [10, 7, 200]
    bare = read_static_csv(grid_csv(tmp_path / "b.csv", colors=False, header=False))
    assert bare.colors is None and bare.names == with_all.names
    mixed = tmp_path / "c.csv"
    mixed.write_text("\ufeffa,0,0,0,1,2,3\n\nb,5,0,0\n")  # a BOM, a blank line, one colour
    got = read_static_csv(mixed)
    assert got.names == ["a", "b"] and got.colors.tolist() == [[1, 2, 3], [255, 255, 255]]


@pytest.mark.parametrize(
    "text, message",
    [
        ("a,0,0,0\na,5,0,0\n", "line 2: drone name 'a' is also on line 1"),
        ("a,0,x,0\n", "line 1: field 'y_m' is not a number"),
        ("a,0,0,nan\n", "line 1: field 'z_m' must be finite"),
        ("a,0,0\n", "line 1: expected Name,x_m,y_m,z_m"),
        ("a,0,0,0,1,2\n", "line 1: a colour needs Red, Green and Blue"),
        ("a,0,0,0,1,2,300\n", "line 1: field 'Blue' must be in 0..255"),
        ("Name,x_m,y_m,z_m\n", "no drones"),
    ],
)
def test_bad_static_csv_names_the_line(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_static_csv(path)


def test_import_checks_count_and_spacing(tmp_path):
    a = grid_csv(tmp_path / "a.csv", n=16)
    few = grid_csv(tmp_path / "few.csv", n=15)
    with pytest.raises(InputError, match=r"16 points, but .*few.csv has only 15 drones"):
        import_skybrush(few, ring_csv(tmp_path / "b.csv", n=16))
    tight = grid_csv(tmp_path / "t.csv", n=16, spacing=2.5)
    with pytest.raises(InputError, match=r"drones 'Drone 1' and 'Drone 2' are 2.5 m apart"):
        import_skybrush(tight, ring_csv(tmp_path / "r.csv"))
    small_ring = ring_csv(tmp_path / "s.csv", radius=5.0)  # points 1.95 m apart
    with pytest.raises(InputError, match=r"s.csv: drones .* are 1.95\d* m apart"):
        import_skybrush(a, small_ring)
    import_skybrush(tight, ring_csv(tmp_path / "r.csv"), radius=1.2)  # fine for 2.4 m


def test_import_keeps_names_colours_and_the_assignment(tmp_path):
    a, b = grid_csv(tmp_path / "a.csv"), ring_csv(tmp_path / "b.csv", reverse=True)
    optimal = import_skybrush(a, b)
    inst = optimal.instance
    assert [r.id for r in inst.robots] == [f"Drone {k + 1}" for k in range(16)]
    assert inst.meta["colors"]["Drone 2"] == [10, 7, 200] and optimal.colors_from == "from"
    assert inst.meta["show"]["assignment"] == "optimal" and inst.dim == 3
    # fixed, same names in both files: each drone to its own name's point, whatever the rows
    by_name = import_skybrush(a, b, assignment="fixed")
    assert by_name.fixed_by == "name"
    ring = read_static_csv(b)
    for r in by_name.instance.robots:
        assert np.allclose(r.goal, ring.points[ring.names.index(r.id)])
    # other names: by row; colours from TO when FROM has none
    other = ring_csv(tmp_path / "o.csv", names=[f"x{k}" for k in range(16)])
    bare = grid_csv(tmp_path / "bare.csv", colors=False)
    by_row = import_skybrush(bare, other, assignment="fixed")
    assert by_row.fixed_by == "row" and by_row.colors_from == "to"
    assert np.allclose(by_row.instance.robots[3].goal, read_static_csv(other).points[3])
    assert by_row.instance.meta["colors"]["Drone 4"] == [9, 8, 7]


def test_import_command_exit_codes(tmp_path, capsys):
    a, b = grid_csv(tmp_path / "a.csv"), ring_csv(tmp_path / "b.csv")
    out = tmp_path / "inst.json"
    args = ["import", "skybrush", str(a), str(b), "--vmax-h", "8", "--vmax-v", "1.5"]
    assert main([*args, "--amax", "3", "-o", str(out)]) == 0
    inst = Instance.load(out)
    assert inst.meta["show"]["limits"] == {"radius": 1.5, "vmax_h": 8.0, "vmax_v": 1.5, "amax": 3.0}
    bad = tmp_path / "bad.json"
    assert main(["import", "skybrush", str(a), str(b), "--radius", "2.5", "-o", str(bad)]) == 2
    assert not bad.exists()
    assert "closer than their safety distance 5 m" in capsys.readouterr().err


@settings(max_examples=50, deadline=None)
@given(st.floats(0.01, 200.0), st.floats(1.0, 1000.0))
def test_sample_times_are_whole_milliseconds_covering_the_plan(duration, fps):
    ms = sample_times_ms(duration, fps)
    assert ms[0] == 0 and np.all(np.diff(ms) > 0) and ms[-1] >= duration * 1000
    assert ms[-2] < duration * 1000 + 1000 / fps
    assert np.all(np.abs(ms[: len(ms) - 1] - np.arange(len(ms) - 1) * 1000 / fps) <= 0.5)


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("show")
    a, b = grid_csv(tmp / "a.csv", n=25), ring_csv(tmp / "b.csv", n=25, radius=18.0)
    inst_file, sol_file = tmp / "inst.json", tmp / "sol.json"
    assert main(["import", "skybrush", str(a), str(b), "-o", str(inst_file)]) == 0
    assert main(["solve", str(inst_file), "-p", "stsf-1", "-o", str(sol_file)]) == 0
    return tmp, Instance.load(inst_file), Solution.load(sol_file), inst_file, sol_file


def test_the_exported_show_is_the_solution(solved):
    tmp, inst, sol, inst_file, sol_file = solved
    out = tmp / "show.zip"
    assert main(["export", "skybrush", str(inst_file), str(sol_file), "-o", str(out)]) == 0
    with zipfile.ZipFile(out) as zf:
        assert sorted(zf.namelist()) == sorted(f"{r.id}.csv" for r in inst.robots)
        assert zf.read("Drone 1.csv").decode().splitlines()[0] == CSV_HEADER
    tracks = read_show_zip(out)
    assert set(tracks) == {r.id for r in inst.robots}
    ms = sample_times_ms(sol.actuation_time, 24.0)
    by_id = {t.id: t for t in sol.trajectories}
    positions = []
    for r in inst.robots:
        track = tracks[r.id]
        assert np.array_equal(track.times, ms / 1000.0)
        want = point_at(r.path, r.cumulative_length, evaluate_distance(by_id[r.id].knots, ms / 1e3))
        assert np.max(np.abs(track.positions - want)) <= 1e-6
        assert np.array_equal(track.positions[0], r.start)
        assert np.allclose(track.positions[-1], r.goal, atol=1e-6)
        assert np.all(track.colors == inst.meta["colors"][r.id])
        positions.append(track.positions)
    pos = np.stack(positions, axis=1)  # (samples, drones, 3)
    radii = np.array([r.radius for r in inst.robots])
    i, j = np.triu_indices(inst.n, 1)
    gap = np.linalg.norm(pos[:, i] - pos[:, j], axis=2) - (radii[i] + radii[j])
    assert gap.min() >= -1e-5  # separation at every sample, up to the micrometre rounding


def test_export_refuses_bad_input_and_writes_nothing(solved, tmp_path):
    _, inst, sol, inst_file, sol_file = solved
    out = tmp_path / "x.zip"
    args = ["export", "skybrush", str(inst_file), str(sol_file), "-o", str(out)]
    assert main([*args, "--fps", "0"]) == 2
    assert main([*args, "--fps", "5000"]) == 2
    flat = tmp_path / "flat.json"
    assert main(["generate", "paper", "-n", "3", "-o", str(flat)]) == 0
    assert main(["export", "skybrush", str(flat), str(sol_file), "-o", str(out)]) == 2
    other = tmp_path / "other.json"
    doc = inst.to_dict()
    doc["robots"] = doc["robots"][:-1]
    Instance.from_dict(doc).save(other)
    assert main(["export", "skybrush", str(other), str(sol_file), "-o", str(out)]) == 2
    assert not out.exists() and not list(tmp_path.glob("*.tmp"))


# Values where micrometres from |x| * 1e6 could round otherwise than Python's "%.6f": halves
# (exact and inexact in binary), negatives that round to zero, signed zeros, large values.
TRICKY = [0.0078125, -0.0078125, 2.5e-6, 1.0000005, -1e-7, -0.0, 0.0, 123.4565, 999999.9999995]


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.one_of(st.floats(-1e6, 1e6), st.sampled_from(TRICKY), st.integers(-5000, 5000)),
        min_size=3,
        max_size=60,
    )
)
def test_compiled_csv_lines_are_pythons_formatting_and_read_back_as_float_does(values):
    from stsf.benchmarks.instances.skybrush import _csv_rows, _fast_rows, _track_text, track_csv

    k = len(values) // 3
    positions = np.array(values[: 3 * k], dtype=float).reshape(k, 3) / np.array([1, 7, 1e3])
    stamps = np.arange(k, dtype=np.int64) * 41
    colors = (np.arange(3 * k).reshape(k, 3) * 37) % 256
    data = track_csv(stamps, positions, colors)
    assert data == _track_text(stamps, positions, colors).encode()
    fast = _fast_rows(data)
    assert fast is not None and fast.tobytes() == _csv_rows(data.decode(), "x").tobytes()


def test_a_csv_of_other_layout_is_read_by_the_csv_module(tmp_path):
    """Lines the compiled reader does not take (CR LF, spaces, no colours, exponents, blank
    lines, no header) are read as Skybrush reads them; a bad one is named."""
    out = tmp_path / "other.zip"
    with zipfile.ZipFile(out, "w") as zf:
        zf.writestr("a.csv", "Time_msec,x_m,y_m,z_m\r\n0,1.5,2,3\r\n\r\n1000, 1e1,2,3\r\n")
        zf.writestr("sub/b.csv", "0,-0.25,0,1,1,2,3\n500,-.5,0,1,4,5,6")
    tracks = read_show_zip(out)
    assert tracks["a"].positions.tolist() == [[1.5, 2, 3], [10, 2, 3]]
    assert tracks["a"].colors.tolist() == [[255, 255, 255]] * 2
    assert tracks["b"].times.tolist() == [0, 0.5] and tracks["b"].positions[1, 0] == -0.5
    with zipfile.ZipFile(out, "a") as zf:
        zf.writestr("c.csv", "0,1,2,x\n")
    with pytest.raises(InputError, match=r"c\.csv line 1: bad row"):
        read_show_zip(out)


def test_the_show_is_written_and_checked_in_blocks(tmp_path, monkeypatch):
    """With blocks of a few drones and frames (BLOCK_BYTES made small; the last block shorter), the ZIP is the same
    bytes as in one block, and the check finds the closest pair and the largest error."""
    from stsf.benchmarks.instances import skybrush

    rng = np.random.default_rng(3)
    ms = np.arange(43, dtype=np.int64) * 50
    pos = rng.uniform(-30, 30, (43, 11, 3))
    pos[17, 4], pos[17, 9] = [1.0, 2.0, 3.0], [1.0, 2.0, 5.5]  # the closest pair: 2.5 m
    ids = [f"d{k}" for k in range(11)]
    colors = rng.integers(0, 256, (43, 11, 3))
    one, blocks = tmp_path / "one.zip", tmp_path / "blocks.zip"
    skybrush.write_show_zip(one, ids, ms, pos, frame_colors=colors)
    monkeypatch.setattr(skybrush, "BLOCK_BYTES", 24 * 43 * 3)  # 3 drones, or 11 frames
    assert skybrush.drone_block(43) == 3 and skybrush.frame_block(11) == 11
    skybrush.write_show_zip(blocks, ids, ms, pos, frame_colors=colors)
    assert one.read_bytes() == blocks.read_bytes()
    plan = pos.copy()
    plan[5, 7, 2] += 0.01  # a planned position 1 cm from what was written
    i, j = np.triu_indices(11, 1)
    gaps = np.linalg.norm(pos[:, i] - pos[:, j], axis=2)
    assert gaps.min() == pytest.approx(2.5)  # the planted pair is the closest
    deviation, closest = skybrush.check_show_zip(blocks, ids, ms, lambda a, b: plan[:, a:b], 3.0)
    assert deviation == pytest.approx(0.01, abs=2e-6) and closest == pytest.approx(2.5, abs=2e-6)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocks.zip", "one.zip"]  # no spill
    _, far = skybrush.check_show_zip(blocks, ids, ms, lambda a, b: plan[:, a:b], 1.9)
    assert far == np.inf  # exact only within 1.25 safety distances: none is that close
    with pytest.raises(InputError, match="drones read back differ"):
        skybrush.check_show_zip(blocks, ids[:-1], ms, lambda a, b: plan[:, a:b], 3.0)
