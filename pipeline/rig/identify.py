"""Identify the rig's tracking model from a commanded and a measured joint log (issue 9, item 5).

The model is the one forward model of :mod:`pipeline.rig.tracking` (transport delay τ shared by all joints,
per-joint second-order lag ω_j²/(s² + 2ζ_jω_j s + ω_j²) with a zero-order hold at the command period).  Its
parameters minimise the sum over joints of the squared output error between the measured joints and
``simulate_tracking(model, commanded, period)``, each joint weighted by 1/variance of its measured motion so
that every joint counts alike:

1. start value of τ: the lag of the cross-correlation peak between the differenced command and measurement
   (latency = τ + the lag's group delay), less the group delay 2ζ/ω of a 10-Hz, ζ = 0.7 lag;
2. bounded least squares of all parameters (trust-region reflective; forward differences in three
   evaluations, since joint j's residual depends on τ, f_j, ζ_j only) from that start; if the fit is poor
   (VAF below ~99 %), also from ±8 ms around it, keeping the best (the output error is not convex in τ).

Fit quality (:mod:`pipeline.rig.fit_quality`): the **latency** τ + 2ζ_j/ω_j + T/2 per joint with its uncertainty
is the identified quantity (the dead time τ is a parameter of the fitted model: delay and lag trade off, only
their sum is pinned down); the **IMU-band fit** (NRMSE 0.2–10 Hz per channel of the forward kinematics of the
model's prediction against that of the measured joints) says how the model does where the sensor feels it, when
the robot is known. Variance accounted for, VAF_j = 100 % · (1 − var(measured_j − predicted_j) / var(measured_j)),
is reported too; it is 99.9 % even for a model whose IMU error is 30 %, so it is not the fit figure.
Logs are CSV ``t,q_<joint>`` (s, rad, URDF convention); the measured log is linearly interpolated onto the
command's time grid over their common time span (both on one clock).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import optimize, signal
from threadpoolctl import threadpool_limits

from pipeline.errors import InputError, WorkbenchError
from pipeline.kinematics.robots import Robot
from pipeline.rig import fit_quality
from pipeline.rig.reversal import ReversalFit, fit_reversal, reversal_error
from pipeline.rig.tracking import TrackingModel, model_latency, simulate_tracking
from pipeline.storage.atomic import atomic_write_text
from pipeline.utf8 import first_bad_byte

MIN_SAMPLES = 500  # a fit on fewer common samples (1 s at 2 ms) is refused
F_BOUNDS = (0.1, 200.0)  # Hz
ZETA_BOUNDS = (0.05, 5.0)
DELAY_BOUNDS = (0.0, 0.5)  # s
START_SHIFTS = (-0.008, 0.008)  # s, further start delays tried around the cross-correlation estimate ...
RETRY_COST = 0.01  # ... when the mean squared normalised residual exceeds this (VAF below ~99 %)


@dataclass(frozen=True)
class JointLog:
    """A joint log: time (s), joint angles (rad) and the joint column names (``q_<joint>``)."""

    t: np.ndarray
    q: np.ndarray
    columns: tuple[str, ...]


@dataclass(frozen=True)
class Identification:
    """The identified model, its fit quality per joint and the data it was fitted on."""

    model: TrackingModel
    period: float  # s, command period
    columns: tuple[str, ...]
    vaf: np.ndarray  # % per joint
    residual_rms: np.ndarray  # rad per joint
    residual_peak: np.ndarray  # rad per joint
    t: np.ndarray  # s, the common time grid of the fit
    residual: np.ndarray  # (M, n) rad, measured - predicted
    latency: fit_quality.LatencyEstimate | None = None  # the identified quantity (s per joint)
    imu_nrmse: dict[str, float | None] | None = None  # fit in the IMU band per channel (None: robot not known)
    robot: str | None = None
    reversal: ReversalFit | None = None  # friction at reversals (kept joints only; see pipeline/rig/reversal.py)
    imu_nrmse_reversal: dict[str, float | None] | None = None  # the same fit with the reversal model added


MAX_JOINT_ANGLE = 100.0  # rad: no joint turns 16 times; a larger value is a corrupt cell (1e308, a stamp)
MAX_TIME_STAMP = 1e12  # s: epoch seconds fit (1.7e9); a larger value is a corrupt cell


def read_joint_log(path: str | Path, role: str) -> JointLog:
    """Read a ``t,q_<joint>`` CSV; InputError naming the file, line and column and the fix for anything unusable:
    binary or non-UTF-8 content, a non-numeric, non-finite or absurd value (|q| > 100 rad), a time that does not
    increase, a time span beyond the controller-step budget (checked before any grid over it is built)."""
    from pipeline.limits import MAX_CONTROLLER_STEPS, MAX_CSV_LINE_CHARS, MAX_INPUT_SAMPLES, excerpt
    from pipeline.storage.numbers import first_bad_row

    file = Path(path)
    if not file.is_file():
        raise InputError(f"--{role}: file {file} not found; give a CSV with columns t,q_<joint>...")
    try:
        with file.open(encoding="utf-8-sig") as handle:  # a spreadsheet's BOM is accepted
            header = [name.strip() for name in handle.readline(MAX_CSV_LINE_CHARS).strip().split(",")]
    except UnicodeDecodeError as exc:  # its position is inside the decoder's buffer: find the file's own
        raise InputError(f"--{role}: {file.name}: {_bad_byte(file, exc)} is not UTF-8 text; give a CSV text "
                         "file") from None
    if not header or header[0] != "t":
        raise InputError(f"--{role}: {file.name} must start with a header 't,q_<joint>,...'; got "
                         f"{excerpt(','.join(header[:3]))}")
    wanted = [i for i, name in enumerate(header) if name.startswith("q_")]
    if not wanted:
        raise InputError(f"--{role}: {file.name} has no q_<joint> columns; name the joint columns q_<joint>")
    if file.stat().st_size > 200 * MAX_INPUT_SAMPLES:
        raise InputError(f"--{role}: {file.name} is larger than {200 * MAX_INPUT_SAMPLES:,} bytes, above the memory "
                         "budget; cut the log")
    try:
        table = np.loadtxt(file, delimiter=",", skiprows=1, usecols=[0, *wanted], ndmin=2, encoding="utf-8-sig",
                           max_rows=MAX_INPUT_SAMPLES + 1)
    except (ValueError, UnicodeDecodeError, IndexError) as exc:
        line = getattr(exc, "lineno", None)
        where = f"line {line}" if line else "a row"
        if isinstance(exc, UnicodeDecodeError):
            raise InputError(f"--{role}: {file.name}: {_bad_byte(file, exc)} is not UTF-8 text; give a CSV text "
                             "file") from None
        raise InputError(f"--{role}: {file.name}: {where} has a non-numeric or missing value "
                         f"({excerpt(str(exc).splitlines()[0] if str(exc) else type(exc).__name__, 60)}); "
                         "fix the row") from None
    if table.shape[0] > MAX_INPUT_SAMPLES:
        raise InputError(f"--{role}: {file.name} has more than {MAX_INPUT_SAMPLES:,} rows, above the memory budget; "
                         "cut the log")
    limits = np.array([MAX_TIME_STAMP] + [MAX_JOINT_ANGLE] * len(wanted))
    bad = first_bad_row(table, limits)
    if bad is not None:
        row, column = bad
        name = header[([0, *wanted])[column]]
        what = "time (s)" if column == 0 else "joint angle (rad, |q| ≤ 100)"
        raise InputError(f"--{role}: {file.name}: line {row + 2}, column {name!r}: "
                         f"{excerpt(repr(float(table[row, column])), 24)} is not a finite {what}; fix the row")
    if table.shape[0] < 2:
        raise InputError(f"--{role}: {file.name} needs at least two rows of finite numbers")
    if not np.all(np.isfinite(table)):
        row, column = (int(v[0]) for v in np.nonzero(~np.isfinite(table)))
        name = header[[0, *wanted][column]]
        raise InputError(f"--{role}: {file.name} line {row + 2} field {name} is not a finite number; fix the row")
    t = table[:, 0]
    if np.any(np.diff(t) <= 0.0):
        row = int(np.flatnonzero(np.diff(t) <= 0.0)[0]) + 3
        raise InputError(f"--{role}: {file.name} time t must increase strictly (row {row}); sort or fix the log")
    period = float(np.median(np.diff(t)))
    steps = (t[-1] - t[0]) / period
    if not math.isfinite(steps) or steps > MAX_CONTROLLER_STEPS:
        raise InputError(f"--{role}: {file.name} spans {t[-1] - t[0]:.6g} s at its median period {period:.3g} s, "
                         f"{steps:.3g} steps, above the memory budget of {MAX_CONTROLLER_STEPS:,}; a time gap or a "
                         "wrong unit — cut the log or fix its t column")
    return JointLog(t=t, q=table[:, 1:], columns=tuple(header[i] for i in wanted))


def _bad_byte(file: Path, error: UnicodeDecodeError) -> str:
    """'byte N (line L)' of the file's first non-UTF-8 byte (a decoding error's own position is in its buffer)."""
    offset, line = first_bad_byte(file) or (error.start, 0)
    return f"byte {offset} (line {line})"


def _uniform_command(log: JointLog) -> tuple[np.ndarray, np.ndarray, float]:
    """The command on a uniform grid at its median period (resampled linearly if its time base jitters)."""
    period = float(np.median(np.diff(log.t)))
    if np.allclose(np.diff(log.t), period, rtol=1e-3, atol=1e-7):
        return log.t, log.q, period
    t = log.t[0] + period * np.arange(int(math.floor((log.t[-1] - log.t[0]) / period + 1e-9)) + 1)
    return t, np.column_stack([np.interp(t, log.t, column) for column in log.q.T]), period


def _align(commanded: JointLog, measured: JointLog) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """Command on its grid, measurement interpolated onto it, and the mask of the common time span."""
    if commanded.columns != measured.columns:
        raise InputError(
            f"--measured: joint columns {list(measured.columns)} differ from the commanded "
            f"{list(commanded.columns)}; both logs need the same q_<joint> columns in the same order"
        )
    t, command, period = _uniform_command(commanded)
    inside = (t >= measured.t[0]) & (t <= measured.t[-1])
    if inside.sum() < MIN_SAMPLES:
        raise InputError(
            f"--measured: the logs overlap on {int(inside.sum())} command samples, fewer than {MIN_SAMPLES}; "
            "record both on one clock over the whole excitation"
        )
    measured_on_grid = np.column_stack([np.interp(t, measured.t, column) for column in measured.q.T])
    return t, command, measured_on_grid, period, inside


def _simulate_joint(command: np.ndarray, delay: float, f: float, zeta: float, period: float) -> np.ndarray:
    model = TrackingModel(delay=delay, natural_frequency=(f,), damping=(zeta,))
    return simulate_tracking(model, command[:, None], period)[:, 0]


def _start_delay(command: np.ndarray, measured: np.ndarray, inside: np.ndarray, period: float) -> float:
    """Cross-correlation latency of the differenced signals, less the group delay of a 10-Hz, ζ 0.7 lag."""
    lags = []
    for j in range(command.shape[1]):
        a = np.diff(command[inside, j])
        b = np.diff(measured[inside, j])
        if np.std(a) == 0.0 or np.std(b) == 0.0:
            continue
        correlation = signal.correlate(b - b.mean(), a - a.mean(), mode="full", method="fft")
        shifts = signal.correlation_lags(b.size, a.size, mode="full")
        usable = (shifts >= 0) & (shifts * period <= DELAY_BOUNDS[1])
        lags.append(shifts[usable][np.argmax(correlation[usable])] * period)
    if not lags:
        raise InputError("--commanded: no joint moves in the command; record an excitation run")
    return max(0.0, float(np.median(lags)) - 2.0 * 0.7 / (2.0 * math.pi * 10.0))


def _fit_from(
    command: np.ndarray, measured: np.ndarray, inside: np.ndarray, period: float, delay: float
) -> optimize.OptimizeResult:
    """Least squares of all parameters from one start delay (and 10 Hz, ζ 0.7 on every joint).

    Parameters p = (τ, f_1, ζ_1, …, f_n, ζ_n); the residual of joint j depends on τ, f_j, ζ_j only, so the
    Jacobian's sparsity lets finite differences perturb all f_j (or all ζ_j) in one evaluation.
    """
    n = command.shape[1]
    scale = np.array([max(np.std(measured[inside, j]), 1e-12) for j in range(n)])
    samples = int(inside.sum())

    def residual(p: np.ndarray) -> np.ndarray:
        model = TrackingModel(delay=float(p[0]), natural_frequency=tuple(p[1::2]), damping=tuple(p[2::2]))
        predicted = simulate_tracking(model, command, period)
        return ((measured[inside] - predicted[inside]) / scale).T.ravel()  # joint by joint

    lower = np.array([DELAY_BOUNDS[0], *[F_BOUNDS[0], ZETA_BOUNDS[0]] * n])
    upper = np.array([DELAY_BOUNDS[1], *[F_BOUNDS[1], ZETA_BOUNDS[1]] * n])
    steps = np.array([1e-5, *[1e-3, 1e-4] * n])  # forward-difference steps: s, relative Hz, damping

    def jacobian(p: np.ndarray) -> np.ndarray:
        """Forward differences in three evaluations: τ; all f_j at once; all ζ_j at once (each joint's rows)."""
        base = residual(p)
        columns = np.zeros((base.size, p.size))
        for group in (np.array([0]), np.arange(1, p.size, 2), np.arange(2, p.size, 2)):
            step = steps[group] * (p[group] if group[0] != 0 else 1.0)
            moved = p.copy()
            moved[group] = np.where(p[group] + step <= upper[group], p[group] + step, p[group] - step)
            delta = moved[group] - p[group]
            change = residual(moved) - base
            if group[0] == 0:
                columns[:, 0] = change / delta[0]
            else:
                for k, index in enumerate(group):
                    rows = slice(k * samples, (k + 1) * samples)
                    columns[rows, index] = change[rows] / delta[k]
        return columns

    x0 = np.array([delay, *[10.0, 0.7] * n])
    return optimize.least_squares(
        residual,
        x0,
        jac=jacobian,
        bounds=(lower, upper),
        x_scale=[1e-3, *[1.0, 0.1] * n],
        xtol=1e-10,
        tr_solver="exact",
    )


def identify(commanded: JointLog, measured: JointLog, robot: Robot | None = None) -> Identification:
    """Fit delay and per-joint natural frequency and damping (see the module docstring); ``robot`` (or the
    robot whose joint names the logs carry, when only one does) for the fit in the IMU band.

    Runs with one BLAS thread: the fit is thousands of 3×3 matrix exponentials (the lag's ZOH discretisation)
    and small SVDs, which multi-threaded BLAS makes ~30× slower on a loaded machine (measured: expm of a 3×3
    matrix 4 ms instead of 60 µs at a load average of 10 on 2 cores).
    """
    with threadpool_limits(limits=1):
        return _identify(commanded, measured, robot if robot is not None else robot_of(commanded.columns))


def robot_of(columns: tuple[str, ...]) -> Robot | None:
    """The one robot whose joint names are ``q_<name>`` of ``columns`` (None when none or several match)."""
    from pipeline.kinematics.robots import load_robot, robot_names

    matches = []
    for name in robot_names():
        try:
            candidate = load_robot(name)
        except WorkbenchError:
            continue
        if tuple(f"q_{joint}" for joint in candidate.joint_names) == tuple(columns):
            matches.append(candidate)
    return matches[0] if len(matches) == 1 else None


def _identify(commanded: JointLog, measured: JointLog, robot: Robot | None) -> Identification:
    t, command, measured_grid, period, inside = _align(commanded, measured)
    start = _start_delay(command, measured_grid, inside, period)
    best = _fit_from(command, measured_grid, inside, period, start)
    if 2.0 * best.cost / best.fun.size > RETRY_COST:  # a poor fit: try start delays around the estimate too
        for shift in START_SHIFTS:
            fit = _fit_from(command, measured_grid, inside, period, max(0.0, start + shift))
            best = fit if fit.cost < best.cost else best
    p = best.x
    n = command.shape[1]
    model = TrackingModel(
        delay=float(p[0]),
        natural_frequency=tuple(float(v) for v in p[1::2]),
        damping=tuple(float(v) for v in p[2::2]),
    )
    predicted = simulate_tracking(model, command, period)
    residual = (measured_grid - predicted)[inside]
    variance = np.var(measured_grid[inside], axis=0)
    vaf = 100.0 * (1.0 - np.var(residual, axis=0) / np.where(variance > 0.0, variance, np.inf))
    assert vaf.shape == (n,)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(residual)) and np.all(np.isfinite(vaf))):
        raise InputError("--measured: the fit gives non-finite values (the logs hold values the model cannot follow);"
                         " check both logs for corrupt rows")
    statistical = fit_quality.statistical_latency_sigma(best.jac, best.fun, n, int(inside.sum()), p)
    measured_latency, measured_sigma = fit_quality.measured_latency(command[inside], measured_grid[inside], period)
    latency = fit_quality.combine(model_latency(model, period), statistical, measured_latency, measured_sigma)
    reversal = fit_reversal(measured_grid - predicted, predicted, period, inside)
    with_reversal = predicted + reversal_error(reversal.model, predicted, period) if reversal.any else predicted
    imu_nrmse = imu_nrmse_reversal = None
    if robot is not None and robot.model.nv == n:
        imu_nrmse = fit_quality.imu_band_fit(robot, t[inside], predicted[inside], measured_grid[inside], period)
        if reversal.any:
            imu_nrmse_reversal = fit_quality.imu_band_fit(robot, t[inside], with_reversal[inside],
                                                          measured_grid[inside], period)
    return Identification(
        model=model,
        period=period,
        columns=commanded.columns,
        vaf=vaf,
        residual_rms=np.sqrt(np.mean(residual**2, axis=0)),
        residual_peak=np.abs(residual).max(axis=0),
        t=t[inside],
        residual=residual,
        latency=latency,
        imu_nrmse=imu_nrmse,
        robot=None if robot is None else robot.spec.name,
        reversal=reversal,
        imu_nrmse_reversal=imu_nrmse_reversal,
    )


