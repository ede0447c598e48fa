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
    "result_rows": {"instances", "harness", "plots", "commands", "cli"},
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
    assert "stsf.benchmarks.commands.common" in imports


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


def _module_files() -> dict[str, Path]:
    return {_module_name(p): p for p in _modules()}


def _imported_modules(path: Path, files: dict[str, Path]) -> set[str]:
    """The project's modules (files, not packages) that `path` imports: `from .a import b` is
    module `a`, or module `a.b` where b is a file."""
    found = set()
    for name in _imports(path):
        if name in files and files[name].name != "__init__.py":
            found.add(name)
    return found


def test_relative_imports_name_files():
    """`from ..paths.grid import X`, never `from ..paths import X` (a package's __init__): a
    reader and a static tool follow the import to the file that defines X."""
    files = _module_files()
    wrong = []
    for module, path in files.items():
        if path.name == "__init__.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not (isinstance(node, ast.ImportFrom) and node.level):
                continue
            target = _imports_target(module, path, node)
            if target in files and files[target].name == "__init__.py":
                names = [a.name for a in node.names if f"{target}.{a.name}" not in files]
                if names:
                    wrong.append(f"{path.relative_to(ROOT)}:{node.lineno}: {', '.join(names)}")
    assert not wrong, "imports from a package, not a file:\n" + "\n".join(wrong)


def _imports_target(module: str, path: Path, node: ast.ImportFrom) -> str:
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    base = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join([*base, node.module] if node.module else base)


def test_no_import_circle():
    """No two modules import each other, directly or through others (imports inside functions
    count: a lazy import hides a circle, it does not cut it)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    files = _module_files()
    names = sorted(files)
    index = {name: k for k, name in enumerate(names)}
    edges = [
        (index[m], index[d]) for m in names for d in _imported_modules(files[m], files) if d != m
    ]
    rows, cols = zip(*edges, strict=True) if edges else ((), ())
    graph = coo_matrix(([1] * len(rows), (rows, cols)), shape=(len(names), len(names)))
    count, label = connected_components(graph, directed=True, connection="strong")
    circles = [
        sorted(names[k] for k in range(len(names)) if label[k] == c)
        for c in range(count)
        if (label == c).sum() > 1
    ]
    assert not circles, f"import circles: {circles}"


def test_only_the_command_line_raises_usage_errors():
    """Library modules raise library errors (InputError, ParameterError, GenerationError...);
    the commands turn them into one-line usage errors, exit code 2."""
    command_line = {"stsf.benchmarks.cli", "stsf.benchmarks.errors"}
    wrong = [
        module
        for module, path in _module_files().items()
        if not module.startswith("stsf.benchmarks.commands")
        and module not in command_line
        and "UsageError" in path.read_text()
    ]
    assert not wrong, f"library modules that speak command line: {wrong}"


# Decorators of compiled kernels, which the house rule on function length leaves out
KERNEL_DECORATORS = {"njit", "lazy_njit", "kernel_helper", "vectorize", "guvectorize"}
LONGEST_FUNCTION = 80


def _decorator_name(node: ast.expr) -> str:
    target = node.func if isinstance(node, ast.Call) else node
    return target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")


def _long_functions(path: Path, root: Path = ROOT) -> list[str]:
    """'path:line name (N lines)' of every function over LONGEST_FUNCTION lines, kernels apart."""
    long = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        if {_decorator_name(d) for d in node.decorator_list} & KERNEL_DECORATORS:
            continue
        lines = node.end_lineno - node.lineno + 1
        if lines > LONGEST_FUNCTION:
            long.append(f"{path.relative_to(root)}:{node.lineno} {node.name} ({lines} lines)")
    return long


def test_no_function_outside_the_kernels_is_longer_than_80_lines():
    files = [*_modules(), *(ROOT / "examples").rglob("*.py"), *(ROOT / "tests").rglob("*.py")]
    assert not [hit for path in files for hit in _long_functions(path)]


def test_a_long_function_is_seen(tmp_path):
    body = "\n".join(f"    x{k} = {k}" for k in range(LONGEST_FUNCTION))
    (tmp_path / "long.py").write_text(f"def long():\n{body}\n\n\n@njit\ndef kernel():\n{body}\n")
    hits = [h.split(" ", 1)[1] for h in _long_functions(tmp_path / "long.py", tmp_path)]
    assert hits == ["long (81 lines)"]
