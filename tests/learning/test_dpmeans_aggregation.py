"""DP-means assignment rule and the fusion rules' invariants."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from continuumkit.learning import AGGREGATIONS, DPMeans, aggregate, suggest_lambda


def test_cluster_opens_exactly_when_distance_exceeds_lambda():
    dp = DPMeans(cluster_size=1.0)
    dp.add_cluster([[0.0, 0.0]])
    labels = dp.partial_fit([[1.0, 0.0], [0.0, 1.0 + 1e-9]])
    assert labels.tolist() == [0, 1]  # distance 1.0 joins, 1.0 + 1e-9 opens
    # the squared convention compares |x - mu|^2 with lambda
    sq = DPMeans(cluster_size=0.25, distance="squared")
    sq.add_cluster([[0.0]])
    assert sq.partial_fit([[0.5], [0.5 + 1e-9]]).tolist() == [0, 1]


def test_means_are_running_means_after_the_batch():
    dp = DPMeans(cluster_size=2.0)
    dp.add_cluster([[0.0], [2.0]])  # mean 1, count 2
    labels = dp.partial_fit([[2.5], [10.0], [11.0]])
    assert labels.tolist() == [0, 1, 1]
    assert np.allclose(dp.cluster_centers_.ravel(), [(0 + 2 + 2.5) / 3, 10.5])
    assert dp.counts_.tolist() == [3, 2]


def test_max_clusters_caps_new_clusters():
    dp = DPMeans(cluster_size=0.1, max_clusters=2)
    assert dp.partial_fit([[0.0], [1.0], [5.0]]).tolist() == [0, 1, 1]


def test_suggest_lambda_is_the_average_radius():
    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal(c, 0.1, (200, 2)) for c in ([0, 0], [5, 5], [0, 5])])
    lam = suggest_lambda(X, 3, seed=0)
    # mean distance of a 2-D normal with sd 0.1 to its centre: 0.1 sqrt(pi/2)
    assert lam == pytest.approx(0.1 * np.sqrt(np.pi / 2), rel=0.1)


def test_dpmeans_bad_input():
    with pytest.raises(ValueError, match="cluster_size"):
        DPMeans(cluster_size=-1.0).partial_fit([[0.0]])
    with pytest.raises(ValueError, match="distance"):
        DPMeans(cluster_size=1.0, distance="manhattan").partial_fit([[0.0]])


@settings(max_examples=50)
@given(
    st.lists(st.floats(1e-4, 10.0), min_size=2, max_size=6),
    st.lists(st.floats(-3, 3), min_size=6, max_size=6),
)
def test_gpoe_weights_nonnegative_and_normalised(variances, mus):
    K = len(variances)
    var = np.array(variances)[:, None]
    means = np.array(mus[:K])[:, None, None]
    prior = np.full(K, 2.0)
    mean, fused, beta = aggregate("gpoe", means, var, prior)
    assert np.all(beta >= 0)
    informed = var[:, 0] < 2.0
    if informed.any():
        assert beta.sum() == pytest.approx(1.0)
        assert fused[0] > 0 and np.isfinite(mean).all()
    else:  # every expert at or above its prior variance: the prior
        assert fused[0] == 2.0 and mean[0, 0] == 0.0


def test_gpoe_falls_back_to_prior_far_from_data():
    means = np.array([[[0.3]], [[-0.2]]])
    var = np.array([[1.0], [1.0]])  # equal to the prior variance: no information
    mean, fused, _ = aggregate("gpoe", means, var, np.array([1.0, 1.0]))
    assert mean[0, 0] == 0.0 and fused[0] == 1.0


def test_single_expert_rules_reduce_to_that_expert():
    means, var, prior = np.array([[[0.7]]]), np.array([[0.2]]), np.array([1.0])
    for method in set(AGGREGATIONS) - {"rbcm"}:
        mean, fused, _ = aggregate(method, means, var, prior, np.zeros((1, 1)), 1.0)
        assert mean[0, 0] == pytest.approx(0.7) and fused[0] == pytest.approx(0.2), method
    # rBCM blends a single expert with the prior by 1 - beta (beta = 0.5 log(1 / 0.2) < 1)
    mean, fused, _ = aggregate("rbcm", means, var, prior)
    assert 0.2 < fused[0] < 1.0 and 0.0 < mean[0, 0] < 0.7


def test_poe_is_precision_weighted():
    means = np.array([[[1.0]], [[3.0]]])
    var = np.array([[1.0], [3.0]])
    mean, fused, _ = aggregate("poe", means, var, np.array([5.0, 5.0]))
    assert fused[0] == pytest.approx(0.75) and mean[0, 0] == pytest.approx(0.75 * (1 + 1))


def test_nle_and_moe_follow_distances():
    means = np.array([[[1.0]], [[3.0]]])
    var = np.array([[0.1], [0.1]])
    d = np.array([[0.1], [2.0]])
    assert aggregate("nle", means, var, np.ones(2), d)[0][0, 0] == 1.0
    m, _, w = aggregate("moe", means, var, np.ones(2), d, cluster_size=1.0)
    assert w.sum() == pytest.approx(1.0) and 1.0 < m[0, 0] < 2.0
    with pytest.raises(ValueError, match="aggregation"):
        aggregate("mean", means, var, np.ones(2))
