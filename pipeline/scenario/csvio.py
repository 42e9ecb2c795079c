"""CSV import and export of scenarios.

File format: one header row naming the columns ``t,fx,fy,fz,wx,wy,wz`` (any order; s, m/s², rad/s), then one
row per sample. Accepted variations: a UTF-8 byte-order mark; ``;`` (with decimal comma) or tab as delimiter;
``#`` comment lines and blank lines; explicit units in the header, ``fx[g]`` or ``wx (deg/s)``, converted to SI:

    t: s, ms                 f: m/s^2 (m/s², m/s2), g (× 9.81)            ω: rad/s, deg/s (× π/180)

Every problem raises :class:`~pipeline.errors.InputError` with one line naming the file line (1-based), the
column and the fix. Files are parsed in chunks of rows (numpy), calling ``progress(fraction)`` on the way.
"""

from __future__ import annotations

import io
import math
import os
import re
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.limits import MAX_CSV_LINE_CHARS, MAX_INPUT_SAMPLES, excerpt
from pipeline.scenario.runs import GRAVITY, Scenario
from pipeline.storage.atomic import atomic_open
from pipeline.utf8 import first_bad_byte

COLUMNS = ("t", "fx", "fy", "fz", "wx", "wy", "wz")
"""Column names: time (s), specific force in R (m/s²), angular rate in R (rad/s)."""

MIN_SAMPLES = 10
"""Fewest data rows a scenario file may have."""

CHUNK_ROWS = 100_000
"""Rows parsed per numpy call."""

UNIFORM_TOLERANCE = 0.01
"""Largest accepted |Δt − median Δt| / median Δt (jitter from printed time stamps)."""

MAX_RESAMPLED_SAMPLES = MAX_INPUT_SAMPLES
"""Refuse a resampled time base longer than this (a gap or wrong unit would otherwise exhaust memory): the run's
own input budget (issue 21, H3: 50 M samples, the old bound, reached 5 GB on a recording with one 1e5 s gap)."""

_UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "sec": 1.0, "ms": 1e-3},
    "specific_force": {"m/s^2": 1.0, "m/s²": 1.0, "m/s2": 1.0, "m s^-2": 1.0, "g": GRAVITY},
    "angular_rate": {"rad/s": 1.0, "deg/s": math.pi / 180.0, "°/s": math.pi / 180.0, "dps": math.pi / 180.0},
}
_KIND = {"t": "time", "fx": "specific_force", "fy": "specific_force", "fz": "specific_force",
         "wx": "angular_rate", "wy": "angular_rate", "wz": "angular_rate"}
_HEADER_CELL = re.compile(r"^\s*([A-Za-z_]\w*)\s*(?:\[\s*([^\]]*?)\s*\]|\(\s*([^)]*?)\s*\))?\s*$")
TIME_UNITS = _UNITS["time"]
"""Time units a header may state (unit → seconds), shared with other CSV readers (pipeline/odometry)."""


def header_cell(cell: str) -> tuple[str, str | None] | None:
    """(lower-case name, unit or None) of a header cell such as ``fx[g]`` or ``wx (deg/s)``; None when the cell is
    not a column name."""
    match = _HEADER_CELL.match(cell)
    if not match:
        return None
    unit = match.group(2) if match.group(2) is not None else match.group(3)
    return match.group(1).lower(), unit


MAX_SPECIFIC_FORCE = 2000.0
"""m/s² (≈ 200 g): beyond the full scale of MEMS IMU accelerometers (commonly ±2 … ±200 g; an estimate from
typical datasheet ranges), so a larger value is a corrupt cell, never a measurement."""

MAX_ANGULAR_RATE = 100.0
"""rad/s (≈ 5700 °/s): beyond the full scale of MEMS gyroscopes (commonly up to ±2000 °/s ≈ 35 rad/s; an
estimate from typical datasheet ranges)."""


def _bounded_lines(handle: io.TextIOBase, source: str) -> Iterator[tuple[int, str]]:
    """(line number, line) of a text file, refusing a line longer than MAX_CSV_LINE_CHARS without reading it."""
    number = 0
    while True:
        raw = handle.readline(MAX_CSV_LINE_CHARS + 1)
        if not raw:
            return
        number += 1
        if len(raw) > MAX_CSV_LINE_CHARS:
            raise InputError(f"{source}: line {number} is longer than {MAX_CSV_LINE_CHARS} characters (a header or "
                             "row of seven numbers needs under 200); this is not a scenario CSV")
        yield number, raw


