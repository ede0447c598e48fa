"""Writes the formations of the example storyboard (storyboard.toml beside this file):
ring.csv, two rings of 50 drones standing in the x-z plane in rainbow colours, and star.csv, a
five-pointed star of 60 drones lying flat at 30 m in yellow. Spacing 4.5 m.

    python examples/show/make_formations.py
"""

from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SPACING = 4.5


def write(path: Path, points: np.ndarray, colors: np.ndarray) -> None:
    lines = ["Name,x_m,y_m,z_m,Red,Green,Blue"]
    for k, (p, c) in enumerate(zip(points, colors, strict=True)):
        lines.append(f"{path.stem}-{k:03d},{p[0]:.3f},{p[1]:.3f},{p[2]:.3f},{c[0]},{c[1]},{c[2]}")
    path.write_text("\n".join(lines) + "\n")


def ring(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Two concentric rings of n / 2 drones each, SPACING apart along and across."""
    half = n // 2
    radius = SPACING / (2 * np.sin(np.pi / half))
    angle = 2 * np.pi * np.arange(half) / half
    rings = [radius, radius + SPACING]
    x = np.concatenate([r * np.cos(angle) for r in rings])
    z = np.concatenate([r * np.sin(angle) for r in rings])
    points = np.column_stack([x, np.zeros(n), 12 + rings[1] + z])
    hues = [colorsys.hsv_to_rgb(k / n, 1.0, 1.0) for k in range(n)]
    return points, np.round(255 * np.array(hues)).astype(int)


def star(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n points evenly along the outline of a five-pointed star, SPACING apart."""
    outer, inner = 1.0, 0.38
    corners = []
    for k in range(10):
        r = outer if k % 2 == 0 else inner
        a = np.pi / 2 + k * np.pi / 5
        corners.append([r * np.cos(a), r * np.sin(a)])
    corners = np.array(corners + corners[:1])
    edges = np.diff(corners, axis=0)
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    along = np.arange(n) * lengths.sum() / n
    cum = np.concatenate([[0], np.cumsum(lengths)])
    k = np.searchsorted(cum, along, side="right") - 1
    xy = corners[k] + edges[k] * ((along - cum[k]) / lengths[k])[:, None]
    gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) + np.eye(n) * 1e9
    scale = SPACING / gaps.min()  # the closest two (across an inner corner) SPACING apart
    points = np.column_stack([xy * scale, np.full(n, 30.0)])
    return points, np.tile([255, 200, 0], (n, 1))


if __name__ == "__main__":
    write(HERE / "ring.csv", *ring(100))
    write(HERE / "star.csv", *star(60))
