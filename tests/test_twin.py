"""The digital twin (issue 18, item 2) against independent oracles: a high-accuracy integration of pinocchio's
ABA, conservation of energy, RNEA's gravity torque, the Coulomb stick threshold and the constant-acceleration
law by hand, a delay by cross-correlation, and the claimed position bandwidth by a sine test."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pinocchio as pin
import pytest
from scipy import integrate, signal

from pipeline.errors import InputError, ParameterError
from pipeline.kinematics.robots import load_robot
from pipeline.rig.defaults import default_model
from pipeline.rig.params import PayloadParams
from pipeline.rig.twin import TwinLog, TwinParams, play, twin_params
from pipeline.rig.twin.friction import friction_torque

PERIOD = 0.002
NO_PAYLOAD = PayloadParams(mass=0.0, center_of_mass=(0.0, 0.0, 0.0), inertia=(0.0,) * 6)


def _hold(robot_name: str, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(round(seconds / PERIOD)) + 1) * PERIOD
    return t, np.tile(load_robot(robot_name).neutral_q, (t.size, 1))


def _plant_model(robot_name: str, params: TwinParams) -> pin.Model:
    """The arm with the twin's armature and no payload, built here from the robot model (the oracle's plant)."""
    model = pin.Model(load_robot(robot_name).model)
    model.armature = np.array(params.armature)
    return model


def _free(params: TwinParams) -> TwinParams:
    """Motors off, no friction, no payload."""
    return dataclasses.replace(params.without_friction(), servo=(False,) * 6, payload=NO_PAYLOAD)


def test_variants_differ_by_exactly_the_stated_changes() -> None:
    nominal, harder = twin_params("ur10", "nominal", seed=3), twin_params("ur10", "harder", seed=3)
    assert isinstance(nominal, TwinParams)
    assert harder.delay - nominal.delay == pytest.approx(0.004, abs=1e-12)
    ratio = np.array(harder.bandwidth) / np.array(nominal.bandwidth)
    assert ratio == pytest.approx([1.0, 0.7, 0.7, 1.0, 1.0, 1.0])
    limit = np.array(nominal.torque_limit)
    assert limit == pytest.approx([330, 330, 150, 54, 54, 54])  # RobotSpec.torque_limits of the UR10
    # friction: Coulomb 2 % / 5 %, static 3 % / 8 % of the limit, ±10 % scatter (3σ clip: within ±30 %)
    assert np.array(nominal.coulomb) / limit == pytest.approx(0.02, rel=0.31)
    assert np.array(harder.coulomb) / limit == pytest.approx(0.05, rel=0.31)
    assert np.array(harder.static) / limit == pytest.approx(0.08, rel=0.31)
    assert np.abs(np.array(harder.feedforward_inertia_scale) - 1.0) == pytest.approx(0.2)
    assert np.all(np.abs(np.array(nominal.feedforward_inertia_scale) - 1.0) <= 0.05)
    doubled = twin_params("ur10", "harder", seed=3, friction_scale=2.0)
    assert np.array(doubled.coulomb) == pytest.approx(2.0 * np.array(harder.coulomb))
    assert np.array(doubled.viscous) == pytest.approx(2.0 * np.array(harder.viscous))
    assert twin_params("ur10", seed=4).delay != nominal.delay  # the seed scatters
    for bad in (lambda: twin_params("nao"), lambda: twin_params("ur10", "easy"),
                lambda: twin_params("ur10", seed=-1), lambda: twin_params("ur10", friction_scale=-1.0)):
        with pytest.raises(ParameterError):
            bad()


def test_claimed_bandwidth_is_the_default_models() -> None:
    for robot in ("smart_six", "ur10"):
        claimed = default_model(robot).model.natural_frequency
        assert np.array(twin_params(robot).bandwidth) == pytest.approx(claimed, rel=0.1)


def test_free_fall_follows_an_accurate_integration_of_aba_and_conserves_energy() -> None:
    params = _free(twin_params("ur10"))
    t, hold = _hold("ur10", 0.4)
    log = play(params, t, hold)
    model = _plant_model("ur10", params)
    data = model.createData()
    q0 = hold[0]

    def rhs(_time: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[6:], pin.aba(model, data, x[:6], x[6:], np.zeros(6))])

    exact = integrate.solve_ivp(rhs, (0.0, t[-1]), np.concatenate([q0, np.zeros(6)]), method="DOP853",
                                t_eval=t, rtol=1e-10, atol=1e-12)
    travel = np.abs(exact.y[:6, -1] - q0).max()
    assert travel > 0.3  # it really falls
    error = np.abs(log.q_true - exact.y[:6].T).max()
    assert error < 0.01 * travel  # semi-implicit Euler at 0.5 ms: first order
    half = play(dataclasses.replace(params, substep=params.substep / 2), t, hold)
    assert np.abs(half.q_true - exact.y[:6].T).max() < 0.6 * error  # and it converges as the step shrinks

    def energy(q: np.ndarray, v: np.ndarray) -> float:
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle (armature on the diagonal)
        return 0.5 * v @ mass @ v + pin.computePotentialEnergy(model, data, q)

    energies = np.array([energy(q, v) for q, v in zip(log.q_true, log.dq, strict=True)])
    kinetic_peak = energies[0] - np.array([pin.computePotentialEnergy(model, data, q) for q in log.q_true]).min()
    assert np.abs(energies - energies[0]).max() < 0.02 * kinetic_peak


def test_holding_torque_is_the_gravity_torque() -> None:
    robot = load_robot("smart_six")
    params = dataclasses.replace(twin_params("smart_six", seed=2).without_friction(), payload=NO_PAYLOAD)
    t = np.arange(int(2.5 / PERIOD) + 1) * PERIOD
    target = robot.neutral_q + np.array([0.3, 0.2, -0.25, 0.4, -0.3, 0.5])
    ramp = np.clip(t / 1.0, 0.0, 1.0)
    ramp = ramp * ramp * (3.0 - 2.0 * ramp)
    command = robot.neutral_q + ramp[:, None] * (target - robot.neutral_q)
    log = play(params, t, command)
    gravity = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), target)
    assert np.abs(gravity[1:3]).min() > 10.0  # a pose that loads the shoulder and elbow
    # averaged over the last 0.5 s: the encoder's counts make the velocity loop dither by a few tenths of a N·m
    held = t >= t[-1] - 0.5
    assert log.torque[held].mean(axis=0) == pytest.approx(gravity, rel=0.003, abs=0.05)
    assert np.abs(log.q[held] - target).max() < 1e-5


def test_coulomb_friction_sticks_below_the_threshold_and_slides_above() -> None:
    robot = load_robot("ur10")
    base = twin_params("ur10")
    coulomb = 10.0
    params = dataclasses.replace(
        base, payload=NO_PAYLOAD, servo=(False, True, True, True, True, True),
        coulomb=(coulomb,) + base.coulomb[1:], static=(coulomb,) + base.static[1:], viscous=(0.0,) + base.viscous[1:],
    )
    t, hold = _hold("ur10", 0.6)
    moved = {}
    for fraction in (0.9, 1.5):
        applied = np.zeros((t.size, 6))
        applied[:, 0] = fraction * coulomb
        moved[fraction] = play(params, t, hold, applied_torque=applied).q_true[:, 0] - hold[0, 0]
    # stuck: the smooth model creeps at ε·atanh(τ/F_c) = 1.5e-4 rad/s for τ = 0.9 F_c
    creep = params.smoothing_velocity * math.atanh(0.9) * t[-1]
    assert np.abs(moved[0.9]).max() < 1.05 * creep < 1e-4
    # above the threshold: constant acceleration (τ − F_c)/(M₁₁ + J_a), M₁₁ of pinocchio's CRBA at the held pose
    inertia = pin.crba(robot.model, robot.model.createData(), hold[0])[0, 0] + params.armature[0]
    expected = 0.5 * (0.5 * coulomb / inertia) * t**2
    assert moved[1.5][-1] == pytest.approx(expected[-1], rel=0.03)


def test_stribeck_curve_by_hand() -> None:
    v = np.array([-1.0, -0.05, 0.0, 1e-2, 0.05, 1.0])
    f = friction_torque(v, coulomb=2.0, static=3.0, viscous=0.5, stribeck=0.05, smoothing=1e-3)
    expected_at = lambda s: (2.0 + 1.0 * math.exp(-((s / 0.05) ** 2))) * math.tanh(s / 1e-3) + 0.5 * s  # noqa: E731
    assert f == pytest.approx([expected_at(s) for s in v])
    assert f[2] == 0.0 and f[3] > 2.0 and f[4] < f[3]  # breakaway above Coulomb, falling with speed (Stribeck)


def _lag_by_cross_correlation(a: np.ndarray, b: np.ndarray, period: float) -> float:
    """Lag of b behind a (s), parabolic refinement of the correlation peak of the differenced signals."""
    da, db = np.diff(a), np.diff(b)
    correlation = signal.correlate(db - db.mean(), da - da.mean(), mode="full", method="fft")
    shifts = signal.correlation_lags(db.size, da.size, mode="full")
    k = int(np.argmax(correlation))
    y0, y1, y2 = correlation[k - 1 : k + 2]
    return (shifts[k] + 0.5 * (y0 - y2) / (y0 - 2.0 * y1 + y2)) * period


def _broadband(robot_name: str, joint: int, seconds: float, amplitude: float) -> tuple[np.ndarray, np.ndarray]:
    t, command = _hold(robot_name, seconds)
    rng = np.random.default_rng(7)
    sos = signal.butter(4, 3.0, fs=1.0 / PERIOD, output="sos")
    motion = signal.sosfiltfilt(sos, rng.standard_normal(t.size))
    command[:, joint] += amplitude * motion / np.abs(motion).max() * np.clip(t / 0.5, 0.0, 1.0)
    return t, command


def test_a_longer_delay_shifts_the_measured_joints_by_exactly_that_delay() -> None:
    params = twin_params("smart_six").without_friction()
    t, command = _broadband("smart_six", 1, 4.0, math.radians(2.0))
    first = play(params, t, command)
    later = play(dataclasses.replace(params, delay=params.delay + 0.004), t, command)
    assert _lag_by_cross_correlation(first.q[:, 1], later.q[:, 1], PERIOD) == pytest.approx(0.004, abs=1e-4)
    # and command → measured: the delay plus the interpolator's group delay 2ζ/ω_b
    latency = params.delay + 2.0 * params.damping[1] / (2.0 * math.pi * params.bandwidth[1])
    assert _lag_by_cross_correlation(command[:, 1], first.q[:, 1], PERIOD) == pytest.approx(latency, abs=5e-4)


@pytest.mark.parametrize("robot_name", ["smart_six", "ur10"])
def test_position_bandwidth_by_sine_test(robot_name: str) -> None:
    """Small sines on one joint (others held), no friction: gain and phase of measured/commanded against the
    design e^{−sτ}·ω_b²/(s² + 2ζω_b s + ω_b²), at 2 Hz, 6 Hz and the claimed bandwidth."""
    params = twin_params(robot_name, seed=1).without_friction()
    robot = load_robot(robot_name)
    for joint in (1, 4):
        bandwidth = params.bandwidth[joint]
        for frequency in (2.0, 6.0, bandwidth):
            t = np.arange(int(round((1.0 + 6.0 / frequency) / PERIOD))) * PERIOD
            command = np.tile(robot.neutral_q, (t.size, 1))
            command[:, joint] += math.radians(0.1) * np.sin(2.0 * np.pi * frequency * t)
            log = play(params, t, command)
            keep = t >= 1.0
            basis = np.exp(-2j * np.pi * frequency * t[keep])
            measured = (np.sum((log.q[keep, joint] - robot.neutral_q[joint]) * basis)
                        / np.sum((command[keep, joint] - robot.neutral_q[joint]) * basis))
            s = 2j * np.pi * frequency
            w, z = 2.0 * np.pi * bandwidth, params.damping[joint]
            design = np.exp(-s * params.delay) * w * w / (s * s + 2.0 * z * w * s + w * w)
            assert abs(measured) == pytest.approx(abs(design), abs=0.03), (joint, frequency)
            assert np.angle(measured / design) == pytest.approx(0.0, abs=math.radians(4.0)), (joint, frequency)
        # at the claimed bandwidth a ζ 0.7 second-order response is at 1/(2ζ) ≈ −3 dB
        assert abs(measured) == pytest.approx(1.0 / (2.0 * z), abs=0.05)


def test_friction_shows_at_reversals() -> None:
    """A slow cosine on joint 1: friction changes the joint's acceleration most right at each velocity reversal
    (stick-slip: the drive must build up the breakaway torque), far more than anywhere else."""
    robot = load_robot("ur10")
    params = twin_params("ur10", "harder")
    t = np.arange(int(4.0 / PERIOD) + 1) * PERIOD
    command = np.tile(robot.neutral_q, (t.size, 1))
    command[:, 0] += 0.1 * (1.0 - np.cos(2.0 * np.pi * 0.5 * t))
    with_friction = play(params, t, command)
    without = play(params.without_friction(), t, command)
    deviation = np.abs(with_friction.ddq[:, 0] - without.ddq[:, 0])
    reversals = np.array([1.0, 2.0, 3.0]) + params.delay  # the command's speed reverses at 1, 2, 3 s
    near = np.min(np.abs(t[:, None] - reversals[None, :]), axis=1) < 0.1
    inside = t > 0.5
    for reversal in reversals:  # rad/s²: a stick-slip spike at each reversal ...
        assert deviation[np.abs(t - reversal) < 0.1].max() > 0.3
    # ... and elsewhere the encoder's dither only (99th percentile)
    assert deviation[near & inside].max() > 5.0 * np.percentile(deviation[~near & inside], 99)
    assert with_friction.saturated.sum() == 0


def test_the_period_mean_of_the_acceleration_by_hand() -> None:
    """Substep accelerations held over [t_m, t_m + h): a constant stays itself; a ramp sampled at the substeps'
    mid-points, a_m = c·(m + ½)h, averages over [t_k − T/2, t_k + T/2) to c·t_k (the window cut at the ends)."""
    from pipeline.rig.twin.plant import period_mean_acceleration

    substeps, h, c = 4, 0.0005, 3.0
    m = np.arange(40 * substeps)
    ramp = np.column_stack([c * (m + 0.5) * h, np.full(m.size, 2.5)])
    mean = period_mean_acceleration(ramp, substeps)
    t_k = np.arange(40) * substeps * h
    assert mean[1:, 0] == pytest.approx(c * t_k[1:], rel=1e-12, abs=1e-15)
    assert mean[0, 0] == pytest.approx(c * h, rel=1e-12)  # [0, T/2) only: mid-points h/2 and 3h/2
    assert mean[:, 1] == pytest.approx(2.5, rel=1e-12)


def test_the_twins_accelerometer_does_not_alias_stick_slip() -> None:
    """The twin's own accelerometer (0.2–10 Hz content) equals the virtual IMU of its own true joints by finite
    differences (an independent path: no acceleration array) within 0.2 % of the motion, through the stick–slip
    of the reversals (a point-sampled q̈ gave 0.6–0.7 %, and 29–36 % NRMSE on UR10 traction runs)."""
    from pipeline.kinematics.imu import virtual_imu

    robot = load_robot("ur10")
    params = twin_params("ur10", "harder")
    t = np.arange(int(4.0 / PERIOD) + 1) * PERIOD
    command = np.tile(robot.neutral_q, (t.size, 1))
    command[:, 0] += 0.1 * (1.0 - np.cos(2.0 * np.pi * 0.5 * t))
    log = play(params, t, command)
    joints = virtual_imu(robot, t, np.asarray(log.q_true), PERIOD)
    low = signal.butter(4, 10.0, fs=1.0 / PERIOD, output="sos")
    keep = (t > 0.5) & (t < 3.5)
    own = signal.sosfiltfilt(low, log.specific_force, axis=0)[keep]
    oracle = signal.sosfiltfilt(low, np.asarray(joints.specific_force), axis=0)[keep]
    for axis in (0, 1):  # fx, fy carry the motion (fz is gravity only here)
        assert np.sqrt(np.mean((own[:, axis] - oracle[:, axis]) ** 2)) < 0.002 * np.std(oracle[:, axis])


def test_log_shapes_and_bad_input() -> None:
    t, hold = _hold("smart_six", 0.1)
    log = play(twin_params("smart_six"), t, hold)
    assert isinstance(log, TwinLog)
    assert log.q.shape == (t.size, 6) and log.dq.shape == (t.size, 6)
    assert log.specific_force.shape == (t.size, 3) and log.angular_rate.shape == (t.size, 3)
    assert not log.q.flags.writeable
    # held still at the neutral pose (S world-aligned): the IMU reads +g up and no rotation (on average: the
    # encoder's counts make the drive dither)
    assert log.specific_force.mean(axis=0) == pytest.approx([0.0, 0.0, 9.81], abs=1e-3)
    assert np.abs(log.angular_rate.mean(axis=0)).max() < 1e-5
    with pytest.raises(InputError, match="q_command"):
        play(twin_params("smart_six"), t, hold[:, :5])
    with pytest.raises(InputError, match="uniform"):
        play(twin_params("smart_six"), t**2, hold)


def test_cli_writes_the_joint_log_identify_reads_and_the_imu_sensor_test_reads(tmp_path, capsys) -> None:
    from app.cli import main
    from pipeline.rig.identify import read_joint_log
    from pipeline.sensor.recording import load_recording

    robot = load_robot("ur10")
    t, command = _broadband("ur10", 2, 1.0, math.radians(1.0))
    names = [f"q_{name}" for name in robot.joint_names]
    program = tmp_path / "program.csv"
    program.write_text(",".join(["t", *names]) + "\n" + "\n".join(
        ",".join(f"{v:.12g}" for v in row) for row in np.column_stack([t, command])) + "\n", encoding="utf-8")
    out = tmp_path / "measured.csv"
    assert main(["twin", "--program", str(program), "--out", str(out)]) == 2  # a plain CSV needs --robot
    assert "--robot" in capsys.readouterr().err
    assert main(["twin", "--program", str(program), "--robot", "ur10", "--variant", "harder", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "SIMULATED" in printed and "not a measurement" in printed
    measured = read_joint_log(out, "measured")
    assert measured.columns == tuple(names) and measured.q.shape == command.shape
    assert np.abs(measured.q - command).max() < math.radians(1.0)  # it followed, roughly
    imu = load_recording(tmp_path / "measured.imu.csv", format="csv")
    assert imu.specific_force.shape == (t.size, 3)
    written = read_joint_log(program, "program")  # the command as the CLI read it (12 digits)
    direct = play(twin_params("ur10", "harder"), written.t, written.q)  # the file holds what play gives
    assert imu.specific_force == pytest.approx(direct.specific_force, rel=1e-8, abs=1e-8)
    assert imu.angular_rate == pytest.approx(direct.angular_rate, rel=1e-8, abs=1e-8)
    sidecar = json.loads((tmp_path / "measured.twin.json").read_text(encoding="utf-8"))
    assert "SIMULATED" in sidecar["notice"] and sidecar["params"]["variant"] == "harder"
    assert main(["twin", "--program", str(program), "--robot", "ur10", "--out", str(out), "--imu-out", str(out)]) == 2


def test_a_run_played_on_the_twin_takes_its_sensor_mount_and_payload_and_refuses_another_robot(tmp_path) -> None:
    """params_for_run: the twin of the run's robot with the report's sensor mount (None when report.json lacks it
    or is unreadable) and the run's payload; a --robot other than the run's is refused in one line."""
    from pipeline.programs.rundir import RunData
    from pipeline.rig.twin.run import params_for_run, sensor_mount

    assert sensor_mount(tmp_path) == (None, None)  # no report.json
    (tmp_path / "report.json").write_text("{not json")
    assert sensor_mount(tmp_path) == (None, None)
    (tmp_path / "report.json").write_text(json.dumps({"robot": {"sensor_mount_xyz": [0, 0, 0.05],
                                                                 "sensor_mount_rpy": [0.1, 0, 0]}}))
    assert sensor_mount(tmp_path) == ((0.0, 0.0, 0.05), (0.1, 0.0, 0.0))
    t = np.arange(3) * 0.002
    payload = PayloadParams(mass=1.5)
    run = RunData(robot="ur10", t=t, period=0.002, command=np.zeros((3, 6)), source="cmd", payload=payload)
    params = params_for_run(run, tmp_path)
    nominal = twin_params("ur10")
    assert params.sensor_mount_xyz == (0.0, 0.0, 0.05) and params.sensor_mount_rpy == (0.1, 0.0, 0.0)
    assert params.payload == payload
    assert dataclasses.replace(params, sensor_mount_xyz=None, sensor_mount_rpy=None, payload=None) == \
        dataclasses.replace(nominal, sensor_mount_xyz=None, sensor_mount_rpy=None, payload=None)
    assert params_for_run(dataclasses.replace(run, payload=None), tmp_path).payload == nominal.payload
    with pytest.raises(InputError, match="twin --robot: the run .* was made for 'ur10', not 'ur5'; drop --robot"):
        params_for_run(run, tmp_path, robot="ur5")
