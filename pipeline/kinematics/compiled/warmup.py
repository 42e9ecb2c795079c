"""Compile (or load from the numba cache) every kernel of the compiled path, CLIK loop included."""

from __future__ import annotations

import numpy as np

from pipeline.kinematics.compiled.chain import manipulability_gradient, sensor_jacobian, virtual_imu_fast
from pipeline.kinematics.compiled.clik import warm_up as warm_up_clik
from pipeline.kinematics.robots import load_robot


def warm_up() -> None:
    """Run each kernel once on the SMART SiX, outside any timed section."""
    robot = load_robot("smart_six")
    q = robot.neutral_q
    sensor_jacobian(robot, q)
    manipulability_gradient(robot, q, "analytic")
    manipulability_gradient(robot, q, "numeric")
    trajectory = np.repeat(q[None], 3, axis=0)
    virtual_imu_fast(robot, np.arange(3) * 0.002, trajectory, np.zeros_like(trajectory), np.zeros_like(trajectory))
    warm_up_clik(robot)
    from pipeline.kinematics.compiled.chain import chain_from_model
    from pipeline.kinematics.compiled.dynamics import inverse_dynamics_fast

    zeros = np.zeros_like(trajectory)  # the rig's torques (RNEA), so the first run does not compile it
    inverse_dynamics_fast(chain_from_model(robot.model, robot.sensor_frame_id, "smart_six"), robot.model, trajectory,
                          zeros, zeros)
    from pipeline.evaluation.zerophase import butterworth, zero_phase

    zero_phase(butterworth(4, 10.0, "low", 500.0), np.zeros(64))  # the metrics' zero-phase filter kernel
    from pipeline.programs.limitpass import warm_up as warm_up_limit_pass

    warm_up_limit_pass()  # the program checker's limit pass (every export)
