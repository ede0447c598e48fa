"""Every results file committed in benchmarks/results/ (a CSV with its JSONL twin) still loads
with the current schema, both forms holding the same runs."""

from __future__ import annotations

from pathlib import Path

import pytest

from stsf.benchmarks.result_rows import REQUIRED_COLUMNS, load_results, row_key

RESULTS = Path(__file__).parents[1] / "benchmarks" / "results"
PAIRS = sorted(p.with_suffix(".csv") for p in RESULTS.glob("*.jsonl"))


@pytest.mark.parametrize("csv_path", PAIRS, ids=[p.stem for p in PAIRS])
def test_committed_results_load(csv_path):
    rows = load_results(csv_path)
    twins = load_results(csv_path.with_suffix(".jsonl"))
    assert rows and all(all(c in row for c in REQUIRED_COLUMNS) for row in rows)
    assert sorted(map(row_key, rows)) == sorted(map(row_key, twins))
