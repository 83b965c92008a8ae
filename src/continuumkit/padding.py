"""Static shapes for jitted code: sizes rounded up to a power of two, batches in padded chunks.

A jitted function compiles once per input shape, so code on a hot path pads its batches to a
few fixed sizes and slices the padding off the results. Padding rows repeat a real row, so they
stay inside the data's range (no overflow, no NaN) and, as every row is computed independently,
change no real row's result.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

__all__ = ["bucket_size", "padded_chunks"]


def bucket_size(n: int, minimum: int = 8) -> int:
    """The smallest power of two >= n, and at least ``minimum``."""
    return max(minimum, 1 << (n - 1).bit_length())


def padded_chunks(n: int, size: int) -> Iterator[tuple[int, np.ndarray]]:
    """Cover rows 0..n-1 in chunks of exactly ``size`` indices.

    Yields ``(rows, idx)``: ``idx`` (size,) holds the chunk's ``rows`` real indices, then copies
    of its first index as padding; keep the first ``rows`` results of each chunk.
    """
    for start in range(0, n, size):
        rows = min(size, n - start)
        idx = np.arange(start, start + size)
        idx[rows:] = start
        yield rows, idx
