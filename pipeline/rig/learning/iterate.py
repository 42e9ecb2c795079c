"""``workbench iterate``: one learning step from a measured run to the next run folder (issue 18, item 1).

DIR (a run folder whose ``cmd_*`` the arm played) + LOG (what the arm did) → DIR2, a complete run folder:

1. read LOG (:mod:`pipeline.rig.learning.readers`) and put it on DIR's grid (:mod:`pipeline.rig.learning.align`);
2. error e = ideal ``q_*`` − measured; update u' = Q(u + L e) with the robust convergence check
   (:mod:`pipeline.rig.learning.ilc`); refused in words where the check fails;
3. the measured IMU ``meas_*`` = the virtual IMU (paper eq. 15–16) of the measured joints; its metrics against
   the reference (no time shift) are the verdict, which now says "measured" (:mod:`pipeline.rig.basis`);
4. the new command is checked like any program (every joint limit, torques, the program checker); a command
   outside them is refused, never clipped;
5. DIR2 = ``joints.csv`` (``t``, ``q_*``, ``dq_*``, new ``cmd_*``, ``qa_*`` = the model's prediction of the new
   command, ``qm_*`` = the measured joints of the command played), ``imu.csv`` (``ref_*``, ``rep_*``, ``rig_*``
   of the new command, ``meas_*`` of the played one) and ``report.json`` with the iteration history; written in a
   temporary sibling folder and renamed whole.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import InputError, WorkbenchError
from pipeline.evaluation.metrics import CHANNELS, MODE_CHANNELS, MetricsResult, signal_metrics, verdict
from pipeline.rig.learning.align import Alignment, align
from pipeline.rig.learning.friction import FrictionAware
from pipeline.rig.learning.ilc import LearningUpdate, Uncertainty, learn
from pipeline.rig.learning.readers import LogFormat, MeasuredLog, read_measured
from pipeline.rig.learning.safeguard import StepBack, step_back
from pipeline.rig.tracking import TrackingModel, simulate_tracking


class CommandRefused(WorkbenchError):
    """The learned command leaves a joint limit, a torque limit or the program checker: nothing is written."""


@dataclass(frozen=True, eq=False)
class Iteration:
    """One learning step: inputs as read, the update, the measured IMU and its metrics, the folder written."""

    t: np.ndarray
    ideal: np.ndarray
    played: np.ndarray
    feedforward: np.ndarray  # (N, 6) u_0, the model's command the learned part is added to
    alignment: Alignment
    update: LearningUpdate
    predicted_next: np.ndarray  # (N, 6) model prediction of the new command
    reference: np.ndarray  # (N, 6) ref_*
    measured_imu: np.ndarray  # (N, 6) meas_*
    predicted_imu_next: np.ndarray  # (N, 6) rig_* of the new command
    ideal_imu: np.ndarray  # (N, 6) rep_*
    metrics: MetricsResult  # meas_* against the reference, the verdict "measured"
    entry: dict[str, Any]  # this iteration's row of the history
    report: dict[str, Any]
    seconds: float


def _model_from_rig_file(path: str | os.PathLike[str], robot: str) -> tuple[TrackingModel, str]:
    from pipeline.limits import read_json_file
    from pipeline.paramtypes import validate
    from pipeline.rig.defaults import resolve_model
    from pipeline.rig.params import RigParams

    data = read_json_file(path, "--rig file")
    block = data.get("rig") if isinstance(data, dict) else None
    if not isinstance(block, dict):
        raise InputError(f"--rig: {Path(path).name} has no \"rig\" section; give the rig.json `workbench identify` "
                         "wrote")
    choice = resolve_model(validate(RigParams, block, "rig"), robot)
    if choice.model is None:
        raise InputError(f"--rig: {Path(path).name} describes an ideal rig; learning needs a tracking model")
    return choice.model, f"{choice.name} from {Path(path).name}"


def run_model(params: Any, robot: str) -> tuple[TrackingModel, str]:
    """The run's tracking model (its parameter set's rig section), or the robot's default when it had none."""
    from pipeline.rig.defaults import default_model, resolve_model

    choice = resolve_model(params.rig, robot)
    if choice.model is None:
        choice = default_model(robot)
    return choice.model, choice.name


DEPARTURE_FACTOR = 2.0
"""A judged channel's NRMSE measured above this multiple of what the previous iteration predicted for this play is a
departure from the model (a warning): the change of the error was not the linear response to the change of command."""
DEPARTURE_FLOOR = 0.01
"""…and above this NRMSE (1 %): below it a departure does not keep the run from its target."""


