"""Skybrush Studio files (issue 16): static formations in, transitions out.

Formats, as Skybrush Studio for Blender reads them (its `add_markers_from_static_csv.py` and
`add_markers_from_zipped_csv.py` operators; documented on its Formations panel page):

- *Static CSV* ("From static CSV file"): one line a drone, `Name,x_m,y_m,z_m` and optionally
  `Red,Green,Blue` (integers 0..255; Skybrush takes them as linear colours); empty lines are
  skipped, a first line whose first field starts with `Name` is a header; a drone without
  colours is white when others have them. Metres, z up.
- *Zipped CSV* ("From zipped CSV files"): a ZIP with one CSV per drone, the drone's name the
  file name without `.csv`, each line `Time_msec,x_m,y_m,z_m,Red,Green,Blue` (a
  `Time_msec,...` header line allowed; Skybrush orders the files by natural sort).

`import_skybrush` builds the transition between two static formations
(`show.transition_instance`); `write_show_zip` writes sampled positions as a zipped-CSV show,
`read_show_zip` reads one back the way Skybrush does.
"""

from __future__ import annotations

import csv
import io
import math
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...planners.instance import InputError, Instance, finite_number, read_text
from ..errors import ParameterError
from .show import (
    DEFAULT_RADIUS,
    IDLE_MODES,
    SKYBRUSH_AMAX,
    SKYBRUSH_VMAX_H,
    SKYBRUSH_VMAX_V,
    precedence_cycle,
    transition_instance,
)

CSV_HEADER = "Time_msec,x_m,y_m,z_m,Red,Green,Blue"
WHITE = (255, 255, 255)
DEFAULT_FPS = 24.0
ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed entry times: the same show gives the same bytes


@dataclass(frozen=True)
class Formation:
    """A static formation: drone names, points (n, 3) and colours (n, 3) or None."""

    source: str
    names: list[str]
    points: np.ndarray
    colors: np.ndarray | None


def read_static_csv(path: str | Path) -> Formation:
    """Read a Skybrush static formation CSV; `InputError` names the file and the line."""
    source = str(path)
    text = read_text(path).removeprefix("\ufeff")  # a spreadsheet's byte-order mark
    names: list[str] = []
    points: list[tuple[float, float, float]] = []
    colors: list[tuple[int, int, int] | None] = []
    seen: dict[str, int] = {}
    first = True
    for line_no, row in enumerate(csv.reader(io.StringIO(text)), start=1):
        if not row or all(not cell.strip() for cell in row):
            continue
        if first:
            first = False
            if row[0].strip().lower().startswith("name"):
                continue  # the header line
        where = f"{source}: line {line_no}"
        if len(row) < 4:
            raise InputError(f"{where}: expected Name,x_m,y_m,z_m[,Red,Green,Blue], got {row!r}")
        if len(row) in (5, 6):
            raise InputError(f"{where}: a colour needs Red, Green and Blue, got {row[4:]!r}")
        name = row[0].strip()
        if not name:
            raise InputError(f"{where}: field 'Name' is empty")
        if name in seen:
            raise InputError(f"{where}: drone name {name!r} is also on line {seen[name]}")
        seen[name] = line_no
        xyz = [
            finite_number(cell, f"{where}: field {label!r}")
            for label, cell in zip(("x_m", "y_m", "z_m"), row[1:4], strict=True)
        ]
        rgb = None
        if len(row) >= 7:
            rgb = tuple(
                _channel(cell, label, where)
                for label, cell in zip(("Red", "Green", "Blue"), row[4:7], strict=True)
            )
        names.append(name)
        points.append((xyz[0], xyz[1], xyz[2]))
        colors.append(rgb)  # type: ignore[arg-type]
    if not names:
        raise InputError(f"{source}: no drones (one line a drone: Name,x_m,y_m,z_m)")
    has_colors = any(c is not None for c in colors)
    table = (
        np.array([c if c is not None else WHITE for c in colors], dtype=int) if has_colors else None
    )
    return Formation(source, names, np.array(points, dtype=float), table)


