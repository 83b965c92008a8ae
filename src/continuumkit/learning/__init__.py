"""Online learning: sparse GP experts, DP-means partitioning, product-of-experts fusion
(chapter 3).
"""

import continuumkit.runtime  # noqa: F401  (float64 and the compile cache, before any JAX)
from continuumkit.learning.aggregation import AGGREGATIONS, aggregate
from continuumkit.learning.dpmeans import DPMeans, suggest_lambda
from continuumkit.learning.estimators import OSGPR, SGPR
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.learning.ogpoe import OGPoE
from continuumkit.learning.online import OnlineLearner
from continuumkit.learning.sparse_gp import (
    CholeskyError,
    GPState,
    fit_sgpr,
    osgpr_update,
    predict_state,
    prior_state,
)

__all__ = [
    "AGGREGATIONS",
    "OSGPR",
    "SGPR",
    "CholeskyError",
    "DPMeans",
    "GPState",
    "OGPoE",
    "OnlineLearner",
    "SquaredExponential",
    "aggregate",
    "fit_sgpr",
    "osgpr_update",
    "predict_state",
    "prior_state",
    "suggest_lambda",
]