def _looks_numeric(cell: str) -> bool:
    try:
        float(cell.replace(",", "."))
    except ValueError:
        return False
    return True


def _parse_header(line: str, line_number: int, source: str) -> tuple[str, list[str], list[float], dict[str, str]]:
    """Delimiter, column names in file order, SI scale per column, and the units named in the header."""
    delimiter = ";" if ";" in line else "\t" if "\t" in line else ","
    cells = [cell.strip() for cell in line.split(delimiter)]
    if all(_looks_numeric(c) for c in cells if c):
        raise InputError(f"{source}: line {line_number} holds numbers but a header row is expected; add the header "
                         f"line '{','.join(COLUMNS)}' above the data")
    names: list[str] = []
    scales: list[float] = []
    units: dict[str, str] = {}
    for position, cell in enumerate(cells, start=1):
        match = _HEADER_CELL.match(cell)
        if not match:
            raise InputError(f"{source}: line {line_number}, header column {position} {excerpt(cell)} is not a column "
                             "name; "
                             f"use {','.join(COLUMNS)} with optional units like fx[g] or wx (deg/s)")
        name = match.group(1).lower()
        unit = match.group(2) if match.group(2) is not None else match.group(3)
        names.append(name)
        scale = 1.0
        if name in _KIND and unit:
            kind = _KIND[name]
            table = _UNITS[kind]
            key = unit.strip().lower().replace(" ", "")
            if key not in table:
                raise InputError(f"{source}: line {line_number}, column {name!r}: unknown unit {excerpt(unit)}; "
                                 f"use one of {', '.join(table)} (or none for SI)")
            scale = table[key]
            units[name] = unit
        scales.append(scale)
    duplicated = sorted({n for n in names if names.count(n) > 1})
    missing = [c for c in COLUMNS if c not in names]
    extra = [n for n in names if n not in COLUMNS]
    if duplicated or missing or extra:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing)}")
        if extra:
            shown = [e if len(e) <= 24 else e[:21] + "…" for e in list(dict.fromkeys(extra))[:3]]  # identifiers only
            parts.append(f"unexpected {', '.join(shown)}")
        if duplicated:
            parts.append(f"duplicated {', '.join(duplicated)}")
        raise InputError(f"{source}: line {line_number}, header: {'; '.join(parts)}; the header must name exactly "
                         f"the columns {','.join(COLUMNS)}")
    return delimiter, names, scales, units


def _locate_bad_row(lines: list[str], numbers: list[int], delimiter: str, names: list[str], source: str,
                    is_last_chunk: bool) -> InputError:
    """Find the first unparsable row of a chunk and describe it (numpy does not say where it failed)."""
    width = len(names)
    for index, (text, number) in enumerate(zip(lines, numbers, strict=True)):
        cells = text.split(delimiter)
        if len(cells) != width:
            if len(cells) < width and is_last_chunk and index == len(lines) - 1:
                return InputError(f"{source}: line {number} has {len(cells)} of {width} fields — the file looks "
                                  "truncated; delete the incomplete last line or re-export the file")
            return InputError(f"{source}: line {number} has {len(cells)} fields, expected {width} "
                              f"({','.join(names)}); fix the delimiter or the row")
        for name, cell in zip(names, cells, strict=True):
            try:
                float(cell)
            except ValueError:
                return InputError(f"{source}: line {number}, column {name!r}: {excerpt(cell.strip())} is not a number; "
                                  "use plain decimal numbers (SI units)")
    return InputError(f"{source}: lines {numbers[0]}–{numbers[-1]} could not be parsed as numbers; check the "
                      "delimiter and number format")


