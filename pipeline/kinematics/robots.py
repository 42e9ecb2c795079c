"""Robots the workbench can drive: their descriptions, limits, neutral poses and sensor mounts.

One URDF per robot serves both pinocchio (kinematics, here) and yourdfpy/viser (display, in the app).
Frames and units follow DESIGN.md: base frame A z-up, gravity (0, 0, -9.81), SI units (m, rad, s).

Each robot has a *neutral pose* from which the washout motion starts and a *sensor mount* (flange -> sensor
frame S).  Both are chosen so that at the neutral pose S is exactly world-aligned (R = I), the flange z axis
points straight down (joint 6 then spins the sensor about the world vertical) and every joint keeps a wide
margin to its limits.

Usage::

    robot = load_robot("smart_six")
    placement = robot.sensor_placement(robot.neutral_q)   # pin.SE3, world placement of S
    w = robot.manipulability(robot.neutral_q)
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from pipeline.errors import RobotError
from pipeline.paths import REPO_ROOT, ROBOTS_DIR

if TYPE_CHECKING:  # yourdfpy is imported lazily: only the display needs it
    import yourdfpy

SENSOR_FRAME_NAME = "imu_sensor"


@dataclass(frozen=True)
class RobotSpec:
    """Everything needed to build a robot model: where its URDF is, its flange, neutral pose and sensor mount."""

    name: str  # short key: "smart_six", "ur5", "ur10", "ur5e", "ur10e"
    title: str  # human-readable name for the user interface
    urdf_path: Path  # absolute path of the URDF
    package_dirs: tuple[Path, ...]  # directories in which package:// mesh URIs are resolved
    flange_frame: str  # name of the flange frame in the URDF
    neutral_q: tuple[float, ...]  # rad, start and rest pose of the washout motion
    sensor_mount_xyz: tuple[float, float, float]  # m, flange -> sensor frame S, in flange coordinates
    sensor_mount_rpy: tuple[float, float, float]  # rad, URDF convention R = Rz(yaw) Ry(pitch) Rx(roll)
    acceleration_limits: tuple[float, ...]  # rad/s^2 per joint (URDF has no field for them)
    source: str  # where the model and its numbers come from
    # N·m per joint, the manufacturer's published joint torque limit; None = not published (then the model's
    # effortLimit is +inf and torque feasibility cannot be judged against a manufacturer figure)
    torque_limits: tuple[float | None, ...] = (None,) * 6
    # N·m per joint, the allowable static moment of the payload about that axis (None = not published)
    payload_moment_limits: tuple[float | None, ...] = (None,) * 6
    acceleration_limits_published: bool = False  # True only for a manufacturer figure (none of the shipped robots)
    # where each kind of limit comes from, in the words every message and report uses (issue 24,
    # pipeline/kinematics/limit_policy.py); the README's "Joint limits" table lists them per robot
    position_limit_source: str = "URDF joint range"
    velocity_limit_source: str = "URDF velocity limit"
    acceleration_limit_source: str = "estimate, robots/README.md"
    torque_limit_source: str = "not published"
    payload_moment_limit_source: str = "not published"
    # s, the cycle of the controller's real-time loop: a streamed program sends one joint target per cycle
    # (C4G Open 2 ms; UR CB-series 8 ms, e-series 2 ms: see _UR_CB_PERIOD); the run's clik.period must divide it
    controller_period: float = 0.002
    controller_period_source: str = "C4G Open cycle (DESIGN.md, paper §2)"


# ---------------------------------------------------------------------------------------------------------------
# Comau SMART SiX 6-1.4 (the paper's robot), URDF shipped in robots/.
# Neutral pose (deg): 0, -10, 30, 0, 70, 0.  Upper arm leaning 10 deg back, forearm folded 30 deg below
# perpendicular (axis 3 = -120 deg in the controller's convention, pipeline/kinematics/conventions.py), wrist
# pitched 70 deg so that the flange faces straight down; joint 5 at 70 deg is far from the wrist singularity
# (q5 = 0).  Sensor at (0.700, 0, 0.807) m.  Straight-line travel of the sensor from there, attitude held
# (pipeline/kinematics/travel.py; no collision check, so -z runs below the base): +x 603, -x 637, +-y 1099,
# +z 607, -z 1539 mm.
# Chosen on a 10-deg grid of (q2, q3) with q5 = 90 - q2 - q3 for the most balanced x/z travel with >= 45 deg
# joint margins.  (Until issue 9 the pose was 0, 30, -30, 0, 90, 0, forced out to 1.09 m reach by a wrong
# reading of the axis 3 range; it left 131 mm of forward travel.)
# At this pose the flange frame is (x, -y, -z) of the world, so the mount roll of pi makes S world-aligned.
#
# Acceleration limits (rad/s^2): 6.5, 8.5, 10, 15, 20, 20.  Comau does not publish joint accelerations.  These
# are the values of create_SmartSix.m in a public UFMG course project that drove a real SMART SiX ("COMAU
# SmartSix: Kinematic Modeling and Control", GitHub), not a Comau figure.  Plausibility check: they let each
# joint reach its top speed (2.44 ... 9.60 rad/s) in 0.33-0.48 s, the order of a loaded industrial arm's
# ramp-up; treat them as an estimate to be replaced by measured values.
_SMART_SIX = RobotSpec(
    name="smart_six",
    title="Comau SMART SiX 6-1.4",
    urdf_path=ROBOTS_DIR / "comau_smart_six.urdf",
    package_dirs=(ROBOTS_DIR,),
    flange_frame="flange",
    neutral_q=tuple(float(v) for v in np.deg2rad([0.0, -10.0, 30.0, 0.0, 70.0, 0.0])),
    sensor_mount_xyz=(0.0, 0.0, 0.03),
    sensor_mount_rpy=(float(np.pi), 0.0, 0.0),
    acceleration_limits=(6.5, 8.5, 10.0, 15.0, 20.0, 20.0),
    # Comau publishes no motor or joint torques (DESIGN.md, manual CR00757447_it-03/0109); the manual's allowable
    # wrist moments for the payload: axis 4 11.7, axis 5 11.7, axis 6 5.8 N·m.
    torque_limits=(None,) * 6,
    payload_moment_limits=(None, None, None, 11.7, 11.7, 5.8),
    position_limit_source="Comau: joint range, robots/README.md",
    velocity_limit_source="Comau: joint speed, robots/README.md",
    acceleration_limit_source="estimate, robots/README.md",
    torque_limit_source="Comau: not published",
    payload_moment_limit_source="Comau: published allowable wrist moment, manual CR00757447_it-03/0109",
    controller_period=0.002,
    source=(
        "Hand-written URDF robots/comau_smart_six.urdf from the public DH of the SMART SiX 6-1.4 "
        "(DESIGN.md; DQ Robotics ComauSmartSixRobot.cpp; UFMG create_SmartSix.m), joint ranges from "
        "lar-lab-unibo/lar_comau and UFMG create_SmartSix.m, joint speeds 140/160/170/450/375/550 deg/s; "
        "acceleration limits are an estimate (UFMG create_SmartSix.m). See robots/README.md."
    ),
)

# ---------------------------------------------------------------------------------------------------------------
# Universal Robots UR5 / UR10 (CB-series), from example-robot-data (ur_description/urdf/ur*_robot.urdf).
# Velocity limits are those of that URDF (UR5 3.15/3.2 rad/s, UR10 2.16/3.15/3.2 rad/s).
# Acceleration limits: Universal Robots does not publish per-joint acceleration limits (the ur_description
# joint_limits.yaml files state "acceleration limits are not publicly available").  We follow the common public
# MoveIt configuration practice of max_acceleration = max_velocity numerically, i.e. full speed reached in 1 s.
# This is a conservative estimate, not a manufacturer figure.
#
# Neutral poses (deg), elbow bent, wrist 2 at -90 deg (far from the wrist singularity), tool0 z straight down:
#   UR5  0, -60, 70, -100, -90, 0  -> tool0 at (0.693, 0.109, 0.307) m
#   UR10 0, -60, 80, -110, -90, 0  -> tool0 at (0.959, 0.164, 0.369) m
# There tool0 is (-y, -x, -z) of the world; the mount rpy (pi, 0, -pi/2) = that rotation's transpose makes S
# world-aligned.  Sensor 3 cm out of the flange along tool0 z.
_UR_ROBOTS_SUBDIR = "ur_description/urdf"
# Controller cycles (issue 21): ur_rtde's RTDEControlInterface runs its RTDE recipes and servoJ loop at 125 Hz on a
# CB-series controller and at 500 Hz when the controller's major version is above 3 (e-series): ur_rtde
# src/rtde_control_interface.cpp, "frequency_ = 125; // If e-Series Robot set frequency to 500Hz", read in the
# fork medra-ai/ur_rtde at commit 0b0ea203d3c3a8623e0ff80c3e4e931eb6e5ed95; Universal Robots' RTDE guide
# (docs.universal-robots.com, "Real-Time Data Exchange (RTDE) Guide"): "500 Hz on e-Series".
_UR_CB_PERIOD = 0.008  # s, 125 Hz
_UR_E_PERIOD = 0.002  # s, 500 Hz
_UR_PERIOD_SOURCE = {
    _UR_CB_PERIOD: "UR CB-series controller, 125 Hz (ur_rtde rtde_control_interface.cpp)",
    _UR_E_PERIOD: "UR e-series controller, 500 Hz (ur_rtde rtde_control_interface.cpp; UR RTDE guide)",
}
_UR_MOUNT_RPY = (float(np.pi), 0.0, float(-np.pi / 2))


def _example_robot_data_dir(subpath: str) -> Path:
    """The example-robot-data ``robots`` directory that holds ``subpath`` (raises RobotError if absent)."""
    try:
        import example_robot_data
    except ImportError as exc:  # pragma: no cover - it is a project dependency
        raise RobotError("example_robot_data is not installed: pip install example-robot-data-loaders") from exc
    try:
        return Path(example_robot_data.getModelPath(subpath)).resolve()
    except OSError as exc:
        raise RobotError(f"example-robot-data has no file {subpath!r}; reinstall example-robot-data-loaders") from exc


# Joint torque limits (N·m): Universal Robots, "Max. joint torques" (universal-robots.com/articles/ur-articles/
# max-joint-torques), as quoted by ROS-Industrial ur_description config/*/joint_limits.yaml (max_effort) and as
# the effort attributes of the example-robot-data URDFs: UR5 150, 150, 150, 28, 28, 28; UR10 330, 330, 150, 54,
# 54, 54.
_UR_TORQUE_LIMITS = {
    "ur5": (150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
    "ur10": (330.0, 330.0, 150.0, 54.0, 54.0, 54.0),
    # e-series: max_effort of Universal_Robots_ROS2_Description config/<model>/joint_limits.yaml, which cites the
    # same "Max. joint torques" article (retrieved 2020-06-16)
    "ur5e": (150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
    "ur10e": (330.0, 330.0, 150.0, 54.0, 54.0, 54.0),
}


def _ur_spec(name: str, title: str, neutral_deg: Sequence[float], acceleration_limits: tuple[float, ...]) -> RobotSpec:
    """Spec of a CB-series UR arm whose URDF ships with example-robot-data."""
    subpath = f"{_UR_ROBOTS_SUBDIR}/{name}_robot.urdf"
    robots_dir = _example_robot_data_dir(subpath)
    return _ur_common(
        name, title, neutral_deg, acceleration_limits,
        urdf_path=robots_dir / subpath,
        # package://example-robot-data/robots/... resolves against the directory that holds example-robot-data/
        package_dirs=(robots_dir.parent.parent,),
        source=(
            f"example-robot-data {subpath} (ROS-Industrial ur_description); velocity limits from that URDF; "
            "acceleration limits = velocity limits x 1 s^-1 (UR publishes none; estimate); link masses and "
            "centres of mass from UR's published dynamics table (pipeline/kinematics/inertia.py)."
        ),
        position_limit_source="UR: joint range of the ur_description URDF",
        velocity_limit_source="UR: joint speed of the ur_description URDF",
        controller_period=_UR_CB_PERIOD,
    )


def _ur_common(name: str, title: str, neutral_deg: Sequence[float], acceleration_limits: tuple[float, ...],
               **fields: object) -> RobotSpec:
    """What every UR arm's spec shares: flange tool0, the sensor mount, UR's published joint torques."""
    period = fields["controller_period"]
    return RobotSpec(
        name=name,
        title=title,
        flange_frame="tool0",
        neutral_q=tuple(float(v) for v in np.deg2rad(neutral_deg)),
        sensor_mount_xyz=(0.0, 0.0, 0.03),
        sensor_mount_rpy=_UR_MOUNT_RPY,
        acceleration_limits=acceleration_limits,
        torque_limits=_UR_TORQUE_LIMITS[name],
        acceleration_limit_source="estimate, robots/README.md",
        torque_limit_source="UR: published maximum joint torque",
        payload_moment_limit_source="UR: not published",
        controller_period_source=_UR_PERIOD_SOURCE[period],  # type: ignore[index]
        **fields,  # type: ignore[arg-type]
    )


# ---------------------------------------------------------------------------------------------------------------
# Universal Robots UR5e / UR10e (e-series, 500 Hz controller), issue 21: robots/ur5e.urdf and robots/ur10e.urdf,
# written by robots/ur_e/make_urdf.py from UniversalRobots/Universal_Robots_ROS2_Description at commit
# 2221ec0f720fb1af99339eb891639b499b62f1da, config/<model>/default_kinematics.yaml (the joint origins),
# joint_limits.yaml (ranges ±360°, elbow ±180°; speeds UR5e 180°/s every joint, UR10e 120°/s base and shoulder,
# 180°/s the others; torques below) and physical_parameters.yaml (link masses, centres of mass and inertias, UR's
# published dynamics parameters), copied in robots/ur_e/.  Forward kinematics checked against UR's DH table
# (tests/test_ur_e_series.py).  Acceleration limits: none published; velocity x 1 s^-1 as for the CB arms.
# Neutral poses: the CB arms' (the e-series share their DH twists, so tool0 points straight down there too).
def _ur_e_spec(name: str, title: str, neutral_deg: Sequence[float],
               acceleration_limits: tuple[float, ...]) -> RobotSpec:
    return _ur_common(
        name, title, neutral_deg, acceleration_limits,
        urdf_path=ROBOTS_DIR / f"{name}.urdf",
        package_dirs=(ROBOTS_DIR,),
        source=(
            f"robots/{name}.urdf from Universal Robots' ROS 2 description (Universal_Robots_ROS2_Description@"
            f"2221ec0, config/{name}/*.yaml, robots/ur_e/); limits and dynamics from those files; acceleration "
            "limits = velocity limits x 1 s^-1 (UR publishes none; estimate); primitive shapes for display."
        ),
        position_limit_source=f"UR: joint range, Universal_Robots_ROS2_Description config/{name}/joint_limits.yaml",
        velocity_limit_source=f"UR: joint speed, Universal_Robots_ROS2_Description config/{name}/joint_limits.yaml",
        controller_period=_UR_E_PERIOD,
    )


_SPEC_BUILDERS = {
    "smart_six": lambda: _SMART_SIX,
    "ur5": lambda: _ur_spec(
        "ur5", "Universal Robots UR5", (0, -60, 70, -100, -90, 0), (3.15, 3.15, 3.15, 3.2, 3.2, 3.2)
    ),
    "ur10": lambda: _ur_spec(
        "ur10", "Universal Robots UR10", (0, -60, 80, -110, -90, 0), (2.16, 2.16, 3.15, 3.2, 3.2, 3.2)
    ),
    "ur5e": lambda: _ur_e_spec("ur5e", "Universal Robots UR5e", (0, -60, 70, -100, -90, 0), (np.pi,) * 6),
    "ur10e": lambda: _ur_e_spec(
        "ur10e", "Universal Robots UR10e", (0, -60, 80, -110, -90, 0), (2 * np.pi / 3,) * 2 + (np.pi,) * 4
    ),
}


def robot_names() -> tuple[str, ...]:
    """Names accepted by :func:`robot_spec` and :func:`load_robot`, the project's own robot first."""
    return tuple(_SPEC_BUILDERS)


