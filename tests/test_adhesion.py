"""Wheel–rail adhesion (pipeline/scenario/adhesion.py): the Polach law against its published parameter fits and
hand evaluations, momentum, ample adhesion, and the WSP slide depth and cycle rate against the published range."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.scenario import adhesion as ad
from pipeline.scenario.runs import GRAVITY
from tests.odometry_fixtures import scenario_and_truth


def _polach_by_hand(creep: float, speed: float, level: ad.AdhesionLevel, kappa: float) -> float:
    """Polach 2005's longitudinal law written out again, term by term."""
    w = creep * speed
    mu = level.mu0 * ((1 - level.a_ratio) * math.exp(-level.b_decay * abs(w)) + level.a_ratio)
    eps = kappa * abs(creep) / mu
    return 2 * mu / math.pi * (level.k_adhesion * eps / (1 + (level.k_adhesion * eps) ** 2)
                               + math.atan(level.k_slip * eps))


def test_parameters_lie_on_open_rails_fits_through_polach_dry_and_wet() -> None:
    # Open Rails' straight lines through Polach's (2005) dry and wet sets: B = 1.6μ0 − 0.28, kA = 2.8μ0 − 0.54,
    # kS = 1.2μ0 − 0.26 (openrails Axle.cs); A = 0.40 for both
    for name in ("dry", "wet"):
        lv = ad.LEVELS[name]
        assert lv.b_decay == pytest.approx(1.6 * lv.mu0 - 0.28, abs=1e-9)
        assert lv.k_adhesion == pytest.approx(2.8 * lv.mu0 - 0.54, abs=1e-9)
        assert lv.k_slip == pytest.approx(1.2 * lv.mu0 - 0.26, abs=1e-9)
        assert lv.a_ratio == 0.40


@pytest.mark.parametrize("name", ["dry", "wet", "leaves"])
@pytest.mark.parametrize("creep", [-0.05, 0.001, 0.01, 0.2])
def test_law_matches_a_hand_evaluation(name: str, creep: float) -> None:
    vehicle = ad.Vehicle()
    got = float(ad.adhesion_coefficient(np.array([creep]), 30.0, name, vehicle)[0])
    expected = math.copysign(_polach_by_hand(creep, 30.0, ad.LEVELS[name], vehicle.creep_stiffness()), creep)
    assert got == pytest.approx(expected, rel=1e-12)


def test_small_creep_slope_and_falling_branch() -> None:
    vehicle = ad.Vehicle()
    kappa = vehicle.creep_stiffness()
    c = 1e-6  # linear range: f ≈ (2/π)(kA + kS)·κ·c, independent of μ
    for name, lv in ad.LEVELS.items():
        f = float(ad.adhesion_coefficient(np.array([c]), 30.0, name, vehicle)[0])
        assert f == pytest.approx(2 / math.pi * (lv.k_adhesion + lv.k_slip) * kappa * c, rel=1e-4)
    creeps = np.linspace(0.0, 0.3, 3001)
    peaks = {}
    for name in ad.LEVELS:
        f = ad.adhesion_coefficient(creeps, 40.0, name, vehicle)
        k = int(np.argmax(f))
        assert 0 < k < creeps.size - 1 and f[-1] < 0.8 * f[k]  # a peak, then a falling branch
        peaks[name] = float(f[k])
    assert peaks["dry"] > peaks["wet"] > peaks["leaves"]
    assert 0.30 < peaks["dry"] < 0.45  # dry rail: the Polach dry set peaks near 0.35–0.4
    assert peaks["leaves"] < 0.10  # leaf films: adhesion below ~0.1


