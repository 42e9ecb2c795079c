"""Sensor results that were computed and never asserted (issue 22, round 2): each against an independent oracle.

- the least-squares standard errors and residual variance of the error fit, against a direct ``numpy.linalg.lstsq``
  fit of the sensor-axis design and the textbook covariance σ̂²·(DᵀD)⁻¹ (σ̂² = RSS/(n − 4));
- the unobservable parameters of an input that never varies get an infinite standard error, the others do not;
- the vectors-only A and b (accelerometer: I, 0; gyroscope: I and the mean of y − Rᵀx);
- the Welch segment length and the evenly spaced segment sample of a long record, against per-segment Hann
  periodograms averaged by hand;
- the Allan-curve reading (N, B, its τ, K) on curves written in closed form (IEEE Std 952-1997 Annex C), and the
  Allan deviation's shortest record and τ grid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.sensor.allan import BIAS_INSTABILITY_FACTOR, AllanCurve, allan_deviation, noise_terms
from pipeline.sensor.estimation import MAX_SEGMENTS, _Moments, _spectrum


def _noisy_fit_data(n: int = 3000, seed: int = 5):
    rng = np.random.default_rng(seed)
    x_s = rng.standard_normal((n, 3)) * np.array([2.0, 1.0, 0.5]) + np.array([0.3, -0.2, 9.81])
    rotation = Rotation.from_rotvec([0.02, -0.03, 0.05]).as_matrix()
    matrix = np.eye(3) + np.array([[0.01, 0.002, -0.001], [0.0015, -0.008, 0.003], [-0.002, 0.001, 0.012]])
    bias = np.array([0.05, -0.03, 0.08])
    noise = rng.standard_normal((n, 3)) * np.array([0.01, 0.02, 0.04])
    y = x_s @ (rotation @ matrix.T) + bias + noise
    return x_s, y, rotation


def test_error_fit_standard_errors_and_variance_equal_a_direct_least_squares_fit():
    x_s, y, rotation = _noisy_fit_data()
    matrix, bias, matrix_se, bias_se, variance = _Moments.of(x_s, y).fit(rotation)
    design = np.column_stack([x_s @ rotation, np.ones(x_s.shape[0])])  # row i: (Rᵀ x_i, 1)
    coef, rss, rank, _ = np.linalg.lstsq(design, y, rcond=None)
    assert rank == 4
    sigma2 = rss / (x_s.shape[0] - 4)
    covariance_unit = np.linalg.inv(design.T @ design)
    np.testing.assert_allclose(matrix, coef[:3].T, rtol=1e-9)
    np.testing.assert_allclose(bias, coef[3], rtol=1e-9)
    np.testing.assert_allclose(variance, sigma2, rtol=1e-6)
    np.testing.assert_allclose(matrix_se, np.sqrt(np.outer(sigma2, np.diag(covariance_unit)[:3])), rtol=1e-6)
    np.testing.assert_allclose(bias_se, np.sqrt(sigma2 * covariance_unit[3, 3]), rtol=1e-6)


def test_an_input_that_never_varies_gets_infinite_standard_errors_only_where_it_is_unobservable():
    """x_z always 9.81 (gravity on z, identity mount): A's z column and b are one unknown; x and y are not."""
    x_s, y, _ = _noisy_fit_data()
    x_s[:, 2] = 9.81
    y = x_s @ np.diag([1.01, 0.99, 1.0]).T + np.array([0.1, 0.2, 0.3])
    matrix, bias, matrix_se, bias_se, _ = _Moments.of(x_s, y).fit(np.eye(3))
    assert np.all(np.isinf(matrix_se[:, 2])) and np.all(np.isinf(bias_se))
    assert np.all(np.isfinite(matrix_se[:, :2]))
    np.testing.assert_allclose(matrix[:, :2], np.diag([1.01, 0.99, 1.0])[:, :2], atol=1e-9)
    np.testing.assert_allclose(x_s @ matrix.T + bias, y, atol=1e-8)  # the fit still reproduces the data


def test_vectors_only_error_matrices_are_identity_with_the_gyroscope_mean_offset():
    x_s, y, rotation = _noisy_fit_data(n=500)
    moments = _Moments.of(x_s, y)
    matrix, bias = moments.vectors_only(rotation, "accel")
    np.testing.assert_array_equal(matrix, np.eye(3))
    np.testing.assert_array_equal(bias, np.zeros(3))
    matrix, bias = moments.vectors_only(rotation, "gyro")
    np.testing.assert_array_equal(matrix, np.eye(3))
    np.testing.assert_allclose(bias, np.mean(y - x_s @ rotation, axis=0), rtol=1e-9)


def _hann_mean_periodogram(segments: np.ndarray, rate: float) -> np.ndarray:
    """Mean over segments (S, L, k) of one-sided Hann periodograms, mean removed, written out by hand."""
    length = segments.shape[1]
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(length) / length)  # periodic Hann, scipy's default
    centred = segments - segments.mean(axis=1, keepdims=True)
    spectrum = np.abs(np.fft.rfft(centred * window[None, :, None], axis=1)) ** 2 / (rate * np.sum(window**2))
    spectrum[:, 1:] *= 2.0
    if length % 2 == 0:
        spectrum[:, -1] /= 2.0  # the Nyquist bin is not doubled
    return spectrum.mean(axis=0)


