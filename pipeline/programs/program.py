"""The robot program model: one joint trajectory from home, through the replay, back home.

    home → approach → dwell → fade-in → replay → fade-out → dwell → retreat → home

sampled at the controller period in the URDF joint convention.  The controller's own joint convention (signs and
zero offsets, :mod:`pipeline.kinematics.conventions`) is applied only when a format writes the program, and undone
when the checker reads it back.

- approach / retreat: :func:`pipeline.programs.moves.rest_to_rest` (ruckig, time-optimal, jerk-limited);
- dwell: the arm held still where the fade-in starts (the fade-out ends), so it settles before the replay;
- fade-in / fade-out: :mod:`pipeline.programs.fades` (the replay starts and ends at rest, untouched itself);
- replay: the run's ``cmd_<joint>`` (pre-compensated command) when present, else ``q_<joint>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pydantic

from pipeline.arrays import readonly_view
from pipeline.errors import ParameterError, RobotError
from pipeline.paramtypes import frozen_params
from pipeline.programs.fades import end_state, fade_in, fade_out
from pipeline.programs.moves import rest_to_rest
from pipeline.programs.rundir import RunData, tracking_model

if TYPE_CHECKING:  # pinocchio: an export imports it beside the table parse (issue 23)
    from pipeline.kinematics.robots import Robot

PHASES = ("approach", "dwell", "fade-in", "replay", "fade-out", "dwell-end", "retreat")


@frozen_params
class ProgramParams:
    """How a run becomes a robot program.

    home_deg: home pose in degrees **in the controller's joint convention** (the values the robot's teach pendant
        shows); None = the manufacturer's calibration/home pose (:func:`pipeline.kinematics.conventions.home_pose`).
    fade: length of the fade-in and of the fade-out, s (0 only for a replay that already starts and ends at rest;
        the checker refuses anything else).
    dwell: time held still before and after the replay, s.
    velocity_scale, acceleration_scale: fraction of each joint's velocity / acceleration limit the approach and
        retreat may use (0.5 by default, like a 50 % override for a first move next to a sensor rig; 1 = the
        time-optimal move at the limits).
    payload_mass: mass of what the flange carries, kg, for the checker's torques (None: the run's
        ``rig.payload``, else the default sensor + bracket of :class:`pipeline.rig.params.PayloadParams`).
    jerk_time: the jerk limit is the (scaled) acceleration limit reached in this time, s.  No public jerk limits
        exist for the SMART SiX or the UR arms; 0.1 s is an estimate (it keeps the jerk-limited ramp short
        compared with a typical 0.3–0.5 s acceleration phase of these arms).
    goal_rate: ``ros2`` goals only: points per second of the written goal, at least (every k-th controller cycle,
        the largest k with k·period ≤ 1/goal_rate; :mod:`pipeline.programs.decimate`).  100 Hz by default: ten
        points per cycle of the run's highest band frequency (``metrics.band_hz``, 10 Hz by default);
        joint_trajectory_controller interpolates between points at its own update rate.  None: the full-rate
        goal, one point per controller cycle.
    """

    home_deg: tuple[float, float, float, float, float, float] | None = None
    fade: float = pydantic.Field(2.0, ge=0.0, le=60.0)
    dwell: float = pydantic.Field(1.0, ge=0.0, le=60.0)
    velocity_scale: float = pydantic.Field(0.5, gt=0.0, le=1.0)
    acceleration_scale: float = pydantic.Field(0.5, gt=0.0, le=1.0)
    jerk_time: float = pydantic.Field(0.1, gt=0.0, le=2.0)
    payload_mass: float | None = pydantic.Field(None, ge=0.0, le=100.0)  # kg; None: the run's rig.payload mass
    goal_rate: float | None = pydantic.Field(100.0, ge=1.0, le=10_000.0)  # Hz, ros2 goals; None: every cycle


@dataclass(frozen=True)
class ProgramPhase:
    """Samples [start, stop) of the program that belong to phase ``name``."""

    name: str
    start: int
    stop: int


@dataclass(frozen=True, eq=False)
class Program:
    """A complete robot program in URDF joint angles (rad) at ``period`` seconds per row.

    ``q[k]`` is the command of controller cycle k at program time k·period.  ``replay_offset`` is the program
    time of the run's t = 0 (so run time t is program time t + replay_offset).  ``predicted`` is the predicted
    actual joint angles over the whole program (the command itself without a rig model, see
    ``predicted_source``; also the command when the program was built without a prediction, which only the
    rosbag2 export carries: the rig tracking model over an hour-long program costs a second, importing
    scipy.signal another).
    """

    robot: str
    joint_names: tuple[str, ...]
    period: float
    q: np.ndarray
    home: np.ndarray
    phases: tuple[ProgramPhase, ...]
    source: str
    fade: float
    replay_offset: float
    run_name: str
    predicted: np.ndarray
    predicted_source: str
    replay_start_speed: float  # rad/s, largest |q̇| at the replay's first sample
    replay_end_speed: float
    payload: Any = None  # PayloadParams the checker's torques use (None: the default sensor + bracket)

    def __post_init__(self) -> None:
        for key in ("q", "home", "predicted"):
            object.__setattr__(self, key, readonly_view(np.asarray(getattr(self, key), dtype=float)))

    @property
    def n(self) -> int:
        return int(self.q.shape[0])

    @property
    def t(self) -> np.ndarray:
        """Program time of every row, s."""
        return np.arange(self.n) * self.period

    @property
    def duration(self) -> float:
        return (self.n - 1) * self.period

    def phase(self, name: str) -> ProgramPhase:
        for phase in self.phases:
            if phase.name == name:
                return phase
        raise KeyError(name)

    def phase_mask(self, *names: str) -> np.ndarray:
        """Boolean (n,): True on rows that belong to one of ``names``."""
        mask = np.zeros(self.n, dtype=bool)
        for phase in self.phases:
            if phase.name in names:
                mask[phase.start : phase.stop] = True
        return mask


def resolve_home(robot: Robot, home_deg: tuple[float, ...] | None) -> np.ndarray:
    """Home pose in URDF radians: ``home_deg`` (controller convention, degrees) or the manufacturer's pose."""
    from pipeline.kinematics.conventions import home_pose, joint_convention

    if home_deg is None:
        home = np.asarray(home_pose(robot.spec.name), dtype=float)
    else:
        if len(home_deg) != 6 or not all(math.isfinite(v) for v in home_deg):
            raise ParameterError("--home: give six finite joint angles in degrees, e.g. --home 0,0,-90,0,90,0")
        home = joint_convention(robot.spec.name).from_controller(np.deg2rad(np.asarray(home_deg, dtype=float)))
    j = robot.joint_outside_limits(home)
    if j is not None:
        raise ParameterError(
            f"--home: {robot.joint_names[j]} at {np.degrees(home[j]):.2f}° (URDF) is outside its limits "
            f"[{np.degrees(robot.q_min[j]):.1f}°, {np.degrees(robot.q_max[j]):.1f}°]; choose a home inside them"
        )
    return home


