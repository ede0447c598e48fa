"""The run-and-verify service (planners/run.py): the record of a run, its verified R_A, the
options in effect and the phases."""

from __future__ import annotations

import numpy as np
import pytest

from stsf.benchmarks.instances.generate import generate
from stsf.planners.instance import Instance, Robot
from stsf.planners.registry import make_planner
from stsf.planners.run import RunRecord, run_and_verify, solver_versions


@pytest.fixture(scope="module")
def crossing():
    return generate("crossing", 6, 1)


def test_a_valid_run_reports_the_verified_arrival(crossing) -> None:
    record = run_and_verify(make_planner("stsf-1"), crossing)
    assert isinstance(record, RunRecord) and record.valid and not record.errors
    assert record.actuation_time == pytest.approx(record.result.actuation_time)
    assert record.response_time == pytest.approx(record.computation_time + record.actuation_time)
    assert record.min_separation is None or record.min_separation >= 1 - 1e-9
    assert record.solution().planner == "stsf-1"
    assert record.solver_versions == solver_versions() and "ortools" in record.solver_versions


def test_an_unsafe_plan_has_no_arrival_and_names_the_collision() -> None:
    head_on = Instance(
        "swap",
        (
            Robot("a", 0.5, 1.0, 1.0, np.array([[0.0, 0.0], [10.0, 0.0]])),
            Robot("b", 0.5, 1.0, 1.0, np.array([[10.0, 0.0], [0.0, 0.0]])),
        ),
    )
    record = run_and_verify(make_planner("synchronized"), head_on)
    assert record.status.has_plan and record.result.actuation_time is not None
    assert record.actuation_time is None and record.response_time is None
    assert record.errors and record.min_separation is not None and record.min_separation < 1


def test_unchecked_runs_have_no_report(crossing) -> None:
    record = run_and_verify(make_planner("stsf-1"), crossing, check=False)
    assert record.report is None and not record.valid and record.actuation_time is None


def test_options_in_effect_rebuild_the_same_planner(crossing) -> None:
    planner = make_planner("stsf-n", time_limit=5.0)
    options = run_and_verify(planner, crossing).options
    assert options["time_limit"] == 5.0 and options["threads"] == 1
    rebuilt = type(planner)(**options)
    assert rebuilt.get_params() == options


def test_phases_end_at_the_result() -> None:
    crossing = generate("crossing", 12, 1)  # not safe synchronised: the search runs
    record = run_and_verify(make_planner("stsf-lns", max_moves=30), crossing)
    phases = record.phases
    assert len(phases) > 1 and phases[-1].computation_time <= record.computation_time
    times = [p.computation_time for p in phases]
    assert times == sorted(times)
    found = [p.actuation_time for p in phases if p.actuation_time is not None]
    assert found == sorted(found, reverse=True)  # the best R_A never gets worse
    assert found[-1] == pytest.approx(record.actuation_time, abs=1e-6)
    assert [p.name for p in phases][:3] == ["box model", "start", "phase 0: stsf-n"]
    single = run_and_verify(make_planner("stsf-1"), crossing).phases
    assert [p.name for p in single] == ["stsf-1"]
