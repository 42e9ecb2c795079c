"""Types shared by the CLIK and virtual-IMU paths (reference in pinocchio, compiled in ``compiled/``).

Both paths import from here and neither imports the other's types, so the reference modules
(:mod:`pipeline.kinematics.clik`, :mod:`pipeline.kinematics.imu`) can dispatch to
:mod:`pipeline.kinematics.compiled` without an import circle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

import numba
import numpy as np
from pydantic import Field

from pipeline.paramtypes import frozen_params

ProgressCallback = Callable[[float], None]


class MotionLike(Protocol):
    """What the CLIK needs of a washout motion (pipeline.washout.modes.MotionReference has it)."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    rotation: np.ndarray
    angular_velocity: np.ndarray
    mode: Literal["accel", "gyro"]


@frozen_params
class ClikParams:
    """CLIK gains and settings (paper eq. 3, 11, 13).

    ``yaw_return_gain`` defaults high (30 1/s): in accel mode a yawed sensor mixes the x and y translation
    channels, and on ``traction`` the yaw drift the manipulability gradient causes with k_ψ = 2 (0.39°) cut the
    minimum fx coherence (0.2–10 Hz) to 0.93; with 30 the drift is 0.06° and the coherence 0.997, while the
    gradient still pushes the arm away from singular poses, where it grows.
    """

    variant: Literal["quaternion", "manipulability"] = "manipulability"
    period: float = Field(0.002, gt=1e-4, le=0.02)  # s, controller period T
    position_gain: float = Field(50.0, gt=0, le=5000)  # K_p, 1/s
    orientation_gain: float = Field(50.0, gt=0, le=5000)  # K_o, 1/s
    damping: float = Field(1e-3, ge=0, le=1)  # k of the damped pseudo-inverse
    null_space_gain: float = Field(0.5, ge=0, le=100)  # k_0 of eq. (13), rad/s per unit of ∇w
    gradient: Literal["analytic", "numeric"] = "analytic"  # ∇w via kinematic Hessians or eq. (14)
    gradient_step: float = Field(1e-6, gt=0, le=1e-2)  # Δq of eq. (14), rad
    yaw_return_gain: float = Field(30.0, ge=0, le=1000)  # k_ψ, 1/s (accel mode, manipulability variant)
    position_return_gain: float = Field(2.0, ge=0, le=1000)  # k_p0, 1/s (gyro mode, manipulability variant)
    null_space_ramp: float = Field(1.0, ge=0, le=60)  # s over which the null-space term fades in (0 = at once)
    # gyro mode, manipulability variant: the smallest speed the null-space drift gives each drifting joint (rad/s,
    # 0 = off) and how far the sensor may drift before the drift reverses (m); see pipeline/kinematics/drift.py.
    # 6 mrad/s on every parallel-axis group, the wrist pitch joint at twice that: of the settings measured the one
    # that brought wx, wy and wz of all four 60-s gyro cases on the harder twin to ≤ 2 %, falling at every update
    # (bench/rig_loop.py --only gyro; README "The rig loop", issue 18, i18g); 5 mrad/s left UR10 traction wy
    # rising at the last update (1.78 → 1.90 %)
    drift_speed: float = Field(0.006, ge=0, le=0.05)
    drift_range: float = Field(0.15, gt=0, le=1.0)
    drift_groups: Literal["pitch", "parallel"] = "parallel"  # which parallel-axis groups drift (drift.py)
    # which joint of a group drifts at twice drift_speed: "last" — the one farthest out along the chain, the wrist
    # pitch joint (SMART SiX 5, UR10 4); "middle" (SMART SiX 3, UR10 3), the pattern before issue 18's i18g (drift.py)
    drift_double: Literal["middle", "last"] = "last"
    feedforward: Literal["step", "instant"] = "step"  # see task_reference
    backend: Literal["fast", "pinocchio"] = "fast"  # compiled serial-chain step or pinocchio reference

    def __post_init__(self) -> None:
        for name in ("position_gain", "orientation_gain"):
            if getattr(self, name) * self.period >= 1.0:
                raise ValueError(
                    f"{name} × period = {getattr(self, name) * self.period:.2f} must stay below 1 for a stable "
                    "Euler step; lower the gain or the period"
                )


@dataclass(frozen=True, eq=False)
class TaskReference:
    """Desired sensor pose in A on the controller grid (absolute, neutral pose included)."""

    t: np.ndarray  # (M,)
    position: np.ndarray  # (M,3) m
    velocity: np.ndarray  # (M,3) m/s
    rotation: np.ndarray  # (M,3,3) R_S^A
    angular_velocity: np.ndarray  # (M,3) rad/s in A
    mode: Literal["accel", "gyro"]


@dataclass(frozen=True)
class LimitEvent:
    """A joint limit that bound the motion: kind ∈ {position, velocity, acceleration}, 0-based joint."""

    kind: str
    joint: int
    joint_name: str
    first_time: float  # s
    steps: int  # number of controller steps that saturated

    def describe(self) -> str:
        return (
            f"joint {self.joint + 1} ({self.joint_name}) hit its {self.kind} limit at {self.first_time:.2f} s "
            f"({self.steps} controller steps)"
        )


@dataclass(frozen=True, eq=False)
class ClikResult:
    """Joint trajectory and tracking record at the controller rate."""

    t: np.ndarray  # (M,) s
    q: np.ndarray  # (M,6) rad
    dq: np.ndarray  # (M,6) rad/s: commanded q̇_k = (q_{k+1} − q_k)/T
    position_error: np.ndarray  # (M,3) m, p_d − p_e before the step
    orientation_error: np.ndarray  # (M,) rad, angle of the tracked attitude error
    manipulability: np.ndarray  # (M,)
    yaw: np.ndarray  # (M,) rad, sensor yaw ψ (free in accel mode)
    events: tuple[LimitEvent, ...]
    diverged_at: float | None  # s, first time the tracking error exceeded 5 cm / 5°, or None
    position_tracked: bool = True  # False in gyro mode with the manipulability variant (position is free)



def freeze_arrays(*arrays: np.ndarray) -> None:
    for array in arrays:
        array.flags.writeable = False



@numba.njit(cache=True)
def null_space_ramp_factor(elapsed: float, ramp_time: float) -> float:
    """Smoothstep 3x² − 2x³ from 0 to 1 over ``ramp_time``: the null-space motion starts without a velocity
    step (at t = 0 the manipulability gradient would otherwise demand an instant joint speed)."""
    if ramp_time <= 0.0 or elapsed >= ramp_time:
        return 1.0
    x = max(0.0, elapsed / ramp_time)
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True, eq=False)
class ImuResult:
    """What the sensor on the simulated robot measures, in S."""

    t: np.ndarray  # (M,) s
    specific_force: np.ndarray  # (M,3) m/s²
    angular_rate: np.ndarray  # (M,3) rad/s
    sensor_position: np.ndarray  # (M,3) m in A (for display)
    sensor_rotation: np.ndarray  # (M,3,3) R_S^A (for display)
