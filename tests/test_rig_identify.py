"""Rig identification (issue 9, item 5): the excitation is safe, and identification recovers a known model.

Oracles: the robot's limits checked on the written CSV by finite differences; a known tracking model simulated
at a finer rate (0.5 ms, the 2-ms command held) and sampled on another time base (4 ms, offset 1.3 ms) with
white noise and encoder quantisation, so the fitted model is not handed its own discretisation.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from app.cli import main
from pipeline.kinematics.robots import load_robot
from pipeline.rig.excitation import ExcitationParams, make_excitation
from pipeline.rig.identify import JointLog, identify, rig_block
from pipeline.rig.tracking import TrackingModel, simulate_tracking

PERIOD = 0.002
TRUE = TrackingModel(delay=0.0063, natural_frequency=(8.0, 9.0, 10.0, 14.0, 16.0, 18.0),
                     damping=(0.6, 0.7, 0.8, 0.65, 0.9, 0.75))  # fmt: skip
ENCODER_LSB = 2 * np.pi / 2**20  # rad, a 20-bit encoder
NOISE = 1e-5  # rad RMS


def _read(path):
    with open(path, encoding="utf-8") as handle:
        header = handle.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


# One row per controller cycle, from each controller's documentation (not from RobotSpec, the code under test):
# C4G Open 2 ms (DESIGN.md); ur_rtde's rtde_control_interface.cpp: CB-series 125 Hz, e-Series 500 Hz.
CONTROLLER_CYCLE = {"smart_six": 0.002, "ur5": 0.008, "ur10": 0.008, "ur10e": 0.002}


@pytest.mark.parametrize("name", ["smart_six", "ur5", "ur10", "ur10e"])
def test_excitation_csv_is_inside_every_limit(name, tmp_path):
    robot = load_robot(name)
    duration = 40.0 if name == "smart_six" else 12.0
    assert main(["excitation", "--robot", name, "--out", str(tmp_path), "--duration", str(duration)]) == 0
    header, table = _read(tmp_path / "excitation.csv")
    assert header == ["t", *(f"q_{joint}" for joint in robot.joint_names)]
    t, q = table[:, 0], table[:, 1:]
    PERIOD = CONTROLLER_CYCLE[name]  # noqa: N806 - the module's constant, per robot here
    np.testing.assert_allclose(np.diff(t), PERIOD, atol=1e-9)
    assert t[-1] == pytest.approx(duration + 6 * 6.0)  # + the CLI's default 6 s of slow reversals per joint
    assert np.all(q > robot.q_min) and np.all(q < robot.q_max)
    speed = np.abs(np.diff(q, axis=0)) / PERIOD
    acceleration = np.abs(np.diff(q, n=2, axis=0)) / PERIOD**2
    assert np.all(speed.max(axis=0) <= 0.5 * robot.v_max + 1e-6)
    assert np.all(acceleration.max(axis=0) <= 0.5 * robot.a_max + 1e-3)
    # it excites every joint, starts and ends at rest on the neutral pose
    assert np.all(np.ptp(q, axis=0) > 1e-3)
    np.testing.assert_allclose(q[[0, -1]], np.tile(robot.neutral_q, (2, 1)), atol=1e-12)
    assert speed[[0, -1]].max() < 1e-3
    notes = (tmp_path / "README.md").read_text()
    assert "workbench identify" in notes and ("C4G" in notes or f"servoj(q, t={PERIOD:g}," in notes)
    if name == "smart_six":  # the controller-convention copy: axis 3 = -q3 - 90 deg
        _, controller = _read(tmp_path / "excitation_controller_deg.csv")
        np.testing.assert_allclose(controller[:, 3], -np.rad2deg(q[:, 2]) - 90.0, atol=1e-5)


def _synthetic_logs(seed: int = 0):
    robot = load_robot("smart_six")
    excitation = make_excitation(robot, ExcitationParams(duration=12.0, fade=1.0))
    up = 4  # truth at 0.5 ms: the 2-ms command held, the delay a continuous shift
    actual = simulate_tracking(TRUE, np.repeat(excitation.q, up, axis=0), PERIOD / up)
    t_fine = np.arange(actual.shape[0]) * PERIOD / up
    t_measured = np.arange(0.0013, t_fine[-1], 0.004)
    measured = np.column_stack([np.interp(t_measured, t_fine, column) for column in actual.T])
    rng = np.random.default_rng(seed)
    measured = np.round((measured + rng.normal(0.0, NOISE, measured.shape)) / ENCODER_LSB) * ENCODER_LSB
    columns = tuple(f"q_{joint}" for joint in robot.joint_names)
    return JointLog(excitation.t, excitation.q, columns), JointLog(t_measured, measured, columns)


def test_identification_recovers_a_known_model_from_noisy_quantised_logs():
    commanded, measured = _synthetic_logs()
    result = identify(commanded, measured)
    assert abs(result.model.delay - TRUE.delay) < 1e-3
    np.testing.assert_allclose(result.model.natural_frequency, TRUE.natural_frequency, rtol=0.05)
    np.testing.assert_allclose(result.model.damping, TRUE.damping, rtol=0.05)
    assert np.all(result.vaf > 99.0)
    # a wrong model would not fit: 30 % lower natural frequencies lose accounted variance
    wrong = TrackingModel(TRUE.delay, tuple(0.7 * f for f in TRUE.natural_frequency), TRUE.damping)
    predicted = simulate_tracking(wrong, commanded.q, PERIOD)
    on_grid = np.column_stack([np.interp(measured.t, commanded.t, c) for c in predicted.T])
    wrong_vaf = 100 * (1 - np.var(measured.q - on_grid, axis=0) / np.var(measured.q, axis=0))
    assert np.all(wrong_vaf < result.vaf)


def _write(path, t, q, columns):
    np.savetxt(path, np.column_stack([t, q]), delimiter=",", header=",".join(["t", *columns]), comments="")


def test_identify_command_writes_the_rig_block_and_its_sidecar(tmp_path, capsys):
    commanded, measured = _synthetic_logs(seed=1)
    _write(tmp_path / "cmd.csv", commanded.t, commanded.q, commanded.columns)
    _write(tmp_path / "meas.csv", measured.t, measured.q, measured.columns)
    out = tmp_path / "rig.json"
    code = main(["identify", "--commanded", str(tmp_path / "cmd.csv"), "--measured", str(tmp_path / "meas.csv"),
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert "VAF" in printed and "delay" in printed
    block = json.loads(out.read_text())
    assert set(block) == {"rig"} and set(block["rig"]) == {"model", "delay", "natural_frequency", "damping"}
    assert block["rig"]["model"] == "second_order"
    rig = {key: value for key, value in block["rig"].items() if key != "model"}
    model = TrackingModel(rig["delay"], tuple(rig["natural_frequency"]), tuple(rig["damping"]))
    assert abs(model.delay - TRUE.delay) < 1e-3
    fit = json.loads((tmp_path / "rig.fit.json").read_text())
    assert len(fit["vaf_percent"]) == 6 and min(fit["vaf_percent"]) > 99.0
    assert set(fit["residual"]["q"]) == set(commanded.columns)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmd.csv", "meas.csv", "rig.fit.json", "rig.json"]


def test_identify_bad_input_is_one_line_exit_2(tmp_path, capsys):
    commanded, measured = _synthetic_logs()
    _write(tmp_path / "cmd.csv", commanded.t, commanded.q, commanded.columns)
    _write(tmp_path / "other.csv", measured.t, measured.q[:, :5], measured.columns[:5])
    backwards = tmp_path / "back.csv"
    _write(backwards, measured.t[::-1], measured.q, measured.columns)
    (tmp_path / "nojoints.csv").write_text("t,x\n0,1\n1,2\n")
    cases = [
        (tmp_path / "missing.csv", "not found"),
        (tmp_path / "other.csv", "differ"),
        (backwards, "must increase"),
        (tmp_path / "nojoints.csv", "no q_<joint> columns"),
    ]
    for measured_path, message in cases:
        code = main(["identify", "--commanded", str(tmp_path / "cmd.csv"), "--measured", str(measured_path),
                     "--out", str(tmp_path / "rig.json")])  # fmt: skip
        err = capsys.readouterr().err
        assert code == 2 and message in err and err.count("\n") == 1, err
    assert not (tmp_path / "rig.json").exists()


def test_a_log_above_the_byte_budget_is_refused_with_the_budget_stated(tmp_path, monkeypatch):
    """The size check before parsing: 200 bytes per allowed row.  With the row bound patched to 10 (the real one is
    millions: same code path, a small file), a 2,001-byte log is refused naming 2,000 bytes; 2,000 bytes are read."""
    import pipeline.limits
    from pipeline.errors import InputError
    from pipeline.rig.identify import read_joint_log

    monkeypatch.setattr(pipeline.limits, "MAX_INPUT_SAMPLES", 10)
    path = tmp_path / "big.csv"
    rows = [f"{k}.{'0' * 190},0.{'0' * 190}\n" for k in range(5)]  # ten numbers written with long decimals
    text = "t,q_a\n" + "".join(rows)
    text = text[:-1] + "0" * (2000 - len(text)) + "\n"
    path.write_text(text)
    assert path.stat().st_size == 2000
    np.testing.assert_array_equal(read_joint_log(path, "measured").t, np.arange(5.0))  # within the budget
    path.write_text(text + "\n")
    with pytest.raises(InputError, match=r"^--measured: big.csv is larger than 2,000 bytes, above the memory budget"):
        read_joint_log(path, "measured")


@pytest.mark.parametrize(("rows", "message"), [
    ("10.0,0.1\n10.002,0.1\n10.004,0.1\n50000010.0,0.1\n",
     r"spans 5e\+07 s at its median period 0\.002 s, 2\.5e\+10 steps, above the memory budget of {budget}"),
    ("10.0,0.1\n10.002,0.1\n10.002,0.1\n", r"time t must increase strictly \(row 4\)"),
    ("10.0,0.1\n", "needs at least two rows"),
    ("10.0,0.1\n10.002,101.0\n", r"line 3, column 'q_a': '101\.0' is not a finite joint angle"),
    ("10.0,0.1\n2e12,0.1\n", r"line 3, column 't': '2000000000000\.0' is not a finite time"),
])
def test_a_joint_log_out_of_order_too_long_or_absurd_is_refused_with_its_numbers(tmp_path, rows, message):
    """The span is t_end − t_start (10 s to 5·10⁷ s + 10 s: 5·10⁷ s, 2.5·10¹⁰ steps of 2 ms), the row of a time
    that does not increase is its line in the file, the value that is not a joint angle or a time is named (as a
    number: it was named 'np.float64(101.0)')."""
    from pipeline.errors import InputError
    from pipeline.limits import MAX_CONTROLLER_STEPS
    from pipeline.rig.identify import read_joint_log

    path = tmp_path / "log.csv"
    path.write_text("t,q_a\n" + rows)
    expected = message.replace("{budget}", f"{MAX_CONTROLLER_STEPS:,}")
    with pytest.raises(InputError, match=rf"^--measured: log\.csv.*{expected}"):
        read_joint_log(path, "measured")


def test_excitation_lines_have_schroeder_phases_and_a_seeded_offset_per_joint():
    """The documented shape: per joint a multisine of ``lines`` lines, amplitudes flat below ``corner`` and falling
    as 1/f² above, Schroeder phases φ_k = −π k(k−1)/K, plus a seeded common offset that differs between joints.
    Oracle: a least-squares fit of sin/cos at each line on the unfaded middle of the CSV's joint angles."""
    robot = load_robot("smart_six")
    params = ExcitationParams()
    excitation = make_excitation(robot, params)
    middle = (excitation.t > params.fade + 0.01) & (excitation.t < params.duration - params.fade - 0.01)
    t = excitation.t[middle]
    frequencies = np.geomspace(params.f_min, params.f_max, params.lines)
    basis = np.hstack([np.sin(2 * np.pi * np.outer(t, frequencies)), np.cos(2 * np.pi * np.outer(t, frequencies))])
    k = np.arange(1, params.lines + 1)
    schroeder = -np.pi * k * (k - 1) / params.lines
    amplitude = np.minimum(1.0, (params.corner / frequencies) ** 2)
    offsets = []
    for j in range(6):
        coefficients, *_ = np.linalg.lstsq(basis, excitation.q[middle, j] - robot.neutral_q[j], rcond=None)
        line = coefficients[: params.lines] + 1j * coefficients[params.lines:]  # a sin + b cos = |c| sin(ωt + ∠c)
        np.testing.assert_allclose(np.abs(line) / np.abs(line[0]), amplitude / amplitude[0], rtol=1e-6)
        relative = np.angle(line * np.exp(-1j * np.angle(line[0])))  # φ_k − φ_1, φ_1 = offset
        np.testing.assert_allclose(np.angle(np.exp(1j * (relative - schroeder))), 0.0, atol=1e-6)
        offsets.append(np.angle(line[0]))
    gaps = np.abs(np.angle(np.exp(1j * (np.array(offsets)[:, None] - np.array(offsets)[None, :]))))
    assert gaps[~np.eye(6, dtype=bool)].min() > 1e-3  # six different offsets (seed 1: the closest two 0.011 rad)


