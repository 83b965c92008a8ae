"""Static shapes for jitted code: sizes rounded up to a power of two, batches in padded chunks.

A jitted function compiles once per input shape, so code on a hot path pads its batches to a
few fixed sizes and slices the padding off the results. Padding rows repeat a real row, so they
stay inside the data's range (no overflow, no NaN) and, as every row is computed independently,
change no real row's result.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

__all__ = ["bucket_size", "fine_bucket_size", "padded_chunks"]


def bucket_size(n: int, minimum: int = 8) -> int:
    """The smallest power of two >= n, and at least ``minimum``."""
    return max(minimum, 1 << (n - 1).bit_length())


def fine_bucket_size(n: int, quantum: int) -> int:
    """The smallest of quantum x 1, 1.25, 1.5, 1.75, 2, 2.5, 3, 3.5, 4, 5, ... that is >= n: four
    sizes per octave, so at most 25 % padding for a few more compilations than powers of two (for
    large arrays whose size drifts, e.g. the segmentation's pixel band)."""
    octave = quantum
    while 2 * octave < n:
        octave *= 2
    return next(octave * q // 4 for q in (4, 5, 6, 7, 8) if n <= octave * q // 4)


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
