"""Track geometry and exact carbody kinematics for the synthetic railway runs.

Track (all functions of the distance s along the track, m):

* horizontal curvature κ(s), 1/m, piecewise linear: straights (κ = 0), clothoid transitions (κ linear in s) and
  circular arcs (κ = ±1/R; κ > 0 is a LEFT curve). Track heading ψ_t(s) = ∫ κ ds, so ψ̇_t = v·κ.
* cant h(s), m, signed like κ and ramped linearly with the clothoid; the cant angle rolls the carbody INTO the
  curve: φ_t = −asin(h / b), b the distance between the rail running circles (1.5 m for 1435 mm gauge).
* gradient angle θ_t(s), rad, piecewise linear (vertical transition curves of constant radius). Ry(θ) positive is
  nose DOWN, so uphill is θ_t < 0; for a gradient i (positive uphill, m/m) θ_t = −atan(i).

Carbody reference point p(t) = c(s(t)) + y·n_h(ψ_t) + z·e_z, c the track centreline, y and z small lateral and
vertical vibration displacements (n_h = (−sin ψ_t, cos ψ_t, 0) the horizontal left normal). Its acceleration is

    c̈ = a·T + v²·(θ_t'·∂T/∂θ + κ·∂T/∂ψ),   T = (cos θ cos ψ, cos θ sin ψ, −sin θ)  (the x axis of Rz(ψ)Ry(θ))
    p̈ = c̈ + ÿ·n_h − 2ẏ·ψ̇_t·u_h − y·(ψ̈_t·u_h + ψ̇_t²·n_h) + z̈·e_z,   u_h = (cos ψ_t, sin ψ_t, 0),
    ψ̇_t = v·κ,  ψ̈_t = a·κ + v²·κ'

with v = ṡ, a = s̈. Carbody attitude φ = φ_t + φ_v, θ = θ_t + θ_v, ψ = ψ_t + ψ_v (vibration angles added),
R = Rz(ψ) Ry(θ) Rx(φ), and

    specific force  f^R = Rᵀ (p̈ − g^A),   g^A = (0, 0, −g)
    angular rate    ω^R = E(φ, θ) · (φ̇, θ̇, ψ̇),

    E(φ, θ) = | 1    0        −sin θ       |
              | 0    cos φ    sin φ cos θ  |
              | 0   −sin φ    cos φ cos θ  |

E follows from ω^R = Rxᵀ Ryᵀ (0, 0, ψ̇) + Rxᵀ (0, θ̇, 0) + (φ̇, 0, 0) (body rates of a Z-Y-X Euler sequence).
Everything is evaluated in closed form (no numerical differentiation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.scenario.carbody_kernel import carbody_kernel

RAIL_SPACING = 1.5
"""Distance between the rail running circles for 1435 mm standard gauge, m (EN 13803 uses 1500 mm to convert
cant in mm to an angle)."""


class PiecewiseLinear:
    """y(x) linear between knots, constant outside; exact slope and exact integral ∫_{x0}^{x} y dx."""

    def __init__(self, knots: np.ndarray, values: np.ndarray) -> None:
        self.knots = np.asarray(knots, dtype=float)
        self.values = np.asarray(values, dtype=float)
        if self.knots.shape == (1,) and self.values.shape == (1,):  # a constant: give it one segment
            self.knots = np.array([self.knots[0], self.knots[0] + 1.0])
            self.values = np.array([self.values[0], self.values[0]])
        if self.knots.ndim != 1 or self.knots.shape != self.values.shape or np.any(np.diff(self.knots) < 0):
            raise ValueError("PiecewiseLinear needs matching 1-D knots (non-decreasing) and values")
        widths = np.diff(self.knots)
        rises = np.diff(self.values)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.slopes = np.where(widths > 0, rises / np.where(widths > 0, widths, 1.0), 0.0)
        areas = 0.5 * (self.values[:-1] + self.values[1:]) * widths
        self.cumulative = np.concatenate([[0.0], np.cumsum(areas)])

    def _segment(self, x: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.knots, x, side="right") - 1, 0, len(self.knots) - 2)

    def value(self, x: np.ndarray) -> np.ndarray:
        """y(x)."""
        return np.interp(x, self.knots, self.values)

    def slope(self, x: np.ndarray) -> np.ndarray:
        """dy/dx (0 outside the knots)."""
        i = self._segment(x)
        inside = (x >= self.knots[0]) & (x <= self.knots[-1])
        return np.where(inside, self.slopes[i], 0.0)

    def integral(self, x: np.ndarray) -> np.ndarray:
        """∫ y dx from the first knot to x (exact: quadratic inside each segment, linear outside)."""
        x = np.asarray(x, dtype=float)
        before = x < self.knots[0]
        after = x > self.knots[-1]
        xc = np.clip(x, self.knots[0], self.knots[-1])
        i = self._segment(xc)
        d = xc - self.knots[i]
        out = self.cumulative[i] + self.values[i] * d + 0.5 * self.slopes[i] * d * d
        out = np.where(before, self.values[0] * (x - self.knots[0]), out)
        return np.where(after, self.cumulative[-1] + self.values[-1] * (x - self.knots[-1]), out)


@dataclass(frozen=True)
class Curve:
    """A curve: clothoid in, circular arc, clothoid out. ``radius`` > 0 is a left curve, < 0 a right curve."""

    radius: float
    arc_length: float
    transition_length: float
    cant: float  # m (applied cant, magnitude)


@dataclass(frozen=True)
class Straight:
    length: float


@dataclass(frozen=True)
class GradeChange:
    """At distance ``at`` the gradient changes to ``gradient`` (m/m, positive uphill) over a vertical curve of
    radius ``vertical_radius`` (transition length = radius·|Δθ|)."""

    at: float
    gradient: float
    vertical_radius: float = 10000.0


class Track:
    """Curvature κ(s), cant angle φ_t(s) and gradient angle θ_t(s) of a track, with exact derivatives."""

    def __init__(self, elements: list[Curve | Straight], grades: list[GradeChange],
                 rail_spacing: float = RAIL_SPACING, initial_gradient: float = 0.0) -> None:
        s = 0.0
        knots = [0.0]
        curvature = [0.0]
        cant = [0.0]
        for element in elements:
            if isinstance(element, Straight):
                s += element.length
                knots.append(s)
                curvature.append(0.0)
                cant.append(0.0)
                continue
            k = 1.0 / element.radius
            h = float(np.copysign(element.cant, element.radius))
            for length, kappa, height in ((element.transition_length, k, h), (element.arc_length, k, h),
                                          (element.transition_length, 0.0, 0.0)):
                s += length
                knots.append(s)
                curvature.append(kappa)
                cant.append(height)
        self.length = s
        self.curvature = PiecewiseLinear(np.array(knots), np.array(curvature))
        self.cant = PiecewiseLinear(np.array(knots), np.array(cant))
        self.rail_spacing = rail_spacing
        g_knots = [0.0]
        g_values = [float(-np.arctan(initial_gradient))]
        for change in grades:
            theta_new = -np.arctan(change.gradient)
            length = change.vertical_radius * abs(theta_new - g_values[-1])
            start = max(change.at, g_knots[-1])
            g_knots += [start, start + length]
            g_values += [g_values[-1], theta_new]
        self.pitch = PiecewiseLinear(np.array(g_knots), np.array(g_values))

    def heading(self, s: np.ndarray) -> np.ndarray:
        """ψ_t(s) = ∫ κ ds, rad."""
        return self.curvature.integral(s)

    def roll(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cant angle φ_t(s) = −asin(h/b) and dφ_t/ds = −h'/(b·√(1 − (h/b)²))."""
        ratio = self.cant.value(s) / self.rail_spacing
        slope = self.cant.slope(s) / self.rail_spacing
        return -np.arcsin(ratio), -slope / np.sqrt(1.0 - ratio * ratio)


