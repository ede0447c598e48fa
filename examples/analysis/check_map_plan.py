#!/usr/bin/env python3
"""Independent check of an STSF plan on a MovingAI map (not the toolkit's code: numpy, scipy,
shapely only). Reads the .map and .scen files itself, the instance and solution JSON files as
data, and checks: robot k starts and ends at the centres of scenario agent k's cells (1 m
cells), every followed path keeps its radius from every blocked cell and from the map's edge,
speed and acceleration limits from the knots, motion consistent with the path length, and no
two robots closer than r_i + r_j at any sampled time. By default the instants are dt apart, dt
small enough that a contact deeper than 2 vmax dt cannot be missed; with --samples K (the
sampled mode, for 10,000 robots) K evenly spaced instants, and the line says how deep a
contact between two of them could be (vmax_i + vmax_j times half their spacing). All robots'
positions at a few hundred instants are computed at once, one k-d tree per instant. Prints
one line; exit 1 on a violation.
Usage: python examples/analysis/check_map_plan.py MAP SCEN INSTANCE.json SOLUTION.json [DT]
           [--samples K]"""

import argparse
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


class Motions:
    """Every robot's position at given times, all robots at once: knots and paths concatenated,
    intervals found by one search on keys offset per robot."""

    def __init__(self, knots, paths):
        n = len(knots)
        self.koff = np.concatenate([[0], np.cumsum([len(k) for k in knots])])
        kn = np.concatenate(knots)
        self.kt, self.kd, self.kv = kn[:, 0], kn[:, 1], kn[:, 2]
        cum = [
            np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
            for p in paths
        ]
        self.poff = np.concatenate([[0], np.cumsum([len(p) for p in paths])])
        self.cum, self.pts = np.concatenate(cum), np.concatenate(paths)
        self.span = 2.0 * (float(np.abs(self.kt).max()) + float(np.abs(self.cum).max()) + 1.0)
        self.n = n

    def _index(self, values, offset, r, x):
        """Per query: the last index of robot r's values at or below x, within its range."""
        key = values + np.repeat(np.arange(self.n), np.diff(offset)) * self.span
        k = np.searchsorted(key, x + r * self.span, side="right") - 1
        return np.clip(k, offset[r], offset[r + 1] - 1)

    def at(self, times):
        """(T, n, 2) positions."""
        r = np.repeat(np.arange(self.n), len(times))
        t = np.tile(times, self.n)
        kt, kd, kv = self.kt, self.kd, self.kv
        k = self._index(kt, self.koff, r, t)
        last = self.koff[r + 1] - 1
        nxt = np.minimum(k + 1, last)
        span = np.where(nxt > k, kt[nxt] - kt[k], 1.0)
        acc = np.where(nxt > k, (kv[nxt] - kv[k]) / span, 0.0)
        dt = np.clip(t - kt[k], 0, np.where(nxt > k, span, 0))
        d = kd[k] + kv[k] * dt + 0.5 * acc * dt * dt
        d = np.where(t >= kt[last], kd[last], np.where(t <= kt[self.koff[r]], kd[self.koff[r]], d))
        i = np.minimum(self._index(self.cum, self.poff, r, d), self.poff[r + 1] - 2)
        seg = self.cum[i + 1] - self.cum[i]
        f = np.where(seg > 0, (d - self.cum[i]) / np.where(seg > 0, seg, 1), 0)
        xy = self.pts[i] + f[:, None] * (self.pts[i + 1] - self.pts[i])
        return xy.reshape(self.n, len(times), 2).transpose(1, 0, 2)


def static_errors(robots, trajs, agents, free, w, h):
    """Starts, goals, clearance and kinematics; (errors, ids, paths, knots, radii, vmax) of
    the robots whose motion can be evaluated."""
    errors, ids, paths, knots, radii, vmax, lines = [], [], [], [], [], [], []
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
        kn = np.asarray(t["knots"], dtype=float)
        bad = kinematic_error(r, kn, path)
        if bad:
            errors.append(f"robot {r['id']}: {bad}")
            if bad == "knot times":
                continue
        ids.append(r["id"])
        paths.append(path)
        knots.append(kn)
        radii.append(float(r["radius"]))
        vmax.append(float(r["vmax"]))
        lines.append(shapely.LineString(path) if len(path) > 1 else shapely.Point(path[0]))
    errors += clearance_errors(lines, radii, ids, free, w, h)
    return errors, ids, paths, knots, radii, vmax


