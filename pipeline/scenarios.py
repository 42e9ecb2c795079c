"""Railway runs: the on-board specific force and angular rate the sensor must feel.

Frames and units follow DESIGN.md: R is the carbody frame (x forward, y left, z up), SI units,
specific force f = a − g (at rest f = (0, 0, +9.81) m/s²).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

GRAVITY = 9.81
"""Standard gravity used throughout the project, m/s² (pinocchio's default ``model.gravity``)."""


def _frozen(array: np.ndarray | None) -> np.ndarray | None:
    if array is None:
        return None
    out = np.ascontiguousarray(array, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Scenario:
    """A uniformly sampled railway run.

    Attributes:
        name: short identifier (``braking``, ``traction``, a CSV file stem, ...).
        t: (N,) time, s, uniform spacing.
        specific_force: (N, 3) specific force in R, m/s².
        angular_rate: (N, 3) angular rate of the carbody in R, rad/s.
        speed: (N,) forward speed, m/s, or None (display only).
        attitude: (N, 3) carbody roll φ, pitch θ, yaw ψ in rad with R_R^A = Rz(ψ) Ry(θ) Rx(φ), as the track
            defines it (truth for consistency checks), or None.
        description: one line for humans.
        info: the values used to make the run and where they come from (JSON-serialisable).
    """

    name: str
    t: np.ndarray
    specific_force: np.ndarray
    angular_rate: np.ndarray
    speed: np.ndarray | None = None
    attitude: np.ndarray | None = None
    description: str = ""
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("t", "specific_force", "angular_rate", "speed", "attitude"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        n = self.t.shape[0]
        if self.t.ndim != 1 or n < 2:
            raise ValueError("Scenario.t must be 1-D with at least 2 samples")
        for name in ("specific_force", "angular_rate", "attitude"):
            value = getattr(self, name)
            if value is not None and value.shape != (n, 3):
                raise ValueError(f"Scenario.{name} must have shape ({n}, 3), got {value.shape}")
        if self.speed is not None and self.speed.shape != (n,):
            raise ValueError(f"Scenario.speed must have shape ({n},), got {self.speed.shape}")

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return float((self.t[-1] - self.t[0]) / (self.n - 1))

    @property
    def sample_rate(self) -> float:
        """Sample rate, Hz."""
        return 1.0 / self.dt

    @property
    def duration(self) -> float:
        """t[-1] − t[0], s."""
        return float(self.t[-1] - self.t[0])

    def digest(self) -> str:
        """SHA-256 of the time base and both signals (identifies the input in exported sessions)."""
        h = hashlib.sha256()
        for array in (self.t, self.specific_force, self.angular_rate):
            h.update(np.ascontiguousarray(array, dtype="<f8").tobytes())
        return h.hexdigest()
