"""Joint torques of the predicted motion: inverse dynamics (``pinocchio.rnea``) with the payload on the flange,
per joint with the time of the peak, against the robot's torque limits and the wrist's payload-moment limits.

The payload (sensor + bracket, :class:`~pipeline.rig.params.PayloadParams`, given in the sensor frame S) is added
to the body of the last joint in a copy of the model. RNEA is linear in the inertial parameters, so the torque
splits exactly into the arm's own share and the payload's share; the payload share is what a manufacturer's
"allowable wrist moment" limits (SMART SiX 6-1.4: axes 4/5/6 11.7/11.7/5.8 N·m, DESIGN.md).

Limits, in this order: ``RobotSpec.torque_limits`` when the robot model provides it (None = not published);
otherwise, for the UR arms, the URDF ``effort`` values of example-robot-data's ur_description (UR5 150/150/150/
28/28/28 N·m, UR10 330/330/150/54/54/54 N·m); otherwise none. The SMART SiX URDF's efforts are placeholders
(1000 N·m) and are never used as limits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pipeline.errors import RobotError
from pipeline.kinematics.compiled.chain import SerialChain, chain_from_model
from pipeline.kinematics.compiled.dynamics import inverse_dynamics_fast, inverse_dynamics_fast_many
from pipeline.kinematics.robots import Robot
from pipeline.rig.params import PayloadParams

_URDF_EFFORTS_ARE_LIMITS = ("ur5", "ur10", "ur5e", "ur10e")
"""Robots whose URDF effort values are published joint torque limits (ROS-Industrial ur_description; UR's ROS 2
description for the e-series)."""
_MISSING = object()


@dataclass(frozen=True, eq=False)
class TorqueResult:
    """Joint torques along a motion and their peaks against the limits (None where no limit is known)."""

    joint_names: tuple[str, ...]
    torque: np.ndarray  # (M, n) N·m, arm + payload
    payload_torque: np.ndarray  # (M, n) N·m, the payload's share alone
    peak: tuple[float, ...]  # N·m, peak |torque| per joint
    peak_time: tuple[float, ...]  # s
    limit: tuple[float | None, ...]  # N·m
    limit_source: str
    payload_peak: tuple[float, ...]  # N·m, peak |payload share| per joint
    payload_peak_time: tuple[float, ...]
    payload_limit: tuple[float | None, ...]  # N·m (allowable payload moments)
    arm_has_inertia: bool  # False when the robot model has no link masses (RNEA then sees the payload only)
    payload_limit_source: str = "allowable payload moment"  # where payload_limit comes from (RobotSpec)

    @property
    def ratio(self) -> tuple[float | None, ...]:
        """Peak |τ| / limit per joint (None without a limit)."""
        return tuple(None if lim is None else p / lim for p, lim in zip(self.peak, self.limit, strict=True))

    @property
    def payload_ratio(self) -> tuple[float | None, ...]:
        """Peak |payload share| / allowable payload moment per joint (None without a limit)."""
        return tuple(
            None if lim is None else p / lim for p, lim in zip(self.payload_peak, self.payload_limit, strict=True)
        )

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (peaks, times, limits; no time series)."""
        return {
            "joint_names": list(self.joint_names),
            "peak_nm": list(self.peak),
            "peak_time_s": list(self.peak_time),
            "limit_nm": list(self.limit),
            "ratio": list(self.ratio),
            "limit_source": self.limit_source,
            "payload_peak_nm": list(self.payload_peak),
            "payload_peak_time_s": list(self.payload_peak_time),
            "payload_limit_nm": list(self.payload_limit),
            "payload_ratio": list(self.payload_ratio),
            "payload_limit_source": self.payload_limit_source,
            "arm_has_inertia": self.arm_has_inertia,
        }


def payload_inertia(robot: Robot, payload: PayloadParams) -> pin.Inertia:
    """The payload's spatial inertia expressed in the frame of the last joint (S → joint via the sensor frame)."""
    ixx, iyy, izz, ixy, ixz, iyz = payload.inertia
    rotational = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    in_sensor = pin.Inertia(payload.mass, np.array(payload.center_of_mass, dtype=float), rotational)
    sensor_in_joint = robot.model.frames[robot.sensor_frame_id].placement
    return sensor_in_joint.act(in_sensor)


