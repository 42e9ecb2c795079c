"""The program checker's whole-array limit checks in one compiled pass (issue 23: ~40 numpy passes over an hour's
(1.8 M × 6) program before, 1.5–2 s of one core; this pass: a few tens of ms).

:func:`limit_pass` reads the joint angles ``q`` (M, n) once, row by row, and gives what
:func:`pipeline.programs.checker.check_program` judges (checks 3–6 of its docstring):

* the finite-difference speed and acceleration (arrays, for the torque checks and the messages), with the very
  operations the numpy formulation used, so the values are the same to the bit: the step s_k = q_{k+1} − q_k, the
  speed (s_k + s_{k−1})·(1/2T) and the acceleration (s_k − s_{k−1})·(1/T²) on rows 1 … M−2, zero on the first and
  last row (M = 2: both rows s_0 / T);
* per joint, the first row of each check (−1: never): a position below ``low`` or above ``high``; a jump
  (|s_k| > allowance and, from k = 1, |s_k − s_{k−1}| > allowance); a speed over ``speed_bound``; an acceleration
  over ``acceleration_bound``. The first violation of the program in row-major order (time first, then joint) is
  the smallest (row, joint) among those per-joint rows, so which joints refuse is left to the caller;
* per joint, the peak |speed| and |acceleration| with their first row (ties: the earliest, as ``np.argmax``), and
  the smallest and largest angle.

Comparisons are IEEE (a NaN never passes a bound nor sets a peak); :func:`pipeline.programs.checker.finite_program`
refuses non-finite programs before this runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True, eq=False)
class LimitPass:
    """What :func:`limit_pass` found; per-joint rows are −1 where the check never fails."""

    speed: np.ndarray  # (M, n) rad/s
    acceleration: np.ndarray  # (M, n) rad/s²
    position_row: np.ndarray  # (n,) first row below ``low`` or above ``high``
    jump_row: np.ndarray  # (n,) first row k whose step s_k = q_{k+1} − q_k is a jump
    speed_row: np.ndarray  # (n,) first row over ``speed_bound``
    acceleration_row: np.ndarray  # (n,) first row over ``acceleration_bound``
    peak_speed: np.ndarray  # (n,) max |speed|
    peak_speed_row: np.ndarray  # (n,) its first row
    peak_acceleration: np.ndarray  # (n,) max |acceleration|
    peak_acceleration_row: np.ndarray  # (n,)
    q_min: np.ndarray  # (n,) smallest angle
    q_max: np.ndarray  # (n,) largest angle


@numba.njit(cache=True, nogil=True)
def _limit_kernel(q, period, speed_scale, acceleration_scale, low, high, allowance, speed_bound,  # noqa: ANN001, ANN201
                  acceleration_bound, speed, acceleration, rows, peaks, extremes):
    """One pass over ``q`` (M, n), row by row; fills ``speed`` and ``acceleration`` (M, n), ``rows`` (6, n) int64
    (the first rows of position, jump, speed and acceleration; the rows of the peak speed and acceleration),
    ``peaks`` (2, n) and ``extremes`` (2, n: min, max). The per-joint state lives in local arrays (the outputs
    could alias: the compiler would reload them on every value)."""
    m, n = q.shape
    previous_step = np.zeros(n)
    position_row = np.full(n, -1)
    jump_row = np.full(n, -1)
    speed_row = np.full(n, -1)
    acceleration_row = np.full(n, -1)
    peak_speed_row = np.full(n, -1)
    peak_acceleration_row = np.full(n, -1)
    peak_speed = np.full(n, -1.0)
    peak_acceleration = np.full(n, -1.0)
    lowest = q[0].copy() if m > 0 else np.zeros(n)
    highest = lowest.copy()
    for k in range(m):
        inner = 0 < k < m - 1
        last = k + 1 == m
        for j in range(n):
            x = q[k, j]
            lowest[j] = min(lowest[j], x)
            highest[j] = max(highest[j], x)
            if position_row[j] < 0 and (x < low[j] or x > high[j]):
                position_row[j] = k
            step = 0.0 if last else q[k + 1, j] - x
            before = previous_step[j]
            if not last and jump_row[j] < 0 and abs(step) > allowance[j] and (
                    k == 0 or abs(step - before) > allowance[j]):
                jump_row[j] = k
            if inner:
                speed_value = (step + before) * speed_scale
                acceleration_value = (step - before) * acceleration_scale
            elif m == 2:
                speed_value = (step if k == 0 else before) / period
                acceleration_value = 0.0
            else:
                speed_value = 0.0
                acceleration_value = 0.0
            speed[k, j] = speed_value
            acceleration[k, j] = acceleration_value
            magnitude = abs(speed_value)
            if speed_row[j] < 0 and magnitude > speed_bound[j]:
                speed_row[j] = k
            if magnitude > peak_speed[j]:
                peak_speed[j] = magnitude
                peak_speed_row[j] = k
            magnitude = abs(acceleration_value)
            if acceleration_row[j] < 0 and magnitude > acceleration_bound[j]:
                acceleration_row[j] = k
            if magnitude > peak_acceleration[j]:
                peak_acceleration[j] = magnitude
                peak_acceleration_row[j] = k
            previous_step[j] = step
    rows[0], rows[1], rows[2], rows[3] = position_row, jump_row, speed_row, acceleration_row
    rows[4], rows[5] = peak_speed_row, peak_acceleration_row
    peaks[0], peaks[1] = peak_speed, peak_acceleration
    extremes[0], extremes[1] = lowest, highest


def limit_pass(q: np.ndarray, period: float, low: np.ndarray, high: np.ndarray, allowance: np.ndarray,
               speed_bound: np.ndarray, acceleration_bound: np.ndarray) -> LimitPass:
    """The limit checks of ``q`` (M, n) URDF rad at ``period`` s against per-joint ``low``/``high`` angles, jump
    ``allowance`` (rad per step) and speed / acceleration bounds (see the module docstring)."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    m, n = q.shape
    speed = np.empty_like(q)
    acceleration = np.empty_like(q)
    rows = np.empty((6, n), dtype=np.int64)
    peaks = np.empty((2, n))
    extremes = np.empty((2, n))
    joint_arrays = [np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), (n,)))
                    for a in (low, high, allowance, speed_bound, acceleration_bound)]
    _limit_kernel(q, float(period), 1.0 / (2.0 * period), 1.0 / period**2, *joint_arrays, speed, acceleration,
                  rows, peaks, extremes)
    return LimitPass(speed, acceleration, rows[0], rows[1], rows[2], rows[3], np.maximum(peaks[0], 0.0), rows[4],
                     np.maximum(peaks[1], 0.0), rows[5], extremes[0], extremes[1])


def first_of(joint_rows: np.ndarray, joints: np.ndarray | None = None) -> tuple[int, int] | None:
    """(row, joint) of the earliest per-joint row ≥ 0 (the lowest joint at equal rows), among ``joints`` (a bool
    mask; None: all), or None."""
    best: tuple[int, int] | None = None
    for j, row in enumerate(joint_rows):
        if row >= 0 and (joints is None or joints[j]) and (best is None or row < best[0]):
            best = (int(row), j)
    return best


def warm_up() -> None:
    """Load the kernel from numba's cache (compiling it the first time) on a tiny program: the first kernel a
    process loads also loads numba's own registries (~0.5 s, scipy.linalg among them), which an export does on its
    import thread beside the table parse (:func:`pipeline.programs.checker.import_modules`)."""
    joints = np.ones(6)
    limit_pass(np.zeros((3, 6)), 0.002, -joints, joints, joints, joints, joints)
