"""Solution-quality regression against recorded references (DESIGN §12): `stsf baseline`.

`benchmarks/baselines/reference.json` holds, per planner, the R_A it reached on every instance of a
fixed small suite (`paper` at 10 and 20 robots, `formation`/`crossing`/`corridor` at 10, seeds
1-2) with short deterministic settings (one thread, fixed seeds, a time limit, the work clock:
`CHECK_CLOCK`, so no stop depends on the machine's load, DESIGN §12). A check reruns
the suite through the benchmark harness (same isolation and verification as `stsf bench`) and
fails on an invalid plan, on R_A worse than its reference by more than the relative tolerance,
or on an instance that no longer matches the one the reference was recorded on.

Check (CI, tests/test_regression.py)::

    stsf baseline                      # or: make regression
    stsf baseline --planners stsf-n --tolerance 0.01

Refresh, deliberately, after an intended change of a planner or when a planner lands (every
installed planner is re-recorded; the changes are printed)::

    stsf baseline --refresh            # or: make baselines
    stsf baseline --refresh --planners cpsat,milp     # only these entries
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...planners.instance import InputError
from ..result_rows import canonical_json, row_key, utc_now
from .sweep import SweepSpec, build_jobs, git_commit, run_sweep

REFERENCE_FILE = Path(__file__).resolve().parents[1] / "baselines" / "reference.json"
FORMAT = "stsf-baseline/1"
DEFAULT_TOLERANCE = 0.01
SUITE: tuple[dict[str, Any], ...] = (
    {"families": ["paper"], "robots": [10, 20], "seeds": [1, 2]},
    {"families": ["formation", "crossing", "corridor"], "robots": [10], "seeds": [1, 2]},
)
TIME_LIMIT = 20.0
# Every planner that takes a `clock` runs on the work clock (planners/base.py): its stopping
# rules (Lemma 1, rt) and time limit read charged work, not the wall clock, so a busy machine
# cannot move a stop and R_A is the same on every run (DESIGN §12).
CHECK_CLOCK = "work"
# Short, deterministic settings beyond time limit, threads = 1 and the work clock (applied where
# accepted).
PLANNER_OPTIONS: dict[str, dict[str, Any]] = {
    "stsf-k": {"iterations": 5},
    "cpsat": {"seed": 1},  # with threads = 1: one deterministic search worker
}
# Entries beyond one per planner: a planner under another stopping rule, named as reports name
# the series.
RULE_VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "cpsat [stop=rt]": ("cpsat", {"seed": 1, "stop": "rt"}),
    "milp [stop=rt]": ("milp", {"stop": "rt"}),
    "stsf-n [stop=rt]": ("stsf-n", {"stop": "rt"}),
}
DEFAULT_VARIANTS = ("cpsat [stop=rt]", "milp [stop=rt]", "stsf-n [stop=rt]")
FAILURES = ("regression", "invalid", "missing", "changed")


@dataclass(frozen=True)
class Finding:
    """One comparison outcome that is worth reporting (`failed` ones make the check fail)."""

    kind: str  # regression | invalid | missing | changed | improved
    planner: str
    instance: str
    reference: float | None = None
    actual: float | None = None
    detail: str = ""

    @property
    def failed(self) -> bool:
        return self.kind in FAILURES

    def __str__(self) -> str:
        where = f"{self.planner} on {self.instance}"
        if self.kind in ("regression", "improved"):
            change = (self.actual - self.reference) / self.reference
            return (
                f"{self.kind}: {where}: R_A {self.actual:.6g} s vs reference "
                f"{self.reference:.6g} s ({change:+.2%})"
            )
        return f"{self.kind}: {where}: {self.detail}"


def instance_fingerprint(instance) -> str:
    return hashlib.sha256(canonical_json(instance.to_dict()).encode()).hexdigest()


def suite_fingerprints(suite: Iterable[Mapping[str, Any]]) -> dict[str, str]:
    """Instance name -> fingerprint for every instance of the suite (generated afresh)."""
    from ..instances.generate import generate

    prints = {}
    for group in suite:
        for family in group["families"]:
            for n in group["robots"]:
                for seed in group["seeds"]:
                    instance = generate(family, n, seed)
                    prints[instance.name] = instance_fingerprint(instance)
    return prints


def compare(
    references: Mapping[str, Mapping[str, float]],
    rows: Iterable[Mapping[str, Any]],
    tolerance: float = DEFAULT_TOLERANCE,
) -> list[Finding]:
    """Compare result rows with reference R_A values ({planner: {instance: R_A}}).

    A reference without a row, a row whose plan is not valid, or an R_A above
    reference * (1 + tolerance) fails; an R_A below reference * (1 - tolerance) is reported as an
    improvement (refresh to lock it in).
    """
    by_key = {(r["planner"], r["instance"]): r for r in rows}
    findings = []
    for planner, refs in references.items():
        for instance, reference in refs.items():
            row = by_key.get((planner, instance))
            if row is None:
                findings.append(Finding("missing", planner, instance, reference, detail="no run"))
                continue
            actual = row.get("actuation_time")
            if not row.get("valid") or actual is None:
                why = f"status {row.get('status')}" + (
                    f": {row['message']}" if row.get("message") else ""
                )
                findings.append(Finding("invalid", planner, instance, reference, detail=why))
            elif actual > reference * (1 + tolerance):
                findings.append(Finding("regression", planner, instance, reference, actual))
            elif actual < reference * (1 - tolerance):
                findings.append(Finding("improved", planner, instance, reference, actual))
    return findings


# ----------------------------------------------------------------------------- reference file


def load_reference(path: str | Path = REFERENCE_FILE) -> dict[str, Any]:
    """The reference document; InputError (one line, naming the file and field) if malformed."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise InputError(f"{path}: malformed JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(f"{path}: field 'format' must be {FORMAT!r}")
    if not isinstance(data.get("suite"), list) or not isinstance(data.get("planners"), dict):
        raise InputError(f"{path}: needs fields 'suite' (list) and 'planners' (object)")
    for k, group in enumerate(data["suite"]):
        if not (
            isinstance(group, dict)
            and all(isinstance(f, str) for f in group.get("families", [None]))
            and all(
                isinstance(v, int) for key in ("robots", "seeds") for v in group.get(key, [None])
            )
        ):
            raise InputError(
                f"{path}: field 'suite[{k}]' needs lists 'families', 'robots', 'seeds'"
            )
    for name, entry in data["planners"].items():
        refs = entry.get("references") if isinstance(entry, dict) else None
        if not isinstance(refs, dict) or not all(
            isinstance(r, dict) and isinstance(r.get("actuation_time"), int | float)
            for r in refs.values()
        ):
            raise InputError(f"{path}: field 'planners.{name}.references' is malformed")
    return data


