"""The friction-aware learning step: a model of the arm with its reversal error, solved for the next command.

Why (measured on the digital twin, issue 18): the linear step u_{k+1} = u_k + L·e_k assumes the arm answers a
change of command as the linear tracking model P̂ says, with whatever else is in the error repeating from play
to play. Friction at the joints' velocity reversals breaks that: the error's change after an update was 63–124 %
off the linear prediction (3–28 % without friction), and wy stalled at 7–9 % on a 60-s SMART SiX braking run.
Two things move with the command:

1. **The reversal error.** Where a joint's speed changes sign its friction flips; the servo answers with the
   reversal error of :mod:`pipeline.rig.reversal` (a Coulomb step through a band-pass). An update that moves
   the joint's motion moves its reversals, and the error with them. The model of the arm used here is

       P̂_f(u) = P̂(u) + R(P̂(u)),   R = the reversal error of the predicted joints' speed signs,

   with R fitted on this play's residual y_k − P̂(u_k) (:func:`pipeline.rig.reversal.fit_reversal`). What the
   model does not explain is kept as the repeatable residual d = y_k − P̂_f(u_k), and the next command solves
   P̂_f(u) + d = r on the model (inner fixed-point iterations u ← u + Q·L·(r − d − P̂_f(u)), the first of which is
   the linear step itself), instead of assuming the friction part repeats.
2. **Creep in stick–slip.** Where a joint's ideal speed stays far below the friction's Stribeck speed (braking:
   joints 2–5 in the last 15 s at < 3 % of it), the joint sticks and slips. A stuck joint does not answer a small
   change of command; when the loop pushes anyway, the joint breaks away late and overshoots. Measured on the
   twin: the learned command there grew a ±30 µrad oscillation by the fourth update and the joints slipped
   where the first command had crept smoothly (wy error in the last 15 s growing at every iteration). The
   learning weight of a joint with a reversal term is therefore w(t) = v²/(v² + v_c²) of its ideal speed v,
   averaged over :attr:`FrictionAware.creep_window` — the learned part of the command stays as it was where the
   joint creeps.

On a joint without a reversal term (no friction seen) nothing changes: w = 1 and P̂_f = P̂, and the step is the
linear one (one inner iteration). The robust convergence check on Q(1 − L·P) is unchanged: the weight is
between 0 and 1 and the inner iterations run on the model, whose linear part is the one checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from pipeline.errors import ParameterError
from pipeline.rig.precompensation import shape_trajectory
from pipeline.rig.reversal import ReversalFit, fit_reversal, reversal_error
from pipeline.rig.tracking import TrackingModel, simulate_tracking


@dataclass(frozen=True)
class FrictionAware:
    """Settings of the friction-aware step (engineering choices, each measured on the harder twin, issue 18:
    SMART SiX braking gyro 60 s, wy after five updates; the linear step: 7.8 %; sign speed 1e-3 → 3.13 %, 3e-4 →
    2.98 %, 1e-4 → 3.14 %; creep speed 0.25e-3 → 3.31 %, 0.5e-3 → 2.98 %, 1e-3 → 4.09 % (sign speed 1e-3); without
    the creep weight 5.04 %, the creep weight alone 5.01 % (2e-3: 7.70 %))."""

    sign_speed: float = 3e-4  # rad/s, v_σ of the reversal model's tanh(v/v_σ) (0.017 °/s)
    creep_speed: float = 5e-4  # rad/s, v_c of the learning weight (0.03 °/s)
    creep_window: float = 0.2  # s, moving average of the weight
    inner_iterations: int = 5  # fixed-point iterations on the model (1 = the linear step)
    # γ of the slow creep learning (0: creeping joints are not pushed). Off: measured on the harder twin (60 s,
    # wy after five updates, twin's own gyro), SMART SiX braking 2.98 % (0) → 2.93 (0.05), 2.84 (0.3), 2.85 (0.5),
    # 3.74 (1.0), 6.85 % (1.5); UR10 braking 4.03 → 3.94 % (0.5), 4.93 (1.0); but the robust UR10 traction accel
    # case (identified, friction ×2) fy after five 2.75 → 3.03 % (0.5), above its 3 % (issue 18, branch i18c).
    creep_gain: float = 0.0
    creep_lag: float = 0.4  # s, τ of the slow lag the stuck arm answers with; the creep learning inverts it
    creep_cutoff: float = 1.0  # Hz, low-pass of the creep learning

    def __post_init__(self) -> None:
        for name in ("sign_speed", "creep_speed", "creep_window", "creep_cutoff"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f"learning friction: {name} {value!r} must be a positive number")
        for name in ("creep_gain", "creep_lag"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"learning friction: {name} {value!r} must be a number ≥ 0")
        if self.inner_iterations < 1:
            raise ParameterError(f"learning friction: inner_iterations {self.inner_iterations!r} must be ≥ 1")


@dataclass(frozen=True, eq=False)
class FrictionStep:
    """The command solved on the friction-aware model and what the model says about it."""

    command: np.ndarray  # (N, n) rad, u_{k+1}
    predicted: np.ndarray  # (N, n) rad, the model's next play: d + P̂_f(u_{k+1})
    reversal: ReversalFit  # the reversal model fitted on this play
    weight: np.ndarray  # (N, n) learning weight w(t) (1 where a joint has no reversal term)
    model_residual_rms: tuple[float, ...]  # rad, RMS of r − d − P̂_f(u) after each inner iteration


def creep_weight(ideal: np.ndarray, period: float, joints: np.ndarray, settings: FrictionAware) -> np.ndarray:
    """w_j(t) = v²/(v² + v_c²) of the ideal joint speed, moving average over the creep window, on ``joints``
    (bool per joint); 1 elsewhere."""
    speed = np.gradient(np.asarray(ideal, dtype=float), period, axis=0)
    weight = np.ones_like(speed)
    width = max(1, int(round(settings.creep_window / period)))
    for j in np.flatnonzero(joints):
        raw = speed[:, j] ** 2 / (speed[:, j] ** 2 + settings.creep_speed**2)
        weight[:, j] = uniform_filter1d(raw, width, mode="nearest")
    return weight


def creep_learning(error: np.ndarray, weight: np.ndarray, period: float, settings: FrictionAware) -> np.ndarray:
    """(1 − w)·H(e): where a joint creeps, the error through H(f) = γ(1 + j2πfτ)/(1 + (f/f_c)⁴), the inverse of
    the slow lag 1/(1 + sτ) the stuck arm answers with, low-passed (zero phase)."""
    if settings.creep_gain == 0.0:
        return np.zeros_like(error)

    def response(_joint: int, frequency: np.ndarray) -> np.ndarray:
        return settings.creep_gain * (1.0 + 2j * np.pi * frequency * settings.creep_lag) / (
            1.0 + (frequency / settings.creep_cutoff) ** 4)

    start = error[:1]  # shape_trajectory adds the first sample back unshaped; H(0) = γ
    shaped = shape_trajectory(error - start, response, period, lead_time=1.0 + 4.0 / settings.creep_cutoff)
    shaped += settings.creep_gain * start
    return (1.0 - weight) * shaped


def friction_model(plant: TrackingModel, reversal: ReversalFit, period: float, sign_speed: float
                   ) -> Callable[[np.ndarray], np.ndarray]:
    """P̂_f(u) = P̂(u) + R(P̂(u)) as a function of the command (N, n)."""

    def model(command: np.ndarray) -> np.ndarray:
        linear = simulate_tracking(plant, command, period)
        if not reversal.any:
            return linear
        return linear + reversal_error(reversal.model, linear, period, sign_speed)

    return model


def friction_aware_step(ideal: np.ndarray, command: np.ndarray, measured: np.ndarray, period: float,
                        plant: TrackingModel, step: Callable[[np.ndarray, np.ndarray], np.ndarray],
                        settings: FrictionAware) -> FrictionStep:
    """Solve P̂_f(u) + d = r for the next command (see the module docstring).

    ``step(u, residual)`` is one learning update of the command ``u`` by a joint-space ``residual`` (the ILC's
    u_0 + Q(u − u_0 + L·residual)); it is applied to the weighted residual. The first inner iteration is that
    update of the measured error itself; the later ones add the model's correction, and stop as soon as the
    model residual r − d − P̂_f(u) stops falling.
    """
    ideal, command, measured = (np.asarray(a, dtype=float) for a in (ideal, command, measured))
    linear = simulate_tracking(plant, command, period)
    reversal = fit_reversal(measured - linear, linear, period, sign_speed=settings.sign_speed)
    model = friction_model(plant, reversal, period, settings.sign_speed)
    weight = creep_weight(ideal, period, reversal.kept, settings)
    repeatable = measured - model(command)  # d: what the model does not explain, kept
    current, residual = command, ideal - measured
    creep = creep_learning(residual, weight, period, settings)
    history: list[float] = []
    predicted = measured
    for k in range(settings.inner_iterations if reversal.any else 1):
        candidate = step(current, weight * residual + (creep if k == 0 else 0.0))
        candidate_prediction = repeatable + model(candidate)
        candidate_residual = ideal - candidate_prediction
        rms = float(np.sqrt(np.mean(candidate_residual**2)))
        if history and rms >= history[-1]:
            break
        history.append(rms)
        current, residual, predicted = candidate, candidate_residual, candidate_prediction
    return FrictionStep(current, predicted, reversal, weight, tuple(history))
