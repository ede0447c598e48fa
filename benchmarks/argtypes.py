"""argparse value types shared by the `stsf` subcommands (errors become one-line usage errors)."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any


def _number(text: str, kind: type, ok, rule: str):
    try:
        value = kind(text)
    except ValueError:
        noun = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"not {noun}: {text!r}") from None
    if not ok(value):
        raise argparse.ArgumentTypeError(f"must be {rule}: {text!r}")
    return value


def parse_boolean(value: Any) -> bool:
    """true/false, 1/0, yes/no (any case), or a bool; ValueError otherwise."""
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text not in ("true", "false", "1", "0", "yes", "no"):
        raise ValueError(f"must be true or false, got {value!r}")
    return text in ("true", "1", "yes")


def positive_float(text: str) -> float:
    return _number(text, float, lambda v: v > 0 and math.isfinite(v), "> 0")


def nonnegative_float(text: str) -> float:
    return _number(text, float, lambda v: v >= 0 and math.isfinite(v), ">= 0")


def fraction(text: str) -> float:
    return _number(text, float, lambda v: 0 <= v < 1, "in [0, 1)")


def positive_int(text: str) -> int:
    return _number(text, int, lambda v: v >= 1, ">= 1")


_UNITS = {"": 1, "K": 1024, "M": 1024**2, "G": 1024**3, "T": 1024**4}


def byte_size(text: str) -> float:
    """A memory size in bytes: a number with an optional unit K, M, G or T (powers of 1024; a
    trailing B or iB is allowed), e.g. 16G, 512MiB, 2e9."""
    unit = text.strip().upper().removesuffix("IB").removesuffix("B")
    suffix = unit[-1:] if unit[-1:] in "KMGT" and unit[-1:] else ""
    number = unit[: len(unit) - len(suffix)]
    value = _number(number, float, lambda v: v > 0 and math.isfinite(v), "> 0") if number else 0
    if not value:
        raise argparse.ArgumentTypeError(f"not a memory size (such as 16G or 512M): {text!r}")
    return float(value) * _UNITS[suffix]


def name_list(text: str) -> list[str]:
    """A non-empty comma-separated list."""
    items = [part.strip() for part in text.split(",") if part.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
    return items


def positive_ints(text: str) -> list[int]:
    return [positive_int(part) for part in name_list(text)]


def int_ranges(text: str) -> list[int]:
    """Comma-separated integers and ranges, e.g. "1-3,7"; a leading "-" is a sign."""
    values: list[int] = []
    for part in name_list(text):
        lo, sep, hi = part.partition("-")
        try:
            values.extend(range(int(lo), int(hi) + 1) if sep and lo else [int(part)])
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer or a range a-b: {part!r}") from None
    return values


def key_value(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key.strip(), value.strip()


def json_literal(text: str) -> Any:
    """A JSON value (number, true/false, list, ...), or the text itself."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def value_or_range(text: str) -> float | tuple[float, float]:
    """`V` or `LO:HI` (both > 0, LO <= HI): a robot parameter drawn per robot in a range."""
    from .errors import ParameterError
    from .instances.mapimport import parse_range

    try:
        return parse_range(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
