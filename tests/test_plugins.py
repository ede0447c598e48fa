"""Planner plugins by entry point (group `stsf.planners`), and the example plugin package.

The default run uses an in-process fixture that is what an installed plugin looks like to
`importlib.metadata`: a `*.dist-info` folder with `METADATA` and `entry_points.txt` in a folder
on `sys.path`, next to the plugin's code. Benchmark workers are fresh interpreters that inherit
`sys.path` through PYTHONPATH (executors.job_environment), so they import the plugin by its target
string exactly as they would from site-packages. The slow test at the end does it for real: it
builds both wheels and installs them into a fresh venv outside the repository.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import stsf
from stsf.benchmarks.cli import main
from stsf.benchmarks.harness.sweep import SweepSpec, build_jobs
from stsf.benchmarks.result_rows import load_results
from stsf.planners import registry
from stsf.planners.registry import (
    PlannerUnavailable,
    accepted_options,
    get_spec,
    installed_spec,
    make_planner,
    planner_names,
    rejected_plugins,
)

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "plugin-planner"
TARGET = "stsf_random_order.planner:RandomOrderPlanner"

# Misbehaving plugins, all declared by one distribution.
BAD_PLUGINS = """\
[stsf.planners]
broken = stsf_test_plugin_missing_module:Planner
raises = stsf_test_plugin_raises:Planner
not-a-planner = stsf_test_plugin_misc:NotAPlanner
a-function = stsf_test_plugin_misc:make_one
stsf-1 = stsf_test_plugin_misc:Clashing
shared = stsf_test_plugin_misc:Clashing
bad.name = stsf_test_plugin_misc:Clashing
no-class = stsf_test_plugin_misc
"""
MISC_MODULE = '''\
from stsf import Planner


class NotAPlanner:
    """Looks like a planner, is not one."""


def make_one():
    return None


class Clashing(Planner):
    """A planner whose name is taken."""

    def solve(self, problem, clock):
        raise AssertionError("never used")
'''


def _dist_info(root: Path, name: str, version: str, entry_points: str) -> None:
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text(entry_points)


@pytest.fixture(scope="module")
def plugins(tmp_path_factory):
    """The example plugin 'installed' (dist-info + its code on sys.path), plus broken ones."""
    site = tmp_path_factory.mktemp("site")
    _dist_info(site, "stsf-random-order", "0.1.0", f"[stsf.planners]\nrandom-order = {TARGET}\n")
    _dist_info(site, "stsf-bad-plugins", "0.0.1", BAD_PLUGINS)
    _dist_info(site, "stsf-other-plugins", "2.0", "[stsf.planners]\nshared = os.path:join\n")
    (site / "stsf_test_plugin_misc.py").write_text(MISC_MODULE)
    (site / "stsf_test_plugin_raises.py").write_text("raise RuntimeError('plugin import boom')\n")
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(EXAMPLE))  # the plugin's code, as site-packages would hold it
        mp.syspath_prepend(str(site))
        registry.reload_plugins()
        yield site
        registry.reload_plugins()
    registry.reload_plugins()


def _planners_listing(capsys) -> dict[str, list[str]]:
    capsys.readouterr()
    assert main(["planners"]) == 0
    lines: dict[str, list[str]] = {}
    for line in capsys.readouterr().out.splitlines():
        name, _, rest = line.partition(" ")
        lines.setdefault(name, []).append(rest.strip())
    return lines


# ----------------------------------------------------------------------------- discovery


def test_discovery_is_lazy_and_imports_no_plugin(plugins, monkeypatch):
    for module in ("stsf_random_order", "stsf_random_order.planner", "stsf_test_plugin_misc"):
        monkeypatch.delitem(sys.modules, module, raising=False)
    registry.reload_plugins()
    get_spec("stsf-1")  # a built-in name never reads entry points
    assert registry._found is None
    names = planner_names()
    assert names[: len(registry._REGISTRY)] == list(registry._REGISTRY)
    assert "random-order" in names and "broken" in names and "not-a-planner" in names
    assert "shared" not in names and "bad.name" not in names
    assert names.count("stsf-1") == 1
    spec = get_spec("random-order")
    assert spec.target == TARGET and spec.distribution == "stsf-random-order 0.1.0"
    assert "stsf_random_order.planner" not in sys.modules  # listing names imports nothing
    assert spec.is_installed()
    assert "stsf_random_order.planner" in sys.modules


def test_planners_listing(plugins, capsys):
    lines = _planners_listing(capsys)
    (state,) = lines["random-order"]
    assert state.startswith("installed")
    assert "Prioritized planning on random topological orderings" in state
    assert "[plugin stsf-random-order 0.1.0]" in state
    assert lines["sequential"][0].startswith("installed")
    (broken,) = lines["broken"]
    assert broken.startswith("not installed")
    assert "stsf-bad-plugins 0.0.1" in broken and "ModuleNotFoundError" in broken
    assert "plugin import boom" in lines["raises"][0]
    assert "not a subclass of stsf.Planner" in lines["not-a-planner"][0]
    assert "not a subclass of stsf.Planner" in lines["a-function"][0]
    # The clash: the built-in keeps the name, and the rejection names both targets.
    builtin, clash = lines["stsf-1"]
    assert builtin.startswith("installed") and "STSF" in builtin
    assert clash.startswith("rejected")
    assert "stsf_test_plugin_misc:Clashing" in clash
    assert "stsf.heuristics.stsf:STSFSingle" in clash and "built-in" in clash
    shared = lines["shared"]
    assert len(shared) == 2 and all(s.startswith("rejected") for s in shared)
    assert all("stsf-bad-plugins" in s and "stsf-other-plugins" in s for s in shared)
    assert "not a valid planner name" in lines["bad.name"][0]
    assert "must be 'package.module:ClassName'" in lines["no-class"][0]


def test_rejections_and_errors_through_the_api(plugins):
    assert get_spec("stsf-1").target == "stsf.heuristics.stsf:STSFSingle"
    assert type(make_planner("stsf-1")).__name__ == "STSFSingle"
    reasons = {(r.name, r.distribution): r.reason for r in rejected_plugins()}
    assert (
        "clashes with the built-in planner 'stsf-1'"
        in reasons[("stsf-1", "stsf-bad-plugins 0.0.1")]
    )
    with pytest.raises(KeyError, match="declare the same planner name 'shared'"):
        get_spec("shared")
    with pytest.raises(PlannerUnavailable, match="ModuleNotFoundError"):
        installed_spec("broken")
    with pytest.raises(PlannerUnavailable, match="not a subclass of stsf.Planner"):
        make_planner("not-a-planner")
    with pytest.raises(PlannerUnavailable, match="plugin import boom"):
        make_planner("raises")
    with pytest.raises(PlannerUnavailable, match="unknown planner 'nope'"):
        installed_spec("nope")
    # A class registered as a built-in is checked too.
    registry._REGISTRY["tmp-not-planner"] = registry.PlannerSpec(
        "tmp-not-planner", "stsf_test_plugin_misc:NotAPlanner", ""
    )
    try:
        with pytest.raises(PlannerUnavailable, match="not a subclass"):
            make_planner("tmp-not-planner")
    finally:
        del registry._REGISTRY["tmp-not-planner"]


# ----------------------------------------------------------------------------- using a plugin


def test_make_planner_options_and_time_limit(plugins):
    assert accepted_options("random-order") == {"seed", "orders", "time_limit", "threads"}
    instance = stsf.generate("paper", 8, 1)
    planner = make_planner("random-order", seed=3, orders=2)
    assert isinstance(planner, stsf.Planner) and planner.name == "random-order"
    result = planner.plan(instance)
    assert result.status is stsf.Status.FEASIBLE
    assert stsf.verify(instance, result.to_solution(instance, "random-order")).valid
    assert result.stats["orders"] == 2 and result.stats["boxes"] > 0  # the hub's stats too
    again = make_planner("random-order", seed=3, orders=2).plan(instance)
    assert again.actuation_time == result.actuation_time
    with pytest.raises(ValueError, match="orders must be >= 1"):
        make_planner("random-order", orders=0)
    # The time limit: a huge number of orderings stops at the clock.
    limited = make_planner("random-order", orders=10**9, time_limit=0.3).plan(instance)
    assert limited.termination is stsf.Termination.TIME_LIMIT
    assert limited.status is stsf.Status.FEASIBLE
    assert 0 < limited.stats["orders"] < 10**9  # it stopped at the clock, not at the count


def test_solve_with_a_plugin(plugins, tmp_path, capsys):
    inst, sol = tmp_path / "inst.json", tmp_path / "sol.json"
    assert main(["generate", "paper", "--robots", "10", "--seed", "2", "-o", str(inst)]) == 0
    args = ["solve", str(inst), "--planner", "random-order", "--seed", "4"]
    assert main([*args, "--option", "orders=3", "-o", str(sol)]) == 0
    out = capsys.readouterr().out
    assert "random-order: status feasible" in out
    assert json.loads(sol.read_text())["planner"] == "random-order"
    assert main(["verify", str(inst), str(sol)]) == 0
    assert main([*args, "--option", "nope=1"]) == 2
    assert "does not take --nope" in capsys.readouterr().err
    assert main(["solve", str(inst), "--planner", "broken"]) == 2
    err = capsys.readouterr().err
    assert "planner 'broken' is not installed" in err and "ModuleNotFoundError" in err
    assert len(err.strip().splitlines()) == 1  # one line, no traceback


def test_bench_and_report_with_a_plugin_next_to_stsf1(plugins, tmp_path, capsys):
    """The issue's check: `stsf bench --planners random-order,stsf-1 ...` then `stsf report`."""
    jobs = build_jobs(SweepSpec(planners=["random-order"], robots=[4], time_limit=5))
    assert [job.target for job in jobs] == [TARGET]  # workers import the plugin themselves
    out, report = tmp_path / "X.csv", tmp_path / "R"
    bench = ["bench", "--planners", "random-order,stsf-1", "--family", "paper", "--robots", "20"]
    bench += ["--seeds", "2", "--time-limit", "60", "--no-progress", "-o", str(out)]
    assert main(bench) == 0
    rows = load_results(out)
    assert sorted((r["planner"], r["seed"]) for r in rows) == [
        ("random-order", 1),
        ("random-order", 2),
        ("stsf-1", 1),
        ("stsf-1", 2),
    ]
    for row in rows:
        assert row["status"] == "feasible" and row["valid"] is True, row["message"]
        assert row["actuation_time"] > 0 and row["computation_time"] > 0
        assert row["response_time"] == pytest.approx(
            row["computation_time"] + row["actuation_time"]
        )
        assert row["time_limit"] == 60 and row["threads"] == 1 and row["boxes"] > 0
    plugin_rows = [r for r in rows if r["planner"] == "random-order"]
    assert all(r["iterations"] == 1 and r["termination"] == "converged" for r in plugin_rows)
    assert main(["report", str(out), "-o", str(report), "--formats", "png"]) == 0
    summary = (report / "summary.md").read_text()
    assert "random-order" in summary and "stsf-1" in summary
    assert (report / "fig5-response-time.png").stat().st_size > 0
    capsys.readouterr()
    # A plugin that does not import stops the sweep before anything runs or is written.
    broken = tmp_path / "broken.csv"
    bad = ["bench", "--planners", "stsf-1,broken", "--robots", "4", "--time-limit", "5"]
    assert main([*bad, "-o", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "planner 'broken' is not installed" in err and not broken.exists()


def test_version_flag(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"stsf {stsf.__version__}"
    assert stsf.__version__ != "0+unknown"


# ----------------------------------------------------------------------------- fresh venv


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float = 900) -> str:
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )
    assert proc.returncode == 0, f"{cmd}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_wheels_in_a_fresh_venv(tmp_path_factory):
    """As a new user would: build both wheels, install them into a fresh venv outside the
    repository (dependencies from the package index), and use the plugin from a directory that
    has its own `benchmarks/` package."""
    root = tmp_path_factory.mktemp("fresh")
    assert not root.resolve().is_relative_to(REPO)
    wheels = root / "wheels"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    for source in (REPO, EXAMPLE):
        # Build from a copy: the checkout stays untouched (no build/ or egg-info left behind).
        copy = root / "src" / source.name
        shutil.copytree(source, copy, ignore=_copy_ignore)
        _run([sys.executable, "-m", "build", "--wheel", "--outdir", str(wheels)], copy, env)
    built = sorted(p.name for p in wheels.glob("*.whl"))
    assert len(built) == 2, built
    venv = root / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], root, env)
    py, stsf_cmd = venv / "bin" / "python", venv / "bin" / "stsf"
    _run([str(py), "-m", "pip", "install", "--quiet", *map(str, wheels.glob("*.whl"))], root, env)
    # A user's project with its own top-level `benchmarks` package (which must not matter).
    work = root / "user-project"
    (work / "benchmarks").mkdir(parents=True)
    (work / "benchmarks" / "__init__.py").write_text("raise ImportError('the user benchmarks')\n")
    for module in ("planners", "heuristics", "milp"):  # no generic top-level module installed
        proc = subprocess.run([str(py), "-c", f"import {module}"], cwd=work, env=env, check=False)
        assert proc.returncode != 0, module
    check = (
        "import stsf, stsf.planners, stsf.benchmarks.cli\n"
        "try:\n    import benchmarks\n"
        "except ImportError as exc:\n    assert 'the user benchmarks' in str(exc)\n"
        "print(stsf.__file__)"
    )
    assert str(venv) in _run([str(py), "-c", check], work, env)
    assert _run([str(py), "-m", "stsf", "--version"], work, env).strip() == "stsf 0.1.0"
    assert _run([str(stsf_cmd), "--version"], work, env).strip() == "stsf 0.1.0"
    listing = _run([str(stsf_cmd), "planners"], work, env)
    assert any(
        line.startswith("random-order") and " installed " in line for line in listing.splitlines()
    ), listing
    bench = [str(stsf_cmd), "bench", "--planners", "random-order,stsf-1", "--family", "paper"]
    bench += ["--robots", "20", "--seeds", "2", "--time-limit", "60", "--no-progress"]
    _run([*bench, "-o", "X.csv"], work, env)
    _run([str(stsf_cmd), "report", "X.csv", "-o", "R/"], work, env)
    rows = [json.loads(line) for line in (work / "X.jsonl").read_text().splitlines()]
    mine = [r for r in rows if r["planner"] == "random-order"]
    assert len(mine) == 2 and all(r["valid"] and r["status"] == "feasible" for r in mine)
    assert "random-order" in (work / "R" / "summary.md").read_text()


def _copy_ignore(directory: str, names: list[str]) -> set[str]:
    skip = {".venv", ".git", "build", "dist", "__pycache__", ".pytest_cache", ".mypy_cache"}
    skip |= {".ruff_cache", ".hypothesis", "stsf-demo", "notebooks", "results", "tests"}
    return {n for n in names if n in skip or n.endswith(".egg-info")}


def test_example_package_metadata():
    """The example declares the entry point that the fixture above stands in for."""
    import tomllib

    meta = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())
    assert meta["project"]["entry-points"]["stsf.planners"] == {"random-order": TARGET}
    assert "stsf-toolkit" in meta["project"]["dependencies"]
