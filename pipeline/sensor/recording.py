"""Import of a sensor recording (the project's CSV, or an Xsens MT Manager text export) and of a run's prediction.

Project CSV: the scenario format of :mod:`pipeline.scenario.csvio` (columns ``t,fx,fy,fz,wx,wy,wz`` with the
same unit headers, ``fx[g]``, ``wx (deg/s)``, ``t[ms]``), read by that module's loader, so the header, unit and
bad-row messages are the same; the values are the sensor's own axes.

Xsens MT Manager text export (File → Export, ASCII): ``//`` header lines (``// Update Rate: 100.0Hz`` is used
when present), then one delimited header row naming the columns, then one row per packet. Used columns:

    PacketCounter   uint16, wraps at 65 535 → gaps detected and reported
    SampleTimeFine  10 kHz clock ticks (1/10 000 s) → the time base; wraps at 2³² (MTi 1-, 600-series) or
                    after one day, 864 000 000 ticks (MTi 10-, 100-series): either wrap is undone
    Acc_X..Acc_Z    m/s²;  Gyr_X..Gyr_Z  rad/s (MT Manager's defaults)

Sources: Xsens MVN/MT Manager export column table (Acc_* "m/s²", Gyr_* "rad/s", Counter wraps at 65535),
Xsens MTw Awinda user manual p. 39, https://www.manualshelf.com/manual/xsens-technologies/awnddng/user-manual-english/page-45.html;
SampleTimeFine "10 kHz clock ticks", wrap points as above: xsens-mti crate docs quoting the MT Low-Level
Communication Protocol, https://docs.rs/xsens-mti/0.1.0/xsens_mti/mtdata2/sample_time_fine/struct.SampleTimeFine.html.
Other columns (Roll, Quat_*, Mag_*, Status, …) are ignored. Rows whose Acc/Gyr cells are empty or NaN (a packet
without that data; MT Manager 2022 writes NaN) are dropped and reported like gaps.

The clock: SampleTimeFine when every row has it; when it is empty or NaN in any row (MTw exports often leave it
empty, MT Manager 2022 writes NaN), PacketCounter at the ``// Update Rate`` — :attr:`Recording.clock` says which.
A backward or repeated SampleTimeFine or PacketCounter is refused with its line (rows out of order), never read
as a wrap; a wrap is a backward step that undoing it turns into a forward step of at most 10 s.

Every problem raises :class:`~pipeline.errors.InputError` with one line naming the file, line and column.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from pipeline.errors import InputError
from pipeline.limits import MAX_INPUT_SAMPLES, excerpt

Format = Literal["auto", "csv", "xsens"]

SAMPLE_TIME_FINE_HZ = 10_000.0
"""SampleTimeFine tick rate (see module docstring)."""

STF_WRAPS = (2**32, 864_000_000)
"""SampleTimeFine wrap points: 2³² ticks, or one day of 10 kHz ticks (see module docstring)."""

PACKET_COUNTER_WRAP = 65_536

XSENS_ACC = ("Acc_X", "Acc_Y", "Acc_Z")
XSENS_GYR = ("Gyr_X", "Gyr_Y", "Gyr_Z")
MIN_SAMPLES = 100

_RATE = re.compile(r"update\s*rate\s*:\s*(\S+?)\s*hz", re.IGNORECASE)

RATE_RANGE_HZ = (1.0, 100_000.0)
"""Sample rates a recording may have: below 1 Hz no IMU export is usable for a run's alignment (it correlates on a
~50 Hz grid); 100 kHz is above any MEMS IMU's output data rate."""

MAX_WRAP_STEP_TICKS = 100_000
"""A backward SampleTimeFine step is a clock wrap only when undoing the wrap gives a forward step of at most 10 s
(10 kHz ticks); anything else is rows out of order, refused."""

COUNTER_BACKWARD = PACKET_COUNTER_WRAP // 2
"""A PacketCounter step of half the wrap or more (≥ 32 768 packets forward) is read as the counter going back."""


