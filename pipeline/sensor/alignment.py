"""Alignment of a recording to the run's prediction: time offset, clock-rate difference, mounting rotation.

Time: the recording's first sample is at run time ``offset``; its clock runs ``clock_ppm`` parts per million
fast, so a sample stamped τ (recording clock, from its first sample) is at run time
t = offset + τ / (1 + ppm·10⁻⁶). Both are found by cross-correlating the *magnitudes* |f| and |ω| (unchanged by
the unknown mounting rotation, so time is found before the rotation) low-passed at ``band_hz``: a global
correlation (FFT) with a parabolic fit through the peak and its two neighbours gives the sub-sample offset;
the same in ``windows`` windows along the run, each within ±``window_search`` s of the global estimate, gives
the local offsets whose straight-line fit against τ gives the clock rate.

Rotation: the mounting rotation R (sensor axes → S) solves Wahba's problem for the pairs (x_S, y_sensor):
gravity in the static segments of the run and the angular-rate vectors (``Rotation.align_vectors``, an SVD
solution); :func:`pipeline.sensor.estimation.estimate_errors` then refines it jointly with the biases and
scale factors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from pipeline.errors import InputError

CLOCK_NOT_ESTIMATED = "not estimated (not observable from this run): fixed at 0 ppm"


@dataclass(frozen=True)
class TimeAlignment:
    """t_run = offset + τ / (1 + clock_ppm·1e-6)."""

    offset: float  # s, run time of the recording's first sample
    clock_ppm: float  # recording clock rate error (positive: it runs fast)
    peak_correlation: float  # normalised peak of the global correlation (1 = identical shapes)
    windows: tuple[tuple[float, float, float], ...]  # (τ at window centre s, its run time s, peak correlation)
    drift_observable: bool

    def run_time(self, tau: np.ndarray) -> np.ndarray:
        """Run time of recording time stamps τ (from the recording's first sample)."""
        return self.offset + np.asarray(tau) / (1.0 + self.clock_ppm * 1e-6)

    @property
    def clock_ppm_reported(self) -> float | None:
        """The clock rate as estimated, or None when it was not observable (fixed at 0 ppm, not estimated)."""
        return self.clock_ppm if self.drift_observable else None

    def to_dict(self) -> dict:
        return {"offset_s": self.offset, "clock_ppm": self.clock_ppm_reported,
                "clock_ppm_note": "" if self.drift_observable else CLOCK_NOT_ESTIMATED,
                "peak_correlation": self.peak_correlation, "drift_observable": self.drift_observable,
                "windows": [{"tau_s": a, "run_time_s": b, "correlation": c} for a, b, c in self.windows]}


def _magnitudes(values: np.ndarray, rate: float, band_hz: float) -> np.ndarray:
    """(n,2) |f| and |ω| low-passed at ``band_hz`` (zero phase) at their own rate."""
    magnitudes = np.sqrt(np.vstack([np.einsum("ij,ij->i", values[:, :3], values[:, :3]),
                                    np.einsum("ij,ij->i", values[:, 3:6], values[:, 3:6])]))  # (2,n): contiguous rows
    sos = signal.butter(4, min(band_hz, 0.4 * rate), fs=rate, output="sos")
    return signal.sosfiltfilt(sos, magnitudes, axis=1).T


def _standardise(features: np.ndarray) -> np.ndarray:
    """Mean removed, unit standard deviation per column."""
    out = features - features.mean(axis=0)
    scale = out.std(axis=0)
    scale[scale == 0] = 1.0
    return out / scale


def _uniform(t: np.ndarray, values: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    grid = t[0] + np.arange(int(math.floor((t[-1] - t[0]) / period)) + 1) * period
    return grid, np.column_stack([np.interp(grid, t, values[:, i]) for i in range(values.shape[1])])


def _peak(correlation: np.ndarray) -> tuple[float, float]:
    """Fractional index and value of the maximum (parabola through the peak and its neighbours)."""
    k = int(np.argmax(correlation))
    value = float(correlation[k])
    if 0 < k < correlation.size - 1:
        left, right = correlation[k - 1], correlation[k + 1]
        denominator = left - 2 * value + right
        if denominator < 0:
            delta = 0.5 * (left - right) / denominator
            return k + float(np.clip(delta, -0.5, 0.5)), value
    return float(k), value


def _correlate(pred: np.ndarray, rec: np.ndarray) -> np.ndarray:
    """Σ over features of Σ_n pred[n + lag] rec[n], for lag = −(len(rec)−1) … len(pred)−1, normalised."""
    total = np.zeros(pred.shape[0] + rec.shape[0] - 1)
    for i in range(pred.shape[1]):
        total += signal.correlate(pred[:, i], rec[:, i], mode="full", method="fft")
    norm = math.sqrt(float(np.sum(pred**2)) * float(np.sum(rec**2))) or 1.0
    return total / norm


FLAT_FEATURE_STD = 1e-6
"""A feature of a window (standardised: unit std over the whole recording) that varies less than this is flat (a
rest: |f| = g, |ω| = 0) and is left out of the window's correlation: its Pearson coefficient would be rounding
noise over a norm of ~1e-14 (measured before this check: a window peak of 1.2e16 on a run whose recording
starts in a 17 s rest, which then carried the clock-rate fit to −1778 ppm and the offset 0.11 s off)."""


def _normalised_valid(target: np.ndarray, segment: np.ndarray) -> np.ndarray:
    """Normalised cross-correlation (Pearson, averaged over the features that vary) of ``segment`` at each offset
    in ``target``."""
    length = segment.shape[0]
    total = np.zeros(target.shape[0] - length + 1)
    used = 0
    for i in range(segment.shape[1]):
        seg = segment[:, i] - segment[:, i].mean()
        seg_norm = math.sqrt(float(np.sum(seg**2)))
        if seg_norm <= FLAT_FEATURE_STD * math.sqrt(length):  # a flat feature (rest) has no shape to match
            continue
        used += 1
        raw = signal.correlate(target[:, i], seg, mode="valid", method="fft")
        csum = np.concatenate([[0.0], np.cumsum(target[:, i])])
        csum2 = np.concatenate([[0.0], np.cumsum(target[:, i] ** 2)])
        window_sum = csum[length:] - csum[:-length]
        # a target window with almost no energy (rest) cannot match: floor its energy at 1 % of the segment's
        window_var = np.maximum(csum2[length:] - csum2[:-length] - window_sum**2 / length, 0.01 * seg_norm**2 + 1e-30)
        total += raw / (seg_norm * np.sqrt(window_var))
    return total / max(1, used)


REFINE_SAMPLES = 120_000
"""The Gauss–Newton time steps and the intermediate error fits use about this many evenly thinned samples (two
time unknowns and 24 error terms need no more); the final error fit uses every sample."""


def refine_time_alignment(time: TimeAlignment, tau: np.ndarray, measured_s: np.ndarray, pred_t: np.ndarray,
                          filtered_pred: np.ndarray, weights: np.ndarray) -> TimeAlignment:
    """One Gauss–Newton step on t(τ): with y(τ) the recording corrected for bias, scale and rotation (in S),
    y − x(t) ≈ ẋ(t)·(d₀ + d₁τ); the weighted least-squares d₀, d₁ update the offset and the clock rate. When the
    windows could not observe the clock rate (``time.drift_observable`` False) it is not estimated here either:
    d₁ = 0 and the rate stays at 0 ppm (fitting d₁ on such a run trades it against the offset and the errors).
    ẋ is the central difference over one prediction period; ``weights`` (6,) are 1/σ² per channel."""
    run_time = time.run_time(tau)
    h = float(pred_t[1] - pred_t[0])

    def at(times: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(times, pred_t, filtered_pred[:, i]) for i in range(6)])

    x = at(run_time)
    dx = (at(run_time + h) - at(run_time - h)) / (2.0 * h)
    residual = measured_s - x
    w = weights[None, :]
    # normal equations of the 2-parameter weighted fit, as sums (no (6N × 2) design matrix)
    s00 = float(np.sum(dx * dx * w))
    s01 = float(np.sum(dx * dx * w * tau[:, None]))
    s11 = float(np.sum(dx * dx * w * (tau**2)[:, None]))
    r0 = float(np.sum(dx * residual * w))
    r1 = float(np.sum(dx * residual * w * tau[:, None]))
    if time.drift_observable:
        d0, d1 = np.linalg.solve(np.array([[s00, s01], [s01, s11]]), np.array([r0, r1]))
    else:  # the clock rate stays fixed at its assumed value (0 ppm): only the offset is refined
        d0, d1 = r0 / s00, 0.0
    rate_factor = 1.0 / (1.0 + time.clock_ppm * 1e-6) + float(d1)
    return TimeAlignment(time.offset + float(d0), (1.0 / rate_factor - 1.0) * 1e6, time.peak_correlation,
                         time.windows, time.drift_observable)


def estimate_time_alignment(
    rec_t: np.ndarray,
    rec_values: np.ndarray,
    pred_t: np.ndarray,
    pred_values: np.ndarray,
    *,
    band_hz: float = 10.0,
    windows: int = 8,
    window_search: float = 0.25,
    min_window_correlation: float = 0.5,
) -> TimeAlignment:
    """Offset and clock rate (see module docstring). The magnitudes, low-passed at ``band_hz``, are correlated
    on a grid of about 5·``band_hz`` (a whole multiple of the prediction's period): finer sampling adds nothing
    to band-limited signals, and the Gauss–Newton refinement takes the offset below a sample afterwards."""
    pred_period = float(pred_t[1] - pred_t[0])
    decimation = max(1, int(math.floor(1.0 / (5.0 * band_hz * pred_period))))
    period = pred_period * decimation
    rate = 1.0 / period
    tau = np.asarray(rec_t, dtype=float) - float(rec_t[0])
    rec_rate = 1.0 / float(np.median(np.diff(tau)))
    pred_features = _standardise(_magnitudes(pred_values, 1.0 / pred_period, band_hz)[::decimation])
    _, rec_uniform = _uniform(tau, _magnitudes(rec_values, rec_rate, band_hz), period)
    rec_features = _standardise(rec_uniform)
    pred_t = pred_t[::decimation]
    correlation = _correlate(pred_features, rec_features)
    index, value = _peak(correlation)
    lag = index - (rec_features.shape[0] - 1)  # pred[n + lag] ↔ rec[n]
    offset = float(pred_t[0]) + lag * period
    if value < 0.2:
        raise InputError(f"recording: its motion does not match the run's (peak correlation {value:.2f}); check "
                         "that the recording and --run belong to the same test")
    # local offsets along the run
    results: list[tuple[float, float, float]] = []
    overlap_start = max(0.0, float(pred_t[0]) - offset)
    overlap_end = min(float(tau[-1]), float(pred_t[-1]) - offset)
    length = (overlap_end - overlap_start) / windows
    search = int(round(window_search * rate))
    if length * rate > 4 * search:
        for w in range(windows):
            start = overlap_start + w * length
            a = int(round(start * rate))
            b = int(round((start + length) * rate))
            segment = rec_features[a:b]
            first = int(round((offset + start - float(pred_t[0])) * rate)) - search
            lo, hi = max(0, first), min(pred_features.shape[0], first + segment.shape[0] + 2 * search)
            target = pred_features[lo:hi]
            if target.shape[0] < segment.shape[0] or np.std(segment) == 0:
                continue
            k, peak_value = _peak(_normalised_valid(target, segment))
            shift = float(pred_t[0]) + (lo + k) * period - start  # rigid shift t − τ over this window
            centre = start + 0.5 * length  # a rigid shift fits the drifting one best at the window centre
            results.append((centre, centre + shift, peak_value))
    good = [(c, o) for c, o, p in results if p >= min_window_correlation]
    drift_observable = len(good) >= 3
    ppm = 0.0
    if drift_observable:
        centres = np.array([c for c, _ in good])
        run_times = np.array([o for _, o in good])  # run time at τ = centre
        slope, intercept = np.polyfit(centres, run_times, 1)
        ppm = (1.0 / slope - 1.0) * 1e6
        offset = float(intercept)
    return TimeAlignment(offset, float(ppm), float(value), tuple(results), drift_observable)


def static_segments(t: np.ndarray, values: np.ndarray, *, window: float = 1.0, min_length: float = 4.0,
                    rate_limit: float = 2e-3, force_std_limit: float = 2e-3) -> list[tuple[int, int]]:
    """Index ranges [start, stop) of the prediction where the sensor is at rest: every ``window`` the
    angular rate stays below ``rate_limit`` rad/s and the specific force varies by less than
    ``force_std_limit`` m/s² (std), for at least ``min_length`` s."""
    rate = 1.0 / float(t[1] - t[0])
    width = max(2, int(round(window * rate)))
    count = values.shape[0] // width
    if count == 0:
        return []
    blocks = values[: count * width].reshape(count, width, 6)
    quiet = (np.abs(blocks[:, :, 3:]).max(axis=(1, 2)) < rate_limit) & \
        (blocks[:, :, :3].std(axis=1).max(axis=1) < force_std_limit)
    segments: list[tuple[int, int]] = []
    start = None
    for i, q in enumerate(np.append(quiet, False)):
        if q and start is None:
            start = i
        elif not q and start is not None:
            if (i - start) * width >= min_length * rate:
                segments.append((start * width, i * width))
            start = None
    return segments


def initial_rotation(x_s: np.ndarray, y_sensor: np.ndarray, static_mask: np.ndarray,
                     rate_threshold: float = 0.02) -> np.ndarray:
    """R (sensor → S) from gravity in the static samples and the angular-rate vectors above
    ``rate_threshold`` rad/s (Wahba's problem, ``Rotation.align_vectors``)."""
    from scipy.spatial.transform import Rotation

    a_parts, b_parts, w_parts = [], [], []
    if static_mask.any():
        a_parts.append(x_s[static_mask, :3].mean(axis=0)[None, :])
        b_parts.append(y_sensor[static_mask, :3].mean(axis=0)[None, :])
        w_parts.append(np.ones(1))
    moving = np.flatnonzero(np.linalg.norm(x_s[:, 3:], axis=1) > rate_threshold)
    moving = moving[:: max(1, moving.size // 100_000)]
    if moving.size >= 10:
        a = x_s[moving, 3:]
        a_parts.append(a)
        b_parts.append(y_sensor[moving, 3:])
        w_parts.append(np.full(moving.size, 1.0 / (np.linalg.norm(a, axis=1).mean() ** 2 * moving.size)))
    if sum(p.shape[0] for p in a_parts) < 2:  # no rotation and no rest: use all the vectors
        step = max(1, x_s.shape[0] // 20000)
        a_parts = [x_s[::step, :3], x_s[::step, 3:]]
        b_parts = [y_sensor[::step, :3], y_sensor[::step, 3:]]
        w_parts = [np.ones(a_parts[0].shape[0]), np.ones(a_parts[1].shape[0])]
    import warnings

    with warnings.catch_warnings():  # a poorly defined start is refined jointly with the errors afterwards
        warnings.simplefilter("ignore", UserWarning)
        rotation, _ = Rotation.align_vectors(np.vstack(a_parts), np.vstack(b_parts),
                                             weights=np.concatenate(w_parts))
    return rotation.as_matrix()
