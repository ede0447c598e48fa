"""The state of the simulator's event loop (execution.simulate; the loop itself is
`kernels.run`, on an executor's own state).

Events, in time order: an ideal robot arrives where it stops (its permission, its next hold,
its goal); a real robot reaches the next arc the executor watches on its path, and reports
there (`executor.report`), which lets others move on; a hold ends. A held robot's ideal robot
stops at the hold's arc and waits tau + the hold, so that the real robot is at rest there for
the whole hold; the executor is told (`executor.hold`) when its ideal robot stops. Under
`reorder` a robot that stops at a gate first has the robots it waits for report where they
are, then reports itself (the executor may switch their order then).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .kernels import OPEN_WAIT, STATE, WAITING


class Holds(NamedTuple):
    """Robot r's holds at [ptr[r], ptr[r + 1]), by arc; `start`: when each began (nan: not)."""

    ptr: np.ndarray
    arc: np.ndarray
    duration: np.ndarray
    start: np.ndarray


class Log(NamedTuple):
    """Wait records (rows: robot, gate, arc, from, until) and how many there are."""

    rows: np.ndarray
    count: np.ndarray


class Loop(NamedTuple):
    """The loop's own state: per robot [state, version of its motion (an arrival event of
    another version is stale), next hold, open wait record, version of its next report (one
    report event is live at a time: `_watch` makes the earlier ones stale)] and the arc it
    reports next; the event heap (times, rows [sequence, kind, robot, version]) ordered by
    (time, sequence); counters [heap size, sequence, events handled, reorder?]; the time now."""

    robot: np.ndarray
    watching: np.ndarray
    heap_t: np.ndarray
    heap: np.ndarray
    counters: np.ndarray
    now: np.ndarray


def new_loop(n: int, capacity: int, reorder: bool) -> Loop:
    robot = np.zeros((n, 5), np.int64)
    robot[:, STATE] = WAITING
    robot[:, OPEN_WAIT] = -1
    return Loop(
        robot,
        np.full(n, np.inf),
        np.zeros(capacity),
        np.zeros((capacity, 4), np.int64),
        np.array([0, 0, 0, int(reorder)], np.int64),
        np.zeros(1),
    )
