"""Skybrush static formation CSVs written with numpy, not by the toolkit (the held-out scripts
heldout_shows.py and heldout_shows29.py): one file a formation, a drone a line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree


def write(path: Path, names, points, crlf=False, header=True, digits=3, colors=None) -> Path:
    """`Name,x_m,y_m,z_m,Red,Green,Blue` lines (the header optional, CRLF ends optional), the
    coordinates to `digits` decimals; colours per drone, by default (70k, 30k, 200) mod 256."""
    end = "\r\n" if crlf else "\n"
    lines = ["Name,x_m,y_m,z_m,Red,Green,Blue"] if header else []
    for k, (name, p) in enumerate(zip(names, points, strict=True)):
        xyz = ",".join(f"{v:.{digits}f}" for v in p)
        rgb = colors[k] if colors is not None else ((70 * k) % 256, (30 * k) % 256, 200)
        lines.append(f"{name},{xyz},{rgb[0]},{rgb[1]},{rgb[2]}")
    path.write_text(end.join(lines) + end)
    return path


def gap(points: np.ndarray) -> float:
    """The distance of the closest two points."""
    return float(cKDTree(points).query(points, 2)[0][:, 1].min())


def at_vertex(path: Path, inst: Path, vertex: int, colors=None) -> Path:
    """The formation the drones of instance file `inst` are in at path vertex `vertex` (0:
    their starts, -1: their goals, the next transition's FROM), under their names."""
    robots = json.loads(inst.read_text())["robots"]
    points = [r["path"][vertex] for r in robots]
    return write(path, [r["id"] for r in robots], points, digits=6, colors=colors)
