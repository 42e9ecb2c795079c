"""Results of the rig package that are computed and were never asserted (issue 22: unseen mutation score), each
against an independent oracle: finite differences of the written samples, the budgets stated in the module
docstrings worked out by hand, and the documented file contents."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pipeline.kinematics.robots import load_robot
from pipeline.rig.excitation import ExcitationParams, make_excitation, playback_notes, write_excitation


@pytest.fixture(scope="module")
def ur10():
    return load_robot("ur10")


@pytest.fixture(scope="module")
def excitation(ur10):
    params = ExcitationParams(period=0.008, duration=6.0, fade=1.0, reversal_segment=4.0, seed=3)
    return make_excitation(ur10, params)


def test_each_joint_is_scaled_until_the_first_of_its_three_budgets_is_reached(ur10, excitation) -> None:
    """Peak |q − neutral| ≤ min(½ margin, 5°), peak speed ≤ ½ v_max and acceleration ≤ ½ a_max, by first and
    second differences of the samples (8 ms), and one of the three is reached exactly on every joint; the stated
    uses are those peaks over the limits."""
    period = excitation.params.period
    q = excitation.q
    neutral = ur10.neutral_q
    margin = np.minimum(neutral - ur10.q_min, ur10.q_max - neutral)
    budget = np.minimum(0.5 * margin, math.radians(5.0))
    head = int(round(6.0 / period)) + 1  # the multisine part
    position = np.abs(q[:head] - neutral).max(axis=0)
    speed = np.abs(np.diff(q[:head], axis=0)).max(axis=0) / period
    acceleration = np.abs(np.diff(q[:head], 2, axis=0)).max(axis=0) / period**2
    use = np.column_stack([position / budget, speed / (0.5 * ur10.v_max), acceleration / (0.5 * ur10.a_max)])
    assert np.all(use <= 1.0 + 1e-9)
    np.testing.assert_allclose(use.max(axis=1), 1.0, rtol=1e-9)
    whole_speed = np.abs(np.diff(q, axis=0)).max(axis=0) / period
    whole_acceleration = np.abs(np.diff(q, 2, axis=0)).max(axis=0) / period**2
    np.testing.assert_allclose(excitation.position_use, np.abs(q - neutral).max(axis=0) / margin, rtol=1e-12)
    np.testing.assert_allclose(excitation.speed_use, whole_speed / ur10.v_max, rtol=1e-12)
    np.testing.assert_allclose(excitation.acceleration_use, whole_acceleration / ur10.a_max, rtol=1e-12)
    np.testing.assert_allclose(np.diff(excitation.t), period, rtol=1e-12)
    assert excitation.t.size == q.shape[0] == head + 6 * 500 and excitation.joint_names == ur10.joint_names


def test_the_reversal_segments_peak_at_a_tenth_of_the_speed_limit_unless_another_budget_binds(ur10,
                                                                                               excitation) -> None:
    """Slow sines at 0.5 Hz in a fade of one period (2 s) at each end of 4 s: the joint's peak speed is
    0.1·v_max, or its position or acceleration budget is reached instead."""
    period = excitation.params.period
    head = int(round(6.0 / period)) + 1
    neutral = ur10.neutral_q
    margin = np.minimum(neutral - ur10.q_min, ur10.q_max - neutral)
    budget = np.minimum(0.5 * margin, math.radians(5.0))
    for j in range(6):
        segment = excitation.q[head + 500 * j: head + 500 * (j + 1), j]
        speed = np.abs(np.diff(segment)).max() / period
        acceleration = np.abs(np.diff(segment, 2)).max() / period**2
        uses = (np.abs(segment - neutral[j]).max() / budget[j], speed / (0.1 * ur10.v_max[j]),
                acceleration / (0.5 * ur10.a_max[j]))
        assert max(uses) == pytest.approx(1.0, rel=1e-9) and all(u <= 1.0 + 1e-9 for u in uses), (j, uses)
        assert segment[-1] == pytest.approx(neutral[j], abs=1e-12)  # the fade ends the segment on the neutral pose
        # the fade is a raised cosine over one period (2 s) at each end: a quarter period in, ≤ half the envelope
        quarter = segment[int(round(0.5 / period)) - 1] - neutral[j]
        assert abs(quarter) <= 0.5 * np.abs(segment - neutral[j]).max() + 1e-12


@pytest.mark.parametrize(("period", "milliseconds", "rate"), [(0.008, "8", "125"), (0.002, "2", "500")])
def test_playback_notes_state_the_rows_period_and_rate(period, milliseconds, rate) -> None:
    notes = playback_notes("ur10", period)
    assert f"one row per {milliseconds}-ms controller cycle" in notes
    assert f"`servoj(q, t={period:g}, lookahead_time=0.03, gain=300)` at {rate} Hz" in notes
    assert f"`actual_q` (measured) at {rate} Hz" in notes and "C4G" not in notes
    comau = playback_notes("smart_six")
    assert "## Comau C4G Open (SMART SiX)" in comau and "one row per 2-ms controller cycle" in comau
    assert "servoj" not in comau


def test_written_excitation_files_hold_the_trajectory_its_controller_copy_and_its_limits(ur10, excitation,
                                                                                           tmp_path) -> None:
    paths = write_excitation(ur10, tmp_path, excitation=excitation)
    assert sorted(p.name for p in paths.values()) == ["README.md", "excitation.csv", "excitation.json",
                                                      "excitation_controller_deg.csv"]
    table = np.loadtxt(paths["urdf"], delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 0], excitation.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(table[:, 1:], excitation.q, rtol=0, atol=1e-11)  # %.12g
    controller = np.loadtxt(paths["controller"], delimiter=",", skiprows=1)
    np.testing.assert_allclose(controller[:, 1:], np.rad2deg(excitation.q), rtol=1e-11)  # UR: sign +1, offset 0
    meta = json.loads(paths["meta"].read_text())
    assert meta["robot"] == "ur10" and meta["neutral_q"] == ur10.neutral_q.tolist()
    assert meta["params"]["period"] == 0.008 and meta["params"]["reversal_segment"] == 4.0
    assert meta["peak_use_of_limits"] == {"position_margin": np.round(excitation.position_use, 4).tolist(),
                                          "speed": np.round(excitation.speed_use, 4).tolist(),
                                          "acceleration": np.round(excitation.acceleration_use, 4).tolist()}
    assert "one row per 8-ms controller cycle" in paths["readme"].read_text()


@pytest.mark.parametrize("binding", ["position", "speed", "acceleration"])
def test_a_small_enough_fraction_makes_its_budget_the_one_reached_on_every_joint(ur10, binding) -> None:
    """With one fraction at 1 %, that budget binds on every joint: its use is exactly 1 % (the position's of
    the margin, as long as 1 % of the margin is below 5°, and with lines up to 1 Hz only: above, the
    acceleration binds first), by finite differences of the samples."""
    fractions = {"position_fraction": 0.5, "speed_fraction": 0.5, "acceleration_fraction": 0.5}
    fractions[f"{binding}_fraction"] = 0.01
    band = {"f_max": 1.0, "lines": 5} if binding == "position" else {}
    params = ExcitationParams(period=0.008, duration=6.0, fade=1.0, **fractions, **band)
    result = make_excitation(ur10, params)
    q, period, neutral = result.q, params.period, ur10.neutral_q
    margin = np.minimum(neutral - ur10.q_min, ur10.q_max - neutral)
    measured = {"position": np.abs(q - neutral).max(axis=0) / margin,
                "speed": np.abs(np.diff(q, axis=0)).max(axis=0) / period / ur10.v_max,
                "acceleration": np.abs(np.diff(q, 2, axis=0)).max(axis=0) / period**2 / ur10.a_max}
    assert np.all(0.01 * margin < math.radians(5.0))
    np.testing.assert_allclose(measured[binding], 0.01, rtol=1e-9)
    for other in set(measured) - {binding}:
        assert np.all(measured[other] <= 0.5 + 1e-9)


# ---------------------------------------------------------------------------------------------- identify


def hand_identification(n_samples: int = 4500, reversal: bool = True):
    """An Identification of two joints with round numbers, built by hand (no fit)."""
    from pipeline.rig.fit_quality import LatencyEstimate
    from pipeline.rig.identify import Identification
    from pipeline.rig.reversal import ReversalFit, ReversalModel
    from pipeline.rig.tracking import TrackingModel

    t = np.arange(n_samples) * 0.002
    residual = np.column_stack([np.sin(t), 2.0 * np.cos(t)]) * 1e-4
    latency = LatencyEstimate(model=np.array([0.0125, 0.02]), uncertainty=np.array([0.0005, 0.00125]),
                              statistical=np.array([1e-4, 2e-4]), measured=np.array([0.012, np.nan]),
                              measured_sigma=np.array([1e-4, np.inf]))
    fit = ReversalFit(ReversalModel((math.e * 1e-3, 0.0), (4.0, 1.0)), np.array([0.25, 0.01]),
                      np.array([True, False])) if reversal else None
    return Identification(model=TrackingModel(0.004, (12.5, 20.0), (0.7, 0.55)), period=0.002,
                          columns=("q_shoulder", "q_elbow"), vaf=np.array([99.91234, 98.5]),
                          residual_rms=np.array([1e-4, 2e-4]), residual_peak=np.array([3e-4, 4e-4]), t=t,
                          residual=residual, latency=latency, imu_nrmse={"fx": 0.0123, "wz": None},
                          robot="ur10", reversal=fit, imu_nrmse_reversal={"fx": 0.01, "wz": None})


def test_identify_summary_lines_by_hand() -> None:
    from pipeline.rig.identify import summary_lines

    lines = summary_lines(hand_identification())
    assert lines[0].startswith("command period 2 ms; latency = dead time + lag")
    assert lines[1] == (f"{'shoulder':20s} latency  12.50 ± 0.50 ms; natural frequency  12.500 Hz, damping  0.700, "
                        "VAF  99.912 %")
    assert lines[2] == (f"{'elbow':20s} latency  20.00 ± 1.25 ms; natural frequency  20.000 Hz, damping  0.550, "
                        "VAF  98.500 %")
    assert lines[3].startswith("dead time (delay) 4.00 ms: a parameter of the fitted model")
    assert lines[4] == ("fit in the IMU band (ur10; FK of the model vs of the measured joints, NRMSE 0.2–10 Hz, no "
                        "time shift): fx 1.23 %, wz —")
    # peak error of a reversal 2a/e = 2 mrad; the joint that was not kept is left out
    assert lines[5] == "friction at reversals (peak joint error per reversal): shoulder 2.000 mrad at 4.0 Hz (25 % " \
                       "of the residual)"
    assert lines[6] == "fit in the IMU band with the reversal model: fx 1.00 %, wz —"
    plain = summary_lines(dataclasses_replace(hand_identification(reversal=False), imu_nrmse=None, latency=None))
    assert plain[1] == f"{'shoulder':20s}; natural frequency  12.500 Hz, damping  0.700, VAF  99.912 %"
    assert plain[4].startswith("fit in the IMU band: not computed (give --robot")
    assert plain[5].startswith("friction at reversals: not seen")


def dataclasses_replace(value, **changes):
    import dataclasses

    return dataclasses.replace(value, **changes)


def test_identify_rig_block_and_fit_report_by_hand() -> None:
    from pipeline.rig.identify import fit_report, rig_block

    result = hand_identification()
    assert rig_block(result) == {"rig": {"model": "second_order", "delay": 0.004, "natural_frequency": [12.5, 20.0],
                                         "damping": [0.7, 0.55], "reversal_error": [math.e * 1e-3, 0.0],
                                         "reversal_frequency": [4.0, 1.0]}}
    assert set(rig_block(hand_identification(reversal=False))["rig"]) == {"model", "delay", "natural_frequency",
                                                                          "damping"}
    report = fit_report(result, "cmd.csv", "meas.csv")
    step = 3  # ⌈4500 / 2000⌉
    assert (report["commanded"], report["measured"], report["period"], report["samples"]) == ("cmd.csv", "meas.csv",
                                                                                              0.002, 4500)
    assert report["joints"] == ["shoulder", "elbow"]
    assert report["latency_ms"] == [12.5, 20.0] and report["latency_uncertainty_ms"] == [0.5, 1.25]
    assert report["latency_measured_ms"] == [12.0, None]  # not measurable: None, not NaN
    assert report["dead_time_ms"] == 4.0 and report["robot"] == "ur10"
    assert report["imu_band_nrmse_percent"] == {"fx": 1.23, "wz": None}
    assert report["imu_band_nrmse_percent_with_reversal"] == {"fx": 1.0, "wz": None}
    assert report["reversal"]["peak_error_rad"] == pytest.approx([2e-3, 0.0])
    assert report["reversal"]["kept"] == [True, False] and report["reversal"]["residual_variance_removed"] == [0.25,
                                                                                                             0.01]
    assert report["vaf_percent"] == [99.912, 98.5]
    assert len(report["residual"]["t"]) == 1500 and report["residual"]["t"][1] == pytest.approx(step * 0.002)
    assert report["residual"]["q"]["q_elbow"][:2] == pytest.approx([2e-4, 2e-4 * math.cos(step * 0.002)])
    assert len(fit_report(result, "c", "m", max_points=4500)["residual"]["t"]) == 4500
    assert len(fit_report(result, "c", "m", max_points=4499)["residual"]["t"]) == 2250


def joint_log(t, q, columns=("q_a", "q_b")):
    from pipeline.rig.identify import JointLog

    return JointLog(np.asarray(t, float), np.asarray(q, float), tuple(columns))


def test_logs_are_aligned_on_the_commands_grid_over_their_common_span_of_at_least_500_samples() -> None:
    from pipeline.errors import InputError
    from pipeline.rig.identify import _align

    t = np.arange(1000) * 0.002
    command = joint_log(t, np.column_stack([t, -t]))
    measured = joint_log(0.0011 + np.arange(600) * 0.002, np.column_stack([3.0 * (0.0011 + np.arange(600) * 0.002),
                                                                           np.zeros(600)]))
    grid, cmd, meas, period, inside = _align(command, measured)
    assert period == pytest.approx(0.002) and np.array_equal(grid, t) and np.array_equal(cmd, command.q)
    assert inside.sum() == 599 and inside[1] and not inside[0]  # 0.002 … 1.1990 within 0.0011 … 1.1991
    np.testing.assert_allclose(meas[inside, 0], 3.0 * t[inside], rtol=1e-12)  # linear: interpolated exactly
    short = joint_log(measured.t[:500], measured.q[:500])  # 499 command samples inside
    with pytest.raises(InputError, match=r"^--measured: the logs overlap on 499 command samples, fewer than 500; "):
        _align(command, short)
    assert _align(command, joint_log(measured.t[:501], measured.q[:501]))[4].sum() == 500
    with pytest.raises(InputError, match=r"joint columns \['q_a', 'q_c'\] differ from the commanded \['q_a', 'q_b'\]"):
        _align(command, joint_log(measured.t, measured.q, ("q_a", "q_c")))


def test_a_jittered_command_is_put_on_its_median_period_and_an_even_one_is_kept() -> None:
    from pipeline.rig.identify import _uniform_command

    t = np.arange(101) * 0.002
    even = joint_log(t + 1e-7 * np.sin(np.arange(101)), np.column_stack([t, t]))  # within atol 1e-7
    assert _uniform_command(even)[0] is even.t
    jitter = t.copy()
    jitter[50] += 0.0004
    grid, q, period = _uniform_command(joint_log(jitter, np.column_stack([2.0 * jitter, 5.0 + jitter])))
    assert period == pytest.approx(0.002) and grid.size == 101
    np.testing.assert_allclose(grid, t, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q, np.column_stack([2.0 * t, 5.0 + t]), rtol=0, atol=1e-12)


def test_the_start_delay_is_the_correlation_lag_less_the_group_delay_of_a_10_hz_lag() -> None:
    """A measurement that is the command 15 samples (30 ms) late: lag 30 ms − 2·0.7/(2π·10) s; a joint that does not
    move is left out; nothing moving is refused; a lag below the group delay gives 0."""
    from pipeline.errors import InputError
    from pipeline.rig.identify import _start_delay

    rng = np.random.default_rng(4)
    n = 3000
    command = np.column_stack([np.cumsum(rng.normal(size=n)), np.zeros(n)])
    late = np.vstack([np.repeat(command[:1], 15, axis=0), command[:-15]])
    inside = np.ones(n, bool)
    group = 2 * 0.7 / (2 * math.pi * 10.0)
    assert _start_delay(command, late, inside, 0.002) == pytest.approx(0.030 - group, abs=1e-12)
    early = np.vstack([np.repeat(command[:1], 5, axis=0), command[:-5]])  # 10 ms < 22.3 ms
    assert _start_delay(command, early, inside, 0.002) == 0.0
    with pytest.raises(InputError, match="no joint moves in the command"):
        _start_delay(np.zeros((n, 2)), late, inside, 0.002)
    # two joints, one on time (lag 0 is a candidate) and one 23 samples late: the median lag is 23 ms
    both = np.column_stack([command[:, 0], np.cumsum(rng.normal(size=n))])
    measured = np.column_stack([both[:, 0], np.concatenate([np.repeat(both[:1, 1], 23), both[:-23, 1]])])
    assert _start_delay(both, measured, inside, 0.002) == pytest.approx(0.5 * 0.046 - group, abs=1e-12)


def test_the_robot_of_a_log_is_the_one_whose_joint_names_it_carries() -> None:
    from pipeline.rig.identify import robot_of

    smart = load_robot("smart_six")
    assert robot_of(tuple(f"q_{j}" for j in smart.joint_names)).spec.name == "smart_six"
    ur10 = load_robot("ur10")
    ur5 = load_robot("ur5")
    assert ur10.joint_names == ur5.joint_names  # the UR family shares its joint names: no single robot
    assert robot_of(tuple(f"q_{j}" for j in ur10.joint_names)) is None
    assert robot_of(("q_a", "q_b")) is None
    smart_columns = tuple(f"q_{j}" for j in smart.joint_names)
    assert robot_of(smart_columns + ("q_gripper",)) is None  # the same names and one more: not that robot
    assert robot_of(smart_columns[:-1] + ("q_zz",)) is None  # a different last name (sorts after the robot's)


@pytest.mark.parametrize(("text", "message"), [
    ("x,q_a\n0,1\n", r"^--commanded: log\.csv must start with a header 't,q_<joint>,\.\.\.'; got 'x,q_a'$"),
    ("t,q_a\n0,1\n", "needs at least two rows of finite numbers"),
    ("t,q_a,q_b\n0,1,2\n0.002,1\n", r"^--commanded: log\.csv: a row has a non-numeric or missing value \("),
])
def test_a_joint_log_without_a_time_header_or_with_a_short_row_is_refused(tmp_path, text, message) -> None:
    from pipeline.errors import InputError
    from pipeline.rig.identify import read_joint_log

    path = tmp_path / "log.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_joint_log(path, "commanded")


def test_a_joint_log_reads_only_its_joint_columns_in_file_order(tmp_path) -> None:
    from pipeline.rig.identify import read_joint_log

    path = tmp_path / "log.csv"
    path.write_text("\ufefft,speed,q_b,note,q_a\n0,9,1,7,2\n0.002,9,3,7,4\n")
    log = read_joint_log(path, "measured")
    assert log.columns == ("q_b", "q_a") and log.q.tolist() == [[1.0, 2.0], [3.0, 4.0]]
    assert log.t.tolist() == [0.0, 0.002]


def test_a_non_utf8_joint_log_names_the_files_own_byte_and_line(tmp_path) -> None:
    from pipeline.errors import InputError
    from pipeline.rig.identify import read_joint_log

    path = tmp_path / "log.csv"
    path.write_bytes(b"t,q_a\n0,1\n0.002,\xff\n")
    with pytest.raises(InputError, match=r"^--measured: log\.csv: byte 16 \(line 3\) is not UTF-8 text; give a CSV"):
        read_joint_log(path, "measured")
    path.write_bytes(b"t,q_\xe9\n0,1\n")
    with pytest.raises(InputError, match=r"^--measured: log\.csv: byte 4 \(line 1\) is not UTF-8 text"):
        read_joint_log(path, "measured")


# -------------------------------------------------------------------------------------------- evaluation


def torque_result(peak, limit, payload_peak=(0.0, 0.0), payload_limit=(None, None)):
    from pipeline.rig.torques import TorqueResult

    zeros = np.zeros((3, 2))
    return TorqueResult(("base", "wrist"), zeros, zeros, tuple(peak), (1.25, 2.5), tuple(limit), "datasheet",
                        tuple(payload_peak), (0.5, 3.75), tuple(payload_limit), True, "allowable moment")


def test_torque_messages_fail_above_the_limit_and_warn_above_80_percent_with_their_numbers() -> None:
    from pipeline.rig.evaluation import torque_messages

    failures, warnings = torque_messages(torque_result((100.5, 80.0), (100.0, 100.0)))
    assert failures == ["joint 1 (base) torque peaks at 100.5 N·m at 1.2 s, 100 % of its 100 N·m limit "
                        "(datasheet)"]
    assert warnings == []  # exactly 80 %: not above it
    failures, warnings = torque_messages(torque_result((100.0, 80.5), (100.0, 100.0), (5.0, 0.0), (4.0, None)))
    assert warnings == ["joint 1 (base) torque peaks at 100.0 N·m at 1.2 s, 100 % of its 100 N·m limit (datasheet)",
                        "joint 2 (wrist) torque peaks at 80.5 N·m at 2.5 s, 80 % of its 100 N·m limit (datasheet)"]
    assert failures == ["joint 1 (base) payload moment peaks at 5.0 N·m at 0.5 s, 125 % of its 4 N·m limit "
                        "(allowable moment)"]
    assert torque_messages(torque_result((1e6, 1e6), (None, None))) == ([], [])  # no limit known: no judgement


def test_torque_result_ratios_and_summary() -> None:
    result = torque_result((50.0, 30.0), (100.0, None), (2.0, 1.0), (4.0, None))
    assert result.ratio == (0.5, None) and result.payload_ratio == (0.5, None)
    summary = result.to_dict()
    assert summary["ratio"] == [0.5, None] and summary["payload_ratio"] == [0.5, None]
    assert summary["peak_time_s"] == [1.25, 2.5] and summary["payload_peak_time_s"] == [0.5, 3.75]
    assert summary["limit_source"] == "datasheet" and summary["payload_limit_source"] == "allowable moment"
    assert summary["arm_has_inertia"] is True and summary["joint_names"] == ["base", "wrist"]


@pytest.mark.parametrize(("value", "text"), [(None, "n/a"), (0.0123, "12.3 ms"), (-0.0123, "-12.3 ms"),
                                             (0.4999, "499.9 ms"), (0.5, "> 500 ms (not found)"),
                                             (-0.5, "< − 500 ms (not found)")])
def test_latency_text_says_when_the_peak_is_at_the_edge_of_the_search(value, text) -> None:
    from pipeline.rig.evaluation import latency_found, latency_text

    assert latency_text(value) == text
    assert latency_found(value) == (text.endswith(" ms") and "not found" not in text)


def test_a_delayed_band_limited_signal_has_its_delay_as_latency_and_no_shape_error_after_the_shift() -> None:
    """A sum of sines inside 0.2–10 Hz, measured 37.5 ms late (sampled exactly): the latency is 37.5 ms to a
    fraction of a sample and the NRMSE after advancing by it is near 0, while without the shift it is large."""
    from pipeline.evaluation.metrics import MetricsParams
    from pipeline.rig.evaluation import estimate_latency, shifted_nrmse

    rate = 200.0
    t = np.arange(0, 30.0, 1 / rate)

    def wave(time):
        return sum(np.sin(2 * np.pi * f * time + p) for f, p in ((0.7, 0.3), (1.9, 1.1), (3.3, 2.0), (5.1, 0.4)))

    params = MetricsParams(trim=1.0)
    reference, late = wave(t), wave(t - 0.0375)
    delay = estimate_latency(reference, late, rate, params)
    assert delay == pytest.approx(0.0375, abs=0.2 / rate)
    assert shifted_nrmse(reference, late, delay, rate, params) < 0.01
    assert shifted_nrmse(reference, late, 0.0, rate, params) > 0.3
    assert estimate_latency(np.zeros(t.size), late, rate, params) is None
    assert shifted_nrmse(np.full(t.size, 2.0), late, 0.0, rate, params) is None


# ------------------------------------------------------------------------------------------ precompensation


def test_the_taper_is_one_to_two_thirds_of_the_cutoff_then_a_raised_cosine_to_zero() -> None:
    from pipeline.rig.precompensation import taper

    cutoff = 15.0
    f = np.array([0.0, 9.99, 10.0, 12.5, 13.75, 15.0, 40.0, -12.5])
    expected = [1.0, 1.0, 1.0, 0.5, 0.5 * (1 + math.cos(0.75 * math.pi)), 0.0, 0.0, 0.5]
    np.testing.assert_allclose(taper(f, cutoff), expected, rtol=0, atol=1e-12)


def test_a_cutoff_at_the_controllers_nyquist_is_refused_and_one_just_below_is_kept() -> None:
    from pipeline.errors import ParameterError
    from pipeline.rig.precompensation import check_cutoff

    check_cutoff(249.99, 0.002)
    with pytest.raises(ParameterError) as caught:
        check_cutoff(250.0, 0.002)
    assert str(caught.value) == ("rig.precompensation_cutoff: 250 Hz is not below the controller Nyquist frequency "
                                 "250 Hz; lower it")


def test_the_peak_command_gain_is_reached_inside_the_taper_and_is_the_largest_over_the_joints() -> None:
    """For a damped lag 1/|G| grows with f, so |C| peaks between 2/3 of the cutoff and the cutoff (above it
    |C| = 1); peak_gain is the largest of the joints' peaks."""
    from pipeline.rig.precompensation import compensator_response, joint_peak_gains, peak_gain
    from pipeline.rig.tracking import TrackingModel

    model = TrackingModel(0.005, (10.0, 14.0), (0.7, 0.9))
    peaks = joint_peak_gains(model, 0.002, 15.0)
    for j, (gain, frequency) in enumerate(peaks):
        assert 10.0 <= frequency <= 15.0 and gain > 1.0
        grid = np.linspace(0.0, 250.0, 4001)
        assert gain == pytest.approx(np.abs(compensator_response(model, j, grid, 0.002, 15.0)).max())
        above = np.abs(compensator_response(model, j, np.array([15.0, 40.0, 200.0]), 0.002, 15.0))
        np.testing.assert_allclose(above, 1.0, rtol=1e-12)
    assert peaks[0][0] > peaks[1][0]  # the slower joint needs more gain
    assert peak_gain(model, 0.002, 15.0) == max(g for g, _ in peaks)


