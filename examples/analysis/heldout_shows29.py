"""Held-out drone-show transitions of issue 29, written outside the planner's design loop.

The formations are drawn here with numpy, not by the toolkit's generator (CRLF line ends, no
header, two or three decimals, other names), at spacings of 3.2-5.9 m for a safety distance of
3 m: three take-off grids (square 5 m, staggered 4 m, square 5.9 m), a ring, a dome, a spiral
galaxy, a vertical wall at 3.2 m, a cone, a double helix, and a 512-drone scramble (a grid
in the air whose drones trade places at random, fixed assignment). Three more transitions come
from the generator with shapes and seeds the design runs did not use. Every return home flies
each drone to its own take-off spot (`--assignment fixed`).

Each transition: `stsf import skybrush` (or `stsf generate show`), `stsf solve --planner
stsf-lns`, `stsf verify`, `stsf export skybrush` and the independent check
examples/analysis/check_show.py on the two CSVs and the ZIP. Then three formations smaller
than the fleet (1,000 drones into 600 points, --idle hold / park / land) and back.

    python examples/analysis/heldout_shows29.py OUT_DIR   # a line a transition, OUT_DIR/heldout-shows29.csv
"""

from __future__ import annotations

import csv
import json
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np
from formation_csv import at_vertex, gap, write

HERE = Path(__file__).resolve().parent
STSF = str(Path(sys.executable).parent / "stsf")
CHECKER = str(HERE / "check_show.py")
ROWS: list[dict] = []


