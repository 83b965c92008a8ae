"""Segmentation scores: IoU (Eq. 5.8), Dice, and the distance between two centerlines.

Empty-mask policy (explicit): when both masks are empty (after removing ``ignore``d pixels) there
is nothing to get wrong and IoU = Dice = ``empty`` (1.0 by default; pass ``empty=float("nan")`` to
flag such frames instead). One empty mask against a non-empty one scores 0.
"""

from __future__ import annotations

import numpy as np

from continuumkit._validation import as_float_array
from continuumkit.vision.image import as_mask

__all__ = ["centerline_distance", "dice", "iou"]


def _pair(mask_a, mask_b, ignore):
    a = as_mask(mask_a, "mask_a")
    b = as_mask(mask_b, "mask_b", a.shape)
    if ignore is not None:
        keep = ~as_mask(ignore, "ignore", a.shape)
        a, b = a & keep, b & keep
    return a, b


def iou(mask_a, mask_b, ignore=None, empty: float = 1.0) -> float:
    """Intersection over union |A cap B| / |A cup B| (Eq. 5.8).

    Args:
        mask_a: (h, w) boolean mask.
        mask_b: (h, w) boolean mask.
        ignore: (h, w) boolean mask of pixels left out of both (the *adjusted* IoU ignores the
            pixels where the robot is occluded).
        empty: the score when both masks are empty (see the module docstring).

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> a = np.zeros((4, 4), bool); a[:2] = True
        >>> b = np.zeros((4, 4), bool); b[1:3] = True
        >>> ck.vision.iou(a, b)  # 4 shared pixels of 12
        0.3333333333333333
    """
    a, b = _pair(mask_a, mask_b, ignore)
    union = np.count_nonzero(a | b)
    if union == 0:
        return float(empty)
    return float(np.count_nonzero(a & b) / union)


def dice(mask_a, mask_b, ignore=None, empty: float = 1.0) -> float:
    """Dice coefficient 2 |A cap B| / (|A| + |B|), same conventions as `iou`."""
    a, b = _pair(mask_a, mask_b, ignore)
    total = np.count_nonzero(a) + np.count_nonzero(b)
    if total == 0:
        return float(empty)
    return float(2.0 * np.count_nonzero(a & b) / total)


def _point_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1], line[1:]
    ab = b - a
    ab2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    ap = points[:, None, :] - a[None]
    t = np.clip(np.sum(ap * ab[None], axis=2) / ab2[None], 0.0, 1.0)
    return np.min(np.linalg.norm(ap - t[..., None] * ab[None], axis=2), axis=1)


def centerline_distance(line_a, line_b) -> float:
    """Symmetric mean distance [px] between two image polylines (n, 2) and (m, 2).

    The mean, over the vertices of each line, of the distance to the other polyline, averaged
    over both directions (zero only when the lines coincide).
    """
    a = as_float_array(line_a, "line_a", trailing=(2,), ndim=2)
    b = as_float_array(line_b, "line_b", trailing=(2,), ndim=2)
    if a.shape[0] < 2 or b.shape[0] < 2:
        raise ValueError("each centerline needs at least two points")
    return 0.5 * float(np.mean(_point_to_polyline(a, b)) + np.mean(_point_to_polyline(b, a)))
