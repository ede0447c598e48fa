"""The README's issue-9 tables come from examples/analysis/rt_suite.py on the committed suite."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_suite_tables_reproduce_the_readme(capsys, monkeypatch):
    results = ROOT / "benchmarks" / "results" / "rt-suite.csv"
    monkeypatch.setattr(sys, "argv", ["rt_suite.py", str(results)])
    runpy.run_path(str(ROOT / "examples" / "analysis" / "rt_suite.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "| all | 120 | | 92/120 (76.7 %) | |" in out
    assert "| crossing | 25 | 0.901 | 16/25 | 2.60 % |" in out
    assert "| corridor | 16/20 | 1.53 % |" in out
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for line in out.splitlines():
        if line.startswith("| crossing |") or line.startswith("| maps |"):
            assert line in readme, line
