"""Standardisation of a stream's inputs and outputs, fixed once (OGPoE's experts live in those
units): column means and standard deviations that stay exact near the float range, a scaling the
user gives (``input_scale``), and the check that scaled data stay far from overflow."""

from __future__ import annotations

import warnings

import numpy as np

from continuumkit._validation import as_float_array

__all__ = ["MAX_SCALED", "check_scaled", "given_scale", "identity_scale", "mean_std"]

#: standardised data beyond this are refused (their squares and products must stay finite)
MAX_SCALED = 1e100
#: a later batch this many first-batch standard deviations out warns that the scaling is off
_SCALE_WARNING = 10.0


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


def fix_scaling(model, X, R) -> None:
    """Fix a model's scaling (``x_mean_``, ``x_scale_``, ``y_mean_``, ``y_scale_``) from its
    ``standardize`` and ``input_scale`` and the data X, R (the outputs less the prior mean)."""
    s = model.standardize
    inputs = s is True or s == "inputs"
    outputs = s is True or s == "outputs"
    given = given_scale(model.input_scale, s, X.shape[1])
    if given is not None:
        model.x_mean_, model.x_scale_ = given
    else:
        model.x_mean_, model.x_scale_ = mean_std(X) if inputs else identity_scale(X.shape[1])
    model._scale_from_batch = given is None and inputs
    model.y_mean_, model.y_scale_ = mean_std(R) if outputs else identity_scale(R.shape[1])


def scale_batch(model, X, R):
    """A batch in the model's standardised units, checked; warns once when the scaling came
    from the first batch and this one lies far outside it."""
    Xs, Rs = (X - model.x_mean_) / model.x_scale_, (R - model.y_mean_) / model.y_scale_
    check_scaled(X=Xs, y=Rs)
    if getattr(model, "_scale_from_batch", False) and not getattr(model, "_warned_scale", False):
        spread = float(np.max(np.abs(Xs)))
        if spread > _SCALE_WARNING:
            model._warned_scale = True
            warnings.warn(
                f"a batch lies {spread:.3g} standard deviations of the first batch from "
                "its mean: the input scaling estimated from the first batch does not cover "
                "the stream, so DP-means will open many small clusters; give the scaling "
                "with OGPoE(input_scale=(mean, std)) (or call fit on representative data)",
                UserWarning,
                stacklevel=3,
            )
    return Xs, Rs