def test_a_jittered_command_log_is_resampled_on_its_median_period():
    """A command log whose time stamps jitter (±0.3 ms on 2 ms) is read onto a uniform grid at the median period,
    values linearly interpolated (exact for a ramp)."""
    from pipeline.rig.identify import _uniform_command

    rng = np.random.default_rng(22)
    t = 0.5 + PERIOD * np.arange(400) + rng.uniform(-3e-4, 3e-4, 400)
    q = np.column_stack([2.0 * t - 1.0, -0.5 * t])
    grid, values, period = _uniform_command(JointLog(t=t, q=q, columns=("q_a", "q_b")))
    assert period == pytest.approx(np.median(np.diff(t)))
    np.testing.assert_allclose(np.diff(grid), period, rtol=1e-9)
    assert grid[0] == t[0] and t[-1] - period < grid[-1] <= t[-1]
    np.testing.assert_allclose(values, np.column_stack([2.0 * grid - 1.0, -0.5 * grid]), atol=1e-12)


@pytest.mark.parametrize(("costs", "kept"), [((100.0, 20.0, 50.0), 1), ((100.0, 50.0, 20.0), 2),
                                             ((100.0, 200.0, 300.0), 0), ((1.0,), 0)])
def test_a_poor_fit_is_retried_and_the_lowest_cost_fit_is_kept(monkeypatch, costs, kept):
    """The fit's outcome scripted (each start delay "converges" to itself at a given cost): a first fit whose
    mean squared normalised residual 2·cost/N exceeds RETRY_COST is retried from the start delay ∓ 8 ms, and the
    identification keeps the lowest-cost fit of the three, wherever it came (a good first fit is not retried)."""
    from scipy import optimize

    from pipeline.rig import identify as identify_module

    t = PERIOD * np.arange(1200)
    command = 0.1 * np.sin(2 * np.pi * 1.3 * t) + 0.05 * np.sin(2 * np.pi * 4.1 * t + 1.0)
    measured = np.interp(t - 0.02, t, command)  # 20 ms late
    rng = np.random.default_rng(22)
    starts = []

    def scripted_fit(command, measured, inside, period, delay):
        starts.append(delay)
        cost = costs[len(starts) - 1]
        size = int(inside.sum()) * command.shape[1]
        residual = np.sqrt(2.0 * cost / size) * rng.standard_normal(size)
        residual *= np.sqrt(2.0 * cost) / np.linalg.norm(residual)  # 0.5·|r|² = cost exactly
        return optimize.OptimizeResult(x=np.array([delay, 10.0, 0.7]), cost=cost, fun=residual,
                                       jac=rng.standard_normal((size, 3)))

    monkeypatch.setattr(identify_module, "_fit_from", scripted_fit)
    result = identify(JointLog(t, command[:, None], ("q_a",)), JointLog(t, measured[:, None], ("q_a",)))
    size = 1200
    assert len(starts) == (3 if 2.0 * costs[0] / size > identify_module.RETRY_COST else 1) == len(costs)
    if len(starts) == 3:
        shifts = identify_module.START_SHIFTS
        assert starts[1:] == [pytest.approx(max(0.0, starts[0] + shift)) for shift in shifts]
    assert result.model.delay == starts[kept]


