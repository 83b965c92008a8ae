"""Cable-driven continuum robot dynamics: model, identification, friction, observer, control.

Holds: the constant-curvature cable model (`cable_driven`), identification,
friction, the high-gain observer and the integral controller. Layer: the methods. Imports the
shared machinery, the models and `learning`; never `sim`, `io`, `loop`, `playback` or
`experiments`.
"""

import continuumkit.runtime  # noqa: F401  (float64 and the compile cache, before any JAX)
from continuumkit.dynamics.cable_driven import (
    CableDrivenModel,
    CableRobotParameters,
    SimulationResult,
    tip_angles_from_position,
)
from continuumkit.dynamics.controller import (
    ControlLoop,
    QuasiStaticController,
    ReferenceIntegralController,
)
from continuumkit.dynamics.friction import GPFriction, ViscousFriction
from continuumkit.dynamics.identification import IdentificationResult, identify
from continuumkit.dynamics.observer import HighGainObserver, friction_bias

__all__ = [
    "CableDrivenModel",
    "CableRobotParameters",
    "ControlLoop",
    "GPFriction",
    "HighGainObserver",
    "IdentificationResult",
    "QuasiStaticController",
    "ReferenceIntegralController",
    "SimulationResult",
    "ViscousFriction",
    "friction_bias",
    "identify",
    "tip_angles_from_position",
]
