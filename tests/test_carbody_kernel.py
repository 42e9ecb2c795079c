"""The compiled carbody kinematics (pipeline/scenario/carbody_kernel.py, issue 23) against the NumPy formulation it
replaced, written out here as the oracle: the same specific force and angular rate to the bit, on a track with
curves, cant and a grade change and with vibration on every channel. (The physics itself is checked against
finite differences of the carbody pose in tests/test_scenarios.py.)"""

from __future__ import annotations

import numpy as np

from pipeline.scenario.runs import GRAVITY
from pipeline.scenario.track import Curve, GradeChange, MotionBlock, Straight, Track, carbody_kinematics


def _numpy_carbody(track: Track, block: MotionBlock, gravity: float) -> tuple[np.ndarray, np.ndarray]:
    """track.carbody_kinematics as whole-array NumPy expressions (main before issue 23 d)."""
    s, v, a = block.s, block.v, block.a
    kappa, d_kappa = track.curvature.value(s), track.curvature.slope(s)
    psi_t, theta_t, d_theta_t = track.heading(s), track.pitch.value(s), track.pitch.slope(s)
    phi_t, d_phi_t = track.roll(s)
    cth, sth = np.cos(theta_t), np.sin(theta_t)
    cps, sps = np.cos(psi_t), np.sin(psi_t)
    v2 = v * v
    acc_x = a * cth * cps + v2 * (d_theta_t * (-sth * cps) + kappa * (-cth * sps))
    acc_y = a * cth * sps + v2 * (d_theta_t * (-sth * sps) + kappa * (cth * cps))
    acc_z = -a * sth + v2 * (d_theta_t * (-cth))
    y, dy, ddy = block.lateral
    yaw_rate_t = v * kappa
    yaw_acc_t = a * kappa + v2 * d_kappa
    coef_u = -2.0 * dy * yaw_rate_t - y * yaw_acc_t
    coef_n = ddy - y * yaw_rate_t * yaw_rate_t
    acc_x = acc_x + coef_u * cps - coef_n * sps
    acc_y = acc_y + coef_u * sps + coef_n * cps
    acc_z = acc_z + block.vertical[2]
    phi, theta, psi = phi_t + block.roll[0], theta_t + block.pitch[0], psi_t + block.yaw[0]
    up = acc_z + gravity
    x1 = np.cos(psi) * acc_x + np.sin(psi) * acc_y
    y1 = -np.sin(psi) * acc_x + np.cos(psi) * acc_y
    x2 = np.cos(theta) * x1 - np.sin(theta) * up
    z2 = np.sin(theta) * x1 + np.cos(theta) * up
    force = np.column_stack([x2, np.cos(phi) * y1 + np.sin(phi) * z2, -np.sin(phi) * y1 + np.cos(phi) * z2])
    d_phi, d_theta, d_psi = d_phi_t * v + block.roll[1], d_theta_t * v + block.pitch[1], yaw_rate_t + block.yaw[1]
    rate = np.column_stack([
        d_phi - np.sin(theta) * d_psi,
        np.cos(phi) * d_theta + np.sin(phi) * np.cos(theta) * d_psi,
        -np.sin(phi) * d_theta + np.cos(phi) * np.cos(theta) * d_psi,
    ])
    return force, rate


def test_compiled_carbody_kinematics_equal_the_numpy_expressions_bit_for_bit() -> None:
    rng = np.random.default_rng(23)
    track = Track([Straight(80.0), Curve(radius=-600.0, arc_length=200.0, transition_length=90.0, cant=0.15),
                   Straight(50.0), Curve(radius=900.0, arc_length=150.0, transition_length=60.0, cant=0.1)],
                  [GradeChange(at=40.0, gradient=0.02, vertical_radius=4000.0)])
    n = 4001
    t = np.arange(n) * 1e-3
    v = 30.0 + 5.0 * np.sin(0.7 * t)
    a = 3.5 * np.cos(0.7 * t)
    s = 30.0 * t + (5.0 / 0.7) * (1.0 - np.cos(0.7 * t)) + 10.0

    def wiggle(count: int) -> tuple[np.ndarray, ...]:
        return tuple(rng.normal(scale=1e-3, size=n) for _ in range(count))

    block = MotionBlock(s=s, v=v, a=a, lateral=wiggle(3), vertical=wiggle(3), roll=wiggle(2), pitch=wiggle(2),
                        yaw=wiggle(2))
    force, rate, attitude = carbody_kinematics(track, block, GRAVITY)
    expected_force, expected_rate = _numpy_carbody(track, block, GRAVITY)
    assert np.array_equal(force, expected_force)
    assert np.array_equal(rate, expected_rate)
    assert np.array_equal(attitude[:, 2], track.heading(s) + block.yaw[0])
    assert np.ptp(force[:, 1]) > 0.1 and np.ptp(rate[:, 2]) > 0.01  # the curves and the cant really act