def test_model_latency_is_what_simulate_tracking_does():
    """The README's formula L = τ + 2ζ/ω_n + T/2 against the phase of a 0.5 Hz sine through the model (the
    issue measured 34.95 ms for the UR default; 34 ms without the half-period hold)."""
    from pipeline.rig.defaults import default_model
    from pipeline.rig.tracking import model_latency

    model = default_model("ur10").model
    t = np.arange(int(20.0 / PERIOD)) * PERIOD
    command = np.tile(np.sin(2 * np.pi * 0.5 * t)[:, None], (1, 6))
    actual = simulate_tracking(model, command, PERIOD)
    keep = t >= 4.0
    basis = np.exp(-2j * np.pi * 0.5 * t[keep])
    gain = np.sum(actual[keep, 0] * basis) / np.sum(command[keep, 0] * basis)
    measured = -np.angle(gain) / (2 * np.pi * 0.5)
    assert measured == pytest.approx(0.03495, abs=2e-5)
    assert model_latency(model, PERIOD) == pytest.approx(np.full(6, measured), abs=3e-5)


def test_identify_on_the_twin_reports_latency_within_its_uncertainty_and_the_imu_band_fit():
    """The twin (parameters the identifier does not know: harder variant, friction, ±20 % feed-forward error)
    played with the excitation; the reported latency per joint must hold the twin's own latency, measured by the
    phase of slow sines played on the twin, within the stated uncertainty."""
    from pipeline.rig.identify import summary_lines
    from pipeline.rig.twin import play, twin_params

    robot = load_robot("ur10")
    twin = twin_params("ur10", "harder", seed=5)
    t = np.arange(int(12.0 / PERIOD)) * PERIOD  # analysed from 2 s: 10 s, a whole number of cycles of each sine
    frequencies = 0.5 + 0.1 * np.arange(6)
    sines = robot.neutral_q + np.radians(2.0) * np.sin(2 * np.pi * np.outer(t, frequencies)) * np.clip(t, 0, 1)[:, None]
    played = play(twin, t, sines)
    keep = t >= 2.0
    twin_latency = []
    for j, f in enumerate(frequencies):
        basis = np.exp(-2j * np.pi * f * t[keep])
        gain = np.sum((played.q[keep, j] - robot.neutral_q[j]) * basis) / np.sum(
            (sines[keep, j] - robot.neutral_q[j]) * basis)
        twin_latency.append(-np.angle(gain) / (2 * np.pi * f))
    excitation = make_excitation(robot, ExcitationParams(duration=12.0, fade=1.0))
    measured = play(twin, excitation.t, excitation.q)
    columns = tuple(f"q_{joint}" for joint in robot.joint_names)
    commanded_log = JointLog(excitation.t, excitation.q, columns)
    measured_log = JointLog(measured.t, measured.q, columns)
    assert identify(commanded_log, measured_log).imu_nrmse is None  # UR5 and UR10 share joint names: say which
    result = identify(commanded_log, measured_log, robot)
    latency = result.latency
    assert result.robot == "ur10"
    assert np.all(np.abs(latency.model - np.array(twin_latency)) <= latency.uncertainty)
    assert np.all(latency.uncertainty < 0.005)  # and the bound says something (< 5 ms)
    # the dead time alone is not the twin's: delay and lag trade off (reported as a model parameter)
    assert abs(result.model.delay - twin.delay) > 1e-3
    lines = "\n".join(summary_lines(result))
    assert "dead time" in lines and "not a measurement" in lines and "latency" in lines
    assert set(result.imu_nrmse) == {"fx", "fy", "fz", "wx", "wy", "wz"}
    assert all(value is not None and 0.0 < value < 1.0 for value in result.imu_nrmse.values())