# ---------------------------------------------------------------------------------- reversal and response


def test_the_reversal_fit_recovers_a_known_amplitude_and_grid_frequency_and_keeps_only_what_removes_5_percent():
    """Residual = a·(unit response at a grid frequency) on joint 0: the fit returns that a and f and removes all
    of the variance; joint 1's residual is white noise (kept only above 5 %: not kept, a = 0); joint 2 never
    reverses (left at the first grid frequency, nothing removed); a negative response is never kept. Joint 0's
    reversals fall on samples, where the central-difference speed is exactly 0 (σ = 0): the old check, a step of
    σ's sign by more than 1, missed them all and fitted nothing."""
    from pipeline.rig.reversal import FREQUENCY_GRID, fit_reversal, reversal_signal, unit_response

    period = 0.002
    t = np.arange(4000) * period
    actual = np.column_stack([0.2 * np.sin(2 * np.pi * 0.5 * t), 0.1 * np.sin(2 * np.pi * 0.7 * t), 0.01 * t])
    f = FREQUENCY_GRID[5]
    sign = reversal_signal(actual, period)
    residual = np.column_stack([3e-4 * unit_response(sign[:, 0], f, period),
                                np.random.default_rng(1).normal(0.0, 1e-5, t.size), np.zeros(t.size)])
    fit = fit_reversal(residual, actual, period)
    assert fit.model.amplitude[0] == pytest.approx(3e-4, rel=1e-9) and fit.model.frequency[0] == f
    assert fit.reduction[0] == pytest.approx(1.0, rel=1e-9) and fit.kept.tolist() == [True, False, False]
    assert fit.model.amplitude[1] == 0.0 and fit.reduction[1] < 0.05
    assert fit.model.frequency[2] == FREQUENCY_GRID[0] and fit.reduction[2] == 0.0 and fit.any
    flipped = fit_reversal(-residual, actual, period)
    assert flipped.model.amplitude[0] == 0.0 and not flipped.kept[0]
    inside = t < 4.0  # the mask: the same fit on the first half
    assert fit_reversal(residual, actual, period, inside).model.amplitude[0] == pytest.approx(3e-4, rel=1e-9)


