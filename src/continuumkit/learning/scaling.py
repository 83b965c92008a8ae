"""Standardisation of a stream's inputs and outputs, fixed once (OGPoE's experts live in those
units): column means and standard deviations that stay exact near the float range, a scaling the
user gives (``input_scale``), and the check that scaled data stay far from overflow."""

from __future__ import annotations

import numpy as np

from continuumkit._validation import as_float_array

__all__ = ["MAX_SCALED", "check_scaled", "given_scale", "identity_scale", "mean_std"]

#: standardised data beyond this are refused (their squares and products must stay finite)
MAX_SCALED = 1e100


def given_scale(scale, standardize, n_features=None):
    """``scale`` as (mean, std) float arrays (None when not given), checked: a (mean, std) pair
    or a fitted scaler with ``mean_`` and ``scale_`` (scikit-learn's ``StandardScaler``); it
    needs input standardisation (``standardize`` True or ``"inputs"``)."""
    if scale is None:
        return None
    if hasattr(scale, "mean_") and hasattr(scale, "scale_"):
        scale = (scale.mean_, scale.scale_)
    if not isinstance(scale, (tuple, list)) or len(scale) != 2:
        raise ValueError("input_scale must be (mean, std) or a fitted scaler with mean_ and scale_")
    if not (standardize is True or standardize == "inputs"):
        raise ValueError(f"input_scale needs standardize=True or 'inputs', got {standardize!r}")
    mean = as_float_array(scale[0], "input_scale mean", ndim=1)
    std = as_float_array(scale[1], "input_scale std", ndim=1)
    if mean.shape != std.shape:
        raise ValueError(f"input_scale mean and std differ in shape: {mean.shape}, {std.shape}")
    if np.any(std <= 0):
        raise ValueError("input_scale std must be > 0")
    if n_features is not None and mean.shape != (n_features,):
        raise ValueError(
            f"input_scale must have {n_features} entries (one per column of X), got {mean.shape[0]}"
        )
    return mean, std


def check_scaled(**arrays) -> None:
    """Refuse scaled data whose magnitude reaches `MAX_SCALED` (the GP squares them)."""
    for name, a in arrays.items():
        peak = float(np.max(np.abs(a)))
        if not peak < MAX_SCALED:  # the GP squares these: keep far from overflow
            raise ValueError(
                f"{name} is too large after scaling (max |{name}| = {peak:.3g} in the "
                "model's units; the GP squares it): use standardize=True or rescale it"
            )


def mean_std(a):
    """Column mean and standard deviation (1 where constant), exact for values near the float
    range (the columns are divided by their peak first, so squares do not overflow)."""
    peak = np.max(np.abs(a), axis=0)
    if np.all(peak < 1e150):  # the plain formulas (squares cannot overflow)
        sd = a.std(axis=0) if a.shape[0] > 1 else np.zeros(a.shape[1])
        return a.mean(axis=0), np.where(sd > 0, sd, 1.0)
    peak = np.where(peak > 0, peak, 1.0)
    b = a / peak
    mean = b.mean(axis=0)
    sd = np.sqrt(np.mean((b - mean) ** 2, axis=0)) if a.shape[0] > 1 else np.zeros(a.shape[1])
    return mean * peak, np.where(sd > 0, sd * peak, 1.0)


def identity_scale(n):
    """(zeros, ones): no scaling of n columns."""
    return np.zeros(n), np.ones(n)
