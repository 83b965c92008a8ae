"""Every published experiment as code: ``run(name, quick, seed) -> Result``.

The names and descriptions live in `continuumkit.experiments.catalog`; an experiment's
module (and with it JAX and the models) is imported only when the experiment runs.

Layer: the reproduction. Imports every layer above it: the models, the methods, the
simulators and `loop`.
"""

from continuumkit.experiments.catalog import CATALOG
from continuumkit.experiments.registry import Experiment, Progress, describe, names, run, select
from continuumkit.result import DEFAULT_TOLERANCE, ComparisonRow, Result, figure_png

__all__ = [
    "CATALOG",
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