def test_excitation_reversals_are_slow_one_joint_at_a_time():
    robot = load_robot("ur10")
    params = ExcitationParams(duration=6.0, fade=1.0, reversal_segment=4.0)
    excitation = make_excitation(robot, params)
    plain = make_excitation(robot, ExcitationParams(duration=6.0, fade=1.0))
    head = plain.q.shape[0]
    np.testing.assert_array_equal(excitation.q[:head], plain.q)  # the multisine is unchanged
    tail = excitation.q[head:]
    assert tail.shape[0] == 6 * int(round(4.0 / PERIOD))
    speed = np.diff(tail, axis=0) / PERIOD
    for j in range(6):
        segment = slice(j * 2000, (j + 1) * 2000)
        moving = np.ptp(tail[segment], axis=0)
        assert moving[j] > 1e-3 and np.all(np.delete(moving, j) == 0.0)  # one joint at a time
        v = speed[j * 2000 : (j + 1) * 2000 - 1, j]
        assert np.count_nonzero(np.diff(np.sign(v[np.abs(v) > 1e-6])) != 0) >= 3  # several reversals
        assert np.abs(v).max() <= 0.1 * robot.v_max[j] + 1e-9  # slow: ≤ 10 % of the speed limit
    assert np.all(excitation.speed_use <= 0.5 + 1e-9) and np.all(excitation.acceleration_use <= 0.5 + 1e-6)
    np.testing.assert_allclose(excitation.q[-1], robot.neutral_q, atol=1e-12)


