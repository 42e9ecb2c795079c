"""Run → checked robot program → file.  The one entry point of the CLI and of the workbench's export panel.

    program, summary = make_program(run, ProgramParams(fade=3.0))       # build + check, nothing written
    exported = export_program(run, "c4g", "out/braking.c4g")            # build, check, refuse or write

Every export checks the program exactly as a reader of the written file will see it (rounded to the file's
resolution, convention applied and undone) with :func:`pipeline.programs.checker.check_program`, and writes
nothing when it fails (:class:`ProgramRejected`, one line naming the first violation and its time).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from pipeline.errors import InputError, WorkbenchError
from pipeline.programs import c4g, ros2, rosbag, ur
from pipeline.programs.checker import HEAVY_MODULES, CheckResult, ProgramFile, check_file, import_modules
from pipeline.programs.decimate import decimate_program
from pipeline.programs.header import parse_header, read_header_lines, write_rows
from pipeline.programs.odometer import OdometerParams, OdometerSignals, odometer_signals
from pipeline.programs.program import Program, ProgramParams, build_program
from pipeline.programs.rundir import RunData, RunHeader, check_joint_columns, load_run, run_header
from pipeline.storage.atomic import atomic_open, staged_file

FORMATS: dict[str, ModuleType] = {"c4g": c4g, "ur": ur, "ros2": ros2, "rosbag2": rosbag}


class ProgramRejected(WorkbenchError):
    """The program checker refused a program (the message is its one-line verdict)."""


def _format(name: str) -> ModuleType:
    module = FORMATS.get(name)
    if module is None:
        raise InputError(f"--format: unknown format {name!r}; choose one of {', '.join(FORMATS)}")
    return module


def summary_dict(program: Program, check: CheckResult, fmt: str | None = None, run: RunData | None = None) -> dict:
    """What the program is: robot, replayed columns, phases and their durations, fade, peaks against limits."""
    from pipeline.kinematics.conventions import joint_convention

    convention = joint_convention(program.robot)
    source = ("cmd_<joint>: the rig's pre-compensated command" if program.source == "cmd"
              else "q_<joint>: the CLIK solution (the run has no rig command)")
    phases = {p.name: round((p.stop - p.start) * program.period, 6) for p in program.phases}
    summary = {
        "robot": program.robot,
        "format": fmt,
        "run": program.run_name,
        "replayed": source,
        "period_s": program.period,
        "duration_s": program.duration,
        "phases_s": phases,
        "fade_s": program.fade,
        "replay_start_speed_rad_s": program.replay_start_speed,
        "replay_end_speed_rad_s": program.replay_end_speed,
        "replay_offset_s": program.replay_offset,
        "home_controller_deg": [float(v) for v in np.degrees(convention.to_controller(program.home))],
        "controller": convention.controller,
        "predicted": program.predicted_source,
        "check": check.to_dict(),
        "torque": torque_summary(check),
    }
    if fmt == "ur" and run is not None:
        lookahead, gain, where = ur.servo_settings(run.rig)
        summary["servoj"] = {"lookahead_s": lookahead, "gain": gain, "from": where}
    return summary


def torque_summary(check: CheckResult) -> dict:
    """Peak joint torque and payload moment per joint against the limits ("not published" where none is)."""
    joints = {}
    for j, name in enumerate(check.joint_names):
        limit, allowable = check.torque_limit[j], check.payload_limit[j]
        joints[name] = {
            "peak_nm": check.peak_torque[j],
            "at_s": check.peak_torque_time[j],
            "limit_nm": "not published" if limit is None else limit,
            "percent_of_limit": None if limit is None else 100.0 * check.peak_torque[j] / limit,
            "payload_moment_nm": check.payload_peak[j],
            "payload_moment_limit_nm": "not published" if allowable is None else allowable,
        }
    source = check.torque_limit_source
    if all(limit is None for limit in check.torque_limit):
        source = "joint torque limits not published"
    return {"payload_mass_kg": check.payload_mass, "limits": source, "joints": joints}


def summary_lines(summary: dict) -> list[str]:
    """The summary for a terminal or a GUI text box."""
    check = summary["check"]
    phases = ", ".join(f"{name} {seconds:.3f} s" for name, seconds in summary["phases_s"].items())
    lines = [
        f"{summary['robot']} program of run {summary['run']!r}: {summary['duration_s']:.3f} s at "
        f"{summary['period_s'] * 1e3:g} ms ({summary['controller']})",
        f"replays {summary['replayed']}",
        f"phases: {phases}",
        f"fade-in/out {summary['fade_s']:g} s each (replay starts at up to "
        f"{np.degrees(summary['replay_start_speed_rad_s']):.2f}°/s, ends at up to "
        f"{np.degrees(summary['replay_end_speed_rad_s']):.2f}°/s)",
        "home (controller convention): " + ", ".join(f"{v:.3f}°" for v in summary["home_controller_deg"]),
    ]
    if "decimation" in summary:
        lines.append(summary["decimation"]["text"])
    if "servoj" in summary:
        s = summary["servoj"]
        lines.append(f"servoJ lookahead {s['lookahead_s']} s, gain {s['gain']} ({s['from']})")
    if "odometer" in summary:
        o = summary["odometer"]
        lines.append(f"odometer: axles {', '.join(o['axles'])}, wheel radius {o['wheel_radius_m']} m; slip {o['slip']}")
    lines.append(f"check: {'PASS' if check['passed'] else 'FAIL: ' + str(check['violation'])}")
    lines += [f"  warning: {warning}" for warning in check.get("warnings", ())]
    for name, joint in check["joints"].items():
        lines.append(f"  {name}: peak speed {100 * joint['peak_speed_ratio']:.1f} % of limit, peak acceleration "
                     f"{100 * joint['peak_acceleration_ratio']:.1f} %")
    torque = summary["torque"]
    lines.append(f"torque (RNEA, {torque['payload_mass_kg']:g} kg payload; limits: {torque['limits']}):")
    for name, joint in torque["joints"].items():
        limit = joint["limit_nm"]
        text = f"  {name}: peak {joint['peak_nm']:.2f} N·m at {joint['at_s']:.3f} s, " + (
            "limit not published" if isinstance(limit, str)
            else f"{joint['percent_of_limit']:.1f} % of {limit:g} N·m")
        if not isinstance(joint["payload_moment_limit_nm"], str):
            text += (f"; payload moment {joint['payload_moment_nm']:.2f} N·m of the allowable "
                     f"{joint['payload_moment_limit_nm']:g} N·m")
        lines.append(text)
    return lines


def _read_back(program: Program, fmt: str | None) -> ProgramFile:
    if fmt is None:
        return ProgramFile("model", program.robot, program.period, program.q, program.home)
    return _format(fmt).read_back(program)


def make_program(
    run: RunData, params: ProgramParams | None = None, fmt: str | None = None, strict_limits: bool | None = None,
    on_built: Callable[[Program], None] | None = None,
) -> tuple[Program, dict, CheckResult]:
    """Build the program of ``run`` and check it as format ``fmt`` would write it (None: the exact model).

    Returns (program, summary dict, check result); nothing is written.  The workbench panel calls this.
    ``strict_limits`` (None: the run's own ``robot.strict_limits``): every estimated limit refuses.
    ``on_built(program)``: called with the program to be written once it is built, before the check
    (:func:`export_program` starts writing it there).
    """
    strict = run.strict_limits if strict_limits is None else strict_limits
    params = ProgramParams() if params is None else params
    program = build_program(run, params, predict=fmt in (None, "rosbag2"))
    decimation = None
    if fmt is not None:
        module = _format(fmt)
        if hasattr(module, "check_compatible"):
            module.check_compatible(program)
        if hasattr(module, "written_factor"):  # ur: the controller cycle; ros2: the goal rate (issue 21)
            decimation = decimate_program(program, module.written_factor(program, params))
            program = decimation.program
    if on_built is not None:
        on_built(program)
    from dataclasses import replace

    check = check_file(replace(_read_back(program, fmt), payload=program.payload), strict)
    summary = summary_dict(program, check, fmt, run)
    if decimation is not None and decimation.factor > 1:
        summary["decimation"] = {**decimation.to_dict(), "text": decimation.line()}
    return program, summary, check


@dataclass(frozen=True)
class ExportResult:
    paths: tuple[str, ...]
    summary: dict
    check: CheckResult
    program: Program


def write_odometer_csv(signals: OdometerSignals, path: str | os.PathLike[str]) -> None:
    """``t, v_train, omega_<axle>…, slip_<axle>…`` on the program time base (s, m/s, rad/s, m/s)."""
    header = ["t", "v_train", *(f"omega_{a}" for a in signals.axles), *(f"slip_{a}" for a in signals.axles)]
    table = np.column_stack([signals.t, signals.train_speed, signals.wheel_speed, signals.slip])
    with atomic_open(path) as handle:
        handle.write(f"# wheel radius {signals.radius_summary} m; slip: {signals.slip_source}\n")
        handle.write(",".join(header) + "\n")
        write_rows(handle, table, "%.9g", ",")


def check_output(fmt: str, out: str | os.PathLike[str]) -> None:
    """Refuse an output path the format cannot be written to, before any work: a file format onto a folder, a
    bag onto something that is not a bag folder."""
    target = Path(out)
    if fmt == "rosbag2":
        if target.exists() and not (target.is_dir() and (target / "metadata.yaml").is_file()):
            raise InputError(f"--out: {target} exists and is not a rosbag2 folder; choose a new path")
    elif target.is_dir():
        raise InputError(f"--out: {target} is a folder; give a file name for the {fmt} program")


BYTES_PER_ROW = {"c4g": 80, "ur": 110, "rosbag2": 2_000}
"""Bytes a format writes per program row, measured on the hour-long service run (bench/bench_exports.py: c4g
142.7 MB, ur 196.1 MB, rosbag2 with four wheel streams 3.58 GB for 1.8 million rows); ros2 goals are decimated
(issue 21) and small."""


def check_disk_space(fmt: str, out: str | os.PathLike[str], samples: int) -> None:
    """Refuse an export that will not fit on the output's file system (before any work): ``samples`` rows of
    BYTES_PER_ROW, plus a tenth and 64 MB to spare."""
    import shutil

    per_row = BYTES_PER_ROW.get(fmt)
    if per_row is None:
        return
    where = Path(out).resolve().parent
    while not where.exists() and where != where.parent:
        where = where.parent
    need = int(1.1 * samples * per_row) + (64 << 20)
    free = shutil.disk_usage(where).free
    if free < need:
        raise InputError(f"--out: the {fmt} export of {samples:,} rows needs about {need / 1e9:.1f} GB, {where} has "
                         f"{free / 1e9:.1f} GB free; free some space or write elsewhere")


def refuse_before_reading(header: RunHeader, module: ModuleType, wants_odometer: bool,
                          out: str | os.PathLike[str] | None = None) -> None:
    """Everything report.json and the tables' headers can refuse before the big files are read (issue 23): a
    format for another robot or period, a run beyond the controller-step budget, an output that will not fit on
    its disk, a joints table without the command columns, an odometer for a recording without a speed
    profile."""
    if hasattr(module, "check_run"):
        module.check_run(header.robot, header.period)
    from pipeline.limits import MAX_CONTROLLER_STEPS

    samples = header.report.get("scenario", {}).get("samples")
    if isinstance(samples, int) and samples > MAX_CONTROLLER_STEPS:
        raise InputError(f"--run: {samples} controller steps exceed the budget of {MAX_CONTROLLER_STEPS} (an hour "
                         "at 2 ms); export a shorter run")
    if isinstance(samples, int) and out is not None:
        check_disk_space(module.FORMAT, out, samples)
    if wants_odometer:
        from pipeline.scenario.runs import scenario_names

        if header.scenario.get("name") not in scenario_names():
            raise InputError("--odometer: the run's scenario has no speed profile (a CSV recording); leave it out")
    check_joint_columns(header)


def export_program(
    run: RunData | str | os.PathLike[str],
    fmt: str,
    out: str | os.PathLike[str],
    params: ProgramParams | None = None,
    odometer_out: str | os.PathLike[str] | None = None,
    odometer: OdometerParams | None = None,
    strict_limits: bool | None = None,
) -> ExportResult:
    """Build, check and write the program of ``run`` (a RunData or a run folder) as ``fmt`` to ``out``.

    Refuses (ProgramRejected, nothing written) when the checker fails.  ``odometer_out``: also write the wheel
    signals as CSV; the rosbag2 export carries them whenever the run has a speed profile.
    """
    module = _format(fmt)
    want_speed = odometer_out is not None or fmt == "rosbag2"
    check_output(fmt, out)
    if not isinstance(run, RunData):
        refuse_before_reading(run_header(run), module, odometer_out is not None, out)
        with ThreadPoolExecutor(max_workers=1) as importer:  # numba imports while the tables parse (issue 23)
            imported = importer.submit(import_modules, HEAVY_MODULES)
            run = load_run(run, with_imu=fmt == "rosbag2", with_speed=want_speed, all_columns=False)
            imported.result()
    with contextlib.ExitStack() as stack:  # on leaving: the writer is waited for, then its file published or removed
        writing: list[Future] = []
        on_built = None
        if getattr(module, "WRITES_ONE_FILE", False):  # c4g: written while the checker runs, published on a pass
            staged = stack.enter_context(staged_file(out))
            pool = stack.enter_context(ThreadPoolExecutor(max_workers=1))

            def on_built(program: Program) -> None:
                writing.append(pool.submit(module.write, program, staged))

        program, summary, check = make_program(run, params, fmt, strict_limits, on_built)
        if not check.passed:
            raise ProgramRejected(f"program refused, nothing written: {check.violation}")
        signals = None
        if want_speed and run.speed is not None:
            signals = odometer_signals(program, run, odometer)
            summary["odometer"] = {"axles": list(signals.axles), "wheel_radius_m": signals.radius_summary,
                                   "slip": signals.slip_source}
        elif odometer_out is not None:
            raise InputError("--odometer: the run's scenario has no speed profile (a CSV recording); leave it out")
        for future in writing:
            future.result()
    if writing:
        paths = [str(out)]
    elif fmt == "ur":
        paths = module.write(program, out, rig=run.rig)
    elif fmt == "rosbag2":
        paths = module.write(program, out, run=run, odometer=signals)
    else:
        paths = module.write(program, out)
    if odometer_out is not None and signals is not None:
        write_odometer_csv(signals, odometer_out)
        paths = [*paths, str(odometer_out)]
    return ExportResult(tuple(paths), summary, check, program)


def read_program(path: str | os.PathLike[str]) -> ProgramFile:
    """Read any exported program back (format recognised from the file itself)."""
    target = Path(path)
    if not target.exists():
        raise InputError(f"{path}: no such file or folder")
    if target.is_dir() or target.suffix == ".mcap":
        return rosbag.read(target)
    fields = parse_header(read_header_lines(str(target)), str(path))
    fmt = fields.get("format")
    if fmt not in FORMATS:
        raise InputError(f"{path}: header format {fmt!r} is not one the workbench writes")
    return FORMATS[fmt].read(target)


def check_program_file(
    path: str | os.PathLike[str], home_deg: tuple[float, ...] | None = None, payload_mass: float | None = None,
    strict_limits: bool = False,
) -> CheckResult:
    """Read ``path`` back and check it (``home_deg``: check against this home, controller convention, instead
    of the one the file states; ``payload_mass``: kg, instead of the payload mass the file states;
    ``strict_limits``: every estimated limit refuses).  A file whose joint convention differs from the robot's
    fails."""
    from dataclasses import replace

    from pipeline.kinematics.conventions import joint_convention

    program = read_program(path)
    fields: dict[str, Any] = program.metadata
    if program.format in ("c4g", "ur"):
        convention = joint_convention(program.robot)
        sign = tuple(float(v) for v in fields.get("sign", ()))
        offset = tuple(float(v) for v in fields.get("offset_deg", ()))
        expected_offset = tuple(float(np.degrees(v)) for v in convention.offset)
        if sign != tuple(convention.sign) or not np.allclose(offset, expected_offset, atol=1e-9):
            result = check_file(program, strict_limits)
            return _with_violation(result, f"convention: the file's sign {sign} / offset {offset}° differ from "
                                   f"{program.robot}'s controller convention {convention.sign} / {expected_offset}°")
    if home_deg is not None:
        home = joint_convention(program.robot).from_controller(np.radians(np.asarray(home_deg, dtype=float)))
        program = replace(program, home=home)
    if payload_mass is not None:
        from pipeline.programs.checker import payload_of

        if not (np.isfinite(payload_mass) and 0.0 <= payload_mass <= 100.0):
            raise InputError(f"--payload-mass: {payload_mass} kg must lie in 0–100 kg")
        program = replace(program, payload=replace(payload_of(program), mass=float(payload_mass)))
    return check_file(program, strict_limits)


def _with_violation(result: CheckResult, message: str) -> CheckResult:
    from dataclasses import replace

    return replace(result, passed=False, violation=message)


def program_download(
    run: RunData, fmt: str, params: ProgramParams | None = None, name: str = "program"
) -> tuple[str, bytes, dict, CheckResult]:
    """(file name, file content, summary, check) of the program of ``run`` as ``fmt``, for a browser download.

    The workbench's "Export to robot" panel is a thin wrapper: ``run_from_result(result)`` then this.  ``ur``
    gives a zip of the stream and its replay script, ``rosbag2`` a zip of the bag folder; the others the file.
    Raises ProgramRejected (nothing produced) when the checker fails.
    """
    import tempfile
    import zipfile

    suffix = {"c4g": ".c4g", "ur": ".csv", "ros2": ".yaml", "rosbag2": ""}[_format(fmt).FORMAT]
    with tempfile.TemporaryDirectory() as folder:
        target = Path(folder) / f"{name}{suffix}"
        exported = export_program(run, fmt, target, params)
        paths = [Path(p) for p in exported.paths]
        if len(paths) == 1 and paths[0].is_file():
            return paths[0].name, paths[0].read_bytes(), exported.summary, exported.check
        archive = Path(folder) / f"{name}.zip"
        with zipfile.ZipFile(archive, "w", compression=zipfile.ZIP_DEFLATED) as bundle:
            for path in paths:
                for item in sorted(path.rglob("*")) if path.is_dir() else [path]:
                    if item.is_file():
                        bundle.write(item, item.relative_to(Path(folder)).as_posix())
        return archive.name, archive.read_bytes(), exported.summary, exported.check
