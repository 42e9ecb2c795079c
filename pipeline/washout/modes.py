"""Washout filters adapted to inertial sensors (paper section 2, Fig. 2; DESIGN.md "Washout").

Two modes, because a sensor is far more sensitive than a human (paper section 2.1):

**Accel mode** (:func:`accel_washout`) — the accelerometer must feel f^R (paper eq. 1: a^S_mis = a^R_mis).

* *Direct linear motion*: a_HP^R = K·HP(f^R − (0, 0, g)) per axis, rotated to A with the tilt attitude,
  a^A = R_S^A·a_HP^R, then the *drift compensator* HPd(s) = s²/(s² + 2ζ_d ω_d s + ω_d²) and the double
  integration, P = ∬ HPd(a^A) dt (paper eq. 2), which brings the sensor back to its neutral position P(0) = 0.
  Position, velocity and acceleration come from one discretisation of HPd/s², HPd/s and HPd with a common
  bilinear constant, so velocity is exactly the trapezoidal derivative of position (no numeric drift).
  The specific force the translation reproduces is therefore K·HP·HPd (:func:`translation_tf`).
* *Tilting* (tilt coordination): gravity supplies the low-frequency (f_x, f_y). With R_S^A = Rz(ψ)Ry(θ)Rx(φ),
  R^T(0, 0, g) = g(−sin θ, cos θ sin φ, cos θ cos φ), hence the exact tilt θ = −asin(f_x/g),
  φ = asin(f_y/(g cos θ)), ψ = 0, followed by an optional tilt-angle limit (clip) and tilt-rate limit (causal
  slew-rate limit). The tilt carries either

  - ``"classical"``: f_tilt = K_t·LP(f_xy), independent of the translation band (leaves a crossover error), or
  - ``"complementary"``: f_tilt = f_xy − K·HP·HPd(f_xy), exactly what the translation channel (drift
    compensation included) does not carry, so translation + tilt is exactly 1 in the linearised model.

**Gyro mode** (:func:`gyro_washout`) — the gyroscope must feel ω^R at every frequency: no high-pass, the
attitude is integrated on SO(3) (R_{k+1} = R_k·exp([ω̄_k]× dt), ω̄_k the midpoint rate) or, as in the paper,
through Euler rates φ̇ = T⁻¹(φ)·ω^R. The position stays at the neutral one.

Filters are causal (``sosfilt``, zero initial state after removing the gravity offset, so the scenario must
start at rest), mirroring a real-time implementation.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, is_dataclass
from types import MappingProxyType
from typing import Literal

import control
import numba
import numpy as np
from pydantic import Field
from scipy.spatial.transform import Rotation

from pipeline.arrays import readonly_stored
from pipeline.errors import ParameterError
from pipeline.paramtypes import frozen_params
from pipeline.scenario.runs import GRAVITY, Scenario
from pipeline.washout.filters import (
    FilterParams,
    discretize,
    filter_sos,
    filter_tf,
    run_sos,
    second_order_den,
    tf_coefficients,
)

Axis = Literal["x", "y", "z"]
TiltAxis = Literal["x", "y"]

# ------------------------------------------------------------------------------------------------- parameters


@frozen_params
class AccelWashoutParams:
    """Accel-mode washout (translation high-pass + drift compensator + tilt coordination).

    Defaults (measured on ``braking`` and ``traction``, SMART SiX, 2 ms — see the issue note): second-order
    high-passes at 0.8 Hz (ζ = 0.8) for x, y with the 1/f² tilt roll-off, 0.1 Hz (ζ = 1) for z, drift
    compensator at 0.25 Hz (ζ = 1), complementary split. A 1 m/s² step then moves the sensor at most 0.10 m
    and returns it to P(0); the tilt carries 5 % of a 5 Hz input and 1.3 % at 10 Hz (with roll-off 1 and
    0.3 Hz / 0.1 Hz: 16 % and 8 %, which drove the SMART SiX wrist to its acceleration limit at 200 km/h).
    On braking/traction the x/y NRMSE to 10 Hz is 0.1–0.8 %, peak displacement 0.07 m, tilt ≤ 6°. The classical
    split leaves ~0.1 m/s² RMS of crossover error (0.2–10 Hz) where the complementary one leaves < 1e-3.
    The 0.2 rad tilt-angle limit is a safety net; limits break the complementarity when they act.

    Attributes:
        translation_x, translation_y: high-pass on f_x, f_y (R frame).
        translation_z: high-pass on f_z − g.
        tilt_x, tilt_y: low-pass on f_x → pitch θ and f_y → roll φ, used by the classical split only.
        drift_cutoff_hz: corner ω_d/2π of the drift compensator s²/(s² + 2ζ_d ω_d s + ω_d²), Hz.
        drift_damping: its damping ratio ζ_d.
        split: "complementary" (tilt = what translation does not carry) or "classical" (tilt = LP).
        tilt_rate_limit: max |φ̇|, |θ̇| in rad/s, or None for no limit.
        tilt_angle_limit: max |φ|, |θ| in rad, or None for no limit.
        tilt_rolloff: high-frequency roll-off order of the complementary tilt channel (x, y). With the plain
            product K·HP·HPd the complement 1 − K·HP·HPd falls only as 1/f, so the tilt carries ~16 % of a 5 Hz
            input (0.3 Hz HP, 0.1 Hz drift) and the wrist sees large angular accelerations from track
            vibration. ``2`` adds a zero to the translation high-pass, K·sⁿ → K·sⁿ + c·sⁿ⁻¹ with c the
            sⁿ⁺¹ coefficient of the whole denominator, which cancels the 1/f term: the tilt then falls as 1/f²
            while the position still returns to P(0) (H keeps a triple zero at s = 0). Needs a translation
            order ≥ 2 (order 1 keeps roll-off 1). Ignored by the classical split.
    """

    translation_x: FilterParams = FilterParams(order=2, cutoff_hz=0.8, damping=0.8)
    translation_y: FilterParams = FilterParams(order=2, cutoff_hz=0.8, damping=0.8)
    translation_z: FilterParams = FilterParams(order=2, cutoff_hz=0.1, damping=1.0)
    tilt_x: FilterParams = FilterParams(order=2, cutoff_hz=0.5, damping=1.0)
    tilt_y: FilterParams = FilterParams(order=2, cutoff_hz=0.5, damping=1.0)
    drift_cutoff_hz: float = Field(0.25, gt=0, le=100)
    drift_damping: float = Field(1.0, gt=0, le=5)
    split: Literal["complementary", "classical"] = "complementary"
    tilt_rate_limit: float | None = Field(None, gt=0, le=10)
    tilt_angle_limit: float | None = Field(0.2, gt=0, le=0.5)
    tilt_rolloff: Literal[1, 2] = 2


@frozen_params
class GyroWashoutParams:
    """Gyro-mode washout: the attitude is reproduced fully (no high-pass).

    Attributes:
        integration: "so3" — exponential map on SO(3) with the midpoint rate (exact for a rate of fixed
            direction); "euler" — Euler rates φ̇ = T⁻¹(φ)·ω^R integrated with Heun's method, as in the paper
            (singular at θ = ±90°).
    """

    integration: Literal["so3", "euler"] = "so3"


def check_sample_rate(params: object, sample_rate: float, prefix: str | None = None) -> None:
    """Raise :class:`ParameterError` if any cutoff of ``params`` is not below the Nyquist frequency.

    Works on :class:`FilterParams`, :class:`AccelWashoutParams` (every block, used by the chosen split or not,
    so that switching the split never reveals a bad value) and :class:`GyroWashoutParams` (nothing to check).
    """
    if prefix is None:
        prefix = {AccelWashoutParams: "washout.accel", GyroWashoutParams: "washout.gyro",
                  FilterParams: "filter"}.get(type(params), type(params).__name__)
    if not sample_rate > 0:
        raise ParameterError(f"sample_rate: {sample_rate} Hz is not positive; use a positive sample rate")
    nyquist = sample_rate / 2.0
    if isinstance(params, FilterParams):
        items = [(f"{prefix}.cutoff_hz", params.cutoff_hz)]
    elif isinstance(params, AccelWashoutParams):
        items = [(f"{prefix}.{name}.cutoff_hz", getattr(params, name).cutoff_hz)
                 for name in ("translation_x", "translation_y", "translation_z", "tilt_x", "tilt_y")]
        items.append((f"{prefix}.drift_cutoff_hz", params.drift_cutoff_hz))
    elif is_dataclass(params):
        items = [(f"{prefix}.{f.name}", getattr(params, f.name)) for f in fields(params) if f.name.endswith("_hz")]
    else:
        raise TypeError(f"cannot check {type(params).__name__}")
    for name, value in items:
        if value >= nyquist:
            raise ParameterError(
                f"{name}: {value:g} Hz is not below the Nyquist frequency {nyquist:g} Hz of the "
                f"{sample_rate:g} Hz input; lower it"
            )


# ---------------------------------------------------------------------------------------------- transfer functions


def _translation_params(params: AccelWashoutParams, axis: Axis) -> FilterParams:
    if axis not in ("x", "y", "z"):
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
    return getattr(params, f"translation_{axis}")


def drift_tf(params: AccelWashoutParams) -> control.TransferFunction:
    """Drift compensator HPd(s) = s²/(s² + 2ζ_d ω_d s + ω_d²) acting on the acceleration."""
    omega = 2.0 * math.pi * params.drift_cutoff_hz
    den = second_order_den(omega, params.drift_damping)
    return control.tf([1.0, 0.0, 0.0], tf_coefficients(den)[0])


def translation_highpass_tf(params: AccelWashoutParams, axis: Axis) -> control.TransferFunction:
    """The translation channel's high-pass on f (R frame): K·HP, with the roll-off zero of ``tilt_rolloff``."""
    block = _translation_params(params, axis)
    base = filter_tf(block, "highpass")
    if axis == "z" or params.split != "complementary" or params.tilt_rolloff == 1 or block.order < 2:
        return base
    if block.gain == 0:  # no translation on this axis: nothing to roll off (the zero numerator has one coefficient)
        return base
    num, den = tf_coefficients(base)
    total = np.polymul(den, tf_coefficients(drift_tf(params))[1])
    lead = np.zeros_like(num)
    lead[-block.order] = total[1] / total[0]  # c·s^(n−1): cancels the s^(N−1) term of 1 − H
    return control.tf(np.polyadd(num, lead), den)


