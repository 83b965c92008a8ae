"""Ground-truth worlds with deliberate model mismatch. Algorithms never import this package."""

from continuumkit.sim.ctr import CTRWorld, PlaneObstacle, TipSample, mismatched_robot
from continuumkit.sim.growing import Box, GrowingWorld, branching_channel

__all__ = [
    "Box",
    "CTRWorld",
    "GrowingWorld",
    "PlaneObstacle",
    "TipSample",
    "branching_channel",
    "mismatched_robot",
]
