"""``pipeline.run(scenario, params) -> Result``: every stage, in order, with its output kept.

:class:`StagedPipeline` remembers the last output of each stage with the inputs it was computed from, so a
change of one parameter recomputes only the stages downstream of it (a filter change does not reload the
robot; a threshold change only re-judges the metrics). ``run`` uses a fresh one.

On the two cores, a short run (below :data:`LONG_RUN_SAMPLES`) fills the one the compiled CLIK leaves idle: the
metrics' reference side (:func:`~pipeline.evaluation.metrics.prepare_reference`, the latency spectra) is prepared
on a worker thread from the resampling on, and kept while the scenario stays; the ideal IMU and its joint metrics
follow the CLIK block by block (:class:`_ImuFollower`), so the ``imu`` timing is the wait for its last block.
Every number is the one the stages give one after the other (tests/test_beside_clik.py). An hour-long run keeps
its stages one at a time (its memory budget).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.evaluation.metrics import (
    CHANNELS,
    COMPARE_THREADS,
    MODE_CHANNELS,
    JointMetrics,
    LimitSources,
    MetricsResult,
    PreparedReference,
    Spectra,
    VerticalReproduction,
    compare_signals,
    joint_metrics_from_peaks,
    joint_metrics_of,
    prepare_reference,
    segment_note,
    verdict,
)
from pipeline.evaluation.vertical import vertical_reproduction
from pipeline.files.params import ParameterSet, check_against_sample_rate, check_run_length
from pipeline.kinematics.clik import ClikResult, motion_task, run_clik
from pipeline.kinematics.imu import derivative_blocks, joint_derivatives, virtual_imu
from pipeline.kinematics.limit_policy import limit_policy
from pipeline.kinematics.robots import Robot, load_robot
from pipeline.kinematics.room import room_to_move, with_neutral_pose
from pipeline.kinematics.types import ImuResult
from pipeline.memory import release_free_memory
from pipeline.rig.defaults import resolve_model
from pipeline.rig.evaluation import LatencyReference, RigResult, evaluate_rig, prepare_latency, rig_latencies
from pipeline.rig.prediction import RigPrediction, predict_rig
from pipeline.scenario.runs import Scenario, make_scenario
from pipeline.washout.modes import MotionReference, accel_washout, gyro_washout

StageProgress = Callable[[str, float], None]
"""progress(stage, fraction in [0, 1])."""

STAGES = ("scenario", "resample", "washout", "robot", "room", "clik", "imu", "rig", "metrics", "sensor")


@dataclass(frozen=True, eq=False)
class Result:
    """Immutable record of one run: the inputs and every stage's output."""

    params: ParameterSet
    scenario: Scenario
    motion: MotionReference
    robot: Robot
    clik: ClikResult
    imu: ImuResult
    reference: np.ndarray  # (M,6) reference [f, ω] on the controller grid
    metrics: MetricsResult  # the verdict that counts: on the rig (result.rig) unless rig.model is "ideal"
    timings: dict[str, float] = field(default_factory=dict)  # s per stage (0 when reused from cache)
    room: Any = None  # pipeline.kinematics.room.RoomReport when the run was asked for it (on_room), else None
    rig: RigResult | None = None  # command, predicted actual motion and IMU, torques, on-rig and ideal metrics
    ideal_metrics: MetricsResult | None = None  # the arm moving exactly as commanded (shown beside)
    sensor: np.ndarray | None = None  # (M,6) virtual sensor output [f, ω] (sensor axes), when params.sensor is on

    def target_pose(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Desired sensor position (m, A) and attitude R_S^A at controller step ``k`` (the CLIK task reference,
        rebuilt from the washout motion and the neutral pose rather than stored twice)."""
        neutral = self.robot.sensor_placement(self.robot.neutral_q)
        return self.motion.position[k] + neutral.translation, self.motion.rotation[k] @ neutral.rotation

    @property
    def joint_velocity(self) -> np.ndarray:
        """(M,6) rad/s, central differences of q (recomputed on access, not stored: 86 MB on an hour-long run)."""
        return joint_derivatives(self.clik.q, self.params.clik.period)[0]

    @property
    def joint_acceleration(self) -> np.ndarray:
        """(M,6) rad/s², second differences of q (recomputed on access, not stored)."""
        return joint_derivatives(self.clik.q, self.params.clik.period)[1]

    @property
    def reproduced(self) -> np.ndarray:
        """(M,6) reproduced [f, ω] in S."""
        return np.hstack([self.imu.specific_force, self.imu.angular_rate])


def motion_warnings(motion: MotionReference, params: ParameterSet) -> list[str]:
    """Plain-words notes when a washout limit shaped the motion (the error then shows in the metrics)."""
    notes: list[str] = []
    if motion.mode != "accel":
        return notes
    washout = params.accel_washout
    tilt = np.abs(motion.euler[:, :2])
    if washout.tilt_angle_limit is not None:
        held = np.flatnonzero(tilt.max(axis=1) >= washout.tilt_angle_limit * (1.0 - 1e-9))
        if held.size:
            notes.append(
                f"tilt held at its {np.degrees(washout.tilt_angle_limit):.1f}° limit from {motion.t[held[0]]:.2f} s "
                f"({held.size * float(motion.t[1] - motion.t[0]):.1f} s in all): the sustained specific force needs "
                "more tilt; raise accel_washout.tilt_angle_limit or accept the error"
            )
    if washout.tilt_rate_limit is not None:
        rate = np.abs(np.diff(motion.euler[:, :2], axis=0)).max(axis=1) / float(motion.t[1] - motion.t[0])
        held = np.flatnonzero(rate >= washout.tilt_rate_limit * (1.0 - 1e-6))
        if held.size:
            notes.append(
                f"tilt rate held at its {np.degrees(washout.tilt_rate_limit):.1f}°/s limit from "
                f"{motion.t[held[0]]:.2f} s: tilt lags the low-frequency specific force"
            )
    return notes


def robot_limit_sources(robot: Robot, strict: bool = False) -> LimitSources:
    """Where ``robot``'s joint limits come from and which are hard (its limit policy), for the verdict."""
    spec = robot.spec
    policy = limit_policy(robot, strict)
    if spec.acceleration_limits_published:
        return LimitSources(True, f"{spec.title}: manufacturer figures", policy=policy)
    return LimitSources(False, f"{spec.title}: {spec.acceleration_limit_source}", policy=policy)


def scenario_from_params(params: ParameterSet) -> Scenario:
    """The built-in run or CSV file named by ``params.scenario``."""
    spec = params.scenario
    if spec.name.lower().endswith(".csv"):
        from pipeline.scenario.csvio import load_csv

        if spec.mounting != "carbody":
            from pipeline.errors import InputError

            raise InputError(f"scenario.mounting={spec.mounting!r} applies to the built-in library runs only; a CSV "
                             "recording already is what its sensor saw: use mounting 'carbody'")

        return load_csv(spec.name, resample=spec.resample)
    return make_scenario(spec.name, sample_rate=spec.sample_rate, seed=spec.seed, duration=spec.duration,
                         mounting=spec.mounting)


def controller_rate_scenario(scenario: Scenario, params: ParameterSet) -> Scenario:
    """The scenario on the controller grid (anti-aliased polyphase resampling), or itself if already there.

    The washout, the CLIK and the comparison then share one time base: nothing above the controller's Nyquist
    frequency can be reproduced anyway, a 1 kHz recording costs half the memory after this point, and the
    task reference needs no interpolation.
    """
    rate = 1.0 / params.clik.period
    if abs(scenario.sample_rate - rate) <= 1e-9 * rate:
        return scenario
    from pipeline.scenario.runs import resample

    return resample(scenario, rate)


def _with_shared_readings(scenario: Scenario) -> tuple[Scenario, np.ndarray]:
    """``scenario`` with f and ω as views of one read-only (N, 6) array [f, ω], and that array: on the controller
    grid it is the metrics' reference as it stands (:func:`reference_on_grid`), held once instead of twice (86 MB
    on an hour-long run)."""
    import dataclasses

    readings = np.empty((scenario.n, 6))
    readings[:, :3] = scenario.specific_force
    readings[:, 3:] = scenario.angular_rate
    readings.flags.writeable = False
    shared = dataclasses.replace(scenario, specific_force=readings[:, :3], angular_rate=readings[:, 3:])
    return shared, readings


def _scenario_on_readings(scenario: Scenario, readings: np.ndarray) -> Scenario:
    """``scenario`` (from :func:`_with_shared_readings`) once the washout has read it, as a one-shot run keeps it:
    f and ω become the column views of ``readings`` they hold the values of, and the scenario's own contiguous
    copies (``Scenario`` stores C-contiguous arrays for the washout's compiled filters; 82 MB on an hour-long
    run) are freed. Nothing downstream filters them: the metrics' reference is ``readings`` itself and the
    digest and odometry truth read them in blocks."""
    import copy

    if scenario.n != readings.shape[0]:
        return scenario
    shared = copy.copy(scenario)  # a shallow copy; not through __post_init__, which would make them contiguous
    object.__setattr__(shared, "specific_force", readings[:, :3])
    object.__setattr__(shared, "angular_rate", readings[:, 3:])
    return shared


def reference_on_grid(scenario: Scenario, t: np.ndarray, band_hz: float,
                      readings: np.ndarray | None = None) -> np.ndarray:
    """Scenario [f, ω] anti-alias filtered (zero phase, at the larger of 2× band and 0.4× target rate) and
    interpolated onto the controller grid ``t``. ``readings``: the scenario's [f, ω] as one (N, 6) array, when
    the caller has it (:func:`_with_shared_readings`): returned itself when the scenario is on the grid."""
    on_grid = scenario.n == t.shape[0] and np.allclose(scenario.t, t, atol=1e-9)
    if on_grid and readings is not None:
        return readings
    values = np.hstack([scenario.specific_force, scenario.angular_rate])
    target_rate = 1.0 / float(t[1] - t[0])
    if on_grid:
        return values
    if scenario.sample_rate > target_rate * 1.01:
        from scipy import signal

        cutoff = min(0.4 * target_rate, max(2.0 * band_hz, 0.25 * target_rate))
        sos = signal.butter(6, cutoff, fs=scenario.sample_rate, output="sos")
        values = signal.sosfiltfilt(sos, values, axis=0)
    return np.stack([np.interp(t, scenario.t, values[:, i]) for i in range(6)], axis=1)


def sensor_input(imu: ImuResult, rig: Any = None) -> np.ndarray:
    """(M,6) what the virtual sensor feels: the rig's predicted motion (``rig.reproduced``) when a rig stage ran,
    else the ideal reproduced motion."""
    if rig is not None:
        return np.asarray(rig.reproduced)
    return np.hstack([imu.specific_force, imu.angular_rate])


def _display_copy(values: np.ndarray, keep: bool) -> np.ndarray:
    """A display-only array as a one-shot run keeps it: float32, or empty (its trailing shape) when not kept."""
    return np.asarray(values if keep else values[:0], dtype=np.float32)


def _display_motion(motion: MotionReference, keep: bool = True) -> MotionReference:
    """``motion`` once the CLIK has tracked it, as a one-shot run keeps it: nothing downstream computes with the
    position, velocity, acceleration, rotation, angular velocity and channels (only the 3-D view's target pose and
    the plots show them), so they are kept in float32 (rounding 1e-7 relative; 30 columns of an hour-long run at
    2 ms: 216 MB instead of 432 MB); ``t`` and ``euler`` stay as they are (the metrics' washout-limit notes read the
    tilt angles against their limits). ``keep=False``: those display-only arrays are not kept at all (empty, with
    their trailing shape)."""
    import dataclasses

    def single(values: np.ndarray) -> np.ndarray:
        return _display_copy(values, keep)

    return dataclasses.replace(
        motion, position=single(motion.position), velocity=single(motion.velocity),
        acceleration=single(motion.acceleration), rotation=single(motion.rotation),
        angular_velocity=single(motion.angular_velocity),
        channels={name: single(values) for name, values in motion.channels.items()},
    )


def _display_clik(clik: ClikResult, keep: bool = True) -> ClikResult:
    """``clik`` once the joint metrics have read its tracking record, as a one-shot run keeps it: position and
    orientation error, manipulability and yaw in float32 (display only from there: the plots; 86 MB instead of
    173 MB on an hour-long run); t, q and dq (joints.csv, full precision) as they are. ``keep=False``: those
    four are not kept at all (empty, with their trailing shape)."""
    import dataclasses

    return dataclasses.replace(
        clik, **{name: _display_copy(getattr(clik, name), keep)
                 for name in ("position_error", "orientation_error", "manipulability", "yaw")},
    )


LONG_RUN_SAMPLES = 500_000
"""From this many input samples (500 s at 1 kHz) a one-shot run gives the heap's free memory back between stages
(:mod:`pipeline.memory`; a trim costs 1–20 ms, nothing beside an hour's gigabytes, too much for a campaign's
short runs)."""

IMU_BLOCK = 65_536
"""Samples per block of the ideal virtual IMU (:func:`_compact_imu`)."""


def _compact_imu(robot: Robot, t: np.ndarray, q: np.ndarray, period: float,
                 keep_pose: bool = True) -> tuple[ImuResult, np.ndarray]:
    """The ideal virtual IMU (eq. 15–16) along ``q``, computed block by block (:data:`IMU_BLOCK` samples, q̇ and q̈
    by :func:`~pipeline.kinematics.imu.derivative_blocks`; the readings are per sample, so the blocks give the same
    values as one call on the whole run) straight into its compact arrays:
    f and ω as views of one read-only (M, 6) array (returned too: the metrics' input without an hstack copy) and
    the sensor pose, which is for display only (the 3-D view), in float32 (its 12 columns in 4 bytes instead of 8;
    rounding 0.1 µm / 1e-7 rad). The float64 pose of a whole hour-long run (260 MB with f and ω) never exists. Its
    time base is ``t`` itself (the CLIK's: one array instead of two). ``keep_pose=False``: the pose is not kept
    ((0, 3) and (0, 3, 3) arrays)."""
    samples = q.shape[0]
    readings = np.empty((samples, 6))
    kept = samples if keep_pose else 0
    position = np.empty((kept, 3), dtype=np.float32)
    rotation = np.empty((kept, 3, 3), dtype=np.float32)
    for block, velocity, acceleration in derivative_blocks(q, period, IMU_BLOCK):
        _imu_block(robot, t, q, period, block, velocity, acceleration, readings, position, rotation, keep_pose)
    return _compact_result(t, readings, position, rotation)


def _imu_block(robot: Robot, t: np.ndarray, q: np.ndarray, period: float, block: slice, velocity: np.ndarray,
               acceleration: np.ndarray, readings: np.ndarray, position: np.ndarray, rotation: np.ndarray,
               keep_pose: bool) -> None:
    """One block of :func:`_compact_imu` into its arrays."""
    imu = virtual_imu(robot, t[block], q[block], period, velocity, acceleration)
    readings[block, :3] = imu.specific_force
    readings[block, 3:] = imu.angular_rate
    if keep_pose:
        position[block] = imu.sensor_position
        rotation[block] = imu.sensor_rotation


def _compact_result(t: np.ndarray, readings: np.ndarray, position: np.ndarray, rotation: np.ndarray
                    ) -> tuple[ImuResult, np.ndarray]:
    for array in (readings, position, rotation):
        array.flags.writeable = False
    return ImuResult(t, readings[:, :3], readings[:, 3:], position, rotation), readings


def _update_peaks(value: np.ndarray, index: np.ndarray, start: int, block: np.ndarray) -> bool:
    """The running first-largest |value| per column (``value``, ``index``, in place) with the rows of ``block``
    from sample ``start`` (blocks in time order: strictly larger wins, as np.argmax over the whole series). False
    (nothing updated) when the block holds a NaN."""
    magnitude = np.abs(block)
    if np.isnan(magnitude).any():
        return False
    at = np.argmax(magnitude, axis=0)
    values = magnitude[at, np.arange(block.shape[1])]
    better = values > value
    value[better] = values[better]
    index[better] = start + at[better]
    return True


FOLLOW_BLOCK = 4_096
"""Samples the ideal IMU behind the CLIK waits for at least before it computes a block (:class:`_ImuFollower`;
the CLIK reports a block of at least this many steps at a time)."""


class _ImuFollower:
    """The ideal IMU stage (:func:`_compact_imu` and the joint metrics) computed behind the CLIK on a thread of its
    own: each block of samples as soon as the CLIK has passed it by two steps (q̇, q̈ are central differences: the
    values of :func:`~pipeline.kinematics.imu.derivative_blocks`, which are those of one pass over the whole run),
    the last block and the joint metrics once the CLIK is done (:meth:`finish`). The compiled CLIK leaves the GIL,
    so the IMU takes the core the CLIK leaves idle instead of sharing two with the rig stage after it."""

    def __init__(self, robot: Robot, t: np.ndarray, period: float, keep_pose: bool,
                 joints_of: Callable[[ClikResult], JointMetrics],
                 joints_from_peaks: Callable[[ClikResult, list[tuple[int, float]], list[tuple[int, float]]],
                                             JointMetrics]) -> None:
        """``joints_of(clik)``: the joint metrics from q; ``joints_from_peaks(clik, speed, accel)``: from the peaks of
        |q̇| and |q̈| (first sample, |value|) per joint, which the follower finds from its blocks' derivatives."""
        import threading

        self._steps = t.shape[0]
        self._args = (robot, t, period, keep_pose, joints_of, joints_from_peaks)
        self._condition = threading.Condition()
        self._q: np.ndarray | None = None
        self._available = 0  # rows of _q the CLIK has finished
        self._clik: ClikResult | None = None
        self._abandoned = False
        self._worker = _Beside(self._follow, name="ideal-imu")

    def advance(self, q: np.ndarray, done: int) -> None:
        """The CLIK's ``on_block``: the first ``done`` rows of ``q`` are final."""
        with self._condition:
            self._q, self._available = q, done
            self._condition.notify()

    def finish(self, clik: ClikResult) -> None:
        """The CLIK is done: the rest of the run and the joint metrics."""
        with self._condition:
            self._q, self._available, self._clik = clik.q, self._steps, clik
            self._condition.notify()

    def abandon(self) -> None:
        """The CLIK failed or was cancelled: stop at the next block."""
        with self._condition:
            self._abandoned = True
            self._condition.notify()

    def result(self) -> tuple[ImuResult, np.ndarray, JointMetrics]:
        """(the ideal IMU, its (M, 6) readings, the joint metrics), as the IMU stage's compute gives them."""
        return self._worker.result()

    def _wait(self, start: int) -> tuple[np.ndarray | None, int]:
        """(q, the end of the next block from ``start`` whose derivatives are final), or (None, 0) if abandoned."""
        with self._condition:
            while True:
                if self._abandoned:
                    return None, 0
                whole = self._available >= self._steps
                stop = self._steps if whole else self._available - 2
                if stop > start and (whole or stop - start >= FOLLOW_BLOCK):
                    return self._q, min(stop, start + IMU_BLOCK)
                self._condition.wait()

    def _follow(self) -> tuple[ImuResult, np.ndarray, JointMetrics] | None:
        """The follower's work (on its thread): None when abandoned."""
        robot, t, period, keep_pose, joints_of, joints_from_peaks = self._args
        steps = self._steps
        n = robot.model.nv
        peaks = [np.full(n, -1.0), np.zeros(n, dtype=int), np.full(n, -1.0), np.zeros(n, dtype=int)]
        finite = True  # np.argmax's NaN rule is not kept across blocks: with a NaN, the joint metrics from q
        readings = np.empty((steps, 6))
        kept = steps if keep_pose else 0
        position = np.empty((kept, 3), dtype=np.float32)
        rotation = np.empty((kept, 3, 3), dtype=np.float32)
        start = 0
        while start < steps:
            q, stop = self._wait(start)
            if q is None:
                return None
            low, high = max(0, start - 2), min(steps, stop + 2)  # as derivative_blocks
            velocity, acceleration = joint_derivatives(q[low:high], period)
            inner = slice(start - low, stop - low)
            velocity, acceleration = velocity[inner], acceleration[inner]
            _imu_block(robot, t, q, period, slice(start, stop), velocity, acceleration, readings,
                       position, rotation, keep_pose)
            finite = finite and _update_peaks(peaks[0], peaks[1], start, velocity) \
                and _update_peaks(peaks[2], peaks[3], start, acceleration)
            start = stop
        with self._condition:  # the CLIK's result (finish)
            while self._clik is None and not self._abandoned:
                self._condition.wait()
            clik = self._clik
        if clik is None:  # abandoned
            return None
        imu, readings = _compact_result(clik.t, readings, position, rotation)
        if finite:
            speed = [(int(i), float(v)) for v, i in zip(peaks[0], peaks[1], strict=True)]
            accel = [(int(i), float(v)) for v, i in zip(peaks[2], peaks[3], strict=True)]
            joints = joints_from_peaks(clik, speed, accel)
        else:
            joints = joints_of(clik)
        return imu, readings, joints


def fit_neutral_to_run(params: ParameterSet) -> tuple[ParameterSet, Any]:
    """"Fit neutral pose to this run" (issue 13 item 2), shared by ``workbench fit-neutral`` and the workbench:
    the run's washout motion at the controller rate and its robot (from its current neutral pose) →
    (``params`` with ``robot.neutral_q`` set to the fitted pose, the
    :class:`pipeline.kinematics.room.NeutralFit` with the current and the fitted pose's room reports)."""
    import dataclasses

    from pipeline.kinematics.room import fit_neutral_pose

    scenario = controller_rate_scenario(scenario_from_params(params), params)
    motion = (accel_washout(scenario, params.accel_washout) if params.mode == "accel"
              else gyro_washout(scenario, params.gyro_washout))
    robot = with_neutral_pose(load_robot(params.robot.name, params.robot.sensor_mount_xyz,
                                         params.robot.sensor_mount_rpy), params.robot.neutral_q)
    fit = fit_neutral_pose(robot, motion, params.thresholds)
    robot_params = dataclasses.replace(params.robot, neutral_q=tuple(round(v, 9) for v in fit.neutral_q))
    return dataclasses.replace(params, robot=robot_params), fit


def _prepare_reference(scenario: Scenario, params: ParameterSet, readings: np.ndarray
                       ) -> tuple[np.ndarray, PreparedReference, dict[str, LatencyReference]]:
    """(the metrics' reference on the controller grid, its :func:`~pipeline.evaluation.metrics.prepare_reference`,
    its :func:`~pipeline.rig.evaluation.prepare_latency`) for a run on ``scenario`` (already on the grid)."""
    reference = reference_on_grid(scenario, scenario.t, params.metrics.band_hz, readings)
    rate = 1.0 / params.clik.period
    return (reference, prepare_reference(reference, rate, params.metrics),
            prepare_latency(reference, rate, params.metrics, params.mode))


def _merged_latencies(parts: list[tuple[dict[str, Any], dict[str, Any], dict[str, Any]]]
                      ) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """The per-channel :func:`~pipeline.rig.evaluation.rig_latencies` of several calls (each measured some of
    the channels, None elsewhere) as one."""
    merged: tuple[dict[str, Any], dict[str, Any], dict[str, Any]] = (
        dict.fromkeys(CHANNELS), dict.fromkeys(CHANNELS), dict.fromkeys(CHANNELS))
    for part in parts:
        for whole, measured in zip(merged, part, strict=True):
            whole.update({name: value for name, value in measured.items() if value is not None})
    return merged


class _Beside:
    """One computation on a daemon thread of its own, started at once; :meth:`result` waits for it and returns
    what it returned (or raises what it raised). A run that never asks (cancelled, failed) does not wait for it:
    it finishes on its own and is dropped."""

    def __init__(self, compute: Callable[[], Any], name: str = "metrics-reference") -> None:
        import threading

        self._outcome: tuple[bool, Any] | None = None

        def work() -> None:
            try:
                self._outcome = (True, compute())
            except BaseException as error:  # noqa: BLE001 - handed to the caller by result()
                self._outcome = (False, error)

        self._thread = threading.Thread(target=work, name=name, daemon=True)
        self._thread.start()

    def result(self) -> Any:
        self._thread.join()
        assert self._outcome is not None
        done, value = self._outcome
        if not done:
            raise value
        return value


class StagedPipeline:
    """Runs the stages, reusing each stage's last output when its inputs are unchanged."""

    def __init__(self, retain: bool = True, keep_display: bool = True) -> None:
        """``keep_display=False`` (with ``retain=False``: ``workbench run``, which writes the run folder and prints
        the verdict) does not keep what only the workbench's views show: the washout motion keeps ``t`` and
        ``euler`` (the metrics' notes read the tilt), its position, velocity, acceleration, rotation, angular
        velocity and channels are empty (0, …) arrays once the CLIK has tracked them, and so are the ideal IMU's
        sensor pose and the CLIK's tracking record once the joint metrics have read it (:meth:`Result.target_pose`,
        the 3-D view and the plots cannot be used on such a result). An hour-long run then holds 0.28 GB less.
        ``retain=False`` keeps nothing between runs (one-shot runs: an hour-long input's stages are freed as
        soon as the next one no longer needs them)."""
        self.retain = retain
        self.keep_display = keep_display or retain
        self._cache: dict[str, tuple[Any, Any]] = {}
        self._progress: StageProgress | None = None  # of the run in progress (one run at a time)
        self._release_memory = False  # of the run in progress: a long one-shot run trims the heap between stages

    def _stage(self, name: str, key: Any, compute: Callable[[], Any], timings: dict[str, float]) -> Any:
        if self._cached(name, key):
            timings[name] = 0.0
            return self._cache[name][1]
        if self._progress is not None:
            self._progress(name, 0.0)
        start = time.perf_counter()
        if self._release_memory:  # what the previous stages' reductions freed (pipeline/memory.py)
            release_free_memory()
        value = compute()
        if self._release_memory:  # the stage's freed temporaries go back to the system (an hour-long run: GBs)
            release_free_memory()
        timings[name] = time.perf_counter() - start
        if self._progress is not None:
            self._progress(name, 1.0)
        if self.retain:
            self._cache[name] = (key, value)
        return value

    def _cached(self, name: str, key: Any) -> bool:
        """Is stage ``name``'s last output the one for ``key``?"""
        cached = self._cache.get(name)
        return cached is not None and cached[0] == key

    def _stages_together(self, beside: tuple[str, Any, Callable[[], Any]], main: tuple[str, Any, Callable[[], Any]],
                         timings: dict[str, float]) -> tuple[Any, Any]:
        """Two independent stages at once, each a (name, key, compute), neither cached: ``beside`` (the earlier in
        STAGES) on a worker thread (its compiled kernels and numpy release the GIL), ``main`` on this one. Every
        progress report comes from this thread (a GUI's callback may raise to cancel) and in STAGES order: ``beside``
        0 before, then once both are done ``beside`` 1, ``main`` 0 and 1 (a progress bar never goes back). Each
        stage's timing is its own compute's. Returns (beside's output, main's output)."""
        from concurrent.futures import ThreadPoolExecutor

        def timed(compute: Callable[[], Any]) -> tuple[Any, float]:
            start = time.perf_counter()
            value = compute()
            return value, time.perf_counter() - start

        if self._progress is not None:
            self._progress(beside[0], 0.0)
        with ThreadPoolExecutor(max_workers=1) as pool:
            future = pool.submit(timed, beside[2])
            main_value, main_seconds = timed(main[2])
            beside_value, beside_seconds = future.result()
        for (name, key, _), value, seconds in ((beside, beside_value, beside_seconds),
                                               (main, main_value, main_seconds)):
            timings[name] = seconds
            if self._progress is not None:
                if name == main[0]:
                    self._progress(name, 0.0)
                self._progress(name, 1.0)
            if self.retain:
                self._cache[name] = (key, value)
        return beside_value, main_value

    def _prepared_reference(self, key: Any, preparing: _Beside | None, reference: np.ndarray
                            ) -> tuple[PreparedReference | None, dict[str, LatencyReference] | None]:
        """The metrics' prepared reference side for ``reference`` (:func:`_prepare_reference`): computed beside
        the CLIK (``preparing``), else kept from an earlier run with the same ``key``; (None, None) for a long
        run, or when it was prepared from another array than ``reference`` (the scenario was not on the controller
        grid): the metrics then filter the reference channel by channel, as they always did."""
        if preparing is not None:
            value = preparing.result()
            if self.retain:
                self._cache["reference"] = (key, value)
        elif self._cached("reference", key):
            value = self._cache["reference"][1]
        else:
            return None, None
        grid_reference, prepared, latency_reference = value
        if grid_reference is not reference:
            return None, None
        return prepared, latency_reference

    def run(
        self,
        params: ParameterSet,
        scenario: Scenario | None = None,
        progress: StageProgress | None = None,
        on_room: Callable[[Any], None] | None = None,
    ) -> Result:
        """Run every stage for ``params`` (and ``scenario``, else the one ``params.scenario`` names).

        ``on_room``, if given, receives the :class:`pipeline.kinematics.room.RoomReport` of the washout's
        envelope against the robot, computed after the washout and before the CLIK."""
        timings: dict[str, float] = {}
        self._progress = progress

        def report(stage: str) -> Callable[[float], None] | None:
            return None if progress is None else (lambda fraction: progress(stage, fraction))

        from pipeline.limits import check_input_rate, check_sample_budget, check_scenario_budget

        if scenario is None:
            check_scenario_budget(params)  # before generating anything (issue 15: memory budget)
            scenario = self._stage("scenario", params.scenario, lambda: scenario_from_params(params), timings)
        else:
            timings["scenario"] = 0.0
        self._release_memory = not self.retain and scenario.n >= LONG_RUN_SAMPLES
        if self._release_memory:
            release_free_memory()
        check_sample_budget(scenario.name, scenario.duration, scenario.sample_rate, params.clik.period)
        check_input_rate(params, scenario.sample_rate, scenario.name)  # judged band within the input's Nyquist
        resample_key = (scenario, params.clik.period)
        scenario, scenario_readings = self._stage(
            "resample", resample_key,
            lambda: _with_shared_readings(controller_rate_scenario(scenario, params)),
            timings,
        )
        del resample_key  # with retain=False nothing holds the input-rate scenario any more
        check_against_sample_rate(params, scenario.sample_rate)
        check_run_length(params, scenario.duration, scenario.name)
        rate = 1.0 / params.clik.period
        # the metrics' reference side (filtering, Welch and latency spectra) depends on the scenario only: on a
        # worker thread from here, beside the washout and the CLIK (which leave the GIL; one core idles there
        # otherwise), and kept between requests that leave the scenario alone (a long run computes it channel by
        # channel in the metrics instead: its prepared arrays would not fit the hour's memory budget)
        # (not even its key on a long run: the key would keep this scenario's contiguous f and ω, 82 MB on an hour)
        reference_key = None if self._release_memory else (scenario, params.clik.period, params.metrics, params.mode)
        preparing = None if reference_key is None or self._cached("reference", reference_key) \
            else _Beside(lambda grid=scenario, readings=scenario_readings: _prepare_reference(grid, params, readings))

        washout_params = params.accel_washout if params.mode == "accel" else params.gyro_washout
        motion: MotionReference = self._stage(
            "washout",
            (scenario, params.mode, washout_params),  # the scenario by identity (Scenario compares by identity)
            lambda: accel_washout(scenario, params.accel_washout)
            if params.mode == "accel"
            else gyro_washout(scenario, params.gyro_washout),
            timings,
        )
        if not self.retain:  # a one-shot run: the washout has read the scenario's f and ω, one copy is enough
            scenario = _scenario_on_readings(scenario, scenario_readings)
        robot: Robot = self._stage(
            "robot",
            params.robot,
            lambda: with_neutral_pose(
                load_robot(params.robot.name, params.robot.sensor_mount_xyz, params.robot.sensor_mount_rpy),
                params.robot.neutral_q,
            ),
            timings,
        )
        room = None
        if on_room is not None:  # before any CLIK: does the washout's envelope fit the robot at all?
            room = self._stage("room", (motion, robot, params.thresholds),
                               lambda: room_to_move(robot, motion, params.thresholds), timings)
            on_room(room)

        strict = params.robot.strict_limits  # the limit policy: estimates clipped only when strict (issue 24)
        trim_steps = int(round(params.metrics.trim * rate))

        def joints_of(clik: ClikResult) -> JointMetrics:
            """The ideal run's joint metrics (q̇, q̈ joint by joint: no full-length (M, 6) arrays)."""
            return joint_metrics_of(
                clik.t,
                clik.q,
                params.clik.period,
                robot.q_min,
                robot.q_max,
                robot.v_max,
                robot.a_max,
                robot.joint_names,
                clik.manipulability,
                clik.position_error if clik.position_tracked else np.zeros_like(clik.position_error),
                clik.orientation_error,
                trim_steps,
            )

        def joints_from_peaks(clik: ClikResult, speed: list[tuple[int, float]], accel: list[tuple[int, float]]
                              ) -> JointMetrics:
            """:func:`joints_of` with the peaks of |q̇|, |q̈| found block by block (:class:`_ImuFollower`)."""
            return joint_metrics_from_peaks(
                clik.t, clik.q, speed, accel, robot.q_min, robot.q_max, robot.v_max, robot.a_max, robot.joint_names,
                clik.manipulability,
                clik.position_error if clik.position_tracked else np.zeros_like(clik.position_error),
                clik.orientation_error, trim_steps,
            )

        following: _ImuFollower | None = None  # the ideal IMU behind the CLIK (a short run's)

        def compute_clik() -> ClikResult:
            nonlocal motion, following
            task = motion_task(motion, robot, params.clik)
            if not self.keep_display:  # the task reference holds what the CLIK tracks: the motion's arrays can go
                motion = _display_motion(motion, keep=False)
                if self._release_memory:
                    release_free_memory()
            # a short run's ideal IMU follows the CLIK block by block on the core the CLIK leaves idle (an hour-long
            # run keeps its one stage at a time: the memory budget)
            follower = None if self._release_memory else _ImuFollower(
                robot, task.t, params.clik.period, self.keep_display, joints_of, joints_from_peaks)
            try:
                clik = run_clik(robot, task, params.clik, progress=report("clik"),
                                acceleration_limits=limit_policy(robot, strict).clik_acceleration_limits(robot.a_max),
                                on_block=None if follower is None else follower.advance)
            except BaseException:
                if follower is not None:
                    follower.abandon()
                raise
            if follower is not None:
                follower.finish(clik)
            following = follower
            return clik

        clik: ClikResult = self._stage("clik", (motion, robot, params.clik, strict), compute_clik, timings)
        if not self.retain:  # a one-shot run: from here on the washout motion is for display only
            motion = _display_motion(motion, self.keep_display)

        def compute_imu() -> tuple[ImuResult, np.ndarray, JointMetrics]:
            if following is not None:  # computed behind the CLIK, block by block
                return following.result()
            # the joint derivatives are computed block by block for the IMU and joint by joint for the ideal joint
            # limits: no full-length (M, 6) q̇, q̈ (2 × 86 MB on an hour-long run; Result.joint_velocity and
            # joint_acceleration recompute them on access)
            imu, readings = _compact_imu(robot, clik.t, clik.q, params.clik.period, self.keep_display)
            return imu, readings, joints_of(clik)

        def compute_rig(ideal_imu: ImuResult | None) -> RigPrediction:
            return predict_rig(robot, clik.t, clik.q, params.clik.period, params.rig, ideal_imu,
                               keep_torque_series=self.retain)  # a one-shot run plots nothing: peaks only

        imu_key, rig_key = (clik, trim_steps), (clik, robot, params.rig)
        # a rig model's prediction does not read the ideal IMU: both stages at once, unless one is cached or the run
        # is long (its tracking record would then stay beside the rig stage's arrays: the hour's memory budget)
        if (resolve_model(params.rig, robot.spec.name, robot.model.nv).model is not None and not self._release_memory
                and not self._cached("imu", imu_key) and not self._cached("rig", rig_key)):
            (imu, reproduced, joints), rig_prediction = self._stages_together(
                ("imu", imu_key, compute_imu), ("rig", rig_key, lambda: compute_rig(None)), timings)
            if not self.retain:
                clik = _display_clik(clik, self.keep_display)
        else:
            imu, reproduced, joints = self._stage("imu", imu_key, compute_imu, timings)
            if not self.retain:  # the joint metrics have read the CLIK's tracking record: display only from here on
                clik = _display_clik(clik, self.keep_display)
            rig_prediction = self._stage("rig", (clik, robot, params.rig), lambda: compute_rig(imu), timings)

        def compute_metrics() -> tuple[np.ndarray, MetricsResult, RigResult]:
            reference = reference_on_grid(scenario, clik.t, params.metrics.band_hz, scenario_readings)
            prepared, latency_reference = self._prepared_reference(reference_key, preparing, reference)
            # the ideal and the on-rig comparison share the reference's filtering (one pass per channel); the
            # on-rig latency of each judged channel is measured beside them, on the same threads (a long run: after
            # them, by evaluate_rig, one channel at a time: a latency's FFTs of twice the run beside a channel's
            # filtering would not fit the hour's memory budget)
            on_rig = () if rig_prediction.model is None else (rig_prediction.reproduced,)
            latencies = None
            if self._release_memory:
                (channels, spectra), *rig_comparison = compare_signals(reference, (reproduced, *on_rig), rate,
                                                                       params.metrics)
            else:
                from concurrent.futures import ThreadPoolExecutor

                with ThreadPoolExecutor(max_workers=COMPARE_THREADS) as pool:
                    measuring = [pool.submit(
                        rig_latencies, rig_prediction, reference, reproduced, mode=params.mode,
                        metrics_params=params.metrics, latency_reference=latency_reference,
                        reference_bands=None if prepared is None else {
                            name: prepared.channels[i].band for i, name in enumerate(CHANNELS)},
                        names=(name,)) for name in MODE_CHANNELS[params.mode]]
                    (channels, spectra), *rig_comparison = compare_signals(reference, (reproduced, *on_rig), rate,
                                                                           params.metrics, prepared, pool)
                    latencies = _merged_latencies([job.result() for job in measuring])
            failures = []
            if clik.diverged_at is not None:
                failures.append(
                    f"CLIK lost the reference at {clik.diverged_at:.2f} s (error above 5 cm or 5°): the motion is "
                    "out of the robot's reach or through a singularity; soften the washout or change the neutral pose"
                )
            failures += [f"{event.describe()}" for event in clik.events if event.kind == "position"]
            warnings = motion_warnings(motion, params)
            note = segment_note(reference.shape[0], rate, params.metrics)  # issue 15: a segment ≥ the run
            warnings += [note] if note else []
            warnings += [event.describe() for event in clik.events if event.kind != "position"]
            def vertical_of(spectra: Spectra) -> VerticalReproduction | None:
                if params.mode != "accel":
                    return None
                return vertical_reproduction(params.accel_washout, spectra, params.thresholds, params.metrics)

            limit_sources = robot_limit_sources(robot, strict)
            vertical = vertical_of(spectra)
            judged = verdict(
                params.mode, channels, joints, params.thresholds, params.metrics, tuple(failures), tuple(warnings),
                limit_sources=limit_sources, vertical=vertical,
            )
            ideal = MetricsResult(params.mode, channels, spectra, joints, judged, vertical)
            rig = evaluate_rig(
                rig_prediction,
                reference,
                ideal,
                reproduced,
                mode=params.mode,
                metrics_params=params.metrics,
                thresholds=params.thresholds,
                failures=tuple(failures),
                warnings=tuple(warnings),
                precompensation_cutoff=params.rig.precompensation_cutoff,
                limit_sources=limit_sources,
                vertical_of=vertical_of,
                rig_comparison=rig_comparison[0] if rig_comparison else None,
                latencies=latencies,
            )
            return reference, ideal, rig

        reference, ideal_metrics, rig = self._stage(
            "metrics",
            (imu, rig_prediction, scenario, motion, params.metrics, params.thresholds, params.mode, strict),
            compute_metrics,
            timings,
        )
        metrics = rig.metrics
        sensor = None
        if params.sensor.enabled:  # what the sensor under test would output (pipeline/sensor/errormodel.py)
            from pipeline.sensor.errormodel import simulate_on_grid

            sensor = self._stage(
                "sensor",
                (imu, rig_prediction, params.sensor),
                lambda: simulate_on_grid(clik.t, sensor_input(imu, rig_prediction), params.sensor),
                timings,
            )
        return Result(
            params=params,
            scenario=scenario,
            motion=motion,
            robot=robot,
            clik=clik,
            imu=imu,
            reference=reference,
            metrics=metrics,
            timings=timings,
            room=room,
            rig=rig,
            ideal_metrics=ideal_metrics,
            sensor=sensor,
        )


def run(
    scenario: Scenario | str | None = None,
    params: ParameterSet | None = None,
    progress: StageProgress | None = None,
) -> Result:
    """Run the whole pipeline once.

    ``scenario`` may be a :class:`Scenario`, a built-in name or a CSV path (it then overrides
    ``params.scenario.name``), or None to use ``params.scenario``.
    """
    import dataclasses

    params = ParameterSet() if params is None else params
    if isinstance(scenario, str):
        params = dataclasses.replace(params, scenario=dataclasses.replace(params.scenario, name=scenario))
        scenario = None
    return StagedPipeline(retain=False).run(params, scenario, progress)
