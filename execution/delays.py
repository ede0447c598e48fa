"""Delay specifications (`--delays`) and the check of an executed plan's holds.

A spec is a comma-separated list of items:

- `ROBOT@ARC:SECONDS`: robot ROBOT (its id), reaching arc ARC (metres along the path it
  follows), is held there at rest for SECONDS;
- `random:p=P,min=A,max=B`: every robot, with probability P, is held once, at an arc drawn
  uniformly along its path, for a duration drawn uniformly from [A, B] seconds (defaults 1 and
  10), from a generator seeded with the simulation's seed; `random:k=K,...` holds exactly K
  robots drawn uniformly instead.

An executed plan lists the holds it applied as {"robot", "arc", "start", "duration"}: the robot
is at rest at that arc from `start` to `start + duration` (`check_holds`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..planners.instance import Instance, finite_number, rest_to_rest_time
from ..planners.trajectory import Trajectory, evaluate_distance

HOLD_TOL = 1e-6  # metres and seconds


class DelaySpecError(ValueError):
    """A delay specification the instance cannot take; the message says which item and why."""


@dataclass(frozen=True)
class Hold:
    """Robot `robot` (index), reaching `arc`, is held there at rest for `duration` seconds."""

    robot: int
    arc: float
    duration: float


def parse_delays(spec: str, instance: Instance, seed: int = 0) -> list[Hold]:
    """The holds of `spec` on `instance` (robots on the paths they follow), sorted by robot
    and arc; `DelaySpecError` naming the item otherwise."""
    holds: list[Hold] = []
    items = [item.strip() for item in spec.split(",") if item.strip()]
    if not items:
        raise DelaySpecError("empty delay specification")
    k = 0
    while k < len(items):
        item = items[k]
        if item.startswith("random:") or item == "random":
            options = [item.partition(":")[2]] if ":" in item else []
            while k + 1 < len(items) and "=" in items[k + 1] and "@" not in items[k + 1]:
                k += 1
                options.append(items[k])
            p, low, high, count = _random_options(options, item)
            holds.extend(random_holds(instance, p, low, high, seed=seed, count=count))
        else:
            holds.append(_explicit_hold(item, instance))
        k += 1
    holds.sort(key=lambda h: (h.robot, h.arc))
    for a, b in zip(holds, holds[1:], strict=False):
        if a.robot == b.robot and a.arc == b.arc:
            rid = instance.robots[a.robot].id
            raise DelaySpecError(f"robot {rid!r} is held twice at arc {a.arc:g}")
    return holds


def _explicit_hold(item: str, instance: Instance) -> Hold:
    robot_id, at, rest = item.partition("@")
    arc_text, colon, seconds_text = rest.partition(":")
    if not at or not colon:
        raise DelaySpecError(f"item {item!r}: expected ROBOT@ARC:SECONDS or random:p=P,min=A,max=B")
    try:
        r = instance.index_of(robot_id)
    except KeyError:
        raise DelaySpecError(f"item {item!r}: no robot {robot_id!r} in the instance") from None
    arc, seconds = _number(arc_text, item, "ARC"), _number(seconds_text, item, "SECONDS")
    length = instance.robots[r].length
    if not 0.0 <= arc <= length:
        raise DelaySpecError(
            f"item {item!r}: ARC must lie on the robot's path, 0 to {length:.6g} m"
        )
    if seconds < 0:
        raise DelaySpecError(f"item {item!r}: SECONDS must be >= 0 (a negative duration)")
    return Hold(r, arc, seconds)


def _number(text: str, item: str, name: str) -> float:
    return finite_number(text, f"item {item!r}: {name}", DelaySpecError)


def _random_options(options: list[str], item: str) -> tuple[float, float, float, int | None]:
    values: dict[str, float] = {"min": 1.0, "max": 10.0}
    for option in options:
        key, eq, text = option.partition("=")
        if not eq or key not in ("p", "k", "min", "max"):
            raise DelaySpecError(f"item {item!r}: unknown option {option!r} (p=, k=, min=, max=)")
        values[key] = _number(text, item, key)
    if ("p" in values) == ("k" in values):
        raise DelaySpecError(
            f"item {item!r}: needs p=P (the probability a robot is held) or k=K (how many)"
        )
    if "p" in values and not 0.0 <= values["p"] <= 1.0:
        raise DelaySpecError(f"item {item!r}: p must lie in [0, 1]")
    count = None
    if "k" in values:
        if values["k"] != int(values["k"]) or values["k"] < 0:
            raise DelaySpecError(f"item {item!r}: k must be an integer >= 0")
        count = int(values["k"])
    if values["min"] < 0 or values["max"] < values["min"]:
        raise DelaySpecError(f"item {item!r}: needs 0 <= min <= max (no negative duration)")
    return values.get("p", 0.0), values["min"], values["max"], count


def random_holds(
    instance: Instance,
    p: float,
    low: float,
    high: float,
    seed: int = 0,
    count: int | None = None,
) -> list[Hold]:
    """Each robot held with probability p (or exactly `count` robots, drawn uniformly), once,
    at a uniform arc of its path, for a uniform duration in [low, high]; the same seed draws
    the same holds."""
    rng = np.random.default_rng(seed)
    n = instance.n
    if count is None:
        held = rng.random(n) < p
    else:
        held = np.zeros(n, dtype=bool)
        held[rng.choice(n, size=min(count, n), replace=False)] = True
    where = rng.random(n)
    duration = rng.uniform(low, high, n)
    return [
        Hold(r, float(where[r] * instance.robots[r].length), float(duration[r]))
        for r in range(n)
        if held[r]
    ]


def hold_bound(instance: Instance, holds: list[Hold]) -> float:
    """A lower bound on R_A of any execution with these holds: the static bound,
    and every held robot alone on its path, rest to rest up to its hold, held, rest to rest on
    (it must come to rest there within amax)."""
    bound = instance.static_bound()
    for h in holds:
        robot = instance.robots[h.robot]
        parts = [
            rest_to_rest_time(x, robot.vmax, robot.amax) if x > 0 else 0.0
            for x in (h.arc, robot.length - h.arc)
        ]
        bound = max(bound, parts[0] + h.duration + parts[1])
    return bound


def hold_records(instance: Instance, applied: list[tuple[Hold, float]]) -> list[dict[str, Any]]:
    """The `delays` entries of an executed plan: (hold, start) -> {robot, arc, start, duration}."""
    return [
        {
            "robot": instance.robots[h.robot].id,
            "arc": h.arc,
            "start": start,
            "duration": h.duration,
        }
        for h, start in applied
    ]


def check_holds(
    instance: Instance, trajectories: list[Trajectory], delays: Any, tol: float = HOLD_TOL
) -> list[str]:
    """Errors of an executed plan's `delays` (trajectories in the instance's robot order, on
    the robots' followed paths): each entry names a robot of the instance, an arc on its path,
    and the robot is at rest at that arc from `start` to `start + duration`."""
    if not isinstance(delays, list):
        return ["field 'delays' must be a list"]
    errors = []
    ids = {r.id for r in instance.robots}
    for k, entry in enumerate(delays):
        where = f"delays[{k}]"
        if not isinstance(entry, dict) or entry.get("robot") not in ids:
            errors.append(f"{where}: 'robot' must be a robot id of the instance")
            continue
        values = [entry.get(key) for key in ("arc", "start", "duration")]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            errors.append(f"{where}: 'arc', 'start' and 'duration' must be numbers")
            continue
        arc, start, duration = (float(v) for v in values)
        if duration < 0:
            errors.append(f"{where}: negative duration {duration:g}")
            continue
        knots = trajectories[instance.index_of(entry["robot"])].knots
        times = np.array([start, start + duration])
        inside = knots[(knots[:, 0] > start) & (knots[:, 0] < start + duration)]
        d = np.concatenate([evaluate_distance(knots, times), inside[:, 1]])
        v = inside[:, 2]
        if np.any(np.abs(d - arc) > tol) or np.any(v > tol):
            errors.append(
                f"{where}: robot {entry['robot']!r} is not at rest at arc {arc:.6g} from "
                f"{start:.6g} s for {duration:.6g} s"
            )
    return errors
