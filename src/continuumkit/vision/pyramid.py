"""The image pyramid of the segmentation and the pixel band it evaluates (chapter 5).

A level holds the image and background set as block means over 2^level pixels, the camera scaled
to it, and the fixed sums of Eq. (5.5) over the whole image; `PyramidLevel.band` gives the
arrays of the band of pixels around the current contour (where the soft silhouette changes),
padded to one of a few sizes so a new frame reuses the compiled energy.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_int
from continuumkit.padding import fine_bucket_size
from continuumkit.vision.camera import PinholeCamera
from continuumkit.vision.raster import KERNELS as RASTER

__all__ = [
    "BAND_QUANTUM",
    "MAX_WARM_BAND",
    "PyramidLevel",
    "band_size",
    "band_sizes",
    "block_means",
    "colour_squares",
    "mask_colours",
]

#: band sizes are padded to multiples of this (static shapes, few compilations)
BAND_QUANTUM = 1024


def band_size(n: int) -> int:
    """Padded band size: `BAND_QUANTUM` x 1, 1.25, 1.5, 1.75, 2, 2.5, ... (four sizes per
    octave: at most 25 % padding, few compilations)."""
    return fine_bucket_size(n, BAND_QUANTUM)


def colour_squares(image: np.ndarray) -> np.ndarray:
    """|I|^2 of every pixel of an (h, w, 3) image, summed r, g, b in that order (column adds:
    several times faster than a product with ones or an axis sum over the colour axis)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return r * r + g * g + b * b


def mask_colours(image: np.ndarray, background: np.ndarray) -> np.ndarray:
    """I' = I o M in place (the float64 image zeroed on the background set) and |I'|^2 per pixel:
    one pass over the pixels with the kernels compiled."""
    kernels = RASTER.compiled()
    if kernels is not None and image.dtype == np.float64 and background.dtype == np.bool_:
        squares = np.empty(background.shape)
        kernels.mask_colours(image, background, squares)
        return squares
    # x * 1.0 and x * 0.0 for x >= 0: the kernel's values exactly
    np.multiply(image, ~background[..., None], out=image)
    return colour_squares(image)


def block_means(image: np.ndarray, background: np.ndarray, level: int):
    """Block means over 2^level x 2^level pixels (the image cropped to whole blocks)."""
    f = 2**level
    if f == 1:
        return image, background
    h, w = (image.shape[0] // f) * f, (image.shape[1] // f) * f
    kernels = RASTER.compiled()
    if kernels is not None and image.dtype == np.float64 and background.dtype == np.bool_:
        # one pass over the pixels: the same sums in the same order
        im, bg = np.empty((h // f, w // f, 3)), np.empty((h // f, w // f), bool)
        kernels.block_means(image, background, f, im, bg)
        return im, bg
    # a sum of f^2 strided views: several times faster than a mean over a 5-D reshape
    im = np.zeros((h // f, w // f, 3))
    bg = np.zeros((h // f, w // f))
    for i in range(f):
        for j in range(f):
            im += image[i:h:f, j:w:f]
            bg += background[i:h:f, j:w:f]
    return im / f**2, bg / f**2 > 0.5


class PyramidLevel:
    """One pyramid level: image, background, camera and the fixed sums of Eq. (5.5)."""

    def __init__(self, image, background, camera: PinholeCamera, level: int, squares=None):
        """``squares``: |I|^2 of every pixel of ``image`` (`mask_colours`), used at level
        0 instead of being computed again."""
        self.image, self.background = block_means(image, background, level)
        self.area = 4.0**level  # full-resolution pixels per pixel of this level
        h, w = self.image.shape[:2]
        self.camera = camera.scaled(2.0**-level).replace(image_size=(w, h))
        self.cam = tuple(jnp.asarray(a) for a in self.camera.params())
        self.keep = ~self.background
        I = self.image
        flat = I.reshape(-1, 3)
        self.I2 = squares if level == 0 and squares is not None else colour_squares(I)
        w = self.keep.ravel().astype(float)  # masked sums as BLAS products, no copies
        self.total = self.area * np.array([w.sum(), *(w @ flat), float(w @ self.I2.ravel())])

    def band(self, d: np.ndarray, segment: np.ndarray, half_width: float):
        """Band arrays (pixels, nearest segment, per-pixel data, fixed and total sums; NumPy) for
        the signed distance image d (level pixels) and the nearest segment of every pixel,
        padded to a bucket size; and the number of band pixels."""
        keep, bg = self.keep, self.background
        w = d.shape[1]
        colours_all, squares_all = self.image.reshape(-1, 3), self.I2.ravel()
        kernels = RASTER.compiled()
        if kernels is not None:  # the same pixel sets, in the same order, in one pass
            band, fixed_at, n_inside_bg = kernels.band_pixels(d, float(half_width), keep, bg)
        else:
            inside = (d < -half_width) & np.isfinite(d)
            band = np.flatnonzero(np.abs(d) <= half_width)
            fixed_at = np.flatnonzero(inside & keep)
            n_inside_bg = (inside & bg).sum()
        # flat indices: one gather per array (faster than indexing with row and column arrays)
        v, u = np.divmod(band, w)
        colours, squares = colours_all[fixed_at], squares_all[fixed_at]
        fixed = self.area * np.array(
            [squares.size, *(colours.sum(axis=0)), squares.sum(), n_inside_bg], dtype=float
        )
        n = u.size
        size = band_size(n)
        px = np.zeros((2, size), dtype=np.float32)  # pixel centres: exact in float32
        px[0, :n], px[1, :n] = u, v
        seg = np.zeros(size, dtype=np.int64)
        seg[:n] = segment.ravel()[band]
        # per band pixel: area x data weight, area x background, colour (3), |colour|^2; the
        # padding is all zero, so it adds nothing to any sum
        data = np.zeros((size, 6))
        data[:n, 0] = self.area * keep.ravel()[band]
        data[:n, 1] = self.area * bg.ravel()[band]
        data[:n, 2:5] = colours_all[band]
        data[:n, 5] = squares_all[band]
        sums = np.concatenate([fixed, self.total])
        return (px, seg, data, sums), n


#: the largest pixel band whose energy ``segmentation.warm_up_bands`` compiles by default: the
#: pixel count of a 640 x 480 image, which no band of an image of at most that many pixels
#: exceeds (at the default width a tube crossing a whole 640 x 480 image has ~25,000 band pixels)
MAX_WARM_BAND = 640 * 480


def band_sizes(max_pixels: int = MAX_WARM_BAND) -> list[int]:
    """The padded band sizes ([`band_size`][continuumkit.vision.pyramid.band_size]) up to the first
    one >= ``max_pixels``: each is one compiled program of the energy."""
    max_pixels = as_int(max_pixels, "max_pixels", minimum=1)
    sizes = [band_size(1)]
    while sizes[-1] < max_pixels:
        sizes.append(band_size(sizes[-1] + 1))
    return sizes
