"""Closed-loop inverse kinematics of the sensor frame S (paper section 3).

Two variants, both first-order and integrated with explicit Euler at the controller period T (default 2 ms,
the Comau C4G Open cycle):

- ``quaternion`` — eq. (3)–(4): q̇ = J* [ṗ_d + K_p e_p ; ω_d + K_o e_o], J* = Jᵀ(J Jᵀ + k² I)⁻¹,
  e_o = η_e ε_d − η_d ε_e − S(ε_d) ε_e. All six task coordinates are tracked.
- ``manipulability`` — eq. (10)–(14): the task drops the coordinate the mode leaves free and the remaining
  degrees of freedom climb the manipulability gradient in the null space:
  q̇ = J*(ẋ_d + K e) + (I − J* J) q̇_0, q̇_0 = k_0 ∇w(q) + (return term).
  Accelerometer mode: 5-DOF task (position + roll/pitch), yaw free; the return term −k_ψ ψ ∂ψ/∂q keeps the yaw
  from wandering (a yawed sensor mixes the x/y translation channels). Gyroscope mode: 3-DOF task (attitude),
  position free; the return term −k_p J_pᵀ(p − p₀) keeps the sensor near its neutral position, and the null-space
  drift b (:mod:`pipeline.kinematics.drift`, ``drift_speed``) moves p₀ with it so the joints do not reverse.

Joint position, velocity and acceleration limits are enforced on every step (the velocity command is scaled,
never silently clipped per joint, and each saturation is recorded with its first time). Which acceleration
limits are enforced is the limit policy's call (:mod:`pipeline.kinematics.limit_policy`, issue 24): the runner
passes +inf for an estimated limit unless the policy is strict, so the motion is reproduced unclipped and the
verdict judges it; without ``acceleration_limits`` every limit of the robot is held.

Orientation in the world frame A: the task angular velocity ω is the angular part of the frame Jacobian in
``LOCAL_WORLD_ALIGNED``; the accelerometer-mode task keeps its x and y rows. With R = Rz(ψ)·R_tilt, a change of
ψ alone is a rotation about the world z axis, so the dropped row is exactly the free one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation, Slerp

from pipeline.errors import ParameterError
from pipeline.kinematics.drift import LIMIT_MARGIN, REVERSAL_TIME, drift_velocity
from pipeline.kinematics.manipulability import manipulability_gradient_analytic, manipulability_gradient_numeric
from pipeline.kinematics.robots import Robot
from pipeline.kinematics.types import (
    ClikParams,
    ClikResult,
    LimitEvent,
    MotionLike,
    ProgressCallback,
    TaskReference,
    freeze_arrays,
    null_space_ramp_factor,
)

BlockCallback = Callable[[np.ndarray, int], None]
"""on_block(q, done) of :func:`run_clik`: the first ``done`` rows of the joint array ``q`` are final."""


def task_reference(
    motion_t: np.ndarray,
    displacement: np.ndarray,
    velocity: np.ndarray,
    rotation: np.ndarray,
    angular_velocity: np.ndarray,
    mode: Literal["accel", "gyro"],
    neutral: pin.SE3,
    period: float,
    feedforward: Literal["step", "instant"] = "step",
) -> TaskReference:
    """Resample a washout motion onto the controller grid and place it at the robot's neutral sensor pose.

    Positions and velocities are interpolated linearly, attitudes by spherical linear interpolation. The
    desired attitude is R_d = R_ref · R₀ (R₀ the neutral sensor attitude, identity for a world-aligned mount).

    ``feedforward`` sets the velocities eq. (3) feeds forward over the Euler step [t_k, t_k + T]:
    ``"instant"`` — ṗ_d(t_k), ω_d(t_k) as written in the paper; the step then lags the reference by T/2
    (a 1 ms delay at 2 ms is 3.6° of phase at 10 Hz, ~1 % of NRMSE on the gyro runs); ``"step"`` (default) —
    the exact increments (p_d(t_{k+1}) − p_d(t_k))/T and log(R_d(t_{k+1}) R_d(t_k)ᵀ)/T, so that an Euler step
    with zero error lands on the next reference sample (up to the linearisation of J).
    """
    t0, t1 = float(motion_t[0]), float(motion_t[-1])
    steps = int(np.floor((t1 - t0) / period + 1e-9)) + 1
    t = t0 + period * np.arange(steps)
    same_grid = steps == motion_t.shape[0] and np.allclose(t, motion_t, atol=1e-9 * max(1.0, t1))

    def interp(values: np.ndarray) -> np.ndarray:
        if same_grid:
            return np.array(values, dtype=float)
        return np.stack([np.interp(t, motion_t, values[:, i]) for i in range(values.shape[1])], axis=1)

    if same_grid:
        rot = np.array(rotation, dtype=float)
    else:
        rot = Slerp(motion_t, Rotation.from_matrix(rotation))(t).as_matrix()
    rot = rot @ neutral.rotation
    position = interp(displacement) + neutral.translation
    velocity_ff = interp(velocity)
    angular_ff = interp(angular_velocity)
    if feedforward == "step" and steps > 1:
        velocity_ff[:-1] = np.diff(position, axis=0) / period
        angular_ff[:-1] = rotation_increments(rot) / period
    out = TaskReference(t, position, velocity_ff, rot, angular_ff, mode)
    freeze_arrays(out.t, out.position, out.velocity, out.rotation, out.angular_velocity)
    return out


@numba.njit(cache=True)
def rotation_increments(rotation: np.ndarray) -> np.ndarray:
    """World-frame rotation vectors log(R_{k+1} R_kᵀ) of consecutive attitudes, (M−1, 3).

    For the small per-step rotations of a 2 ms grid, vee(M − Mᵀ)/2 · θ/sin θ with θ from the trace; near π
    (never reached at any plausible rate) the axis comes from the diagonal.
    """
    count = rotation.shape[0] - 1
    out = np.empty((max(count, 0), 3))
    for k in range(count):
        a = rotation[k + 1]
        b = rotation[k]
        m = a @ b.T
        cosine = min(1.0, max(-1.0, 0.5 * (m[0, 0] + m[1, 1] + m[2, 2] - 1.0)))
        angle = np.arccos(cosine)
        vx = 0.5 * (m[2, 1] - m[1, 2])
        vy = 0.5 * (m[0, 2] - m[2, 0])
        vz = 0.5 * (m[1, 0] - m[0, 1])
        if angle < 1e-6:
            factor = 1.0 + angle * angle / 6.0
        elif angle < np.pi - 1e-6:
            factor = angle / np.sin(angle)
        else:  # half-turn: axis from the symmetric part
            axis = np.sqrt(np.maximum(0.0, (np.diag(m) + 1.0) / 2.0))
            out[k, 0], out[k, 1], out[k, 2] = angle * axis[0], angle * axis[1], angle * axis[2]
            continue
        out[k, 0], out[k, 1], out[k, 2] = factor * vx, factor * vy, factor * vz
    return out


def motion_task(motion: MotionLike, robot: Robot, params: ClikParams) -> TaskReference:
    """The CLIK task of a washout motion (:class:`pipeline.washout.modes.MotionReference`): on the controller grid,
    placed at the robot's neutral sensor pose, with the chosen feed-forward."""
    return task_reference(
        motion.t,
        motion.position,
        motion.velocity,
        motion.rotation,
        motion.angular_velocity,
        motion.mode,
        robot.sensor_placement(robot.neutral_q),
        params.period,
        params.feedforward,
    )