def test_reversal_model_peak_by_hand():
    """One reversal of a joint moving up at constant speed, then down: σ steps by −2, so the model's error is
    +2a·ωt·e^{−ωt} (the joint sticks above the linear prediction), peak 2a/e at t = 1/ω after the reversal
    (closed form of the step response of ω s/(s + ω)²)."""
    from pipeline.rig.reversal import ReversalModel, reversal_error

    a, f = 1e-3, 5.0
    t = np.arange(int(3.0 / PERIOD)) * PERIOD
    actual = np.zeros((t.size, 6))
    actual[:, 0] = 0.05 - 0.1 * np.abs(t - 1.5)  # up at 0.1 rad/s, reversal at 1.5 s, down
    model = ReversalModel((a, 0, 0, 0, 0, 0), (f,) * 6)
    error = reversal_error(model, actual, PERIOD)[:, 0]
    after = t >= 1.5
    w = 2 * np.pi * f
    since = np.maximum(t[after] - 1.5 - PERIOD / 2, 0.0)  # the sampled kink: σ = 0 on it, half a sample late
    expected = 2 * a * w * since * np.exp(-w * since)
    assert error[after].max() == pytest.approx(2 * a / np.e, rel=0.02)
    assert t[np.argmax(error)] - 1.5 == pytest.approx(1 / w, abs=2 * PERIOD)
    np.testing.assert_allclose(error[after], expected, atol=0.02 * 2 * a / np.e)
    assert np.all(reversal_error(model, actual, PERIOD)[:, 1:] == 0.0)


