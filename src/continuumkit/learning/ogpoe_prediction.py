"""How [`OGPoE`][continuumkit.learning.ogpoe.OGPoE] predicts: every expert's posterior at the
queries (all experts, or each query's nearest ones), the shared mode's global expert appended,
and their fusion by a rule of [`aggregation`][continuumkit.learning.aggregation], in output units.

The experts are stacked once per change (`ExpertStack`) and predicted in compiled chunks of
``PREDICT_CHUNK`` queries. Layer: learning.
"""

from __future__ import annotations

import numpy as np

from continuumkit._validation import as_float_array, as_int
from continuumkit.learning.aggregation import AGGREGATIONS, fuse
from continuumkit.learning.expert_stack import ExpertStack
from continuumkit.learning.shared_hyperparameters import affine_mean
from continuumkit.learning.sparse_gp import predict_state

#: queries per compiled prediction call over all experts: a larger batch runs in chunks of this
#: size and a smaller one is padded to a power of two (>= 8), as is the number of experts, so
#: predictions of any batch size reuse a few compiled programs (one per power of two)
PREDICT_CHUNK = 256


def prior_mean(mean_function, X, p: int) -> np.ndarray:
    """The prior mean (n, p) at X in output units: zero, or ``mean_function(X)`` checked."""
    if mean_function is None:
        return np.zeros((X.shape[0], p))
    m = np.asarray(mean_function(X), dtype=float)
    if m.ndim == 1:
        m = m[:, None]
    if m.shape != (X.shape[0], p):
        raise ValueError(f"mean_function returned shape {m.shape}, expected {(X.shape[0], p)}")
    if not np.all(np.isfinite(m)):
        raise ValueError("mean_function returned non-finite values")
    return m


def stacked(model) -> ExpertStack:
    """The model's experts stacked for prediction, built once per change of the experts."""
    if getattr(model, "_stack", None) is None:
        model._stack = ExpertStack(model.experts_)
    return model._stack


def _queries(model, X):
    if not model.is_fitted:
        raise RuntimeError("OGPoE is not fitted yet: call partial_fit or fit first")
    X = as_float_array(X, "X", trailing=(model.n_features_in_,), ndim=2)
    return X, (X - model.x_mean_) / model.x_scale_


def experts_scaled(model, X):
    """X checked, and every expert's latent mean (K, n, p) and variance (K, n), standardised."""
    X, Xs = _queries(model, X)
    means, var = stacked(model).predict_all(Xs, PREDICT_CHUNK)
    return X, means, var


def experts(model, X):
    """`OGPoE.predict_experts`: every expert's latent mean (K, n, p) and standard deviation
    (K, n), in output units (the mean function included)."""
    X, means, var = experts_scaled(model, X)
    prior = prior_mean(model.mean_function, X, model.n_outputs_)
    means = means * model.y_scale_ + model.y_mean_ + prior[None]
    return means, np.sqrt(var) * np.sqrt(np.mean(model.y_scale_**2))


def nearest_scaled(model, X, k, chunk=4096):
    """Predictions of each input's k nearest experts: (k, n, p), (k, n), distances, priors."""
    X, Xs = _queries(model, X)
    d = model._dp.distances(Xs)  # (n, K)
    idx = np.argpartition(d, k - 1, axis=1)[:, :k]  # (n, k)
    stack, n = stacked(model), X.shape[0]
    pairs_x = np.repeat(np.arange(n), k)
    means, var = stack.predict_pairs(idx.reshape(-1), Xs[pairs_x], chunk)
    means = means.reshape(n, k, -1).transpose(1, 0, 2)
    var = var.reshape(n, k).T
    dist = d[np.arange(n)[:, None], idx].T
    return X, means, var, dist, stack.prior_variance[idx].T


def with_global(model, X, means, var, prior_var):
    """The experts' predictions with the global expert's appended as one more expert."""
    g, weights = model._global
    Xs = (X - model.x_mean_) / model.x_scale_
    gm, gv = predict_state(g, Xs)
    if weights is not None:
        gm = gm + affine_mean(Xs, weights)
    means = np.concatenate([means, gm[None]])
    var = np.concatenate([var, gv[None]])
    if prior_var.ndim == 1:
        prior_var = np.append(prior_var, g.variance)
    else:
        prior_var = np.vstack([prior_var, np.full(prior_var.shape[1], g.variance)])
    return means, var, prior_var


def fused(model, X, return_std: bool, aggregation: str | None, nearest: int | None):
    """`OGPoE.predict` (see there)."""
    method = model._aggregation if aggregation is None else aggregation
    if method not in AGGREGATIONS:
        raise ValueError(f"aggregation must be one of {AGGREGATIONS}, got {method!r}")
    if not model.is_fitted and model.mean_function is not None and not return_std:
        X = as_float_array(X, "X", ndim=2)
        m = np.asarray(model.mean_function(X), dtype=float)
        return m[:, 0] if m.ndim == 2 and m.shape[1] == 1 else m
    if nearest is not None:
        as_int(nearest, "nearest", minimum=1)
    if nearest is not None and model.is_fitted and nearest < len(model.experts_):
        X, means, var, distances, prior_var = nearest_scaled(model, X, nearest)
    else:
        X, means, var = experts_scaled(model, X)
        prior_var = stacked(model).prior_variance
        distances = None
        if method in ("nle", "moe"):
            distances = model._dp.distances((X - model.x_mean_) / model.x_scale_).T
    if model._global is not None and method not in ("nle", "moe"):
        means, var, prior_var = with_global(model, X, means, var, prior_var)
    # the experts' predictions are float64 of consistent shapes by construction
    mean, fused_var, _ = fuse(method, means, var, prior_var, distances, float(model.cluster_size))
    mean = (
        mean * model.y_scale_ + model.y_mean_ + prior_mean(model.mean_function, X, model.n_outputs_)
    )
    if model._squeeze:
        mean = mean[:, 0]
    if not return_std:
        return mean
    return mean, np.sqrt(fused_var) * np.sqrt(np.mean(model.y_scale_**2))
