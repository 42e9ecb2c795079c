"""Run tables as Parquet (``workbench run --format parquet``): the same columns and values as the CSV files.

One float64 column per CSV column, written with pyarrow in row groups of ROWS_PER_GROUP rows: plain
BYTE_STREAM_SPLIT encoding (the bytes of each double regrouped by position, so the sign/exponent bytes compress)
and zstd, no dictionary (a float column almost never repeats: pyarrow's default dictionary attempt tripled the
write time of an hour-long joints table; measured 3.8 → 0.9 s CPU, 348 → 239 MiB, read 1.4 → 0.5 s CPU).
``significant=d`` first rounds every value exactly as ``%.{d}g`` does (:mod:`pipeline.storage.significant`, the
same kernel the CSV writer rounds with), so a Parquet table holds exactly the values
its CSV twin reads back to (tests/test_run_tables.py compares them).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import IO

import numpy as np

from pipeline.storage.csvwrite import flat_columns
from pipeline.storage.significant import round_significant_fast

ROWS_PER_GROUP = 250_000


def write_parquet(
    handle: IO[bytes],
    header: Sequence[str],
    columns: Sequence[np.ndarray],
    significant: int | None = None,
    progress: Callable[[float], None] | None = None,
) -> None:
    """``columns`` ((N,) or (N, k) arrays) as a Parquet table with the column names ``header``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    flat = flat_columns(header, columns)
    schema = pa.schema([(name, pa.float64()) for name in header])
    rows = flat[0].shape[0] if flat else 0
    with pq.ParquetWriter(handle, schema, compression="zstd", use_dictionary=False,
                          use_byte_stream_split=True) as writer:
        for start in range(0, rows, ROWS_PER_GROUP):
            block = [np.asarray(column[start : start + ROWS_PER_GROUP], dtype=float) for column in flat]
            if significant is not None:
                block = [round_significant_fast(values, significant) for values in block]
            writer.write_table(pa.table([pa.array(values) for values in block], schema=schema))
            if progress is not None:
                progress(min(1.0, (start + ROWS_PER_GROUP) / rows))
