"""Tests of pipeline/kinematics/conventions.py against independent oracles.

Oracles: the Comau SMART SiX manual (calibration pose and work-area table, DESIGN.md "Comau SMART SiX —
manufacturer data") checked through this project's forward kinematics, and Universal Robots' published DH tables
(universal-robots.com, "DH Parameters for calculations of kinematics and dynamics") written out here.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pipeline.errors import RobotError
from pipeline.kinematics.conventions import JointConvention, home_pose, joint_convention
from pipeline.kinematics.robots import load_robot, robot_names


@pytest.mark.parametrize("name", robot_names())
def test_round_trip_both_ways_and_batched(name: str) -> None:
    convention = joint_convention(name)
    assert isinstance(convention, JointConvention) and convention.robot == name
    rng = np.random.default_rng(7)
    q = rng.uniform(-3.0, 3.0, size=(4, 5, 6))
    np.testing.assert_allclose(convention.from_controller(convention.to_controller(q)), q, atol=1e-14)
    np.testing.assert_allclose(convention.to_controller(convention.from_controller(q)), q, atol=1e-14)
    assert convention.to_controller(q[0, 0]).shape == (6,)


def test_unknown_robot_and_bad_shape_are_one_line_errors() -> None:
    with pytest.raises(RobotError, match="kuka"):
        joint_convention("kuka")
    with pytest.raises(RobotError, match="kuka"):
        home_pose("kuka")
    with pytest.raises(RobotError, match="shape"):
        joint_convention("ur5").to_controller(np.zeros(5))


def _joint_origins(name: str, q: np.ndarray) -> list[np.ndarray]:
    robot = load_robot(name)
    data = robot.new_data()
    pin.forwardKinematics(robot.model, data, q)
    return [data.oMi[j].translation.copy() for j in range(1, 7)]


def test_smart_six_calibration_pose_is_the_manuals_picture() -> None:
    """Manual: calibration at axes 0, 0, -90, 0, +90, 0 deg = upper arm vertical, forearm horizontal."""
    q = home_pose("smart_six")
    np.testing.assert_allclose(
        joint_convention("smart_six").to_controller(q), np.deg2rad([0, 0, -90, 0, 90, 0]), atol=1e-12
    )
    origins = _joint_origins("smart_six", q)
    shoulder, elbow, forearm_root, wrist = origins[1], origins[2], origins[3], origins[4]
    upper_arm = elbow - shoulder
    assert abs(upper_arm[0]) < 1e-9 and abs(upper_arm[1]) < 1e-9 and upper_arm[2] > 0.5  # vertical, pointing up
    forearm = wrist - forearm_root
    assert abs(forearm[2]) < 1e-9 and forearm[0] > 0.6  # horizontal, pointing forward
    robot = load_robot("smart_six")
    flange = robot.model.getFrameId(robot.spec.flange_frame)
    data = robot.new_data()
    pin.framesForwardKinematics(robot.model, data, q)
    np.testing.assert_allclose(data.oMf[flange].rotation[:, 2], [0, 0, -1], atol=1e-9)  # flange faces the floor


# Work area of the manual (wrist centre X, Z in mm, axis 1 = 0; axis 2, axis 3 in deg), DESIGN.md.
WORK_AREA = [
    (345.85, 308.45, 30.0, -170.0),
    (-192.03, -377.77, 155.0, -100.0),
    (678.27, -682.88, 155.0, -11.36),
    (-1095.24, 558.94, -85.0, -11.36),
    (-1093.69, 428.31, -85.0, 0.0),
]
# Point 6 (45.45, 687.32; axis 2 -85, axis 3 -170): its Z is reproduced but X is off by ~150 mm, most likely a
# misprint of the manual (checked in test_work_area_point_6_is_the_misprint).


def _wrist_centre_mm(axis2_deg: float, axis3_deg: float) -> np.ndarray:
    controller = np.deg2rad([0.0, axis2_deg, axis3_deg, 0.0, 90.0, 0.0])
    q = joint_convention("smart_six").from_controller(controller)
    return 1000.0 * _joint_origins("smart_six", q)[4]  # joint 5 origin = wrist centre


@pytest.mark.parametrize(("x_mm", "z_mm", "axis2", "axis3"), WORK_AREA)
def test_manual_work_area_points_1_to_5(x_mm: float, z_mm: float, axis2: float, axis3: float) -> None:
    centre = _wrist_centre_mm(axis2, axis3)
    assert abs(centre[0] - x_mm) < 1.0 and abs(centre[2] - z_mm) < 1.0 and abs(centre[1]) < 1e-6


def test_work_area_point_6_is_the_misprint() -> None:
    centre = _wrist_centre_mm(-85.0, -170.0)
    assert abs(centre[2] - 687.32) < 1.0  # Z agrees
    assert 140.0 < abs(centre[0] - 45.45) < 160.0  # X does not, by ~150 mm


# Universal Robots' DH tables (theta offsets all 0): d and a in metres; alpha = pi/2, 0, 0, pi/2, -pi/2, 0.
UR_DH = {
    "ur5": ((0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823), (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)),
    "ur10": ((0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922), (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0)),
}
UR_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])


@pytest.mark.parametrize("name", ["ur5", "ur10"])
def test_ur_urdf_joint_values_are_the_controllers(name: str) -> None:
    """UR's DH thetas are the controller's joint angles: the URDF (base -> tool0) must give the same pose."""
    robot = load_robot(name)
    model = robot.model
    data = robot.new_data()
    base, tool = model.getFrameId("base"), model.getFrameId("tool0")
    d, a = UR_DH[name]
    convention = joint_convention(name)
    rng = np.random.default_rng(3)
    for q_controller in rng.uniform(-3.0, 3.0, size=(5, 6)):
        q_urdf = convention.from_controller(q_controller)
        pin.framesForwardKinematics(model, data, q_urdf)
        urdf_pose = (data.oMf[base].inverse() * data.oMf[tool]).homogeneous
        dh_pose = np.eye(4)
        for i in range(6):
            dh_pose = dh_pose @ _dh(q_controller[i], d[i], a[i], UR_ALPHA[i])
        np.testing.assert_allclose(urdf_pose, dh_pose, atol=1e-9)


@pytest.mark.parametrize("name", ["ur5", "ur10"])
def test_ur_home_is_upright(name: str) -> None:
    origins = _joint_origins(name, home_pose(name))
    shoulder, elbow, wrist1 = origins[1], origins[2], origins[3]
    for lower, upper in ((shoulder, elbow), (elbow, wrist1)):
        link = upper - lower
        assert np.hypot(link[0], link[1]) < 0.2 and link[2] > 0.35  # both arm links point straight up


def test_smart_six_urdf_limits_are_the_manuals_strokes_in_controller_convention() -> None:
    """Manual strokes (deg): axis 1 ±170, axis 2 +155/−85, axis 3 0/−170, axis 4 ±210, axis 5 ±130, axis 6 ±2700."""
    robot = load_robot("smart_six")
    convention = joint_convention("smart_six")
    ends = np.rad2deg(convention.to_controller(np.stack([robot.q_min, robot.q_max])))
    low, high = ends.min(axis=0), ends.max(axis=0)
    np.testing.assert_allclose(low, [-170, -85, -170, -210, -130, -2700], atol=1e-3)
    np.testing.assert_allclose(high, [170, 155, 0, 210, 130, 2700], atol=1e-3)


def test_smart_six_neutral_pose_leaves_the_issues_travel() -> None:
    """Issue 9: a legal neutral pose leaves > 500 mm of forward travel (the old one left 130 mm)."""
    from pipeline.kinematics.travel import line_travel

    robot = load_robot("smart_six")
    forward = line_travel(robot, robot.neutral_q, np.array([1.0, 0.0, 0.0]), step=0.05, resolution=0.01)
    assert forward > 0.5
    old = line_travel(robot, np.deg2rad([0, 30, -30, 0, 90, 0]), np.array([1.0, 0, 0]), step=0.05, resolution=0.01)
    assert old < 0.2


def test_travel_line_search_solutions_are_real_poses() -> None:
    """The IK behind the travel figures: its solution, checked by forward kinematics, is the target, in limits."""
    import pinocchio as pin

    from pipeline.kinematics.travel import solve_pose

    robot = load_robot("smart_six")
    start = robot.sensor_placement(robot.neutral_q)
    target = pin.SE3(start.rotation, start.translation + np.array([0.45, 0.0, 0.0]))
    q, ok = solve_pose(robot, target, robot.neutral_q)
    assert ok
    reached = robot.sensor_placement(q)
    np.testing.assert_allclose(reached.translation, target.translation, atol=1e-6)
    np.testing.assert_allclose(reached.rotation, target.rotation, atol=1e-6)
    assert np.all(q > robot.q_min) and np.all(q < robot.q_max)
    # 2 m forward is beyond the 1.4 m reach: not solvable
    assert not solve_pose(robot, pin.SE3(start.rotation, start.translation + [2.0, 0, 0]), robot.neutral_q)[1]


# Independent oracle for every SMART SiX axis sign: the public URDF lar-lab-unibo/lar_comau urdf/comau_smart_6.urdf
# (commit ffa65778e8ad88abcf419d93cddf4c06d1345e1d), the Univ. Bologna driver of a real SMART SiX, which takes the
# C4G controller's axis values as its joint values.  Its chain, copied here (origin xyz in m, rpy in rad; every
# joint turns about its own z; its base_link is at the shoulder height, 450 mm above ours, see below):
LAR_COMAU_CHAIN = [
    ((0.0, 0.0, 0.0), (-3.14159, 0.0, 0.0)),
    ((0.15, 0.0, 0.0), (1.57075, 1.57075, 0.0)),
    ((0.59, 0.0, 0.0), (-3.14159, 0.0, -1.57075)),
    ((0.13, -0.64707, 0.0), (-1.57075, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (-1.57075, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (1.57075, 0.0, 0.0)),
]
LAR_COMAU_BASE_HEIGHT = 0.450  # m: d1 of the manual (our joint_2 axis is 450 mm above the floor, theirs at 0)


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF rpy: R = Rz(yaw) · Ry(pitch) · Rx(roll)."""
    return pin.utils.rpyToMatrix(roll, pitch, yaw)