def _entry_references(entry: Mapping[str, Any]) -> dict[str, float]:
    return {name: float(ref["actuation_time"]) for name, ref in entry["references"].items()}


def entry_planner(name: str, entry: Mapping[str, Any] | None = None) -> str:
    """The registered planner behind a reference entry ("cpsat [stop=rt]" -> "cpsat")."""
    if entry is not None and entry.get("planner"):
        return str(entry["planner"])
    return RULE_VARIANTS[name][0] if name in RULE_VARIANTS else name


def _entry_rows(entry_jobs: Mapping[str, list], workers: int | None, progress: bool) -> list[dict]:
    """Run every entry's jobs in one sweep; each row is labelled with its entry's name."""
    flat = [(name, job) for name, some in entry_jobs.items() for job in some]
    rows = (
        run_sweep([job for _, job in flat], None, workers=workers, progress=progress)
        if flat
        else []
    )
    entry_of = {job.key: name for name, job in flat}
    return [dict(row, planner=entry_of.get(row_key(row), row["planner"])) for row in rows]


def _planner_jobs(name: str, suite, options, time_limit: float, threads: int):
    jobs = []
    for group in suite:
        spec = SweepSpec(
            planners=[entry_planner(name)],
            families=group["families"],
            robots=group["robots"],
            seeds=group["seeds"],
            time_limit=time_limit,
            threads=threads,
            options={entry_planner(name): options} if options else {},
        )
        jobs.extend(build_jobs(spec))
    return jobs


@dataclass
class CheckReport:
    findings: list[Finding]
    checked: list[str]  # planners compared
    skipped: list[str]  # planners in the file whose back end is not installed

    @property
    def failures(self) -> list[Finding]:
        return [f for f in self.findings if f.failed]


def check(
    path: str | Path = REFERENCE_FILE,
    planners: Sequence[str] | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    workers: int | None = None,
    progress: bool = False,
) -> CheckReport:
    """Rerun the suite for `planners` (default: all in the file) and compare with the file."""
    from ...planners.registry import get_spec

    data = load_reference(path)
    names = list(planners) if planners else list(data["planners"])
    current = suite_fingerprints(data["suite"])
    findings: list[Finding] = []
    entry_jobs, references, checked, skipped = {}, {}, [], []
    for name in names:
        entry = data["planners"].get(name)
        if entry is None:
            detail = f"no reference recorded (run: stsf baseline --refresh --planners {name})"
            findings.append(Finding("missing", name, "*", detail=detail))
            continue
        try:
            installed = get_spec(entry_planner(name, entry)).is_installed()
        except KeyError:
            installed = False
        if not installed:
            skipped.append(name)
            continue
        refs = _entry_references(entry)
        for instance, ref in entry["references"].items():
            if current.get(instance) != ref.get("instance_sha256"):
                detail = "the instance differs from the one the reference was recorded on "
                detail += "(generator changed?): run stsf baseline --refresh"
                findings.append(Finding("changed", name, instance, detail=detail))
                refs.pop(instance)
        references[name] = refs
        checked.append(name)
        entry_jobs[name] = _planner_jobs(
            name, data["suite"], entry["options"], entry["time_limit"], entry["threads"]
        )
    rows = _entry_rows(entry_jobs, workers, progress)
    findings += compare(references, rows, tolerance)
    return CheckReport(findings, checked, skipped)


