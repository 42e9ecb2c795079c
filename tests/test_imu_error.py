"""``iterate --imu``: the IMU error mapped back to the joints (pipeline/rig/learning/imu_error.py, issue 18 item 1).

Oracle: the flange IMU of two joint trajectories is computed here by central finite differences of forward
kinematics (pinocchio placements only, not the project's virtual IMU); the joint change recovered from the
difference of the two IMUs must be the joint difference that made it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pipeline.kinematics.robots import load_robot
from pipeline.rig.learning.imu_error import CROSSOVER_HZ, imu_joint_error, task_error_to_joints
from pipeline.sensor.recording import Recording

PERIOD = 0.002
GRAVITY = np.array([0.0, 0.0, -9.81])


def fd_imu(robot, q: np.ndarray) -> np.ndarray:  # noqa: ANN001
    """(N, 6) [f, ω] in sensor axes by central differences of the sensor placement (ends: copies)."""
    data = robot.new_data()
    positions, rotations = [], []
    for qk in q:
        pin.framesForwardKinematics(robot.model, data, qk)
        placement = data.oMf[robot.sensor_frame_id]
        positions.append(placement.translation.copy())
        rotations.append(placement.rotation.copy())
    p, r = np.array(positions), np.array(rotations)
    out = np.zeros((q.shape[0], 6))
    for k in range(1, q.shape[0] - 1):
        accel = (p[k + 1] - 2 * p[k] + p[k - 1]) / PERIOD**2
        out[k, :3] = r[k].T @ (accel - GRAVITY)
        out[k, 3:] = pin.log3(r[k - 1].T @ r[k + 1]) / (2 * PERIOD)  # body-frame rate
    out[0], out[-1] = out[1], out[-2]
    return out


def trajectories(robot, seconds: float = 20.0):  # noqa: ANN001, ANN201
    """An ideal motion about the neutral pose and a measured one off it by ~1 mrad per joint, 1.7–6.1 Hz (above
    the translation crossover, 0.5 Hz, where the IMU's part is whole)."""
    t = np.arange(0.0, seconds, PERIOD)
    n = len(robot.neutral_q)
    phases = np.linspace(0.0, 2.5, n)
    ideal = np.asarray(robot.neutral_q) + 0.05 * np.sin(2 * np.pi * 0.3 * t[:, None] + phases)
    frequencies = np.array([1.7, 2.3, 3.1, 4.0, 5.2, 6.1])[:n]
    offset = 1e-3 * np.sin(2 * np.pi * frequencies * t[:, None] + phases)
    return t, ideal, ideal + offset


def inner(x: np.ndarray) -> np.ndarray:
    """Away from the filters' ends (3 s each side)."""
    cut = int(3.0 / PERIOD)
    return x[cut:-cut]


def relative_rms(error: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(np.mean(error**2)) / np.sqrt(np.mean(truth**2)))


@pytest.mark.parametrize("robot_name", ["smart_six", "ur10"])
def test_accel_mode_recovers_the_joint_difference_from_the_imu_difference(robot_name: str) -> None:
    robot = load_robot(robot_name)
    t, ideal, measured = trajectories(robot)
    reference, recorded = fd_imu(robot, ideal), fd_imu(robot, measured)
    change = task_error_to_joints(robot, measured, reference - recorded, recorded, PERIOD, "accel")
    truth = ideal - measured
    ours = relative_rms(inner(change - truth), inner(truth))
    assert ours < 0.03
    # the tilt term (δθ × f) is needed: without it the recovered change is several times further off
    no_tilt = recorded.copy()
    no_tilt[:, :3] = 0.0
    wrong = task_error_to_joints(robot, measured, reference - recorded, no_tilt, PERIOD, "accel")
    assert relative_rms(inner(wrong - truth), inner(truth)) > 3 * ours


def test_gyro_mode_recovers_the_attitude_change_with_the_position_left_free() -> None:
    robot = load_robot("smart_six")
    t, ideal, measured = trajectories(robot)
    reference, recorded = fd_imu(robot, ideal), fd_imu(robot, measured)
    change = task_error_to_joints(robot, measured, reference - recorded, recorded, PERIOD, "gyro")
    truth = ideal - measured
    data = robot.new_data()
    angular = np.array([pin.computeFrameJacobian(robot.model, data, qk, robot.sensor_frame_id,
                                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[3:] for qk in measured])
    got = np.einsum("kij,kj->ki", angular, change)
    want = np.einsum("kij,kj->ki", angular, truth)
    assert relative_rms(inner(got - want), inner(want)) < 0.05
    # minimum norm: no larger than the true change, which also moves the position
    assert np.sqrt(np.mean(inner(change) ** 2)) <= np.sqrt(np.mean(inner(truth) ** 2)) * 1.01


def test_a_recording_on_its_own_clock_is_aligned_and_blended_with_the_encoders_below_the_crossover() -> None:
    robot = load_robot("smart_six")
    t, ideal, measured = trajectories(robot, seconds=20.0)
    reference = fd_imu(robot, ideal)
    # the arm's true joints differ from the encoders by a flange deflection the encoders cannot see
    deflection = np.zeros_like(measured)
    deflection[:, 2] = 0.5e-3 * np.sin(2 * np.pi * 2.0 * t)
    recorded = fd_imu(robot, measured + deflection)
    start = 1.234  # the recording starts at run time 1.234 s, on a 400 Hz clock of its own
    tau = np.arange(0.0, t[-1] - start, 1 / 400)
    values = np.column_stack([np.interp(tau + start, t, recorded[:, c]) for c in range(6)])
    recording = Recording(tau, values[:, :3], values[:, 3:], 400.0, "reference.csv", "csv")
    with pytest.raises(Exception, match="covers"):  # 1.234 s of 20 s uncovered is fine, most of the run is not
        short = Recording(tau[:2000], values[:2000, :3], values[:2000, 3:], 400.0, "short.csv", "csv")
        imu_joint_error(robot, t, PERIOD, measured, ideal, reference, short, "accel")
    measured_imu = fd_imu(robot, measured)  # what the encoders say the IMU felt: the recording is aligned to it
    result = imu_joint_error(robot, t, PERIOD, measured, ideal, reference, recording, "accel", measured_imu)
    assert abs(result.offset - start) < 0.5 * PERIOD
    assert result.uncovered == pytest.approx(start / PERIOD + 1, abs=2)
    covered = t > start + 3.0
    truth = ideal - (measured + deflection)  # what the IMU says: the encoders' error and the deflection
    inside = covered & (t < t[-1] - 3.0)
    joint3 = relative_rms((result.error - truth)[inside, 2], truth[inside, 2])
    encoders3 = relative_rms(((ideal - measured) - truth)[inside, 2], truth[inside, 2])  # the encoders miss it
    # measured: 0.23 against the encoders' 0.46 on joint 3, 0.13 over all joints (a linearisation, not exact)
    assert joint3 < 0.3 and encoders3 > 0.4
    assert relative_rms((result.error - truth)[inside], truth[inside]) < 0.15
    # below the crossover the encoders' error is what is learned: a slow encoder error passes through whole
    slow = measured.copy()
    slow[:, 0] += 2e-3 * np.sin(2 * np.pi * 0.02 * t)
    blended = imu_joint_error(robot, t, PERIOD, slow, ideal, reference, recording, "accel", measured_imu)
    passed = (blended.error - result.error)[inside, 0]
    expected = -2e-3 * np.sin(2 * np.pi * 0.02 * t[inside])  # the low-pass at 0.02 Hz: 0.998 for a 0.1 Hz crossover
    assert relative_rms(passed - expected, expected) < 0.1 and CROSSOVER_HZ == 0.1


def test_iterate_learns_from_the_twins_imu_about_what_it_learns_from_its_encoders(tmp_path) -> None:  # noqa: ANN001
    """The rigid twin's flange IMU (eq. 15–16 on its true joints) says what its encoders say: ``workbench iterate
    --imu`` on the twin's own IMU file must learn about the same update as from the joint log alone, and record
    that it learned from the recording."""
    import json

    from app.cli import main
    from pipeline.programs.rundir import load_run
    from pipeline.rig.twin import play, twin_params
    from pipeline.rig.twin.files import write_twin_outputs

    params = tmp_path / "params.json"
    params.write_text(json.dumps({"scenario": {"duration": 12.0}}))
    run_dir = tmp_path / "it0"
    assert main(["run", "--scenario", "braking", "--robot", "smart_six", "--params", str(params), "--out",
                 str(run_dir), "--quiet"]) == 0
    run = load_run(run_dir)
    log = play(twin_params("smart_six", "harder", seed=7), run.t, np.asarray(run.command))
    paths = write_twin_outputs(log, tmp_path / "log.csv", "it0")  # log.csv and log.imu.csv (the sensor format)
    common = ["iterate", "--run", str(run_dir), "--measured", str(paths["joints"]), "--offset", "0", "--quiet"]
    assert main([*common, "--out", str(tmp_path / "encoders")]) == 0
    assert main([*common, "--imu", str(paths["imu"]), "--out", str(tmp_path / "imu")]) == 0
    reports = {k: json.loads((tmp_path / k / "report.json").read_text()) for k in ("encoders", "imu")}
    entry = reports["imu"]["loop"]["iterations"][-1]["error_signal"]
    assert reports["encoders"]["loop"]["iterations"][-1]["error_signal"] == "encoders"
    assert entry["from"] == "imu recording" and entry["source"].endswith("log.imu.csv")
    assert abs(entry["offset_s"]) < 0.5 * run.period and entry["uncovered_samples"] <= 2
    played = np.asarray(run.command)
    step_imu, step_enc = (np.asarray(load_run(tmp_path / k).command) - played for k in ("imu", "encoders"))
    inner_ = slice(int(3.0 / run.period), -int(3.0 / run.period))
    assert relative_rms((step_imu - step_enc)[inner_], step_enc[inner_]) < 0.3
