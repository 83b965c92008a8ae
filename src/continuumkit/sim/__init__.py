"""Ground-truth worlds with deliberate model mismatch. Algorithms never import this package."""

from continuumkit.sim.growing import Box, GrowingWorld, branching_channel

__all__ = ["Box", "GrowingWorld", "branching_channel"]
