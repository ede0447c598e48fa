"""Reading MovingAI grid maps (`.map`) and scenarios (`.scen`).

Formats (the public MovingAI benchmark; Sturtevant 2012, Stern et al. SoCS 2019):

- `.map`: a header `type octile`, `height H`, `width W`, `map`, then H rows of W characters.
  `.`, `G` and `S` are free; `@`, `O`, `T` and `W` are blocked; any other character is an error.
  Row 0 is the first row of the file, column 0 its first character; cell (x, y) is column x,
  row y.
- `.scen`, official: a first line `version 1`, then one agent per line, tab separated:
  `bucket map width height start_x start_y goal_x goal_y optimal_length`.
- `.scen`, plain: a first line with the number of agents, then `start_x start_y goal_x goal_y`
  per line (whitespace separated).

Every problem is an `InputError("FILE:LINE: message")`: one line naming the file and the line.
Blank lines of a scenario are skipped; lines of a map after its H rows must be blank.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...planners.instance import InputError, read_text
from ...planners.workspace import FreeCells

FREE_CHARS = ".GS"
BLOCKED_CHARS = "@OTW"

VENDORED_DIR = Path(__file__).resolve().parents[1] / "data" / "maps"

_LOOKUP = np.full(256, -1, dtype=np.int8)  # byte -> 1 free, 0 blocked, -1 unknown
_LOOKUP[np.frombuffer(FREE_CHARS.encode(), dtype=np.uint8)] = 1
_LOOKUP[np.frombuffer(BLOCKED_CHARS.encode(), dtype=np.uint8)] = 0


def vendored_map(name: str) -> Path:
    """Path of a map or scenario vendored in `stsf.benchmarks` (`data/maps/`): a file name such
    as "warehouse-10-20-10-2-1.map" or "room-32-32-4-random-1.scen"; a bare map name
    ("empty-16-16") means its `.map` file."""
    path = VENDORED_DIR / (name if name.endswith((".map", ".scen")) else name + ".map")
    if not path.is_file():
        known = sorted(p.name for p in VENDORED_DIR.glob("*.map"))
        raise FileNotFoundError(f"no vendored map file {name!r} (maps: {', '.join(known)})")
    return path


class SourceFile:
    """What was read from file `source` (as given, used in messages): its name and stem."""

    source: str

    @property
    def name(self) -> str:
        return Path(self.source).name

    @property
    def stem(self) -> str:
        return Path(self.source).stem


@dataclass(frozen=True, eq=False)
class GridMap(SourceFile, FreeCells):
    """A grid map: `free[y, x]` is True where cell (column x, row y) is free."""

    source: str  # the file name as given, used in messages
    free: np.ndarray  # (height, width) bool
    first_row_line: int  # line number (1-based) of row 0 in the file

    def is_free(self, x: int, y: int) -> bool:
        return 0 <= x < self.width and 0 <= y < self.height and bool(self.free[y, x])


@dataclass(frozen=True)
class ScenarioAgent:
    line: int  # 1-based line number in the scenario file
    start: tuple[int, int]  # (x, y)
    goal: tuple[int, int]
    map_name: str | None = None  # official format only
    map_size: tuple[int, int] | None = None  # (width, height), official format only
    optimal: float | None = None  # official format only


@dataclass(frozen=True, eq=False)
class Scenario(SourceFile):
    source: str
    format: str  # "official" | "plain"
    agents: tuple[ScenarioAgent, ...]
    header_line: int = 1

    def __len__(self) -> int:
        return len(self.agents)


def text_lines(text: str) -> list[str]:
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return [line[:-1] if line.endswith("\r") else line for line in lines]


# ----------------------------------------------------------------------------- .map


def read_map(path: str | Path) -> GridMap:
    """Parse a `.map` file; any problem is an `InputError` naming the file and the line."""
    src = str(path)
    lines = text_lines(read_text(path))

    def fail(lineno: int, msg: str) -> InputError:
        return InputError(f"{src}:{lineno}: {msg}")

    def header(k: int) -> list[str]:
        if k >= len(lines):
            raise fail(k + 1, "the file ends inside the header (expected type, height, width, map)")
        return lines[k].split()

    words = header(0)
    if len(words) != 2 or words[0].lower() != "type":
        raise fail(1, f"expected 'type octile', got {lines[0].strip()!r}")
    if words[1].lower() != "octile":
        raise fail(1, f"map type {words[1]!r} is not supported (expected 'type octile')")
    size: dict[str, int] = {}
    k = 1
    while True:
        words = header(k)
        key = words[0].lower() if words else ""
        if key == "map" and len(words) == 1:
            break
        if key in ("height", "width"):
            if key in size:
                raise fail(k + 1, f"{key!r} given twice")
            if len(words) != 2 or not re.fullmatch(r"\+?\d+", words[1]) or int(words[1]) < 1:
                raise fail(k + 1, f"{key!r} must be a positive integer, got {lines[k].strip()!r}")
            size[key] = int(words[1])
        else:
            missing = [h for h in ("height", "width") if h not in size]
            expected = f"'{missing[0]} N'" if missing else "'map'"
            raise fail(k + 1, f"expected {expected} in the header, got {lines[k].strip()!r}")
        k += 1
    for key in ("height", "width"):
        if key not in size:
            raise fail(k + 1, f"the header has no {key!r} line before 'map'")
    height, width = size["height"], size["width"]
    first = k + 1  # index into lines of row 0
    rows = lines[first : first + height]
    if len(rows) < height:
        raise fail(
            first + len(rows) + 1,
            f"the map has {len(rows)} rows, the header says height {height}",
        )
    for y, row in enumerate(rows):
        if len(row) != width:
            raise fail(first + y + 1, f"row {y} has {len(row)} characters, expected width {width}")
    for extra in range(first + height, len(lines)):
        if lines[extra].strip():
            raise fail(
                extra + 1,
                f"a row after the {height} rows of the map (the header says height {height})",
            )
    try:
        raw = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(height, width)
    except UnicodeEncodeError:
        raw = None
    if raw is None:
        for y, row in enumerate(rows):
            for x, ch in enumerate(row):
                if ord(ch) > 127:
                    raise fail(first + y + 1, f"column {x}: unknown map character {ch!r}")
    kind = _LOOKUP[raw]
    bad = np.argwhere(kind < 0)
    if len(bad):
        y, x = (int(v) for v in bad[0])
        raise fail(
            first + y + 1,
            f"column {x}: unknown map character {rows[y][x]!r} "
            f"(free: {' '.join(FREE_CHARS)}; blocked: {' '.join(BLOCKED_CHARS)})",
        )
    return GridMap(source=src, free=kind == 1, first_row_line=first + 1)


# ----------------------------------------------------------------------------- .scen


def _int_field(value: str, what: str, fail) -> int:
    if not re.fullmatch(r"[+-]?\d+", value):
        raise fail(f"{what} must be an integer, got {value!r}")
    return int(value)


def read_scenario(path: str | Path) -> Scenario:
    """Parse a `.scen` file in the official (`version 1`) or the plain (count first) format."""
    src = str(path)
    numbered = [(k + 1, line) for k, line in enumerate(text_lines(read_text(path))) if line.strip()]
    if not numbered:
        raise InputError(f"{src}:1: empty scenario (expected 'version 1' or an agent count)")
    head_no, head = numbered[0]
    words = head.split()
    agents: list[ScenarioAgent] = []
    if words[0].lower() == "version":
        if len(words) != 2 or not re.fullmatch(r"\d+(\.\d+)?", words[1]):
            raise InputError(f"{src}:{head_no}: expected 'version 1', got {head.strip()!r}")
        for lineno, line in numbered[1:]:
            agents.append(_official_agent(src, lineno, line))
        return Scenario(src, "official", tuple(agents), head_no)
    if len(words) != 1 or not re.fullmatch(r"\+?\d+", words[0]):
        raise InputError(
            f"{src}:{head_no}: expected 'version 1' (official format) or the number of agents "
            f"(plain format), got {head.strip()!r}"
        )
    count = int(words[0])
    for lineno, line in numbered[1:]:
        fields = line.split()

        def fail(msg: str, lineno=lineno) -> InputError:
            return InputError(f"{src}:{lineno}: {msg}")

        if len(fields) != 4:
            raise fail(f"expected 'start_x start_y goal_x goal_y', got {len(fields)} fields")
        sx, sy, gx, gy = (
            _int_field(v, w, fail)
            for v, w in zip(fields, ("start_x", "start_y", "goal_x", "goal_y"), strict=True)
        )
        agents.append(ScenarioAgent(lineno, (sx, sy), (gx, gy)))
    if len(agents) != count:
        raise InputError(
            f"{src}:{head_no}: the first line says {count} agents, the file has {len(agents)}"
        )
    return Scenario(src, "plain", tuple(agents), head_no)


def _official_agent(src: str, lineno: int, line: str) -> ScenarioAgent:
    def fail(msg: str) -> InputError:
        return InputError(f"{src}:{lineno}: {msg}")

    fields = line.rstrip("\r\n").split("\t")
    if len(fields) != 9:
        fields = line.split()
    if len(fields) != 9:
        raise fail(
            f"expected 9 tab-separated fields (bucket map width height start_x start_y goal_x "
            f"goal_y optimal_length), got {len(fields)}"
        )
    names = ("bucket", "map", "width", "height", "start_x", "start_y", "goal_x", "goal_y")
    ints = {n: _int_field(fields[k].strip(), n, fail) for k, n in enumerate(names) if n != "map"}
    try:
        optimal = float(fields[8])
    except ValueError:
        raise fail(f"optimal_length must be a number, got {fields[8].strip()!r}") from None
    if not math.isfinite(optimal):
        raise fail(f"optimal_length must be finite, got {fields[8].strip()!r}")
    return ScenarioAgent(
        lineno,
        (ints["start_x"], ints["start_y"]),
        (ints["goal_x"], ints["goal_y"]),
        map_name=fields[1].strip(),
        map_size=(ints["width"], ints["height"]),
        optimal=optimal,
    )


def check_agents(scenario: Scenario, agents: list[ScenarioAgent], grid: GridMap) -> None:
    """Agents inside the map on free cells, start != goal, starts distinct, goals distinct
    (reachability is checked by the path planner)."""
    src = scenario.source
    starts: dict[tuple[int, int], int] = {}
    goals: dict[tuple[int, int], int] = {}
    for agent in agents:

        def fail(msg: str, agent=agent) -> InputError:
            return InputError(f"{src}:{agent.line}: {msg}")

        if agent.map_size is not None and agent.map_size != (grid.width, grid.height):
            w, h = agent.map_size
            raise fail(
                f"the scenario is for a {w} x {h} map, {grid.name} is {grid.width} x {grid.height}"
            )
        for what, (x, y) in (("start", agent.start), ("goal", agent.goal)):
            if not (0 <= x < grid.width and 0 <= y < grid.height):
                raise fail(
                    f"{what} ({x}, {y}) is outside the {grid.width} x {grid.height} map {grid.name}"
                )
            if not grid.free[y, x]:
                raise fail(f"{what} ({x}, {y}) is a blocked cell of {grid.name}")
        if agent.start == agent.goal:
            raise fail(f"start and goal are the same cell {agent.start}")
        for what, seen, cell in (("start", starts, agent.start), ("goal", goals, agent.goal)):
            if cell in seen:
                raise fail(
                    f"duplicate {what} {cell}: also the {what} of the agent on line {seen[cell]}"
                )
            seen[cell] = agent.line


def pair_scenario(grid: GridMap, count: int, seed: int) -> str:
    """A `version 1` scenario of `count` random start/goal pairs (distinct starts, distinct
    goals, no agent's goal its own start) in the map's largest 4-connected region, which every
    4- and 8-connected solver can use: row k is agent k, so the first N rows are an N-agent
    instance, whatever the count. Seeded: the same map and seed give the same rows."""
    from scipy.ndimage import label

    labels, _ = label(grid.free)
    sizes = np.bincount(labels.ravel())[1:]
    cells = np.flatnonzero(labels.ravel() == 1 + int(np.argmax(sizes)))
    if count > len(cells) or count < 2:
        raise InputError(
            f"{grid.source}: its largest connected region has {len(cells)} cells, "
            f"{count} pairs asked"
        )
    # whole permutations, cut after the fix-up: the first N rows do not depend on `count`
    rng = np.random.default_rng(seed)
    starts, goals = rng.permutation(cells), rng.permutation(cells)
    same = np.flatnonzero(starts == goals)
    while len(same):  # an agent whose goal is its start: swap goals with the next agent
        k = int(same[0])
        goals[[k, (k + 1) % len(cells)]] = goals[[(k + 1) % len(cells), k]]
        same = np.flatnonzero(starts == goals)
    starts, goals = starts[:count], goals[:count]
    height, width = grid.free.shape
    lines = ["version 1"]
    for s, g in zip(starts.tolist(), goals.tolist(), strict=True):
        sx, sy, gx, gy = s % width, s // width, g % width, g // width
        distance = abs(sx - gx) + abs(sy - gy)  # the optimal length column: informational
        lines.append(f"0\t{grid.name}\t{width}\t{height}\t{sx}\t{sy}\t{gx}\t{gy}\t{distance}")
    return "\n".join(lines) + "\n"


__all__ = [
    "BLOCKED_CHARS",
    "FREE_CHARS",
    "GridMap",
    "Scenario",
    "ScenarioAgent",
    "check_agents",
    "pair_scenario",
    "read_map",
    "read_scenario",
    "vendored_map",
]
