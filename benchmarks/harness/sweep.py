"""Benchmark sweeps (DESIGN §10, §12): `stsf bench` and the Python API behind it.

A sweep is planners x instances; instances are generated (families x robot counts x seeds 1..K)
or read from a directory. Every run is one job (benchmarks.executors) in its own process with
T threads; rows are verified, appended to a CSV and a JSONL file as soon as they finish, and a
re-run skips every run that already has a row, so a sweep can be interrupted and resumed.

Python API (used by the demo and the notebooks)::

    from stsf.benchmarks.harness.sweep import SweepSpec, run_sweep
    from stsf.benchmarks.results import load_results

    spec = SweepSpec(planners=["sequential", "stsf-n"], families=["paper"], robots=[10, 20],
                     seeds=3, time_limit=30)
    rows = run_sweep(spec, "results.csv", jobs=2)      # typed rows, one per run of the spec
    rows = load_results("results.csv")                 # the same rows back from CSV or JSONL

The command line::

    stsf bench --planners sequential,stsf-n --family paper,crossing --robots 10,20,40 \\
        --seeds 5 --time-limit 60 -o results.csv

Resume key: instance name + planner + canonical JSON of the options + time limit + threads.
Generated instances with `--param` get the parameters appended to their name
(`paper-n40-s1+field=30`) so that sweeps over generator parameters never share keys.
"""

from __future__ import annotations

import argparse
import functools
import re
import statistics
import subprocess
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stsf.benchmarks.argtypes import (
    json_literal,
    key_value,
    name_list,
    nonnegative_float,
    positive_float,
    positive_int,
    positive_ints,
)
from stsf.benchmarks.errors import UsageError, one_line
from stsf.benchmarks.results import (
    HARNESS_STATUSES,
    ResultStore,
    available_cores,
    canonical_json,
    outcome,
    row_key,
    series_labels,
)
from stsf.planners.instance import InputError
from stsf.planners.stopping import STOP_RULES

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


@dataclass(frozen=True)
class _Prepared:
    name: str
    family: str
    n_robots: int
    seed: int | None
    static_bound: float
    source: dict[str, Any]
    map: str | None = None
    paths: str | None = None
    scenario: str | None = None
    import_time: float | None = None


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


def _params_tag(params: Mapping[str, Any]) -> str:
    parts = [f"{key}={value}" for key, value in sorted(params.items())]
    return "".join("+" + re.sub(r"[^A-Za-z0-9._=-]", "_", part) for part in parts)


def _generated_instances(spec: SweepSpec) -> list[_Prepared]:
    from stsf.benchmarks.instances.generate import FAMILIES, GenerationError, generate

    if not spec.families:
        raise UsageError("bench: no family given")
    for family in spec.families:
        if family not in FAMILIES and family != MAP_FAMILY:
            known = ", ".join([*FAMILIES, MAP_FAMILY])
            raise UsageError(f"bench: unknown family {family!r} (known: {known})")
    if not spec.robots or any(int(n) < 1 for n in spec.robots):
        raise UsageError(f"bench: --robots must be integers >= 1, got {list(spec.robots)}")
    if not spec.seed_list:
        raise UsageError("bench: --seeds must be >= 1")
    if MAP_FAMILY in spec.families:
        if len(spec.families) > 1:
            raise UsageError(
                f"bench: --family {MAP_FAMILY} takes map parameters (--param map=FILE ...) that "
                "the other families do not: sweep it on its own (it can write to the same -o file)"
            )
        return _map_instances(spec)
    if "map" in spec.params or "scen" in spec.params:
        raise UsageError(f"bench: --param map/scen need --family {MAP_FAMILY}")
    params = {str(k): v for k, v in spec.params.items()}
    tag = _params_tag(params)
    prepared = []
    for family in spec.families:
        for n in spec.robots:
            for seed in spec.seed_list:
                # Generated here too, outside every job: bad parameters fail before any run.
                try:
                    instance = generate(family, int(n), seed, spec.allow_deadlocks, **params)
                except GenerationError as exc:
                    raise UsageError(f"bench: generate {family} n={n} seed={seed}: {exc}") from None
                name = instance.name + tag
                source = {
                    "generate": {
                        "family": family,
                        "n": int(n),
                        "seed": int(seed),
                        "params": params,
                        "allow_deadlocks": bool(spec.allow_deadlocks),
                        "name": name,
                    }
                }
                prepared.append(
                    _Prepared(
                        name, family, int(n), int(seed), instance.static_lower_bound(), source
                    )
                )
    return prepared