def _channel(cell: str, label: str, where: str) -> int:
    try:
        value = int(cell.strip())
    except ValueError:
        raise InputError(
            f"{where}: field {label!r} must be an integer 0..255, got {cell!r}"
        ) from None
    if not 0 <= value <= 255:
        raise InputError(f"{where}: field {label!r} must be in 0..255, got {value}")
    return value


@dataclass(frozen=True)
class SkybrushImport:
    instance: Instance
    fixed_by: str | None  # "name" or "row" for the fixed assignment, else None
    colors_from: str | None  # "from", "to" or None
    cycle: list[str] | None  # drones of a precedence cycle, if any


def import_skybrush(
    from_csv: str | Path,
    to_csv: str | Path,
    assignment: str = "optimal",
    radius: float = DEFAULT_RADIUS,
    vmax_h: float = SKYBRUSH_VMAX_H,
    vmax_v: float = SKYBRUSH_VMAX_V,
    amax: float = SKYBRUSH_AMAX,
    vmax: float | None = None,
    fixed_paths: bool = False,
    idle: str = "hold",
    park_altitude: float | None = None,
) -> SkybrushImport:
    """The transition from one static formation to another. Drones are FROM's (names kept as
    robot ids, in FROM's order). `fixed`: when both files hold the same names, each drone goes
    to its own name's point in TO (a name is a drone in Skybrush, and files written by other
    tools need not list drones in the same order); otherwise drone i goes to row i of TO.
    Colours (meta["colors"]): FROM's colour of each drone, or, when only TO has colours, the
    colour of the TO point it flies to (unlit, black, for a drone that takes no part). The
    instance declares its limits as its airspace (planners may re-route drones) unless
    `fixed_paths`. TO may have fewer points than FROM has drones: the assignment picks the
    drones that take part, and the others hold their place (`idle` "hold"), fly straight up or
    down to `park_altitude` ("park") or land below their place at z = 0 ("land")."""
    _check_options(radius, vmax_h, vmax_v, amax, vmax, idle, park_altitude)
    start = read_static_csv(from_csv)
    target = read_static_csv(to_csv)
    idle_points = start.points.copy()
    idle_points[:, 2] = 0.0 if idle == "land" else (park_altitude or 0.0)
    targets, target_names, target_colors = target.points, target.names, target.colors
    fixed_by = None
    if assignment == "fixed":
        if len(start.names) == len(target.names) and set(start.names) == set(target.names):
            fixed_by = "name"
            row = {name: k for k, name in enumerate(target.names)}
            order = np.array([row[name] for name in start.names])
            targets, target_names = targets[order], [target.names[k] for k in order]
            target_colors = None if target_colors is None else target_colors[order]
        else:
            fixed_by = "row"
    show: dict[str, Any] = {
        "from": str(from_csv),
        "to": str(to_csv),
        "source": "skybrush",
        "assignment": assignment,
    }
    if fixed_by:
        show["fixed_by"] = fixed_by
    name = f"skybrush-{Path(from_csv).stem}-{Path(to_csv).stem}"
    instance, goal = transition_instance(
        name,
        start.names,
        start.points,
        targets,
        assignment=assignment,
        radius=radius,
        vmax_h=vmax_h,
        vmax_v=vmax_v,
        amax=amax,
        vmax=vmax,
        sources=(start.source, target.source),
        target_names=target_names,
        meta={"show": show},
        fixed_paths=fixed_paths,
        idle=idle,
        idle_points=idle_points,
    )
    colors_from = _colors(instance, start, target_colors, goal)
    return SkybrushImport(instance, fixed_by, colors_from, precedence_cycle(instance))


def _check_options(radius, vmax_h, vmax_v, amax, vmax, idle, park_altitude) -> None:
    for key, value in (("radius", radius), ("vmax_h", vmax_h), ("vmax_v", vmax_v), ("amax", amax)):
        if not (value > 0 and math.isfinite(value)):
            raise ParameterError(f"must be a positive number, got {value!r}", key)
    if vmax is not None and not (vmax > 0 and math.isfinite(vmax)):
        raise ParameterError(f"must be a positive number, got {vmax!r}", "vmax")
    if idle not in IDLE_MODES:
        raise ParameterError(f"must be one of {', '.join(IDLE_MODES)}, got {idle!r}", "idle")
    if idle == "park" and (park_altitude is None or not math.isfinite(park_altitude)):
        raise ParameterError("idle drones park at this altitude: give a number", "park_altitude")


