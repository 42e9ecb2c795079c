"""Metrics against closed forms: NRMSE of a scaled copy, H1 of a known filter, coherence with noise,
bandwidth of a Butterworth low-pass, verdict wording."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from pipeline.evaluation.metrics import (
    CHANNELS,
    JointMetrics,
    MetricsParams,
    Thresholds,
    signal_metrics,
    verdict,
)

RATE = 500.0


def _broadband(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    white = rng.normal(size=(n, 6))
    sos = signal.butter(2, 40.0, fs=RATE, output="sos")  # energy well past 10 Hz
    return signal.sosfilt(sos, white, axis=0)


def test_nrmse_of_a_scaled_copy_is_the_scale_error():
    reference = _broadband(60 * int(RATE))
    channels, _ = signal_metrics(reference, 1.05 * reference, RATE, MetricsParams())
    for name in CHANNELS:
        assert channels[name].nrmse == pytest.approx(0.05, rel=3e-3)  # RMS(error)/std = 0.05·sqrt(1 + (mean/std)²)
        assert channels[name].nrmse_band == pytest.approx(0.05, rel=3e-3)
        assert channels[name].correlation == pytest.approx(1.0, abs=1e-12)
        assert channels[name].mean_coherence == pytest.approx(1.0, abs=1e-9)


def test_the_trimmed_ends_do_not_count():
    """metrics.trim seconds at each end are left out: a reproduction wrecked in the first and last second only
    scores the NRMSE of the middle (0 here), with trim = 2 s."""
    reference = _broadband(30 * int(RATE), seed=2)
    reproduced = reference.copy()
    second = int(RATE)
    reproduced[:second] += 5.0
    reproduced[-second:] -= 5.0
    channels, _ = signal_metrics(reference, reproduced, RATE, MetricsParams(trim=2.0))
    for name in CHANNELS:
        assert channels[name].nrmse == pytest.approx(0.0, abs=1e-9)


def test_a_coherence_threshold_above_one_is_refused():
    """Coherence lies in [0, 1] by definition: a minimum above 1 could never be met, so it is bad input."""
    from pipeline.errors import ParameterError
    from pipeline.paramtypes import validate

    with pytest.raises(ParameterError, match=r"^thresholds\.min_coherence"):
        validate(Thresholds, {"min_coherence": 1.01}, prefix="thresholds")
    assert validate(Thresholds, {"min_coherence": 1.0}, prefix="thresholds").min_coherence == 1.0


def test_h1_estimate_matches_the_analytic_response_of_a_known_filter():
    reference = _broadband(120 * int(RATE), seed=1)
    b, a = signal.butter(2, 5.0, fs=RATE)  # reproduced = 5 Hz low-pass of the reference
    reproduced = signal.lfilter(b, a, reference, axis=0)
    _, spectra = signal_metrics(reference, reproduced, RATE, MetricsParams(segment=4.0))
    frequency = spectra.frequency
    _, expected = signal.freqz(b, a, worN=frequency, fs=RATE)
    band = (frequency > 0.5) & (frequency < 20)
    np.testing.assert_allclose(spectra.gain[0, band], np.abs(expected[band]), rtol=0.03)
    np.testing.assert_allclose(spectra.phase[0, band], np.angle(expected[band]), atol=0.05)


def test_coherence_follows_the_signal_to_noise_ratio():
    """Independent white noise of variance σ² added to a white reference of variance 1: γ² = 1/(1 + σ²)."""
    rng = np.random.default_rng(2)
    n = 200 * int(RATE)
    reference = rng.normal(size=(n, 6))
    reproduced = reference + rng.normal(scale=1.0, size=(n, 6))
    _, spectra = signal_metrics(reference, reproduced, RATE, MetricsParams(segment=2.0))
    band = (spectra.frequency > 1) & (spectra.frequency < 100)
    assert np.mean(spectra.coherence[:, band]) == pytest.approx(0.5, abs=0.02)


def test_reproduced_bandwidth_of_a_butterworth_low_pass():
    """A zero-phase Butterworth low-pass |H| = 1/(1 + (f/fc)^2n) falls by 1 dB at f = fc·(10^0.05 − 1)^(1/2n)."""
    reference = _broadband(120 * int(RATE), seed=3)
    cutoff, order = 8.0, 4
    sos = signal.butter(order, cutoff, fs=RATE, output="sos")
    reproduced = signal.sosfiltfilt(sos, reference, axis=0)  # zero phase: only the gain matters
    params = MetricsParams(segment=10.0, band_hz=20.0)
    channels, _ = signal_metrics(reference, reproduced, 1.0 * RATE, params)
    # forward-backward filtering squares the magnitude: |H_ff| = 1/(1 + (f/fc)^2n), which is −1 dB where
    # 1 + (f/fc)^2n = 10^(1/20)
    expected = cutoff * (10**0.05 - 1) ** (1 / (2 * order))
    for name in CHANNELS:
        assert channels[name].bandwidth_hz == pytest.approx(expected, abs=0.25)


def test_constant_reference_has_no_nrmse():
    reference = np.tile([0.0, 0.0, 9.81, 0.0, 0.0, 0.0], (20 * int(RATE), 1))
    channels, _ = signal_metrics(reference, reference + 1e-3, RATE, MetricsParams())
    assert channels["fz"].nrmse is None
    assert channels["fz"].rms_error == pytest.approx(1e-3, rel=1e-6)


def _joints(**changes) -> JointMetrics:
    values = dict(
        joint_names=tuple(f"joint_{i}" for i in range(1, 7)),
        margin=(0.5,) * 6,
        peak_speed_ratio=(0.1,) * 6,
        peak_speed_time=(1.0,) * 6,
        peak_acceleration_ratio=(0.1,) * 6,
        peak_acceleration_time=(1.0,) * 6,
        min_manipulability=0.3,
        max_position_error=1e-5,
        max_orientation_error=1e-5,
    )
    values.update(changes)
    return JointMetrics(**values)


def test_verdict_speaks_plainly():
    reference = _broadband(30 * int(RATE), seed=4)
    channels, _ = signal_metrics(reference, reference, RATE, MetricsParams())
    passed = verdict("accel", channels, _joints(), Thresholds(), MetricsParams())
    assert passed.passed and not passed.failures
    speeds = (0.1, 0.1, 0.1, 0.1, 0.97, 0.1)
    times = (1.0, 1.0, 1.0, 1.0, 41.3, 1.0)
    failed = verdict(
        "accel", channels, _joints(peak_speed_ratio=speeds, peak_speed_time=times), Thresholds(), MetricsParams()
    )
    assert not failed.passed
    assert "joint 5 (joint_5) reaches 97 % of its speed limit at 41.3 s" in failed.failures
    noisy = reference + np.random.default_rng(5).normal(scale=0.5 * reference.std(), size=reference.shape)
    channels, _ = signal_metrics(reference, noisy, RATE, MetricsParams())
    judged = verdict("gyro", channels, _joints(), Thresholds(), MetricsParams())
    assert any(f.startswith("wx: NRMSE") for f in judged.failures)


def test_welch_spectra_match_scipy():
    from pipeline.evaluation.metrics import welch_spectra

    rng = np.random.default_rng(6)
    x = rng.normal(size=20_000) + 0.3
    y = signal.lfilter([0.5, 0.3], [1.0, -0.2], x) + 0.1 * rng.normal(size=x.size)
    for nperseg in (256, 1001):
        frequency, p_xx, p_yy, p_xy = welch_spectra(x, y, RATE, nperseg, block=7)
        f_ref, pxx_ref = signal.welch(x, fs=RATE, nperseg=nperseg)
        _, pyy_ref = signal.welch(y, fs=RATE, nperseg=nperseg)
        _, pxy_ref = signal.csd(x, y, fs=RATE, nperseg=nperseg)
        np.testing.assert_allclose(frequency, f_ref)
        np.testing.assert_allclose(p_xx, pxx_ref, rtol=1e-10)
        np.testing.assert_allclose(p_yy, pyy_ref, rtol=1e-10)
        np.testing.assert_allclose(p_xy, pxy_ref, rtol=1e-10, atol=1e-14)


def test_widest_good_band_needs_two_bins_and_takes_the_longest_run():
    """The vertical reproduction's band: the longest contiguous run of good bins, first to last frequency; a single
    bin is no band (it has no width)."""
    from pipeline.evaluation.vertical import _widest_band

    f = np.arange(8) * 0.5
    assert _widest_band(f, np.array([0, 1, 1, 0, 1, 0, 0, 0], dtype=bool)) == (0.5, 1.0)  # two bins: a band
    assert _widest_band(f, np.array([1, 1, 0, 1, 1, 1, 0, 1], dtype=bool)) == (1.5, 2.5)  # the longest of three
    assert _widest_band(f, np.array([0, 1, 0, 1, 0, 0, 0, 1], dtype=bool)) is None  # single bins only


def test_joint_metrics_by_hand():
    """Margins to the nearer limit, peak ratios at the first sample of the largest |value|, the CLIK errors after
    the trimmed start (a 5 m spike inside it does not count), a trim longer than the run keeps the last sample."""
    from pipeline.evaluation.metrics import joint_metrics

    t = np.arange(200) * 0.01
    q = np.column_stack([0.2 * np.sin(np.pi * t), -0.5 + 0.1 * t])
    velocity = np.zeros((200, 2))
    velocity[57, 0], velocity[90, 0] = -3.0, 3.0  # the first of two equal peaks counts
    velocity[10, 1] = 1.0
    acceleration = np.zeros((200, 2))
    acceleration[120, 1], acceleration[5, 0] = 10.0, -4.0
    position_error = np.zeros((200, 3))
    position_error[3] = [5.0, 0.0, 0.0]
    position_error[50] = [0.3, -0.4, 0.0]  # |e| = 0.5
    orientation_error = np.zeros(200)
    orientation_error[[2, 70]] = [1.0, 0.02]
    manipulability = np.linspace(0.5, 0.1, 200)
    joints = joint_metrics(t, q, velocity, acceleration, np.array([-1.0, -1.0]), np.array([0.5, 1.0]),
                           np.array([2.0, 4.0]), np.array([8.0, 20.0]), ("a", "b"), manipulability,
                           position_error, orientation_error, trim_steps=10)
    # q₀ ∈ [−0.2, 0.2]: min(−0.2 + 1, 0.5 − 0.2) = 0.3; q₁ ∈ [−0.5, −0.301]: min(−0.5 + 1, 1 + 0.301) = 0.5
    assert joints.margin == pytest.approx((0.3, 0.5), abs=1e-4)
    assert joints.peak_speed_ratio == pytest.approx((1.5, 0.25))
    assert joints.peak_speed_time == pytest.approx((0.57, 0.10))
    assert joints.peak_acceleration_ratio == pytest.approx((0.5, 0.5))
    assert joints.peak_acceleration_time == pytest.approx((0.05, 1.20))
    assert joints.min_manipulability == pytest.approx(0.1)
    assert (joints.max_position_error, joints.max_orientation_error) == pytest.approx((0.5, 0.02))
    assert joints.joint_names == ("a", "b")
    late = joint_metrics(t, q, velocity, acceleration, np.array([-1.0, -1.0]), np.array([0.5, 1.0]),
                         np.array([2.0, 4.0]), np.array([8.0, 20.0]), ("a", "b"), manipulability,
                         position_error, orientation_error, trim_steps=500)
    assert (late.max_position_error, late.max_orientation_error) == (0.0, 0.0)


def test_joint_metrics_of_a_parabola_take_its_exact_derivatives():
    """q = ½·a·t² + v₀·t: differences are exact on a parabola at their midpoints, so the peak |q̇| is the last
    (backward) difference |v₀ + a·(t_end − T/2)| and |q̈| = a (the ratios against the limits, by hand)."""
    from pipeline.evaluation.metrics import joint_metrics_of

    period = 0.004
    t = np.arange(501) * period  # 0 … 2 s
    q = np.column_stack([0.5 * 1.5 * t**2 - 1.0 * t, 0.5 * -0.6 * t**2])
    zeros = np.zeros((t.size, 3))
    joints = joint_metrics_of(t, q, period, np.full(2, -5.0), np.full(2, 5.0), np.array([4.0, 2.4]),
                              np.array([3.0, 1.2]), ("a", "b"), np.ones(t.size), zeros, np.zeros(t.size), 0)
    end = 2.0 - period / 2
    assert joints.peak_speed_ratio == pytest.approx((abs(-1.0 + 1.5 * end) / 4.0, 0.6 * end / 2.4), rel=1e-9)
    assert joints.peak_acceleration_ratio == pytest.approx((0.5, 0.5), rel=1e-6)  # 1.5/3, 0.6/1.2
    assert joints.peak_speed_time == pytest.approx((2.0, 2.0))


def test_reproduced_bandwidth_stops_at_the_first_bad_bin_above_the_band_floor():
    """Bins from band_low_hz upward, each good if coherence ≥ level and |H| within ±tolerance dB: the bandwidth is
    the last good bin before the first bad one (bins below band_low_hz do not count)."""
    from pipeline.evaluation.metrics import reproduced_bandwidth

    params = MetricsParams(band_low_hz=1.0, coherence_level=0.9, gain_tolerance_db=1.0)
    frequency = np.arange(11.0)
    gain = np.ones(11)
    coherence = np.ones(11)
    gain[0] = 5.0  # below the band floor
    assert reproduced_bandwidth(frequency, gain, coherence, params) == 10.0
    edge = 10 ** (1.0 / 20.0)
    gain[6] = edge * 1.001
    assert reproduced_bandwidth(frequency, gain, coherence, params) == 5.0
    gain[6] = edge * 0.999  # inside the tolerance
    gain[8] = 0.999 / edge  # below −1 dB
    assert reproduced_bandwidth(frequency, gain, coherence, params) == 7.0
    coherence[3] = 0.899
    assert reproduced_bandwidth(frequency, gain, coherence, params) == 2.0
    coherence[1] = 0.5
    assert reproduced_bandwidth(frequency, gain, coherence, params) == 0.0


def _perfect_channels() -> dict:
    """Hand-made metrics of a perfect reproduction of a well-excited reference on every channel."""
    from pipeline.evaluation.metrics import CHANNEL_UNITS, ChannelMetrics

    return {name: ChannelMetrics(name, CHANNEL_UNITS[name], rms_error=0.0, nrmse=0.0, nrmse_band=0.0, correlation=1.0,
                                 mean_coherence=1.0, min_coherence=1.0, bandwidth_hz=10.0, reference_rms=1.0,
                                 reference_rms_band=1.0) for name in CHANNELS}


def test_verdict_fails_on_each_joint_figure_beyond_its_threshold_with_the_numbers():
    """Manipulability below its minimum, CLIK position and orientation errors above theirs each fail the run with
    the figure and the limit in the message (mm and degrees by hand); exactly at the thresholds it passes."""
    thresholds = Thresholds()  # 1e-3 manipulability, 1 mm, 0.1°
    channels = _perfect_channels()
    assert verdict("gyro", channels, _joints(min_manipulability=1e-3, max_position_error=1e-3,
                                             max_orientation_error=np.radians(0.1)), thresholds,
                   MetricsParams()).passed
    cases = [
        (_joints(min_manipulability=5e-4), "manipulability drops to 5.00e-04 (minimum 1.0e-03): the arm passes near "
                                           "a singularity"),
        (_joints(max_position_error=2.5e-3), "CLIK position error reaches 2.50 mm (limit 1.00 mm)"),
        (_joints(max_orientation_error=np.radians(0.25)), "CLIK orientation error reaches 0.250° (limit 0.100°)"),
    ]
    for joints, message in cases:
        result = verdict("gyro", channels, joints, thresholds, MetricsParams())
        assert not result.passed and result.failures == (message,)


def test_verdict_refuses_non_finite_metrics_and_a_run_with_nothing_to_judge():
    """A NaN metric (nan > limit is False) is a failure naming the channel, not a silent pass; judged channels
    that do not vary, or hold too little energy, leave nothing to validate: a failure saying so."""
    import dataclasses

    channels = _perfect_channels()
    channels["wy"] = dataclasses.replace(channels["wy"], nrmse=float("nan"))
    result = verdict("gyro", channels, _joints(), Thresholds(), MetricsParams())
    assert not result.passed
    assert result.failures == ("wy: the metrics are not finite numbers (the reference or reproduced signal overflows "
                               "or holds non-finite values); check the input data",)
    still = {**channels, **{name: dataclasses.replace(channels[name], nrmse=None) for name in ("wx", "wy", "wz")}}
    assert verdict("gyro", still, _joints(), Thresholds(), MetricsParams()).failures[0].startswith(
        "none of the judged channels (wx, wy, wz) varies in this run")
    faint = {**channels, **{name: dataclasses.replace(channels[name], reference_rms=1e-4, reference_rms_band=1e-4)
                            for name in ("fx", "fy")}}
    faint_result = verdict("accel", faint, _joints(), Thresholds(), MetricsParams())
    assert any(f.startswith("none of the judged channels (fx, fy) holds enough energy") for f in faint_result.failures)
    assert verdict("accel", channels, _joints(), Thresholds(), MetricsParams()).passed


def test_segment_note_by_hand_and_a_joint_near_its_position_limit_fails():
    """30 s at 100 Hz with 2 s trimmed each end: 26 s judged, so a Welch segment is at most 2·2600 // 8 = 650
    samples (7 half-overlapping segments), 6.5 s instead of 10 s: the note says so with 1/6.5 = 0.15 Hz; at 120 s
    nothing is shortened. A joint 0.01 rad (0.6°) from its limit fails against the 0.05 rad (2.9°) minimum."""
    from pipeline.evaluation.metrics import segment_note

    assert segment_note(3000, 100.0, MetricsParams()) == (
        "metrics.segment 10 s shortened to 6.5 s: the judged run holds 26 s and coherence needs 7 averaged "
        "segments (frequency resolution 0.15 Hz)")
    assert segment_note(12_000, 100.0, MetricsParams()) is None
    result = verdict("gyro", _perfect_channels(), _joints(margin=(0.5, 0.01, 0.5, 0.5, 0.5, 0.5)), Thresholds(),
                     MetricsParams())
    assert not result.passed and len(result.failures) == 1
    assert result.failures[0].startswith("joint 2 (joint_2) comes within 0.6° of its position limit")
    assert result.failures[0].endswith("(minimum 2.9°)")
    assert verdict("gyro", _perfect_channels(), _joints(margin=(0.05,) * 6), Thresholds(), MetricsParams()).passed


def test_the_spectra_use_the_segment_the_judged_part_of_the_run_allows():
    """30 s at 100 Hz: with 2 s trimmed at each end 26 s are judged, so a Welch segment holds at most
    2·2600 // 8 = 650 samples (7 half-overlapping segments); without the trim 2·3000 // 8 = 750; at 120 s the
    10-s segment (1000 samples) fits. The spectra's bins are then those of a real FFT of that many samples."""
    rate = 100.0
    for seconds, trim, nperseg in ((30, 2.0, 650), (30, 0.0, 750), (120, 2.0, 1000)):
        reference = signal.sosfilt(signal.butter(2, 20.0, fs=rate, output="sos"),
                                   np.random.default_rng(5).normal(size=(seconds * int(rate), 6)), axis=0)
        _, spectra = signal_metrics(reference, 0.9 * reference, rate, MetricsParams(trim=trim))
        np.testing.assert_allclose(spectra.frequency, np.fft.rfftfreq(nperseg, 1.0 / rate), rtol=0, atol=1e-12,
                                   err_msg=f"{seconds} s, trim {trim} s")


