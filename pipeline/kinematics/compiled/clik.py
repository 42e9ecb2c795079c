"""The CLIK loop of :func:`pipeline.kinematics.clik.run_clik_reference` compiled in one numba function (paper eq. 3–14).

Same algorithm, step for step, as the pinocchio reference (which stays the specification; the tests compare
the two trajectories to ~1e-9 rad and require identical limit events):

- kinematics of the sensor frame from :mod:`pipeline.kinematics.compiled.chain` (forward kinematics, LOCAL_WORLD_ALIGNED
  Jacobian, closed-form ∂J/∂q for the analytic manipulability gradient or forward differences, eq. 14);
- quaternion error eq. (4) with the hemisphere rule (quaternions extracted like Eigen/pinocchio; the error is
  invariant to the sign of either quaternion once the hemisphere flip is applied);
- damped pseudo-inverse J* = Jᵀ(J Jᵀ + k² I)⁻¹ (eq. 3) by a Cholesky factorisation of the m×m Gram matrix;
  for the redundant variant the null-space term (eq. 11) is evaluated as
  J* ẋ + (I − J* J) q̇₀ = q̇₀ + J*(ẋ − J q̇₀) — the same vector without forming the projector;
- the yaw-free accelerometer task and the gyro-mode position return of the manipulability variant, with the
  gyro-mode null-space drift (:mod:`pipeline.kinematics.drift`);
- :func:`pipeline.kinematics.clik.apply_joint_limits` semantics in the same order (speed → acceleration → position), the
  divergence test (5 cm / 5°) and per-(kind, joint) limit records, rebuilt into ``LimitEvent`` in Python in
  the reference's order.

The loop runs over blocks of steps so that ``progress`` is called between blocks without slowing the steps.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np

from pipeline.arrays import readonly_view
from pipeline.errors import ParameterError, RobotError
from pipeline.kinematics.compiled.chain import (
    analytic_gradient_kernel,
    determinant_and_inverse_kernel,
    forward_kinematics_kernel,
    numeric_gradient_kernel,
    sensor_jacobian_kernel,
    serial_chain,
    world_jacobian_derivative_kernel,
    world_jacobian_kernel,
)
from pipeline.kinematics.drift import LIMIT_MARGIN as DRIFT_LIMIT_MARGIN
from pipeline.kinematics.drift import REVERSAL_TIME as DRIFT_REVERSAL_TIME
from pipeline.kinematics.drift import drift_velocity
from pipeline.kinematics.robots import Robot
from pipeline.kinematics.types import (
    ClikParams,
    ClikResult,
    LimitEvent,
    ProgressCallback,
    TaskReference,
    freeze_arrays,
    null_space_ramp_factor,
)

LIMIT_KINDS = ("velocity", "acceleration", "position")
"""Order of the limit kinds in the event arrays (the order in which the reference records them in a step)."""

MIN_BLOCK_STEPS = 4096
"""Smallest block of controller steps between two progress calls."""

# integer codes of the loop options
VARIANT_QUATERNION, VARIANT_MANIPULABILITY = 0, 1
GRADIENT_ANALYTIC, GRADIENT_NUMERIC = 0, 1
MODE_ACCEL, MODE_GYRO = 0, 1


@numba.njit(cache=True)
def _quaternion_from_rotation(m, out):
    """Unit quaternion (x, y, z, w) of a rotation matrix, Eigen's algorithm (what ``pin.Quaternion(R)`` does)."""
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        t = np.sqrt(trace + 1.0)
        out[3] = 0.5 * t
        t = 0.5 / t
        out[0] = (m[2, 1] - m[1, 2]) * t
        out[1] = (m[0, 2] - m[2, 0]) * t
        out[2] = (m[1, 0] - m[0, 1]) * t
    else:
        i = 0
        if m[1, 1] > m[0, 0]:
            i = 1
        if m[2, 2] > m[i, i]:
            i = 2
        j = (i + 1) % 3
        k = (j + 1) % 3
        t = np.sqrt(m[i, i] - m[j, j] - m[k, k] + 1.0)
        out[i] = 0.5 * t
        t = 0.5 / t
        out[3] = (m[k, j] - m[j, k]) * t
        out[j] = (m[j, i] + m[i, j]) * t
        out[k] = (m[k, i] + m[i, k]) * t


