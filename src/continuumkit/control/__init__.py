"""Closed-loop tip control: online Jacobian estimation and resolved-rate laws."""

import continuumkit.runtime  # noqa: F401  (float64 and the compile cache, before any JAX)
from continuumkit.control.jacobian import (
    BroydenJacobian,
    OnlineJacobian,
    UpdateInfo,
    finite_difference_jacobian,
    resolved_rate,
)
from continuumkit.control.trajectory import quintic

__all__ = [
    "BroydenJacobian",
    "OnlineJacobian",
    "UpdateInfo",
    "finite_difference_jacobian",
    "quintic",
    "resolved_rate",
]
