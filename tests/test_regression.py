"""Solution quality against benchmarks/baselines/reference.json (DESIGN §12).

Every planner in the reference file whose back end is installed is rerun on the suite; the test
fails on an invalid plan or an R_A worse than the reference beyond the tolerance. After an
intended change: `stsf baseline --refresh` (make baselines) and commit the file.
"""

from __future__ import annotations

import json

import pytest

from stsf.benchmarks.cli import main
from stsf.benchmarks.harness.regression import (
    DEFAULT_TOLERANCE,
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
from stsf.planners.registry import PlannerSpec, get_spec

from .fake_planners import FAKE_TARGETS

REFERENCE = load_reference(REFERENCE_FILE)


def test_reference_file_covers_the_suite_and_matches_the_generator():
    assert REFERENCE["suite"] == [dict(group) for group in SUITE]
    assert "sequential" in REFERENCE["planners"]
    prints = suite_fingerprints(REFERENCE["suite"])
    assert len(prints) == 10
    for name, entry in REFERENCE["planners"].items():
        assert entry["threads"] == 1 and entry["time_limit"] > 0
        assert set(entry["references"]) == set(prints), name
        for instance, ref in entry["references"].items():
            assert ref["instance_sha256"] == prints[instance], (
                f"{instance} changed since the references were recorded: "
                "run `stsf baseline --refresh` deliberately and commit the file"
            )


@pytest.mark.parametrize("planner", sorted(REFERENCE["planners"]))
def test_no_quality_regression(planner):
    if not get_spec(entry_planner(planner, REFERENCE["planners"][planner])).is_installed():
        pytest.skip(f"{planner} is not installed")
    report = check(REFERENCE_FILE, planners=[planner], tolerance=DEFAULT_TOLERANCE, workers=2)
    assert report.checked == [planner]
    assert not report.failures, "\n".join(map(str, report.failures))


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
    refresh(path, planners=["stsf-n", "stsf-n [stop=rt]"], workers=1, suite=TINY_SUITE)
    entries = json.loads(path.read_text())["planners"]
    assert entries["stsf-n [stop=rt]"]["planner"] == "stsf-n"
    assert entries["stsf-n [stop=rt]"]["options"] == {"stop": "rt"}
    assert entries["stsf-n"]["options"] == {}
    # a worse reference on the variant fails the variant, not the planner
    entries["stsf-n [stop=rt]"]["references"]["crossing-n4-s1"]["actuation_time"] *= 0.9
    path.write_text(json.dumps({**json.loads(path.read_text()), "planners": entries}))
    report = check(path, workers=1)
    assert sorted(report.checked) == ["stsf-n", "stsf-n [stop=rt]"]
    assert [(f.kind, f.planner) for f in report.failures] == [("regression", "stsf-n [stop=rt]")]
