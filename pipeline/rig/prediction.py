"""What the sensor will read on the real robot: the command sent (pre-compensated or not), the predicted actual
joint motion (the rig model applied to the command) and the virtual IMU of that motion (paper eq. 15–16 on
the predicted actual joints), with the joint torques it needs.

q_ideal (the CLIK solution) → command = precompensate(q_ideal) or q_ideal → qa = simulate_tracking(command)
→ rig IMU = virtual_imu(qa) (q̇, q̈ by central differences, as for the ideal IMU) → τ = RNEA(qa, q̇a, q̈a).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.evaluation.metrics import JointMetrics, joint_metrics, joint_metrics_of
from pipeline.kinematics.imu import derivative_blocks, joint_derivatives, virtual_imu
from pipeline.kinematics.robots import Robot
from pipeline.kinematics.types import ImuResult
from pipeline.rig.defaults import RigModelChoice, resolve_model
from pipeline.rig.params import RigParams
from pipeline.rig.precompensation import check_cutoff, peak_gain, precompensate
from pipeline.rig.reversal import from_params, reversal_error
from pipeline.rig.torques import CHUNK, TorqueAccumulator, TorqueResult, joint_torques
from pipeline.rig.tracking import TrackingModel, simulate_tracking


@dataclass(frozen=True, eq=False)
class SensorReadings:
    """What the sensor reads on the rig: [f, ω] in S as one read-only (M, 6) array, with the time base.

    The sensor's pose along the predicted motion is not kept (it is forward kinematics of ``actual``; nothing
    reads it, and its 12 columns cost 165 MB on an hour-long run), and one array serves both the CSV columns
    and the (M, 6) input of the metrics without a copy.
    """

    t: np.ndarray  # (M,) s, shared with the CLIK's time base
    readings: np.ndarray  # (M, 6) [f (m/s²), ω (rad/s)] in S

    @property
    def specific_force(self) -> np.ndarray:
        """(M, 3) m/s² in S (a view)."""
        return self.readings[:, :3]

    @property
    def angular_rate(self) -> np.ndarray:
        """(M, 3) rad/s in S (a view)."""
        return self.readings[:, 3:]

    @staticmethod
    def of(imu: ImuResult, t: np.ndarray) -> SensorReadings:
        readings = np.empty((imu.specific_force.shape[0], 6))
        readings[:, :3] = imu.specific_force
        readings[:, 3:] = imu.angular_rate
        return SensorReadings(t, _read_only(readings))


@dataclass(frozen=True, eq=False)
class RigPrediction:
    """Command, predicted actual motion, predicted IMU and torques of one run on the rig."""

    choice: RigModelChoice  # the model used (None = ideal rig), its name and source
    precompensated: bool
    precompensation_gain: float  # largest |C(f)| of the pre-compensator (1 when off)
    t: np.ndarray  # (M,) s
    command: np.ndarray  # (M, n) rad, sent to the robot
    command_joints: JointMetrics  # position margins, peak speed and acceleration of the command (CLIK fields unset)
    actual: np.ndarray  # (M, n) rad, predicted actual joint angles
    imu: SensorReadings  # what the sensor reads on the rig
    torques: TorqueResult

    @property
    def model(self) -> TrackingModel | None:
        return self.choice.model

    @property
    def reproduced(self) -> np.ndarray:
        """(M, 6) predicted on-rig [f, ω] in S (read-only, no copy)."""
        return self.imu.readings


def joint_limits_of(t: np.ndarray, command: np.ndarray, period: float, robot: Robot) -> JointMetrics:
    """Position margins, peak speed and acceleration of ``command`` (q̇, q̈ by central differences, one joint at a
    time: 1-D temporaries only); the CLIK fields (manipulability, tracking error) are the ideal run's and are
    filled in by the evaluation."""
    return joint_metrics_of(
        t, command, period, robot.q_min, robot.q_max, robot.v_max, robot.a_max, robot.joint_names, np.zeros(1),
        np.zeros((1, 3)), np.zeros(1), 0,
    )


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def predict_rig(
    robot: Robot,
    t: np.ndarray,
    q: np.ndarray,
    period: float,
    params: RigParams,
    ideal_imu: ImuResult | None = None,
    ideal_velocity: np.ndarray | None = None,
    ideal_acceleration: np.ndarray | None = None,
    keep_torque_series: bool = True,
) -> RigPrediction:
    """The rig's prediction for the ideal joint trajectory ``q`` (M, 6) at controller ``period``.

    With an ideal rig the command and the actual motion are ``q`` itself and the IMU is ``ideal_imu`` (computed
    when not given). ``keep_torque_series=False`` keeps the torque peaks only (:class:`TorqueAccumulator`).
    """
    choice = resolve_model(params, robot.spec.name, robot.model.nv)
    q = np.asarray(q, dtype=float)
    model = choice.model

    def limits_of(command: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> JointMetrics:
        # every limit is checked on the command actually sent; the CLIK fields (manipulability, tracking error)
        # are the ideal run's and are filled in by the evaluation
        return joint_metrics(
            t, command, velocity, acceleration, robot.q_min, robot.q_max, robot.v_max, robot.a_max,
            robot.joint_names, np.zeros(1), np.zeros((1, 3)), np.zeros(1), 0,
        )

    if model is None:
        if ideal_velocity is None or ideal_acceleration is None:
            ideal_velocity, ideal_acceleration = joint_derivatives(q, period)
        if ideal_imu is None:
            ideal_imu = virtual_imu(robot, t, q, period, ideal_velocity, ideal_acceleration)
        command = actual = q
        command_joints = limits_of(q, ideal_velocity, ideal_acceleration)
        imu = SensorReadings.of(ideal_imu, t)
        # the torque series are for display (the verdict and report.json use the float64 peaks): float32
        torques = joint_torques(robot, params.payload, t, q, ideal_velocity, ideal_acceleration,
                                series_dtype=np.float32)
        gain, precompensated = 1.0, False
    else:
        precompensated = params.precompensation
        if precompensated:
            check_cutoff(params.precompensation_cutoff, period)
            command = _read_only(precompensate(model, q, period, params.precompensation_cutoff))
            gain = peak_gain(model, period, params.precompensation_cutoff)
        else:
            command, gain = q, 1.0
        # one pair of derivative arrays at a time (an hour-long run: 170 MB each); a shorter run checks the command's
        # limits on a worker thread while this one simulates the tracking (NumPy's and scipy's loops leave the GIL)
        if q.shape[0] < SPLIT_TORQUE_SAMPLES[1]:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=1) as pool:
                checking = pool.submit(joint_limits_of, t, command, period, robot)
                actual = simulate_tracking(model, command, period)
                command_joints = checking.result()
        else:
            command_joints = joint_limits_of(t, command, period, robot)
            actual = simulate_tracking(model, command, period)
        reversal = from_params(params.reversal_error, params.reversal_frequency) \
            if params.model == "second_order" else None
        if reversal is not None:  # friction at velocity reversals (pipeline/rig/reversal.py)
            actual += reversal_error(reversal, actual, period)
        actual = _read_only(actual)
        imu, torques = _sensor_and_torques(robot, t, actual, period, params, keep_torque_series)
    return RigPrediction(
        choice=choice,
        precompensated=precompensated,
        precompensation_gain=gain,
        t=t,
        command=command,
        command_joints=command_joints,
        actual=actual,
        imu=imu,
        torques=torques,
    )


SPLIT_TORQUE_SAMPLES = (8_192, 1_000_000)
"""A block of at least the first many samples, of a run of fewer than the second, has its torques computed in two
halves on two threads (below, the threads cost more than they save; above, an hour-long run, the second worker's
malloc arena kept freed blocks beside the metrics' arrays: its peak RSS 1.44 → 1.50 GiB, traced under load)."""


def _sensor_and_torques(
    robot: Robot, t: np.ndarray, actual: np.ndarray, period: float, params: RigParams, keep_series: bool = True,
) -> tuple[SensorReadings, TorqueResult]:
    """Virtual IMU and torques of the predicted motion, block by block: q̇, q̈ by the central differences of
    :func:`joint_derivatives` on each block with two samples of overlap either side (identical to differencing
    the whole series), so an hour-long run never holds full-length derivative or sensor-pose arrays.
    The torque series are for display (the verdict and report.json use the float64 peaks): stored as float32."""
    from concurrent.futures import ThreadPoolExecutor

    samples = actual.shape[0]
    readings = np.empty((samples, 6))
    torques = TorqueAccumulator(robot, params.payload, samples, series_dtype=np.float32, keep_series=keep_series)

    def sense(block: slice, velocity: np.ndarray, acceleration: np.ndarray) -> None:
        imu = virtual_imu(robot, t[block], actual[block], period, velocity, acceleration)
        readings[block, :3] = imu.specific_force
        readings[block, 3:] = imu.angular_rate

    # the IMU of a block and the torques of its first half on two worker threads while this one computes the
    # torques of its second half: the compiled kernels release the GIL (virtual_imu_kernel, rnea_kernel; the RNEA
    # costs about three times the IMU), every sample's values are those of the serial loop and the halves are
    # recorded in time order (the same peaks and peak times)
    with ThreadPoolExecutor(max_workers=2) as pool:
        for block, velocity, acceleration in derivative_blocks(actual, period, CHUNK):
            sensing = pool.submit(sense, block, velocity, acceleration)
            rows = actual[block]
            split = rows.shape[0] >= SPLIT_TORQUE_SAMPLES[0] and samples < SPLIT_TORQUE_SAMPLES[1]
            half = rows.shape[0] // 2 if split else 0
            first = pool.submit(torques.compute, rows[:half], velocity[:half], acceleration[:half]) if half else None
            second = torques.compute(rows[half:], velocity[half:], acceleration[half:])
            if first is not None:
                torques.record(block.start, *first.result())
            torques.record(block.start + half, *second)
            sensing.result()
    return SensorReadings(t, _read_only(readings)), torques.result(t)