def test_rig_prediction_is_unchanged_without_reversal_keys_and_shows_reversals_with_them():
    from pipeline.errors import ParameterError
    from pipeline.rig.params import RigParams
    from pipeline.rig.prediction import predict_rig

    robot = load_robot("smart_six")
    t = np.arange(int(4.0 / PERIOD)) * PERIOD
    q = np.tile(robot.neutral_q, (t.size, 1))
    q[:, 0] += 0.05 * np.sin(2 * np.pi * 0.5 * t)
    linear = RigParams(model="second_order", delay=0.006, natural_frequency=(12.0,) * 6, damping=(0.7,) * 6)
    base = predict_rig(robot, t, q, PERIOD, linear)
    alone = simulate_tracking(TrackingModel(0.006, (12.0,) * 6, (0.7,) * 6), base.command, PERIOD)
    np.testing.assert_array_equal(base.actual, alone)  # no keys: the linear model exactly
    with_friction = predict_rig(robot, t, q, PERIOD, RigParams(
        model="second_order", delay=0.006, natural_frequency=(12.0,) * 6, damping=(0.7,) * 6,
        reversal_error=(1e-3, 0, 0, 0, 0, 0), reversal_frequency=(5.0,) * 6))
    difference = np.abs(with_friction.actual - base.actual)[:, 0]
    reversals = (np.array([0.5, 1.5, 2.5, 3.5]))  # the sine's speed changes sign (plus ~25 ms latency)
    near = np.min(np.abs(t[:, None] - reversals[None, :] - 0.025), axis=1) < 0.2
    assert difference[near].max() > 0.5 * 2e-3 / np.e and difference[~near & (t > 0.3)].max() < 0.2 * 2e-3 / np.e
    assert not np.allclose(with_friction.reproduced, base.reproduced)  # rig_* shows it
    with pytest.raises(ParameterError, match="go together"):
        predict_rig(robot, t, q, PERIOD, RigParams(model="second_order", reversal_error=(1e-3,) * 6))


def test_identify_recovers_the_twins_reversal_errors_within_the_stated_tolerance():
    """The twin (harder: Coulomb 5 %, static 8 % of the torque limit; unknown to the identifier) played with an
    excitation with slow reversals. Validated on a different motion (slow sines on every joint): the reversal
    model removes ≥ 20 % of the linear model's RMS joint error on every joint, and predicts the peak reversal
    error within a factor of 2.5 (stated tolerance: the equivalent model is a Coulomb step response; the twin's
    static friction and Stribeck curve make its breakaway larger than that)."""
    from pipeline.rig.reversal import reversal_error
    from pipeline.rig.twin import play, twin_params

    robot = load_robot("ur10")
    twin = twin_params("ur10", "harder", seed=5)
    excitation = make_excitation(robot, ExcitationParams(duration=12.0, fade=1.0, reversal_segment=4.0))
    measured = play(twin, excitation.t, excitation.q)
    columns = tuple(f"q_{joint}" for joint in robot.joint_names)
    result = identify(JointLog(excitation.t, excitation.q, columns), JointLog(measured.t, measured.q, columns),
                      robot)
    assert result.reversal.any and np.all(result.reversal.kept)
    assert all(result.imu_nrmse_reversal[c] < result.imu_nrmse[c] for c in ("fx", "fy", "wx", "wy", "wz"))
    t = np.arange(int(8.0 / PERIOD)) * PERIOD
    frequencies = 0.3 + 0.07 * np.arange(6)
    sines = robot.neutral_q + np.radians(3.0) * np.sin(2 * np.pi * np.outer(t, frequencies)) * np.clip(t, 0, 1)[:, None]
    validation = play(twin, t, sines)
    linear = simulate_tracking(result.model, sines, PERIOD)
    predicted_reversal = reversal_error(result.reversal.model, linear, PERIOD)
    keep = t > 1.5
    error_linear = validation.q[keep] - linear[keep]
    error_full = error_linear - predicted_reversal[keep]
    rms = lambda e: np.sqrt(np.mean(e**2, axis=0))  # noqa: E731
    assert np.all(rms(error_full) <= 0.8 * rms(error_linear))
    ratio = np.abs(predicted_reversal[keep]).max(axis=0) / np.abs(error_linear).max(axis=0)
    assert np.all((ratio > 1 / 2.5) & (ratio < 2.5)), ratio
    block = rig_block(result)["rig"]
    assert len(block["reversal_error"]) == 6 and len(block["reversal_frequency"]) == 6


