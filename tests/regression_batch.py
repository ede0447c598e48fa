"""`python -m tests.regression_batch PLANNER...`: the regression check of those reference entries
(`check()` on benchmarks/baselines/reference.json, DEFAULT_TOLERANCE) with every job run in this
one process; prints the report as JSON.

A sweep starts a fresh interpreter per job (benchmarks/harness/executors.py). On the check's
small instances that start-up (imports, the compiled kernels read from numba's cache) costs
about thirty times the planning: the 100 jobs of the reference file took 244 s CPU as a sweep
and 7 s here, with the same R_A, validity and status in every row (PYTHONHASHSEED 0, 7 or
random, jobs in either order). tests/test_regression.py runs this module in a child with a job's
environment (`job_environment`: PYTHONHASHSEED=0, one BLAS thread); the reference file, suite,
options, work clock, verification and comparison are the check's own. The sweep path of the
check is tested by the other tests of that file (`stsf baseline` on a refreshed file).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

from stsf.benchmarks.harness import regression
from stsf.benchmarks.harness.executors import Job, execute_job


def _in_this_process(jobs: Iterable[Job], output_csv: None, **_: object) -> list[dict]:
    assert output_csv is None  # the check writes no results file
    return [execute_job(job) for job in jobs]


def check_in_process(path: str | Path, planners: Sequence[str]) -> regression.CheckReport:
    """`regression.check(path, planners)` with its sweep run in this process."""
    sweep, regression.run_sweep = regression.run_sweep, _in_this_process
    try:
        return regression.check(path, planners=planners, tolerance=regression.DEFAULT_TOLERANCE)
    finally:
        regression.run_sweep = sweep


def main(planners: list[str]) -> int:
    report = check_in_process(regression.REFERENCE_FILE, planners)
    findings = [
        {**dataclasses.asdict(f), "failed": f.failed, "text": str(f)} for f in report.findings
    ]
    print(json.dumps({"checked": report.checked, "skipped": report.skipped, "findings": findings}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