def test_the_vertical_message_states_the_tolerance_band_and_knobs_in_words():
    """The fz warning of accel mode written out by hand from a hand-made VerticalReproduction: tolerance 0.25 is
    "25 %", with a predicted band ("from 0.31 to 10 Hz") and without one ("nowhere below the band edge"), the
    measured band and each halved knob's error at 1 Hz."""
    from pipeline.evaluation.metrics import VerticalReproduction, vertical_message

    fz = dataclasses.replace(_perfect_channels()["fz"], nrmse=0.62)
    vertical = VerticalReproduction(error_at=((0.5, 0.8), (1.0, 0.3)), predicted_band_hz=(0.3125, 10.0),
                                    measured_band_hz=(0.41, 6.5), tolerance=0.25, cutoff_hz=0.4, order=2,
                                    drift_cutoff_hz=0.05,
                                    error_1hz_halved=(("accel_washout.translation_z.cutoff_hz", 0.12),))
    head = ("fz: NRMSE 62 % (not judged) — cause: phase lead and gain loss of the vertical high-pass (order 2, "
            "0.4 Hz) and drift compensator (0.05 Hz): |1 − H| = 0.80 at 0.5 Hz, 0.30 at 1 Hz; vertical specific "
            "force is reproduced ")
    tail = ("; knob: accel_washout.translation_z.cutoff_hz (lower widens the band downwards and costs vertical "
            "travel) (halving accel_washout.translation_z.cutoff_hz: 0.12 at 1 Hz; the drift cutoff is shared "
            "with x and y)")
    assert vertical_message(fz, vertical) == (head + "within 25 % from 0.31 to 10 Hz (measured on this run: "
                                              "0.41–6.5 Hz)" + tail)
    nowhere = dataclasses.replace(vertical, predicted_band_hz=None, measured_band_hz=None)
    assert vertical_message(fz, nowhere) == head + "nowhere below the band edge within 25 %" + tail


