"""Lettering: the lattice points of a text in a 5x7 bitmap font (the `text` pattern of the
`formation` family and the show's `text` formation)."""

from __future__ import annotations

import numpy as np

from ..errors import GenerationError

_FONT = {  # 5x7 bitmap glyphs, rows top to bottom
    "S": ["01111", "10000", "10000", "01110", "00001", "00001", "11110"],
    "T": ["11111", "00100", "00100", "00100", "00100", "00100", "00100"],
    "F": ["11111", "10000", "10000", "11110", "10000", "10000", "10000"],
    "R": ["11110", "10001", "10001", "11110", "10100", "10010", "10001"],
    "O": ["01110", "10001", "10001", "10001", "10001", "10001", "01110"],
    "B": ["11110", "10001", "10001", "11110", "10001", "10001", "11110"],
    "A": ["01110", "10001", "10001", "11111", "10001", "10001", "10001"],
    "M": ["10001", "11011", "10101", "10101", "10001", "10001", "10001"],
    "C": ["01111", "10000", "10000", "10000", "10000", "10000", "01111"],
    "P": ["11110", "10001", "10001", "11110", "10000", "10000", "10000"],
    "I": ["11111", "00100", "00100", "00100", "00100", "00100", "11111"],
    "N": ["10001", "11001", "10101", "10011", "10001", "10001", "10001"],
    "L": ["10000", "10000", "10000", "10000", "10000", "10000", "11111"],
    "E": ["11111", "10000", "10000", "11110", "10000", "10000", "11111"],
    " ": ["00000"] * 7,
}


def text_points(text: str, n: int) -> np.ndarray:
    """At least n lattice points on the strokes of `text`; scale grows until enough cells."""
    unknown = sorted({c for c in text.upper() if c not in _FONT})
    if unknown:
        raise GenerationError(f"formation text: no glyph for {''.join(unknown)!r}")
    for scale in range(1, 64):
        cells = []
        for g, ch in enumerate(text.upper()):
            for row, bits in enumerate(_FONT[ch]):
                for col, bit in enumerate(bits):
                    if bit == "1":
                        for dy in range(scale):
                            for dx in range(scale):
                                x = (g * 6 + col) * scale + dx
                                y = (6 - row) * scale + (scale - 1 - dy)
                                cells.append((x, y))
        if len(cells) >= n:
            points = np.array(sorted(set(cells)), dtype=float)
            pick = np.round(np.linspace(0, len(points) - 1, n)).astype(int)
            return points[pick]
    raise GenerationError(f"formation text {text!r} cannot hold {n} robots")
