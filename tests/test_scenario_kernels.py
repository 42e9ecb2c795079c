"""The compiled scenario kernels against independent oracles (closed-form sums, finite differences, a closed-form
braking law)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.scenario.speed_kernel import BRAKE, CRUISE, speed_kernel
from pipeline.scenario.vibration_kernel import evaluate_channel


def test_vibration_channel_matches_the_sum_of_sines_and_its_finite_differences() -> None:
    rng = np.random.default_rng(7)
    temporal = np.column_stack([rng.uniform(1e-3, 4e-3, 2), rng.uniform(3.0, 30.0, 2), rng.uniform(0, 6.0, 2)])
    spatial = np.column_stack([rng.uniform(1e-4, 3e-4, 3), rng.uniform(0.1, 3.0, 3), rng.uniform(0, 6.0, 3)])
    h = 1e-4
    t = np.arange(0.0, 2.0, h)
    v = 30.0 + 2.0 * t - 0.3 * t**2  # speed, its integral and derivatives in closed form
    s = 30.0 * t + t**2 - 0.1 * t**3
    a = 2.0 - 0.6 * t
    jerk = np.full_like(t, -0.6)
    reference_speed = 55.0
    e, de, dde = v / reference_speed, a / reference_speed, jerk / reference_speed
    x, dx, ddx = evaluate_channel(temporal, spatial, t, s, v, a, e, de, dde)
    expected = sum(e * A * np.sin(w * t + p) for A, w, p in temporal)
    expected = expected + sum(A * np.sin(k * s + p) for A, k, p in spatial)
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-15)
    inner = slice(2, -2)
    np.testing.assert_allclose(dx[inner], np.gradient(x, h)[inner], rtol=0, atol=1e-6 * np.max(np.abs(dx)))
    np.testing.assert_allclose(ddx[inner], np.gradient(dx, h)[inner], rtol=0, atol=1e-5 * np.max(np.abs(ddx)))


def test_speed_kernel_brakes_at_the_target_deceleration_on_a_flat_track_without_resistance() -> None:
    """Cruise 1 s, then brake at 0.7 m/s²: after the jerk ramp the speed falls linearly at 0.7 m/s² (DESIGN: the
    brake controller compensates grade and resistance) and the train stops and stays stopped."""
    h, steps, v0, deceleration, jerk_limit = 0.01, 6000, 30.0, 0.7, 0.8
    flat = np.zeros(100_000)
    grip = np.full(100_000, 9.81)  # μ·g far above the demand: no wheel-slide protection
    speeds = speed_kernel(
        steps, h, v0, flat, grip, flat.size - 2, np.array([CRUISE, BRAKE]), np.array([v0, 0.0]),
        np.array([1.0, 0.0]), np.array([0.7, deceleration]), np.zeros(3), jerk_limit, 0.6, 24.0, 0.1, 0.2, 0.05,
        2.0, 6.0, 0.0, 0.0,
    )
    np.testing.assert_allclose(speeds[:100], v0, rtol=0, atol=1e-12)  # cruise holds the speed exactly
    ramp = int(np.ceil(deceleration / jerk_limit / h)) + 2
    window = slice(100 + ramp + 1, 100 + ramp + 1500)
    slope = np.diff(speeds[window]) / h
    np.testing.assert_allclose(slope, -deceleration, rtol=0, atol=1e-9)
    assert speeds[-1] == 0.0 and np.all(np.diff(speeds) <= 1e-12)


def test_vibration_channel_rotation_and_exact_paths_match_the_closed_form_sum() -> None:
    """Long run (re-anchoring every ANCHOR_SAMPLES), argument increments on both sides of SMALL_ANGLE (a 0.2 s
    step at ω up to 30 rad/s takes the exact path, 1 ms the Taylor rotation), non-uniform distance steps."""
    from pipeline.scenario.vibration_kernel import ANCHOR_SAMPLES, SMALL_ANGLE

    rng = np.random.default_rng(11)
    temporal = np.column_stack([rng.uniform(1e-3, 4e-3, 3), [0.5, 6.0, 30.0], rng.uniform(0, 6.0, 3)])
    spatial = np.column_stack([rng.uniform(1e-4, 3e-4, 4), [0.1, 1.0, 3.0, 3.1], rng.uniform(0, 6.0, 4)])
    for h in (1e-3, 0.2):
        t = np.arange(0.0, 600.0, h)
        v = 40.0 + 10.0 * np.sin(0.01 * t)
        s = 40.0 * t + 1000.0 * (1.0 - np.cos(0.01 * t))
        a = 0.1 * np.cos(0.01 * t)
        e = v / 55.0
        x, _, _ = evaluate_channel(temporal, spatial, t, s, v, a, e, a / 55.0, np.zeros_like(t), False)
        expected = sum(e * A * np.sin(w * t + p) for A, w, p in temporal)
        expected = expected + sum(A * np.sin(k * s + p) for A, k, p in spatial)
        # the closed form's own argument rounding is |ω t|·2⁻⁵³ ≈ 2e-12 rad at 600 s: 1e-14 of the amplitudes
        np.testing.assert_allclose(x, expected, rtol=0, atol=5e-14)
        largest_step = np.max(np.abs(np.diff(s))) * spatial[:, 1].max()
        assert (largest_step > SMALL_ANGLE) == (h > 0.1) and t.size > 10 * ANCHOR_SAMPLES


def test_vibration_channels_in_threads_equal_one_at_a_time() -> None:
    from pipeline.scenario.vibration_kernel import PARALLEL_SAMPLES, evaluate_channels

    rng = np.random.default_rng(2)
    t = np.arange(PARALLEL_SAMPLES + 5) * 1e-3
    v = 30.0 + t
    s, a = 30.0 * t + 0.5 * t**2, np.ones_like(t)
    rows = [(np.column_stack([rng.uniform(1e-3, 4e-3, 2), rng.uniform(3.0, 30.0, 2), rng.uniform(0, 6.0, 2)]),
             np.column_stack([rng.uniform(1e-4, 3e-4, 3), rng.uniform(0.1, 3.0, 3), rng.uniform(0, 6.0, 3)]))
            for _ in range(5)]
    threaded = evaluate_channels(rows, t, s, v, a, v / 55, a / 55, np.zeros_like(t))
    for (temporal, spatial), got in zip(rows, threaded, strict=True):
        expected = evaluate_channel(temporal, spatial, t, s, v, a, v / 55, a / 55, np.zeros_like(t))
        assert all(np.array_equal(x, y) for x, y in zip(got, expected, strict=True))


def test_speed_kernel_without_a_plan_keeps_a_moving_train_cruising_and_a_stopped_one_at_rest() -> None:
    """Past the end of its plan (here: an empty plan) a moving train cruises at its speed and a stopped one dwells.
    Flat track, no resistance: cruise demand 0.4·(target − v) = 0, so the speed stays exactly the start speed."""
    flat = np.zeros(1000)
    grip = np.full(1000, 9.81)
    none_f, none_i = np.zeros(0), np.zeros(0, dtype=np.int64)
    for start_speed in (25.0, 0.0):
        speeds = speed_kernel(
            500, 0.01, start_speed, flat, grip, flat.size - 2, none_i, none_f, none_f, none_f, np.zeros(3), 0.8,
            0.6, 24.0, 0.1, 0.2, 0.05, 2.0, 6.0, 0.0, 0.0,
        )
        np.testing.assert_array_equal(speeds, np.full(500, start_speed))


def test_cruise_above_its_target_slows_at_the_capped_rate_then_holds_the_target() -> None:
    """Cruise at 20 m/s from 25 m/s, flat track, no resistance: the demand 0.4·(target − v) is capped at −0.3 m/s²,
    so after the jerk ramp the speed falls at 0.3 m/s² until within 0.75 m/s of the target, then approaches it
    exponentially (rate 0.4 /s) and holds it."""
    h, jerk_limit = 0.01, 0.8
    flat = np.zeros(100_000)
    grip = np.full(100_000, 9.81)
    speeds = speed_kernel(
        6000, h, 25.0, flat, grip, flat.size - 2, np.array([CRUISE]), np.array([20.0]), np.array([np.inf]),
        np.array([0.7]), np.zeros(3), jerk_limit, 0.6, 24.0, 0.1, 0.2, 0.05, 2.0, 6.0, 0.0, 0.0,
    )
    ramp = int(np.ceil(0.3 / jerk_limit / h)) + 2
    capped = (speeds > 20.0 + 0.75 + 0.1) & (np.arange(speeds.size) > ramp)
    np.testing.assert_allclose(np.diff(speeds)[capped[:-1]] / h, -0.3, atol=1e-9)
    assert speeds[-1] == pytest.approx(20.0, abs=1e-3)
