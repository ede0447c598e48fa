"""Discrete MAPF plans as input: `import_mapf_plan`, `execute_plan` and `stsf import mapf-plan`.

A discrete multi-agent path finding (MAPF) plan gives every agent a grid cell per timestep.
Two formats are read:

- LaCAM (`result.txt`): `key=value` header lines (`agents`, `map_file`, `solver`, `solved`,
  `soc`, `makespan`, `starts=(x,y),...`, `goals=...`, ...), then `solution=` and one line per
  timestep `t:(x,y),(x,y),...,` with every agent's cell in scenario order, x the column and y
  the row.
- EECBS / MAPF-LNS2 / PBS (`--outputPaths`): one line per agent, `Agent i: (a,b)->(a,b)->...->`,
  its cell per timestep until it reaches its goal (it stays there afterwards). These solvers
  write (row, col); the order is detected from the scenario's starts when one is given (the
  order that matches every start), else (row, col) is assumed.

The instance has the plan's paths: robot a_k follows agent k's cells through their centres
((x + 0.5) cell, (y + 0.5) cell), waits dropped and collinear points merged; blocked cells are
its obstacles and the map its free-space grid, as `import movingai` writes them. A plan is
checked before anything is written: every cell inside the map and free, every step a wait, a
4-neighbour move or a diagonal one that cuts no blocked corner, one position per agent per
timestep, distinct starts and goals, and (with a scenario) the scenario's starts and goals.

Execution (MAPF-POST, Hoenig et al. 2016): the plan fixes an order per box of the conflict
model -- which robot clears it first, read off the plan's motion (piecewise linear between
timesteps, `milp.orders`) -- and `execute_plan` schedules every robot as early as those orders,
its vmax and amax allow (`earliest_schedule`), moves that schedule earlier under the cruise
bounds where robots pass at speed (handover compaction, DESIGN §13, as `stsf-lns` does on
maps), realizes and verifies it. Orders the box model cannot keep (two robots inside one box at
once: synchronised following, rotations) are reported with the robots involved instead.
"""

from __future__ import annotations

import hashlib
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...heuristics.execute import Execution, execute
from ...paths.mapf import plan_path
from ...planners.base import PlanResult, Status, Termination
from ...planners.instance import InputError, Instance, Robot, read_text
from ...planners.workspace import GridSpace
from .mapimport import (
    Range,
    blocked_polygons,
    check_robot_parameters,
    draw_values,
    is_range,
    range_meta,
)
from .movingai import (
    GridMap,
    Scenario,
    SourceFile,
    check_agents,
    read_map,
    read_scenario,
    text_lines,
)

FORMATS = ("lacam", "eecbs")
PLANNER_NAME = "mapf-plan"

_INT = re.compile(r"[+-]?\d+")
_LACAM_ROW = re.compile(r"\s*(?:\(\s*-?\d+\s*,\s*-?\d+\s*\)\s*,?\s*)*")
_EECBS_ROW = re.compile(r"\s*(?:\(\s*-?\d+\s*,\s*-?\d+\s*\)\s*(?:->)?\s*)*")
_TOKEN = re.compile(r"\(([^()]*)\)")
_LACAM_STEP = re.compile(r"\s*(\d+)\s*:(.*)")
_EECBS_AGENT = re.compile(r"\s*Agent\s+(\d+)\s*:(.*)")


