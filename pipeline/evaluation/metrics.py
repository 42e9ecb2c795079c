"""How well the robot reproduces the run, band by band, and whether it stays inside its limits (DESIGN.md §5).

Signal metrics, per channel (fx, fy, fz, wx, wy, wz), reference (R) against reproduced (S):
- band-limited RMS error and NRMSE: both signals zero-phase low-passed at the band edge (default 10 Hz),
  the first and last ``trim`` seconds left out; NRMSE = RMS(error) / std(reference); ``nrmse_band`` is the
  same with both also high-passed at ``band_low_hz`` (the 0.2–10 Hz band, where the washout works hardest);
- correlation of the band-limited signals;
- H1 transfer estimate H = P_xy / P_xx (gain, phase) and magnitude-squared coherence over frequency (Welch);
- reproduced bandwidth: the highest frequency up to which, starting from ``band_low_hz``, coherence ≥ 0.9 and
  |H| stays within ±1 dB.
Feasibility: joint-limit margins, peak joint speed and acceleration against their limits, minimum
manipulability, CLIK tracking error. A verdict compares them with the thresholds of the parameter set.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field
from scipy import signal

from pipeline.evaluation.zerophase import butterworth, zero_phase
from pipeline.paramtypes import frozen_params

if TYPE_CHECKING:
    from pipeline.kinematics.limit_policy import LimitPolicy

CHANNELS = ("fx", "fy", "fz", "wx", "wy", "wz")
CHANNEL_UNITS = {"fx": "m/s²", "fy": "m/s²", "fz": "m/s²", "wx": "rad/s", "wy": "rad/s", "wz": "rad/s"}
MODE_CHANNELS = {"accel": ("fx", "fy"), "gyro": ("wx", "wy", "wz")}
"""The channels each test mode is judged on (accel mode cannot reproduce fz: the expected limitation)."""


ENERGETIC_FRACTION = 0.01
"""A frequency bin holds energy when the reference PSD there is at least this fraction of its in-band peak (the
verdict judges coherence on those bins only: where the reference is empty, coherence measures noise)."""


@frozen_params
class MetricsParams:
    """How the comparison is made."""

    band_hz: float = Field(10.0, ge=0.1, le=1000)  # upper band edge, Hz
    band_low_hz: float = Field(0.2, ge=0, le=100)  # lower edge of the coherence/bandwidth band, Hz (0 or ≥ 0.01)
    trim: float = Field(2.0, ge=0, le=3600)  # s left out at each end
    segment: float = Field(10.0, gt=0.1, le=3600)  # Welch segment length, s (frequency resolution 1/segment)
    coherence_level: float = Field(0.9, gt=0, le=1)  # for the reproduced bandwidth
    gain_tolerance_db: float = Field(1.0, gt=0, le=20)  # for the reproduced bandwidth


@frozen_params
class Thresholds:
    """What a validated parameter set must achieve (all checked by :func:`verdict`)."""

    # Upper bounds (issue 15): NRMSE 1 is what a robot standing still scores; a joint beyond its limit or a CLIK
    # error beyond the 5 cm / 5° at which the run counts as lost cannot be validated, whatever the threshold.
    max_nrmse: float = Field(0.10, gt=0, le=1.0)  # per judged channel
    min_coherence: float = Field(0.95, gt=0, le=1)  # mean coherence over [band_low_hz, band_hz]
    max_speed_ratio: float = Field(0.95, gt=0, le=1.0)  # peak |q̇| / limit
    max_acceleration_ratio: float = Field(1.0, gt=0, le=1.0)  # peak |q̈| / limit
    min_joint_margin: float = Field(0.05, ge=0, le=float(np.pi))  # rad to the nearest position limit
    min_manipulability: float = Field(1e-3, ge=0, le=1.0)
    max_position_error: float = Field(1e-3, gt=0, le=0.05)  # m, CLIK tracking
    max_orientation_error: float = Field(float(np.radians(0.1)), gt=0, le=float(np.radians(5.0)))  # rad
    # A judged channel (or its 0.2–10 Hz band) is judged only if its reference RMS reaches these: below them the
    # NRMSE/coherence of a near-empty channel measures leakage, not reproduction (issue 13). Engineering choice:
    # 0.02 m/s² ≈ 2 mg, 0.002 rad/s ≈ 0.11 °/s, several times the in-band noise of an MTi-class MEMS IMU.
    min_judged_rms_specific_force: float = Field(0.02, ge=0, le=10.0)  # m/s²
    min_judged_rms_angular_rate: float = Field(0.002, ge=0, le=1.0)  # rad/s
    # Issue 18: a pre-compensation or learning filter whose gain exceeds this at some frequency amplifies
    # whatever the model gets wrong there (an identified UR10 model gave 4.2): a warning naming joint and
    # frequency. 2 = the point where the command's content at that frequency is more model than trajectory.
    max_command_gain: float = Field(2.0, ge=1.0, le=100.0)


@dataclass(frozen=True)
class ChannelMetrics:
    """Reproduction quality of one channel."""

    channel: str
    unit: str
    rms_error: float
    nrmse: float | None  # None when the reference has no variation to normalise by
    nrmse_band: float | None  # the same with both signals band-passed to [band_low_hz, band_hz]
    correlation: float | None
    mean_coherence: float  # over [band_low_hz, band_hz]
    min_coherence: float
    bandwidth_hz: float  # reproduced bandwidth (0 when even the lowest band fails)
    reference_rms: float = 0.0  # std of the band-limited reference after the trim (what NRMSE divides by)
    reference_rms_band: float = 0.0  # the same, band-passed to [band_low_hz, band_hz]
    # mean coherence over the bins of [band_low_hz, band_hz] whose reference PSD reaches ENERGETIC_FRACTION of its
    # in-band peak (None when no bin does), and how many of the band's bins those are
    energetic_coherence: float | None = None
    energetic_bins: int = 0
    band_bins: int = 0


@dataclass(frozen=True, eq=False)
class Spectra:
    """H1 estimate and coherence per channel (for plots)."""

    frequency: np.ndarray  # (F,) Hz
    gain: np.ndarray  # (6, F)
    phase: np.ndarray  # (6, F) rad
    coherence: np.ndarray  # (6, F)


RATIO_TOLERANCE = 1e-9
"""Relative tolerance of the joint-limit ratio checks in :func:`verdict`. The CLIK clamps joint speed and
acceleration exactly at the limit (``apply_joint_limits``), and the ratio measured back by finite differences of
the saturated trajectory then lands on 1 ± rounding (1.0000000000114 was seen on UR10 traction); a peak within
this fraction of a threshold is at the threshold, not above it."""


def exceeds(ratio: float, threshold: float) -> bool:
    """``ratio`` is above ``threshold`` by more than :data:`RATIO_TOLERANCE` (relative)."""
    return ratio > threshold * (1.0 + RATIO_TOLERANCE)


@dataclass(frozen=True)
class JointMetrics:
    """Feasibility of the joint trajectory."""

    joint_names: tuple[str, ...]
    margin: tuple[float, ...]  # rad, smallest distance to either position limit
    peak_speed_ratio: tuple[float, ...]  # peak |q̇| / v_max
    peak_speed_time: tuple[float, ...]  # s
    peak_acceleration_ratio: tuple[float, ...]  # peak |q̈| / a_max
    peak_acceleration_time: tuple[float, ...]
    min_manipulability: float
    max_position_error: float  # m (after the trim)
    max_orientation_error: float  # rad (after the trim)


@dataclass(frozen=True)
class Verdict:
    passed: bool
    failures: tuple[str, ...]
    warnings: tuple[str, ...]
    skipped: tuple[str, ...] = ()  # judged-channel criteria left out because the channel/band holds no energy
    context: tuple[str, ...] = ()  # the channels the mode does not judge, with what their figures mean
    limit_source: str = ""  # which joint limits the verdict used and where they come from


@dataclass(frozen=True)
class LimitSources:
    """Where the robot's joint limits come from. Acceleration limits fail a run only when published by the
    manufacturer; an estimate gives a warning (torque from the rig model is the criterion once it exists)."""

    acceleration_published: bool
    acceleration: str  # one line: the source of the acceleration limits
    velocity: str = "URDF velocity limits"
    # issue 24: the robot's limit policy (pipeline/kinematics/limit_policy.py). When given, it decides per joint
    # which acceleration limit fails the run and names every limit's source; ``acceleration_published`` is then
    # not used
    policy: LimitPolicy | None = None


@dataclass(frozen=True)
class VerticalReproduction:
    """Why accel mode reproduces fz only partly, and where it does (issue 13).

    The vertical channel is translation only: H_z = K·HP_z·HPd (high-pass and drift compensator). Its error
    |1 − H_z(j2πf)| comes from their phase lead and gain loss at low frequency; the band in which fz is
    reproduced is where that error stays within ``tolerance``.
    """

    error_at: tuple[tuple[float, float], ...]  # (frequency Hz, |1 − H_z|) at a few frequencies
    predicted_band_hz: tuple[float, float] | None  # from H_z: |1 − H_z| ≤ tolerance, up to band_hz
    measured_band_hz: tuple[float, float] | None  # from the spectra: |1 − H1| ≤ tolerance and coherence ≥ level
    tolerance: float  # = Thresholds.max_nrmse
    cutoff_hz: float  # accel_washout.translation_z.cutoff_hz: the knob
    order: int
    drift_cutoff_hz: float
    error_1hz_halved: tuple[tuple[str, float], ...] = ()  # (knob, |1 − H_z| at 1 Hz with that cutoff halved)


@dataclass(frozen=True, eq=False)
class MetricsResult:
    mode: Literal["accel", "gyro"]
    channels: Mapping[str, ChannelMetrics]
    spectra: Spectra
    joints: JointMetrics
    verdict: Verdict
    vertical: VerticalReproduction | None = None  # accel mode: where fz is reproduced and why not elsewhere

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no spectra arrays)."""
        out = {
            "mode": self.mode,
            "judged_channels": list(MODE_CHANNELS[self.mode]),
            "channels": {name: asdict(value) for name, value in self.channels.items()},
            "joints": asdict(self.joints),
            "verdict": asdict(self.verdict),
        }
        if self.vertical is not None:
            out["vertical"] = asdict(self.vertical)
        return out