@numba.njit(cache=True)
def _quaternion_error(rotation_desired, rotation_actual, qd, qe, error):
    """e_o = η_e ε_d − η_d ε_e − S(ε_d) ε_e (eq. 4), desired quaternion flipped into the actual's hemisphere."""
    _quaternion_from_rotation(rotation_desired, qd)
    _quaternion_from_rotation(rotation_actual, qe)
    if qd[0] * qe[0] + qd[1] * qe[1] + qd[2] * qe[2] + qd[3] * qe[3] < 0.0:
        for i in range(4):
            qd[i] = -qd[i]
    eta_d, eta_e = qd[3], qe[3]
    error[0] = eta_e * qd[0] - eta_d * qe[0] - (qd[1] * qe[2] - qd[2] * qe[1])
    error[1] = eta_e * qd[1] - eta_d * qe[1] - (qd[2] * qe[0] - qd[0] * qe[2])
    error[2] = eta_e * qd[2] - eta_d * qe[2] - (qd[0] * qe[1] - qd[1] * qe[0])


@numba.njit(cache=True)
def _damped_solve(task, m, rhs, damping, gram, y, out):
    """out = Jᵀ (J Jᵀ + k² I)⁻¹ rhs for the first ``m`` rows of ``task`` (eq. 3), Cholesky of the Gram matrix.

    A Gram matrix that is not positive definite (k = 0 at a singularity) gives NaN, which the loop turns into a
    zero command as the reference does with a non-finite one.
    """
    n = task.shape[1]
    for r in range(m):
        for c in range(r + 1):
            value = 0.0
            for i in range(n):
                value += task[r, i] * task[c, i]
            gram[r, c] = value
        gram[r, r] += damping * damping
    # Cholesky, lower triangle in place
    for c in range(m):
        value = gram[c, c]
        for i in range(c):
            value -= gram[c, i] * gram[c, i]
        if not value > 0.0:
            for i in range(n):
                out[i] = np.nan
            return
        head = np.sqrt(value)
        gram[c, c] = head
        for r in range(c + 1, m):
            value = gram[r, c]
            for i in range(c):
                value -= gram[r, i] * gram[c, i]
            gram[r, c] = value / head
    for r in range(m):  # L y = rhs
        value = rhs[r]
        for i in range(r):
            value -= gram[r, i] * y[i]
        y[r] = value / gram[r, r]
    for r in range(m - 1, -1, -1):  # Lᵀ x = y
        value = y[r]
        for i in range(r + 1, m):
            value -= gram[i, r] * y[i]
        y[r] = value / gram[r, r]
    for i in range(n):
        value = 0.0
        for r in range(m):
            value += task[r, i] * y[r]
        out[i] = value


@numba.njit(cache=True)
def _apply_joint_limits(q, dq, dq_previous, q_min, q_max, v_max, a_max, period, hits):
    """:func:`~pipeline.kinematics.clik.apply_joint_limits` in place on ``dq``; ``hits[kind, joint]`` = 1 if saturated.

    Speed and acceleration are limited by scaling the whole command (or its change); the position limit stops
    the joint at its bound.
    """
    n = q.shape[0]
    for kind in range(3):
        for j in range(n):
            hits[kind, j] = 0
    largest = 0.0
    for j in range(n):
        ratio = abs(dq[j]) / v_max[j]
        if ratio > 1.0:
            hits[0, j] = 1
        if ratio > largest:
            largest = ratio
    if largest > 1.0:
        for j in range(n):
            dq[j] = dq[j] / largest
    largest = 0.0
    for j in range(n):
        ratio = abs(dq[j] - dq_previous[j]) / (a_max[j] * period)
        if ratio > 1.0:
            hits[1, j] = 1
        if ratio > largest:
            largest = ratio
    if largest > 1.0:
        for j in range(n):
            dq[j] = dq_previous[j] + (dq[j] - dq_previous[j]) / largest
    for j in range(n):
        q_next = q[j] + dq[j] * period
        if q_next > q_max[j] or q_next < q_min[j]:
            hits[2, j] = 1
            dq[j] = (min(max(q_next, q_min[j]), q_max[j]) - q[j]) / period


