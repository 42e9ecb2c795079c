"""Judging a run on the rig: the verdict on what the sensor will read there, with no time shift, beside the
ideal one; the latency (cross-correlation, sub-sample) and the shape error left after the best shift, so the
engineer sees whether a run is limited by latency or by shape; joint limits checked on the command actually
sent; torque margins.

:class:`RigResult` is what ``Result.rig`` holds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from scipy import fft

from pipeline.arrays import parabolic_peak_offset
from pipeline.evaluation.metrics import (
    CHANNELS,
    MODE_CHANNELS,
    LimitSources,
    MetricsParams,
    MetricsResult,
    Spectra,
    Thresholds,
    VerticalReproduction,
    signal_metrics,
    verdict,
)
from pipeline.evaluation.zerophase import butterworth, zero_phase
from pipeline.rig.precompensation import gain_warnings, joint_peak_gains
from pipeline.rig.prediction import RigPrediction, SensorReadings
from pipeline.rig.torques import TorqueResult
from pipeline.rig.tracking import TrackingModel

MAX_LATENCY = 0.5
"""s: the cross-correlation looks for the latency within ±this."""
TORQUE_WARNING_RATIO = 0.8
"""Peak torque / limit above which the verdict warns (it fails above 1)."""


@dataclass(frozen=True, eq=False)
class RigResult:
    """The run on the rig: model, command, predicted motion and IMU, torques, on-rig and ideal metrics."""

    model_name: str  # "ideal", "second_order", "robot_default:<robot>"
    model: TrackingModel | None  # None = ideal rig
    source: str  # where the model's numbers come from
    precompensated: bool
    precompensation_cutoff: float  # Hz
    precompensation_gain: float  # largest |C(f)| of the pre-compensator (1 when off)
    command: np.ndarray  # (M, n) rad, what is sent to the robot
    actual: np.ndarray  # (M, n) rad, predicted actual joint angles
    imu: SensorReadings  # predicted sensor readings on the rig
    torques: TorqueResult
    metrics: MetricsResult  # on the rig, no time shift: the verdict that counts
    ideal_metrics: MetricsResult  # the arm moving exactly as commanded
    latency: Mapping[str, float | None]  # s per judged channel, on-rig IMU behind the reference (+ = late)
    ideal_latency: Mapping[str, float | None]  # s per judged channel, ideal IMU behind the reference
    shape_error: Mapping[str, float | None]  # on-rig NRMSE after the best shift (None: channel not judged)

    @property
    def reproduced(self) -> np.ndarray:
        """(M, 6) on-rig [f, ω] in S (read-only, no copy)."""
        return self.imu.readings

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary for report.json (no time series)."""
        model = None if self.model is None else {
            "delay_s": self.model.delay,
            "natural_frequency_hz": list(self.model.natural_frequency),
            "damping": list(self.model.damping),
        }
        judged = MODE_CHANNELS[self.metrics.mode]
        return {
            "model": self.model_name,
            "tracking": model,
            "source": self.source,
            "precompensation": {
                "on": self.precompensated,
                "cutoff_hz": self.precompensation_cutoff,
                "peak_gain": self.precompensation_gain,
            },
            "latency_s": dict(self.latency),
            "ideal_latency_s": dict(self.ideal_latency),
            "shape_error_nrmse": dict(self.shape_error),
            "judged_channels": list(judged),
            "on_rig": {name: asdict(self.metrics.channels[name]) for name in CHANNELS},
            "ideal": {name: asdict(self.ideal_metrics.channels[name]) for name in CHANNELS},
            "on_rig_verdict": asdict(self.metrics.verdict),
            "ideal_verdict": asdict(self.ideal_metrics.verdict),
            "command_joints": asdict(self.metrics.joints),
            "torques": self.torques.to_dict(),
        }