@dataclass(frozen=True)
class Gap:
    """Missing samples before ``index`` (recording time ``time``)."""

    index: int
    time: float  # s, recording clock
    missing: int  # packets (or rows) missing

    def describe(self) -> str:
        return f"{self.missing} sample{'s' if self.missing != 1 else ''} missing at {self.time:.3f} s"


@dataclass(frozen=True, eq=False)
class Recording:
    """A sensor recording: its own clock and axes, SI units."""

    t: np.ndarray  # (N,) s, recording clock, increasing (gaps allowed)
    specific_force: np.ndarray  # (N,3) m/s²
    angular_rate: np.ndarray  # (N,3) rad/s
    sample_rate: float  # Hz, nominal
    source: str
    format: str  # "csv" or "xsens"
    gaps: tuple[Gap, ...] = ()
    warnings: tuple[str, ...] = ()
    header: dict[str, str] = field(default_factory=dict)  # "//" header entries (Xsens)
    clock: str = ""  # which time base was used, in words

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def values(self) -> np.ndarray:
        """(N,6) [f, ω]."""
        return np.hstack([self.specific_force, self.angular_rate])

    def summary(self) -> dict:
        return {
            "source": self.source,
            "format": self.format,
            "samples": self.n,
            "sample_rate_hz": self.sample_rate,
            "duration_s": self.duration,
            "clock": self.clock,
            "gaps": [{"index": g.index, "time_s": g.time, "missing": g.missing} for g in self.gaps],
            "missing_samples": int(sum(g.missing for g in self.gaps)),
            "warnings": list(self.warnings),
        }


def detect_format(path: Path) -> Literal["csv", "xsens"]:
    """``xsens`` when the file starts with ``//`` lines or names Acc_X in its header row, else ``csv``."""
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as handle:
            for _, line in zip(range(200), handle, strict=False):
                text = line.strip()
                if not text:
                    continue
                if text.startswith("//"):
                    return "xsens"
                return "xsens" if "acc_x" in text.lower() else "csv"
    except OSError as error:
        raise InputError(f"{path}: cannot read ({error.strerror}); check the path and permissions") from None
    return "csv"


def load_recording(path: str | os.PathLike[str], format: Format = "auto") -> Recording:
    """Read a recording (see module docstring); ``format`` ``auto`` looks at the first lines."""
    file_path = Path(path)
    if not file_path.is_file():
        raise InputError(f"{file_path}: recording not found; check the path")
    if format not in ("auto", "csv", "xsens"):
        raise InputError(f"format: {format!r} is not a recording format; use auto, csv or xsens")
    kind = detect_format(file_path) if format == "auto" else format
    recording = _load_xsens(file_path) if kind == "xsens" else _load_project_csv(file_path)
    check_recording_budget(file_path.name, recording.duration, recording.sample_rate)
    return recording


def check_recording_budget(source: str, span: float, rate: float) -> None:
    """Refuse a recording whose rate is outside :data:`RATE_RANGE_HZ` or whose time span, on the finer of its own
    grid and the alignment's (≤ 100 Hz), is beyond the memory budget — before any grid over the span is built."""
    from pipeline.limits import MAX_INPUT_SAMPLES

    low, high = RATE_RANGE_HZ
    if not (math.isfinite(rate) and low <= rate <= high):
        raise InputError(f"{source}: the time stamps give a sample rate of {rate:.3g} Hz, outside {low:g}–{high:g} Hz;"
                         " check the time column's unit or the export's Update Rate")
    samples = span * max(rate, 100.0)
    if not math.isfinite(samples) or samples > MAX_INPUT_SAMPLES:
        raise InputError(f"{source}: the recording spans {span:.6g} s, {samples:.3g} samples at {max(rate, 100.0):g} Hz"
                         f", above the memory budget of {MAX_INPUT_SAMPLES:,} samples (about 2 GiB); a time gap or a "
                         "wrong time unit — cut the recording or fix its time column")


