"""Pre-compensation: the joint command that makes the modelled rig follow the ideal trajectory (paper §2.1: the
run is offline, so the command may look ahead).

The rig model of :mod:`pipeline.rig.tracking` is, on its sample grid, H(θ) = e^{−jθm}·I(θ)·G(θ): a shift of
m whole periods, the linear interpolation I(θ) = (1 − α) + α e^{−jθ} of the remaining fraction α of a period,
and the ZOH-discretised lag G(θ). The command is

    C(θ) = e^{+jθm} · [ W(f) / (I(θ) G(θ)) + 1 − W(f) ],

applied to the ideal trajectory in the frequency domain: the whole-period delay is advanced exactly (a pure
time shift never amplifies); the lag and the fractional delay are inverted exactly where W = 1 (f ≤ 2/3 of the
cutoff), not at all where W = 0 (f ≥ cutoff), with a raised-cosine taper between. So H·C = 1 in the band
f ≤ 2/3·cutoff, and |C| = 1 above the cutoff: the command never amplifies content there. Between them |C|
is at most about 1/|G(cutoff)| (:func:`peak_gain`).

The trajectory is extended before the FFT so that the circular convolution sees what the arm does: at rest at
the first sample before the run; after it, the last velocity fading out smoothly (the arm stops, no kink), then
a smooth (raised-cosine) return to the start inside the padding, far from the run.
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy import fft

from pipeline.errors import ParameterError
from pipeline.rig.tracking import TrackingModel

PASSBAND_FRACTION = 2.0 / 3.0
"""The model is inverted exactly up to this fraction of the cutoff."""


def taper(frequency_hz: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """W(f): 1 up to 2/3 of the cutoff, raised-cosine down to 0 at the cutoff, 0 above."""
    f = np.abs(np.asarray(frequency_hz, dtype=float))
    low = PASSBAND_FRACTION * cutoff_hz
    x = np.clip((f - low) / (cutoff_hz - low), 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * x))


def delay_steps(model: TrackingModel, period: float) -> tuple[int, float]:
    """The model's transport delay in periods: (whole periods m, the fraction left, 0 within 1e-9)."""
    steps = model.delay / period
    whole = int(math.floor(steps + 1e-9))
    fraction = steps - whole
    if fraction < 1e-9:
        fraction = 0.0
    return whole, fraction


def discrete_response(model: TrackingModel, joint: int, period: float, theta: np.ndarray) -> tuple[int, np.ndarray]:
    """Whole-period shift m and the frequency response I(θ)·G(θ) of one joint on the sample grid."""
    whole, fraction = delay_steps(model, period)
    z1 = np.exp(-1j * theta)
    interpolation = (1.0 - fraction) + fraction * z1
    return whole, interpolation * _lag(model, joint, period, z1)


def _lag(model: TrackingModel, joint: int, period: float, z1: np.ndarray) -> np.ndarray:
    """G(θ) of one joint's discrete lag (its second-order section) at z⁻¹ = ``z1``."""
    sos = model.lag_sos(joint, period)[0]
    return (sos[0] + sos[1] * z1 + sos[2] * z1 * z1) / (sos[3] + sos[4] * z1 + sos[5] * z1 * z1)


def compensator_response(
    model: TrackingModel, joint: int, frequency_hz: np.ndarray, period: float, cutoff_hz: float
) -> np.ndarray:
    """C(θ) of one joint at ``frequency_hz`` (the command's frequency response relative to the ideal q)."""
    return compensator_responses(model, frequency_hz, period, cutoff_hz, joints=(joint,))[0]


def compensator_responses(model: TrackingModel, frequency_hz: np.ndarray, period: float, cutoff_hz: float,
                          joints: tuple[int, ...] | None = None) -> list[np.ndarray]:
    """:func:`compensator_response` of each of ``joints`` (default: every joint), the parts the joints share
    (e^{−jθ}, the fractional delay's interpolation, the taper, the whole-period advance: the delay is the model's,
    not a joint's) computed once."""
    theta = 2.0 * np.pi * np.asarray(frequency_hz, dtype=float) * period
    whole, fraction = delay_steps(model, period)
    z1 = np.exp(-1j * theta)
    interpolation = (1.0 - fraction) + fraction * z1
    weight = taper(frequency_hz, cutoff_hz)
    inside = weight > 0.0  # the lag's sampling zero sits near Nyquist: never divide where W = 0
    advance = np.exp(1j * theta * whole)
    responses = []
    for joint in range(model.joints) if joints is None else joints:
        partial = interpolation * _lag(model, joint, period, z1)
        inverse = np.zeros_like(partial)
        inverse[inside] = weight[inside] / partial[inside]
        responses.append(advance * (inverse + 1.0 - weight))
    return responses


