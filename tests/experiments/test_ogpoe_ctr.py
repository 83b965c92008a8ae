"""CTR online learning: the hybrid prior before data, and the quick obstacle run."""

import numpy as np
import pytest

import continuumkit as ck
from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.learning import OGPoE
from continuumkit.learning.ctr_stream import CachedModel, features
from continuumkit.sim.ctr import HOME_BETA, learning_trajectory


def test_hybrid_mean_equals_the_ctr_model_before_any_data():
    robot = ConcentricTubeRobot.reference()
    betas, alphas = learning_trajectory(5)
    X = features(betas, alphas)
    model_fn = CachedModel(robot, X[:0], np.zeros((0, 3)))  # empty cache: solves on demand
    hybrid = OGPoE(num_inducing=5, cluster_size=3.75, mean_function=model_fn)
    expected = robot.tip_positions(betas, alphas)  # m; the models learn mm
    assert np.allclose(hybrid.predict(X), 1e3 * expected, atol=1e-6)


def test_trajectory_respects_the_joint_limits():
    betas, alphas = learning_trajectory(600)
    robot = ConcentricTubeRobot.reference()
    ends = betas + np.array([t.length for t in robot.tubes])
    assert np.all(betas <= 0) and np.all(np.diff(betas, axis=1) >= 0)
    assert np.all(np.diff(ends, axis=1) <= 0)
    assert np.all(np.abs(alphas) <= 1.0)
    # it starts at home, where the initialisation samples are, and closes smoothly
    np.testing.assert_allclose(betas[0], HOME_BETA, atol=1e-15)
    np.testing.assert_allclose(alphas[0], 0.0, atol=1e-15)
    step = np.max(np.abs(np.diff(alphas, axis=0)))
    assert np.max(np.abs(alphas[0] - alphas[-1])) <= 1.01 * step


@pytest.mark.slow
def test_quick_obstacle_run():
    r = ck.experiments.run("ogpoe-ctr-obstacle", quick=True, seed=0)
    m = r.metrics
    assert 0 < m["contact_fraction_pass1"] < 1  # the wall is met on part of the first pass
    # the wall pushes the true tip away from the free-space model: analytic errors grow there
    assert m["analytic_error_mean_pass1_mm"] > m["analytic_error_mean_pass2_mm"]
    # everything finite; the real-time loop's errors depend on the machine's timing, so the
    # learning itself is judged on the deterministic twin (same samples, no threads, no clock)
    assert all(np.isfinite(v) for v in m.values())
    assert {"hybrid_error_mean_mm", "learned_error_mean_mm", "update_median_s"} <= set(m)
    assert {"tip_paths", "error_and_experts"} <= set(r.figures)
    assert r.published["hybrid_error_max_mm"] == 5.0
    # the deterministic twin ran on the same samples
    assert np.isfinite(m["sync_hybrid_error_mean_mm"]) and np.isfinite(
        m["sync_learned_error_mean_mm"]
    )
    assert m["sync_hybrid_error_mean_mm"] < m["analytic_error_mean_mm"]
    # and once more with forgetting (its effect is tested in tests/learning/test_ogpoe.py)
    assert m["forget_hybrid_error_mean_mm"] < m["analytic_error_mean_mm"]
    assert any("forgetting" in name for name in r.tables)


def test_synchronous_twin_is_deterministic_and_learns():
    from continuumkit.learning import ctr_stream as cs

    betas, alphas = learning_trajectory(30)
    X = features(betas, alphas)
    rng = np.random.default_rng(0)
    # a smooth stand-in for the tip with tracker-like noise
    tips = np.stack([np.sin(X[:, 3]), np.cos(X[:, 4]), 0.01 * X[:, 0]], axis=1) * 0.05
    meas = np.concatenate([tips, tips]) + rng.normal(scale=3e-4, size=(60, 3))
    X_init, y_init = X[:8], tips[:8]

    def twin():
        learned, _ = cs.initial_models(0, None, X_init, y_init)
        return cs.synchronous({"learned": learned}, X, meas, 30, every=6)["learned"]

    a, b = twin(), twin()
    np.testing.assert_array_equal(a, b)  # no threads, no clock: the same numbers every time
    err = np.linalg.norm(a - meas, axis=1)
    assert err[30:].mean() < 0.5 * err[:30].mean()  # the second pass has been learned