def test_a_trim_longer_than_half_the_run_is_shortened_to_leave_the_middle_half():
    """metrics.trim cuts trim·rate samples at each end unless that leaves fewer than 8 (2·cut ≥ n − 8): then
    cut = (n − 8)//4 at each end. 100 samples at 10 Hz: trim 4.6 s (46 each end, 2·46 ≥ 92) → 23; trim 4.5 s → 45
    (90 < 92: 10 samples left); trim 0 → the whole run. The metrics of such a short run are then computed."""
    from pipeline.evaluation.metrics import _trim_slice

    assert _trim_slice(100, 10.0, 4.5) == slice(45, 55)
    assert _trim_slice(100, 10.0, 4.6) == slice(23, 77)
    assert _trim_slice(100, 10.0, 4.0) == slice(40, 60)
    assert _trim_slice(100, 10.0, 0.0) == slice(0, 100)
    assert _trim_slice(9, 10.0, 1.0) == slice(0, 9)  # (9 − 8)//4 = 0
    reference = _broadband(4 * int(RATE), seed=2)  # 4 s at 500 Hz, default trim 2 s: cut (2000 − 8)//4 = 498
    channels, _ = signal_metrics(reference, 0.5 * reference, RATE, MetricsParams())
    assert all(np.isfinite(channels[name].nrmse) and channels[name].nrmse > 0.4 for name in CHANNELS)