def test_momentum_the_imu_feels_the_adhesion_force() -> None:
    scenario, truth = scenario_and_truth("wsp-braking-leaves")
    fx = scenario.specific_force[:, 0]
    # level track: ∫ (f_x + g sin θ) dt = speed loss, θ the carbody pitch (the track irregularity's, which
    # leaves a constant tilt once the train stands): the IMU's deceleration is the adhesion's, one model
    along = fx + GRAVITY * np.sin(scenario.attitude[:, 1])
    assert np.trapezoid(along, scenario.t) == pytest.approx(truth.speed[-1] - truth.speed[0], abs=0.005)
    from pipeline.scenario.adhesion_runs import simulation

    sim = simulation("wsp-braking-leaves", scenario.duration)
    v = sim.speed
    resistance = np.where(v > 0, 0.010 + 2.0e-4 * v + 1.6e-5 * v * v, 0.0)
    moving = v > 1.0
    moving[0] = False  # nothing has acted yet at the first record
    implied = sim.adhesion_force.sum(axis=1) / sim.plan.vehicle.mass - resistance
    np.testing.assert_allclose(sim.acceleration[moving], implied[moving], atol=1e-6)  # (r(v) a substep apart)
    fx_at_sim = np.interp(sim.t, scenario.t, fx)
    mask = moving & (sim.t <= scenario.t[-1])
    assert np.sqrt(np.mean((fx_at_sim[mask] - implied[mask]) ** 2)) < 0.05  # vibration and sampling only
    # the wheelset equation: J ω̇ = T − r F, checked by finite differences of the recorded ω
    i = 0
    r = sim.plan.vehicle.radii[i]
    dt = sim.t[1] - sim.t[0]
    rate = np.diff(sim.wheel_speed[:, i]) / dt
    rhs = (sim.torque[:-1, i] - r * sim.adhesion_force[:-1, i]) / sim.plan.vehicle.wheelset_inertia
    spinning = (sim.wheel_speed[:-1, i] > 1.0) & moving[:-1]
    assert np.median(np.abs(rate[spinning] - rhs[spinning])) < 0.05 * np.median(np.abs(rhs[spinning])) + 0.5


def test_ample_adhesion_wheel_speed_is_v_over_r_with_the_implied_creep() -> None:
    from pipeline.scenario.runs import make_scenario

    scenario = make_scenario("braking", sample_rate=200.0)
    truth = ad.truth_ample_adhesion(scenario.t, scenario.speed, scenario.t)
    vehicle = ad.Vehicle()
    radii = vehicle.radii
    cruise = (scenario.t > 1.0) & (scenario.t < 4.0)  # cruise at 100 km/h before braking: force = resistance
    v = scenario.speed[cruise]
    creep = truth.wheel_speed[cruise] * radii[None, :] / v[:, None] - 1.0
    lv = ad.LEVELS["dry"]
    resistance = 0.010 + 2.0e-4 * v + 1.6e-5 * v * v
    by_hand = resistance / GRAVITY * math.pi / (2 * (lv.k_adhesion + lv.k_slip) * vehicle.creep_stiffness())
    np.testing.assert_allclose(creep, by_hand[:, None] * np.ones((1, 4)), rtol=0.05, atol=2e-6)
    assert np.all(truth.phase == 0) and not truth.adhesion_driven


def test_ample_adhesion_distance_is_the_integral_of_its_speed_from_zero():
    """A brake from 30 m/s at 1.2 m/s² to rest, then a standstill, sampled on a coarser output grid: the truth's
    distance is ∫v dt from the first output sample, v0·t − a·t²/2 while braking and v0²/(2a) = 375 m at rest
    (closed form; the trapezoid rule is exact on a piecewise-linear speed whose kink is a grid point)."""
    v0, a = 30.0, 1.2
    t = np.linspace(0.0, 40.0, 40_001)
    speed = np.maximum(v0 - a * t, 0.0)
    t_out = np.arange(0.0, 40.0 + 1e-9, 0.5)  # 25 s (the stop) is a grid point
    truth = ad.truth_ample_adhesion(t, speed, t_out)
    braking = t_out <= v0 / a
    expected = np.where(braking, v0 * t_out - 0.5 * a * t_out**2, v0**2 / (2 * a))
    np.testing.assert_allclose(truth.distance, expected, rtol=0, atol=1e-9)
    assert truth.distance[-1] == pytest.approx(375.0) and truth.speed == pytest.approx(np.interp(t_out, t, speed))


def test_dry_gentle_braking_does_not_slide() -> None:
    plan = ad.AdhesionPlan(phases=(("brake", 0.0, 0.0, 0.5),), default_level="dry", start_speed=30.0)
    sim = ad.simulate(plan, 30.0)
    truth = ad.truth_from_simulation(sim, sim.t[::10])
    moving = truth.speed > 2.0
    ratio = truth.wheel_speed[moving] * ad.Vehicle().radii[None, :] / truth.speed[moving, None] - 1.0
    assert np.max(np.abs(ratio)) < 0.005 and np.all(truth.phase[moving] == 0)
    assert np.all(np.diff(sim.speed) <= 1e-12)


