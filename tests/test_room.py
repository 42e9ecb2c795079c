"""Room to move (issue 13): travel margins before any CLIK, the fitted neutral pose, the neutral-pose override."""

from __future__ import annotations

import dataclasses
import functools
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

import pipeline
from pipeline.errors import ParameterError
from pipeline.files.params import ParameterSet, params_from_dict, params_to_dict
from pipeline.kinematics.robots import load_robot
from pipeline.kinematics.room import AXES, EXTRA_TRAVEL, fit_neutral_pose, room_to_move, with_neutral_pose
from pipeline.runner import controller_rate_scenario, scenario_from_params
from pipeline.washout.modes import accel_washout


def _motion(displacement: np.ndarray) -> SimpleNamespace:
    """A washout-like motion: the given (N, 3) displacement, neutral attitude."""
    n = displacement.shape[0]
    t = np.arange(n) * 0.01
    zeros = np.zeros((n, 3))
    return SimpleNamespace(t=t, position=displacement, rotation=np.tile(np.eye(3), (n, 1, 1)), euler=zeros,
                           acceleration=zeros, angular_velocity=zeros)


@pytest.mark.parametrize("name", ["smart_six", "ur10"])
def test_envelope_check_says_whether_the_run_fits(name):
    robot = load_robot(name)
    small = np.zeros((50, 3))
    small[:, 0] = np.linspace(0.0, 0.02, 50)
    report = room_to_move(robot, _motion(small))
    assert report.fits and report.needs["+x"] == pytest.approx(0.02)
    huge = small * 150.0  # 3 m forward: beyond any arm here
    report = room_to_move(robot, _motion(huge))
    assert not report.fits and report.margin["+x"] < -2.0 and report.limited_by["+x"] != "explored"
    assert report.poses_reached < report.poses_checked


@functools.cache
def _braking_motion():
    params = dataclasses.replace(ParameterSet(), scenario=dataclasses.replace(ParameterSet().scenario,
                                                                              name="emergency-braking"))
    scenario = controller_rate_scenario(scenario_from_params(params), params)
    return params, accel_washout(scenario, params.accel_washout)


@functools.cache
def _fit(name: str):
    params, motion = _braking_motion()
    return fit_neutral_pose(load_robot(name), motion, params.thresholds)


@pytest.mark.parametrize("name", ["smart_six", "ur10"])
def test_fitted_neutral_pose_gives_more_travel_than_the_default(name):
    robot = load_robot(name)
    fit = _fit(name)
    default, fitted = fit.default, fit.fitted
    assert fitted.fits
    assert fitted.worst_margin >= default.worst_margin - 1e-9
    if default.worst_margin < 0.9 * EXTRA_TRAVEL:  # the default leaves the stop short of room: the fit must add it
        assert fitted.worst_margin > default.worst_margin + 0.005
        assert fitted.margin["+x"] > default.margin["+x"]  # the axis the stop needs
    # the fitted pose keeps the sensor world-aligned as the default does (forward kinematics as the oracle)
    r_default = robot.sensor_placement(robot.neutral_q).rotation
    r_fitted = robot.sensor_placement(np.array(fit.neutral_q)).rotation
    assert np.linalg.norm(pin.log3(r_default.T @ r_fitted)) < 1e-5
    assert all(robot.q_min[j] + 0.05 <= fit.neutral_q[j] <= robot.q_max[j] - 0.05 for j in range(6))
    assert set(fitted.travel) == set(AXES)


def test_fitted_neutral_pose_passes_emergency_braking_on_the_smart_six():
    """The fitted pose passes the emergency stop on the SMART SiX (with this branch's model the default pose has
    ~130 mm of the ~150 mm forward travel the stop needs). UR10: see the report of issue 13 (its CLIK saturates
    at the estimated acceleration limits whatever the neutral pose)."""
    params, _ = _braking_motion()
    fit = _fit("smart_six")
    fitted = dataclasses.replace(params, robot=dataclasses.replace(params.robot, neutral_q=fit.neutral_q))
    result = pipeline.run(None, fitted)
    assert result.metrics.verdict.passed, result.metrics.verdict.failures
    np.testing.assert_allclose(result.clik.q[0], fit.neutral_q, atol=1e-9)  # the CLIK starts there