def kinematic_error(r, kn, path):
    """The first kinematic fault of one robot's knots, or ''."""
    v, tt, d = kn[:, 2], kn[:, 0], kn[:, 1]
    if np.any(np.diff(tt) <= 0) or tt[0] < -TOL:
        return "knot times"
    if (
        v.min() < -TOL
        or v.max() > r["vmax"] * (1 + 1e-6) + TOL
        or abs(v[0]) > TOL
        or abs(v[-1]) > TOL
    ):
        return "speed limit / rest at the ends"
    acc = np.diff(v) / np.diff(tt)
    if np.abs(acc).max(initial=0) > r["amax"] * (1 + 1e-6) + TOL:
        return f"acceleration {np.abs(acc).max():.4f} > {r['amax']}"
    if np.abs(np.diff(d) - 0.5 * (v[1:] + v[:-1]) * np.diff(tt)).max(initial=0) > 1e-6:
        return "d inconsistent with v"
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    if abs(d[0]) > 1e-6 or abs(d[-1] - length) > 1e-6:
        return f"travels {d[-1]:.4f} of a {length:.4f} m path"
    return ""


def clearance_errors(lines, radii, ids, free, w, h):
    """Every path at least its radius from every blocked cell and from the map's edge (all
    robots at once: one query of a tree of the blocked cells)."""
    errors = []
    blocked = [
        shapely.box(x, y, x + 1, y + 1) for y in range(h) for x in range(w) if not free[y][x]
    ]
    lines, radii = np.array(lines, dtype=object), np.asarray(radii)
    if blocked and len(lines):
        cells = np.array(blocked, dtype=object)
        li, bi = shapely.STRtree(cells).query(lines, predicate="dwithin", distance=radii)
        dist = shapely.distance(lines[li], cells[bi])
        for k in np.unique(li[dist < radii[li] - TOL]):
            worst = dist[li == k].min()
            errors.append(f"robot {ids[k]}: {worst:.4f} m from a blocked cell < r {radii[k]}")
    frame, area = shapely.box(0, 0, w, h).exterior, shapely.box(0, 0, w, h)
    if len(lines):
        out = (shapely.distance(lines, frame) < radii - TOL) | ~shapely.covers(area, lines)
        errors += [
            f"robot {ids[k]}: leaves the map or within r of its edge" for k in np.flatnonzero(out)
        ]
    return errors


def separation(motions, radii, times):
    """(smallest gap over the sampled instants, overlap message or '')."""
    worst = math.inf
    rmax = float(np.max(radii))
    chunk = max(1, 2_000_000 // motions.n)
    for c0 in range(0, len(times), chunk):
        instants = times[c0 : c0 + chunk]
        pos = motions.at(instants)
        for s, points in enumerate(pos):
            pairs = cKDTree(points).query_pairs(2 * rmax + NEAR, output_type="ndarray")
            if not len(pairs):
                continue
            gap = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
            gap -= radii[pairs[:, 0]] + radii[pairs[:, 1]]
            worst = min(worst, float(gap.min()))
            if gap.min() < -1e-6:
                a, b = pairs[int(np.argmin(gap))]
                return worst, (a, b, -float(gap.min()), float(instants[s]))
    return worst, None


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name in ("map", "scen", "instance", "solution"):
        parser.add_argument(name)
    parser.add_argument("dt", nargs="?", type=float, help="seconds between sampled instants")
    parser.add_argument("--samples", type=int, help="K evenly spaced instants instead")
    args = parser.parse_args(argv)
    free, w, h = read_map(args.map)
    agents = read_scen(args.scen)
    inst = json.loads(Path(args.instance).read_text())
    sol = json.loads(Path(args.solution).read_text())
    robots = inst["robots"]
    trajs = {t["id"]: t for t in sol["trajectories"]}
    errors, ids, paths, knots, radii, vmax = static_errors(robots, trajs, agents, free, w, h)
    ra = max(k[-1, 0] for k in knots)
    if args.samples:
        times = np.linspace(0.0, ra, max(2, args.samples))
        dt = times[1] - times[0]
        mode = f"{len(times)} sampled instants (dt {dt:.4f} s: a contact deeper than {max(vmax) * dt:.4f} m is seen)"
    else:
        dt = args.dt or min(0.05, 0.1 * min(radii) / max(vmax))
        times = np.arange(0.0, ra + dt, dt)
        mode = f"{len(times)} samples (dt {dt:.4f} s)"
    worst, overlap = separation(Motions(knots, paths), np.asarray(radii), times)
    if overlap is not None:
        a, b, depth, at = overlap
        errors.append(f"robots {ids[a]} and {ids[b]} overlap by {depth:.4f} m at t={at:.3f}")
    claimed = sol.get("actuation_time")
    if claimed is not None and abs(claimed - ra) > 1e-6:
        errors.append(f"solution says R_A {claimed}, knots say {ra}")
    status = "OK" if not errors else "FAIL"
    print(
        f"{status} {args.instance}: {len(robots)} robots, R_A {ra:.3f} s, min gap {worst:.4f} m over {mode}"
        + ("" if not errors else "; " + "; ".join(errors[:3]))
    )
    return 0 if not errors else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