def _colors(instance: Instance, start: Formation, target_colors, goal) -> str | None:
    """meta["colors"] from FROM's colours, else from the TO point each drone flies to (black
    for a drone that takes no part); which of the two, or None."""
    colors_from = None
    table = None
    if start.colors is not None:
        colors_from, table = "from", start.colors
    elif target_colors is not None:
        colors_from = "to"
        table = np.where((goal >= 0)[:, None], target_colors[np.maximum(goal, 0)], 0)
    if table is not None:
        instance.meta["colors"] = {
            n: [int(c) for c in rgb] for n, rgb in zip(start.names, table, strict=True)
        }
        instance.meta["show"]["colors_from"] = colors_from
    return colors_from


# ----------------------------------------------------------------------------- shows out


def check_file_names(ids: Sequence[str], source: str) -> None:
    """Every drone becomes `<id>.csv` in the ZIP: refuse ids that are no plain file name."""
    for rid in ids:
        bad = (
            not rid
            or rid in (".", "..")
            or any(ch in rid for ch in '/\\:*?"<>|')
            or any(ord(ch) < 32 for ch in rid)
        )
        if bad:
            raise InputError(
                f"{source}: robot id {rid!r} cannot be a file name in the ZIP (one CSV a drone, "
                "named by its id)"
            )


def sample_times_ms(duration: float, fps: float) -> np.ndarray:
    """Whole milliseconds k * 1000 / fps (rounded), k = 0.. until the first at or after
    `duration`: the positions are taken at exactly these times, so the integer Time_msec
    column is exact."""
    if not (fps > 0 and math.isfinite(fps)) or fps > 1000:
        raise ParameterError(f"must be in (0, 1000] frames per second, got {fps!r}", "fps")
    frames = max(1, math.ceil(duration * fps - 1e-9))
    ms = np.round(np.arange(frames + 1) * 1000.0 / fps).astype(np.int64)
    if ms[-1] < duration * 1000.0:
        ms = np.append(ms, math.ceil(duration * 1000.0))
    return ms


# What writing and reading back a zipped-CSV show holds at once, in (samples, drones, 3) arrays
# of 8 bytes: the sampled positions, the colours, the positions read back and the tracks read
# (positions and colours per drone). 20,000 drones at 24 fps over 800 s passed 18 GB before
# the read-back.
ZIP_ARRAYS = 5


def show_zip_bytes(samples: int, drones: int) -> int:
    """Memory that `write_show_zip` and `check_show_zip` of this many samples and drones need."""
    return ZIP_ARRAYS * samples * drones * 3 * 8


def write_show_zip(
    target: str | Path,
    ids: Sequence[str],
    times_ms: np.ndarray,
    positions: np.ndarray,
    colors: Mapping[str, Sequence[int]] | None = None,
    source: str = "<instance>",
    frame_colors: np.ndarray | None = None,
) -> None:
    """Write a zipped-CSV show: `<id>.csv` per drone, header `Time_msec,x_m,y_m,z_m,Red,Green,
    Blue`, one line per sample (positions (F, n, 3), micrometre precision, so a written
    separation is within 2e-6 m of the plan's), the drone's colour (white when unknown), or its
    colour at each sample (`frame_colors` (F, n, 3): a show whose scenes light drones anew).
    Written to a temporary file first: nothing is left behind on an error."""
    check_file_names(ids, source)
    palette = {rid: tuple((colors or {}).get(rid, WHITE)) for rid in ids}
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (len(times_ms), len(ids), 3):
        raise ValueError(f"positions must be (samples, drones, 3), got {positions.shape}")
    if frame_colors is not None and np.shape(frame_colors) != positions.shape:
        raise ValueError(f"frame_colors must be (samples, drones, 3), got {np.shape(frame_colors)}")
    path = Path(target)
    tmp = path.with_name(path.name + ".tmp")
    stamps = [int(t) for t in times_ms]
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for k, rid in enumerate(ids):
                if frame_colors is None:
                    tails = [",{},{},{}\n".format(*palette[rid])] * len(stamps)
                else:
                    tails = [
                        f",{r},{g},{b}\n" for r, g, b in np.asarray(frame_colors)[:, k].tolist()
                    ]
                xs, ys, zs = positions[:, k, :].T.tolist()
                body = (
                    CSV_HEADER
                    + "\n"
                    + "".join(
                        f"{t},{x:.6f},{y:.6f},{z:.6f}{tail}"
                        for t, x, y, z, tail in zip(stamps, xs, ys, zs, tails, strict=True)
                    )
                )
                info = zipfile.ZipInfo(f"{rid}.csv", date_time=ZIP_TIME)
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, body.encode("ascii", errors="strict"))
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@dataclass(frozen=True)
class DroneTrack:
    times: np.ndarray  # seconds
    positions: np.ndarray  # (F, 3)
    colors: np.ndarray  # (F, 3) ints


