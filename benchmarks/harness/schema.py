"""Result rows of benchmark runs (DESIGN §12): one row per (instance, planner, options) run.

CSV and JSONL hold the same rows. Files of an older schema (without the `ADDED_COLUMNS`) are
read with None in the missing columns. JSON-valued columns (options, solver_versions, trace) are JSON
strings in CSV. `trace` is the anytime trace: [[wall_seconds, best_R_A], ...], one entry per
iteration (STSF) or incumbent (exact solvers).
"""

from __future__ import annotations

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
    "static_lb",  # max over robots of the solo rest-to-rest time, s
    "reference",  # another tool's makespan on the same map, scenario and N (--reference), s
    "reference_name",  # the tool (the reference file's `tool` column or its stem)
    "gap",  # (R_A - best proven bound) / R_A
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

# Columns added after the first version of the schema: results files written before them load
# with None in these columns, and appending to such a file rewrites it with the current header.
ADDED_COLUMNS: tuple[str, ...] = (
    "map",
    "paths",
    "scenario",
    "import_time",
    "reference",
    "reference_name",
)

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
        "static_lb",
        "import_time",
        "reference",
        "gap",
        "time_limit",
        "wall_time",
    }
)
BOOL_COLUMNS = frozenset({"valid"})
JSON_COLUMNS = frozenset({"options", "solver_versions", "trace"})
# Text columns that are None (an empty CSV cell) when they do not apply.
NULLABLE_TEXT_COLUMNS = frozenset({"map", "paths", "scenario", "reference_name"})
