"""The memory-lean forms of the stages (issue 23) give the values of the whole-array forms they replace:
derivatives block by block, joint limits joint by joint, the ideal IMU block by block."""

from __future__ import annotations

import numpy as np

from pipeline.evaluation.metrics import joint_metrics, joint_metrics_of
from pipeline.kinematics.imu import derivative_blocks, joint_derivatives, virtual_imu
from pipeline.kinematics.robots import load_robot


def _trajectory(samples: int, seed: int = 5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(samples) * 0.002
    smooth = 0.3 * np.sin(np.outer(t, rng.uniform(0.5, 3.0, 6)) + rng.uniform(0, 6, 6))
    return smooth + rng.normal(0, 1e-4, (samples, 6))


def test_derivative_blocks_equal_differencing_the_whole_series() -> None:
    q = _trajectory(101)
    velocity, acceleration = joint_derivatives(q, 0.002)
    for block in (1, 2, 3, 7, 100, 101, 500):
        pieces = list(derivative_blocks(q, 0.002, block))
        assert [piece[0].start for piece in pieces] == list(range(0, 101, block))
        assert np.array_equal(np.concatenate([v for _, v, _ in pieces]), velocity)
        assert np.array_equal(np.concatenate([a for _, _, a in pieces]), acceleration)


def test_joint_metrics_joint_by_joint_equal_the_whole_array_form() -> None:
    robot = load_robot("smart_six")
    q = robot.neutral_q + _trajectory(2000)
    t = np.arange(q.shape[0]) * 0.002
    args = (robot.q_min, robot.q_max, robot.v_max, robot.a_max, robot.joint_names, np.ones(1), np.zeros((1, 3)),
            np.zeros(1), 0)
    assert joint_metrics_of(t, q, 0.002, *args) == joint_metrics(t, q, *joint_derivatives(q, 0.002), *args)


def test_ideal_imu_in_blocks_equals_one_call(monkeypatch) -> None:  # noqa: ANN001 - pytest fixture
    """The runner's compact ideal IMU with 64-sample blocks: the readings of one call on the whole run, the pose
    in float32."""
    import pipeline.runner as runner

    robot = load_robot("smart_six")
    q = robot.neutral_q + _trajectory(300)
    t = np.arange(q.shape[0]) * 0.002
    whole = virtual_imu(robot, t, q, 0.002)
    monkeypatch.setattr(runner, "IMU_BLOCK", 64)
    imu, readings = runner._compact_imu(robot, t, q, 0.002)
    assert np.array_equal(readings, np.hstack([whole.specific_force, whole.angular_rate]))
    assert np.array_equal(imu.sensor_rotation, whole.sensor_rotation.astype(np.float32))
    assert np.array_equal(imu.sensor_position, whole.sensor_position.astype(np.float32))
    assert imu.t is t and not readings.flags.writeable


def test_torque_peaks_without_the_series_equal_the_peaks_with_them() -> None:
    from pipeline.rig.params import RigParams
    from pipeline.rig.torques import TorqueAccumulator

    robot = load_robot("smart_six")
    q = robot.neutral_q + _trajectory(500)
    t = np.arange(q.shape[0]) * 0.002
    results = []
    for keep in (True, False):
        accumulator = TorqueAccumulator(robot, RigParams().payload, q.shape[0], np.float32, keep_series=keep)
        for block, velocity, acceleration in derivative_blocks(q, 0.002, 128):
            accumulator.add(block.start, q[block], velocity, acceleration)
        results.append(accumulator.result(t))
    kept, peaks_only = results
    assert kept.to_dict() == peaks_only.to_dict() and kept.torque.shape == (500, 6)
    assert peaks_only.torque.shape == (0, 6) and peaks_only.payload_torque.shape == (0, 6)
    np.testing.assert_allclose(np.max(np.abs(kept.torque), axis=0), kept.peak, rtol=1e-6)  # float32 series


def _short_params():  # noqa: ANN202 - a ParameterSet
    import dataclasses

    from pipeline.files.params import ParameterSet

    params = ParameterSet()
    return dataclasses.replace(params, scenario=dataclasses.replace(params.scenario, name="traction", duration=12.0,
                                                                    sample_rate=1000.0))


def test_export_only_run_writes_what_the_full_run_writes() -> None:
    """``StagedPipeline(retain=False, keep_display=False)`` (``workbench run``) drops the display-only arrays and
    frees the scenario's own f, ω copies: the tables and the report are those of the run that keeps everything
    (the workbench's ``retain=True``), to the byte."""
    from pipeline.files.export import imu_csv, joints_csv, report_dict
    from pipeline.runner import StagedPipeline

    params = _short_params()
    full = StagedPipeline().run(params)
    lean = StagedPipeline(retain=False, keep_display=False).run(params)
    assert joints_csv(lean) == joints_csv(full)
    assert imu_csv(lean) == imu_csv(full)
    full_report, lean_report = report_dict(full), report_dict(lean)
    for report in (full_report, lean_report):
        report.pop("timings_s")
    assert lean_report == full_report
    samples = full.clik.t.shape[0]
    assert full.motion.position.shape == (samples, 3) and full.imu.sensor_rotation.shape == (samples, 3, 3)
    assert lean.motion.position.shape == (0, 3) and lean.motion.rotation.shape == (0, 3, 3)
    assert lean.imu.sensor_position.shape == (0, 3) and lean.clik.position_error.shape == (0, 3)
    assert np.array_equal(lean.motion.euler, full.motion.euler) and lean.motion.euler.dtype == np.float64
    # one copy of the scenario's readings: its f and ω are views of the metrics' reference
    assert np.shares_memory(lean.scenario.specific_force, lean.reference)
    assert np.shares_memory(lean.scenario.angular_rate, lean.reference)
    assert lean.scenario.digest() == full.scenario.digest()


def test_one_shot_run_keeps_the_display_motion_in_float32() -> None:
    """``retain=False`` alone keeps the display-only motion, as float32 (it used to be converted back to float64
    by MotionReference, doubling it instead of halving it)."""
    from pipeline.runner import StagedPipeline

    params = _short_params()
    full = StagedPipeline().run(params)
    one_shot = StagedPipeline(retain=False).run(params)
    for name in ("position", "velocity", "acceleration", "rotation", "angular_velocity"):
        kept = getattr(one_shot.motion, name)
        assert kept.dtype == np.float32 and not kept.flags.writeable
        assert np.array_equal(kept, getattr(full.motion, name).astype(np.float32))
    assert one_shot.clik.position_error.dtype == np.float32


def test_free_heap_memory_is_given_back() -> None:
    """On glibc, :func:`pipeline.memory.release_free_memory` returns freed heap pages: the resident size falls
    after 200 MB of small blocks (below the mmap threshold) are freed (an independent reading: /proc)."""
    import sys

    from pipeline.memory import release_free_memory

    def resident_mib() -> float:
        with open("/proc/self/status") as status:
            return next(int(line.split()[1]) for line in status if line.startswith("VmRSS")) / 1024

    if not sys.platform.startswith("linux"):
        assert release_free_memory() in (True, False)
        return
    blocks = [np.ones(8192) for _ in range(3200)]  # 64 KiB each: from the heap, not mmap
    keep = np.ones(8192)  # allocated last: sits above the freed blocks, so only a trim (not the top) returns them
    before = resident_mib()
    del blocks
    assert release_free_memory()
    assert resident_mib() < before - 100, "the freed 200 MB stayed resident"
    del keep
