"""Models of shape: deterministic maps from actuation to backbone shape (no time, no noise)."""

import continuumkit.runtime  # noqa: F401  (float64 and the compile cache, before any JAX)
from continuumkit.kinematics.concentric_tube import (
    BatchInfo,
    ConcentricTubeRobot,
    CTRShape,
    CTRStability,
    Tube,
)
from continuumkit.kinematics.constant_curvature import (
    ConstantCurvatureSegment,
    PiecewiseConstantCurvatureRobot,
    arc_from_cable_lengths,
)
from continuumkit.kinematics.rod import RodShape, integrate_centerline, tube_surface
from continuumkit.kinematics.vine import VineRobot

__all__ = [
    "BatchInfo",
    "CTRShape",
    "CTRStability",
    "ConcentricTubeRobot",
    "ConstantCurvatureSegment",
    "PiecewiseConstantCurvatureRobot",
    "RodShape",
    "Tube",
    "VineRobot",
    "arc_from_cable_lengths",
    "integrate_centerline",
    "tube_surface",
]