def _load_project_csv(path: Path) -> Recording:
    from pipeline.scenario.csvio import load_csv

    scenario = load_csv(path, resample=True)  # a logger's gaps are interpolated, with a warning
    warnings = tuple(scenario.info.get("warnings", []))
    return Recording(
        clock="the file's t column",
        t=np.asarray(scenario.t, dtype=float),
        specific_force=np.array(scenario.specific_force, dtype=float),
        angular_rate=np.array(scenario.angular_rate, dtype=float),
        sample_rate=float(scenario.sample_rate),
        source=str(path),
        format="csv",
        warnings=warnings,
    )


def _split(line: str, delimiter: str | None) -> list[str]:
    return line.split(delimiter) if delimiter is not None else line.split()


def _xsens_header(path: Path) -> tuple[dict[str, str], int, str, str | None]:
    """'//' entries, the 0-based line index of the column header row, the row, and its delimiter."""
    entries: dict[str, str] = {}
    try:
        with open(path, encoding="utf-8-sig", errors="strict") as handle:
            for index, raw in enumerate(handle):
                line = raw.rstrip("\r\n")
                text = line.strip()
                if not text:
                    continue
                if text.startswith("//"):
                    body = text[2:].strip()
                    if ":" in body:
                        key, _, value = body.partition(":")
                        entries[key.strip()] = value.strip()
                    continue
                if "\x00" in text:
                    raise InputError(f"{path.name}: line {index + 1} contains NUL bytes; this is not a text export")
                delimiter = "\t" if "\t" in line else ";" if ";" in line else "," if "," in line else None
                return entries, index, line, delimiter
    except UnicodeDecodeError as error:
        raise InputError(f"{path.name}: byte {error.start} is not UTF-8 text; re-export from MT Manager as ASCII "
                         "text") from None
    raise InputError(f"{path.name}: no column header row after the '//' lines; export with the header enabled "
                     f"(columns {', '.join(XSENS_ACC + XSENS_GYR)})")


def _unwrap_sample_time_fine(ticks: np.ndarray, source: str, lines: np.ndarray) -> np.ndarray:
    """Undo SampleTimeFine wraps (2³² ticks, or one day): a backward step is a wrap only when the tick before it
    lies below that wrap point and undoing it gives a forward step of at most :data:`MAX_WRAP_STEP_TICKS`; any
    other backward or zero step is refused with its line (rows out of order or repeated)."""
    steps = np.diff(ticks)
    for k in np.flatnonzero(steps <= 0):
        options = [steps[k] + wrap for wrap in STF_WRAPS
                   if ticks[k] < wrap and 0 < steps[k] + wrap <= MAX_WRAP_STEP_TICKS]
        if not options:
            what = "repeats" if steps[k] == 0 else "goes back"
            raise InputError(f"{source}: line {lines[k + 1]}, column 'SampleTimeFine': time {what} from "
                             f"{ticks[k]:.0f} to {ticks[k + 1]:.0f} ticks (not a clock wrap); the rows are out of "
                             "order or repeated — sort them by SampleTimeFine, remove the duplicate or re-export the "
                             "file")
        steps[k] = min(options)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _counter_steps(counter: np.ndarray, source: str, lines: np.ndarray) -> np.ndarray:
    """PacketCounter steps (mod 65 536); a repeated or backward counter is refused with its line."""
    steps = np.diff(counter) % PACKET_COUNTER_WRAP
    bad = np.flatnonzero((steps == 0) | (steps >= COUNTER_BACKWARD))
    if bad.size:
        k = int(bad[0])
        what = f"packet {counter[k + 1]} repeated" if steps[k] == 0 else \
            f"goes back from {counter[k]} to {counter[k + 1]}"
        raise InputError(f"{source}: line {lines[k + 1]}, column 'PacketCounter': {what} (not a counter wrap); the "
                         "rows are out of order or repeated — sort them, remove the duplicated row or re-export")
    return steps


