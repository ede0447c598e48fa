"""Progress of long phases on stderr, for a user at a terminal (nothing elsewhere).

A phase that takes seconds at scale (routing 10,000 robots, scheduling them, checking a plan)
wraps its loop in `progress_bar`: a tqdm bar on stderr when stderr is a terminal, the plain
iterable otherwise (files, pipes, tests and benchmark jobs see nothing).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator, Sized
from typing import TypeVar

T = TypeVar("T")

MIN_ITEMS = 500  # shorter loops finish before a bar would be worth drawing


def progress_bar(items: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
    """`items`, with a progress bar labelled `description` on a terminal's stderr."""
    size = total if total is not None else (len(items) if isinstance(items, Sized) else None)
    if not sys.stderr.isatty() or (size is not None and size < MIN_ITEMS):
        yield from items
        return
    from tqdm import tqdm

    yield from tqdm(
        items, desc=description, total=size, file=sys.stderr, leave=False, mininterval=0.5
    )