def read_show_zip(path: str | Path) -> dict[str, DroneTrack]:
    """Read a zipped-CSV show as Skybrush does (name = file name without .csv, optional
    header, colours optional and white when absent); `InputError` names the entry and line."""
    source = str(path)
    tracks: dict[str, DroneTrack] = {}
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise InputError(f"{source}: not a readable ZIP file: {exc}") from None
    with zf:
        for entry in zf.namelist():
            if entry.endswith("/"):
                continue
            name = Path(entry).stem
            if name in tracks:
                raise InputError(f"{source}: two files for drone {name!r}")
            text = zf.read(entry).decode("ascii", errors="replace")
            rows: list[list[float]] = []
            first = True
            for line_no, row in enumerate(csv.reader(io.StringIO(text)), start=1):
                if not row:
                    continue
                if first:  # the first non-empty line may be the header
                    first = False
                    if row[0].strip().lower().startswith("time"):
                        continue
                try:
                    values = [float(v) for v in row[:4]]
                    rgb = [int(v) for v in row[4:7]] if len(row) > 4 else list(WHITE)
                except ValueError:
                    raise InputError(f"{source}: {entry} line {line_no}: bad row {row!r}") from None
                if len(values) != 4 or len(rgb) != 3:
                    raise InputError(f"{source}: {entry} line {line_no}: bad row {row!r}")
                rows.append(values + rgb)
            table = np.array(rows, dtype=float).reshape(-1, 7)
            tracks[name] = DroneTrack(
                table[:, 0] / 1000.0, table[:, 1:4], table[:, 4:7].astype(int)
            )
    return tracks


def check_show_zip(
    path: str | Path, ids: Sequence[str], times_ms: np.ndarray, positions: np.ndarray
) -> tuple[float, float]:
    """Read a written show back (`read_show_zip`) and compare it with the positions it was
    written from: (the largest distance between a read and a planned position, the smallest
    distance between two drones in any frame). `InputError` if drones or times differ."""
    from scipy.spatial import cKDTree

    tracks = read_show_zip(path)
    if sorted(tracks) != sorted(ids):
        raise InputError(f"{path}: the drones read back differ from the show's")
    expected = np.asarray(times_ms, dtype=float) / 1000.0
    read = np.empty_like(np.asarray(positions, dtype=float))
    for k, rid in enumerate(ids):
        track = tracks[rid]
        if track.times.shape != expected.shape or np.any(np.abs(track.times - expected) > 1e-9):
            raise InputError(f"{path}: drone {rid!r}: other sample times than written")
        read[:, k] = track.positions
    deviation = float(np.linalg.norm(read - positions, axis=2).max()) if read.size else 0.0
    closest = math.inf
    for frame in read:
        if len(frame) > 1:
            closest = min(closest, float(cKDTree(frame).query(frame, k=2)[0][:, 1].min()))
    return deviation, closest


__all__ = [
    "CSV_HEADER",
    "check_show_zip",
    "DEFAULT_FPS",
    "Formation",
    "SkybrushImport",
    "import_skybrush",
    "read_show_zip",
    "read_static_csv",
    "sample_times_ms",
    "show_zip_bytes",
    "write_show_zip",
]