def translation_tf(params: AccelWashoutParams, axis: Axis) -> control.TransferFunction:
    """f → specific force reproduced by translation, K·HP·HPd (linearised: small tilt)."""
    return translation_highpass_tf(params, axis) * drift_tf(params)


def tilt_tf(params: AccelWashoutParams, axis: TiltAxis) -> control.TransferFunction:
    """f → specific force reproduced by tilt (linearised, no limits): K_t·LP or 1 − K·HP·HPd."""
    if axis not in ("x", "y"):
        raise ValueError(f"tilt axis must be 'x' or 'y', got {axis!r}")
    if params.split == "classical":
        return filter_tf(getattr(params, f"tilt_{axis}"), "lowpass")
    translation = translation_tf(params, axis)
    num, den = tf_coefficients(translation)
    return control.tf(np.polysub(den, num), den)


def accel_path_tf(params: AccelWashoutParams, axis: Axis) -> control.TransferFunction:
    """f → total reproduced specific force, translation + tilt (z: translation only); 1 for complementary x, y."""
    translation = translation_tf(params, axis)
    if axis == "z":
        return translation
    tilt = tilt_tf(params, axis)
    if params.split == "complementary":
        # Same denominator: add numerators so that the sum is exactly den/den = 1.
        t_num, t_den = tf_coefficients(translation)
        l_num = tf_coefficients(tilt)[0]
        return control.tf(np.polyadd(t_num, l_num), t_den)
    return translation + tilt