@dataclass(frozen=True, eq=False)
class MapfPlan(SourceFile):
    """A parsed plan: `cells[t, k]` is agent k's cell (x, y) at timestep t (agents that finished
    earlier repeated at their goal), whatever order the file wrote."""

    source: str
    format: str  # "lacam" | "eecbs"
    axis: str  # "xy" | "row-col": the order of the file's coordinate pairs
    cells: np.ndarray  # (T + 1, N, 2) int64, (x, y)
    header: dict[str, tuple[int, str]]  # LaCAM header: key -> (line, value)
    step_line: np.ndarray | None  # LaCAM: line of every timestep
    agent_line: np.ndarray | None  # EECBS: line of every agent
    sha256: str

    @property
    def n(self) -> int:
        return int(self.cells.shape[1])

    @property
    def steps(self) -> int:
        """Timesteps in the file after the first (LaCAM's makespan)."""
        return int(self.cells.shape[0] - 1)

    @property
    def solver(self) -> str | None:
        return self.header["solver"][1].strip() if "solver" in self.header else None

    def arrivals(self) -> np.ndarray:
        """Per agent, the first timestep from which it stays at its final cell."""
        moved = np.any(self.cells != self.cells[-1][None], axis=2)  # (T + 1, N)
        last = np.where(moved.any(axis=0), self.steps + 1 - np.argmax(moved[::-1], axis=0), 0)
        return last.astype(np.int64)

    @property
    def makespan(self) -> int:
        """The last arrival (timesteps)."""
        return int(self.arrivals().max()) if self.n else 0

    @property
    def soc(self) -> int:
        """Sum of costs: the sum of the arrivals (timesteps)."""
        return int(self.arrivals().sum())

    def where(self, t: int, agent: int) -> str:
        """FILE:LINE of agent's position at timestep t."""
        if self.step_line is not None:
            return f"{self.source}:{int(self.step_line[t])}"
        assert self.agent_line is not None
        return f"{self.source}:{int(self.agent_line[agent])}"

    def at(self, t: int, agent: int) -> str:
        """'agent k at timestep t': with `where`, what an error names (an EECBS line holds
        every timestep of one agent)."""
        return f"agent {agent} at timestep {t}"

    def show(self, xy: np.ndarray | tuple[int, int]) -> str:
        """A cell as the file writes it."""
        x, y = (int(v) for v in xy)
        return f"(row, col) = ({y}, {x})" if self.axis == "row-col" else f"(x, y) = ({x}, {y})"


# ----------------------------------------------------------------------------- parsing


def read_plan(path: str | Path, scenario: Scenario | None = None) -> MapfPlan:
    """Parse a LaCAM or EECBS plan. The scenario (if any) decides EECBS's axis order; every
    problem is an `InputError("FILE:LINE: message")`."""
    src = str(path)
    text = read_text(path)
    lines = text_lines(text)
    sha = hashlib.sha256(text.encode()).hexdigest()[:16]
    first = next((k for k, line in enumerate(lines) if line.strip()), None)
    if first is None:
        raise InputError(
            f"{src}:1: empty plan (expected LaCAM's 'key=value' header and "
            "'solution=', or EECBS's 'Agent 0: (row,col)->...')"
        )
    if _EECBS_AGENT.match(lines[first]):
        return _read_eecbs(src, lines, scenario, sha)
    return _read_lacam(src, lines, sha)


def _positions(src: str, lineno: int, text: str, strict: re.Pattern, sep: str) -> np.ndarray:
    """(k, 2) integer pairs of a row `(a,b)SEP(a,b)SEP...` as written."""
    if strict.fullmatch(text):
        return np.array(_INT.findall(text), dtype=np.int64).reshape(-1, 2)
    for m in _TOKEN.finditer(text):
        fields = [f.strip() for f in m.group(1).split(",")]
        if len(fields) != 2 or not all(_INT.fullmatch(f) for f in fields):
            raise InputError(
                f"{src}:{lineno}: position {m.group(0)!r}: expected two integer coordinates"
            )
    rest = _TOKEN.sub(" ", text)
    bad = re.sub(rf"(?:\s|{re.escape(sep)})+", "", rest)
    raise InputError(
        f"{src}:{lineno}: unexpected text {bad[:20]!r} (expected positions '(a,b){sep}(a,b)...')"
    )


