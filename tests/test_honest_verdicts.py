"""Honest verdicts (issue 13): a near-empty channel cannot fail a run, the fz message states its cause and the
band in which vertical force is reproduced, non-judged channels come with their context, and estimated
acceleration limits warn instead of failing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pipeline
from pipeline.evaluation.metrics import (
    JointMetrics,
    LimitSources,
    MetricsParams,
    Thresholds,
    signal_metrics,
    verdict,
)
from pipeline.files.params import ParameterSet
from pipeline.scenario.runs import GRAVITY, Scenario
from pipeline.washout.filters import FilterParams

RATE = 500.0


def _joints(**changes) -> JointMetrics:
    values = dict(joint_names=tuple(f"joint_{i}" for i in range(1, 7)), margin=(0.5,) * 6,
                  peak_speed_ratio=(0.1,) * 6, peak_speed_time=(1.0,) * 6, peak_acceleration_ratio=(0.1,) * 6,
                  peak_acceleration_time=(1.0,) * 6, min_manipulability=0.3, max_position_error=1e-5,
                  max_orientation_error=1e-5)
    values.update(changes)
    return JointMetrics(**values)


def _signals(fx_rms: float, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """fy strong and reproduced exactly; fx of ``fx_rms`` reproduced with 80 % uncorrelated error."""
    rng = np.random.default_rng(seed)
    n = int(60 * RATE)
    t = np.arange(n) / RATE
    reference = np.zeros((n, 6))
    reference[:, 2] = GRAVITY
    reference[:, 1] = 0.5 * np.sin(2 * np.pi * 0.7 * t) + 0.2 * np.sin(2 * np.pi * 3.1 * t)
    fx = np.sin(2 * np.pi * 0.9 * t) + 0.7 * np.sin(2 * np.pi * 2.3 * t + 1.0) + 0.5 * np.sin(2 * np.pi * 5.3 * t)
    reference[:, 0] = fx * fx_rms / np.std(fx)
    reproduced = reference.copy()
    noise = rng.normal(size=n)
    reproduced[:, 0] += noise * 0.8 * fx_rms / np.std(noise)
    return reference, reproduced


def test_a_near_empty_channel_does_not_fail_a_run():
    thresholds, params = Thresholds(), MetricsParams()
    reference, reproduced = _signals(fx_rms=0.005)
    channels, _ = signal_metrics(reference, reproduced, RATE, params)
    assert channels["fx"].nrmse > thresholds.max_nrmse and channels["fx"].mean_coherence < thresholds.min_coherence
    judged = verdict("accel", channels, _joints(), thresholds, params)
    assert judged.passed, judged.failures
    assert any(note.startswith("fx: NRMSE not judged") and "0.02 m/s²" in note for note in judged.skipped)
    assert any(note.startswith("fx: coherence") for note in judged.skipped)
    # the same relative error on a channel that holds energy fails: the gate is what let the first one pass
    reference, reproduced = _signals(fx_rms=0.2)
    channels, _ = signal_metrics(reference, reproduced, RATE, params)
    loud = verdict("accel", channels, _joints(), thresholds, params)
    assert not loud.passed and any(f.startswith("fx: NRMSE") for f in loud.failures)
    # all judged channels near-empty: nothing to validate is still a failure
    quiet = reference.copy()
    quiet[:, :2] *= 1e-3
    channels, _ = signal_metrics(quiet, quiet, RATE, params)
    assert not verdict("accel", channels, _joints(), thresholds, params).passed


def test_coherence_is_judged_on_the_bins_that_hold_energy():
    """fx: a 0.5 Hz sinusoid reproduced exactly plus a faint broadband floor reproduced with independent noise:
    coherence is high where the energy is and low elsewhere; only the first counts. A broadband reference with
    the same noise still fails (all its bins hold energy)."""
    rng = np.random.default_rng(3)
    n = int(60 * RATE)
    t = np.arange(n) / RATE
    reference = np.zeros((n, 6))
    reference[:, 2] = GRAVITY
    reference[:, 1] = 0.3 * np.sin(2 * np.pi * 0.7 * t)
    reference[:, 0] = 0.3 * np.sin(2 * np.pi * 0.5 * t) + 0.002 * rng.normal(size=n)
    reproduced = reference.copy()
    reproduced[:, 0] = 0.3 * np.sin(2 * np.pi * 0.5 * t) + 0.002 * rng.normal(size=n)
    channels, _ = signal_metrics(reference, reproduced, RATE, MetricsParams())
    fx = channels["fx"]
    assert fx.mean_coherence < 0.5 and fx.energetic_coherence > 0.95 and 0 < fx.energetic_bins < fx.band_bins
    assert verdict("accel", channels, _joints(), Thresholds(), MetricsParams()).passed
    broadband = reference.copy()
    broadband[:, 0] = 0.2 * rng.normal(size=n)
    noisy = broadband.copy()
    noisy[:, 0] += 0.2 * rng.normal(size=n)
    channels, _ = signal_metrics(broadband, noisy, RATE, MetricsParams())
    failed = verdict("accel", channels, _joints(), Thresholds(), MetricsParams())
    assert any(f.startswith("fx: mean coherence") for f in failed.failures)


def test_non_judged_channels_come_with_context():
    reference, reproduced = _signals(fx_rms=0.2)
    reproduced[:, 5] = 0.01 * np.sin(np.arange(reference.shape[0]) / RATE)
    channels, _ = signal_metrics(reference, reproduced, RATE, MetricsParams())
    judged = verdict("accel", channels, _joints(), Thresholds(), MetricsParams())
    wz = [c for c in judged.context if c.startswith("wz")]
    assert wz and "free" in wz[0] and "does not vary" in wz[0]
    gyro = verdict("gyro", channels, _joints(), Thresholds(), MetricsParams())
    fx = [c for c in gyro.context if c.startswith("fx")]
    assert fx and "reference 0.2 m/s² RMS" in fx[0]


def test_estimated_acceleration_limits_warn_and_say_so():
    reference, reproduced = _signals(fx_rms=0.2)
    reproduced = reference.copy()
    channels, _ = signal_metrics(reference, reproduced, RATE, MetricsParams())
    fast = _joints(peak_acceleration_ratio=(0.1, 0.1, 1.4, 0.1, 0.1, 0.1))
    estimate = verdict("accel", channels, fast, Thresholds(), MetricsParams(),
                       limit_sources=LimitSources(False, "an estimate"))
    assert estimate.passed
    assert any("140 % of its estimated acceleration limit" in w for w in estimate.warnings)
    assert "not published" in estimate.limit_source
    published = verdict("accel", channels, fast, Thresholds(), MetricsParams(),
                        limit_sources=LimitSources(True, "datasheet"))
    assert not published.passed and "published" in published.limit_source
    short = dataclasses.replace(ParameterSet().scenario, name="tilt-step", duration=8.0)
    result_source = pipeline.run(None, dataclasses.replace(ParameterSet(), scenario=short))
    assert "not published by the manufacturer" in result_source.metrics.verdict.limit_source


def _vertical_run(washout) -> pipeline.Result:
    """fz: multisine 1–15 Hz, 0.5 m/s² RMS (as in issue 13), nothing else."""
    n = int(40 * RATE)
    t = np.arange(n) / RATE
    rng = np.random.default_rng(7)
    freqs = np.arange(1.0, 15.01, 0.25)
    z = sum(np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in freqs)
    fade = np.clip(t / 2.0, 0, 1) * np.clip((t[-1] - t) / 2.0, 0, 1)
    z *= fade * 0.5 / np.std(z * fade)
    force = np.zeros((n, 3))
    force[:, 2] = GRAVITY + z
    scenario = Scenario("vertical", t, force, np.zeros((n, 3)))
    params = dataclasses.replace(ParameterSet(), accel_washout=washout)
    return pipeline.run(scenario, params)


def test_fz_message_and_reproduced_band():
    default = ParameterSet().accel_washout
    result = _vertical_run(default)
    vertical = result.metrics.vertical
    low, high = vertical.predicted_band_hz
    assert high == pytest.approx(10.0) and 5.0 < low < 9.0
    measured = vertical.measured_band_hz
    assert measured is not None and measured[0] == pytest.approx(low, rel=0.25)
    message = next(w for w in result.metrics.verdict.warnings if w.startswith("fz:"))
    assert "phase lead" in message and "translation_z.cutoff_hz" in message and "expected limitation" not in message
    assert "0.66 at 1 Hz" in message  # |1 − H| of the default vertical chain (issue 13)
    # the knob: lower vertical and drift cutoffs move the reproduced band down, predicted and measured alike
    softer = dataclasses.replace(default, translation_z=FilterParams(order=2, cutoff_hz=0.02, damping=1.0),
                                 drift_cutoff_hz=0.1)
    lower = _vertical_run(softer).metrics.vertical
    assert lower.predicted_band_hz[0] < 0.6 * low
    assert lower.measured_band_hz is not None and lower.measured_band_hz[0] < 0.7 * measured[0]
    assert lower.measured_band_hz[0] == pytest.approx(lower.predicted_band_hz[0], rel=0.3)


def test_measured_vertical_band_stops_at_band_hz():
    """The measured band of fz from hand-made spectra (H = 1, coherence 1 up to 40 Hz; |1 − H| = 1 at 3 Hz): it
    is the widest run of good bins inside (0, band_hz], 3.5 … 10 Hz, never the good bins above band_hz."""
    from pipeline.evaluation.metrics import Spectra
    from pipeline.evaluation.vertical import vertical_reproduction

    frequency = np.arange(0.0, 40.01, 0.5)
    gain = np.ones((6, frequency.size))
    spectra = Spectra(frequency=frequency, gain=gain, phase=np.zeros_like(gain), coherence=np.ones_like(gain))
    metrics = MetricsParams()
    assert metrics.band_hz == 10.0
    result = vertical_reproduction(ParameterSet().accel_washout, spectra, Thresholds(), metrics)
    assert result.measured_band_hz == (0.5, 10.0)
    gain[2, frequency == 3.0] = 0.0
    result = vertical_reproduction(ParameterSet().accel_washout, spectra, Thresholds(), metrics)
    assert result.measured_band_hz == (3.5, 10.0)
    narrow = MetricsParams(band_hz=2.0)
    result = vertical_reproduction(ParameterSet().accel_washout, spectra, Thresholds(), narrow)
    assert result.measured_band_hz == (0.5, 2.0)
    # coherence: a bin below the level is not measured (the widest run is then 4 … 10 Hz, 13 bins, against 0.5 … 3 Hz,
    # 6 bins); one exactly at the level is
    gain[2, frequency == 3.0] = 1.0
    level = metrics.coherence_level
    spectra.coherence[2, frequency == 3.5] = level - 0.01
    result = vertical_reproduction(ParameterSet().accel_washout, spectra, Thresholds(), metrics)
    assert result.measured_band_hz == (4.0, 10.0)
    spectra.coherence[2, frequency == 3.5] = level
    result = vertical_reproduction(ParameterSet().accel_washout, spectra, Thresholds(), metrics)
    assert result.measured_band_hz == (0.5, 10.0)


def test_a_joint_clamped_exactly_at_its_limit_does_not_fail():
    """The CLIK clamps speed/acceleration at the limit; the measured ratio is 1 ± rounding (1.0000000000114 on
    UR10 traction). At the limit is not above it, with published limits too; 1e-6 above it still fails."""
    reference, _ = _signals(fx_rms=0.2)
    channels, _ = signal_metrics(reference, reference.copy(), RATE, MetricsParams())
    published = LimitSources(True, "datasheet")
    thresholds = dataclasses.replace(Thresholds(), max_speed_ratio=1.0)
    for field in ("peak_speed_ratio", "peak_acceleration_ratio"):
        at_limit = _joints(**{field: (0.1, 0.1, 1.0000000000114, 0.1, 0.1, 0.1)})
        judged = verdict("accel", channels, at_limit, thresholds, MetricsParams(), limit_sources=published)
        assert judged.passed, judged.failures
        assert any("100 %" in w for w in judged.warnings)  # still warned: it is at the limit
        above = _joints(**{field: (0.1, 0.1, 1.000001, 0.1, 0.1, 0.1)})
        assert not verdict("accel", channels, above, thresholds, MetricsParams(), limit_sources=published).passed
