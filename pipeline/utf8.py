"""Where a text file stops being UTF-8: the file offset and the line of its first bad byte.

A text-mode read reports a decoding error's position inside the decoder's current buffer (a chunk of 8 KiB or
so, after a byte-order mark), not in the file: ``byte 0`` for a bad byte that is the 17th of the file. Error
messages that name the byte use :func:`first_bad_byte` instead.
"""

from __future__ import annotations

import codecs
import os

CHUNK_BYTES = 1 << 16
"""Bytes decoded per read while looking for the bad byte."""


def first_bad_byte(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """(offset from the start of the file, 1-based line) of the first byte that is not UTF-8 (a leading byte-order
    mark is allowed and counted), or None when the whole file decodes."""
    decoder = codecs.getincrementaldecoder("utf-8-sig")()
    offset = 0  # file offset of the chunk being decoded
    newlines = 0
    with open(path, "rb") as handle:
        while True:
            chunk = handle.read(CHUNK_BYTES)
            try:
                decoder.decode(chunk, final=not chunk)
            except UnicodeDecodeError as error:
                # error.object is the decoder's buffer: bytes held back from the last chunk (an unfinished sequence)
                # and this chunk, less a byte-order mark; it always ends where this chunk ends
                position = offset + len(chunk) - len(error.object) + error.start
                newlines += chunk[: max(0, position - offset)].count(b"\n")
                return position, newlines + 1
            if not chunk:
                return None
            offset += len(chunk)
            newlines += chunk.count(b"\n")
