#!/usr/bin/env python3
"""Independent check of an STSF plan on a MovingAI map (not the toolkit's code: numpy, scipy,
shapely only). Reads the .map and .scen files itself, the instance and solution JSON files as
data, and checks: robot k starts and ends at the centres of scenario agent k's cells (1 m
cells), every followed path keeps its radius from every blocked cell and from the map's edge,
speed and acceleration limits from the knots, motion consistent with the path length, and no
two robots closer than r_i + r_j at any sampled time (dt small enough that a contact deeper
than 2 vmax dt cannot be missed). Prints one line; exit 1 on a violation.
Usage: python examples/analysis/check_map_plan.py MAP SCEN INSTANCE.json SOLUTION.json [DT]"""

import json
import math
import sys
from pathlib import Path

import numpy as np
import shapely
from scipy.spatial import cKDTree

TOL = 1e-6
NEAR = 1.0  # m: the smallest gap is reported over pairs at most this far from touching


def read_map(path):
    lines = Path(path).read_text().splitlines()
    h = int(lines[1].split()[1])
    w = int(lines[2].split()[1])
    assert lines[3].strip() == "map"
    rows = lines[4 : 4 + h]
    return [[c in ".GS" for c in row[:w]] for row in rows], w, h


def read_scen(path):
    agents = []
    for line in Path(path).read_text().splitlines():
        f = line.rstrip("\r\n").split("\t")
        if len(f) >= 9:  # the official format: bucket, map, width, height, sx, sy, gx, gy, opt
            agents.append(((int(f[4]), int(f[5])), (int(f[6]), int(f[7]))))
        elif len(f) == 4:  # the plain one: a count line, then sx sy gx gy
            agents.append(((int(f[0]), int(f[1])), (int(f[2]), int(f[3]))))
    return agents


def positions(knots, path, t):
    kt, kd, kv = knots[:, 0], knots[:, 1], knots[:, 2]
    k = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 1)
    n = np.minimum(k + 1, len(kt) - 1)
    span = np.where(n > k, kt[n] - kt[k], 1.0)
    acc = np.where(n > k, (kv[n] - kv[k]) / span, 0.0)
    dt = np.clip(t - kt[k], 0, np.where(n > k, span, 0))
    d = np.where(
        t >= kt[-1], kd[-1], np.where(t <= kt[0], kd[0], kd[k] + kv[k] * dt + 0.5 * acc * dt * dt)
    )
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0], np.cumsum(seg)])
    i = np.clip(np.searchsorted(cum, d, side="right") - 1, 0, len(seg) - 1)
    f = np.where(seg[i] > 0, (d - cum[i]) / np.where(seg[i] > 0, seg[i], 1), 0)
    return path[i] + f[:, None] * (path[i + 1] - path[i]), cum[-1]