def quaternion_error(rotation_desired: np.ndarray, rotation_actual: np.ndarray) -> np.ndarray:
    """e_o = η_e ε_d − η_d ε_e − S(ε_d) ε_e (eq. 4), unit quaternions of the two attitudes, same hemisphere."""
    qd = pin.Quaternion(rotation_desired).coeffs()  # x, y, z, w
    qe = pin.Quaternion(rotation_actual).coeffs()
    if float(qd @ qe) < 0.0:
        qd = -qd
    eps_d, eta_d = qd[:3], qd[3]
    eps_e, eta_e = qe[:3], qe[3]
    return eta_e * eps_d - eta_d * eps_e - np.cross(eps_d, eps_e)


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _damped_gram(jacobian: np.ndarray, damping: float) -> np.ndarray:
    gram = jacobian @ jacobian.T
    gram[np.diag_indices_from(gram)] += damping * damping
    return gram


def damped_pinv_solve(jacobian: np.ndarray, rhs: np.ndarray, damping: float) -> np.ndarray:
    """J* rhs with J* = Jᵀ(J Jᵀ + k² I)⁻¹ (eq. 3)."""
    return jacobian.T @ np.linalg.solve(_damped_gram(jacobian, damping), rhs)


def damped_pinv(jacobian: np.ndarray, damping: float) -> np.ndarray:
    """J* = Jᵀ(J Jᵀ + k² I)⁻¹."""
    return np.linalg.solve(_damped_gram(jacobian, damping), jacobian).T


