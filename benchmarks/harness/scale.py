"""The scale benchmark (`stsf bench-scale`): the default pipeline at 1,000 to 10,000 robots on
large maps, each step a process of its own, timed whole with its peak memory, next to LaCAM3 on
the same start/goal pairs.

Per map and N (the first N rows of a seeded pair scenario, `movingai.pair_scenario`):

    stsf import movingai MAP --scen SCEN --agents N -o inst.json      (its own import time)
    stsf solve inst.json --planner stsf-lns -o sol.json --no-verify    (its R_C, R_A)
    stsf verify inst.json sol.json                                     (every plan)
    main -m MAP -i SCEN -N N -t T -o result.txt                        (LaCAM3, T = 10 s,
                                                                        then 60 s if unsolved)

Peak memory is each process's maximum resident set (`os.wait4`'s rusage: GNU time's figure).
R_T is import + R_C + R_A (the file I/O and interpreter start of the commands left out, as the
timing protocol of DESIGN §10 leaves them out); LaCAM3's R_T is its wall time + makespan + 1 s
(its plan executed in lockstep arrives one second after its makespan). Rows are appended to a
CSV as they finish; a row already there is not run again.
"""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..instances.movingai import pair_scenario, read_map

COLUMNS = [
    "map",
    "agents",
    "seed",
    "import_s",
    "import_wall_s",
    "import_peak_mb",
    "status",
    "start",
    "rc",
    "ra",
    "solve_wall_s",
    "solve_peak_mb",
    "verified",
    "verify_wall_s",
    "verify_peak_mb",
    "rt",
    "peak_mb",
    "lacam_limit_s",
    "lacam_solved",
    "lacam_makespan",
    "lacam_wall_s",
    "lacam_peak_mb",
    "lacam_rt",
    "ra_ratio",
    "rt_ratio",
]


@dataclass
class Measured:
    """One process: its exit code, output, wall time and peak resident memory."""

    code: int
    output: str
    wall: float
    peak_mb: float


# Waits for the command with os.wait4, which gives that one child's maximum resident set (the
# figure GNU time prints), and reports it on stderr.
WRAPPER = (
    "import os, sys, subprocess\n"
    "p = subprocess.Popen(sys.argv[1:])\n"
    "_, status, usage = os.wait4(p.pid, 0)\n"
    "print(f'peak_kb={usage.ru_maxrss}', file=sys.stderr)\n"
    "sys.exit(os.waitstatus_to_exitcode(status))\n"
)


def measured(command: list[str], timeout: float) -> Measured:
    """Run `command` (output captured) with its wall time and peak memory; killed after
    `timeout` seconds (exit code -9)."""
    began = time.perf_counter()
    with subprocess.Popen(
        [sys.executable, "-c", WRAPPER, *command],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # a timeout kills the command with its wrapper
    ) as proc:
        try:
            output, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            output, _ = proc.communicate()
            return Measured(-9, output + "\nkilled (timeout)", time.perf_counter() - began, 0.0)
    found = re.findall(r"^peak_kb=(\d+)$", output, re.M)
    peak = int(found[-1]) / 1024 if found else 0.0
    output = re.sub(r"^peak_kb=\d+\n?", "", output, flags=re.M)
    return Measured(proc.returncode, output, time.perf_counter() - began, peak)


def lacam(binary: str, map_path: Path, scen: Path, n: int, limits, out: Path) -> dict:
    """LaCAM3 on the first n pairs: the first time limit that solves them (its row fields)."""
    row: dict = {}
    for limit in limits:
        result_file = out / f"lacam-n{n}-t{limit:g}.txt"
        command = [binary, "-m", str(map_path), "-i", str(scen), "-N", str(n)]
        run = measured([*command, "-t", f"{limit:g}", "-o", str(result_file)], 10 * limit + 120)
        text = result_file.read_text() if result_file.exists() else ""
        solved = re.search(r"^solved=(\d)", text, re.M)
        makespan = re.search(r"^makespan=(\d+)", text, re.M)
        # an unsolved run writes makespan=0: no makespan
        steps = int(makespan.group(1)) if solved and int(solved.group(1)) and makespan else None
        row = {
            "lacam_limit_s": limit,
            "lacam_solved": int(steps is not None),
            "lacam_makespan": "" if steps is None else steps,
            "lacam_wall_s": round(run.wall, 3),
            "lacam_peak_mb": round(run.peak_mb, 1),
        }
        if steps is not None:
            row["lacam_rt"] = round(run.wall + steps + 1.0, 3)
            break
    return row


