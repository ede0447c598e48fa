"""Errors of the benchmark layer: every one is printed by `stsf` as one line, exit code 2."""

from __future__ import annotations


class UsageError(Exception):
    """Bad input or usage: printed as one line, exit code 2."""


def one_line(text: object, limit: int = 500) -> str:
    """A message as one physical line of at most `limit` characters: messages go into CSV cells
    and onto stderr, one line each."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."
