"""The vision package's numba kernels (:mod:`continuumkit.vision.raster_native`), served tiered:
callers use them once compiled and their NumPy forms until then (no JAX import here)."""

from __future__ import annotations

import numpy as np

from continuumkit import native

__all__ = ["KERNELS", "warm_up_raster"]


def warm_up_raster(kernels) -> None:
    """Call every kernel of :mod:`~continuumkit.vision.raster_native` once (compiles or loads
    it from the cache)."""
    c, r = np.array([[2.0, 2.0], [5.0, 6.0]]), np.array([1.0, 1.5])
    d = np.empty(64)
    kernels.capsule_distances(8, 8, c, r, 2.0, d, np.empty(64, dtype=np.int64))
    mask = np.zeros((8, 8), dtype=bool)
    kernels.band_pixels(d.reshape(8, 8), 1.0, mask, mask)
    kernels.block_means(np.zeros((8, 8, 3)), mask, 2, np.empty((4, 4, 3)), np.empty((4, 4), bool))
    kernels.mask_colours(np.zeros((8, 8, 3)), mask, np.empty((8, 8)))
    kernels.hsv_range_mask(np.zeros((8, 8, 3)), (330.0, 25.0), (0.4, 1.0), (0.1, 1.0), mask)


#: the rasterisation kernels, used once compiled (their NumPy form until then)
KERNELS = native.Kernels("continuumkit.vision.raster_native", f"{__name__}:warm_up_raster")