def _butterworth(cutoff_hz: float, kind: str, sample_rate: float) -> np.ndarray:
    """4th-order Butterworth sections (designed once per cutoff and rate: live tuning reruns the metrics)."""
    return butterworth(4, cutoff_hz, kind, sample_rate)  # callers must not modify it


def _lowpass(values: np.ndarray, cutoff_hz: float, sample_rate: float) -> np.ndarray:
    nyquist = 0.5 * sample_rate
    if cutoff_hz >= 0.95 * nyquist:
        return np.array(values, dtype=float)
    return zero_phase(_butterworth(cutoff_hz, "low", sample_rate), values)


def band_limited(values: np.ndarray, params: MetricsParams, sample_rate: float) -> np.ndarray:
    """Zero-phase low-pass at the band edge (4th-order Butterworth, forward-backward)."""
    return _lowpass(values, params.band_hz, sample_rate)


def _highpass(values: np.ndarray, cutoff_hz: float, sample_rate: float) -> np.ndarray:
    if cutoff_hz <= 0:
        return values - values.mean(axis=0)
    return zero_phase(_butterworth(cutoff_hz, "high", sample_rate), values)


def _nrmse(reference: np.ndarray, reproduced: np.ndarray) -> tuple[float, float | None]:
    """(RMS error, RMS error / std(reference)) — None when the reference does not vary."""
    rms_error = float(np.sqrt(np.mean((reproduced - reference) ** 2)))
    spread = float(np.std(reference))
    scale = max(1e-9, 1e-6 * float(np.max(np.abs(reference))))
    return rms_error, (rms_error / spread if spread > scale else None)


