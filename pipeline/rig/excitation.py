"""A safe joint excitation for identifying the rig (issue 9, item 5): multisines around the neutral pose.

Each joint gets a periodic multisine (Schroeder phases, a low crest factor) with log-spaced lines from
``f_min`` to ``f_max``; the line amplitudes fall as 1/f² above ``corner`` Hz, so the *acceleration* content is
flat where the tracking lag lives (a few Hz to tens of Hz) and the position content stays small.  A raised-cosine
fade of ``fade`` seconds at both ends starts and ends the motion at rest on the neutral pose.  The whole signal
of each joint is then scaled so that, measured by finite differences on the samples actually written (one per
controller cycle), its position stays within ``position_fraction`` of the margin to the nearer limit (and at most
``max_amplitude``), its speed within ``speed_fraction`` of the speed limit and its acceleration within
``acceleration_fraction`` of the acceleration limit.  Joint angles are in the URDF convention of the robot.

Slow reversals (issue 18): with ``reversal_segment`` > 0 s, the multisine is followed by one segment per joint,
in turn (the others held on the neutral pose), of slow faded sines at ``reversal_frequency`` with a peak speed of
``reversal_speed_fraction`` of the joint's speed limit (within the same position budget): every half cycle the
joint reverses slowly, which is where friction shows (stick-slip) and what ``workbench identify`` fits its
reversal-error model to.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import ParameterError
from pipeline.kinematics.conventions import joint_convention
from pipeline.kinematics.robots import Robot
from pipeline.storage.atomic import atomic_write_text


@dataclass(frozen=True)
class ExcitationParams:
    """Shape and safety margins of the excitation (SI units; fractions of the robot's limits)."""

    period: float = 0.002  # s, controller cycle; the CLI uses the robot's (RobotSpec.controller_period: C4G Open and
    # UR e-Series 2 ms, CB-series UR5/UR10 8 ms)
    duration: float = 40.0  # s, including the fades
    fade: float = 2.0  # s, raised-cosine fade-in and fade-out
    f_min: float = 0.2  # Hz, lowest line
    f_max: float = 25.0  # Hz, highest line (well above the expected tracking bandwidth)
    lines: int = 40  # sine lines per joint
    corner: float = 1.0  # Hz, above it the line amplitudes fall as 1/f² (flat acceleration spectrum)
    max_amplitude: float = math.radians(5.0)  # rad, peak excursion from the neutral pose
    position_fraction: float = 0.5  # of the margin between the neutral pose and the nearer joint limit
    speed_fraction: float = 0.5  # of the joint speed limit
    acceleration_fraction: float = 0.5  # of the joint acceleration limit
    seed: int = 1  # phase pattern per joint (Schroeder phases + a seeded offset per joint)
    reversal_segment: float = 0.0  # s per joint of slow reversals after the multisine (0: none)
    reversal_frequency: float = 0.5  # Hz, of the slow sines (a reversal every 1/(2f) s)
    reversal_speed_fraction: float = 0.1  # peak speed of the slow sines, of the joint speed limit

    def __post_init__(self) -> None:
        checks = (
            ("period", 1e-4 <= self.period <= 0.1, "between 0.1 ms and 100 ms"),
            ("duration", self.duration > 2 * self.fade + 1.0, "longer than both fades plus 1 s"),
            ("fade", self.fade > 0.0, "positive"),
            ("f_min", 0.0 < self.f_min < self.f_max, "positive and below f_max"),
            ("f_max", self.f_max < 0.25 / self.period, "below a quarter of the sample rate"),
            ("lines", 1 <= self.lines <= 1000, "between 1 and 1000"),
            ("corner", self.corner > 0.0, "positive"),
            ("max_amplitude", 0.0 < self.max_amplitude <= math.radians(30.0), "in (0, 30°]"),
        )
        for name, ok, need in checks:
            if not ok:
                raise ParameterError(f"excitation.{name}: {getattr(self, name)!r} must be {need}")
        if self.reversal_segment != 0.0 and not (2.0 / self.reversal_frequency <= self.reversal_segment <= 600.0):
            raise ParameterError(f"excitation.reversal_segment: {self.reversal_segment!r} s must be 0 or between "
                                 f"two cycles ({2.0 / self.reversal_frequency:g} s) and 600 s")
        if not 0.01 <= self.reversal_frequency <= 5.0:
            raise ParameterError(f"excitation.reversal_frequency: {self.reversal_frequency!r} must be in [0.01, 5] Hz")
        for name in ("position_fraction", "speed_fraction", "acceleration_fraction", "reversal_speed_fraction"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ParameterError(f"excitation.{name}: {value!r} must be in (0, 1]")


@dataclass(frozen=True)
class Excitation:
    """The joint trajectory (URDF convention) and how close it comes to each limit (peak / limit, per joint)."""

    t: np.ndarray  # (M,) s
    q: np.ndarray  # (M, 6) rad
    joint_names: tuple[str, ...]
    params: ExcitationParams
    position_use: np.ndarray  # peak |q - neutral| / margin to the nearer limit
    speed_use: np.ndarray  # peak |finite-difference speed| / speed limit
    acceleration_use: np.ndarray  # peak |finite-difference acceleration| / acceleration limit


def _multisine(t: np.ndarray, frequencies: np.ndarray, amplitudes: np.ndarray, phase_offset: float) -> np.ndarray:
    """Sum of sines with Schroeder phases φ_k = -π k(k-1)/K (low crest factor) plus a common offset."""
    k = np.arange(1, frequencies.size + 1)
    phases = -np.pi * k * (k - 1) / frequencies.size + phase_offset
    return np.sin(2.0 * np.pi * np.outer(t, frequencies) + phases) @ amplitudes


def _fade(t: np.ndarray, duration: float, fade: float) -> np.ndarray:
    rise = np.clip(t / fade, 0.0, 1.0)
    fall = np.clip((duration - t) / fade, 0.0, 1.0)
    return 0.25 * (1.0 - np.cos(np.pi * rise)) * (1.0 - np.cos(np.pi * fall))


def _reversals(robot: Robot, params: ExcitationParams, position_budget: np.ndarray) -> np.ndarray:
    """One segment per joint of slow faded sines (the others on the neutral pose), after the multisine."""
    samples = int(round(params.reversal_segment / params.period))
    t = np.arange(1, samples + 1) * params.period
    omega = 2.0 * np.pi * params.reversal_frequency
    window = _fade(t, t[-1], 0.5 / params.reversal_frequency)
    shape = window * np.sin(omega * t)
    neutral = robot.neutral_q
    segments = []
    for j in range(neutral.size):
        segment = np.tile(neutral, (samples, 1))
        speed, acceleration = finite_difference_use(shape[:, None], params.period)
        scale = min(position_budget[j] / np.abs(shape).max(),
                    params.reversal_speed_fraction * robot.v_max[j] / speed[0],
                    params.acceleration_fraction * robot.a_max[j] / acceleration[0])
        segment[:, j] += scale * shape
        segments.append(segment)
    return np.vstack(segments)


def finite_difference_use(q: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Peak speed and acceleration (rad/s, rad/s²) per joint of samples ``q`` by first and second differences."""
    speed = np.abs(np.diff(q, axis=0)).max(axis=0) / period
    acceleration = np.abs(np.diff(q, n=2, axis=0)).max(axis=0) / period**2
    return speed, acceleration


def make_excitation(robot: Robot, params: ExcitationParams | None = None) -> Excitation:
    """The excitation of ``robot`` around its neutral pose (see the module docstring)."""
    params = params or ExcitationParams()
    samples = int(round(params.duration / params.period)) + 1
    t = np.arange(samples) * params.period
    frequencies = np.geomspace(params.f_min, params.f_max, params.lines)
    amplitudes = np.minimum(1.0, (params.corner / frequencies) ** 2)
    window = _fade(t, t[-1], params.fade)
    rng = np.random.default_rng(params.seed)
    neutral = robot.neutral_q
    margin = np.minimum(neutral - robot.q_min, robot.q_max - neutral)
    position_budget = np.minimum(params.position_fraction * margin, params.max_amplitude)
    q = np.empty((samples, neutral.size))
    for j in range(neutral.size):
        shape = window * _multisine(t, frequencies, amplitudes, rng.uniform(0.0, 2.0 * np.pi))
        speed, acceleration = finite_difference_use(shape[:, None], params.period)
        scale = min(
            position_budget[j] / np.abs(shape).max(),
            params.speed_fraction * robot.v_max[j] / speed[0],
            params.acceleration_fraction * robot.a_max[j] / acceleration[0],
        )
        q[:, j] = neutral[j] + scale * shape
    if params.reversal_segment > 0.0:
        q = np.vstack([q, _reversals(robot, params, position_budget)])
        t = np.arange(q.shape[0]) * params.period
    speed, acceleration = finite_difference_use(q, params.period)
    return Excitation(
        t=t,
        q=q,
        joint_names=robot.joint_names,
        params=params,
        position_use=np.abs(q - neutral).max(axis=0) / margin,
        speed_use=speed / robot.v_max,
        acceleration_use=acceleration / robot.a_max,
    )


def playback_notes(robot_name: str, period: float = 0.002) -> str:
    """How to play the excitation and record the actual joints on the robot's controller (README text), for rows
    ``period`` seconds apart."""
    milliseconds = f"{1e3 * period:g}"
    rate = f"{1.0 / period:g}"
    common = (
        "# Rig identification run\n\n"
        "`excitation.csv`: `t,q_<joint>` in s and rad, the URDF convention of this project, one row per "
        f"{milliseconds}-ms controller cycle (a multisine on every joint, then — with `--reversals` — slow "
        "back-and-forth motions of one joint at a time, where friction shows). It starts and ends at rest on the "
        "neutral pose: move the robot there first (slowly, "
        "with the teach pendant or a joint move), then stream the rows one per cycle, without interpolation or "
        "look-ahead blending of your own. Keep the area clear: the motion is small (a few degrees per joint) but "
        "fast.\n\n"
        "Record, on one clock and in every cycle, the joint angles you sent (the commanded log: the rows of "
        "`excitation.csv` with the time each was sent) and the measured (encoder) joint angles, and write them "
        "as two CSV files `t,q_<joint>` in the URDF convention (the same column names as `excitation.csv`). The "
        "two may have different time bases (they are resampled), not different clocks. Then run\n\n"
        "    workbench identify --commanded commanded.csv --measured measured.csv --out rig.json\n\n"
        "Controller values to URDF angles: `pipeline.kinematics.conventions.joint_convention(robot)"
        ".from_controller(q)` (radians).\n\n"
    )
    if robot_name == "smart_six":
        return common + (
            "## Comau C4G Open (SMART SiX)\n"
            "`excitation_controller_deg.csv` has the same rows in the C4G axis convention of the manual, degrees "
            "(axis = sign·q + offset, sign -1, 1, -1, -1, 1, -1, offset 0, 0, -90°, 0, 0, 0). In C4G Open "
            "absolute-position mode send one set point per 2-ms cycle from the external PC and log, in the same "
            "cycle, the set point sent and the measured axis positions the controller returns with it "
            "(lar-lab-unibo/lar_comau is a public example of such a client). Convert both logs back to URDF "
            "radians before `workbench identify`.\n"
        )
    return common + (
        "## Universal Robots (PolyScope / RTDE)\n"
        "The controller's joint values are the URDF angles (sign +1, offset 0). Stream the rows with URScript "
        f"`servoj(q, t={period:g}, lookahead_time=0.03, gain=300)` at {rate} Hz (the rows are written at this "
        "robot's controller cycle: 500 Hz on e-Series, 125 Hz on CB-series UR5/UR10), and record the RTDE outputs "
        f"`timestamp`, `target_q` (commanded) and `actual_q` (measured) at {rate} Hz (e.g. with `rtde_control` / "
        "`rtde_receive` of ur_rtde, or UR's RTDE client "
        "`record.py`). `target_q` already contains servoj's look-ahead filtering: for the commanded log use what "
        "you sent, so that the identified model covers the whole chain. Lookahead and gain change the dynamics: "
        "identify with the values you will use.\n"
    )


def _csv(header: list[str], table: np.ndarray) -> str:
    buffer = io.StringIO()
    buffer.write(",".join(header) + "\n")
    np.savetxt(buffer, table, delimiter=",", fmt="%.12g")  # 1e-12 rad: finite differences stay exact
    return buffer.getvalue()


def write_excitation(
    robot: Robot, out_dir: str | Path, params: ExcitationParams | None = None, *, excitation: Excitation | None = None
) -> dict[str, Path]:
    """Write excitation.csv (URDF rad), excitation_controller_deg.csv, excitation.json and README.md atomically
    (``excitation``: one already made with ``params``, so it is not computed twice)."""
    excitation = excitation if excitation is not None else make_excitation(robot, params)
    out = Path(out_dir)
    names = [f"q_{name}" for name in excitation.joint_names]
    controller = np.rad2deg(joint_convention(robot.spec.name).to_controller(excitation.q))
    paths = {
        "urdf": out / "excitation.csv",
        "controller": out / "excitation_controller_deg.csv",
        "meta": out / "excitation.json",
        "readme": out / "README.md",
    }
    atomic_write_text(paths["urdf"], _csv(["t", *names], np.column_stack([excitation.t, excitation.q])))
    atomic_write_text(paths["controller"], _csv(["t", *names], np.column_stack([excitation.t, controller])))
    meta = {
        "robot": robot.spec.name,
        "convention": {"excitation.csv": "URDF, rad", "excitation_controller_deg.csv": "controller, deg"},
        "neutral_q": robot.neutral_q.tolist(),
        "params": dataclasses.asdict(excitation.params),
        "peak_use_of_limits": {
            "position_margin": excitation.position_use.round(4).tolist(),
            "speed": excitation.speed_use.round(4).tolist(),
            "acceleration": excitation.acceleration_use.round(4).tolist(),
        },
    }
    atomic_write_text(paths["meta"], json.dumps(meta, indent=2) + "\n")
    atomic_write_text(paths["readme"], playback_notes(robot.spec.name, excitation.params.period))
    return paths
