"""rig/learning/align.py against known offsets, for the cases a mutation sample found untested (issue 22).

Oracle: a log made here from a known motion at a known clock offset (not by the pipeline); the estimate must find
that offset whatever the parity of the run's length (sample F: a mutant that shifted the lag axis by one sample
for even-length differences only survived the existing test, whose run has odd-length differences).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.rig.learning.align import estimate_offset

PERIOD = 0.002


def _motion(n: int, seed: int) -> np.ndarray:
    """Six joints, each a sum of three sines of 0.2–4 Hz, 0.01 rad each."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * PERIOD
    q = np.zeros((n, 6))
    for j in range(6):
        for f in rng.uniform(0.2, 4.0, 3):
            q[:, j] += 0.01 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return q


@pytest.mark.parametrize("samples", [2000, 2001])
@pytest.mark.parametrize("true_offset", [0.3137, -0.2061])
def test_the_offset_is_found_for_runs_of_either_parity_and_logs_before_or_after(samples, true_offset) -> None:
    """Log time = run time + offset, the log sampled at 1 kHz over the run and 0.5 s either side: the offset within
    a tenth of a run period, the normalised correlation near 1."""
    q = _motion(samples, seed=samples)
    t = np.arange(samples) * PERIOD
    log_t = np.arange(-0.5, t[-1] + 0.5, 0.001) + true_offset
    log_q = np.column_stack([np.interp(log_t - true_offset, t, q[:, j]) for j in range(6)])
    offset, correlation = estimate_offset(t, q, log_t, log_q, PERIOD)
    assert offset == pytest.approx(true_offset, abs=0.1 * PERIOD)
    assert correlation > 0.99
