"""Consistency of the synthetic railway runs, checked against oracles independent of the generator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.scenario import runs as scenarios
from pipeline.scenario.runs import GRAVITY, Vibration, make_scenario


def rotation_matrices(attitude: np.ndarray) -> np.ndarray:
    """R = Rz(ψ) Ry(θ) Rx(φ) built from explicit elementary matrices (N, 3, 3)."""
    phi, theta, psi = attitude.T
    n = len(phi)
    one, zero = np.ones(n), np.zeros(n)
    rx = np.stack([np.stack([one, zero, zero], -1),
                   np.stack([zero, np.cos(phi), -np.sin(phi)], -1),
                   np.stack([zero, np.sin(phi), np.cos(phi)], -1)], -2)
    ry = np.stack([np.stack([np.cos(theta), zero, np.sin(theta)], -1),
                   np.stack([zero, one, zero], -1),
                   np.stack([-np.sin(theta), zero, np.cos(theta)], -1)], -2)
    rz = np.stack([np.stack([np.cos(psi), -np.sin(psi), zero], -1),
                   np.stack([np.sin(psi), np.cos(psi), zero], -1),
                   np.stack([zero, zero, one], -1)], -2)
    return rz @ ry @ rx


def rodrigues(rotation_vector: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(rotation_vector))
    k = np.array([[0, -rotation_vector[2], rotation_vector[1]],
                  [rotation_vector[2], 0, -rotation_vector[0]],
                  [-rotation_vector[1], rotation_vector[0], 0]])
    if angle < 1e-15:
        return np.eye(3) + k
    return np.eye(3) + math.sin(angle) / angle * k + (1 - math.cos(angle)) / angle**2 * k @ k


@pytest.fixture(scope="module")
def braking() -> scenarios.Scenario:
    return make_scenario("braking", sample_rate=1000.0, seed=0)


@pytest.fixture(scope="module")
def braking_smooth() -> scenarios.Scenario:
    """The braking run with the vibration switched off: pure track geometry + speed profile."""
    original = Vibration.railway
    Vibration.railway = staticmethod(lambda rng, irregularity_components=10: Vibration.none())  # type: ignore
    try:
        return make_scenario("braking", sample_rate=500.0, seed=0)
    finally:
        Vibration.railway = original  # type: ignore


@pytest.fixture(scope="module")
def traction() -> scenarios.Scenario:
    return make_scenario("traction", sample_rate=500.0, seed=0)


def test_names_and_unknown_name() -> None:
    names = scenarios.scenario_names()
    for required in ("braking", "traction", "standstill", "tilt-step", "tilt-step-y", "chirp", "service-hour"):
        assert required in names
    assert [n for n, _ in scenarios.describe_scenarios()] == list(names)
    with pytest.raises(InputError, match="braking.*traction"):
        make_scenario("brakeing")
    with pytest.raises(InputError, match="sample_rate"):
        make_scenario("braking", sample_rate=-5)


def test_angular_rate_equals_attitude_derivative_on_so3(braking: scenarios.Scenario) -> None:
    """ω^R from the generator vs vee(Rᵀ Ṙ) of the attitude truth (central differences) — an independent oracle."""
    rotation = rotation_matrices(braking.attitude)
    dt = braking.dt
    r_dot = (rotation[2:] - rotation[:-2]) / (2 * dt)
    skew = np.transpose(rotation[1:-1], (0, 2, 1)) @ r_dot
    omega_numeric = np.column_stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]])
    error = np.max(np.abs(omega_numeric - braking.angular_rate[1:-1]), axis=1)
    # the roll rate steps where a clothoid meets a straight/arc (cant slope changes): central differences miss
    # there, so allow a handful of such samples and require agreement everywhere else
    jumps = np.max(np.abs(np.diff(braking.angular_rate, axis=0)), axis=1) > 5e-3
    near_jump = np.convolve(jumps.astype(float), np.ones(3), mode="same")[: len(error)] > 0
    assert near_jump.sum() < 100
    assert np.max(error[~near_jump]) < 2e-5


def test_integrating_angular_rate_on_so3_recovers_attitude(braking: scenarios.Scenario) -> None:
    """Propagate R_{k+1} = R_k·exp(ω̄ dt) over 20 s and compare with the attitude truth (incl. cant, gradient)."""
    rotation = rotation_matrices(braking.attitude[[0]])[0]
    start, stop = 4000, 24000  # 4 s → 24 s: enters the canted left curve while braking
    rotation = rotation_matrices(braking.attitude[[start]])[0]
    omega = braking.angular_rate
    for k in range(start, stop):
        rotation = rotation @ rodrigues(0.5 * (omega[k] + omega[k + 1]) * braking.dt)
    truth = rotation_matrices(braking.attitude[[stop]])[0]
    error = rotation.T @ truth
    angle = math.acos(min(1.0, (np.trace(error) - 1) / 2))
    assert angle < 3e-5  # midpoint-rule propagation error over 20 000 steps
    assert abs(braking.attitude[stop, 0] - braking.attitude[start, 0]) > 0.05  # it did roll into the curve


def test_euler_rates_integrate_to_track_cant_and_gradient(braking_smooth: scenarios.Scenario) -> None:
    """Invert E(φ, θ) numerically, integrate the Euler rates: cant −asin(150/1500) and gradient atan(0.012)."""
    sc = braking_smooth
    phi, theta, _ = sc.attitude.T
    rates = np.empty_like(sc.angular_rate)
    for k in range(sc.n):
        c, s = math.cos(phi[k]), math.sin(phi[k])
        ct, st = math.cos(theta[k]), math.sin(theta[k])
        e = np.array([[1, 0, -st], [0, c, s * ct], [0, -s, c * ct]])
        rates[k] = np.linalg.solve(e, sc.angular_rate[k])
    integrated = sc.attitude[0] + np.concatenate(
        [[np.zeros(3)], np.cumsum(0.5 * (rates[1:] + rates[:-1]) * sc.dt, axis=0)])
    # trapezoidal integration over 60 s; the roll rate steps at clothoid ends cost O(step·dt) each
    assert np.max(np.abs(integrated[:, :2] - sc.attitude[:, :2])) < 1e-4
    cant = -math.asin(0.150 / 1.5)
    assert np.min(integrated[:, 0]) == pytest.approx(cant, abs=1e-4)
    assert np.max(integrated[:, 1]) == pytest.approx(math.atan(0.012), abs=1e-4)  # downhill: nose down, θ > 0
    assert np.min(phi) == pytest.approx(cant, abs=1e-12)  # the stored truth is the track's cant exactly
    assert np.max(theta) == pytest.approx(math.atan(0.012), abs=1e-12)
    # yaw rate in the arc of the R = 600 m left curve equals v·κ
    in_arc = np.abs(phi - cant) < 1e-12
    assert in_arc.sum() > 1000
    assert np.allclose(rates[in_arc, 2], sc.speed[in_arc] / 600.0, rtol=1e-9, atol=1e-12)


def test_cant_partly_compensates_lateral_acceleration(braking_smooth: scenarios.Scenario) -> None:
    sc = braking_smooth
    in_arc = np.abs(sc.attitude[:, 0] + math.asin(0.1)) < 1e-12
    centripetal = sc.speed[in_arc] ** 2 / 600.0
    expected = centripetal * math.cos(math.asin(0.1)) - GRAVITY * 0.1 * math.cos(math.atan(0.012))
    assert np.allclose(sc.specific_force[in_arc, 1], expected, atol=0.02)
    assert np.all(sc.specific_force[in_arc, 1] < centripetal)
    assert np.all(sc.angular_rate[in_arc, 2] > 0)  # left curve, yaw rate positive


def test_specific_force_at_rest_is_rotated_gravity(braking: scenarios.Scenario) -> None:
    stopped = np.flatnonzero((np.abs(braking.speed) < 1e-12) & (braking.t > 10))
    assert stopped.size > 5000  # several seconds of standstill at the end
    # skip 1 s after the stop: the C² speed spline rings (decaying ×0.27 per 10 ms knot) after the jerk step
    at_rest = stopped[braking.t[stopped] > braking.t[stopped[0]] + 1.0]
    rotation = rotation_matrices(braking.attitude[at_rest])
    expected = np.transpose(rotation, (0, 2, 1)) @ np.array([0.0, 0.0, GRAVITY])
    assert np.allclose(braking.specific_force[at_rest], expected, atol=1e-9)
    assert np.all(braking.specific_force[at_rest, 0] < 0)  # standing on a downhill: f_x < 0
    assert np.allclose(braking.angular_rate[at_rest], 0.0, atol=1e-12)


def test_uphill_at_rest_reads_positive_fx(traction: scenarios.Scenario) -> None:
    assert np.abs(traction.speed[:500]).max() < 1e-12
    theta = traction.attitude[:500, 1]
    assert theta == pytest.approx(-math.atan(0.01), abs=1e-3)  # uphill: nose up, θ < 0 (± static irregularity)
    assert np.all(traction.specific_force[:500, 0] > 0.05)
    expected = -GRAVITY * np.sin(theta)  # f_x = −g sin θ at rest
    assert np.allclose(traction.specific_force[:500, 0], expected, atol=1e-9)


def test_braking_fx_equals_commanded_deceleration_plus_grade(braking: scenarios.Scenario) -> None:
    """Full adhesion window: f_x mean = −0.7 − g sin θ; also = mean(dv/dt) − g·mean(sin θ) from speed/attitude."""
    window = (braking.t >= 7.0) & (braking.t <= 10.0)
    fx = braking.specific_force[window, 0].mean()
    grade = GRAVITY * math.sin(math.atan(0.012))
    assert fx == pytest.approx(-0.7 - grade, abs=0.02)
    acceleration = np.gradient(braking.speed, braking.dt)[window].mean()
    assert acceleration == pytest.approx(-0.7, abs=0.01)
    assert fx == pytest.approx(acceleration - GRAVITY * np.sin(braking.attitude[window, 1]).mean(), abs=0.01)


def test_braking_and_traction_shape(braking: scenarios.Scenario, traction: scenarios.Scenario) -> None:
    assert braking.speed[0] == pytest.approx(100 / 3.6)
    assert braking.duration == pytest.approx(60.0)
    assert traction.speed.max() >= 199.5 / 3.6
    assert traction.speed[0] == 0.0
    # degraded adhesion: WSP oscillation of a few tenths of m/s² in 1–3 Hz during braking in the low-μ patch
    fx = braking.specific_force[:, 0]
    spectrum = np.abs(np.fft.rfft(fx[15000:30000] - fx[15000:30000].mean()))
    freqs = np.fft.rfftfreq(15000, braking.dt)
    band = (freqs > 1.0) & (freqs < 3.2)
    assert freqs[np.argmax(spectrum * (freqs > 0.5))] == pytest.approx(2.0, abs=1.2)
    assert 2 * spectrum[band].max() / 15000 > 0.03
    # vibration content above 10 Hz exists while moving
    vertical = braking.specific_force[5000:9000, 2]
    high = np.abs(np.fft.rfft(vertical - vertical.mean()))[np.fft.rfftfreq(4000, braking.dt) > 10]
    assert high.max() > 1.0


def test_uniform_sampling_and_duration_override() -> None:
    sc = make_scenario("braking", sample_rate=250.0, duration=80.0)
    assert sc.n == 80 * 250 + 1
    assert np.allclose(np.diff(sc.t), 1 / 250, rtol=1e-12, atol=1e-12)
    assert sc.sample_rate == pytest.approx(250.0)
    assert np.abs(sc.speed[-1000:]).max() < 1e-9  # padded at rest
    low = make_scenario("braking", sample_rate=50.0)
    assert low.n == 60 * 50 + 1 and "resampled" in low.info


def test_seed_determinism() -> None:
    a = make_scenario("braking", sample_rate=200.0, seed=3)
    b = make_scenario("braking", sample_rate=200.0, seed=3)
    c = make_scenario("braking", sample_rate=200.0, seed=4)
    assert a.digest() == b.digest()
    assert a.digest() != c.digest()


def test_standstill() -> None:
    sc = make_scenario("standstill", sample_rate=100.0)
    assert np.allclose(sc.specific_force, [0, 0, GRAVITY], atol=1e-12)
    assert np.allclose(sc.angular_rate, 0.0, atol=1e-12)


@pytest.mark.parametrize(("name", "axis"), [("tilt-step", 0), ("tilt-step-y", 1)])
def test_tilt_steps(name: str, axis: int) -> None:
    sc = make_scenario(name, sample_rate=100.0)
    assert sc.duration == pytest.approx(40.0)
    assert sc.attitude is None
    step = sc.specific_force[:, axis]
    assert np.all(step[sc.t < 2.0 - 1e-9] == 0.0) and np.all(step[sc.t >= 2.0] == 0.3)
    assert np.all(sc.specific_force[:, 1 - axis] == 0.0)
    assert np.all(sc.specific_force[:, 2] == GRAVITY)
    assert np.all(sc.angular_rate == 0.0)


def test_chirp_covers_band() -> None:
    sc = make_scenario("chirp", sample_rate=200.0)
    signals = [sc.specific_force[:, 0], sc.specific_force[:, 1], *sc.angular_rate.T]
    peaks = [0.5, 0.5, 0.05, 0.05, 0.05]
    freqs = np.fft.rfftfreq(sc.n, sc.dt)
    lines = []
    for x, peak in zip(signals, peaks, strict=True):
        assert np.max(np.abs(x)) == pytest.approx(peak, rel=1e-9)
        power = np.abs(np.fft.rfft(x)) ** 2
        strong = freqs[power > 1e-3 * power.max()]
        lines.append(set(np.round(strong[freqs[power > 1e-1 * power.max()].size > 0:], 3)))
        assert strong.min() < 0.15 and strong.max() > 19.0
        for low in 0.1 * 2.0 ** np.arange(7):  # every octave 0.1–12.8 Hz (up to 25.6) carries excitation
            assert np.any((strong >= low) & (strong < 2 * low)), f"no excitation in [{low}, {2 * low}) Hz"
        assert power[freqs > 25].sum() < 1e-4 * power.sum()
    assert np.all(sc.specific_force[:, 2] == GRAVITY)


def test_service_hour_reduced_duration() -> None:
    sc = make_scenario("service-hour", sample_rate=500.0, duration=120.0)
    assert sc.n == 120 * 500 + 1
    assert np.abs(sc.speed[: 5 * 500]).max() < 1e-12  # starts with a dwell
    assert sc.speed.max() > 100 / 3.6
    assert sc.specific_force[:, 2].mean() == pytest.approx(GRAVITY, abs=0.1)
    assert np.all(np.isfinite(sc.specific_force)) and np.all(np.isfinite(sc.angular_rate))


@pytest.mark.parametrize("seed", [0, 5])
def test_service_hour_grades_and_adhesion_patches_span_the_whole_track(monkeypatch, seed) -> None:
    """The generated track (captured where the speed simulation would start) against the run's stated spacing:
    grade changes every 2–5 km from 500 m to the track's end (its length summed here from the elements:
    straights, and arc + two clothoids per curve), low-adhesion patches every 3–8 km (+ a 200–600 m patch)."""
    from pipeline.scenario.track import Straight, Track

    captured = {}

    class Captured(Exception):
        pass

    def track(elements, grades, *args, **kwargs):
        captured.update(elements=elements, grades=grades)
        return Track(elements, grades, *args, **kwargs)

    def capture(track, adhesion, *args):
        captured.update(track=track, adhesion=adhesion)
        raise Captured

    monkeypatch.setattr(scenarios, "Track", track)
    monkeypatch.setattr(scenarios, "_simulate_speed", capture)
    with pytest.raises(Captured):
        make_scenario("service-hour", sample_rate=500.0, seed=seed)
    length = sum(e.length if isinstance(e, Straight) else e.arc_length + 2 * e.transition_length
                 for e in captured["elements"])
    assert captured["track"].length == pytest.approx(length)
    assert length >= 160.0 / 3.6 * 3600.0 + 5000.0  # the run never leaves its track at 160 km/h
    grades = np.array([g.at for g in captured["grades"]])
    assert grades[0] == 500.0 and np.all(grades < length)
    assert np.all((np.diff(grades) >= 2000.0) & (np.diff(grades) <= 5000.0))
    assert length - grades[-1] <= 5000.0  # the last grade change is within one spacing of the end
    knots = captured["adhesion"].mu.knots
    patch_starts = knots[1::4]
    assert 1000.0 <= patch_starts[0] <= 4000.0 and np.all(patch_starts < length)
    assert np.all(np.diff(patch_starts) <= 600.0 + 8000.0)
    assert length - patch_starts[-1] <= 600.0 + 8000.0


def test_resample_keeps_band_and_constants() -> None:
    sc = make_scenario("chirp", sample_rate=1000.0)
    down = scenarios.resample(sc, 250.0)
    assert down.sample_rate == pytest.approx(250.0)
    assert np.allclose(down.specific_force[:, 2], GRAVITY, atol=1e-9)
    # the content below 20 Hz survives the anti-alias filter
    assert np.allclose(down.specific_force[:, 0], sc.specific_force[::4, 0][: down.n], atol=2e-3)
    odd = scenarios.resample(sc, 333.3)  # irrational-ish ratio → low-pass + interpolation path
    assert odd.n == int(60 * 333.3) + 1
    assert np.allclose(odd.specific_force[:, 2], GRAVITY, atol=1e-6)


@pytest.mark.parametrize(("knots", "values"), [([0.0, 1.0, 2.0], [1.0, 2.0]), ([0.0, 1.0], [1.0, 2.0, 3.0]),
                                               ([0.0, 2.0, 1.0], [1.0, 2.0, 3.0])])
def test_piecewise_linear_refuses_mismatched_or_decreasing_knots(knots, values):
    from pipeline.scenario.track import PiecewiseLinear

    with pytest.raises(ValueError, match="matching 1-D knots"):
        PiecewiseLinear(np.array(knots), np.array(values))


def test_carbody_kinematics_equal_finite_differences_of_the_carbody_pose() -> None:
    """Every term of track.carbody_kinematics against the pose it describes, built here independently: the
    centreline c(s) integrated from the hand-written curvature, cant and gradient knots (a left curve with its
    clothoids, a vertical curve from −1 % to +2 %), the carbody point p = c + y·n_h(ψ_t) + z·e_z, the attitude
    R = Rz(ψ) Ry(θ) Rx(φ) with vibration angles added; then f = Rᵀ(p̈ + g e_z) with p̈ by central differences and
    ω = (Rᵀ Ṙ)^∨ from R(t − h)ᵀ R(t + h). Samples next to a knot (κ' or θ' jumps) are left out."""
    from scipy.integrate import cumulative_trapezoid
    from scipy.spatial.transform import Rotation

    from pipeline.scenario.track import Curve, GradeChange, MotionBlock, Straight, Track, carbody_kinematics

    radius, cant, spacing = 100.0, 0.1, 1.5  # a tight curve: the y·ψ̇_t² term reaches 1e-3 m/s²
    track = Track([Straight(20.0), Curve(radius, 60.0, 40.0, cant), Straight(50.0)],
                  [GradeChange(at=30.0, gradient=0.02, vertical_radius=2000.0)], initial_gradient=-0.01)
    h = 1e-3
    t = np.arange(0.0, 14.0 + h / 2, h)
    s, v, a = 5.0 * t + 0.4 * t**2, 5.0 + 0.8 * t, np.full(t.size, 0.8)

    def wave(amplitude, frequency):  # value, first and second derivative of A·sin(2πft)
        w = 2 * np.pi * frequency
        return amplitude * np.sin(w * t), amplitude * w * np.cos(w * t), -amplitude * w * w * np.sin(w * t)

    y, z = wave(0.05, 1.3), wave(0.005, 2.1)
    roll, pitch, yaw = wave(0.01, 0.7)[:2], wave(0.008, 0.9)[:2], wave(0.006, 0.5)[:2]
    block = MotionBlock(s, v, a, y, z, roll, pitch, yaw)
    force, rate, attitude = carbody_kinematics(track, block, GRAVITY)

    curve_knots = [0.0, 20.0, 60.0, 120.0, 160.0, 210.0]
    kappa = np.interp(s, curve_knots, [0, 0, 1 / radius, 1 / radius, 0, 0])
    phi_t = -np.arcsin(np.interp(s, curve_knots, [0, 0, cant, cant, 0, 0]) / spacing)
    theta0, theta1 = np.arctan(0.01), -np.arctan(0.02)  # Ry positive is nose down: uphill is θ < 0
    grade_knots = [0.0, 30.0, 30.0 + 2000.0 * abs(theta1 - theta0)]
    theta_t = np.interp(s, grade_knots, [theta0, theta0, theta1])
    psi_t = cumulative_trapezoid(kappa * v, t, initial=0.0)  # ψ̇_t = v·κ
    tangent = np.column_stack([np.cos(theta_t) * np.cos(psi_t), np.cos(theta_t) * np.sin(psi_t), -np.sin(theta_t)])
    centre = cumulative_trapezoid(tangent * v[:, None], t, axis=0, initial=0.0)
    normal = np.column_stack([-np.sin(psi_t), np.cos(psi_t), np.zeros(t.size)])
    p = centre + y[0][:, None] * normal + np.outer(z[0], [0.0, 0.0, 1.0])
    phi, theta, psi = phi_t + roll[0], theta_t + pitch[0], psi_t + yaw[0]
    np.testing.assert_allclose(attitude, np.column_stack([phi, theta, psi]), atol=1e-6)
    rotation = Rotation.from_euler("ZYX", np.column_stack([psi, theta, phi]))  # Rz(ψ)·Ry(θ)·Rx(φ)

    inner = np.arange(1, t.size - 1)
    knots = np.array(curve_knots + grade_knots[1:])
    away = np.min(np.abs(s[inner, None] - knots[None, :]), axis=1) > 10 * h * v[inner]
    inner = inner[away]
    acceleration = (p[inner + 1] - 2 * p[inner] + p[inner - 1]) / h**2
    expected_force = rotation[inner].inv().apply(acceleration + [0.0, 0.0, GRAVITY])
    np.testing.assert_allclose(force[inner], expected_force, atol=2e-4)  # m/s², of |f| ≈ 9.8 and 1 m/s² lateral
    expected_rate = (rotation[inner - 1].inv() * rotation[inner + 1]).as_rotvec() / (2 * h)
    np.testing.assert_allclose(rate[inner], expected_rate, atol=2e-6)  # rad/s
    assert np.ptp(force[inner, 1]) > 0.5 and np.ptp(rate[inner, 2]) > 0.02  # the curve is in the window


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"sample_rate": 0.5}, "sample_rate=0.5 Hz is out of range"),
    ({"sample_rate": float("nan")}, "sample_rate=nan Hz"),
    ({"duration": 0.0}, r"duration=0.0 s is out of range; use a value in \(0, 86400\]"),
    ({"duration": 86400.5}, "duration=86400.5 s is out of range"),
    ({"duration": float("inf")}, "duration=inf s"),
    ({"duration": 0.01}, "duration=0.01 s gives fewer than 2 samples at 100.0 Hz"),
    ({"seed": True}, "seed=True must be an integer"),
    ({"seed": 1.0}, "seed=1.0 must be an integer"),
])
def test_make_scenario_refuses_each_bad_argument_naming_it(kwargs, message) -> None:
    with pytest.raises(InputError, match=message):
        make_scenario("standstill", **{"sample_rate": 100.0, **kwargs})


def test_make_scenario_limits_are_inclusive_and_resample_refuses_rates_it_cannot_use() -> None:
    """The edges themselves are accepted (1 Hz, 2 samples exactly, a numpy integer seed); resample refuses a rate
    ≤ 0 and one that leaves fewer than 2 samples; at the same rate it copies (ratio 1)."""
    assert make_scenario("standstill", sample_rate=100.0, duration=0.02).n == 3  # t = 0, 0.01, 0.02
    assert make_scenario("standstill", sample_rate=1.0, duration=5.0, seed=np.int64(3)).n == 6
    sc = make_scenario("standstill", sample_rate=100.0, duration=1.0)
    for rate in (0.0, -5.0, float("inf")):
        with pytest.raises(InputError, match="must be positive"):
            scenarios.resample(sc, rate)
    with pytest.raises(InputError, match="leaves fewer than 2 samples"):
        scenarios.resample(sc, 0.5)  # ⌊1 s · 0.5 Hz⌋ + 1 = 1 sample
    assert scenarios.resample(sc, 1.0).n == 2
    same = scenarios.resample(sc, 100.0)
    np.testing.assert_array_equal(same.specific_force, sc.specific_force)
    assert same.info["resampled"]["method"] == "resample_poly 1/1"


@pytest.mark.parametrize(("field", "value", "message"), [
    ("t", np.zeros(1), "at least 2 samples"), ("t", np.zeros((3, 1)), "1-D"),
    ("specific_force", np.zeros((3, 2)), r"specific_force must have shape \(3, 3\), got \(3, 2\)"),
    ("angular_rate", np.zeros((4, 3)), r"angular_rate must have shape \(3, 3\)"),
    ("attitude", np.zeros((3,)), r"attitude must have shape \(3, 3\)"),
    ("speed", np.zeros((3, 1)), r"speed must have shape \(3,\), got \(3, 1\)"),
])
def test_a_scenario_of_mismatched_shapes_is_refused_naming_the_field(field, value, message) -> None:
    arrays = {"t": np.arange(3.0), "specific_force": np.zeros((3, 3)), "angular_rate": np.zeros((3, 3)),
              "speed": np.zeros(3), "attitude": np.zeros((3, 3))}
    with pytest.raises(ValueError, match=message):
        scenarios.Scenario(name="x", **{**arrays, field: value})


def test_piecewise_linear_value_slope_and_integral_inside_and_outside_its_knots_by_hand() -> None:
    """y = 1 → 3 on [2, 4], then 3 → 3 on [4, 6]; constant outside: ∫₂ˣ y dx = (x − 2) + ½(x − 2)² on [2, 4] (4 at
    x = 4), 4 + 3(x − 4) beyond, and 1·(x − 2) before the first knot (negative); the slope is 0 outside."""
    from pipeline.scenario.track import PiecewiseLinear

    curve = PiecewiseLinear(np.array([2.0, 4.0, 6.0]), np.array([1.0, 3.0, 3.0]))
    x = np.array([-1.0, 2.0, 3.0, 4.0, 5.0, 8.0])
    np.testing.assert_allclose(curve.value(x), [1.0, 1.0, 2.0, 3.0, 3.0, 3.0])
    np.testing.assert_allclose(curve.slope(x), [0.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(curve.integral(x), [-3.0, 0.0, 1.5, 4.0, 7.0, 16.0])
    constant = PiecewiseLinear(np.array([5.0]), np.array([2.0]))  # one knot: a constant
    np.testing.assert_allclose(constant.integral(np.array([4.0, 7.0])), [-2.0, 4.0])


def test_traction_states_when_it_reaches_199_5_km_h(traction: scenarios.Scenario) -> None:
    """The info's time to reach 199.5 km/h is the first time the run's speed reaches 199.5/3.6 m/s, within one step
    of the speed dynamics' grid (the output's speed is interpolated from it); the train gains well under 1 km/h a
    second there, so a threshold 0.3 km/h off moves the time by more than a step."""
    stated = traction.info["time_to_reach_199_5_km_h_s"]
    first = traction.t[np.flatnonzero(traction.speed >= 199.5 / 3.6)[0]]
    assert stated == pytest.approx(first, abs=scenarios.DYNAMICS_STEP)
