"""LaCAM3's own plans on the rows of a reference table, imported and executed (issue 14).

Per row of a LaCAM3 results file (`../shared/peers/lacam3-shared-maps.csv`: map, scen, agents):
LaCAM3 on the row's first N agents (`main -m MAP -i SCEN -N N -t T`; scenarios in the plain
format are handed to it converted to `version 1`, same agents, same order; a row without a plan
at T is tried once more at --retry-time-limit), then

    stsf import mapf-plan MAP PLAN --scen SCEN -o inst.json --solution exec.json [--execution E]

and the executed plan's R_A against the plan's makespan.

    python examples/analysis/lacam3_plans.py LACAM3_BINARY MAP_DIR REFERENCE_CSV OUT_DIR
        [--time-limit 3] [--retry-time-limit 10] [--execution auto|lockstep|orders]

Writes OUT_DIR/lacam3-plans.csv, one row per reference row (resumable: rows already there are
kept), and prints the share of plans executed.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import subprocess
import sys
from pathlib import Path

from stsf.benchmarks.instances.movingai import read_map, read_scenario

STSF = str(Path(sys.executable).parent / "stsf")
COLUMNS = ["map", "scen", "agents", "lacam_makespan", "exit", "execution", "R_A", "R_C", "message"]


def official_scenario(scen: Path, map_path: Path, out: Path) -> Path:
    """`scen` itself in the `version 1` format, else a copy converted to it in `out`."""
    scenario = read_scenario(scen)
    if scenario.format == "official":
        return scen
    grid = read_map(map_path)
    lines = ["version 1"]
    for agent in scenario.agents:
        (sx, sy), (gx, gy) = agent.start, agent.goal
        row = [0, map_path.name, grid.width, grid.height, sx, sy, gx, gy, 0]
        lines.append("\t".join(map(str, row)))
    target = out / f"{scen.stem}.v1.scen"
    target.write_text("\n".join(lines) + "\n")
    return target


def lacam_plan(lacam: str, map_path: Path, scen: Path, n: int, seconds: float, out: Path) -> int:
    """Run LaCAM3 into `out`; its makespan (0: no plan)."""
    command = [lacam, "-m", str(map_path), "-i", str(scen), "-N", str(n), "-t", f"{seconds:g}"]
    subprocess.run([*command, "-o", str(out)], capture_output=True, timeout=seconds + 120)
    text = out.read_text() if out.exists() else ""
    found = re.search(r"^makespan=(\d+)", text, re.M)
    return int(found.group(1)) if found else 0


def one_row(args: argparse.Namespace, ref: dict) -> dict:
    map_path, scen = args.map_dir / ref["map"], args.map_dir / ref["scen"]
    n = int(ref["agents"])
    plan = args.out / f"{Path(ref['scen']).stem}-n{n}.txt"
    given = official_scenario(scen, map_path, args.out)
    for seconds in (args.time_limit, args.retry_time_limit):
        makespan = lacam_plan(args.lacam, map_path, given, n, seconds, plan)
        if makespan > 0:
            break
    row = {"map": ref["map"], "scen": ref["scen"], "agents": n, "lacam_makespan": makespan}
    if makespan == 0:
        return {**row, "exit": "", "message": "LaCAM3 found no plan"}
    inst, sol = args.out / f"{plan.stem}.json", args.out / f"{plan.stem}.exec.json"
    command = [STSF, "import", "mapf-plan", str(map_path), str(plan), "--scen", str(scen)]
    command += ["-o", str(inst), "--solution", str(sol), "--execution", args.execution]
    done = subprocess.run(command, capture_output=True, text=True)
    row["exit"] = done.returncode
    row["message"] = (done.stderr.strip().splitlines() or [""])[-1][:300]
    if done.returncode == 0:
        solution = json.loads(sol.read_text())
        row["execution"] = solution["stats"]["execution"]
        row["R_A"] = solution["actuation_time"]
        row["R_C"] = solution["computation_time"]
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("lacam")
    parser.add_argument("map_dir", type=Path)
    parser.add_argument("reference", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--time-limit", type=float, default=3.0)
    parser.add_argument("--retry-time-limit", type=float, default=10.0)
    parser.add_argument("--execution", default="auto", choices=("auto", "lockstep", "orders"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    table = args.out / "lacam3-plans.csv"
    done = set()
    if table.exists():
        done = {(r["map"], r["scen"], r["agents"]) for r in csv.DictReader(table.open())}
    with table.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        if not done:
            writer.writeheader()
        for ref in csv.DictReader(args.reference.open()):
            if (ref["map"], ref["scen"], ref["agents"]) in done:
                continue
            row = one_row(args, ref)
            writer.writerow(row)
            handle.flush()
            print(", ".join(f"{k}={row.get(k, '')}" for k in COLUMNS[:8]), flush=True)
    rows = list(csv.DictReader(table.open()))
    executed = [r for r in rows if r["exit"] == "0"]
    over = [float(r["R_A"]) - float(r["lacam_makespan"]) for r in executed]
    print(
        f"{len(executed)} of {len(rows)} plans executed; R_A - makespan "
        f"{min(over, default=0):.3f}-{max(over, default=0):.3f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
