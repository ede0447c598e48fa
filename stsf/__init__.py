"""STSF toolkit: path-time coordination of many circular robots along fixed paths.

One import root. The hub (`stsf.planners`) holds the problem model, conflict and timing models,
verifier, `Planner` interface and registry; `stsf.heuristics` is STSF, `stsf.milp` the exact
baselines, `stsf.benchmarks` the instance generator, map import, harness, plots and the CLI.
The names used most are importable from here::

    from stsf import Instance, load_instance, Planner, PlanResult, make_planner, verify, generate
"""

from __future__ import annotations

from importlib import metadata as _metadata
from typing import Any

from stsf.planners import (
    Clock,
    InputError,
    Instance,
    Planner,
    PlanResult,
    Problem,
    Robot,
    Solution,
    Status,
    Termination,
    load_instance,
    make_planner,
    planner_names,
    register,
    verify,
)

try:
    __version__ = _metadata.version("stsf-toolkit")
except _metadata.PackageNotFoundError:  # running from a checkout that is not installed
    __version__ = "0+unknown"

# Names above the hub, imported on first use so that `import stsf` stays light.
_LAZY = {
    "generate": "stsf.benchmarks.instances.generate:generate",
    "run_sweep": "stsf.benchmarks.harness.sweep:run_sweep",
    "SweepSpec": "stsf.benchmarks.harness.sweep:SweepSpec",
    "load_results": "stsf.benchmarks.result_rows:load_results",
}

__all__ = [
    "Clock",
    "InputError",
    "Instance",
    "Planner",
    "PlanResult",
    "Problem",
    "Robot",
    "Solution",
    "Status",
    "Termination",
    "__version__",
    "load_instance",
    "make_planner",
    "planner_names",
    "register",
    "verify",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    target = _LAZY.get(name)
    if target is None:
        raise AttributeError(f"module 'stsf' has no attribute {name!r}")
    import importlib

    module, _, attr = target.partition(":")
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