# ----------------------------------------------------------------------------- map instances

MAP_FAMILY = "movingai"
# --param keys of the movingai family: import_movingai's parameters (scen = scen_path).
MAP_PARAMS = (
    "map",
    "scen",
    "paths",
    "radius",
    "vmax",
    "amax",
    "cell",
    "repair_rounds",
    "path_rounds",
    "fixed_paths",
)
SEED_FIELD = "{seed}"  # in a scen path: the seed picks the scenario file


def _map_file(text: Any, key: str) -> Path:
    """A map or scenario file: the path as given, else a file vendored with the benchmarks
    (`warehouse-10-20-10-2-1`, `warehouse-10-20-10-2-1-random-1.scen`)."""
    from stsf.benchmarks.instances.movingai import vendored_map

    path = Path(str(text))
    if path.is_file():
        return path
    try:
        return vendored_map(str(text))
    except FileNotFoundError as exc:
        raise UsageError(
            f"bench: --param {key}={text}: no such file, nor a vendored one ({exc})"
        ) from None


def _map_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Typed keyword arguments of import_movingai from --param values (strings or values)."""
    from stsf.benchmarks.instances.mapimport import MODES as modes
    from stsf.benchmarks.instances.mapimport import value_or_range

    unknown = [k for k in params if k not in MAP_PARAMS]
    if unknown:
        raise UsageError(
            f"bench: unknown parameter {unknown[0]!r} for family {MAP_FAMILY} "
            f"(known: {', '.join(MAP_PARAMS)})"
        )
    if "map" not in params:
        raise UsageError(f"bench: --family {MAP_FAMILY} needs --param map=FILE (a .map file)")
    kwargs: dict[str, Any] = {}
    for key, value in params.items():
        try:
            if key in ("radius", "vmax", "amax"):
                if isinstance(value, str):
                    value = value_or_range(value)
                elif isinstance(value, list | tuple):
                    value = tuple(float(v) for v in value)
                else:
                    value = float(value)
            elif key == "cell":
                value = float(value)
            elif key in ("repair_rounds", "path_rounds"):
                value = int(value)
            elif key == "fixed_paths":
                value = _boolean(value)
            elif key == "paths":
                value = str(value)
                if value not in modes:
                    raise ValueError(f"must be one of {', '.join(modes)}")
            else:
                value = str(value)
        except (TypeError, ValueError, argparse.ArgumentTypeError) as exc:
            raise UsageError(f"bench: --param {key}={value}: {one_line(exc)}") from None
        kwargs[key] = value
    return kwargs


def _boolean(value: Any) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text not in ("true", "false", "1", "0", "yes", "no"):
        raise ValueError(f"must be true or false, got {value!r}")
    return text in ("true", "1", "yes")


def movingai_instance(params: Mapping[str, Any], n: int, seed: int) -> Any:
    """The `MapImport` of one (robots, seed) cell of a `movingai` sweep.

    Seeds: with a scenario, seed s takes the first N agents after a seeded shuffle of all of the
    scenario's agents (`shuffle=True, seed=s`), except when the scen path contains `{seed}`:
    then the seed picks the file (`...-random-{seed}.scen`) and its first N agents are taken,
    the scenario's own instance. Without a scenario: N random start/goal pairs with seed s.
    A precedence cycle the import could not repair is no error here: planners answer no plan.
    """
    kwargs = _map_params(params)
    map_path = _map_file(kwargs.pop("map"), "map")
    scen = kwargs.pop("scen", None)
    shuffle = False
    if scen is not None:
        templated = SEED_FIELD in scen
        scen_path = _map_file(scen.replace(SEED_FIELD, str(int(seed))), "scen")
        shuffle = not templated
    else:
        scen_path = None
    from stsf.benchmarks.instances.mapimport import import_movingai

    return import_movingai(
        map_path, scen_path, agents=int(n), seed=int(seed), shuffle=shuffle, **kwargs
    )


def _map_instances(spec: SweepSpec) -> list[_Prepared]:
    """Map instances, imported here in the parent; each job embeds its instance document, so
    workers (Dask ones too) need no map files."""
    params = {str(k): v for k, v in spec.params.items()}
    tag = _params_tag({k: v for k, v in params.items() if k not in ("map", "scen", "paths")})
    _map_params(params)  # bad parameters fail before any import
    prepared = []
    for n in spec.robots:
        for seed in spec.seed_list:
            imported = movingai_instance(params, int(n), int(seed))
            instance = imported.instance
            name = instance.name + tag
            if imported.cycle_robots:
                shown = ", ".join(imported.cycle_robots[:8])
                more = len(imported.cycle_robots) - 8
                print(
                    f"stsf: bench: warning: {name}: the import left a precedence cycle through "
                    f"{shown}" + (f" (+{more} more)" if more > 0 else "") + "; planners will "
                    "answer no plan",
                    file=sys.stderr,
                )
            document = instance.to_dict()
            document["name"] = name
            source = {
                MAP_FAMILY: {
                    "params": {k: str(v) for k, v in params.items()},
                    "n": int(n),
                    "seed": int(seed),
                    "name": name,
                },
                "document": document,
            }
            prepared.append(
                _Prepared(
                    name,
                    MAP_FAMILY,
                    int(n),
                    int(seed),
                    instance.static_lower_bound(),
                    source,
                    map=_meta_text(instance.meta, "map"),
                    paths=_meta_text(instance.meta, "paths"),
                    scenario=_meta_text(instance.meta, "scenario"),
                    import_time=float(imported.seconds),
                )
            )
    return prepared


def _meta_text(meta: Mapping[str, Any], key: str) -> str | None:
    value = meta.get(key)
    return value if isinstance(value, str) and value else None


def _file_instances(directory: str | Path) -> list[_Prepared]:
    from stsf.planners.instance import Instance

    root = Path(directory)
    if not root.is_dir():
        raise UsageError(f"bench: --instances {root}: not a directory")
    files = sorted(root.glob("*.json"))
    if not files:
        raise UsageError(f"bench: --instances {root}: no *.json instance files")
    prepared: list[_Prepared] = []
    seen: dict[str, Path] = {}
    for path in files:
        instance = Instance.load(path)  # InputError names the file and the field
        if instance.name in seen:
            raise InputError(
                f"{path}: field 'name' {instance.name!r} is also the name of {seen[instance.name]}"
            )
        seen[instance.name] = path
        seed = instance.meta.get("seed")
        prepared.append(
            _Prepared(
                name=instance.name,
                family=str(instance.meta.get("family") or ""),
                n_robots=instance.n,
                seed=int(seed) if isinstance(seed, int) and not isinstance(seed, bool) else None,
                static_bound=instance.static_lower_bound(),
                source={"file": str(path), "document": instance.to_dict()},
                map=_meta_text(instance.meta, "map"),
                paths=_meta_text(instance.meta, "paths"),
                scenario=_meta_text(instance.meta, "scenario"),
            )
        )
    return prepared


def _check_planners(spec: SweepSpec) -> dict[str, tuple[Any, dict[str, Any]]]:
    """Registry spec and options of every planner, checked by building each planner once
    (`build_planner`). `spec.stop` joins the options of the planners that take a rule."""
    from stsf.planners.registry import (
        PlannerOptionError,
        PlannerUnavailable,
        build_planner,
        installed_spec,
        stop_rules,
    )

    if not spec.planners:
        raise UsageError("bench: no planner given")
    for name in spec.options:
        if name not in spec.planners:
            raise UsageError(f"bench: --option for {name!r}, which is not in --planners")
    if spec.stop is not None and spec.stop not in STOP_RULES:
        raise UsageError(f"bench: --stop must be one of {', '.join(STOP_RULES)}, got {spec.stop!r}")
    specs = {}
    for name in dict.fromkeys(spec.planners):
        try:
            registry_spec = installed_spec(name)
        except PlannerUnavailable as exc:
            raise UsageError(f"bench: {exc}") from None
        options = dict(spec.options.get(name, {}))
        for key in options:
            if key in RESERVED_OPTIONS:
                flag = "--" + key.replace("_", "-")
                raise UsageError(f"bench: use {flag}, not --option {name}.{key}")
        try:
            rules = stop_rules(name)
        except Exception as exc:  # a back end that exists but does not import
            raise UsageError(f"bench: planner {name!r} cannot be loaded: {one_line(exc)}") from None
        if spec.stop is not None and rules and "stop" not in options:
            options["stop"] = spec.stop
        try:
            canonical_json(options)
            build_planner(name, **options, time_limit=spec.time_limit, threads=spec.threads)
        except PlannerOptionError as exc:
            if exc.option is None:
                raise UsageError(f"bench: {exc}") from None
            takes = ", ".join(a for a in exc.accepted if a not in RESERVED_OPTIONS)
            raise UsageError(
                f"bench: planner {name!r} does not take option {exc.option!r} (takes: {takes})"
            ) from None
        except TypeError as exc:  # options that are no JSON
            raise UsageError(f"bench: planner {name!r}: {one_line(exc)}") from None
        specs[name] = (registry_spec, options)
    if spec.stop is not None and not any("stop" in opts for _, opts in specs.values()):
        raise UsageError(
            f"bench: --stop {spec.stop}: none of the planners {', '.join(specs)} takes a "
            "stopping rule"
        )
    return specs


def build_jobs(spec: SweepSpec) -> list[Job]:
    """Validate `spec` completely and expand it into jobs (instance-major order).

    Raises `UsageError` / `InputError` (one-line messages) before anything runs or is written.
    """
    if not (isinstance(spec.time_limit, int | float) and spec.time_limit > 0):
        raise UsageError(f"bench: --time-limit must be > 0, got {spec.time_limit!r}")
    if int(spec.threads) < 1:
        raise UsageError(f"bench: --threads must be >= 1, got {spec.threads!r}")
    if spec.grace_factor < 1 or spec.grace_seconds < 0:
        raise UsageError("bench: the grace needs --grace-factor >= 1 and --grace-seconds >= 0")
    specs = _check_planners(spec)
    if spec.instances is not None:
        if spec.params:
            raise UsageError("bench: --param applies to generated instances, not --instances")
        prepared = _file_instances(spec.instances)
    else:
        prepared = _generated_instances(spec)
    kill_after = spec.time_limit * spec.grace_factor + spec.grace_seconds
    commit = git_commit()
    reference = None
    if spec.reference is not None:
        from stsf.benchmarks.reference import load_reference

        reference = load_reference(spec.reference)
    return [
        Job(
            instance=inst.name,
            family=inst.family,
            n_robots=inst.n_robots,
            seed=inst.seed,
            source=inst.source,
            planner=name,
            target=registry_spec.target,
            defaults=dict(registry_spec.defaults),
            options=dict(options),
            time_limit=float(spec.time_limit),
            threads=int(spec.threads),
            kill_after=float(kill_after),
            static_bound=inst.static_bound,
            git_commit=commit,
            map=inst.map,
            paths=inst.paths,
            scenario=inst.scenario,
            import_time=inst.import_time,
            reference=None
            if reference is None
            else reference.lookup(inst.map, inst.scenario, inst.n_robots),
            reference_name=None if reference is None else reference.name,
        )
        for inst in prepared
        for name, (registry_spec, options) in specs.items()
    ]


# ----------------------------------------------------------------------------- result files


# ----------------------------------------------------------------------------- sweeps


def default_jobs(threads: int = 1) -> int:
    """Parallel jobs when not given: every core busy with one T-thread job."""
    return max(1, available_cores() // max(1, int(threads)))


def run_sweep(
    jobs_or_spec: SweepSpec | Iterable[Job],
    output_csv: str | Path | None,
    executor: str = "local",
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run a sweep and return one typed row per run, in job order (rows found in `output_csv`
    from an earlier run are reused, not rerun). With `output_csv=None` nothing is written.

    `executor` is "local" (a process per job, `jobs` at a time) or "dask" (`scheduler` address,
    or a LocalCluster of `jobs` workers on 127.0.0.1). `retry_failed` reruns runs whose earlier
    row is `error` or `timeout`. `on_row(row)` is called after each new row is written.
    Raises `UsageError` / `InputError` on bad input before anything runs or is written;
    KeyboardInterrupt kills the running jobs and propagates (finished rows stay written).
    """
    from tqdm import tqdm

    job_list = (
        build_jobs(jobs_or_spec) if isinstance(jobs_or_spec, SweepSpec) else list(jobs_or_spec)
    )
    job_list = list({job.key: job for job in job_list}.values())  # the same run once
    threads = max((job.threads for job in job_list), default=1)
    workers = jobs if jobs is not None else default_jobs(threads)
    if workers < 1:
        raise UsageError(f"bench: --jobs must be >= 1, got {workers}")
    make_executor(executor, workers, scheduler)  # validates the choice; connects nothing yet
    store = ResultStore(output_csv) if output_csv is not None else None
    finished: dict[tuple, dict] = {}
    if store is not None:
        for row in store.load():
            finished.setdefault(row_key(row), row)
        if retry_failed:
            wanted = {job.key for job in job_list}
            failed = {
                k for k, r in finished.items() if k in wanted and r["status"] in HARNESS_STATUSES
            }
            store.drop(failed)
            for key in failed:
                del finished[key]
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


