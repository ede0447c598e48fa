"""Plan, then verify: the one service every command and benchmark runs a planner through.

`run_and_verify(planner, instance)` calls `plan()` (R_C, DESIGN §10), verifies the plan in
continuous time (§11) and returns a `RunRecord`: the result, its verification, and what a
report of the run needs (status, halt reason, options in effect, solver versions, phases with
their R_C and R_A). R_A and R_T are the verified ones: a plan that fails verification has none.
"""

from __future__ import annotations

import functools
import importlib.metadata
import platform
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .base import PhaseRecord, Planner, PlanResult, Solution, Status, response_time
from .instance import Instance
from .trajectory import Trajectory
from .verify import VerificationReport, verify

# Packages whose versions a run record names (the solvers and the numerical stack).
VERSIONED_PACKAGES = ("numpy", "scipy", "shapely", "numba", "pyomo", "highspy", "ortools")


@functools.cache
def solver_versions() -> dict[str, str | None]:
    """Python's version and those of `VERSIONED_PACKAGES` (None: not installed)."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in VERSIONED_PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return versions


@dataclass
class RunRecord:
    """One planner run on one instance, verified."""

    instance: Instance
    planner: str  # the name the run is reported under
    options: dict[str, Any]  # the planner's parameters in effect (`Planner.get_params`)
    result: PlanResult
    report: VerificationReport | None  # None: no plan, or verification was not asked for
    verifier_error: str = ""  # the verifier could not read the plan (then it is not valid)
    solver_versions: dict[str, str | None] = field(default_factory=solver_versions)

    @property
    def status(self) -> Status:
        return self.result.status

    @property
    def halt(self) -> str:
        """Why the run ended: the planner's own halt reason, else its termination."""
        halt = self.result.stats.get("halt")
        return str(getattr(halt, "value", halt) or self.result.termination.value)

    @property
    def valid(self) -> bool:
        return self.report is not None and self.report.valid and not self.verifier_error

    @property
    def errors(self) -> list[str]:
        if self.verifier_error:
            return [self.verifier_error]
        return [] if self.report is None else list(self.report.errors)

    @property
    def computation_time(self) -> float | None:
        return self.result.computation_time

    @property
    def actuation_time(self) -> float | None:
        """The verified R_A (None without a valid plan)."""
        return self.report.actuation_time if self.valid and self.report is not None else None

    @property
    def response_time(self) -> float | None:
        return response_time(self.computation_time, self.actuation_time)

    @property
    def lower_bound(self) -> float | None:
        return self.result.lower_bound

    @property
    def gap(self) -> float | None:
        """(R_A - bound) / R_A of a valid plan with a bound (rounding below 0 read as 0)."""
        ra, bound = self.actuation_time, self.lower_bound
        if ra is None or bound is None or not ra > 0:
            return None
        gap = (ra - bound) / ra
        return 0.0 if -1e-9 < gap < 0 else gap

    @property
    def min_separation(self) -> float | None:
        return None if self.report is None else self.report.min_separation

    @property
    def phases(self) -> list[PhaseRecord]:
        return list(self.result.phases)

    def solution(self) -> Solution:
        """The plan in the solution format (DESIGN §4), under the run's planner name."""
        return self.result.to_solution(self.instance, self.planner)


def run_and_verify(
    planner: Planner,
    instance: Instance,
    *,
    name: str | None = None,
    hint: Solution | Sequence[Trajectory] | None = None,
    check: bool = True,
) -> RunRecord:
    """Plan `instance` with `planner` and verify the plan (`check=False`: trust it). `name` is
    the run's planner name (default: the planner's registry name)."""
    label = name or planner.name or type(planner).__name__
    result = planner.plan(instance, hint=hint)
    record = RunRecord(instance, label, planner.get_params(), result, None)
    if check and result.status.has_plan:
        try:
            record.report = verify(instance, result.to_solution(instance, label))
        except Exception as exc:  # a plan the verifier cannot read is not a valid plan
            traceback.print_exc()
            record.verifier_error = f"the verifier raised {type(exc).__name__}: {exc}"
    return record
