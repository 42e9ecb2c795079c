"""The Bode plots' responses composed on the grid (``app.plots.bode_responses``, issue 19 item 2) against the
pipeline's transfer-function algebra (``pipeline.washout.modes``: polynomial products and sums in python-control),
an independent route to the same H(j2πf); and the Bode's y range kept while new curves fit it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app import panels, plots
from pipeline.washout import responses
from pipeline.washout.filters import FilterParams, evaluate_tf, filter_tf
from pipeline.washout.modes import (
    AccelWashoutParams,
    accel_path_tf,
    drift_tf,
    tilt_tf,
    translation_highpass_tf,
    translation_tf,
)

HZ = np.logspace(-3, 2, 301)


def pipeline_responses(params: AccelWashoutParams) -> list[np.ndarray]:
    systems = [translation_tf(params, "x"), translation_tf(params, "y"), translation_tf(params, "z"),
               tilt_tf(params, "x"), tilt_tf(params, "y"), drift_tf(params),
               accel_path_tf(params, "x"), accel_path_tf(params, "y")]
    return [evaluate_tf(system, HZ) for system in systems]


SETS = {
    "default": AccelWashoutParams(),
    "classical": AccelWashoutParams(split="classical"),
    "roll-off 1": AccelWashoutParams(tilt_rolloff=1),
    "orders 1 and 3": AccelWashoutParams(translation_x=FilterParams(order=1, cutoff_hz=0.3, damping=0.7),
                                         translation_y=FilterParams(order=3, cutoff_hz=1.7, damping=0.4, gain=0.6),
                                         drift_cutoff_hz=0.1, drift_damping=0.7),
    "no translation on y": AccelWashoutParams(translation_y=FilterParams(order=2, cutoff_hz=0.8, gain=0.0)),
    "classical, order 3 tilt": dataclasses.replace(
        AccelWashoutParams(split="classical"), tilt_x=FilterParams(order=3, cutoff_hz=0.2, damping=0.9, gain=0.8)),
}


@pytest.mark.parametrize("name", list(SETS))
def test_composed_responses_equal_the_transfer_function_algebra(name: str) -> None:
    params = SETS[name]
    fast, slow = plots.bode_responses(params, HZ), pipeline_responses(params)
    assert len(fast) == len(slow) == len(plots.BODE_LABELS) - 1
    for label, a, b in zip(plots.BODE_LABELS[1:], fast, slow, strict=True):
        scale = np.maximum(np.abs(b), 1e-6)  # relative where the response is not ~0 (high-passes at 1 mHz)
        assert np.max(np.abs(a - b) / scale) < 1e-8, label


def test_complementary_path_is_one_and_classical_is_not() -> None:
    """Hand check: the complementary split sums to exactly 1 (translation + tilt); the classical one leaves the
    crossover error (|path| ≠ 1 near the cutoffs)."""
    path = plots.bode_responses(SETS["default"], HZ)[6]
    assert np.max(np.abs(path - 1.0)) < 1e-12
    assert np.max(np.abs(plots.bode_responses(SETS["classical"], HZ)[6] - 1.0)) > 0.1


def test_steady_range_keeps_a_range_the_new_data_fill() -> None:
    assert panels.steady_range(None, (0.0, 1.0)) == (0.0, 1.0)
    assert panels.steady_range((-1.0, 1.0), (-0.8, 0.9)) == (-1.0, 1.0)  # fits, fills 85 %: kept
    assert panels.steady_range((-1.0, 1.0), (-0.2, 0.3)) == (-0.2, 0.3)  # fills 25 %: a new range
    assert panels.steady_range((-1.0, 1.0), (-0.5, 1.2)) == (-0.5, 1.2)  # outgrows it: a new range


BLOCKS = [FilterParams(order=order, cutoff_hz=cutoff, damping=damping, gain=gain)
          for order, cutoff, damping, gain in ((1, 0.3, 0.7, 1.0), (2, 0.8, 0.4, 0.6), (3, 1.7, 0.9, 1.3),
                                               (2, 5.0, 1.5, 0.0))]


@pytest.mark.parametrize("kind", ["highpass", "lowpass"])
def test_block_formulas_equal_their_transfer_functions(kind: str) -> None:
    """``pipeline.washout.responses`` (the formulas at s = j2πf) against ``filter_tf`` / ``drift_tf`` /
    ``translation_highpass_tf`` evaluated by their polynomial coefficients, per order, both kinds."""
    s = responses.laplace_points(HZ)
    for block in BLOCKS:
        direct, oracle = responses.filter_response(block, kind, s), evaluate_tf(filter_tf(block, kind), HZ)
        assert np.max(np.abs(direct - oracle) / np.maximum(np.abs(oracle), 1e-6)) < 1e-8, block
    for params in SETS.values():
        for axis in "xyz":
            oracle = evaluate_tf(translation_highpass_tf(params, axis), HZ)
            direct = responses.translation_highpass_response(params, axis, s)
            assert np.max(np.abs(direct - oracle) / np.maximum(np.abs(oracle), 1e-6)) < 1e-8, axis
        oracle = evaluate_tf(drift_tf(params), HZ)
        assert np.max(np.abs(responses.drift_response(params, s) - oracle) / np.maximum(np.abs(oracle), 1e-6)) < 1e-8


def test_block_formulas_by_hand() -> None:
    """Hand values: a first-order high-pass is 1/√2 at its cutoff with +45°; a second-order low-pass with ζ = 0.5
    is K/(2jζ) = −jK at its cutoff (|H| = 1/(2ζ) = 1, −90°)."""
    hp = responses.filter_response(FilterParams(order=1, cutoff_hz=2.0), "highpass", responses.laplace_points([2.0]))
    assert abs(hp[0] - (0.5 + 0.5j)) < 1e-12
    lp = responses.filter_response(FilterParams(order=2, cutoff_hz=0.5, damping=0.5, gain=0.8), "lowpass",
                                   responses.laplace_points([0.5]))
    assert abs(lp[0] - (-0.8j)) < 1e-12
