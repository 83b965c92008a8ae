"""Where is the tip? Permanent-magnet localization and magnetometer-array calibration."""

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
