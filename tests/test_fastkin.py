"""The compiled kinematics, IMU and CLIK (pipeline.kinematics.compiled: chain, clik) against the pinocchio reference.

Kinematics to 1e-10; CLIK trajectories to ~1e-9 rad with identical limit events. No timing assertions (the
benchmark, bench/bench_pipeline.py, measures speed).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from pipeline.errors import RobotError
from pipeline.kinematics.clik import ClikParams, TaskReference, run_clik, run_clik_reference
from pipeline.kinematics.compiled import chain as fastkin
from pipeline.kinematics.compiled.clik import run_clik_fast
from pipeline.kinematics.imu import joint_derivatives, virtual_imu, virtual_imu_pinocchio
from pipeline.kinematics.manipulability import (
    jacobian_derivatives,
    manipulability_gradient_analytic,
    manipulability_gradient_numeric,
)
from pipeline.kinematics.robots import load_robot, robot_names

ROBOTS = robot_names()
PERIOD = 0.002


def _random_configurations(robot, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(np.maximum(robot.q_min, -np.pi), np.minimum(robot.q_max, np.pi), size=(count, 6))


@pytest.mark.parametrize("name", ROBOTS)
def test_forward_kinematics_and_jacobian_match_pinocchio(name):
    robot = load_robot(name)
    for q in _random_configurations(robot, 20, seed=1):
        position, rotation = fastkin.sensor_forward_kinematics(robot, q)
        placement = robot.sensor_placement(q)
        np.testing.assert_allclose(position, placement.translation, rtol=0, atol=1e-10)
        np.testing.assert_allclose(rotation, placement.rotation, rtol=0, atol=1e-10)
        np.testing.assert_allclose(fastkin.sensor_jacobian(robot, q), robot.sensor_jacobian(q), rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", ROBOTS)
def test_jacobian_derivative_and_manipulability_gradient_match_pinocchio(name):
    robot = load_robot(name)
    data = robot.new_data()
    for q in _random_configurations(robot, 20, seed=2):
        jacobian, derivative = fastkin.world_jacobian_derivative(robot, q)
        jacobian_ref, derivative_ref = jacobian_derivatives(robot.model, data, q)
        np.testing.assert_allclose(jacobian, jacobian_ref, rtol=0, atol=1e-10)
        np.testing.assert_allclose(derivative, derivative_ref, rtol=0, atol=1e-10)
        w, gradient = fastkin.manipulability_gradient(robot, q, "analytic")
        w_ref, gradient_ref = manipulability_gradient_analytic(robot.model, data, q)
        assert abs(w - w_ref) <= 1e-10
        np.testing.assert_allclose(gradient, gradient_ref, rtol=0, atol=1e-10)
        # eq. (14): forward differences amplify the rounding of w by 1/Δq (the reference's √det(J Jᵀ) rounds
        # more than our |det J|), so the two numeric gradients agree to ~1e-8, not 1e-10
        w_num, gradient_num = fastkin.manipulability_gradient(robot, q, "numeric", step=1e-6)
        w_num_ref, gradient_num_ref = manipulability_gradient_numeric(robot.model, data, q, 1e-6)
        assert abs(w_num - w_num_ref) <= 1e-10
        # near a singularity the rounding of det(J Jᵀ) grows with cond(J)²: bound it as 4·eps·cond²·w/Δq
        # (the straight-arm draw q3 ≈ -79° of the corrected SMART SiX axis-3 range has cond(J) ≈ 3e3)
        rounding = 4 * np.finfo(float).eps * np.linalg.cond(jacobian_ref) ** 2 * w / 1e-6
        np.testing.assert_allclose(gradient_num, gradient_num_ref, rtol=0, atol=max(5e-8, rounding))
        np.testing.assert_allclose(gradient_num, gradient, rtol=0, atol=1e-5)


def test_jacobian_derivative_matches_finite_differences():
    robot = load_robot("smart_six")
    q = robot.neutral_q + 0.2
    _, derivative = fastkin.world_jacobian_derivative(robot, q)
    step = 1e-6
    for k in range(6):
        plus, minus = q.copy(), q.copy()
        plus[k] += step
        minus[k] -= step
        central = fastkin.world_jacobian_derivative(robot, plus)[0] - fastkin.world_jacobian_derivative(robot, minus)[0]
        np.testing.assert_allclose(derivative[:, :, k], central / (2 * step), rtol=0, atol=1e-8)


def _model_with(joints: list) -> tuple[pin.Model, int]:
    """A serial model built from joint models, with a sensor frame on the last joint."""
    model = pin.Model()
    parent = 0
    rng = np.random.default_rng(3)
    for index, joint in enumerate(joints):
        placement = pin.SE3(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-0.3, 0.3, 3))
        parent = model.addJoint(parent, joint, placement, f"joint{index + 1}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    frame = model.addFrame(
        pin.Frame("imu_sensor", parent, 0, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.05])), pin.FrameType.OP_FRAME)
    )
    return model, frame


def test_revolute_unaligned_joints_are_supported():
    axes = [
        np.array(a, dtype=float) for a in ([1, 2, 3], [0, 1, 0], [-1, 0.5, 0.2], [0, 0, 1], [0.3, -1, 0], [1, 1, 1])
    ]
    joints = [pin.JointModelRevoluteUnaligned(a / np.linalg.norm(a)) for a in axes[:3]]
    joints += [pin.JointModelRZ(), pin.JointModelRX(), pin.JointModelRevoluteUnaligned(axes[5] / np.sqrt(3))]
    model, frame = _model_with(joints)
    chain = fastkin.chain_from_model(model, frame, "test")
    data = model.createData()
    scratch = [np.empty((6, 3, 3)), np.empty((6, 3)), np.empty((6, 3)), np.empty((3, 3)), np.empty(3)]
    jacobian = np.empty((6, 6))
    for q in np.random.default_rng(4).uniform(-np.pi, np.pi, size=(10, 6)):
        fastkin.forward_kinematics_kernel(chain.arrays(), q, *scratch)
        fastkin.sensor_jacobian_kernel(scratch[1], scratch[2], scratch[4], jacobian)
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(scratch[4], data.oMf[frame].translation, rtol=0, atol=1e-10)
        np.testing.assert_allclose(scratch[3], data.oMf[frame].rotation, rtol=0, atol=1e-10)
        reference = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(jacobian, reference, rtol=0, atol=1e-10)


def test_non_revolute_joints_are_refused_with_a_clear_error():
    model, frame = _model_with([pin.JointModelRZ(), pin.JointModelPX(), pin.JointModelRY()])
    with pytest.raises(RobotError, match="JointModelPX.*revolute"):
        fastkin.chain_from_model(model, frame, "test")


def test_a_joint_with_several_coordinates_is_refused_with_the_joint_count():
    """RZ, spherical (4 coordinates, 3 velocities), RY: three joints, nq = 6, nv = 5, and the message says so."""
    model, frame = _model_with([pin.JointModelRZ(), pin.JointModelSpherical(), pin.JointModelRY()])
    with pytest.raises(RobotError, match=r"robot test: nq=6, nv=5 for 3 joints; .*one coordinate per joint"):
        fastkin.chain_from_model(model, frame, "test")


def _smooth_trajectory(robot, seconds: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = PERIOD * np.arange(int(round(seconds / PERIOD)))
    frequencies = rng.uniform(0.3, 3.0, 6)
    phases = rng.uniform(0.0, 2 * np.pi, 6)
    q = robot.neutral_q + 0.4 * np.sin(2 * np.pi * np.outer(t, frequencies) + phases)
    return t, q


@pytest.mark.parametrize("name", ROBOTS)
def test_fast_virtual_imu_matches_pinocchio(name):
    robot = load_robot(name)
    t, q = _smooth_trajectory(robot, 1.0, seed=5)
    velocity, acceleration = joint_derivatives(q, PERIOD)
    fast = fastkin.virtual_imu_fast(robot, t, q, velocity, acceleration)
    reference = virtual_imu_pinocchio(robot, t, q, velocity, acceleration)
    np.testing.assert_allclose(fast.specific_force, reference.specific_force, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.angular_rate, reference.angular_rate, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.sensor_position, reference.sensor_position, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.sensor_rotation, reference.sensor_rotation, rtol=0, atol=1e-10)
    dispatched = virtual_imu(robot, t, q, PERIOD)
    np.testing.assert_allclose(dispatched.specific_force, reference.specific_force, rtol=0, atol=1e-10)
    assert not fast.specific_force.flags.writeable


def _oscillating_reference(robot, mode: str, seconds: float, amplitude: float, frequency: float) -> TaskReference:
    """A sinusoidal sensor motion around the neutral pose (translation and attitude), consistent velocities.

    ``smooth`` start: amplitude·(1 − cos) so that the motion starts at rest.
    """
    t = PERIOD * np.arange(int(round(seconds / PERIOD)))
    neutral = robot.sensor_placement(robot.neutral_q)
    phase = 2 * np.pi * frequency * t
    shape = (1.0 - np.cos(phase))[:, None]
    rate = (2 * np.pi * frequency * np.sin(phase))[:, None]
    displacement = amplitude * np.array([1.0, 0.6, 0.4])
    rotvec = 3 * amplitude * np.array([0.3, 0.2, 0.5])
    rotation = Rotation.from_rotvec(shape * rotvec).as_matrix() @ neutral.rotation
    return TaskReference(
        t, neutral.translation + shape * displacement, rate * displacement, rotation, rate * rotvec, mode
    )


def _assert_same_clik(fast, reference, atol: float = 1e-9):
    np.testing.assert_allclose(fast.q, reference.q, rtol=0, atol=atol)
    np.testing.assert_allclose(fast.dq, reference.dq, rtol=0, atol=atol / PERIOD)
    np.testing.assert_allclose(fast.position_error, reference.position_error, rtol=0, atol=atol)
    np.testing.assert_allclose(fast.orientation_error, reference.orientation_error, rtol=0, atol=atol)
    np.testing.assert_allclose(fast.manipulability, reference.manipulability, rtol=0, atol=atol)
    np.testing.assert_allclose(fast.yaw, reference.yaw, rtol=0, atol=atol)
    assert fast.events == reference.events
    assert fast.diverged_at == reference.diverged_at
    assert fast.position_tracked == reference.position_tracked
    np.testing.assert_array_equal(fast.t, reference.t)


CLIK_CASES = [
    ("quaternion", "analytic", "accel"),
    ("quaternion", "analytic", "gyro"),
    ("manipulability", "analytic", "accel"),
    ("manipulability", "analytic", "gyro"),
    ("manipulability", "numeric", "accel"),
    ("manipulability", "numeric", "gyro"),
]


@pytest.mark.parametrize(("variant", "gradient", "mode"), CLIK_CASES)
def test_fast_clik_matches_reference_on_a_gentle_motion(variant, gradient, mode):
    robot = load_robot("smart_six")
    reference = _oscillating_reference(robot, mode, seconds=1.5, amplitude=0.01, frequency=1.0)
    params = ClikParams(variant=variant, gradient=gradient)
    _assert_same_clik(run_clik_fast(robot, reference, params), run_clik_reference(robot, reference, params))


@pytest.mark.parametrize(("variant", "gradient", "mode"), CLIK_CASES)
def test_fast_clik_matches_reference_through_velocity_and_acceleration_limits(variant, gradient, mode):
    robot = load_robot("smart_six")
    reference = _oscillating_reference(robot, mode, seconds=1.0, amplitude=0.03, frequency=3.0)
    params = ClikParams(variant=variant, gradient=gradient)
    expected = run_clik_reference(robot, reference, params)
    kinds = {event.kind for event in expected.events}
    # the case exercises the limits (in gyro mode the free position keeps the joints below their speed limits)
    assert {"velocity", "acceleration"} <= kinds if expected.position_tracked else "acceleration" in kinds
    _assert_same_clik(run_clik_fast(robot, reference, params), expected)


@pytest.mark.parametrize("name", ["ur5", "ur10"])
def test_fast_clik_matches_reference_on_the_ur_arms(name):
    robot = load_robot(name)
    reference = _oscillating_reference(robot, "accel", seconds=1.0, amplitude=0.02, frequency=2.0)
    params = ClikParams()
    _assert_same_clik(run_clik_fast(robot, reference, params), run_clik_reference(robot, reference, params))


def test_fast_clik_matches_reference_at_a_position_limit_from_a_given_start():
    """A target beyond joint 3's upper bound: the joint must stop there, in both implementations."""
    robot = load_robot("smart_six")
    beyond = np.array(robot.neutral_q)
    beyond[2] = robot.q_max[2] + 0.1
    target = robot.sensor_placement(beyond)
    steps = 500
    reference = TaskReference(
        PERIOD * np.arange(steps),
        np.repeat(target.translation[None], steps, axis=0),
        np.zeros((steps, 3)),
        np.repeat(target.rotation[None], steps, axis=0),
        np.zeros((steps, 3)),
        "accel",
    )
    start = np.array(robot.neutral_q) + 0.01
    params = ClikParams(variant="quaternion", position_gain=20.0, orientation_gain=20.0)
    expected = run_clik_reference(robot, reference, params, q_start=start)
    assert any(event.kind == "position" and event.joint == 2 for event in expected.events)
    _assert_same_clik(run_clik_fast(robot, reference, params, q_start=start), expected)