def _load_xsens(path: Path) -> Recording:
    source = path.name
    entries, header_index, header_line, delimiter = _xsens_header(path)
    names = [cell.strip() for cell in _split(header_line, delimiter)]
    lookup = {name.lower(): i for i, name in enumerate(names) if name}
    missing = [c for c in XSENS_ACC + XSENS_GYR if c.lower() not in lookup]
    if missing:
        raise InputError(f"{source}: line {header_index + 1}, header: missing {', '.join(missing)}; export "
                         "'Acceleration' and 'Rate of turn' (calibrated inertial data) from MT Manager")
    duplicated = sorted({n for n in names if n and names.count(n) > 1})
    if duplicated:
        raise InputError(f"{source}: line {header_index + 1}, header: duplicated {', '.join(duplicated)}; "
                         "re-export the file")
    rate_text = next((f"{k}: {v}" for k, v in entries.items() if "update rate" in k.lower()), "")
    match = _RATE.search(rate_text)
    header_rate = None
    if match:
        try:
            header_rate = float(match.group(1))
        except ValueError:
            header_rate = math.nan
        low, high = RATE_RANGE_HZ
        if not (math.isfinite(header_rate) and low <= header_rate <= high):
            raise InputError(f"{source}: '// Update Rate: {excerpt(match.group(1))}Hz' is not a usable rate (an IMU "
                             f"export runs at {low:g}–{high:g} Hz); fix the header")
    has_stf = "sampletimefine" in lookup
    has_counter = "packetcounter" in lookup
    if not has_stf and not (has_counter and header_rate):
        raise InputError(f"{source}: no time base — neither a SampleTimeFine column nor a PacketCounter column with "
                         "a '// Update Rate: …Hz' line; export SampleTimeFine from MT Manager")
    wanted = [lookup[c.lower()] for c in XSENS_ACC + XSENS_GYR]
    optional: set[int] = set()
    if has_stf:
        optional.add(len(wanted))
        wanted.append(lookup["sampletimefine"])
    if has_counter:
        wanted.append(lookup["packetcounter"])
    data, lines = _read_columns(path, header_index, delimiter, wanted, len(names), names, optional)
    dropped_rows = int(lines[1])
    line_numbers = lines[0]
    accel, gyro = data[:, 0:3], data[:, 3:6]
    column = 6
    warnings: list[str] = []
    counter = None
    ticks = None
    if has_stf:
        ticks = data[:, column]
        column += 1
    if has_counter:
        counter = data[:, column].astype(np.int64) % PACKET_COUNTER_WRAP
    if ticks is not None and not np.all(np.isfinite(ticks)):
        k = int(np.flatnonzero(~np.isfinite(ticks))[0])
        empty = int(np.count_nonzero(~np.isfinite(ticks)))
        if counter is None or header_rate is None:
            raise InputError(f"{source}: line {line_numbers[k]}, column 'SampleTimeFine' is empty or NaN ({empty} of "
                             f"{ticks.size} rows) and there is no PacketCounter column with a '// Update Rate: …Hz' "
                             "line to fall back on; export SampleTimeFine, or PacketCounter with the Update Rate")
        warnings.append(f"SampleTimeFine is empty or NaN on {empty} of {ticks.size} rows: the time base is "
                        f"PacketCounter at the header's {header_rate:g} Hz")
        ticks = None
    if data.shape[0] < MIN_SAMPLES:
        raise InputError(f"{source}: {data.shape[0]} data rows, at least {MIN_SAMPLES} are needed; record longer")
    counter_steps = _counter_steps(counter, source, line_numbers) if counter is not None else None
    if ticks is not None:
        if np.any(ticks < 0) or np.any(ticks != np.floor(ticks)) or np.any(ticks >= 2**32):
            k = int(np.flatnonzero((ticks < 0) | (ticks != np.floor(ticks)) | (ticks >= 2**32))[0])
            tick = float(ticks[k])  # not numpy's repr: '1300.5', not 'np.float64(1300.5)'
            raise InputError(f"{source}: line {line_numbers[k]}, column 'SampleTimeFine': {tick!r} is not a 10 kHz "
                             "tick count; re-export the file")
        t = _unwrap_sample_time_fine(ticks, source, line_numbers) / SAMPLE_TIME_FINE_HZ
        clock = "SampleTimeFine (10 kHz ticks)"
    else:
        assert counter_steps is not None and header_rate is not None
        t = np.concatenate([[0.0], np.cumsum(counter_steps)]) / header_rate
        clock = f"PacketCounter at the header's Update Rate {header_rate:g} Hz"
    dt = np.diff(t)
    period = float(np.median(dt))
    rate = 1.0 / period
    if header_rate is not None and abs(rate - header_rate) > 0.01 * header_rate:
        warnings.append(f"time stamps give {rate:.4g} Hz but the header says {header_rate:g} Hz; the time stamps "
                        "are used")
    gaps: list[Gap] = []
    if counter_steps is not None:
        for k in np.flatnonzero(counter_steps > 1):
            gaps.append(Gap(int(k) + 1, float(t[k + 1]), int(counter_steps[k]) - 1))
    else:
        for k in np.flatnonzero(dt > 1.5 * period):
            gaps.append(Gap(int(k) + 1, float(t[k + 1]), int(round(dt[k] / period)) - 1))
    if dropped_rows:
        warnings.append(f"{dropped_rows} row{'s' if dropped_rows > 1 else ''} without Acc/Gyr values dropped")
    if gaps:
        total = sum(g.missing for g in gaps)
        first = ", ".join(g.describe() for g in gaps[:3])
        warnings.append(f"{len(gaps)} gap{'s' if len(gaps) > 1 else ''} in the packet sequence ({total} samples "
                        f"missing: {first}{', …' if len(gaps) > 3 else ''}); the samples present are used as they are")
    _check_units(source, accel, gyro)
    return Recording(
        clock=clock,
        t=t,
        specific_force=np.ascontiguousarray(accel),
        angular_rate=np.ascontiguousarray(gyro),
        sample_rate=rate,
        source=str(path),
        format="xsens",
        gaps=tuple(gaps),
        warnings=tuple(warnings),
        header=entries,
    )


