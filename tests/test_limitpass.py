"""The checker's compiled limit pass (pipeline/programs/limitpass.py, issue 23) against the whole-array numpy
formulation it replaced, written out here as the oracle: the same speed and acceleration to the bit, the same
first violations in row-major order, the same peaks and their first rows."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.programs.limitpass import first_of, limit_pass

PERIOD = 0.002


def _numpy_checks(q: np.ndarray, period: float, low: np.ndarray, high: np.ndarray, allowance: np.ndarray,
                  speed_bound: np.ndarray, acceleration_bound: np.ndarray) -> dict:
    """The checker's checks 3–6 as whole-array numpy operations (main before issue 23 d)."""
    n = q.shape[0]
    speed, acceleration = np.zeros_like(q), np.zeros_like(q)
    sudden = np.zeros((max(n - 1, 0), q.shape[1]), dtype=bool)
    if n >= 2:
        step = np.diff(q, axis=0)
        change = np.diff(step, axis=0)
        sudden = np.abs(step) > allowance
        sudden[1:] &= np.abs(change) > allowance
        if n >= 3:
            np.add(step[1:], step[:-1], out=speed[1:-1])
            speed[1:-1] *= 1.0 / (2.0 * period)
            np.multiply(change, 1.0 / period**2, out=acceleration[1:-1])
        else:
            speed[:] = step[0] / period

    def first_rows(mask: np.ndarray) -> np.ndarray:
        return np.array([int(np.argmax(column)) if column.any() else -1 for column in mask.T])

    return {
        "speed": speed, "acceleration": acceleration,
        "position_row": first_rows((q < low) | (q > high)), "jump_row": first_rows(sudden),
        "speed_row": first_rows(np.abs(speed) > speed_bound),
        "acceleration_row": first_rows(np.abs(acceleration) > acceleration_bound),
        "peak_speed": np.max(np.abs(speed), axis=0), "peak_speed_row": np.argmax(np.abs(speed), axis=0),
        "peak_acceleration": np.max(np.abs(acceleration), axis=0),
        "peak_acceleration_row": np.argmax(np.abs(acceleration), axis=0),
        "q_min": np.min(q, axis=0), "q_max": np.max(q, axis=0),
    }


def _program(rows: int, seed: int) -> np.ndarray:
    """A random walk with a jump, a speed burst, a plateau (equal peaks: the first must win) and an excursion."""
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(scale=2e-3, size=(rows, 6)), axis=0)
    if rows > 40:
        q[rows // 3:, 1] += 0.05  # a teleport of joint 2
        q[rows // 2: rows // 2 + 5, 4] += np.linspace(0.0, 0.04, 5)  # fast on joint 5
        q[10:20, 0] = q[10, 0]  # at rest: repeated zero speeds
        q[rows - 7, 3] = 3.0  # past the position limit
    return q


@pytest.mark.parametrize(("rows", "seed"), [(2, 1), (3, 2), (4, 3), (997, 4), (5000, 5)])
def test_limit_pass_equals_the_numpy_checks_bit_for_bit(rows: int, seed: int) -> None:
    q = _program(rows, seed)
    low, high = np.full(6, -2.5), np.linspace(1.0, 2.8, 6)
    allowance = np.full(6, 0.02)
    speed_bound = np.array([5.0, 1.0, 2.0, 3.0, 2.5, 4.0])
    acceleration_bound = np.array([200.0, 300.0, 100.0, 500.0, 400.0, 250.0])
    expected = _numpy_checks(q, PERIOD, low, high, allowance, speed_bound, acceleration_bound)
    got = limit_pass(q, PERIOD, low, high, allowance, speed_bound, acceleration_bound)
    for name, value in expected.items():
        assert np.array_equal(getattr(got, name), value), name  # bit for bit: the same operations in order
    if rows > 40:  # the program really violates: the comparison is not one of empty masks
        assert (got.jump_row >= 0).any() and (got.speed_row >= 0).any() and (got.position_row >= 0).any()


def test_first_of_is_the_row_major_first_among_the_chosen_joints() -> None:
    rows = np.array([-1, 7, 3, 3, -1, 2])
    assert first_of(rows) == (2, 5)
    assert first_of(rows, np.array([True, True, True, True, True, False])) == (3, 2)  # equal rows: lowest joint
    assert first_of(rows, np.array([True, False, False, False, True, False])) is None
    assert first_of(np.full(6, -1)) is None
