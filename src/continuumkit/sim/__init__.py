"""Ground-truth worlds with deliberate model mismatch. Algorithms never import this package.

Holds: the worlds of the experiments (`ctr`, `growing`, `cable_robot`, `arm`, rendered
`scenes`) and the growing robot's closed loops (`growing_loops`). Layer: the truth plants,
beside the real-robot packages. Imports the models, the methods and `loop` (its plant
interface); never `experiments`.
"""

import continuumkit.runtime  # noqa: F401  (float64 and the compile cache, before any JAX)
from continuumkit.sim.ctr import CTRPlant, CTRWorld, PlaneObstacle, TipSample, mismatched_robot
from continuumkit.sim.growing import (
    Actuators,
    Box,
    GrowingRobotPlant,
    GrowingWorld,
    Prism,
    branching_channel,
)

__all__ = [
    "Actuators",
    "Box",
    "CTRPlant",
    "CTRWorld",
    "GrowingRobotPlant",
    "GrowingWorld",
    "PlaneObstacle",
    "Prism",
    "TipSample",
    "branching_channel",
    "mismatched_robot",
]