def test_neutral_pose_override_is_validated():
    robot = load_robot("ur10")
    assert with_neutral_pose(robot, None) is robot
    bad = np.array(robot.neutral_q)
    bad[2] = 10.0
    with pytest.raises(ParameterError, match="joint 3"):
        with_neutral_pose(robot, bad)
    tilted = np.array(robot.neutral_q)
    tilted[4] += 0.2
    with pytest.raises(ParameterError, match="world-aligned"):
        with_neutral_pose(robot, tilted)
    data = params_to_dict(ParameterSet())
    data["robot"]["neutral_q"] = list(robot.neutral_q)
    assert params_from_dict(data).robot.neutral_q == pytest.approx(tuple(robot.neutral_q))
    data["robot"]["neutral_q"] = [0.0] * 5
    with pytest.raises(ParameterError, match="neutral_q"):
        params_from_dict(data)


def test_runner_reports_room_before_the_clik_and_exports_it():
    from pipeline.files.export import report_dict
    from pipeline.runner import StagedPipeline

    seen = []
    short = dataclasses.replace(ParameterSet().scenario, name="tilt-step", duration=8.0)
    result = StagedPipeline(retain=False).run(dataclasses.replace(ParameterSet(), scenario=short), on_room=seen.append)
    assert seen and seen[0] is result.room and result.room.fits
    report = report_dict(result)
    assert report["room_to_move"]["fits"] is True and len(report["robot"]["neutral_q"]) == 6


def test_ik_accepts_a_pose_reached_to_the_acceptance_not_the_tolerance():
    """The room's IK (damped least squares, continued from the neutral pose): when the iterations run out before
    the tolerance, it reports convergence exactly when forward kinematics (the oracle) puts the sensor within
    ``accept`` of the target — and the target is a real pose, so an exact error sign/measure is needed."""
    from pipeline.kinematics.room import Limits, _Solver

    robot = load_robot("smart_six")
    solver = _Solver(robot, Limits())
    start = robot.sensor_placement(robot.neutral_q)
    target = start.translation + np.array([0.12, -0.05, 0.08])
    for iterations, accept in ((2, 1e-2), (2, 1e-9), (30, 1e-4)):
        q, converged, _ = solver.solve(robot.neutral_q, target, start.rotation, iterations=iterations,
                                       tolerance=1e-14, accept=accept)
        reached = robot.sensor_placement(q)
        error = max(np.abs(reached.translation - target).max(),
                    np.abs(pin.log3(start.rotation @ reached.rotation.T)).max())
        assert converged == (error < accept), (iterations, accept, error)
    assert converged  # 30 iterations reach 1e-4


def test_room_report_margins_fit_and_words_by_hand() -> None:
    """A hand-made report: margin = travel − needs per axis, fits only when no margin is negative and every
    extreme pose is reached; the words show mm, '>' for an axis explored without a limit, the unreached poses with
    the first time, and the acceleration estimate in %; to_dict rounds to 0.1 mm."""
    from pipeline.kinematics.room import AXES, RoomReport

    needs = dict.fromkeys(AXES, 0.1)
    travel = {**dict.fromkeys(AXES, 0.25), "-z": 0.08}
    limited = {**dict.fromkeys(AXES, "explored"), "-z": "joint 3 limit"}
    report = RoomReport("ur10", (0.0, -1.5707963, 1.5707963, 0.0, 0.0, 0.0), (0.5, 0.1, 0.8), needs, travel, limited,
                        poses_checked=12, poses_reached=11, first_unreached_t=3.25, worst_pose_joint_margin=0.2,
                        min_pose_manipulability=0.03, manipulability=0.0512, acceleration_ratio=0.42)
    assert report.margin["+x"] == pytest.approx(0.15) and report.margin["-z"] == pytest.approx(-0.02)
    assert report.worst_margin == pytest.approx(-0.02) and not report.fits
    lines = report.describe()
    assert lines[0] == "neutral q = [0.0, -90.0, 90.0, 0.0, 0.0, 0.0]° (sensor at 0.500, 0.100, 0.800 m), " \
                       "manipulability 0.0512"
    assert lines[2] == "  +x      100   >250     +150  (explored to here)  [mm]"
    assert lines[7] == "  -z      100     80      -20  joint 3 limit  [mm]"
    assert lines[8] == "  1 of 12 extreme poses are out of reach (first at 3.25 s)"
    assert "≈ 42 % of the limits" in lines[9] and "does NOT fit" in lines[10]
    reached = dataclasses.replace(report, poses_reached=12, travel={**travel, "-z": 0.1})
    assert reached.fits and reached.describe()[-1] == "  envelope fits the robot"
    assert "the 12 extreme poses of the washout (displacement and tilt) are reachable: worst joint margin 11.5°, " \
           "manipulability ≥ 0.03" in reached.describe()[8]
    data = report.to_dict()
    assert data["needs_mm"]["+x"] == 100.0 and data["margin_mm"]["-z"] == -20.0 and data["fits"] is False
