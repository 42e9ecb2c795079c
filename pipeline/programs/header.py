"""What every exported program says about itself, and the fast text writer the joint streams share.

The header is a block of ``# key: value`` lines (JSON values) at the top of a text program: robot, controller
period, joint convention (``controller = sign · urdf + offset``), start/home pose in the controller convention,
which run columns were replayed, the phases.  :func:`parse_header` reads it back for the checker.
"""

from __future__ import annotations

import json
from typing import IO, Any

import numpy as np

from pipeline import __version__
from pipeline.errors import InputError
from pipeline.programs.program import Program

ROWS_PER_CHUNK = 20_000


def program_metadata(program: Program, fmt: str, convention: Any, decimals: int, unit: str) -> dict[str, Any]:
    """The header fields of ``program`` written as format ``fmt`` in joint convention ``convention``."""
    home_controller = convention.to_controller(program.home)
    start_controller = convention.to_controller(program.q[0])
    return {
        "format": fmt,
        "software": f"washout-workbench {__version__}",
        "robot": program.robot,
        "joints": list(program.joint_names),
        "controller": convention.controller,
        "convention": "controller = sign * urdf + offset",
        "sign": [float(v) for v in convention.sign],
        "offset_deg": [float(np.degrees(v)) for v in convention.offset],
        "unit": unit,
        "decimals": decimals,
        "period_s": program.period,
        "rows": program.n,
        "duration_s": program.duration,
        "home_deg": [float(v) for v in np.degrees(home_controller)],
        "start_pose_deg": [float(v) for v in np.degrees(start_controller)],
        "replayed_columns": f"{program.source}_<joint>",
        "fade_s": program.fade,
        "replay_offset_s": program.replay_offset,
        "phases": {phase.name: [phase.start, phase.stop] for phase in program.phases},
        "run": program.run_name,
        **({"payload": {"mass_kg": program.payload.mass, "center_of_mass_m": list(program.payload.center_of_mass),
                        "inertia_kg_m2": list(program.payload.inertia)}} if program.payload is not None else {}),
    }


def write_header(handle: IO[str], title: str, metadata: dict[str, Any]) -> int:
    """``# title`` then ``# key: value`` lines; returns the number of lines written."""
    handle.write(f"# {title}\n")
    for key, value in metadata.items():
        handle.write(f"# {key}: {json.dumps(value)}\n")
    return len(metadata) + 1


PERIOD_RANGE_S = (1e-4, 1.0)
"""Controller periods a program may state: 0.1 ms … 1 s (UR e-series 2 ms, CB-series 8 ms, C4G Open 2 ms)."""

MAX_DECIMALS = 17  # a double holds 15–17 significant digits (the rosbag2 header states 17)
MAX_HEADER_ANGLE_DEG = 3600.0  # ten turns: any stated pose or offset beyond is a corrupt field


def refuse_constant(name: str) -> float:
    """``json.loads``'s ``parse_constant``: NaN, Infinity and -Infinity are refused."""
    raise ValueError(f"{name} is not a finite number")


def parse_header(lines: list[str], source: str) -> dict[str, Any]:
    """The ``# key: value`` fields of a header (lines without the key syntax are skipped), with every field the
    readers compute with checked: finite, of the right type and length, within range (issue 21, H1) — NaN or
    Infinity in a header would otherwise switch the timing and home checks off."""
    from pipeline.limits import MAX_CSV_LINE_CHARS, MAX_JSON_DEPTH, excerpt

    fields: dict[str, Any] = {}
    for line in lines:
        text = line.lstrip("\ufeff").lstrip("#").strip()
        key, sep, value = text.partition(": ")
        if not sep or " " in key:
            continue
        if len(value) > MAX_CSV_LINE_CHARS or value.count("[") + value.count("{") > MAX_JSON_DEPTH:
            raise InputError(f"{source}: header field {excerpt(key)} is longer or deeper than a program header "
                             "holds; re-export the file")
        try:
            fields[key] = json.loads(value, parse_constant=refuse_constant)
        except (ValueError, RecursionError) as exc:
            reason = str(exc) if "finite" in str(exc) else "not readable"
            raise InputError(f"{source}: header field {excerpt(key)} is {reason} ({excerpt(value)}); re-export "
                             "the file") from None
    return checked_fields(fields, source)


def checked_fields(fields: dict[str, Any], source: str) -> dict[str, Any]:
    """``fields`` with the ones the readers compute with checked (see :func:`parse_header`)."""
    from pipeline.limits import excerpt
    from pipeline.storage.numbers import finite_field, finite_list

    if not isinstance(fields, dict):
        raise InputError(f"{source}: the program's header is not a table of fields; re-export the file")
    for key in ("robot", "period_s", "sign", "offset_deg", "home_deg"):
        if key not in fields:
            raise InputError(f"{source}: header has no {key!r}; is this a program exported by the workbench?")
    if not isinstance(fields["robot"], str):
        raise InputError(f"{source}: header field 'robot' is {excerpt(fields['robot'])}, not a robot name")
    fields["period_s"] = finite_field(fields["period_s"], source, "period_s", *PERIOD_RANGE_S)
    if "decimals" in fields:
        fields["decimals"] = finite_field(fields["decimals"], source, "decimals", 0, MAX_DECIMALS, integer=True)
    sign = finite_list(fields["sign"], source, "sign", 6)
    if any(v not in (-1.0, 1.0) for v in sign):
        raise InputError(f"{source}: header field 'sign' must hold six values of +1 or -1; re-export the file")
    fields["sign"] = sign
    for key in ("offset_deg", "home_deg", "home_rad"):
        if key in fields:
            fields[key] = finite_list(fields[key], source, key, 6, -MAX_HEADER_ANGLE_DEG, MAX_HEADER_ANGLE_DEG)
    return fields


