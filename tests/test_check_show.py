"""The independent show checker (examples/analysis/check_show.py) accepts the toolkit's exported
transitions, from the Skybrush files alone, and refuses shows whose drones touch, speed or end
elsewhere."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from stsf.benchmarks.cli import main
from stsf.planners.instance import Instance

from .test_skybrush import grid_csv, ring_csv

CHECKER = Path(__file__).parents[1] / "examples" / "analysis" / "check_show.py"


def _check(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(CHECKER), *map(str, args)], capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("show")
    a, b = grid_csv(tmp / "a.csv", n=25), ring_csv(tmp / "b.csv", n=25, radius=18.0)
    inst, sol, show = tmp / "inst.json", tmp / "sol.json", tmp / "show.zip"
    assert main(["import", "skybrush", str(a), str(b), "-o", str(inst)]) == 0
    assert main(["solve", str(inst), "-p", "stsf-lns", "-o", str(sol)]) == 0
    assert main(["export", "skybrush", str(inst), str(sol), "-o", str(show)]) == 0
    return tmp, a, b, show, inst


def _rewrite(show: Path, out: Path, drone: str, edit) -> Path:
    """A copy of the show with one drone's lines passed through edit(index, fields)."""
    with zipfile.ZipFile(show) as src, zipfile.ZipFile(out, "w") as dst:
        for entry in src.namelist():
            text = src.read(entry).decode()
            if entry == f"{drone}.csv":
                lines = text.splitlines()
                body = [",".join(edit(k, line.split(","))) for k, line in enumerate(lines[1:])]
                text = "\n".join([lines[0], *body]) + "\n"
            dst.writestr(entry, text)
    return out


def test_an_exported_show_passes(exported):
    _, a, b, show, _ = exported
    ok = _check(a, b, show)
    assert ok.returncode == 0 and ok.stdout.startswith("ok"), ok.stdout + ok.stderr


def test_a_drone_moved_onto_another_fails(exported):
    tmp, a, b, show, _ = exported
    with zipfile.ZipFile(show) as zf:  # Drone 2 at Drone 1's track, 1 m aside
        other = [line.split(",") for line in zf.read("Drone 1.csv").decode().splitlines()[1:]]

    def onto(k, row):
        x, y, z = (float(v) for v in other[k][1:4])
        return [row[0], f"{x + 1.0:.6f}", f"{y:.6f}", f"{z:.6f}", *row[4:]]

    bad = _check(a, b, _rewrite(show, tmp / "close.zip", "Drone 2", onto))
    assert bad.returncode == 1 and "Drone 1 and Drone 2" in bad.stdout and "apart" in bad.stdout


def test_a_drone_jumping_fails_on_speed(exported):
    tmp, a, b, show, _ = exported

    def jump(k, row):  # 50 m up for one sample in the middle
        return [*row[:3], f"{float(row[3]) + 50.0:.6f}", *row[4:]] if k == 10 else row

    bad = _check(a, b, _rewrite(show, tmp / "jump.zip", "Drone 5", jump))
    assert bad.returncode == 1 and "Drone 5: vertical speed" in bad.stdout


def test_ending_elsewhere_and_a_missing_drone_fail(exported):
    tmp, a, b, show, _ = exported

    def stop_short(k, row):
        return [row[0], f"{float(row[1]) + 0.5:.6f}", *row[2:]]

    bad = _check(a, b, _rewrite(show, tmp / "short.zip", "Drone 7", stop_short))
    assert bad.returncode == 1 and "Drone 7 starts" in bad.stdout and "Drone 7 ends" in bad.stdout
    with zipfile.ZipFile(show) as src, zipfile.ZipFile(tmp / "less.zip", "w") as dst:
        for entry in src.namelist()[1:]:
            dst.writestr(entry, src.read(entry))
    missing = _check(a, b, tmp / "less.zip")
    assert missing.returncode == 1 and "no track for" in missing.stdout


def test_the_return_home_is_checked_against_each_drones_own_spot(exported, tmp_path):
    """Back from the ring (each drone where the first transition put it) to its own grid spot."""
    _, a, b, _, first = exported
    back = tmp_path / "back.csv"
    rows = [",".join([r.id, *map(repr, r.goal.tolist())]) for r in Instance.load(first).robots]
    back.write_text("\n".join(rows) + "\n")
    inst, sol, show = tmp_path / "i.json", tmp_path / "s.json", tmp_path / "home.zip"
    assert (
        main(["import", "skybrush", str(back), str(a), "--assignment", "fixed", "-o", str(inst)])
        == 0
    )
    assert main(["solve", str(inst), "-p", "stsf-lns", "-o", str(sol)]) == 0
    assert main(["export", "skybrush", str(inst), str(sol), "-o", str(show)]) == 0
    assert _check(back, a, show, "--assignment", "fixed").returncode == 0
    # Each drone to the grid spot of another one's name: its own spot is not that one.
    swapped = tmp_path / "swapped.csv"
    lines = a.read_text().splitlines()
    lines[1], lines[2] = (
        lines[2].replace("Drone 2", "Drone 1"),
        lines[1].replace("Drone 1", "Drone 2"),
    )
    swapped.write_text("\n".join(lines) + "\n")
    wrong = _check(back, swapped, show, "--assignment", "fixed")
    assert wrong.returncode == 1 and "Drone 1 ends" in wrong.stdout