@functools.cache
def robot_spec(name: str) -> RobotSpec:
    """The :class:`RobotSpec` of robot ``name``; RobotError listing the valid names if it is unknown."""
    builder = _SPEC_BUILDERS.get(name)
    if builder is None:
        raise RobotError(f"robot: unknown robot {name!r}; choose one of {', '.join(robot_names())}")
    return builder()


def _read_only(values: Sequence[float] | np.ndarray) -> np.ndarray:
    """A float copy of ``values`` that cannot be written to."""
    array = np.array(values, dtype=float)
    array.flags.writeable = False
    return array


def _as_triple(values: Sequence[float], field: str) -> tuple[float, float, float]:
    """``values`` as a tuple of three finite floats, or RobotError naming ``field``."""
    try:
        triple = tuple(float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise RobotError(f"{field}: expected three numbers, got {values!r}") from exc
    if len(triple) != 3 or not all(np.isfinite(triple)):
        raise RobotError(f"{field}: expected three finite numbers, got {values!r}")
    return triple  # type: ignore[return-value]


class Robot:
    """Kinematic model of one robot with one sensor mount.

    Holds the pinocchio model with an added OP_FRAME ``"imu_sensor"`` (the sensor frame S) fixed to the flange.
    The model is shared by every caller of :func:`load_robot`: treat it as read-only.  The methods below create
    their own ``pin.Data``, so they are safe to call from several threads.
    """

    spec: RobotSpec
    model: pin.Model
    sensor_frame_id: int
    joint_names: tuple[str, ...]
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    neutral_q: np.ndarray
    sensor_mount: pin.SE3

    def __init__(
        self,
        spec: RobotSpec,
        sensor_mount_xyz: tuple[float, float, float],
        sensor_mount_rpy: tuple[float, float, float],
    ) -> None:
        if not spec.urdf_path.is_file():
            raise RobotError(f"robot {spec.name}: URDF file {spec.urdf_path} not found")
        model = pin.buildModelFromUrdf(str(spec.urdf_path))
        if model.nq != 6 or model.nv != 6:
            raise RobotError(f"robot {spec.name}: expected a 6-joint arm, the URDF has nq={model.nq}, nv={model.nv}")
        _apply_dynamics_data(model, spec)
        if not model.existFrame(spec.flange_frame):
            raise RobotError(f"robot {spec.name}: the URDF has no frame {spec.flange_frame!r}")
        flange = model.frames[model.getFrameId(spec.flange_frame)]
        self.sensor_mount = pin.SE3(pin.rpy.rpyToMatrix(np.array(sensor_mount_rpy)), np.array(sensor_mount_xyz))
        self.sensor_frame_id = model.addFrame(
            pin.Frame(
                SENSOR_FRAME_NAME,
                flange.parentJoint,
                model.getFrameId(spec.flange_frame),
                flange.placement * self.sensor_mount,
                pin.FrameType.OP_FRAME,
            )
        )
        self.spec = spec
        self.model = model
        self.joint_names = tuple(model.names[1:])
        self.q_min = _read_only(model.lowerPositionLimit)
        self.q_max = _read_only(model.upperPositionLimit)
        self.v_max = _read_only(model.velocityLimit)
        self.a_max = _read_only(spec.acceleration_limits)
        self.neutral_q = _read_only(spec.neutral_q)
        if self.a_max.shape != (6,) or self.neutral_q.shape != (6,):
            raise RobotError(f"robot {spec.name}: acceleration_limits and neutral_q need 6 values each")

    def __repr__(self) -> str:
        return f"Robot({self.spec.name!r}, mount={self.sensor_mount.translation.tolist()})"

    def new_data(self) -> pin.Data:
        """A fresh pinocchio Data for :attr:`model` (one per thread or per computation)."""
        return self.model.createData()

    def _joint_vector(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """``q`` as a float array of length nq, or RobotError."""
        q_array = np.asarray(q, dtype=float)
        if q_array.shape != (self.model.nq,):
            raise RobotError(f"q: expected {self.model.nq} joint angles, got shape {q_array.shape}")
        return q_array

    def joint_outside_limits(self, q: Sequence[float] | np.ndarray, tolerance: float = 1e-9) -> int | None:
        """Index of the first joint of ``q`` outside its position limits (by more than ``tolerance`` rad), or None."""
        q = np.asarray(q, dtype=float)
        outside = np.flatnonzero((q < self.q_min - tolerance) | (q > self.q_max + tolerance))
        return int(outside[0]) if outside.size else None

    def sensor_placement(self, q: Sequence[float] | np.ndarray) -> pin.SE3:
        """World placement of the sensor frame S at joint angles ``q`` (rad)."""
        data = self.new_data()
        pin.framesForwardKinematics(self.model, data, self._joint_vector(q))
        return pin.SE3(data.oMf[self.sensor_frame_id])

    def sensor_jacobian(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """6x6 frame Jacobian of S, LOCAL_WORLD_ALIGNED (rows: linear velocity of S's origin, angular velocity)."""
        data = self.new_data()
        return pin.computeFrameJacobian(
            self.model, data, self._joint_vector(q), self.sensor_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )

    def manipulability(self, q: Sequence[float] | np.ndarray) -> float:
        """Yoshikawa manipulability sqrt(det(J J^T)) of the sensor frame's 6x6 Jacobian (0 at a singularity)."""
        jacobian = self.sensor_jacobian(q)
        return float(np.sqrt(max(np.linalg.det(jacobian @ jacobian.T), 0.0)))


def _apply_dynamics_data(model: pin.Model, spec: RobotSpec) -> None:
    """Correct what a URDF gets wrong about dynamics (in place): UR link inertials, and the joint torque limits.

    UR arms: masses and centres of mass from Universal Robots' published table, see
    :mod:`pipeline.kinematics.inertia`.  Every arm: ``effortLimit`` = the manufacturer's joint torque limit
    (``spec.torque_limits``), +inf where none is published (the SMART SiX URDF's effort 1000 is a placeholder).
    """
    if spec.name in ("ur5", "ur10"):
        from pipeline.kinematics.inertia import apply_ur_published_dynamics

        apply_ur_published_dynamics(model, spec.name)
    if len(spec.torque_limits) != model.nv:
        raise RobotError(f"robot {spec.name}: torque_limits needs {model.nv} values (None = not published)")
    model.effortLimit = np.array([np.inf if limit is None else float(limit) for limit in spec.torque_limits])


@functools.lru_cache(maxsize=32)
def _load_robot_cached(
    name: str, sensor_mount_xyz: tuple[float, float, float], sensor_mount_rpy: tuple[float, float, float]
) -> Robot:
    return Robot(robot_spec(name), sensor_mount_xyz, sensor_mount_rpy)


def load_robot(
    name: str,
    sensor_mount_xyz: Sequence[float] | None = None,
    sensor_mount_rpy: Sequence[float] | None = None,
) -> Robot:
    """The :class:`Robot` ``name`` with the given sensor mount (None = the spec's default); cached per arguments."""
    spec = robot_spec(name)
    xyz = _as_triple(spec.sensor_mount_xyz if sensor_mount_xyz is None else sensor_mount_xyz, "sensor_mount_xyz")
    rpy = _as_triple(spec.sensor_mount_rpy if sensor_mount_rpy is None else sensor_mount_rpy, "sensor_mount_rpy")
    return _load_robot_cached(name, xyz, rpy)


def urdf_reference(spec: RobotSpec) -> str:
    """How report.json names the URDF: repo-relative path, or ``example-robot-data:<path in its robots dir>``."""
    path = spec.urdf_path.resolve()
    parts = path.parts
    # example-robot-data first: a virtual environment inside the repository would otherwise look "in the repo"
    for index in range(len(parts) - 2, -1, -1):
        if parts[index] == "example-robot-data" and parts[index + 1] == "robots":
            return "example-robot-data:" + Path(*parts[index + 2 :]).as_posix()
    if path.is_relative_to(REPO_ROOT):
        return path.relative_to(REPO_ROOT).as_posix()
    return path.as_posix()


def _mesh_filename_handler(fname: str, spec: RobotSpec) -> str:
    """Resolve a mesh URI of ``spec``'s URDF: package:// against the package dirs, else relative to the URDF."""
    if fname.startswith("package://"):
        relative = fname[len("package://") :]
        for package_dir in spec.package_dirs:
            candidate = package_dir / relative
            if candidate.is_file():
                return str(candidate)
        return fname
    if fname.startswith("file://"):
        return fname[len("file://") :]
    candidate = Path(fname)
    return str(candidate if candidate.is_absolute() else spec.urdf_path.parent / candidate)


def load_display_urdf(spec: RobotSpec) -> yourdfpy.URDF:
    """The robot's URDF loaded by yourdfpy with its meshes resolved, for ``viser.extras.ViserUrdf``."""
    import yourdfpy  # local import: kinematics users do not need it

    return yourdfpy.URDF.load(
        str(spec.urdf_path),
        filename_handler=functools.partial(_mesh_filename_handler, spec=spec),
        load_meshes=True,
        build_scene_graph=True,
        load_collision_meshes=False,
        build_collision_scene_graph=False,
    )


def resolve_mesh_uri(fname: str, spec: RobotSpec) -> str:
    """A mesh URI of ``spec``'s URDF as a local path (package:// against the package dirs, else relative to the
    URDF); the URI itself when it cannot be resolved."""
    return _mesh_filename_handler(fname, spec)
