"""Frequency responses H(j2πf) of the accel-mode washout blocks, evaluated on a grid of frequencies directly
from their formulas (DESIGN.md "Washout", paper section 2.2, Fig. 2), without building python-control transfer
functions.

The transfer functions of :mod:`pipeline.washout.filters` and :mod:`pipeline.washout.modes` (``filter_tf``,
``drift_tf``, ``translation_highpass_tf``) are the definition and the tests' oracle; building python-control's
objects for the Bode plots' eight curves cost 51–64 ms per washout set on the loaded 2-core machine, the formulas
0.27 ms (``bench/bench_bode.py``; issue 19 item 2: the Bode's budget is 100 ms). This module evaluates the same
rational functions at s = j2πf (``tests/test_bode_fast.py`` checks them against the transfer functions to 1e-8):
the prototypes of the table in :mod:`pipeline.washout.filters` (orders 1–3, high- and low-pass), and the drift
compensator HPd(s) = s²/(s² + 2ζ_d ω_d s + ω_d²) (paper eq. 2).
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.washout.filters import FilterKind, FilterParams
from pipeline.washout.modes import AccelWashoutParams, Axis


def laplace_points(frequency_hz: np.ndarray) -> np.ndarray:
    """s = j2πf for frequencies in Hz."""
    return 2j * np.pi * np.asarray(frequency_hz, dtype=float)


def _sections(order: int, cutoff_hz: float, damping: float, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s + ω or 1, s² + 2ζωs + ω² or 1): the first- and second-order denominators of an order-1, 2 or 3 block."""
    omega = 2.0 * math.pi * cutoff_hz
    first = s + omega if order in (1, 3) else np.ones_like(s)
    second = s * s + 2.0 * damping * omega * s + omega**2 if order in (2, 3) else np.ones_like(s)
    return first, second


def filter_response(p: FilterParams, kind: FilterKind, s: np.ndarray) -> np.ndarray:
    """K·HP(s) or K·LP(s) of the block ``p`` at the points ``s`` (the table above; ``filter_tf``'s function)."""
    if kind not in ("highpass", "lowpass"):
        raise ValueError(f"kind must be 'highpass' or 'lowpass', got {kind!r}")
    omega = 2.0 * math.pi * p.cutoff_hz
    first, second = _sections(p.order, p.cutoff_hz, p.damping, s)
    top = s if kind == "highpass" else omega
    numerator = {1: top, 2: top * top, 3: top**3}[p.order]
    return p.gain * numerator / (first * second)


def drift_response(params: AccelWashoutParams, s: np.ndarray) -> np.ndarray:
    """HPd(s) = s²/(s² + 2ζ_d ω_d s + ω_d²) (``drift_tf``'s function)."""
    omega = 2.0 * math.pi * params.drift_cutoff_hz
    return s * s / (s * s + 2.0 * params.drift_damping * omega * s + omega**2)


def translation_highpass_response(params: AccelWashoutParams, axis: Axis, s: np.ndarray) -> np.ndarray:
    """K·HP(s) of the translation channel ``axis``, with the complementary split's roll-off zero where
    ``translation_highpass_tf`` adds it: (K·sⁿ + c·sⁿ⁻¹)/den(s), c the sum of the s^(N−1) coefficients of the
    (monic) block and drift denominators (2ζω, or ω + 2ζω at order 3, plus 2ζ_d ω_d), so that 1 − K·HP·HPd falls
    as 1/f² (``tilt_rolloff`` 2)."""
    if axis not in ("x", "y", "z"):
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
    block: FilterParams = getattr(params, f"translation_{axis}")
    base = filter_response(block, "highpass", s)
    if axis == "z" or params.split != "complementary" or params.tilt_rolloff == 1 or block.order < 2:
        return base
    if block.gain == 0:  # no translation on this axis: nothing to roll off
        return base
    omega = 2.0 * math.pi * block.cutoff_hz
    drift_omega = 2.0 * math.pi * params.drift_cutoff_hz
    lead = 2.0 * block.damping * omega + (omega if block.order == 3 else 0.0) + 2.0 * params.drift_damping * drift_omega
    first, second = _sections(block.order, block.cutoff_hz, block.damping, s)
    return base + lead * s ** (block.order - 1) / (first * second)