@dataclass
class MotionBlock:
    """Longitudinal motion and vibration on one block of samples (all arrays of equal length)."""

    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    lateral: tuple[np.ndarray, np.ndarray, np.ndarray]  # y, ẏ, ÿ (m, m/s, m/s²)
    vertical: tuple[np.ndarray, np.ndarray, np.ndarray]  # z, ż, z̈
    roll: tuple[np.ndarray, np.ndarray]  # φ_v, φ̇_v
    pitch: tuple[np.ndarray, np.ndarray]  # θ_v, θ̇_v
    yaw: tuple[np.ndarray, np.ndarray]  # ψ_v, ψ̇_v


def carbody_kinematics(track: Track, block: MotionBlock, gravity: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Specific force (N,3), angular rate (N,3) and attitude (N,3) of the carbody for one block (exact)."""
    s, v, a = block.s, block.v, block.a
    kappa = track.curvature.value(s)
    d_kappa = track.curvature.slope(s)
    psi_t = track.heading(s)
    theta_t = track.pitch.value(s)
    d_theta_t = track.pitch.slope(s)
    phi_t, d_phi_t = track.roll(s)

    # the transcendental functions on whole arrays here (NumPy's), the arithmetic in one compiled pass (the same
    # operations in the same order as the NumPy expressions they replace: pipeline/scenario/carbody_kernel.py)
    phi = phi_t + block.roll[0]
    theta = theta_t + block.pitch[0]
    psi = psi_t + block.yaw[0]
    n = len(s)
    specific_force = np.empty((n, 3))
    angular_rate = np.empty((n, 3))
    y, dy, ddy = block.lateral
    columns = [v, a, kappa, d_kappa, d_theta_t, d_phi_t, np.cos(theta_t), np.sin(theta_t), np.cos(psi_t),
               np.sin(psi_t), y, dy, ddy, block.vertical[2], block.roll[1], block.pitch[1], block.yaw[1],
               np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)]
    carbody_kernel(*(np.ascontiguousarray(np.broadcast_to(c, (n,)), dtype=np.float64) for c in columns),
                   float(gravity), specific_force, angular_rate)
    attitude = np.column_stack([phi, theta, psi])
    return specific_force, angular_rate, attitude