# ----------------------------------------------------------------------------- command line


def _planner_option(text: str) -> tuple[str, str, Any]:
    key, value = key_value(text)
    planner, dot, option = key.partition(".")
    if not dot or not planner or not option:
        raise argparse.ArgumentTypeError(f"expected PLANNER.KEY=VALUE, got {text!r}")
    return planner, option.replace("-", "_"), json_literal(value)


BENCH_DESCRIPTION = f"""\
Run every planner on every instance; re-running the command resumes.

Map instances: --family {MAP_FAMILY} --param map=FILE [--param scen=FILE]
[--param paths=congestion|avoid-endpoints|shortest] [--param radius=R|LO:HI] [--param vmax=..]
[--param amax=..] [--param cell=M] --robots N,M --seeds K imports a MovingAI map for every
robot count N and seed s (FILE: a path, or the name of a map vendored with the benchmarks,
e.g. warehouse-10-20-10-2-1). Seeds: with a scenario, seed s takes the first N agents after
a shuffle of the scenario's agents seeded with s; if the scen path contains {{seed}}
(warehouse-10-20-10-2-1-random-{{seed}}.scen) the seed picks the file instead and its first N
agents are taken (the benchmark's own instance); without a scenario, N random start/goal pairs
seeded with s. Maps are imported here and embedded in the jobs (workers need no map files);
an import that leaves a precedence cycle is run anyway: planners answer no plan and the row
says so. Rows record the map file and path mode (columns map, paths)."""


