"""``workbench`` console command.

    workbench run --scenario NAME|FILE.csv [--params FILE] [--mode accel|gyro] [--robot NAME] --out DIR
    workbench scenarios [--name NAME] [--mounting carbody|bogie|axlebox] [--brief]
    workbench fit-neutral --scenario NAME [--params FILE] [--mode] [--robot] [--out FILE.json]
    workbench robots
    workbench serve [--host 127.0.0.1] [--port 8080] [--params FILE]
    workbench excitation --robot NAME --out DIR [--duration S] [--reversals S]
    workbench identify --commanded FILE.csv --measured FILE.csv --out rig.json
    workbench iterate --run DIR --measured LOG --out DIR2 [--rig rig.json] [--offset S]
    workbench program --run DIR --format c4g|ur|ros2|rosbag2 --out FILE [--home DEG,...] [--fade S]
    workbench check-program FILE [--home DEG,...]
    workbench sensor-test --run DIR --recording FILE [--format auto|csv|xsens] [--datasheet NAME|FILE] --out DIR
    workbench twin --run DIR | --program FILE --out LOG.csv [--variant nominal|harder] [--seed N] [--robot NAME]
    workbench sweep SPEC.toml --out DIR [--workers N] [--ray [ADDRESS]]
    workbench tune --params BASE --scenario NAME [--scenario ...] [--robot NAME] --trials N [--ray [ADDRESS]]
                   [--spec FILE]

Exit codes: 0 run completed; 2 bad input (one-line error, no traceback); 3 verdict failed with
``--require-pass``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
import time
import warnings
from collections.abc import Sequence

from app import odometry_cli
from pipeline.errors import WorkbenchError

EXIT_OK, EXIT_BAD_INPUT, EXIT_VERDICT_FAILED = 0, 2, 3
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a command whose reader closed the pipe


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number; use 1–65535") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{value} is not a port number; use 1–65535")
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse's default is also 2)
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see `workbench {self.prog.split()[-1]} --help`)\n")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="workbench", description="Washout Workbench: replay railway runs on an IMU with a robot")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run the pipeline headless and write joints.csv, imu.csv, report.json")
    run.add_argument("--scenario", required=True, help="built-in scenario name or a CSV file (t,fx,fy,fz,wx,wy,wz)")
    run.add_argument("--params", help="parameter set JSON (default: built-in defaults)")
    run.add_argument("--mode", choices=("accel", "gyro"), help="test mode (overrides the parameter set)")
    run.add_argument("--robot", help="robot name (overrides the parameter set); see `workbench robots`")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--resample", action="store_true", help="resample a non-uniform CSV time base (with a warning)")
    run.add_argument("--require-pass", action="store_true", help="exit 3 when the verdict fails")
    run.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    run.add_argument("--format", choices=("csv", "parquet"), default="csv", dest="table_format",
                     help="joints/imu tables as CSV (default) or Parquet (every reader of a run folder takes both)")
    run.add_argument("--mounting", choices=("carbody", "bogie", "axlebox"),
                     help="sensor position on the vehicle (library runs; overrides the parameter set)")
    run.add_argument("--fit-neutral", action="store_true",
                     help="fit the neutral pose to this run first (see `workbench fit-neutral`)")
    _add_strict_flag(run)
    fit = sub.add_parser("fit-neutral", help="fit the robot's neutral pose to a run: travel margins per axis, no CLIK")
    fit.add_argument("--scenario", required=True, help="built-in scenario name or a CSV file")
    fit.add_argument("--params", help="parameter set JSON (default: built-in defaults)")
    fit.add_argument("--mode", choices=("accel", "gyro"), help="test mode (overrides the parameter set)")
    fit.add_argument("--robot", help="robot name (overrides the parameter set)")
    fit.add_argument("--mounting", choices=("carbody", "bogie", "axlebox"), help="sensor position on the vehicle")
    fit.add_argument("--resample", action="store_true", help="resample a non-uniform CSV time base")
    fit.add_argument("--out", help="write the parameter set with robot.neutral_q set to the fitted pose (JSON)")
    scenarios = sub.add_parser("scenarios", help="list the built-in scenarios with peak and RMS per band")
    scenarios.add_argument("--name", help="only this scenario (service-hour is listed without contents otherwise)")
    scenarios.add_argument("--mounting", choices=("carbody", "bogie", "axlebox"), default="carbody",
                           help="sensor position for the library runs (default carbody)")
    scenarios.add_argument("--brief", action="store_true", help="names and descriptions only")
    sub.add_parser("robots", help="list the robots")
    sub.add_parser("warmup", help="compile the numerical kernels into numba's cache (make does this once)")
    serve = sub.add_parser("serve", help="start the browser workbench")
    serve.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1: this machine only)")
    serve.add_argument("--port", type=_port, default=8080, help="TCP port (default 8080; the next free one if taken)")
    serve.add_argument("--params", help="parameter set or saved session to start from")
    excitation = sub.add_parser("excitation", help="write a safe joint excitation for identifying the rig")
    excitation.add_argument("--robot", required=True, help="robot name; see `workbench robots`")
    excitation.add_argument("--out", required=True, help="output folder (excitation.csv, README.md, ...)")
    excitation.add_argument("--duration", type=float, default=40.0, help="seconds, fades included (default 40)")
    excitation.add_argument("--reversals", type=float, default=6.0, help="seconds of slow reversals per joint "
                            "after the multisine, for the friction fit (default 6; 0: none)")
    identify = sub.add_parser("identify", help="fit the rig's delay and per-joint lag from two joint logs")
    identify.add_argument("--commanded", required=True, help="CSV t,q_<joint> of the joints sent (URDF, rad)")
    identify.add_argument("--measured", required=True, help="CSV t,q_<joint> of the joints measured (URDF, rad)")
    identify.add_argument("--out", required=True, help="rig block JSON to write (a .fit.json sidecar beside it)")
    identify.add_argument("--robot", help="robot name for the fit in the IMU band (default: the one whose joint "
                          "names the logs carry, when only one does)")
    _add_program_parsers(sub)
    sensor = sub.add_parser("sensor-test", help="analyse a recording of the sensor under test against a run")
    sensor.add_argument("--run", required=True, help="run folder written by `workbench run` (imu.csv, report.json)")
    sensor.add_argument("--recording", required=True, help="the sensor's recording (project CSV or MT Manager text)")
    sensor.add_argument("--format", choices=("auto", "csv", "xsens"), default="auto", help="recording format")
    sensor.add_argument("--datasheet", help="preset (mti-g-710, asm330lhh, …) or a datasheet JSON file")
    sensor.add_argument("--standstill", help="a separate standstill recording for the Allan deviation")
    sensor.add_argument("--out", required=True, help="output folder (sensor_report.json, sensor_report.html)")
    sensor.add_argument("--quiet", action="store_true", help="no summary")
    serve.add_argument("--allow-origin", action="append", default=[], metavar="URL",
                       help="also accept browser pages from this origin, e.g. http://192.168.1.5:8080 (repeatable)")
    _add_campaign_parsers(sub)
    odometry_cli.add_parser(sub)
    from app import cli_twin

    cli_twin.add_parser(sub)
    from app import iterate_cli  # issue 18: the rig loop

    iterate_cli.add_parser(sub)
    return parser


STRICT_HELP = ("make every estimated joint limit hard (the CLIK clips at it, the verdict fails, the program checker "
               "refuses, the tuner holds it); default: the parameter set's robot.strict_limits, else estimates warn")


def _add_strict_flag(parser: argparse.ArgumentParser) -> None:
    """``--strict-limits`` (issue 24, pipeline/kinematics/limit_policy.py)."""
    parser.add_argument("--strict-limits", action="store_true", default=None, help=STRICT_HELP)


def _with_strict(params, strict: bool | None):  # noqa: ANN001, ANN202 - ParameterSet in and out
    """``params`` with ``robot.strict_limits`` set when the flag was given."""
    if not strict:
        return params
    return dataclasses.replace(params, robot=dataclasses.replace(params.robot, strict_limits=True))


def _home_degrees(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.replace(" ", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give six angles in degrees, e.g. 0,0,-90,0,90,0") from None
    if len(values) != 6:
        raise argparse.ArgumentTypeError(f"{text!r}: give six angles in degrees, e.g. 0,0,-90,0,90,0")
    return values


def _add_program_parsers(sub: argparse._SubParsersAction) -> None:
    """``workbench program`` and ``workbench check-program`` (issue 10, pipeline/programs/)."""
    home_help = ("home pose: six joint angles in DEGREES in the CONTROLLER's convention (as the teach pendant "
                 "shows them, e.g. Comau C4G 0,0,-90,0,90,0), comma-separated; default: the manufacturer's "
                 "calibration/home pose")
    program = sub.add_parser("program", help="turn a run folder into a checked robot program (c4g, ur, ros2, rosbag2)")
    program.add_argument("--run", required=True, help="folder written by `workbench run --out DIR`")
    program.add_argument("--format", required=True, choices=("c4g", "ur", "ros2", "rosbag2"),
                         help="c4g: C4G Open 2 ms stream; ur: CSV + ur_rtde replay script at the robot's "
                         "controller cycle (CB-series 8 ms, e-series 2 ms); ros2: FollowJointTrajectory goal "
                         "YAML (100 points/s); rosbag2: MCAP bag folder")
    program.add_argument("--out", required=True, help="output file (rosbag2: output folder)")
    program.add_argument("--home", type=_home_degrees, help=home_help)
    program.add_argument("--fade", type=float, default=2.0, help="fade-in and fade-out length, s (default 2)")
    program.add_argument("--dwell", type=float, default=1.0, help="time held still before and after the replay, "
                         "s (default 1)")
    program.add_argument("--move-scale", type=float, default=0.5, help="fraction of each joint's speed and "
                         "acceleration limit the approach and retreat may use (default 0.5; 1 = time-optimal at "
                         "the limits)")
    program.add_argument("--odometer", help="also write the wheel signals as CSV on the program time base")
    program.add_argument("--wheel-radius", type=float, help="wheel rolling radius, m (default 0.46)")
    program.add_argument("--quiet", action="store_true", help="print only the written paths")
    program.add_argument("--goal-rate", type=float, default=100.0, help="ros2: points per second of the goal, "
                         "at least (every k-th controller cycle; default 100)")
    program.add_argument("--full-rate", action="store_true", help="ros2: one goal point per controller cycle "
                         "(the full-rate goal, ~5x larger at 2 ms)")
    program.add_argument("--payload-mass", type=float, help="mass on the flange for the torque check, kg "
                         "(default: the run's rig.payload, 0.40 kg sensor + bracket)")
    _add_strict_flag(program)
    check = sub.add_parser("check-program", help="read an exported program back and check limits, continuity, home")
    check.add_argument("file", help="c4g / ur CSV / ros2 YAML program, or a rosbag2 folder")
    check.add_argument("--home", type=_home_degrees, help=home_help + "; default: the home the file states")
    check.add_argument("--payload-mass", type=float, help="mass on the flange for the torque check, kg "
                       "(default: the payload the file states)")
    _add_strict_flag(check)


def _cmd_program(args: argparse.Namespace) -> int:
    from pipeline.paramtypes import validate
    from pipeline.programs.export import export_program, summary_lines
    from pipeline.programs.odometer import OdometerParams
    from pipeline.programs.program import ProgramParams

    params = validate(ProgramParams, {"home_deg": args.home, "fade": args.fade, "dwell": args.dwell,
                                      "velocity_scale": args.move_scale, "acceleration_scale": args.move_scale,
                                      "payload_mass": args.payload_mass,
                                      "goal_rate": None if args.full_rate else args.goal_rate},
                      "program")
    odometer = None
    if args.wheel_radius is not None:
        odometer = validate(OdometerParams, {"wheel_radius": args.wheel_radius}, "odometer")
    exported = export_program(args.run, args.format, args.out, params, odometer_out=args.odometer,
                              odometer=odometer, strict_limits=args.strict_limits)
    if not args.quiet:
        print("\n".join(summary_lines(exported.summary)))
    else:
        for warning in exported.check.warnings:
            print(f"warning: {warning}", file=sys.stderr)
    print(f"wrote {', '.join(exported.paths)}")
    return EXIT_OK


def _cmd_check_program(args: argparse.Namespace) -> int:
    from pipeline.programs.export import check_program_file

    result = check_program_file(args.file, home_deg=args.home, payload_mass=args.payload_mass,
                                strict_limits=bool(args.strict_limits))
    if not result.passed:
        print(f"FAIL: {result.violation}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print("\n".join(["PASS", *result.lines()]))
    return EXIT_OK


def _add_campaign_parsers(sub: argparse._SubParsersAction) -> None:
    """`workbench sweep` and `workbench tune` (pipeline/campaign)."""
    import os

    cpus = os.cpu_count() or 1
    sweep = sub.add_parser("sweep", help="run every run of a campaign spec (TOML) into a results table")
    sweep.add_argument("spec", help="campaign spec (TOML): base, scenarios, robots, axes")
    sweep.add_argument("--out", required=True, help="campaign folder (restart with the same spec to resume)")
    sweep.add_argument("--workers", type=int, default=cpus, help=f"local worker processes (default {cpus})")
    sweep.add_argument("--ray", nargs="?", const="", metavar="ADDRESS",
                       help="run the runs as Ray tasks (at --ray=ADDRESS, or a local instance when bare)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    _add_strict_flag(sweep)
    tune = sub.add_parser("tune", help="search the declared ranges (optuna TPE) under the robot's limits")
    tune.add_argument("--params", help="base parameter set (default: the spec's base, else the defaults)")
    tune.add_argument("--scenario", action="append", help="scenario to tune on (repeat for several)")
    tune.add_argument("--robot", help="robot name (default: the spec's or base set's robot)")
    tune.add_argument("--trials", type=int, help="number of trials (default: the spec's, else 50)")
    tune.add_argument("--spec", help="campaign spec with a [tune] table (ranges, trials, seed)")
    tune.add_argument("--duration", type=float, help="shorten the scenarios to this many seconds")
    tune.add_argument("--seed", type=int, help="sampler seed (default: the spec's, else 0)")
    tune.add_argument("--batch", type=int, help="trials run in parallel per step (default: --workers)")
    tune.add_argument("--workers", type=int, default=1, help="local worker processes (0: in this process)")
    tune.add_argument("--ray", nargs="?", const="", metavar="ADDRESS",
                      help="run the trials' runs as Ray tasks (at --ray=ADDRESS, or a local instance when bare)")
    tune.add_argument("--name", default="tuned", help="session name of the result (default: tuned)")
    tune.add_argument("--sessions", default=None, help="folder for the result (default: sessions/)")
    tune.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    _add_strict_flag(tune)


class _ProgressBar:
    """tqdm bar over the pipeline stages, shown only once a run has lasted more than a second."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.start = time.perf_counter()
        self.bar = None
        self.stage = ""

    def __call__(self, stage: str, fraction: float) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            if time.perf_counter() - self.start < 1.0:
                return
            from tqdm import tqdm

            self.bar = tqdm(total=100, unit="%", file=sys.stderr, dynamic_ncols=True, leave=False)
        if stage != self.stage:
            self.stage = stage
            self.bar.set_description(stage)
        self.bar.n = round(100 * fraction)
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _params_from_args(args: argparse.Namespace):  # noqa: ANN202 - ParameterSet, imported lazily
    from pipeline.files.params import ParameterSet, load_params

    if not args.out.strip():  # "" would write into the current folder
        raise WorkbenchError("--out: empty folder name; give the folder to write joints.csv, imu.csv and report.json")
    params = load_params(args.params) if args.params else ParameterSet()
    if args.mode:
        params = dataclasses.replace(params, mode=args.mode)
    if args.robot:
        params = dataclasses.replace(params, robot=dataclasses.replace(params.robot, name=args.robot))
    params = _with_strict(params, getattr(args, "strict_limits", None))
    resample = args.resample or params.scenario.resample
    scenario = dataclasses.replace(params.scenario, name=args.scenario, resample=resample)
    if getattr(args, "mounting", None):
        scenario = dataclasses.replace(scenario, mounting=args.mounting)
    return dataclasses.replace(params, scenario=scenario)


