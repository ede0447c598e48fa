"""`stsf show STORYBOARD -o show.zip`: a whole drone show from a storyboard (the library:
instances/storyboard.py). Every transition planned (stsf-lns by default) and verified, a table
of the transitions printed, the show written as one Skybrush zipped-CSV file with each scene's
colours and read back to check it; optionally the whole show as one plan (`--timeline`, for
`stsf animate` and `stsf verify`) and every transition's instance and solution (`--plans`)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from ...execution.dependencies import build_dependencies
from ..argtypes import positive_float
from ..errors import UsageError
from .common import (
    EXIT_INVALID,
    EXIT_NO_PLAN,
    EXIT_OK,
    EXIT_USAGE,
    parser_for,
    refuse_overwrite_dir,
)
from .solve import _add_planner_flags, planner_options, solve_planner

# the files a show run may also write: flag, metavar, help
SHOW_OUTPUTS = (
    ("--summary", "FILE.csv", "also write the table of transitions as CSV"),
    ("--timeline", "PREFIX", "write the whole show as one plan: PREFIX.json and PREFIX.sol.json"),
    ("--plans", "DIR", "write every transition's instance and solution into DIR"),
)
ZIP_POSITION_TOL = 0.02  # m: what the read-back check allows (the file holds micrometres)

SHOW_DESCRIPTION = """\
Plan a whole drone show from a storyboard (TOML; docs/cli.md): take-off, each scene's
formation held for its time, the transitions between them, the landing. Every transition is
planned with --planner (every drone in each: a drone that holds while others move is an
obstacle there) and verified; a step without a valid plan stops the run naming the step and
the drones (exit 3). The show is written as what Skybrush Studio imports "From zipped CSV
files" (one CSV a drone, each scene's colours) and read back: positions against the plan,
the closest two drones in any frame."""


def add_command(sub) -> None:
    p = parser_for(sub, "show", text=SHOW_DESCRIPTION)
    p.add_argument("storyboard", metavar="STORYBOARD", help="the storyboard (TOML)")
    p.add_argument("-o", "--output", metavar="SHOW.zip", help="the zipped-CSV show to write")
    p.add_argument("--planner", "-p", default="stsf-lns", help="planner of every transition")
    p.add_argument(
        "--fps",
        type=positive_float,
        metavar="F",
        help="samples per second (default: the storyboard's, else 24)",
    )
    for flag, metavar, text in SHOW_OUTPUTS:
        p.add_argument(flag, metavar=metavar, help=text)
    p.add_argument(
        "--dependencies",
        action="store_true",
        help="with --plans: also every transition's dependency graph (stsf-adg/1), for a show "
        "controller that holds drones under wind (docs/DESIGN.md §16)",
    )
    _add_planner_flags(p)
    p.set_defaults(func=cmd_show)


def cmd_show(args: argparse.Namespace) -> int:
    for target in (args.output, args.summary):
        if target:
            refuse_overwrite_dir(target)
    if args.dependencies and not args.plans:
        raise UsageError("show: --dependencies writes into the --plans folder: give --plans DIR")
    adg = build_dependencies if args.dependencies else None
    planner = solve_planner(args.planner, planner_options(args))
    return run_show(
        args.storyboard,
        planner,
        memory_limit=args.memory_limit,
        output=args.output,
        fps=args.fps,
        summary=args.summary,
        timeline=args.timeline,
        plans=(args.plans, args.planner, adg) if args.plans else None,
    )


def run_show(
    storyboard_file: str | Path,
    planner,
    output: str | Path | None = None,
    fps: float | None = None,
    summary: str | None = None,
    timeline: str | None = None,
    plans: tuple | None = None,
    memory_limit: float | None = None,
) -> int:
    """Plan the storyboard with `planner`, print the table, write what is asked for; the exit
    code (0, 1 when the ZIP read back is not the plan, 2 when the ZIP would not fit in
    `memory_limit` (bytes; default `default_memory_limit`), nothing written, 3 when a step has
    no plan)."""
    from ..instances.storyboard import ShowError, plan_show, read_storyboard

    storyboard = read_storyboard(storyboard_file)  # InputError: exit 2, nothing written
    print(TABLE_HEADER)
    began = time.perf_counter()
    try:
        show = plan_show(storyboard, planner, progress=lambda step: print(_row(step), flush=True))
    except ShowError as exc:
        print(f"stsf: show: {storyboard.source}: {exc}", file=sys.stderr)
        return EXIT_NO_PLAN
    rc = sum(step.result.computation_time or 0.0 for step in show.steps)
    print(
        f"{storyboard.name}: {storyboard.n} drones, {len(show.steps)} transitions, show "
        f"{show.duration:.2f} s, R_C {rc:.3f} s in all ({time.perf_counter() - began:.1f} s "
        "with verification)"
    )
    fps = fps or storyboard.fps
    if output and (refusal := _zip_too_large(show, fps, memory_limit)) is not None:
        print(f"stsf: show: {storyboard.source}: {refusal}; nothing written", file=sys.stderr)
        return EXIT_USAGE
    if summary:
        _write_summary(show, summary)
    if plans:
        _write_plans(show, Path(plans[0]), plans[1], plans[2])
    if timeline or output:
        instance, trajectories = show.timeline()
        if timeline:
            _write_timeline(instance, trajectories, timeline)
        if output and not _write_zip(show, instance, trajectories, str(output), fps):
            return EXIT_INVALID
    return EXIT_OK


def _zip_too_large(show, fps: float, memory_limit: float | None) -> str | None:
    """Why the zipped-CSV show at `fps` would not fit in the memory budget (None if it fits):
    what its writer and read-back hold at most (`skybrush.show_zip_bytes`: a block of drones
    with every sample, a block of frames with every drone), and the frame rate that fits."""
    from ...planners.conflicts import default_memory_limit
    from ..instances.skybrush import sample_times_ms, show_zip_bytes

    limit = default_memory_limit() if memory_limit is None else float(memory_limit)
    drones, samples = show.storyboard.n, len(sample_times_ms(show.duration, fps))
    needed = show_zip_bytes(samples, drones)
    if needed <= limit:
        return None
    fits, over = 0, samples  # the most samples that fit: needed grows with the samples
    while over - fits > 1:
        mid = (fits + over) // 2
        fits, over = (mid, over) if show_zip_bytes(mid, drones) <= limit else (fits, mid)
    most = max(fits - 2, 0) / max(show.duration, 1e-9)
    return (
        f"the ZIP of {drones} drones at {fps:g} fps ({samples} samples) needs about "
        f"{needed / 1e9:.1f} GB, above the memory limit of {limit / 1e9:.1f} GB "
        f"(--memory-limit): give --fps {math.floor(most * 100) / 100:.2f} or less"
    )


TABLE_HEADER = (
    "| step | drones | idle | R_A [s] | static bound [s] | R_A / bound | R_C [s] | min separation "
    "| hold [s] | paths |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"
)


def _row(step) -> str:
    idle = int((step.target < 0).sum())
    bound = step.straight_line_bound
    paths = step.result.stats.get("paths") or {}
    chosen = ", ".join(f"{v} {k}" for k, v in paths.items()) or step.result.stats.get("start", "")
    sep = "n/a" if step.min_separation is None else f"{step.min_separation:.3f}"
    return (
        f"| {step.label} | {step.instance.n} | {idle} | {step.actuation_time:.2f} | {bound:.2f} "
        f"| {step.actuation_time / bound:.3f} | {step.result.computation_time or 0.0:.3f} | {sep} "
        f"| {step.hold:g} | {chosen} |"
    )


def _write_summary(show, target: str) -> None:
    import csv

    keys = ["step", "drones", "idle", "actuation_time", "static_bound", "ratio"]
    keys += ["computation_time", "min_separation", "hold", "start"]
    with open(target, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(keys)
        for step in show.steps:
            bound = step.straight_line_bound
            writer.writerow(
                [
                    step.label,
                    step.instance.n,
                    int((step.target < 0).sum()),
                    step.actuation_time,
                    bound,
                    step.actuation_time / bound,
                    step.result.computation_time,
                    step.min_separation,
                    step.hold,
                    step.result.stats.get("start", ""),
                ]
            )


def _write_plans(show, folder: Path, planner: str, adg) -> None:
    """Every step's instance and solution (and dependency graph) into `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    for k, step in enumerate(show.steps, start=1):
        stem = folder / f"step-{k:02d}"
        step.instance.save(f"{stem}.json")
        step.result.to_solution(step.instance, planner).save(f"{stem}.sol.json")
        if adg is not None:
            adg(step.instance, step.result.trajectories, planner).save(f"{stem}.adg.json")
    print(f"wrote {len(show.steps)} transitions (instance, solution) to {folder}", file=sys.stderr)