def _check_units(source: str, accel: np.ndarray, gyro: np.ndarray) -> None:
    magnitude = float(np.median(np.linalg.norm(accel, axis=1)))
    if 0.5 <= magnitude <= 1.5:
        raise InputError(f"{source}: columns Acc_X..Acc_Z: median |acc| = {magnitude:.3g} — looks like g; export "
                         "acceleration in m/s² (MT Manager's default)")
    if not 3.0 <= magnitude <= 30.0:
        raise InputError(f"{source}: columns Acc_X..Acc_Z: median |acc| = {magnitude:.3g} m/s² — a recording on the "
                         "rig holds gravity (≈ 9.81 m/s²); export calibrated acceleration, not free acceleration")
    rate_p99 = float(np.max(np.percentile(np.abs(gyro), 99, axis=0)))
    if rate_p99 > 10.0:
        raise InputError(f"{source}: columns Gyr_X..Gyr_Z: 99th percentile |ω| = {rate_p99:.3g} — looks like deg/s; "
                         "export the rate of turn in rad/s (MT Manager's default)")


def _read_columns(path: Path, header_index: int, delimiter: str | None, wanted: list[int], width: int,
                  names: list[str], optional: set[int] = frozenset()) -> tuple[np.ndarray, tuple[np.ndarray, int]]:
    """The ``wanted`` columns as floats; fast path numpy, slow path (empty cells, bad rows) line by line.  A cell
    of a column at a position in ``optional`` may be empty or NaN (read as NaN; the caller decides); an empty
    cell elsewhere drops its row."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": reported below
            # comments=None: a two-character comment marker makes numpy preprocess every line in Python (3× slower);
            # a '//' line among the data fails this fast path and is skipped by the line-by-line one
            block = np.loadtxt(path, delimiter=delimiter, skiprows=header_index + 1, usecols=wanted, ndmin=2,
                               comments=None, dtype=float, encoding="utf-8-sig", max_rows=MAX_INPUT_SAMPLES + 1)
        required = [i for i in range(block.shape[1]) if i not in optional]
        loose = sorted(optional)
        if block.shape[0] and np.all(np.isfinite(block[:, required])) and not np.any(np.isinf(block[:, loose])):
            # line numbers are only needed for messages: rebuilt lazily below if a check fails
            return block, (_data_line_numbers(path, header_index, block.shape[0]), 0)
    except (ValueError, IndexError, UnicodeDecodeError):
        pass
    rows: list[list[float]] = []
    numbers: list[int] = []
    dropped = 0
    source = path.name
    try:
        with open(path, encoding="utf-8-sig") as handle:
            lines = handle.readlines(200 * MAX_INPUT_SAMPLES)
    except UnicodeDecodeError as error:
        raise InputError(f"{source}: byte {error.start} is not UTF-8 text; re-export from MT Manager as ASCII "
                         "text") from None
    if len(lines) > MAX_INPUT_SAMPLES + header_index + 1:
        raise InputError(f"{source}: more than {MAX_INPUT_SAMPLES:,} rows, above the memory budget; cut the recording")
    data_lines = [(i + 1, raw.rstrip("\r\n")) for i, raw in enumerate(lines) if i > header_index]
    data_lines = [(n, raw) for n, raw in data_lines if raw.strip() and not raw.strip().startswith("//")]
    for position, (number, raw) in enumerate(data_lines):
        cells = _split(raw, delimiter)
        if len(cells) <= max(wanted):
            if position == len(data_lines) - 1:
                raise InputError(f"{source}: line {number} has {len(cells)} of {width} fields — the file looks "
                                 "truncated; delete the incomplete last line or re-export the file")
            raise InputError(f"{source}: line {number} has {len(cells)} fields, expected {width}; fix the row or "
                             "re-export the file")
        values: list[float] = []
        empty = False
        for position_in_row, index in enumerate(wanted):
            cell = cells[index].strip()
            if position_in_row in optional and (not cell or cell.lower() == "nan"):
                values.append(math.nan)
                continue
            if not cell or cell.lower() == "nan":  # MT Manager 2022 writes NaN where older versions leave it empty
                empty = True
                break
            try:
                value = float(cell)
            except ValueError:
                raise InputError(f"{source}: line {number}, column {names[index]!r}: {cell[:40]!r} is not a number; "
                                 "export with '.' as the decimal separator") from None
            if not math.isfinite(value):
                raise InputError(f"{source}: line {number}, column {names[index]!r} is {cell!r}; NaN and infinite "
                                 "values are not allowed — remove the row")
            values.append(value)
        if empty:
            dropped += 1
            continue
        rows.append(values)
        numbers.append(number)
    if not rows:
        raise InputError(f"{source}: no data rows with Acc and Gyr values; export calibrated inertial data")
    return np.asarray(rows, dtype=float), (np.asarray(numbers), dropped)


def _data_line_numbers(path: Path, header_index: int, count: int) -> np.ndarray:
    """1-based file line of each data row when there are no blank or comment lines among them (the usual case);
    recomputed exactly only for small files."""
    return np.arange(count) + header_index + 2


# ---------------------------------------------------------------------------------------------------------------
# The run's prediction


@dataclass(frozen=True, eq=False)
class Prediction:
    """What the sensor should read during the run, in S, on the run's grid."""

    t: np.ndarray  # (M,) s, uniform
    values: np.ndarray  # (M,6) [f, ω] in S
    channels: str  # "rig" (predicted on the real robot) or "rep" (ideal reproduced)
    source: str
    mode: str | None = None  # accel / gyro, from report.json when present
    scenario: str | None = None

    @property
    def sample_rate(self) -> float:
        return 1.0 / float(self.t[1] - self.t[0])


