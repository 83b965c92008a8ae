"""Argument checks shared by the public NumPy boundary.

Every public function converts its inputs here, so that bad input fails early with a message that
names the argument and says what was expected.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def as_float_array(
    value: object,
    name: str,
    *,
    trailing: Sequence[int] = (),
    ndim: int | None = None,
    finite: bool = True,
) -> np.ndarray:
    """Convert ``value`` to a float64 array and check its trailing shape.

    Args:
        value: any array-like.
        name: the argument's name, used in error messages.
        trailing: required sizes of the last axes, e.g. ``(3,)`` or ``(3, 3)``;
            leading axes are free.
        ndim: if given, the exact number of dimensions.
        finite: reject NaN and infinity.
    """
    if type(value) is np.ndarray and value.dtype == np.float64:
        arr = value  # the common case in a control loop: skip the dtype checks
    else:
        if isinstance(value, (str, bytes)):
            raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}")
        try:
            arr = np.asarray(value)
        except Exception as exc:  # ragged lists and other oddities
            raise TypeError(f"{name} must be a numeric array: {exc}") from None
        if arr.dtype == object or not (
            np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_)
        ):
            raise TypeError(f"{name} must be a numeric array, got dtype {arr.dtype}")
        if np.iscomplexobj(arr):
            raise TypeError(f"{name} must be real, got complex values")
        arr = arr.astype(np.float64, copy=False)
    trailing = tuple(trailing)
    if trailing:
        if arr.ndim < len(trailing) or arr.shape[arr.ndim - len(trailing) :] != trailing:
            want = "(..., " + ", ".join(str(t) for t in trailing) + ")"
            raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or infinity)")
    return arr


def as_scalar(value: object, name: str, *, positive: bool = False, nonnegative: bool = False):
    """Convert ``value`` to a finite Python float, optionally requiring a sign."""
    arr = as_float_array(value, name)
    if arr.ndim != 0:
        raise ValueError(f"{name} must be a scalar, got shape {arr.shape}")
    x = float(arr)
    if positive and not x > 0:
        raise ValueError(f"{name} must be > 0, got {x}")
    if nonnegative and not x >= 0:
        raise ValueError(f"{name} must be >= 0, got {x}")
    return x


def as_int(value: object, name: str, *, minimum: int | None = None) -> int:
    """Convert ``value`` to an int (booleans and non-integral floats rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    n = int(value)
    if minimum is not None and n < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {n}")
    return n