def pipeline(stsf: str, map_path: Path, scen: Path, n: int, out: Path, timeout: float) -> dict:
    """Import, solve (stsf-lns, defaults) and verify, each a process (module docstring)."""
    inst, sol = out / f"inst-n{n}.json", out / f"sol-n{n}.json"
    row: dict = {}
    run = measured(
        [
            stsf,
            "import",
            "movingai",
            str(map_path),
            "--scen",
            str(scen),
            "--agents",
            str(n),
            "-o",
            str(inst),
        ],
        timeout,
    )
    reported = re.search(
        r", (\d+(?:\.\d+)?) s$", run.output.strip().splitlines()[-1] if run.output.strip() else ""
    )
    row.update(import_wall_s=round(run.wall, 3), import_peak_mb=round(run.peak_mb, 1))
    row["import_s"] = float(reported.group(1)) if reported else ""
    if run.code != 0:
        return {**row, "status": f"import failed (exit {run.code})"}
    run = measured(
        [stsf, "solve", str(inst), "--planner", "stsf-lns", "-o", str(sol), "--no-verify"], timeout
    )
    row.update(solve_wall_s=round(run.wall, 3), solve_peak_mb=round(run.peak_mb, 1))
    if run.code != 0 or not sol.exists():
        return {**row, "status": f"no solution (exit {run.code}): {_last_line(run.output)}"}
    solution = json.loads(sol.read_text())
    row.update(
        status=solution["status"],
        start=solution.get("stats", {}).get("start", ""),
        rc=solution.get("computation_time"),
        ra=solution.get("actuation_time"),
    )
    run = measured([stsf, "verify", str(inst), str(sol)], timeout)
    row.update(
        verified=run.code == 0,
        verify_wall_s=round(run.wall, 3),
        verify_peak_mb=round(run.peak_mb, 1),
    )
    if row["ra"] is not None and row["import_s"] != "":
        row["rt"] = round(row["import_s"] + row["rc"] + row["ra"], 3)
    row["peak_mb"] = max(row["import_peak_mb"], row["solve_peak_mb"])
    return row


def _last_line(text: str) -> str:
    lines = text.strip().splitlines()
    return lines[-1] if lines else ""


def ratios(row: dict) -> dict:
    """R_A / LaCAM3's makespan and R_T / LaCAM3's R_T, where both exist."""
    out = {}
    if row.get("ra") not in (None, "") and row.get("lacam_makespan") not in (None, ""):
        out["ra_ratio"] = round(float(row["ra"]) / float(row["lacam_makespan"]), 4)
    if row.get("rt") not in (None, "") and row.get("lacam_rt") not in (None, ""):
        out["rt_ratio"] = round(float(row["rt"]) / float(row["lacam_rt"]), 4)
    return out


def bench_scale(
    stsf: str,
    maps: list[Path],
    counts: list[int],
    table: Path,
    work: Path,
    seed: int = 1,
    lacam_binary: str | None = None,
    lacam_limits: tuple[float, ...] = (10.0, 60.0),
    timeout: float = 1800.0,
) -> list[dict]:
    """Every (map, N) not yet in `table` (module docstring); returns the rows it ran."""
    done = set()
    if table.exists():
        done = {(r["map"], int(r["agents"])) for r in csv.DictReader(table.open())}
    table.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    with table.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        if not done:
            writer.writeheader()
        for map_path in maps:
            grid = read_map(map_path)
            out = work / map_path.stem
            out.mkdir(parents=True, exist_ok=True)
            scen = out / f"{map_path.stem}-pairs-{seed}.scen"
            if _rows(scen) < max(counts):  # the pairs' prefix is the same at any count
                scen.write_text(pair_scenario(grid, max(counts), seed))
            for n in counts:
                if (grid.name, n) in done:
                    continue
                row = {"map": grid.name, "agents": n, "seed": seed}
                row.update(pipeline(stsf, map_path, scen, n, out, timeout))
                if lacam_binary is not None:
                    row.update(lacam(lacam_binary, map_path, scen, n, lacam_limits, out))
                row.update(ratios(row))
                writer.writerow(row)
                handle.flush()
                rows.append(row)
    return rows


def _rows(scen: Path) -> int:
    """The agents a scenario file holds (0 when there is none)."""
    return len(scen.read_text().splitlines()) - 1 if scen.exists() else 0