_AXES = ("fx", "fy", "fz", "wx", "wy", "wz")


@dataclass(frozen=True)
class PredictionTable:
    """Where a run folder's prediction is, from report.json and the imu table's header alone (nothing big read):
    the table, its ``t`` and six ``rig_*`` (else ``rep_*``) columns, the mode and the scenario."""

    path: Path
    columns: tuple[str, ...]
    channels: str
    mode: str | None
    scenario: str | None


def prediction_table(run_dir: str | os.PathLike[str]) -> PredictionTable:
    """Everything :func:`load_prediction` refuses before it reads the table (issue 23): no imu table, a table of
    another report (the manifest), a header without the columns."""
    import json

    from pipeline.programs.rundir import table_columns, table_path

    folder = Path(run_dir)
    report_path = folder / "report.json"
    report = None
    if report_path.is_file():
        try:
            report = json.loads(report_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            report = None
    imu = table_path(folder, "imu", report if isinstance(report, dict) else None)
    if not imu.is_file():
        raise InputError(f"{folder}: no imu.csv; pass the folder written by `workbench run --out DIR`")
    if isinstance(report, dict):
        from pipeline.storage.manifest import check_manifest

        check_manifest(folder, report, [imu.name])  # issue 21, H2: the table belongs to this report
    header = table_columns(imu)
    for prefix in ("rig", "rep"):
        names = [f"{prefix}_{axis}" for axis in _AXES]
        if all(name in header for name in names):
            break
    else:
        raise InputError(f"{imu}: header has neither rig_fx…rig_wz nor rep_fx…rep_wz; pass a run folder written by "
                         "`workbench run`")
    if "t" not in header:
        raise InputError(f"{imu}: header has no 't' column; pass a run folder written by `workbench run`")
    mode = scenario = None
    if isinstance(report, dict):
        try:
            mode = report.get("params", {}).get("mode")
            scenario = report.get("scenario", {}).get("name")
        except AttributeError:
            pass
    return PredictionTable(imu, ("t", *names), prefix, mode, scenario)


def read_prediction(table: PredictionTable) -> Prediction:
    """The prediction of :func:`prediction_table`'s table: its columns read (CSV or Parquet)."""
    from pipeline.programs.rundir import read_table

    imu = table.path
    try:
        columns = read_table(imu, list(table.columns))
    except InputError:
        raise InputError(f"{imu}: not a complete numeric table; re-run `workbench run` to rewrite it") from None
    block = np.column_stack([columns[n] for n in table.columns])
    if block.shape[0] < 10:
        raise InputError(f"{imu}: fewer than 10 rows or non-finite values; re-run `workbench run` to rewrite it")
    return Prediction(block[:, 0], block[:, 1:7], table.channels, str(imu), table.mode, table.scenario)


def load_prediction(run_dir: str | os.PathLike[str]) -> Prediction:
    """The run's prediction from ``run_dir/imu.csv`` (or imu.parquet): the ``rig_*`` columns when present (the
    rig's forward model), else ``rep_*`` (the ideal reproduced motion); ``report.json`` adds the mode and
    scenario."""
    return read_prediction(prediction_table(run_dir))


def prediction_from_result(result: object) -> Prediction:
    """The in-memory twin of :func:`load_prediction`: the prediction of a :class:`~pipeline.runner.Result`
    (duck-typed, so this module needs no import of the runner) — the rig's predicted reading (``rig_*`` in
    imu.csv) when the run has a rig stage, else the ideal reproduced one (``rep_*``)."""
    clik, imu, rig = result.clik, result.imu, getattr(result, "rig", None)  # type: ignore[attr-defined]
    if rig is not None:
        values, channels = np.hstack([rig.imu.specific_force, rig.imu.angular_rate]), "rig"
    else:
        values, channels = np.hstack([imu.specific_force, imu.angular_rate]), "rep"
    params, scenario = getattr(result, "params", None), getattr(result, "scenario", None)
    return Prediction(np.asarray(clik.t, dtype=float), values, channels, "the workbench's current run",
                      getattr(params, "mode", None), getattr(scenario, "name", None))