def square_grid(n: int, s: float) -> np.ndarray:
    cols, k = int(np.ceil(np.sqrt(n))), np.arange(n)
    return np.column_stack([(k % cols) * s, (k // cols) * s, np.zeros(n)])


def staggered_grid(n: int, s: float) -> np.ndarray:
    cols, k = int(np.ceil(np.sqrt(n))), np.arange(n)
    row = k // cols
    return np.column_stack([(k % cols) * s + 0.5 * s * (row % 2), row * s * 0.87, np.zeros(n)])


def ring(n: int, s: float, z: float) -> np.ndarray:
    """Two horizontal rings, s apart, at altitude z."""
    half = n - n // 2
    r = s / (2 * np.sin(np.pi / half))
    a = 2 * np.pi * np.arange(half) / half
    inner = np.column_stack([r * np.cos(a), r * np.sin(a), np.full(half, z)])
    b = 2 * np.pi * (np.arange(n // 2) + 0.5) / (n // 2)
    outer = np.column_stack([(r + s) * np.cos(b), (r + s) * np.sin(b), np.full(n // 2, z)])
    return np.vstack([inner, outer]) + [60, 40, 0]


def dome(n: int, s: float) -> np.ndarray:
    """A hemisphere shell, points by a Fibonacci lattice on the upper half, scaled to s."""
    k = np.arange(n)
    z = (k + 0.5) / n
    rho = np.sqrt(1 - z * z)
    t = np.pi * (3 - np.sqrt(5)) * k
    p = np.column_stack([rho * np.cos(t), rho * np.sin(t), z])
    p *= s / gap(p)
    return p + [60, 40, 15]


def galaxy(n: int, s: float) -> np.ndarray:
    """Two spiral arms in a horizontal plane at 50 m, points s apart along each arm."""
    arms = []
    for arm in range(2):
        pts, t = [], 0.6
        while len(pts) < (n + 1) // 2:
            r = 6 * s * t
            q = np.array([r * np.cos(t + np.pi * arm), r * np.sin(t + np.pi * arm)])
            if not pts or np.linalg.norm(q - pts[-1]) >= s:
                pts.append(q)
            t += 0.002
        arms.append(np.array(pts))
    xy = np.vstack(arms)[:n]
    return np.column_stack([xy, np.full(n, 50.0)]) + [40, 40, 0]


def wall(n: int, s: float) -> np.ndarray:
    """A vertical wall (x-z plane) on a square lattice of pitch s."""
    cols, k = int(np.ceil(np.sqrt(2 * n))), np.arange(n)
    return np.column_stack([(k % cols) * s, np.full(n, 30.0), 12 + (k // cols) * s])


def cone(n: int, s: float) -> np.ndarray:
    """Rings growing with height, s apart around and between rings."""
    pts, level = [], 0
    while len(pts) < n:
        r = s * (1 + level)
        m = max(1, int(2 * np.pi * r / s))
        for j in range(m):
            a = 2 * np.pi * j / m + 0.3 * level
            pts.append([r * np.cos(a), r * np.sin(a), 15 + level * s])
        level += 1
    return np.array(pts[:n]) + [70, 70, 0]


def double_helix(n: int, s: float) -> np.ndarray:
    radius = 10 * s
    pts = []
    for strand in range(2):
        t, last = 0.0, None
        while len(pts) < (strand + 1) * (n // 2 + (n % 2) * strand):
            q = np.array(
                [
                    radius * np.cos(t + np.pi * strand),
                    radius * np.sin(t + np.pi * strand),
                    12 + 1.6 * s * t,
                ]
            )
            if last is None or np.linalg.norm(q - last) >= s:
                pts.append(q)
                last = q
            t += 0.01
    return np.array(pts[:n]) + [70, 70, 0]


def run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(list(cmd), capture_output=True, text=True)


def solve_and_check(out: Path, label: str, inst: Path, frm: Path, to: Path, fixed: bool) -> None:
    row = {"transition": label, "assignment": "fixed" if fixed else "optimal"}
    ROWS.append(row)
    sol, show = out / f"{label}.sol.json", out / f"{label}.zip"
    solved = run(STSF, "solve", str(inst), "--planner", "stsf-lns", "-o", str(sol))
    if solved.returncode:
        row["outcome"] = f"no plan (exit {solved.returncode})"
        print(
            f"{label}: solve exit {solved.returncode}: {solved.stdout.strip()[-200:]}", flush=True
        )
        return
    verified = run(STSF, "verify", str(inst), str(sol))
    run(STSF, "export", "skybrush", str(inst), str(sol), "-o", str(show))
    checked = run(
        sys.executable,
        CHECKER,
        str(frm),
        str(to),
        str(show),
        *(["--assignment", "fixed"] if fixed else []),
    )
    data = json.loads(sol.read_text())
    from stsf.planners.instance import Instance

    instance = Instance.load(inst)
    bound = instance.straight_line_bound()
    sep = [s for s in verified.stdout.splitlines() if "min separation" in s]
    row.update(
        drones=instance.n,
        outcome="solved",
        verify="valid" if verified.returncode == 0 else "invalid",
        checker="ok" if checked.returncode == 0 else "fail",
        actuation_time=data["actuation_time"],
        straight_line_bound=bound,
        ratio=data["actuation_time"] / bound,
        computation_time=data["computation_time"],
        start=data["stats"].get("start"),
        detours=json.dumps(data["stats"].get("paths", {})),
        min_separation=sep[0].split()[2] if sep else "",
    )
    print(
        f"{label}: {instance.n} drones, verify {row['verify']}, checker {row['checker']}, R_A "
        f"{row['actuation_time']:.2f} s, bound {bound:.2f} s, ratio {row['ratio']:.3f}, R_C "
        f"{row['computation_time']:.2f} s, {row['start']} {row['detours']}",
        flush=True,
    )
    if checked.returncode:
        print("   checker:", checked.stdout.strip().splitlines()[:3], flush=True)


def transition(out: Path, label: str, frm: Path, to: Path, fixed=False, extra=()) -> Path | None:
    inst = out / f"{label}.json"
    cmd = [STSF, "import", "skybrush", str(frm), str(to), "-o", str(inst), *extra]
    imp = run(*cmd, *(["--assignment", "fixed"] if fixed else []))
    if imp.returncode:
        ROWS.append({"transition": label, "outcome": f"import refused (exit {imp.returncode})"})
        print(f"{label}: import exit {imp.returncode}: {imp.stderr.strip()[-200:]}", flush=True)
        return None
    solve_and_check(out, label, inst, frm, to, fixed)
    return inst


def at_goals(path: Path, inst: Path) -> Path:
    """The formation the drones of `inst` end in, under their names (the next FROM)."""
    return at_vertex(path, inst, -1)


def at_starts(path: Path, inst: Path) -> Path:
    return at_vertex(path, inst, 0)


def home_again(out: Path, label: str, into: Path | None, at: str, home: Path) -> None:
    """After transition `into` (None: it was refused), every drone back to its own spot of
    `home` (`--assignment fixed`), from where `into` left them (written to OUT/`at`)."""
    if into is not None:
        transition(out, label, at_goals(out / at, into), home, fixed=True)


def skybrush_set(out: Path) -> None:
    """Nine transitions between formations written here, three of them returns home."""
    chains = [
        (
            "a",
            150,
            square_grid(150, 5.0),
            [("ring", ring(150, 5.0, 40.0)), ("dome", dome(150, 4.2))],
        ),
        (
            "b",
            300,
            staggered_grid(300, 4.0),
            [("galaxy", galaxy(300, 4.6)), ("wall", wall(300, 3.2))],
        ),
        (
            "c",
            500,
            square_grid(500, 5.9),
            [("cone", cone(500, 4.4)), ("helix2", double_helix(500, 4.0))],
        ),
    ]
    for tag, n, home, shapes in chains:
        names = [f"{tag}drone{k:03d}" for k in range(n)]
        grid = write(out / f"home-{tag}.csv", names, home, crlf=True)
        files = [
            write(
                out / f"{s}-{tag}.csv",
                [f"{s}{k}" for k in range(n)],
                p,
                header=(i == 0),
                digits=2 + i,
            )
            for i, (s, p) in enumerate(shapes)
        ]
        print(tag, "closest points:", {s: round(gap(p), 3) for s, p in shapes}, flush=True)
        first = transition(out, f"{tag}-home-{shapes[0][0]}", grid, files[0])
        if first is None:
            continue
        second = transition(
            out,
            f"{tag}-{shapes[0][0]}-{shapes[1][0]}",
            at_goals(out / f"at1-{tag}.csv", first),
            files[1],
        )
        home_again(out, f"{tag}-{shapes[1][0]}-home", second, f"at2-{tag}.csv", grid)
    rng = np.random.default_rng(29)
    air = square_grid(512, 4.0) + [0, 0, 25.0]
    names = [f"s{k:03d}" for k in range(512)]
    before = write(out / "scramble-from.csv", names, air)
    after = write(out / "scramble-to.csv", names, air[rng.permutation(512)])
    transition(out, "scramble-512", before, after, fixed=True)


def generator_set(out: Path) -> None:
    """Three transitions of the generator with shapes and seeds the design did not use."""
    cases = [
        ("gen-helix-random", 400, 17, {"from": "helix", "to": "random", "history": "grid"}),
        (
            "gen-torus-home",
            600,
            23,
            {"from": "torus", "to": "grid", "history": "grid,random", "assignment": "fixed"},
        ),
        (
            "gen-cube-home",
            800,
            31,
            {"from": "cube", "to": "grid", "history": "grid,helix", "assignment": "fixed"},
        ),
    ]
    for label, n, seed, params in cases:
        inst = out / f"{label}.json"
        flags = [arg for key, value in params.items() for arg in ("--param", f"{key}={value}")]
        made = run(
            STSF,
            "generate",
            "show",
            "--robots",
            str(n),
            "--seed",
            str(seed),
            *flags,
            "-o",
            str(inst),
        )
        if made.returncode:
            ROWS.append(
                {"transition": label, "outcome": f"generator refused (exit {made.returncode})"}
            )
            print(
                f"{label}: generate exit {made.returncode}: {made.stderr.strip()[-200:]}",
                flush=True,
            )
            continue
        frm, to = (
            at_starts(out / f"{label}-from.csv", inst),
            at_goals(out / f"{label}-to.csv", inst),
        )
        solve_and_check(out, label, inst, frm, to, params.get("assignment") == "fixed")


def smaller_set(out: Path) -> None:
    """1,000 drones into 600 points and back, the idle drones holding, parking or landing."""
    n, m = 1000, 600
    big = write(
        out / "big.csv", [f"f{k:04d}" for k in range(n)], square_grid(n, 5.0) + [0, 0, 30.0]
    )
    small = write(out / "small.csv", [f"q{k}" for k in range(m)], dome(m, 4.5))
    for idle in ("hold", "park", "land"):
        extra = ("--idle", idle, *(("--park-altitude", "8") if idle == "park" else ()))
        into = transition(out, f"smaller-{idle}-1000-600", big, small, extra=extra)
        home_again(out, f"smaller-{idle}-back", into, f"at-small-{idle}.csv", big)


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    skybrush_set(out)
    generator_set(out)
    heldout = [r for r in ROWS if r.get("outcome") == "solved"]
    smaller_set(out)
    keys = ["transition", "assignment", "drones", "outcome", "verify", "checker", "actuation_time"]
    keys += [
        "straight_line_bound",
        "ratio",
        "computation_time",
        "start",
        "detours",
        "min_separation",
    ]
    with (out / "heldout-shows29.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, keys)
        writer.writeheader()
        writer.writerows(ROWS)
    ratios = [r["ratio"] for r in heldout]
    tried = sum(1 for r in ROWS if not r["transition"].startswith("smaller"))
    if ratios:
        print(
            f"held-out: {len(heldout)} of {tried} transitions flown, R_A / bound median "
            f"{statistics.median(ratios):.3f}, worst {max(ratios):.3f}"
        )


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("heldout-shows29"))