def build_program(run: RunData, params: ProgramParams | None = None, predict: bool = True) -> Program:
    """The complete program of ``run``: approach, dwell, fade-in, replay, fade-out, dwell, retreat.

    ``predict=False``: no predicted actual joints (``predicted`` is the command, ``predicted_source`` says so) —
    for a format that does not carry them (c4g, ur, ros2)."""
    params = ProgramParams() if params is None else params
    from pipeline.kinematics.robots import load_robot

    robot = load_robot(run.robot)
    home = resolve_home(robot, params.home_deg)
    period = run.period
    replay = np.asarray(run.command, dtype=float)
    for label, row in (("first", replay[0]), ("last", replay[-1])):
        outside = np.flatnonzero((row < robot.q_min - 1e-9) | (row > robot.q_max + 1e-9))
        if outside.size:
            j = int(outside[0])
            raise RobotError(f"run: the replay's {label} sample has {robot.joint_names[j]} outside its limits")
    head = fade_in(replay, period, params.fade)
    tail = fade_out(replay, period, params.fade)
    start_pose = head[0] if head.shape[0] else replay[0]  # where the fade-in starts, at rest
    end_pose = tail[-1] if tail.shape[0] else replay[-1]
    for label, pose in (("fade-in starts", start_pose), ("fade-out ends", end_pose)):
        outside = np.flatnonzero((pose < robot.q_min) | (pose > robot.q_max))
        if outside.size:
            j = int(outside[0])
            raise ParameterError(f"--fade: the {label} with {robot.joint_names[j]} outside its limits "
                                 f"({np.degrees(pose[j]):.2f}° URDF); use a shorter fade")
    scales = (params.velocity_scale, params.acceleration_scale, params.jerk_time)
    approach = rest_to_rest(robot, home, start_pose, period, *scales)
    retreat = rest_to_rest(robot, end_pose, home, period, *scales)
    dwell_steps = int(round(params.dwell / period))
    dwell = np.repeat(start_pose[None, :], dwell_steps, axis=0)
    dwell_end = np.repeat(end_pose[None, :], dwell_steps, axis=0)
    # the approach's last row is the start pose: it is the first dwell row (or the fade's) — no duplicate sample
    pieces = [
        ("approach", approach[:-1]),
        ("dwell", dwell),
        ("fade-in", head),
        ("replay", replay),
        ("fade-out", tail),
        ("dwell-end", dwell_end),
        ("retreat", retreat[1:]),
    ]
    phases = []
    index = 0
    for name, block in pieces:
        phases.append(ProgramPhase(name, index, index + block.shape[0]))
        index += block.shape[0]
    q = np.concatenate([block for _, block in pieces], axis=0)
    replay_phase = phases[3]
    predicted, predicted_source = _prediction(run, q, replay_phase) if predict else (q, NOT_PREDICTED)
    _, v0, _ = end_state(replay, period, at_start=True)
    _, vn, _ = end_state(replay, period, at_start=False)
    return Program(
        robot=run.robot, joint_names=robot.joint_names, period=period, q=q, home=home, phases=tuple(phases),
        source=run.source, fade=head.shape[0] * period, replay_offset=replay_phase.start * period,
        run_name=run.name, predicted=predicted, predicted_source=predicted_source,
        replay_start_speed=float(np.max(np.abs(v0))), replay_end_speed=float(np.max(np.abs(vn))),
        payload=_payload(run, params),
    )


NOT_PREDICTED = "not computed: the command (the format carries no prediction; rosbag2 does)"


def _prediction(run: RunData, q: np.ndarray, replay: ProgramPhase) -> tuple[np.ndarray, str]:
    """The program's predicted actual joints and what they are: the rig tracking model of report.json over the
    whole program, else the run's ``qa_*`` during the replay and the command elsewhere, else the command."""
    model = tracking_model(run.rig)
    if model is not None and model.joints == 6:
        from pipeline.rig.tracking import simulate_tracking

        return simulate_tracking(model, q, run.period), "rig tracking model of report.json applied to the whole program"
    if run.predicted is not None:
        predicted = q.copy()
        predicted[replay.start : replay.stop] = run.predicted
        return predicted, "qa_<joint> of the run during the replay, the command elsewhere"
    return q, "the command (the run has no rig model: ideal tracking)"


def _payload(run: RunData, params: ProgramParams) -> Any:
    """The run's payload (default sensor + bracket without one) with ``params.payload_mass`` applied."""
    import dataclasses

    from pipeline.rig.params import PayloadParams

    payload = run.payload if run.payload is not None else PayloadParams()
    if params.payload_mass is not None:
        payload = dataclasses.replace(payload, mass=params.payload_mass)
    return payload