def _read_lacam(src: str, lines: list[str], sha: str) -> MapfPlan:
    header: dict[str, tuple[int, str]] = {}
    k = 0
    while k < len(lines) and lines[k].strip() != "solution=":
        line = lines[k]
        if line.strip():
            key, sep, value = line.partition("=")
            if _LACAM_STEP.match(line) and "=" not in line:
                raise InputError(
                    f"{src}:{k + 1}: a timestep before 'solution=' (the line 'solution=' is "
                    "missing)"
                )
            if not sep or not key.strip():
                raise InputError(
                    f"{src}:{k + 1}: expected a 'key=value' header line or 'solution=' "
                    f"(LaCAM format), got {line.strip()[:40]!r}"
                )
            header[key.strip()] = (k + 1, value)
        k += 1
    if k == len(lines):
        raise InputError(
            f"{src}:{len(lines)}: no 'solution=' line: not a LaCAM plan with a solution"
            + (" (the header says solved=0)" if _header_value(header, "solved") == "0" else "")
        )
    rows: list[np.ndarray] = []
    row_lines: list[int] = []
    expected = _header_int(src, header, "agents")
    for j in range(k + 1, len(lines)):
        line = lines[j]
        if not line.strip():
            continue
        m = _LACAM_STEP.fullmatch(line)
        if m is None:
            raise InputError(f"{src}:{j + 1}: expected 't:(x,y),(x,y),...', got {line[:40]!r}")
        t = int(m.group(1))
        if t != len(rows):
            raise InputError(f"{src}:{j + 1}: expected timestep {len(rows)}, got {t}")
        pos = _positions(src, j + 1, m.group(2), _LACAM_ROW, ",")
        if expected is None:
            expected = len(pos)
        if len(pos) != expected:
            what = "agents=" if "agents" in header else "timestep 0 has"
            raise InputError(
                f"{src}:{j + 1}: timestep {t} has {len(pos)} positions, expected {expected} "
                f"({what} {expected})"
            )
        rows.append(pos)
        row_lines.append(j + 1)
    if not rows:
        raise InputError(f"{src}:{k + 1}: 'solution=' is followed by no timestep")
    if expected == 0:
        raise InputError(f"{src}:{row_lines[0]}: the plan has no agents")
    plan = MapfPlan(
        source=src,
        format="lacam",
        axis="xy",
        cells=np.stack(rows),
        header=header,
        step_line=np.array(row_lines, dtype=np.int64),
        agent_line=None,
        sha256=sha,
    )
    _check_lacam_header(plan)
    return plan


def _header_value(header: dict[str, tuple[int, str]], key: str) -> str | None:
    return header[key][1].strip() if key in header else None


def _header_int(src: str, header: dict[str, tuple[int, str]], key: str) -> int | None:
    if key not in header:
        return None
    line, value = header[key]
    if not _INT.fullmatch(value.strip()) or int(value) < 0:
        raise InputError(f"{src}:{line}: {key}= must be a non-negative integer, got {value!r}")
    return int(value)


def _check_lacam_header(plan: MapfPlan) -> None:
    """The header's starts/goals are the first/last timestep and its makespan/soc the plan's."""
    src, header = plan.source, plan.header
    for key, t in (("starts", 0), ("goals", plan.steps)):
        if key not in header:
            continue
        line, value = header[key]
        pos = _positions(src, line, value, _LACAM_ROW, ",")
        if len(pos) != plan.n:
            raise InputError(f"{src}:{line}: {key}= has {len(pos)} cells, the plan {plan.n} agents")
        bad = np.flatnonzero(np.any(pos != plan.cells[t], axis=1))
        if len(bad):
            a = int(bad[0])
            raise InputError(
                f"{src}:{line}: {key}= gives agent {a} {plan.show(pos[a])}, timestep {t} "
                f"({plan.where(t, a)}) has {plan.show(plan.cells[t, a])}"
            )
    for key, actual in (("makespan", plan.steps), ("soc", plan.soc)):
        claimed = _header_int(src, header, key)
        if claimed is not None and claimed != actual:
            raise InputError(
                f"{src}:{header[key][0]}: {key}={claimed}, but the plan's {key} is {actual}"
                + (" (a truncated file?)" if key == "makespan" else "")
            )


