"""`stsf bench-scale` (benchmarks/harness/scale.py): each step a process with its own peak
memory, one CSV row per map and N, resumable."""

from __future__ import annotations

import csv
import shutil
import sys

from stsf.benchmarks.cli import main
from stsf.benchmarks.harness.scale import measured
from stsf.benchmarks.instances.movingai import pair_scenario, read_map, vendored_map


def test_a_measured_process_reports_its_own_peak_memory():
    small = measured([sys.executable, "-c", "print('hi')"], 60)
    big = measured(
        [sys.executable, "-c", "x = bytearray(300 * 2**20); x[::4096] = b'1' * (len(x) // 4096)"],
        60,
    )
    assert small.code == 0 and small.output.strip() == "hi" and small.peak_mb > 0
    assert big.peak_mb > small.peak_mb + 250


def test_pair_scenarios_are_seeded_and_distinct():
    grid = read_map(vendored_map("room-32-32-4"))
    text = pair_scenario(grid, 40, 3)
    assert text == pair_scenario(grid, 40, 3) != pair_scenario(grid, 40, 4)
    rows = [line.split("\t") for line in text.splitlines()[1:]]
    starts = {(r[4], r[5]) for r in rows}
    goals = {(r[6], r[7]) for r in rows}
    assert len(rows) == len(starts) == len(goals) == 40
    assert all((r[4], r[5]) != (r[6], r[7]) for r in rows)
    # the first N rows are the N-agent instance whatever the count (1,000 of a 3,000 file)
    longer = pair_scenario(grid, 120, 3).splitlines()
    assert longer[: len(rows) + 1] == text.splitlines()


def test_a_row_per_map_and_count_verified_and_resumed(tmp_path, capsys):
    maps = tmp_path / "maps"
    maps.mkdir()
    shutil.copy(vendored_map("random-32-32-10"), maps)
    out = tmp_path / "scale.csv"
    args = ["bench-scale", "--maps-dir", str(maps), "--maps", "random-32-32-10", "--robots", "8"]
    args += ["--work", str(tmp_path / "work"), "-o", str(out)]
    assert main(args) == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 1 and rows[0]["agents"] == "8" and rows[0]["verified"] == "True"
    assert float(rows[0]["solve_peak_mb"]) > 0 and float(rows[0]["rt"]) > float(rows[0]["ra"])
    assert main(args) == 0  # resumed: nothing left to run
    assert len(list(csv.DictReader(out.open()))) == 1


def test_an_unsolved_lacam_run_has_no_makespan_and_no_ratio(tmp_path):
    """LaCAM3 writes `solved=0` and `makespan=0` when its time runs out: no makespan, no
    ratio, the next limit tried."""
    from stsf.benchmarks.harness.scale import lacam, ratios

    fake = tmp_path / "lacam"
    fake.write_text(
        "#!/bin/sh\n"
        'while [ "$1" != "-o" ]; do shift; done\n'
        'printf "agents=8\\nsolved=0\\nmakespan=0\\n" > "$2"\n'
    )
    fake.chmod(0o755)
    row = lacam(str(fake), tmp_path / "m.map", tmp_path / "s.scen", 8, [1, 2], tmp_path)
    assert row["lacam_limit_s"] == 2 and row["lacam_solved"] == 0
    assert row["lacam_makespan"] == "" and "lacam_rt" not in row
    assert ratios({**row, "ra": 10.0, "rt": 12.0}) == {}