@dataclass
class _LimitRecorder:
    joint_names: tuple[str, ...]

    def __post_init__(self) -> None:
        self.first: dict[tuple[str, int], float] = {}
        self.count: dict[tuple[str, int], int] = {}

    def hit(self, kind: str, joints: np.ndarray, time: float) -> None:
        for joint in np.flatnonzero(joints):
            key = (kind, int(joint))
            self.first.setdefault(key, time)
            self.count[key] = self.count.get(key, 0) + 1

    def events(self) -> tuple[LimitEvent, ...]:
        return tuple(
            LimitEvent(kind, joint, self.joint_names[joint], self.first[(kind, joint)], self.count[(kind, joint)])
            for kind, joint in sorted(self.first, key=lambda key: self.first[key])
        )


def apply_joint_limits(
    q: np.ndarray,
    dq: np.ndarray,
    dq_previous: np.ndarray,
    robot: Robot,
    period: float,
    acceleration_limits: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Scale/clip a velocity command so that speed, acceleration and position limits hold after the step.

    Returns the admissible command and three boolean masks (velocity, acceleration, position saturation).
    Speed and acceleration are limited by scaling the whole command (or its change), which keeps the
    Cartesian direction; the position limit stops the joint at its bound. ``acceleration_limits`` (rad/s², +inf
    = not held) replaces ``robot.a_max``.
    """
    a_max = robot.a_max if acceleration_limits is None else acceleration_limits
    speed_ratio = np.abs(dq) / robot.v_max
    speed_hit = speed_ratio > 1.0
    if speed_hit.any():
        dq = dq / speed_ratio.max()
    change = dq - dq_previous
    accel_ratio = np.abs(change) / (a_max * period)
    accel_hit = accel_ratio > 1.0
    if accel_hit.any():
        dq = dq_previous + change / accel_ratio.max()
    q_next = q + dq * period
    position_hit = (q_next > robot.q_max) | (q_next < robot.q_min)
    if position_hit.any():
        dq = np.where(position_hit, (np.clip(q_next, robot.q_min, robot.q_max) - q) / period, dq)
    return dq, speed_hit, accel_hit, position_hit


def run_clik(
    robot: Robot,
    reference: TaskReference,
    params: ClikParams,
    q_start: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
    acceleration_limits: np.ndarray | None = None,
    on_block: BlockCallback | None = None,
) -> ClikResult:
    """Track ``reference`` with the sensor frame; dispatches to the compiled backend when asked.

    ``acceleration_limits`` (rad/s² per joint, +inf = not held; None = ``robot.a_max``): what the limit policy
    lets the CLIK clip at (:meth:`pipeline.kinematics.limit_policy.LimitPolicy.clik_acceleration_limits`).
    ``on_block(q, done)``: the compiled backend calls it after each block of steps with its (steps, n) joint array,
    of which the first ``done`` rows are final (a consumer may read them while the next block runs: the loop
    leaves the GIL); the pinocchio backend never calls it."""
    if params.backend == "fast":
        from pipeline.kinematics.compiled.clik import run_clik_fast

        return run_clik_fast(robot, reference, params, q_start=q_start, progress=progress,
                             acceleration_limits=acceleration_limits, on_block=on_block)
    return run_clik_reference(robot, reference, params, q_start=q_start, progress=progress,
                              acceleration_limits=acceleration_limits)


def run_clik_reference(
    robot: Robot,
    reference: TaskReference,
    params: ClikParams,
    q_start: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
    acceleration_limits: np.ndarray | None = None,
) -> ClikResult:
    """The straightforward loop: one pinocchio call sequence per controller step (the reference and baseline)."""
    model = robot.model
    data = model.createData()
    frame = robot.sensor_frame_id
    nv = model.nv
    steps = reference.t.shape[0]
    if abs(float(reference.t[1] - reference.t[0]) - params.period) > 1e-9:
        raise ParameterError("clik.period: the task reference is not on the controller grid; rebuild it")
    period = params.period
    kp, ko, k_damp = params.position_gain, params.orientation_gain, params.damping
    redundant = params.variant == "manipulability"
    accel_mode = reference.mode == "accel"
    position_tracked = accel_mode or not redundant
    neutral_position = reference.position[0]
    gradient_fn = (
        manipulability_gradient_analytic
        if params.gradient == "analytic"
        else (lambda m, d, q: manipulability_gradient_numeric(m, d, q, params.gradient_step))
    )

    q = np.array(robot.neutral_q if q_start is None else q_start, dtype=float)
    gyro_redundant = redundant and not accel_mode
    drift = (drift_velocity(robot, q, params.drift_speed, params.drift_groups, params.drift_double)
             if gyro_redundant else np.zeros(nv))
    drifting = bool(np.any(drift))
    position_target = np.array(neutral_position, dtype=float)  # p_t: the neutral position, moved by the drift
    drift_heading, drift_factor = 1.0, 1.0  # the drift's direction (±1) and the factor that ramps towards it
    q_out = np.empty((steps, nv))
    dq_out = np.empty((steps, nv))
    position_error = np.empty((steps, 3))
    orientation_error = np.empty(steps)
    manip = np.empty(steps)
    yaw = np.empty(steps)
    limits = _LimitRecorder(robot.joint_names)
    dq_previous = np.zeros(nv)
    diverged_at: float | None = None
    identity = np.eye(nv)
    report_every = max(1, steps // 100)

    for k in range(steps):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, frame)
        placement = data.oMf[frame]
        jacobian = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        p_e = placement.translation
        r_e = placement.rotation
        psi = float(np.arctan2(r_e[1, 0], r_e[0, 0]))

        r_d = reference.rotation[k]
        omega_d = reference.angular_velocity[k]
        if accel_mode and redundant:
            # yaw is free: aim at the reference tilt under the sensor's current yaw
            yaw_rotation = rot_z(psi - float(np.arctan2(r_d[1, 0], r_d[0, 0])))
            r_d = yaw_rotation @ r_d
            omega_d = yaw_rotation @ omega_d
        e_p = reference.position[k] - p_e
        e_o = quaternion_error(r_d, r_e)
        twist = np.concatenate([reference.velocity[k] + kp * e_p, omega_d + ko * e_o])

        if not redundant:
            dq = damped_pinv_solve(jacobian, twist, k_damp)
            w = float(abs(np.linalg.det(jacobian)))
        else:
            rows = [0, 1, 2, 3, 4] if accel_mode else [3, 4, 5]
            task_jacobian = jacobian[rows]
            pinv = damped_pinv(task_jacobian, k_damp)
            w, grad = gradient_fn(model, data, q)
            secondary = params.null_space_gain * grad
            if accel_mode:
                secondary = secondary - params.yaw_return_gain * psi * jacobian[5]
            else:
                secondary = secondary - params.position_return_gain * (jacobian[:3].T @ (p_e - position_target))
                secondary = secondary + drift_factor * drift
            elapsed = float(reference.t[k] - reference.t[0])
            ramp = null_space_ramp_factor(elapsed, params.null_space_ramp)
            secondary = ramp * secondary
            projector = identity - pinv @ task_jacobian
            dq = pinv @ twist[rows] + projector @ secondary
            if drifting:
                sensor_drift = jacobian[:3] @ (projector @ drift)  # J_p (I − J*J) b
                position_target = position_target + period * ramp * drift_factor * sensor_drift  # ṗ_t
                offset = position_target - neutral_position
                heading = drift_heading * drift
                # turn so that the ramp ends at the range: a reversal still travels |ṗ_t|·REVERSAL_TIME/4 outward
                stopping = float(np.linalg.norm(sensor_drift)) * REVERSAL_TIME / 4.0
                outward = (float(np.linalg.norm(offset)) + stopping >= params.drift_range
                           and drift_heading * float(offset @ sensor_drift) > 0)
                at_limit = np.any(((q + LIMIT_MARGIN > robot.q_max) & (heading > 0))
                                  | ((q - LIMIT_MARGIN < robot.q_min) & (heading < 0)))
                if outward or at_limit:
                    drift_heading = -drift_heading
                ramp_step = 2.0 * period / REVERSAL_TIME
                drift_factor = min(drift_factor + ramp_step, max(drift_factor - ramp_step, drift_heading))

        error_angle = 2.0 * float(np.arcsin(min(1.0, float(np.linalg.norm(e_o)))))
        if not np.all(np.isfinite(dq)):
            dq = np.zeros(nv)
        position_lost = position_tracked and float(np.linalg.norm(e_p)) > 0.05
        if diverged_at is None and (position_lost or error_angle > np.radians(5.0)):
            diverged_at = float(reference.t[k])
        dq, speed_hit, accel_hit, position_hit = apply_joint_limits(
            q, dq, dq_previous, robot, period, acceleration_limits
        )
        time = float(reference.t[k])
        if speed_hit.any():
            limits.hit("velocity", speed_hit, time)
        if accel_hit.any():
            limits.hit("acceleration", accel_hit, time)
        if position_hit.any():
            limits.hit("position", position_hit, time)

        q_out[k] = q
        dq_out[k] = dq
        position_error[k] = e_p
        orientation_error[k] = error_angle
        manip[k] = w
        yaw[k] = psi
        q = q + dq * period
        dq_previous = dq
        if progress is not None and k % report_every == 0:
            progress(k / steps)

    if progress is not None:
        progress(1.0)
    t = np.array(reference.t, dtype=float)
    result = ClikResult(
        t, q_out, dq_out, position_error, orientation_error, manip, yaw, limits.events(), diverged_at, position_tracked
    )
    freeze_arrays(result.t, result.q, result.dq, result.position_error, result.orientation_error)
    freeze_arrays(result.manipulability, result.yaw)
    return result
