"""Compiled (numba) arithmetic of :func:`pipeline.scenario.track.carbody_kinematics`: the carbody reference point's
acceleration p̈, its specific force f^R = Rᵀ(p̈ − g^A) and angular rate ω^R = E(φ, θ)·(φ̇, θ̇, ψ̇) (the formulas
of track.py's docstring), one pass over the samples instead of ~50 NumPy temporaries (issue 23: the 120 s
traction run's generation).

The sines, cosines, arcsine and square root stay NumPy's (computed by the caller on whole arrays: NumPy may use
its own SIMD implementations, so they are not re-evaluated here); every other operation is written in the order
of the NumPy expressions it replaces, so the values are the same to the bit (tests/test_scenarios.py).
"""

from __future__ import annotations

import numba


@numba.njit(cache=True, nogil=True)
def carbody_kernel(v, a, kappa, d_kappa, d_theta_t, d_phi_t, cos_theta_t, sin_theta_t, cos_psi_t,  # noqa: ANN001, ANN201, PLR0913
                   sin_psi_t, lateral, d_lateral, dd_lateral, dd_vertical, roll_rate, pitch_rate, yaw_rate,
                   cos_phi, sin_phi, cos_theta, sin_theta, cos_psi, sin_psi, gravity, specific_force, angular_rate):
    """Fill ``specific_force`` and ``angular_rate`` (N, 3) from the track terms along s (κ, κ', θ_t', φ_t', and
    cos/sin of θ_t and ψ_t), the vibration (y, ẏ, ÿ, z̈ and the roll/pitch/yaw vibration rates) and cos/sin of
    the carbody's φ, θ, ψ."""
    for i in range(v.shape[0]):
        cth, sth, cps, sps = cos_theta_t[i], sin_theta_t[i], cos_psi_t[i], sin_psi_t[i]
        vi, ai, ki = v[i], a[i], kappa[i]
        v2 = vi * vi
        # c̈ = a·T + v²(θ'·∂T/∂θ + κ·∂T/∂ψ)
        acc_x = ai * cth * cps + v2 * (d_theta_t[i] * (-sth * cps) + ki * (-cth * sps))
        acc_y = ai * cth * sps + v2 * (d_theta_t[i] * (-sth * sps) + ki * (cth * cps))
        acc_z = -ai * sth + v2 * (d_theta_t[i] * (-cth))
        y = lateral[i]
        yaw_rate_t = vi * ki
        yaw_acc_t = ai * ki + v2 * d_kappa[i]
        coef_u = -2.0 * d_lateral[i] * yaw_rate_t - y * yaw_acc_t  # along u_h = (cos ψ, sin ψ, 0)
        coef_n = dd_lateral[i] - y * yaw_rate_t * yaw_rate_t  # along n_h = (−sin ψ, cos ψ, 0)
        acc_x = acc_x + coef_u * cps - coef_n * sps
        acc_y = acc_y + coef_u * sps + coef_n * cps
        acc_z = acc_z + dd_vertical[i]
        # f^R = Rx(φ)ᵀ Ry(θ)ᵀ Rz(ψ)ᵀ (p̈ − g^A)
        up = acc_z + gravity
        x1 = cos_psi[i] * acc_x + sin_psi[i] * acc_y
        y1 = -sin_psi[i] * acc_x + cos_psi[i] * acc_y
        x2 = cos_theta[i] * x1 - sin_theta[i] * up
        z2 = sin_theta[i] * x1 + cos_theta[i] * up
        specific_force[i, 0] = x2
        specific_force[i, 1] = cos_phi[i] * y1 + sin_phi[i] * z2
        specific_force[i, 2] = -sin_phi[i] * y1 + cos_phi[i] * z2
        # ω^R = E(φ, θ)·(φ̇, θ̇, ψ̇)
        d_phi = d_phi_t[i] * vi + roll_rate[i]
        d_theta = d_theta_t[i] * vi + pitch_rate[i]
        d_psi = yaw_rate_t + yaw_rate[i]
        angular_rate[i, 0] = d_phi - sin_theta[i] * d_psi
        angular_rate[i, 1] = cos_phi[i] * d_theta + sin_phi[i] * cos_theta[i] * d_psi
        angular_rate[i, 2] = -sin_phi[i] * d_theta + cos_phi[i] * cos_theta[i] * d_psi
