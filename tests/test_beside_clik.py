"""Work moved beside the CLIK (pipeline/runner.py, issue 23): the metrics' reference side prepared once (on a worker
thread, kept between requests with the same scenario), the ideal IMU following the CLIK block by block, the
rig's latencies on the comparison's threads, the pre-compensation's joints on two threads and its responses
remembered. Each gives the numbers of the sequential path bit for bit; the oracles are that path (monkeypatched
back in), scipy's Welch/CSD and np.argmax over the whole series, and the threads are checked to really run."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
import pytest
from scipy import signal

import pipeline.runner as runner
from pipeline.evaluation.metrics import (
    CHANNELS,
    MetricsParams,
    compare_signals,
    prepare_reference,
    welch_many,
    welch_reference,
    welch_spectra,
)
from pipeline.files.params import ParameterSet
from pipeline.rig import precompensation
from pipeline.rig.evaluation import prepare_latency, rig_latencies
from pipeline.rig.tracking import TrackingModel
from pipeline.runner import StagedPipeline

RATE = 500.0


def _params(duration: float = 30.0, **changes: object) -> ParameterSet:
    params = ParameterSet()
    params = dataclasses.replace(params, scenario=dataclasses.replace(params.scenario, name="traction",
                                                                      sample_rate=1000.0, duration=duration))
    return dataclasses.replace(params, **changes)


def _signals(samples: int = 30_000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    t = np.arange(samples) / RATE
    reference = np.column_stack([np.sin(2 * np.pi * f * t) + 0.1 * rng.standard_normal(samples)
                                 for f in (0.3, 0.7, 1.1, 2.0, 3.5, 5.0)])
    ideal = reference + 0.01 * rng.standard_normal(reference.shape)
    late = np.roll(reference, 12, axis=0) * 0.97  # 24 ms late, 3 % low
    return reference, ideal, late


def test_welch_of_several_reproductions_equals_one_pair_at_a_time_and_scipy() -> None:
    reference, ideal, late = _signals()
    x, ys = reference[:, 2], (ideal[:, 2], late[:, 2])
    for prepared in (None, welch_reference(x, RATE, 2000, block=5)):  # 5 segments a block: several blocks
        frequency, p_xx, crossed = welch_many(x, ys, RATE, 2000, block=5, prepared=prepared)
        for y, (p_yy, p_xy) in zip(ys, crossed, strict=True):
            alone = welch_spectra(x, y, RATE, 2000, block=5)
            for mine, theirs in zip((frequency, p_xx, p_yy, p_xy), alone, strict=True):
                assert np.array_equal(mine, theirs)
            _, p_xy_scipy = signal.csd(x, y, fs=RATE, nperseg=2000)  # the independent oracle
            np.testing.assert_allclose(p_xy, p_xy_scipy, rtol=1e-9, atol=1e-15)
    _, p_xx_scipy = signal.welch(x, fs=RATE, nperseg=2000)
    np.testing.assert_allclose(p_xx, p_xx_scipy, rtol=1e-9, atol=1e-15)


def test_a_prepared_reference_gives_the_metrics_bit_for_bit_and_refuses_another_reference() -> None:
    reference, ideal, late = _signals()
    params = MetricsParams()
    prepared = prepare_reference(reference, RATE, params)
    shared = compare_signals(reference, (ideal, late), RATE, params, prepared)
    for (channels, spectra), (alone, alone_spectra) in zip(
            shared, compare_signals(reference, (ideal, late), RATE, params), strict=True):
        assert {k: dataclasses.asdict(v) for k, v in channels.items()} == {
            k: dataclasses.asdict(v) for k, v in alone.items()}
        for name in ("frequency", "gain", "phase", "coherence"):
            assert np.array_equal(getattr(spectra, name), getattr(alone_spectra, name))
    (same, _), = compare_signals(reference, (reference,), RATE, params, prepared)
    assert all(m.rms_error == 0.0 and m.correlation == pytest.approx(1.0) for m in same.values())  # by hand
    with pytest.raises(ValueError, match="prepare it again"):
        compare_signals(reference[:-10], (ideal[:-10],), RATE, params, prepared)
    with pytest.raises(ValueError, match="prepare it again"):
        compare_signals(reference, (ideal,), RATE, dataclasses.replace(params, band_hz=8.0), prepared)


def test_rig_latencies_with_the_prepared_reference_and_per_channel_equal_one_call() -> None:
    result = StagedPipeline().run(_params(20.0))
    prediction, reference = _prediction_of(result), result.reference
    ideal = np.hstack([result.imu.specific_force, result.imu.angular_rate])
    params = result.params.metrics
    plain = rig_latencies(prediction, reference, ideal, mode="accel", metrics_params=params)
    bands = prepare_reference(reference, RATE, params)
    prepared = rig_latencies(prediction, reference, ideal, mode="accel", metrics_params=params,
                             latency_reference=prepare_latency(reference, RATE, params, "accel"),
                             reference_bands={name: bands.channels[i].band for i, name in enumerate(CHANNELS)})
    assert prepared == plain and plain[0]["fx"] is not None and plain[0]["fz"] is None  # fx judged, fz not
    assert runner._merged_latencies([  # noqa: SLF001 - the runner's per-channel jobs
        rig_latencies(prediction, reference, ideal, mode="accel", metrics_params=params, names=(name,))
        for name in ("fx", "fy")]) == plain
    assert (result.rig.latency, result.rig.ideal_latency, result.rig.shape_error) == plain
    assert 0.0 < plain[0]["fx"] < 0.1  # the robot's default rig model is some tens of ms late


def _prediction_of(result: runner.Result) -> object:
    from pipeline.rig.prediction import predict_rig

    return predict_rig(result.robot, result.clik.t, result.clik.q, result.params.clik.period, result.params.rig)


def _sequential(monkeypatch: pytest.MonkeyPatch) -> None:
    """The runner without anything beside the CLIK: no follower, the reference prepared by the metrics stage."""
    monkeypatch.setattr(runner, "_ImuFollower", lambda *args, **kwargs: None)


def test_ideal_imu_follows_the_clik_on_another_thread_with_the_sequential_numbers(
        monkeypatch: pytest.MonkeyPatch) -> None:
    caller = threading.get_ident()
    blocks: list[tuple[int, int, float]] = []  # (thread, first sample, time)
    clik_done: list[float] = []
    imu_block, run_clik = runner._imu_block, runner.run_clik  # noqa: SLF001

    def recording_block(robot, t, q, period, block, *rest):  # noqa: ANN001, ANN002, ANN202
        blocks.append((threading.get_ident(), block.start, time.perf_counter()))
        return imu_block(robot, t, q, period, block, *rest)

    def timed_clik(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        result = run_clik(*args, **kwargs)
        clik_done.append(time.perf_counter())
        return result

    monkeypatch.setattr(runner, "_imu_block", recording_block)
    monkeypatch.setattr(runner, "run_clik", timed_clik)
    params = _params(30.0)  # 15 001 CLIK steps: four blocks of 4096
    beside = StagedPipeline().run(params)
    assert len(blocks) >= 3 and {thread for thread, _, _ in blocks} - {caller}  # on the follower's thread
    assert [start for _, start, _ in blocks] == sorted(start for _, start, _ in blocks)
    assert blocks[0][2] < clik_done[0]  # the first block was computed while the CLIK still ran
    one_shot_beside = runner.run(params=params)

    _sequential(monkeypatch)
    blocks.clear()
    alone = StagedPipeline().run(params)
    assert blocks and min(at for _, _, at in blocks) > clik_done[-1]  # the oracle: the IMU after the CLIK
    for a, b in ((beside, alone), (one_shot_beside, runner.run(params=params))):
        assert np.array_equal(a.imu.specific_force, b.imu.specific_force)
        assert np.array_equal(a.imu.angular_rate, b.imu.angular_rate)
        assert np.array_equal(a.imu.sensor_rotation, b.imu.sensor_rotation)
        assert a.imu.t is a.clik.t
        assert a.ideal_metrics.joints == b.ideal_metrics.joints  # the peaks found block by block
        assert a.ideal_metrics.channels == b.ideal_metrics.channels and a.metrics.verdict == b.metrics.verdict
        assert (a.rig.latency, a.rig.shape_error) == (b.rig.latency, b.rig.shape_error)


def test_block_peaks_are_the_whole_series_first_largest_and_refuse_nan() -> None:
    rng = np.random.default_rng(11)
    values = rng.normal(size=(1000, 3))
    values[700, 1] = values[200, 1] = 9.0  # a tie across blocks: the first wins
    values[350, 2] = -9.5  # |value|
    value, index = np.full(3, -1.0), np.zeros(3, dtype=int)
    for start in range(0, 1000, 128):
        assert runner._update_peaks(value, index, start, values[start:start + 128])  # noqa: SLF001
    whole = np.argmax(np.abs(values), axis=0)
    assert list(index) == list(whole) and index[1] == 200 and index[2] == 350
    assert list(value) == list(np.abs(values)[whole, range(3)])
    values[10, 0] = np.nan
    assert not runner._update_peaks(value, index, 0, values[:128])  # noqa: SLF001


def test_the_follower_falls_back_to_q_when_a_derivative_is_nan(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    update = runner._update_peaks  # noqa: SLF001

    def nan_once(value, index, start, block):  # noqa: ANN001, ANN202
        if not calls:
            calls.append("nan")
            return False
        return update(value, index, start, block)

    monkeypatch.setattr(runner, "_update_peaks", nan_once)
    params = _params(20.0)
    fallback = StagedPipeline().run(params)
    _sequential(monkeypatch)
    assert calls and fallback.ideal_metrics.joints == StagedPipeline().run(params).ideal_metrics.joints


def test_the_reference_side_is_kept_while_the_scenario_stays(monkeypatch: pytest.MonkeyPatch) -> None:
    prepared: list[int] = []
    prepare = runner._prepare_reference  # noqa: SLF001
    monkeypatch.setattr(runner, "_prepare_reference", lambda *args: (prepared.append(1), prepare(*args))[1])
    params = _params(20.0)
    washout = params.accel_washout
    cutoff = dataclasses.replace(params, accel_washout=dataclasses.replace(
        washout, translation_x=dataclasses.replace(washout.translation_x, cutoff_hz=0.6)))
    live = StagedPipeline()
    live.run(params)
    changed = live.run(cutoff)  # the workbench's cutoff change: the scenario and the metrics are the same
    assert len(prepared) == 1
    live.run(dataclasses.replace(cutoff, metrics=dataclasses.replace(cutoff.metrics, band_hz=8.0)))
    assert len(prepared) == 2  # the metrics changed: prepared again
    fresh = StagedPipeline().run(cutoff)
    assert changed.ideal_metrics.channels == fresh.ideal_metrics.channels
    assert changed.metrics.verdict == fresh.metrics.verdict


def _one_joint_response(model: TrackingModel, joint: int, frequency: np.ndarray, period: float,
                        cutoff_hz: float) -> np.ndarray:
    """C(θ) of one joint written out from its definition (``discrete_response`` and the taper), as the per-joint
    compensator response was computed before the joints shared their common parts."""
    theta = 2.0 * np.pi * frequency * period
    whole, partial = precompensation.discrete_response(model, joint, period, theta)
    weight = precompensation.taper(frequency, cutoff_hz)
    inverse = np.zeros_like(partial)
    inside = weight > 0.0
    inverse[inside] = weight[inside] / partial[inside]
    return np.exp(1j * theta * whole) * (inverse + 1.0 - weight)


def test_precompensation_threads_and_remembered_responses_give_the_same_command(
        monkeypatch: pytest.MonkeyPatch) -> None:
    model = TrackingModel(0.012, (9.0, 10.0, 11.0, 12.0, 13.0, 14.0), (0.6, 0.65, 0.7, 0.7, 0.75, 0.8))
    rng = np.random.default_rng(5)
    ideal = np.cumsum(rng.normal(scale=1e-4, size=(6000, 6)), axis=0)
    precompensation._RESPONSES.clear()  # noqa: SLF001
    threaded = precompensation.precompensate(model, ideal, 0.002, 15.0)
    (kept_responses,) = precompensation._RESPONSES.values()  # noqa: SLF001 - one entry: every joint's
    assert len(kept_responses[1]) == 6
    again = precompensation.precompensate(model, ideal, 0.002, 15.0)  # from the remembered responses
    monkeypatch.setattr(precompensation, "SHAPE_THREADED_SAMPLES", 0)
    monkeypatch.setattr(precompensation, "REMEMBERED_BINS", 0)
    serial = precompensation.precompensate(model, ideal, 0.002, 15.0)
    assert np.array_equal(threaded, serial) and np.array_equal(again, serial)
    frequency = np.fft.rfftfreq(4096, 0.002)
    kept = precompensation._remembered_response(model, 2, frequency, 0.002, 15.0)  # noqa: SLF001
    assert np.array_equal(kept, precompensation.compensator_response(model, 2, frequency, 0.002, 15.0))
    for delay in (0.0, 0.004, 0.086, 0.0113):  # none, whole periods (0.086 / 0.002 = 42.99999999999999), a part
        other = dataclasses.replace(model, delay=delay)
        for j, response in enumerate(precompensation.compensator_responses(other, frequency, 0.002, 15.0)):
            assert np.array_equal(response, _one_joint_response(other, j, frequency, 0.002, 15.0))
    assert precompensation.peak_gain(model, 0.002, 15.0) == max(
        float(np.max(np.abs(precompensation.compensator_response(model, j, np.linspace(0, 250, 4001), 0.002, 15.0))))
        for j in range(6))


def test_a_long_run_keeps_its_stages_one_at_a_time_with_the_same_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    """From LONG_RUN_SAMPLES (here lowered) nothing runs beside the CLIK and the latencies come after the
    comparison (the hour's memory budget): the same numbers as the short run's path."""
    params = _params(12.0)
    short = runner.run(params=params)
    monkeypatch.setattr(runner, "LONG_RUN_SAMPLES", 1_000)
    monkeypatch.setattr(runner, "_ImuFollower", lambda *args, **kwargs: pytest.fail("no follower on a long run"))
    monkeypatch.setattr(runner, "_prepare_reference", lambda *args: pytest.fail("no prepared reference"))
    long = runner.run(params=params)
    assert np.array_equal(long.imu.specific_force, short.imu.specific_force)
    assert long.ideal_metrics.channels == short.ideal_metrics.channels and long.ideal_metrics.joints == \
        short.ideal_metrics.joints
    assert (long.rig.latency, long.rig.ideal_latency, long.rig.shape_error) == (
        short.rig.latency, short.rig.ideal_latency, short.rig.shape_error)
    assert long.metrics.verdict == short.metrics.verdict
