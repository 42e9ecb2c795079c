"""``ur``: the joint stream as CSV plus a replay script that streams it with ``ur_rtde``.

``PROGRAM.csv``: ``#`` header (robot, period, convention, home, servoJ lookahead and gain, limits) then
``t,q_<joint>`` rows in the UR controller convention (radians, twelve decimals) at the stream period: the
robot's controller cycle (:attr:`pipeline.kinematics.robots.RobotSpec.controller_period`: CB-series UR5/UR10 8 ms,
e-series 2 ms), every k-th row of the program built at the run's period (:mod:`pipeline.programs.decimate`).
``PROGRAM_replay.py``: a verbatim copy of :mod:`pipeline.programs.ur_replay` (stdlib only; ``ur_rtde`` only on
the robot PC): moveJ to the start, servoJ at the period with initPeriod/waitPeriod, actual_q recorded.

servoJ lookahead and gain: the rig section of report.json when it gives them (keys ``lookahead``/``gain`` at its
top level or in a ``servoj`` block), else lookahead 0.03 s and gain 300 (ur_rtde's own servoJ example values;
ur_rtde documents the ranges lookahead 0.03–0.2 s and gain 100–2000; the ~34 ms command-to-motion delay UR users
measure is at lookahead 0.03 s, DESIGN.md "The rig").
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import InputError, ParameterError
from pipeline.programs.checker import ProgramFile
from pipeline.programs.decimate import period_factor
from pipeline.programs.header import program_metadata, read_text_program, write_header
from pipeline.programs.program import Program
from pipeline.programs.ur_replay import GAIN_RANGE, LOOKAHEAD_RANGE  # the stand-alone replay script holds the ranges
from pipeline.storage.atomic import atomic_open, atomic_write_text

FORMAT = "ur"
DECIMALS = 12
UR_ROBOTS = ("ur5", "ur10", "ur5e", "ur10e")
DEFAULT_LOOKAHEAD = 0.03  # s
DEFAULT_GAIN = 300.0
MOVEJ_SPEED = 0.25  # rad/s of the leading axis for the move to the start (gentle; ur_rtde's default is 1.05)
MOVEJ_ACCELERATION = 0.5  # rad/s²


def servo_settings(rig: Any) -> tuple[float, float, str]:
    """(lookahead s, gain, where they came from) from a report's rig section, else the defaults."""
    lookahead, gain, source = DEFAULT_LOOKAHEAD, DEFAULT_GAIN, "defaults (lookahead 0.03 s, gain 300)"
    if isinstance(rig, dict):
        for block in (rig, rig.get("servoj"), rig.get("ur")):
            if isinstance(block, dict):
                found_l = block.get("lookahead", block.get("lookahead_time"))
                found_g = block.get("gain")
                if found_l is not None or found_g is not None:
                    lookahead = float(found_l) if found_l is not None else lookahead
                    gain = float(found_g) if found_g is not None else gain
                    source = "the run's rig section"
                    break
    if not LOOKAHEAD_RANGE[0] <= lookahead <= LOOKAHEAD_RANGE[1]:
        low, high = LOOKAHEAD_RANGE
        raise ParameterError(f"rig: servoJ lookahead {lookahead} s is outside ur_rtde's range {low:g}–{high:g} s")
    if not GAIN_RANGE[0] <= gain <= GAIN_RANGE[1]:
        low, high = GAIN_RANGE
        raise ParameterError(f"rig: servoJ gain {gain} is outside ur_rtde's range {low:g}–{high:g}")
    return lookahead, gain, source


def stream_period(robot: str) -> float:
    """The period the stream is written at: the robot's controller cycle (CB-series 8 ms, e-series 2 ms)."""
    from pipeline.kinematics.robots import robot_spec

    return robot_spec(robot).controller_period


def check_run(robot: str, period: float) -> None:
    """Refuse a run this format cannot carry, from report.json's robot and controller period alone: another
    robot, or a run period that does not divide the robot's controller cycle."""
    if robot not in UR_ROBOTS:
        raise InputError(f"--format ur: the ur_rtde stream is for Universal Robots arms, this run is on "
                         f"{robot}; use --format c4g, ros2 or rosbag2")
    period_factor(period, stream_period(robot), f"--format ur ({robot})")