def peak_gain(model: TrackingModel, period: float, cutoff_hz: float) -> float:
    """Largest |C(f)| over all joints and frequencies up to Nyquist (how much the command can amplify): the largest
    of :func:`joint_peak_gains` (one evaluation serves the prediction and the verdict's warnings)."""
    return float(max(gain for gain, _ in joint_peak_gains(model, period, cutoff_hz)))


def joint_peak_gains(model: TrackingModel, period: float, cutoff_hz: float) -> list[tuple[float, float]]:
    """(largest |C(f)|, the frequency in Hz where it is reached) per joint, up to Nyquist (remembered per model,
    period and cutoff: a run asks twice, and live tuning asks again for every change elsewhere)."""
    try:
        return list(_joint_peak_gains(model, float(period), float(cutoff_hz)))
    except TypeError:  # a model with unhashable fields (lists): not remembered
        return list(_joint_peak_gains.__wrapped__(model, float(period), float(cutoff_hz)))


@functools.lru_cache(maxsize=32)
def _joint_peak_gains(model: TrackingModel, period: float, cutoff_hz: float) -> tuple[tuple[float, float], ...]:
    frequency = np.linspace(0.0, 0.5 / period, 4001)
    out = []
    for response in compensator_responses(model, frequency, period, cutoff_hz):
        gain = np.abs(response)
        k = int(np.argmax(gain))
        out.append((float(gain[k]), float(frequency[k])))
    return tuple(out)


def gain_warnings(what: str, peaks: list[tuple[float, float]], joint_names: tuple[str, ...],
                  limit: float) -> list[str]:
    """One warning per joint whose ``what`` gain (pre-compensation, learning) exceeds ``limit``
    (``thresholds.max_command_gain``), naming the joint and the frequency."""
    return [
        f"joint {j + 1} ({joint_names[j]}): {what} gain {gain:.2f} at {frequency:.1f} Hz is above "
        f"thresholds.max_command_gain {limit:g}: the command there amplifies whatever the rig model gets wrong; "
        "lower rig.precompensation_cutoff or identify the rig"
        for j, (gain, frequency) in enumerate(peaks)
        if gain > limit
    ]


def check_cutoff(cutoff_hz: float, period: float) -> None:
    """The cutoff must lie below the controller's Nyquist frequency."""
    if cutoff_hz >= 0.5 / period:
        raise ParameterError(
            f"rig.precompensation_cutoff: {cutoff_hz:g} Hz is not below the controller Nyquist frequency "
            f"{0.5 / period:g} Hz; lower it"
        )


def precompensate(model: TrackingModel, ideal: np.ndarray, period: float, cutoff_hz: float) -> np.ndarray:
    """The joint command (M, n) that makes ``model`` follow ``ideal`` (M, n) within the band (see the module)."""
    ideal = np.asarray(ideal, dtype=float)
    if ideal.ndim != 2 or ideal.shape[1] != model.joints:
        raise ParameterError(f"rig: trajectory must be (samples, {model.joints}); got shape {ideal.shape}")
    check_cutoff(cutoff_hz, period)
    # padding: long enough for the advance and the inverse's impulse response (≈ a few periods of the lowest
    # frequency it reshapes) to die out before the smooth return
    return shape_trajectory(
        ideal, lambda j, frequency: _remembered_response(model, j, frequency, period, cutoff_hz), period,
        lead_time=1.0 + model.delay + 20.0 / cutoff_hz,
    )