def _read_eecbs(src: str, lines: list[str], scenario: Scenario | None, sha: str) -> MapfPlan:
    paths: list[np.ndarray] = []
    agent_lines: list[int] = []
    for j, line in enumerate(lines):
        if not line.strip():
            continue
        m = _EECBS_AGENT.fullmatch(line)
        if m is None:
            raise InputError(
                f"{src}:{j + 1}: expected 'Agent {len(paths)}: (row,col)->(row,col)->...', "
                f"got {line.strip()[:40]!r}"
            )
        if int(m.group(1)) != len(paths):
            raise InputError(
                f"{src}:{j + 1}: expected 'Agent {len(paths)}:', got 'Agent {m.group(1)}:'"
            )
        pos = _positions(src, j + 1, m.group(2), _EECBS_ROW, "->")
        if not len(pos):
            raise InputError(f"{src}:{j + 1}: agent {len(paths)} has an empty path")
        paths.append(pos)
        agent_lines.append(j + 1)
    axis = _detect_axis(src, paths, agent_lines, scenario)
    steps = max(len(p) for p in paths)
    cells = np.empty((steps, len(paths), 2), dtype=np.int64)
    for a, pos in enumerate(paths):
        xy = pos[:, ::-1] if axis == "row-col" else pos
        cells[: len(xy), a] = xy
        cells[len(xy) :, a] = xy[-1]  # parked at its goal after its path ends
    return MapfPlan(
        source=src,
        format="eecbs",
        axis=axis,
        cells=cells,
        header={},
        step_line=None,
        agent_line=np.array(agent_lines, dtype=np.int64),
        sha256=sha,
    )


def _detect_axis(
    src: str, paths: list[np.ndarray], agent_lines: list[int], scenario: Scenario | None
) -> str:
    """(row, col) or (x, y): the order in which every agent's first cell is its scenario start
    ((row, col) when both are, or without a scenario: what EECBS writes)."""
    if scenario is None:
        return "row-col"
    n = min(len(paths), len(scenario))
    firsts = np.array([p[0] for p in paths[:n]], dtype=np.int64).reshape(-1, 2)
    starts = np.array([a.start for a in scenario.agents[:n]], dtype=np.int64).reshape(-1, 2)
    bad_rc = np.flatnonzero(np.any(firsts[:, ::-1] != starts, axis=1))
    bad_xy = np.flatnonzero(np.any(firsts != starts, axis=1))
    if not len(bad_rc):
        return "row-col"
    if not len(bad_xy):
        return "xy"
    a = int(max(bad_rc[0], bad_xy[0]))  # the first agent that breaks the order before it
    fa, fb = (int(v) for v in firsts[a])
    sx, sy = scenario.agents[a].start
    raise InputError(
        f"{src}:{agent_lines[a]}: agent {a} starts at ({fa},{fb}), which is the scenario's "
        f"start (x, y) = ({sx}, {sy}) (line {scenario.agents[a].line} of {scenario.name}) "
        f"neither as (row, col) nor as (x, y)"
        + (f" in the order agents 0-{a - 1} follow" if a else "")
    )


# ----------------------------------------------------------------------------- checks


