"""Planner registry: names mapped to lazy import strings, so that importing the hub never
imports Pyomo or OR-Tools (CVXPY-style `is_installed`, capability flags from the class)."""

from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass, field
from typing import Any

from .base import Planner


@dataclass(frozen=True)
class PlannerSpec:
    name: str
    target: str  # "package.module:ClassName"
    description: str
    requires: tuple[str, ...] = ()  # modules the back end needs at run time
    defaults: dict[str, Any] = field(default_factory=dict)  # constructor arguments

    def is_installed(self) -> bool:
        module = self.target.split(":")[0]
        try:
            found = importlib.util.find_spec(module) is not None
            return found and all(importlib.util.find_spec(m) is not None for m in self.requires)
        except (ImportError, ValueError):
            return False

    def load(self) -> type[Planner]:
        module, _, cls = self.target.partition(":")
        return getattr(importlib.import_module(module), cls)


_REGISTRY: dict[str, PlannerSpec] = {}


def register(
    name: str,
    target: str,
    description: str,
    requires: tuple[str, ...] = (),
    **defaults: Any,
) -> None:
    _REGISTRY[name] = PlannerSpec(name, target, description, tuple(requires), dict(defaults))


def planner_names() -> list[str]:
    return list(_REGISTRY)


def get_spec(name: str) -> PlannerSpec:
    try:
        return _REGISTRY[name]
    except KeyError:
        known = ", ".join(_REGISTRY)
        raise KeyError(f"unknown planner {name!r} (known: {known})") from None


class PlannerUnavailable(LookupError):
    """An unknown planner, or one whose back end is not installed (one-line message)."""


def installed_spec(name: str) -> PlannerSpec:
    """The spec of a registered planner whose back end is installed."""
    try:
        spec = get_spec(name)
    except KeyError as exc:
        raise PlannerUnavailable(exc.args[0]) from None
    if not spec.is_installed():
        needs = ", ".join(spec.requires) or spec.target
        raise PlannerUnavailable(f"planner {name!r} is not installed (needs {needs})")
    return spec


def accepted_options(name: str) -> set[str]:
    """Constructor keywords the planner takes (beyond its registry defaults)."""
    import inspect

    spec = get_spec(name)
    params = set(list(inspect.signature(spec.load().__init__).parameters)[1:])
    return params - {"args", "kwargs"} - set(spec.defaults)


def make_planner(name: str, **options: Any) -> Planner:
    """Instantiate a registered planner with its defaults overridden by `options`."""
    spec = get_spec(name)
    planner = spec.load()(**{**spec.defaults, **options})
    planner.name = name
    return planner


register(
    "sequential",
    "stsf.planners.sequential:SequentialPlanner",
    "one robot at a time in a topological order of the precedence graph (upper bound)",
)
register(
    "stsf-1",
    "stsf.heuristics.stsf:STSFSingle",
    "STSF: priority-based trajectory scheduling on the initial ordering only",
)
register(
    "stsf-n",
    "stsf.heuristics.stsf:STSFAdaptive",
    "STSF: ordering evolution with Lemma-1 adaptive stopping (the paper's framework)",
)
register(
    "stsf-k",
    "stsf.heuristics.stsf:STSFFixed",
    "STSF: ordering evolution for a fixed number of iterations (--iterations K)",
)
register(
    "milp",
    "stsf.milp.pyomo_highs:MILPPlanner",
    "disjunctive MILP in Pyomo, solved by HiGHS (exact)",
    requires=("pyomo", "highspy"),
)
register(
    "cpsat",
    "stsf.milp.cpsat:CPSATPlanner",
    "the same disjunctive model in OR-Tools CP-SAT (exact, integer ticks)",
    requires=("ortools",),
)
