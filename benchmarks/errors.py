"""Errors of the benchmark layer: every one is printed by `stsf` as one line, exit code 2."""

from __future__ import annotations


class UsageError(Exception):
    """Bad usage of a command (a message that may name its flags): one line, exit code 2."""


class ParameterError(ValueError):
    """A parameter value a library function refuses: one line about the value, not about any
    command's flags. `parameter` names the parameter (the function's argument, or a family
    parameter's key) so that a command can name its flag; `detail` is the message without it."""

    def __init__(self, detail: str, parameter: str | None = None) -> None:
        super().__init__(f"{parameter}: {detail}" if parameter else detail)
        self.detail, self.parameter = detail, parameter


class GenerationError(ValueError):
    """The parameters cannot produce an instance (too crowded, unknown family or parameter)."""


def one_line(text: object, limit: int = 500) -> str:
    """A message as one physical line of at most `limit` characters: messages go into CSV cells
    and onto stderr, one line each."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."