def installed_planners() -> list[str]:
    """Every reference entry whose planner is installed and collision-free (a reference of
    an unsafe baseline would record invalid plans): the planners, then their rule variants."""
    from ...planners.registry import get_spec, planner_names

    names = [
        name
        for name in planner_names()
        if get_spec(name).is_installed() and get_spec(name).load().collision_free
    ]
    return names + [v for v in DEFAULT_VARIANTS if RULE_VARIANTS[v][0] in names]


def _options_for(name: str) -> dict[str, Any]:
    from ...planners.registry import accepted_options, get_spec

    planner = entry_planner(name)
    wanted = RULE_VARIANTS[name][1] if name in RULE_VARIANTS else PLANNER_OPTIONS.get(name, {})
    accepted = accepted_options(planner) | set(get_spec(planner).defaults)
    if "clock" in accepted:
        wanted = {**wanted, "clock": CHECK_CLOCK}
    for key in sorted(set(wanted) - accepted):  # the planner renamed an option: say so
        print(f"stsf: baseline: note: {name} no longer takes {key!r}; not used", file=sys.stderr)
    return {key: value for key, value in wanted.items() if key in accepted}


def refresh(
    path: str | Path = REFERENCE_FILE,
    planners: Sequence[str] | None = None,
    workers: int | None = None,
    progress: bool = False,
    suite: Sequence[Mapping[str, Any]] = SUITE,
) -> list[str]:
    """Re-record the references of `planners` (default: every installed planner) on `suite`
    and return the changes, one line each. Nothing is written if any plan is invalid."""
    from ...planners.registry import installed_spec

    path = Path(path)
    old = load_reference(path) if path.exists() else {"planners": {}}
    if planners:
        for name in planners:
            installed_spec(entry_planner(name))  # PlannerUnavailable: the command says so
        names = list(planners)
    else:
        names = installed_planners()
    suite = [dict(group) for group in suite]
    prints = suite_fingerprints(suite)
    settings = {name: _options_for(name) for name in names}
    entry_jobs = {
        name: _planner_jobs(name, suite, settings[name], TIME_LIMIT, threads=1) for name in names
    }
    rows = _entry_rows(entry_jobs, workers, progress)
    bad = [r for r in rows if not r["valid"]]
    if bad:
        lines = [f"{r['planner']} on {r['instance']}: {r['status']} {r['message']}" for r in bad]
        raise RefreshError("refusing to record invalid plans: " + "; ".join(lines))

    recorded_at, commit = utc_now(), git_commit()
    entries = {name: dict(entry) for name, entry in old["planners"].items()}
    changes = []
    if "suite" in old and old["suite"] != suite:  # other planners' entries no longer apply
        for name in sorted(set(entries) - set(names)):
            changes.append(f"dropped: {name}: recorded on another suite (refresh it too)")
            del entries[name]
    for name in names:
        previous = old["planners"].get(name, {}).get("references", {})
        refs = {}
        for row in (r for r in rows if r["planner"] == name):
            refs[row["instance"]] = {
                "actuation_time": row["actuation_time"],
                "status": row["status"],
                "instance_sha256": prints[row["instance"]],
            }
            before = previous.get(row["instance"], {}).get("actuation_time")
            after = row["actuation_time"]
            if before is None:
                changes.append(f"new: {name} on {row['instance']}: R_A {after:.6g} s")
            elif abs(after - before) > 1e-9 * max(1.0, abs(before)):
                changes.append(
                    f"changed: {name} on {row['instance']}: R_A {before:.6g} -> {after:.6g} s "
                    f"({(after - before) / before:+.2%})"
                )
        changes += [f"removed: {name} on {i}" for i in previous if i not in refs]
        entries[name] = {
            "planner": entry_planner(name),
            "options": settings[name],
            "time_limit": TIME_LIMIT,
            "threads": 1,
            "git_commit": commit,
            "recorded_at": recorded_at,
            "solver_versions": rows[0]["solver_versions"] if rows else {},
            "references": dict(sorted(refs.items())),
        }
    document = {
        "format": FORMAT,
        "refresh": "stsf baseline --refresh",
        "suite": suite,
        "planners": dict(sorted(entries.items())),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)
    return changes


class RefreshError(Exception):
    """A refresh would record an invalid plan."""
