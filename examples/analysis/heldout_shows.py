"""Held-out drone-show formations (issue 16), written here with numpy and not by the toolkit's
generator: a take-off grid (CRLF line ends), a heart in four vertical rows (no header), a
pyramid and a wave surface (two decimals), at three spacings. Each transition is imported with
`stsf import skybrush`, solved with `stsf-lns`, verified, exported with `stsf export skybrush`
and checked by examples/analysis/check_show.py; the return home flies from the pyramid back to
each drone's own take-off spot (`--assignment fixed`).

    python examples/analysis/heldout_shows.py [OUT_DIR]   # a line a transition, OUT_DIR/heldout-shows.csv
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from formation_csv import at_vertex, gap
from formation_csv import write as write_formation

from stsf.planners.instance import Instance

HERE = Path(__file__).resolve().parent
STSF = str(Path(sys.executable).parent / "stsf")
CHECKER = str(HERE / "check_show.py")


def colours(n: int) -> list[tuple[int, int, int]]:
    return [((40 * k) % 256, (90 * k) % 256, (150 * k) % 256) for k in range(n)]


def write(path: Path, names, points, crlf=False, header=True, digits=3) -> Path:
    return write_formation(path, names, points, crlf, header, digits, colours(len(names)))


def take_off(n: int, s: float) -> np.ndarray:
    cols, k = int(np.ceil(np.sqrt(n))), np.arange(n)
    return np.column_stack([(k % cols) * s, (k // cols) * s, np.zeros(n)])


def heart(n: int, s: float, rows: int = 4) -> np.ndarray:
    """Four rows of points along a heart curve in the x-z plane, at least s apart."""
    t = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    x = 16 * np.sin(t) ** 3
    z = 13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t)
    seg = np.hypot(np.diff(x, append=x[0]), np.diff(z, append=z[0]))
    cum, per = np.concatenate([[0], np.cumsum(seg)])[:-1], seg.sum()
    per_row = -(-n // rows)
    scale = s * per_row / per
    while True:  # grow the curve until enough points keep their distance (the cusp)
        kept: list[np.ndarray] = []
        for u in np.searchsorted(cum * scale, np.arange(0, per * scale, s)):
            q = np.array([scale * x[u % len(x)], scale * z[u % len(x)]])
            if all(np.hypot(*(q - o)) >= s for o in kept):
                kept.append(q)
        if len(kept) >= per_row:
            break
        scale *= 1.05
    curve = np.array(kept[:per_row])
    layers = [
        np.column_stack([curve[:, 0], np.full(per_row, r * s), curve[:, 1]]) for r in range(rows)
    ]
    points = np.vstack(layers)[:n]
    return points - points.mean(0) + [0, 0, 60]


def pyramid(n: int, s: float) -> np.ndarray:
    """Square layers s apart, each one point narrower than the one below, the base wide enough
    for n points in about a third of the pyramid's layers."""
    base = int(np.ceil(np.cbrt(3 * n))) + 1
    points: list[list[float]] = []
    level = 0
    while len(points) < n:
        side = max(1, base - level)
        for i in range(side):
            for j in range(side):
                points.append([(i - (side - 1) / 2) * s, (j - (side - 1) / 2) * s, 20 + level * s])
        level += 1
    return np.array(points[:n])


