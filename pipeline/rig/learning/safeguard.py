"""A step-size safeguard of the rig loop: a joint that got worse goes halfway back instead of learning on.

Measured on the digital twin (issue 18, SMART SiX traction gyro 60 s, harder twin): the friction-aware step still
lets a joint fall into a stick–slip limit cycle that the learned command feeds (joint 5 at an ideal speed of
≈ −1.5 mrad/s: ~8 Hz slips; its share of wy went 12.7 → 15.4 → 26.8 % over three updates, wy 19.4 → 38.8 % by the
fifth play). Where a joint's error after an update is larger than before it, the update made that joint worse,
whatever the model says; the next command of that joint is then the midpoint of the two last commands (a
backtracking line search along the last update, per joint), not a new learning step. Measured with a scratch
version that kept the best command so far: wy 19.4 → 18.4 → 14.9 → 13.9 → 12.9 % on the same case.

**Off by default** (``iterate(safeguard=True)``, ``workbench iterate --step-back``): in the full bench
(``bench/rig_loop.py --iterations 5``, 60-s runs) it helped SMART SiX traction gyro (wy 12.4 % at the fifth play
against 38.8 %) but broke the robustness case, UR10 traction accel with the friction doubled after identify: fy
2.60 → 1.84 → 3.46 → 6.21 % over plays 2–5 against 2.62 → 1.85 → 1.53 → 1.56 % without it (the midpoint of two
commands is not between their results when the joints stick and slip), and UR10 braking gyro ended at wy 4.59 %
against 4.03 %.

The measure of "worse" is a growth of more than :data:`WORSE_RATIO` of the RMS of the joint's speed error (the
joint error differenced): it is what the gyro sees directly, and the reversal spikes of stick–slip show in it
before they show in the angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WORSE_RATIO = 1.10
"""A joint is worse when its speed error grew by more than this factor (10 %): on SMART SiX braking gyro, joints
whose error rose by 1–7 % were still on their way down (stepping them back cost wy 3.58 % against 2.98 % after five
updates), while the limit cycle of traction grew a joint's error by 13–55 % per update."""


@dataclass(frozen=True, eq=False)
class StepBack:
    """The command after the safeguard and which joints went back."""

    command: np.ndarray  # (N, n) rad
    joints: tuple[int, ...]  # 0-based joints that went halfway back
    speed_error_rms: np.ndarray  # (n,) rad/s, this play
    previous_speed_error_rms: np.ndarray  # (n,) rad/s, the play before


def speed_error_rms(ideal: np.ndarray, measured: np.ndarray, period: float) -> np.ndarray:
    """RMS over time of d(ideal − measured)/dt per joint (rad/s), central differences."""
    return np.sqrt(np.mean(np.gradient(np.asarray(ideal) - np.asarray(measured), period, axis=0) ** 2, axis=0))


def step_back(ideal: np.ndarray, played: np.ndarray, measured: np.ndarray, previous_command: np.ndarray,
              previous_measured: np.ndarray, candidate: np.ndarray, period: float) -> StepBack:
    """``candidate`` (the learned next command) with every joint whose speed error grew from the previous play
    (``previous_command`` played, ``previous_measured`` measured) to this one (``played``, ``measured``) replaced
    by the midpoint of ``previous_command`` and ``played`` (grew: by more than :data:`WORSE_RATIO`)."""
    now = speed_error_rms(ideal, measured, period)
    before = speed_error_rms(ideal, previous_measured, period)
    worse = np.flatnonzero(now > WORSE_RATIO * before)
    command = np.array(candidate, dtype=float, copy=True)
    for j in worse:
        command[:, j] = 0.5 * (np.asarray(previous_command)[:, j] + np.asarray(played)[:, j])
    return StepBack(command, tuple(int(j) for j in worse), now, before)
