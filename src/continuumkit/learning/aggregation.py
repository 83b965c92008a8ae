"""Fusing the predictions of local GP experts (chapter 3, Eqs. 3.8-3.10).

Every rule takes the experts' latent means mu_i (K, n, p) and variances v_i (K, n) at the test
inputs, with each expert's prior variance v_i** (K,) (the kernel's signal variance), and returns a
fused mean (n, p) and variance (n,). Prior mean is 0 (outputs are standardised residuals).

* ``gpoe`` (generalized product of experts, Cao & Fleet 2014): beta_i = 0.5 (log v_i** -
  log v_i), the entropy reduction of expert i, clipped at 0 and normalised to sum to 1; fused
  precision sum_i beta_i / v_i, mean v sum_i beta_i mu_i / v_i. Where every beta_i vanishes (far
  from all data) the prediction is the prior.
* ``poe``: product of experts, beta_i = 1.
* ``bcm``: Bayesian committee machine, precision sum_i 1/v_i + (1 - K) / v**.
* ``rbcm``: robust BCM, precision sum_i beta_i / v_i + (1 - sum_i beta_i) / v**, beta unnormalised.
* ``nle``: nearest local expert, the expert whose cluster mean is closest.
* ``moe``: heuristic mixture of experts, weights w_i proportional to exp(-d_i^2 / (2 lambda^2))
  of the distance d_i to cluster i's mean, normalised; mixture mean and variance.

For ``bcm``/``rbcm`` the prior term can drive the precision below the prior precision (the
correction overshoots with many uninformed experts); the precision is floored at the prior's.
"""

from __future__ import annotations

import numpy as np

from continuumkit._validation import as_float_array

__all__ = [
    "AGGREGATIONS",
    "aggregate",
    "fuse",
]

AGGREGATIONS = ("gpoe", "poe", "bcm", "rbcm", "nle", "moe")


def _entropy_weights(var, prior_var):
    log_prior = np.log(prior_var)
    if log_prior.ndim == 1:
        log_prior = log_prior[:, None]
    return np.maximum(0.5 * (log_prior - np.log(var)), 0.0)


def _check(means, variances, prior_variances, distances):
    """Shapes and signs of the experts' predictions, each error naming its argument."""
    means = as_float_array(means, "means")
    if means.ndim != 3:
        raise ValueError(f"means must have shape (K, n, p), got {means.shape}")
    K, n = means.shape[:2]
    var = as_float_array(variances, "variances")
    if var.shape != (K, n):
        raise ValueError(f"variances must have shape {(K, n)} to match means, got {var.shape}")
    if np.any(var < 0):
        raise ValueError("variances must be >= 0 (latent variances of the experts)")
    prior = as_float_array(prior_variances, "prior_variances")
    if prior.shape not in ((K,), (K, n)):
        raise ValueError(
            f"prior_variances must have shape {(K,)} or {(K, n)} to match means, got {prior.shape}"
        )
    if np.any(prior <= 0):
        raise ValueError("prior_variances must be > 0 (the experts' signal variances)")
    if distances is not None:
        distances = as_float_array(distances, "distances")
        if distances.shape != (K, n):
            raise ValueError(f"distances must have shape {(K, n)}, got {distances.shape}")
        if np.any(distances < 0):
            raise ValueError("distances must be >= 0")
    return means, var, prior, distances


def aggregate(method, means, variances, prior_variances, distances=None, cluster_size=None):
    """Fuse expert predictions; see the module docstring for the rules.

    Args:
        method: one of `AGGREGATIONS`.
        means: (K, n, p) expert means.
        variances: (K, n) expert latent variances (>= 0; below 1e-300 they are floored there).
        prior_variances: (K,) each expert's prior variance, or (K, n) when each test input is
            fused from its own K experts.
        distances: (K, n) distances of the test inputs to the cluster means (``nle``, ``moe``).
        cluster_size: lambda for ``moe``.

    Returns:
        (mean (n, p), variance (n,)) and the weights (K, n) used (for ``gpoe``, ``nle``, ``moe``;
        ones for ``poe``/``bcm``; the unnormalised betas for ``rbcm``).
    """
    if method not in AGGREGATIONS:
        raise ValueError(f"aggregation must be one of {AGGREGATIONS}, got {method!r}")
    means, var, prior, distances = _check(means, variances, prior_variances, distances)
    return fuse(method, means, var, prior, distances, cluster_size)


def fuse(method, means, variances, prior_variances, distances=None, cluster_size=None):
    """`aggregate` without the input checks, for callers whose arrays are float64 of the
    right shapes by construction (an OGPoE's own predictions, on the query path)."""
    var = np.maximum(variances, 1e-300)
    prior = prior_variances
    K = means.shape[0]
    prior_mean_var = float(np.mean(prior))  # the fallback prior when experts disagree on sf^2
    if method in ("nle", "moe") and distances is None:
        raise ValueError(f"aggregation {method!r} needs the distances to the cluster means")

    if method == "nle":
        nearest = np.argmin(distances, axis=0)
        w = np.zeros_like(var)
        w[nearest, np.arange(var.shape[1])] = 1.0
        cols = np.arange(var.shape[1])
        return means[nearest, cols], var[nearest, cols], w

    if method == "moe":
        if cluster_size is None:
            raise ValueError("aggregation 'moe' needs cluster_size")
        d2 = np.asarray(distances, dtype=float) ** 2 / (2.0 * float(cluster_size) ** 2)
        logw = -d2 - np.max(-d2, axis=0, keepdims=True)  # stable normalisation
        w = np.exp(logw)
        w /= w.sum(axis=0, keepdims=True)
        mean = np.einsum("kn,knp->np", w, means)
        second = np.einsum("kn,knp->np", w, means**2 + var[:, :, None])
        return mean, np.maximum(np.mean(second - mean**2, axis=1), 0.0), w

    if method == "gpoe":
        beta = _entropy_weights(var, prior)
        total = beta.sum(axis=0, keepdims=True)
        informed = total[0] > 0
        beta = np.where(informed[None, :], beta / np.where(total > 0, total, 1.0), 0.0)
        bv = beta / var
        prec = np.sum(bv, axis=0)
        inv = np.where(informed, 1.0 / np.where(informed, prec, 1.0), 0.0)
        fused_var = inv if informed.all() else np.where(informed, inv, prior_mean_var)
        return np.einsum("kn,knp->np", bv, means) * inv[:, None], fused_var, beta

    if method == "poe":
        w = np.ones_like(var)
        prec = np.sum(1.0 / var, axis=0)
    elif method == "bcm":
        w = np.ones_like(var)
        prec = np.sum(1.0 / var, axis=0) + (1.0 - K) / prior_mean_var
    else:  # rbcm
        w = _entropy_weights(var, prior)
        prec = np.sum(w / var, axis=0) + (1.0 - w.sum(axis=0)) / prior_mean_var
    prec = np.maximum(prec, 1.0 / prior_mean_var) if method in ("bcm", "rbcm") else prec
    fused_var = 1.0 / prec
    mean = np.einsum("kn,knp->np", w / var, means) * fused_var[:, None]
    return mean, fused_var, w
