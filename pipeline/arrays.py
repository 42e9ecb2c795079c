"""Array helpers shared by the stage results."""

from __future__ import annotations

import numpy as np


def readonly_view(values: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 read-only view (copy only if needed).

    A view, so the caller's own array is never flagged read-only; one dtype and layout, so numba sees one type.
    """
    array = np.ascontiguousarray(values, dtype=np.float64)
    view = array.view()
    view.flags.writeable = False
    return view


def readonly_stored(values: np.ndarray) -> np.ndarray:
    """:func:`readonly_view`, except that a float32 array stays float32 (a one-shot run's display-only copies,
    ``pipeline.runner``: converting them back would double them)."""
    if isinstance(values, np.ndarray) and values.dtype == np.float32:
        view = np.ascontiguousarray(values).view()
        view.flags.writeable = False
        return view
    return readonly_view(values)


def parabolic_peak_offset(values: np.ndarray, best: int) -> float:
    """Sub-sample position of the maximum of ``values`` at index ``best``, relative to it (−½ … ½): the vertex of
    the parabola through the three samples around it; 0 at an edge or where the samples do not curve down."""
    if not 0 < best < values.size - 1:
        return 0.0
    left, centre, right = values[best - 1], values[best], values[best + 1]
    curvature = left - 2.0 * centre + right
    return float(0.5 * (left - right) / curvature) if curvature < 0.0 else 0.0