def test_reversal_model_values_are_checked_and_come_in_pairs() -> None:
    from pipeline.errors import ParameterError
    from pipeline.rig.reversal import ReversalModel, from_params

    assert from_params(None, None) is None
    model = from_params((1e-3, 0.0), (5.0, 2.0))
    assert model.peak_error.tolist() == pytest.approx([2e-3 / math.e, 0.0])
    for error, frequency, message in [((1e-3,), None, "go together"), (None, (5.0,), "go together"),
                                      ((1e-3,), (5.0, 1.0), "one value per joint each"),
                                      ((-1e-3,), (5.0,), r"reversal_error\[0\]: -0.001 rad must be a number ≥ 0"),
                                      ((0.0, float("nan")), (5.0, 5.0), r"reversal_error\[1\]: nan"),
                                      ((0.0,), (0.0,), r"reversal_frequency\[0\]: 0.0 Hz must be a positive number")]:
        with pytest.raises(ParameterError, match=message):
            from_params(error, frequency)
    assert ReversalModel((0.0,), (1e-9,)).frequency == (1e-9,)


def test_a_mismatched_model_and_the_improvement_it_is_judged_by() -> None:
    from pipeline.rig.response import Fidelity, mismatched_model
    from pipeline.rig.tracking import TrackingModel

    nominal = TrackingModel(0.01, (10.0, 20.0), (0.5, 1.0))
    assert mismatched_model(nominal) == TrackingModel(0.012, (8.0, 16.0), (0.6, 1.2))
    assert mismatched_model(nominal, 1.1, 0.9, 0.0) == TrackingModel(0.01, (11.0, 22.0), (0.45, 0.9))
    fidelity = Fidelity(("fx", "fy", "fz", "wx"), (0.4, None, 0.3, 0.2), (0.01, 0.01, 0.01, 0.01),
                        (0.1, 0.1, None, 0.0))
    assert fidelity.improvement() == (pytest.approx(4.0), None, None, None)