def test_a_band_without_a_single_spectral_bin_reports_zero_coherence_not_a_crash():
    """Welch segments of 1 s give bins at whole hertz: a 0.2–0.3 Hz band holds none. The channel then reports
    coherence 0 (mean and minimum), no band bins and no energetic coherence, and the bandwidth from the bins above
    band_low_hz as usual."""
    reference = _broadband(20 * int(RATE), seed=6)
    params = MetricsParams(band_low_hz=0.2, band_hz=0.3, segment=1.0, trim=0.5)
    channels, spectra = signal_metrics(reference, reference, RATE, params)
    assert spectra.frequency[1] == pytest.approx(1.0)
    for metric in channels.values():
        assert (metric.mean_coherence, metric.min_coherence, metric.band_bins) == (0.0, 0.0, 0)
        assert metric.energetic_coherence is None and metric.energetic_bins == 0


def test_the_segment_note_counts_one_sample_less_as_shortened_and_grid_rounding_as_not() -> None:
    """``segment_note`` by hand (trim 0, 100 Hz, MIN_WELCH_SEGMENTS = 7, so the longest segment is ⌊2J/8⌋ samples of
    a judged run of J): a 10 s segment fits in J = 4000 (no note); at J = 3996 it loses one sample (999: "shortened
    to 9.99 s"); a 10.004 s segment is 1000 samples on the grid, which rounds, not shortens (no note)."""
    from pipeline.evaluation.metrics import MIN_WELCH_SEGMENTS, segment_note

    assert MIN_WELCH_SEGMENTS == 7
    exact = MetricsParams(trim=0.0, segment=10.0)
    assert segment_note(4000, 100.0, exact) is None
    note = segment_note(3996, 100.0, exact)
    assert note is not None and note.startswith("metrics.segment 10 s shortened to 9.99 s: the judged run holds 40 s")
    assert segment_note(4000, 100.0, MetricsParams(trim=0.0, segment=10.004)) is None