def main(map_path, scen_path, inst_path, sol_path, dt=None):
    free, w, h = read_map(map_path)
    agents = read_scen(scen_path)
    inst, sol = json.loads(Path(inst_path).read_text()), json.loads(Path(sol_path).read_text())
    robots = inst["robots"]
    n = len(robots)
    trajs = {t["id"]: t for t in sol["trajectories"]}
    errors = []
    blocked = [
        shapely.box(x, y, x + 1, y + 1) for y in range(h) for x in range(w) if not free[y][x]
    ]
    tree = shapely.STRtree(blocked) if blocked else None
    frame = shapely.box(0, 0, w, h).exterior
    paths, knots, radii, vmax = [], [], [], []
    for k, r in enumerate(robots):
        t = trajs.get(r["id"])
        if t is None:
            errors.append(f"robot {r['id']}: no trajectory")
            continue
        path = np.asarray(t.get("path") or r["path"], dtype=float)
        (sx, sy), (gx, gy) = agents[k]
        if (
            np.hypot(*(path[0] - (sx + 0.5, sy + 0.5))) > TOL
            or np.hypot(*(path[-1] - (gx + 0.5, gy + 0.5))) > TOL
        ):
            errors.append(f"robot {r['id']}: start/goal not scenario agent {k}'s cells")
        line = shapely.LineString(path) if len(path) > 1 else shapely.Point(path[0])
        rad = float(r["radius"])
        if tree is not None:
            for j in tree.query(line, predicate="dwithin", distance=rad):
                dist = line.distance(blocked[j])
                if dist < rad - TOL:
                    errors.append(f"robot {r['id']}: {dist:.4f} m from a blocked cell < r {rad}")
                    break
        if line.distance(frame) < rad - TOL or not shapely.box(0, 0, w, h).covers(line):
            errors.append(f"robot {r['id']}: leaves the map or within r of its edge")
        kn = np.asarray(t["knots"], dtype=float)
        v, tt, d = kn[:, 2], kn[:, 0], kn[:, 1]
        if np.any(np.diff(tt) <= 0) or tt[0] < -TOL:
            errors.append(f"robot {r['id']}: knot times")
            continue
        if (
            v.min() < -TOL
            or v.max() > r["vmax"] * (1 + 1e-6) + TOL
            or abs(v[0]) > TOL
            or abs(v[-1]) > TOL
        ):
            errors.append(f"robot {r['id']}: speed limit / rest at the ends")
        acc = np.diff(v) / np.diff(tt)
        if np.abs(acc).max(initial=0) > r["amax"] * (1 + 1e-6) + TOL:
            errors.append(f"robot {r['id']}: acceleration {np.abs(acc).max():.4f} > {r['amax']}")
        if np.abs(np.diff(d) - 0.5 * (v[1:] + v[:-1]) * np.diff(tt)).max(initial=0) > 1e-6:
            errors.append(f"robot {r['id']}: d inconsistent with v")
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        if abs(d[0]) > 1e-6 or abs(d[-1] - length) > 1e-6:
            errors.append(f"robot {r['id']}: travels {d[-1]:.4f} of a {length:.4f} m path")
        paths.append(path)
        knots.append(kn)
        radii.append(rad)
        vmax.append(float(r["vmax"]))
    ra = max(k[-1, 0] for k in knots)
    dt = dt or min(0.05, 0.1 * min(radii) / max(vmax))
    rmax = max(radii)
    times = np.arange(0.0, ra + dt, dt)
    worst = math.inf
    radii_a = np.asarray(radii)
    for c0 in range(0, len(times), 256):
        chunk = times[c0 : c0 + 256]
        pos = np.stack(
            [positions(kn, p, chunk)[0] for kn, p in zip(knots, paths, strict=True)], axis=1
        )  # (T, n, 2)
        for s in range(len(chunk)):
            pairs = cKDTree(pos[s]).query_pairs(2 * rmax + NEAR, output_type="ndarray")
            if len(pairs):
                gap = (
                    np.linalg.norm(pos[s, pairs[:, 0]] - pos[s, pairs[:, 1]], axis=1)
                    - radii_a[pairs[:, 0]]
                    - radii_a[pairs[:, 1]]
                )
                worst = min(worst, float(gap.min()))
                if gap.min() < -1e-6:
                    a, b = pairs[int(np.argmin(gap))]
                    errors.append(
                        f"robots {robots[a]['id']} and {robots[b]['id']} overlap by {-gap.min():.4f} m at t={chunk[s]:.3f}"
                    )
                    break
        if errors and "overlap" in errors[-1]:
            break
    claimed = sol.get("actuation_time")
    if claimed is not None and abs(claimed - ra) > 1e-6:
        errors.append(f"solution says R_A {claimed}, knots say {ra}")
    status = "OK" if not errors else "FAIL"
    print(
        f"{status} {inst_path}: {n} robots, R_A {ra:.3f} s, min gap {worst:.4f} m over {len(times)} samples (dt {dt:.4f} s)"
        + ("" if not errors else "; " + "; ".join(errors[:3]))
    )
    return 0 if not errors else 1


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:5], *(float(x) for x in sys.argv[5:6])))