def test_a_brake_to_rest_eases_off_as_sqrt_of_deceleration_times_speed() -> None:
    """Braking to rest at d = 0.5 m/s² on dry rail: the demand is −d·min(1, √(v/d)), so the train decelerates at d
    (less the running resistance, ~0.01 m/s²) above v = d·1 s and at √(d·v) below it — a stop without a jerk at
    standstill. Oracle: the speed's own finite-difference slope at given speeds, against √(d·v)."""
    plan = ad.AdhesionPlan(phases=(("brake", 0.0, 0.0, 0.5),), default_level="dry", start_speed=3.0)
    sim = ad.simulate(plan, 12.0)
    slope = np.gradient(sim.speed, sim.t)
    for speed, expected in ((2.0, 0.5), (1.0, 0.5), (0.3, math.sqrt(0.15)), (0.1, math.sqrt(0.05)),
                            (0.02, math.sqrt(0.01))):
        at = np.flatnonzero(sim.speed <= speed)[0]
        assert -slope[at] == pytest.approx(expected, abs=0.02), speed
    assert sim.speed[-1] == pytest.approx(0.0, abs=1e-9)
    # the distance is the integral of the speed (to 1e-6 m: the kernel integrates on its own finer steps)
    from scipy.integrate import cumulative_trapezoid

    travelled = cumulative_trapezoid(sim.speed, sim.t, initial=0.0)
    np.testing.assert_allclose(sim.distance - sim.distance[0], travelled, rtol=1e-6, atol=1e-6)
    assert travelled[-1] > 3.0**2 / (2 * 0.5)  # at least v₀²/2d: the eased stop only adds distance


def test_wsp_slide_depth_and_cycle_rate_inside_the_published_range() -> None:
    _, truth = scenario_and_truth("wsp-braking-leaves")
    stats = ad.slide_statistics(truth)
    for axle in stats["axles"]:
        assert 0.10 <= axle["max_slide_ratio"] <= 0.30, axle  # order 10–30 % (EN 15595 / UIC 541-05 context)
        assert axle["cycle_rate_hz"] is not None and 1.0 <= axle["cycle_rate_hz"] <= 3.0, axle
    assert stats["phase_seconds"]["slide"] > 30.0
    # the slide recovers: after each release the wheel comes back near the vehicle speed
    radii = 0.5 * truth.wheel_diameters
    ratio = truth.wheel_speed[:, 0] * radii[0] / np.maximum(truth.speed, 1.0) - 1.0
    braking = (truth.speed > 5.0) & (truth.t > 6.0)
    assert np.max(ratio[braking]) > -0.08


def test_traction_spins_the_motored_axles_only() -> None:
    _, truth = scenario_and_truth("traction-spin-wet")
    stats = ad.slide_statistics(truth)
    spin = [a["max_spin_ratio"] for a in stats["axles"]]
    assert spin[0] > 0.02 and spin[1] > 0.02 and spin[2] < 0.005 and spin[3] < 0.005
    assert stats["phase_seconds"]["spin"] > 5.0 and stats["phase_seconds"]["slide"] == 0.0
    assert truth.speed.max() == pytest.approx(100 / 3.6, abs=0.5)


def test_tachometer_counts_are_quantised_late_wheel_angle() -> None:
    t_fine = np.arange(0.0, 2.0, 1e-3)
    omega = np.full((t_fine.size, 1), 10.0)  # rad/s
    tach = ad.Tachometer(pulses_per_rev=100, latency=0.002)
    counts = ad._pulses(t_fine, omega, np.array([0.0, 1.0, 1.5]), tach)[:, 0]
    # θ(t − L)·N/2π from the count at t = 0: floor((10·(1 − 0.002))·100/2π) − floor(−10·0.002·100/2π)
    assert counts[0] == 0
    assert counts[1] == math.floor(10 * 0.998 * 100 / (2 * math.pi)) - math.floor(-10 * 0.002 * 100 / (2 * math.pi))
    assert counts.dtype.kind == "i"


