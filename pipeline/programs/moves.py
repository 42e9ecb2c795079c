"""Point-to-point moves between two poses at rest: time-optimal, jerk-limited, inside every joint limit.

The approach (home → start of the replay) and the retreat (end of the replay → home) are computed by ``ruckig``
(Berscheid & Kröger, "Jerk-limited real-time trajectory generation with arbitrary target states", RSS 2021), the
online trajectory generator of MoveIt 2 and of Franka's libfranka examples, rather than a hand-written profile:
it gives the time-optimal jerk-limited profile of every joint and, with phase synchronisation, puts every joint
on the slowest one's normalised profile, so the move is a straight line in joint space (like a controller's
joint move).  Its duration is discretised to whole controller periods, so the move is
sampled exactly at its end.

Joint limits come from the robot model (:class:`pipeline.kinematics.robots.Robot`); the velocity and
acceleration limits are scaled by the program parameters.  No manufacturer publishes joint jerk limits for these
arms: the jerk limit is the scaled acceleration limit reached in ``jerk_time`` seconds (an estimate, see
:class:`pipeline.programs.program.ProgramParams`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline.errors import RobotError

if TYPE_CHECKING:  # pinocchio: an export imports it beside the table parse (issue 23)
    from pipeline.kinematics.robots import Robot


def rest_to_rest(
    robot: Robot,
    start: np.ndarray,
    goal: np.ndarray,
    period: float,
    velocity_scale: float,
    acceleration_scale: float,
    jerk_time: float,
) -> np.ndarray:
    """Samples (K+1, 6) of the time-optimal jerk-limited move from ``start`` to ``goal`` (rad, both at rest).

    Row 0 is ``start`` and row K is ``goal`` exactly; rows are ``period`` seconds apart.  RobotError if either
    pose is outside the joint limits (ruckig would otherwise plan through them).
    """
    from ruckig import DurationDiscretization, InputParameter, Result, Ruckig, Synchronization, Trajectory

    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    for label, pose in (("start", start), ("goal", goal)):
        j = robot.joint_outside_limits(pose)
        if j is not None:
            raise RobotError(
                f"move: the {label} pose has {robot.joint_names[j]} at {np.degrees(pose[j]):.2f}°, outside its "
                f"limits [{np.degrees(robot.q_min[j]):.1f}°, {np.degrees(robot.q_max[j]):.1f}°] (URDF convention)"
            )
    if np.max(np.abs(goal - start)) < 1e-12:
        return start[None, :].copy()
    dofs = start.size
    velocity = np.asarray(robot.v_max, dtype=float) * velocity_scale
    acceleration = np.asarray(robot.a_max, dtype=float) * acceleration_scale
    inp = InputParameter(dofs)
    inp.current_position = start.tolist()
    inp.current_velocity = [0.0] * dofs
    inp.current_acceleration = [0.0] * dofs
    inp.target_position = goal.tolist()
    inp.target_velocity = [0.0] * dofs
    inp.target_acceleration = [0.0] * dofs
    inp.max_velocity = velocity.tolist()
    inp.max_acceleration = acceleration.tolist()
    inp.max_jerk = (acceleration / jerk_time).tolist()
    inp.min_position = np.asarray(robot.q_min, dtype=float).tolist()
    inp.max_position = np.asarray(robot.q_max, dtype=float).tolist()
    inp.duration_discretization = DurationDiscretization.Discrete
    inp.synchronization = Synchronization.Phase  # every joint on the same normalised profile: a straight line
    generator = Ruckig(dofs, period)
    trajectory = Trajectory(dofs)
    result = generator.calculate(inp, trajectory)
    if result != Result.Working:
        raise RobotError(f"move: ruckig could not plan the move ({result.name}); check the home pose and limits")
    steps = int(round(trajectory.duration / period))
    samples = np.empty((steps + 1, dofs))
    for k in range(steps):
        samples[k] = trajectory.at_time(k * period)[0]
    samples[0] = start
    samples[steps] = goal
    return samples
