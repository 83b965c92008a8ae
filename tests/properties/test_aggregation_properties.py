"""Properties of the rules that fuse GP experts (hypothesis)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from continuumkit.learning.aggregation import AGGREGATIONS, aggregate


@st.composite
def experts(draw, max_k=5, max_n=4):
    K = draw(st.integers(1, max_k))
    n = draw(st.integers(1, max_n))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    prior = rng.uniform(0.5, 2.0, K)
    var = prior[:, None] * rng.uniform(0.01, 1.2, (K, n))
    means = rng.normal(size=(K, n, 1))
    dist = rng.uniform(0.0, 3.0, (K, n))
    return means, var, prior, dist


@given(experts(), st.sampled_from(AGGREGATIONS))
def test_every_rule_gives_a_finite_positive_variance(ex, method):
    means, var, prior, dist = ex
    mean, fused, _ = aggregate(method, means, var, prior, dist, 1.0)
    assert mean.shape == means.shape[1:] and fused.shape == (means.shape[1],)
    assert np.all(np.isfinite(mean)) and np.all(fused > 0) and np.all(np.isfinite(fused))


@given(experts(), st.sampled_from(AGGREGATIONS))
def test_the_order_of_the_experts_does_not_matter(ex, method):
    means, var, prior, dist = ex
    perm = np.random.default_rng(means.shape[0]).permutation(means.shape[0])
    a = aggregate(method, means, var, prior, dist, 1.0)
    b = aggregate(method, means[perm], var[perm], prior[perm], dist[perm], 1.0)
    np.testing.assert_allclose(a[0], b[0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-10)


@given(experts(), st.sampled_from(["gpoe", "poe", "moe", "nle"]))
def test_fused_means_lie_within_the_experts_means(ex, method):
    """gpoe, poe, moe and nle weight the experts' means with non-negative weights summing to
    at most one (gpoe falls back to the prior mean 0 where no expert is informed)."""
    means, var, prior, dist = ex
    mean, _, _ = aggregate(method, means, var, prior, dist, 1.0)
    lo = np.minimum(means.min(axis=0), 0.0 if method == "gpoe" else np.inf)
    hi = np.maximum(means.max(axis=0), 0.0 if method == "gpoe" else -np.inf)
    assert np.all(mean >= lo - 1e-12) and np.all(mean <= hi + 1e-12)


@given(experts(max_k=1), st.sampled_from(["gpoe", "poe", "moe", "nle"]))
def test_copies_of_one_informed_expert_give_that_expert_for_gpoe_moe_nle(ex, method):
    means, var, prior, dist = ex
    var = np.minimum(var, 0.9 * prior[:, None])  # informed
    K = 3
    m, v, p, d = (np.repeat(a, K, axis=0) for a in (means, var, prior, dist))
    mean, fused, _ = aggregate(method, m, v, p, d, 1.0)
    np.testing.assert_allclose(mean, means[0], rtol=1e-10, atol=1e-12)
    if method in ("gpoe", "moe", "nle"):
        np.testing.assert_allclose(fused, var[0], rtol=1e-10)
    elif method == "poe":  # K identical experts: K times the precision
        np.testing.assert_allclose(fused, var[0] / K, rtol=1e-10)


@given(experts(), st.sampled_from(AGGREGATIONS), st.integers(0, 3), st.floats(-10, -1e-12))
def test_negative_variances_are_refused_by_every_rule(ex, method, where, value):
    means, var, prior, dist = ex
    var = var.copy()
    var.flat[where % var.size] = value
    with pytest.raises(ValueError, match="variances must be >= 0"):
        aggregate(method, means, var, prior, dist, 1.0)
