"""`stsf demo`: generate a `paper` instance, solve it with every installed planner, verify, tabulate."""

from __future__ import annotations

import argparse

from planners.registry import get_spec, make_planner, planner_names
from planners.verify import verify

from .generate import generate
from .table import format_table


def run_demo(args: argparse.Namespace) -> int:
    instance = generate("paper", args.robots, args.seed)
    print(
        f"instance {instance.name}: {instance.n} robots, static lower bound "
        f"{instance.static_lower_bound():.1f} s"
    )
    rows = []
    for name in planner_names():
        spec = get_spec(name)
        if not spec.is_installed():
            rows.append([name, "not installed", "", "", "", "", ""])
            continue
        options = {"time_limit": args.time_limit} if name != "sequential" else {}
        result = make_planner(name, **options).plan(instance)
        solution = result.to_solution(instance, name)
        valid = verify(instance, solution).valid if solution.status.has_plan else False
        rows.append(
            [
                name,
                solution.status.value,
                "yes" if valid else "no",
                _num(solution.computation_time, 3),
                _num(solution.actuation_time, 1),
                _num(solution.response_time, 1),
                _num(solution.lower_bound, 1),
            ]
        )
    print(
        format_table(
            ["planner", "status", "valid", "R_C [s]", "R_A [s]", "R_T [s]", "bound [s]"], rows
        )
    )
    return 0


def _num(value: float | None, digits: int) -> str:
    return "" if value is None else f"{value:.{digits}f}"