def add_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="run a benchmark sweep: planners x instances, rows to CSV + JSONL (resumable)",
        description=BENCH_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--planners", type=name_list, required=True, metavar="A,B,...", help="names")
    p.add_argument(
        "--family",
        type=name_list,
        metavar="F[,G]",
        help=f"families (default paper); {MAP_FAMILY}: MovingAI map instances, see below",
    )
    p.add_argument("--robots", type=positive_ints, metavar="N,M,...", help="robot counts")
    p.add_argument("--seeds", type=positive_int, metavar="K", help="seeds 1..K (default 1)")
    p.add_argument(
        "--time-limit", type=positive_float, required=True, metavar="S", help="per planner run"
    )
    p.add_argument("--threads", type=positive_int, default=1, metavar="T", help="per job (1)")
    p.add_argument("--jobs", type=positive_int, metavar="J", help="parallel jobs (cores // T)")
    p.add_argument("--executor", choices=("local", "dask"), help="default local")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (implies dask)")
    p.add_argument("--instances", metavar="DIR", help="run the *.json instances in DIR")
    p.add_argument(
        "--param", type=key_value, action="append", metavar="KEY=VALUE", help="generator param"
    )
    p.add_argument(
        "--option",
        type=_planner_option,
        action="append",
        metavar="PLANNER.KEY=VALUE",
        help="planner constructor option, value as JSON (repeatable)",
    )
    p.add_argument(
        "--stop",
        choices=STOP_RULES,
        metavar="RULE",
        help=f"stopping rule ({', '.join(STOP_RULES)}) of every planner of the sweep that takes "
        "one (`stsf planners` lists each planner's rules); left out for the others; --option "
        "PLANNER.stop=... wins for its planner; recorded in the rows' options",
    )
    p.add_argument(
        "--reference",
        metavar="FILE",
        help="another tool's makespans (CSV: map, scen, agents, makespan), the rows' reference "
        "column for map runs with the same map, scenario and N; e.g. "
        "../shared/peers/lacam3-shared-maps.csv",
    )
    p.add_argument("--allow-deadlocks", action="store_true", help="generator: stress instances")
    p.add_argument(
        "--grace-factor", type=positive_float, default=1.5, metavar="F", help="kill at S*F+G"
    )
    p.add_argument("--grace-seconds", type=nonnegative_float, default=30.0, metavar="G")
    p.add_argument("--retry-failed", action="store_true", help="rerun error/timeout rows")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "-o", "--output", required=True, metavar="RESULTS.csv", help="CSV; JSONL next to it"
    )
    p.set_defaults(func=cmd_bench)