def test_model_free_latency_finds_a_known_whole_sample_delay_and_the_parabola_vertex():
    """A band-limited command delayed by exactly 7 samples of 2 ms (zeros before, rest at both ends): the
    band-passed cross-correlation peaks at 14 ms (to a tenth of a sample), σ a quarter period; a joint that never
    moves is nan. The sub-sample step is the vertex of the parabola through the peak and its neighbours, at most
    half a sample and never outside [0, max_lag] (before: a peak at the window's edge returned the vertex beyond
    it, 60 ms for a 20 ms window, or a negative lag)."""
    from pipeline.rig.fit_quality import _peak_lag, measured_latency

    period, delay = 0.002, 7
    t = np.arange(10_000) * period
    envelope = np.sin(np.pi * t / t[-1]) ** 2  # starts and ends at rest
    command = np.zeros((t.size, 2))
    command[:, 0] = envelope * (np.sin(2 * np.pi * 0.5 * t) + 0.5 * np.sin(2 * np.pi * 1.3 * t + 1.0))
    measured = np.zeros_like(command)
    measured[delay:, 0] = command[:-delay, 0]
    latency, sigma = measured_latency(command, measured, period)
    assert latency[0] == pytest.approx(delay * period, abs=0.1 * period)
    assert sigma[0] == 0.25 * period and np.isnan(latency[1]) and np.isnan(sigma[1])
    lags = np.arange(-5, 20)
    assert _peak_lag(-((lags - 6.3) ** 2), lags, period, 1.0) == pytest.approx(6.3 * period)
    assert _peak_lag(-((lags - 30.0) ** 2), lags, period, 0.02) == pytest.approx(0.02)  # within max_lag
    assert _peak_lag(-((lags - 12.0) ** 2), lags, period, 1.0) == pytest.approx(12 * period)
    assert _peak_lag(-((lags + 3.0) ** 2), lags, period, 1.0) == 0.0  # never a negative lag


def test_latency_sigma_and_combined_uncertainty_by_hand():
    """With orthogonal Jacobian columns (norms a, b, c) the covariance is diag(s²/a², s²/b², s²/c²); the residual
    (+r, −r, …) has ρ₁ = −1, so no inflation; σ² of τ + 2ζ/(2πf) = σ_τ² + (2ζ/(2πf²))²σ_f² + (2/(2πf))²σ_ζ².
    The combined uncertainty is 2·√(σ_fit² + σ_meas² + gap²), without the measured terms where none exists; an AR(1)
    residual of coefficient φ inflates by about (1 + φ)/(1 − φ), a constant one by 1."""
    from pipeline.rig.fit_quality import combine, correlation_inflation, statistical_latency_sigma

    samples = 400
    jacobian = np.zeros((samples, 3))
    jacobian[0::3, 0], jacobian[1::3, 1], jacobian[2::3, 2] = 2.0, 3.0, 0.5
    residual = 0.01 * np.where(np.arange(samples) % 2 == 0, 1.0, -1.0)
    x = np.array([0.005, 10.0, 0.7])
    s2 = samples * 1e-4 / (samples - 3)
    norms2 = np.array([4.0 * 134, 9.0 * 133, 0.25 * 133])  # rows 0, 3, … (134), 1, 4, … (133), 2, 5, … (133)
    grad = np.array([1.0, -2 * 0.7 / (2 * np.pi * 100.0), 2 / (2 * np.pi * 10.0)])
    expected = np.sqrt(np.sum(grad**2 * s2 / norms2))
    sigma = statistical_latency_sigma(jacobian, residual, 1, samples, x)
    assert sigma[0] == pytest.approx(expected, rel=1e-9)
    assert correlation_inflation(residual) == 1.0 and correlation_inflation(np.full(50, 3.0)) == 1.0
    rng = np.random.default_rng(4)
    ar = np.zeros(200_000)
    noise = rng.standard_normal(ar.size)
    for k in range(1, ar.size):
        ar[k] = 0.8 * ar[k - 1] + noise[k]
    assert correlation_inflation(ar) == pytest.approx(9.0, rel=0.1)
    result = combine(np.array([0.010, 0.020]), np.array([0.001, 0.002]), np.array([0.013, np.nan]),
                     np.array([0.0005, np.nan]))
    np.testing.assert_allclose(result.uncertainty, [2 * np.sqrt(1e-6 + 0.25e-6 + 9e-6), 2 * 0.002])


def test_latency_sigma_of_every_joint_is_propagated_from_its_own_parameters():
    """Two joints, x = (τ, f₁, ζ₁, f₂, ζ₂): each joint's σ comes from the gradient of its own latency
    L_j = τ + 2ζ_j/(2πf_j), taken here by central finite differences of L_j (not the closed form), through the
    diagonal covariance s²/‖J_i‖² of orthogonal Jacobian columns; the (+r, −r, …) residual has no inflation.
    A gradient written to another joint's or τ's slot gives joint 2 a different σ."""
    from pipeline.rig.fit_quality import statistical_latency_sigma

    samples, joints = 300, 2
    rows = joints * samples
    scales = np.array([50.0, 3.0, 0.5, 1.5, 0.8])  # τ well determined: the joints' own terms dominate
    jacobian = np.zeros((rows, scales.size))
    for i, scale in enumerate(scales):
        jacobian[i::scales.size, i] = scale
    residual = 0.01 * np.where(np.arange(rows) % 2 == 0, 1.0, -1.0)
    x = np.array([0.004, 12.0, 0.6, 3.0, 0.9])
    s2 = float(residual @ residual) / (rows - x.size)
    variance = s2 / np.sum(jacobian**2, axis=0)

    def latency(params: np.ndarray, j: int) -> float:
        return params[0] + 2.0 * params[2 + 2 * j] / (2.0 * np.pi * params[1 + 2 * j])

    expected = []
    for j in range(joints):
        gradient = np.array([(latency(x + h, j) - latency(x - h, j)) / (2e-6) for h in 1e-6 * np.eye(x.size)])
        expected.append(math.sqrt(float(np.sum(gradient**2 * variance))))
    sigma = statistical_latency_sigma(jacobian, residual, joints, samples, x)
    np.testing.assert_allclose(sigma, expected, rtol=1e-6)
    assert sigma[0] != pytest.approx(sigma[1], rel=0.1)  # the joints' parameters differ, so must their σ


