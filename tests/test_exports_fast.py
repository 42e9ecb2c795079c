"""Issue 23, the export side: what was made faster still gives the same answers.

Oracles: the torques of one :func:`pipeline.rig.torques.joint_torques` pass over the whole program (itself checked
against a hand calculation in tests/test_programs.py) with numpy's argmax / argwhere for peaks and the first
violation — not the checker's split-and-merge code; the run folder's CSV parsed by Python's ``float``.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.kinematics.conventions import joint_convention
from pipeline.kinematics.robots import load_robot
from pipeline.programs import checker
from pipeline.rig.params import PayloadParams
from pipeline.rig.torques import joint_torques

PERIOD = 0.002


def _growing_wrist_motion(rows: int = 3001, still: int = 250) -> np.ndarray:
    """UR10 at the controller pose 0, −90, 0, 0, 90, 0° with wrist_1 swinging ever wider (2 Hz, up to 0.05 rad,
    whole cycles) and wrist_3 turning once early on (its peak torque in the first second), then ``still`` rows
    held: starts and ends at rest at the pose."""
    pose = joint_convention("ur10").from_controller(np.radians([0.0, -90.0, 0.0, 0.0, 90.0, 0.0]))
    t = np.arange(rows) * PERIOD
    q = np.tile(pose, (rows + still, 1))
    q[:rows, 3] += 0.05 * (t / t[-1]) * (1.0 - np.cos(2.0 * np.pi * 2.0 * t))
    early = t < 1.0
    q[:rows, 5][early] += 0.1 * (1.0 - np.cos(2.0 * np.pi * t[early])) ** 2  # starts without acceleration
    return q


@pytest.mark.parametrize("mass", [30.0, 40.0])
def test_checker_torques_on_threads_equal_one_pass(monkeypatch: pytest.MonkeyPatch, mass: float) -> None:
    """Three parts on three threads (a short program split as an hour-long one is): peaks, their times and the
    first torque violation are those of one pass; 40 kg first exceeds wrist_1's 54 N·m in the second part."""
    monkeypatch.setattr(checker, "TORQUE_THREADS", 3)
    monkeypatch.setattr(checker, "TORQUE_CHUNK", 500)
    robot = load_robot("ur10")
    q = _growing_wrist_motion()
    result = checker.check_program(q, PERIOD, robot, q[0], payload=PayloadParams(mass=mass))

    # the oracle: one pass, with the checker's own finite differences written out
    speed, acceleration = np.zeros_like(q), np.zeros_like(q)
    speed[1:-1] = (q[2:] - q[:-2]) / (2 * PERIOD)
    acceleration[1:-1] = (q[2:] - 2 * q[1:-1] + q[:-2]) / PERIOD**2
    t = np.arange(q.shape[0]) * PERIOD
    whole = joint_torques(robot, PayloadParams(mass=mass), t, q, speed, acceleration)
    peak_rows = np.argmax(np.abs(whole.torque), axis=0)
    assert peak_rows[5] < q.shape[0] // 3 < 2 * q.shape[0] // 3 < peak_rows[3]  # peaks in the first and last parts
    np.testing.assert_allclose(result.peak_torque, np.abs(whole.torque).max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(result.peak_torque_time, t[peak_rows], rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.payload_peak, np.abs(whole.payload_torque).max(axis=0), rtol=1e-12)
    limits = np.array([np.inf if v is None else v for v in whole.limit])
    over = np.argwhere(np.abs(whole.torque) > limits * (1 + 1e-9))
    if mass == 30.0:
        assert over.size == 0 and result.passed, result.violation
    else:
        row, joint = over[0]
        assert q.shape[0] // 3 <= row < 2 * q.shape[0] // 3 and joint == 3  # in the second of the three parts
        assert not result.passed and result.violation.startswith(f"torque: wrist_1_joint needs "
                                                                  f"{abs(whole.torque[row, joint]):.2f} N·m at "
                                                                  f"t = {row * PERIOD:.3f} s")


def test_first_violation_is_row_major_first() -> None:
    """_first: the earliest row, and within it the lowest joint; None when nothing is set."""
    mask = np.zeros((50, 6), dtype=bool)
    assert checker._first(mask) is None
    mask[30, 4] = mask[30, 2] = mask[41, 0] = True
    assert checker._first(mask) == (30, 2)
    assert checker._first(mask[:, ::2]) == (30, 1)  # a strided mask (column 2 of the full one is column 1 here)


def test_compiled_significant_rounding_is_pythons_format() -> None:
    """round_significant_fast(x, d) == float('%.{d}g' % x) on random magnitudes from 1e-30 to 1e30 and at the
    adversarial places: powers of ten and their neighbours, decimal ties of binary fractions, ±0, subnormals."""
    from pipeline.storage.significant import round_significant_fast

    rng = np.random.default_rng(23)
    powers = 10.0 ** np.arange(-30, 31)
    values = np.concatenate([
        rng.normal(0.0, 1.0, 4000) * 10.0 ** rng.integers(-30, 30, 4000),
        powers, np.nextafter(powers, 0.0), np.nextafter(powers, np.inf), -powers,
        np.arange(1, 400) / 8.0 + 1e5,  # exact binary fractions: decimal ties at 10 significant digits
        [0.0, -0.0, 5e-324, -2.2250738585072014e-308, 9.9999999995, 0.99999999995, 1.7976931348623157e308],
    ])
    for digits in (1, 6, 10, 15):
        expected = np.array([float(f"%.{digits}g" % v) for v in values])
        got = round_significant_fast(values, digits)
        np.testing.assert_array_equal(got, expected, err_msg=f"{digits} digits")
        assert np.array_equal(np.signbit(got), np.signbit(expected))  # -0.0 stays negative zero
    with pytest.raises(ValueError, match="1–15"):
        round_significant_fast(values, 16)


# ------------------------------------------------------------------------------------- refusals before the work
# Each command is given a folder whose refusal is visible from the arguments, report.json or a table's header;
# the table reader is replaced by one that fails the test, so a refusal that came after reading would show.


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    import dataclasses

    import pipeline
    from pipeline.files.export import write_outputs
    from pipeline.files.params import ParameterSet

    params = dataclasses.replace(ParameterSet(), scenario=dataclasses.replace(ParameterSet().scenario,
                                                                              name="tilt-step", duration=6.0))
    folder = tmp_path_factory.mktemp("refusals") / "run"
    write_outputs(pipeline.run(params=params), folder)
    return folder


@pytest.fixture()
def no_table_reads(monkeypatch: pytest.MonkeyPatch) -> None:
    from pipeline.programs import rundir

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a run table was read before the refusal")

    monkeypatch.setattr(rundir, "_parse", refuse)


def _edited_copy(folder, tmp_path, edit=None):  # noqa: ANN001, ANN202
    import json
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(folder, copy)
    if edit is not None:
        report = json.loads((copy / "report.json").read_text())
        edit(report)
        (copy / "report.json").write_text(json.dumps(report))
    return copy


def test_program_refusals_read_no_table(run_folder, tmp_path, no_table_reads) -> None:  # noqa: ANN001
    from pipeline.errors import InputError
    from pipeline.limits import MAX_CONTROLLER_STEPS
    from pipeline.programs.export import export_program

    with pytest.raises(InputError, match="--format ur: the ur_rtde stream is for Universal Robots"):
        export_program(run_folder, "ur", tmp_path / "x.csv")

    def over_budget(report: dict) -> None:
        report["scenario"]["samples"] = MAX_CONTROLLER_STEPS + 1

    with pytest.raises(InputError, match="exceed the budget"):
        export_program(_edited_copy(run_folder, tmp_path / "a", over_budget), "c4g", tmp_path / "x.c4g")

    def other_size(report: dict) -> None:
        report["manifest"]["joints.csv"]["bytes"] += 1

    with pytest.raises(InputError, match="does not belong to this report"):  # the manifest's sizes: a stat
        export_program(_edited_copy(run_folder, tmp_path / "b", other_size), "c4g", tmp_path / "x.c4g")
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    with pytest.MonkeyPatch.context() as patch:  # a disk with 1 MB free: the bag (~2 kB a row) cannot fit
        patch.setattr(shutil, "disk_usage", lambda path: usage(10**9, 10**9 - 10**6, 10**6))
        with pytest.raises(InputError, match=r"--out: the rosbag2 export of [\d,]+ rows needs about"):
            export_program(run_folder, "rosbag2", tmp_path / "bag")
    assert not list(tmp_path.glob("x.*")) and not (tmp_path / "bag").exists()


def test_sensor_test_refuses_a_bad_recording_before_the_run_table(run_folder, tmp_path, no_table_reads) -> None:  # noqa: ANN001
    from pipeline.errors import InputError
    from pipeline.sensor.analysis import analyse_files

    with pytest.raises(InputError, match="recording not found"):
        analyse_files(run_folder, str(tmp_path / "missing.csv"))
    garbage = tmp_path / "garbage.csv"
    garbage.write_text("this is not,a recording\n1,2\n")
    with pytest.raises(InputError):
        analyse_files(run_folder, str(garbage))


def test_iterate_refusals_read_no_table(run_folder, tmp_path, no_table_reads) -> None:  # noqa: ANN001
    from pipeline.errors import InputError, WorkbenchError
    from pipeline.rig.learning.iterate import iterate

    with pytest.raises(InputError, match="--measured: .* not found"):
        iterate(run_folder, tmp_path / "missing_log.csv", None)
    with pytest.raises(WorkbenchError, match="no such --rig file"):
        iterate(run_folder, tmp_path / "missing_log.csv", None, rig_file=tmp_path / "missing_rig.json")
    copy = _edited_copy(run_folder, tmp_path / "c")
    lines = (copy / "imu.csv").read_text().splitlines()
    (copy / "imu.csv").write_text("\n".join([lines[0].replace("ref_", "xref_")] + lines[1:]) + "\n")

    def no_manifest(report: dict) -> None:
        report.pop("manifest")

    copy = _edited_copy(copy, tmp_path / "d", no_manifest)
    with pytest.raises(InputError, match="has no ref_"):
        iterate(copy, tmp_path / "missing_log.csv", None)


def test_odometry_test_refusals_read_no_table(tmp_path, no_table_reads) -> None:  # noqa: ANN001
    from odometry_fixtures import write_run_folder

    from pipeline.errors import InputError
    from pipeline.odometry.harness import odometry_test

    folder = write_run_folder(tmp_path / "odo", "braking")  # ref_ columns, no sim_
    with pytest.raises(InputError, match="--imu sim: imu.csv has no sim_fx"):
        odometry_test(folder, baseline="wheel", imu="sim")
    with pytest.raises(InputError, match="neither ref, sim nor a recording"):
        odometry_test(folder, baseline="wheel", imu=str(tmp_path / "nothing.csv"))
    with pytest.raises(InputError, match="cannot import"):
        odometry_test(folder, algorithm="no_such_module_anywhere:estimate")
    with pytest.raises(InputError, match="--estimate: .* not found"):
        odometry_test(folder, estimate=str(tmp_path / "none.csv"))
    lines = (folder / "odometry.csv").read_text().splitlines()
    (folder / "odometry.csv").write_text("\n".join([lines[0].replace("distance", "distanz")] + lines[1:]) + "\n")
    with pytest.raises(InputError, match="missing columns distance"):
        odometry_test(folder, baseline="wheel")


def test_bag_sensor_readings_on_threads_equal_the_virtual_imu(monkeypatch: pytest.MonkeyPatch) -> None:
    """The rosbag2 export's predicted readings in three parts equal pipeline.kinematics.imu.virtual_imu of the whole
    trajectory (itself checked against pinocchio in tests/test_imu.py), to the last bit."""
    from pipeline.kinematics.imu import joint_derivatives, virtual_imu
    from pipeline.programs import rosbag

    monkeypatch.setattr(rosbag, "IMU_THREADS", 3)
    robot = load_robot("smart_six")
    t = np.arange(700) * PERIOD
    q = robot.neutral_q + 0.2 * np.sin(2 * np.pi * 0.7 * t[:, None] + np.arange(6))
    velocity, acceleration = joint_derivatives(q, PERIOD)
    whole = virtual_imu(robot, t, q, PERIOD)
    parts = rosbag._sensor_readings(robot, t, q, velocity, acceleration)
    np.testing.assert_array_equal(parts, np.hstack([whole.specific_force, whole.angular_rate]))


def test_c4g_is_written_while_the_checker_runs_and_published_on_a_pass(tmp_path, monkeypatch) -> None:  # noqa: ANN001
    """The c4g file is written under a staged name while the checker runs (the check waits until the staged file
    is complete, so a serial write would deadlock into the timeout), the target appears only after the pass, and
    its bytes are those of ``c4g.write`` called directly on the same program."""
    import threading

    from pipeline.programs import c4g
    from pipeline.programs import export as program_export
    from pipeline.programs.program import ProgramParams
    from tests.test_programs import moving_run

    target = tmp_path / "p.c4g"
    written = threading.Event()
    real_write, real_check = c4g.write, program_export.check_file
    seen: dict[str, object] = {}

    def write(program, path):  # noqa: ANN001, ANN202
        paths = real_write(program, path)
        seen["program"] = program
        written.set()
        return paths

    def check(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        assert written.wait(timeout=30), "the program file was not written while the checker ran"
        assert not target.exists()  # not published before the verdict
        return real_check(*args, **kwargs)

    monkeypatch.setattr(c4g, "write", write)
    monkeypatch.setattr(program_export, "check_file", check)
    exported = program_export.export_program(moving_run(duration=2.0), "c4g", target, ProgramParams(fade=1.0))
    assert exported.check.passed and exported.paths == (str(target),)
    assert [path.name for path in tmp_path.iterdir()] == ["p.c4g"]  # no staged file left behind
    real_write(seen["program"], tmp_path / "direct.c4g")
    assert target.read_bytes() == (tmp_path / "direct.c4g").read_bytes()


def test_export_module_imports_numba_and_pinocchio_only_while_the_run_is_read() -> None:
    """Issue 23: ``import pipeline.programs.export`` (what ``workbench program`` imports before it reads the run)
    leaves numba and pinocchio out; :data:`checker.HEAVY_MODULES`, imported on a thread beside the table parse, bring
    them in.  A fresh interpreter: this test process has imported both long ago."""
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys; import pipeline.programs.export as e; print({'numba', 'pinocchio'} & set(sys.modules) or 0); "
            "e.import_modules(e.HEAVY_MODULES); print(sorted({'numba', 'pinocchio'} & set(sys.modules)))")
    root = Path(__file__).resolve().parents[1]
    completed = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True,
                               env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"})
    assert completed.stdout.splitlines() == ["0", "['numba', 'pinocchio']"]