REMEMBERED_BINS = 1 << 17
"""Compensator responses on at most this many frequency bins (runs up to ~8 min at 2 ms) are remembered
(:func:`_remembered_response`): 2 MB per joint at most, for :data:`REMEMBERED_RESPONSES` runs' settings."""
REMEMBERED_RESPONSES = 2
_RESPONSES: dict[tuple[Any, ...], tuple[np.ndarray, list[np.ndarray]]] = {}
_RESPONSES_LOCK = threading.Lock()


def _remembered_response(model: TrackingModel, joint: int, frequency: np.ndarray, period: float,
                         cutoff_hz: float) -> np.ndarray:
    """:func:`compensator_response` (read-only), remembered per model, joint, period, cutoff and frequency bins: a
    run's six joints cost as much as its FFTs, and live tuning keeps the rig and the run length while the washout
    or the CLIK changes. The same array the function gives for those arguments."""
    if frequency.shape[0] > REMEMBERED_BINS:
        return compensator_response(model, joint, frequency, period, cutoff_hz)
    key = (model, float(period), float(cutoff_hz), frequency.shape[0])
    try:
        hash(key)
    except TypeError:  # a model with unhashable fields (lists): not remembered
        return compensator_response(model, joint, frequency, period, cutoff_hz)
    with _RESPONSES_LOCK:  # one thread computes every joint's (compensator_responses), the others wait for it
        kept = _RESPONSES.get(key)
        if kept is None or not np.array_equal(kept[0], frequency):
            responses = compensator_responses(model, frequency, period, cutoff_hz)
            for response in responses:
                response.flags.writeable = False
            if len(_RESPONSES) >= REMEMBERED_RESPONSES:
                _RESPONSES.pop(next(iter(_RESPONSES)))  # the oldest
            kept = _RESPONSES[key] = (np.array(frequency), responses)
    return kept[1][joint]


def shape_trajectory(
    trajectory: np.ndarray,
    response: Callable[[int, np.ndarray], np.ndarray],
    period: float,
    lead_time: float,
) -> np.ndarray:
    """Each joint j of ``trajectory`` (M, n) through the frequency response ``response(j, frequency_hz)``,
    with the extension of the module docstring (at rest before, a smooth stop and return after) so that the
    circular convolution sees what the arm does. ``lead_time`` (s): the padding either side."""
    trajectory = np.asarray(trajectory, dtype=float)
    samples = trajectory.shape[0]
    lead = int(math.ceil(lead_time / period))
    hold = lead
    ramp = int(math.ceil(2.0 / period))
    total = fft.next_fast_len(lead + samples + hold + ramp, real=True)
    ramp = total - lead - samples - hold
    frequency = fft.rfftfreq(total, period)
    shaped_out = np.empty_like(trajectory)
    down = 0.5 * (1.0 + np.cos(np.pi * (np.arange(ramp) + 0.5) / ramp))  # 1 → 0
    # after the run the arm comes smoothly to rest: the last velocity fades out over ``hold`` samples (a
    # raised-cosine velocity, so no kink for the inverse to turn into an acceleration spike)
    span = hold * period
    s = (np.arange(1, hold + 1)) * period
    fade = s / 2.0 + span / (2.0 * np.pi) * np.sin(np.pi * s / span)  # ∫ ½(1 + cos(πu/span)) du

    def shape(j: int) -> None:
        x = trajectory[:, j] - trajectory[0, j]
        velocity = (x[-1] - x[-2]) / period if samples > 1 else 0.0
        stop = x[-1] + velocity * fade
        end = stop[-1]
        extended = np.concatenate([np.zeros(lead), x, stop, end * down])
        shaped = fft.irfft(fft.rfft(extended) * response(j, frequency), n=total)
        shaped_out[:, j] = shaped[lead : lead + samples] + trajectory[0, j]

    joints = range(trajectory.shape[1])
    if samples < SHAPE_THREADED_SAMPLES and len(joints) > 1:
        # each joint on its own (the FFTs and NumPy's ufuncs leave the GIL): the same values as one joint after
        # the other
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=2) as pool:
            list(pool.map(shape, joints))
    else:  # an hour-long run: one joint's run-length temporaries at a time
        for j in joints:
            shape(j)
    return shaped_out


SHAPE_THREADED_SAMPLES = 1_000_000
"""Runs shorter than this are shaped two joints at a time (:func:`shape_trajectory`)."""