@numba.njit(cache=True, nogil=True)  # nogil: the metrics' reference side runs beside it (runner, issue 23)
def _clik_block(
    start,
    stop,
    chain,
    limits,
    t,
    position_ref,
    velocity_ref,
    rotation_ref,
    angular_velocity_ref,
    options,
    gains,
    drift,
    drift_state,
    position_target,
    state_q,
    state_dq,
    first_step,
    counts,
    diverged,
    q_out,
    dq_out,
    position_error,
    orientation_error,
    manipulability,
    yaw,
):
    """Controller steps ``start`` … ``stop − 1`` of the CLIK loop (one iteration = one step of the reference).

    ``options`` = (variant, gradient, mode, position tracked?); ``gains`` = (T, K_p, K_o, k, k_0, Δq, k_ψ, k_p0,
    p₀ x, y, z, null-space ramp time, drift range). ``drift`` (the gyro-mode drift velocity b, zeros = off),
    ``drift_state`` (its heading ±1 and the factor ramping towards it) and ``position_target`` (p_t, moved by the
    drift) carry the drift between blocks, as
    ``state_q``/``state_dq`` carry q and the previous command,
    ``first_step`` and ``counts`` (3×n, kinds in :data:`LIMIT_KINDS` order) the limit records, ``diverged[0]``
    the first diverged step (−1 if none).
    """
    q_min, q_max, v_max, a_max = limits
    variant, gradient_kind, mode, position_tracked = options[0], options[1], options[2], options[3]
    period, kp, ko, damping = gains[0], gains[1], gains[2], gains[3]
    null_gain, gradient_step, yaw_gain, return_gain = gains[4], gains[5], gains[6], gains[7]
    redundant = variant == VARIANT_MANIPULABILITY
    accel_mode = mode == MODE_ACCEL
    n = state_q.shape[0]
    five_degrees = np.radians(5.0)

    world_rotation = np.empty((n, 3, 3))
    joint_origin = np.empty((n, 3))
    joint_axis = np.empty((n, 3))
    sensor_rotation = np.empty((3, 3))
    sensor_position = np.empty(3)
    jacobian = np.empty((6, n))
    world_jac = np.empty((6, n))
    derivative = np.empty((6, n, n))
    lu = np.empty((n, n))
    inverse = np.empty((n, n))
    gradient = np.empty(n)
    shifted = np.empty(n)
    rotation_desired = np.empty((3, 3))
    omega_desired = np.empty(3)
    qd = np.empty(4)
    qe = np.empty(4)
    e_o = np.empty(3)
    twist = np.empty(6)
    task = np.empty((6, n))
    task_rhs = np.empty(6)
    gram = np.empty((6, 6))
    y = np.empty(6)
    dq = np.empty(n)
    secondary = np.empty(n)
    correction = np.empty(n)
    drift_rhs = np.empty(6)
    drift_correction = np.empty(n)
    drifting = False
    for i in range(n):
        if drift[i] != 0.0:
            drifting = True
    hits = np.zeros((3, n), dtype=np.int64)
    q = state_q
    dq_previous = state_dq

    for k in range(start, stop):
        forward_kinematics_kernel(chain, q, world_rotation, joint_origin, joint_axis, sensor_rotation, sensor_position)
        sensor_jacobian_kernel(joint_origin, joint_axis, sensor_position, jacobian)
        psi = np.arctan2(sensor_rotation[1, 0], sensor_rotation[0, 0])

        for r in range(3):
            omega_desired[r] = angular_velocity_ref[k, r]
            for c in range(3):
                rotation_desired[r, c] = rotation_ref[k, r, c]
        if accel_mode and redundant:
            # yaw is free: aim at the reference tilt under the sensor's current yaw
            angle = psi - np.arctan2(rotation_ref[k, 1, 0], rotation_ref[k, 0, 0])
            cz, sz = np.cos(angle), np.sin(angle)
            for c in range(3):
                x, yy = rotation_desired[0, c], rotation_desired[1, c]
                rotation_desired[0, c] = cz * x - sz * yy
                rotation_desired[1, c] = sz * x + cz * yy
            x, yy = omega_desired[0], omega_desired[1]
            omega_desired[0] = cz * x - sz * yy
            omega_desired[1] = sz * x + cz * yy
        p_e0, p_e1, p_e2 = sensor_position[0], sensor_position[1], sensor_position[2]
        e_p0 = position_ref[k, 0] - p_e0
        e_p1 = position_ref[k, 1] - p_e1
        e_p2 = position_ref[k, 2] - p_e2
        _quaternion_error(rotation_desired, sensor_rotation, qd, qe, e_o)
        twist[0] = velocity_ref[k, 0] + kp * e_p0
        twist[1] = velocity_ref[k, 1] + kp * e_p1
        twist[2] = velocity_ref[k, 2] + kp * e_p2
        for r in range(3):
            twist[3 + r] = omega_desired[r] + ko * e_o[r]

        if not redundant:
            _damped_solve(jacobian, 6, twist, damping, gram, y, dq)
            w = determinant_and_inverse_kernel(jacobian, lu, inverse, False)  # |det J| of S's Jacobian
        else:
            if gradient_kind == GRADIENT_ANALYTIC:
                world_jacobian_kernel(joint_origin, joint_axis, world_jac)
                world_jacobian_derivative_kernel(world_jac, derivative)
                w = analytic_gradient_kernel(world_jac, derivative, lu, inverse, gradient)
            else:
                # the kernel moves the scratch kinematics around q; J and S's pose at q are already saved
                w = numeric_gradient_kernel(
                    chain,
                    q,
                    gradient_step,
                    shifted,
                    world_rotation,
                    joint_origin,
                    joint_axis,
                    sensor_rotation,
                    sensor_position,
                    world_jac,
                    lu,
                    inverse,
                    gradient,
                )
            for i in range(n):
                secondary[i] = null_gain * gradient[i]
            if accel_mode:  # 5-DOF task: position + roll/pitch rows; −k_ψ ψ ∂ψ/∂q keeps the yaw home
                m = 5
                for i in range(n):
                    secondary[i] -= yaw_gain * psi * jacobian[5, i]
            else:  # 3-DOF task: attitude rows; −k_p0 J_pᵀ (p − p₀) keeps the position home
                m = 3
                d0 = p_e0 - position_target[0]
                d1 = p_e1 - position_target[1]
                d2 = p_e2 - position_target[2]
                for i in range(n):
                    secondary[i] -= return_gain * (jacobian[0, i] * d0 + jacobian[1, i] * d1 + jacobian[2, i] * d2)
                    secondary[i] += drift_state[1] * drift[i]
            ramp = null_space_ramp_factor(t[k] - t[0], gains[11])
            for i in range(n):
                secondary[i] *= ramp
            row0 = 0 if accel_mode else 3
            for r in range(m):
                value = twist[row0 + r]
                for i in range(n):
                    task[r, i] = jacobian[row0 + r, i]
                    value -= jacobian[row0 + r, i] * secondary[i]
                task_rhs[r] = value
            # J* ẋ + (I − J* J) q̇₀ = q̇₀ + J* (ẋ − J q̇₀)
            _damped_solve(task, m, task_rhs, damping, gram, y, correction)
            for i in range(n):
                dq[i] = secondary[i] + correction[i]
            if drifting and not accel_mode:  # ṗ_t = J_p (I − J*J) b = J_p (b − J*(J_o b)), b ramped
                for r in range(m):
                    value = 0.0
                    for i in range(n):
                        value += jacobian[3 + r, i] * drift[i]
                    drift_rhs[r] = value
                _damped_solve(task, m, drift_rhs, damping, gram, y, drift_correction)
                move0, move1, move2 = 0.0, 0.0, 0.0
                for i in range(n):
                    projected = drift[i] - drift_correction[i]
                    move0 += jacobian[0, i] * projected
                    move1 += jacobian[1, i] * projected
                    move2 += jacobian[2, i] * projected
                heading, factor = drift_state[0], drift_state[1]
                position_target[0] += period * ramp * factor * move0
                position_target[1] += period * ramp * factor * move1
                position_target[2] += period * ramp * factor * move2
                o0 = position_target[0] - gains[8]
                o1 = position_target[1] - gains[9]
                o2 = position_target[2] - gains[10]
                stopping = np.sqrt(move0 * move0 + move1 * move1 + move2 * move2) * DRIFT_REVERSAL_TIME / 4.0
                outward = (np.sqrt(o0 * o0 + o1 * o1 + o2 * o2) + stopping >= gains[12]
                           and heading * (o0 * move0 + o1 * move1 + o2 * move2) > 0.0)
                at_limit = False
                for i in range(n):
                    if (q[i] + DRIFT_LIMIT_MARGIN > q_max[i] and heading * drift[i] > 0.0) or (
                        q[i] - DRIFT_LIMIT_MARGIN < q_min[i] and heading * drift[i] < 0.0
                    ):
                        at_limit = True
                if outward or at_limit:
                    heading = -heading
                ramp_step = 2.0 * period / DRIFT_REVERSAL_TIME
                drift_state[0] = heading
                drift_state[1] = min(factor + ramp_step, max(factor - ramp_step, heading))

        norm_e_o = np.sqrt(e_o[0] * e_o[0] + e_o[1] * e_o[1] + e_o[2] * e_o[2])
        error_angle = 2.0 * np.arcsin(min(1.0, norm_e_o))
        finite = True
        for i in range(n):
            if not np.isfinite(dq[i]):
                finite = False
        if not finite:
            for i in range(n):
                dq[i] = 0.0
        norm_e_p = np.sqrt(e_p0 * e_p0 + e_p1 * e_p1 + e_p2 * e_p2)
        position_lost = position_tracked != 0 and norm_e_p > 0.05
        if diverged[0] < 0 and (position_lost or error_angle > five_degrees):
            diverged[0] = k
        _apply_joint_limits(q, dq, dq_previous, q_min, q_max, v_max, a_max, period, hits)
        for kind in range(3):
            for j in range(n):
                if hits[kind, j] != 0:
                    if first_step[kind, j] < 0:
                        first_step[kind, j] = k
                    counts[kind, j] += 1

        for i in range(n):
            q_out[k, i] = q[i]
            dq_out[k, i] = dq[i]
        position_error[k, 0] = e_p0
        position_error[k, 1] = e_p1
        position_error[k, 2] = e_p2
        orientation_error[k] = error_angle
        manipulability[k] = w
        yaw[k] = psi
        for i in range(n):
            q[i] = q[i] + dq[i] * period
            dq_previous[i] = dq[i]