def displacement_tf(params: AccelWashoutParams, axis: Axis) -> control.TransferFunction:
    """f → sensor position, m per m/s²: K·HP·HPd/s² = K·HP/(s² + 2ζ_d ω_d s + ω_d²) (linearised)."""
    omega = 2.0 * math.pi * params.drift_cutoff_hz
    den = second_order_den(omega, params.drift_damping)
    return translation_highpass_tf(params, axis) * control.tf([1.0], tf_coefficients(den)[0])


# ------------------------------------------------------------------------------------------------------ result


@dataclass(frozen=True, eq=False)
class MotionReference:
    """Desired motion of the sensor frame S relative to its neutral pose, on the scenario time grid.

    Attributes:
        t: (N,) s.
        position: (N, 3) displacement from the neutral position P(0), m, in A.
        velocity: (N, 3) m/s in A.
        acceleration: (N, 3) m/s² in A.
        rotation: (N, 3, 3) R_S^A relative to the neutral (world-aligned) orientation.
        angular_velocity: (N, 3) rad/s in A.
        euler: (N, 3) φ, θ, ψ in rad, R_S^A = Rz(ψ)Ry(θ)Rx(φ).
        mode: "accel" or "gyro".
        channels: for plots. "translation": (N, 3) specific force carried by translation, R^T·a^A;
            "tilt": (N, 3) carried by tilt, R^T(0, 0, g) − (0, 0, g) (so translation + tilt + (0, 0, g) is
            :func:`ideal_specific_force`).
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    rotation: np.ndarray
    angular_velocity: np.ndarray
    euler: np.ndarray
    mode: Literal["accel", "gyro"]
    channels: Mapping[str, np.ndarray]

    def __post_init__(self) -> None:
        for name in ("t", "position", "velocity", "acceleration", "rotation", "angular_velocity", "euler"):
            object.__setattr__(self, name, readonly_stored(getattr(self, name)))
        channels = {key: readonly_stored(value) for key, value in dict(self.channels).items()}
        object.__setattr__(self, "channels", MappingProxyType(channels))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])


def ideal_specific_force(reference: MotionReference) -> np.ndarray:
    """Specific force a perfect tracker reproduces in S: R^T(a^A − g^A), g^A = (0, 0, −g) (DESIGN.md)."""
    gravity_free = np.asarray(reference.acceleration) + np.array([0.0, 0.0, GRAVITY])
    return np.einsum("nji,nj->ni", reference.rotation, gravity_free)


# ------------------------------------------------------------------------------------------------- kinematics


def euler_zyx_matrices(euler: np.ndarray) -> np.ndarray:
    """R = Rz(ψ)·Ry(θ)·Rx(φ) for (N, 3) rows (φ, θ, ψ), vectorised."""
    phi, theta, psi = (np.asarray(euler, dtype=float)[:, i] for i in range(3))
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    rot = np.empty((phi.shape[0], 3, 3))
    rot[:, 0, 0] = cp * ct
    rot[:, 0, 1] = cp * st * sf - sp * cf
    rot[:, 0, 2] = cp * st * cf + sp * sf
    rot[:, 1, 0] = sp * ct
    rot[:, 1, 1] = sp * st * sf + cp * cf
    rot[:, 1, 2] = sp * st * cf - cp * sf
    rot[:, 2, 0] = -st
    rot[:, 2, 1] = ct * sf
    rot[:, 2, 2] = ct * cf
    return rot


@numba.njit(cache=True)
def _slew_rate_limit(x: np.ndarray, max_step: float) -> np.ndarray:  # pragma: no cover - compiled
    """Causal slew-rate limiter: |y[k] − y[k−1]| ≤ max_step, y follows x otherwise."""
    y = np.empty_like(x)
    y[0] = x[0]
    for k in range(1, x.shape[0]):
        step = x[k] - y[k - 1]
        if step > max_step:
            step = max_step
        elif step < -max_step:
            step = -max_step
        y[k] = y[k - 1] + step
    return y


def rate_limit(x: np.ndarray, max_rate: float, dt: float) -> np.ndarray:
    """Causal slew-rate limit of a 1-D signal to ``max_rate`` units/s (starting at x[0])."""
    return _slew_rate_limit(np.ascontiguousarray(x, dtype=float), float(max_rate) * float(dt))


def tilt_from_specific_force(f_tilt_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact tilt coordination: θ = −asin(f_x/g), φ = asin(f_y/(g cos θ)) (DESIGN.md; paper section 2.1).

    Arguments are clipped to ±1 (a specific force larger than g cannot be produced by tilting).
    """
    theta = -np.arcsin(np.clip(f_tilt_xy[:, 0] / GRAVITY, -1.0, 1.0))
    phi = np.arcsin(np.clip(f_tilt_xy[:, 1] / (GRAVITY * np.cos(theta)), -1.0, 1.0))
    return phi, theta