def test_fidelity_refuses_unknown_channels_before_any_work() -> None:
    from types import SimpleNamespace

    from pipeline.rig.response import fidelity_under_mismatch
    from pipeline.rig.tracking import TrackingModel

    result = SimpleNamespace(rig=None, robot=None, params=SimpleNamespace(clik=SimpleNamespace(period=0.002)),
                             clik=SimpleNamespace(t=None, q=None), reference=None)
    with pytest.raises(ValueError, match=r"channels: unknown \['ax', 'fq'\]; choose from fx, fy, fz, wx, wy, wz"):
        fidelity_under_mismatch(result, TrackingModel(0.0, (10.0,), (0.7,)), ("fx", "fq", "ax"))


def test_rig_bode_of_the_model_is_its_lag_and_delay_in_closed_form() -> None:
    """|H| = ω_n²/|ω_n² − ω² + 2jζω_nω| in dB, phase −ωτ + arg (unwrapped from 0); the command is 0 dB / 0° with
    pre-compensation off; the default grid runs from 0.01 Hz to 0.45/T in 400 points."""
    from pipeline.rig.response import rig_bode
    from pipeline.rig.tracking import TrackingModel

    model = TrackingModel(0.008, (12.0,), (0.7,))
    f = np.array([0.1, 1.0, 5.0, 12.0, 30.0])
    bode = rig_bode(model, 0.002, None, f)
    wn, w = 2 * np.pi * 12.0, 2 * np.pi * f
    lag = wn**2 / (wn**2 - w**2 + 2j * 0.7 * wn * w)
    np.testing.assert_allclose(bode.model_gain_db[0], 20 * np.log10(np.abs(lag)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(bode.model_phase_deg[0], np.degrees(np.unwrap(np.angle(lag * np.exp(-1j * w * 0.008)))),
                               rtol=0, atol=1e-9)
    assert bode.model_gain_db[0, 3] == pytest.approx(20 * np.log10(1 / 1.4), abs=1e-9)  # |H(f_n)| = 1/(2ζ)
    np.testing.assert_allclose(bode.command_gain_db, 0.0, atol=1e-12)
    np.testing.assert_allclose(bode.command_phase_deg, 0.0, atol=1e-12)
    full = rig_bode(model, 0.002, 15.0)
    assert full.frequency.size == 400 and full.frequency[0] == pytest.approx(0.01)
    assert full.frequency[-1] == pytest.approx(225.0)
    in_band = full.frequency < 10.0
    np.testing.assert_allclose(full.compensated_gain_db[0, in_band], 0.0, atol=1e-9)  # H·C = 1 in the band


# -------------------------------------------------------------------------------------- small checks


def test_tracking_model_and_simulation_refuse_bad_values_naming_them() -> None:
    from pipeline.errors import ParameterError
    from pipeline.rig.tracking import TrackingModel, simulate_tracking

    with pytest.raises(ParameterError, match="^rig: natural_frequency and damping need one value per joint each$"):
        TrackingModel(0.0, (10.0, 10.0), (0.7,))
    with pytest.raises(ParameterError, match=r"^rig.damping\[1\]: 0.0 must be a positive number$"):
        TrackingModel(0.0, (10.0, 10.0), (0.7, 0.0))
    model = TrackingModel(0.0, (10.0, 10.0), (0.7, 0.7))
    with pytest.raises(ParameterError, match=r"^rig: command must be \(samples, 2\); got shape \(5, 3\)$"):
        simulate_tracking(model, np.zeros((5, 3)), 0.002)
    with pytest.raises(ParameterError, match=r"^rig: controller period 0.0 s must be a positive number$"):
        simulate_tracking(model, np.zeros((5, 2)), 0.0)


def test_a_robot_without_a_default_rig_model_gets_the_generic_one_with_a_warning() -> None:
    from pipeline.rig.defaults import default_model

    choice = default_model("kr6", joints=6)
    assert choice.name == "robot_default:kr6"
    assert choice.warning == ("rig: no default rig model for robot 'kr6'; using the generic estimate (6 ms + 12 Hz "
                              "/ ζ 0.7); identify the real one")
    assert choice.model.delay == 0.006 and choice.model.natural_frequency == (12.0,) * 6
    assert choice.model.damping == (0.7,) * 6
    assert default_model("ur10").warning is None


def test_torque_and_payload_limits_of_a_robot_spec_without_them() -> None:
    """Older robot specs carry no torque_limits: UR robots take the URDF efforts, others none; the SMART SiX
    carries the manual's allowable wrist moments (11.7, 11.7, 5.8 N·m on axes 4–6) when its spec has none."""
    from types import SimpleNamespace

    from pipeline.rig.torques import payload_moment_limits, torque_limits

    def robot(name, **spec):
        return SimpleNamespace(model=SimpleNamespace(nv=6, effortLimit=np.arange(1.0, 7.0)),
                               spec=SimpleNamespace(name=name, **spec))

    assert torque_limits(robot("ur10")) == ((1.0, 2.0, 3.0, 4.0, 5.0, 6.0), "ur10: URDF effort (ur_description)")
    assert torque_limits(robot("kr6")) == ((None,) * 6, "kr6: no published joint torque limits")
    assert torque_limits(robot("kr6", torque_limits=None)) == ((None,) * 6, "kr6: no published joint torque limits")
    assert torque_limits(robot("kr6", torque_limits=(1, None, 3, 4, 5, 6), torque_limit_source="manual")) == (
        (1.0, None, 3.0, 4.0, 5.0, 6.0), "kr6: manual")
    assert payload_moment_limits(robot("smart_six")) == (None, None, None, 11.7, 11.7, 5.8)
    assert payload_moment_limits(robot("kr6")) == (None,) * 6
    assert payload_moment_limits(robot("kr6", payload_moment_limits=(None,) * 3 + (1, 2, 3))) == (None,) * 3 + (
        1.0, 2.0, 3.0)


def test_the_trim_leaves_at_least_the_middle_half_of_a_short_record() -> None:
    from pipeline.rig.evaluation import _trim

    assert _trim(1000, 100.0, 2.0) == slice(200, 800)
    assert _trim(100, 10.0, 5.0) == slice(23, 77)  # 2·50 ≥ 92: cut ⌊92/4⌋ = 23
    assert _trim(100, 10.0, 4.6) == slice(23, 77)  # 2·46 = 92 ≥ 92 as well: the rule's edge is inclusive
    assert _trim(100, 10.0, 4.5) == slice(45, 55)  # 90 < 92: kept


def test_a_low_pass_only_band_still_finds_the_latency() -> None:
    from pipeline.evaluation.metrics import MetricsParams
    from pipeline.rig.evaluation import estimate_latency

    rate = 100.0
    t = np.arange(0, 20.0, 1 / rate)
    wave = np.sin(2 * np.pi * 0.9 * t) + 0.5 * np.sin(2 * np.pi * 2.3 * t + 1.0)
    late = np.sin(2 * np.pi * 0.9 * (t - 0.05)) + 0.5 * np.sin(2 * np.pi * 2.3 * (t - 0.05) + 1.0)
    params = MetricsParams(trim=1.0, band_low_hz=0.0, band_hz=80.0)  # above 0.95 · Nyquist: capped there
    assert estimate_latency(wave, late, rate, params) == pytest.approx(0.05, abs=0.002)


# ------------------------------------------------------------------------------------------ measured logs


def write_lines(tmp_path, name, lines):
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


RTDE_HEADER = "timestamp,actual_q_0,actual_q_1,actual_q_2,actual_q_3,actual_q_4,actual_q_5,speed_scaling"


def rtde_rows(times):
    return [f"{t:.6f},0.1,0.2,0.3,0.4,0.5,0.6,1.0" for t in times]


@pytest.mark.parametrize(("lines", "message"), [
    ([RTDE_HEADER, *rtde_rows([0.0, 0.002, 0.004, 0.004, 0.006])],
     r"line 5 field timestamp: time does not increase \(0.004000 then 0.004000 s\)"),
    ([RTDE_HEADER.replace(",actual_q_5", ""), *rtde_rows([0.0, 0.002])], r"line 1 has no field actual_q_5; record"),
    ([RTDE_HEADER, *rtde_rows([0.0, 0.002, 0.004]), "0.006,0.1"],
     r"'.+' \(after header line 1\); fix or remove the row$"),
    (["actual_q_0,actual_q_1,actual_q_2,actual_q_3,actual_q_4,actual_q_5,timestamp",
      "0.1,0.2,0.3,0.4,0.5,0.6,0.0", "0.1,0.2,0.3,0.4,0.5,0.6,0.002", "0.1,0.2"],
     r"last line has 2 fields; the file is cut short"),
    ([RTDE_HEADER, *rtde_rows([0.0, 0.002]), "0.004,0.1,0.2,nan,0.4,0.5,0.6,1.0", *rtde_rows([0.006])],
     r"line 4 field actual_q_2 is not a finite number"),
    ([RTDE_HEADER, *rtde_rows([0.0]), "0.002,0.1,abc,0.3,0.4,0.5,0.6,1.0", *rtde_rows([0.004])],
     r"line 3 field 3 is 'abc', not a number"),
    ([RTDE_HEADER, *rtde_rows([0.0, 0.0, 0.002])], r"line 3: time is not finite and increasing"),
    ([RTDE_HEADER, *rtde_rows([0.0])], r"needs at least two data rows"),
])
def test_an_rtde_log_with_a_bad_row_is_refused_naming_its_line_and_field(tmp_path, lines, message) -> None:
    from pipeline.errors import InputError
    from pipeline.rig.learning.readers import read_measured

    ur10 = load_robot("ur10")
    with pytest.raises(InputError, match=r"^--measured: log\.csv:? " + message):
        read_measured(write_lines(tmp_path, "log.csv", lines), ur10.joint_names, "ur10")


def test_an_rtde_log_is_read_from_its_first_stamp_in_urdf_radians(tmp_path) -> None:
    from pipeline.rig.learning.readers import read_measured

    ur10 = load_robot("ur10")
    log = read_measured(write_lines(tmp_path, "rec.csv", ["# ur_rtde", RTDE_HEADER,
                                                          *rtde_rows([12.5, 12.502, 12.504])]),
                        ur10.joint_names, "ur10")
    assert log.format == "rtde" and log.t.tolist() == pytest.approx([0.0, 0.002, 0.004])
    assert log.q[1].tolist() == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])  # UR: controller = URDF


