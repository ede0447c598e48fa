"""The layering (DESIGN §2) read off the imports of every module, functions and TYPE_CHECKING
blocks included: the hub imports nothing above it, paths/heuristics/milp/execution build on it,
and inside benchmarks/ instances <- harness <- commands, with plots beside the harness."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {  # import name -> folder
    "stsf.planners": "planners",
    "stsf.paths": "paths",
    "stsf.heuristics": "heuristics",
    "stsf.milp": "milp",
    "stsf.execution": "execution",
    "stsf.benchmarks": "benchmarks",
}
# layer -> the layers it may import (itself always allowed)
ALLOWED = {
    "stsf.planners": set(),
    "stsf.paths": {"stsf.planners"},
    "stsf.milp": {"stsf.planners"},
    "stsf.heuristics": {"stsf.planners", "stsf.paths", "stsf.milp"},
    "stsf.execution": {"stsf.planners", "stsf.milp"},
}
BENCH = "stsf.benchmarks"
# inside benchmarks/: part -> the parts it must not import
BENCH_FORBIDDEN = {
    "instances": {"harness", "plots", "commands", "cli"},
    "harness": {"plots", "commands", "cli"},
    "plots": {"harness", "commands", "cli"},
    "results": {"instances", "harness", "plots", "commands", "cli"},
    "commands": {"cli"},
}


def _module_name(path: Path) -> str:
    folder = path.relative_to(ROOT).parts[0]
    package = next(name for name, f in PACKAGES.items() if f == folder)
    parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join([package, *parts])


def _imports(path: Path, name: str | None = None) -> set[str]:
    """Absolute names of everything the module imports (relative imports resolved)."""
    name = name or _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            found.add(module)
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return {m for m in found if m.startswith("stsf.") or m == "stsf"}


def _layer(module: str) -> str | None:
    return next((p for p in PACKAGES if module == p or module.startswith(p + ".")), None)


def _modules() -> list[Path]:
    return sorted(p for f in PACKAGES.values() for p in (ROOT / f).rglob("*.py"))


def test_the_import_scan_sees_every_package():
    layers = {_layer(_module_name(p)) for p in _modules()}
    assert layers == set(PACKAGES)
    # the scan resolves relative imports: commands import their package's helpers
    imports = _imports(ROOT / "benchmarks" / "commands" / "solve.py")
    assert "stsf.benchmarks.commands" in imports


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_point_down(path):
    module = _module_name(path)
    layer = _layer(module)
    imported = {m for m in _imports(path) if _layer(m) is not None}
    if layer in ALLOWED:
        wrong = {m for m in imported if _layer(m) not in ALLOWED[layer] | {layer}}
        assert not wrong, f"{module} imports above its layer: {sorted(wrong)}"
        return
    assert layer == BENCH
    part = module.removeprefix(BENCH + ".").split(".")[0]
    forbidden = BENCH_FORBIDDEN.get(part, set())
    wrong = {
        m
        for m in imported
        if _layer(m) == BENCH and m.removeprefix(BENCH + ".").split(".")[0] in forbidden
    }
    assert not wrong, f"{module} imports what builds on it: {sorted(wrong)}"


def test_a_violation_is_seen(tmp_path):
    """The scan can fail: a hub module importing the harness inside a function, or relatively."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from stsf.benchmarks.harness import sweep\n")
    imported = _imports(probe, "stsf.planners.probe")
    assert {_layer(m) for m in imported} == {"stsf.benchmarks"}
    probe.write_text("from ..benchmarks import cli\n")
    assert "stsf.benchmarks.cli" in _imports(probe, "stsf.planners.probe")