def _lar_comau_axes_and_wrist(controller: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World direction of each joint axis (6, 3) and the wrist centre (3,) of the lar_comau URDF."""
    rotation, position, axes = np.eye(3), np.array([0.0, 0.0, LAR_COMAU_BASE_HEIGHT]), []
    for (xyz, rpy), value in zip(LAR_COMAU_CHAIN, controller, strict=True):
        position = position + rotation @ np.asarray(xyz)
        rotation = rotation @ _rpy(*rpy)
        axes.append(rotation[:, 2].copy())  # the joint turns about its own z
        rotation = rotation @ pin.utils.rpyToMatrix(0.0, 0.0, value)
    return np.array(axes), position  # joints 4-6 intersect: the last origin is the wrist centre


def _our_axes_by_finite_differences(controller: np.ndarray) -> np.ndarray:
    """World rotation axis (6, 3) of each controller axis in this project's URDF: d(flange orientation)/d(axis)."""
    robot = load_robot("smart_six")
    convention = joint_convention("smart_six")
    data = robot.new_data()

    def last_link_rotation(c: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(robot.model, data, convention.from_controller(c))
        return data.oMi[6].rotation.copy()

    step = 1e-6
    axes = []
    for i in range(6):
        delta = np.zeros(6)
        delta[i] = step
        rotated = last_link_rotation(controller + delta) @ last_link_rotation(controller - delta).T
        axes.append(pin.log3(rotated) / (2 * step))
    return np.array(axes)


def test_every_smart_six_axis_sign_agrees_with_the_lar_comau_urdf() -> None:
    """From poses that move every axis: each controller axis turns about the same world line, the same way.

    A flipped sign on any axis reverses that axis's rotation (and moves the wrist centre for axes 1-3); the
    manual's strokes are symmetric on axes 1, 4, 5, 6, so only a second description of the arm can tell.
    """
    rng = np.random.default_rng(22)
    strokes_deg = np.array([[-160, -80, -160, -200, -120, -300], [160, 150, -10, 200, 120, 300]])
    convention = joint_convention("smart_six")
    for controller_deg in rng.uniform(strokes_deg[0], strokes_deg[1], size=(4, 6)):
        # axis 5 kept 20 deg or more off 0: off the wrist singularity
        controller_deg[4] = np.copysign(max(abs(controller_deg[4]), 20.0), controller_deg[4])
        controller = np.deg2rad(controller_deg)
        lar_axes, lar_wrist = _lar_comau_axes_and_wrist(controller)
        ours = _our_axes_by_finite_differences(controller)
        for i in range(6):
            np.testing.assert_allclose(ours[i], lar_axes[i], atol=5e-4, err_msg=f"axis {i + 1} at {controller_deg}")
        wrist = _joint_origins("smart_six", convention.from_controller(controller))[4]
        np.testing.assert_allclose(wrist, lar_wrist, atol=3e-4)  # lar_comau's pi/2 is 1.57075: 0.1 mm


def test_smart_six_travel_margins_with_the_default_search_are_the_ones_robots_readme_states() -> None:
    """robots/README.md documents the neutral pose by its straight-line travel, attitude held: +x 603, −x 637,
    ±y 1099, +z 607, −z 1539 mm. ``travel_margins`` with its default search (1 cm steps, bisected to 1 mm) gives
    them to the millimetre, each ≥ 0 and below the 2 m it explores."""
    import re
    from pathlib import Path

    from pipeline.kinematics.travel import travel_margins

    text = " ".join((Path(__file__).resolve().parents[1] / "robots" / "README.md").read_text().split())
    stated = re.search(r"check\): \+x (\d+), -x (\d+), ±y (\d+), \+z (\d+), -z (\d+) mm", text)
    assert stated is not None, "robots/README.md no longer states the SMART SiX travel"
    plus_x, minus_x, y, plus_z, minus_z = (int(v) / 1000.0 for v in stated.groups())
    margins = travel_margins(load_robot("smart_six")).as_tuple()
    assert all(0.0 <= m < 2.0 for m in margins)
    np.testing.assert_allclose(margins, (plus_x, minus_x, y, y, plus_z, minus_z), atol=1.5e-3)
