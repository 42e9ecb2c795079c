"""Gyro-mode null-space drift (pipeline/kinematics/drift.py, issue 18): the attitude task is kept, the pitch
joints keep one sign of speed, the sensor drifts within its range. Oracles: pinocchio forward kinematics and finite
differences of it, not the CLIK's own records."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from pipeline.errors import ParameterError
from pipeline.kinematics.clik import ClikParams, TaskReference, run_clik, run_clik_reference
from pipeline.kinematics.compiled.clik import run_clik_fast
from pipeline.kinematics.drift import REVERSAL_TIME, drift_pattern, drift_velocity
from pipeline.kinematics.robots import load_robot
from pipeline.paramtypes import validate

PERIOD = 0.002
# the joints about the horizontal axis at the neutral pose, read off the URDFs by hand (0-based)
PITCH_JOINTS = {"smart_six": [1, 2, 4], "ur10": [1, 2, 3]}
VERTICAL_JOINTS = [0, 5]  # joints 1 and 6: both vertical at the neutral pose of either arm


def _rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(Rotation.from_matrix(a @ b.T).as_rotvec()))


def _rotation_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """log(a_k b_kᵀ) of two stacks of rotation matrices, (N, 3)."""
    return Rotation.from_matrix(a @ np.transpose(b, (0, 2, 1))).as_rotvec()


def _pitch_wobble(robot, seconds: float, rate_amplitude: float) -> TaskReference:
    """A gyro task: the sensor pitches (about world y) and rolls (world x) at 1.3 Hz around its neutral attitude,
    rate amplitude ``rate_amplitude`` (rad/s), 1 − cos start (at rest, like the arm)."""
    t = PERIOD * np.arange(int(round(seconds / PERIOD)))
    neutral = robot.sensor_placement(robot.neutral_q)
    omega = 2 * np.pi * 1.3
    axis = np.array([0.4, 1.0, 0.0])
    angle = rate_amplitude / omega * (1 - np.cos(omega * t))
    rotation = Rotation.from_rotvec(angle[:, None] * axis[None]).as_matrix() @ neutral.rotation
    rate = rate_amplitude * np.sin(omega * t)
    position = np.repeat(neutral.translation[None], t.size, axis=0)
    return TaskReference(t, position, np.zeros_like(position), rotation, rate[:, None] * axis[None], "gyro")


def _sign_changes(velocity: np.ndarray, hysteresis: float = 1e-4) -> int:
    """Reversals of a speed record: sign changes between samples beyond ±hysteresis (rad/s)."""
    signs = np.sign(velocity[np.abs(velocity) > hysteresis])
    return int(np.count_nonzero(signs[1:] != signs[:-1]))


def test_the_drift_pattern_sums_to_zero_with_its_smallest_coefficient_one():
    np.testing.assert_array_equal(drift_pattern(3, "middle"), [1.0, -2.0, 1.0])
    np.testing.assert_array_equal(drift_pattern(2, "middle"), [1.0, -1.0])
    np.testing.assert_array_equal(drift_pattern(4, "middle"), [1.0, -1.0, 1.0, -1.0])
    # the default: the last joint along the chain (the wrist pitch joint of a pitch group) takes the remainder
    np.testing.assert_array_equal(drift_pattern(3), [1.0, 1.0, -2.0])
    np.testing.assert_array_equal(drift_pattern(2), [1.0, -1.0])
    np.testing.assert_array_equal(drift_pattern(4), [1.0, 1.0, 1.0, -3.0])


@pytest.mark.parametrize("name", ["smart_six", "ur10"])
def test_the_wrist_pitch_joint_drifts_at_twice_the_speed_by_default(name):
    """The default ``clik.drift_double`` ("last"): the wrist pitch joint (SMART SiX 5, UR10 4, read off the URDFs)
    at 2× ``drift_speed``, the other pitch joints at 1×; "middle": joint 3 at 2×."""
    robot = load_robot(name)
    q = np.asarray(robot.neutral_q, dtype=float)
    pitch = PITCH_JOINTS[name]
    speed = ClikParams().drift_speed
    b = drift_velocity(robot, q, speed, "parallel", ClikParams().drift_double)
    np.testing.assert_allclose(np.abs(b[pitch]), [speed, speed, 2 * speed], rtol=1e-12)
    middle = drift_velocity(robot, q, speed, "parallel", "middle")
    np.testing.assert_allclose(np.abs(middle[pitch]), [speed, 2 * speed, speed], rtol=1e-12)


@pytest.mark.parametrize("groups", ["pitch", "parallel"])
@pytest.mark.parametrize("name", ["smart_six", "ur10"])
def test_the_drift_velocity_turns_no_attitude_and_moves_the_sensor(name, groups):
    """Finite differences of pinocchio FK along b: the attitude does not turn (Σ b_i z_i = 0), the position moves,
    and exactly the pitch joints (with "parallel" also joints 1 and 6) move, each at least at the drift speed."""
    robot = load_robot(name)
    speed = 0.003
    q = np.asarray(robot.neutral_q, dtype=float)
    b = drift_velocity(robot, q, speed, groups)
    moving = sorted(PITCH_JOINTS[name] + (VERTICAL_JOINTS if groups == "parallel" else []))
    assert sorted(np.flatnonzero(b)) == moving
    assert np.abs(b[moving]).min() == pytest.approx(speed, rel=1e-12)
    h = 1e-3  # s of drift
    after, before = robot.sensor_placement(q + h * b), robot.sensor_placement(q - h * b)
    attitude_rate = _rotation_angle(after.rotation, before.rotation) / (2 * h)
    sensor_speed = np.linalg.norm(after.translation - before.translation) / (2 * h)
    assert attitude_rate < 1e-9  # rad/s, against 3 mrad/s joint speeds
    assert sensor_speed > 0.3 * speed  # m/s: the lever arms are tenths of a metre to a metre
    # the overall sign follows the manipulability gradient (finite differences of √det(J Jᵀ) along b)
    data = robot.new_data()

    def manipulability(x):
        pin.computeJointJacobians(robot.model, data, x)
        jacobian = pin.getJointJacobian(robot.model, data, robot.model.njoints - 1, pin.WORLD)
        return np.sqrt(np.linalg.det(jacobian @ jacobian.T))

    pitch = np.zeros(6)
    pitch[PITCH_JOINTS[name]] = b[PITCH_JOINTS[name]]
    assert manipulability(q + h * pitch) > manipulability(q - h * pitch)
    np.testing.assert_array_equal(drift_velocity(robot, q, 0.0), np.zeros(6))


@pytest.mark.parametrize("name", ["smart_six", "ur10"])
def test_the_drift_keeps_the_attitude_while_the_pitch_joints_keep_their_sign(name):
    """A pitch/roll wobble that reverses the pitch joints without the drift (no manipulability term): with it
    (3 mrad/s) the attitude the FK of the joints gives, and its rate by finite differences, follow the task as
    closely as without the drift, and after the null-space ramp no pitch joint changes the sign of its speed
    (finite differences of q)."""
    robot = load_robot(name)
    reference = _pitch_wobble(robot, seconds=6.0, rate_amplitude=0.004)
    without = ClikParams(variant="manipulability", null_space_gain=0.0, drift_speed=0.0)  # no climb to hide it
    with_drift = dataclasses.replace(without, drift_speed=0.003)
    pitch = PITCH_JOINTS[name]
    worst = {}
    for label, params in (("without", without), ("with", with_drift)):
        result = run_clik(robot, reference, params)
        attitude = np.array([robot.sensor_placement(q).rotation for q in result.q])
        worst[label] = float(np.linalg.norm(_rotation_vectors(attitude, reference.rotation), axis=1).max())
        # world angular rate of the FK attitude over each step against the task's (step feed-forward)
        rate = _rotation_vectors(attitude[1:], attitude[:-1]) / PERIOD
        task_rate = _rotation_vectors(reference.rotation[1:], reference.rotation[:-1]) / PERIOD
        settled = reference.t[:-1] > 1.5
        rate_error = np.sqrt(np.mean(np.sum((rate - task_rate)[settled] ** 2, axis=1)))
        assert rate_error < 0.01 * np.sqrt(np.mean(np.sum(task_rate[settled] ** 2, axis=1)))
        speed = np.diff(result.q, axis=0) / PERIOD
        changes = [_sign_changes(speed[settled, j]) for j in pitch]
        if label == "without":
            assert max(changes) >= 5  # the case can fail: the wobble reverses a pitch joint
        else:
            assert changes == [0] * len(pitch)
    assert worst["with"] < np.radians(0.01)
    assert worst["with"] < 1.5 * worst["without"] + 1e-9


def test_the_drift_reverses_when_the_sensor_has_drifted_its_range():
    """A static attitude, no manipulability term: the sensor (FK of the joints) drifts out to ``drift_range`` and
    turns back, so it never leaves the range by more than the return term's lag, and the pitch joints reverse."""
    robot = load_robot("smart_six")
    neutral = robot.sensor_placement(robot.neutral_q)
    steps = 3000
    reference = TaskReference(PERIOD * np.arange(steps), np.repeat(neutral.translation[None], steps, axis=0),
                              np.zeros((steps, 3)), np.repeat(neutral.rotation[None], steps, axis=0),
                              np.zeros((steps, 3)), "gyro")
    params = ClikParams(null_space_gain=0.0, drift_speed=0.005, drift_range=0.005)
    result = run_clik(robot, reference, params)
    poses = [robot.sensor_placement(q) for q in result.q]
    offset = np.linalg.norm([pose.translation - neutral.translation for pose in poses], axis=1)
    assert offset.max() > 0.9 * params.drift_range
    assert offset.max() < 1.1 * params.drift_range
    speed = np.diff(result.q[:, 4]) / PERIOD
    assert _sign_changes(speed) >= 1
    # the reversal is a ramp: joint 5 (b₅ = 2·5 mrad/s) from +b₅ to −b₅ over REVERSAL_TIME, 0.01 rad/s², not a step
    acceleration = np.diff(speed)[1000:] / PERIOD  # after the null-space ramp
    assert np.abs(acceleration).max() < 2 * 2 * 0.010 / REVERSAL_TIME
    attitude = np.array([pose.rotation for pose in poses])
    turned = _rotation_vectors(attitude, np.repeat(neutral.rotation[None], steps, axis=0))
    assert np.linalg.norm(turned, axis=1).max() < 1e-6