def summary_lines(result: Identification) -> list[str]:
    """What ``workbench identify`` prints: latency ± uncertainty per joint (the identified quantity), the fitted
    model's parameters (dead time named as one), the fit in the IMU band, VAF last."""
    lines = [f"command period {1000 * result.period:g} ms; latency = dead time + lag (the identified quantity, "
             "± ≈ 2σ), model parameters:"]
    latency = result.latency
    for j, column in enumerate(result.columns):
        head = f"{column[2:]:20s}"
        if latency is not None:
            head += f" latency {1000 * latency.model[j]:6.2f} ± {1000 * latency.uncertainty[j]:4.2f} ms"
        lines.append(f"{head}; natural frequency {result.model.natural_frequency[j]:7.3f} Hz, damping "
                     f"{result.model.damping[j]:6.3f}, VAF {result.vaf[j]:7.3f} %")
    lines.append(f"dead time (delay) {1000 * result.model.delay:.2f} ms: a parameter of the fitted model, not a "
                 "measurement (delay and lag trade off; only the latency is identified)")
    if result.imu_nrmse is None:
        lines.append("fit in the IMU band: not computed (give --robot: the logs' joint names match no single robot)")
    else:
        lines.append(f"fit in the IMU band ({result.robot}; FK of the model vs of the measured joints, NRMSE "
                     f"0.2–10 Hz, no time shift): {_percents(result.imu_nrmse)}")
    reversal = result.reversal
    if reversal is None or not reversal.any:
        lines.append("friction at reversals: not seen (no slow reversals in the excitation, or < 5 % of the "
                     "residual); rig.json has no reversal-error model")
    else:
        kept = [f"{result.columns[j][2:]} {1000 * reversal.model.peak_error[j]:.3f} mrad at "
                f"{reversal.model.frequency[j]:.1f} Hz ({100 * reversal.reduction[j]:.0f} % of the residual)"
                for j in range(len(result.columns)) if reversal.kept[j]]
        lines.append("friction at reversals (peak joint error per reversal): " + "; ".join(kept))
        if result.imu_nrmse_reversal is not None:
            lines.append(f"fit in the IMU band with the reversal model: {_percents(result.imu_nrmse_reversal)}")
    return lines