def check_plan(plan: MapfPlan, grid: GridMap, scenario: Scenario | None) -> None:
    """Cells inside and free, moves of one cell (no corner cutting), agents that move, distinct
    starts and goals and, with a scenario, its first N agents' starts and goals."""
    cells = plan.cells
    x, y = cells[..., 0], cells[..., 1]
    outside = (x < 0) | (x >= grid.width) | (y < 0) | (y >= grid.height)
    if outside.any():
        t, a = _first(outside)
        raise InputError(
            f"{plan.where(t, a)}: {plan.at(t, a)}: cell {plan.show(cells[t, a])} is outside "
            f"the {grid.width} x {grid.height} map {grid.name}"
        )
    blocked = ~grid.free[y, x]
    if blocked.any():
        t, a = _first(blocked)
        raise InputError(
            f"{plan.where(t, a)}: {plan.at(t, a)}: cell {plan.show(cells[t, a])} is a blocked "
            f"cell of {grid.name}"
        )
    step = np.diff(cells, axis=0)
    jump = np.abs(step).max(axis=2) > 1
    if jump.any():
        t, a = _first(jump)
        raise InputError(
            f"{plan.where(t + 1, a)}: {plan.at(t + 1, a)}: moves from "
            f"{plan.show(cells[t, a])} to {plan.show(cells[t + 1, a])}, more than one cell"
        )
    diagonal = np.all(step != 0, axis=2)
    if diagonal.any():
        ts, As = np.nonzero(diagonal)
        src = cells[ts, As]
        dst = cells[ts + 1, As]
        cut = ~grid.free[src[:, 1], dst[:, 0]] | ~grid.free[dst[:, 1], src[:, 0]]
        if cut.any():
            k = int(np.argmax(cut))
            t, a = int(ts[k]), int(As[k])
            corner = (dst[k, 0], src[k, 1])  # the two cells the move passes between
            if grid.free[corner[1], corner[0]]:
                corner = (src[k, 0], dst[k, 1])
            raise InputError(
                f"{plan.where(t + 1, a)}: {plan.at(t + 1, a)}: the diagonal move from "
                f"{plan.show(cells[t, a])} to {plan.show(cells[t + 1, a])} cuts the corner of "
                f"the blocked cell {plan.show(corner)}"
            )
    still = ~np.any(cells != cells[0][None], axis=(0, 2))
    if still.any():
        a = int(np.argmax(still))
        raise InputError(
            f"{plan.where(0, a)}: agent {a} never leaves {plan.show(cells[0, a])}: a robot "
            f"needs a path of positive length"
        )
    for label, t in (("start", 0), ("goal", plan.steps)):
        _, first_of, counts = np.unique(cells[t], axis=0, return_index=True, return_counts=True)
        if np.any(counts > 1):
            c = cells[t][first_of[np.argmax(counts > 1)]]
            same = np.flatnonzero(np.all(cells[t] == c, axis=1))
            raise InputError(
                f"{plan.where(t, int(same[1]))}: agents {int(same[0])} and {int(same[1])} have "
                f"the same {label} {plan.show(c)}"
            )
    if scenario is None:
        return
    if plan.n > len(scenario):
        raise InputError(
            f"{plan.where(0, len(scenario))}: the plan has {plan.n} agents, the scenario "
            f"{scenario.name} only {len(scenario)}"
        )
    agents = list(scenario.agents[: plan.n])
    check_agents(scenario, agents, grid)
    for label, t in (("start", 0), ("goal", plan.steps)):
        want = np.array([getattr(a, label) for a in agents], dtype=np.int64)
        bad = np.flatnonzero(np.any(cells[t] != want, axis=1))
        if len(bad):
            a = int(bad[0])
            verb = "starts" if label == "start" else "ends"
            raise InputError(
                f"{plan.where(t, a)}: agent {a} {verb} at {plan.show(cells[t, a])}, its "
                f"{label} in {scenario.name} (line {agents[a].line}) is {plan.show(want[a])}"
            )


def _first(mask: np.ndarray) -> tuple[int, int]:
    """(t, agent) of the first True in timestep order."""
    t, a = np.unravel_index(int(np.argmax(mask)), mask.shape)
    return int(t), int(a)


# ----------------------------------------------------------------------------- import


@dataclass
class MapfPlanImport:
    """The instance of a plan and, per robot, the plan's motion along its path: arc length
    `arcs[k][t]` (metres) at timestep t (the motion is linear in between)."""

    instance: Instance
    plan: MapfPlan
    grid: GridMap
    scenario: Scenario | None
    arcs: list[np.ndarray]
    step_seconds: float  # the duration of a timestep the plan's motion is read with
    seconds: float  # wall-clock import time

    def times(self) -> np.ndarray:
        return np.arange(self.plan.steps + 1) * self.step_seconds


def _name(grid: GridMap, plan: MapfPlan, seeded: bool, seed: int) -> str:
    stem = plan.stem
    name = stem if stem.startswith(grid.stem) else f"{grid.stem}-{stem}"
    return name + (f"-s{seed}" if seeded else "")


