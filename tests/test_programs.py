"""Robot programs (pipeline/programs, issue 10): the program model, the four formats read back, the checker, the
odometer's phase relation, and the UR replay loop against a stand-in for ur_rtde.

Oracles: finite differences of the sampled positions (never ruckig's own velocities), the joint conventions
written out by hand from DESIGN.md (SMART SiX: controller = diag(−1, 1, −1, −1, 1, −1)·q + (0, 0, −90°, 0, 0, 0);
the manual's calibration pose 0, 0, −90, 0, +90, 0 deg), and the time of a step put into the inputs.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import WorkbenchError
from pipeline.kinematics.robots import load_robot
from pipeline.programs import ur_replay
from pipeline.programs.checker import check_program
from pipeline.programs.export import (
    ProgramRejected,
    check_program_file,
    export_program,
    make_program,
    read_program,
)
from pipeline.programs.fades import end_state
from pipeline.programs.moves import rest_to_rest
from pipeline.programs.program import ProgramParams, build_program
from pipeline.programs.rosbag import TOPIC_COMMAND, TOPIC_IMU_REFERENCE, TOPIC_WHEELS, read_topics
from pipeline.programs.rundir import RunData

PERIOD = 0.002
SMART_SIX_SIGN = np.array([-1.0, 1.0, -1.0, -1.0, 1.0, -1.0])  # DESIGN.md, written out independently
SMART_SIX_OFFSET_DEG = np.array([0.0, 0.0, -90.0, 0.0, 0.0, 0.0])
SMART_SIX_CALIBRATION_DEG = np.array([0.0, 0.0, -90.0, 0.0, 90.0, 0.0])  # Comau manual, controller convention


def moving_run(robot_name: str = "smart_six", duration: float = 2.0, speed_step_at: float | None = None) -> RunData:
    """A replay that starts and ends in motion (sinusoids about the neutral pose, non-zero velocity at t = 0)."""
    robot = load_robot(robot_name)
    t = np.arange(int(round(duration / PERIOD)) + 1) * PERIOD
    phase = np.array([0.3, 1.1, 2.0, 0.7, 1.5, 0.2])
    q = robot.neutral_q + 0.04 * np.sin(2 * np.pi * 0.5 * t[:, None] + phase)
    reference = np.zeros((t.size, 6))
    reference[:, 2] = 9.81
    speed = np.full(t.size, 20.0)
    if speed_step_at is not None:
        step = t >= speed_step_at - 1e-12
        speed[step] = 25.0
        reference[step, 0] = 0.5
    return RunData(robot=robot_name, t=t, period=PERIOD, command=q, source="q", reference_imu=reference,
                   predicted_imu=reference.copy(), predicted_imu_source="rep", speed=speed, name="moving")


@pytest.fixture(scope="module")
def smart_six_program():
    run = moving_run()
    return run, build_program(run, ProgramParams(fade=1.0, dwell=0.5))


# ---------------------------------------------------------------------------------------------------- moves


@pytest.mark.parametrize("robot_name", ["smart_six", "ur10"])
def test_approach_and_retreat_inside_limits_and_at_rest(robot_name: str) -> None:
    """Finite differences of the sampled move (not ruckig's own velocities) stay inside the scaled limits, the
    move starts and ends at rest exactly at its poses, and the leading joint reaches its limit (time-optimal)."""
    from pipeline.kinematics.conventions import home_pose

    robot = load_robot(robot_name)
    home = home_pose(robot_name)
    goal = np.asarray(robot.neutral_q)
    scale = 0.5
    q = rest_to_rest(robot, home, goal, PERIOD, scale, scale, 0.1)
    np.testing.assert_array_equal(q[0], home)
    np.testing.assert_array_equal(q[-1], goal)
    assert np.all(q >= robot.q_min - 1e-12) and np.all(q <= robot.q_max + 1e-12)
    velocity = np.diff(q, axis=0) / PERIOD
    acceleration = np.diff(q, 2, axis=0) / PERIOD**2
    assert np.all(np.abs(velocity) <= scale * robot.v_max * (1 + 1e-9))
    assert np.all(np.abs(acceleration) <= scale * robot.a_max * (1 + 1e-6))
    # at rest at both ends: the first and last steps are what a jerk-limited start allows (≤ j·T³/6 ≈ 0)
    jerk = scale * robot.a_max / 0.1
    assert np.all(np.abs(q[1] - q[0]) <= jerk * PERIOD**3 + 1e-12)
    assert np.all(np.abs(q[-1] - q[-2]) <= jerk * PERIOD**3 + 1e-12)
    # time-optimal: some joint runs at (nearly) its scaled speed or acceleration limit
    ratio = max(np.max(np.abs(velocity) / (scale * robot.v_max)), np.max(np.abs(acceleration) / (scale * robot.a_max)))
    assert ratio > 0.97
    # a straight line in joint space (synchronised joints): every joint's progress fraction is the same
    moving = np.abs(goal - home) > 1e-3
    progress = (q[:, moving] - home[moving]) / (goal[moving] - home[moving])
    spread = progress.max(axis=1) - progress.min(axis=1)
    assert np.max(spread) < 1e-6


# ---------------------------------------------------------------------------------------------------- model


def test_program_phases_start_and_end_at_home_and_replay_untouched(smart_six_program) -> None:
    run, program = smart_six_program
    replay = program.phase("replay")
    np.testing.assert_array_equal(program.q[replay.start : replay.stop], run.command)
    np.testing.assert_allclose(np.degrees(program.home), [0, 0, 0, 0, 90, 0], atol=1e-12)  # calibration, URDF
    np.testing.assert_array_equal(program.q[0], program.home)
    np.testing.assert_array_equal(program.q[-1], program.home)
    assert [p.name for p in program.phases] == ["approach", "dwell", "fade-in", "replay", "fade-out", "dwell-end",
                                                "retreat"]
    assert all(a.stop == b.start for a, b in zip(program.phases, program.phases[1:], strict=False))
    assert program.phases[-1].stop == program.n
    assert program.fade == pytest.approx(1.0)
    assert program.replay_start_speed > 0.05  # the run starts in motion
    assert program.replay_offset == pytest.approx(replay.start * PERIOD)


def test_run_in_motion_gets_a_smooth_fade_and_passes(smart_six_program) -> None:
    """At the fade's joints to the replay, finite-difference velocity and acceleration are continuous."""
    run, program = smart_six_program
    replay = program.phase("replay")
    velocity = np.diff(program.q, axis=0) / PERIOD
    acceleration = np.diff(program.q, 2, axis=0) / PERIOD**2
    k = replay.start
    for joint in range(6):
        assert abs(velocity[k, joint] - velocity[k - 1, joint]) < 1e-3  # no kink
        assert abs(acceleration[k - 1, joint] - acceleration[k - 2, joint]) < 0.05
    head = program.phase("fade-in")
    dwell = program.phase("dwell")
    np.testing.assert_array_equal(program.q[dwell.start : dwell.stop], program.q[head.start][None, :].repeat(
        dwell.stop - dwell.start, axis=0))  # the fade starts at rest where the arm dwelt
    assert np.max(np.abs(program.q[head.start + 1] - program.q[head.start])) < 1e-7
    check = check_program(program.q, PERIOD, "smart_six", program.home)
    assert check.passed, check.violation
    without = build_program(run, ProgramParams(fade=0.0, dwell=0.5))
    refused = check_program(without.q, PERIOD, "smart_six", without.home)
    assert not refused.passed and "acceleration" in refused.violation


def _first_samples(run: RunData, count: int) -> RunData:
    keep = slice(0, count)
    return dataclasses.replace(run, t=run.t[keep], command=run.command[keep], reference_imu=run.reference_imu[keep],
                               predicted_imu=run.predicted_imu[keep], speed=run.speed[keep])


def test_end_state_of_short_replays_by_hand() -> None:
    """The fade's end conditions, against samples of known motions: a parabola q = p + v·t + a·t²/2 (three
    samples or more: p, v, a exactly, forward in time at either end); a line (two samples: its velocity, no
    acceleration); one sample at rest."""
    p, v, a = np.array([0.1, -0.2]), np.array([0.3, 0.5]), np.array([-2.0, 4.0])
    t = np.arange(3)[:, None] * PERIOD
    parabola = p + v * t + 0.5 * a * t**2
    for rows in (3, 2, 1):
        q = parabola[:rows] if rows > 1 else p[None, :]
        at_start = end_state(q, PERIOD, at_start=True)
        at_end = end_state(q, PERIOD, at_start=False)
        expected_a = a if rows == 3 else np.zeros(2)
        expected_v = {3: v, 2: (q[-1] - q[0]) / PERIOD, 1: np.zeros(2)}[rows]
        end_t = (rows - 1) * PERIOD
        np.testing.assert_allclose(at_start[0], p, atol=1e-15)
        np.testing.assert_allclose(at_start[1], expected_v, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(at_start[2], expected_a, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(at_end[0], q[-1], atol=1e-15)
        end_v = v + a * end_t if rows == 3 else expected_v
        np.testing.assert_allclose(at_end[1], end_v, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(at_end[2], expected_a, rtol=1e-7, atol=1e-9)


def test_fade_in_starts_where_its_integral_of_squared_acceleration_is_least() -> None:
    """The fade's free start pose p minimises ∫ q̈² dt (module docstring).  Oracle: the quintic Hermite basis
    written out here, its second derivative by central differences on a fine grid, and p* of the one-unknown
    least-squares problem solved here: the fade's first row is p*."""
    from pipeline.programs.fades import fade_in

    q0, v0, a0 = np.array([0.2, -0.1]), np.array([0.3, -0.6]), np.array([2.0, 1.5])
    duration = 0.5
    tau = np.linspace(0.0, 1.0, 20001)
    h0 = 1 - 10 * tau**3 + 15 * tau**4 - 6 * tau**5
    h4 = -4 * tau**3 + 7 * tau**4 - 3 * tau**5
    h5 = (tau**3 - 2 * tau**4 + tau**5) / 2

    def second(h: np.ndarray) -> np.ndarray:
        return np.gradient(np.gradient(h, tau), tau)

    fixed = (second(1 - h0)[:, None] * q0 + second(h4)[:, None] * v0 * duration
             + second(h5)[:, None] * a0 * duration**2)
    weight = second(h0)[:, None]
    best = -np.trapezoid(weight * fixed, tau, axis=0) / np.trapezoid(weight**2, tau, axis=0)
    t = np.arange(3)[:, None] * PERIOD
    fade = fade_in(q0 + v0 * t + 0.5 * a0 * t**2, PERIOD, duration)  # a replay starting at (q0, v0, a0)
    np.testing.assert_allclose(fade[0], best, rtol=0, atol=1e-6)


@pytest.mark.parametrize("rows", [2, 3])
def test_a_two_or_three_sample_replay_fades_and_passes(rows: int) -> None:
    """A replay of two samples (one step, at speed) still fades in to its speed and out from it: the program
    passes the checker, replay untouched, home to home."""
    run = _first_samples(moving_run(duration=0.1), rows)
    program = build_program(run, ProgramParams(fade=0.5, dwell=0.2))
    replay = program.phase("replay")
    np.testing.assert_array_equal(program.q[replay.start : replay.stop], run.command)
    np.testing.assert_array_equal(program.q[[0, -1]], np.tile(program.home, (2, 1)))
    check = check_program(program.q, PERIOD, "smart_six", program.home)
    assert check.passed, check.violation
    step = (run.command[1] - run.command[0]) / PERIOD
    assert program.replay_start_speed == pytest.approx(np.max(np.abs(step)), rel=0.05)  # it starts at speed


def test_export_refuses_a_failing_program_and_writes_nothing(tmp_path: Path) -> None:
    target = tmp_path / "p.c4g"
    with pytest.raises(ProgramRejected, match="acceleration"):
        export_program(moving_run(duration=1.0), "c4g", target, ProgramParams(fade=0.0))
    assert list(tmp_path.iterdir()) == []


def test_csv_that_starts_at_speed_gets_a_fade_in_and_passes(tmp_path: Path) -> None:
    """A recording that starts with a train at speed in a curve (braking, cant, yaw rate from t = 0) through the
    real pipeline: the program fades in from rest, joins the replay and passes the checker."""
    from pipeline.files.export import write_outputs
    from pipeline.files.params import ParameterSet
    from pipeline.programs.rundir import load_run
    from pipeline.runner import StagedPipeline

    t = np.arange(0, 12.0 + 1e-9, 0.002)
    csv = tmp_path / "at_speed.csv"
    columns = np.column_stack([t, np.full(t.size, -0.6), 0.4 + 0.1 * np.sin(t), np.full(t.size, 9.79),
                               np.full(t.size, 0.01), np.zeros(t.size), np.full(t.size, 0.02)])
    np.savetxt(csv, columns, delimiter=",", header="t,fx,fy,fz,wx,wy,wz", comments="", fmt="%.9g")
    params = ParameterSet()
    params = dataclasses.replace(params, scenario=dataclasses.replace(params.scenario, name=str(csv)))
    result = StagedPipeline(retain=False).run(params)
    write_outputs(result, tmp_path / "run")
    run = load_run(tmp_path / "run")
    program, summary, check = make_program(run, ProgramParams(fade=2.0), "c4g")
    assert summary["fade_s"] == pytest.approx(2.0)
    assert program.replay_start_speed > 1e-3  # the washout starts moving at once
    assert check.passed, check.violation
    exported = export_program(run, "c4g", tmp_path / "p.c4g", ProgramParams(fade=2.0))
    assert check_program_file(exported.paths[0]).passed
    head = program.phase("fade-in")
    steps = np.abs(np.diff(program.q[head.start - 1 : head.stop + 2], axis=0)) / PERIOD
    assert np.max(steps[:2]) < 1e-4  # at rest where the fade starts (a quintic's first step from rest is O(T³))
    assert np.max(np.abs(steps[-1] - np.abs(np.diff(run.command[:2], axis=0)[0]) / PERIOD)) < 1e-3  # joins
    # the command line: exit 0 and the file; a home outside the limits exits 2 with nothing written
    from app.cli import main

    assert main(["program", "--run", str(tmp_path / "run"), "--format", "c4g", "--out", str(tmp_path / "cli.c4g"),
                 "--quiet"]) == 0
    assert (tmp_path / "cli.c4g").read_bytes() == (tmp_path / "p.c4g").read_bytes()
    assert main(["program", "--run", str(tmp_path / "run"), "--format", "c4g", "--out", str(tmp_path / "bad.c4g"),
                 "--home", "0,0,-90,0,179,0"]) == 2
    assert not (tmp_path / "bad.c4g").exists()
    # the workbench panel's path: the in-memory result, then a download
    from pipeline.programs.export import program_download
    from pipeline.programs.rundir import run_from_result

    in_memory = run_from_result(result)
    np.testing.assert_allclose(in_memory.command, run.command, atol=1e-15)
    name, content, summary, check = program_download(in_memory, "c4g", ProgramParams(fade=2.0), name="at_speed")
    assert name == "at_speed.c4g" and check.passed
    def rows(text: bytes) -> list[bytes]:
        return [line for line in text.splitlines() if not line.startswith(b"#")]

    assert rows(content) == rows((tmp_path / "p.c4g").read_bytes())  # same program as from the run folder


# ---------------------------------------------------------------------------------------------------- formats


def _data_rows(path: Path, delimiter: str | None) -> np.ndarray:
    lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    if delimiter == ",":
        lines = lines[1:]  # column names
    return np.array([[float(v) for v in line.split(delimiter)] for line in lines])


def test_c4g_read_back_equals_program_in_comau_convention(tmp_path: Path, smart_six_program) -> None:
    run, program = smart_six_program
    path = tmp_path / "p.c4g"
    export_program(run, "c4g", path, ProgramParams(fade=1.0, dwell=0.5))
    raw = _data_rows(path, None)
    assert raw.shape == (program.n, 6)  # one row per 2 ms cycle, six axes
    np.testing.assert_allclose(raw[0], SMART_SIX_CALIBRATION_DEG, atol=1e-9)  # starts at the manual's pose
    expected = SMART_SIX_SIGN * np.degrees(program.q) + SMART_SIX_OFFSET_DEG
    np.testing.assert_allclose(raw, expected, atol=0.6e-9)
    back = read_program(path)
    assert back.robot == "smart_six" and back.period == PERIOD
    np.testing.assert_allclose(back.q, program.q, atol=np.radians(1e-9))
    text = path.read_text()
    for key in ("robot", "period_s", "sign", "offset_deg", "start_pose_deg", "home_deg"):
        assert f"# {key}: " in text


def test_ur_read_back_equals_program_and_script_dry_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = moving_run("ur10")
    path = tmp_path / "p.csv"
    exported = export_program(run, "ur", path, ProgramParams(fade=1.0, dwell=0.5))
    program = exported.program
    raw = _data_rows(path, ",")
    cb_period = 0.008  # the UR10 of example-robot-data is a CB-series arm: 125 Hz (issue 21)
    assert program.period == pytest.approx(cb_period, abs=1e-15)
    np.testing.assert_allclose(raw[:, 0], np.arange(program.n) * cb_period, atol=1e-9)  # timing
    np.testing.assert_allclose(raw[:, 1:], program.q, atol=1e-12)  # UR convention = URDF (identity)
    back = read_program(path)
    np.testing.assert_allclose(back.q, program.q, atol=1e-12)
    script = Path(exported.paths[1])
    assert script.read_text() == Path(ur_replay.__file__).read_text()
    capsys.readouterr()
    assert ur_replay.main([str(path), "--dry-run"]) == 0
    duration = (program.n - 1) * cb_period
    expected = f"stream OK: {program.n} rows, {duration:.1f} s at 8 ms, lookahead 0.03 s, gain 300"
    assert expected in capsys.readouterr().out
    header, _, _ = ur_replay.read_stream(str(path))
    assert header["lookahead_s"] == 0.03 and header["gain"] == 300.0


def test_ur_servo_settings_from_the_rig_section_inside_and_outside_ur_rtde_ranges() -> None:
    """servoJ lookahead and gain from a run's rig section: inside ur_rtde's ranges (0.03–0.2 s, 100–2000) they are
    used, at the range ends too; outside, a one-line ParameterError naming the setting; no rig section: defaults."""
    from pipeline.errors import ParameterError
    from pipeline.programs.ur import servo_settings

    assert servo_settings(None)[:2] == (0.03, 300.0)
    assert servo_settings({"servoj": {"lookahead": 0.1, "gain": 500}}) == (0.1, 500.0, "the run's rig section")
    assert servo_settings({"ur": {"lookahead_time": 0.2, "gain": 2000}})[:2] == (0.2, 2000.0)
    assert servo_settings({"lookahead": 0.030000001, "gain": 100})[:2] == (0.030000001, 100.0)
    for rig, field in (({"lookahead": 0.25}, "lookahead 0.25 s"), ({"lookahead": 0.029}, "lookahead 0.029 s"),
                       ({"gain": 99.0}, "gain 99.0"), ({"servoj": {"gain": 2500}}, "gain 2500.0")):
        with pytest.raises(ParameterError, match=f"rig: servoJ {field} is outside ur_rtde's range"):
            servo_settings(rig)


def test_ur_stream_check_states_the_gap_it_found() -> None:
    header = {"period_s": 0.002, "lookahead_s": 0.03, "gain": 300.0}
    problems = ur_replay.check_stream(header, [0.0, 0.002, 0.005], [[0.0] * 6] * 3)
    assert problems == ["row 2: 0.003000 s after the previous row, not 0.002 s"]
    # the first bad row only: two rows with the same fault give one message, for each kind of fault
    bad = [[0.0] * 6, [0.0, float("nan"), 0.0, 0.0, 0.0, 0.0], [float("inf")] + [0.0] * 5]
    assert ur_replay.check_stream(header, [0.0, 0.002, 0.004], bad) == ["row 1: needs 6 finite joint values"]
    still = [[0.0] * 6] * 4
    assert ur_replay.check_stream(header, [0.0, 0.003, 0.006, 0.009], still) == [
        "row 1: 0.003000 s after the previous row, not 0.002 s"]
    bounded = {**header, "q_min_rad": [-1.0] * 6, "q_max_rad": [1.0] * 6, "v_max_rad_s": [1.0] * 6}
    outside = [[0.0] * 6, [0.0] * 5 + [1.5], [0.0] * 5 + [1.5]]
    assert ur_replay.check_stream(bounded, [0.0, 0.002, 0.004], outside) == [
        "row 1 (t = 0.002 s): a joint is outside its limits"]
    fast = [[0.0] * 6, [0.01] + [0.0] * 5, [0.02] + [0.0] * 5]  # 5 rad/s against 1 rad/s
    assert ur_replay.check_stream(bounded, [0.0, 0.002, 0.004], fast) == [
        "row 1 (t = 0.002 s): a step is larger than the speed limit allows"]


def test_output_paths_each_format_cannot_write_are_refused_before_any_work(tmp_path: Path) -> None:
    """A bag onto an existing file (or a folder that is not a bag) and a file format onto a folder are refused;
    a new path, or an existing bag folder for rosbag2, is accepted."""
    from pipeline.programs.export import check_output

    folder = tmp_path / "folder"
    folder.mkdir()
    (tmp_path / "file.c4g").write_text("x")
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    for fmt in ("c4g", "ros2", "ur"):
        with pytest.raises(WorkbenchError, match="is a folder; give a file name"):
            check_output(fmt, folder)
        check_output(fmt, tmp_path / f"new.{fmt}")
    for target in (tmp_path / "file.c4g", folder):
        with pytest.raises(WorkbenchError, match="exists and is not a rosbag2 folder"):
            check_output("rosbag2", target)
    check_output("rosbag2", bag)
    check_output("rosbag2", tmp_path / "new_bag")


def test_ros2_goal_read_back_equals_program_and_is_yaml(tmp_path: Path) -> None:
    import yaml

    run = moving_run("ur10", duration=1.0)
    path = tmp_path / "goal.yaml"
    program = export_program(run, "ros2", path, ProgramParams(fade=0.5, dwell=0.2, velocity_scale=1.0,
                                                              acceleration_scale=1.0, goal_rate=None)).program
    goal = yaml.load(path.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    assert goal["trajectory"]["joint_names"] == list(program.joint_names)
    points = goal["trajectory"]["points"]
    assert len(points) == program.n
    positions = np.array([p["positions"] for p in points])
    np.testing.assert_allclose(positions, program.q, atol=1e-12)
    times = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points])
    np.testing.assert_allclose(times, np.arange(program.n) * PERIOD, atol=1e-12)
    assert goal["goal_time_tolerance"] == {"sec": 0, "nanosec": 500_000_000}  # 0.5 s, as sec + nanosec
    velocities = np.array([p["velocities"] for p in points])
    np.testing.assert_allclose(velocities[1:-1], (program.q[2:] - program.q[:-2]) / (2 * PERIOD), atol=1e-9)
    back = read_program(path)
    np.testing.assert_allclose(back.q, positions, atol=0)
    assert back.quantum == 1e-12  # the header's decimals: 12
    np.testing.assert_allclose(back.t, np.arange(program.n) * PERIOD, rtol=0, atol=1e-12)  # sec + 1e-9·nanosec
    # a goal written with 6 decimals (its header says so) passes on its own resolution: home is 1.570796 rad,
    # 3.3e-7 off π/2, which the default resolution would refuse
    import re

    coarse = tmp_path / "goal6.yaml"
    text = path.read_text().replace("# decimals: 12\n", "# decimals: 6\n")
    coarse.write_text(re.sub(r"-?\d+\.\d{12}", lambda m: f"{float(m.group()):.6f}", text))
    back = read_program(coarse)
    assert back.quantum == pytest.approx(1e-6, rel=1e-12)
    np.testing.assert_allclose(back.q, np.round(program.q, 6), atol=1e-15)
    assert check_program_file(coarse).passed
    refused = check_program(back.q, PERIOD, "ur10", back.home, quantum=1e-12)
    assert not refused.passed and refused.violation.startswith("start: ")
    # a point spoilt by hand: the message names its line in the file (counted here, 1-based) and its field
    lines = path.read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("  - {positions:")) + 4  # the 5th point
    head, tail = lines[k].split("velocities: [", 1)
    lines[k] = head + "velocities: [nan, " + tail.split(", ", 1)[1]
    spoilt = tmp_path / "spoilt.yaml"
    spoilt.write_text("\n".join(lines) + "\n")
    with pytest.raises(WorkbenchError, match=rf"line {k + 1}, field 'velocities': nan is not a finite number"):
        read_program(spoilt)


def test_rosbag2_read_back_with_rosbags(tmp_path: Path, smart_six_program) -> None:
    run, program = smart_six_program
    bag = tmp_path / "bag"
    export_program(run, "rosbag2", bag, ProgramParams(fade=1.0, dwell=0.5))
    assert any(p.suffix == ".mcap" for p in bag.iterdir())
    messages = read_topics(bag, (TOPIC_COMMAND, "/joint_states", TOPIC_IMU_REFERENCE, "/imu/predicted"))
    command = messages[TOPIC_COMMAND]
    assert len(command) == program.n
    np.testing.assert_array_equal(np.array([m.position for _, m in command]), program.q)  # URDF values, exact
    stamps = np.array([s for s, _ in command])
    assert stamps[0] > 1_600_000_000 * 10**9  # a real starting time (issue 21), not 1970
    np.testing.assert_array_equal(stamps - stamps[0], np.arange(program.n) * 2_000_000)
    assert all(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == s for s, m in command)
    assert len(messages["/joint_states"]) == program.n
    replay = program.phase("replay")
    reference = messages[TOPIC_IMU_REFERENCE]
    assert len(reference) == replay.stop - replay.start
    assert reference[0][0] - stamps[0] == replay.start * 2_000_000
    # the predicted sensor at rest (dwell) reads gravity, 9.81 m/s²: the virtual IMU of the whole program
    dwell = program.phase("dwell")
    still = messages["/imu/predicted"][(dwell.start + dwell.stop) // 2][1].linear_acceleration
    assert np.hypot(np.hypot(still.x, still.y), still.z) == pytest.approx(9.81, abs=1e-9)
    assert check_program_file(bag).passed


# ---------------------------------------------------------------------------------------------------- checker


def _at_home(rows: int = 40) -> tuple[np.ndarray, np.ndarray]:
    home = np.radians([0.0, 0.0, 0.0, 0.0, 90.0, 0.0])  # SMART SiX calibration pose, URDF
    return np.tile(home, (rows, 1)), home


def test_checker_default_resolution_is_exact() -> None:
    """Without a stated resolution (quantum) the checker allows rounding only (1e-12 rad): a program held 1 µrad
    off home is refused, by ``check_program`` and by a ``ProgramFile`` that states none."""
    from pipeline.programs.checker import ProgramFile, check_file

    q, home = _at_home()
    assert check_program(q, PERIOD, "smart_six", home).passed
    off = q.copy()
    off[:, 2] += 1e-6
    refused = check_program(off, PERIOD, "smart_six", home)
    assert not refused.passed and refused.violation.startswith("start: joint_3 starts at")
    assert check_file(ProgramFile("c4g", "smart_six", PERIOD, q, home)).passed
    assert not check_file(ProgramFile("c4g", "smart_six", PERIOD, off, home)).passed
    assert check_program(off, PERIOD, "smart_six", home, quantum=2e-6).passed  # within a stated resolution


@pytest.mark.parametrize("joint", [3, 5])
def test_checker_names_the_joint_moving_at_the_start_or_the_end(joint: int) -> None:
    """One joint steps 1.5× the rest allowance (a_max·T², what standstill allows in one period) in the first or
    the last period; the message names that joint, not the first one."""
    robot = load_robot("smart_six")
    q, home = _at_home()
    step = 1.5 * robot.a_max[joint] * PERIOD**2
    start = q.copy()
    start[1:, joint] += step
    result = check_program(start, PERIOD, robot, home)
    assert not result.passed
    assert result.violation.startswith(f"start: {robot.joint_names[joint]} is already moving at t = 0 s")
    end = q.copy()
    end[-2, joint] += step
    result = check_program(end, PERIOD, robot, home)
    assert not result.passed
    assert result.violation.startswith(f"end: {robot.joint_names[joint]} is still moving at the last row")
    within = q.copy()
    within[1:, joint] += 0.5 * robot.a_max[joint] * PERIOD**2  # starts at rest; ends off home
    assert check_program(within, PERIOD, robot, home).violation.startswith(f"end: {robot.joint_names[joint]} ends")


def test_checker_catches_a_jump(tmp_path: Path, smart_six_program) -> None:
    _, program = smart_six_program
    q = np.array(program.q)
    k = program.phase("replay").start + 700
    q[k:, 1] += np.radians(3.0)
    result = check_program(q, PERIOD, "smart_six", program.home)
    assert not result.passed
    assert result.violation.startswith("continuity: joint_2 jumps 3.0")
    assert f"t = {(k - 1) * PERIOD:.3f} s" in result.violation  # the step from row k − 1 to row k


def test_checker_catches_a_speed_violation(smart_six_program) -> None:
    """A smooth over-speed (acceleration within its limit) is reported as speed, at the time it starts."""
    _, program = smart_six_program
    robot = load_robot("smart_six")
    q = np.array(program.q)
    replay = program.phase("replay")
    j = 5  # joint 6 (wide position range); the replay's own motion there is ≤ 0.13 rad/s, ≤ 0.4 rad/s²
    a = 0.5 * robot.a_max[j]
    v_peak = 1.2 * robot.v_max[j]
    begin = replay.start + 100
    n = replay.stop - begin
    t = np.arange(n) * PERIOD
    velocity = np.minimum(a * t, v_peak)
    assert v_peak / a < n * PERIOD
    q[begin : replay.stop, j] += np.cumsum(velocity) * PERIOD
    q[replay.stop :, j] += np.sum(velocity) * PERIOD
    result = check_program(q, PERIOD, robot, program.home)
    assert not result.passed and result.violation.startswith("speed: joint_6")
    onset = begin * PERIOD + robot.v_max[j] / a
    reported = float(result.violation.split("t = ")[1].split(" s")[0])
    assert reported == pytest.approx(onset, abs=0.02)  # ± the replay's own speed / a


def test_checker_catches_a_start_away_from_home(tmp_path: Path, smart_six_program) -> None:
    run, program = smart_six_program
    home = np.array(program.home)
    home[2] += np.radians(2.0)
    result = check_program(program.q, PERIOD, "smart_six", home)
    assert not result.passed and result.violation.startswith("start: joint_3 starts at")
    # the same through a file and the CLI: exit 2, one line naming the violation and its time
    from app.cli import main

    path = tmp_path / "p.c4g"
    export_program(run, "c4g", path, ProgramParams(fade=1.0, dwell=0.5))
    assert main(["check-program", str(path), "--home", "0,0,-88,0,90,0"]) == 2
    assert main(["check-program", str(path)]) == 0


def test_check_program_cli_one_line_on_a_tampered_file(tmp_path: Path, smart_six_program, capsys) -> None:
    from app.cli import main

    run, _ = smart_six_program
    path = tmp_path / "p.c4g"
    export_program(run, "c4g", path, ProgramParams(fade=1.0, dwell=0.5))
    lines = path.read_text().splitlines(keepends=True)
    first_data = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    row = first_data + 1500
    values = lines[row].split()
    values[0] = f"{float(values[0]) + 4.0:.9f}"  # a 4° glitch on axis 1 in one cycle
    lines[row] = " ".join(values) + "\n"
    path.write_text("".join(lines))
    capsys.readouterr()
    assert main(["check-program", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "continuity: joint_1" in err[0] and f"t = {1499 * PERIOD:.3f} s" in err[0]


def test_wrong_format_for_the_robot_is_refused(tmp_path: Path) -> None:
    with pytest.raises(WorkbenchError, match="c4g"):
        export_program(moving_run("ur10", duration=1.0), "c4g", tmp_path / "x.c4g")
    assert not (tmp_path / "x.c4g").exists()


# ---------------------------------------------------------------------------------------------------- odometer


def test_speed_step_appears_in_the_wheel_signal_at_the_program_time_of_ref_fx(tmp_path: Path) -> None:
    from pipeline.programs.odometer import WHEEL_RADIUS

    step_at = 1.5
    run = moving_run(duration=3.0, speed_step_at=step_at)
    bag = tmp_path / "bag"
    odometer_csv = tmp_path / "odometer.csv"
    exported = export_program(run, "rosbag2", bag, ProgramParams(fade=0.5, dwell=0.3), odometer_out=odometer_csv)
    program = exported.program
    messages = read_topics(bag, (TOPIC_WHEELS, TOPIC_IMU_REFERENCE))
    wheel = messages[TOPIC_WHEELS]
    reference = messages[TOPIC_IMU_REFERENCE]
    start = wheel[0][0]  # the bag's starting time (program time 0)
    wheel_step = next(s for s, m in wheel if m.velocity[0] > 24.0 / WHEEL_RADIUS) - start
    fx_step = next(s for s, m in reference if m.linear_acceleration.x > 0.25) - start
    assert wheel_step == fx_step
    assert wheel_step == round((program.replay_offset + step_at) * 1e9)
    table = np.loadtxt(odometer_csv, delimiter=",", skiprows=2)
    assert table.shape[0] == program.n
    np.testing.assert_allclose(table[:, 0], program.t, atol=1e-9)
    still = program.phase_mask("approach", "dwell", "dwell-end", "retreat")
    assert np.all(table[still, 2] == 0.0)
    replay = program.phase("replay")
    np.testing.assert_allclose(table[replay.start : replay.stop, 2], run.speed / WHEEL_RADIUS, rtol=1e-8)


# ---------------------------------------------------------------------------------------------------- UR loop


class StandInControl:
    """A stand-in for ur_rtde's RTDEControlInterface (same method names; there is no robot or URSim here)."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []
        self.target: list[float] | None = None

    def moveJ(self, q, speed, acceleration):  # noqa: N802 (ur_rtde's names)
        self.calls.append(("moveJ", list(q), speed, acceleration))
        self.target = list(q)
        return True

    def initPeriod(self):  # noqa: N802
        self.calls.append(("initPeriod",))
        return len(self.calls)

    def servoJ(self, q, speed, acceleration, time, lookahead, gain):  # noqa: N802
        self.calls.append(("servoJ", list(q), time, lookahead, gain))
        self.target = list(q)
        return True

    def waitPeriod(self, start):  # noqa: N802
        self.calls.append(("waitPeriod", start))

    def servoStop(self):  # noqa: N802
        self.calls.append(("servoStop",))

    def stopScript(self):  # noqa: N802
        self.calls.append(("stopScript",))


class StandInReceive:
    """A stand-in for RTDEReceiveInterface: the arm 'is' where the last command put it, clock at ``period``."""

    def __init__(self, control: StandInControl, period: float = PERIOD) -> None:
        self.control = control
        self.period = period
        self.clock = 1234.5

    def getActualQ(self):  # noqa: N802
        return list(self.control.target)

    def getTimestamp(self):  # noqa: N802
        self.clock += self.period
        return self.clock


def test_ur_streaming_loop_against_a_stand_in(tmp_path: Path) -> None:
    run = moving_run("ur10", duration=1.0)
    path = tmp_path / "p.csv"
    exported = export_program(run, "ur", path, ProgramParams(fade=0.3, dwell=0.1))
    script = Path(exported.paths[1])
    spec = importlib.util.spec_from_file_location("written_replay", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # the written copy, not the package module
    header, times, rows = module.read_stream(str(path))
    cb_period = 0.008  # UR10 (CB-series): one servoJ per 8 ms cycle (issue 21)
    control = StandInControl()
    receive = StandInReceive(control, cb_period)
    recorded = module.stream(control, receive, header, rows)
    assert control.calls[0][0] == "moveJ" and control.calls[0][1] == rows[0]
    servo = [c for c in control.calls if c[0] == "servoJ"]
    assert len(servo) == len(rows) == exported.program.n
    assert all(c[2] == cb_period and c[3] == 0.03 and c[4] == 300.0 for c in servo)
    assert [c[1] for c in servo] == rows
    kinds = [c[0] for c in control.calls[1:-2]]
    assert kinds == ["initPeriod", "servoJ", "waitPeriod"] * len(rows)
    assert [c[0] for c in control.calls[-2:]] == ["servoStop", "stopScript"]
    recorded = np.array(recorded)
    np.testing.assert_allclose(recorded[:, 0], np.arange(len(rows)) * cb_period, atol=1e-9)
    np.testing.assert_allclose(recorded[:, 1:], exported.program.q, atol=1e-12)  # t,q_<joint> in URDF


# ---------------------------------------------------------------------------------------------------- run folder


def test_run_folder_with_rig_columns_replays_cmd(tmp_path: Path) -> None:
    """A run folder with the rig's cmd_<joint> (and qa_<joint>) columns: the program replays cmd_, says so, and
    without them falls back to q_."""
    import json

    from pipeline.programs.rundir import load_run

    robot = load_robot("smart_six")
    run = moving_run(duration=1.0)
    names = robot.joint_names
    command = np.asarray(run.command) + np.radians(0.5)  # a distinguishable pre-compensated command
    header = ["t", *(f"q_{n}" for n in names), *(f"cmd_{n}" for n in names), *(f"qa_{n}" for n in names)]
    table = np.column_stack([run.t, run.command, command, run.command])
    folder = tmp_path / "run"
    folder.mkdir()
    np.savetxt(folder / "joints.csv", table, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    report = {"robot": {"name": "smart_six", "joint_names": list(names)},
              "params": {"clik": {"period": PERIOD}, "scenario": {"name": "x.csv", "sample_rate": 500.0}}}
    (folder / "report.json").write_text(json.dumps(report))
    loaded = load_run(folder, with_imu=False)
    assert loaded.source == "cmd"
    np.testing.assert_allclose(loaded.command, command, atol=1e-15)
    program, summary, check = make_program(loaded, ProgramParams(fade=0.5, dwell=0.2), "c4g")
    assert summary["replayed"].startswith("cmd_<joint>") and check.passed
    replay = program.phase("replay")
    np.testing.assert_allclose(program.q[replay.start : replay.stop], command, atol=1e-15)
    np.savetxt(folder / "joints.csv", table[:, :7], delimiter=",", header=",".join(header[:7]), comments="",
               fmt="%.17g")
    assert load_run(folder, with_imu=False).source == "q"


def test_fixed_point_text_equals_python_formatting() -> None:
    import io

    from pipeline.programs.fixedtext import write_fixed

    rng = np.random.default_rng(4)
    table = np.column_stack([rng.normal(0, 300, 2000), rng.uniform(-7, 7, 2000), np.arange(2000) * 0.002])
    table[:5, 0] = [0.0, -0.0, -4e-13, 2699.9999999996, -0.5]
    buffer = io.StringIO()
    write_fixed(buffer, table, [9, 12, 9], ",")
    lines = buffer.getvalue().splitlines()
    assert len(lines) == table.shape[0]
    places = np.array([9, 12, 9])
    parsed = np.array([[float(v) for v in line.split(",")] for line in lines])
    python = np.array([[float(f"{row[0]:.9f}"), float(f"{row[1]:.12f}"), float(f"{row[2]:.9f}")] for row in table])
    quantum = 10.0 ** -places
    # within half a quantum of the value (x·10^d is rounded in binary, so a tie may go the other way than
    # Python's exact decimal rounding: then it differs from Python's text by one unit in the last place)
    assert np.all(np.abs(parsed - table) <= 0.5 * quantum * (1 + 1e-6) + 1e-15 * np.abs(table))
    assert np.all(np.abs(parsed - python) <= quantum * (1 + 1e-3))
    assert np.mean(parsed == python) > 0.99
    assert all("  " not in line and not line.startswith(" ") for line in lines)  # no padding


def test_fixed_text_of_a_table_at_its_widest_is_written_whole(monkeypatch) -> None:
    """Every value negative with the most integer digits of its column, so each row is exactly as long as the
    buffer allows per row (sign, digits, '.', decimals, separators, newline): the text is complete and exact,
    row by row, in one chunk and across chunks."""
    import io

    from pipeline.programs import fixedtext

    row = "-12.5,-3.25,-100.000\n"
    table = np.tile([-12.5, -3.25, -100.0], (7, 1))
    buffer = io.StringIO()
    fixedtext.write_fixed(buffer, table, [1, 2, 3], ",")
    assert buffer.getvalue() == row * 7
    small = io.StringIO()
    monkeypatch.setattr(fixedtext, "ROWS_PER_CHUNK", 3)  # 3 + 3 + 1 rows
    fixedtext.write_fixed(small, table, [1, 2, 3], ",")
    assert small.getvalue() == row * 7


@pytest.mark.parametrize(("values", "decimals", "digits"), [
    ([0.0], 3, 1), ([0.4], 0, 1), ([9.9994], 3, 1), ([9.9996], 3, 2), ([-123.456], 2, 3), ([99999.5], 0, 6),
    ([1e12, -3.0], 4, 13), ([], 5, 1),
])
def test_fixed_text_row_width_counts_the_integer_digits_of_the_rounded_largest_value(values, decimals, digits):
    """The kernel writes into a buffer sized from each column's integer digits after rounding to its decimals (the
    kernel has no bounds check, so the count must never be short): 9.9996 at 3 decimals rounds to 10.000, two
    digits; 99999.5 at 0 decimals rounds to 100000 (ties to even), six; an empty column, one."""
    from pipeline.programs.fixedtext import _integer_digits

    assert _integer_digits(np.array(values), decimals) == digits


def test_rig_tracking_model_gives_the_predicted_actual_over_the_whole_program() -> None:
    """With report.json's rig.tracking (branch rig's layout), the predicted joints lag the command: behind it
    while the approach accelerates, equal at rest."""
    run = dataclasses.replace(moving_run(duration=1.0), rig={
        "model": "second_order", "tracking": {"delay_s": 0.02, "natural_frequency_hz": [12.0] * 6,
                                              "damping": [0.7] * 6}})
    program = build_program(run, ProgramParams(fade=0.5, dwell=0.5))
    assert program.predicted_source.startswith("rig tracking model")
    approach = program.phase("approach")
    k = approach.start + (approach.stop - approach.start) // 3
    moving = np.abs(program.q[k] - program.home) > 1e-3
    assert np.all(np.abs(program.predicted[k] - program.home)[moving] < np.abs(program.q[k] - program.home)[moving])
    dwell = program.phase("dwell")
    np.testing.assert_allclose(program.predicted[dwell.stop - 1], program.q[dwell.stop - 1], atol=1e-6)


def test_a_file_in_the_wrong_convention_fails_the_check(tmp_path: Path, smart_six_program) -> None:
    run, _ = smart_six_program
    path = tmp_path / "p.c4g"
    export_program(run, "c4g", path, ProgramParams(fade=1.0, dwell=0.5))
    identity = "# sign: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]"
    text = path.read_text().replace("# sign: [-1.0, 1.0, -1.0, -1.0, 1.0, -1.0]", identity)
    assert "# sign: [1.0, 1.0, 1.0" in text
    path.write_text(text)
    result = check_program_file(path)
    assert not result.passed and result.violation.startswith("convention:")


# ---------------------------------------------------------------------------------------------------- torque

# Hand calculation of the static moment about the UR10's wrist_1 axis at the controller pose 0, −90, 0, 0, 90, 0°
# (upper arm and forearm straight up, wrist_1 turned so that wrist_2's axis is horizontal and the tool points
# straight up).  From UR's own tables ("DH Parameters for calculations of kinematics and dynamics", CB3 UR10,
# written out here, not read from pipeline/kinematics): d5 = 0.1157 m; link masses m4 = m5 = 2.0 kg, m6 = 0.365 kg;
# centres of mass in the standard-DH frame of the link: link 4 (0, 0.007, 0.018), link 5 (0, 0.007, 0.018),
# link 6 (0, 0, −0.026).  At this pose z4 (wrist_2's axis) is horizontal and perpendicular to wrist_1's axis, so
# the horizontal lever about wrist_1 is the z4 component of a point's position from frame 4's origin (which lies
# on wrist_1's axis): link 4's CoM 0.018 m; frame 5 sits d5 along z4 and its y5 = −z4 (α5 = −90°), so link 5's
# CoM is at d5 − 0.007 m; frame 6 and link 6's CoM lie on the vertical tool axis through it: d5; the payload's
# CoM (on the tool axis, 15 mm out of the flange): d5.  Static moment τ4 = g·(m4·0.018 + m5·(d5 − 0.007) + m6·d5
# + m·d5); the limit is 54 N·m (ur_description effort of wrist_1).
UR10_WRIST_POSE_DEG = (0.0, -90.0, 0.0, 0.0, 90.0, 0.0)
G = 9.81
UR10_D5 = 0.1157
UR10_WRIST1_LIMIT = 54.0
UR10_ARM_WRIST1_KGM = 2.0 * 0.018 + 2.0 * (UR10_D5 - 0.007) + 0.365 * UR10_D5


def _hand_wrist1_torque(mass: float) -> float:
    return G * (UR10_ARM_WRIST1_KGM + mass * UR10_D5)


UR10_THRESHOLD_MASS = (UR10_WRIST1_LIMIT / G - UR10_ARM_WRIST1_KGM) / UR10_D5  # ≈ 45.0 kg


def still_run(robot_name: str, pose_deg: tuple[float, ...], duration: float = 0.5) -> RunData:
    """A replay that stands still at ``pose_deg`` (controller convention): torque = the static moment throughout."""
    from pipeline.kinematics.conventions import joint_convention

    q = joint_convention(robot_name).from_controller(np.radians(np.asarray(pose_deg)))
    t = np.arange(int(round(duration / PERIOD)) + 1) * PERIOD
    return RunData(robot=robot_name, t=t, period=PERIOD, command=np.tile(q, (t.size, 1)), source="q", name="still")


def test_static_wrist_torque_matches_the_hand_calculation() -> None:
    assert UR10_THRESHOLD_MASS == pytest.approx(45.0, abs=0.1)  # the figure quoted in the report
    params = ProgramParams(home_deg=UR10_WRIST_POSE_DEG, fade=0.0, dwell=0.1, payload_mass=20.0)
    _, summary, check = make_program(still_run("ur10", UR10_WRIST_POSE_DEG), params, "ur")
    assert check.passed, check.violation
    assert check.peak_torque[3] == pytest.approx(_hand_wrist1_torque(20.0), rel=2e-3)
    wrist1 = summary["torque"]["joints"]["wrist_1_joint"]
    assert wrist1["limit_nm"] == UR10_WRIST1_LIMIT
    assert wrist1["percent_of_limit"] == pytest.approx(100 * _hand_wrist1_torque(20.0) / UR10_WRIST1_LIMIT, rel=2e-3)


def test_payload_heavier_than_the_ur10_wrist_allows_fails_in_one_line(tmp_path: Path, capsys) -> None:
    from app.cli import main

    path = tmp_path / "still.csv"
    light = ProgramParams(home_deg=UR10_WRIST_POSE_DEG, fade=0.0, dwell=0.1, payload_mass=0.98 * UR10_THRESHOLD_MASS)
    export_program(still_run("ur10", UR10_WRIST_POSE_DEG), "ur", path, light)  # passes just below the threshold
    heavy = dataclasses.replace(light, payload_mass=1.02 * UR10_THRESHOLD_MASS)
    with pytest.raises(ProgramRejected, match="torque: wrist_1_joint"):
        export_program(still_run("ur10", UR10_WRIST_POSE_DEG), "ur", tmp_path / "heavy.csv", heavy)
    assert not (tmp_path / "heavy.csv").exists()
    capsys.readouterr()
    assert main(["check-program", str(path)]) == 0  # the file states its payload (0.98 × threshold)
    assert f"torques with a {0.98 * UR10_THRESHOLD_MASS:g} kg payload" in capsys.readouterr().out  # the header's
    assert main(["check-program", str(path), "--payload-mass", f"{1.02 * UR10_THRESHOLD_MASS:.3f}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    expected = _hand_wrist1_torque(1.02 * UR10_THRESHOLD_MASS)
    assert err[0].startswith("FAIL: torque: wrist_1_joint needs ")
    value = float(err[0].split("needs ")[1].split(" N·m")[0])
    assert value == pytest.approx(expected, rel=2e-3)
    assert "t = 0.000 s" in err[0] and "54 N·m" in err[0] and "kg payload" in err[0]


def test_summary_reports_torque_peaks_and_not_published(smart_six_program) -> None:
    from pipeline.programs.export import summary_lines

    run, _ = smart_six_program
    _, summary, check = make_program(run, ProgramParams(fade=1.0, dwell=0.5), "c4g")
    assert check.passed, check.violation
    torque = summary["torque"]
    assert torque["payload_mass_kg"] == pytest.approx(0.40)
    for j, joint in enumerate(torque["joints"].values()):
        assert joint["limit_nm"] == "not published" and joint["peak_nm"] > 0.0
        assert joint["payload_moment_limit_nm"] == ((11.7, 11.7, 5.8)[j - 3] if j >= 3 else "not published")
    text = "\n".join(summary_lines(summary))
    assert "limit not published" in text and "payload moment" in text
    # the payload's static share on axis 5 is bounded by m·g·(lever ≤ flange-to-axis-5 distance + 45 mm): tiny
    assert 0.0 < check.payload_peak[4] < 0.40 * G * 0.3


class _FakeRobot:
    """ur_rtde's RTDEControlInterface and RTDEReceiveInterface in one, recording every call; its actual joints
    trail the last servoJ target by 0.01 rad and its clock starts at 1000 s and ticks 0.002 s per cycle."""

    def __init__(self):
        self.calls: list[tuple] = []
        self.target = [0.0] * 6
        self.clock = 1000.0

    def moveJ(self, q, speed, acceleration):  # noqa: N802 (ur_rtde's names)
        self.calls.append(("moveJ", list(q), speed, acceleration))
        self.target = list(q)

    def initPeriod(self):  # noqa: N802
        self.calls.append(("initPeriod",))
        return len(self.calls)

    def servoJ(self, q, speed, acceleration, period, lookahead, gain):  # noqa: N802
        self.calls.append(("servoJ", list(q), speed, acceleration, period, lookahead, gain))
        self.target = list(q)

    def waitPeriod(self, token):  # noqa: N802
        self.calls.append(("waitPeriod", token))
        self.clock += 0.002

    def servoStop(self):  # noqa: N802
        self.calls.append(("servoStop",))

    def stopScript(self):  # noqa: N802
        self.calls.append(("stopScript",))

    def getTimestamp(self):  # noqa: N802
        return self.clock

    def getActualQ(self):  # noqa: N802
        return [v - 0.01 for v in self.target]


def test_ur_replay_streams_every_row_with_servoj_and_records_in_the_urdf_convention(tmp_path, monkeypatch, capsys):
    """The replay script with a fake robot: moveJ to the first row at the header's speed and acceleration, one
    initPeriod/servoJ/waitPeriod per row with the header's period, lookahead and gain, servoStop and stopScript at
    the end; the record's t counts from the first sample and its joints are q_urdf = sign·(q_controller − offset)
    worked out by hand. ``main`` refuses a run without --robot-ip (exit 2) and writes the record with one."""
    import types

    header = {"period_s": 0.002, "lookahead_s": 0.05, "gain": 500.0, "movej_speed_rad_s": 0.3,
              "movej_acceleration_rad_s2": 0.6, "sign": [1, -1, 1, 1, -1, 1], "offset_deg": [0, 90, 0, 0, 0, 180],
              "joints": ["a", "b", "c", "d", "e", "f"]}
    rows = [[0.1 * k + 0.01 * j for j in range(6)] for k in range(3)]
    robot = _FakeRobot()
    recorded = ur_replay.stream(robot, robot, header, rows)
    assert robot.calls[0] == ("moveJ", rows[0], 0.3, 0.6)
    servo = [c for c in robot.calls if c[0] == "servoJ"]
    assert servo == [("servoJ", row, 0.0, 0.0, 0.002, 0.05, 500.0) for row in rows]
    assert [c[0] for c in robot.calls[1:5]] == ["initPeriod", "servoJ", "waitPeriod", "initPeriod"]
    assert robot.calls[-2:] == [("servoStop",), ("stopScript",)]
    np.testing.assert_allclose([r[0] for r in recorded], [0.0, 0.002, 0.004], atol=1e-9)
    actual = rows[2][:]  # the last row's target less 0.01 rad, then sign·(q − offset)
    expected = [s * (q - 0.01 - math.radians(o)) for q, s, o in zip(actual, header["sign"], header["offset_deg"],
                                                                    strict=True)]
    np.testing.assert_allclose(recorded[2][1:], expected, atol=1e-12)
    assert ur_replay.to_urdf({}, [0.5] * 6) == [0.5] * 6  # no convention stated: the identity

    stream = tmp_path / "p.csv"
    lines = [f"# {key}: {json.dumps(value)}" for key, value in {**header, "home_rad": rows[0]}.items()]
    lines += ["t,a,b,c,d,e,f"] + [",".join(f"{v:.9f}" for v in [0.002 * k, *row]) for k, row in enumerate(rows)]
    stream.write_text("\n".join(lines) + "\n")
    assert ur_replay.main([str(stream)]) == 2
    assert "--robot-ip is needed" in capsys.readouterr().err
    fake = _FakeRobot()
    monkeypatch.setitem(sys.modules, "rtde_control", types.SimpleNamespace(RTDEControlInterface=lambda ip: fake))
    monkeypatch.setitem(sys.modules, "rtde_receive", types.SimpleNamespace(RTDEReceiveInterface=lambda ip: fake))
    record = tmp_path / "measured.csv"
    assert ur_replay.main([str(stream), "--robot-ip", "10.0.0.2", "--record", str(record)]) == 0
    out = record.read_text().splitlines()
    assert out[0] == "t,q_a,q_b,q_c,q_d,q_e,q_f" and len(out) == 4
    np.testing.assert_allclose([float(v) for v in out[3].split(",")[1:]], expected, atol=1e-9)
    assert "stream OK: 3 rows, 0.0 s at 2 ms, lookahead 0.05 s, gain 500.0" in capsys.readouterr().out


@pytest.mark.parametrize(("text", "message"), [
    ("# period_s: 0.002\n", "no column header"),
    ("t,a\n0.0,x\n", "row 2 is not numbers"),
    ("t,a,b\n0.0,1.0\n", "row 2 has 2 values, expected 3"),
])
def test_ur_replay_refuses_a_stream_it_cannot_read_with_the_row(tmp_path, text, message, capsys):
    path = tmp_path / "s.csv"
    path.write_text(text)
    with pytest.raises(ur_replay.StreamError, match=message):
        ur_replay.read_stream(str(path))
    assert ur_replay.main([str(path), "--dry-run"]) == 2
    assert message in capsys.readouterr().err


def test_ur_replay_check_names_settings_outside_ur_rtde_ranges_and_a_wrong_home():
    """lookahead 0.03–0.2 s and gain 100–2000 (ur_rtde's servoJ documentation), edges included; a missing
    period stops the check; fewer than two rows; a first row away from home_rad by more than 1e-6 rad."""
    rows = [[0.0] * 6, [0.0] * 6]
    times = [0.0, 0.002]
    ok = {"period_s": 0.002, "lookahead_s": 0.03, "gain": 2000.0}
    assert ur_replay.check_stream(ok, times, rows) == []
    assert ur_replay.check_stream({**ok, "lookahead_s": 0.2, "gain": 100.0}, times, rows) == []
    assert ur_replay.check_stream({**ok, "lookahead_s": 0.21, "gain": 99.0}, times, rows) == [
        "lookahead 0.21 s outside ur_rtde's range (0.03, 0.2)", "gain 99.0 outside ur_rtde's range (100.0, 2000.0)"]
    assert ur_replay.check_stream({**ok, "lookahead_s": 0.029}, times, rows) == [
        "lookahead 0.029 s outside ur_rtde's range (0.03, 0.2)"]
    assert ur_replay.check_stream({"lookahead_s": 0.05}, times, rows) == ["header: period_s missing or not positive"]
    assert ur_replay.check_stream(ok, times[:1], rows[:1]) == ["the stream has fewer than 2 rows"]
    assert ur_replay.check_stream({**ok, "home_rad": [0.0] * 5 + [2e-6]}, times, rows) == [
        "the first row is not the home pose"]
    assert ur_replay.check_stream({**ok, "home_rad": [0.0] * 5 + [0.9e-6]}, times, rows) == []


def test_tracking_model_is_read_from_each_form_of_a_reports_rig_section():
    """report.json's rig section states the tracking model as rig.tracking {delay_s, natural_frequency_hz,
    damping}, as rig.model {delay, natural_frequency, damping} or flat on rig; the first complete block wins; an
    incomplete or unreadable one gives None (an ideal rig), so does a section that is not a table."""
    from pipeline.programs.rundir import tracking_model

    tracking = {"delay_s": 0.006, "natural_frequency_hz": [12.0] * 6, "damping": [0.7] * 6}
    model = tracking_model({"tracking": tracking})
    assert (model.delay, model.natural_frequency, model.damping) == (0.006, (12.0,) * 6, (0.7,) * 6)
    older = tracking_model({"model": {"delay": 0.01, "natural_frequency": [9.0] * 6, "damping": [0.5] * 6}})
    assert (older.delay, older.natural_frequency[0], older.damping[0]) == (0.01, 9.0, 0.5)
    flat = tracking_model({"delay_s": 0.02, "natural_frequency_hz": [8.0] * 6, "damping": [0.6] * 6})
    assert (flat.delay, flat.natural_frequency[0]) == (0.02, 8.0)
    both = tracking_model({"tracking": {"delay_s": 0.001}, "model": {**tracking, "delay_s": 0.003}})
    assert both.delay == 0.003  # the incomplete tracking block is passed over
    assert tracking_model({"tracking": {**tracking, "damping": ["x"] * 6}}) is None
    for section in (None, [], "rig", {"tracking": "x"}, {}):
        assert tracking_model(section) is None


@pytest.mark.parametrize(("changes", "message"), [
    ({"t": np.zeros(1), "command": np.zeros((1, 6))}, "joints.csv needs at least 2 rows"),
    ({"command": np.zeros((3, 5))}, r"expected 6 joint columns on 3 rows, got shape \(3, 5\)"),
    ({"predicted_imu": np.zeros((3, 3))}, r"predicted_imu must have shape \(3, 6\), got \(3, 3\)"),
    ({"reference_imu": np.zeros((2, 6))}, r"reference_imu must have shape \(3, 6\)"),
    ({"speed": np.zeros((3, 1))}, r"speed must have shape \(3,\), got \(3, 1\)"),
    ({"period": 0.0}, "controller period 0.0 s must be positive"),
    ({"period": float("nan")}, "controller period nan s must be positive"),
])
def test_run_data_of_mismatched_shapes_is_refused_naming_the_table(changes, message):
    arrays = {"robot": "smart_six", "t": np.arange(3) * PERIOD, "period": PERIOD, "command": np.zeros((3, 6)),
              "source": "q"}
    with pytest.raises(WorkbenchError, match=message):
        RunData(**{**arrays, **changes})


def _header_lines(**changes) -> list[str]:
    fields = {"robot": "ur10", "period_s": 0.008, "sign": [1, 1, 1, 1, 1, 1], "offset_deg": [0, -90, 0, -90, 0, 0],
              "home_deg": [0, -90, 90, -90, -90, 0], "decimals": 9, **changes}
    return ["\ufeff# washout-workbench program", "# a note: without the key syntax", *(
        f"# {key}: {json.dumps(value)}" for key, value in fields.items() if value is not None)]


def test_program_header_is_read_with_its_title_and_notes_skipped_and_its_edges_inclusive():
    """``# key: value`` lines are JSON; a title line and a key with a space are not fields; a BOM is dropped; the
    ranges' edges are accepted (period 0.1 ms and 1 s, 17 decimals, angles of ±3600°)."""
    from pipeline.programs.header import parse_header

    fields = parse_header(_header_lines(), "p.csv")
    assert fields["robot"] == "ur10" and fields["period_s"] == 0.008 and fields["decimals"] == 9
    assert fields["sign"] == [1.0] * 6 and fields["offset_deg"] == [0.0, -90.0, 0.0, -90.0, 0.0, 0.0]
    assert "a note" not in fields and "washout-workbench program" not in fields
    for edge in ({"period_s": 1e-4}, {"period_s": 1.0}, {"decimals": 17}, {"decimals": 0},
                 {"home_deg": [3600, -3600, 0, 0, 0, 0]}, {"sign": [-1, 1, -1, 1, -1, 1]}):
        parse_header(_header_lines(**edge), "p.csv")


@pytest.mark.parametrize(("changes", "message"), [
    ({"robot": None}, "header has no 'robot'; is this a program exported by the workbench?"),
    ({"sign": None}, "header has no 'sign'"),
    ({"robot": 5}, "header field 'robot' is '5', not a robot name"),
    ({"period_s": 2.0}, r"header field 'period_s' is '2.0', outside 0.0001 … 1;"),
    ({"period_s": 5e-5}, "header field 'period_s' is '5e-05', outside"),
    ({"decimals": 18}, "header field 'decimals' is '18', outside 0 … 17"),
    ({"decimals": 2.5}, "header field 'decimals' is '2.5', not a whole number"),
    ({"sign": [1, 1, 1, 1, 1, 0.5]}, "header field 'sign' must hold six values of \\+1 or -1"),
    ({"sign": [1, 1, 1]}, "header field 'sign' must be a list of 6 numbers"),
    ({"offset_deg": [0, 0, 0, 0, 0, 3600.5]}, r"header field 'offset_deg\[5\]' is '3600.5', outside -3600 … 3600"),
    ({"home_rad": [0, 0, 0, 0, 0, "x"]}, r"header field 'home_rad\[5\]' is 'x', not a number"),
])
def test_program_header_refuses_each_bad_field_naming_it(changes, message):
    from pipeline.errors import InputError
    from pipeline.programs.header import parse_header

    with pytest.raises(InputError, match=f"^p.csv: {message}"):
        parse_header(_header_lines(**changes), "p.csv")


def test_program_header_refuses_non_finite_unreadable_and_too_deep_values():
    from pipeline.errors import InputError
    from pipeline.limits import MAX_JSON_DEPTH
    from pipeline.programs.header import parse_header

    lines = _header_lines()
    with pytest.raises(InputError, match=r"header field 'period_s' is NaN is not a finite number \('NaN'\)"):
        parse_header([*lines, "# period_s: NaN"], "p.csv")
    with pytest.raises(InputError, match=r"header field 'robot' is not readable \('\{ur10'\); re-export"):
        parse_header([*lines, "# robot: {ur10"], "p.csv")
    deep = "[" * (MAX_JSON_DEPTH + 1) + "]" * (MAX_JSON_DEPTH + 1)
    with pytest.raises(InputError, match="header field 'phases' is longer or deeper than a program header holds"):
        parse_header([*lines, f"# phases: {deep}"], "p.csv")
    parse_header([*lines, "# phases: " + "[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH], "p.csv")


def test_checking_a_file_with_another_payload_mass_refuses_one_outside_0_to_100_kg(tmp_path: Path,
                                                                                   smart_six_program) -> None:
    """``check --payload-mass``: 0 and 100 kg are checked (the edges), NaN, −0.1 and 100.1 kg are refused in one
    line naming the option; the checked payload is the one given."""
    from pipeline.errors import InputError

    run, _ = smart_six_program
    path = tmp_path / "p.c4g"
    export_program(run, "c4g", path, ProgramParams(fade=1.0, dwell=0.5))
    for mass in (0.0, 100.0):
        check_program_file(path, payload_mass=mass)
    for mass in (float("nan"), -0.1, 100.1, float("inf")):
        with pytest.raises(InputError, match=r"^--payload-mass: .* kg must lie in 0–100 kg$"):
            check_program_file(path, payload_mass=mass)


def test_an_export_that_would_not_fit_on_disk_is_refused_before_any_work(tmp_path: Path, monkeypatch) -> None:
    """The space an export needs is rows × bytes per row (ur: 110) plus a tenth and 64 MiB: 10⁶ rows need
    1.1·1.1·10⁸ + 2²⁶ = 188 108 864 bytes; exactly that much free passes, one byte less is refused in one line; a
    format without a size estimate is not checked."""
    import shutil
    from types import SimpleNamespace

    from pipeline.errors import InputError
    from pipeline.programs.export import check_disk_space

    need = 188_108_864
    monkeypatch.setattr(shutil, "disk_usage", lambda where: SimpleNamespace(free=need))
    check_disk_space("ur", tmp_path / "p.csv", 1_000_000)
    monkeypatch.setattr(shutil, "disk_usage", lambda where: SimpleNamespace(free=need - 1))
    with pytest.raises(InputError, match=r"^--out: the ur export of 1,000,000 rows needs about 0\.2 GB, .* has 0\.2 GB "
                                         r"free; free some space or write elsewhere$"):
        check_disk_space("ur", tmp_path / "missing" / "deeper" / "p.csv", 1_000_000)
    check_disk_space("ros2", tmp_path / "p.yaml", 10**9)
