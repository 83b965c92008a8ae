"""The vision package's numba kernels
([`continuumkit.vision.raster_native`][continuumkit.vision.raster_native]), served tiered: callers
use them once compiled and their NumPy forms until then (no JAX import here)."""

from __future__ import annotations

import numpy as np

from continuumkit import native

__all__ = ["KERNELS", "warm_up_raster"]


def warm_up_raster(kernels) -> None:
    """Call every kernel of [`raster_native`][continuumkit.vision.raster_native] once (compiles or
    loads it from the cache)."""
    c, r = np.array([[2.0, 2.0], [5.0, 6.0]]), np.array([1.0, 1.5])
    d = np.empty(64)
    kernels.capsule_distances(8, 8, c, r, 2.0, d, np.empty(64, dtype=np.int64))
    mask = np.zeros((8, 8), dtype=bool)
    kernels.band_pixels(d.reshape(8, 8), 1.0, mask, mask)
    kernels.block_means(np.zeros((8, 8, 3)), mask, 2, np.empty((4, 4, 3)), np.empty((4, 4), bool))
    kernels.mask_colours(np.zeros((8, 8, 3)), mask, np.empty((8, 8)))
    kernels.hsv_range_mask(np.zeros((8, 8, 3)), (330.0, 25.0), (0.4, 1.0), (0.1, 1.0), mask)
    # the energy kernels, with the dtypes segment_robot passes (two knots, a two-interval prior)
    twists = np.array([[0.0, 0.0, 1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, 1.0, 0.0]])
    camera = (np.eye(3), np.eye(3), np.array([0.0, 0.0, 1.0]), np.zeros(5))
    out = (np.empty((3, 3)), np.empty((3, 2)), np.empty(3), np.empty(3))
    tangents = (np.empty((3, 2, 4)), np.empty((3, 4)))
    kernels.prior_projection(
        np.eye(4), twists, np.full(2, 0.1), np.full((2, 2), 0.5), np.zeros((2, 2)), *camera,
        np.full(3, 0.01), *out, *tangents,
    )  # fmt: skip
    data = np.zeros((4, 6))
    kernels.band_energy(
        np.zeros((2, 4), np.float32), np.zeros(4, np.int64), data, 4, c, r, np.ones(11),
        np.ones(4), np.ones(2), 1.0, np.empty((2, 2)), np.empty(2), np.empty(4),
        np.empty(4, np.int64),
    )  # fmt: skip


#: the rasterisation kernels, used once compiled (their NumPy form until then)
KERNELS = native.Kernels("continuumkit.vision.raster_native", f"{__name__}:warm_up_raster")
