"""Models of shape: deterministic maps from actuation to backbone shape (no time, no noise)."""

from continuumkit.kinematics.constant_curvature import (
    ConstantCurvatureSegment,
    PiecewiseConstantCurvatureRobot,
    arc_from_cable_lengths,
)
from continuumkit.kinematics.rod import RodShape, integrate_centerline, tube_surface

__all__ = [
    "ConstantCurvatureSegment",
    "PiecewiseConstantCurvatureRobot",
    "RodShape",
    "arc_from_cable_lengths",
    "integrate_centerline",
    "tube_surface",
]