def _trim_slice(n: int, sample_rate: float, trim: float) -> slice:
    cut = int(round(trim * sample_rate))
    if 2 * cut >= n - 8:
        cut = max(0, (n - 8) // 4)
    return slice(cut, n - cut)


def reproduced_bandwidth(
    frequency: np.ndarray, gain: np.ndarray, coherence: np.ndarray, params: MetricsParams
) -> float:
    """Highest frequency from ``band_low_hz`` upwards with coherence ≥ level and |H| within the tolerance."""
    tolerance = 10.0 ** (params.gain_tolerance_db / 20.0)
    in_band = frequency >= params.band_low_hz
    ok = (coherence >= params.coherence_level) & (gain <= tolerance) & (gain >= 1.0 / tolerance)
    bandwidth = 0.0
    for f, good in zip(frequency[in_band], ok[in_band], strict=True):
        if not good:
            break
        bandwidth = float(f)
    return bandwidth


def welch_spectra(
    reference: np.ndarray, reproduced: np.ndarray, sample_rate: float, nperseg: int, block: int = 256
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Welch estimates (Hann window, 50 % overlap, per-segment mean removed) of P_xx, P_yy and P_xy of two
    1-D signals, from one FFT of each segment; segments are processed in blocks to bound memory.

    Same conventions as ``scipy.signal.welch``/``csd`` with ``detrend="constant"`` (checked in the tests).
    """
    frequency, p_xx, ((p_yy, p_xy),) = welch_many(reference, (reproduced,), sample_rate, nperseg, block)
    return frequency, p_xx, p_yy, p_xy


@dataclass(frozen=True, eq=False)
class WelchReference:
    """The reference's half of :func:`welch_many`, computed once: the windowed FFT of each block of segments and
    the accumulated P_xx (what a short run's metrics keep between the ideal and the on-rig comparison, and between
    two requests of the workbench that leave the reference unchanged; an hour-long run recomputes it block by
    block instead: 29 MB per channel)."""

    nperseg: int
    block: int
    spectra: tuple[np.ndarray, ...]  # per block of segments, (segments, nperseg // 2 + 1) complex
    p_xx: np.ndarray  # accumulated, before the one-sided scaling


def _welch_layout(samples: int, sample_rate: float, nperseg: int) -> tuple[np.ndarray, np.ndarray, float]:
    """(segment starts, Hann window, PSD scale) of :func:`welch_many`."""
    step = nperseg - nperseg // 2  # overlap of nperseg // 2 samples, as scipy
    starts = np.arange(0, samples - nperseg + 1, step)
    window = signal.get_window("hann", nperseg)
    return starts, window, 1.0 / (sample_rate * float(np.sum(window**2)))


def _segment_spectrum(values: np.ndarray, index: np.ndarray, window: np.ndarray) -> np.ndarray:
    """The windowed FFT of the segments ``values[index]`` (rows), each segment's mean removed."""
    segments = values[index]
    segments -= segments.mean(axis=1, keepdims=True)
    return np.fft.rfft(segments * window, axis=1)


def welch_reference(reference: np.ndarray, sample_rate: float, nperseg: int, block: int = 256) -> WelchReference:
    """The reference's segment spectra and P_xx of :func:`welch_many`, for ``prepared=``."""
    starts, window, _ = _welch_layout(reference.shape[0], sample_rate, nperseg)
    offsets = np.arange(nperseg)
    p_xx = np.zeros(nperseg // 2 + 1)
    spectra = []
    for first in range(0, starts.size, block):
        spectrum_x = _segment_spectrum(reference, starts[first : first + block, None] + offsets[None, :], window)
        p_xx += np.sum(np.abs(spectrum_x) ** 2, axis=0)
        spectra.append(spectrum_x)
    return WelchReference(nperseg, block, tuple(spectra), p_xx)


def welch_many(
    reference: np.ndarray, reproduced: Sequence[np.ndarray], sample_rate: float, nperseg: int, block: int = 256,
    prepared: WelchReference | None = None,
) -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """:func:`welch_spectra` of one reference against several reproductions: (frequency, P_xx, [(P_yy, P_xy) of
    each reproduction]). The reference's segments are transformed once per block for all of them (or taken from
    ``prepared``, :func:`welch_reference` of the same reference); every sum is the one a single pair makes, in the
    same order, so the estimates are bit-identical to separate calls."""
    starts, window, scale = _welch_layout(reference.shape[0], sample_rate, nperseg)
    bins = nperseg // 2 + 1
    p_xx = np.zeros(bins) if prepared is None else prepared.p_xx
    crossed = [(np.zeros(bins), np.zeros(bins, dtype=complex)) for _ in reproduced]
    offsets = np.arange(nperseg)
    for number, first in enumerate(range(0, starts.size, block)):
        index = starts[first : first + block, None] + offsets[None, :]
        if prepared is None:
            spectrum_x = _segment_spectrum(reference, index, window)
            p_xx += np.sum(np.abs(spectrum_x) ** 2, axis=0)
        else:
            spectrum_x = prepared.spectra[number]
        for values, (p_yy, p_xy) in zip(reproduced, crossed, strict=True):
            spectrum_y = _segment_spectrum(values, index, window)
            p_yy += np.sum(np.abs(spectrum_y) ** 2, axis=0)
            p_xy += np.sum(np.conj(spectrum_x) * spectrum_y, axis=0)
    one_sided = np.full(bins, 2.0)
    one_sided[0] = 1.0
    if nperseg % 2 == 0:
        one_sided[-1] = 1.0
    factor = one_sided * scale / max(1, starts.size)
    frequency = np.fft.rfftfreq(nperseg, 1.0 / sample_rate)
    return frequency, p_xx * factor, [(p_yy * factor, p_xy * factor) for p_yy, p_xy in crossed]


MIN_WELCH_SEGMENTS = 7
"""Averaged (half-overlapping) Welch segments the coherence needs at least: with one segment it is 1 whatever
the signals are; with K independent segments an unrelated pair still shows about 1/K."""


def welch_segment_samples(judged_samples: int, sample_rate: float, segment: float) -> int:
    """Samples per Welch segment: ``segment`` s, shortened so that the judged run holds at least
    :data:`MIN_WELCH_SEGMENTS` half-overlapping segments (issue 15: a segment ≥ the run made coherence 1)."""
    longest = int(2 * judged_samples // (MIN_WELCH_SEGMENTS + 1))
    return int(max(16, min(round(segment * sample_rate), longest)))


def segment_note(samples: int, sample_rate: float, params: MetricsParams) -> str | None:
    """A verdict warning when :func:`welch_segment_samples` shortened ``metrics.segment`` for this run."""
    keep = _trim_slice(samples, sample_rate, params.trim)
    used = welch_segment_samples(keep.stop - keep.start, sample_rate, params.segment) / sample_rate
    if used >= params.segment - 0.5 / sample_rate:
        return None
    return (f"metrics.segment {params.segment:g} s shortened to {used:.3g} s: the judged run holds "
            f"{(keep.stop - keep.start) / sample_rate:.3g} s and coherence needs {MIN_WELCH_SEGMENTS} averaged "
            f"segments (frequency resolution {1 / used:.2g} Hz)")


def signal_metrics(
    reference: np.ndarray, reproduced: np.ndarray, sample_rate: float, params: MetricsParams
) -> tuple[dict[str, ChannelMetrics], Spectra]:
    """Per-channel comparison of (M,6) reference and reproduced arrays [f, ω] sampled at ``sample_rate``.

    One channel at a time, so that an hour-long run needs only a few 1-D temporaries.
    """
    return compare_signals(reference, (reproduced,), sample_rate, params)[0]


COMPARE_THREADS = 2
"""Threads :func:`compare_signals` spreads the channels over (the two cores of the lab PC)."""


@dataclass(frozen=True, eq=False)
class ReferenceChannel:
    """One channel of the reference as :func:`compare_signals` filters it (:func:`prepare_reference`)."""

    band: np.ndarray  # band-limited (zero-phase low-pass at band_hz), the whole run
    band_high: np.ndarray  # also high-passed at band_low_hz, trimmed
    rms: float  # std of band, trimmed
    rms_band: float  # std of band_high
    welch: WelchReference | None  # its Welch half (None: recomputed block by block with the reproductions)


@dataclass(frozen=True, eq=False)
class PreparedReference:
    """The reference's side of :func:`compare_signals`, computed once (it depends on the reference, the rate and
    the metrics parameters only): the runner computes it beside the CLIK and the workbench keeps it while a change
    leaves the scenario as it is (a cutoff, a gain, the rig)."""

    samples: int
    sample_rate: float
    params: MetricsParams
    channels: tuple[ReferenceChannel, ...]

    def fits(self, reference: np.ndarray, sample_rate: float, params: MetricsParams) -> bool:
        """Was it prepared for a reference of this length, at this rate, with these parameters?"""
        return (self.samples == reference.shape[0] and self.sample_rate == sample_rate
                and self.params == params)


def _comparison_layout(samples: int, sample_rate: float, params: MetricsParams) -> tuple[slice, int]:
    """(the judged samples, the Welch segment length) of a run of ``samples``."""
    keep = _trim_slice(samples, sample_rate, params.trim)
    return keep, welch_segment_samples(keep.stop - keep.start, sample_rate, params.segment)


def _reference_channel(reference: np.ndarray, i: int, sample_rate: float, params: MetricsParams,
                       with_welch: bool) -> ReferenceChannel:
    keep, nperseg = _comparison_layout(reference.shape[0], sample_rate, params)
    band = band_limited(reference[:, i], params, sample_rate)
    band_high = _highpass(band, params.band_low_hz, sample_rate)[keep]  # filtered once, used twice
    welch = welch_reference(np.asarray(reference[keep, i], dtype=float), sample_rate, nperseg) if with_welch \
        else None
    for array in (band, band_high):
        array.flags.writeable = False
    return ReferenceChannel(band, band_high, float(np.std(band[keep])), float(np.std(band_high)), welch)


def prepare_reference(reference: np.ndarray, sample_rate: float, params: MetricsParams) -> PreparedReference:
    """The reference's filtering and Welch spectra of :func:`compare_signals` for ``prepared=``: the same
    operations on the same values, so the metrics are bit-identical. It holds about three run-length arrays per
    channel: for runs that fit in memory several times over (the runner prepares it for short runs only)."""
    return PreparedReference(reference.shape[0], sample_rate, params, tuple(
        _reference_channel(reference, i, sample_rate, params, True) for i in range(len(CHANNELS))))


def compare_signals(
    reference: np.ndarray, reproduced: Sequence[np.ndarray], sample_rate: float, params: MetricsParams,
    prepared: PreparedReference | None = None, pool: Any = None,
) -> list[tuple[dict[str, ChannelMetrics], Spectra]]:
    """:func:`signal_metrics` of several reproductions of one reference (the ideal and the on-rig IMU): the
    reference is filtered and transformed once per channel and shared (the same operations on the same values as
    one call per reproduction, so the metrics are bit-identical), still one channel at a time. ``prepared``: that
    reference side computed beforehand (:func:`prepare_reference` of this reference, rate and parameters).
    ``pool``: an executor to run the channels on (else COMPARE_THREADS threads of its own)."""
    if prepared is not None and not prepared.fits(reference, sample_rate, params):
        raise ValueError("compare_signals: the prepared reference is not this reference's (length, rate or "
                         "metrics parameters differ); prepare it again")
    keep, nperseg = _comparison_layout(reference.shape[0], sample_rate, params)
    tiny = np.finfo(float).tiny

    def channel(i: int) -> list[tuple[ChannelMetrics, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Channel ``i`` of every reproduction: (metrics, gain, phase, coherence, frequency)."""
        name = CHANNELS[i]
        ref = prepared.channels[i] if prepared is not None else _reference_channel(
            reference, i, sample_rate, params, False)
        ref_band = ref.band[keep]
        ref_raw = np.asarray(reference[keep, i], dtype=float)
        frequency, p_xx, crossed = welch_many(
            ref_raw, [np.asarray(values[keep, i], dtype=float) for values in reproduced], sample_rate, nperseg,
            prepared=ref.welch,
        )
        found = []
        for values, (p_yy, p_xy) in zip(reproduced, crossed, strict=True):
            rep_band = band_limited(values[:, i], params, sample_rate)
            _, nrmse_band = _nrmse(ref.band_high, _highpass(rep_band, params.band_low_hz, sample_rate)[keep])
            rep_band = rep_band[keep]
            rms_error, nrmse = _nrmse(ref_band, rep_band)
            varies = nrmse is not None and float(np.std(rep_band)) > 0
            correlation = float(np.corrcoef(ref_band, rep_band)[0, 1]) if varies else None
            del rep_band

            transfer = p_xy / np.maximum(p_xx, tiny)
            coherence = np.abs(p_xy) ** 2 / np.maximum(p_xx * p_yy, tiny)
            band = (frequency >= params.band_low_hz) & (frequency <= params.band_hz)
            coh = coherence[band] if band.any() else np.zeros(1)
            in_band_power = p_xx[band] if band.any() else np.zeros(1)
            energetic = in_band_power >= ENERGETIC_FRACTION * float(np.max(in_band_power)) \
                if np.max(in_band_power) > 0 else np.zeros(in_band_power.shape, dtype=bool)
            metrics = ChannelMetrics(
                channel=name,
                unit=CHANNEL_UNITS[name],
                rms_error=rms_error,
                nrmse=nrmse,
                nrmse_band=nrmse_band,
                correlation=correlation,
                mean_coherence=float(np.mean(coh)),
                min_coherence=float(np.min(coh)),
                bandwidth_hz=reproduced_bandwidth(frequency, np.abs(transfer), coherence, params),
                reference_rms=ref.rms,
                reference_rms_band=ref.rms_band,
                energetic_coherence=float(np.mean(coh[energetic])) if energetic.any() else None,
                energetic_bins=int(np.count_nonzero(energetic)),
                band_bins=int(coh.size) if band.any() else 0,
            )
            found.append((metrics, np.abs(transfer), np.angle(transfer), coherence, frequency))
        return found

    # the channels on COMPARE_THREADS threads (the zero-phase filters and the FFTs release the GIL); each channel's
    # operations are those of one serial pass, assembled in channel order
    if pool is not None:
        per_channel = list(pool.map(channel, range(len(CHANNELS))))
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=COMPARE_THREADS) as own:
            per_channel = list(own.map(channel, range(len(CHANNELS))))
    outputs = [({}, [], [], []) for _ in reproduced]  # channels, gains, phases, coherences of each reproduction
    frequency = per_channel[-1][-1][4] if per_channel[-1] else np.zeros(1)  # the same bins for every channel
    for found in per_channel:
        for (channels, gains, phases, coherences), (metrics, gain, phase, coherence, _) in zip(
                outputs, found, strict=True):
            channels[metrics.channel] = metrics
            gains.append(gain)
            phases.append(phase)
            coherences.append(coherence)
    results = []
    for channels, gains, phases, coherences in outputs:
        spectra = Spectra(frequency, np.array(gains), np.array(phases), np.array(coherences))
        for array in (spectra.gain, spectra.phase, spectra.coherence):
            array.flags.writeable = False
        results.append((channels, spectra))
    frequency.flags.writeable = False
    return results


def joint_metrics(
    t: np.ndarray,
    q: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    joint_names: tuple[str, ...],
    manipulability: np.ndarray,
    position_error: np.ndarray,
    orientation_error: np.ndarray,
    trim_steps: int,
) -> JointMetrics:
    """Margins, peak speed/acceleration ratios with their times, manipulability and tracking error."""
    speed = [_peak(velocity[:, j]) for j in range(q.shape[1])]  # per joint: no big temporaries
    accel = [_peak(acceleration[:, j]) for j in range(q.shape[1])]
    return _joint_metrics(t, q, speed, accel, q_min, q_max, v_max, a_max, joint_names, manipulability,
                          position_error, orientation_error, trim_steps)


def joint_metrics_of(
    t: np.ndarray,
    q: np.ndarray,
    period: float,
    q_min: np.ndarray,
    q_max: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    joint_names: tuple[str, ...],
    manipulability: np.ndarray,
    position_error: np.ndarray,
    orientation_error: np.ndarray,
    trim_steps: int,
) -> JointMetrics:
    """:func:`joint_metrics` with q̇, q̈ by the central differences of
    :func:`pipeline.kinematics.imu.joint_derivatives`, one joint at a time (the same values from 1-D temporaries:
    no full-length (M, n) derivative arrays, 2 × 86 MB on an hour-long run)."""
    from pipeline.kinematics.imu import joint_derivatives

    speed, accel = [], []
    for j in range(q.shape[1]):
        velocity, acceleration = joint_derivatives(q[:, j], period)
        speed.append(_peak(velocity))
        accel.append(_peak(acceleration))
    return _joint_metrics(t, q, speed, accel, q_min, q_max, v_max, a_max, joint_names, manipulability,
                          position_error, orientation_error, trim_steps)


def joint_metrics_from_peaks(
    t: np.ndarray, q: np.ndarray, speed: list[tuple[int, float]], accel: list[tuple[int, float]],
    q_min: np.ndarray, q_max: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, joint_names: tuple[str, ...],
    manipulability: np.ndarray, position_error: np.ndarray, orientation_error: np.ndarray, trim_steps: int,
) -> JointMetrics:
    """:func:`joint_metrics` with the peaks of |q̇| and |q̈| given: per joint (first sample of the largest |value|,
    that |value|), as a caller that differenced q block by block found them."""
    return _joint_metrics(t, q, speed, accel, q_min, q_max, v_max, a_max, joint_names, manipulability,
                          position_error, orientation_error, trim_steps)


def _peak(values: np.ndarray) -> tuple[int, float]:
    """(first sample of the largest |value|, that |value|)."""
    at = int(np.argmax(np.abs(values)))
    return at, float(abs(values[at]))


def _joint_metrics(t: np.ndarray, q: np.ndarray, speed: list[tuple[int, float]], accel: list[tuple[int, float]],
                   q_min: np.ndarray, q_max: np.ndarray, v_max: np.ndarray, a_max: np.ndarray,
                   joint_names: tuple[str, ...], manipulability: np.ndarray, position_error: np.ndarray,
                   orientation_error: np.ndarray, trim_steps: int) -> JointMetrics:
    margin = np.minimum(q.min(axis=0) - q_min, q_max - q.max(axis=0))
    keep = slice(min(trim_steps, max(0, len(t) - 1)), None)
    return JointMetrics(
        joint_names=tuple(joint_names),
        margin=tuple(float(x) for x in margin),
        peak_speed_ratio=tuple(float(peak / v_max[j]) for j, (_, peak) in enumerate(speed)),
        peak_speed_time=tuple(float(t[i]) for i, _ in speed),
        peak_acceleration_ratio=tuple(float(peak / a_max[j]) for j, (_, peak) in enumerate(accel)),
        peak_acceleration_time=tuple(float(t[i]) for i, _ in accel),
        min_manipulability=float(np.min(manipulability)),
        max_position_error=float(np.max(np.linalg.norm(position_error[keep], axis=1))),
        max_orientation_error=float(np.max(orientation_error[keep])),
    )


def verdict(
    mode: Literal["accel", "gyro"],
    channels: Mapping[str, ChannelMetrics],
    joints: JointMetrics,
    thresholds: Thresholds,
    params: MetricsParams,
    extra_failures: tuple[str, ...] = (),
    extra_warnings: tuple[str, ...] = (),
    limit_sources: LimitSources | None = None,
    vertical: VerticalReproduction | None = None,
) -> Verdict:
    """Compare the metrics with the thresholds; failures and warnings in plain words.

    A judged channel's NRMSE is judged only if its reference RMS reaches the ``min_judged_rms_*`` threshold, its
    band NRMSE and coherence only if the reference's 0.2–10 Hz RMS does (:func:`energy_gate`); what is left
    out is listed in ``skipped``. Acceleration limits fail the run only where ``limit_sources`` says they are hard:
    per joint by its limit policy when it carries one (published, or estimated under strict limits; issue 24,
    :func:`joint_limit_messages`), else when it says they are published (None: treated as published, the
    behaviour before limit sources existed).
    """
    failures: list[str] = list(extra_failures)
    warnings: list[str] = list(extra_warnings)
    skipped: list[str] = []
    band = f"{params.band_low_hz:g}–{params.band_hz:g} Hz"
    judged_any = False
    for name in MODE_CHANNELS[mode]:
        metric = channels[name]
        numbers = (metric.rms_error, metric.nrmse, metric.nrmse_band, metric.mean_coherence)
        if not all(value is None or np.isfinite(value) for value in numbers):  # nan > limit is False: refuse here
            failures.append(
                f"{name}: the metrics are not finite numbers (the reference or reproduced signal overflows or holds "
                "non-finite values); check the input data"
            )
            continue
        whole, in_band, notes = energy_gate(metric, thresholds, params)
        skipped += notes
        judged_any = judged_any or whole or in_band
        if metric.nrmse is None:
            warnings.append(f"{name}: the reference does not vary, NRMSE undefined (RMS error {metric.rms_error:.3g})")
        elif whole and metric.nrmse > thresholds.max_nrmse:
            failures.append(f"{name}: NRMSE {100 * metric.nrmse:.1f} % above {100 * thresholds.max_nrmse:.1f} %")
        if in_band and metric.nrmse_band is not None and metric.nrmse_band > thresholds.max_nrmse:
            failures.append(
                f"{name}: NRMSE over {band} {100 * metric.nrmse_band:.1f} % above {100 * thresholds.max_nrmse:.1f} %"
            )
        coherence, where = metric.mean_coherence, band
        if metric.energetic_coherence is not None and metric.energetic_bins < metric.band_bins:
            coherence = metric.energetic_coherence
            where = (f"the {metric.energetic_bins} of {metric.band_bins} bins in {band} holding energy "
                     f"(reference PSD ≥ {100 * ENERGETIC_FRACTION:g} % of its in-band peak)")
        if in_band and metric.nrmse is not None and coherence < thresholds.min_coherence:
            failures.append(f"{name}: mean coherence {coherence:.3f} over {where} below {thresholds.min_coherence:.2f}")
    if all(channels[name].nrmse is None for name in MODE_CHANNELS[mode]):
        failures.append(
            f"none of the judged channels ({', '.join(MODE_CHANNELS[mode])}) varies in this run: there is nothing "
            "to validate; choose a run with motion on them"
        )
    elif not judged_any:
        failures.append(
            f"none of the judged channels ({', '.join(MODE_CHANNELS[mode])}) holds enough energy to be judged "
            "(see skipped): there is nothing to validate; choose a run with motion on them or lower "
            "thresholds.min_judged_rms_*"
        )
    if mode == "accel" and channels["fz"].nrmse is not None:
        warnings.append(vertical_message(channels["fz"], vertical))
    context = [channel_context(mode, name, channels[name]) for name in CHANNELS
               if name not in MODE_CHANNELS[mode] and not (mode == "accel" and name == "fz")]
    failures_, warnings_ = joint_limit_messages(joints, thresholds, limit_sources)
    failures += failures_
    warnings += warnings_
    if joints.min_manipulability < thresholds.min_manipulability:
        failures.append(
            f"manipulability drops to {joints.min_manipulability:.2e} (minimum {thresholds.min_manipulability:.1e}):"
            " the arm passes near a singularity"
        )
    if joints.max_position_error > thresholds.max_position_error:
        failures.append(
            f"CLIK position error reaches {1000 * joints.max_position_error:.2f} mm "
            f"(limit {1000 * thresholds.max_position_error:.2f} mm)"
        )
    if joints.max_orientation_error > thresholds.max_orientation_error:
        failures.append(
            f"CLIK orientation error reaches {np.degrees(joints.max_orientation_error):.3f}° "
            f"(limit {np.degrees(thresholds.max_orientation_error):.3f}°)"
        )
    return Verdict(passed=not failures, failures=tuple(failures), warnings=tuple(warnings), skipped=tuple(skipped),
                   context=tuple(context), limit_source=limit_source_text(limit_sources))


def joint_limit_messages(joints: JointMetrics, thresholds: Thresholds, limit_sources: LimitSources | None
                         ) -> tuple[list[str], list[str]]:
    """Failures and warnings for the joints' position margin, speed and acceleration, each naming the limit's
    source when ``limit_sources`` carries the robot's :class:`~pipeline.kinematics.limit_policy.LimitPolicy`.

    A published limit (or any limit under strict limits) fails the run; an estimated acceleration limit warns
    (issue 13, issue 24), and where the program checker will still refuse it (a joint nothing published guards)
    the warning says so and why. Without a policy, ``limit_sources.acceleration_published`` decides for every
    joint (None: treated as published, the behaviour before limit sources existed).
    """
    failures: list[str] = []
    warnings: list[str] = []
    policy = None if limit_sources is None else limit_sources.policy
    published = True if limit_sources is None else limit_sources.acceleration_published

    def of(kind: str, j: int, extra: str = "") -> str:
        """`` (its source[; extra])`` when a policy names it, else ``""``."""
        if policy is None:
            return ""
        return f" ({policy.limit(kind, j).source}{extra})"  # type: ignore[arg-type]

    for j, name in enumerate(joints.joint_names):
        label = f"joint {j + 1} ({name})"
        ratio, at = joints.peak_speed_ratio[j], joints.peak_speed_time[j]
        speed = f"{label} reaches {100 * ratio:.0f} % of its speed limit{of('velocity', j)} at {at:.1f} s"
        if exceeds(ratio, thresholds.max_speed_ratio):
            soft = policy is not None and not policy.limit("velocity", j).hard  # an estimated speed (none today)
            (warnings if soft else failures).append(speed)
        elif exceeds(ratio, 0.8 * thresholds.max_speed_ratio):
            warnings.append(speed)
        ratio, at = joints.peak_acceleration_ratio[j], joints.peak_acceleration_time[j]
        limit = None if policy is None else policy.limit("acceleration", j)
        hard = published if limit is None else limit.hard
        if exceeds(ratio, thresholds.max_acceleration_ratio) and not hard:
            why = "" if limit is None else f"; {limit.reason}"
            value = "" if limit is None or limit.value is None else f" {limit.value:.3g} rad/s²"
            warnings.append(f"{label} reaches {100 * ratio:.0f} % of its estimated acceleration limit{value}"
                            f"{of('acceleration', j)} at {at:.1f} s (not a failure: the manufacturer publishes no "
                            f"acceleration limit{why})")
        elif exceeds(ratio, thresholds.max_acceleration_ratio):
            strict = f"; {limit.reason}" if limit is not None and not limit.published else ""
            failures.append(f"{label} reaches {100 * ratio:.0f} % of its acceleration limit"
                            f"{of('acceleration', j, strict)} at {at:.1f} s")
        elif exceeds(ratio, 0.8 * thresholds.max_acceleration_ratio):
            warnings.append(f"{label} reaches {100 * ratio:.0f} % of its acceleration limit{of('acceleration', j)} "
                            f"at {at:.1f} s")
        if joints.margin[j] < thresholds.min_joint_margin:
            failures.append(
                f"{label} comes within {np.degrees(joints.margin[j]):.1f}° of its position limit{of('position', j)} "
                f"(minimum {np.degrees(thresholds.min_joint_margin):.1f}°)"
            )
    return failures, warnings


def judged_rms_threshold(channel: str, thresholds: Thresholds) -> float:
    """The reference RMS a channel must reach to be judged (m/s² for f, rad/s for ω)."""
    if channel.startswith("f"):
        return thresholds.min_judged_rms_specific_force
    return thresholds.min_judged_rms_angular_rate


def energy_gate(metric: ChannelMetrics, thresholds: Thresholds, params: MetricsParams
                ) -> tuple[bool, bool, list[str]]:
    """(judge the whole-band NRMSE, judge the band NRMSE and coherence, notes on what is skipped and why)."""
    level = judged_rms_threshold(metric.channel, thresholds)
    band = f"{params.band_low_hz:g}–{params.band_hz:g} Hz"
    notes: list[str] = []
    whole = metric.reference_rms >= level
    in_band = metric.reference_rms_band >= level
    if metric.nrmse is not None and not whole:
        notes.append(f"{metric.channel}: NRMSE not judged — the reference holds {metric.reference_rms:.3g} "
                     f"{metric.unit} RMS, below the {level:g} {metric.unit} judging threshold (NRMSE "
                     f"{100 * metric.nrmse:.1f} %, RMS error {metric.rms_error:.3g} {metric.unit})")
    if metric.nrmse is not None and not in_band:
        notes.append(f"{metric.channel}: coherence and NRMSE over {band} not judged — {metric.reference_rms_band:.3g} "
                     f"{metric.unit} RMS in that band, below {level:g} {metric.unit} (coherence "
                     f"{metric.mean_coherence:.3f})")
    return whole, in_band, notes


_NOT_JUDGED_WHY = {
    ("accel", "wx"): "accel mode tilts the sensor to let gravity supply sustained f_x/f_y, so the gyro sees "
    "the tilt rate, not the train's roll rate; test gyroscopes in gyro mode",
    ("accel", "wy"): "accel mode tilts the sensor to let gravity supply sustained f_x/f_y, so the gyro sees "
    "the tilt rate, not the train's pitch rate; test gyroscopes in gyro mode",
    ("accel", "wz"): "yaw is the free degree of freedom of accel mode (the sensor does not yaw with the train)",
    ("gyro", "fx"): "gyro mode reproduces the attitude, not the translation: the accelerometer sees gravity "
    "rotated by the attitude; test accelerometers in accel mode",
    ("gyro", "fy"): "gyro mode reproduces the attitude, not the translation: the accelerometer sees gravity "
    "rotated by the attitude; test accelerometers in accel mode",
    ("gyro", "fz"): "gyro mode reproduces the attitude, not the translation; test accelerometers in accel mode",
}


def channel_context(mode: str, name: str, metric: ChannelMetrics) -> str:
    """One line for a channel the mode does not judge: why, and its figures next to the size of the signal."""
    why = _NOT_JUDGED_WHY.get((mode, name), "not judged in this mode")
    if metric.nrmse is None:
        size = f"the reference does not vary; reproduced RMS error {metric.rms_error:.3g} {metric.unit}"
    else:
        size = (f"reference {metric.reference_rms:.3g} {metric.unit} RMS, error {metric.rms_error:.3g} "
                f"{metric.unit} RMS (NRMSE {100 * metric.nrmse:.0f} % of a signal this size)")
    return f"{name} (not judged: {why}): {size}"


def vertical_message(metric: ChannelMetrics, vertical: VerticalReproduction | None) -> str:
    """The fz warning of accel mode: the real cause and the band in which vertical force is reproduced."""
    head = f"fz: NRMSE {100 * (metric.nrmse or 0.0):.0f} % (not judged)"
    if vertical is None:
        return (f"{head} — the vertical channel is translation only (high-pass and drift compensator): sustained "
                "vertical specific force cannot be reproduced, and the filters' phase lead leaves an error at low "
                "frequency")
    errors = ", ".join(f"{e:.2f} at {f:g} Hz" for f, e in vertical.error_at)
    if vertical.predicted_band_hz is None:
        band = f"nowhere below the band edge within {100 * vertical.tolerance:.0f} %"
    else:
        low, high = vertical.predicted_band_hz
        band = f"within {100 * vertical.tolerance:.0f} % from {low:.2g} to {high:g} Hz"
    measured = ("" if vertical.measured_band_hz is None else
                f" (measured on this run: {vertical.measured_band_hz[0]:.2g}–{vertical.measured_band_hz[1]:.2g} Hz)")
    knobs = "; ".join(f"halving {knob}: {e:.2f} at 1 Hz" for knob, e in vertical.error_1hz_halved)
    return (f"{head} — cause: phase lead and gain loss of the vertical high-pass (order {vertical.order}, "
            f"{vertical.cutoff_hz:g} Hz) and drift compensator ({vertical.drift_cutoff_hz:g} Hz): |1 − H| = {errors}; "
            f"vertical specific force is reproduced {band}{measured}; knob: accel_washout.translation_z.cutoff_hz "
            "(lower widens the band downwards and costs vertical travel)"
            + (f" ({knobs}; the drift cutoff is shared with x and y)" if knobs else ""))


def limit_source_text(sources: LimitSources | None) -> str:
    """How the verdict used the joint limits."""
    if sources is not None and sources.policy is not None:
        return sources.policy.summary()
    if sources is None:
        return "joint limits: source not stated; acceleration limits treated as published (failures)"
    if sources.acceleration_published:
        return f"velocity: {sources.velocity}; acceleration: {sources.acceleration} (published: failures)"
    return (f"velocity: {sources.velocity}; acceleration: {sources.acceleration} — not published by the "
            "manufacturer, so exceeding it is a warning, not a failure")
