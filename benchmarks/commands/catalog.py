"""Every `stsf` command: its module in this package and its one-line help (`stsf --help`
reads this alone, so that it imports no command module)."""

from __future__ import annotations

# name -> (module in this package, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "generate": ("generate", "generate an instance (stsf-instance/1)"),
    "solve": ("solve", "solve an instance with one planner"),
    "verify": ("verify", "verify a solution in continuous time"),
    "planners": ("planners", "list planners, whether each back end is installed, and plugins"),
    "import": ("imports", "import instances from other formats (movingai, mapf-plan, skybrush)"),
    "export": (
        "export",
        "export a solution to other formats (skybrush: a zipped-CSV show; dependencies: the "
        "plan's dependency graph)",
    ),
    "simulate": (
        "simulate",
        "execute a plan under delays (policies clock, dependencies, reorder), verified",
    ),
    "show": ("show", "plan a whole drone show from a storyboard; write one zipped-CSV show"),
    "bench": (
        "bench",
        "run a benchmark sweep: planners x instances, rows to CSV + JSONL (resumable)",
    ),
    "report": ("report", "figures (Fig. 5, Fig. 1, performance profiles) and a summary table"),
    "animate": ("animate", "animate a solution (GIF)"),
    "diagram": ("diagram", "coordination diagram of two robots of a solution"),
    "demo": ("demo", "the default job: compare every planner on a small suite"),
    "baseline": (
        "baseline",
        "check plans against the recorded reference R_A (or --refresh them)",
    ),
    "bench-core": ("bench_core", "benchmark conflict-model construction (paper family)"),
    "bench-stsf": ("bench_stsf", "STSF speed and quality figures (issue 3)"),
    "bench-exact": ("bench_exact", "benchmark the exact planners (milp, cpsat)"),
    "bench-import": (
        "bench_import",
        "benchmark MovingAI map import (both path modes), optionally solve",
    ),
    "bench-scale": (
        "bench_scale",
        "the default pipeline at 1,000-10,000 robots on large maps against LaCAM3 (peak memory)",
    ),
    "bench-robust": (
        "bench_robust",
        "robustness to delays: plans executed under holds per policy, rows to CSV (resumable)",
    ),
    "bench-rt": (
        "bench_rt",
        "oracle regret of the rt stopping rule: each planner with stop=rt and stop=limit",
    ),
}