def test_the_fast_backend_drifts_like_the_reference():
    robot = load_robot("smart_six")
    reference = _pitch_wobble(robot, seconds=1.5, rate_amplitude=0.004)
    params = ClikParams(drift_speed=0.003, drift_range=0.002)  # short range: the reversal is exercised too
    fast, expected = run_clik_fast(robot, reference, params), run_clik_reference(robot, reference, params)
    np.testing.assert_allclose(fast.q, expected.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.dq, expected.dq, rtol=0, atol=1e-9 / PERIOD)
    assert _sign_changes(expected.dq[:, 2]) >= 1


@pytest.mark.parametrize(("data", "field"), [({"drift_speed": -0.001}, "clik.drift_speed"),
                                             ({"drift_speed": 0.5}, "clik.drift_speed"),
                                             ({"drift_range": 0.0}, "clik.drift_range")])
def test_bad_drift_settings_name_the_field(data, field):
    with pytest.raises(ParameterError) as info:
        validate(ClikParams, data, "clik")
    assert str(info.value).startswith(field)
    assert "\n" not in str(info.value)


def test_accel_mode_is_untouched_by_the_drift_setting():
    """The drift spends gyro mode's free position; accel mode tracks the position, so its joints are the same bit
    for bit with any drift_speed."""
    robot = load_robot("smart_six")
    gyro = _pitch_wobble(robot, seconds=1.0, rate_amplitude=0.004)
    reference = dataclasses.replace(gyro, mode="accel")
    plain = run_clik(robot, reference, ClikParams(drift_speed=0.0))
    drifting = run_clik(robot, reference, ClikParams(drift_speed=0.005))
    np.testing.assert_array_equal(drifting.q, plain.q)
    middle = run_clik(robot, reference, ClikParams(drift_speed=0.006, drift_double="middle"))
    np.testing.assert_array_equal(middle.q, plain.q)