def test_verdict_basis_describes_the_model_and_the_measured_log():
    from pipeline.rig.basis import MODEL_BLIND_SPOTS, describe_model, measured_basis, predicted_basis

    rig = {"model": "robot_default:ur10", "tracking": {"delay_s": 0.019, "natural_frequency_hz": [15.0, 15.0, 12.5],
                                                       "damping": [0.7, 0.7, 0.65]}}
    assert describe_model(rig) == "robot_default:ur10: 19.0 ms + 15/15/12.5 Hz, ζ 0.65/0.7"
    assert describe_model(None) == "ideal rig" and describe_model({"model": "twin"}) == "twin"
    basis = predicted_basis(rig)
    assert basis["basis"] == "predicted" and basis["text"].startswith("predicted (model robot_default:ur10: 19.0 ms")
    assert basis["model_blind_spots"] == list(MODEL_BLIND_SPOTS)
    measured = measured_basis("log.csv", "csv", 2, -0.0015, True)
    assert measured["text"] == ("measured (meas_* = the virtual IMU of the joints the arm gave in log.csv [csv], "
                                "iteration 2, log offset -1.50 ms estimated by cross-correlation)")
    assert measured_basis("l", "ur", 1, 0.002, False)["text"].endswith("log offset +2.00 ms given)")
    assert measured["not_seen_by_encoders"] == [MODEL_BLIND_SPOTS[2]]


@pytest.mark.parametrize(("changes", "field"), [
    ({"period": 9e-5}, "period"), ({"period": 0.1001, "f_max": 2.0}, "period"),
    ({"duration": 5.0}, "duration"), ({"fade": 0.0, "duration": 5.0}, "fade"),
    ({"f_min": 0.0}, "f_min"), ({"f_min": 25.0}, "f_min"), ({"f_max": 125.0}, "f_max"),
    ({"lines": 0}, "lines"), ({"lines": 1001}, "lines"), ({"corner": 0.0}, "corner"),
    ({"max_amplitude": 0.0}, "max_amplitude"), ({"max_amplitude": 0.5237}, "max_amplitude"),
    ({"reversal_segment": 3.99}, "reversal_segment"), ({"reversal_segment": 600.1}, "reversal_segment"),
    ({"reversal_frequency": 0.009}, "reversal_frequency"), ({"reversal_frequency": 5.01}, "reversal_frequency"),
    ({"position_fraction": 0.0}, "position_fraction"), ({"speed_fraction": 1.01}, "speed_fraction"),
    ({"acceleration_fraction": -0.5}, "acceleration_fraction"),
    ({"reversal_speed_fraction": 1.5}, "reversal_speed_fraction"),
])
def test_excitation_parameters_outside_their_ranges_are_refused_naming_the_field(changes, field):
    from pipeline.errors import ParameterError

    with pytest.raises(ParameterError, match=rf"^excitation\.{field}: "):
        ExcitationParams(**changes)


def test_excitation_parameters_at_the_edges_of_their_ranges_are_accepted():
    """The inclusive edges (period 0.1 ms and 100 ms, 1 and 1000 lines, 30°, reversal segment of exactly two
    cycles and of 600 s, reversal frequency 0.01 and 5 Hz, fractions of 1) and the exclusive ones just inside."""
    import math

    for changes in ({"period": 1e-4}, {"period": 0.1, "f_max": 2.0}, {"lines": 1}, {"lines": 1000},
                    {"duration": 5.01}, {"f_max": 124.9}, {"max_amplitude": math.radians(30.0)},
                    {"reversal_segment": 4.0}, {"reversal_segment": 600.0}, {"reversal_frequency": 0.01},
                    {"reversal_frequency": 5.0, "reversal_segment": 0.4}, {"position_fraction": 1.0},
                    {"speed_fraction": 1.0}, {"acceleration_fraction": 1.0}, {"reversal_speed_fraction": 1.0}):
        ExcitationParams(**changes)
