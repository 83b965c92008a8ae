"""Whether a segmentation found a robot: the evidence at the final contour. With a background
model, the share of non-background pixels just inside against just outside the contour; without
one, the colour contrast across it. Thresholds measured on the synthetic scenes of
[`continuumkit.sim.scenes`][continuumkit.sim.scenes]. NumPy only. Layer: vision.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MIN_CONTRAST", "MIN_SEPARATION", "MIN_SIDE_PIXELS", "contour_evidence"]

#: evidence with a background model: the share of non-background pixels must be at least this
#: much larger just inside the contour than just outside it. Measured on the synthetic scenes
#: (4 datasets x 4 frames, seed 2): segmented frames 0.09-0.60 (the endoscopic-occluded ones,
#: IoU ~0.4, lowest); robot-less tissue images (8 seeds) -0.04-0.05; blank, uniform and noise
#: images ~0.
MIN_SEPARATION = 0.08
#: evidence without a background model: the least colour contrast at the contour (weaker: a
#: textured image without a robot can reach 0.75)
MIN_CONTRAST = 0.15
#: the fewest pixels each side of the contour must have for a verdict
MIN_SIDE_PIXELS = 20


def contour_evidence(rgb, B, d, band: float):
    """(separation, contrast) of the pixels within ``band`` pixels inside (-band <= d <= 0) and
    outside (0 < d <= band) the contour: separation = share of non-background pixels inside
    minus outside; contrast = |mu_in - mu_out| / sigma of the non-background pixels (sigma^2 the
    mean of the two sides' colour variances, at least one 8-bit grey level). None where a side
    has too few pixels."""
    # both sides lie where d is finite: crop to those rows and columns (the same pixels in the
    # same order, so the same sums, at a fraction of the full image's cost)
    finite = np.isfinite(d)
    rows, cols = np.flatnonzero(finite.any(axis=1)), np.flatnonzero(finite.any(axis=0))
    if rows.size == 0:
        return None, None
    box = np.s_[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    d, rgb, B = d[box], rgb[box], B[box]
    inside = (d <= 0) & (d >= -band)
    outside = (d > 0) & (d <= band)
    if inside.sum() < MIN_SIDE_PIXELS or outside.sum() < MIN_SIDE_PIXELS:
        return None, None
    separation = float(np.mean(~B[inside]) - np.mean(~B[outside]))
    a, b = rgb[inside & ~B], rgb[outside & ~B]
    if len(a) < MIN_SIDE_PIXELS or len(b) < MIN_SIDE_PIXELS:
        return separation, None
    diff = float(np.linalg.norm(a.mean(axis=0) - b.mean(axis=0)))
    sd = float(np.sqrt(0.5 * (a.var(axis=0).sum() + b.var(axis=0).sum())))
    # one grey level of an 8-bit image as the least spread: a uniform image's rounding noise
    # (1e-17) would otherwise turn a 1e-16 difference into a contrast of 1
    return separation, diff / max(sd, 1.0 / 255.0)
