"""Closed-loop tip control: online Jacobian estimation and resolved-rate laws.

Holds: the online Jacobian estimators and resolved-rate laws (`jacobian`), reference
trajectories (`trajectory`). Layer: the methods. Imports the shared machinery and the models;
never `sim`, `io`, `loop`, `playback` or `experiments`.
"""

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
