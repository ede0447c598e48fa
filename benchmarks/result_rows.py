"""Result rows of benchmark runs (DESIGN §12): the one owner of the row.

A row describes one run (one planner on one instance with its options): its identity, what the
planner answered, the verified R_C / R_A / R_T, and where and when it ran. This module holds
everything about rows, so that the harness, the reports, the regression check and `bench-rt`
read and write them in one way:

- the schema (`COLUMNS`, the typed column sets; files of an older schema load, with None in the
  `ADDED_COLUMNS` and old names mapped by `RENAMED_COLUMNS`);
- the files: CSV (authoritative) and its JSONL twin (`load_results`, `ResultStore`), JSON-valued
  columns as JSON strings in CSV, the resume key (`result_key`, `row_key`);
- the row of a run: `new_row` (identity), `fill_from_record` (from a verified `RunRecord`),
  `failure_row` (timeout, error); R_T is `stsf.planners.base.response_time`;
- what a run came to (`outcome`) and the label of its series (`series_labels`: planner, the
  options that vary, the stopping rule where it is not the planner's default);
- rows typed for reports (`normalize_row`, `typed_rows`, `load_rows`).

`trace` is the anytime trace: [[wall_seconds, best_R_A], ...], one entry per iteration (STSF) or
incumbent (exact solvers).
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import functools
import inspect
import json
import math
import os
import platform
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from ..planners.base import response_time
from ..planners.instance import InputError
from ..planners.registry import get_spec
from ..planners.run import RunRecord, solver_versions
from .errors import one_line

if TYPE_CHECKING:
    pass

Row = dict[str, Any]

COLUMNS: tuple[str, ...] = (
    "instance",  # instance name, e.g. paper-n40-s3
    "family",
    "n_robots",
    "seed",
    "map",  # MovingAI map file name of a map instance (instance meta "map"), else empty
    "paths",  # path mode of a map instance: congestion | avoid-endpoints | shortest (meta "paths")
    "scenario",  # MovingAI scenario file name of a map instance (meta "scenario"), else empty
    "import_time",  # seconds the map import took (path choice included; outside R_C), else empty
    "planner",  # registry name
    "options",  # JSON object of the planner's constructor options
    "status",  # optimal | feasible | infeasible | no_solution | timeout | error
    "valid",  # the plan passed planners.verify (false without a plan)
    "computation_time",  # R_C, s
    "actuation_time",  # R_A, s (empty unless valid)
    "response_time",  # R_T = R_C + R_A, s (empty unless valid)
    "lower_bound",  # proven bound on R_A reported by the planner, s
    "static_bound",  # the static bound: max over robots of the solo rest-to-rest time, s
    "reference",  # another tool's makespan on the same map, scenario and N (--reference), s
    "reference_name",  # the tool (the reference file's `tool` column or its stem)
    "gap",  # (R_A - best proven bound) / R_A
    # min over robot pairs of the closest distance / (r_i + r_j), exact (planners.verify), for
    # every plan the verifier could evaluate, valid or not: < 1 is a collision; empty without a
    # plan, or when no two paths come within the safety distance (nobody then goes below 1)
    "min_separation",
    "iterations",
    "boxes",
    "time_limit",
    "threads",
    "termination",
    "message",  # error text or planner message
    "solver_versions",  # JSON object
    "machine",
    "git_commit",
    "started_at",  # ISO 8601 UTC
    "wall_time",  # seconds of the whole job, verification included
    "trace",  # JSON list of [wall_seconds, best_R_A]
)

# The columns of a map run's identity (None for generated instances).
MAP_COLUMNS: tuple[str, ...] = (
    "map",
    "paths",
    "scenario",
    "import_time",
    "reference",
    "reference_name",
)
# Columns added after the first version of the schema: results files written before them load
# with None in these columns, and appending to such a file rewrites it with the current header.
ADDED_COLUMNS: tuple[str, ...] = (*MAP_COLUMNS, "min_separation")

# Statuses a harness row can have beyond the planner statuses; their `termination` is
# "killed" (timeout) or "crashed" (error).
HARNESS_STATUSES = ("timeout", "error")

# Typed columns (the others are strings).
INT_COLUMNS = frozenset({"n_robots", "seed", "iterations", "boxes", "threads"})
FLOAT_COLUMNS = frozenset(
    {
        "computation_time",
        "actuation_time",
        "response_time",
        "lower_bound",
        "static_bound",
        "import_time",
        "reference",
        "gap",
        "min_separation",
        "time_limit",
        "wall_time",
    }
)
BOOL_COLUMNS = frozenset({"valid"})
JSON_COLUMNS = frozenset({"options", "solver_versions", "trace"})
# Text columns that are None (an empty CSV cell) when they do not apply.
NULLABLE_TEXT_COLUMNS = frozenset({"map", "paths", "scenario", "reference_name"})

# Columns renamed since: old files' headers and JSON keys are read under the new name.
RENAMED_COLUMNS = {"static_lb": "static_bound"}
# Terminations renamed since: a proof of optimality or infeasibility is `proven` (the status
# says which); old rows are read under the new name.
RENAMED_TERMINATIONS = {"optimal": "proven", "infeasible": "proven"}

# The columns a run's identity fills in (`new_row`): set before the run, copied by the harness.
IDENTITY_COLUMNS: tuple[str, ...] = (
    "instance",
    "family",
    "n_robots",
    "seed",
    *MAP_COLUMNS,
    "planner",
    "options",
    "static_bound",
    "time_limit",
    "threads",
    "git_commit",
)

# What a run can come to (`outcome`).
OUTCOMES = ("valid", "invalid", "no_solution", "infeasible", "timeout", "error")


# Columns a results file needs to be read as one.
REQUIRED_COLUMNS = ("instance", "planner", "status", "valid")


# ----------------------------------------------------------------------------- keys


def canonical_json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def result_key(
    instance: str, planner: str, options: Mapping[str, Any], time_limit: float, threads: int
) -> tuple[str, str, str, str, int]:
    """The resume key of a row: a run is done when a row with this key exists."""
    return (instance, planner, canonical_json(dict(options)), repr(float(time_limit)), int(threads))


def row_key(row: Mapping[str, Any]) -> tuple[str, str, str, str, int]:
    return result_key(
        row["instance"], row["planner"], row["options"] or {}, row["time_limit"], row["threads"]
    )


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, dict | list | tuple):
        return canonical_json(value)
    return one_line(str(value), limit=10_000)


def _parse_cell(column: str, text: str) -> Any:
    if column in INT_COLUMNS:
        return int(text) if text != "" else None
    if column in FLOAT_COLUMNS:
        return float(text) if text != "" else None
    if column in BOOL_COLUMNS:
        if text not in ("true", "false", ""):
            raise ValueError(f"expected true or false, got {text!r}")
        return None if text == "" else text == "true"
    if column in JSON_COLUMNS:
        return json.loads(text) if text != "" else None
    if column in NULLABLE_TEXT_COLUMNS:
        return text if text != "" else None
    return text


def _jsonl_row(row: Mapping[str, Any]) -> str:
    return json.dumps({c: row.get(c) for c in COLUMNS}, separators=(",", ":"))


def read_csv(path: Path) -> tuple[list[dict], bool, list[str]]:
    """Typed rows, whether the file ends in a torn row (an interrupted write), and the header."""
    text = path.read_text(encoding="utf-8")
    partial = bool(text) and not text.endswith("\n")
    lines = text.splitlines()
    if partial:
        lines = lines[:-1]
    if not lines:
        return [], partial, list(COLUMNS)
    header = [RENAMED_COLUMNS.get(c, c) for c in next(csv.reader([lines[0]]))]
    missing = [c for c in COLUMNS if c not in header and c not in ADDED_COLUMNS]
    if missing:
        raise InputError(
            f"{path}: not a results file of this version (missing columns: {', '.join(missing)})"
        )
    rows = []
    for lineno, line in enumerate(lines[1:], start=2):
        cells = next(csv.reader([line]), [])
        if len(cells) != len(header):
            if lineno == len(lines):  # a torn last row: drop it, the run is redone
                partial = True
                break
            raise InputError(f"{path}:{lineno}: expected {len(header)} fields, got {len(cells)}")
        row = dict.fromkeys(c for c in COLUMNS if c not in header)  # an older schema: None
        for column, text in zip(header, cells, strict=True):
            try:
                row[column] = _parse_cell(column, text)
            except ValueError as exc:
                raise InputError(f"{path}:{lineno}: field {column!r}: {one_line(exc)}") from None
        rows.append(row)
    return rows, partial, header


def read_jsonl(path: Path) -> tuple[list[dict], bool]:
    text = path.read_text(encoding="utf-8")
    partial = bool(text) and not text.endswith("\n")
    lines = text.splitlines()
    if partial:
        lines = lines[:-1]
    rows = []
    for lineno, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError as exc:
            raise InputError(f"{path}:{lineno}: not a JSON row: {one_line(exc)}") from None
        if not isinstance(row, dict) or any(c not in row for c in ("instance", "planner")):
            raise InputError(f"{path}:{lineno}: not a result row")
        row = {RENAMED_COLUMNS.get(k, k): v for k, v in row.items()}
        rows.append({c: row.get(c) for c in COLUMNS} | row)
    return rows, partial


def load_results(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a results file (.csv or .jsonl) with typed values: ints, floats, bools, decoded
    JSON columns, None for empty cells. A torn last row (an interrupted write) is ignored."""
    path = Path(path)
    try:
        if path.suffix == ".jsonl":
            return read_jsonl(path)[0]
        return read_csv(path)[0]
    except OSError as exc:
        raise InputError(f"{path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None


class ResultStore:
    """The CSV (authoritative) and its JSONL twin; appends are flushed row by row."""

    def __init__(self, csv_path: str | Path) -> None:
        self.csv_path = Path(csv_path)
        if self.csv_path.suffix == ".jsonl":
            raise InputError(f"{self.csv_path}: give the CSV path (the JSONL goes next to it)")
        if self.csv_path.is_dir():
            raise InputError(f"{self.csv_path}: is a directory")
        self.jsonl_path = self.csv_path.with_suffix(".jsonl")
        self.rows: list[dict] = []
        self._rewrite = False
        self._csv: TextIO | None = None
        self._jsonl: TextIO | None = None

    def load(self) -> list[dict]:
        """Read existing rows (nothing is written yet)."""
        csv_rows, csv_torn = ([], False)
        if self.csv_path.exists():
            csv_rows, csv_torn, header = self._read(read_csv, self.csv_path)
            unknown = [c for c in header if c not in COLUMNS]
            if unknown:  # rewriting would drop them, appending would misalign the columns
                raise InputError(
                    f"{self.csv_path}: its columns differ from this version's result schema "
                    f"(unknown: {', '.join(unknown)}); write the sweep to a new file"
                )
            # An older schema (missing ADDED_COLUMNS) or another column order: rewritten with
            # the current header before anything is appended.
            self._rewrite |= header != list(COLUMNS)
        jsonl_rows, jsonl_torn = ([], False)
        if self.jsonl_path.exists():
            jsonl_rows, jsonl_torn = self._read(read_jsonl, self.jsonl_path)
        # The CSV is the record; the JSONL is rebuilt from it when the two disagree (a crash
        # between the two appends). Only without a CSV is the JSONL the record.
        self.rows = csv_rows if self.csv_path.exists() else jsonl_rows
        twin = [row_key(r) for r in (jsonl_rows if self.csv_path.exists() else csv_rows)]
        self._rewrite |= csv_torn or jsonl_torn or twin != [row_key(r) for r in self.rows]
        return self.rows

    @staticmethod
    def _read(reader, path: Path):
        try:
            return reader(path)
        except OSError as exc:
            raise InputError(f"{path}: {exc.strerror or exc}") from None
        except UnicodeDecodeError:
            raise InputError(f"{path}: not a UTF-8 text file") from None

    def drop(self, keys: set) -> int:
        before = len(self.rows)
        self.rows = [r for r in self.rows if row_key(r) not in keys]
        self._rewrite |= len(self.rows) != before
        return before - len(self.rows)

    def open(self) -> None:
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        if self._rewrite or not self.csv_path.exists() or not self.jsonl_path.exists():
            self._write_all()
        self._csv = open(self.csv_path, "a", encoding="utf-8", newline="")  # noqa: SIM115
        self._jsonl = open(self.jsonl_path, "a", encoding="utf-8")  # noqa: SIM115

    def _write_all(self) -> None:
        for path, write in ((self.csv_path, self._dump_csv), (self.jsonl_path, self._dump_jsonl)):
            tmp = path.with_name(path.name + ".tmp")
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                write(fh)
            tmp.replace(path)  # never a half-rewritten results file

    def _dump_csv(self, fh) -> None:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(COLUMNS)
        for row in self.rows:
            writer.writerow([_cell(row.get(c)) for c in COLUMNS])

    def _dump_jsonl(self, fh) -> None:
        for row in self.rows:
            fh.write(_jsonl_row(row) + "\n")

    def append(self, row: Mapping[str, Any]) -> None:
        assert self._csv is not None and self._jsonl is not None, "open() the store first"
        csv.writer(self._csv, lineterminator="\n").writerow([_cell(row.get(c)) for c in COLUMNS])
        self._csv.flush()
        self._jsonl.write(_jsonl_row(row) + "\n")
        self._jsonl.flush()
        self.rows.append(dict(row))

    def close(self) -> None:
        for fh in (self._csv, self._jsonl):
            if fh is not None:
                fh.close()
        self._csv = self._jsonl = None


# ----------------------------------------------------------------------------- the row of a run


def utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")


@functools.cache
def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return f"{platform.platform()}; {cpu}; {available_cores()} cores"


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _finite(value: Any) -> float | None:
    if value is None or isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _integer(value: Any) -> int | None:
    number = _finite(value)
    return None if number is None else int(round(number))


def new_row(identity: Mapping[str, Any], started_at: str) -> Row:
    """A row with a run's identity (the `IDENTITY_COLUMNS`) filled in and no results yet."""
    row: Row = dict.fromkeys(COLUMNS)
    row.update({column: identity.get(column) for column in IDENTITY_COLUMNS})
    row.update(
        options=dict(identity.get("options") or {}),
        time_limit=float(identity["time_limit"]),
        threads=int(identity["threads"]),
        status="error",
        valid=False,
        termination="",
        message="",
        solver_versions=solver_versions(),
        machine=machine_description(),
        started_at=started_at,
        trace=[],
    )
    return row


def failure_row(
    identity: Mapping[str, Any], status: str, message: str, wall_time: float | None, started_at: str
) -> Row:
    """A `timeout` or `error` row for a run that produced no result of its own."""
    row = new_row(identity, started_at)
    row.update(
        status=status,
        termination="killed" if status == "timeout" else "crashed",
        message=one_line(message),
        wall_time=wall_time,
    )
    return row


def fill_from_record(row: Row, record: RunRecord) -> None:
    """Fill a run's row from its `RunRecord` (`planners.run.run_and_verify`): only a valid plan
    gives R_A, R_T and the gap; the minimum separation comes from the verification of any plan,
    valid or not (how close an unsafe plan's robots came); without a plan, the message says why
    (a map import that left a precedence cycle names it)."""
    result, stats = record.result, record.result.stats or {}
    row.update(
        status=result.status.value,
        termination=result.termination.value,
        computation_time=_finite(result.computation_time),
        lower_bound=_finite(result.lower_bound),
        iterations=_integer(stats.get("iterations")),
        boxes=_integer(stats.get("boxes")),
        trace=[[_finite(w), _finite(r)] for w, r in (result.trace or [])],
        message=one_line(result.message or ""),
        solver_versions=record.solver_versions,
    )
    if not result.status.has_plan:
        cycle = record.instance.meta.get("cycle_robots")
        if cycle and isinstance(cycle, list):  # a map import that left a precedence cycle
            shown = ", ".join(str(r) for r in cycle[:8]) + (", ..." if len(cycle) > 8 else "")
            note = f"the map import left a precedence cycle through {shown}"
            row["message"] = one_line(note + (f" | {row['message']}" if row["message"] else ""))
        return
    row["min_separation"] = _finite(record.min_separation)
    ra = _finite(record.actuation_time)
    if not record.valid or ra is None:
        reason = record.errors[0] if record.errors else "no actuation time"
        note = f"invalid plan: {reason}" + (f" | {row['message']}" if row["message"] else "")
        row.update(valid=False, message=one_line(note))
        return
    row.update(valid=True, actuation_time=ra, response_time=_finite(record.response_time))
    row["gap"] = _finite(record.gap)


def outcome(row: Mapping[str, Any]) -> str:
    """What a run came to, one of `OUTCOMES`: valid, invalid (a plan that failed verification),
    or the status of a run without a plan (no_solution, infeasible, timeout, error)."""
    if row["valid"]:
        return "valid"
    if row["status"] in ("optimal", "feasible"):
        return "invalid"
    return row["status"]


# ----------------------------------------------------------------------------- series labels


@functools.cache
def default_stop(planner: str) -> str | None:
    """The stopping rule `planner` uses when no `stop` option is given: its registry default or
    its constructor's default; None when it takes no `stop` or cannot be loaded here."""
    try:
        spec = get_spec(planner)
        if "stop" in spec.defaults:
            return str(spec.defaults["stop"])
        parameter = inspect.signature(spec.load().__init__).parameters.get("stop")
    except Exception:  # unknown here, not installed, or a plugin that fails to import
        return None
    if parameter is None or parameter.default is inspect.Parameter.empty:
        return None
    return str(parameter.default)


def row_stop(row: Mapping[str, Any]) -> str | None:
    """The stopping rule a row's run used: its `stop` option, else the planner's default."""
    options = row.get("options") or {}
    stop = options.get("stop") if isinstance(options, Mapping) else None
    return str(stop) if stop is not None else default_stop(str(row.get("planner") or ""))


def stop_suffix(row: Mapping[str, Any]) -> str:
    """ " [stop=RULE]" when the row's run used another rule than its planner's default (or a
    rule given explicitly whose default is unknown here), else "": the series-name suffix that
    keeps runs of one planner with different rules apart in every table and figure."""
    options = row.get("options") or {}
    stop = options.get("stop") if isinstance(options, Mapping) else None
    if stop is None or str(stop) == default_stop(str(row.get("planner") or "")):
        return ""
    return f" [stop={stop}]"


def series_labels(rows: Sequence[Mapping[str, Any]], with_stop: bool = True) -> list[str]:
    """A label per row, the one encoding of a series in every table and figure: the planner
    name, plus the options that differ between its rows, plus its stopping rule where that is
    not the planner's default (`with_stop=False` leaves the rule out: runs that differ only by
    rule then share a label).

    So a sweep of `stsf-k` over several K shows one series per K, a planner run with two rules
    shows two series (`stsf-lns` and `stsf-lns [stop=limit]`), while a plain sweep shows plain
    planner names.
    """
    by_planner: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        by_planner[row["planner"]].append(row.get("options") or {})
    varying: dict[str, list[str]] = {}
    for planner, option_list in by_planner.items():
        keys = sorted({k for opts in option_list for k in opts} - {"stop"})
        varying[planner] = [
            k for k in keys if len({json.dumps(o.get(k), sort_keys=True) for o in option_list}) > 1
        ]
    labels = []
    for row in rows:
        keys = varying[row["planner"]]
        opts = row.get("options") or {}
        label = row["planner"]
        if keys:
            inner = ", ".join(f"{k}={opts.get(k)}" for k in keys)
            label = f"{label} ({inner})"
        labels.append(label + (stop_suffix(row) if with_stop else ""))
    return labels


# ----------------------------------------------------------------------------- typed rows


def normalize_row(raw: Mapping[str, Any], where: str = "row") -> Row:
    """A row as the report functions expect it, from typed values or CSV strings.

    Every schema column is present (None when missing), numbers are floats/ints or None,
    `valid` is a bool, JSON columns are decoded, `trace` is a list, and R_T is filled in from
    R_C + R_A when only those are given. Idempotent, so rows from any source can be passed.
    """
    raw = {RENAMED_COLUMNS.get(k, k): v for k, v in raw.items()}
    if raw.get("termination") in RENAMED_TERMINATIONS:
        raw["termination"] = RENAMED_TERMINATIONS[raw["termination"]]
    row: Row = {c: raw.get(c) for c in COLUMNS}
    row.update({k: v for k, v in raw.items() if k not in row})
    missing = [c for c in REQUIRED_COLUMNS if raw.get(c) is None and c != "valid"]
    if missing:
        raise InputError(f"{where}: missing {', '.join(missing)}")
    for c in FLOAT_COLUMNS:
        row[c] = _to_float(row[c], c, where)
    for c in INT_COLUMNS:
        value = _to_float(row[c], c, where)
        row[c] = None if value is None else int(value)
    for c in JSON_COLUMNS:
        row[c] = _to_json(row[c], c, where)
    row["valid"] = _to_bool(row["valid"], where)
    for c in ("instance", "planner", "status", "family"):
        row[c] = "" if row[c] is None else str(row[c])
    if row["response_time"] is None:
        row["response_time"] = response_time(row["computation_time"], row["actuation_time"])
    if not isinstance(row["trace"], list):
        row["trace"] = []
    return row


def typed_rows(rows: Iterable[Mapping[str, Any]]) -> list[Row]:
    """`normalize_row` over rows from anywhere (a file, `run_sweep`, hand-made dicts)."""
    return [normalize_row(r, f"row {k + 1}") for k, r in enumerate(rows)]


def _to_float(value: Any, column: str, where: str) -> float | None:
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    if isinstance(value, bool):
        raise InputError(f"{where}: column {column!r} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: column {column!r} must be a number, got {value!r}") from None
    return number if math.isfinite(number) else None


def _to_json(value: Any, column: str, where: str) -> Any:
    if not isinstance(value, str):
        return value
    if not value.strip():
        return None
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        raise InputError(f"{where}: column {column!r} is not valid JSON") from None


def _to_bool(value: Any, where: str) -> bool:
    if isinstance(value, bool):
        return value
    text = "" if value is None else str(value).strip().lower()
    if text in ("true", "1"):
        return True
    if text in ("false", "0", ""):
        return False
    raise InputError(f"{where}: column 'valid' must be true or false, got {value!r}")


def load_rows(path: str | Path) -> list[Row]:
    """The rows of a results file, typed for reports (`normalize_row`); `InputError` (one line)
    on bad input or an empty file."""
    rows = load_results(path)
    if not rows:
        raise InputError(f"{path}: no result rows")
    return [normalize_row(r, f"{path}: row {k + 1}") for k, r in enumerate(rows)]
