"""The rig's reversal error: what joint friction adds to the tracking model at every velocity reversal
(issue 18, item 3). An equivalent model, identified from commanded and measured joints alone (no torques).

When a joint's speed changes sign its friction torque flips (Coulomb: from +F_c to −F_c, a step of 2F_c): the
servo sees a step disturbance, the joint lags (stick-slip) until the loop has built up the breakaway torque, then
catches up. Seen from the joint angle this is the servo's disturbance response to a step, which with integral
action is a band-pass. The equivalent model per joint j::

    e_j(s) = −a_j · ω_j s / (s + ω_j)² · σ_j(s),   σ_j(t) = tanh(v_j(t) / v_σ)

with v_j the speed of the linear model's predicted joint (``simulate_tracking``), v_σ a small smoothing speed,
a_j (rad) the size and ω_j = 2π f_j the speed of the response. A reversal (σ from −1 to +1) gives the error
−2a_j·ω_j t·e^{−ω_j t}, whose peak is 2a_j/e at t = 1/ω_j. Coulomb friction is what this represents; viscous
friction acts like a speed-proportional disturbance and is absorbed by the linear lag (its natural frequency and
damping), so it is not a separate term. The friction torque itself (N·m) is not identifiable without torques.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal
from threadpoolctl import threadpool_limits

from pipeline.errors import ParameterError

SIGN_SPEED = 1e-3  # rad/s, v_σ: below it the predicted joint is taken as at rest (0.06 °/s)
FREQUENCY_GRID = tuple(float(f) for f in np.geomspace(0.5, 40.0, 16))  # Hz, candidate f_j of the fit
MIN_REDUCTION = 0.05  # a joint's term is kept when it removes at least 5 % of the residual variance


@dataclass(frozen=True)
class ReversalModel:
    """Size a_j (rad) and speed f_j (Hz) of each joint's reversal response (a_j = 0: none)."""

    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.amplitude) != len(self.frequency):
            raise ParameterError("rig.reversal_error and rig.reversal_frequency need one value per joint each")
        for j, (a, f) in enumerate(zip(self.amplitude, self.frequency, strict=True)):
            if not (math.isfinite(a) and a >= 0.0):
                raise ParameterError(f"rig.reversal_error[{j}]: {a!r} rad must be a number ≥ 0")
            if not (math.isfinite(f) and f > 0.0):
                raise ParameterError(f"rig.reversal_frequency[{j}]: {f!r} Hz must be a positive number")

    @property
    def peak_error(self) -> np.ndarray:
        """Peak joint error of one full reversal, 2a/e (rad)."""
        return 2.0 * np.asarray(self.amplitude) / math.e


def from_params(error: tuple[float, ...] | None, frequency: tuple[float, ...] | None) -> ReversalModel | None:
    """The model of the rig keys ``reversal_error`` / ``reversal_frequency`` (None when both are absent)."""
    if error is None and frequency is None:
        return None
    if error is None or frequency is None:
        raise ParameterError("rig.reversal_error and rig.reversal_frequency go together; give both or neither")
    return ReversalModel(tuple(error), tuple(frequency))


def _response(frequency: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of ω s / (s + ω)², in closed form: its step response is ω t e^{−ωt}, so with
    p = e^{−ωT}, H(z) = (1 − z⁻¹) · ωT p z⁻¹ / (1 − p z⁻¹)²."""
    w = 2.0 * math.pi * frequency
    pole = math.exp(-w * period)
    gain = w * period * pole
    return np.array([0.0, gain, -gain]), np.array([1.0, -2.0 * pole, pole * pole])


def reversal_signal(actual: np.ndarray, period: float, sign_speed: float = SIGN_SPEED) -> np.ndarray:
    """σ_j(t) = tanh(v_j / v_σ) of the predicted joints (M, n), speed by central differences; v_σ =
    ``sign_speed`` (rad/s)."""
    speed = np.gradient(np.asarray(actual, dtype=float), period, axis=0)
    return np.tanh(speed / sign_speed)


def unit_response(sign: np.ndarray, frequency: float, period: float) -> np.ndarray:
    """−ω s/(s + ω)² applied to one joint's σ(t) (a = 1), starting at rest."""
    b, a = _response(float(frequency), float(period))
    return -signal.lfilter(b, a, sign - sign[0])


def reversal_error(model: ReversalModel, actual: np.ndarray, period: float, sign_speed: float = SIGN_SPEED
                   ) -> np.ndarray:
    """e_j(t) (M, n) rad for the linear model's predicted joints ``actual``; add it to them."""
    sign = reversal_signal(actual, period, sign_speed)
    error = np.zeros_like(sign)
    for j, (a, f) in enumerate(zip(model.amplitude, model.frequency, strict=True)):
        if a > 0.0:
            error[:, j] = a * unit_response(sign[:, j], f, period)
    return error


@dataclass(frozen=True)
class ReversalFit:
    """The identified reversal model and how much of the linear model's residual it explains per joint."""

    model: ReversalModel
    reduction: np.ndarray  # fraction of the residual variance removed, per joint
    kept: np.ndarray  # bool per joint: reduction ≥ MIN_REDUCTION (otherwise a_j = 0)

    @property
    def any(self) -> bool:
        return bool(np.any(self.kept))


def _reverses(sign: np.ndarray) -> bool:
    """Whether σ(t) changes sign somewhere: the moving samples' signs differ (a reversal whose speed is exactly 0
    on a sample, σ = 0 there, counts too; it steps by 1 twice, not by 2)."""
    signs = np.sign(sign)
    moving = signs[signs != 0.0]
    return bool(np.any(moving[1:] != moving[:-1]))


def fit_reversal(residual: np.ndarray, actual: np.ndarray, period: float, mask: np.ndarray | None = None,
                 sign_speed: float = SIGN_SPEED) -> ReversalFit:
    """Least squares of a_j per candidate f_j (grid :data:`FREQUENCY_GRID`) on the linear model's residual
    (measured − predicted, (M, n)) over ``mask``; the f_j that removes the most variance wins. One BLAS thread:
    multi-threaded dot products of this size are ~30× slower on a loaded machine."""
    with threadpool_limits(limits=1):
        return _fit_reversal(residual, actual, period, mask, sign_speed)


def _fit_reversal(residual: np.ndarray, actual: np.ndarray, period: float, mask: np.ndarray | None,
                  sign_speed: float) -> ReversalFit:
    sign = reversal_signal(actual, period, sign_speed)
    keep = np.ones(residual.shape[0], bool) if mask is None else mask
    n = residual.shape[1]
    amplitude, frequency, reduction = np.zeros(n), np.full(n, FREQUENCY_GRID[0]), np.zeros(n)
    for j in range(n):
        r = residual[keep, j] - residual[keep, j].mean()
        total = float(r @ r)
        if total == 0.0 or not _reverses(sign[:, j]):
            continue
        for f in FREQUENCY_GRID:
            basis = unit_response(sign[:, j], f, period)[keep]
            basis = basis - basis.mean()
            norm = float(basis @ basis)
            if norm == 0.0:
                continue
            a = float(r @ basis) / norm
            removed = a * a * norm / total
            if a > 0.0 and removed > reduction[j]:
                amplitude[j], frequency[j], reduction[j] = a, f, removed
    kept = reduction >= MIN_REDUCTION
    amplitude = np.where(kept, amplitude, 0.0)
    model = ReversalModel(tuple(float(v) for v in amplitude), tuple(float(v) for v in frequency))
    return ReversalFit(model, reduction, kept)