def import_mapf_plan(
    map_path: str | Path,
    plan_file: str | Path,
    scen_path: str | Path | None = None,
    cell: float = 1.0,
    radius: Range = 0.3,
    vmax: Range = 1.0,
    amax: Range = 1.0,
    seed: int = 1,
) -> MapfPlanImport:
    """Build the instance of a discrete plan on a MovingAI map (module docstring).

    `radius`, `vmax`, `amax`: a value or a (lo, hi) range drawn per robot with the seed, as
    `import movingai` draws them. Bad files raise `InputError`, bad parameters `ParameterError`.
    """
    t0 = time.perf_counter()
    cell = check_robot_parameters(cell, radius, vmax, amax)
    grid = read_map(map_path)
    scenario = read_scenario(scen_path) if scen_path is not None else None
    plan = read_plan(plan_file, scenario)
    _check_map_name(plan, grid)
    check_plan(plan, grid, scenario)

    n = plan.n
    radii = draw_values(radius, n, seed, "radius")
    vmaxs = draw_values(vmax, n, seed, "vmax")
    amaxs = draw_values(amax, n, seed, "amax")
    robots, arcs = [], []
    for k in range(n):
        points, arc = plan_path(plan.cells[:, k], cell)
        robot = Robot(f"a{k}", float(radii[k]), float(vmaxs[k]), float(amaxs[k]), points)
        arcs.append(arc * (robot.length / arc[-1]))  # the same rounding as the path's length
        robots.append(robot)
    seeded = any(is_range(v) for v in (radius, vmax, amax))
    moves = np.abs(np.diff(plan.cells, axis=0)).sum(axis=2)
    meta: dict[str, Any] = {
        "family": "mapf-plan",
        "map": grid.name,
        "plan": plan.name,
        "plan_format": plan.format,
        "plan_axis": plan.axis,
        "plan_sha256": plan.sha256,
        "scenario": scenario.name if scenario is not None else None,
        "solver": plan.solver,
        "agents": n,
        "makespan": plan.makespan,
        "soc": plan.soc,
        "steps": plan.steps,
        "moves": {
            "orthogonal": int(np.sum(moves == 1)),
            "diagonal": int(np.sum(moves == 2)),
            "waits": int(np.sum(moves == 0)),
        },
        "cell": cell,
        "radius": range_meta(radius),
        "vmax": range_meta(vmax),
        "amax": range_meta(amax),
        "seed": int(seed),
        "map_size": [grid.width, grid.height],
        "y_axis": "down",
    }
    instance = Instance(
        name=_name(grid, plan, seeded, seed),
        robots=tuple(robots),
        meta=meta,
        obstacles=blocked_polygons(grid.free, cell),
        grid=GridSpace(cell, grid.free),
    )
    instance.check_obstacles(plan.source)
    return MapfPlanImport(
        instance=instance,
        plan=plan,
        grid=grid,
        scenario=scenario,
        arcs=arcs,
        step_seconds=cell / float(np.min(vmaxs)),
        seconds=time.perf_counter() - t0,
    )


def _check_map_name(plan: MapfPlan, grid: GridMap) -> None:
    named = _header_value(plan.header, "map_file")
    if named and Path(named).name != grid.name:
        print(
            f"stsf: import mapf-plan: warning: {plan.source}:{plan.header['map_file'][0]}: the "
            f"plan is for map_file={named}, MAP is {grid.name}",
            file=sys.stderr,
        )


# ----------------------------------------------------------------------------- execution


def execute_plan(
    imported: MapfPlanImport, slice_factor: float | None = None, execution: str = "auto"
) -> Execution:
    """The plan executed as `execution` says (`heuristics.execute.EXECUTIONS`: the one executor of
    discrete plans, the one `stsf-lns` uses), with the plan's own figures in its stats; no
    motion when it cannot be, the reason naming the robots."""
    t0 = time.perf_counter()
    executed = execute(imported.instance, imported.arcs, execution, slice_factor)
    executed.stats.update(_plan_stats(imported), seconds=time.perf_counter() - t0)
    return executed


def executed_result(executed: Execution) -> PlanResult:
    """The plan result of an execution that has a motion."""
    return PlanResult(
        Status.FEASIBLE,
        Termination.CONVERGED,
        trajectories=executed.trajectories,
        computation_time=executed.stats.get("seconds"),
        stats=executed.stats,
        schedule=executed.schedule,
    )


def _plan_stats(imported: MapfPlanImport) -> dict[str, Any]:
    return {
        "plan_makespan": imported.plan.makespan,
        "plan_soc": imported.plan.soc,
        "plan_seconds": imported.plan.makespan * imported.step_seconds,
        "static_bound": imported.instance.static_bound(),
    }


__all__ = [
    "FORMATS",
    "MapfPlan",
    "MapfPlanImport",
    "check_plan",
    "execute_plan",
    "executed_result",
    "import_mapf_plan",
    "read_plan",
]
