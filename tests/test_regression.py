"""Solution quality against benchmarks/baselines/reference.json (DESIGN §12).

Every planner in the reference file whose back end is installed is rerun on the suite; the test
fails on an invalid plan or an R_A worse than the reference beyond the tolerance. After an
intended change: `stsf baseline --refresh` (make baselines) and commit the file.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from stsf.benchmarks.cli import main
from stsf.benchmarks.harness.executors import STDERR_TAIL, job_environment
from stsf.benchmarks.harness.regression import (
    REFERENCE_FILE,
    SUITE,
    Finding,
    RefreshError,
    check,
    compare,
    entry_planner,
    load_reference,
    refresh,
    suite_fingerprints,
)
from stsf.benchmarks.instances.generate import generate
from stsf.planners.base import new_clock
from stsf.planners.registry import PlannerSpec, accepted_options, get_spec, make_planner

from .fake_planners import FAKE_TARGETS
from .regression_batch import check_in_process

ROOT = Path(__file__).resolve().parents[1]

REFERENCE = load_reference(REFERENCE_FILE)


def test_reference_file_covers_the_suite_and_matches_the_generator():
    assert REFERENCE["suite"] == [dict(group) for group in SUITE]
    assert "sequential" in REFERENCE["planners"]
    prints = suite_fingerprints(REFERENCE["suite"])
    assert len(prints) == 10
    for name, entry in REFERENCE["planners"].items():
        assert entry["threads"] == 1 and entry["time_limit"] > 0
        # every planner that can runs on the work clock: no reference depends on the load
        takes_clock = "clock" in accepted_options(entry_planner(name, entry))
        assert (entry["options"].get("clock") == "work") == takes_clock, name
        assert set(entry["references"]) == set(prints), name
        for instance, ref in entry["references"].items():
            assert ref["instance_sha256"] == prints[instance], (
                f"{instance} changed since the references were recorded: "
                "run `stsf baseline --refresh` deliberately and commit the file"
            )


def _installed(name: str) -> bool:
    return get_spec(entry_planner(name, REFERENCE["planners"][name])).is_installed()


@pytest.fixture(scope="module")
def quality_check(request) -> dict:
    """The check of every selected entry, its jobs run in one child with a job's environment
    (tests/regression_batch.py says why and what it keeps): its JSON report."""
    selected = [
        item.callspec.params["planner"]
        for item in request.session.items
        if item.originalname == "test_no_quality_regression" and hasattr(item, "callspec")
    ]
    names = [name for name in dict.fromkeys(selected) if _installed(name)]
    proc = subprocess.run(
        [sys.executable, "-m", "tests.regression_batch", *names],
        cwd=ROOT,
        env=job_environment(1),
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-STDERR_TAIL:]
    return json.loads(proc.stdout)


@pytest.mark.parametrize("planner", sorted(REFERENCE["planners"]))
def test_no_quality_regression(planner, quality_check):
    if not _installed(planner):
        pytest.skip(f"{planner} is not installed")
    assert planner in quality_check["checked"]
    failures = [
        f["text"] for f in quality_check["findings"] if f["planner"] == planner and f["failed"]
    ]
    assert not failures, "\n".join(failures)


def test_the_in_process_check_catches_a_worse_planner(tmp_path):
    """The check of the quality test above fails where the reference is 5 % better."""
    data = json.loads(REFERENCE_FILE.read_text())
    data["planners"]["sequential"]["references"]["crossing-n10-s1"]["actuation_time"] *= 0.95
    path = tmp_path / "reference.json"
    path.write_text(json.dumps(data))
    report = check_in_process(path, ["sequential"])
    assert report.checked == ["sequential"]
    assert [(f.kind, f.instance) for f in report.failures] == [("regression", "crossing-n10-s1")]


def _row(instance, planner, ra, valid=True, status="feasible", message=""):
    return {
        "instance": instance,
        "planner": planner,
        "actuation_time": ra if valid else None,
        "valid": valid,
        "status": status,
        "message": message,
    }


def test_compare_flags_worse_invalid_and_missing_results():
    refs = {"p": {"a": 100.0, "b": 100.0, "c": 100.0, "d": 100.0, "e": 100.0, "f": 100.0}}
    rows = [
        _row("a", "p", 100.5),  # within 1 %
        _row("b", "p", 101.5),  # 1.5 % worse: a regression
        _row("c", "p", 90.0),  # better: reported, not a failure
        _row("d", "p", 50.0, valid=False, message="invalid plan: robots collide"),
        _row("e", "p", None, valid=False, status="timeout"),
    ]  # f: no row at all
    findings = {f.instance: f for f in compare(refs, rows, tolerance=0.01)}
    assert set(findings) == {"b", "c", "d", "e", "f"}
    assert findings["b"].kind == "regression" and findings["b"].failed
    assert "+1.50%" in str(findings["b"])
    assert findings["c"].kind == "improved" and not findings["c"].failed
    assert findings["d"].kind == "invalid" and "collide" in str(findings["d"])
    assert findings["e"].kind == "invalid" and "timeout" in str(findings["e"])
    assert findings["f"].kind == "missing" and findings["f"].failed
    assert "b" not in {f.instance for f in compare(refs, rows, tolerance=0.02)}


TINY_SUITE = [{"families": ["crossing"], "robots": [4], "seeds": [1]}]


def test_refresh_then_check_catches_a_worse_planner(tmp_path, capsys):
    path = tmp_path / "reference.json"
    changes = refresh(path, planners=["sequential"], workers=1, suite=TINY_SUITE)
    assert changes == [changes[0]] and changes[0].startswith("new: sequential on crossing-n4-s1")
    # Pretend the reference was 5 % better than what sequential reaches now.
    data = json.loads(path.read_text())
    data["planners"]["sequential"]["references"]["crossing-n4-s1"]["actuation_time"] *= 0.95
    path.write_text(json.dumps(data))
    assert main(["baseline", "--file", str(path), "--no-progress"]) == 1
    out = capsys.readouterr().out
    assert "regression: sequential on crossing-n4-s1" in out and "1 failures" in out
    assert main(["baseline", "--file", str(path), "--tolerance", "0.1", "--no-progress"]) == 0


def test_refresh_refuses_invalid_plans(tmp_path, monkeypatch):
    from stsf.planners import registry

    target = FAKE_TARGETS["fake-collide"]
    monkeypatch.setitem(registry._REGISTRY, "fake-collide", PlannerSpec("fake-collide", target, ""))
    path = tmp_path / "reference.json"
    with pytest.raises(RefreshError, match="invalid plans"):
        refresh(path, planners=["fake-collide"], workers=1, suite=TINY_SUITE)
    assert not path.exists()


def test_a_changed_instance_is_a_failure(tmp_path):
    path = tmp_path / "reference.json"
    refresh(path, planners=["sequential"], workers=1, suite=TINY_SUITE)
    data = json.loads(path.read_text())
    data["planners"]["sequential"]["references"]["crossing-n4-s1"]["instance_sha256"] = "0" * 64
    path.write_text(json.dumps(data))
    report = check(path, planners=["sequential"], workers=1)
    assert [f.kind for f in report.failures] == ["changed"]
    assert isinstance(report.failures[0], Finding) and "--refresh" in str(report.failures[0])


def test_a_rule_variant_is_its_own_entry_next_to_its_planner(tmp_path):
    path = tmp_path / "reference.json"
    refresh(path, planners=["stsf-n", "stsf-n [stop=rt]"], workers=2, suite=TINY_SUITE)
    entries = json.loads(path.read_text())["planners"]
    assert entries["stsf-n [stop=rt]"]["planner"] == "stsf-n"
    assert entries["stsf-n [stop=rt]"]["options"] == {"stop": "rt", "clock": "work"}
    assert entries["stsf-n"]["options"] == {"clock": "work"}  # every rule on the work clock
    # a worse reference on the variant fails the variant, not the planner
    entries["stsf-n [stop=rt]"]["references"]["crossing-n4-s1"]["actuation_time"] *= 0.9
    path.write_text(json.dumps({**json.loads(path.read_text()), "planners": entries}))
    report = check(path, workers=2)
    assert sorted(report.checked) == ["stsf-n", "stsf-n [stop=rt]"]
    assert [(f.kind, f.planner) for f in report.failures] == [("regression", "stsf-n [stop=rt]")]


# ----------------------------------------------------------------------------- the work clock

RULE_ENTRIES = ["cpsat [stop=rt]", "milp [stop=rt]", "stsf-n", "stsf-n [stop=rt]", "stsf-lns"]


def _machine(monkeypatch, speed: float) -> None:
    """Every wall-clock read runs `speed` times fast: a machine `speed` times slower."""
    import time

    real = time.perf_counter
    origin = real()
    monkeypatch.setattr(time, "perf_counter", lambda: origin + speed * (real() - origin))


def _entry_planner(name: str):
    entry = REFERENCE["planners"][name]
    return make_planner(entry_planner(name, entry), **entry["options"], time_limit=20, threads=1)


@pytest.mark.parametrize("name", RULE_ENTRIES)
def test_the_check_reaches_the_same_plans_on_a_slow_machine(name, monkeypatch):
    """The check runs the rule planners on the work clock: a machine three times slower (every
    wall-clock read runs 3x fast) stops them where an idle one does, at the recorded R_A."""
    entry = REFERENCE["planners"][name]
    if not get_spec(entry_planner(name, entry)).is_installed():
        pytest.skip(f"{name} is not installed")
    assert entry["options"].get("clock") == "work"
    for instance in ("crossing-n10-s1", "crossing-n10-s2"):  # where the rules' stops differ
        inst = generate("crossing", 10, int(instance[-1]))
        idle = _entry_planner(name).plan(inst).actuation_time
        with monkeypatch.context() as patch:
            _machine(patch, 3.0)
            busy = _entry_planner(name).plan(inst).actuation_time
        assert busy == idle == pytest.approx(entry["references"][instance]["actuation_time"])


def test_on_the_wall_clock_a_slow_machine_stops_the_evolution_earlier(monkeypatch):
    """Why the check needs the work clock: Lemma 1 weighs an ordering's wall time against the
    drop of R_A it predicts, so on a machine 10,000 times slower stsf-n stops earlier."""
    inst = generate("crossing", 10, 1)
    idle = make_planner("stsf-n", clock="work").plan(inst).actuation_time
    _machine(monkeypatch, 1e4)
    assert make_planner("stsf-n", clock="work").plan(inst).actuation_time == idle
    assert make_planner("stsf-n").plan(inst).actuation_time > idle


def test_a_work_clock_advances_only_by_charged_work():
    clock = new_clock("work", time_limit=1.0)
    assert clock.counts_work and clock.elapsed() == 0.0
    clock.charge(0.4)
    capped = clock.capped(0.5)
    capped.charge(0.2)  # the capped clock reads and charges the same work
    assert clock.elapsed() == pytest.approx(0.6) and not clock.expired()
    assert capped.expired()
    wall = new_clock("wall")
    wall.charge(100.0)
    assert not wall.counts_work and wall.elapsed() < 100.0
    with pytest.raises(ValueError, match="wall, work"):
        make_planner("stsf-n", clock="cpu")
