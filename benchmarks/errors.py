"""Errors of the benchmark layer: every one is printed by `stsf` as one line, exit code 2."""

from __future__ import annotations


class UsageError(Exception):
    """Bad input or usage: printed as one line, exit code 2."""
