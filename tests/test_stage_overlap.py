"""The ideal IMU stage beside the rig stage (pipeline/runner.py, issue 23): the same results as the two stages one
after the other, the IMU really on another thread, every progress report from the caller's thread and in STAGES
order; and the rig's torques in two halves on two threads equal to one pass."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np

import pipeline.runner as runner
from pipeline.files.params import ParameterSet
from pipeline.kinematics.robots import load_robot
from pipeline.rig.params import PayloadParams
from pipeline.rig.torques import TorqueAccumulator
from pipeline.runner import STAGES, StagedPipeline


def _params() -> ParameterSet:
    params = ParameterSet()
    return dataclasses.replace(params, scenario=dataclasses.replace(params.scenario, name="traction",
                                                                     sample_rate=1000.0, duration=12.0))


def _one_after_the_other(self, beside, main, timings):  # noqa: ANN001, ANN202 - the sequential oracle
    return self._stage(*beside, timings), self._stage(*main, timings)


def test_imu_beside_the_rig_gives_the_sequential_results_with_ordered_progress(monkeypatch) -> None:  # noqa: ANN001
    caller = threading.get_ident()
    imu_threads: list[int] = []
    compact = runner._imu_block  # each block of the ideal IMU (behind the CLIK, or beside the rig)

    def recording(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        imu_threads.append(threading.get_ident())
        return compact(*args, **kwargs)

    monkeypatch.setattr(runner, "_imu_block", recording)
    reports: list[tuple[str, float, int]] = []
    together = StagedPipeline().run(_params(), progress=lambda stage, fraction: reports.append(
        (stage, fraction, threading.get_ident())))
    assert imu_threads and imu_threads[0] != caller  # the IMU ran beside, not on the caller's thread
    assert {thread for _, _, thread in reports} == {caller}
    steps = [(STAGES.index(stage), fraction) for stage, fraction, _ in reports if fraction in (0.0, 1.0)]
    assert steps == sorted(steps)  # STAGES order, each stage started before it ends: a progress bar never goes back
    assert {(STAGES.index("imu"), 1.0), (STAGES.index("rig"), 0.0)} <= set(steps)
    assert list(together.timings) == [stage for stage in STAGES if stage in together.timings]

    monkeypatch.setattr(StagedPipeline, "_stages_together", _one_after_the_other)
    alone = StagedPipeline().run(_params())
    assert np.array_equal(together.imu.specific_force, alone.imu.specific_force)
    assert np.array_equal(together.rig.imu.readings, alone.rig.imu.readings)
    assert together.rig.torques.peak == alone.rig.torques.peak
    assert together.metrics.verdict == alone.metrics.verdict
    assert together.ideal_metrics.channels == alone.ideal_metrics.channels


def test_torques_in_halves_recorded_in_order_equal_one_pass() -> None:
    robot = load_robot("smart_six")
    rng = np.random.default_rng(7)
    samples = 3000
    q = robot.neutral_q + np.cumsum(rng.normal(scale=1e-3, size=(samples, 6)), axis=0)
    velocity, acceleration = rng.normal(size=(samples, 6)), rng.normal(scale=5.0, size=(samples, 6))
    q[2000] = q[1000]  # the same sample twice: equal peaks, the first must win in both
    velocity[2000], acceleration[2000] = velocity[1000], acceleration[1000]
    t = np.arange(samples) * 0.002
    whole = TorqueAccumulator(robot, PayloadParams(), samples)
    whole.add(0, q, velocity, acceleration)
    halves = TorqueAccumulator(robot, PayloadParams(), samples)
    first = halves.compute(q[:1500], velocity[:1500], acceleration[:1500])
    second = halves.compute(q[1500:], velocity[1500:], acceleration[1500:])
    halves.record(0, *first)
    halves.record(1500, *second)
    a, b = whole.result(t), halves.result(t)
    assert np.array_equal(a.torque, b.torque) and np.array_equal(a.payload_torque, b.payload_torque)
    assert (a.peak, a.peak_time, a.payload_peak, a.payload_peak_time) == (b.peak, b.peak_time, b.payload_peak,
                                                                         b.payload_peak_time)
