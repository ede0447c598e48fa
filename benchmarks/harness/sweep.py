"""Benchmark sweeps (DESIGN §10, §12): `stsf bench` and the Python API behind it.

A sweep is planners x instances; instances are generated (families x robot counts x seeds 1..K)
or read from a directory. Every run is one job (benchmarks.executors) in its own process with
T threads; rows are verified, appended to a CSV and a JSONL file as soon as they finish, and a
re-run skips every run that already has a row, so a sweep can be interrupted and resumed.

Python API (used by the demo and the notebooks)::

    from .sweep import SweepSpec, run_sweep
    from ..result_rows import load_results

    spec = SweepSpec(planners=["sequential", "stsf-n"], families=["paper"], robots=[10, 20],
                     seeds=3, time_limit=30)
    rows = run_sweep(spec, "results.csv", workers=2)      # typed rows, one per run of the spec
    rows = load_results("results.csv")                 # the same rows back from CSV or JSONL

The command line::

    stsf bench --planners sequential,stsf-n --family paper,crossing --robots 10,20,40 \\
        --seeds 5 --time-limit 60 -o results.csv

Resume key: instance name + planner + canonical JSON of the options + time limit + threads.
Generated instances with `--param` get the parameters appended to their name
(`paper-n40-s1+field=30`) so that sweeps over generator parameters never share keys.
"""

from __future__ import annotations

import functools
import subprocess
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ...planners.stopping import STOP_RULES
from ..errors import ParameterError, one_line
from ..instances.families import (
    PreparedInstance,
    file_instances,
    generated_instances,
)
from ..result_rows import (
    HARNESS_STATUSES,
    ResultStore,
    available_cores,
    canonical_json,
    outcome,
    row_key,
)
from .executors import Job, make_executor

# Options that have their own flags (and their own key fields).
RESERVED_OPTIONS = frozenset({"time_limit", "threads"})


@dataclass
class SweepSpec:
    """What to run. `seeds` is K (seeds 1..K) or an explicit list; `options` maps a planner name
    to its extra constructor options; `instances` is a directory of *.json instances (then the
    generator fields are ignored). A run is killed at `time_limit * grace_factor + grace_seconds`.

    `stop` (lemma1 | rt | limit) is the stopping rule of every planner of the sweep that takes a
    `stop` parameter; the others run without it (an `--option PLANNER.stop=...` wins for its
    planner). It goes into the rows' `options`, so runs that differ by rule have their own rows.

    The family `movingai` imports a MovingAI map per (robots, seed) instead of generating, with
    `params` map=FILE (required), scen=FILE, paths=congestion|avoid-endpoints|shortest, radius, vmax, amax
    (a value or "LO:HI"), cell and repair_rounds; see `movingai_instance` for what a seed means.
    """

    planners: Sequence[str]
    families: Sequence[str] = ("paper",)
    robots: Sequence[int] = (10,)
    seeds: int | Sequence[int] = 1
    time_limit: float = 60.0
    threads: int = 1
    params: Mapping[str, Any] = field(default_factory=dict)
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    instances: str | Path | None = None
    allow_deadlocks: bool = False
    grace_factor: float = 1.5
    grace_seconds: float = 30.0
    stop: str | None = None
    reference: str | Path | None = None  # another tool's results (benchmarks/harness/reference.py)

    @property
    def seed_list(self) -> list[int]:
        if isinstance(self.seeds, int):
            return list(range(1, self.seeds + 1))
        return [int(s) for s in self.seeds]