def _fit_neutral(params, quiet: bool = False):  # noqa: ANN001, ANN202 - ParameterSet in and out
    """Fit the neutral pose to the run of ``params``; print both reports; the parameter set with the pose."""
    from pathlib import PurePath

    from pipeline.kinematics.robots import robot_spec
    from pipeline.runner import fit_neutral_to_run

    fitted, fit = fit_neutral_to_run(params)
    if not quiet:
        name = params.scenario.name
        name = PurePath(name).stem if name.lower().endswith(".csv") else name  # as the CSV loader names the run
        print(f"room to move for {name} ({params.mode} mode) on {robot_spec(params.robot.name).title}, "
              "before any CLIK")
        print("current neutral pose:")
        print("\n".join("  " + line for line in fit.default.describe()))
        print(f"fitted neutral pose ({fit.candidates} candidates):")
        print("\n".join("  " + line for line in fit.fitted.describe()))
    return fitted, fit


def _cmd_fit_neutral(args: argparse.Namespace) -> int:
    from pipeline.files.params import save_params

    fitted, _ = _fit_neutral(_params_from_args(args))
    if args.out:
        save_params(fitted, args.out)
        print(f"wrote {args.out} (robot.neutral_q set; use it with `workbench run --params {args.out}`)")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from pipeline.files.export import write_outputs
    from pipeline.runner import StagedPipeline

    params = _params_from_args(args)
    if getattr(args, "fit_neutral", False):
        params, _ = _fit_neutral(params, quiet=args.quiet)

    def show_room(report) -> None:  # noqa: ANN001 - RoomReport
        if args.quiet:
            return
        print("room to move (washout envelope against the robot, before the CLIK):", file=sys.stderr)
        for line in report.describe():
            print("  " + line, file=sys.stderr)

    progress = _ProgressBar(enabled=not args.quiet and sys.stderr.isatty())
    try:  # the runner loads the CSV itself, so an hour-long recording is freed once resampled
        with warnings.catch_warnings(record=True) as numerical:  # counted in one line, never printed around it
            warnings.simplefilter("always", RuntimeWarning)
            result = StagedPipeline(retain=False, keep_display=False).run(params, progress=progress, on_room=show_room)
            paths = write_outputs(result, args.out, progress=progress, table_format=args.table_format)
    finally:
        progress.close()
    numerical = [w for w in numerical if issubclass(w.category, RuntimeWarning)]
    if numerical:
        print(f"warning: {len(numerical)} numerical warning(s) during the run (first: "
              f"{str(numerical[0].message)[:80]}); check the input for extreme values", file=sys.stderr)
    for warning in result.scenario.info.get("warnings", []):
        print(f"warning: {warning}", file=sys.stderr)
    judged = result.metrics.verdict
    if not args.quiet:
        from pipeline.evaluation.metrics import MODE_CHANNELS

        def describe(name: str, metrics=result.metrics) -> str:  # noqa: ANN001 (a MetricsResult)
            m = metrics.channels[name]
            if m.nrmse is None:
                return f"{name} RMS error {m.rms_error:.3g} {m.unit}"
            limits = result.params.metrics
            band = "" if m.nrmse_band is None else (
                f" ({100 * m.nrmse_band:.2f} % in {limits.band_low_hz:g}–{limits.band_hz:g} Hz)"
            )
            return f"{name} NRMSE {100 * m.nrmse:.2f} %{band}, coherence {m.mean_coherence:.3f}"

        summary = "; ".join(describe(name) for name in MODE_CHANNELS[result.params.mode])
        print(f"{'PASS' if judged.passed else 'FAIL'}: {summary}")
        rig = result.rig
        if rig is not None and rig.model is not None:  # the verdict above is judged on the rig: show the ideal beside
            channels = MODE_CHANNELS[result.params.mode]
            ideal = rig.ideal_metrics
            ideal_summary = "; ".join(describe(name, ideal) for name in channels)
            print(f"  on the rig ({rig.model_name}, pre-compensation {'on' if rig.precompensated else 'off'}); "
                  f"ideal robot {'PASS' if ideal.verdict.passed else 'FAIL'}: {ideal_summary}")
            from pipeline.rig.basis import predicted_basis

            print(f"  verdict: {predicted_basis(rig.to_dict())['text']}")

            from pipeline.rig.evaluation import latency_text as ms

            def pct(value: float | None) -> str:
                return "n/a" if value is None else f"{100 * value:.2f} %"

            latency = ", ".join(
                f"{name} {ms(rig.latency[name])} (ideal {ms(rig.ideal_latency[name])})" for name in channels
            )
            shape = ", ".join(f"{name} {pct(rig.shape_error[name])}" for name in channels)
            print(f"  latency behind the reference: {latency}; NRMSE after the best shift: {shape}")
        for failure in judged.failures:
            print(f"  fail: {failure}")
        for warning in judged.warnings:
            print(f"  warning: {warning}")
        for note in getattr(judged, "skipped", ()):
            print(f"  skipped: {note}")
        for note in getattr(judged, "context", ()):
            print(f"  not judged: {note}")
        if getattr(judged, "limit_source", ""):
            print(f"  limits: {judged.limit_source}")
        print(f"wrote {', '.join(str(p) for p in paths.values())}")
    if args.require_pass and not judged.passed:
        return EXIT_VERDICT_FAILED
    return EXIT_OK