def spec_from_args(args: argparse.Namespace) -> SweepSpec:
    if args.instances is not None:
        given = [f for f, v in (("--family", args.family), ("--robots", args.robots),
                                ("--seeds", args.seeds)) if v is not None]  # fmt: skip
        if given or args.allow_deadlocks:
            raise UsageError(
                f"bench: --instances replaces {', '.join(given) or '--allow-deadlocks'}"
            )
    elif args.robots is None:
        raise UsageError("bench: --robots is required unless --instances is given")
    options: dict[str, dict[str, Any]] = {}
    for planner, key, value in args.option or []:
        options.setdefault(planner, {})[key] = value
    return SweepSpec(
        planners=args.planners,
        families=args.family or ["paper"],
        robots=args.robots or [],
        seeds=args.seeds or 1,
        time_limit=args.time_limit,
        threads=args.threads,
        params=dict(args.param or []),
        options=options,
        instances=args.instances,
        allow_deadlocks=args.allow_deadlocks,
        grace_factor=args.grace_factor,
        grace_seconds=args.grace_seconds,
        stop=args.stop,
        reference=args.reference,
    )


# ----------------------------------------------------------------------------- summary


def summary_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Per series (`series_labels`): runs, valid plans, statuses, median R_C / R_A / R_T of the
    valid ones."""
    from stsf.benchmarks.table import format_table

    table = []
    names = series_labels(rows)
    for planner in dict.fromkeys(names):
        mine = [r for r, name in zip(rows, names, strict=True) if name == planner]
        valid = [r for r in mine if r["valid"]]
        statuses = Counter(r["status"] for r in mine)

        def median(column: str, chosen=valid) -> str:
            values = [r[column] for r in chosen if r[column] is not None]
            return f"{statistics.median(values):.4g}" if values else ""

        table.append(
            [
                planner,
                len(mine),
                len(valid),
                " ".join(f"{s}:{c}" for s, c in sorted(statuses.items())),
                median("computation_time"),
                median("actuation_time"),
                median("response_time"),
            ]
        )
    header = ["planner", "runs", "valid", "statuses", "R_C med [s]", "R_A med [s]", "R_T med [s]"]
    return format_table(header, table)


def cmd_bench(args: argparse.Namespace) -> int:
    executor = args.executor or ("dask" if args.scheduler else "local")
    spec = spec_from_args(args)
    new_rows: list[dict[str, Any]] = []
    try:
        rows = run_sweep(
            spec,
            args.output,
            executor=executor,
            jobs=args.jobs,
            scheduler=args.scheduler,
            progress=not args.no_progress,
            retry_failed=args.retry_failed,
            on_row=new_rows.append,
        )
    except KeyboardInterrupt:
        print(
            f"stsf: bench: interrupted; finished rows are in {args.output}, "
            "run the same command again to resume",
            file=sys.stderr,
        )
        raise
    print(summary_table(rows))
    jsonl = Path(args.output).with_suffix(".jsonl")
    print(f"{len(rows)} runs ({len(new_rows)} new) in {args.output} and {jsonl}")
    return 0
