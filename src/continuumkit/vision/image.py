"""Image checks at the public boundary: RGB arrays in, float64 in [0, 1] inside."""

from __future__ import annotations

import numpy as np


def as_image(image: object, name: str = "image") -> np.ndarray:
    """(h, w, 3) float64 in [0, 1] from uint8 (0-255), uint16 (0-65535) or float in [0, 1]."""
    if not isinstance(image, np.ndarray):
        raise TypeError(
            f"{name} must be a numpy array of shape (h, w, 3), got {type(image).__name__}"
        )
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError(f"{name} must have shape (h, w, 3) with h, w >= 2, got {image.shape}")
    if image.dtype == np.uint8:  # one new array: the cast happens inside the division
        return np.true_divide(image, 255.0, dtype=np.float64)
    if image.dtype == np.uint16:
        return np.true_divide(image, 65535.0, dtype=np.float64)
    if image.dtype in (np.float32, np.float64):
        out = image.astype(np.float64)
        if not np.all(np.isfinite(out)):
            raise ValueError(f"{name} must be finite (no NaN or infinity)")
        if out.min() < 0.0 or out.max() > 1.0:
            raise ValueError(
                f"{name} of float dtype must lie in [0, 1], got [{out.min():.3g}, {out.max():.3g}]"
            )
        return out
    raise TypeError(f"{name} must have dtype uint8, uint16, float32 or float64, got {image.dtype}")


def as_mask(mask: object, name: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """A boolean (h, w) mask; bool or 0/1 integer arrays accepted."""
    if not isinstance(mask, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, got {type(mask).__name__}")
    if mask.ndim != 2:
        raise ValueError(f"{name} must have shape (h, w), got {mask.shape}")
    if shape is not None and mask.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {mask.shape}")
    if mask.dtype == bool:
        return mask
    if np.issubdtype(mask.dtype, np.integer) or np.issubdtype(mask.dtype, np.floating):
        if not np.all(np.isin(mask, (0, 1))):
            raise ValueError(f"{name} must be boolean (or contain only 0 and 1)")
        return mask.astype(bool)
    raise TypeError(f"{name} must be a boolean array, got dtype {mask.dtype}")