def load_csv(path: str | os.PathLike[str], *, resample: bool = False,
             progress: Callable[[float], None] | None = None) -> Scenario:
    """Read a scenario CSV (see module docstring) into a :class:`Scenario` named after the file stem.

    Warnings (resampling, unusual gravity magnitude) go to ``info["warnings"]``.
    """
    file_path = Path(path)
    source = file_path.name
    if not file_path.is_file():
        raise InputError(f"{file_path}: file not found; check the path")
    size = max(file_path.stat().st_size, 1)
    warnings: list[str] = []
    chunks: list[np.ndarray] = []
    row_numbers: list[np.ndarray] = []  # file line of each data row (for error messages)
    header: tuple[str, list[str], list[float], dict[str, str]] | None = None
    pending: list[str] = []
    pending_numbers: list[int] = []
    consumed = 0
    rows = 0

    def flush(last: bool) -> None:
        nonlocal pending, pending_numbers
        if not pending:
            return
        assert header is not None
        delimiter, names, _, _ = header
        text = "\n".join(pending)
        if delimiter == ";":
            text = text.replace(",", ".")
            lines_for_errors = [line.replace(",", ".") for line in pending]
        else:
            lines_for_errors = pending
        try:
            block = np.loadtxt(io.StringIO(text), delimiter=delimiter, ndmin=2, comments=None, dtype=float,
                               quotechar=None)
            if block.shape[1] != len(names):
                raise ValueError("width")
        except (ValueError, IndexError, OverflowError):
            raise _locate_bad_row(lines_for_errors, pending_numbers, delimiter, names, source, last) from None
        if block.shape[0] != len(pending):
            raise _locate_bad_row(lines_for_errors, pending_numbers, delimiter, names, source, last)
        chunks.append(block)
        row_numbers.append(np.asarray(pending_numbers, dtype=np.int64))
        pending, pending_numbers = [], []
        if progress is not None:
            progress(min(1.0, consumed / size))

    try:
        with open(file_path, encoding="utf-8-sig", newline=None) as handle:
            for line_number, raw in _bounded_lines(handle, source):
                consumed += len(raw)
                line = raw.strip()
                if not line or line.startswith("#"):
                    continue
                if "\x00" in line:
                    raise InputError(f"{source}: line {line_number} contains NUL bytes; this is not a text CSV file")
                if header is None:
                    header = _parse_header(line, line_number, source)
                    continue
                pending.append(line)
                pending_numbers.append(line_number)
                rows += 1
                if rows > MAX_INPUT_SAMPLES:
                    raise InputError(f"{source}: more than {MAX_INPUT_SAMPLES:,} data rows, above the memory budget "
                                     "(about 2 GiB per run); cut the recording into shorter runs")
                if len(pending) >= CHUNK_ROWS:
                    flush(last=False)
            flush(last=True)
    except UnicodeDecodeError as error:  # its position is inside the decoder's buffer: find the file's own
        offset, line = first_bad_byte(file_path) or (error.start, 0)
        raise InputError(f"{source}: byte {offset} (line {line}) is not UTF-8 text; save the file as UTF-8 "
                         "CSV") from None
    except OSError as error:
        raise InputError(f"{file_path}: cannot read ({error.strerror}); check the path and permissions") from None
    if header is None:
        raise InputError(f"{source}: the file is empty; it needs a header line '{','.join(COLUMNS)}' and data rows")
    delimiter, names, scales, units = header
    data = np.concatenate(chunks) if chunks else np.empty((0, len(names)))
    lines = np.concatenate(row_numbers) if row_numbers else np.empty(0, dtype=np.int64)
    chunks.clear()  # drop the per-chunk copies
    row_numbers.clear()
    if data.shape[0] < MIN_SAMPLES:
        raise InputError(f"{source}: {data.shape[0]} data rows, at least {MIN_SAMPLES} are needed; add samples")
    order = [names.index(c) for c in COLUMNS]
    scale = np.array(scales)[order]
    data = data[:, order]
    bad = ~np.isfinite(data)
    if bad.any():
        row, column = np.argwhere(bad)[0]
        raise InputError(f"{source}: line {lines[row]}, column {COLUMNS[column]!r} is {float(data[row, column])!r}; "
                         "NaN and infinite values are not allowed — fill or remove the row")
    with np.errstate(over="ignore", invalid="ignore"):
        data *= scale
        t = data[:, 0]
        dt = np.diff(t)
    if not np.all(np.isfinite(data)):
        raise InputError(f"{source}: values overflow after unit conversion; check the units in the header")
    not_increasing = np.flatnonzero(~(dt > 0))
    if not_increasing.size:
        k = not_increasing[0] + 1
        raise InputError(f"{source}: line {lines[k]}, column 't': time {float(t[k])!r} does not increase (previous "
                         f"{float(t[k - 1])!r}); sort the rows by time and remove duplicates")
    outside = np.abs(data[:, 1:]) > np.repeat([MAX_SPECIFIC_FORCE, MAX_ANGULAR_RATE], 3)
    if outside.any():
        row, column = np.argwhere(outside)[0]
        unit = "m/s²" if column < 3 else "rad/s"
        value = float(data[row, column + 1])
        raise InputError(f"{source}: line {lines[row]}, column {COLUMNS[column + 1]!r} is {value:.3g} "
                         f"{unit}, beyond any IMU's range (|f| ≤ {MAX_SPECIFIC_FORCE:g} m/s², |ω| ≤ "
                         f"{MAX_ANGULAR_RATE:g} rad/s); fix or remove the row")
    t0 = float(t[0])
    if t0 != 0.0:  # start times are relative, whatever their origin (epoch stamps lose the grid otherwise)
        t -= t0
        dt = np.diff(t)
    period = float(np.median(dt))
    if "t" not in units and period >= 0.5:
        raise InputError(f"{source}: column 't': median sample period {period:g} s is implausible for an IMU "
                         "record — if the time is in milliseconds, divide by 1000 or label the header t[ms]")
    jitter = float(np.max(np.abs(dt - period))) / period
    if jitter > UNIFORM_TOLERANCE:
        k = int(np.argmax(np.abs(dt - period))) + 1
        if not resample:
            raise InputError(f"{source}: line {lines[k]}, column 't': sampling is not uniform (step {dt[k - 1]:g} s, "
                             f"median {period:g} s); pass resample=True (CLI --resample) to interpolate onto a "
                             "uniform grid")
        count = int(math.floor((t[-1] - t[0]) / period + 1e-9)) + 1
        if count > MAX_RESAMPLED_SAMPLES:  # the time span, before the grid over it is allocated (issue 21, H3)
            raise InputError(f"{source}: column 't': resampling at the median period {period:g} s would give {count:,} "
                             f"samples, above the memory budget of {MAX_RESAMPLED_SAMPLES:,}; fix the time column "
                             "(gaps or wrong unit)")
        t_uniform = t[0] + np.arange(count) * period
        data = np.column_stack([t_uniform] + [np.interp(t_uniform, t, data[:, c]) for c in range(1, 7)])
        warnings.append(f"non-uniform sampling (largest step deviation {jitter:.1%} at line {lines[k]}): linearly "
                        f"interpolated onto a uniform {period:g} s grid ({count} samples)")
        t = data[:, 0]
    specific_force = data[:, 1:4]
    angular_rate = data[:, 4:7]
    magnitude = float(np.median(np.linalg.norm(specific_force, axis=1)))
    if not any(c in units for c in ("fx", "fy", "fz")):
        if 0.5 <= magnitude <= 1.5:
            raise InputError(f"{source}: columns fx, fy, fz: median |f| = {magnitude:.3g} — looks like g; multiply by "
                             "9.81 or label the header fx[g],fy[g],fz[g]")
    if not 5.0 <= magnitude <= 15.0:
        warnings.append(f"median |f| = {magnitude:.3g} m/s², expected ≈ 9.81 (specific force includes gravity)")
    rate_p99 = float(np.max(np.percentile(np.abs(angular_rate), 99, axis=0)))
    if not any(c in units for c in ("wx", "wy", "wz")) and rate_p99 > 3.0:
        raise InputError(f"{source}: columns wx, wy, wz: 99th percentile |ω| = {rate_p99:.3g} rad/s is implausible "
                         "for a train — looks like deg/s; multiply by π/180 or label the header wx[deg/s]")
    if progress is not None:
        progress(1.0)
    info = {"source": str(file_path), "rows": int(data.shape[0]), "delimiter": delimiter, "time_origin_s": t0,
            "units": {c: units.get(c, "SI") for c in COLUMNS}, "warnings": warnings}
    return Scenario(name=file_path.stem, t=t, specific_force=specific_force, angular_rate=angular_rate,
                    description=f"Imported from {source}", info=info)


def save_csv(scenario: Scenario, path: str | os.PathLike[str]) -> None:
    """Write ``scenario`` as CSV (header ``t,fx,fy,fz,wx,wy,wz``, SI, repr precision — round trip is exact),
    atomically."""
    columns = np.column_stack([scenario.t, scenario.specific_force, scenario.angular_rate])
    with atomic_open(path, "w") as handle:
        handle.write(",".join(COLUMNS) + "\n")
        for start in range(0, columns.shape[0], CHUNK_ROWS):
            block = columns[start:start + CHUNK_ROWS].tolist()
            handle.write("\n".join(",".join(map(repr, row)) for row in block))
            handle.write("\n")