def test_fast_clik_reports_progress_in_blocks_and_is_the_default_backend():
    robot = load_robot("smart_six")
    reference = _oscillating_reference(robot, "accel", seconds=20.0, amplitude=0.01, frequency=0.5)
    fractions: list[float] = []
    result = run_clik(robot, reference, ClikParams(), progress=fractions.append)
    assert ClikParams().backend == "fast"
    assert fractions[-1] == 1.0
    assert len(fractions) > 2
    assert all(b >= a for a, b in zip(fractions, fractions[1:], strict=False))
    silent = run_clik_fast(robot, reference, ClikParams())
    np.testing.assert_array_equal(result.q, silent.q)  # blocks do not change the result
    assert not result.q.flags.writeable


def test_fast_clik_progress_blocks_are_a_hundredth_of_the_run_but_at_least_the_minimum(monkeypatch):
    """Progress comes once per block of max(MIN_BLOCK_STEPS, ⌈steps/100⌉) steps (about 100 calls on a long run),
    each the fraction done (the last block reports its start), then 1.0. The minimum is lowered to 16 here so that
    6 s at 500 Hz (3 000 steps) takes blocks of ⌈3000/100⌉ = 30 steps, not 16; 12 s (6 000) takes 60."""
    from pipeline.kinematics.compiled import clik as compiled_clik

    robot = load_robot("smart_six")
    monkeypatch.setattr(compiled_clik, "MIN_BLOCK_STEPS", 16)
    for seconds, block in ((6.0, 30), (12.0, 60)):
        reference = _oscillating_reference(robot, "accel", seconds=seconds, amplitude=0.01, frequency=0.5)
        steps = reference.t.size
        fractions: list[float] = []
        run_clik_fast(robot, reference, ClikParams(), progress=fractions.append)
        stops = list(range(block, steps + 1, block))
        expected = [stop / steps for stop in stops[:-1]] + [(steps - block) / steps, 1.0]
        assert (steps, len(fractions)) == (int(seconds * 500), 101)
        assert fractions == pytest.approx(expected, abs=1e-15)
