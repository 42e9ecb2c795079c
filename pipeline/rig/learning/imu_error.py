"""A trusted reference IMU's error as the joint error to learn: ``workbench iterate --imu REC`` (issue 18 item 1).

The encoders say where the joints went; an IMU on the flange also sees what they cannot (flange compliance, gear
backlash). Its error against the IMU the ideal joints give, δy = ideal − rec (sensor axes S: δf, δω; not the
train's reference, which the washout reproduces only in part by design: the learning's target is the ideal joints),
is turned into the joint change Δq that would remove it, linearised about the measured joints q(t) (frames and
signs: DESIGN.md; f and ω as in eq. (15)–(16)):

- attitude: with R_ref = R Exp(δθ_S), the body rates differ by δω = δθ̇_S − δθ_S × ω, so δθ_S = ∫ (δω + δθ_S × ω) dt,
  solved by two fixed-point passes from δθ_S = ∫ δω dt (|ω| is a few tenths of a rad/s on a replay against
  2πf ≥ 1.3 rad/s at the band's lowest frequency, so each pass gains an order of magnitude). δθ_W = R δθ_S (R: S in
  world).
- translation (accel mode only): f = Rᵀ(a − g) gives, to first order, δf = Rᵀδa − δθ_S × f, so
  δa_W = R (δf + δθ_S × f) and δp_W = ∬ δa_W dt (the tilt term matters: 1 mrad of tilt is 9.8 mm/s² of f).
- Δq = J⁺ [δp_W; δθ_W], J the sensor frame's Jacobian (LOCAL_WORLD_ALIGNED) at q(t). In gyro mode only the
  attitude rows are used (the sensor's position is the redundant part: DESIGN.md, two modes), giving the
  minimum-norm Δq.

Each integral is followed by a zero-phase high-pass, at :data:`CROSSOVER_HZ` for the attitude (0.1 Hz, half the
band's lower edge) and :data:`TRANSLATION_CROSSOVER_HZ` for the position (0.5 Hz: a double integral), so a bias of
the recording does not integrate into a drift. Below each crossover the encoders' error is kept, in the same task
coordinates δx_enc = J·(ideal − measured), through the complementary low-pass: δx = HP(δx_imu) + δx_enc −
HP(δx_enc), then e = J⁺ δx + (I − J⁺J)(ideal − measured), which is the encoders' error wherever the two agree and
keeps it where the task rows see nothing (gyro mode: the position).

The recording is read with the ``sensor-test`` readers (:func:`pipeline.sensor.recording.load_recording`), its
clock aligned to the run by :func:`pipeline.sensor.alignment.estimate_time_alignment` (magnitudes, so a mounting
error does not move it). Its axes must be the sensor frame's, as mounted in the run's parameters: check the
mounting with ``workbench sensor-test`` first; a recording whose motion does not match the run is refused there.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy import signal

from pipeline.errors import InputError

CROSSOVER_HZ = 0.1
"""Attitude: below this the encoders' error is learned, above it the IMU's (half the band's lower edge, 0.2 Hz)."""
TRANSLATION_CROSSOVER_HZ = 0.5
"""Translation: the IMU's position comes from a double integral, whose error grows as 1/f² toward the crossover
(on the harder twin, 12 s of braking: 1.7e-4 rad of joint error at 0.1–0.2 Hz against 1.4e-5 at 0.3–0.6 Hz), so
the encoders are trusted up to here."""
MIN_COVERAGE = 0.9
"""The recording must cover this fraction of the run (the sensor test warns below 90 % too)."""
TIME_REFINEMENTS = 3
"""Gauss–Newton steps on the recording's offset and clock rate after the correlation."""


@dataclass(frozen=True)
class ImuError:
    """The joint error learned from a reference IMU recording, on the run's time grid."""

    error: np.ndarray  # (N, n) rad: the blended joint error (ideal − measured, as the learning reads it)
    recording: np.ndarray  # (N, 6) [f m/s², ω rad/s] on the run's grid (the encoders' IMU where uncovered)
    source: str
    offset: float  # s, run time of the recording's first sample
    clock_ppm: float
    correlation: float  # normalised peak of the magnitude correlation
    uncovered: int  # run samples the recording does not cover

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "offset_s": self.offset, "clock_ppm": self.clock_ppm,
                "correlation": self.correlation, "uncovered_samples": self.uncovered,
                "crossover_hz": CROSSOVER_HZ, "translation_crossover_hz": TRANSLATION_CROSSOVER_HZ}