def test_a_timed_c4g_log_takes_the_measured_half_of_12_axes_in_the_comau_convention(tmp_path) -> None:
    """axis = sign·q + offset with sign (−1, 1, −1, −1, 1, −1) and offset (0, 0, −90°, 0, 0, 0) (the excitation's
    notes, from the C4G manual): q = sign·(axis − offset), in radians; t from the file's own column."""
    from pipeline.errors import InputError
    from pipeline.rig.learning.readers import read_measured

    smart = load_robot("smart_six")
    measured = [10.0, 20.0, -60.0, 5.0, 45.0, -30.0]
    rows = [" ".join(f"{v:g}" for v in [100.0 + 0.002 * k, *([99.0] * 6), *measured]) for k in range(4)]
    log = read_measured(write_lines(tmp_path, "c4g.log", ["# C4G Open", "t " + " ".join(f"a{k}" for k in range(12)),
                                                          *rows]), smart.joint_names, "smart_six")
    sign = np.array([-1, 1, -1, -1, 1, -1])
    offset = np.array([0.0, 0.0, -90.0, 0.0, 0.0, 0.0])
    assert log.format == "c4g" and log.t == pytest.approx([0.0, 0.002, 0.004, 0.006])
    np.testing.assert_allclose(log.q[2], np.radians(sign * (np.array(measured) - offset)), rtol=1e-12)
    rows[2], rows[3] = rows[3], rows[2]
    with pytest.raises(InputError, match=r"^--measured: back\.log line 6 field t: time does not increase "
                                         r"\(100\.006000 then 100\.004000 s\)"):
        read_measured(write_lines(tmp_path, "back.log", ["# C4G Open", "t " + " ".join(f"a{k}" for k in range(12)),
                                                         *rows]), smart.joint_names, "smart_six")
    with pytest.raises(InputError, match=r"^--measured: seven\.log rows have 7 fields; a C4G log has 6 measured"):
        read_measured(write_lines(tmp_path, "seven.log", ["1 2 3 4 5 6 7"] * 3), smart.joint_names, "smart_six")


