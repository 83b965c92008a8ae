"""Online learning: sparse GP experts, DP-means partitioning, product-of-experts fusion
(chapter 3).

Holds: kernels and bounds, the sparse GP experts (`sparse_gp`, their inducing inputs
`inducing`, `estimators`), DP-means, the aggregations, OGPoE (`ogpoe` with its options, expert
fits, predictions, expert stack, scaling, update plan, shared hyperparameters and saved files),
the background learner (`online`) and the CTR stream pipeline that an experiment and a replay
share (`ctr_stream`). Layer: the methods. Imports the
shared machinery and the models; never `sim`, `io`, `loop`, `playback` or `experiments`.
"""

import continuumkit.runtime  # noqa: F401  (float64 and the compile cache, before any JAX)
from continuumkit.learning.aggregation import AGGREGATIONS, aggregate
from continuumkit.learning.dpmeans import DPMeans, suggest_lambda
from continuumkit.learning.estimators import OSGPR, SGPR
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.learning.ogpoe import OGPoE
from continuumkit.learning.ogpoe_options import FitOptions, SharedOptions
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
    "FitOptions",
    "GPState",
    "OGPoE",
    "OnlineLearner",
    "SharedOptions",
    "SquaredExponential",
    "aggregate",
    "fit_sgpr",
    "osgpr_update",
    "predict_state",
    "prior_state",
    "suggest_lambda",
]
