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
import tempfile
import zipfile
from collections.abc import Callable, Mapping, Sequence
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


# ----------------------------------------------------------------------------- zipped CSV
#
# A show is written and checked in blocks so that memory is bounded by a block, not by the
# show (20,000 drones over 800 s at 24 fps are 9 GB of positions alone): the writer samples a
# block of drones (every sample), writes their CSVs and forgets them; the check reads the CSVs
# back drone by drone (compared with the plan, re-sampled by block), spills what it read to a
# temporary file beside the ZIP, and reads that back a block of frames at a time (every drone)
# for the separation check. A block of positions is at most BLOCK_BYTES.
BLOCK_BYTES = 1 << 26
TRACK_BYTES = 400  # per sample, one drone's CSV being made or read (text, buffers, parse)
TREE_BYTES = 200  # per drone, one frame's k-d tree and its pairs
DRONE_BLOCK_ARRAYS = 5  # (samples, drones, 3) arrays of the check: read, planned, difference,
# their distances and the sampling's temporaries
FRAME_BLOCK_ARRAYS = 2  # (frames, drones, 3): the block of frames and one piece read into it
CLOSE_REACH = 1.25  # the closest two drones are reported exactly within this many safety distances


def drone_block(samples: int) -> int:
    """Drones a block of the writer and of the read-back holds (every sample of each)."""
    return max(1, BLOCK_BYTES // (24 * max(1, samples)))


def frame_block(drones: int) -> int:
    """Frames a block of the separation check holds (every drone in each)."""
    return max(1, BLOCK_BYTES // (24 * max(1, drones)))


def show_zip_bytes(samples: int, drones: int) -> int:
    """Memory that `write_show_blocks` and `check_show_zip` of this many samples and drones
    hold at most (the larger of the check's two phases; the writer holds less)."""
    by_drones = DRONE_BLOCK_ARRAYS * 24 * samples * min(drones, drone_block(samples))
    by_frames = FRAME_BLOCK_ARRAYS * 24 * drones * min(samples, frame_block(drones))
    return max(by_drones + TRACK_BYTES * samples, by_frames + TREE_BYTES * drones)


# positions (F, b, 3) and colours (F, b, 3) of drones lo..hi
Block = Callable[[int, int], tuple[np.ndarray, np.ndarray]]


def write_show_zip(
    target: str | Path,
    ids: Sequence[str],
    times_ms: np.ndarray,
    positions: np.ndarray,
    colors: Mapping[str, Sequence[int]] | None = None,
    source: str = "<instance>",
    frame_colors: np.ndarray | None = None,
) -> None:
    """`write_show_blocks` of sampled positions (F, n, 3): each drone's colour (white when
    unknown), or its colour at each sample (`frame_colors` (F, n, 3))."""
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (len(times_ms), len(ids), 3):
        raise ValueError(f"positions must be (samples, drones, 3), got {positions.shape}")
    if frame_colors is not None:
        frame_colors = np.asarray(frame_colors, dtype=np.int64)
        if frame_colors.shape != positions.shape:
            raise ValueError(f"frame_colors must be (samples, drones, 3), got {frame_colors.shape}")
    palette = np.array([tuple((colors or {}).get(rid, WHITE)) for rid in ids], dtype=np.int64)

    def block(lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        if frame_colors is not None:
            return positions[:, lo:hi], frame_colors[:, lo:hi]
        return positions[:, lo:hi], np.broadcast_to(palette[lo:hi], (len(times_ms), hi - lo, 3))

    write_show_blocks(target, ids, times_ms, block, source)


def write_show_blocks(
    target: str | Path, ids: Sequence[str], times_ms: np.ndarray, block: Block, source: str
) -> None:
    """Write a zipped-CSV show: `<id>.csv` per drone, header `Time_msec,x_m,y_m,z_m,Red,Green,
    Blue`, one line per sample (micrometre precision, so a written separation is within
    2e-6 m of the plan's) with the drone's colour at that sample. `block(lo, hi)` gives the
    positions and colours (F, hi - lo, 3) of drones lo..hi, asked for `drone_block` drones at
    a time. Written to a temporary file first: nothing is left behind on an error."""
    check_file_names(ids, source)
    path = Path(target)
    tmp = path.with_name(path.name + ".tmp")
    stamps = np.asarray(times_ms, dtype=np.int64)
    step = drone_block(len(stamps))
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for lo in range(0, len(ids), step):
                hi = min(len(ids), lo + step)
                positions, colors = block(lo, hi)
                for k in range(hi - lo):
                    info = zipfile.ZipInfo(f"{ids[lo + k]}.csv", date_time=ZIP_TIME)
                    info.compress_type = zipfile.ZIP_DEFLATED
                    zf.writestr(info, track_csv(stamps, positions[:, k], colors[:, k]))
                del positions, colors
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def track_csv(stamps: np.ndarray, positions: np.ndarray, colors: np.ndarray) -> bytes:
    """One drone's CSV: the header and `Time_msec,x,y,z,R,G,B` a sample, positions as
    Python's `f"{x:.6f}"` writes them (compiled: micrometres from |x| * 1e6 rounded, and
    Python's own formatting where that product is too close to a half to be sure)."""
    positions = np.asarray(positions, dtype=float)
    colors = np.asarray(colors, dtype=np.int64)
    size = np.abs(positions)
    if not np.all(size < 1e9):  # not finite, or beyond what the compiled writer formats
        return _track_text(stamps, positions, colors).encode("ascii", errors="strict")
    scaled = size * 1e6
    micro = np.rint(scaled).astype(np.int64)
    doubt = np.abs(scaled - np.floor(scaled) - 0.5) <= 4 * np.spacing(scaled)
    for f, c in zip(*np.nonzero(doubt), strict=True):
        micro[f, c] = int(f"{size[f, c]:.6f}".replace(".", ""))
    out = np.empty(len(CSV_HEADER) + 1 + len(stamps) * 128, dtype=np.uint8)
    out[: len(CSV_HEADER) + 1] = np.frombuffer((CSV_HEADER + "\n").encode("ascii"), np.uint8)
    end = _kernel("_csv_lines")(
        stamps, micro, np.signbit(positions), colors, out, len(CSV_HEADER) + 1
    )
    return out[:end].tobytes()


def _track_text(stamps: np.ndarray, positions: np.ndarray, colors: np.ndarray) -> str:
    """`track_csv` in Python, for values the compiled writer does not format."""
    xs, ys, zs = positions.T.tolist()
    tails = [f",{r},{g},{b}\n" for r, g, b in colors.tolist()]
    return (
        CSV_HEADER
        + "\n"
        + "".join(
            f"{t},{x:.6f},{y:.6f},{z:.6f}{tail}"
            for t, x, y, z, tail in zip(stamps.tolist(), xs, ys, zs, tails, strict=True)
        )
    )


_KERNELS: dict[str, Any] = {}


def _kernel(name: str) -> Any:
    """`_csv_lines` or `_csv_rows` compiled by numba (imported here: only ZIPs need them)."""
    if name not in _KERNELS:
        from numba import njit

        _KERNELS[name] = njit(cache=True)(globals()[name])
    return _KERNELS[name]


def _csv_lines(stamps, micro, negative, colors, out, pos):  # pragma: no cover (numba)
    """Write `t,x,y,z,r,g,b\\n` a sample into `out` from `pos` (x: micrometres and sign);
    returns the end. Integers are written as Python's str() does."""
    digits = np.empty(24, np.uint8)
    for f in range(len(stamps)):
        for c in range(7):
            if c > 0:
                out[pos] = 44  # ','
                pos += 1
            if 1 <= c <= 3:
                value = micro[f, c - 1]
                if negative[f, c - 1]:
                    out[pos] = 45  # '-'
                    pos += 1
                whole, frac = value // 1000000, value % 1000000
            else:
                value = stamps[f] if c == 0 else colors[f, c - 4]
                if value < 0:
                    out[pos] = 45
                    pos += 1
                    value = -value
                whole, frac = value, -1
            k = 0
            while True:
                digits[k] = 48 + whole % 10
                whole //= 10
                k += 1
                if whole == 0:
                    break
            for d in range(k):
                out[pos + d] = digits[k - 1 - d]
            pos += k
            if frac >= 0:
                out[pos] = 46  # '.'
                for d in range(6, 0, -1):
                    out[pos + d] = 48 + frac % 10
                    frac //= 10
                pos += 7
        out[pos] = 10  # '\n'
        pos += 1
    return pos


@dataclass(frozen=True)
class DroneTrack:
    times: np.ndarray  # seconds
    positions: np.ndarray  # (F, 3)
    colors: np.ndarray  # (F, 3) ints


def read_show_zip(path: str | Path) -> dict[str, DroneTrack]:
    """Read a zipped-CSV show as Skybrush does (name = file name without .csv, optional
    header, colours optional and white when absent); `InputError` names the entry and line."""
    with _open_zip(path) as zf:
        entries = _drone_entries(zf, str(path))
        return {name: read_track(zf, entry, str(path)) for name, entry in entries.items()}


def _open_zip(path: str | Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path}: not a readable ZIP file: {exc}") from None


def _drone_entries(zf: zipfile.ZipFile, source: str) -> dict[str, str]:
    """Drone name (file name without .csv) -> entry, in the ZIP's order."""
    entries: dict[str, str] = {}
    for entry in zf.namelist():
        if entry.endswith("/"):
            continue
        name = Path(entry).stem
        if name in entries:
            raise InputError(f"{source}: two files for drone {name!r}")
        entries[name] = entry
    return entries


def read_track(zf: zipfile.ZipFile, entry: str, source: str) -> DroneTrack:
    """One drone's CSV: compiled for lines as `track_csv` writes them (plain decimals, seven
    fields; the same floats Python's float() gives), else with the csv module."""
    data = zf.read(entry)
    table = _fast_rows(data)
    if table is None:
        table = _csv_rows(data.decode("ascii", errors="replace"), f"{source}: {entry}")
    return DroneTrack(table[:, 0] / 1000.0, table[:, 1:4], table[:, 4:7].astype(int))


def _fast_rows(data: bytes) -> np.ndarray | None:
    """(F, 7) from plain lines `t,x,y,z,r,g,b` after an optional `Time...` header; None for
    anything else (the csv module reads it then)."""
    start = 0
    if data[:1] not in b"-0123456789" or not data:
        start = data.find(b"\n") + 1
        if start == 0 or not data[:start].lstrip().lower().startswith(b"time"):
            return None
    buf = np.frombuffer(data, dtype=np.uint8)
    out = np.empty((data.count(b"\n", start) + 1, 7))
    rows = _kernel("_parse_rows")(buf, start, out)
    return None if rows < 0 else out[:rows]


_TENS = np.array([float(f"1e{k}") for k in range(16)])  # exact powers of ten


def _parse_rows(buf, pos, out):  # pragma: no cover (numba)
    """Rows of seven plain decimals (`-?digits(.digits)?`, colours `digits`, at most 15
    digits) into `out`; a value is mantissa / 10^k, correctly rounded as float() is. The
    number of rows, or -1 at anything else (a blank line, a space, an exponent, CR LF)."""
    tens = _TENS
    n, row = len(buf), 0
    while pos < n:
        for c in range(7):
            negative = c <= 3 and buf[pos] == 45
            if negative:
                pos += 1
            mantissa, count, scale = 0, 0, -1
            while pos < n:
                ch = buf[pos]
                if 48 <= ch <= 57:
                    mantissa = mantissa * 10 + (ch - 48)
                    count += 1
                    if scale >= 0:
                        scale += 1
                elif ch == 46 and 1 <= c <= 3 and scale < 0 and count > 0:
                    scale = 0
                else:
                    break
                pos += 1
            if count == 0 or count > 15 or scale == 0:
                return -1
            value = mantissa / tens[max(scale, 0)]
            out[row, c] = -value if negative else value
            if c < 6:
                if pos >= n or buf[pos] != 44:
                    return -1
                pos += 1
        if pos < n:
            if buf[pos] != 10:
                return -1
            pos += 1
        row += 1
    return row


def _csv_rows(text: str, where: str) -> np.ndarray:
    """(F, 7) times [ms], positions and colours (white when absent) of one drone's CSV."""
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
            raise InputError(f"{where} line {line_no}: bad row {row!r}") from None
        if len(values) != 4 or len(rgb) != 3:
            raise InputError(f"{where} line {line_no}: bad row {row!r}")
        rows.append(values + rgb)
    return np.array(rows, dtype=float).reshape(-1, 7)


def check_show_zip(
    path: str | Path,
    ids: Sequence[str],
    times_ms: np.ndarray,
    planned: Callable[[int, int], np.ndarray],
    safety: float,
) -> tuple[float, float]:
    """Read a written show back (as `read_show_zip` does) and compare it with the plan
    (`planned(lo, hi)`: positions (F, hi - lo, 3) of drones lo..hi): (the largest distance
    between a read and a planned position, the smallest distance between two drones in any
    frame, exact up to CLOSE_REACH safety distances, inf if no two came that close).
    `InputError` if drones or times differ. Memory: `show_zip_bytes`."""
    samples, step = len(times_ms), drone_block(len(times_ms))
    expected = np.asarray(times_ms, dtype=float) / 1000.0
    deviation = 0.0
    with _open_zip(path) as zf, tempfile.TemporaryFile(dir=Path(path).parent) as spill:
        entries = _drone_entries(zf, str(path))
        if sorted(entries) != sorted(ids):
            raise InputError(f"{path}: the drones read back differ from the show's")
        for lo in range(0, len(ids), step):
            hi = min(len(ids), lo + step)
            read = np.empty((samples, hi - lo, 3))
            for k, rid in enumerate(ids[lo:hi]):
                track = read_track(zf, entries[rid], str(path))
                if track.times.shape != expected.shape or np.any(
                    np.abs(track.times - expected) > 1e-9
                ):
                    raise InputError(f"{path}: drone {rid!r}: other sample times than written")
                read[:, k] = track.positions
            if read.size:
                deviation = max(
                    deviation, float(np.linalg.norm(read - planned(lo, hi), axis=2).max())
                )
            read.tofile(spill)
            del read
        closest = _closest_pair(spill, samples, len(ids), step, CLOSE_REACH * safety)
    return deviation, closest


def _closest_pair(spill, samples: int, drones: int, step: int, reach: float) -> float:
    """The closest two drones in any frame of the spilled positions (drone blocks of `step`
    drones, every sample of each, one after another), found by k-d tree pairs within
    `reach` a frame; inf when none is that close."""
    from scipy.spatial import cKDTree

    closest = math.inf
    if drones < 2:
        return closest
    frames = frame_block(drones)
    buf = np.empty((min(frames, samples), drones, 3))
    for f0 in range(0, samples, frames):
        f1 = min(samples, f0 + frames)
        for lo in range(0, drones, step):
            width = min(drones, lo + step) - lo
            spill.seek((lo * samples + f0 * width) * 24)
            piece = np.fromfile(spill, dtype=float, count=(f1 - f0) * width * 3)
            buf[: f1 - f0, lo : lo + width] = piece.reshape(f1 - f0, width, 3)
        for frame in buf[: f1 - f0]:
            tree = cKDTree(frame, balanced_tree=False, compact_nodes=False)
            pairs = tree.query_pairs(reach, output_type="ndarray")
            if len(pairs):
                gaps = np.linalg.norm(frame[pairs[:, 0]] - frame[pairs[:, 1]], axis=1)
                closest = min(closest, float(gaps.min()))
    return closest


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
    "track_csv",
    "write_show_blocks",
    "write_show_zip",
]