def written_factor(program: Program, params: Any = None) -> int:
    """Every how many of the program's cycles the stream keeps: controller cycle / run period (1 on e-series
    at 2 ms, 4 on CB-series at 8 ms); see :mod:`pipeline.programs.decimate`."""
    return period_factor(program.period, stream_period(program.robot), f"--format ur ({program.robot})")


def check_compatible(program: Program) -> None:
    check_run(program.robot, program.period)


def controller_rows(program: Program) -> np.ndarray:
    from pipeline.kinematics.conventions import joint_convention

    return np.round(joint_convention(program.robot).to_controller(program.q), DECIMALS)


def read_back(program: Program) -> ProgramFile:
    from pipeline.kinematics.conventions import joint_convention

    q = joint_convention(program.robot).from_controller(controller_rows(program))
    return ProgramFile(FORMAT, program.robot, program.period, q, program.home, quantum=10.0**-DECIMALS,
                       t=np.round(program.t, 9))


def script_path(path: str | os.PathLike[str]) -> Path:
    """Where the replay script goes: beside the stream, ``<stem>_replay.py``."""
    target = Path(path)
    return target.with_name(f"{target.stem}_replay.py")


def write(program: Program, path: str | os.PathLike[str], rig: Any = None) -> list[str]:
    """Write the stream CSV and the replay script atomically; returns both paths."""
    from pipeline.kinematics.conventions import joint_convention
    from pipeline.kinematics.robots import load_robot
    from pipeline.programs.fixedtext import write_fixed  # numba: imported while the run is read (issue 23)

    convention = joint_convention(program.robot)
    robot = load_robot(program.robot)
    lookahead, gain, source = servo_settings(rig)
    limits = np.vstack([convention.to_controller(robot.q_min), convention.to_controller(robot.q_max)])
    metadata = program_metadata(program, FORMAT, convention, DECIMALS, "rad")
    metadata.update({
        "lookahead_s": lookahead,
        "gain": gain,
        "servo_settings_from": source,
        "movej_speed_rad_s": MOVEJ_SPEED,
        "movej_acceleration_rad_s2": MOVEJ_ACCELERATION,
        "home_rad": [float(v) for v in np.round(convention.to_controller(program.home), DECIMALS)],
        "q_min_rad": [float(v) for v in limits.min(axis=0)],
        "q_max_rad": [float(v) for v in limits.max(axis=0)],
        "v_max_rad_s": [float(v) for v in robot.v_max],
    })
    table = np.column_stack([program.t, convention.to_controller(program.q)])
    script = script_path(path)
    with atomic_open(path) as handle:
        write_header(handle, "Washout Workbench joint stream for ur_rtde servoJ (controller convention, rad); "
                     f"replay with {script.name}", metadata)
        handle.write(",".join(["t", *(f"q_{name}" for name in program.joint_names)]) + "\n")
        write_fixed(handle, table, [9] + [DECIMALS] * 6, ",")
    atomic_write_text(script, Path(__file__).with_name("ur_replay.py").read_text(encoding="utf-8"))
    return [str(path), str(script)]


def read(path: str | os.PathLike[str]) -> ProgramFile:
    from pipeline.programs.header import convention_from_fields

    fields, rows = read_text_program(str(path), ",")
    if rows.shape[1] != 7:
        raise InputError(f"{path}: expected t and 6 joint columns, got {rows.shape[1]} columns")
    convention = convention_from_fields(fields)
    q = convention.from_controller(rows[:, 1:])
    home = convention.from_controller(np.radians(np.asarray(fields["home_deg"], dtype=float)))
    return ProgramFile(FORMAT, str(fields["robot"]), float(fields["period_s"]), q, home,
                       quantum=10.0 ** -int(fields.get("decimals", DECIMALS)), t=rows[:, 0], metadata=fields)
