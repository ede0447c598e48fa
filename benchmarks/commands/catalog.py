"""Every `stsf` command: its module in this package and its one-line help (`stsf --help`
reads this alone, so that it imports no command module)."""

from __future__ import annotations

# name -> one-line help; a command's module is named after it (bench-core: bench_core.py)
HELP: dict[str, str] = {
    "generate": "generate an instance (stsf-instance/1)",
    "solve": "solve an instance with one planner",
    "verify": "verify a solution in continuous time",
    "planners": "list planners, whether each back end is installed, and plugins",
    "import": "import instances from other formats (movingai, mapf-plan, skybrush)",
    "export": (
        "export a solution to other formats (skybrush: a zipped-CSV show; dependencies: the plan's "
        "dependency graph)"
    ),
    "simulate": "execute a plan under delays (policies clock, dependencies, reorder), verified",
    "show": "plan a whole drone show from a storyboard; write one zipped-CSV show",
    "bench": "run a benchmark sweep: planners x instances, rows to CSV + JSONL (resumable)",
    "report": "figures (Fig. 5, Fig. 1, performance profiles) and a summary table",
    "animate": "animate a solution (GIF)",
    "diagram": "coordination diagram of two robots of a solution",
    "demo": "the default job: compare every planner on a small suite",
    "baseline": "check plans against the recorded reference R_A (or --refresh them)",
    "bench-core": "benchmark conflict-model construction (paper family)",
    "bench-stsf": "STSF speed and quality figures (issue 3)",
    "bench-exact": "benchmark the exact planners (milp, cpsat)",
    "bench-import": "benchmark MovingAI map import (both path modes), optionally solve",
    "bench-scale": (
        "the default pipeline at 1,000-10,000 robots on large maps against LaCAM3 (peak memory)"
    ),
    "bench-robust": (
        "robustness to delays: plans executed under holds per policy, rows to CSV (resumable)"
    ),
    "bench-rt": "oracle regret of the rt stopping rule: each planner with stop=rt and stop=limit",
}
# the commands whose name is no module name
MODULES = {"import": "imports"}

# name -> (module in this package, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    name: (MODULES.get(name, name.replace("-", "_")), line) for name, line in HELP.items()
}