def _percents(values: dict[str, float | None]) -> str:
    return ", ".join(f"{k} —" if v is None else f"{k} {100 * v:.2f} %" for k, v in values.items())


def rig_block(result: Identification) -> dict:
    """The parameter set's rig section: ``{"rig": {"model": "second_order", "delay", "natural_frequency", ...}}``."""
    block = {
        "model": "second_order",
        "delay": result.model.delay,
        "natural_frequency": list(result.model.natural_frequency),
        "damping": list(result.model.damping),
    }
    if result.reversal is not None and result.reversal.any:  # friction showed at the excitation's reversals
        block["reversal_error"] = list(result.reversal.model.amplitude)
        block["reversal_frequency"] = list(result.reversal.model.frequency)
    return {"rig": block}


def fit_report(result: Identification, commanded: str, measured: str, max_points: int = 2000) -> dict:
    """The sidecar rig.fit.json: fit quality per joint and the residuals (decimated to ``max_points``)."""
    step = max(1, int(math.ceil(result.t.size / max_points)))
    return {
        "commanded": commanded,
        "measured": measured,
        "period": result.period,
        "samples": int(result.t.size),
        "joints": [name[2:] for name in result.columns],
        "latency_ms": _ms(result.latency.model) if result.latency else None,
        "latency_uncertainty_ms": _ms(result.latency.uncertainty) if result.latency else None,
        "latency_measured_ms": _ms(result.latency.measured) if result.latency else None,
        "latency_note": ("latency = dead time + lag = delay + 2·damping/(2π·natural_frequency) + period/2, the "
                         "identified quantity (± ≈ 2σ: fit spread, a model-free measurement (cross-correlation "
                         "band-passed to 0.2–2 Hz) and the gap between them); 'delay' is the dead time of the "
                         "fitted model, a model parameter: delay and lag trade off"),
        "dead_time_ms": 1000.0 * result.model.delay,
        "robot": result.robot,
        "imu_band_nrmse_percent": None if result.imu_nrmse is None else {
            name: None if value is None else round(100.0 * value, 4) for name, value in result.imu_nrmse.items()},
        "reversal": None if result.reversal is None else {
            "note": "friction at velocity reversals, equivalent model of pipeline/rig/reversal.py (kept where it "
                    "removes ≥ 5 % of the linear model's residual variance)",
            "peak_error_rad": result.reversal.model.peak_error.tolist(),
            "frequency_hz": list(result.reversal.model.frequency),
            "residual_variance_removed": result.reversal.reduction.round(4).tolist(),
            "kept": result.reversal.kept.tolist(),
        },
        "imu_band_nrmse_percent_with_reversal": None if result.imu_nrmse_reversal is None else {
            name: None if value is None else round(100.0 * value, 4)
            for name, value in result.imu_nrmse_reversal.items()},
        "vaf_percent": result.vaf.round(3).tolist(),
        "residual_rms_rad": result.residual_rms.tolist(),
        "residual_peak_rad": result.residual_peak.tolist(),
        "residual": {
            "t": result.t[::step].tolist(),
            "q": {name: result.residual[::step, j].tolist() for j, name in enumerate(result.columns)},
        },
    }


def _ms(values: np.ndarray) -> list[float | None]:
    return [None if not np.isfinite(v) else round(1000.0 * float(v), 4) for v in values]


def write_identification(result: Identification, out: str | Path, commanded: str, measured: str) -> list[Path]:
    """Write ``out`` (the rig block) and its sidecar ``<stem>.fit.json`` atomically; returns both paths."""
    target = Path(out)
    sidecar = target.with_name(f"{target.stem}.fit.json")
    # allow_nan=False: a file of this project never holds bare NaN/Infinity (issue 21, M4)
    atomic_write_text(sidecar, json.dumps(fit_report(result, commanded, measured), indent=1, allow_nan=False) + "\n")
    atomic_write_text(target, json.dumps(rig_block(result), indent=2, allow_nan=False) + "\n")
    return [target, sidecar]
