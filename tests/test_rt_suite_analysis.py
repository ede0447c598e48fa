"""docs/results.md's issue-9 tables are what examples/analysis/rt_suite.py prints for the committed
suite results, row for row."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_suite_tables_reproduce_the_results_page(capsys, monkeypatch):
    results = ROOT / "benchmarks" / "results" / "rt-suite.csv"
    monkeypatch.setattr(sys, "argv", ["rt_suite.py", str(results)])
    runpy.run_path(str(ROOT / "examples" / "analysis" / "rt_suite.py"), run_name="__main__")
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(rows) >= 10  # the per-family tables and the totals
    page = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    missing = [line for line in rows if line not in page]
    assert not missing, f"docs/results.md tables differ from {results.name}: {missing[:3]}"
