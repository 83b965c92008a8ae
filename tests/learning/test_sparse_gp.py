"""SGPR and OSGPR against the exact GP, a dense derivation of the online bound, and each other."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from continuumkit.learning import (
    OSGPR,
    SGPR,
    CholeskyError,
    SquaredExponential,
    fit_sgpr,
    osgpr_update,
    predict_state,
    prior_state,
    sparse_gp,
)
from continuumkit.runtime import CompileCounter


def _data(n=40, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-3, 3, (n, 2))
    return X, np.sin(X[:, 0]) + 0.1 * rng.standard_normal(n), rng


def test_kernel_formula():
    k = SquaredExponential([0.5, 2.0], 1.7)
    a, b = np.array([[0.1, 0.2]]), np.array([[0.4, -1.0]])
    d = (a - b)[0] / k.lengthscale
    assert k(a, b)[0, 0] == pytest.approx(1.7 * np.exp(-0.5 * d @ d), rel=1e-14)
    assert np.allclose(
        SquaredExponential.from_unconstrained(k.to_unconstrained()).lengthscale, [0.5, 2]
    )
    with pytest.raises(ValueError, match="lengthscale"):
        SquaredExponential([1.0, -1.0], 1.0)


def test_sgpr_with_all_points_equals_exact_gp():
    X, y, rng = _data()
    k, s2 = SquaredExponential([1.0, 1.5], 0.8), 0.05
    state = fit_sgpr(X, y, X, k, s2, optimize=False)
    Xs = rng.uniform(-3, 3, (15, 2))
    K = k(X) + s2 * np.eye(len(X))
    Ks = k(Xs, X)
    mean = Ks @ np.linalg.solve(K, y)
    var = 0.8 - np.sum(Ks * np.linalg.solve(K, Ks.T).T, axis=1)
    m, v = predict_state(state, Xs)
    assert np.max(np.abs(m[:, 0] - mean)) < 1e-6
    assert np.max(np.abs(v - var)) < 1e-6
    # the bound is the exact log marginal likelihood when Z = X (Eq. 3.2)
    exact = multivariate_normal(np.zeros(len(X)), K).logpdf(y)
    assert state.lower_bound == pytest.approx(exact, abs=1e-4)


def _naive_online_bound(Z, k, s2, X, y, Za, ma, Sa, Kaa_old):
    """Bui et al. (2017) collapsed bound written densely from its derivation:
    log N([y, y_a] | 0, K_fb Kbb^-1 K_bf + diag(s2 I, D_a)) - tr(K_ff - Q_ff)/(2 s2)
    - tr(D_a^-1 Q_a)/2 + y_a' D_a^-1 y_a / 2 + log|2 pi D_a|/2 - m_a' S_a^-1 m_a / 2
    - (log|S_a| - log|K'_aa|)/2, with D_a = (S_a^-1 - K'_aa^-1)^-1, y_a = D_a S_a^-1 m_a."""
    Kbb = k(Z) + 1e-8 * k.variance * np.eye(len(Z))
    Kbf, Kba, Kaa, Kff = k(Z, X), k(Z, Za), k(Za), k(X)
    P = np.linalg.inv(Sa) - np.linalg.inv(Kaa_old)
    Da = np.linalg.inv(P)
    ya = Da @ np.linalg.solve(Sa, ma)
    Kfh = np.vstack([Kbf.T, Kba.T])
    cov = Kfh @ np.linalg.solve(Kbb, Kfh.T)
    n, na = len(X), len(Za)
    Sig = np.block([[s2 * np.eye(n), np.zeros((n, na))], [np.zeros((na, n)), Da]])
    yh = np.concatenate([y, ya])
    Qa = Kaa - Kba.T @ np.linalg.solve(Kbb, Kba)
    Qff = Kbf.T @ np.linalg.solve(Kbb, Kbf)
    F = multivariate_normal(np.zeros(len(yh)), cov + Sig).logpdf(yh)
    F += -0.5 / s2 * np.trace(Kff - Qff) - 0.5 * np.trace(P @ Qa)
    F += 0.5 * ya @ P @ ya + 0.5 * np.linalg.slogdet(2 * np.pi * Da)[1]
    F += -0.5 * ma @ np.linalg.solve(Sa, ma)
    F += -0.5 * (np.linalg.slogdet(Sa)[1] - np.linalg.slogdet(Kaa_old)[1])
    return F


def test_online_bound_matches_dense_derivation_with_new_hyperparameters():
    rng = np.random.default_rng(1)
    X1 = rng.uniform(0, 3, (30, 1))
    y1 = np.sin(2 * X1[:, 0]) + 0.1 * rng.standard_normal(30)
    old = fit_sgpr(
        X1, y1, rng.uniform(0, 3, (6, 1)), SquaredExponential([0.7], 1.2), 0.02, optimize=False
    )
    X2 = rng.uniform(2, 5, (25, 1))
    y2 = np.sin(2 * X2[:, 0]) + 0.1 * rng.standard_normal(25)
    k2, Z = SquaredExponential([0.4], 0.8), rng.uniform(0, 5, (7, 1))
    new = osgpr_update(old, X2, y2, Z, kernel=k2, noise_variance=0.05, optimize=False)
    ref = _naive_online_bound(
        Z, k2, 0.05, X2, y2, old.inducing_inputs, old.q_mu[:, 0], old.q_cov, old.kzz
    )
    assert new.lower_bound == pytest.approx(ref, rel=1e-5)


def test_online_update_from_the_prior_equals_sgpr():
    X, y, rng = _data()
    Z = X[:10]
    k, s2 = SquaredExponential([1.0, 1.5], 0.8), 0.05
    batch = fit_sgpr(X, y, Z, k, s2, optimize=False)
    # old hyperparameters and inducing inputs deliberately different
    prior = prior_state(rng.uniform(-3, 3, (7, 2)), SquaredExponential([0.7, 2.0], 1.3), 0.3)
    online = osgpr_update(prior, X, y, Z, kernel=k, noise_variance=s2, optimize=False)
    assert online.lower_bound == pytest.approx(batch.lower_bound, rel=1e-7)
    assert np.allclose(online.q_mu, batch.q_mu, atol=1e-7)
    assert np.allclose(online.q_cov, batch.q_cov, atol=1e-7)


def test_sequential_updates_with_fixed_hyperparameters_are_exact():
    X, y, _ = _data()
    Z = X[:10]
    k, s2 = SquaredExponential([1.0, 1.5], 0.8), 0.05
    both = fit_sgpr(X, y, Z, k, s2, optimize=False)
    first = fit_sgpr(X[:20], y[:20], Z, k, s2, optimize=False)
    second = osgpr_update(first, X[20:], y[20:], Z, optimize=False)
    assert np.allclose(second.q_mu, both.q_mu, atol=1e-6)
    assert np.allclose(second.q_cov, both.q_cov, atol=1e-7)
    # the online bound is the increment log p(y2 | y1) of the batch bound
    assert first.lower_bound + second.lower_bound == pytest.approx(both.lower_bound, abs=1e-4)


def test_forgetting_weighs_old_data_as_if_their_noise_were_inflated():
    # raising the old data's term q_old(a) / p_old(a) to the power gamma is, for a Gaussian
    # likelihood, the old batch observed with noise variance s2 / gamma: compare with the DTC
    # posterior of u for that heteroscedastic noise, written out densely here
    X, y, _ = _data()
    Z = X[:10]
    k, s2, gamma = SquaredExponential([1.0, 1.5], 0.8), 0.05, 0.3
    first = fit_sgpr(X[:20], y[:20], Z, k, s2, optimize=False)
    second = osgpr_update(first, X[20:], y[20:], Z, optimize=False, forgetting=gamma)
    Kuu, Kuf = k(Z, Z), k(Z, X)
    precision = np.where(np.arange(len(X)) < 20, gamma / s2, 1.0 / s2)
    A = Kuu + (Kuf * precision) @ Kuf.T
    cov = Kuu @ np.linalg.solve(A, Kuu)
    mean = Kuu @ np.linalg.solve(A, Kuf @ (precision * y))
    assert np.allclose(second.q_mu[:, 0], mean, atol=1e-6)
    assert np.allclose(second.q_cov, cov, atol=1e-6)
    # gamma = 1 is the published bound, bit for bit
    plain = osgpr_update(first, X[20:], y[20:], Z, optimize=False)
    same = osgpr_update(first, X[20:], y[20:], Z, optimize=False, forgetting=1.0)
    assert np.array_equal(plain.q_mu, same.q_mu) and plain.lower_bound == same.lower_bound
    for bad in (0.0, 1.5, -0.1):
        with pytest.raises(ValueError, match="forgetting"):
            osgpr_update(first, X[20:], y[20:], Z, forgetting=bad)


def test_osgpr_first_batch_is_sgpr():
    X, y, _ = _data()
    a = SGPR(num_inducing=8, seed=3).fit(X, y)
    b = OSGPR(num_inducing=8, seed=3).partial_fit(X, y)
    assert a.lower_bound_ == b.lower_bound_
    assert np.array_equal(a.predict(X), b.predict(X))


@pytest.mark.statistical  # CI runs it again with the CPU features limited to AVX2
def test_streaming_three_shifted_batches_ends_near_batch_fit():
    rng = np.random.default_rng(0)
    x = np.sort(rng.uniform(0, 6, 300))
    f = lambda t: np.sin(3 * t) + 0.5 * np.cos(5 * t)  # noqa: E731
    y = f(x) + 0.1 * rng.standard_normal(300)
    batch = SGPR(num_inducing=20).fit(x[:, None], y)
    stream = OSGPR(num_inducing=20)
    for b in range(3):
        stream.partial_fit(x[b * 100 : (b + 1) * 100, None], y[b * 100 : (b + 1) * 100])
    xt = np.linspace(0, 6, 300)[:, None]
    mb, sb = batch.predict(xt, return_std=True)
    ms, ss = stream.predict(xt, return_std=True)
    assert np.max(np.abs(mb - ms)) < 0.03
    assert np.max(np.abs(sb - ss)) < 0.03
    assert np.sqrt(np.mean((ms - f(xt[:, 0])) ** 2)) < 0.05


def test_lengthscale_bound_is_respected_at_the_optimum():
    x = np.linspace(0, 1, 50)[:, None]
    y = 0.3 * x[:, 0]  # a straight line wants an infinite lengthscale
    gp = OSGPR(num_inducing=5, lengthscale_bound=0.2).partial_fit(x, y)
    gp.partial_fit(x + 0.5, 0.3 * (x[:, 0] + 0.5))
    assert gp.state_.lengthscale[0] <= 0.2
    assert gp.state_.lengthscale[0] > 0.19  # it pushes against the bound


def test_multi_output_shares_covariance():
    X, y, _ = _data()
    Y = np.stack([y, 2 * y], axis=1)
    gp = SGPR(num_inducing=10, optimize=False).fit(X, Y)
    m = gp.predict(X[:5])
    assert m.shape == (5, 2)
    assert np.allclose(m[:, 1], 2 * m[:, 0], atol=1e-10)


def _state_with_cov(cov_eigenvalue_shift):
    X, y, _ = _data()
    st = fit_sgpr(X, y, X[:6], SquaredExponential([1.0, 1.5], 0.8), 0.05, optimize=False)
    w, V = np.linalg.eigh(st.q_cov)
    w = w.copy()
    w[0] = cov_eigenvalue_shift * np.mean(np.diag(st.q_cov))
    return X, y, sparse_gp.GPState(**{**st.__dict__, "q_cov": (V * w) @ V.T})


def test_cholesky_failure_raises_clear_error():
    X, y, st = _state_with_cov(-1.0)  # an indefinite old posterior: no jitter can save it
    with pytest.raises(CholeskyError, match="jitter"):
        osgpr_update(st, X, y, optimize=False)


def test_jitter_escalation_recovers_and_is_reported():
    X, y, st = _state_with_cov(-1e-6)  # slightly indefinite: 1e-8 fails, a larger jitter works
    new = osgpr_update(st, X, y, optimize=False)
    assert np.isfinite(new.lower_bound) and np.all(np.isfinite(new.q_mu))
    assert new.jitter > 1e-6


def test_bad_input():
    gp = SGPR(num_inducing=3)
    with pytest.raises(ValueError, match="same number of rows"):
        gp.fit(np.zeros((4, 1)), np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        gp.fit(np.full((4, 1), np.nan), np.zeros(4))
    with pytest.raises(RuntimeError, match="not fitted"):
        SGPR().predict([[0.0]])


def test_factored_prediction_equals_the_cholesky_form():
    from continuumkit.learning import SquaredExponential, fit_sgpr
    from continuumkit.learning.bounds import predict_factored, predict_gp, prediction_factors

    rng = np.random.default_rng(5)
    x = rng.uniform(-3, 3, (70, 2))
    y = np.sin(x[:, 0]) * np.cos(x[:, 1]) + 0.05 * rng.standard_normal(70)
    s = fit_sgpr(x, y, x[:9], SquaredExponential([1.0, 1.0], 1.0), 0.05, max_iter=30)
    xs = rng.uniform(-4, 4, (13, 2))
    ref_m, ref_v = predict_gp(s.inducing_inputs, s.kernel, s.q_mu, s.q_cov, s.kzz, xs)
    factors = prediction_factors(s.q_mu, s.q_cov, s.kzz)
    m, v = predict_factored(s.inducing_inputs, s.kernel, *factors, xs)
    np.testing.assert_allclose(m, ref_m, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(v, ref_v, rtol=1e-7, atol=1e-10)


def test_the_bounds_take_any_kernel_object():
    """The bounds use only the kernel object's gram / diag / weighted_trace: with a kernel
    written here (a linear-plus-constant kernel, not the SE one) and Z = X, Titsias' bound
    equals the exact log marginal likelihood, and the online bound from the prior equals it."""
    from dataclasses import dataclass

    import jax
    import jax.numpy as jnp

    from continuumkit.learning.bounds import (
        exact_neg_log_marginal,
        old_terms,
        osgpr_terms,
        sgpr_terms,
    )

    @jax.tree_util.register_dataclass
    @dataclass
    class Linear:
        slope: jax.Array
        offset: jax.Array

        def gram(self, a, b):
            return self.slope * a @ b.T + self.offset

        def diag(self, x):
            return self.slope * jnp.sum(x * x, 1) + self.offset

        def weighted_trace(self, x, w):
            return jnp.sum(w * self.diag(x))

    rng = np.random.default_rng(3)
    X = rng.standard_normal((6, 2))
    y = rng.standard_normal((6, 1))
    w = np.ones(6)
    k, noise = Linear(jnp.asarray(0.7), jnp.asarray(0.4)), 0.3
    K = np.asarray(k.gram(X, X)) + noise * np.eye(6)
    exact = -float(exact_neg_log_marginal(jnp.asarray(K), jnp.asarray(y[:, 0])))
    # rank 3: Z = X with jitter 1e-12 makes Q_ff = K_ff to ~1e-9
    bound = float(sgpr_terms(X, k, noise, X, y, w, 1e-12)[0])
    assert bound == pytest.approx(exact, abs=1e-6)
    Kzz = np.asarray(k.gram(X, X))
    old = old_terms(X, np.zeros((6, 1)), Kzz, Kzz, 1e-12)
    online = float(osgpr_terms(X, k, noise, X, y, w, *old, 1e-12)[0])
    assert online == pytest.approx(exact, abs=1e-4)


def test_the_online_bounds_hand_gradient_equals_autodiff():
    """osgpr_objective_and_grad: the value of the Cholesky form and its autodiff gradient (to
    1e-6 relative: both are float64 through ill-conditioned K_bb), at several parameter points,
    with and without padded rows and for two outputs."""
    import jax
    import jax.numpy as jnp

    from continuumkit.learning import SquaredExponential, fit_sgpr
    from continuumkit.learning import bounds as bd
    from continuumkit.learning.sparse_gp import _pack, _pad

    rng = np.random.default_rng(1)
    D, M = 3, 12
    X = rng.standard_normal((150, D))
    Y = np.c_[np.sin(X[:, 0]) + 0.1 * rng.standard_normal(150), np.cos(X[:, 1])]
    st = fit_sgpr(X[:60], Y[:60], X[:M], SquaredExponential(np.ones(D), 1.0), 0.1, max_iter=20)
    old = bd.old_terms(st.inducing_inputs, st.q_mu, st.q_cov, st.kzz, 1e-8)
    autodiff = jax.value_and_grad(bd.osgpr_objective)
    for n, p, scale in ((50, 2, 1.0), (37, 1, 1.7), (90, 2, 0.6)):
        Xp, Yp, w = _pad(X[60 : 60 + n], Y[60 : 60 + n, :p])
        Z = np.concatenate([st.inducing_inputs[:6], X[60:66]])
        theta = jnp.asarray(
            _pack(Z, scale * st.lengthscale, 1.3 * st.variance, 0.7 * scale * st.noise_variance)
        )
        o = (old[0], old[1][:, :p], old[2], old[3])
        args = (Xp, Yp, w, *o, 1e-8, M, D)
        f_ad, g_ad = autodiff(theta, *args)
        f_an, g_an = bd.osgpr_objective_and_grad(theta, *args)
        assert float(f_an) == pytest.approx(float(f_ad), rel=1e-9)
        np.testing.assert_allclose(g_an, g_ad, rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(g_ad))))


def test_expert_updates_with_the_hand_gradient_reach_autodiffs_bound():
    from continuumkit.learning import SquaredExponential, fit_sgpr, osgpr_update

    rng = np.random.default_rng(2)
    x = rng.uniform(-3, 3, (160, 2))
    y = np.sin(x[:, 0]) * np.cos(x[:, 1]) + 0.05 * rng.standard_normal(160)
    st = fit_sgpr(x[:80], y[:80], x[:10], SquaredExponential([1.0, 1.0], 1.0), 0.05, max_iter=40)
    a = osgpr_update(st, x[80:], y[80:], max_iter=200)
    b = osgpr_update(st, x[80:], y[80:], max_iter=200, optimizer="jax-autodiff")
    assert a.lower_bound == pytest.approx(b.lower_bound, rel=1e-4, abs=1e-3)


def test_the_se_kernels_closed_form_vjp_equals_autodiff():
    import jax
    import jax.numpy as jnp

    from continuumkit.learning.kernels import se_ard, se_ard_gram

    rng = np.random.default_rng(4)
    x1, x2 = rng.standard_normal((7, 3)), rng.standard_normal((5, 3))
    ell, sf2 = jnp.asarray([0.7, 1.3, 2.0]), jnp.asarray(1.7)
    G = rng.standard_normal((7, 7))
    for a, b in ((x1, x2), (x1, x1)):  # a cross Gram and a symmetric one (zero distances)
        ref = jax.vjp(se_ard, a, b, ell, sf2)[1](G[: len(a), : len(b)])
        got = jax.vjp(se_ard_gram, a, b, ell, sf2)[1](G[: len(a), : len(b)])
        np.testing.assert_array_equal(se_ard_gram(a, b, ell, sf2), se_ard(a, b, ell, sf2))
        for r, g in zip(ref, got, strict=True):
            np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-12)


def test_swap_inducing_inputs_replaces_only_redundant_members():
    """Variance swap: a new input far from the set replaces the most redundant member (one of a
    near-duplicate pair); inputs the set already explains replace nothing; M is kept."""
    from continuumkit.learning.inducing import swap_inducing_inputs
    from continuumkit.learning.kernels import SquaredExponential

    k = SquaredExponential(np.array([1.0]), 1.0)
    Z = np.array([[-3.0], [0.0], [0.01], [3.0]])
    out = swap_inducing_inputs(Z, np.array([[6.0], [-3.001]]), k)
    assert out.shape == Z.shape
    assert 6.0 in out[:, 0] and -3.001 not in out[:, 0]
    assert sorted(out[:, 0].tolist())[0] == -3.0 and 3.0 in out[:, 0]
    assert (0.0 in out[:, 0]) != (0.01 in out[:, 0])  # one of the pair went
    np.testing.assert_array_equal(swap_inducing_inputs(Z, Z[[0, 3]] + 1e-4, k), Z)


def test_fixed_hyperparameters_stay_fixed():
    from continuumkit.learning.kernels import SquaredExponential

    rng = np.random.default_rng(0)
    X = rng.uniform(-3, 3, (60, 2))
    y = np.sin(X[:, 0])
    st = fit_sgpr(X[:30], y[:30], X[:8], SquaredExponential(np.ones(2), 1.0), 0.1, max_iter=20)
    k = SquaredExponential(np.array([0.7, 1.3]), 0.8)
    new = osgpr_update(
        st, X[30:], y[30:], X[30:38], kernel=k, noise_variance=0.05, fix_hyperparameters=True
    )
    np.testing.assert_allclose(new.lengthscale, [0.7, 1.3], rtol=1e-12)
    assert new.variance == pytest.approx(0.8, rel=1e-12)
    assert new.noise_variance == pytest.approx(0.05, rel=1e-12)
    assert not np.allclose(new.inducing_inputs, X[30:38])  # Z_b was optimised


def test_fit_sgpr_pad_to_is_the_same_posterior_from_one_program():
    """``pad_to`` adds zero-weight rows only: the same posterior and bound as without it, and
    one compiled program for every sample count up to it (a reservoir that fills)."""
    X, y, rng = _data(256)
    Z = X[rng.choice(256, 8, replace=False)]
    kernel = SquaredExponential(np.array([1.2, 0.8]), 1.0)
    for n in (40, 100):
        plain = fit_sgpr(X[:n], y[:n], Z, kernel, 0.05, optimize=False)
        padded = fit_sgpr(X[:n], y[:n], Z, kernel, 0.05, optimize=False, pad_to=256)
        np.testing.assert_allclose(padded.q_mu, plain.q_mu, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(padded.q_cov, plain.q_cov, rtol=1e-9, atol=1e-12)
        assert padded.lower_bound == pytest.approx(plain.lower_bound, rel=1e-10)
    with CompileCounter() as counter:
        for n in (3, 57, 129, 256):  # up to pad_to: the program compiled above
            fit_sgpr(X[:n], y[:n], Z, kernel, 0.05, optimize=False, pad_to=256)
    assert counter.programs == 0
