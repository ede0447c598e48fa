"""Held-out MovingAI maps against LaCAM3 (issue 14): maps that are not in ../shared/, start/goal
pairs written here (random distinct starts and distinct goals in the map's largest 4-connected
region, seeded, MovingAI `version 1` format; row k of the file is agent k, the first N are an
N-agent instance). Per map and N: LaCAM3 on the pairs (`main -m MAP -i SCEN -N N -t 10`, the
settings of ../shared/peers), then the documented default pipeline and the independent checker:

    stsf import movingai MAP --scen SCEN --agents N -o inst.json
    stsf solve inst.json --planner stsf-lns -o sol.json
    stsf verify inst.json sol.json
    python examples/analysis/check_map_plan.py MAP SCEN inst.json sol.json

    python examples/analysis/heldout_maps.py LACAM3_BINARY MAP_DIR OUT_DIR [--agents 40,100,200,400]
        [--seed 1] [--timeout 900] [--keep-lacam | --lacam-csv FILE] MAP_NAME ...

Writes OUT_DIR/heldout-maps.csv, one row a (map, N) (resumable: rows already there are kept).
`import_s` is the import's own time as `stsf import` reports it (reading the files, path
choice, checks: the `import_time` of `stsf bench`); `import_wall_s` adds interpreter start and
writing the instance, which the timing protocol leaves out (DESIGN §10).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import subprocess
import sys
import time
from pathlib import Path

from stsf.benchmarks.instances.movingai import pair_scenario, read_map

HERE = Path(__file__).resolve().parent
STSF = str(Path(sys.executable).parent / "stsf")
CHECKER = str(HERE / "check_map_plan.py")
COLUMNS = [
    "map",
    "scen",
    "agents",
    "lacam_solved",
    "lacam_makespan",
    "import_s",
    "import_wall_s",
    "import_rc",
    "acyclic",
    "status",
    "ra",
    "rc",
    "verify_rc",
    "checker_rc",
    "checker_line",
]


def write_pairs(map_path: Path, out: Path, count: int, seed: int) -> int:
    """Random pairs in the largest 4-connected free region (the toolkit's `pair_scenario`);
    returns how many were written."""
    grid = read_map(map_path)
    count = min(count, int(grid.free.sum()))
    out.write_text(pair_scenario(grid, count, seed))
    return count


def run(cmd: list[str], timeout: float) -> tuple[int, str, float]:
    began = time.perf_counter()
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        return done.returncode, done.stdout + done.stderr, time.perf_counter() - began
    except subprocess.TimeoutExpired:
        return -9, "killed (timeout)", time.perf_counter() - began


def lacam_row(lacam: str, map_path: Path, scen: Path, n: int, work: Path, keep: bool) -> dict:
    """LaCAM3's solved flag and makespan on the first n pairs (its result file in `work`)."""
    result = work / f"{map_path.stem}-n{n}.lacam.txt"
    if not (keep and result.exists()):
        command = [lacam, "-m", str(map_path), "-i", str(scen), "-N", str(n), "-t", "10"]
        run([*command, "-o", str(result)], 60)
    text = result.read_text() if result.exists() else ""
    solved = re.search(r"^solved=(\d)", text, re.M)
    makespan = re.search(r"^makespan=(\d+)", text, re.M)
    return {
        "lacam_solved": solved.group(1) if solved else "",
        "lacam_makespan": makespan.group(1) if makespan else "",
    }


def last_line(text: str) -> str:
    """The last non-blank line of a command's output ("" if none)."""
    lines = text.strip().splitlines()
    return lines[-1] if lines else ""


def one_row(map_path: Path, scen: Path, n: int, work: Path, timeout: float, lacam: dict) -> dict:
    row = {"map": map_path.name, "scen": scen.name, "agents": n, **lacam}
    inst, sol = work / f"{map_path.stem}-n{n}.json", work / f"{map_path.stem}-n{n}.sol.json"
    cmd = [STSF, "import", "movingai", str(map_path), "--scen", str(scen), "--agents", str(n)]
    code, out, seconds = run([*cmd, "-o", str(inst)], timeout)
    row["import_wall_s"], row["import_rc"] = f"{seconds:.2f}", code
    reported = re.search(r", (\d+(?:\.\d+)?) s$", last_line(out))  # "wrote ..., 0.18 s"
    row["import_s"] = reported.group(1) if reported else ""
    row["acyclic"] = "CYCLE" not in out
    if code != 0:
        return {**row, "status": "import failed"}
    code, out, _ = run([STSF, "solve", str(inst), "--planner", "stsf-lns", "-o", str(sol)], timeout)
    if code == -9 or not sol.exists():
        return {**row, "status": "killed" if code == -9 else f"no solution file (exit {code})"}
    solution = json.loads(sol.read_text())
    row.update(status=solution["status"], ra=solution.get("actuation_time"))
    row["rc"] = solution.get("computation_time")
    if solution.get("actuation_time") is None:
        return row
    row["verify_rc"] = run([STSF, "verify", str(inst), str(sol)], timeout)[0]
    code, out, _ = run(
        [sys.executable, CHECKER, str(map_path), str(scen), str(inst), str(sol)], timeout
    )
    return {**row, "checker_rc": code, "checker_line": last_line(out)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("lacam")
    parser.add_argument("map_dir", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("maps", nargs="+")
    parser.add_argument("--agents", default="40,100,200,400")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--timeout", type=float, default=900.0)
    parser.add_argument(
        "--keep-lacam",
        action="store_true",
        help="reuse LaCAM3's result files already in OUT_DIR (rows re-run after a change)",
    )
    parser.add_argument(
        "--lacam-csv",
        type=Path,
        help="take LaCAM3's solved flag and makespan from an earlier heldout-maps.csv of the "
        "same pairs instead of running it (rows re-run after a change; LACAM3_BINARY unused)",
    )
    args = parser.parse_args()
    earlier = {}
    if args.lacam_csv is not None:
        for r in csv.DictReader(args.lacam_csv.open()):
            earlier[(r["map"], int(r["agents"]))] = {
                "lacam_solved": r["lacam_solved"],
                "lacam_makespan": r["lacam_makespan"],
            }
    args.out.mkdir(parents=True, exist_ok=True)
    table = args.out / "heldout-maps.csv"
    done = set()
    if table.exists():
        done = {(r["map"], int(r["agents"])) for r in csv.DictReader(table.open())}
    counts = [int(x) for x in args.agents.split(",")]
    with table.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        if not done:
            writer.writeheader()
        for name in args.maps:
            map_path = args.map_dir / f"{name}.map"
            scen = args.out / f"{name}-pairs-{args.seed}.scen"
            available = write_pairs(map_path, scen, max(counts), args.seed)
            for n in counts:
                if n > available or (map_path.name, n) in done:
                    continue
                if args.lacam_csv is not None:
                    if (map_path.name, n) not in earlier:
                        continue  # no LaCAM3 figure to compare with
                    lacam = earlier[(map_path.name, n)]
                else:
                    lacam = lacam_row(args.lacam, map_path, scen, n, args.out, args.keep_lacam)
                row = one_row(map_path, scen, n, args.out, args.timeout, lacam)
                writer.writerow(row)
                handle.flush()
                print(", ".join(f"{k}={row.get(k, '')}" for k in COLUMNS[:11]), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