def _cmd_scenarios(args: argparse.Namespace | None = None) -> int:
    from pipeline.scenario.runs import describe_scenarios

    brief = args is None or args.brief
    only = None if args is None else args.name
    known = dict(describe_scenarios())
    if only is not None and only not in known:
        print(f"error: unknown scenario {only!r}; choose one of: {', '.join(known)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for name, description in describe_scenarios():
        if only is not None and name != only:
            continue
        print(f"{name:17s} {description}")
        if brief or (only is None and name == "service-hour"):
            continue
        _print_contents(name, args.mounting)
    return EXIT_OK


def _print_contents(name: str, mounting: str) -> None:
    """Peak / RMS per band of each channel's motion part (f − (0, 0, g), ω) of one built-in run."""
    from pipeline.scenario.library import CONTENT_BANDS, scenario_contents
    from pipeline.scenario.runs import make_scenario

    try:
        scenario = make_scenario(name, sample_rate=200.0, mounting=mounting)
    except WorkbenchError:  # a mounting the run does not model
        scenario = make_scenario(name, sample_rate=200.0)
        mounting = "carbody"
    contents = scenario_contents(scenario)
    bands = [f"{low:g}-{high:g} Hz" for low, high in CONTENT_BANDS]
    print(f"    {scenario.duration:.0f} s, sensor on the {mounting}; peak / RMS per band of f − (0,0,g) [m/s²] "
          "and ω [rad/s]")
    print("    " + "ch".ljust(4) + "".join(band.rjust(18) for band in bands))
    for channel, per_band in contents.items():
        cells = "".join(f"{per_band[b][0]:8.3g} / {per_band[b][1]:<7.3g}".rjust(18) for b in bands)
        print(f"    {channel:4s}{cells}")


def _cmd_robots() -> int:
    from pipeline.kinematics.robots import robot_names, robot_spec

    for name in robot_names():
        spec = robot_spec(name)
        print(f"{name:10s} {spec.title} (flange frame {spec.flange_frame})")
    return EXIT_OK


def _cmd_warmup() -> int:
    from pipeline.files.params import ParameterSet
    from pipeline.runner import StagedPipeline

    start = time.perf_counter()
    base = ParameterSet()
    short = dataclasses.replace(base.scenario, name="tilt-step", duration=6.0)
    for mode in ("accel", "gyro"):
        for variant in ("quaternion", "manipulability"):
            for gradient in ("analytic", "numeric"):
                clik = dataclasses.replace(base.clik, variant=variant, gradient=gradient)
                StagedPipeline(retain=False).run(dataclasses.replace(base, mode=mode, scenario=short, clik=clik))
    from pipeline.odometry.warmup import warm_up as warm_up_odometry  # adhesion and fusion kernels (issue 20)
    warm_up_odometry()
    from pipeline.programs.fixedtext import warm_up as warm_up_text  # issue 23: the c4g / ur stream text
    from pipeline.storage.significant import warm_up as warm_up_rounding  # issue 23: Parquet's %.10g rounding
    warm_up_rounding()
    warm_up_text()
    import numpy as np

    from pipeline.kinematics.robots import load_robot
    from pipeline.rig.twin import play, twin_params  # the digital twin's drive kernels (issue 18)

    hold = np.tile(load_robot("smart_six").neutral_q, (50, 1))
    play(twin_params("smart_six"), 0.002 * np.arange(50), hold)
    print(f"numerical kernels ready ({time.perf_counter() - start:.1f} s)")
    return EXIT_OK


def _cmd_sensor_test(args: argparse.Namespace) -> int:
    from pipeline.sensor.analysis import analyse_files
    from pipeline.sensor.report import write_report

    result = analyse_files(args.run, args.recording, format=args.format, datasheet=args.datasheet,
                           standstill_path=args.standstill)
    paths = write_report(result, args.out)
    prediction = result.prediction
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if not args.quiet:
        verdict = {True: "PASS", False: "FAIL", None: "NOT JUDGED"}[result.passed]
        clock = (f"{result.time.clock_ppm:.1f} ppm" if result.time.drift_observable
                 else "not estimated (not observable, fixed at 0 ppm)")
        print(f"{verdict}: offset {result.time.offset:.4f} s, clock {clock}, mounting "
              f"rotation {result.rotation_deg:.3f}° (against {prediction.channels}_*)")
        if result.rotation_flag is not None:
            print(f"  mounting {result.rotation_flag}")
        hidden = [c.figure for c in result.checks if "not identifiable" in c.note]
        if hidden:
            print(f"  not identifiable from this run: {', '.join(hidden)}")
        for check in result.checks:
            if check.passed is False:
                print(f"  fail: {check.figure} = {check.measured:.3g} > {check.limit:.3g} {check.unit}")
        print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return EXIT_OK


def _cmd_serve(args: argparse.Namespace) -> int:
    from app.workbench import serve

    serve(host=args.host, port=args.port, params_path=args.params, allow_origins=tuple(args.allow_origin))
    return EXIT_OK


def _cmd_excitation(args: argparse.Namespace) -> int:
    from pipeline.kinematics.robots import load_robot
    from pipeline.rig.excitation import ExcitationParams, make_excitation, write_excitation

    robot = load_robot(args.robot)
    params = ExcitationParams(
        period=robot.spec.controller_period, duration=args.duration, reversal_segment=args.reversals
    )
    excitation = make_excitation(robot, params)
    paths = write_excitation(robot, args.out, excitation=excitation)
    for j, name in enumerate(robot.joint_names):
        print(
            f"{name:20s} peak {100 * excitation.position_use[j]:5.1f} % of the position margin, "
            f"{100 * excitation.speed_use[j]:5.1f} % of the speed, {100 * excitation.acceleration_use[j]:5.1f} % "
            "of the acceleration limit"
        )
    print(f"one row per {1e3 * params.period:g} ms controller cycle ({robot.spec.controller_period_source})")
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return EXIT_OK


def _cmd_identify(args: argparse.Namespace) -> int:
    from pipeline.kinematics.robots import load_robot
    from pipeline.rig.identify import identify, read_joint_log, summary_lines, write_identification

    commanded = read_joint_log(args.commanded, "commanded")
    measured = read_joint_log(args.measured, "measured")
    result = identify(commanded, measured, None if args.robot is None else load_robot(args.robot))
    print("\n".join(summary_lines(result)))
    paths = write_identification(result, args.out, args.commanded, args.measured)
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from pipeline.campaign.spec import load_spec
    from pipeline.campaign.sweep import run_sweep

    if args.workers < 1:
        raise WorkbenchError(f"--workers: {args.workers} must be at least 1")
    spec = load_spec(args.spec)
    if args.strict_limits:
        spec = dataclasses.replace(spec, base=_with_strict(spec.base, True))
    outcome = run_sweep(spec, args.out, workers=args.workers, ray=args.ray is not None, address=args.ray or None,
                        show_progress=None if not args.quiet else False)
    if not args.quiet:
        ok = len(outcome.rows) - outcome.failed
        print(f"{outcome.total} runs: {ok} ok, {outcome.failed} failed ({outcome.reused} already done, "
              f"{outcome.ran} run now in {outcome.wall_time:.1f} s); wrote {outcome.parquet}, {outcome.csv}")
        if not outcome.complete:
            print("warning: some runs did not finish (worker died); run the same command again to retry them",
                  file=sys.stderr)
    return EXIT_OK


def _cmd_tune(args: argparse.Namespace) -> int:
    from pipeline.campaign.tune import run_tune, save_tune, tune_config
    from pipeline.paths import SESSIONS_DIR

    if args.workers < 0:
        raise WorkbenchError(f"--workers: {args.workers} must be 0 (in this process) or more")
    if args.trials is not None and args.trials < 1:
        raise WorkbenchError(f"--trials: {args.trials} must be at least 1")
    if args.batch is not None and args.batch < 1:
        raise WorkbenchError(f"--batch: {args.batch} must be at least 1")
    if not args.spec and not args.scenario:
        raise WorkbenchError("--scenario: give at least one scenario (or a --spec that lists them)")
    config = tune_config(args.spec, args.params, args.scenario, args.robot, args.duration, trials=args.trials,
                         seed=args.seed, batch=args.batch or max(1, args.workers), workers=args.workers,
                         ray=args.ray is not None, address=args.ray or None)
    if args.strict_limits:
        config = dataclasses.replace(config, base=_with_strict(config.base, True))
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=config.trials, unit="trial", file=sys.stderr, dynamic_ncols=True, desc="tune")
    best: list[float] = []

    def on_trial(row, done: int, total: int) -> None:
        if row.state == "feasible" and (not best or row.objective < best[0]):
            best[:] = [row.objective]
        if bar is not None:
            bar.update(1)
            if best:
                bar.set_postfix(best=f"{100 * best[0]:.2f} %")

    try:
        outcome = run_tune(config, on_trial)
    finally:
        if bar is not None:
            bar.close()
    if outcome.best is None:
        print(f"error: none of the {len(outcome.trials)} trials is feasible; nothing saved; widen the ranges or "
              "relax the thresholds", file=sys.stderr)
        return EXIT_VERDICT_FAILED
    paths = save_tune(outcome, args.name, args.sessions or SESSIONS_DIR)
    if not args.quiet:
        base = outcome.baseline.objective
        shown = "n/a" if base is None else f"{100 * base:.2f} %"
        feasible = sum(1 for t in outcome.trials if t.state == "feasible")
        print(f"best trial {outcome.best.number}: worst judged NRMSE {100 * outcome.best.objective:.2f} % "
              f"(base set {shown}; {feasible}/{len(outcome.trials)} trials feasible, {outcome.wall_time:.1f} s)")
        for name, value in outcome.best.values.items():
            print(f"  {name} = {value:.6g}" if isinstance(value, float) else f"  {name} = {value}")
        for name, value in outcome.best.soft.items():  # estimated limits: reported, not held (issue 24)
            state = "exceeded (a warning: an estimated limit)" if value > 0 else "holds"
            print(f"  soft constraint {name}: {value:+.3f}, {state}")
        kind = "validated" if outcome.best.passed else "draft (its verdict fails on a scenario)"
        print(f"wrote {paths['params']} ({kind}) and the study in {paths['study']}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``workbench`` command."""
    try:
        args = _build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    try:
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "scenarios":
            return _cmd_scenarios(args)
        if args.command == "robots":
            return _cmd_robots()
        if args.command == "fit-neutral":
            return _cmd_fit_neutral(args)
        if args.command == "warmup":
            return _cmd_warmup()
        if args.command == "excitation":
            return _cmd_excitation(args)
        if args.command == "identify":
            return _cmd_identify(args)
        if args.command == "program":
            return _cmd_program(args)
        if args.command == "check-program":
            return _cmd_check_program(args)
        if args.command == "sensor-test":
            return _cmd_sensor_test(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        if args.command == "tune":
            return _cmd_tune(args)
        if args.command == "odometry-test":
            return odometry_cli.run(args)
        if args.command == "twin":
            from app import cli_twin

            return cli_twin.run(args)
        if args.command == "iterate":
            from app import iterate_cli

            return iterate_cli.run(args)
        return _cmd_serve(args)
    except WorkbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader of stdout went away (`| head`): not a path problem, nothing to say
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return EXIT_BROKEN_PIPE
    except OSError as exc:  # e.g. --out under a file, a read-only folder, a full disk
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}; check the path and its permissions", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