def test_odometry_truth_summary_and_columns_by_hand() -> None:
    """report.json's odometry truth from hand-made streams: distance at the end, top speed, the slip ratio
    (ω·D/2 − v)/max(v, 1) per axle over the samples moving above 1 m/s only, seconds per phase (count × dt), and
    odometry.csv's header in its column order."""
    t = np.arange(11) * 0.1  # dt = 0.1 s
    speed = np.array([0.0, 0.5, 2.0, 4.0, 4.0, 4.0, 4.0, 4.0, 3.0, 2.0, 0.5])
    diameters = np.array([0.9, 0.9, 0.8, 0.8])
    circumferential = np.tile(speed[:, None], (1, 4))
    circumferential[3, 0] = 2.0  # axle 1 slides at 4 m/s: slip (2 − 4)/4 = −0.5
    circumferential[6, 2] = 5.0  # axle 3 spins: (5 − 4)/4 = +0.25
    circumferential[1, 1] = 3.0  # at 0.5 m/s (not moving): not counted
    wheel = circumferential / (0.5 * diameters)
    phase = np.array([0, 0, 0, 1, 0, 0, 2, 2, 0, 0, 0])
    truth = ad.OdometryTruth(t, speed, np.cumsum(speed) * 0.1, wheel, np.zeros((11, 4), int), np.zeros(11, int),
                             phase, diameters, diameters * 1.01, ad.Tachometer(pulses_per_rev=64, latency=0.004),
                             True, "hand")
    summary = truth.summary()
    assert summary["distance_m"] == pytest.approx(2.8) and summary["max_speed_m_s"] == 4.0
    assert summary["slip_ratio_min"] == [-0.5, 0.0, 0.0, 0.0] and summary["slip_ratio_max"] == [0.0, 0.0, 0.25, 0.0]
    assert summary["phase_seconds"] == {"normal": pytest.approx(0.8), "slide": pytest.approx(0.1),
                                        "spin": pytest.approx(0.2)}
    assert summary["tachometer"] == {"pulses_per_rev": 64, "latency_s": 0.004}
    assert summary["calibrated_diameters_m"] == pytest.approx([0.909, 0.909, 0.808, 0.808])
    assert (summary["adhesion_driven"], summary["source"], summary["file"]) == (True, "hand", "odometry.csv")
    header, columns = truth.columns()
    assert header == ["t", "speed", "distance", "omega_1", "omega_2", "omega_3", "omega_4", "pulses_1", "pulses_2",
                      "pulses_3", "pulses_4", "adhesion", "phase"]
    assert columns[0] is t and columns[-1] is phase


def test_slide_statistics_by_hand() -> None:
    """Axle 1 slides to a slip ratio of −0.3 three times (1.0–1.2 s, 2.0–2.2 s, 3.5–3.7 s) at 10 m/s: depth 0.3,
    three cycles, 0.9 s of slide; the cycle rate is (cycles − 1)/(last onset − first onset) = 2/2.5 s = 0.8 Hz (an
    onset is the sample before the slip crosses half the depth). The other axles roll: no cycle, no rate."""
    t = np.round(np.arange(50) * 0.1, 10)
    speed = np.full(t.size, 10.0)
    diameters = np.full(4, 0.9)
    circumferential = np.tile(speed[:, None], (1, 4))
    for start in (1.0, 2.0, 3.5):
        inside = (t >= start - 1e-9) & (t <= start + 0.2 + 1e-9)
        circumferential[inside, 0] = 7.0  # (7 − 10)/10 = −0.3
    truth = ad.OdometryTruth(t, speed, np.cumsum(speed) * 0.1, circumferential / (0.5 * diameters),
                             np.zeros((t.size, 4), int), np.zeros(t.size, int), np.zeros(t.size, int), diameters,
                             diameters, ad.Tachometer(), True, "hand")
    first, *others = ad.slide_statistics(truth)["axles"]
    assert first == {"axle": 1, "max_slide_ratio": 0.3, "max_spin_ratio": 0.0, "slide_cycles": 3,
                     "cycle_rate_hz": 0.8, "slide_seconds": 0.9}
    assert all(axle["slide_cycles"] == 0 and axle["cycle_rate_hz"] is None for axle in others)
