"""Results of the rig package that are computed and were never asserted (issue 22: unseen mutation score), each
against an independent oracle: finite differences of the written samples, the budgets stated in the module
docstrings worked out by hand, and the documented file contents."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pipeline.kinematics.robots import load_robot
from pipeline.rig.excitation import ExcitationParams, make_excitation, playback_notes, write_excitation


@pytest.fixture(scope="module")
def ur10():
    return load_robot("ur10")


@pytest.fixture(scope="module")
def excitation(ur10):
    params = ExcitationParams(period=0.008, duration=6.0, fade=1.0, reversal_segment=4.0, seed=3)
    return make_excitation(ur10, params)


def test_each_joint_is_scaled_until_the_first_of_its_three_budgets_is_reached(ur10, excitation) -> None:
    """Peak |q − neutral| ≤ min(½ margin, 5°), peak speed ≤ ½ v_max and acceleration ≤ ½ a_max, by first and
    second differences of the samples (8 ms), and one of the three is reached exactly on every joint; the stated
    uses are those peaks over the limits."""
    period = excitation.params.period
    q = excitation.q
    neutral = ur10.neutral_q
    margin = np.minimum(neutral - ur10.q_min, ur10.q_max - neutral)
    budget = np.minimum(0.5 * margin, math.radians(5.0))
    head = int(round(6.0 / period)) + 1  # the multisine part
    position = np.abs(q[:head] - neutral).max(axis=0)
    speed = np.abs(np.diff(q[:head], axis=0)).max(axis=0) / period
    acceleration = np.abs(np.diff(q[:head], 2, axis=0)).max(axis=0) / period**2
    use = np.column_stack([position / budget, speed / (0.5 * ur10.v_max), acceleration / (0.5 * ur10.a_max)])
    assert np.all(use <= 1.0 + 1e-9)
    np.testing.assert_allclose(use.max(axis=1), 1.0, rtol=1e-9)
    whole_speed = np.abs(np.diff(q, axis=0)).max(axis=0) / period
    whole_acceleration = np.abs(np.diff(q, 2, axis=0)).max(axis=0) / period**2
    np.testing.assert_allclose(excitation.position_use, np.abs(q - neutral).max(axis=0) / margin, rtol=1e-12)
    np.testing.assert_allclose(excitation.speed_use, whole_speed / ur10.v_max, rtol=1e-12)
    np.testing.assert_allclose(excitation.acceleration_use, whole_acceleration / ur10.a_max, rtol=1e-12)
    np.testing.assert_allclose(np.diff(excitation.t), period, rtol=1e-12)
    assert excitation.t.size == q.shape[0] == head + 6 * 500 and excitation.joint_names == ur10.joint_names


def test_the_reversal_segments_peak_at_a_tenth_of_the_speed_limit_unless_another_budget_binds(ur10,
                                                                                               excitation) -> None:
    """Slow sines at 0.5 Hz in a fade of one period (2 s) at each end of 4 s: the joint's peak speed is
    0.1·v_max, or its position or acceleration budget is reached instead."""
    period = excitation.params.period
    head = int(round(6.0 / period)) + 1
    neutral = ur10.neutral_q
    margin = np.minimum(neutral - ur10.q_min, ur10.q_max - neutral)
    budget = np.minimum(0.5 * margin, math.radians(5.0))
    for j in range(6):
        segment = excitation.q[head + 500 * j: head + 500 * (j + 1), j]
        speed = np.abs(np.diff(segment)).max() / period
        acceleration = np.abs(np.diff(segment, 2)).max() / period**2
        uses = (np.abs(segment - neutral[j]).max() / budget[j], speed / (0.1 * ur10.v_max[j]),
                acceleration / (0.5 * ur10.a_max[j]))
        assert max(uses) == pytest.approx(1.0, rel=1e-9) and all(u <= 1.0 + 1e-9 for u in uses), (j, uses)
        assert segment[-1] == pytest.approx(neutral[j], abs=1e-12)  # the fade ends the segment on the neutral pose
        # the fade is a raised cosine over one period (2 s) at each end: a quarter period in, ≤ half the envelope
        quarter = segment[int(round(0.5 / period)) - 1] - neutral[j]
        assert abs(quarter) <= 0.5 * np.abs(segment - neutral[j]).max() + 1e-12


@pytest.mark.parametrize(("period", "milliseconds", "rate"), [(0.008, "8", "125"), (0.002, "2", "500")])
def test_playback_notes_state_the_rows_period_and_rate(period, milliseconds, rate) -> None:
    notes = playback_notes("ur10", period)
    assert f"one row per {milliseconds}-ms controller cycle" in notes
    assert f"`servoj(q, t={period:g}, lookahead_time=0.03, gain=300)` at {rate} Hz" in notes
    assert f"`actual_q` (measured) at {rate} Hz" in notes and "C4G" not in notes
    comau = playback_notes("smart_six")
    assert "## Comau C4G Open (SMART SiX)" in comau and "one row per 2-ms controller cycle" in comau
    assert "servoj" not in comau


def test_written_excitation_files_hold_the_trajectory_its_controller_copy_and_its_limits(ur10, excitation,
                                                                                           tmp_path) -> None:
    paths = write_excitation(ur10, tmp_path, excitation=excitation)
    assert sorted(p.name for p in paths.values()) == ["README.md", "excitation.csv", "excitation.json",
                                                      "excitation_controller_deg.csv"]
    table = np.loadtxt(paths["urdf"], delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 0], excitation.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(table[:, 1:], excitation.q, rtol=0, atol=1e-11)  # %.12g
    controller = np.loadtxt(paths["controller"], delimiter=",", skiprows=1)
    np.testing.assert_allclose(controller[:, 1:], np.rad2deg(excitation.q), rtol=1e-11)  # UR: sign +1, offset 0
    meta = json.loads(paths["meta"].read_text())
    assert meta["robot"] == "ur10" and meta["neutral_q"] == ur10.neutral_q.tolist()
    assert meta["params"]["period"] == 0.008 and meta["params"]["reversal_segment"] == 4.0
    assert meta["peak_use_of_limits"] == {"position_margin": np.round(excitation.position_use, 4).tolist(),
                                          "speed": np.round(excitation.speed_use, 4).tolist(),
                                          "acceleration": np.round(excitation.acceleration_use, 4).tolist()}
    assert "one row per 8-ms controller cycle" in paths["readme"].read_text()


@pytest.mark.parametrize("binding", ["position", "speed", "acceleration"])
def test_a_small_enough_fraction_makes_its_budget_the_one_reached_on_every_joint(ur10, binding) -> None:
    """With one fraction at 1 %, that budget binds on every joint: its use is exactly 1 % (the position's of
    the margin, as long as 1 % of the margin is below 5°, and with lines up to 1 Hz only: above, the
    acceleration binds first), by finite differences of the samples."""
    fractions = {"position_fraction": 0.5, "speed_fraction": 0.5, "acceleration_fraction": 0.5}
    fractions[f"{binding}_fraction"] = 0.01
    band = {"f_max": 1.0, "lines": 5} if binding == "position" else {}
    params = ExcitationParams(period=0.008, duration=6.0, fade=1.0, **fractions, **band)
    result = make_excitation(ur10, params)
    q, period, neutral = result.q, params.period, ur10.neutral_q
    margin = np.minimum(neutral - ur10.q_min, ur10.q_max - neutral)
    measured = {"position": np.abs(q - neutral).max(axis=0) / margin,
                "speed": np.abs(np.diff(q, axis=0)).max(axis=0) / period / ur10.v_max,
                "acceleration": np.abs(np.diff(q, 2, axis=0)).max(axis=0) / period**2 / ur10.a_max}
    assert np.all(0.01 * margin < math.radians(5.0))
    np.testing.assert_allclose(measured[binding], 0.01, rtol=1e-9)
    for other in set(measured) - {binding}:
        assert np.all(measured[other] <= 0.5 + 1e-9)
