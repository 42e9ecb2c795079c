"""Numeric CSV tables written by pyarrow's C++ CSV writer, a block of rows at a time.

``np.savetxt`` formats every row with a Python ``%`` operation (an hour-long joints.csv is 1.8 million rows of
25 values: tens of seconds).  Here each block becomes an Arrow record batch (zero-copy for contiguous columns)
and pyarrow formats the doubles in C++ without the GIL, so joints.csv and imu.csv can be written in parallel.

What the text holds:

- ``significant=None``: every double as its shortest round-trip decimal (pyarrow's formatting), so the file reads
  back to exactly the values in memory — what ``%.17g`` gave, in fewer characters (``0.1`` instead of
  ``0.10000000000000001``).
- ``significant=d``: every value first rounded to ``d`` significant decimal digits exactly as ``%.{d}g`` rounds
  it (:func:`round_significant`: the compiled kernel of :mod:`pipeline.storage.significant`, which Parquet
  tables use too), then written shortest: the file reads back to exactly the values a ``%.{d}g``
  file read back to; only the spelling may differ (``1e-05`` is written ``0.00001``).

tests/test_csvwrite.py proves both against ``np.savetxt`` on random and adversarial values (powers of two at
decimal ties, subnormals, ±0, values near powers of ten).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import IO

import numpy as np

from pipeline.storage.significant import round_significant_fast as round_significant

ROWS_PER_BLOCK = 10_000  # rows per record batch: 100 000 cost 3x the memory (220 MB more peak RSS) and more CPU


def flat_columns(header: Sequence[str], columns: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The tables' columns as 1-D arrays (an (N, k) block gives k columns), integer and float32 columns left as
    they are (odometry.csv's pulse counts and phase codes): each block is converted to float as it is written, so
    no full-length float copy is made; the values written are the same.

    Raises ValueError on a non-finite value (the pipeline never writes NaN) or a header of the wrong length."""
    flat: list[np.ndarray] = []
    for column in columns:
        array = np.asarray(column)
        if array.dtype.kind not in "iuf":
            array = np.asarray(column, dtype=float)
        flat += [array] if array.ndim == 1 else [array[:, j] for j in range(array.shape[1])]
    if len(flat) != len(header):
        raise ValueError(f"{len(header)} column names for {len(flat)} columns")
    for column in flat:
        if not np.all(np.isfinite(column)):
            raise ValueError("refusing to write non-finite values")  # the pipeline must never produce them
    return flat


def write_csv(
    handle: IO[bytes],
    header: Sequence[str],
    columns: Sequence[np.ndarray],
    significant: int | None = None,
    progress: Callable[[float], None] | None = None,
) -> None:
    """``header`` (names joined by commas) then the rows of ``columns`` ((N,) or (N, k) arrays, k names each).

    Raises ValueError on a non-finite value (the pipeline never writes NaN) or a header of the wrong length."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    flat = flat_columns(header, columns)
    handle.write((",".join(header) + "\n").encode())
    rows = flat[0].shape[0] if flat else 0
    names = [f"c{j}" for j in range(len(flat))]  # the header is ours: pyarrow's would be quoted
    options = pacsv.WriteOptions(include_header=False, quoting_style="none", batch_size=ROWS_PER_BLOCK)
    writer = None
    try:
        for start in range(0, rows, ROWS_PER_BLOCK):
            block = [np.asarray(column[start : start + ROWS_PER_BLOCK], dtype=float) for column in flat]
            if significant is not None:
                block = [round_significant(values, significant) for values in block]
            batch = pa.record_batch([pa.array(values) for values in block], names=names)
            if writer is None:
                writer = pacsv.CSVWriter(handle, batch.schema, write_options=options)
            writer.write_batch(batch)
            if progress is not None:
                progress(min(1.0, (start + ROWS_PER_BLOCK) / rows))
    finally:
        if writer is not None:
            writer.close()