def model_departure(predicted: dict[str, float | None] | None, channels: dict[str, Any],
                    judged: tuple[str, ...]) -> dict[str, dict[str, float | None]] | None:
    """Per judged channel, the NRMSE the previous iteration predicted for this play (its ``predicted_next``) beside
    the one measured; None on the first iteration."""
    if not predicted:
        return None
    return {name: {"predicted": predicted.get(name), "measured": channels[name].nrmse} for name in judged}


def departure_warnings(departure: dict[str, dict[str, float | None]] | None, friction_aware: bool = True
                       ) -> list[str]:
    """One warning line when a judged channel departed from the model's prediction (see :data:`DEPARTURE_FACTOR`).

    Measured on the digital twin (issue 18): with friction at reversals the error after a linear update is not the
    linear model's (the change departs from the predicted change by 63–165 % of it; 3–27 % without friction), so
    the linear loop stalls above its target (SMART SiX gyro braking 60 s: wy 7.8 % after five updates; 5.6 % with
    gain 0.7). The friction-aware step (:mod:`pipeline.rig.learning.friction`) reached 2.98 % there, and a smaller
    gain made it worse (6.96 % with 0.7), so the advice depends on the step that was taken."""
    if not departure:
        return []
    departed = [(pair["measured"] / max(pair["predicted"], 1e-12), name, pair["predicted"], pair["measured"])
                for name, pair in departure.items()
                if pair["predicted"] is not None and pair["measured"] is not None
                and pair["measured"] > max(DEPARTURE_FLOOR, DEPARTURE_FACTOR * pair["predicted"])]
    if not departed:
        return []
    _, name, predicted, measured = max(departed)
    if not friction_aware:
        advice = "; iterate without --linear-step (the friction-aware step)"
    else:
        advice = "; more iterations, or a better model of the rig (identify), are what is left"
    return [f"learning: the arm departed from the model: {name} NRMSE measured {100 * measured:.2f} % where the "
            f"last iteration predicted {100 * predicted:.2f} % — the error moves with the command (friction at "
            f"reversals, stick–slip), which the update does not remove in one step{advice}"]


DEFAULT_FRICTION = FrictionAware()
"""The learning step ``iterate`` takes unless told otherwise: friction-aware (its settings' docstring has the
measurements behind them)."""

MIN_FIT_VAF = 99.0
"""% variance accounted for below which a joint keeps the run's model instead of the one fitted to the run."""
MIN_FIT_MOTION = 1e-4
"""rad: a joint whose measured motion has a smaller standard deviation keeps the run's model (nothing to fit)."""


def identified_from_run(t: np.ndarray, played: np.ndarray, measured: np.ndarray, fallback: TrackingModel,
                        fallback_name: str) -> tuple[TrackingModel, str]:
    """The tracking model fitted (:func:`pipeline.rig.identify.identify`) to the command that was played and the
    joints measured: the run is an excitation of its own. A joint that barely moves, or whose fit accounts for
    less than :data:`MIN_FIT_VAF` % of its motion, keeps ``fallback``'s natural frequency and damping."""
    from pipeline.rig.identify import JointLog, identify

    columns = tuple(f"q_{j}" for j in range(played.shape[1]))
    try:
        fit = identify(JointLog(t, np.asarray(played), columns), JointLog(t, np.asarray(measured), columns))
    except WorkbenchError:
        return fallback, f"{fallback_name} (the fit to the run failed)"
    frequency, damping, kept = [], [], []
    for j in range(played.shape[1]):
        usable = fit.vaf[j] >= MIN_FIT_VAF and float(np.std(measured[:, j])) >= MIN_FIT_MOTION
        frequency.append(fit.model.natural_frequency[j] if usable else fallback.natural_frequency[j])
        damping.append(fit.model.damping[j] if usable else fallback.damping[j])
        if not usable:
            kept.append(j + 1)
    note = f"; joints {kept} keep {fallback_name}" if kept else ""
    model = TrackingModel(fit.model.delay, tuple(frequency), tuple(damping))
    return model, f"fitted to the first measured run (played cmd_ against the measured joints){note}"


