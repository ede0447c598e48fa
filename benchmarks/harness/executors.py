"""Running benchmark jobs: one job = one planner on one instance, in its own killable process.

Why a fresh interpreter per job (``subprocess``) rather than a ``multiprocessing`` pool:

- A hung planner (stuck in C code while holding the GIL) or a crashed one (segfault, ``os._exit``,
  the OOM killer) can only be stopped or noticed from outside. Each job runs in its own session, so
  the watchdog kills the whole process group (planner grandchildren included) at the deadline and
  reads the exit code of a dead one; either way the job becomes a row (``timeout`` / ``error``)
  and the sweep goes on. A broken pool worker can never take other jobs down with it.
- The environment is exact per job: ``OMP/OPENBLAS/MKL_NUM_THREADS = T`` are read by the BLAS
  libraries when they load, which only a fresh interpreter honours; ``PYTHONHASHSEED=0`` makes
  string-set orders, and thereby planner tie-breaking, reproducible.
- Every job starts cold and identical: no caches or warm imports carried over from an earlier run,
  so R_C is comparable between jobs (DESIGN §10: cache-free).
- The same function runs unchanged inside a Dask worker, whose daemonic processes may not start
  ``multiprocessing`` children but may start subprocesses.

The price is about 0.5 s of interpreter start and imports per job, outside R_C and small next to
benchmark runs. As a backstop the child arms ``SIGALRM`` (default action: terminate, which works
even while C code holds the GIL), so an orphaned job dies even if its watchdog is gone.

The deadline counts from the launch of the child and covers the whole job: interpreter start,
instance preparation, ``plan()`` and verification (``kill_after = time_limit * factor + seconds``).

A job can be replayed by hand: ``python -m benchmarks.executors JOB.json ROW.json``.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.metadata
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ParameterError, one_line
from ..result_rows import (
    IDENTITY_COLUMNS,
    Row,
    failure_row,
    fill_from_record,
    new_row,
    result_key,
    utc_now,
)

if TYPE_CHECKING:
    from ...planners.instance import Instance
THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)
ALARM_MARGIN = 10  # s after the watchdog deadline at which the child kills itself
STDERR_TAIL = 2000  # bytes of a dead child's stderr kept for its error message


@dataclass(frozen=True)
class Job:
    """Everything a worker needs to run one benchmark and to report on it without the parent.

    `source` is `{"generate": {"family", "n", "seed", "params", "allow_deadlocks", "name"}}`,
    `{"file": path, "document": <stsf-instance/1 dict>}` or, for a MovingAI map imported by the
    parent, `{"movingai": {"params", "n", "seed", "name"}, "document": <dict>}`; embedding the
    document lets remote Dask workers run instances whose files they cannot see. `target` and
    `defaults` come from the planner's registry entry, so a worker needs no registry (test
    planners registered in the parent work). `map`/`paths`/`scenario`/`import_time` describe a
    map instance and its import, `reference`/`reference_name` another tool's makespan on it (None
    where they do not apply); they are copied into the row.
    """

    instance: str
    family: str
    n_robots: int
    seed: int | None
    source: dict[str, Any]
    planner: str
    target: str
    defaults: dict[str, Any]
    options: dict[str, Any]
    time_limit: float
    threads: int
    kill_after: float
    static_bound: float | None = None
    git_commit: str = ""
    map: str | None = None
    paths: str | None = None
    scenario: str | None = None
    import_time: float | None = None
    reference: float | None = None
    reference_name: str | None = None

    @property
    def key(self) -> tuple[str, str, str, str, int]:
        return result_key(self.instance, self.planner, self.options, self.time_limit, self.threads)

    def identity(self) -> dict[str, Any]:
        """The row columns this job fills in before it runs (`results.IDENTITY_COLUMNS`)."""
        fields = self.to_dict()
        return {column: fields.get(column) for column in IDENTITY_COLUMNS}

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Job:
        return cls(**data)

    def load_instance(self) -> Instance:
        from ...planners.instance import Instance

        if "document" in self.source:
            where = self.source.get("file") or f"<instance {self.instance}>"
            return Instance.from_dict(self.source["document"], where)
        from dataclasses import replace

        from ..instances.generate import generate

        spec = self.source["generate"]
        instance = generate(
            spec["family"], spec["n"], spec["seed"], spec["allow_deadlocks"], **spec["params"]
        )
        return replace(instance, name=spec["name"]) if spec["name"] != instance.name else instance


# ----------------------------------------------------------------------------- row contents


def execute_job(job: Job) -> Row:
    """Run one job in this process and return its row (every column of `results.COLUMNS`).

    R_C is the planner's own measurement inside `plan()`; instance preparation, planner import and
    verification happen outside it. An exception becomes an `error` row, never a lost one.
    """
    from ...planners.registry import build_target
    from ...planners.run import run_and_verify

    started_at = utc_now()
    t0 = time.perf_counter()
    row = new_row(job.identity(), started_at)
    try:
        instance = job.load_instance()
        row["static_bound"] = instance.static_bound()
        options = {**job.options, "time_limit": job.time_limit, "threads": job.threads}
        planner = build_target(job.target, job.planner, job.defaults, options)
        fill_from_record(row, run_and_verify(planner, instance, name=str(row["planner"])))
    except Exception as exc:  # the row must exist whatever the planner does
        traceback.print_exc(file=sys.stderr)
        row.update(status="error", termination="error", valid=False)
        row["message"] = one_line(f"{type(exc).__name__}: {exc}")
    row["wall_time"] = time.perf_counter() - t0
    return row


# ----------------------------------------------------------------------------- isolation


def job_environment(threads: int) -> dict[str, str]:
    env = dict(os.environ)
    for name in THREAD_VARIABLES:
        env[name] = str(threads)
    env["PYTHONHASHSEED"] = "0"
    # The child must import what this process imports (editable installs, tests/ planners).
    paths = [p for p in sys.path if p and Path(p).is_dir()]
    if env.get("PYTHONPATH"):
        paths.append(env["PYTHONPATH"])
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    return env


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError, AttributeError):
        with contextlib.suppress(ProcessLookupError):
            proc.kill()


def _exit_description(code: int) -> str:
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _stderr_tail(path: Path) -> str:
    try:
        data = path.read_bytes()[-STDERR_TAIL:].decode("utf-8", "replace")
    except OSError:
        return ""
    lines = [line for line in data.splitlines() if line.strip()]
    return lines[-1].strip() if lines else ""


class Cancelled(Exception):
    """The sweep was interrupted before or while this job ran; it produces no row."""


def run_job_isolated(
    job: Job | Mapping[str, Any],
    track: Callable[[subprocess.Popen], None] | None = None,
) -> dict[str, Any]:
    """Run `job` in a fresh interpreter under a watchdog; always return a row.

    Module-level with a plain-dict argument so that Dask can ship it to its workers. `track` is
    called with the child process right after it starts (the local executor uses it to kill
    running jobs on Ctrl-C; it may raise `Cancelled` to refuse the launch).
    """
    job = job if isinstance(job, Job) else Job.from_dict(job)
    started_at = utc_now()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="stsf-job-") as tmp:
        job_file, row_file, err_file = (Path(tmp) / n for n in ("job.json", "row.json", "err"))
        job_file.write_text(json.dumps(job.to_dict()))
        with open(err_file, "wb") as err:
            proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "stsf.benchmarks.harness.executors",
                    str(job_file),
                    str(row_file),
                ],
                stdin=subprocess.DEVNULL,
                stdout=err,
                stderr=err,
                env=job_environment(job.threads),
                start_new_session=True,  # Ctrl-C goes to the parent, which kills the group
            )
            try:
                if track is not None:
                    track(proc)
                proc.wait(timeout=job.kill_after)
            except subprocess.TimeoutExpired:
                _kill_group(proc)
                proc.wait()
                return failure_row(
                    job.identity(),
                    "timeout",
                    f"killed after {job.kill_after:.6g} s (time limit {job.time_limit:.6g} s "
                    "plus grace)",
                    time.perf_counter() - t0,
                    started_at,
                )
            except BaseException:
                _kill_group(proc)
                proc.wait()
                raise
        wall = time.perf_counter() - t0
        if proc.returncode == 0 and row_file.exists():
            try:
                return json.loads(row_file.read_text())
            except ValueError as exc:
                return failure_row(
                    job.identity(), "error", f"unreadable result: {exc}", wall, started_at
                )
        tail = _stderr_tail(err_file)
        message = f"worker process died ({_exit_description(proc.returncode)})"
        return failure_row(
            job.identity(), "error", message + (f": {tail}" if tail else ""), wall, started_at
        )


def _child_main(argv: list[str]) -> int:
    job_file, row_file = Path(argv[0]), Path(argv[1])
    job = Job.from_dict(json.loads(job_file.read_text()))
    if hasattr(signal, "alarm"):  # backstop if the watchdog itself is gone
        signal.alarm(int(math.ceil(job.kill_after)) + ALARM_MARGIN)
    # The hub's imports are process start-up, not part of the job's wall time.
    for module in ("stsf.planners", "stsf.planners.verify", "stsf.benchmarks.instances.generate"):
        importlib.import_module(module)
    row = execute_job(job)
    partial = row_file.with_suffix(".part")
    partial.write_text(json.dumps(row))
    partial.replace(row_file)  # atomic: the parent never reads half a row
    return 0


# ----------------------------------------------------------------------------- executors

RowCallback = Callable[[dict[str, Any]], None]


class LocalExecutor:
    """`workers` jobs at a time on this machine, each in its own watched subprocess."""

    def __init__(self, workers: int) -> None:
        self.workers = max(1, int(workers))
        self._lock = threading.Lock()
        self._running: set[subprocess.Popen] = set()
        self._cancelled = False

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.cancel()

    def _track(self, proc: subprocess.Popen) -> None:
        with self._lock:
            if self._cancelled:
                _kill_group(proc)
                raise Cancelled
            self._running.add(proc)

    def cancel(self) -> None:
        """Kill every running job; jobs not started yet never start."""
        with self._lock:
            self._cancelled = True
            for proc in self._running:
                if proc.poll() is None:
                    _kill_group(proc)
            self._running.clear()

    def _run_one(self, job: Job) -> dict[str, Any]:
        if self._cancelled:
            raise Cancelled
        started_at, t0 = utc_now(), time.perf_counter()
        try:
            return run_job_isolated(job, track=self._track)
        except Cancelled:
            raise
        except Exception as exc:  # e.g. the interpreter could not be started
            if self._cancelled:
                raise Cancelled from exc
            wall = time.perf_counter() - t0
            return failure_row(job.identity(), "error", f"launch failed: {exc}", wall, started_at)

    def run(self, jobs: Iterable[Job], on_row: RowCallback) -> None:
        """Call `on_row(row)` in this thread as each job finishes (any order)."""
        pool = ThreadPoolExecutor(max_workers=self.workers, thread_name_prefix="stsf-job")
        try:
            pending = {pool.submit(self._run_one, job) for job in jobs}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    on_row(future.result())
        except BaseException:
            self.cancel()
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def import_distributed() -> Any:
    """dask.distributed, or a one-line error naming the extra to install."""
    try:
        import distributed
    except ImportError:
        raise ParameterError(
            "dask needs dask.distributed: pip install 'stsf-toolkit[dask]'", "executor"
        ) from None
    return distributed


class DaskExecutor:
    """The same jobs on a Dask cluster: `scheduler` address, or a LocalCluster on loopback.

    Every task runs `run_job_isolated` on a worker, so the watchdog, the per-job environment and
    the timeout/error rows are the same as with the local executor. A task that fails inside Dask
    itself (a worker lost more often than the scheduler allows) also becomes an `error` row.
    """

    def __init__(self, workers: int, scheduler: str | None = None) -> None:
        self.workers = max(1, int(workers))
        self.scheduler = scheduler
        self._client: Any = None  # distributed.Client / LocalCluster (optional dependency)
        self._cluster: Any = None

    def __enter__(self) -> DaskExecutor:
        distributed = import_distributed()
        if self.scheduler:
            try:
                self._client = distributed.Client(self.scheduler, timeout="15s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ParameterError(
                    f"cannot connect to the Dask scheduler {self.scheduler}: {one_line(str(exc))}",
                    "scheduler",
                ) from None
        else:
            import logging

            self._cluster = distributed.LocalCluster(
                n_workers=self.workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self._client = distributed.Client(self._cluster)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def run(self, jobs: Iterable[Job], on_row: RowCallback) -> None:
        distributed = import_distributed()
        by_key: dict[str, Job] = {}
        futures = []
        for job in jobs:
            future = self._client.submit(run_job_isolated, job.to_dict(), pure=False)
            by_key[future.key] = job
            futures.append(future)
        try:
            for future in distributed.as_completed(futures):
                job = by_key[future.key]
                try:
                    row = future.result()
                except Exception as exc:
                    row = failure_row(job.identity(), "error", f"dask: {exc!r}", None, utc_now())
                on_row(row)
        except BaseException:
            self._client.cancel(futures)
            raise


def make_executor(
    name: str, workers: int, scheduler: str | None = None
) -> LocalExecutor | DaskExecutor:
    if name == "local":
        if scheduler:
            raise ParameterError("a scheduler needs the dask executor", "scheduler")
        return LocalExecutor(workers)
    if name == "dask":
        return DaskExecutor(workers, scheduler)
    raise ParameterError(f"unknown executor {name!r} (known: local, dask)", "executor")


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
