"""numba kernels of the segmentation's per-pixel work: the capsule distance image, the pixel sets
of the evaluation band, the background-removed image, the image pyramid's block means and the
colour-range background mask.

:func:`continuumkit.vision.silhouette.distance_image`,
:meth:`continuumkit.vision.pyramid.PyramidLevel.band`,
:func:`continuumkit.vision.pyramid.block_means`,
:func:`continuumkit.vision.pyramid.mask_colours` and
:meth:`continuumkit.vision.ColorRangeBackground.mask` call them once they are compiled
(:data:`continuumkit.vision.raster.KERNELS`) and their vectorised NumPy forms until then;
both evaluate the same expressions in the same order, so they return the same arrays to the bit
(tested).
"""

from __future__ import annotations

import math

import numpy as np

from continuumkit.native import jit_for

njit = jit_for(__name__)

__all__ = [
    "band_pixels",
    "block_means",
    "capsule_distances",
    "hsv_range_mask",
    "mask_colours",
]


@njit
def capsule_distances(w, h, centres, radii, margin, out, nearest):
    """Signed distance of every pixel of the (h, w) image to the chain of capsules (segment
    k from centres[k] to centres[k + 1], radius from radii[k] to radii[k + 1] along it) where
    it is <= margin, +inf beyond; nearest: the segment that gives it (-1 beyond). out and
    nearest are flat (h w,) arrays, overwritten.

    Each segment visits the pixels of its bounding box grown by its larger radius + margin +
    1 (a pixel within radius + margin of a capsule lies in that capsule's box), so the minimum
    over the boxes containing a pixel is its exact distance wherever it is <= margin; on a tie
    the later segment wins (as NumPy's last write does)."""
    out[:] = np.inf
    nearest[:] = -1
    lo_u, lo_v, hi_u, hi_v = w, h, -1, -1  # the union of the boxes
    for k in range(centres.shape[0] - 1):
        ax, ay = centres[k, 0], centres[k, 1]
        bx, by = centres[k + 1, 0], centres[k + 1, 1]
        ex, ey = bx - ax, by - ay
        inv_len2 = 1.0 / max(ex * ex + ey * ey, 1e-12)
        ra, dr = radii[k], radii[k + 1] - radii[k]
        grow = max(radii[k], radii[k + 1]) + margin + 1.0
        u0 = max(math.floor(min(ax, bx) - grow), 0)
        v0 = max(math.floor(min(ay, by) - grow), 0)
        u1 = min(math.ceil(max(ax, bx) + grow), w - 1)
        v1 = min(math.ceil(max(ay, by) + grow), h - 1)
        lo_u, lo_v, hi_u, hi_v = min(lo_u, u0), min(lo_v, v0), max(hi_u, u1), max(hi_v, v1)
        for v in range(v0, v1 + 1):
            for u in range(u0, u1 + 1):
                pu, pv = u - ax, v - ay
                t = min(max((pu * ex + pv * ey) * inv_len2, 0.0), 1.0)
                pu -= t * ex
                pv -= t * ey
                d = np.sqrt(pu * pu + pv * pv + 1e-12) - (ra + t * dr)
                i = v * w + u
                if d <= out[i]:
                    out[i] = d
                    nearest[i] = k
    for v in range(lo_v, hi_v + 1):
        for u in range(lo_u, hi_u + 1):
            i = v * w + u
            if out[i] > margin:
                out[i] = np.inf
                nearest[i] = -1


@njit
def band_pixels(d, half_width, keep, background):
    """The pixel sets of a band (``PyramidLevel.band``), in row-major order: the flat indices
    of the band (|d| <= half_width) and of the fixed interior (d < -half_width, finite, not
    background), and the count of interior background pixels."""
    h, w = d.shape
    band = np.empty(h * w, dtype=np.int64)
    fixed = np.empty(h * w, dtype=np.int64)
    n_band, n_fixed, n_bg = 0, 0, 0
    for v in range(h):
        for u in range(w):
            x = d[v, u]
            if abs(x) <= half_width:
                band[n_band] = v * w + u
                n_band += 1
            elif x < -half_width and np.isfinite(x):
                if keep[v, u]:
                    fixed[n_fixed] = v * w + u
                    n_fixed += 1
                if background[v, u]:
                    n_bg += 1
    return band[:n_band], fixed[:n_fixed], n_bg


@njit
def mask_colours(image, background, squares):
    """I' = I o M in place: the (h, w, 3) image set to zero on the background set; and
    squares[v, u] = |I'(v, u)|^2 summed r, g, b in that order (the NumPy form's column adds)."""
    for v in range(image.shape[0]):
        for u in range(image.shape[1]):
            if background[v, u]:
                image[v, u, 0] = 0.0
                image[v, u, 1] = 0.0
                image[v, u, 2] = 0.0
                squares[v, u] = 0.0
            else:
                r, g, b = image[v, u, 0], image[v, u, 1], image[v, u, 2]
                squares[v, u] = r * r + g * g + b * b


@njit
def block_means(image, background, f, im, bg):
    """Means over f x f blocks of the (h, w, 3) image into im (h // f, w // f, 3), and the
    background share of each block > 1/2 into bg: the sums run over the block's pixels row by
    row from zero and are divided by f^2, the order of the NumPy form's strided adds."""
    n_v, n_u = bg.shape
    area = float(f * f)
    for a in range(n_v):
        for b in range(n_u):
            s0, s1, s2, nb = 0.0, 0.0, 0.0, 0.0
            for i in range(f):
                for j in range(f):
                    v, u = a * f + i, b * f + j
                    s0 += image[v, u, 0]
                    s1 += image[v, u, 1]
                    s2 += image[v, u, 2]
                    if background[v, u]:
                        nb += 1.0
            im[a, b, 0] = s0 / area
            im[a, b, 1] = s1 / area
            im[a, b, 2] = s2 / area
            bg[a, b] = nb / area > 0.5


@njit
def hsv_range_mask(rgb, hue, saturation, value, out):
    """``ColorRangeBackground.mask``: out[v, u] = the pixel's HSV colour lies in the ranges
    (hue in degrees, low > high wrapping through 0), with ``rgb_to_hsv``'s values."""
    h_lo, h_hi = hue
    s_lo, s_hi = saturation
    v_lo, v_hi = value
    for v in range(rgb.shape[0]):
        for u in range(rgb.shape[1]):
            r, g, b = rgb[v, u, 0], rgb[v, u, 1], rgb[v, u, 2]
            mx = max(max(r, g), b)
            delta = mx - min(min(r, g), b)
            safe = delta if delta > 0 else 1.0
            # the remainders of rgb_to_hsv without fmod, exactly: |g - b| <= delta, so x lies
            # in [-1, 1] and x % 6 is x or x + 6; then 60 x lies in [0, 360] and % 360 only
            # maps 360 (rounding) to 0, where y - 360 is exact
            if mx == r:
                x = (g - b) / safe
                if x < 0:
                    x = x + 6.0
            elif mx == g:
                x = (b - r) / safe + 2.0
            else:
                x = (r - g) / safe + 4.0
            x = 60.0 * x if delta > 0 else 0.0
            if x >= 360.0:
                x = x - 360.0
            s = delta / mx if mx > 0 else 0.0
            in_hue = (h_lo <= x <= h_hi) if h_lo <= h_hi else (x >= h_lo or x <= h_hi)
            out[v, u] = in_hue and s_lo <= s <= s_hi and v_lo <= mx <= v_hi
