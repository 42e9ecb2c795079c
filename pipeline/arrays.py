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
