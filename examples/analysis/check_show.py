"""An independent check of an exported drone show, from the Skybrush files alone.

    python examples/analysis/check_show.py FROM.csv TO.csv SHOW.zip [--radius 1.5]
        [--vmax-h 10] [--vmax-v 2] [--amax 4] [--assignment optimal|fixed]

Reads the two static formations (Skybrush Studio's "From static CSV file": `Name,x,y,z[,R,G,B]`,
an optional header) and the zipped-CSV show (one `NAME.csv` a drone, lines
`Time_msec,x,y,z[,R,G,B]`, an optional header) with the standard library and numpy, and checks
what a show operator would: every drone of FROM has a track and no other drone does; each track
starts at its drone's FROM point and ends at a TO point, every TO point taken once (with `fixed`,
the drone's own name in TO when both files hold the same names, else row i; with fewer TO points
than drones, every TO point reached by exactly one drone, the others taking no part); time stamps rise;
at every sample no two drones are closer than 2 x radius; between samples no drone flies faster
than the horizontal and vertical limits nor accelerates (second differences) beyond amax.
Samples are what the file holds: a collision between two samples is not seen, and a chord is
slower than the flight, so speeds and accelerations are checked as lower estimates.

It imports nothing from the toolkit. Exit 0 when every check passes, 1 otherwise (the first
failures are printed), 2 on unreadable input.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import zipfile
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

POSITION_TOL = 1e-5  # m: the export writes micrometres; a few of them of rounding
RATE_TOL = 1e-6  # relative, on speeds and accelerations


def read_formation(path: str) -> tuple[list[str], np.ndarray]:
    names, points = [], []
    with open(path, newline="") as fh:
        for k, row in enumerate(csv.reader(fh)):
            if not row or not "".join(row).strip():
                continue
            if k == 0 and row[0].strip().lower().startswith("name"):
                continue
            names.append(row[0].strip())
            points.append([float(v) for v in row[1:4]])
    return names, np.array(points, dtype=float).reshape(-1, 3)


def read_tracks(path: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    tracks = {}
    with zipfile.ZipFile(path) as zf:
        for entry in zf.namelist():
            if entry.endswith("/"):
                continue
            rows = []
            for row in csv.reader(io.StringIO(zf.read(entry).decode("ascii"))):
                if not row or row[0].strip().lower().startswith("time"):
                    continue
                rows.append([float(v) for v in row[:4]])
            table = np.array(rows, dtype=float).reshape(-1, 4)
            tracks[Path(entry).stem] = (table[:, 0] / 1000.0, table[:, 1:4])
    return tracks


def check(args: argparse.Namespace) -> list[str]:
    start_names, starts = read_formation(args.from_csv)
    goal_names, goals = read_formation(args.to_csv)
    tracks = read_tracks(args.show)
    failures: list[str] = []
    if sorted(tracks) != sorted(start_names):
        missing = sorted(set(start_names) - set(tracks))[:5]
        extra = sorted(set(tracks) - set(start_names))[:5]
        return [f"drones differ: no track for {missing}, tracks of unknown drones {extra}"]
    if len(goals) > len(starts):
        return [f"FROM has {len(starts)} drones, TO {len(goals)} points"]
    times = tracks[start_names[0]][0]
    for name in start_names:
        t, _ = tracks[name]
        if len(t) < 2 or t[0] != 0.0 or np.any(np.diff(t) <= 0):
            failures.append(f"{name}: time stamps do not start at 0 and rise")
        elif len(t) != len(times) or np.any(t != times):
            failures.append(f"{name}: other time stamps than {start_names[0]}")
    if failures:
        return failures
    where = np.stack([tracks[name][1] for name in start_names], axis=1)  # (F, n, 3)

    off = np.linalg.norm(where[0] - starts, axis=1)
    failures += [
        f"{start_names[k]} starts {off[k]:.6f} m from its FROM point"
        for k in np.flatnonzero(off > POSITION_TOL)
    ]
    ends = where[-1]
    if len(goals) < len(starts):  # a formation smaller than the fleet: the others are idle
        failures += _covered(ends, goals, goal_names, start_names, args.assignment)
    elif args.assignment == "fixed":
        if sorted(goal_names) == sorted(start_names):
            index = {name: k for k, name in enumerate(goal_names)}
            target = goals[[index[name] for name in start_names]]
        else:
            target = goals
        off = np.linalg.norm(ends - target, axis=1)
        failures += [
            f"{start_names[k]} ends {off[k]:.6f} m from its own TO point"
            for k in np.flatnonzero(off > POSITION_TOL)
        ]
    else:
        gap, nearest = cKDTree(goals).query(ends)
        failures += [
            f"{start_names[k]} ends {gap[k]:.6f} m from every TO point"
            for k in np.flatnonzero(gap > POSITION_TOL)
        ]
        taken, counts = np.unique(nearest, return_counts=True)
        failures += [
            f"TO point {goal_names[p]} reached by {c} drones"
            for p, c in zip(taken, counts, strict=True)
            if c > 1
        ]

    safety = 2.0 * args.radius
    for f, points in enumerate(where):
        for i, j in cKDTree(points).query_pairs(safety - POSITION_TOL):
            gap = float(np.linalg.norm(points[i] - points[j]))
            failures.append(
                f"{start_names[i]} and {start_names[j]} {gap:.6f} m apart at t = {times[f]:.3f} s"
            )

    dt = np.diff(times)
    step = np.diff(where, axis=0)  # (F - 1, n, 3)
    v_h = np.linalg.norm(step[:, :, :2], axis=2) / dt[:, None]
    v_v = np.abs(step[:, :, 2]) / dt[:, None]
    velocity = step / dt[:, None, None]
    accel = np.linalg.norm(np.diff(velocity, axis=0), axis=2) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    slack = 2 * POSITION_TOL / dt.min()
    for label, values, limit, tol in (
        ("horizontal speed", v_h, args.vmax_h, slack),
        ("vertical speed", v_v, args.vmax_v, slack),
        ("acceleration", accel, args.amax, 4 * slack / dt.min()),
    ):
        f, k = np.unravel_index(int(np.argmax(values)), values.shape) if values.size else (0, 0)
        if values.size and values[f, k] > limit * (1 + RATE_TOL) + tol:
            failures.append(
                f"{start_names[k]}: {label} {values[f, k]:.6f} above {limit:g} at t = {times[f]:.3f} s"
            )
    return failures


def _covered(ends, goals, goal_names, start_names, assignment) -> list[str]:
    """Every TO point reached by exactly one drone (with fixed, drone i at point i); the other
    drones take no part and may end anywhere."""
    if assignment == "fixed":
        off = np.linalg.norm(ends[: len(goals)] - goals, axis=1)
        return [
            f"{start_names[k]} ends {off[k]:.6f} m from its own TO point"
            for k in np.flatnonzero(off > POSITION_TOL)
        ]
    near = cKDTree(ends).query_ball_point(goals, POSITION_TOL)
    return [
        f"TO point {goal_names[p]} reached by {len(drones)} drones"
        for p, drones in enumerate(near)
        if len(drones) != 1
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("from_csv")
    parser.add_argument("to_csv")
    parser.add_argument("show")
    parser.add_argument("--radius", type=float, default=1.5)
    parser.add_argument("--vmax-h", type=float, default=10.0)
    parser.add_argument("--vmax-v", type=float, default=2.0)
    parser.add_argument("--amax", type=float, default=4.0)
    parser.add_argument("--assignment", choices=("optimal", "fixed"), default="optimal")
    args = parser.parse_args(argv)
    try:
        failures = check(args)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        print(f"check_show: {exc}", file=sys.stderr)
        return 2
    for line in failures[:20]:
        print(f"FAIL {line}")
    if failures:
        print(f"{len(failures)} failure(s)")
        return 1
    print(f"ok: {args.show}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