def _band_pass(values: np.ndarray, params: MetricsParams, rate: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth band-pass [band_low_hz, band_hz] (low-pass only when band_low_hz = 0)."""
    nyquist = 0.5 * rate
    high = min(params.band_hz, 0.95 * nyquist)
    if params.band_low_hz > 0:
        sos = butterworth(4, (params.band_low_hz, high), "band", rate)
    else:
        sos = butterworth(4, high, "low", rate)
    return zero_phase(sos, values - np.mean(values))


def _trim(n: int, rate: float, trim: float) -> slice:
    cut = int(round(trim * rate))
    if 2 * cut >= n - 8:
        cut = max(0, (n - 8) // 4)
    return slice(cut, n - cut)


def _band_trimmed(values: np.ndarray, rate: float, params: MetricsParams) -> np.ndarray:
    keep = _trim(values.shape[0], rate, params.trim)
    return _band_pass(np.asarray(values, dtype=float), params, rate)[keep]


def _latency_of(x: np.ndarray, y: np.ndarray, rate: float, max_lag: float, scale: float,
                x_spectrum: np.ndarray | None = None) -> float | None:
    """Cross-correlation latency of two prepared (band-passed, trimmed) signals; None when x does not vary.
    ``x_spectrum``: :func:`_conjugate_spectrum` of ``x``, when the caller has it."""
    if float(np.std(x)) <= 1e-12 * max(1.0, scale) or float(np.std(y)) == 0.0:
        return None
    n = x.shape[0]
    size = fft.next_fast_len(2 * n, real=True)
    if x_spectrum is None:
        x_spectrum = _conjugate_spectrum(x)
    correlation = fft.irfft(x_spectrum * fft.rfft(y, size), size)  # c[k] = Σ x[i] y[i + k]
    lags = min(int(round(max_lag * rate)), n - 2)
    window = np.concatenate([correlation[-lags:], correlation[: lags + 1]])  # lags −L … +L
    best = int(np.argmax(window))
    offset = parabolic_peak_offset(window, best)
    return float((best - lags + offset) / rate)


def _conjugate_spectrum(x: np.ndarray) -> np.ndarray:
    """conj(rfft(x)) zero-padded to the cross-correlation's FFT length (:func:`_latency_of`)."""
    return np.conj(fft.rfft(x, fft.next_fast_len(2 * x.shape[0], real=True)))


@dataclass(frozen=True, eq=False)
class LatencyReference:
    """One judged channel of the reference as the latency search reads it (:func:`prepare_latency`)."""

    band: np.ndarray  # band-passed [band_low_hz, band_hz], trimmed
    spectrum: np.ndarray  # its _conjugate_spectrum
    scale: float  # max |reference| of the channel


def prepare_latency(reference: np.ndarray, rate: float, params: MetricsParams,
                    mode: Literal["accel", "gyro"]) -> dict[str, LatencyReference]:
    """The reference's side of the latency search of the judged channels of ``mode`` (:func:`rig_latencies`),
    computed once: the same operations on the same values, so the latencies are bit-identical."""
    prepared = {}
    for name in MODE_CHANNELS[mode]:
        i = CHANNELS.index(name)
        band = _band_trimmed(reference[:, i], rate, params)
        band.flags.writeable = False
        prepared[name] = LatencyReference(band, _conjugate_spectrum(band), float(np.max(np.abs(reference[:, i]))))
    return prepared


Latencies = tuple[dict[str, float | None], dict[str, float | None], dict[str, float | None]]
"""(on-rig latency, ideal latency, shape error after the shift) per channel, None where not measured."""


def rig_latencies(
    prediction: RigPrediction, reference: np.ndarray, ideal_reproduced: np.ndarray, *,
    mode: Literal["accel", "gyro"], metrics_params: MetricsParams,
    latency_reference: Mapping[str, LatencyReference] | None = None,
    reference_bands: Mapping[str, np.ndarray] | None = None, names: tuple[str, ...] | None = None,
) -> Latencies:
    """Latency and shape error of the judged channels (the others would cost as much again on an hour-long run),
    for :func:`evaluate_rig`. ``latency_reference`` (:func:`prepare_latency`) and ``reference_bands`` (each judged
    channel's reference low-passed at band_hz, as :func:`pipeline.evaluation.metrics.band_limited` gives it): the
    reference's side computed beforehand. ``names``: only these of the judged channels (the others stay None),
    for a caller that measures the channels on several threads."""
    period = float(prediction.t[1] - prediction.t[0])
    rate = 1.0 / period
    rig_reproduced = prediction.reproduced

    def channel(name: str) -> tuple[float | None, float | None, float | None]:
        i = CHANNELS.index(name)
        ref = latency_reference[name] if latency_reference is not None else None
        scale = ref.scale if ref is not None else float(np.max(np.abs(reference[:, i])))
        ref_band = ref.band if ref is not None else _band_trimmed(reference[:, i], rate, metrics_params)
        spectrum = ref.spectrum if ref is not None else None
        delay = _latency_of(ref_band, _band_trimmed(rig_reproduced[:, i], rate, metrics_params), rate, MAX_LATENCY,
                            scale, spectrum)
        ideal_delay = delay if prediction.model is None else _latency_of(
            ref_band, _band_trimmed(ideal_reproduced[:, i], rate, metrics_params), rate, MAX_LATENCY, scale,
            spectrum)
        del ref_band
        shape = None if delay is None else shifted_nrmse(
            reference[:, i], rig_reproduced[:, i], delay, rate, metrics_params,
            None if reference_bands is None else reference_bands[name],
        )
        return delay, ideal_delay, shape

    names = tuple(name for name in MODE_CHANNELS[mode] if names is None or name in names)
    measured = [channel(name) for name in names]
    latency: dict[str, float | None] = dict.fromkeys(CHANNELS)
    ideal_latency: dict[str, float | None] = dict.fromkeys(CHANNELS)
    shape: dict[str, float | None] = dict.fromkeys(CHANNELS)
    for name, (delay, ideal_delay, shape_error) in zip(names, measured, strict=True):
        latency[name], ideal_latency[name], shape[name] = delay, ideal_delay, shape_error
    return latency, ideal_latency, shape


def latency_found(value: float | None, max_lag: float = MAX_LATENCY) -> bool:
    """False when the correlation peak lies at the edge of the ±``max_lag`` search window: the latency was not
    found inside it (a standing-train run has no motion to align), and ``value`` is the search limit, not a
    measurement."""
    return value is not None and abs(value) < max_lag - 1e-9


def latency_text(value: float | None, max_lag: float = MAX_LATENCY) -> str:
    """``12.3 ms``, ``n/a`` (nothing to align), or ``> 500 ms (not found)`` at the search limit (issue 21)."""
    if value is None:
        return "n/a"
    if not latency_found(value, max_lag):
        return f"{'>' if value > 0 else '< −'} {1000 * max_lag:.0f} ms (not found)"
    return f"{1000 * value:.1f} ms"


def estimate_latency(
    reference: np.ndarray, measured: np.ndarray, rate: float, params: MetricsParams, max_lag: float = MAX_LATENCY
) -> float | None:
    """Delay (s, + = ``measured`` late) maximising the cross-correlation of the two 1-D signals band-passed to
    [band_low_hz, band_hz] and trimmed; sub-sample by a parabola through the peak and its neighbours.
    None when the reference does not vary."""
    return _latency_of(
        _band_trimmed(reference, rate, params),
        _band_trimmed(measured, rate, params),
        rate,
        max_lag,
        float(np.max(np.abs(reference))),
    )


def shifted_nrmse(
    reference: np.ndarray, measured: np.ndarray, delay: float, rate: float, params: MetricsParams,
    reference_band: np.ndarray | None = None,
) -> float | None:
    """NRMSE (as the verdict's: both low-passed at band_hz, trimmed, over std of the reference) of ``measured``
    advanced by ``delay`` seconds (linear interpolation). ``reference_band``: the reference low-passed so, when
    the caller has it."""
    from pipeline.evaluation.metrics import band_limited

    t = np.arange(reference.shape[0]) / rate
    ref = band_limited(np.asarray(reference, dtype=float), params, rate) if reference_band is None \
        else reference_band
    shifted = np.interp(t + delay, t, band_limited(np.asarray(measured, dtype=float), params, rate))
    keep = _trim(reference.shape[0], rate, max(params.trim, abs(delay)))
    spread = float(np.std(ref[keep]))
    if spread <= 1e-9:
        return None
    return float(np.sqrt(np.mean((shifted[keep] - ref[keep]) ** 2)) / spread)


def torque_messages(torques: TorqueResult) -> tuple[list[str], list[str]]:
    """Failures (peak above a limit) and warnings (above 80 %) for joint torques and payload moments."""
    failures: list[str] = []
    warnings: list[str] = []
    checks = (
        ("torque", torques.peak, torques.peak_time, torques.limit, torques.limit_source),
        ("payload moment", torques.payload_peak, torques.payload_peak_time, torques.payload_limit,
         torques.payload_limit_source),
    )
    for label, peaks, times, limits, source in checks:
        for j, (peak, at, limit) in enumerate(zip(peaks, times, limits, strict=True)):
            if limit is None:
                continue
            text = (
                f"joint {j + 1} ({torques.joint_names[j]}) {label} peaks at {peak:.1f} N·m at {at:.1f} s, "
                f"{100 * peak / limit:.0f} % of its {limit:g} N·m limit ({source})"
            )
            if peak > limit:
                failures.append(text)
            elif peak > TORQUE_WARNING_RATIO * limit:
                warnings.append(text)
    return failures, warnings


def evaluate_rig(
    prediction: RigPrediction,
    reference: np.ndarray,
    ideal: MetricsResult,
    ideal_reproduced: np.ndarray,
    *,
    mode: Literal["accel", "gyro"],
    metrics_params: MetricsParams,
    thresholds: Thresholds,
    failures: tuple[str, ...],
    warnings: tuple[str, ...],
    precompensation_cutoff: float,
    limit_sources: LimitSources | None = None,
    vertical_of: Callable[[Spectra], VerticalReproduction | None] | None = None,
    rig_comparison: tuple[dict[str, Any], Spectra] | None = None,
    latencies: Latencies | None = None,
) -> RigResult:
    """Judge the run on the rig (no time shift) and measure latency and shape error, channel by channel.

    ``ideal_reproduced`` (M, 6) is the ideal IMU [f, ω]. ``failures`` and ``warnings`` are the ones that do not
    depend on the rig (CLIK, washout limits); the joint limits are checked on the command actually sent
    (``prediction.command_joints``; manipulability and CLIK tracking error are the ideal run's) and the torques
    on the predicted motion.  ``rig_comparison``: the on-rig :func:`signal_metrics`, when the caller computed it
    beside the ideal one (:func:`pipeline.evaluation.metrics.compare_signals`, the reference filtered once).
    ``latencies``: :func:`rig_latencies` of this prediction, when the caller measured them (beside the comparison).
    """
    period = float(prediction.t[1] - prediction.t[0])
    rate = 1.0 / period
    rig_reproduced = prediction.reproduced
    torque_failures, torque_warnings = torque_messages(prediction.torques)
    if prediction.model is None:
        metrics = ideal
        if torque_failures or torque_warnings:  # torque is a feasibility limit even on an ideal rig
            judged = ideal.verdict
            judged = dataclasses.replace(
                judged,
                passed=judged.passed and not torque_failures,
                failures=judged.failures + tuple(torque_failures),
                warnings=judged.warnings + tuple(torque_warnings),
            )
            metrics = dataclasses.replace(ideal, verdict=judged)
    else:
        channels, spectra = (rig_comparison if rig_comparison is not None
                             else signal_metrics(reference, rig_reproduced, rate, metrics_params))
        joints = dataclasses.replace(
            prediction.command_joints,
            min_manipulability=ideal.joints.min_manipulability,
            max_position_error=ideal.joints.max_position_error,
            max_orientation_error=ideal.joints.max_orientation_error,
        )
        extra_warnings = list(warnings) + torque_warnings
        if prediction.precompensated:  # issue 18: a large pre-compensation gain is a warning, joint and frequency
            extra_warnings += gain_warnings(
                "pre-compensation", joint_peak_gains(prediction.model, period, precompensation_cutoff),
                prediction.torques.joint_names, thresholds.max_command_gain,
            )
        if prediction.choice.warning:
            extra_warnings.append(prediction.choice.warning)
        vertical = vertical_of(spectra) if vertical_of is not None else None
        judged = verdict(
            mode, channels, joints, thresholds, metrics_params, tuple(failures) + tuple(torque_failures),
            tuple(extra_warnings), limit_sources=limit_sources, vertical=vertical,
        )
        metrics = MetricsResult(mode, channels, spectra, joints, judged, vertical)
    # latency and shape error of the judged channels (the others would cost as much again on an hour-long run)
    latency, ideal_latency, shape = latencies if latencies is not None else rig_latencies(
        prediction, reference, ideal_reproduced, mode=mode, metrics_params=metrics_params)
    return RigResult(
        model_name=prediction.choice.name,
        model=prediction.model,
        source=prediction.choice.source,
        precompensated=prediction.precompensated,
        precompensation_cutoff=precompensation_cutoff,
        precompensation_gain=prediction.precompensation_gain,
        command=prediction.command,
        actual=prediction.actual,
        imu=prediction.imu,
        torques=prediction.torques,
        metrics=metrics,
        ideal_metrics=ideal,
        latency=latency,
        ideal_latency=ideal_latency,
        shape_error=shape,
    )
