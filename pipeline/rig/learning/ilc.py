"""One step of iterative learning control (ILC) in joint space, with a robust convergence check.

The run is repeated: the arm plays the command u_k, the encoders measure q_k, the error against the ideal
trajectory r (the CLIK solution) is e_k = r − q_k, and the next command is (per joint, on the controller grid)

    u_{k+1} = u_0 + Q · (u_k − u_0 + L · e_k),

i.e. Q · (old command + L · error) on the *learned part* of the command, u_k − u_0, where u_0 is the model's
own command of the first run (its pre-compensation, ``ff_*`` in the run folder): where Q is 0 the command falls
back to the model's pre-compensation instead of losing the trajectory itself (Q on the whole command would strip
the run's content above the cutoff at every iteration). The error recursion is the same,
e_{k+1} = (1 − Q)(r − P u_0) + Q(1 − L P) e_k,

with L the inverse of the rig's tracking model P̂ (:mod:`pipeline.rig.tracking`: delay + second-order lag;
the band-limited inverse of :func:`pipeline.rig.precompensation.compensator_response`, exact up to the Q
cutoff) and Q a zero-phase low-pass (:func:`pipeline.rig.precompensation.taper`: 1 up to 2/3 of the cutoff,
raised-cosine to 0 at it). With the standard ILC argument (Bristow, Tharayil & Alleyne, "A survey of iterative
learning control", IEEE Control Systems Magazine 26(3), 2006, robustness section: the condition below) the error
contracts monotonically in the 2-norm when

    ρ(f) = |Q(f) · (1 − L(f) · P(f))| < 1  at every frequency f,

for every P the real arm may be. P is not known: it is checked on the corners of a stated uncertainty around
the model (every natural frequency × (1 ± ``bandwidth``), transport delay ± ``delay`` s; defaults ±30 %,
±4 ms, the issue's "harder" arm), on the same discrete-time response the prediction uses
(:func:`pipeline.rig.precompensation.discrete_response`). The Q cutoff is the highest of a grid of candidates
(from ``max_cutoff_hz`` down to :data:`MIN_CUTOFF_HZ`) at which ρ < 1 holds for every joint and corner; when
even the lowest fails, the update is refused, naming the joint and the frequency where ρ first reaches 1.

What this does not cover: friction at velocity reversals is not a linear plant, and it does not repeat when
the command changes (measured on the digital twin: the error's change after an update 63–124 % off the linear
prediction). With ``friction`` the next command is solved on a friction-aware model of the arm instead
(:mod:`pipeline.rig.learning.friction`: the identified reversal error moves with the command, and the joints
that creep in stick–slip are not pushed). Non-repeatable errors (noise, a different friction state from run to
run) are not learned: they set the floor the iteration stalls at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from pipeline.errors import WorkbenchError
from pipeline.rig.learning.friction import FrictionAware, FrictionStep, friction_aware_step
from pipeline.rig.precompensation import compensator_response, discrete_response, shape_trajectory, taper
from pipeline.rig.tracking import TrackingModel

MIN_CUTOFF_HZ = 2.0
"""Below this Q cutoff the loop could not correct the band the railway's motion lives in (a fifth of the judged
10 Hz band edge, an engineering choice): the update is refused instead."""

CUTOFF_CANDIDATES = 48
"""Log-spaced Q cutoffs tried between MIN_CUTOFF_HZ and the maximum."""

L_CUTOFF_FACTOR = 1.5
"""L inverts the model exactly up to 2/3 of its own cutoff: L's cutoff = 1.5 × Q's, so L is exact wherever Q ≠ 0."""

CHECK_POINTS = 1200
"""Frequencies of the convergence check, linear from 0 to the controller's Nyquist frequency."""


class ConvergenceRefused(WorkbenchError):
    """The robust convergence condition fails: no learning update is made (one line: joint and frequency)."""


@dataclass(frozen=True)
class Uncertainty:
    """How far the real arm may be from the model: natural frequency × (1 ± bandwidth), delay ± delay s."""

    bandwidth: float = 0.30
    delay: float = 0.004

    def corners(self, model: TrackingModel) -> list[TrackingModel]:
        """The nine models at the corners and mid-points of the uncertainty box (delay clamped at 0)."""
        out = []
        for scale in (1.0 - self.bandwidth, 1.0, 1.0 + self.bandwidth):
            for shift in (-self.delay, 0.0, self.delay):
                out.append(replace(model, delay=max(0.0, model.delay + shift),
                                   natural_frequency=tuple(f * scale for f in model.natural_frequency)))
        return out


