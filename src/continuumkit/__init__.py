"""continuumkit: modeling, estimation and control of continuum robots.

Importing the package enables JAX float64 (``jax_enable_x64``) once, for the whole process: every
model here is written and tested in double precision.
"""

import jax

jax.config.update("jax_enable_x64", True)

from continuumkit import (  # noqa: E402
    control,
    dynamics,
    experiments,
    geometry,
    kinematics,
    learning,
    localization,
    vision,
)

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "control",
    "dynamics",
    "experiments",
    "geometry",
    "kinematics",
    "learning",
    "localization",
    "vision",
]
