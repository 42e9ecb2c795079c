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

from pipeline.arrays import readonly_view
from pipeline.scenario.speed_kernel import ACCELERATE, BRAKE, CRUISE, DWELL, speed_kernel
from pipeline.scenario.vibration_kernel import ANCHOR_SAMPLES, evaluate_channels

GRAVITY = 9.81
"""Standard gravity used throughout the project, m/s² (pinocchio's default ``model.gravity``)."""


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
            value = getattr(self, name)
            object.__setattr__(self, name, None if value is None else readonly_view(value))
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
            for start in range(0, array.shape[0], 65_536):  # the same bytes, in blocks: no full-length copy
                h.update(np.ascontiguousarray(array[start : start + 65_536], dtype="<f8").data)
        return h.hexdigest()


# ----------------------------------------------------------------------------------------------------------------
# Synthetic railway runs
# ----------------------------------------------------------------------------------------------------------------

import math  # noqa: E402
from collections.abc import Callable  # noqa: E402
from fractions import Fraction  # noqa: E402

from scipy import interpolate, signal  # noqa: E402

from pipeline.errors import InputError  # noqa: E402
from pipeline.scenario.track import (  # noqa: E402
    RAIL_SPACING,
    Curve,
    GradeChange,
    MotionBlock,
    PiecewiseLinear,
    Straight,
    Track,
    carbody_kinematics,
)

KMH = 1.0 / 3.6
"""km/h → m/s."""

DYNAMICS_STEP = 0.01
"""Step of the longitudinal-dynamics integration, s (100 Hz: WSP cycles are ≤ 3 Hz). The speed samples are then
interpolated by a C² cubic spline whose derivatives (acceleration, jerk) and integral (distance) are exact, so
s, v, a, jerk are mutually consistent at any output rate."""

BLOCK_SAMPLES = 1 << 18
"""Samples evaluated per block (bounds memory for the one-hour run)."""

THREADED_SAMPLES = (20_000, 1_000_000)
"""Runs of this many output samples, from the first up to the second, are generated on two threads (each block in
two halves: :func:`_build_run`) and resampled on two (the four channels: :func:`resample`), with the same values.
A longer run (an hour at 1 kHz) stays on one thread: the worker threads' malloc arenas would keep ~0.1 GB of freed
temporaries beside its arrays (measured: the hour's peak RSS 1.43 → 1.48 GiB with threaded generation)."""

MIN_PHYSICAL_RATE = 200.0
"""Below this output rate a physical run is generated at 1 kHz and resampled (anti-aliased)."""

REFERENCE_SPEED = 200.0 * KMH
"""Speed at which the speed-proportional vibration amplitudes are specified, m/s."""

VEHICLE = {
    "rail_spacing_m": {"value": RAIL_SPACING, "source": "EN 13803: cant in mm over 1500 mm for 1435 mm gauge"},
    "davis_resistance": {
        "value": {"A_m_s2": 0.010, "B_per_s": 2.0e-4, "C_per_m": 1.6e-5},
        "source": "plausible engineering choice for a high-speed EMU: r(v) = A + B·v + C·v², "
        "≈ 0.07 m/s² at 200 km/h (≈ 30 kN for 400 t)",
    },
    "jerk_limit_m_s3": {"value": 0.8, "source": "plausible passenger-comfort limit on traction/brake force changes"},
    "rotating_mass_factor": {"value": 1.0, "source": "not modelled (kinematics only)"},
}

_DAVIS = VEHICLE["davis_resistance"]["value"]
_JERK_LIMIT = VEHICLE["jerk_limit_m_s3"]["value"]


@dataclass(frozen=True)
class Traction:
    """Tractive-effort curve per unit mass: a_te(v) = min(max_acceleration, power_to_mass / v) (applied by
    ``speed_kernel._effort``; the running resistance A + B·v + C·v² of VEHICLE by ``speed_kernel._resistance``)."""

    max_acceleration: float = 0.6  # m/s²
    power_to_mass: float = 24.0  # W/kg


@dataclass(frozen=True)
class Adhesion:
    """Available adhesion μ(s) along the track and the wheel-slide / anti-slip protection (WSP) behaviour.

    When the demanded force per unit mass |u| exceeds μ·g, the WSP cycles slip and re-adhesion: the mean
    transmitted force is μ·g·(1 − utilisation_loss) and it oscillates by
    amplitude·(sin φ + 0.3 sin 2φ) with φ̇ = 2π·f(t), f wandering in [1, 3] Hz.
    """

    mu: PiecewiseLinear
    utilisation_loss: float = 0.1
    amplitude: float = 0.2  # m/s²
    blend: float = 0.05  # m/s² of excess demand over which the WSP fades in


@dataclass(frozen=True)
class Phase:
    """One step of a driving plan.

    kind: ``dwell`` (at rest for ``duration``), ``accelerate`` (full traction to ``speed``), ``cruise`` (hold
    ``speed`` for ``duration``), ``brake`` (target deceleration ``deceleration`` until standstill; the brake
    controller compensates grade and resistance, so with full adhesion a = −deceleration and the accelerometer
    reads f_x = −deceleration − g·sin θ).
    """

    kind: str
    speed: float = 0.0
    duration: float = 0.0
    deceleration: float = 0.7