def _write_timeline(instance, trajectories, prefix: str) -> None:
    from ...planners.base import PlanResult, Status, Termination

    instance.save(f"{prefix}.json")
    result = PlanResult(Status.FEASIBLE, Termination.CONVERGED, trajectories=trajectories)
    result.to_solution(instance, "stsf show").save(f"{prefix}.sol.json")
    print(f"wrote the whole show as one plan: {prefix}.json, {prefix}.sol.json", file=sys.stderr)


def _write_zip(show, instance, trajectories, target: str, fps: float) -> bool:
    """The zipped-CSV show with each scene's colours, read back and compared with the plan;
    False (the reason on stderr) if what was read differs by 2 cm or more or two drones are
    closer than the safety distance in a frame. Both sample the plan a block of drones at a
    time (skybrush.py: memory bounded by a block, not by the show)."""
    from ..instances.skybrush import CLOSE_REACH, check_show_zip, sample_times_ms, write_show_blocks

    times_ms = sample_times_ms(show.duration, fps)
    ids = [r.id for r in instance.robots]
    planned = _block_sampler(instance, trajectories, times_ms / 1000.0)

    def block(lo: int, hi: int):
        return planned(lo, hi), show.colors_at(times_ms / 1000.0, slice(lo, hi))

    write_show_blocks(target, ids, times_ms, block, show.storyboard.source)
    safety = show.storyboard.limits.safety_distance
    deviation, closest = check_show_zip(target, ids, times_ms, planned, safety)
    apart = (
        f"closest two drones {closest:.3f} m apart"
        if closest < float("inf")
        else f"no two drones within {CLOSE_REACH * safety:g} m"
    )
    print(
        f"wrote {target}: {len(ids)} drones, {len(times_ms)} samples at {fps:g} fps (0 to "
        f"{times_ms[-1] / 1000.0:.3f} s); read back: positions within {deviation:.2e} m of the "
        f"plan, {apart} (safety distance {safety:g} m)",
        file=sys.stderr,
    )
    if deviation >= ZIP_POSITION_TOL or closest < safety * (1 - 1e-9):
        print(f"stsf: show: {target}: the show read back is not the plan", file=sys.stderr)
        return False
    return True


def _block_sampler(instance, trajectories, times):
    """positions (F, hi - lo, 3) of drones lo..hi of the plan at `times`."""
    from ...planners.instance import Instance
    from ..plots.animate import sample_motion

    def planned(lo: int, hi: int):
        part = Instance(instance.name, instance.robots[lo:hi], {})
        return sample_motion(part, trajectories[lo:hi], times).positions

    return planned
