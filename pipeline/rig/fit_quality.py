"""How good an identified rig model is, in the terms that matter (issue 18, item 3):

- **latency** (dead time + lag), the quantity a commanded/measured log pins down: the fitted model's
  τ + 2ζ_j/ω_j + T/2 per joint (:func:`pipeline.rig.tracking.model_latency`), with an uncertainty that adds
  (i) the fit's statistical spread (Gauss–Newton covariance from the Jacobian, inflated by the residual's
  correlation time: N/N_eff = 1 + 2Σρ_k), (ii) a model-free measurement of the same latency — the peak of the
  cross-correlation of command and measured joint band-passed to 0.2–2 Hz (σ a quarter period, its accuracy on
  the linear model) — and (iii) the gap between the two. The dead time τ alone is a parameter of
  the fitted model, not a measured quantity: delay and lag trade off and only their sum is identified;
- the **fit in the IMU band**: forward kinematics (paper eq. 15–16) of the model's predicted joints against that
  of the measured joints, NRMSE 0.2–10 Hz per channel, no time shift (what the sensor would feel). Position VAF
  is 99.9 % even where this is 30 %.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from pipeline.evaluation.metrics import CHANNELS, MetricsParams, signal_metrics
from pipeline.kinematics.imu import virtual_imu
from pipeline.kinematics.robots import Robot

LATENCY_BAND_HZ = (0.2, 2.0)  # where the phase is the latency's (the lag's group delay is flat there)


@dataclass(frozen=True)
class LatencyEstimate:
    """Latency per joint (s): the model's, its uncertainty, and the model-free measurement."""

    model: np.ndarray  # τ + 2ζ/ω + T/2 of the fitted model
    uncertainty: np.ndarray  # ≈ 2σ bound: statistical ⊕ measured ⊕ |model − measured|
    statistical: np.ndarray  # 1σ from the fit's covariance
    measured: np.ndarray  # band-passed cross-correlation, 0.2–2 Hz (nan where not measurable)
    measured_sigma: np.ndarray  # 1σ of that


def _peak_lag(correlation: np.ndarray, lags: np.ndarray, period: float, max_lag: float) -> float:
    """Lag (s) of the correlation peak in [0, max_lag], parabolic sub-sample refinement (at most half a sample,
    and kept in [0, max_lag]: at the window's edge the parabola's vertex may lie outside it)."""
    usable = np.flatnonzero((lags >= 0) & (lags * period <= max_lag))
    k = int(usable[np.argmax(correlation[usable])])
    if k == 0 or k == lags.size - 1:
        return float(lags[k] * period)
    y0, y1, y2 = correlation[k - 1 : k + 2]
    curvature = y0 - 2.0 * y1 + y2
    shift = float(np.clip(0.5 * (y0 - y2) / curvature, -0.5, 0.5)) if curvature < 0.0 else 0.0
    return float(np.clip((lags[k] + shift) * period, 0.0, max_lag))


def measured_latency(command: np.ndarray, measured: np.ndarray, period: float,
                     band: tuple[float, float] = LATENCY_BAND_HZ) -> tuple[np.ndarray, np.ndarray]:
    """Model-free latency (s) and its 1σ per joint: the peak of the cross-correlation of command and measured
    joint over the whole record, both band-passed to ``band`` (zero-phase 2nd-order Butterworth), parabolic
    sub-sample refinement — the group delay over 0.2–2 Hz, where a second-order lag's is flat.

    Accuracy, checked on the linear model's response to the excitation (which starts and ends at rest, so the
    correlation is complete): 0.1–0.3 ms on 12–40 s; σ is stated as a quarter controller period (0.5 ms). Not
    smaller: parts of a record are not a valid jackknife here (a cut part's autocorrelation is lopsided, which
    moves the peak by several ms), and a cross-spectrum phase slope was biased by ~1 ms (the bins beside a
    multisine line carry that line's phase)."""
    n = command.shape[1]
    sos = signal.butter(2, band, btype="bandpass", fs=1.0 / period, output="sos")
    latency, sigma = np.full(n, np.nan), np.full(n, np.nan)
    for j in range(n):
        x = signal.sosfiltfilt(sos, command[:, j] - command[:, j].mean())
        y = signal.sosfiltfilt(sos, measured[:, j] - measured[:, j].mean())
        if np.std(x) == 0.0 or np.std(y) == 0.0:
            continue
        lags = signal.correlation_lags(y.size, x.size, mode="full")
        latency[j] = _peak_lag(signal.correlate(y, x, mode="full", method="fft"), lags, period, 0.5)
        sigma[j] = 0.25 * period
    return latency, sigma


