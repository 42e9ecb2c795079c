"""Gyro-mode null-space drift: spend the free sensor position so that the pitch joints never reverse.

In gyro mode the CLIK tracks the attitude only (3-DOF task); the sensor position is the redundant part
(DESIGN.md, "the sensor position does not matter to a gyro"). On a real arm a joint whose commanded speed
crosses zero or creeps below ~1 mrad/s meets static friction: it sticks, then slips (issue 18: SMART SiX
traction gyro, joint 5 in an ~8 Hz stick–slip cycle; a twin without friction reproduces wy to 0.7 %, with
friction 4–39 %). The drift adds a constant joint velocity b to the null-space objective q̇₀ of eq. (13),

    q̇ = J*(ω_d + K_o e_o) + (I − J*J) (k_0 ∇w − k_p0 J_pᵀ(p − p_t) + b),   ṗ_t = J_p (I − J*J) b,

so every pitch joint keeps one sign of speed while the attitude task is untouched (b acts in the null space
only). The position-return target p_t follows the sensor's drift, so the return term k_p0 does not cancel b; it
still holds the other null-space directions. When p_t has moved ``drift_range`` from the neutral position, or a
drifting joint comes within :data:`LIMIT_MARGIN` of a position limit, b changes sign (early by the ramp's own
travel, |ṗ_t|·REVERSAL_TIME/4, so that the sensor turns at the range), ramped linearly over
:data:`REVERSAL_TIME` (a step from +b to −b in one 2-ms cycle hit the UR10's acceleration limits): one slow
reversal per ``drift_range`` of travel instead of one per vibration cycle.

The drift direction: the pitch joints are the largest group of joints whose axes are parallel at the start pose
(SMART SiX 2, 3, 5; UR10 2, 3, 4); ``drift_groups="parallel"`` (the default) drifts every such group, also
joints 1 and 6 (vertical at the neutral pose of both arms: the base turns, the flange turns back). Rotations
about parallel axes add, so a joint velocity with Σ σ_i c_i = 0 over the group (σ_i = ±1 the axis direction
against the group's first) leaves the attitude unchanged. The pattern is c = (+1, +1, −2) for three joints (the
last joint along the chain, the wrist pitch joint: SMART SiX 5, UR10 4, taking the remainder; ``drift_double``
"last", the default) or (+1, −2, +1) (the middle one, "middle", the pattern before), (+1, −1) for two, scaled so
the smallest |b_i| is ``drift_speed``. Each group's sign follows the manipulability gradient at the start pose,
the way the null space already moves in the first seconds, so the start's climb and the drift do not meet in a
reversal.

Why the wrist pitch joint takes the double share (issue 18, i18g): on the first play of the model-only command
(harder twin, braking gyro 60 s, the "middle" pattern, friction on one joint at a time) the wrist pitch joint's
friction costs wy most — UR10 joint 4 7.99 → 10.98 % (joints 2, 3: 8.29, 8.25 %), SMART SiX joint 5 9.03 →
10.78 % (joints 2, 3: 9.09, 9.00 %) — and it is the pitch joint that reversed most (UR10 joint 4: 21 sign changes
against 3 and 8). The roll joint (UR10 5, SMART SiX 4: the only axis along world x at the neutral pose) carries
wx and is outside every group: no drift can reach it, Σ b_i z_i = 0 forces its b_i to 0 as long as joint 6
stays parallel to joint 1.

Measured (issue 18; ``bench/rig_loop.py --only gyro``, 60 s, harder twin, wy after five updates on the twin's own
gyro): without the drift SMART SiX braking 2.98 %, traction 38.8 %, UR10 braking 4.03 %, traction 14.2 %; with
5 mrad/s on every group, the middle pattern, 1.81, 0.89, 2.98, 1.21 % (UR10 traction wx 2.17 %), and wx, wz lower
in every case too. The pitch joints alone left wz of UR10 traction worse (2.95 against 1.91 %). The wrist
pattern: README "The rig loop" (i18g's table).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin

from pipeline.kinematics.manipulability import manipulability_gradient_analytic
from pipeline.kinematics.robots import Robot

LIMIT_MARGIN = 0.05  # rad: a drifting joint this close to a position limit reverses the drift
REVERSAL_TIME = 2.0  # s: a reversal ramps b from +b to −b over this time (a step would hit acceleration limits)
_PARALLEL = 1e-6  # |z_i × z_j| below this: parallel axes

DriftDouble = Literal["middle", "last"]  # which joint of a parallel-axis group drifts at double speed


def parallel_axis_groups(axes: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The groups of ≥ 2 parallel joint axes (rows of ``axes``, unit vectors in A), largest first: joint indices
    and the direction signs σ_i (±1 against the group's first axis)."""
    groups: list[list[int]] = []
    for first in range(axes.shape[0]):
        if any(first in group for group in groups):
            continue
        group = [j for j in range(first, axes.shape[0]) if np.linalg.norm(np.cross(axes[first], axes[j])) < _PARALLEL]
        if len(group) >= 2:
            groups.append(group)
    groups.sort(key=len, reverse=True)
    return [(np.array(g, dtype=int), np.sign(axes[g] @ axes[g[0]])) for g in groups]


def drift_pattern(count: int, double: DriftDouble = "last") -> np.ndarray:
    """Coefficients c (Σ c = 0, min |c| = 1) over ``count`` ≥ 2 parallel joints (in chain order).

    ``double`` says which joint takes the remainder: "middle" — alternating signs, the first negative one taking
    it (3 joints: +1, −2, +1; 2: +1, −1; 4: +1, −1, +1, −1); "last" — the joint farthest out along the chain (the
    wrist pitch joint of a pitch group) runs at (count − 1)× the speed against the others (3 joints: +1, +1, −2;
    2: +1, −1)."""
    if double == "last":
        c = np.ones(count)
        c[-1] = 1.0 - count
        return c
    c = np.array([1.0 if i % 2 == 0 else -1.0 for i in range(count)])
    c[1] -= c.sum()
    return c


def drift_velocity(robot: Robot, q_start: np.ndarray, speed: float,
                   groups: Literal["pitch", "parallel"] = "pitch", double: DriftDouble = "last") -> np.ndarray:
    """The joint velocity b of the drift (rad/s, one per joint; zeros when ``speed`` is 0 or the arm has no two
    parallel axes at ``q_start``). The attitude rate it causes is zero: Σ_i b_i z_i = 0 over each group.
    ``groups``: "pitch" — the largest group only (the pitch joints); "parallel" — every group of parallel axes
    (also joints 1 and 6, both vertical at the neutral pose of SMART SiX and UR10: the base turns and the flange
    turns back). ``double``: which joint of a group takes the remainder (:func:`drift_pattern`; why "last": the
    module docstring)."""
    b = np.zeros(robot.model.nv)
    if speed <= 0.0:
        return b
    model = robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q_start)
    pin.updateFramePlacement(model, data, robot.sensor_frame_id)
    jacobian = pin.getFrameJacobian(model, data, robot.sensor_frame_id, pin.LOCAL_WORLD_ALIGNED)
    found = parallel_axis_groups(jacobian[3:].T)
    _, gradient = manipulability_gradient_analytic(model, data, np.asarray(q_start, dtype=float))
    for joints, signs in found[:1] if groups == "pitch" else found:
        part = np.zeros_like(b)
        part[joints] = speed * signs * drift_pattern(joints.size, double)
        b += -part if float(gradient @ part) < 0.0 else part
    return b