def test_on_the_twin_the_drift_keeps_the_pitch_joints_from_reversing():
    """The independent plant: the harder twin (friction, its own servo) plays the 30-s traction gyro command of
    SMART SiX with and without the drift; its true joint speeds (20-ms means of its log) reverse far less often
    on the pitch joints 2, 3, 5 with the drift, counted after 15 s (before that the manipulability gradient's
    climb moves them in one sign anyway). Measured, joints 1–6: 30/37/32/23/31/27 reversals without, 1/1/1/21/1/1
    with 5 mrad/s and the default wrist pattern (1/1/1/23/1/1 with the middle pattern; joint 4, the forearm roll,
    is in no parallel group)."""
    from pipeline.files.params import params_from_dict
    from pipeline.rig.twin import play, twin_params
    from pipeline.runner import run

    twin = twin_params("smart_six", "harder", seed=7)
    counts = {}
    for speed in (0.0, 0.005):
        params = params_from_dict({"scenario": {"duration": 30.0}, "mode": "gyro", "clik": {"drift_speed": speed}})
        result = run("traction", params)
        log = play(twin, result.clik.t, np.asarray(result.rig.command))
        t, q = np.asarray(log.t), np.asarray(log.q)
        window = int(round(0.02 / (t[1] - t[0])))
        speed_log = np.diff(q[::window], axis=0) / (t[window] - t[0])
        settled = t[::window][1:] > 15.0
        counts[speed] = [_sign_changes(speed_log[settled, j]) for j in PITCH_JOINTS["smart_six"]]
    assert min(counts[0.0]) >= 10, counts
    assert max(counts[0.005]) <= 0.25 * min(counts[0.0]), counts