def correlation_inflation(residual: np.ndarray) -> float:
    """N / N_eff = 1 + 2 Σ_k ρ_k of a residual series (sum up to the first non-positive autocorrelation)."""
    r = residual - residual.mean()
    if not np.any(r):
        return 1.0
    spectrum = np.fft.rfft(r, 2 * r.size)
    autocorrelation = np.fft.irfft(np.abs(spectrum) ** 2)[: r.size]
    rho = autocorrelation / autocorrelation[0]
    stop = np.flatnonzero(rho[1:] <= 0.0)
    last = int(stop[0]) + 1 if stop.size else rho.size
    return float(1.0 + 2.0 * np.sum(rho[1:last]))


def statistical_latency_sigma(jacobian: np.ndarray, residual: np.ndarray, joints: int, samples: int,
                              x: np.ndarray) -> np.ndarray:
    """1σ of τ + 2ζ_j/ω_j per joint from the least-squares fit (parameters x = (τ, f_1, ζ_1, …)): covariance
    (JᵀJ)⁻¹·s²·(N/N_eff), the residual's correlation time taken from each joint's residual."""
    dof = max(1, residual.size - x.size)
    s2 = float(residual @ residual) / dof
    inflation = max(correlation_inflation(residual[j * samples:(j + 1) * samples]) for j in range(joints))
    covariance = np.linalg.pinv(jacobian.T @ jacobian) * s2 * inflation
    sigma = np.empty(joints)
    for j in range(joints):
        f, zeta = x[1 + 2 * j], x[2 + 2 * j]
        gradient = np.zeros(x.size)
        gradient[0] = 1.0
        gradient[1 + 2 * j] = -2.0 * zeta / (2.0 * np.pi * f * f)  # ∂(2ζ/2πf)/∂f
        gradient[2 + 2 * j] = 2.0 / (2.0 * np.pi * f)
        sigma[j] = math.sqrt(max(0.0, float(gradient @ covariance @ gradient)))
    return sigma


def combine(model: np.ndarray, statistical: np.ndarray, measured: np.ndarray, measured_sigma: np.ndarray
            ) -> LatencyEstimate:
    """The reported uncertainty: 2·√(σ_fit² + σ_measured² + (model − measured)²) (model-error term in full where
    a measurement exists; the statistical term alone where none does)."""
    gap = np.where(np.isfinite(measured), model - measured, 0.0)
    measured_part = np.where(np.isfinite(measured_sigma), measured_sigma, 0.0)
    uncertainty = 2.0 * np.sqrt(statistical**2 + measured_part**2 + gap**2)
    return LatencyEstimate(model, uncertainty, statistical, measured, measured_sigma)


def imu_band_fit(robot: Robot, t: np.ndarray, predicted: np.ndarray, measured: np.ndarray, period: float,
                 params: MetricsParams | None = None) -> dict[str, float | None]:
    """NRMSE 0.2–10 Hz per channel (fx … wz) of the IMU of the model's predicted joints against the IMU of the
    measured joints (both forward kinematics at the robot's sensor frame, no time shift)."""
    params = params or MetricsParams()
    reference_imu = virtual_imu(robot, t, measured, period)
    model_imu = virtual_imu(robot, t, predicted, period)
    reference = np.hstack([reference_imu.specific_force, reference_imu.angular_rate])
    reproduced = np.hstack([model_imu.specific_force, model_imu.angular_rate])
    trim = min(params.trim, 0.1 * t.size * period)
    channels, _ = signal_metrics(reference, reproduced, 1.0 / period, dataclasses.replace(params, trim=trim))
    return {name: channels[name].nrmse_band for name in CHANNELS}
