"""Give the C heap's free memory back to the operating system between the stages of a long one-shot run.

numpy allocates arrays below glibc's mmap threshold from the heap, and glibc raises that threshold (up to 32 MiB)
each time a larger mapped block is freed, so an hour-long run's per-column temporaries (14 MB each) end up on the
heap. When they are freed the memory stays mapped to the process: its resident size keeps every stage's
temporaries long after their last use. ``malloc_trim(0)`` returns those free pages (glibc ≥ 2.8 releases whole
free pages anywhere in the heap, not only at its top). Measured on the hour run (``service-hour``): 0.19 GiB given
back after the stages, and every later peak lower by as much.

Fixing the threshold instead (``mallopt(M_MMAP_THRESHOLD)``) was tried in issue 23 and reverted: every large
temporary then got a fresh zeroed mapping, +45 % CPU. A trim between stages costs milliseconds.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
from collections.abc import Callable


@functools.lru_cache(maxsize=1)
def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, or None where the C library has none (musl, macOS, Windows)."""
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        trim = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


def release_free_memory() -> bool:
    """Return the C heap's free pages to the operating system; True if the C library could do it."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
