"""Every published experiment as code: ``run(name, quick, seed) -> Result``.

Each module registers its experiments on import; the list below is the registry's contents.
"""

from continuumkit.experiments import (  # noqa: F401  (registers them)
    cable_disturbance,
    cable_step,
    cc_fixture,
    ctr_shapes,
    growing_control,
    ogpoe_ctr,
    ogpoe_sarcos,
    ogpoe_sinc,
    segmentation,
)
from continuumkit.experiments.registry import Experiment, Progress, describe, names, run, select
from continuumkit.experiments.result import DEFAULT_TOLERANCE, ComparisonRow, Result, figure_png

__all__ = [
    "DEFAULT_TOLERANCE",
    "ComparisonRow",
    "Experiment",
    "Progress",
    "Result",
    "describe",
    "figure_png",
    "names",
    "run",
    "select",
]
