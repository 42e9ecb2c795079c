"""The Bode plots' python time per new washout set (issue 19 item 2), in one process: python-control's route (the
blocks' transfer functions built, then evaluated by their coefficients) against :mod:`pipeline.washout.responses`
(the formulas at s = j2πf, what ``app.plots.bode_responses`` uses now), and the whole ``bode_data`` (dB, phase,
cutoff markers) the page is sent.

    PYTHONPATH=$PWD .venv/bin/python bench/bench_bode.py
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app import plots  # noqa: E402
from pipeline.washout.filters import evaluate_tf, filter_tf  # noqa: E402
from pipeline.washout.modes import AccelWashoutParams, drift_tf, translation_highpass_tf  # noqa: E402


def control_route(params: AccelWashoutParams, hz: np.ndarray) -> list[np.ndarray]:
    """The responses as ``bode_responses`` composed them before: from python-control transfer functions."""
    drift = evaluate_tf(drift_tf(params), hz)
    translation = {a: evaluate_tf(translation_highpass_tf(params, a), hz) * drift for a in "xyz"}
    if params.split == "complementary":
        tilt = {a: 1.0 - translation[a] for a in "xy"}
    else:
        tilt = {a: evaluate_tf(filter_tf(getattr(params, f"tilt_{a}"), "lowpass"), hz) for a in "xy"}
    return [translation["x"], translation["y"], translation["z"], tilt["x"], tilt["y"], drift,
            translation["x"] + tilt["x"], translation["y"] + tilt["y"]]


def main(count: int = 40) -> None:
    base = AccelWashoutParams()
    sets = [dataclasses.replace(base, translation_x=dataclasses.replace(base.translation_x, cutoff_hz=0.3 + 0.01 * k))
            for k in range(count)]
    hz = np.union1d(plots.BODE_HZ, [0.5])
    old: list[float] = []
    new: list[float] = []
    whole: list[float] = []
    for params in sets:
        start = time.perf_counter()
        control_route(params, hz)
        old.append(time.perf_counter() - start)
        start = time.perf_counter()
        plots.bode_responses(params, hz)
        new.append(time.perf_counter() - start)
        start = time.perf_counter()
        plots.bode_data(params, hz)  # not the default grid: not cached
        whole.append(time.perf_counter() - start)
    print(f"grid {hz.size} points, {count} new washout sets, medians: control.tf route "
          f"{1e3 * statistics.median(old):.2f} ms, formulas {1e3 * statistics.median(new):.2f} ms, "
          f"bode_data (dB, phase, markers) {1e3 * statistics.median(whole):.2f} ms")


if __name__ == "__main__":
    main()
