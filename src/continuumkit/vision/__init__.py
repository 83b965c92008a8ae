"""Vision: segment a continuum robot in an image from its kinematic prior (chapter 5).

Camera (`PinholeCamera`, OpenCV convention), shape prior and curvature correction
(`ShapePrior`), silhouettes (`hard_mask`, `soft_mask`), background
subtraction (`ColorRangeBackground`, `GaussianMixtureBackground`), the segmentation
itself (`segment_robot`, `segment_sequence`; its energy on two backends in `energy`, the
verdict's contour evidence in `evidence`) and its scores (`iou`,
`dice`, `centerline_distance`).

Layer: the methods. Imports the shared machinery and the models; never `sim`, `io`, `loop`,
`playback` or `experiments`.
"""

import continuumkit.runtime  # noqa: F401  (float64 and the compile cache, before any JAX)
from continuumkit.vision.background import (
    ColorRangeBackground,
    GaussianMixtureBackground,
    apply_background,
    rgb_to_hsv,
)
from continuumkit.vision.camera import PinholeCamera
from continuumkit.vision.metrics import centerline_distance, dice, iou
from continuumkit.vision.prior import ShapePrior
from continuumkit.vision.segmentation import (
    SegmentationResult,
    SegmentationWeights,
    segment_robot,
    segment_sequence,
)
from continuumkit.vision.silhouette import hard_mask, signed_distance, soft_mask

__all__ = [
    "ColorRangeBackground",
    "GaussianMixtureBackground",
    "PinholeCamera",
    "SegmentationResult",
    "SegmentationWeights",
    "ShapePrior",
    "apply_background",
    "centerline_distance",
    "dice",
    "hard_mask",
    "iou",
    "rgb_to_hsv",
    "segment_robot",
    "segment_sequence",
    "signed_distance",
    "soft_mask",
]