def _limit_events(robot: Robot, t: np.ndarray, first_step: np.ndarray, counts: np.ndarray) -> tuple[LimitEvent, ...]:
    """LimitEvents in the reference's order: by first step, then kind (velocity, acceleration, position), joint."""
    keys = [
        (int(first_step[kind, joint]), kind, joint)
        for kind in range(first_step.shape[0])
        for joint in range(first_step.shape[1])
        if first_step[kind, joint] >= 0
    ]
    return tuple(
        LimitEvent(LIMIT_KINDS[kind], joint, robot.joint_names[joint], float(t[step]), int(counts[kind, joint]))
        for step, kind, joint in sorted(keys)
    )


def run_clik_fast(
    robot: Robot,
    reference: TaskReference,
    params: ClikParams,
    q_start: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
    acceleration_limits: np.ndarray | None = None,
    on_block: Callable[[np.ndarray, int], None] | None = None,
) -> ClikResult:
    """Track ``reference`` with the sensor frame: :func:`pipeline.kinematics.clik.run_clik_reference`, compiled.

    ``acceleration_limits`` (rad/s², +inf = not held; None = ``robot.a_max``) as in the reference. ``on_block(q,
    done)`` after each block (:func:`pipeline.kinematics.clik.run_clik`); with it or ``progress`` the steps run in
    blocks of at least :data:`MIN_BLOCK_STEPS` (the same values: the loop's state carries over).

    Raises RobotError for a robot that is not a serial revolute chain (use ``backend="pinocchio"`` there).
    """
    chain = serial_chain(robot)
    nv = chain.dof
    if nv != 6:
        raise RobotError(f"robot {robot.spec.name}: the fast CLIK needs 6 joints, got {nv} (use backend 'pinocchio')")
    steps = reference.t.shape[0]
    if abs(float(reference.t[1] - reference.t[0]) - params.period) > 1e-9:
        raise ParameterError("clik.period: the task reference is not on the controller grid; rebuild it")
    redundant = params.variant == "manipulability"
    accel_mode = reference.mode == "accel"
    position_tracked = accel_mode or not redundant
    neutral_position = np.asarray(reference.position[0], dtype=float)
    options = np.array(
        [
            VARIANT_MANIPULABILITY if redundant else VARIANT_QUATERNION,
            GRADIENT_ANALYTIC if params.gradient == "analytic" else GRADIENT_NUMERIC,
            MODE_ACCEL if accel_mode else MODE_GYRO,
            1 if position_tracked else 0,
        ],
        dtype=np.int64,
    )
    gains = np.array(
        [
            params.period,
            params.position_gain,
            params.orientation_gain,
            params.damping,
            params.null_space_gain,
            params.gradient_step,
            params.yaw_return_gain,
            params.position_return_gain,
            *neutral_position,
            params.null_space_ramp,
            params.drift_range,
        ],
        dtype=np.float64,
    )
    drift = np.zeros(nv)
    a_max = robot.a_max if acceleration_limits is None else np.asarray(acceleration_limits, dtype=np.float64)
    if a_max.shape != (nv,):
        raise RobotError(f"acceleration_limits: expected {nv} values (+inf = not held), got shape {a_max.shape}")
    limits = tuple(readonly_view(a) for a in (robot.q_min, robot.q_max, robot.v_max, a_max))
    t = readonly_view(reference.t)
    inputs = tuple(
        readonly_view(a)
        for a in (reference.position, reference.velocity, reference.rotation, reference.angular_velocity)
    )
    state_q = np.array(robot.neutral_q if q_start is None else q_start, dtype=np.float64)
    if state_q.shape != (nv,):
        raise RobotError(f"q_start: expected {nv} joint angles, got shape {state_q.shape}")
    state_dq = np.zeros(nv)
    if redundant and not accel_mode:
        drift = drift_velocity(robot, state_q, params.drift_speed, params.drift_groups,
                               params.drift_double)
    position_target = np.array(neutral_position, dtype=np.float64)
    drift_state = np.ones(2)  # heading, factor
    first_step = np.full((3, nv), -1, dtype=np.int64)
    counts = np.zeros((3, nv), dtype=np.int64)
    diverged = np.full(1, -1, dtype=np.int64)
    q_out = np.empty((steps, nv))
    dq_out = np.empty((steps, nv))
    position_error = np.empty((steps, 3))
    orientation_error = np.empty(steps)
    manip = np.empty(steps)
    yaw = np.empty(steps)

    block = steps if progress is None and on_block is None else max(MIN_BLOCK_STEPS, -(-steps // 100))
    for start in range(0, steps, block):
        stop = min(steps, start + block)
        _clik_block(
            start,
            stop,
            chain.arrays(),
            limits,
            t,
            *inputs,
            options,
            gains,
            drift,
            drift_state,
            position_target,
            state_q,
            state_dq,
            first_step,
            counts,
            diverged,
            q_out,
            dq_out,
            position_error,
            orientation_error,
            manip,
            yaw,
        )
        if on_block is not None:
            on_block(q_out, stop)
        if progress is not None:
            progress(stop / steps if stop < steps else start / steps)
    if progress is not None:
        progress(1.0)
    result = ClikResult(
        np.array(reference.t, dtype=float),
        q_out,
        dq_out,
        position_error,
        orientation_error,
        manip,
        yaw,
        _limit_events(robot, reference.t, first_step, counts),
        None if diverged[0] < 0 else float(reference.t[diverged[0]]),
        position_tracked,
    )
    freeze_arrays(result.t, result.q, result.dq, result.position_error, result.orientation_error)
    freeze_arrays(result.manipulability, result.yaw)
    return result


def warm_up(robot: Robot | None = None) -> None:
    """Compile (or load from the numba cache) the loop, on a few steps of a static reference."""
    if robot is None:
        from pipeline.kinematics.robots import load_robot

        robot = load_robot("smart_six")
    steps, period = 3, 0.002
    neutral = robot.sensor_placement(robot.neutral_q)
    reference = TaskReference(
        period * np.arange(steps),
        np.repeat(neutral.translation[None], steps, axis=0),
        np.zeros((steps, 3)),
        np.repeat(neutral.rotation[None], steps, axis=0),
        np.zeros((steps, 3)),
        "accel",
    )
    run_clik_fast(robot, reference, ClikParams(backend="fast"))