def _highpass(x: np.ndarray, rate: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth high-pass along axis 0 (second-order sections). Even (mirror) padding: the
    default odd padding puts a step of twice the first value into the pad, which a 0.1 Hz filter rings on for
    seconds (5 % error on a 1 Hz cosine 3 s into a 16 s record; mirror padding: none)."""
    sos = signal.butter(2, cutoff_hz, btype="highpass", fs=rate, output="sos")
    return signal.sosfiltfilt(sos, x, axis=0, padtype="even", padlen=min(x.shape[0] - 1, int(3 * rate / cutoff_hz)))


def _integral(x: np.ndarray, period: float, rate: float, cutoff_hz: float) -> np.ndarray:
    """∫ x dt (trapezoid), its unknown start value and the ramp an unknown start of the integrand leaves removed by
    a least-squares line (a high-pass alone rings for seconds on them), then high-passed at ``cutoff_hz``."""
    cumulative = np.zeros_like(x)
    cumulative[1:] = np.cumsum(0.5 * (x[1:] + x[:-1]), axis=0) * period
    return _highpass(signal.detrend(cumulative, axis=0, type="linear"), rate, cutoff_hz)


def _task_error(robot: Any, q: np.ndarray, imu_error: np.ndarray, recorded: np.ndarray, period: float, mode: str,
                crossover_hz: float, translation_crossover_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """(Jacobian rows (N, m, n), task error (N, m)): [δp_W; δθ_W] in accel mode (m = 6), δθ_W in gyro mode (m = 3),
    from the IMU error (module docstring), each high-passed at its crossover."""
    rate = 1.0 / period
    model, data, frame = robot.model, robot.new_data(), robot.sensor_frame_id
    steps = q.shape[0]
    rotation = np.empty((steps, 3, 3))
    jacobian = np.empty((steps, 6, model.nv))
    for k in range(steps):
        jacobian[k] = pin.computeFrameJacobian(model, data, q[k], frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        rotation[k] = data.oMf[frame].rotation  # computeFrameJacobian updated the placement
    rate_error, omega = imu_error[:, 3:], recorded[:, 3:]
    tilt_sensor = _integral(rate_error, period, rate, crossover_hz)
    for _ in range(2):
        tilt_sensor = _integral(rate_error + np.cross(tilt_sensor, omega), period, rate, crossover_hz)
    tilt_world = np.einsum("kij,kj->ki", rotation, tilt_sensor)
    if mode == "gyro":
        return jacobian[:, 3:, :], tilt_world
    accel_world = np.einsum("kij,kj->ki", rotation, imu_error[:, :3] + np.cross(tilt_sensor, recorded[:, :3]))
    velocity = _integral(accel_world, period, rate, translation_crossover_hz)
    shift = _integral(velocity, period, rate, translation_crossover_hz)
    return jacobian, np.hstack([shift, tilt_world])


def task_error_to_joints(robot: Any, q: np.ndarray, imu_error: np.ndarray, recorded: np.ndarray,
                         period: float, mode: str, crossover_hz: float = CROSSOVER_HZ,
                         translation_crossover_hz: float = TRANSLATION_CROSSOVER_HZ) -> np.ndarray:
    """Δq (N, n) = J⁺ δx that removes ``imu_error`` = ideal − rec ((N, 6), sensor axes) about the joints ``q``
    (module docstring), the IMU's part alone (above the crossovers); ``recorded`` (N, 6) is the recorded [f, ω],
    for the tilt and rotating-frame terms."""
    rows, task = _task_error(robot, q, imu_error, recorded, period, mode, crossover_hz, translation_crossover_hz)
    return np.einsum("kij,kj->ki", np.linalg.pinv(rows), task)


def _lowpass(x: np.ndarray, rate: float, cutoff_hz: float) -> np.ndarray:
    sos = signal.butter(4, min(cutoff_hz, 0.45 * rate), fs=rate, output="sos")
    return signal.sosfiltfilt(sos, x, axis=0)


def imu_joint_error(robot: Any, t: np.ndarray, period: float, measured: np.ndarray, ideal: np.ndarray,
                    ideal_imu: np.ndarray, recording: Any, mode: str, measured_imu: np.ndarray | None = None
                    ) -> ImuError:
    """The joint error to learn from ``recording`` (a :class:`pipeline.sensor.recording.Recording`) against
    ``ideal_imu`` (N, 6), the virtual IMU of the ``ideal`` joints, blended with the encoders' ``ideal − measured``
    below the crossover.

    The recording's clock is aligned to ``measured_imu`` (the virtual IMU of the measured joints, which differs
    from the recording only by what the encoders miss; default: ``ideal_imu``), by correlation and then
    :data:`TIME_REFINEMENTS` Gauss–Newton steps of the sensor test's refinement of the offset."""
    from pipeline.sensor.alignment import TimeAlignment, estimate_time_alignment, refine_time_alignment

    rate = 1.0 / period
    target = np.asarray(ideal_imu if measured_imu is None else measured_imu, dtype=float)
    tau = np.asarray(recording.t, dtype=float) - float(recording.t[0])
    values = np.asarray(recording.values, dtype=float)
    found = estimate_time_alignment(recording.t, values, t, target)
    # the offset only: over a play of a minute or two a logger's clock rate error moves samples by a fraction of a
    # period, and fitted here it trades against the very error being learned (a 0.5 mrad, 2 Hz flange deflection
    # gave a spurious 186 ppm); `workbench sensor-test` measures the rate
    time = TimeAlignment(found.offset, 0.0, found.peak_correlation, found.windows, drift_observable=False)
    filtered = _lowpass(target, rate, 10.0)
    weights = 1.0 / np.maximum(np.var(filtered, axis=0), 1e-12)
    for _ in range(TIME_REFINEMENTS):
        run_time = time.run_time(tau)
        keep = (run_time >= t[0] + period) & (run_time <= t[-1] - period)
        time = refine_time_alignment(time, tau[keep], values[keep], t, filtered, weights)
    run_time = time.run_time(tau)
    inside = (t >= run_time[0]) & (t <= run_time[-1])
    uncovered = int(np.count_nonzero(~inside))
    if inside.mean() < MIN_COVERAGE:
        raise InputError(f"--imu: {recording.source} covers {100 * inside.mean():.0f} % of the run (at least "
                         f"{100 * MIN_COVERAGE:.0f} % needed); record the whole play")
    on_run = target.copy()  # where the recording does not reach, the encoders' IMU stands in (no step in the error)
    for c in range(6):
        on_run[inside, c] = np.interp(t[inside], run_time, values[:, c])
    rows, task = _task_error(robot, measured, np.asarray(ideal_imu) - on_run, on_run, period, mode, CROSSOVER_HZ,
                             TRANSLATION_CROSSOVER_HZ)
    encoders = ideal - measured
    seen = np.einsum("kij,kj->ki", rows, encoders)  # the encoders' error in the same task coordinates
    crossovers = [TRANSLATION_CROSSOVER_HZ] * (task.shape[1] - 3) + [CROSSOVER_HZ] * 3
    blended = task.copy()
    for c, cutoff in enumerate(crossovers):  # complementary: the IMU above the crossover, the encoders below
        blended[:, c] += seen[:, c] - _highpass(seen[:, c : c + 1], rate, cutoff)[:, 0]
    inverse = np.linalg.pinv(rows)
    # what the task rows cannot see (gyro mode: the sensor's position, the redundant part) stays the encoders'
    unseen = encoders - np.einsum("kij,kj->ki", inverse, seen)
    error = np.einsum("kij,kj->ki", inverse, blended) + unseen
    return ImuError(error, on_run, str(recording.source), time.offset, time.clock_ppm, time.peak_correlation,
                    uncovered)


def load_imu_recording(path: str | os.PathLike[str]) -> Any:
    """The recording at ``path`` (the ``sensor-test`` formats: MT Manager export or t,f*,w* CSV)."""
    from pipeline.sensor.recording import load_recording

    return load_recording(path)