@dataclass(frozen=True)
class ConvergenceCheck:
    """The chosen Q cutoff and the worst ρ per joint over all frequencies and uncertainty corners."""

    cutoff_hz: float
    worst: tuple[float, ...]  # max_f ρ(f) per joint at the chosen cutoff (< 1)
    worst_frequency_hz: tuple[float, ...]  # where it is reached
    learning_gain: tuple[float, ...]  # max_f |Q(f) L(f)| per joint: how much the update amplifies the error
    learning_gain_frequency_hz: tuple[float, ...]
    uncertainty: Uncertainty

    def to_dict(self) -> dict:
        return {
            "q_cutoff_hz": self.cutoff_hz,
            "worst_contraction": list(self.worst),
            "worst_contraction_frequency_hz": list(self.worst_frequency_hz),
            "learning_gain": list(self.learning_gain),
            "learning_gain_frequency_hz": list(self.learning_gain_frequency_hz),
            "uncertainty": {"bandwidth_fraction": self.uncertainty.bandwidth, "delay_s": self.uncertainty.delay},
        }


def q_filter(frequency_hz: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """Q(f): zero phase, 1 up to 2/3 of the cutoff, raised-cosine to 0 at it (real, non-negative)."""
    return taper(frequency_hz, cutoff_hz)


def learning_response(model: TrackingModel, joint: int, frequency_hz: np.ndarray, period: float, cutoff_hz: float,
                      gain: float = 1.0) -> np.ndarray:
    """L(f) of one joint: ``gain`` × the model's inverse, exact up to the Q cutoff ``cutoff_hz``."""
    return gain * compensator_response(model, joint, frequency_hz, period, L_CUTOFF_FACTOR * cutoff_hz)


def _plant_responses(model: TrackingModel, joint: int, frequency: np.ndarray, period: float,
                     uncertainty: Uncertainty) -> np.ndarray:
    """(corners, F) discrete responses e^{−jθm}·I·G of the uncertain plant."""
    theta = 2.0 * np.pi * frequency * period
    rows = []
    for corner in uncertainty.corners(model):
        whole, partial = discrete_response(corner, joint, period, theta)
        rows.append(np.exp(-1j * theta * whole) * partial)
    return np.array(rows)


def contraction(learning: TrackingModel, plant: TrackingModel, joint: int, period: float, cutoff_hz: float,
                uncertainty: Uncertainty, gain: float = 1.0,
                frequency_hz: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(frequency, ρ(f)) = max over the plant's uncertainty corners of |Q(1 − L·P)| for one joint."""
    frequency = np.linspace(0.0, 0.5 / period, CHECK_POINTS) if frequency_hz is None else frequency_hz
    q = q_filter(frequency, cutoff_hz)
    ell = learning_response(learning, joint, frequency, period, cutoff_hz, gain)
    plants = _plant_responses(plant, joint, frequency, period, uncertainty)
    return frequency, np.max(np.abs(q[None, :] * (1.0 - ell[None, :] * plants)), axis=0)


def choose_cutoff(learning: TrackingModel, plant: TrackingModel, period: float, max_cutoff_hz: float,
                  uncertainty: Uncertainty, joint_names: tuple[str, ...], gain: float = 1.0,
                  measured: MeasuredResponse | None = None) -> ConvergenceCheck:
    """The highest Q cutoff ≤ ``max_cutoff_hz`` at which ρ(f) < 1 for every joint, frequency and corner.

    With ``measured`` (the arm's response estimated from the play, :func:`measured_response`) the condition
    must also hold on it, |Q(1 − L·Ĝ)| < 1 wherever it is coherent: the model and its stated uncertainty are
    checked against what the arm did, so a model that is wrong for this arm is refused even when it is
    consistent with itself. Raises :class:`ConvergenceRefused` naming the joint and the lowest failing frequency
    when even :data:`MIN_CUTOFF_HZ` fails (e.g. a learning model that is far from the arm, or a gain that
    overshoots).
    """
    top = min(max_cutoff_hz, 0.45 / period / L_CUTOFF_FACTOR)
    if top < MIN_CUTOFF_HZ:
        raise ConvergenceRefused(f"learning: the Q cutoff may be at most {top:.3g} Hz, below the {MIN_CUTOFF_HZ:g} Hz "
                                 "the loop needs; raise rig.precompensation_cutoff or shorten the controller period")
    candidates = np.geomspace(top, MIN_CUTOFF_HZ, CUTOFF_CANDIDATES)
    frequency = np.linspace(0.0, 0.5 / period, CHECK_POINTS)
    failure = None
    for cutoff in candidates:
        worst, where = [], []
        failure = None
        for j in range(plant.joints):
            _, rho = contraction(learning, plant, j, period, float(cutoff), uncertainty, gain, frequency)
            k = int(np.argmax(rho))
            worst.append(float(rho[k]))
            where.append(float(frequency[k]))
            if rho[k] >= 1.0 and failure is None:
                first = int(np.flatnonzero(rho >= 1.0)[0])
                failure = (j, float(frequency[first]), float(rho[first]), "the model")
            if measured is not None and failure is None:
                keep = measured.usable[j]
                f_m = measured.frequency[keep]
                ell_m = learning_response(learning, j, f_m, period, float(cutoff), gain)
                rho_m = np.abs(q_filter(f_m, float(cutoff)) * (1.0 - ell_m * measured.response[j, keep]))
                if rho_m.size and float(np.max(rho_m)) >= 1.0:
                    first = int(np.flatnonzero(rho_m >= 1.0)[0])
                    failure = (j, float(f_m[first]), float(rho_m[first]), "the measured response")
        if failure is None:
            gains, gain_at = [], []
            for j in range(plant.joints):
                ql = np.abs(q_filter(frequency, cutoff) * learning_response(learning, j, frequency, period,
                                                                            float(cutoff), gain))
                k = int(np.argmax(ql))
                gains.append(float(ql[k]))
                gain_at.append(float(frequency[k]))
            return ConvergenceCheck(float(cutoff), tuple(worst), tuple(where), tuple(gains), tuple(gain_at),
                                    uncertainty)
    assert failure is not None
    j, f, rho, against = failure
    where = ("the measured response (played command → measured joints)" if against == "the measured response" else
             f"the model ± bandwidth {100 * uncertainty.bandwidth:.0f} %, delay {1000 * uncertainty.delay:.0f} ms")
    raise ConvergenceRefused(
        f"learning: no convergence for joint {j + 1} ({joint_names[j]}): |Q(1 − L·P)| = {rho:.2f} ≥ 1 at "
        f"{f:.2f} Hz on {where}, even with the lowest Q cutoff {MIN_CUTOFF_HZ:g} Hz; the learning model is "
        "too far from the arm: identify the rig (`workbench identify`) and iterate with its rig.json"
    )


MEASURED_COHERENCE = 0.95
"""Frequencies where the played command and the measured joints are at least this coherent are checked on the
measured response too."""
MEASURED_SEGMENT = 2.0
"""s: Welch segment of the measured-response estimate (0.5 Hz resolution)."""


@dataclass(frozen=True, eq=False)
class MeasuredResponse:
    """Per joint, the arm's frequency response estimated from one play: H1 = P_uy / P_uu of the differenced
    played command u and measured joints y (Welch), at the frequencies where they are coherent."""

    frequency: np.ndarray  # (F,) Hz
    response: np.ndarray  # (n, F) complex
    usable: np.ndarray  # (n, F) bool: coherence ≥ MEASURED_COHERENCE and the command has energy there


def measured_response(command: np.ndarray, measured: np.ndarray, period: float) -> MeasuredResponse:
    """The :class:`MeasuredResponse` of one play (``command`` and ``measured`` (N, n) on one grid)."""
    from scipy import signal

    u = np.diff(np.asarray(command, dtype=float), axis=0)
    y = np.diff(np.asarray(measured, dtype=float), axis=0)
    nperseg = int(min(u.shape[0], round(MEASURED_SEGMENT / period)))
    rows, usable = [], []
    frequency = np.zeros(1)
    for j in range(u.shape[1]):
        frequency, p_uu = signal.welch(u[:, j], 1.0 / period, nperseg=nperseg)
        _, p_yy = signal.welch(y[:, j], 1.0 / period, nperseg=nperseg)
        _, p_uy = signal.csd(u[:, j], y[:, j], 1.0 / period, nperseg=nperseg)
        tiny = np.finfo(float).tiny
        rows.append(p_uy / np.maximum(p_uu, tiny))
        coherence = np.abs(p_uy) ** 2 / np.maximum(p_uu * p_yy, tiny)
        energetic = p_uu >= 1e-3 * float(np.max(p_uu)) if np.max(p_uu) > 0 else np.zeros_like(p_uu, dtype=bool)
        usable.append((coherence >= MEASURED_COHERENCE) & energetic & (frequency > 0.0))
    return MeasuredResponse(frequency, np.array(rows), np.array(usable))


@dataclass(frozen=True, eq=False)
class LearningUpdate:
    """The next command and what the update did."""

    command: np.ndarray  # (N, n) rad, u_{k+1}
    error: np.ndarray  # (N, n) rad, e_k = r − q_k
    check: ConvergenceCheck
    update_rms: np.ndarray  # (n,) rad, RMS of u_{k+1} − u_k per joint
    error_rms: np.ndarray  # (n,) rad, RMS of e_k per joint
    friction: FrictionStep | None = None  # the friction-aware solve (None: the linear step)


def learn(ideal: np.ndarray, command: np.ndarray, measured: np.ndarray, period: float, learning: TrackingModel,
          plant: TrackingModel, joint_names: tuple[str, ...], *, feedforward: np.ndarray | None = None,
          max_cutoff_hz: float = 15.0, uncertainty: Uncertainty | None = None, gain: float = 1.0,
          check_measured: bool = True, friction: FrictionAware | None = None,
          response_from: np.ndarray | None = None) -> LearningUpdate:
    """u_{k+1} = u_0 + Q(u_k − u_0 + L e_k) on (N, n) arrays (see the module docstring); ``feedforward`` is u_0
    (None: ``command``, the first iteration). ``check_measured``: also check the convergence condition on the
    response measured in this play (:func:`measured_response`). ``friction``: solve for the next command on the
    friction-aware model of :mod:`pipeline.rig.learning.friction` (None: the linear step alone).
    ``response_from``: the joints the measured response is estimated from (default ``measured``; with a reference
    IMU as the error signal, ``measured`` is the IMU's view of the joints and the response is still the encoders')."""
    uncertainty = Uncertainty() if uncertainty is None else uncertainty
    if not (math.isfinite(gain) and gain > 0.0):
        raise ConvergenceRefused(f"learning: gain {gain!r} must be a positive number (1 = the model's inverse)")
    ideal, command, measured = (np.asarray(a, dtype=float) for a in (ideal, command, measured))
    base = command if feedforward is None else np.asarray(feedforward, dtype=float)
    responded = measured if response_from is None else np.asarray(response_from, dtype=float)
    response = measured_response(command, responded, period) if check_measured else None
    check = choose_cutoff(learning, plant, period, max_cutoff_hz, uncertainty, joint_names, gain, response)
    error = ideal - measured
    cutoff = check.cutoff_hz

    def step(current: np.ndarray, residual: np.ndarray) -> np.ndarray:
        """u_0 + Q(u − u_0 + L·residual)."""
        learned = shape_trajectory(
            residual, lambda j, f: learning_response(learning, j, f, period, cutoff, gain), period,
            lead_time=1.0 + learning.delay + 20.0 / cutoff,
        )
        return base + shape_trajectory(current - base + learned, lambda j, f: q_filter(f, cutoff).astype(complex),
                                       period, lead_time=1.0 + 20.0 / cutoff)

    solved = None if friction is None else friction_aware_step(ideal, command, measured, period, plant, step,
                                                                friction)
    new = step(command, error) if solved is None else solved.command
    return LearningUpdate(
        command=new,
        error=error,
        check=check,
        update_rms=np.sqrt(np.mean((new - command) ** 2, axis=0)),
        error_rms=np.sqrt(np.mean(error**2, axis=0)),
        friction=solved,
    )