@functools.cache
def git_commit() -> str:
    """HEAD of the checkout this code runs from, or '' outside a git checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        proc = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    return proc.stdout.strip() if proc.returncode == 0 else ""


def _check_planners(spec: SweepSpec) -> dict[str, tuple[Any, dict[str, Any]]]:
    """Registry spec and options of every planner, checked by building each planner once
    (`build_planner`). `spec.stop` joins the options of the planners that take a rule."""
    from ...planners.registry import (
        PlannerOptionError,
        build_planner,
        installed_spec,
        stop_rules,
    )

    if not spec.planners:
        raise ParameterError("no planner given", "planners")
    for name in spec.options:
        if name not in spec.planners:
            raise ParameterError(f"planner {name!r} is not one of the planners", "options")
    if spec.stop is not None and spec.stop not in STOP_RULES:
        raise ParameterError(f"must be one of {', '.join(STOP_RULES)}, got {spec.stop!r}", "stop")
    specs = {}
    for name in dict.fromkeys(spec.planners):
        registry_spec = installed_spec(name)
        options = dict(spec.options.get(name, {}))
        for key in options:
            if key in RESERVED_OPTIONS:
                raise ParameterError(
                    f"a parameter of the sweep, not an option of planner {name!r}", key
                )
        try:
            rules = stop_rules(name)
        except Exception as exc:  # a back end that exists but does not import
            raise ParameterError(
                f"planner {name!r} cannot be loaded: {one_line(exc)}", "planners"
            ) from None
        if spec.stop is not None and rules and "stop" not in options:
            options["stop"] = spec.stop
        try:
            canonical_json(options)
            build_planner(name, **options, time_limit=spec.time_limit, threads=spec.threads)
        except PlannerOptionError as exc:
            if exc.option is None:
                raise
            takes = ", ".join(a for a in exc.accepted if a not in RESERVED_OPTIONS)
            raise PlannerOptionError(
                f"planner {name!r} does not take option {exc.option!r} (takes: {takes})",
                exc.option,
                exc.accepted,
            ) from None
        except TypeError as exc:  # options that are no JSON
            raise ParameterError(f"planner {name!r}: {one_line(exc)}", "options") from None
        specs[name] = (registry_spec, options)
    if spec.stop is not None and not any("stop" in opts for _, opts in specs.values()):
        raise ParameterError(
            f"{spec.stop}: none of the planners {', '.join(specs)} takes a stopping rule", "stop"
        )
    return specs


def build_jobs(spec: SweepSpec) -> list[Job]:
    """Validate `spec` completely and expand it into jobs (instance-major order).

    Raises `ParameterError` / `InputError` / the registry's errors (one-line messages about the
    values) before anything runs or is written.
    """
    if not (isinstance(spec.time_limit, int | float) and spec.time_limit > 0):
        raise ParameterError(f"must be > 0, got {spec.time_limit!r}", "time_limit")
    if int(spec.threads) < 1:
        raise ParameterError(f"must be >= 1, got {spec.threads!r}", "threads")
    if spec.grace_factor < 1 or spec.grace_seconds < 0:
        raise ParameterError("the grace needs grace_factor >= 1 and grace_seconds >= 0")
    specs = _check_planners(spec)
    if spec.instances is not None:
        if spec.params:
            raise ParameterError(
                "generator parameters apply to generated instances, not to files", "params"
            )
        prepared = file_instances(spec.instances)
    else:
        prepared = generated_instances(
            spec.families, spec.robots, spec.seed_list, spec.params, spec.allow_deadlocks
        )
    kill_after = spec.time_limit * spec.grace_factor + spec.grace_seconds
    commit = git_commit()
    reference = None
    if spec.reference is not None:
        from ..reference import load_reference

        reference = load_reference(spec.reference)
    return [
        Job(
            **_instance_fields(inst),
            planner=name,
            target=registry_spec.target,
            defaults=dict(registry_spec.defaults),
            options=dict(options),
            time_limit=float(spec.time_limit),
            threads=int(spec.threads),
            kill_after=float(kill_after),
            git_commit=commit,
            reference=None
            if reference is None
            else reference.lookup(inst.map, inst.scenario, inst.n_robots),
            reference_name=None if reference is None else reference.name,
        )
        for inst in prepared
        for name, (registry_spec, options) in specs.items()
    ]


def _instance_fields(inst: PreparedInstance) -> dict[str, Any]:
    """What a job records of its prepared instance: every field, under the job's names (the
    instance's `name` is the job's `instance`)."""
    named = {f.name: getattr(inst, f.name) for f in fields(inst)}
    named["instance"] = named.pop("name")
    return named


# ----------------------------------------------------------------------------- result files


# ----------------------------------------------------------------------------- sweeps


def default_workers(threads: int = 1) -> int:
    """Parallel jobs when not given: every core busy with one T-thread job."""
    return max(1, available_cores() // max(1, int(threads)))


def _finished_rows(
    store: ResultStore | None, job_list: list[Job], retry_failed: bool
) -> dict[tuple, dict]:
    """The rows an earlier run of the sweep left in `store`, by run key; with `retry_failed`,
    its `error` and `timeout` rows of these jobs are dropped from the store (to be rerun)."""
    finished: dict[tuple, dict] = {}
    if store is None:
        return finished
    for row in store.load():
        finished.setdefault(row_key(row), row)
    if retry_failed:
        wanted = {job.key for job in job_list}
        failed = {k for k, r in finished.items() if k in wanted and r["status"] in HARNESS_STATUSES}
        store.drop(failed)
        for key in failed:
            del finished[key]
    return finished


def sweep_jobs(
    jobs_or_spec: SweepSpec | Iterable[Job],
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
) -> tuple[list[Job], int]:
    """The front half of a sweep, which runs and writes nothing: the validated job list (the
    same run once) and the number of parallel workers. Raises what `run_sweep` raises on bad
    input."""
    job_list = (
        build_jobs(jobs_or_spec) if isinstance(jobs_or_spec, SweepSpec) else list(jobs_or_spec)
    )
    job_list = list({job.key: job for job in job_list}.values())
    threads = max((job.threads for job in job_list), default=1)
    workers = workers if workers is not None else default_workers(threads)
    if workers < 1:
        raise ParameterError(f"must be >= 1, got {workers}", "workers")
    make_executor(executor, workers, scheduler)  # validates the choice; connects nothing yet
    return job_list, workers


def finished_keys(output_csv: str | Path, job_list: Sequence[Job]) -> set[tuple]:
    """Keys of the jobs whose rows an earlier run left in `output_csv` (read, never written)."""
    wanted = {job.key for job in job_list}
    return {key for key in map(row_key, ResultStore(output_csv).load()) if key in wanted}


def run_sweep(
    jobs_or_spec: SweepSpec | Iterable[Job],
    output_csv: str | Path | None,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run a sweep and return one typed row per run, in job order (rows found in `output_csv`
    from an earlier run are reused, not rerun). With `output_csv=None` nothing is written.

    `executor` is "local" (a process per job, `workers` at a time) or "dask" (`scheduler` address,
    or a LocalCluster of `workers` workers on 127.0.0.1). `retry_failed` reruns runs whose earlier
    row is `error` or `timeout`. `on_row(row)` is called after each new row is written.
    Raises `ParameterError` / `InputError` on bad input before anything runs or is written;
    KeyboardInterrupt kills the running jobs and propagates (finished rows stay written).
    """
    from tqdm import tqdm

    job_list, workers = sweep_jobs(jobs_or_spec, executor, workers, scheduler)
    store = ResultStore(output_csv) if output_csv is not None else None
    finished = _finished_rows(store, job_list, retry_failed)
    todo = [job for job in job_list if job.key not in finished]
    if not todo:
        if store is not None and store._rewrite:
            store.open()  # repair a torn or out-of-step twin even when nothing is left to run
            store.close()
        return [finished[job.key] for job in job_list]
    runner = make_executor(executor, min(workers, len(todo)), scheduler)
    counts: Counter[str] = Counter()
    bar: Any = None  # the tqdm bar, created before the first row arrives

    def record(row: dict[str, Any]) -> None:
        if store is not None:
            store.append(row)
        finished[row_key(row)] = row
        kind = outcome(row)
        counts[kind] += 1
        if progress and kind in ("error", "timeout", "invalid"):
            bar.write(f"{kind}: {row['instance']} {row['planner']}: {row['message']}")
        bar.set_postfix(counts, refresh=False)
        bar.update(1)
        if on_row is not None:
            on_row(row)

    with runner:  # connects / starts the cluster: may still fail, before anything is written
        if store is not None:
            store.open()
        bar = tqdm(
            total=len(job_list),
            initial=len(job_list) - len(todo),
            desc="bench",
            unit="run",
            disable=not progress,
            file=sys.stderr,
            dynamic_ncols=True,
        )
        try:
            runner.run(todo, record)
        finally:
            bar.close()
            if store is not None:
                store.close()
    return [finished[job.key] for job in job_list]
