"""Closed-loop tip control: online Jacobian estimation and resolved-rate laws."""

from continuumkit.control.jacobian import (
    BroydenJacobian,
    OnlineJacobian,
    UpdateInfo,
    finite_difference_jacobian,
    resolved_rate,
)

__all__ = [
    "BroydenJacobian",
    "OnlineJacobian",
    "UpdateInfo",
    "finite_difference_jacobian",
    "resolved_rate",
]
