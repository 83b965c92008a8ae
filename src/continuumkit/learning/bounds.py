"""The sparse-GP bounds as traceable JAX functions: Titsias' collapsed SGPR bound, the online VFE
bound of Bui, Nguyen & Turner (2017), the posterior q(u) each implies, and the prediction.

Every function here takes arrays and returns arrays (no validation, no NumPy): the driver in
[`continuumkit.learning.sparse_gp`][continuumkit.learning.sparse_gp] validates, pads and optimises
around them. Masked rows of a padded batch carry weight w = 0. The kernel is an object passed in
(``kernel``: a pytree with ``gram``, ``diag`` and ``weighted_trace``, e.g. the SE-ARD kernel of Eq.
3.1, [`SquaredExponential`][continuumkit.learning.kernels.SquaredExponential]); nothing here assumes
its form.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl

from continuumkit.learning.kernels import SquaredExponential

__all__ = [
    "cholesky_jittered",
    "exact_neg_log_marginal",
    "lower_solve",
    "old_terms",
    "old_terms_jit",
    "osgpr_grams",
    "osgpr_objective",
    "osgpr_objective_and_grad",
    "osgpr_terms",
    "osgpr_terms_jit",
    "osgpr_value_and_grad",
    "predict_factored",
    "predict_gp",
    "predict_jit",
    "predict_many",
    "predict_pairs",
    "prediction_factors",
    "prediction_factors_many",
    "sgpr_objective",
    "sgpr_terms",
    "sgpr_terms_jit",
    "sgpr_value_and_grad",
    "unpack_params",
]

_LOG2PI = math.log(2.0 * math.pi)


def cholesky_jittered(K, jitter):
    """Cholesky factor of K + jitter * mean(diag K) * I."""
    n = K.shape[0]
    scale = jnp.mean(jnp.diag(K))
    return jnp.linalg.cholesky(K + (jitter * scale) * jnp.eye(n, dtype=K.dtype))


def lower_solve(L, B):
    """L^-1 B for a lower-triangular L."""
    return jsl.solve_triangular(L, B, lower=True)


def exact_neg_log_marginal(K, y):
    """-log N(y | 0, K) of an exact GP with covariance K (noise included), by Cholesky."""
    L = jnp.linalg.cholesky(K)
    a = jsl.cho_solve((L, True), y)
    return 0.5 * y @ a + jnp.sum(jnp.log(jnp.diag(L))) + 0.5 * y.shape[0] * _LOG2PI


def unpack_params(theta, M, D, kernel_type=SquaredExponential):
    """(Z, kernel, noise) from [vec Z, the kernel's unconstrained parameters, log sigma^2]."""
    Z = theta[: M * D].reshape(M, D)
    k = kernel_type.n_unconstrained(D)
    kernel = kernel_type.from_unconstrained(theta[M * D : M * D + k], checked=False)
    noise = jnp.exp(theta[M * D + k])
    return Z, kernel, noise


def _batch_terms(Z, kernel, noise, X, Y, w, jitter):
    """What both bounds start from: M, p, the batch's weight N, sigma, K_zz and its jittered
    Cholesky factor, K_zf and Y with the masked samples (w = 0) zeroed."""
    Kzz = kernel.gram(Z, Z)
    L = cholesky_jittered(Kzz, jitter)
    Kzf = kernel.gram(Z, X) * w[None, :]
    return Z.shape[0], Y.shape[1], jnp.sum(w), jnp.sqrt(noise), Kzz, L, Kzf, Y * w[:, None]


def sgpr_terms(Z, kernel, noise, X, Y, w, jitter):
    """Titsias' collapsed bound and the optimal q(u) (masked rows have w = 0)."""
    M, p, N, sigma, Kuu, L, Kuf, Yw = _batch_terms(Z, kernel, noise, X, Y, w, jitter)
    A = lower_solve(L, Kuf) / sigma
    AAT = A @ A.T
    LB = jnp.linalg.cholesky(jnp.eye(M) + AAT)
    c = lower_solve(LB, A @ Yw) / sigma
    bound = (
        -0.5 * N * p * (_LOG2PI + jnp.log(noise))
        - p * jnp.sum(jnp.log(jnp.diag(LB)))
        - 0.5 * jnp.sum(Yw * Yw) / noise
        + 0.5 * jnp.sum(c * c)
        - 0.5 * p * (kernel.weighted_trace(X, w) / noise - jnp.trace(AAT))
    )
    T = lower_solve(LB, L.T)  # LB^-1 L^T: q_cov = T^T T, q_mu = T^T c
    kzz = Kuu + (jitter * jnp.mean(jnp.diag(Kuu))) * jnp.eye(M)
    return bound, T.T @ c, T.T @ T, kzz


def old_terms(Za, ma, Sa, Kaa_old, jitter):
    """What the online bound needs from the old posterior; independent of the new parameters,
    so it is computed once per update rather than at every optimiser step:
    S_a^-1 m_a, P = S_a^-1 - K'_aa^-1 = D_a^-1, and the constant
    -m_a' S_a^-1 m_a / 2 + p (log|K'_aa| - log|S_a|) / 2."""
    p = ma.shape[1]
    LSa = cholesky_jittered(Sa, jitter)
    La = cholesky_jittered(Kaa_old, jitter)
    Sainv_ma = jsl.cho_solve((LSa, True), ma)
    eye = jnp.eye(Sa.shape[0])
    P = jsl.cho_solve((LSa, True), eye) - jsl.cho_solve((La, True), eye)
    P = 0.5 * (P + P.T)
    const = -0.5 * jnp.sum(ma * Sainv_ma) + p * (
        jnp.sum(jnp.log(jnp.diag(La))) - jnp.sum(jnp.log(jnp.diag(LSa)))
    )
    return Za, Sainv_ma, P, const


def osgpr_terms(Z, kernel, noise, X, Y, w, Za, Sainv_ma, P, const, jitter):
    """Online VFE bound of Bui et al. (2017) in Cholesky form, and the new q(b).

    With W = Lb^-1 K_ba: D = I + Lb^-1 K_bf K_fb Lb^-T / sigma^2 + W P W', c = K_bf y / sigma^2 +
    K_ba S_a^-1 m_a, and the trace term tr[P (K_aa - Q_aa)].
    """
    M, p, N, sigma, Kbb, Lb, Kbf, Yw = _batch_terms(Z, kernel, noise, X, Y, w, jitter)
    Kba = kernel.gram(Z, Za)
    Kaa_cur = kernel.gram(Za, Za)

    c = Kbf @ Yw / noise + Kba @ Sainv_ma
    Lbinv_c = lower_solve(Lb, c)
    W = lower_solve(Lb, Kba)  # (M, Ma)
    Lbinv_Kbf = lower_solve(Lb, Kbf) / sigma
    d1 = Lbinv_Kbf @ Lbinv_Kbf.T
    D = jnp.eye(M) + d1 + W @ P @ W.T
    LD = cholesky_jittered(D, jitter)
    v = lower_solve(LD, Lbinv_c)

    tr = jnp.sum(P * Kaa_cur) - jnp.sum(P * (W.T @ W))
    bound = (
        -0.5 * N * p * (_LOG2PI + jnp.log(noise))
        - 0.5 * jnp.sum(Yw * Yw) / noise
        + 0.5 * jnp.sum(v * v)
        - p * jnp.sum(jnp.log(jnp.diag(LD)))
        - 0.5 * p * (kernel.weighted_trace(X, w) / noise - jnp.trace(d1))
        - 0.5 * p * tr
        + const
    )
    T = lower_solve(LD, Lb.T)  # LD^-1 Lb^T: q_cov = T^T T, q_mu = T^T v
    kzz = Kbb + (jitter * jnp.mean(jnp.diag(Kbb))) * jnp.eye(M)
    return bound, T.T @ v, T.T @ T, kzz


def osgpr_grams(theta, X, w, Za, jitter, M, D):
    """The matrices the online bound depends on, as functions of the unconstrained parameters:
    K_bb with its jitter, K_bf (masked), K_ba, K_aa under the new hyperparameters, the noise
    and the kernel's trace term (the pullback of `jax.vjp` takes their cotangents)."""
    Z, kernel, noise = unpack_params(theta, M, D)
    Kbb = kernel.gram(Z, Z)
    Kbb_j = Kbb + (jitter * jnp.mean(jnp.diag(Kbb))) * jnp.eye(M, dtype=Kbb.dtype)
    Kbf = kernel.gram(Z, X) * w[None, :]
    return Kbb_j, Kbf, kernel.gram(Z, Za), kernel.gram(Za, Za), noise, kernel.weighted_trace(X, w)


def osgpr_objective_and_grad(theta, X, Y, w, Za, Sainv_ma, P, const, jitter, M, D):
    """The negative online bound of `osgpr_terms` and its gradient, the gradient derived by
    hand with respect to the matrices (autodiff runs through the kernels only).

    With Sigma = K_bb + K_bf K_fb / sigma^2 + K_ba P K_ab, S = Sigma^-1, c as in
    `osgpr_terms` and alpha = S c, the bound is

        F = 1/2 c' S c - p/2 (log|Sigma| - log|K_bb|) + p/2 tr(K_bb^-1 K_bf K_fb) / sigma^2
            + p/2 tr(P K_ab K_bb^-1 K_ba) - p/2 tr(P K_aa) + terms in sigma^2 and tr K_ff alone,

    so with G = -alpha alpha' / 2 - p S / 2, B = K_bb^-1 K_bf, C = K_bb^-1 K_ba:

        dF/dK_bb = G + p K_bb^-1 / 2 - p B B' / (2 sigma^2) - p C P C' / 2
        dF/dK_bf = 2 G K_bf / sigma^2 + alpha y' / sigma^2 + p B / sigma^2
        dF/dK_ba = 2 G K_ba P + alpha (S_a^-1 m_a)' + p C P,       dF/dK_aa = -p P / 2

    and the noise's derivative from the same terms; the jitter on D (relative to its diagonal's
    mean, which moves with K_bf, K_ba and sigma^2) is differentiated too. The value is the
    Cholesky form's; a test compares value and gradient with autodiff of
    `osgpr_objective`.
    """
    (Kbb_j, Kbf, Kba, Kaa, noise, trace), pullback = jax.vjp(
        lambda t: osgpr_grams(t, X, w, Za, jitter, M, D), theta
    )
    p = Y.shape[1]
    N = jnp.sum(w)
    eye = jnp.eye(M, dtype=Kbb_j.dtype)
    Yw = Y * w[:, None]
    Lb = jnp.linalg.cholesky(Kbb_j)
    KfY = Kbf @ Yw
    c = KfY / noise + Kba @ Sainv_ma
    Lbinv = lower_solve(Lb, eye)  # Lb^-1: every solve with Lb below is a product with it
    W = Lbinv @ Kba
    KK = Kbf @ Kbf.T  # the one (M, M) product over the batch; the rest is (M, M) algebra
    d1 = (Lbinv @ KK) @ Lbinv.T / noise
    WP = W @ P
    Dm = eye + d1 + WP @ W.T
    eps = jitter * jnp.mean(jnp.diag(Dm))
    LD = jnp.linalg.cholesky(Dm + eps * eye)
    T = lower_solve(LD, Lbinv)  # LD^-1 Lb^-1: S = T' T
    v = T @ c
    tr = jnp.sum(P * Kaa) - jnp.sum(WP * W)
    tr_d1 = jnp.trace(d1)
    bound = (
        -0.5 * N * p * (_LOG2PI + jnp.log(noise))
        - 0.5 * jnp.sum(Yw * Yw) / noise
        + 0.5 * jnp.sum(v * v)
        - p * jnp.sum(jnp.log(jnp.diag(LD)))
        - 0.5 * p * (trace / noise - tr_d1)
        - 0.5 * p * tr
        + const
    )
    alpha = T.T @ v
    # alpha times [alpha, y, S_a^-1 m_a]' in one product
    a_all = alpha @ jnp.concatenate([alpha, Yw, Sainv_ma]).T
    M_, n = alpha.shape[0], Yw.shape[0]
    a_alpha, a_y, a_m = a_all[:, :M_], a_all[:, M_ : M_ + n], a_all[:, M_ + n :]
    G = -0.5 * a_alpha - 0.5 * p * (T.T @ T)
    Kinv = Lbinv.T @ Lbinv  # K_bb^-1
    CP = Lbinv.T @ WP  # C P
    # Sigma with D's jitter is (1 + eps) K_bb + K_bf K_fb / sigma^2 + K_ba P K_ab, and
    # eps = jitter (1 + tr(K_bb^-1 (K_bf K_fb / sigma^2 + K_ba P K_ab)) / M) moves with them:
    # gamma = dF/d eps * d eps / d tr(...)
    gamma = jnp.sum(G * Kbb_j) * jitter / M
    # B B' / sigma^2 + C P C' = Lb^-T (D - I) Lb^-1, D - I = d1 + W P W' as built above
    quad = Lbinv.T @ (Dm - eye) @ Lbinv
    g_bb = (1.0 + eps) * G + 0.5 * p * Kinv - (0.5 * p + gamma) * quad
    # 2 G K_bf + (p + 2 gamma) B = (2 G + (p + 2 gamma) K_bb^-1) K_bf: one product over the batch
    g_bf = ((2.0 * G + (p + 2.0 * gamma) * Kinv) @ Kbf + a_y) / noise
    g_ba = 2.0 * (G @ Kba) @ P + a_m + (p + 2.0 * gamma) * CP
    g_aa = -0.5 * p * P
    g_noise = (
        -0.5 * N * p / noise
        # sum(G K_bf * K_bf) = sum(G * K_bf K_fb), G symmetric
        + (0.5 * jnp.sum(Yw * Yw) - jnp.sum(G * KK) - jnp.sum(alpha * KfY)) / noise**2
        + 0.5 * p * trace / noise**2
        - (0.5 * p + gamma) * tr_d1 / noise
    )
    g_trace = -0.5 * p / noise
    (g_theta,) = pullback((g_bb, g_bf, g_ba, g_aa, g_noise, g_trace))
    return -bound, -g_theta


def sgpr_objective(theta, X, Y, w, jitter, M, D):
    Z, kernel, noise = unpack_params(theta, M, D)
    return -sgpr_terms(Z, kernel, noise, X, Y, w, jitter)[0]


def osgpr_objective(theta, X, Y, w, Za, Sainv_ma, P, const, jitter, M, D):
    Z, kernel, noise = unpack_params(theta, M, D)
    return -osgpr_terms(Z, kernel, noise, X, Y, w, Za, Sainv_ma, P, const, jitter)[0]


sgpr_value_and_grad = jax.jit(jax.value_and_grad(sgpr_objective), static_argnums=(5, 6))
osgpr_value_and_grad = jax.jit(jax.value_and_grad(osgpr_objective), static_argnums=(9, 10))
sgpr_terms_jit = jax.jit(sgpr_terms)
osgpr_terms_jit = jax.jit(osgpr_terms)
old_terms_jit = jax.jit(old_terms)


def predict_gp(Z, kernel, q_mu, q_cov, kzz, Xs):
    """Latent mean (n, p) and variance (n,) of one sparse GP at Xs."""
    Ksz = kernel.gram(Xs, Z)
    Lz = jnp.linalg.cholesky(kzz)
    A = jsl.cho_solve((Lz, True), Ksz.T)  # Kzz^-1 Kzs, (M, n)
    mean = A.T @ q_mu
    var = kernel.diag(Xs) - jnp.sum(Ksz.T * A, 0) + jnp.sum(A * (q_cov @ A), 0)
    return mean, jnp.maximum(var, 0.0)


def prediction_factors(q_mu, q_cov, kzz):
    """What a prediction needs beyond the kernel, computed once per posterior: a = K_zz^-1 m and
    V = K_zz^-1 - K_zz^-1 S K_zz^-1 (as L^-T (I - L^-1 S L^-T) L^-1, L L' = K_zz). Then a query
    costs one matrix-vector product per expert (`predict_factored`) instead of a Cholesky
    factorisation and two triangular solves."""
    L = jnp.linalg.cholesky(kzz)
    Li = jsl.solve_triangular(L, jnp.eye(L.shape[0], dtype=L.dtype), lower=True)
    C = Li @ q_cov @ Li.T
    V = Li.T @ (jnp.eye(L.shape[0], dtype=L.dtype) - 0.5 * (C + C.T)) @ Li
    return Li.T @ (Li @ q_mu), 0.5 * (V + V.T)


def predict_factored(Z, kernel, a, V, Xs):
    """`predict_gp` from `prediction_factors`: with k = k(Z, x), the mean is k' a and
    the variance k(x, x) - k' V k."""
    K = kernel.gram(Xs, Z)  # (n, M)
    var = kernel.diag(Xs) - jnp.sum((K @ V) * K, 1)
    return K @ a, jnp.maximum(var, 0.0)


predict_jit = jax.jit(predict_gp)
#: the factors of many posteriors at once (leading axis over experts)
prediction_factors_many = jax.jit(jax.vmap(prediction_factors))
#: every expert at once from its factors: leading axis over experts, shared test inputs
predict_many = jax.jit(jax.vmap(predict_factored, in_axes=(0, 0, 0, 0, None)))


@jax.jit
def predict_pairs(Z, kernel, a, V, experts, Xs):
    """One (expert, test input) pair per leading index, each query fused from its own experts:
    the stacked factors (and the stacked kernel) are gathered at ``experts`` (P,) on the device,
    Xs is (P, D)."""
    parts = jax.tree.map(lambda x: x[experts], (Z, kernel, a, V))
    return jax.vmap(predict_factored)(*parts, Xs[:, None, :])