def read_header_lines(path: str) -> list[str]:
    """The leading ``#`` lines of a text program (a BOM before the first is accepted); one-line InputError for a
    file that is not UTF-8 text there or has no header."""
    from pipeline.limits import MAX_CSV_LINE_CHARS

    lines: list[str] = []
    try:
        with open(path, encoding="utf-8-sig") as handle:
            while len(lines) < 200:
                line = handle.readline(MAX_CSV_LINE_CHARS * 4)
                if not line.startswith("#"):
                    break
                lines.append(line.rstrip("\n"))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: byte {exc.start} of the header is not UTF-8 text; is this an exported "
                         "program?") from None
    return lines


def write_rows(handle: IO[str], table: np.ndarray, value_format: str, separator: str) -> None:
    """Rows of ``table`` (M, n) as text, ``value_format`` per value, a block of rows per ``%`` operation."""
    columns = table.shape[1]
    row = separator.join([value_format] * columns) + "\n"
    for start in range(0, table.shape[0], ROWS_PER_CHUNK):
        block = table[start : start + ROWS_PER_CHUNK]
        handle.write((row * block.shape[0]) % tuple(block.ravel().tolist()))


def read_text_program(path: str, delimiter: str, names: list[str] | None = None) -> tuple[dict[str, Any], np.ndarray]:
    """Header fields and the numeric rows (M, n) of a text program; ``names`` = None: the first non-comment line
    is a column-name header.  Every value is a finite number, or the file is refused naming the line and column
    of the first one that is not."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    from pipeline.limits import MAX_CONTROLLER_STEPS
    from pipeline.storage.numbers import first_bad_row

    header_lines = read_header_lines(path)
    fields = parse_header(header_lines, str(path))
    skip = len(header_lines)
    read_options = pacsv.ReadOptions(skip_rows=skip, column_names=names, autogenerate_column_names=False,
                                     encoding="utf-8")
    try:
        table = pacsv.read_csv(path, read_options=read_options,
                               parse_options=pacsv.ParseOptions(delimiter=delimiter),
                               convert_options=pacsv.ConvertOptions(column_types=dict.fromkeys(names or [],
                                                                                               pa.float64())))
    except (pa.ArrowInvalid, pa.ArrowTypeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: rows are not numbers ({excerpt_line(str(exc))})") from None
    if table.num_rows < 2 or table.num_columns == 0:
        raise InputError(f"{path}: {table.num_rows} program rows after the header; a program needs at least two — "
                         "re-export it")
    if table.num_rows > MAX_CONTROLLER_STEPS:
        raise InputError(f"{path}: {table.num_rows:,} rows, above the budget of {MAX_CONTROLLER_STEPS:,} controller "
                         "steps")
    try:
        rows = np.column_stack([table.column(i).to_numpy(zero_copy_only=False).astype(float)
                                for i in range(table.num_columns)])
    except (ValueError, TypeError, pa.ArrowInvalid) as exc:
        raise InputError(f"{path}: rows are not numbers ({excerpt_line(str(exc))})") from None
    bad = first_bad_row(rows, np.inf)
    if bad is not None:
        row, column = bad
        line = skip + row + 1 + (0 if names else 1)
        value = float(rows[row, column])  # not numpy's repr: 'nan', not 'np.float64(nan)'
        raise InputError(f"{path}: line {line}, column {table.schema.names[column]!r}: {value!r} is not a finite "
                         "number (or empty); re-export the file")
    fields["column_names"] = table.schema.names
    return fields, rows


def excerpt_line(text: str) -> str:
    """The first line of ``text``, cut to the excerpt length (a message never carries a parser's dump)."""
    from pipeline.limits import excerpt

    return excerpt(text.splitlines()[0] if text else "", 80)


def convention_from_fields(fields: dict[str, Any]) -> Any:
    """The joint convention a file states (sign, offset) — the file's own, so a file is read as it was written."""
    from pipeline.kinematics.conventions import JointConvention

    try:
        return JointConvention(
            robot=str(fields["robot"]), controller=str(fields.get("controller", "")),
            sign=tuple(float(v) for v in fields["sign"]),
            offset=tuple(float(np.radians(v)) for v in fields["offset_deg"]),
        )
    except (TypeError, ValueError) as exc:
        raise InputError(f"program header: sign/offset_deg unreadable ({exc})") from None
