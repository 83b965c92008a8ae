"""Where is the tip? Permanent-magnet localization."""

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
    "dipole_field",
    "ring_magnet_moment",
    "sensor_array",
    "simulate_readings",
]
