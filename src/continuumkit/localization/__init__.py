"""Where is the tip? Permanent-magnet localization and magnetometer-array calibration.

Holds: the dipole model and the localizer (`magnet`), the array's calibration
(`calibration`). Layer: the methods. Imports the shared machinery and the models; never `sim`,
`io`, `loop`, `playback` or `experiments`.
"""

import continuumkit.runtime  # noqa: F401  (float64 and the compile cache, before any JAX)
from continuumkit.localization.calibration import (
    MagnetometerCalibration,
    calibrate_magnetometers,
)
from continuumkit.localization.magnet import (
    MU0,
    MagnetLocalizer,
    MagnetPose,
    dipole_field,
    ring_magnet_moment,
    sensor_array,
    simulate_readings,
)

__all__ = [
    "MU0",
    "MagnetLocalizer",
    "MagnetPose",
    "MagnetometerCalibration",
    "calibrate_magnetometers",
    "dipole_field",
    "ring_magnet_moment",
    "sensor_array",
    "simulate_readings",
]
