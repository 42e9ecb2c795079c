"""uPlot data builders: pure functions from a pipeline result (or parameters) to arrays (no viser imports).

Every builder returns ``(data, labels)``: a tuple of 1-D float arrays — x first — ready for
``GuiUplotHandle.data``, and the series labels. Long series are decimated with a min/max envelope so that
every plot stays below :data:`MAX_POINTS` points per series and narrow peaks survive.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from pipeline.evaluation.metrics import CHANNELS
from pipeline.washout import responses
from pipeline.washout.modes import AccelWashoutParams

MAX_POINTS = 2000
"""Points per series after decimation (two per bin: the bin's minimum and maximum): two per pixel column of the
widest time plot (the ~900 px drawing area of the analysis panel, ``app.layout_view.ANALYSIS_WIDTHS``), so
every column keeps its extremes; 4000 sent twice the data for no visible difference (issue 19 item 2)."""

BODE_HZ = np.logspace(-2.5, math.log10(50.0), 400)
"""Frequency grid of the Bode plots, Hz."""

PlotData = tuple[tuple[np.ndarray, ...], tuple[str, ...]]


def minmax_decimate(x: np.ndarray, ys: Sequence[np.ndarray], max_points: int = MAX_POINTS) -> tuple[np.ndarray, ...]:
    """Envelope decimation: per bin of samples keep each series' min and max, in the order they occur.

    The shared x of a bin's two points are the bin's first and last sample times, so every series keeps its
    peaks (a spike one sample wide still shows) and the x axis stays sorted.
    """
    x = np.asarray(x, dtype=float)
    columns = [np.asarray(y, dtype=float) for y in ys]
    n = x.shape[0]
    if n <= max_points:
        return (x, *columns)
    bins = max(1, max_points // 2)
    size = int(math.ceil(n / bins))
    bins = int(math.ceil(n / size))
    pad = bins * size - n
    edges = np.arange(bins) * size
    last = np.minimum(edges + size - 1, n - 1)
    x_out = np.empty(2 * bins)
    x_out[0::2] = x[edges]
    x_out[1::2] = x[last]
    out = [x_out]
    for y in columns:
        padded = np.concatenate([y, np.full(pad, y[-1])]).reshape(bins, size)
        i_min = padded.argmin(axis=1)
        i_max = padded.argmax(axis=1)
        lo = padded[np.arange(bins), i_min]
        hi = padded[np.arange(bins), i_max]
        first = np.where(i_min <= i_max, lo, hi)
        second = np.where(i_min <= i_max, hi, lo)
        y_out = np.empty(2 * bins)
        y_out[0::2] = first
        y_out[1::2] = second
        out.append(y_out)
    return tuple(out)


def _db(response: np.ndarray) -> np.ndarray:
    return 20.0 * np.log10(np.maximum(np.abs(response), 1e-12))


def _phase_deg(response: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(np.angle(response)))


BODE_LABELS = (
    "f (Hz)",
    "translation x",
    "translation y",
    "translation z",
    "tilt x",
    "tilt y",
    "drift comp.",
    "path x (transl.+tilt)",
    "path y (transl.+tilt)",
)


def bode_responses(params: AccelWashoutParams, hz: np.ndarray = BODE_HZ) -> list[np.ndarray]:
    """Complex responses of every block and of the whole accel-mode path, in the order of :data:`BODE_LABELS`.

    Composed from the blocks' own responses on the grid (:mod:`pipeline.washout.responses`: their formulas at
    s = j2πf), not by transfer-function algebra (issue 19 item 2: the python-control products and sums of
    :func:`~pipeline.washout.modes.translation_tf`, ``tilt_tf`` and ``accel_path_tf`` cost ~60 ms a washout set;
    even the blocks' own ``control.tf`` objects, evaluated by their coefficients, cost 51–64 ms at load 15–18 against
    0.27 ms for the formulas, ``bench/bench_bode.py``; the Bode's budget is 100 ms): translation K·HP·HPd is
    the product of the high-pass's and the drift compensator's responses; the complementary tilt 1 − K·HP·HPd
    (``tilt_tf``'s (den − num)/den); the classical tilt K_t·LP; the path translation + tilt (``accel_path_tf``).
    ``tests/test_bode_fast.py`` checks them against the pipeline's transfer functions."""
    s = responses.laplace_points(hz)
    drift = responses.drift_response(params, s)
    translation = {axis: responses.translation_highpass_response(params, axis, s) * drift for axis in "xyz"}
    if params.split == "complementary":
        tilt = {axis: 1.0 - translation[axis] for axis in "xy"}
    else:
        tilt = {axis: responses.filter_response(getattr(params, f"tilt_{axis}"), "lowpass", s) for axis in "xy"}
    return [translation["x"], translation["y"], translation["z"], tilt["x"], tilt["y"], drift,
            translation["x"] + tilt["x"], translation["y"] + tilt["y"]]


def block_cutoffs(params: AccelWashoutParams) -> tuple[float, ...]:
    """Cutoff (Hz) of each block in the order of :data:`BODE_LABELS` (paths: the translation x / y cutoff)."""
    x, y = params.translation_x.cutoff_hz, params.translation_y.cutoff_hz
    return (x, y, params.translation_z.cutoff_hz, params.tilt_x.cutoff_hz, params.tilt_y.cutoff_hz,
            params.drift_cutoff_hz, x, y)


def bode_data(params: AccelWashoutParams, hz: np.ndarray = BODE_HZ) -> tuple[PlotData, PlotData]:
    """(magnitude in dB, phase in degrees) of every washout block and of the accel-mode path, plus one marker
    series ("cutoff") that is a dot on each filter block's curve at that block's cutoff and NaN elsewhere (the
    cutoffs are added to the frequency grid so the dots sit exactly on them).

    On the default grid the result is cached by the (frozen, hashable) parameters: the transfer-function algebra
    costs a few ms (:func:`bode_responses`), and a control dragged back and forth revisits the same sets."""
    if hz is BODE_HZ:
        return _bode_data_on_default_grid(params)
    return _bode_data(params, hz)


@functools.lru_cache(maxsize=64)
def _bode_data_on_default_grid(params: AccelWashoutParams) -> tuple[PlotData, PlotData]:
    result = _bode_data(params, BODE_HZ)
    for arrays, _labels in result:
        for array in arrays:
            array.flags.writeable = False  # shared by every caller of the cache: nobody may change it
    return result


def _bode_data(params: AccelWashoutParams, hz: np.ndarray) -> tuple[PlotData, PlotData]:
    cutoffs = block_cutoffs(params)
    hz = np.union1d(hz, np.array(cutoffs[:6]))
    responses = bode_responses(params, hz)
    magnitude = [_db(r) for r in responses]
    phase = [_phase_deg(r) for r in responses]
    mag_marker = np.full(hz.shape, np.nan)
    phase_marker = np.full(hz.shape, np.nan)
    for block, cutoff in enumerate(cutoffs[:6]):
        if block in (3, 4) and params.split == "complementary":
            continue  # the Tilt x/y low-pass cutoffs are used by the classical split only
        k = int(np.searchsorted(hz, cutoff))
        if np.isnan(mag_marker[k]):
            mag_marker[k], phase_marker[k] = magnitude[block][k], phase[block][k]
    labels = (*BODE_LABELS, "cutoff")
    return ((hz, *magnitude, mag_marker), labels), ((hz, *phase, phase_marker), labels)


def spectra_data(
    frequency: np.ndarray, gain: np.ndarray, coherence: np.ndarray, channels: Sequence[int], band_hz: float,
    max_hz: float = math.inf,
) -> PlotData:
    """Measured |H| (linear) and coherence of the judged ``channels`` over frequency up to ``max_hz`` (the x
    range ends where the curves end), plus a step at ``band_hz`` (1 inside the judged band, 0 above) that marks
    the band edge."""
    keep = (frequency > 0) & (frequency <= max_hz)
    f = frequency[keep]
    columns: list[np.ndarray] = []
    labels = ["f (Hz)"]
    for index in channels:
        columns.append(np.nan_to_num(gain[index, keep], nan=0.0, posinf=0.0))
        labels.append(f"|H| {CHANNELS[index]}")
    for index in channels:
        columns.append(np.nan_to_num(coherence[index, keep], nan=0.0))
        labels.append(f"coherence {CHANNELS[index]}")
    columns.append(np.where(f <= band_hz, 1.0, 0.0))
    labels.append(f"{band_hz:g} Hz band")
    return minmax_decimate(f, columns), tuple(labels)


def joint_position_data(
    t: np.ndarray, q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, names: Sequence[str]
) -> PlotData:
    """Joint positions as a fraction of their range: −1 and +1 are the limits, 0 the middle."""
    middle = 0.5 * (q_max + q_min)
    half = np.maximum(0.5 * (q_max - q_min), 1e-9)
    scaled = (q - middle) / half
    limit = np.ones_like(t)
    columns = [scaled[:, i] for i in range(q.shape[1])] + [limit, -limit]
    labels = ("t (s)", *names, "upper limit", "lower limit")
    return minmax_decimate(t, columns), labels


def joint_speed_data(t: np.ndarray, dq: np.ndarray, v_max: np.ndarray, names: Sequence[str]) -> PlotData:
    """|q̇| / speed limit per joint (1 = the limit)."""
    ratio = np.abs(dq) / np.maximum(v_max, 1e-9)
    columns = [ratio[:, i] for i in range(dq.shape[1])] + [np.ones_like(t)]
    labels = ("t (s)", *names, "limit")
    return minmax_decimate(t, columns), labels


def joint_acceleration_data(t: np.ndarray, ddq: np.ndarray, a_max: np.ndarray, names: Sequence[str]) -> PlotData:
    """|q̈| / acceleration limit per joint (1 = the limit) — the quantity the verdict judges."""
    ratio = np.abs(ddq) / np.maximum(a_max, 1e-9)
    columns = [ratio[:, i] for i in range(ddq.shape[1])] + [np.ones_like(t)]
    labels = ("t (s)", *names, "limit")
    return minmax_decimate(t, columns), labels


def with_cursor(data: tuple[np.ndarray, ...], t: float, column: int = 2) -> tuple[np.ndarray, ...]:
    """``data`` plus one more series: NaN except at the sample nearest to time ``t``, where it repeats series
    ``column`` (the reproduced trace) — drawn as a dot, it is the playback-time cursor."""
    x = data[0]
    k = int(np.clip(np.searchsorted(x, t), 0, x.shape[0] - 1))
    cursor = np.full(x.shape, np.nan)
    cursor[k] = data[column][k]
    return (*data, cursor)



def y_range(data: tuple[np.ndarray, ...], columns: slice = slice(1, None), pad: float = 0.05) -> tuple[float, float]:
    """A fixed y range covering ``data[columns]`` (finite values, padded by ``pad`` of the span).

    Plots with a marker series (NaN except at a few samples: cutoffs, the playback cursor) need it: uPlot, as
    viser feeds it (Float64Array, NaN for "no value"), draws an empty chart when it auto-ranges y over a series
    whose first visible value is NaN. With a fixed range it does not auto-range at all."""
    values = np.concatenate([np.asarray(c)[np.isfinite(c)] for c in data[columns]] or [np.zeros(1)])
    if values.size == 0:
        return -1.0, 1.0
    low, high = float(values.min()), float(values.max())
    span = high - low if high > low else max(abs(high), 1.0)
    return low - pad * span, high + pad * span
