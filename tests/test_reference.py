"""Another tool's results as a reference column (benchmarks/harness/reference.py): reading the
file, the rows of a map sweep, and the report's R_A / reference table and figure."""

from __future__ import annotations

import pytest

from stsf.benchmarks.cli import main
from stsf.benchmarks.reference import attach, load_reference, reference_table
from stsf.benchmarks.result_rows import load_results
from stsf.planners.instance import InputError

WAREHOUSE = "warehouse-10-20-10-2-1"
HEADER = "map,scen,agents,solved,makespan,makespan_lb\n"


def write(tmp_path, body: str, name: str = "peer.csv"):
    path = tmp_path / name
    path.write_text(HEADER + body)
    return path


def test_reference_file_lookup(tmp_path):
    path = write(
        tmp_path,
        f"{WAREHOUSE}.map,{WAREHOUSE}-random-1.scen,8,1,120,118\n"
        f"{WAREHOUSE}.map,{WAREHOUSE}-random-1.scen,9,0,0,118\n",
    )
    ref = load_reference(path)
    assert ref.name == "peer" and len(ref.makespans) == 1  # the unsolved row gives nothing
    assert ref.lookup(f"maps/{WAREHOUSE}.map", f"{WAREHOUSE}-random-1.scen", 8) == 120.0
    assert ref.lookup(f"{WAREHOUSE}.map", f"{WAREHOUSE}-random-1.scen", 9) is None
    assert ref.lookup(None, None, 8) is None
    rows = [{"map": f"{WAREHOUSE}.map", "scenario": f"{WAREHOUSE}-random-1.scen", "n_robots": 8}]
    assert attach(rows, ref) == 1 and rows[0]["reference"] == 120.0


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("a.map,a.scen,x,1,10,1\n", "peer.csv:2: 'agents' must be an integer"),
        ("a.map,a.scen,3,1,-1,1\n", "peer.csv:2: needs agents >= 1 and a makespan > 0"),
        ("a.map,a.scen,3,1,10,1\na.map,a.scen,3,1,11,1\n", "peer.csv:3: a second row"),
        ("", "no reference rows"),
    ],
)
def test_bad_reference_files_name_the_line(tmp_path, body, message):
    with pytest.raises(InputError, match=message):
        load_reference(write(tmp_path, body))


def test_missing_column(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("map,agents,makespan\na.map,3,10\n")
    with pytest.raises(
        InputError, match=r"p\.csv:1: the header needs a column 'scen' or 'scenario'"
    ):
        load_reference(path)


def test_map_sweep_rows_carry_the_reference_and_the_report_compares(tmp_path, capsys):
    peer = write(tmp_path, f"{WAREHOUSE}.map,{WAREHOUSE}-random-1.scen,8,1,150,148\n", "lacam.csv")
    out = tmp_path / "runs.csv"
    args = ["bench", "--planners", "stsf-1", "--family", "movingai", "--robots", "8,9"]
    args += ["--param", f"map={WAREHOUSE}", "--param", f"scen={WAREHOUSE}-random-{{seed}}.scen"]
    args += ["--time-limit", "20", "--no-progress", "--reference", str(peer), "-o", str(out)]
    assert main(args) == 0
    rows = {r["n_robots"]: r for r in load_results(out)}
    assert rows[8]["reference"] == 150.0 and rows[8]["reference_name"] == "lacam"
    assert rows[8]["scenario"] == f"{WAREHOUSE}-random-1.scen" and rows[8]["import_time"] > 0
    assert rows[9]["reference"] is None  # no such row in the reference
    table = reference_table(list(rows.values()), ["stsf-1", "stsf-1"])
    ratio = rows[8]["actuation_time"] / 150.0
    assert f"{ratio:.3f}" in table and "stsf-1 / congestion" in table
    capsys.readouterr()
    assert main(["report", str(out), "-o", str(tmp_path / "rep"), "--formats", "png"]) == 0
    summary = (tmp_path / "rep" / "summary.md").read_text()
    assert "R_A against lacam" in summary and (tmp_path / "rep" / "reference-ratio.png").exists()
    # rows written without --reference get it from the report's --reference
    bare = tmp_path / "bare.csv"
    assert main([*args[:-4], "-o", str(bare)]) == 0
    assert load_results(bare)[0]["reference"] is None
    assert main(["report", str(bare), "-o", str(tmp_path / "r2"), "--formats", "png",
                 "--reference", str(peer)]) == 0  # fmt: skip
    assert "R_A against lacam" in (tmp_path / "r2" / "summary.md").read_text()