@pytest.mark.parametrize(("rate", "length"), [(100.0, 1024), (10.0, 256), (400.0, 4096)])
def test_residual_spectrum_segments_are_the_power_of_two_below_20_s_and_at_least_256(rate, length):
    """Segment length 2^⌊log₂ max(20·f_s, 256)⌋, half-overlapping: the bin width is f_s/length."""
    rng = np.random.default_rng(3)
    residual = rng.standard_normal((3 * length, 2))
    frequency, psd = _spectrum(residual, rate)
    assert frequency.size == length // 2 + 1
    assert frequency[1] == pytest.approx(rate / length, rel=1e-12)
    starts = np.arange(0, 3 * length - length + 1, length // 2)
    segments = np.stack([residual[s:s + length] for s in starts])
    np.testing.assert_allclose(psd, _hann_mean_periodogram(segments, rate), rtol=1e-9)


def test_a_short_residual_is_one_segment_of_its_own_length():
    residual = np.random.default_rng(4).standard_normal((300, 3))
    frequency, psd = _spectrum(residual, 100.0)
    assert frequency[1] == pytest.approx(100.0 / 300, rel=1e-12)
    np.testing.assert_allclose(psd, _hann_mean_periodogram(residual[None], 100.0), rtol=1e-9)


def test_a_long_residual_is_a_sample_of_evenly_spaced_whole_segments_without_overlap():
    """10 Hz, 256-sample segments, 160 of them: 96 chosen at round(linspace(0, 159, 96)), each a whole segment.
    The residual's amplitude grows along the record, so a different choice gives a different level."""
    rate, length, count = 10.0, 256, 160
    rng = np.random.default_rng(6)
    n = count * length + 100  # a partial segment at the end is left out
    residual = rng.standard_normal((n, 3)) * np.linspace(1.0, 10.0, n)[:, None]
    frequency, psd = _spectrum(residual, rate)
    assert frequency[1] == pytest.approx(rate / length, rel=1e-12)
    chosen = [round(i * (count - 1) / (MAX_SEGMENTS - 1)) for i in range(MAX_SEGMENTS)]
    assert MAX_SEGMENTS == 96 and len(set(chosen)) == 96
    segments = np.stack([residual[c * length:(c + 1) * length] for c in chosen])
    np.testing.assert_allclose(psd, _hann_mean_periodogram(segments, rate), rtol=1e-9)


def _log_grid(first: float, last: float, count: int) -> np.ndarray:
    return np.exp(np.linspace(math.log(first), math.log(last), count))


def test_allan_terms_of_a_pure_white_curve_are_its_density_and_nothing_else():
    """σ(τ) = N/√τ: slope −1/2 everywhere, the minimum at the last τ (no floor inside the curve, no walk)."""
    tau = _log_grid(0.01, 100.0, 41)
    terms = noise_terms(AllanCurve(tau, 3e-4 / np.sqrt(tau), np.zeros_like(tau)))
    assert terms.noise_density == pytest.approx(3e-4, rel=1e-12)
    assert terms.bias_instability is None and terms.bias_instability_tau is None and terms.random_walk is None


def test_allan_terms_of_a_pure_random_walk_curve_are_its_k_and_nothing_else():
    """σ(τ) = K·√(τ/3): slope +1/2 everywhere, the minimum at the first τ: no white part, no interior floor."""
    tau = _log_grid(0.01, 100.0, 41)
    terms = noise_terms(AllanCurve(tau, 2e-5 * np.sqrt(tau / 3.0), np.zeros_like(tau)))
    assert terms.random_walk == pytest.approx(2e-5, rel=1e-12)
    assert terms.noise_density is None and terms.bias_instability is None and terms.bias_instability_tau is None


def test_allan_terms_of_white_noise_and_random_walk_by_closed_form():
    """σ² = N²/τ + K²τ/3 has its minimum at τ* = √3·N/K (σ* = √(2NK/√3)); B = σ_min/0.664 at the grid point
    nearest τ*; N from the short-τ end and K from the long-τ end, where each term dominates."""
    density, walk = 2e-4, 2e-6
    tau = _log_grid(1e-3, 1e5, 161)
    adev = np.sqrt(density**2 / tau + walk**2 * tau / 3.0)
    terms = noise_terms(AllanCurve(tau, adev, np.zeros_like(tau)))
    tau_star = math.sqrt(3.0) * density / walk
    nearest = int(np.argmin(np.abs(np.log(tau / tau_star))))
    assert terms.bias_instability_tau == pytest.approx(tau[nearest], rel=1e-12)
    assert terms.bias_instability == pytest.approx(adev[nearest] / BIAS_INSTABILITY_FACTOR, rel=1e-12)
    assert terms.bias_instability * 0.664 == pytest.approx(math.sqrt(2 * density * walk / math.sqrt(3)), rel=1e-3)
    assert terms.noise_density == pytest.approx(density, rel=0.02)
    assert terms.random_walk == pytest.approx(walk, rel=0.02)


def test_a_constant_channel_reads_no_terms():
    tau = _log_grid(0.01, 10.0, 21)
    curve = AllanCurve(tau, np.where(tau > 1.0, 0.0, 1e-3 / np.sqrt(tau)), np.zeros_like(tau))
    assert noise_terms(curve).to_dict() == {"noise_density": None, "bias_instability": None,
                                            "bias_instability_tau_s": None, "random_walk": None}


def test_allan_deviation_needs_32_samples_and_spans_one_sample_to_a_ninth_of_the_record():
    with pytest.raises(ValueError, match="at least 32 samples"):
        allan_deviation(np.arange(31.0), 10.0)
    rng = np.random.default_rng(8)
    short = allan_deviation(rng.standard_normal(32), 10.0)  # 32/9 < 10: the grid still spans one decade
    np.testing.assert_allclose(short.tau[[0, -1]], [0.1, 1.0])
    n, rate = 90_000, 50.0
    curve = allan_deviation(rng.standard_normal(n), rate, points_per_decade=5)
    clusters = np.round(curve.tau * rate)
    assert clusters[0] == 1 and clusters[-1] == 10_000  # n/9 = 10⁴: four decades
    # 5 points per decade from 1 to 10⁴ clusters, rounded to whole clusters, duplicates removed
    expected = np.unique(np.round(np.logspace(0, 4, 21)))
    np.testing.assert_array_equal(clusters, expected)


@pytest.mark.parametrize(("fall", "rise", "floor_read"), [(-0.5, 0.1, True), (-0.5, 0.05, False),
                                                          (-0.1, 0.5, False), (-0.2, 0.5, True)])
def test_a_bias_floor_is_read_only_between_a_real_fall_and_a_real_rise(fall, rise, floor_read):
    """σ(τ) = (τ/τc)^fall before τc and (τ/τc)^rise after it, times σc: the floor is read (B = σc/0.664 at τc)
    only if the curve falls steeper than −0.15 before it and rises steeper than +0.075 after it."""
    tau = _log_grid(1e-2, 1e6, 81)  # τc = 100 s is the 40th point
    tau_c, sigma_c = tau[40], 1e-5
    adev = sigma_c * np.where(tau < tau_c, (tau / tau_c) ** fall, (tau / tau_c) ** rise)
    terms = noise_terms(AllanCurve(tau, adev, np.zeros_like(tau)))
    if floor_read:
        assert terms.bias_instability == pytest.approx(sigma_c / BIAS_INSTABILITY_FACTOR, rel=1e-12)
        assert terms.bias_instability_tau == pytest.approx(tau_c, rel=1e-12)
    else:
        assert terms.bias_instability is None and terms.bias_instability_tau is None


def test_a_sample_time_fine_wrap_is_undone_only_up_to_a_10_s_forward_step():
    """2³² − 50 → 99 950 ticks is a forward step of exactly 10⁵ ticks (10 s) after the wrap: undone; one tick more
    is refused with the line of the later row and both tick counts."""
    from pipeline.errors import InputError
    from pipeline.sensor.recording import MAX_WRAP_STEP_TICKS, _unwrap_sample_time_fine

    assert MAX_WRAP_STEP_TICKS == 100_000
    lines = np.array([11, 12, 13])
    np.testing.assert_array_equal(
        _unwrap_sample_time_fine(np.array([2.0**32 - 150, 2.0**32 - 50, 99_950.0]), "f", lines), [0, 100, 100_100])
    with pytest.raises(InputError, match=r"^f: line 13, column 'SampleTimeFine': time goes back from 4294967246 to "
                                         r"99951 ticks \(not a clock wrap\)"):
        _unwrap_sample_time_fine(np.array([2.0**32 - 150, 2.0**32 - 50, 99_951.0]), "f", lines)


def test_packet_counter_steps_wrap_at_65536_and_half_the_wrap_or_more_is_going_back():
    from pipeline.errors import InputError
    from pipeline.sensor.recording import COUNTER_BACKWARD, _counter_steps

    assert COUNTER_BACKWARD == 32_768
    lines = np.array([5, 6, 7, 8])
    np.testing.assert_array_equal(_counter_steps(np.array([65_534, 65_535, 0, 3]), "f", lines), [1, 1, 3])
    np.testing.assert_array_equal(_counter_steps(np.array([10, 32_777]), "f", lines), [32_767])  # just below half
    with pytest.raises(InputError, match=r"^f: line 6, column 'PacketCounter': goes back from 10 to 32778 \(not a "
                                         r"counter wrap\)"):
        _counter_steps(np.array([10, 32_778]), "f", lines)
    with pytest.raises(InputError, match=r"^f: line 7, column 'PacketCounter': packet 4 repeated \(not a counter"):
        _counter_steps(np.array([3, 4, 4]), "f", lines)


def _triads(accel_norm: float, gyro_p99: float) -> tuple[np.ndarray, np.ndarray]:
    """101 samples: the 99th percentile (numpy's linear rule) is the sorted value at index 0.99·100 = 99 exactly."""
    accel = np.tile([0.0, 0.0, accel_norm], (101, 1))
    gyro = np.zeros((101, 3))
    gyro[99:, 1] = gyro_p99
    return accel, gyro


@pytest.mark.parametrize(("accel_norm", "gyro_p99", "message"), [
    (0.5, 0.0, r"^f: columns Acc_X\.\.Acc_Z: median \|acc\| = 0\.5 — looks like g"),
    (1.5, 0.0, r"^f: columns Acc_X\.\.Acc_Z: median \|acc\| = 1\.5 — looks like g"),
    (2.99, 0.0, r"^f: columns Acc_X\.\.Acc_Z: median \|acc\| = 2\.99 m/s² — a recording on the rig holds gravity"),
    (30.1, 0.0, r"median \|acc\| = 30\.1 m/s² — a recording on the rig"),
    (9.81, 10.05, r"^f: columns Gyr_X\.\.Gyr_Z: 99th percentile \|ω\| = 10\.1 — looks like deg/s"),
    (0.49, 0.0, r"median \|acc\| = 0\.49 m/s² — a recording on the rig"),
])
def test_recording_units_are_refused_outside_their_ranges_naming_the_median_or_percentile(accel_norm, gyro_p99,
                                                                                          message):
    from pipeline.errors import InputError
    from pipeline.sensor.recording import _check_units

    with pytest.raises(InputError, match=message):
        _check_units("f", *_triads(accel_norm, gyro_p99))


@pytest.mark.parametrize(("accel_norm", "gyro_p99"), [(3.0, 0.0), (30.0, 0.0), (9.81, 10.0)])
def test_recording_units_at_the_edges_of_their_ranges_are_accepted(accel_norm, gyro_p99):
    from pipeline.sensor.recording import _check_units

    _check_units("f", *_triads(accel_norm, gyro_p99))


def test_a_gap_describes_its_missing_samples_in_words():
    from pipeline.sensor.recording import Gap

    assert Gap(4, 2.0, 1).describe() == "1 sample missing at 2.000 s"
    assert Gap(9, 1.2504, 2).describe() == "2 samples missing at 1.250 s"


def test_the_error_model_reads_its_input_rate_from_the_grid_step_wherever_the_run_starts():
    """A 128 Hz grid from t = 64 s (both exact in binary): the input Nyquist frequency is 64 Hz (63 Hz passes, 64 Hz
    is refused naming it), and with no output rate the sensor samples the grid itself (the step sets the rate)."""
    from pipeline.errors import ParameterError
    from pipeline.sensor.errormodel import SensorModelParams, simulate_sensor

    t = 64.0 + np.arange(512) / 128.0
    ideal = np.tile([0.0, 0.0, 9.81, 0.0, 0.0, 0.0], (t.size, 1))
    sim = simulate_sensor(t, ideal, SensorModelParams(enabled=True, anti_alias_hz=63.0))
    assert sim.sample_rate == 128.0
    np.testing.assert_allclose(sim.t, t, rtol=0, atol=1e-9)
    with pytest.raises(ParameterError, match=r"^sensor\.anti_alias_hz: 64 Hz is not below the input Nyquist "
                                             r"frequency 64 Hz"):
        simulate_sensor(t, ideal, SensorModelParams(enabled=True, anti_alias_hz=64.0))


def test_the_rest_mask_for_the_initial_rotation_holds_exactly_the_rest_of_the_run(monkeypatch):
    """The known run rests for its first 12 s (tests/sensor_fixtures.py); the recording starts 3.2 s into it. The
    mask handed to the initial rotation marks samples inside the rest only (run time < 12 s, prediction rate ~0),
    and nearly all of the rest's samples (the rest segments are whole 1-s windows: at most the last second lost)."""
    from sensor_fixtures import known_run

    import pipeline.sensor.analysis as analysis
    from pipeline.sensor.errormodel import SensorModelParams, simulate_sensor
    from pipeline.sensor.recording import Prediction, Recording

    seen = []
    real = analysis.initial_rotation

    def spy(x_s, y_sensor, static_mask, *args, **kwargs):
        seen.append((x_s.copy(), static_mask.copy()))
        return real(x_s, y_sensor, static_mask, *args, **kwargs)

    monkeypatch.setattr(analysis, "initial_rotation", spy)
    t, x = known_run(duration=36.0, rest=12.0)
    rate, offset = 200.0, 3.2
    tau = np.arange(int(30.0 * rate)) / rate
    sim = simulate_sensor(t, x, SensorModelParams(enabled=True, seed=2, output_rate=rate), sample_times=offset + tau)
    result = analysis.analyse(Prediction(t, x, "rep", "known run"),
                              Recording(tau, sim.specific_force, sim.angular_rate, rate, "simulated", "csv"), None)
    # 6000 samples at 200 Hz cover 29.995 s of the 36 s run: under 90 % of it, stated with both lengths
    assert "the recording covers 30.0 s of the 36.0 s run" in result.warnings
    x_thin, mask = seen[0]
    assert mask.shape == (x_thin.shape[0],)
    still = np.linalg.norm(x_thin[:, 3:], axis=1) < 2e-3
    assert mask.any() and np.all(still[mask])  # nothing moving is in the mask
    rest_samples = np.count_nonzero(still)
    assert np.count_nonzero(mask) >= rest_samples * (12.0 - offset - 1.0) / (12.0 - offset) - 1


def test_report_plot_legend_rows_are_12_px_apart_below_the_frame_top():
    """Frame top at 22 px: legend row i at 22 + 12 + 12·i px, right-aligned 4 px inside the frame's right edge."""
    import re

    from pipeline.sensor.report import _svg_plot

    x = np.linspace(0.0, 1.0, 5)
    series = [(x, x, name, "#000") for name in ("first", "second", "third", "fourth")]
    svg = _svg_plot(series, title="t", xlabel="x", ylabel="y", width=620, height=240)
    rows = re.findall(r'<text x="([^"]+)" y="([^"]+)" text-anchor="end" fill="#000">(\w+)</text>', svg)
    assert [(float(a), float(b), label) for a, b, label in rows] == [
        (620 - 12 - 4, 34.0, "first"), (604.0, 46.0, "second"), (604.0, 58.0, "third"), (604.0, 70.0, "fourth")]


def test_report_plot_with_nothing_to_show_on_log_axes_spans_one_decade_from_1():
    """Every value ≤ 0 (dropped on log axes): the axes fall back to 1…10 on both, ticks at 10^(k/4), no NaN."""
    import re

    from pipeline.sensor.report import _svg_plot

    svg = _svg_plot([(np.array([-1.0, 0.0]), np.array([0.0, -2.0]), "empty", "#000")], title="t", xlabel="τ",
                    ylabel="σ", logx=True, logy=True)
    assert "nan" not in svg.lower() and "inf" not in svg.lower()
    ticks = re.findall(r'text-anchor="middle">([^<]+)</text>', svg)[1:]  # after the x label
    assert ticks == [f"{10 ** (k / 4):.3g}" for k in range(5)]  # 1, 1.78, 3.16, 5.62, 10


def test_a_recording_shorter_than_5_s_is_refused_before_any_alignment():
    from pipeline.errors import InputError
    from pipeline.sensor.analysis import analyse
    from pipeline.sensor.recording import Prediction, Recording

    t = np.arange(2000) / 100.0
    run = Prediction(t, np.tile([0.0, 0.0, 9.81, 0.0, 0.0, 0.0], (t.size, 1)), "rep", "still run")
    tau = np.arange(500) / 100.0  # 4.99 s from first to last sample
    short = Recording(tau, np.tile([0.0, 0.0, 9.81], (tau.size, 1)), np.zeros((tau.size, 3)), 100.0, "rec.csv", "csv")
    with pytest.raises(InputError, match=r"^rec\.csv: 4\.99 s recorded; at least 5 s are needed to align$"):
        analyse(run, short, None)


def test_simulated_sensor_outputs_compare_by_identity_and_hash():
    """A result of arrays: ``==`` between two outputs with equal samples is identity (False), never an element-wise
    comparison (which would raise on the arrays' truth value), and the output is hashable (a dict or cache key)."""
    from pipeline.sensor.errormodel import SensorModelParams, simulate_sensor

    t = np.arange(200) / 100.0
    ideal = np.tile([0.0, 0.0, 9.81, 0.0, 0.0, 0.0], (t.size, 1))
    first, second = (simulate_sensor(t, ideal, SensorModelParams(enabled=True)) for _ in range(2))
    np.testing.assert_array_equal(first.specific_force, second.specific_force)
    assert first == first and first != second
    assert len({first: 1, second: 2}) == 2


# ---------------------------------------------------------------------------------------------- issue 22, round 3


def test_datasheet_presets_hold_the_datasheet_figures_in_si_units_by_hand():
    """The module's table, converted here: 1 g = 9.80665 m/s², 1° = π/180 rad, 1 µg = 1e-6 g, 1 °/h = 1/3600 °/s;
    the ASM330LHH's output LSB is its full scale over 2¹⁵ (16 bits), the MTi's none; mti-g-700 is mti-g-710."""
    from pipeline.sensor.datasheets import PRESETS, sensor_model_preset

    g, deg = 9.80665, math.pi / 180.0
    mti, st = PRESETS["mti-g-710"], PRESETS["asm330lhh"]
    expected = [
        (mti, "accel", {"noise_density": 60e-6 * g, "bias_instability": 15e-6 * g, "range": 20 * g}),
        (mti, "gyro", {"noise_density": 0.01 * deg, "bias_instability": 10 * deg / 3600, "range": 450 * deg}),
        (st, "accel", {"noise_density": 60e-6 * g, "range": 4 * g, "scale_factor_error": 0.01}),
        (st, "gyro", {"noise_density": 5e-3 * deg, "range": 250 * deg, "scale_factor_error": 0.01}),
    ]
    for sheet, sensor, figures in expected:
        spec = getattr(sheet, sensor)
        for key in ("noise_density", "bias_instability", "random_walk", "range", "bias", "scale_factor_error",
                    "cross_axis"):
            value = getattr(spec, key)
            if key in figures:
                assert value == pytest.approx(figures[key], rel=1e-12), (sheet.name, sensor, key)
            else:
                assert value is None, (sheet.name, sensor, key)
    assert PRESETS["mti-g-700"] is mti
    assert mti.sources["accel.noise_density"].startswith("60 µg/√Hz") and "Movella MTi-300" in mti.source
    assert st.sources["gyro.range"].startswith("±250 dps") and "ESTIMATE" in st.sources["gyro.noise_density"]
    model = sensor_model_preset("asm330lhh")
    assert model.accel.lsb == pytest.approx(4 * g / 32768, rel=1e-12)
    assert model.gyro.lsb == pytest.approx(250 * deg / 32768, rel=1e-12)
    assert (model.seed, model.output_rate) == (0, None)


def test_error_model_noise_processes_have_their_stated_statistics():
    """200 000 samples at 100 Hz of a still input, one process at a time, each read back by its own statistic:
    white noise of density N has a per-sample σ of N·√rate; the random walk K has increments of σ K·√dt; the
    Gauss–Markov bias of bias instability B has a steady-state σ of 0.664·B / 0.6174 and a lag-one correlation
    exp(−dt/T_c) (T_c = 0.05 s: 5 samples, so about 20 000 independent ones; the estimates hold to ~1 %)."""
    from pipeline.sensor.errormodel import SensorModelParams, TriadErrorParams, simulate_sensor

    rate, n = 100.0, 200_000
    t = np.arange(n) / rate
    still = np.zeros((n, 6))
    for triad, check in (
        (TriadErrorParams(noise_density=2e-3), lambda y: np.std(y) / (2e-3 * math.sqrt(rate))),
        (TriadErrorParams(random_walk=3e-3), lambda y: np.std(np.diff(y)) / (3e-3 * math.sqrt(1.0 / rate))),
        (TriadErrorParams(bias_instability=1e-3, bias_correlation_time=0.05),
         lambda y: np.std(y) / (0.664 * 1e-3 / 0.6174)),
    ):
        sim = simulate_sensor(t, still, SensorModelParams(enabled=True, seed=3, gyro=triad))
        assert np.all(sim.specific_force == 0.0)  # the other triad has no errors
        for axis in range(3):
            assert check(sim.angular_rate[:, axis]) == pytest.approx(1.0, abs=0.02), (triad, axis)
    sim = simulate_sensor(t, still, SensorModelParams(enabled=True, seed=3, gyro=TriadErrorParams(
        bias_instability=1e-3, bias_correlation_time=0.05)))
    y = sim.angular_rate[:, 0]
    lag_one = np.corrcoef(y[1:], y[:-1])[0, 1]
    assert lag_one == pytest.approx(math.exp(-0.01 / 0.05), abs=0.01)


def test_the_sensor_samples_at_its_own_rate_from_the_first_grid_time_and_holds_onto_the_grid():
    """A 1 kHz grid from 64 s, sampled at 300 Hz: floor(span·300 + 1e-9) + 1 samples from t₀ every 1/300 s; the
    ideal ramp f = t is read at the sample times by linear interpolation; on the grid each value is the latest
    sample's (zero-order hold); sample times given explicitly set the rate from their median step."""
    from pipeline.sensor.errormodel import SensorModelParams, simulate_on_grid, simulate_sensor

    t = 64.0 + np.arange(1001) / 1000.0
    ideal = np.column_stack([t, 2 * t, 3 * t, np.zeros((t.size, 3))])
    model = SensorModelParams(enabled=True, output_rate=300.0)
    sim = simulate_sensor(t, ideal, model)
    assert sim.t.size == 301 and sim.sample_rate == 300.0
    np.testing.assert_allclose(sim.t, 64.0 + np.arange(301) / 300.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.specific_force, np.column_stack([sim.t, 2 * sim.t, 3 * sim.t]), atol=1e-9)
    held = simulate_on_grid(t, ideal, model)
    latest = np.floor((t - 64.0) * 300.0 + 1e-6).astype(int)
    np.testing.assert_allclose(held[:, 0], sim.t[latest], atol=1e-9)
    given = 64.0 + np.array([0.0, 0.004, 0.008, 0.012, 0.0165, 0.021])  # median step 4 ms, mean 4.2 ms
    explicit = simulate_sensor(t, ideal, model, sample_times=given)
    assert explicit.sample_rate == pytest.approx(250.0) and np.array_equal(explicit.t, given)
    grid = np.arange(1001) / 1000.0  # from 0: the sensor's own times are the grid's, nothing interpolated
    same = simulate_sensor(grid, 3 * ideal, SensorModelParams(enabled=True))
    assert same.sample_rate == 1000.0 and np.array_equal(same.t, grid)
    np.testing.assert_array_equal(same.specific_force, 3 * ideal[:, :3])


def test_report_plot_places_points_ticks_labels_and_bands_by_the_frame_arithmetic():
    """620 × 240 px with margins 64/12/22/36: frame 544 × 182 px from (64, 22). Linear axes: x over its range, y
    over its range padded by 5 % of it on both sides; log axes: decades; 5 grid lines per axis; labels to 3
    significant digits; a shaded interval as a band clipped to the frame (at least 0.5 px wide); a dashed series."""
    import re

    from pipeline.sensor.report import _svg_plot

    x = np.arange(11.0)
    svg = _svg_plot([(x, 2 * x, "a", "#111:")], title="T", xlabel="X", ylabel="Y", shade=[(2.0, 3.0), (9.0, 50.0),
                                                                                       (4.0, 4.0)])
    points = np.array([[float(v) for v in p.split(",")] for p in re.findall(r'points="([^"]+)"', svg)[0].split()])
    np.testing.assert_allclose(points[:, 0], np.round(64 + x / 10 * 544, 1), atol=1e-9)
    np.testing.assert_allclose(points[:, 1], np.round(22 + 182 - (2 * x + 1) / 22 * 182, 1), atol=1e-9)
    assert 'stroke="#111" stroke-width="1.2" stroke-dasharray="5,4"' in svg
    assert '<text x="64" y="14" font-weight="bold">T</text>' in svg
    assert '<text x="336.0" y="236" text-anchor="middle">X</text>' in svg
    assert 'transform="rotate(-90 12 113.0)">Y</text>' in svg
    grid_x = [float(v) for v in re.findall(r'<line x1="([^"]+)" y1="22" x2="[^"]+" y2="204"', svg)]
    assert grid_x == [64.0, 200.0, 336.0, 472.0, 608.0]
    labels_x = re.findall(r'y="217" text-anchor="middle">([^<]+)</text>', svg)
    assert labels_x == ["0", "2.5", "5", "7.5", "10"]
    labels_y = re.findall(r'text-anchor="end">([^<]+)</text>', svg)
    assert labels_y == ["-1", "4.5", "10", "15.5", "21"]
    grid_y = [float(v) for v in re.findall(r'<line x1="64" y1="([^"]+)" x2="608"', svg)]
    assert grid_y == [204.0, 158.5, 113.0, 67.5, 22.0]
    bands = [(float(a), float(b)) for a, b in re.findall(r'<rect x="([^"]+)" y="22" width="([^"]+)" height="182" '
                                                          r'fill="#fde2c4"/>', svg)]
    assert bands == [(172.8, 54.4), (553.6, 54.4), (281.6, 0.5)]
    log = _svg_plot([(np.array([1.0, 10.0, 100.0]), np.array([1e-3, 1e-2, 1e-1]), "b", "#222")], title="", xlabel="",
                    ylabel="", logx=True, logy=True)
    points = [[float(v) for v in p.split(",")] for p in re.findall(r'points="([^"]+)"', log)[0].split()]
    assert [p[0] for p in points] == [64.0, 336.0, 608.0]
    assert [p[1] for p in points] == [round(22 + 182 - 0.1 / 2.2 * 182, 1), 113.0, round(22 + 0.1 / 2.2 * 182, 1)]
    assert re.findall(r'y="217" text-anchor="middle">([^<]+)</text>', log) == ["1", "3.16", "10", "31.6", "100"]
    flat = _svg_plot([(np.array([5.0, 5.0]), np.array([3.0, 3.0]), "c", "#333")], title="", xlabel="", ylabel="")
    assert re.findall(r'y="217" text-anchor="middle">([^<]+)</text>', flat) == ["5", "5.25", "5.5", "5.75", "6"]
    assert re.findall(r'text-anchor="end">([^<]+)</text>', flat) == ["2.45", "2.73", "3", "3.27", "3.55"]


def test_report_numbers_and_long_series_are_formatted_and_thinned_as_stated():
    from pipeline.sensor.report import MAX_POINTS, _decimate, _fmt, _table

    assert (_fmt(0.0123456), _fmt(0.0123456, 5), _fmt(2.5, 3, 1000.0)) == ("0.0123", "0.012346", "2.5e+03")
    assert _fmt(None) == "—" and _fmt(float("inf")) == "—" and _fmt(float("nan")) == "—"
    assert _fmt("not <identifiable>") == "<span class='na'>not &lt;identifiable&gt;</span>"
    assert _table(["a<b", "c"], [["1", "2"]]) == ("<table><tr><th>a&lt;b</th><th>c</th></tr><tr><td>1</td><td>2</td>"
                                                  "</tr></table>")
    x = np.arange(4 * MAX_POINTS + 3.0)
    thin_x, thin_y = _decimate(x, -x)
    np.testing.assert_array_equal(thin_x, x[::4])
    np.testing.assert_array_equal(thin_y, -x[::4])
    short = np.arange(MAX_POINTS - 1.0)
    assert _decimate(short)[0].size == MAX_POINTS - 1


def _triad(sensor, bias, bias_se, matrix, matrix_se, peak, residual_density):
    from pipeline.sensor.estimation import TriadErrors

    return TriadErrors(sensor, np.array(bias, float), np.array(bias_se, float), np.array(matrix, float),
                       np.array(matrix_se, float), np.zeros(3), np.zeros((4, 3)), np.array(residual_density, float),
                       np.zeros(2), np.zeros((2, 3)), np.array(peak, float))


def test_the_verdict_judges_each_figure_against_the_datasheet_only_where_the_run_identifies_it():
    """Hand-made estimates and Allan terms against a hand-made datasheet: the check list written out figure by
    figure — Allan density where the curve gives one, else the residual spectrum's; |bias| and |scale error| with
    their 1σ, not judged where the standard error is infinite; the peak against 0.999 × the range; the largest
    identifiable cross-axis term, naming how many of the six are not identifiable."""
    from pipeline.sensor.allan import NoiseTerms
    from pipeline.sensor.analysis import Check, _judge
    from pipeline.sensor.datasheets import Datasheet, TriadSpec
    from pipeline.sensor.estimation import ErrorEstimate

    inf = np.inf
    matrix = np.eye(3) + np.array([[0.004, 0.002, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    matrix_se = np.array([[1e-4, 1e-4, inf], [inf, 1e-4, inf], [inf, inf, inf]])
    accel = _triad("accel", [0.01, -0.002, 0.0], [1e-4, 1e-4, inf], matrix, matrix_se, [10.0, 50.0, 5.0],
                   [1e-3, 2e-3, 3e-3])
    gyro = _triad("gyro", [1e-3, 0, 0], [inf] * 3, np.eye(3), np.full((3, 3), inf), [1, 1, 1], [1e-4] * 3)
    errors = ErrorEstimate(np.eye(3), accel, gyro, 3)
    noise = {"accel": (NoiseTerms(5e-4, 2e-4, 12.34, None), NoiseTerms(None, None, None, 3e-5),
                       NoiseTerms(None, None, None, None))}
    sheet = Datasheet(name="s", accel=TriadSpec(noise_density=6e-4, bias_instability=1.5e-4, range=40.0, bias=0.005,
                                                scale_factor_error=0.01, cross_axis=0.001, random_walk=1e-5))
    a, d, r, n = "m/s²", "m/s²/√Hz", "m/s²/s/√Hz", "not identifiable from this run"
    assert _judge(errors, noise, sheet) == (
        Check("accel.noise_density.x", 5e-4, 6e-4, d, True, "Allan"),
        Check("accel.bias_instability.x", 2e-4, 1.5e-4, a, False, "Allan floor at τ = 12.3 s"),
        Check("accel.bias.x", 0.01, 0.005, a, False, "± 0.0001 (1σ)"),
        Check("accel.scale_factor_error.x", pytest.approx(0.004), 0.01, "", True, "± 0.0001 (1σ)"),
        Check("accel.peak.x", 10.0, pytest.approx(39.96), a, True, "largest |reading| against the range"),
        Check("accel.noise_density.y", 2e-3, 6e-4, d, False, "residual spectrum"),
        Check("accel.random_walk.y", 3e-5, 1e-5, r, False, ""),
        Check("accel.bias.y", 0.002, 0.005, a, True, "± 0.0001 (1σ)"),
        Check("accel.scale_factor_error.y", 0.0, 0.01, "", True, "± 0.0001 (1σ)"),
        Check("accel.peak.y", 50.0, pytest.approx(39.96), a, False, "largest |reading| against the range"),
        Check("accel.noise_density.z", 3e-3, 6e-4, d, False, "residual spectrum"),
        Check("accel.bias.z", 0.0, 0.005, a, None, f"± inf (1σ); {n}"),
        Check("accel.scale_factor_error.z", 0.0, 0.01, "", None, f"± inf (1σ); {n}"),
        Check("accel.peak.z", 5.0, pytest.approx(39.96), a, True, "largest |reading| against the range"),
        Check("accel.cross_axis.max", 0.002, 0.001, "rad", False,
              "over the identifiable terms; 5 of 6 not identifiable from this run"),
        *(check for axis in "xyz" for check in (
            Check(f"gyro.noise_density.{axis}", 1e-4, None, "rad/s/√Hz", None, "residual spectrum"),
            Check(f"gyro.bias.{axis}", 1e-3 if axis == "x" else 0.0, None, "rad/s", None, f"± inf (1σ); {n}"),
            Check(f"gyro.scale_factor_error.{axis}", 0.0, None, "", None, f"± inf (1σ); {n}"))),
        Check("gyro.cross_axis.max", 0.0, None, "rad", None, n),
    )
    no_sheet = _judge(errors, noise, None)
    assert all(c.limit is None and c.passed is None for c in no_sheet)
    assert not any(c.figure.startswith("accel.peak") for c in no_sheet)  # no range, no peak check


# ---------------------------------------------------------------------------------------------- MT Manager exports


def _mt(rows: int = 150, rate_line: str | None = "// Update Rate: 100.0Hz", columns=("PacketCounter", "SampleTimeFine"),
        step_ticks: int = 100, change=None) -> str:
    """An MT Manager text export written here: two '//' lines and a blank one, the header row (file line 4), rows
    from file line 5: counter k, ticks 1000 + k·step, gravity on z, a small rate."""
    lines = ["// Start Time: 2026-12-13 10:00:00"] + ([rate_line] if rate_line else ["// Note: none"]) + [""]
    lines.append("\t".join([*columns, "Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z"]))
    for k in range(rows):
        cells = {"PacketCounter": str(k), "SampleTimeFine": str(1000 + k * step_ticks)}
        row = [cells.get(c, "0") for c in columns] + ["0.01", "0.02", "9.81", "0.001", "0.0", "0.002"]
        lines.append("\t".join(row))
    if change is not None:
        change(lines)
    return "\n".join(lines) + "\n"


def _refused(tmp_path, text: str, message: str) -> None:
    from pipeline.errors import InputError
    from pipeline.sensor.recording import load_recording

    path = tmp_path / "mt.txt"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_recording(path, "xsens")
    assert str(info.value) == message


def _cell(lines: list[str], line: int, column: int, value: str) -> None:
    """Replace the cell of file line ``line`` (1-based), column ``column``."""
    cells = lines[line - 1].split("\t")
    cells[column] = value
    lines[line - 1] = "\t".join(cells)


def test_an_mt_manager_export_is_refused_with_the_file_line_and_column_of_each_problem(tmp_path):
    _refused(tmp_path, _mt(columns=("PacketCounter", "SampleTimeFine", "Acc_X")),
             "mt.txt: line 4, header: duplicated Acc_X; re-export the file")
    for rate in ("0.5", "200000", "fast"):
        _refused(tmp_path, _mt(rate_line=f"// Update Rate: {rate}Hz"),
                 f"mt.txt: '// Update Rate: '{rate}'Hz' is not a usable rate (an IMU export runs at 1–100000 Hz); fix "
                 "the header")
    _refused(tmp_path, _mt(rate_line=None, columns=("PacketCounter",)),
             "mt.txt: no time base — neither a SampleTimeFine column nor a PacketCounter column with a '// Update "
             "Rate: …Hz' line; export SampleTimeFine from MT Manager")
    _refused(tmp_path, _mt(rate_line=None, change=lambda lines: _cell(lines, 40, 1, "")),
             "mt.txt: line 40, column 'SampleTimeFine' is empty or NaN (1 of 150 rows) and there is no PacketCounter "
             "column with a '// Update Rate: …Hz' line to fall back on; export SampleTimeFine, or PacketCounter with "
             "the Update Rate")
    _refused(tmp_path, _mt(rows=99), "mt.txt: 99 data rows, at least 100 are needed; record longer")
    _refused(tmp_path, _mt(change=lambda lines: _cell(lines, 30, 1, "1300.5")),
             "mt.txt: line 30, column 'SampleTimeFine': 1300.5 is not a 10 kHz tick count; re-export the file")
    _refused(tmp_path, _mt(change=lambda lines: _cell(lines, 30, 3, "9,81")),
             "mt.txt: line 30, column 'Acc_Y': '9,81' is not a number; export with '.' as the decimal separator")
    _refused(tmp_path, _mt(change=lambda lines: _cell(lines, 31, 4, "inf")),
             "mt.txt: line 31, column 'Acc_Z' is 'inf'; NaN and infinite values are not allowed — remove the row")
    _refused(tmp_path, _mt(change=lambda lines: lines.__setitem__(50, "1\t2\t3")),
             "mt.txt: line 51 has 3 fields, expected 8; fix the row or re-export the file")
    _refused(tmp_path, _mt(change=lambda lines: lines.__setitem__(-1, "149\t15900\t0.01")),
             "mt.txt: line 154 has 3 of 8 fields — the file looks truncated; delete the incomplete last line or "
             "re-export the file")
    _refused(tmp_path, "// Update Rate: 100Hz\n// x: y\n\n", "mt.txt: no column header row after the '//' lines; "
             "export with the header enabled (columns Acc_X, Acc_Y, Acc_Z, Gyr_X, Gyr_Y, Gyr_Z)")
    _refused(tmp_path, "// a: b\nPacket\x00Counter\tAcc_X\n", "mt.txt: line 2 contains NUL bytes; this is not a text "
             "export")
    text = _mt()
    with_byte = text.encode()[:80] + b"\xff" + text.encode()[81:]
    (tmp_path / "mt.txt").write_bytes(with_byte)
    from pipeline.errors import InputError
    from pipeline.sensor.recording import load_recording

    with pytest.raises(InputError, match=r"^mt\.txt: byte 80 is not UTF-8 text; re-export from MT Manager as ASCII "
                                         r"text$"):
        load_recording(tmp_path / "mt.txt", "xsens")
    with pytest.raises(InputError, match=r"^format: 'xls' is not a recording format; use auto, csv or xsens$"):
        load_recording(tmp_path / "mt.txt", "xls")


def test_an_mt_manager_export_reads_its_clock_gaps_and_dropped_rows_as_stated(tmp_path):
    from pipeline.sensor.recording import Gap, detect_format, load_recording

    path = tmp_path / "mt.txt"
    path.write_text(_mt())
    rec = load_recording(path)
    assert rec.format == "xsens" and rec.n == 150 and rec.clock == "SampleTimeFine (10 kHz ticks)"
    np.testing.assert_allclose(rec.t, 100 * np.arange(150) / 1e4, atol=1e-12)  # from the first sample
    assert rec.sample_rate == pytest.approx(100.0) and rec.warnings == () and rec.gaps == ()
    assert rec.header == {"Start Time": "2026-12-13 10:00:00", "Update Rate": "100.0Hz"}
    # SampleTimeFine empty on two rows: PacketCounter at the header's rate, with a warning; rows 60 and 61 removed
    # (their counters missing: one gap of two packets at 0.6 s)
    def spoil(lines):
        _cell(lines, 20, 1, "nan")
        _cell(lines, 21, 1, "")
        del lines[64:66]

    path.write_text(_mt(change=spoil))
    rec = load_recording(path)
    assert rec.clock == "PacketCounter at the header's Update Rate 100 Hz"
    np.testing.assert_allclose(rec.t, np.delete(np.arange(150), [60, 61]) / 100.0, atol=1e-12)
    assert rec.gaps == (Gap(60, 0.62, 2),)
    assert rec.warnings == ("SampleTimeFine is empty or NaN on 2 of 148 rows: the time base is PacketCounter at "
                            "the header's 100 Hz", "1 gap in the packet sequence (2 samples missing: 2 samples "
                            "missing at 0.620 s); the samples present are used as they are")
    # no counter: gaps from the ticks (a step over 1.5 periods): rows k = 6, 27, 48, 69 removed, rows 89 and 90
    # without Acc/Gyr values (dropped: a gap of two); the header's 100 Hz against the stamps' 50 Hz
    def drop(lines):
        _cell(lines, 89 + 5, 4, "")  # row k is on file line k + 5
        _cell(lines, 90 + 5, 6, "NaN")
        for k in (69, 48, 27, 6):
            del lines[k + 4]

    path.write_text(_mt(columns=("SampleTimeFine",), step_ticks=200, change=drop))
    rec = load_recording(path)
    assert rec.gaps == tuple(Gap(index, pytest.approx(0.02 * k), missing) for index, k, missing in (
        (6, 7, 1), (26, 28, 1), (46, 49, 1), (66, 70, 1), (85, 91, 2)))
    assert rec.warnings == ("time stamps give 50 Hz but the header says 100 Hz; the time stamps are used",
                            "2 rows without Acc/Gyr values dropped",
                            "5 gaps in the packet sequence (6 samples missing: 1 sample missing at 0.140 s, 1 sample "
                            "missing at 0.560 s, 1 sample missing at 0.980 s, …); the samples present are used as "
                            "they are")
    assert rec.n == 144 and rec.clock == "SampleTimeFine (10 kHz ticks)"
    assert detect_format(path) == "xsens"
    path.write_text("\n\nPacketCounter,Acc_X\n")
    assert detect_format(path) == "xsens"
    path.write_text("t,fx\n")
    assert detect_format(path) == "csv"
    path.write_text("")
    assert detect_format(path) == "csv"


def test_a_run_folders_prediction_is_found_and_refused_from_its_header_and_report(tmp_path):
    import json

    from pipeline.errors import InputError
    from pipeline.sensor.recording import load_prediction, prediction_table

    folder = tmp_path / "run"
    folder.mkdir()
    with pytest.raises(InputError) as info:
        prediction_table(folder)
    assert str(info.value) == f"{folder}: no imu.csv; pass the folder written by `workbench run --out DIR`"
    axes = ("fx", "fy", "fz", "wx", "wy", "wz")

    def table(prefixes, rows=12, time=True):
        names = (["t"] if time else []) + [f"{p}_{a}" for p in prefixes for a in axes]
        body = [",".join([f"{0.01 * k:.2f}"] * time + [f"{k + j}" for j in range(len(names) - time)])
                for k in range(rows)]
        (folder / "imu.csv").write_text("\n".join([",".join(names), *body]) + "\n")

    table(["rep", "rig"])
    (folder / "report.json").write_text(json.dumps({"params": {"mode": "accel"}, "scenario": {"name": "braking"}}))
    found = prediction_table(folder)
    assert (found.channels, found.mode, found.scenario) == ("rig", "accel", "braking")
    assert found.columns == ("t", *(f"rig_{a}" for a in axes))
    prediction = load_prediction(folder)
    np.testing.assert_allclose(prediction.t, 0.01 * np.arange(12))
    np.testing.assert_array_equal(prediction.values[:, 0], np.arange(12) + 6)  # rig_fx: the 7th value column
    assert prediction.sample_rate == pytest.approx(100.0) and prediction.channels == "rig"
    table(["rep"])
    (folder / "report.json").write_text("not json")
    found = prediction_table(folder)
    assert (found.channels, found.mode, found.scenario) == ("rep", None, None)
    table(["rep"], time=False)
    with pytest.raises(InputError) as info:
        prediction_table(folder)
    assert str(info.value) == (f"{folder / 'imu.csv'}: header has no 't' column; pass a run folder written by "
                               "`workbench run`")
    table(["ref"])
    with pytest.raises(InputError) as info:
        prediction_table(folder)
    assert str(info.value) == (f"{folder / 'imu.csv'}: header has neither rig_fx…rig_wz nor rep_fx…rep_wz; pass a run "
                               "folder written by `workbench run`")
    table(["rep"], rows=9)
    with pytest.raises(InputError) as info:
        load_prediction(folder)
    assert str(info.value) == (f"{folder / 'imu.csv'}: fewer than 10 rows or non-finite values; re-run `workbench "
                               "run` to rewrite it")
    table(["rep"], rows=10)
    assert load_prediction(folder).values.shape == (10, 6)
    (folder / "imu.csv").write_text((folder / "imu.csv").read_text().replace(",5,", ",x,", 1))
    with pytest.raises(InputError) as info:
        load_prediction(folder)
    assert str(info.value) == (f"{folder / 'imu.csv'}: not a complete numeric table; re-run `workbench run` to rewrite "
                               "it")


def test_a_vibration_above_the_band_leaves_the_time_alignment_as_if_it_were_not_there():
    """The recording is the known run from t = 3 s, sampled at 200 Hz like the prediction, with a 45 Hz, 1 m/s²
    vibration along f (so that |f| carries it linearly): both magnitudes are low-passed at 10 Hz (4th-order
    Butterworth, forward and back: −100 dB at 45 Hz) before the correlation on its 20 ms grid, where an
    unfiltered 45 Hz would alias to 5 Hz. So the peak correlation and the offset are those of the same recording
    without the vibration. (The vibration is faded in and out 1 s from the ends: the filter's odd-extension
    padding turns a vibration at an end into a transient as large as the vibration itself, which |f|, varying by
    only 0.01 m/s² here, cannot absorb — noticed here, left as it is.)"""
    from sensor_fixtures import known_run

    from pipeline.sensor.alignment import estimate_time_alignment

    t, x = known_run(duration=40.0, rate=200.0, rest=5.0)
    tau = np.arange(30 * 200) / 200.0
    y = np.column_stack([np.interp(3.0 + tau, t, x[:, i]) for i in range(6)])
    clean = estimate_time_alignment(tau, y, t, x)
    along = y[:, :3] / np.linalg.norm(y[:, :3], axis=1)[:, None]  # along f: |f| itself vibrates, linearly
    envelope = np.clip(tau - 1.0, 0.0, 1.0) * np.clip(29.0 - tau, 0.0, 1.0)  # none in the first and last second
    y[:, :3] += along * (envelope * np.sin(2 * np.pi * 45.0 * tau))[:, None]
    time = estimate_time_alignment(tau, y, t, x)
    assert time.peak_correlation == pytest.approx(clean.peak_correlation, abs=0.01)
    assert time.offset == pytest.approx(clean.offset, abs=5e-4) and abs(clean.offset - 3.0) < 5e-3


def test_allan_deviation_grid_counts_its_points_per_decade_over_a_fractional_span():
    """n = 11 331 samples: n/9 = 1259 clusters, 3.1 decades; 5 points a decade is int(5·3.1) + 1 = 16 log-spaced
    cluster sizes from 1 to 1259, rounded and deduplicated (an odd count of intervals: 15)."""
    rng = np.random.default_rng(9)
    n = 11_331
    top = math.log10(n / 9)
    assert int(5 * top) == 15
    curve = allan_deviation(rng.standard_normal(n), 100.0, points_per_decade=5)
    expected = np.unique(np.round(10.0 ** (np.arange(16) * top / 15)))
    np.testing.assert_array_equal(np.round(curve.tau * 100.0), expected)