def model_with_payload(robot: Robot, payload: PayloadParams, arm: bool = True) -> pin.Model:
    """A copy of the robot's model with the payload added to the last joint's body (``arm=False``: every link
    massless, the payload alone)."""
    model = pin.Model(robot.model)
    last = model.njoints - 1
    if not arm:
        for j in range(1, model.njoints):
            model.inertias[j] = pin.Inertia.Zero()
    model.inertias[last] = model.inertias[last] + payload_inertia(robot, payload)
    return model


def inverse_dynamics(model: pin.Model, q: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """τ_k = RNEA(q_k, q̇_k, q̈_k) for every sample (M, n), gravity = ``model.gravity``."""
    data = model.createData()
    torque = np.empty((q.shape[0], model.nv))
    for k in range(q.shape[0]):
        torque[k] = pin.rnea(model, data, q[k], velocity[k], acceleration[k])
    return torque


CHUNK = 65_536
"""Samples per block of :func:`joint_torques` (float64 temporaries of a few MB, whatever the run's length)."""


class _Peaks:
    """Running peak |value| per column and the sample where it occurs, fed block by block."""

    def __init__(self, n: int) -> None:
        self.value = np.full(n, -1.0)
        self.index = np.zeros(n, dtype=int)

    def update(self, start: int, block: np.ndarray) -> None:
        at = np.argmax(np.abs(block), axis=0)
        values = np.abs(block[at, np.arange(block.shape[1])])
        better = values > self.value  # strict: the first occurrence wins, as np.argmax over the whole series
        self.value[better] = values[better]
        self.index[better] = start + at[better]

    def result(self, t: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return tuple(float(v) for v in self.value), tuple(float(t[i]) for i in self.index)


def torque_limits(robot: Robot) -> tuple[tuple[float | None, ...], str]:
    """Per-joint torque limits (N·m, None = not published) and where they come from."""
    n = robot.model.nv
    spec = robot.spec
    limits = getattr(spec, "torque_limits", _MISSING)  # the robots branch adds RobotSpec.torque_limits
    if limits is not _MISSING:
        if limits is None:
            return (None,) * n, f"{spec.name}: no published joint torque limits"
        # named as the messages name it (issue 24): "ur10: UR: published maximum joint torque"
        source = getattr(spec, "torque_limit_source", "RobotSpec.torque_limits")
        return tuple(None if v is None else float(v) for v in limits), f"{spec.name}: {source}"
    if spec.name in _URDF_EFFORTS_ARE_LIMITS:
        return tuple(float(v) for v in robot.model.effortLimit), f"{spec.name}: URDF effort (ur_description)"
    return (None,) * n, f"{spec.name}: no published joint torque limits"


def payload_moment_limits(robot: Robot) -> tuple[float | None, ...]:
    """Allowable payload moments per joint (N·m, None where none is published): ``RobotSpec.payload_moment_limits``
    when the robot model provides it; the SMART SiX 6-1.4 manual's wrist values otherwise."""
    n = robot.model.nv
    limits: Sequence[float | None] | None = getattr(robot.spec, "payload_moment_limits", None)
    if limits is None and robot.spec.name == "smart_six":
        # Comau SMART SiX Specifiche Tecniche CR00757447_it-03/0109: allowable wrist moments axes 4/5/6 (DESIGN.md)
        limits = (None, None, None, 11.7, 11.7, 5.8)
    if limits is None:
        return (None,) * n
    return tuple(None if v is None else float(v) for v in limits)


class TorqueAccumulator:
    """:func:`joint_torques` fed block by block (so that no full-length float64 temporary is needed): ``add``
    the (q, q̇, q̈) of consecutive blocks, then ``result``."""

    def __init__(self, robot: Robot, payload: PayloadParams, samples: int, series_dtype: type = np.float64,
                 keep_series: bool = True) -> None:
        """``keep_series=False``: only the peaks (what the verdict, report.json and campaigns read) are kept, the
        series are (0, n) arrays (a one-shot run shows no plot: 86 MB fewer on an hour-long run)."""
        self.robot = robot
        self.arm_has_inertia = any(robot.model.inertias[j].mass > 0.0 for j in range(1, robot.model.njoints))
        self.payload_model = model_with_payload(robot, payload, arm=False)
        n = robot.model.nv
        self.keep_series = keep_series
        stored = samples if keep_series else 0
        self.payload_only = np.empty((stored, n), dtype=series_dtype)
        self.torque = np.empty((stored, n), dtype=series_dtype) if self.arm_has_inertia else self.payload_only
        self.total_peaks, self.payload_peaks = _Peaks(n), _Peaks(n)
        try:  # compiled RNEA for a serial revolute chain (same torques as pinocchio.rnea, ~3x faster per pass)
            self.chain: SerialChain | None = chain_from_model(robot.model, robot.sensor_frame_id, robot.spec.name)
        except RobotError:
            self.chain = None  # any other model: pinocchio.rnea sample by sample

    def _rnea(self, model: pin.Model, q: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        if self.chain is None:
            return inverse_dynamics(model, q, velocity, acceleration)
        return inverse_dynamics_fast(self.chain, model, q, velocity, acceleration)

    def add(self, start: int, q: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> None:
        """Torques of the samples ``start`` … ``start + len(q) - 1``."""
        self.record(start, *self.compute(q, velocity, acceleration))

    def compute(self, q: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray | None]:
        """(payload share, arm's own share or None for a massless arm) of the samples (q, q̇, q̈): nothing is
        recorded, so blocks may be computed on several threads (the compiled RNEA releases the GIL) and then
        :meth:`record`-ed in time order."""
        if self.arm_has_inertia and self.chain is not None:  # one pass of the motion recursion for both
            payload_block, total_block = inverse_dynamics_fast_many(
                self.chain, (self.payload_model, self.robot.model), q, velocity, acceleration)
        else:
            payload_block = self._rnea(self.payload_model, q, velocity, acceleration)
            total_block = self._rnea(self.robot.model, q, velocity, acceleration) if self.arm_has_inertia else None
        return payload_block, total_block

    def record(self, start: int, payload_block: np.ndarray, total_block: np.ndarray | None) -> None:
        """Peaks (and series) of a block from :meth:`compute` starting at sample ``start``; blocks in time order
        (the first occurrence of a peak wins, as over the whole series)."""
        block = slice(start, start + payload_block.shape[0])
        self.payload_peaks.update(start, payload_block)
        if self.keep_series:
            self.payload_only[block] = payload_block
        if total_block is not None:  # RNEA is linear in the inertial parameters: arm + payload
            total_block += payload_block
            self.total_peaks.update(start, total_block)
            if self.keep_series:
                self.torque[block] = total_block
        else:  # the same array: a massless arm carries only the payload
            self.total_peaks.update(start, payload_block)

    def result(self, t: np.ndarray) -> TorqueResult:
        robot = self.robot
        peak, peak_time = self.total_peaks.result(t)
        payload_peak, payload_time = self.payload_peaks.result(t)
        limits, source = torque_limits(robot)
        torque, payload_only = self.torque, self.payload_only
        for array in (torque, payload_only):
            array.flags.writeable = False
        return TorqueResult(
            joint_names=tuple(robot.joint_names),
            torque=torque,
            payload_torque=payload_only,
            peak=peak,
            peak_time=peak_time,
            limit=limits,
            limit_source=source,
            payload_peak=payload_peak,
            payload_peak_time=payload_time,
            payload_limit=payload_moment_limits(robot),
            payload_limit_source=getattr(robot.spec, "payload_moment_limit_source", "allowable payload moment"),
            arm_has_inertia=self.arm_has_inertia,
        )


def joint_torques(
    robot: Robot,
    payload: PayloadParams,
    t: np.ndarray,
    q: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    series_dtype: type = np.float64,
) -> TorqueResult:
    """Torques along (q, q̇, q̈) sampled at ``t`` with ``payload`` on the flange, peaks and limits per joint.

    Computed in blocks of :data:`CHUNK` samples in float64; the peaks come from the float64 values, the stored
    series are ``series_dtype`` (float32 halves them where they are only displayed)."""
    accumulator = TorqueAccumulator(robot, payload, q.shape[0], series_dtype)
    for start in range(0, q.shape[0], CHUNK):
        block = slice(start, start + CHUNK)
        accumulator.add(start, q[block], velocity[block], acceleration[block])
    return accumulator.result(t)
