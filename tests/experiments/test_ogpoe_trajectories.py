import numpy as np
import pytest

import continuumkit as ck
from continuumkit.experiments import ogpoe_trajectories as ot
from continuumkit.sim.arm import MULTISINE_RATE_HZ, Q_MAX, Q_MIN, multisine_trajectory


def test_trajectory_derivatives_and_limits():
    rng = np.random.default_rng(0)
    q, qd, qdd = multisine_trajectory(4000, rng, freq_scale=1.3, posture_shift=0.1)
    dt = 1.0 / MULTISINE_RATE_HZ
    # central differences of the analytic trajectory match its analytic derivatives
    np.testing.assert_allclose((q[2:] - q[:-2]) / (2 * dt), qd[1:-1], atol=2e-4 * np.abs(qd).max())
    np.testing.assert_allclose(
        (qd[2:] - qd[:-2]) / (2 * dt), qdd[1:-1], atol=2e-4 * np.abs(qdd).max()
    )
    centre = 0.5 * (Q_MIN + Q_MAX) + 0.1
    assert np.all(np.abs(q - centre) <= 0.25 * (Q_MAX - Q_MIN) + 1e-12)


@pytest.mark.slow
def test_quick_run_scores_every_method_on_every_test_trajectory():
    r = ck.experiments.run("ogpoe-trajectories", quick=True, seed=0)
    m = r.metrics
    for test in ot._TESTS:
        for method in ot._METHODS:
            v = m[f"nmse_{method}_{test}"]
            assert np.isfinite(v) and v > 0
    # nearby inputs (phase shift): a GP on all the data predicts far better than the mean
    assert m["nmse_offline_sgpr_phase"] < 0.2
    assert m["n_experts"] >= 2 and m["partial_fit_p99_s"] >= m["partial_fit_median_s"]
    assert m["partial_fit_k2_p99_s"] >= m["partial_fit_k2_median_s"] > 0
    assert m["n_experts_shared_l5"] >= 1 and m["nmse_ratio_ogpoe_shared_l5_to_sgpr"] > 0
    # the global expert joins the fusion: same clusters as the lambda-5 shared mode, other scores
    assert m["n_experts_shared_global"] == m["n_experts_shared_l5"]
    assert m["nmse_ogpoe_shared_global_mean"] != m["nmse_ogpoe_shared_l5_mean"]
    # the linear-mean global expert (a larger reservoir: its own shared fit)
    assert m["n_experts_shared_global_linear"] >= 1
    assert m["nmse_ratio_ogpoe_shared_global_linear_to_sgpr"] > 0
    # more starts, a larger sample and more refits: other hyperparameters, the same clusters
    assert m["n_experts_shared_refits"] == m["n_experts_shared_global_linear"]
    assert m["nmse_ogpoe_shared_refits_mean"] != m["nmse_ogpoe_shared_global_linear_mean"]
    # the library's defaults: the lambda-3.5 shared mode's clusters, with the global expert
    assert m["n_experts_defaults"] == m["n_experts_shared"]
    assert m["nmse_ogpoe_defaults_mean"] != m["nmse_ogpoe_shared_mean"]
    assert len(r.tables["normalised MSE on trajectories off the training one"]) == 3
    # the reference refitted from other initial inducing inputs: other fits, scored the same way
    restarts = [
        np.mean([m[f"nmse_offline_sgpr_restart{k}_{t}"] for t in ot._TESTS]) for k in (1, 2)
    ]
    assert restarts[0] != restarts[1] and min(restarts) != m["nmse_offline_sgpr_mean"]
    assert m["sgpr_restart_ratio_min"] == min(restarts) / m["nmse_offline_sgpr_mean"]
    assert m["sgpr_restart_ratio_max"] == max(restarts) / m["nmse_offline_sgpr_mean"]
    # the CTR stream: every method scored; a GP on all the data learns the tip map
    for test in ot._TESTS:
        for method in (
            "ogpoe",
            "ogpoe_shared",
            "ogpoe_shared_global",
            "ogpoe_defaults",
            "offline_sgpr",
            "exact_gp_subset",
        ):
            assert np.isfinite(m[f"nmse_ctr_{method}_{test}"])
    assert m["nmse_ctr_offline_sgpr_phase"] < 0.1 and m["n_experts_ctr_ogpoe"] >= 2
    # on the stream's standard deviations lambda 3.75 cuts the joint space into fewer experts
    # than in the published settings' units (beta-mm, alpha-rad)
    assert m["n_experts_ctr_ogpoe_shared"] < m["n_experts_ctr_ogpoe"]
    assert m["n_experts_ctr_ogpoe_shared_global"] == m["n_experts_ctr_ogpoe_shared"]


def test_ctr_joint_trajectory_keeps_the_tube_ordering():
    betas, alphas = ot.ctr_multisine_joints(4000, 0, freq_scale=1.3, posture_shift=1.0)
    lengths = np.array([0.25, 0.2, 0.13])
    assert np.all(np.diff(betas, axis=1) > 0) and np.all(betas <= 0)
    assert np.all(np.diff(betas + lengths, axis=1) < 0)  # inner tubes end beyond outer ones
    assert np.abs(alphas).max() <= 1.5 + 1e-12
