"""``c4g``: a plain-text joint stream for a Comau C4G Open external-PC loop.

One row per controller cycle (2 ms, the C4G Open cycle the paper uses), six axis values in degrees in the Comau
controller convention (:mod:`pipeline.kinematics.conventions`), space-separated, nine decimals; a ``#`` header
gives robot, period, convention and start pose (:mod:`pipeline.programs.header`).  The external PC sends row k in
cycle k; there is no time column, the period is the time base.
"""

from __future__ import annotations

import os

import numpy as np

from pipeline.errors import InputError
from pipeline.programs.checker import ProgramFile
from pipeline.programs.header import program_metadata, read_text_program, write_header
from pipeline.programs.program import Program
from pipeline.storage.atomic import atomic_open

FORMAT = "c4g"
DECIMALS = 9
C4G_PERIOD = 0.002  # s, the C4G Open cycle (DESIGN.md, paper §2)
C4G_ROBOTS = ("smart_six",)
WRITES_ONE_FILE = True
"""``write`` writes one file at the path it is given and nothing else: an export writes it under a staged name
while the checker runs and publishes it on a pass (pipeline/programs/export.py)."""


def controller_rows(program: Program) -> np.ndarray:
    """The values written: controller-convention degrees rounded to DECIMALS."""
    from pipeline.kinematics.conventions import joint_convention

    convention = joint_convention(program.robot)
    return np.round(np.degrees(convention.to_controller(program.q)), DECIMALS)


def check_run(robot: str, period: float) -> None:
    """Refuse a run this format cannot carry, from report.json's robot and controller period alone."""
    if robot not in C4G_ROBOTS:
        raise InputError(f"--format c4g: the C4G Open stream is for the Comau SMART SiX, this run is on "
                         f"{robot}; use --format ur, ros2 or rosbag2")
    if abs(period - C4G_PERIOD) > 1e-12:
        raise InputError(f"--format c4g: C4G Open runs at a 2 ms cycle, the run's controller period is "
                         f"{period * 1e3:g} ms; rerun with clik.period = 0.002")


def check_compatible(program: Program) -> None:
    check_run(program.robot, program.period)


def read_back(program: Program) -> ProgramFile:
    """The program exactly as a reader of the written file will see it (for the pre-write check)."""
    from pipeline.kinematics.conventions import joint_convention

    convention = joint_convention(program.robot)
    q = convention.from_controller(np.radians(controller_rows(program)))
    return ProgramFile(FORMAT, program.robot, program.period, q, program.home, quantum=np.radians(10.0**-DECIMALS))


def write(program: Program, path: str | os.PathLike[str]) -> list[str]:
    """Write the stream to ``path`` atomically; returns the paths written."""
    from pipeline.kinematics.conventions import joint_convention
    from pipeline.programs.fixedtext import write_fixed  # numba: imported while the run is read (issue 23)

    convention = joint_convention(program.robot)
    metadata = program_metadata(program, FORMAT, convention, DECIMALS, "deg")
    metadata["columns"] = [f"axis_{j + 1}" for j in range(6)]
    with atomic_open(path) as handle:
        write_header(handle, "Washout Workbench joint stream for a Comau C4G Open external-PC loop: one row per "
                     "2 ms cycle, axes 1-6 in degrees, controller convention", metadata)
        write_fixed(handle, np.degrees(convention.to_controller(program.q)), DECIMALS, " ")
    return [str(path)]


def read(path: str | os.PathLike[str]) -> ProgramFile:
    """Read a c4g stream back: URDF radians, header fields."""
    from pipeline.programs.header import convention_from_fields

    fields, rows = read_text_program(str(path), " ", names=[f"axis_{j + 1}" for j in range(6)])
    if rows.shape[1] != 6:
        raise InputError(f"{path}: expected 6 axis values per row, got {rows.shape[1]}")
    convention = convention_from_fields(fields)
    q = convention.from_controller(np.radians(rows))
    home = convention.from_controller(np.radians(np.asarray(fields["home_deg"], dtype=float)))
    decimals = int(fields.get("decimals", DECIMALS))
    return ProgramFile(FORMAT, str(fields["robot"]), float(fields["period_s"]), q, home,
                       quantum=np.radians(10.0**-decimals), metadata=fields)
