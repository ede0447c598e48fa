"""`stsf bench-import`: MovingAI map import in both path modes, and optionally a planner on it.

For every `.map` in a directory (default: the maps vendored in `stsf.benchmarks`, data/maps/),
its scenarios `<map>-random-K.scen` for K in `--scenarios` (as far as the files exist; a map
without any scenario file gets seeded random pairs, seeds K), and every N of `--robots` that
the scenario (or the map) allows: import with `avoid-endpoints` and with `shortest`, and report
per map and N the instances, how many are acyclic (sequentially feasible) in each mode, the
median and max of path length / shortest path length over all agents (avoid-endpoints), and the
import time (avoid-endpoints; single process, numba kernels compiled before the clock starts).
With `--solve PLANNER`, every acyclic avoid-endpoints instance is also planned, the plan
verified, and the solution size reported: knots, and bytes of the compact solution JSON.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from ...paths.grid import GridPlanner
from ..argtypes import int_ranges, positive_float, positive_ints
from ..errors import UsageError
from ..instances.mapimport import import_movingai
from ..instances.movingai import VENDORED_DIR, read_map, read_scenario
from ..table import format_table
from .common import parser_for

MODES = ("avoid-endpoints", "shortest")


def add_command(sub) -> None:
    p = parser_for(sub, "bench-import")
    p.add_argument(
        "--maps",
        metavar="DIR",
        default=str(VENDORED_DIR),
        help="directory of .map files and their <map>-random-K.scen scenarios "
        "(default: the vendored maps)",
    )
    p.add_argument(
        "--scenarios", type=int_ranges, default="1-5", help="scenario numbers K (default 1-5)"
    )
    p.add_argument("--robots", type=positive_ints, default="25,50,100,200", help="agent counts N")
    p.add_argument("--solve", metavar="PLANNER", help="also plan every acyclic instance")
    p.add_argument("--time-limit", type=positive_float, metavar="S", help="planner time limit")
    p.add_argument("--csv", metavar="FILE", help="write the per-instance rows to FILE")
    p.set_defaults(func=run_bench_import)


def _warm_up() -> None:
    """Compile (or load) the A* kernel outside the timed imports."""
    planner = GridPlanner(np.ones((3, 3), dtype=bool))
    planner.search(0, 8)
    from ...paths.planning import plan_paths

    plan_paths(planner, np.array([0, 2]), np.array([8, 6]), np.array([0.3, 0.3]))


def _jobs(maps_dir: Path, scenarios: list[int], robots: list[int]):
    """(map path, scenario path or None, seed, N) for every instance of the sweep."""
    maps = sorted(maps_dir.glob("*.map"), key=lambda p: p.name.lower())
    if not maps:
        raise UsageError(f"bench-import: {maps_dir}: no .map files")
    for map_path in maps:
        grid = read_map(map_path)
        scen_files = [maps_dir / f"{map_path.stem}-random-{k}.scen" for k in scenarios]
        existing = [(k, p) for k, p in zip(scenarios, scen_files, strict=True) if p.is_file()]
        any_scenario = any(maps_dir.glob(f"{map_path.stem}-random-*.scen"))
        if any_scenario:
            for k, scen in existing:
                size = len(read_scenario(scen))
                for n in robots:
                    if n <= size:
                        yield map_path, scen, k, n
        else:
            labels = GridPlanner(grid.free).components()
            capacity = int((np.bincount(labels[labels >= 0]) // 2).sum())
            for k in scenarios:
                for n in robots:
                    if n <= capacity:
                        yield map_path, None, k, n


def _solve(name: str, options: dict, instance) -> dict:
    from ...planners.registry import make_planner
    from ...planners.run import run_and_verify

    record = run_and_verify(make_planner(name, **options), instance, name=name)
    solution = record.solution()
    row: dict = {"status": solution.status.value, "valid": record.valid}
    if solution.status.has_plan:
        if not record.valid:
            row["error"] = record.errors[0] if record.errors else "no actuation time"
        row["knots"] = sum(len(t.knots) for t in solution.trajectories)
        row["bytes"] = len(json.dumps(solution.to_dict(), separators=(",", ":")))
        row["R_A"] = solution.actuation_time
        row["R_C"] = solution.computation_time
        row["static_bound"] = instance.static_bound()
    elif record.result.message:
        row["error"] = record.result.message
    return row


def run_bench_import(args: argparse.Namespace) -> int:
    maps_dir = Path(args.maps)
    if not maps_dir.is_dir():
        raise UsageError(f"bench-import: --maps {maps_dir}: not a directory")
    if args.csv and Path(args.csv).is_dir():
        raise UsageError(f"{args.csv}: is a directory")
    options: dict = {}
    if args.solve:
        from ...planners.registry import PlannerUnavailable, installed_spec

        try:
            installed_spec(args.solve)
        except PlannerUnavailable as exc:
            raise UsageError(f"bench-import: {exc}") from None
        if args.time_limit is not None:
            options["time_limit"] = args.time_limit
    jobs = list(_jobs(maps_dir, args.scenarios, args.robots))
    if not jobs:
        raise UsageError(f"bench-import: {maps_dir}: no instance to import with these flags")
    _warm_up()
    rows: list[dict] = []
    ratios: dict[tuple[str, int], list[np.ndarray]] = {}
    t_start = time.perf_counter()
    for map_path, scen, k, n in jobs:
        for mode in MODES:
            imp = import_movingai(map_path, scen, agents=n, seed=k, paths=mode)
            ratio = imp.path_lengths / imp.shortest_lengths
            row = {
                "map": map_path.stem,
                "scenario": scen.name if scen else "",
                "seed": k,
                "robots": n,
                "paths": mode,
                "instance": imp.instance.name,
                "acyclic": imp.acyclic,
                "cycle_robots": len(imp.cycle_robots),
                "repair_rounds": imp.repair_rounds,
                "rerouted": len(imp.instance.meta["rerouted_robots"]),
                "ratio_median": float(np.median(ratio)),
                "ratio_max": float(ratio.max()),
                "length_ratio": float(imp.path_lengths.sum() / imp.shortest_lengths.sum()),
                "vertices": int(sum(len(r.path) for r in imp.instance.robots)),
                "import_s": imp.seconds,
            }
            if mode == "avoid-endpoints":
                ratios.setdefault((map_path.stem, n), []).append(ratio)
                if args.solve and imp.acyclic:
                    row.update(_solve(args.solve, options, imp.instance))
            rows.append(row)
            print(
                f"{imp.instance.name}: {'acyclic' if imp.acyclic else 'cycle'}, "
                f"{imp.seconds:.2f} s" + (f", {row['status']}" if "status" in row else ""),
                file=sys.stderr,
                flush=True,
            )
    _print_tables(rows, ratios, args.solve)
    print(f"{len(rows)} imports in {time.perf_counter() - t_start:.1f} s", file=sys.stderr)
    if args.csv:
        _write_csv(rows, args.csv)
    return 0


def _print_tables(rows: list[dict], ratios: dict, solve: str | None) -> None:
    groups: dict[tuple[str, int], dict[str, list[dict]]] = {}
    for row in rows:
        groups.setdefault((row["map"], row["robots"]), {}).setdefault(row["paths"], []).append(row)
    header = [
        "map",
        "N",
        "instances",
        "acyclic avoid",
        "acyclic shortest",
        "ratio median",
        "ratio max",
        "import median [s]",
        "import max [s]",
    ]
    if solve:
        header += [f"{solve} valid", "R_A / bound", "knots median", "bytes median"]
    table = []
    for (map_name, n), by_mode in groups.items():
        avoid, short = by_mode["avoid-endpoints"], by_mode["shortest"]
        pooled = np.concatenate(ratios[(map_name, n)])
        times = [r["import_s"] for r in avoid]
        line = [
            map_name,
            n,
            len(avoid),
            f"{sum(r['acyclic'] for r in avoid)}/{len(avoid)}",
            f"{sum(r['acyclic'] for r in short)}/{len(short)}",
            f"{np.median(pooled):.4f}",
            f"{pooled.max():.3f}",
            f"{statistics.median(times):.3f}",
            f"{max(times):.3f}",
        ]
        if solve:
            solved = [r for r in avoid if "status" in r]
            valid = [r for r in solved if r["valid"]]
            gaps = [r["R_A"] / r["static_bound"] for r in valid]
            line += [
                f"{len(valid)}/{len(solved)}",
                f"{statistics.median(gaps):.3f}" if gaps else "-",
                f"{statistics.median(r['knots'] for r in valid):.0f}" if valid else "-",
                f"{statistics.median(r['bytes'] for r in valid):.0f}" if valid else "-",
            ]
        table.append(line)
    print(format_table(header, table))
    avoid = [r for r in rows if r["paths"] == "avoid-endpoints"]
    short = [r for r in rows if r["paths"] == "shortest"]
    pooled = np.concatenate([a for v in ratios.values() for a in v])
    n_acyc = sum(r["acyclic"] for r in avoid)
    s_acyc = sum(r["acyclic"] for r in short)
    print(
        f"\noverall: {len(avoid)} instances; acyclic with avoid-endpoints {n_acyc}/{len(avoid)} "
        f"({100 * n_acyc / len(avoid):.1f} %), with shortest {s_acyc}/{len(short)} "
        f"({100 * s_acyc / len(short):.1f} %); path length / shortest over "
        f"{len(pooled)} agents: median {np.median(pooled):.4f}, "
        f"mean {pooled.mean():.4f}, max {pooled.max():.3f}"
    )
    if solve:
        solved = [r for r in avoid if "status" in r]
        valid = sum(bool(r["valid"]) for r in solved)
        print(f"{solve}: {valid}/{len(solved)} acyclic instances solved with a valid plan")


def _write_csv(rows: list[dict], target: str) -> None:
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    path = Path(target)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for row in rows:
            writer.writerow(
                {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}
            )
    tmp.replace(path)
    print(f"wrote {target}: {len(rows)} rows", file=sys.stderr)