def _step_entry(update: LearningUpdate) -> dict[str, Any]:
    """What the learning step was, for the iteration history."""
    solved = update.friction
    if solved is None:
        return {"kind": "linear", "text": "linear step u + L·e"}
    joints = [int(j) + 1 for j in np.flatnonzero(solved.reversal.kept)]
    return {
        "kind": "friction-aware" if joints else "linear",
        "text": (f"friction-aware: reversal error on joints {joints}, creeping joints not pushed, "
                 f"{len(solved.model_residual_rms)} inner iteration(s) on the model" if joints else
                 "linear step u + L·e (no reversal error found in this play)"),
        "reversal_error_rad": list(solved.reversal.model.amplitude),
        "reversal_frequency_hz": list(solved.reversal.model.frequency),
        "reversal_explains": solved.reversal.reduction.tolist(),
        "model_residual_rms_rad": list(solved.model_residual_rms),
        "mean_learning_weight": np.mean(solved.weight, axis=0).tolist(),
    }


def _previous_play(joints_path: Path, names: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    """The command played before (``cp_*``) and its measured joints (``qm_*``) of a folder ``iterate`` wrote; None
    for a run folder of ``workbench run`` (no play before)."""
    from pipeline.programs.rundir import read_blocks

    blocks = read_blocks(joints_path, {"command": [f"cp_{n}" for n in names], "measured": [f"qm_{n}" for n in names]})
    return blocks if len(blocks) == 2 else None


def _step_back_entry(back: StepBack | None) -> dict[str, Any] | None:
    """Which joints went halfway back, with the speed errors that decided it (None on the first iteration)."""
    if back is None:
        return None
    return {"joints": [j + 1 for j in back.joints], "speed_error_rms_rad_s": back.speed_error_rms.tolist(),
            "previous_speed_error_rms_rad_s": back.previous_speed_error_rms.tolist()}


def _imu(robot: Any, t: np.ndarray, q: np.ndarray, period: float) -> np.ndarray:
    from pipeline.kinematics.imu import virtual_imu

    imu = virtual_imu(robot, t, q, period)
    return np.hstack([imu.specific_force, imu.angular_rate])


def _imu_entry(from_imu: Any, reference: np.ndarray, rate: float, params: Any) -> dict[str, Any]:
    """What ``--imu`` learned from: the recording, its alignment and its own NRMSE against the reference."""
    channels, _ = signal_metrics(reference, from_imu.recording, rate, params.metrics)
    return {"from": "imu recording", **from_imu.to_dict(),
            "recording_nrmse": {name: channels[name].nrmse for name in MODE_CHANNELS[params.mode]}}


def _channel_entry(metrics: MetricsResult) -> dict[str, Any]:
    return {
        name: {
            "nrmse": m.nrmse,
            "nrmse_band": m.nrmse_band,
            "energetic_coherence": m.energetic_coherence,
            "mean_coherence": m.mean_coherence,
        }
        for name, m in metrics.channels.items()
    }


def _check_command(robot: Any, run: Any, command: np.ndarray, payload: Any) -> Any:
    """Every joint limit, the torques and the program checker on the program built from ``command``."""
    from pipeline.programs.export import make_program
    from pipeline.programs.rundir import RunData

    trial = RunData(robot=run.robot, t=run.t, period=run.period, command=command, source="cmd",
                    rig=run.rig, scenario=run.scenario, name=run.name, payload=payload)
    try:
        _, _, check = make_program(trial)
    except WorkbenchError as exc:
        raise CommandRefused(f"learning: the new command cannot become a program ({exc}); nothing written") from None
    if not check.passed:
        raise CommandRefused(f"learning: the new command is refused, nothing written: {check.violation}")
    return check


def _joint_metrics(robot: Any, t: np.ndarray, command: np.ndarray, period: float, ideal_joints: dict) -> Any:
    from pipeline.evaluation.metrics import joint_metrics
    from pipeline.kinematics.imu import joint_derivatives

    velocity, acceleration = joint_derivatives(command, period)
    return joint_metrics(
        t, command, velocity, acceleration, np.asarray(robot.q_min), np.asarray(robot.q_max),
        np.asarray(robot.v_max), np.asarray(robot.a_max), tuple(robot.joint_names),
        np.array([float(ideal_joints.get("min_manipulability", 1.0))]),
        np.array([[float(ideal_joints.get("max_position_error", 0.0)), 0.0, 0.0]]),
        np.array([float(ideal_joints.get("max_orientation_error", 0.0))]), 0,
    )


def _write_table(path: Path, header: list[str], columns: list[np.ndarray]) -> None:
    """A run-folder CSV by the run's own writer (:func:`pipeline.storage.csvwrite.write_csv`: every float64 as its
    shortest text that reads back exactly, never NaN)."""
    from pipeline.storage.csvwrite import write_csv

    with path.open("wb") as handle:
        write_csv(handle, header, [np.asarray(block, dtype=float) for block in columns])


def _dq(q: np.ndarray, period: float) -> np.ndarray:
    """(q_{k+1} − q_k)/T as in joints.csv, the last row repeating the one before."""
    dq = np.empty_like(q)
    dq[:-1] = np.diff(q, axis=0) / period
    dq[-1] = dq[-2]
    return dq


def iterate(
    run_dir: str | os.PathLike[str],
    measured: str | os.PathLike[str] | MeasuredLog,
    out_dir: str | os.PathLike[str] | None,
    *,
    rig_file: str | os.PathLike[str] | None = None,
    learning_model: TrackingModel | None = None,
    offset: float | None = None,
    measured_format: LogFormat = "auto",
    uncertainty: Uncertainty | None = None,
    gain: float = 1.0,
    identify_from_run: bool = True,
    friction: FrictionAware | None = DEFAULT_FRICTION,
    safeguard: bool = False,
    imu: str | os.PathLike[str] | Any | None = None,
) -> Iteration:
    """One iteration (see the module docstring). ``out_dir`` None: compute and check, write nothing.

    ``rig_file``: the rig.json of ``workbench identify`` (the plant model P̂ and, unless ``learning_model`` is
    given, L = its inverse); default: the run's own model. ``offset`` (s, log time = run time + offset): the
    known clock offset of a log on the run's clock; None: estimated by cross-correlation.
    ``identify_from_run``: on the first iteration without ``rig_file``, fit the tracking model to the played
    command and the measured joints (:func:`identified_from_run`) and keep it for the next iterations (report.json
    ``loop.tracking``); False: the run's own model. ``friction``: the friction-aware step's settings
    (:mod:`pipeline.rig.learning.friction`); None: the linear step u + L·e alone. ``safeguard`` (off by default,
    see :mod:`pipeline.rig.learning.safeguard` for why): a joint whose error grew since the play before goes
    halfway back (needs DIR to be written by ``iterate``, whose ``cp_*`` is the command played before).
    ``imu``: a trusted reference IMU's recording (a path in a ``sensor-test`` format, or a Recording) whose error
    against the reference is learned instead of the encoders' above 0.1 Hz (:mod:`pipeline.rig.learning.imu_error`);
    the verdict stays on ``meas_*`` (the encoders' IMU), the recording's own NRMSE is in the entry.
    """
    from pipeline.files.params import params_from_dict
    from pipeline.kinematics.robots import load_robot
    from pipeline.programs.rundir import IMU_CHANNELS, load_run, run_header, table_columns
    from pipeline.rig.basis import measured_basis
    from pipeline.rig.precompensation import gain_warnings
    from pipeline.runner import robot_limit_sources

    started = time.perf_counter()
    folder = Path(run_dir)
    # everything report.json, the imu table's header and the small files can refuse, before the run's tables are
    # read (issue 23: an hour-long run is ~1.4 GB of CSV)
    header = run_header(folder)
    report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    params = params_from_dict(report["params"])
    imu_table = header.table("imu")
    if not imu_table.is_file() or not all(f"ref_{c}" in table_columns(imu_table) for c in IMU_CHANNELS):
        raise InputError(f"--run: {folder}/imu.csv has no ref_* columns; rerun `workbench run`")
    robot = load_robot(header.robot, params.robot.sensor_mount_xyz, params.robot.sensor_mount_rpy)
    names = tuple(robot.joint_names)
    from_rig_file = None if rig_file is None else _model_from_rig_file(rig_file, header.robot)
    log = measured if isinstance(measured, MeasuredLog) else read_measured(measured, names, header.robot,
                                                                              measured_format)
    run = load_run(folder, with_imu=True)
    if run.reference_imu is None:
        raise InputError(f"--run: {folder}/imu.csv has no ref_* columns; rerun `workbench run`")
    ideal = run.ideal if run.ideal is not None else run.command
    played = run.command
    target = run.predicted if run.predicted is not None else played
    aligned = align(run.t, target, log.t, log.q, run.period, offset, fill=ideal)
    earlier = report.get("loop", {}).get("tracking")
    if from_rig_file is not None:
        plant, model_name = from_rig_file
    elif isinstance(earlier, dict):
        plant = TrackingModel(float(earlier["delay_s"]), tuple(earlier["natural_frequency_hz"]),
                              tuple(earlier["damping"]))
        model_name = str(report["loop"].get("plant_model", "the loop's model"))
    else:
        fallback, fallback_name = run_model(params, run.robot)
        if identify_from_run:
            plant, model_name = identified_from_run(run.t, played, aligned.measured, fallback, fallback_name)
        else:
            plant, model_name = fallback, fallback_name
    learning = plant if learning_model is None else learning_model
    feedforward = run.feedforward if run.feedforward is not None else played
    reference = np.asarray(run.reference_imu)
    measured_imu = _imu(robot, run.t, aligned.measured, run.period)
    learned_from, from_imu = aligned.measured, None
    if imu is not None:
        from pipeline.rig.learning.imu_error import imu_joint_error, load_imu_recording

        recording = load_imu_recording(imu) if isinstance(imu, str | os.PathLike) else imu
        from_imu = imu_joint_error(robot, run.t, run.period, aligned.measured, ideal,
                                   _imu(robot, run.t, ideal, run.period), recording, params.mode, measured_imu)
        learned_from = ideal - from_imu.error  # the joints as the IMU sees them: learn() reads ideal − this
    update = learn(ideal, played, learned_from, run.period, learning, plant, names, feedforward=feedforward,
                   max_cutoff_hz=params.rig.precompensation_cutoff, uncertainty=uncertainty, gain=gain,
                   friction=friction, response_from=aligned.measured)
    previous = _previous_play(header.table("joints"), names) if safeguard else None
    back = None if previous is None else step_back(ideal, played, aligned.measured, previous["command"],
                                                   previous["measured"], update.command, run.period)
    if back is not None and back.joints:
        update = dataclasses.replace(update, command=back.command,
                                     update_rms=np.sqrt(np.mean((back.command - played) ** 2, axis=0)))
    check = _check_command(robot, run, update.command, run.payload if run.payload is not None else
                           params.rig.payload)

    rate = 1.0 / run.period
    # the next play as the model sees it: what the arm did plus the model's response to the change of command (a
    # repeatable disturbance stays in it; P̂·u_{k+1} alone would drop it); with the friction-aware step the model's
    # reversal error moves with the command: d + P̂_f(u_{k+1})
    predicted_next = aligned.measured + (simulate_tracking(plant, update.command, run.period)
                                         - simulate_tracking(plant, played, run.period))
    if update.friction is not None:  # per joint: the tracking model is one filter per joint
        solved = [j for j in range(len(names)) if back is None or j not in back.joints]
        predicted_next[:, solved] = update.friction.predicted[:, solved]
    predicted_imu_next = _imu(robot, run.t, predicted_next, run.period)
    ideal_imu = _imu(robot, run.t, ideal, run.period)
    channels, spectra = signal_metrics(reference, measured_imu, rate, params.metrics)
    joints = _joint_metrics(robot, run.t, update.command, run.period, report.get("metrics", {}).get("joints", {}))
    history = list(report.get("loop", {}).get("iterations", []))
    iteration = len(history)
    warnings = gain_warnings("learning", list(zip(update.check.learning_gain, update.check.learning_gain_frequency_hz,
                                                  strict=True)), names, params.thresholds.max_command_gain)
    departure = model_departure(history[-1].get("predicted_next") if history else None, channels,
                                MODE_CHANNELS[params.mode])
    warnings += departure_warnings(departure, friction is not None)
    judged = verdict(params.mode, channels, joints, params.thresholds, params.metrics, (), tuple(warnings),
                     limit_sources=robot_limit_sources(robot))
    metrics = MetricsResult(params.mode, channels, spectra, joints, judged)
    predicted_channels, _ = signal_metrics(reference, predicted_imu_next, rate, params.metrics)
    log_name = Path(log.path).name
    entry = {
        "iteration": iteration,
        "run": folder.name,
        "measured": log_name,
        "measured_format": log.format,
        "offset_s": aligned.offset,
        "offset_estimated": aligned.estimated,
        "offset_correlation": aligned.peak_correlation,
        "uncovered_samples": aligned.uncovered,
        "channels": _channel_entry(metrics),
        "joint_rms_error_rad": update.error_rms.tolist(),
        "update_rms_rad": update.update_rms.tolist(),
        "q_cutoff_hz": update.check.cutoff_hz,
        "convergence": update.check.to_dict(),
        "learning_model": model_name if learning_model is None else "given by the caller",
        "learning_step": _step_entry(update),
        "stepped_back": _step_back_entry(back),
        "predicted_next": {name: predicted_channels[name].nrmse for name in MODE_CHANNELS[params.mode]},
        "model_departure": departure,
        "verdict_passed": judged.passed,
        "error_signal": "encoders" if from_imu is None else _imu_entry(from_imu, reference, rate, params),
    }
    history.append(entry)
    out_report = dict(report)
    out_report["verdict"] = dataclasses.asdict(judged)
    out_report["metrics"] = metrics.to_dict()
    out_report["verdict_basis"] = measured_basis(log_name, log.format, iteration, aligned.offset, aligned.estimated)
    out_report["loop"] = {
        "iterations": history,
        "plant_model": model_name,
        "tracking": {"delay_s": plant.delay, "natural_frequency_hz": list(plant.natural_frequency),
                     "damping": list(plant.damping)},
        "command_check": {"passed": check.passed, "peak_torque_nm": list(check.peak_torque),
                          "torque_limit_nm": list(check.torque_limit), "speed_ratio": list(check.speed_ratio),
                          "acceleration_ratio": list(check.acceleration_ratio)},
        "columns": {
            "cmd_": "the next command (learned), to play",
            "qa_": "the model's prediction of the next play: qm_ + P̂_f(next cmd_) − P̂_f(played cmd_), P̂_f = the "
                   "tracking model with the reversal error fitted on this play (P̂ alone with the linear step)",
            "qm_": "the joints measured while the previous command (the source run's cmd_) was played, aligned",
            "ff_": "the model's command of the first run: the learned part of cmd_ is cmd_ − ff_",
            "cp_": "the command played (the source run's cmd_), whose measurement is qm_",
            "meas_": "the virtual IMU of qm_: what the arm gave (the verdict is judged on it)",
            "rig_": "the virtual IMU of qa_: the model's prediction of the IMU of the next play",
        },
    }
    result = Iteration(
        t=run.t, ideal=np.asarray(ideal), played=np.asarray(played), feedforward=np.asarray(feedforward),
        alignment=aligned, update=update,
        predicted_next=predicted_next, reference=reference, measured_imu=measured_imu,
        predicted_imu_next=predicted_imu_next, ideal_imu=ideal_imu, metrics=metrics, entry=entry,
        report=out_report, seconds=0.0,
    )
    if out_dir is not None:
        write_iteration(result, names, out_dir)
    return dataclasses.replace(result, seconds=time.perf_counter() - started)


def write_iteration(result: Iteration, joint_names: tuple[str, ...], out_dir: str | os.PathLike[str]) -> Path:
    """DIR2 written whole in a temporary sibling folder, then renamed onto ``out_dir`` (an earlier run folder
    there is replaced only once the new one is complete; anything else there is refused)."""
    from pipeline.storage.atomic import atomic_folder
    from pipeline.storage.jsonsafe import json_safe
    from pipeline.storage.manifest import manifest_of

    target = Path(out_dir)
    if target.exists() and (not target.is_dir() or (any(target.iterdir()) and not (target / "report.json").is_file())):
        raise InputError(f"--out: {target} exists and is not a run folder; choose a new folder")
    period = float(result.t[1] - result.t[0])
    joint_header = ["t", *(f"{p}{n}" for p in ("q_", "dq_", "cmd_", "qa_", "qm_", "ff_", "cp_") for n in joint_names)]
    joint_columns = [result.t, result.ideal, _dq(result.ideal, period), result.update.command,
                     result.predicted_next, result.alignment.measured, result.feedforward, result.played]
    imu_header = ["t", *(f"{p}{c}" for p in ("ref_", "rep_", "rig_", "meas_") for c in CHANNELS)]
    imu_columns = [result.t, result.reference, result.ideal_imu, result.predicted_imu_next, result.measured_imu]
    report = dict(result.report)
    report["files"] = {key: str((target / name).resolve()) for key, name in
                       (("joints", "joints.csv"), ("imu", "imu.csv"), ("report", "report.json"))}
    # the run folder's one mechanism (issue 21, H2): built in a sibling folder, swapped in whole, with a manifest
    with atomic_folder(target, keep_others=False) as staging:
        _write_table(staging / "joints.csv", joint_header, joint_columns)
        _write_table(staging / "imu.csv", imu_header, imu_columns)
        report["manifest"] = manifest_of(staging, ["joints.csv", "imu.csv"])
        (staging / "report.json").write_text(json.dumps(json_safe(report), indent=2, allow_nan=False) + "\n",
                                             encoding="utf-8")
    return target