def wave(n: int, s: float) -> np.ndarray:
    cols, k = int(np.ceil(np.sqrt(n))), np.arange(n)
    x, y = (k % cols) * s, (k // cols) * s
    return np.column_stack([x - x.mean(), y - y.mean(), 40 + 4 * np.sin(x / 15) * np.cos(y / 15)])


def run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(list(cmd), capture_output=True, text=True)


ROWS: list[dict] = []


def transition(out: Path, label: str, frm: Path, to: Path, assignment="optimal") -> Path | None:
    row = {"transition": label, "assignment": assignment}
    ROWS.append(row)
    inst, sol, show = out / f"{label}.json", out / f"{label}.sol.json", out / f"{label}.zip"
    imp = run(
        STSF, "import", "skybrush", str(frm), str(to), "--assignment", assignment, "-o", str(inst)
    )
    if imp.returncode:
        print(f"{label}: import exit {imp.returncode}: {imp.stderr.strip()[-200:]}", flush=True)
        row["outcome"] = f"import refused (exit {imp.returncode})"
        return None
    solved = run(STSF, "solve", str(inst), "--planner", "stsf-lns", "-o", str(sol))
    if solved.returncode:
        why = (imp.stderr.strip().splitlines() or [""])[0][:160]
        print(f"{label}: solve exit {solved.returncode} (import: {why})", flush=True)
        row["outcome"] = "no plan: " + ("precedence cycle" if "cycle" in why else why)
        return None
    verified = run(STSF, "verify", str(inst), str(sol))
    run(STSF, "export", "skybrush", str(inst), str(sol), "-o", str(show))
    fixed = ["--assignment", "fixed"] if assignment == "fixed" else []
    checked = run(sys.executable, CHECKER, str(frm), str(to), str(show), *fixed)
    data = json.loads(sol.read_text())
    static = data["lower_bound"] if data["status"] == "optimal" else None
    separation = [s for s in verified.stdout.splitlines() if "min separation" in s]
    row.update(
        outcome="solved",
        verify="valid" if verified.returncode == 0 else "invalid",
        checker="ok" if checked.returncode == 0 else "fail",
        actuation_time=data["actuation_time"],
        computation_time=data["computation_time"],
        static_bound=Instance.load(inst).static_bound(),
        start=data["stats"].get("start"),
        min_separation=separation[0].split()[2] if separation else "",
    )
    print(
        f"{label}: verify {'valid' if verified.returncode == 0 else 'INVALID'}, checker "
        f"{'ok' if checked.returncode == 0 else 'FAIL'}, R_A {data['actuation_time']:.6g} s, "
        f"R_C {data['computation_time']:.3g} s, start {data['stats'].get('start')}, "
        f"{separation[0].strip()[:32] if separation else ''}"
        + (f", optimal (bound {static:.6g} s)" if static else ""),
        flush=True,
    )
    return inst


def at_goals(path: Path, inst: Path) -> Path:
    """The formation the drones of `inst` end in, under their names (the next FROM)."""
    robots = json.loads(inst.read_text())["robots"]
    return at_vertex(path, inst, -1, colours(len(robots)))


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for n, spacing in ((200, 4.5), (1000, 4.3), (200, 3.2)):
        tag = f"n{n}-s{spacing:g}"
        names = [f"uav-{k:04d}" for k in range(n)]
        grid = write(out / f"grid-{tag}.csv", names, take_off(n, 2 * spacing), crlf=True)
        shapes = {"heart": (heart(n, spacing), False, 3), "pyramid": (pyramid(n, spacing), True, 3)}
        shapes["wave"] = (wave(n, spacing), True, 2)
        files = {}
        for name, (points, header, digits) in shapes.items():
            ids = [f"{name[0]}{k}" for k in range(n)]
            files[name] = write(
                out / f"{name}-{tag}.csv", ids, points, header=header, digits=digits
            )
        print(tag, "closest points:", {k: round(gap(v[0]), 3) for k, v in shapes.items()})
        first = transition(out, f"{tag}-grid-heart", grid, files["heart"])
        if first is None:
            continue
        at_heart = at_goals(out / f"at-heart-{tag}.csv", first)
        second = transition(out, f"{tag}-heart-pyramid", at_heart, files["pyramid"])
        transition(out, f"{tag}-heart-wave", at_heart, files["wave"])
        if second is not None:
            at_pyramid = at_goals(out / f"at-pyramid-{tag}.csv", second)
            transition(out, f"{tag}-pyramid-home", at_pyramid, grid, "fixed")
    keys = ["transition", "assignment", "outcome", "verify", "checker", "actuation_time"]
    keys += ["computation_time", "static_bound", "start", "min_separation"]
    with (out / "heldout-shows.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, keys)
        writer.writeheader()
        writer.writerows(ROWS)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("heldout-shows"))