def _drift_sections(params: AccelWashoutParams, sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """HPd/s², HPd/s, HPd discretised with one bilinear constant (pre-warped at the drift cutoff).

    Returns ``numerators`` (3, 3) — rows b0 b1 b2 for position, velocity, acceleration — and the common
    ``denominator`` (1, a1, a2): one state per axis drives all three outputs, so the velocity is exactly the
    trapezoidal derivative of the position and the acceleration that of the velocity.
    """
    omega = 2.0 * math.pi * params.drift_cutoff_hz
    den = tf_coefficients(second_order_den(omega, params.drift_damping))[0]
    sections = [discretize(control.tf(num, den), sample_rate, params.drift_cutoff_hz)
                for num in ([1.0], [1.0, 0.0], [1.0, 0.0, 0.0])]
    numerators = np.array([section[0, :3] for section in sections])
    denominators = np.array([section[0, 3:] for section in sections])
    if not np.allclose(denominators, denominators[0], rtol=1e-12, atol=1e-14):  # pragma: no cover - invariant
        raise AssertionError("drift-compensator sections do not share their denominator")
    return numerators, denominators[0]


def _discrete_accel_filters(params: AccelWashoutParams, sample_rate: float
                            ) -> tuple[list[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The translation high-passes of x, y, z (each pre-warped at its cutoff) and :func:`_drift_sections`,
    discretised once per parameter set and rate (python-control's transfer-function algebra costs tens of ms, as
    much as filtering a 2-minute run); copies of the cached arrays (scipy's filters refuse read-only ones)."""
    highpasses, (numerators, denominator) = _cached_accel_filters(params, sample_rate)
    return [section.copy() for section in highpasses], (numerators.copy(), denominator.copy())


@functools.lru_cache(maxsize=32)
def _cached_accel_filters(params: AccelWashoutParams, sample_rate: float
                          ) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, np.ndarray]]:
    highpasses = tuple(discretize(translation_highpass_tf(params, axis), sample_rate,
                                  prewarp_hz=getattr(params, f"translation_{axis}").cutoff_hz) for axis in "xyz")
    return highpasses, _drift_sections(params, sample_rate)


@numba.njit(cache=True)
def _tilt_and_translate(phi, theta, a_hp, numerators, denominator):  # pragma: no cover - compiled
    """Per sample: R = Ry(θ)Rx(φ), a_rot = R·a_HP^R, then the shared-state drift/integration section.

    Direct form II with a common denominator: w_k = a_rot,k − a1 w_{k−1} − a2 w_{k−2};
    (p, v, a)_k = B·(w_k, w_{k−1}, w_{k−2}). Zero initial state. Also returns R^T·a (translation share in S).
    """
    n = phi.shape[0]
    rotation = np.empty((n, 3, 3))
    out = np.empty((4, n, 3))  # (position, velocity, acceleration, R^T·acceleration) × sample × axis
    a1 = denominator[1]
    a2 = denominator[2]
    w1 = np.zeros(3)
    w2 = np.zeros(3)
    for k in range(n):
        cf, sf = math.cos(phi[k]), math.sin(phi[k])
        ct, st = math.cos(theta[k]), math.sin(theta[k])
        rotation[k, 0, 0] = ct
        rotation[k, 0, 1] = st * sf
        rotation[k, 0, 2] = st * cf
        rotation[k, 1, 0] = 0.0
        rotation[k, 1, 1] = cf
        rotation[k, 1, 2] = -sf
        rotation[k, 2, 0] = -st
        rotation[k, 2, 1] = ct * sf
        rotation[k, 2, 2] = ct * cf
        for i in range(3):
            u = rotation[k, i, 0] * a_hp[0, k] + rotation[k, i, 1] * a_hp[1, k] + rotation[k, i, 2] * a_hp[2, k]
            w0 = u - a1 * w1[i] - a2 * w2[i]
            for j in range(3):
                out[j, k, i] = numerators[j, 0] * w0 + numerators[j, 1] * w1[i] + numerators[j, 2] * w2[i]
            w2[i] = w1[i]
            w1[i] = w0
        for i in range(3):
            out[3, k, i] = rotation[k, 0, i] * out[2, k, 0] + rotation[k, 1, i] * out[2, k, 1] + \
                rotation[k, 2, i] * out[2, k, 2]
    return rotation, out


def accel_washout(scenario: Scenario, params: AccelWashoutParams | None = None) -> MotionReference:
    """Accel-mode washout of ``scenario`` (module docstring; paper eqs. 1–2, Fig. 2; DESIGN.md "Washout")."""
    params = AccelWashoutParams() if params is None else params
    fs, dt = scenario.sample_rate, scenario.dt
    check_sample_rate(params, fs)
    # (3, N) layout: each axis contiguous in time for the filters. At rest the motion part is 0.
    f_motion = np.ascontiguousarray(np.asarray(scenario.specific_force, dtype=float).T)
    f_motion[2] -= GRAVITY

    # Direct linear motion: per-axis high-pass in R.
    a_hp = np.empty_like(f_motion)
    highpasses, (numerators, denominator) = _discrete_accel_filters(params, fs)
    for i, highpass in enumerate(highpasses):
        a_hp[i] = run_sos(highpass, f_motion[i])

    # Tilt coordination: the specific force gravity must supply.
    if params.split == "complementary":
        drift_sos = np.concatenate((numerators[2], denominator))[None, :]
        f_tilt = f_motion[:2] - run_sos(drift_sos, a_hp[:2], axis=-1)  # f − K·HP·HPd f
    else:
        f_tilt = np.stack([run_sos(filter_sos(getattr(params, f"tilt_{axis}"), "lowpass", fs), f_motion[i])
                           for i, axis in enumerate("xy")])
    phi, theta = tilt_from_specific_force(f_tilt.T)
    if params.tilt_angle_limit is not None:
        phi = np.clip(phi, -params.tilt_angle_limit, params.tilt_angle_limit)
        theta = np.clip(theta, -params.tilt_angle_limit, params.tilt_angle_limit)
    if params.tilt_rate_limit is not None:
        phi = rate_limit(phi, params.tilt_rate_limit, dt)
        theta = rate_limit(theta, params.tilt_rate_limit, dt)

    # Rotate to A, drift compensator, double integration (one state per axis → consistent p, v, a).
    rotation, motion = _tilt_and_translate(np.ascontiguousarray(phi), np.ascontiguousarray(theta), a_hp,
                                           numerators, denominator)
    position, velocity, acceleration, translation_share = motion

    euler = np.zeros((phi.shape[0], 3))
    euler[:, 0] = phi
    euler[:, 1] = theta
    phi_dot, theta_dot = np.gradient(phi, dt), np.gradient(theta, dt)
    angular_velocity = np.zeros_like(euler)  # ψ = 0: ω^A = Ry(θ)e_x φ̇ + e_y θ̇
    angular_velocity[:, 0] = np.cos(theta) * phi_dot
    angular_velocity[:, 1] = theta_dot
    angular_velocity[:, 2] = -np.sin(theta) * phi_dot

    tilt_share = GRAVITY * rotation[:, 2, :]
    tilt_share[:, 2] -= GRAVITY
    return MotionReference(
        t=scenario.t, position=position, velocity=velocity, acceleration=acceleration, rotation=rotation,
        angular_velocity=angular_velocity, euler=euler, mode="accel",
        channels={"translation": translation_share, "tilt": tilt_share},
    )


# ----------------------------------------------------------------------------------------------------- gyro mode


@numba.njit(cache=True)
def _integrate_quaternions(rotvec: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """q_0 = 1, q_{k+1} = q_k ⊗ exp(rotvec_k / 2) (body-frame increments), scalar-last (x, y, z, w)."""
    n = rotvec.shape[0] + 1
    q = np.empty((n, 4))
    q[0, 0] = 0.0
    q[0, 1] = 0.0
    q[0, 2] = 0.0
    q[0, 3] = 1.0
    for k in range(n - 1):
        rx, ry, rz = rotvec[k, 0], rotvec[k, 1], rotvec[k, 2]
        angle = math.sqrt(rx * rx + ry * ry + rz * rz)
        half = 0.5 * angle
        scale = math.sin(half) / angle if angle > 1e-12 else 0.5 - angle * angle / 48.0
        bx, by, bz, bw = rx * scale, ry * scale, rz * scale, math.cos(half)
        ax, ay, az, aw = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
        x = aw * bx + ax * bw + ay * bz - az * by
        y = aw * by - ax * bz + ay * bw + az * bx
        z = aw * bz + ax * by - ay * bx + az * bw
        w = aw * bw - ax * bx - ay * by - az * bz
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        q[k + 1, 0] = x / norm
        q[k + 1, 1] = y / norm
        q[k + 1, 2] = z / norm
        q[k + 1, 3] = w / norm
    return q


@numba.njit(cache=True)
def _euler_rates(euler: np.ndarray, omega: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """T⁻¹(φ)·ω^R for one sample: Euler-angle rates (φ̇, θ̇, ψ̇) of R = Rz(ψ)Ry(θ)Rx(φ) from body rates."""
    sf, cf = math.sin(euler[0]), math.cos(euler[0])
    ct, tt = math.cos(euler[1]), math.tan(euler[1])
    p, q, r = omega[0], omega[1], omega[2]
    out = np.empty(3)
    out[0] = p + (sf * q + cf * r) * tt
    out[1] = cf * q - sf * r
    out[2] = (sf * q + cf * r) / ct
    return out


@numba.njit(cache=True)
def _integrate_euler(omega: np.ndarray, dt: float) -> np.ndarray:  # pragma: no cover - compiled
    """Heun (trapezoidal predictor-corrector) integration of φ̇ = T⁻¹(φ)·ω^R from φ = 0."""
    n = omega.shape[0]
    euler = np.zeros((n, 3))
    for k in range(n - 1):
        rate0 = _euler_rates(euler[k], omega[k])
        predicted = euler[k] + dt * rate0
        rate1 = _euler_rates(predicted, omega[k + 1])
        euler[k + 1] = euler[k] + 0.5 * dt * (rate0 + rate1)
    return euler


def gyro_washout(scenario: Scenario, params: GyroWashoutParams | None = None) -> MotionReference:
    """Gyro-mode washout: reproduce the attitude from ω^R at every frequency (paper section 2.2, Fig. 2)."""
    params = GyroWashoutParams() if params is None else params
    check_sample_rate(params, scenario.sample_rate)
    dt = scenario.dt
    omega_body = np.asarray(scenario.angular_rate, dtype=float)
    if params.integration == "so3":
        midpoint = 0.5 * (omega_body[1:] + omega_body[:-1])
        quaternions = _integrate_quaternions(np.ascontiguousarray(midpoint * dt))
        rotations = Rotation.from_quat(quaternions)
        rotation = rotations.as_matrix()
        psi_theta_phi = rotations.as_euler("ZYX")
        euler = np.unwrap(psi_theta_phi[:, ::-1], axis=0)
    else:
        euler = _integrate_euler(np.ascontiguousarray(omega_body), float(dt))
        rotation = euler_zyx_matrices(euler)
    angular_velocity = np.einsum("nij,nj->ni", rotation, omega_body)
    zeros = np.zeros_like(omega_body)  # one read-only array serves position, velocity, acceleration, translation
    return MotionReference(
        t=scenario.t, position=zeros, velocity=zeros, acceleration=zeros, rotation=rotation,
        angular_velocity=angular_velocity, euler=euler, mode="gyro",
        channels={"translation": zeros, "tilt": GRAVITY * rotation[:, 2, :] - np.array([0.0, 0.0, GRAVITY])},
    )