def test_a_c4g_value_that_is_not_a_number_is_named_by_its_axis_and_file_line(tmp_path) -> None:
    """The refusal names the C4G axis by its 1-based number in the row (axis_1 … axis_6, or axis_1 … axis_12 after
    a t column) and the file line the bad value is on, counted here from the written lines."""
    from pipeline.errors import InputError
    from pipeline.rig.learning.readers import read_measured

    smart = load_robot("smart_six")
    for timed, width, bad in [(False, 6, 3), (False, 6, 6), (True, 12, 2), (True, 12, 12)]:
        rows = [[0.002 * k] * timed + [1.0] * width for k in range(5)]
        rows[3][bad - 1 + timed] = float("nan")
        lines = ["# C4G Open"] + (["t " + " ".join(f"a{k}" for k in range(width))] if timed else [])
        lines += [" ".join(f"{v:g}" for v in row) for row in rows]
        line = 1 + lines.index(" ".join(f"{v:g}" for v in rows[3]))
        with pytest.raises(InputError, match=rf"^--measured: c4g\.log line {line} field axis_{bad} is not a finite"):
            read_measured(write_lines(tmp_path, "c4g.log", lines), smart.joint_names, "smart_six", "c4g")


def test_measured_log_formats_and_empty_files_are_refused_in_one_line(tmp_path) -> None:
    from pipeline.errors import InputError
    from pipeline.rig.learning import readers

    path = write_lines(tmp_path, "log.csv", ["t,q_a", "0,1", "0.002,1"])
    with pytest.raises(InputError, match=r"^--measured-format: 'xls' is not one of auto, csv, rtde, rosbag2, c4g$"):
        readers.read_measured(path, ("a",), "ur10", "xls")
    with pytest.raises(InputError, match=r"^--measured: only\.csv holds no data; give the joint log"):
        readers.read_measured(write_lines(tmp_path, "only.csv", ["# nothing", ""]), ("a",), "ur10")
    with pytest.raises(InputError, match=r"^--measured: only\.csv holds no data"):
        readers.read_measured(tmp_path / "only.csv", ("a",), "ur10", "c4g")