def _simulate_speed(track: Track, adhesion: Adhesion, traction: Traction, plan: list[Phase], duration: float,
                    start_speed: float, rng: np.random.Generator, gravity: float = GRAVITY
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the longitudinal dynamics on a DYNAMICS_STEP grid.

    a = u − r(v) + g·sin θ_t(s): u the traction (+) or brake (−) force per unit mass after jerk limiting and the
    adhesion/WSP limit, r the running resistance, g·sin θ_t the grade term (downhill θ_t > 0 accelerates).
    The accelerometer then reads f_x ≈ a − g·sin θ = u − r(v). Returns (t, v) samples.
    """
    h = DYNAMICS_STEP
    steps = int(math.ceil(duration / h)) + 4
    # lookup tables on a 1 m grid (linear interpolation inside the kernel)
    s_max = track.length + 200.0 + REFERENCE_SPEED * duration
    s_grid = np.arange(0.0, min(s_max, 2.0e6) + 2.0)
    grade_table = gravity * np.sin(track.pitch.value(s_grid))
    mu_table = adhesion.mu.value(s_grid) * gravity
    last = len(s_grid) - 2
    f_mid = float(rng.uniform(1.5, 2.2))
    wander_period = float(rng.uniform(4.0, 8.0))
    wander_phase = float(rng.uniform(0, 2 * math.pi))
    wsp_phase = float(rng.uniform(0, 2 * math.pi))
    # compiled: the same step statement for statement (pipeline/scenario/speed_kernel.py); kinds other than the
    # four known ones take the brake branch without its standstill stop, as the Python loop did
    codes = {"dwell": DWELL, "accelerate": ACCELERATE, "cruise": CRUISE, "brake": BRAKE}
    speeds = speed_kernel(
        steps, h, float(start_speed), np.ascontiguousarray(grade_table, dtype=np.float64),
        np.ascontiguousarray(mu_table, dtype=np.float64), last,
        np.array([codes.get(phase.kind, BRAKE + 1) for phase in plan], dtype=np.int64),
        np.array([phase.speed for phase in plan], dtype=np.float64),
        np.array([phase.duration for phase in plan], dtype=np.float64),
        np.array([phase.deceleration for phase in plan], dtype=np.float64),
        np.array([_DAVIS["A_m_s2"], _DAVIS["B_per_s"], _DAVIS["C_per_m"]], dtype=np.float64), float(_JERK_LIMIT),
        float(traction.max_acceleration), float(traction.power_to_mass), float(adhesion.utilisation_loss),
        float(adhesion.amplitude), float(adhesion.blend), f_mid, wander_period, wander_phase, wsp_phase,
    )
    return np.arange(steps) * h, speeds


@dataclass(frozen=True)
class Vibration:
    """Carbody vibration: temporal modes (natural frequencies, amplitude ∝ v/REFERENCE_SPEED) and spatial track
    irregularities (wavelength λ, felt at frequency v/λ). Each channel is a sum of A·sin(·) terms, so every
    derivative is exact.

    Channels: lateral y, vertical z (m), roll, pitch, yaw (rad). For a temporal term x = e(t)·A sin(ω t + ϕ),
    e = v/v_ref: ẋ = ė m + e ṁ, ẍ = ë m + 2 ė ṁ + e m̈ with ė = a/v_ref, ë = jerk/v_ref.
    For a spatial term x = A sin(k s + ϕ): ẋ = A k cos(·) v, ẍ = −A k² sin(·) v² + A k cos(·) a.
    """

    temporal: dict[str, np.ndarray]  # channel → (K, 3) rows (amplitude, ω rad/s, phase)
    spatial: dict[str, np.ndarray]  # channel → (K, 3) rows (amplitude, k rad/m, phase)

    CHANNELS = ("lateral", "vertical", "roll", "pitch", "yaw")

    @staticmethod
    def none() -> Vibration:
        empty = np.zeros((0, 3))
        return Vibration({c: empty for c in Vibration.CHANNELS}, {c: empty for c in Vibration.CHANNELS})

    @staticmethod
    def railway(rng: np.random.Generator, irregularity_components: int = 10) -> Vibration:
        """Seeded random vibration with the amplitudes of VIBRATION_SPEC."""
        temporal: dict[str, np.ndarray] = {}
        spatial: dict[str, np.ndarray] = {}
        for channel in Vibration.CHANNELS:
            rows = []
            for f_low, f_high, amplitude in VIBRATION_SPEC["temporal"][channel]:
                rows.append((amplitude * rng.uniform(0.6, 1.0), 2 * math.pi * rng.uniform(f_low, f_high),
                             rng.uniform(0, 2 * math.pi)))
            temporal[channel] = np.array(rows).reshape(-1, 3)
            coefficient, exponent = VIBRATION_SPEC["spatial"][channel]
            wavelengths = np.exp(rng.uniform(np.log(2.0), np.log(60.0), irregularity_components))
            amplitudes = coefficient * (wavelengths / 25.0) ** exponent * rng.uniform(0.5, 1.0, wavelengths.size)
            spatial[channel] = np.column_stack([amplitudes, 2 * np.pi / wavelengths,
                                                rng.uniform(0, 2 * np.pi, wavelengths.size)])
        return Vibration(temporal, spatial)

    def evaluate(self, t: np.ndarray, s: np.ndarray, v: np.ndarray, a: np.ndarray, jerk: np.ndarray
                 ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Value, first and second time derivative of each channel."""
        e, de, dde = v / REFERENCE_SPEED, a / REFERENCE_SPEED, jerk / REFERENCE_SPEED
        # compiled: one pass over the samples per channel, the same sums in the same order (channels in two threads)
        rows = [(self.temporal[channel], self.spatial[channel]) for channel in self.CHANNELS]
        return dict(zip(self.CHANNELS, evaluate_channels(rows, t, s, v, a, e, de, dde), strict=True))


VIBRATION_SPEC: dict[str, Any] = {
    "temporal": {  # (f_low Hz, f_high Hz, amplitude at 200 km/h) per mode
        "lateral": [(0.6, 0.9, 4e-3), (3.0, 5.0, 2e-4)],  # carbody lateral; bogie lateral (hunting-like)
        "vertical": [(0.9, 1.2, 4e-3), (6.0, 9.0, 5e-5)],  # carbody bounce; bogie/track
        "roll": [(0.5, 0.8, 3e-3)],  # carbody roll
        "pitch": [(1.2, 1.6, 1e-3)],  # carbody pitch
        "yaw": [(0.9, 1.3, 8e-4), (3.5, 5.0, 5e-5)],  # carbody yaw; bogie yaw
    },
    "spatial": {  # (amplitude at λ = 25 m, exponent) for A(λ) = A25·(λ/25 m)^exponent, λ in [2, 60] m
        "lateral": (2.5e-4, 1.5),
        "vertical": (3e-4, 1.5),
        "roll": (4e-4, 1.0),
        "pitch": (2e-4, 1.0),
        "yaw": (2e-4, 1.0),
    },
    "source": "plausible engineering choices: carbody modes 0.5–2 Hz and bogie content 3–9 Hz with amplitudes of a "
    "few mm / mrad (typical secondary-suspension frequencies); irregularity wavelengths 2–60 m spanning the EN 13848 "
    "D1 (3–25 m) and D2 (25–70 m) bands, amplitude ∝ λ^1.5 (displacement) — felt at v/λ, i.e. up to ~28 Hz at "
    "200 km/h. Not a measured spectrum.",
}


def _sample_grid(duration: float, sample_rate: float) -> np.ndarray:
    n = int(math.floor(duration * sample_rate + 1e-9)) + 1
    return np.arange(n) / sample_rate


def _build_run(name: str, track: Track, t_dyn: np.ndarray, v_dyn: np.ndarray, vibration: Vibration,
               duration: float, sample_rate: float, description: str, info: dict[str, Any]) -> Scenario:
    """Evaluate the exact kinematics block by block on the output grid."""
    speed_spline = interpolate.CubicSpline(t_dyn, v_dyn, bc_type="natural")
    acceleration_spline = speed_spline.derivative(1)
    jerk_spline = speed_spline.derivative(2)
    distance_spline = speed_spline.antiderivative(1)
    t = _sample_grid(duration, sample_rate)
    n = t.size
    specific_force = np.empty((n, 3))
    angular_rate = np.empty((n, 3))
    attitude = np.empty((n, 3))
    speed = np.empty(n)

    def evaluate(rows: slice) -> None:
        tb = t[rows]
        s, v, a, jerk = distance_spline(tb), speed_spline(tb), acceleration_spline(tb), jerk_spline(tb)
        vib = vibration.evaluate(tb, s, v, a, jerk)
        block = MotionBlock(s=s, v=v, a=a, lateral=vib["lateral"], vertical=vib["vertical"],
                            roll=vib["roll"][:2], pitch=vib["pitch"][:2], yaw=vib["yaw"][:2])
        f_block, w_block, att_block = carbody_kinematics(track, block, GRAVITY)
        specific_force[rows] = f_block
        angular_rate[rows] = w_block
        attitude[rows] = att_block
        speed[rows] = v

    # a run of THREADED_SAMPLES: each block in two halves on two threads (the splines, the vibration kernel, NumPy's
    # trigonometry and the carbody kernel release the GIL), split at a multiple of the vibration's anchor spacing so
    # that every sample is anchored and rotated as in one pass over the block: the same values
    blocks = [slice(start, min(n, start + BLOCK_SAMPLES)) for start in range(0, n, BLOCK_SAMPLES)]
    if THREADED_SAMPLES[0] <= n < THREADED_SAMPLES[1]:
        from concurrent.futures import ThreadPoolExecutor

        middles = [block.start + (block.stop - block.start) // 2 // ANCHOR_SAMPLES * ANCHOR_SAMPLES for block in blocks]
        halves = [half for block, middle in zip(blocks, middles, strict=True)
                  for half in (slice(block.start, middle), slice(middle, block.stop))]
        with ThreadPoolExecutor(max_workers=2) as pool:
            list(pool.map(evaluate, halves))
    else:  # one block at a time, on this thread
        for block in blocks:
            evaluate(block)
    info = dict(info)
    info.setdefault("sample_rate_hz", sample_rate)
    return Scenario(name=name, t=t, specific_force=specific_force, angular_rate=angular_rate, speed=speed,
                    attitude=attitude, description=description, info=info)


def _equilibrium_cant(speed: float, radius: float) -> float:
    """Equilibrium cant h_eq = b·v²/(g·R) (m) — EN 13803's 11.8·V²/R mm with V in km/h."""
    return RAIL_SPACING * speed * speed / (GRAVITY * abs(radius))


def _curve_info(track_elements: list[Curve | Straight], design_speed: float) -> list[dict[str, Any]]:
    out = []
    for element in track_elements:
        if isinstance(element, Curve):
            h_eq = _equilibrium_cant(design_speed, element.radius)
            out.append({
                "radius_m": element.radius, "direction": "left" if element.radius > 0 else "right",
                "arc_m": element.arc_length, "clothoid_m": element.transition_length,
                "cant_mm": round(element.cant * 1000, 1),
                "cant_angle_rad": round(math.asin(element.cant / RAIL_SPACING), 5),
                "cant_deficiency_mm_at_design_speed": round((h_eq - element.cant) * 1000, 1),
                "cant_rate_mm_s_at_design_speed": round(element.cant * 1000 * design_speed
                                                        / element.transition_length, 1),
            })
    return out


TRACK_SOURCE = ("EN 13803 (quoted from memory, verify): cant ≤ 160 mm (we use ≤ 150 mm, i.e. asin(150/1500) ≈ "
                "0.100 rad), cant deficiency ≤ ~130–150 mm, rate of change of cant ≤ ~50–60 mm/s (the clothoid "
                "lengths are chosen to stay below ≈ 50 mm/s at the design speed); radii and gradients are plausible "
                "engineering choices, not a surveyed line")


def _braking(sample_rate: float, seed: int, duration: float | None) -> Scenario:
    rng = np.random.default_rng(seed)
    start_speed = 100.0 * KMH
    elements: list[Curve | Straight] = [
        Straight(60.0),
        Curve(radius=600.0, arc_length=330.0, transition_length=90.0, cant=0.150),
        Straight(60.0),
        Curve(radius=-900.0, arc_length=400.0, transition_length=80.0, cant=0.100),
        Straight(3000.0),
    ]
    grades = [GradeChange(at=20.0, gradient=-0.012, vertical_radius=5000.0)]
    track = Track(elements, grades)
    mu = PiecewiseLinear(np.array([0.0, 290.0, 310.0, 600.0, 620.0]), np.array([0.15, 0.15, 0.055, 0.055, 0.10]))
    adhesion = Adhesion(mu=mu)
    plan = [Phase("cruise", speed=start_speed, duration=5.0), Phase("brake", deceleration=0.7)]
    length = 60.0 if duration is None else duration
    t_dyn, v_dyn = _simulate_speed(track, adhesion, Traction(), plan, length, start_speed, rng)
    info = {
        "start_speed_m_s": {"value": start_speed, "source": "paper, first test run: braking from 100 km/h"},
        "service_deceleration_m_s2": {
            "value": 0.7,
            "source": "plausible service-braking target deceleration (≈ 0.7 m/s²); the brake controller "
            "compensates grade, so f_x = −0.7 − g·sin θ under full adhesion"},
        "cruise_before_braking_s": 5.0,
        "adhesion_mu": {"value": {"dry_section": 0.15, "low_adhesion_patch_310_600_m": 0.055, "after": 0.10},
                        "source": "degraded adhesion μ ≈ 0.05–0.08 (wet/leaf-contaminated rail), plausible choice"},
        "wsp": {"mean_utilisation": 0.9, "oscillation_amplitude_m_s2": 0.2, "frequency_hz": "1–3 (wandering)",
                "source": "plausible: slip/re-adhesion cycles of a few tenths of m/s² at 1–3 Hz"},
        "gradient": {"value": -0.012, "meaning": "12 ‰ downhill (θ ≈ +0.012 rad, nose down)",
                     "source": "plausible main-line gradient"},
        "curves": _curve_info(elements, start_speed),
        "track_source": TRACK_SOURCE,
        "vehicle": VEHICLE,
        "vibration": VIBRATION_SPEC,
        "seed": seed,
    }
    return _build_run("braking", track, t_dyn, v_dyn, Vibration.railway(rng), length, sample_rate,
                      "Braking from 100 km/h to rest with degraded adhesion and WSP on a curved 12 ‰ downhill track",
                      info)


def _traction(sample_rate: float, seed: int, duration: float | None) -> Scenario:
    rng = np.random.default_rng(seed)
    top_speed = 200.0 * KMH
    elements: list[Curve | Straight] = [
        Straight(150.0),
        Curve(radius=-800.0, arc_length=300.0, transition_length=80.0, cant=0.060),
        Straight(400.0),
        Curve(radius=3200.0, arc_length=1800.0, transition_length=250.0, cant=0.100),
        Straight(300.0),
        Curve(radius=-4000.0, arc_length=1500.0, transition_length=220.0, cant=0.080),
        Straight(20000.0),
    ]
    track = Track(elements, [], initial_gradient=0.010)  # on the 10 ‰ uphill from the start
    mu = PiecewiseLinear(np.array([0.0, 450.0, 470.0, 2400.0, 2420.0, 2900.0, 2920.0]),
                         np.array([0.05, 0.05, 0.12, 0.12, 0.07, 0.07, 0.12]))
    adhesion = Adhesion(mu=mu)
    traction = Traction(max_acceleration=0.6, power_to_mass=TRACTION_POWER_TO_MASS)
    plan = [Phase("dwell", duration=2.0), Phase("accelerate", speed=top_speed),
            Phase("cruise", speed=top_speed, duration=math.inf)]
    length = TRACTION_DURATION if duration is None else duration
    t_dyn, v_dyn = _simulate_speed(track, adhesion, traction, plan, length, 0.0, rng)
    reached = np.flatnonzero(v_dyn >= top_speed - 0.5 * KMH)
    reach_time = float(t_dyn[reached[0]]) if reached.size else None
    info = {
        "top_speed_m_s": {"value": top_speed, "source": "paper, second test run: traction from rest to 200 km/h"},
        "duration_s": {"value": length, "source": "chosen so that 200 km/h is reached at low adhesion, "
                       "then cruise"},
        "time_to_reach_199_5_km_h_s": reach_time,
        "tractive_effort": {"max_acceleration_m_s2": 0.6, "power_to_mass_W_kg": TRACTION_POWER_TO_MASS,
                            "source": "plausible tractive-effort curve a_te(v) = min(0.6, P/m / v) of a high-power "
                            "EMU (P/m ≈ 20–30 W/kg for modern high-speed trains); ≈ 0.5 m/s² transmitted at low "
                            "adhesion"},
        "adhesion_mu": {"value": {"start_0_450_m": 0.05, "normal": 0.12, "patch_2420_2900_m": 0.07},
                        "source": "degraded adhesion μ ≈ 0.05–0.08, plausible choice"},
        "anti_slip": {"mean_utilisation": 0.9, "oscillation_amplitude_m_s2": 0.2, "frequency_hz": "1–3 (wandering)",
                      "source": "plausible: slip/re-adhesion cycles of a few tenths of m/s² at 1–3 Hz"},
        "gradient": {"value": 0.010, "meaning": "10 ‰ uphill (θ ≈ −0.010 rad, nose up)",
                     "source": "plausible main-line gradient"},
        "curves": _curve_info(elements, top_speed),
        "track_source": TRACK_SOURCE,
        "vehicle": VEHICLE,
        "vibration": VIBRATION_SPEC,
        "seed": seed,
    }
    return _build_run("traction", track, t_dyn, v_dyn, Vibration.railway(rng), length, sample_rate,
                      "Traction from rest to 200 km/h with degraded adhesion and anti-slip cycles on a curved "
                      "10 ‰ uphill track", info)


TRACTION_POWER_TO_MASS = 30.0
"""Power-to-mass ratio of the traction run, W/kg (plausible for a high-power EMU)."""
TRACTION_DURATION = 150.0
"""Default traction run length, s: at low adhesion 200 km/h is reached after ≈ 135 s, so 120 s is not enough."""


def _standstill(sample_rate: float, seed: int, duration: float | None) -> Scenario:
    length = 30.0 if duration is None else duration
    track = Track([Straight(100.0)], [])
    t_dyn = np.arange(int(math.ceil(length / DYNAMICS_STEP)) + 4) * DYNAMICS_STEP
    info = {"speed_m_s": 0.0, "track": "level and straight", "vibration": "none (f = (0, 0, g), ω = 0 exactly)",
            "seed": seed}
    return _build_run("standstill", track, t_dyn, np.zeros_like(t_dyn), Vibration.none(), length, sample_rate,
                      "At rest on level track: f = (0, 0, 9.81) m/s², ω = 0", info)


def _service_hour(sample_rate: float, seed: int, duration: float | None) -> Scenario:
    rng = np.random.default_rng(seed)
    length = 3600.0 if duration is None else duration
    line_speeds = (120.0 * KMH, 160.0 * KMH)
    design_speed = line_speeds[-1]
    needed = design_speed * length + 5000.0
    elements: list[Curve | Straight] = [Straight(200.0)]
    grades: list[GradeChange] = []
    total = 200.0
    while total < needed:
        straight = float(rng.uniform(300.0, 2000.0))
        radius = float(rng.choice([1200.0, 2000.0, 3000.0, 4500.0])) * float(rng.choice([-1.0, 1.0]))
        cant = float(np.clip(_equilibrium_cant(design_speed, radius) - 0.08, 0.02, 0.15))
        transition = max(60.0, cant * 1000.0 * design_speed / 45.0)  # rate of change of cant ≤ 45 mm/s
        arc = float(rng.uniform(300.0, 1500.0))
        elements += [Straight(straight), Curve(radius, arc, transition, cant)]
        total += straight + arc + 2 * transition
    s = 500.0
    while s < total:
        grades.append(GradeChange(at=s, gradient=float(rng.uniform(-0.012, 0.012)), vertical_radius=10000.0))
        s += float(rng.uniform(2000.0, 5000.0))
    track = Track(elements, grades)
    mu_knots = [0.0]
    mu_values = [0.12]
    s = float(rng.uniform(1000.0, 4000.0))
    while s < total:
        low = float(rng.uniform(0.05, 0.08))
        patch = float(rng.uniform(200.0, 600.0))
        mu_knots += [s, s + 20.0, s + 20.0 + patch, s + 40.0 + patch]
        mu_values += [0.12, low, low, 0.12]
        s += patch + float(rng.uniform(3000.0, 8000.0))
    adhesion = Adhesion(mu=PiecewiseLinear(np.array(mu_knots), np.array(mu_values)))
    plan: list[Phase] = [Phase("dwell", duration=10.0)]
    planned = 10.0
    while planned < length:
        speed = float(rng.choice(line_speeds))
        cruise = float(rng.uniform(60.0, 300.0))
        dwell = float(rng.uniform(20.0, 40.0))
        plan += [Phase("accelerate", speed=speed), Phase("cruise", speed=speed, duration=cruise),
                 Phase("brake", deceleration=0.7), Phase("dwell", duration=dwell)]
        planned += cruise + dwell + 2 * speed / 0.5  # rough: traction + braking time
    traction = Traction(max_acceleration=0.6, power_to_mass=TRACTION_POWER_TO_MASS)
    t_dyn, v_dyn = _simulate_speed(track, adhesion, traction, plan, length, 0.0, rng)
    info = {
        "cycle": "dwell 20–40 s, traction to 120 or 160 km/h, cruise 60–300 s, service braking 0.7 m/s² to rest",
        "line_speeds_km_h": [120.0, 160.0],
        "curves": {"radii_m": [1200, 2000, 3000, 4500], "cant": "equilibrium cant at 160 km/h − 80 mm, clipped to "
                   "20–150 mm", "clothoid": "rate of change of cant ≤ 45 mm/s at 160 km/h, ≥ 60 m",
                   "count": sum(isinstance(e, Curve) for e in elements)},
        "gradients": "uniform in ±12 ‰ every 2–5 km, vertical radius 10 km",
        "adhesion_mu": "0.12, with 200–600 m patches of μ ∈ [0.05, 0.08] every 3–8 km",
        "track_source": TRACK_SOURCE,
        "vehicle": VEHICLE,
        "tractive_effort": {"max_acceleration_m_s2": 0.6, "power_to_mass_W_kg": TRACTION_POWER_TO_MASS},
        "vibration": VIBRATION_SPEC,
        "seed": seed,
    }
    return _build_run("service-hour", track, t_dyn, v_dyn, Vibration.railway(rng), length, sample_rate,
                      "Service pattern for benchmarks: traction / cruise / braking cycles through curves", info)


def _constant_channels(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    specific_force = np.zeros((t.size, 3))
    specific_force[:, 2] = GRAVITY
    return specific_force, np.zeros((t.size, 3))


def _tilt_step(axis: int) -> Callable[[float, int, float | None], Scenario]:
    name = "tilt-step" if axis == 0 else "tilt-step-y"

    def build(sample_rate: float, seed: int, duration: float | None) -> Scenario:
        t = _sample_grid(40.0 if duration is None else duration, sample_rate)
        specific_force, angular_rate = _constant_channels(t)
        specific_force[t >= TILT_STEP_TIME - 1e-12, axis] = TILT_STEP_SIZE
        info = {"step_m_s2": TILT_STEP_SIZE, "step_time_s": TILT_STEP_TIME, "axis": "xy"[axis],
                "note": "calibration signal, not a physical run (f_z kept at 9.81, ω = 0, no attitude)"}
        return Scenario(name=name, t=t, specific_force=specific_force, angular_rate=angular_rate,
                        speed=None, attitude=None,
                        description=f"Calibration: f_{'xy'[axis]} step 0 → {TILT_STEP_SIZE} m/s² at "
                        f"t = {TILT_STEP_TIME:g} s, no noise", info=info)

    return build


TILT_STEP_SIZE = 0.3
TILT_STEP_TIME = 2.0
CHIRP_BAND = (0.05, 20.0)
"""Band of the calibration multisine, Hz."""
CHIRP_AMPLITUDE = {"specific_force": 0.5, "angular_rate": 0.05}
"""Peak amplitude of each multisine channel (m/s², rad/s)."""
CHIRP_FADE = 2.0
"""Raised-cosine fade in/out of the multisine, s."""


def chirp_lines(duration: float, sample_rate: float) -> list[np.ndarray]:
    """Frequencies (Hz) of the multisine lines of each channel (fx, fy, wx, wy, wz).

    Log-spaced candidates in CHIRP_BAND rounded to the 1/duration grid (whole periods), deduplicated and dealt
    round-robin so the five channels use DISJOINT lines (cross-axis transfer can be separated).
    """
    f_low, f_high = CHIRP_BAND[0], min(CHIRP_BAND[1], 0.4 * sample_rate)
    bins = np.unique(np.round(np.geomspace(f_low * duration, f_high * duration, 500)).astype(int))
    bins = bins[bins >= 1]
    return [bins[c::5] / duration for c in range(5)]


def _chirp(sample_rate: float, seed: int, duration: float | None) -> Scenario:
    """Schroeder-phased multisine x(t) = w(t)·Σ A cos(2π f_k t + ϕ_k), ϕ_k = −π k(k−1)/K (low crest factor),
    w a raised-cosine fade; scaled to the peak amplitude of CHIRP_AMPLITUDE."""
    length = 60.0 if duration is None else duration
    t = _sample_grid(length, sample_rate)
    fade = np.ones_like(t)
    ramp = min(CHIRP_FADE, length / 4)
    fade = np.minimum(fade, 0.5 - 0.5 * np.cos(np.pi * np.clip(t / ramp, 0, 1)))
    fade = np.minimum(fade, 0.5 - 0.5 * np.cos(np.pi * np.clip((t[-1] - t) / ramp, 0, 1)))
    specific_force, angular_rate = _constant_channels(t)
    lines = chirp_lines(length, sample_rate)
    targets = [(specific_force, 0), (specific_force, 1), (angular_rate, 0), (angular_rate, 1), (angular_rate, 2)]
    for (array, column), freqs in zip(targets, lines, strict=True):
        count = len(freqs)
        k = np.arange(1, count + 1)
        phases = -np.pi * k * (k - 1) / count
        x = np.zeros_like(t)
        for f, phase in zip(freqs, phases, strict=True):
            x += np.cos(2 * np.pi * f * t + phase)
        peak = CHIRP_AMPLITUDE["specific_force" if array is specific_force else "angular_rate"]
        x *= fade
        array[:, column] += x * (peak / max(np.max(np.abs(x)), 1e-12))
    info = {"band_hz": list(CHIRP_BAND), "peak_amplitude": CHIRP_AMPLITUDE, "fade_s": ramp,
            "lines_per_channel": {name: len(f) for name, f in zip(("fx", "fy", "wx", "wy", "wz"), lines,
                                                                   strict=True)},
            "design": "Schroeder-phased multisine on whole-period lines (1/duration grid), disjoint lines per channel",
            "note": "calibration signal, not a physical run (no attitude); seed unused", "seed": seed}
    return Scenario(name="chirp", t=t, specific_force=specific_force, angular_rate=angular_rate, speed=None,
                    attitude=None, description="Calibration multisine 0.05–20 Hz on f_x, f_y (0.5 m/s²) and ω "
                    "(0.05 rad/s)", info=info)


_PHYSICAL = {"braking", "traction", "standstill", "service-hour"}

_REGISTRY: dict[str, tuple[Callable[[float, int, float | None], Scenario], str]] = {
    "braking": (_braking, "Braking 100 km/h → rest, degraded adhesion with WSP, curved downhill track (60 s)"),
    "traction": (_traction, "Traction rest → 200 km/h, degraded adhesion, curved uphill track (150 s)"),
    "standstill": (_standstill, "At rest on level track, no vibration (30 s)"),
    "tilt-step": (_tilt_step(0), "Calibration: 0.3 m/s² step on f_x at t = 2 s (40 s)"),
    "tilt-step-y": (_tilt_step(1), "Calibration: 0.3 m/s² step on f_y at t = 2 s (40 s)"),
    "chirp": (_chirp, "Calibration multisine 0.05–20 Hz on f_x, f_y and ω (60 s)"),
    "service-hour": (_service_hour, "Benchmark: traction/cruise/braking cycles through curves (3600 s)"),
}


MOUNTINGS = ("carbody", "bogie", "axlebox")
"""Where the sensor sits on the vehicle (the scenario library runs only; see pipeline/scenario/library.py)."""

_MOUNTED: dict[str, Callable[[float, int, float | None, str], Scenario]] = {}


def register_scenario(name: str, builder: Callable[[float, int, float | None, str], Scenario], description: str,
                      physical: bool = True) -> None:
    """Add a run that takes a sensor ``mounting`` (``builder(sample_rate, seed, duration, mounting)``) to the
    built-in list (pipeline/scenario/library.py registers its runs when ``pipeline.scenario`` is imported)."""
    if name in _REGISTRY and name not in _MOUNTED:
        raise ValueError(f"scenario {name!r} is already a built-in run")
    _MOUNTED[name] = builder
    _REGISTRY[name] = (lambda rate, seed, duration: builder(rate, seed, duration, "carbody"), description)
    if physical:
        _PHYSICAL.add(name)


def scenario_names() -> tuple[str, ...]:
    """Names accepted by :func:`make_scenario`."""
    return tuple(_REGISTRY)


def describe_scenarios() -> list[tuple[str, str]]:
    """(name, one-line description) of every built-in scenario."""
    return [(name, text) for name, (_, text) in _REGISTRY.items()]


def make_scenario(name: str, sample_rate: float = 500.0, seed: int = 0, duration: float | None = None,
                  mounting: str = "carbody") -> Scenario:
    """Build a built-in scenario.

    Physical runs requested below MIN_PHYSICAL_RATE are generated at 1 kHz and resampled with an anti-aliasing
    filter (their irregularity content reaches ~28 Hz). ``duration`` overrides the default length (the run is cut,
    or padded at rest / cruise). ``mounting`` (carbody, bogie, axlebox) says where the sensor sits; only the
    scenario-library runs model the suspension between them, the others are carbody runs.
    """
    if name not in _REGISTRY:
        raise InputError(f"unknown scenario {name!r}; choose one of: {', '.join(_REGISTRY)}")
    if not isinstance(sample_rate, (int, float)) or not math.isfinite(sample_rate) or not 1.0 <= sample_rate <= 1e5:
        raise InputError(f"sample_rate={sample_rate!r} Hz is out of range; use a value between 1 and 100000 Hz")
    if duration is not None and (not isinstance(duration, (int, float)) or not math.isfinite(duration)
                                 or not 0.0 < duration <= 86400.0):
        raise InputError(f"duration={duration!r} s is out of range; use a value in (0, 86400] s or None")
    if duration is not None and duration * sample_rate < 2:
        raise InputError(f"duration={duration!r} s gives fewer than 2 samples at {sample_rate} Hz; lengthen it")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InputError(f"seed={seed!r} must be an integer")
    if mounting not in MOUNTINGS:
        raise InputError(f"mounting={mounting!r} is not known; choose one of: {', '.join(MOUNTINGS)}")
    if mounting != "carbody":
        if name not in _MOUNTED:
            raise InputError(f"scenario {name!r} has no suspension model, so mounting={mounting!r} does not apply; "
                             f"use one of: {', '.join(_MOUNTED)} or mounting='carbody'")
        mounted = _MOUNTED[name]
        if name in _PHYSICAL and sample_rate < MIN_PHYSICAL_RATE:
            return resample(mounted(1000.0, int(seed), duration, mounting), float(sample_rate))
        return mounted(float(sample_rate), int(seed), duration, mounting)
    builder, _ = _REGISTRY[name]
    if name in _PHYSICAL and sample_rate < MIN_PHYSICAL_RATE:
        return resample(builder(1000.0, int(seed), duration), float(sample_rate))
    return builder(float(sample_rate), int(seed), duration)


def resample(scenario: Scenario, sample_rate: float) -> Scenario:
    """Resample every channel to ``sample_rate`` with anti-aliasing.

    If new/old is a ratio p/q with q ≤ 1000 (to 1e-9), scipy.signal.resample_poly (polyphase FIR, Kaiser window,
    ``padtype='line'`` so constant and ramp signals have no edge transients); otherwise a zero-phase 8th-order
    Butterworth low-pass at 0.45·min(old, new) rate, then linear interpolation. The new grid is
    t0 + k/sample_rate within the old time span.
    """
    if not math.isfinite(sample_rate) or sample_rate <= 0:
        raise InputError(f"sample_rate={sample_rate!r} Hz must be positive; use e.g. 500")
    old_rate = scenario.sample_rate
    n_new = int(math.floor(scenario.duration * sample_rate + 1e-9)) + 1
    if n_new < 2:
        raise InputError(f"resampling {scenario.name!r} to {sample_rate} Hz leaves fewer than 2 samples; "
                         "use a higher rate")
    t_new = scenario.t[0] + np.arange(n_new) / sample_rate
    ratio = Fraction(sample_rate / old_rate).limit_denominator(1000)
    exact = abs(float(ratio) - sample_rate / old_rate) <= 1e-9 * sample_rate / old_rate

    def convert(array: np.ndarray | None) -> np.ndarray | None:
        if array is None:
            return None
        if exact:
            if ratio == 1:
                out = np.array(array, dtype=float)
            else:
                out = signal.resample_poly(array, ratio.numerator, ratio.denominator, axis=0, padtype="line")
        else:
            cutoff = 0.45 * min(old_rate, sample_rate)
            sos = signal.butter(8, cutoff, fs=old_rate, output="sos")
            filtered = signal.sosfiltfilt(sos, array, axis=0) if cutoff < 0.5 * old_rate else np.asarray(array)
            x_old = scenario.t - scenario.t[0]
            flat = filtered.reshape(len(x_old), -1)
            out = np.column_stack([np.interp(t_new - scenario.t[0], x_old, col) for col in flat.T])
            out = out.reshape((n_new,) + np.shape(array)[1:])
        if out.shape[0] < n_new:
            pad = np.repeat(out[-1:], n_new - out.shape[0], axis=0)
            out = np.concatenate([out, pad])
        return out[:n_new]

    info = dict(scenario.info)
    info["resampled"] = {"from_hz": old_rate, "to_hz": sample_rate,
                         "method": f"resample_poly {ratio.numerator}/{ratio.denominator}" if exact
                         else "Butterworth low-pass + linear interpolation"}
    info["sample_rate_hz"] = sample_rate
    channels = (scenario.specific_force, scenario.angular_rate, scenario.speed, scenario.attitude)
    if THREADED_SAMPLES[0] <= scenario.n < THREADED_SAMPLES[1]:  # scipy's polyphase filter releases the GIL
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=2) as pool:
            force, rate, speed, attitude = pool.map(convert, channels)
    else:
        force, rate, speed, attitude = (convert(array) for array in channels)
    return Scenario(name=scenario.name, t=t_new, specific_force=force, angular_rate=rate, speed=speed,
                    attitude=attitude, description=scenario.description, info=info)
