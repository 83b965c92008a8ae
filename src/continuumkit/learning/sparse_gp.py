"""Sparse variational Gaussian processes: the batch (SGPR) and the streaming (OSGPR) bound.

Model: y = f(x) + e, f ~ GP(0, k) with the SE-ARD kernel (Eq. 3.1), e ~ N(0, sigma^2), and a
Gaussian q(u) over the function values u = f(Z) at M inducing inputs Z.

* :class:`SGPR` maximises Titsias' (2009) collapsed bound

      F = log N(y | 0, Q_ff + sigma^2 I) - tr(K_ff - Q_ff) / (2 sigma^2),  Q_ff = K_fu K_uu^-1 K_uf,

  jointly over Z, the kernel hyperparameters and the noise (the initial expert of OGPoE).
* :class:`OSGPR` is the online variational free energy of Bui, Nguyen & Turner (NeurIPS 2017),
  the expert update of chapter 3: the previous posterior q_old(a) = N(m_a, S_a) at the old
  inducing inputs a = f(Z_a), together with K_aa under the *old* hyperparameters, stands in for
  all the data seen so far. On a new batch the bound

      F = log N(y_hat | 0, K_hat + Sigma_hat) - tr(K_ff - Q_ff) / (2 sigma^2)
          - tr[D_a^-1 (K_aa - Q_aa)] / 2 + Delta_a,    D_a = (S_a^-1 - K'_aa^-1)^-1,

  is maximised over new inducing inputs Z_b, hyperparameters and noise; it is evaluated in the
  Cholesky form below (no explicit inverse of S_a or D_a).

Multi-output y (N, p): the kernel, noise and inducing inputs are shared, the outputs are
independent; q(u) has one mean column per output and one covariance (the posterior covariance of
a Gaussian likelihood does not depend on y).

Numerics: float64; every Cholesky factor gets jitter relative to the mean of its diagonal,
starting at 1e-8 and escalated tenfold (up to 1e-2) when a factor fails; the jitter used is
reported on the state. A factorisation that fails at the largest jitter raises
:class:`CholeskyError` rather than return NaN. Hyperparameters are optimised by SciPy's L-BFGS-B
on a jitted JAX value-and-gradient, so box bounds (l_i <= 2 lambda) hold at every iterate. Batches
are padded to a power-of-two size with a 0/1 mask, so streams of varying batch sizes compile a
handful of times only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from scipy.optimize import minimize

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.errors import ConvergenceError
from continuumkit.learning.kernels import SquaredExponential, se_ard
from continuumkit.padding import bucket_size

__all__ = [
    "OSGPR",
    "SGPR",
    "CholeskyError",
    "GPState",
    "check_xy",
    "fit_sgpr",
    "osgpr_update",
    "predict_many",
    "predict_pairs",
    "predict_state",
    "prior_state",
]

JITTER_START = 1e-8
JITTER_MAX = 1e-2
_LOG2PI = math.log(2.0 * math.pi)


class CholeskyError(ConvergenceError):
    """A covariance matrix stayed indefinite at the largest jitter tried."""


@dataclass(frozen=True)
class GPState:
    """Everything one sparse GP carries between batches.

    Attributes:
        inducing_inputs: Z, (M, D).
        lengthscale: (D,) kernel lengthscales.
        variance: kernel signal variance sf^2.
        noise_variance: likelihood noise sigma^2.
        q_mu: (M, p) posterior mean of u = f(Z), one column per output.
        q_cov: (M, M) posterior covariance of u (shared by the outputs).
        kzz: (M, M) K(Z, Z) under these hyperparameters with the jitter added: the K'_aa of the
            next online update.
        jitter: relative jitter that was needed.
        lower_bound: the bound reached on the last batch (nan for a prior state).
        n_seen: number of samples absorbed so far.
    """

    inducing_inputs: np.ndarray
    lengthscale: np.ndarray
    variance: float
    noise_variance: float
    q_mu: np.ndarray
    q_cov: np.ndarray
    kzz: np.ndarray
    jitter: float = JITTER_START
    lower_bound: float = float("nan")
    n_seen: int = 0

    @property
    def num_inducing(self) -> int:
        return self.inducing_inputs.shape[0]

    @property
    def input_dim(self) -> int:
        return self.inducing_inputs.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.q_mu.shape[1]

    @property
    def kernel(self) -> SquaredExponential:
        return SquaredExponential(self.lengthscale, self.variance)


# ---------------------------------------------------------------- traceable pieces


def _chol(K, jitter):
    n = K.shape[0]
    scale = jnp.mean(jnp.diag(K))
    return jnp.linalg.cholesky(K + (jitter * scale) * jnp.eye(n, dtype=K.dtype))


def _tri(L, B):
    return jsl.solve_triangular(L, B, lower=True)


def _unpack(theta, M, D):
    Z = theta[: M * D].reshape(M, D)
    ell = jnp.exp(theta[M * D : M * D + D])
    sf2 = jnp.exp(theta[M * D + D])
    noise = jnp.exp(theta[M * D + D + 1])
    return Z, ell, sf2, noise


def _sgpr_terms(Z, ell, sf2, noise, X, Y, w, jitter):
    """Titsias' collapsed bound and the optimal q(u) (masked rows have w = 0)."""
    M = Z.shape[0]
    p = Y.shape[1]
    N = jnp.sum(w)
    sigma = jnp.sqrt(noise)
    Kuu = se_ard(Z, Z, ell, sf2)
    L = _chol(Kuu, jitter)
    Kuf = se_ard(Z, X, ell, sf2) * w[None, :]
    Yw = Y * w[:, None]
    A = _tri(L, Kuf) / sigma
    AAT = A @ A.T
    LB = jnp.linalg.cholesky(jnp.eye(M) + AAT)
    c = _tri(LB, A @ Yw) / sigma
    bound = (
        -0.5 * N * p * (_LOG2PI + jnp.log(noise))
        - p * jnp.sum(jnp.log(jnp.diag(LB)))
        - 0.5 * jnp.sum(Yw * Yw) / noise
        + 0.5 * jnp.sum(c * c)
        - 0.5 * p * (sf2 * N / noise - jnp.trace(AAT))
    )
    T = _tri(LB, L.T)  # LB^-1 L^T: q_cov = T^T T, q_mu = T^T c
    kzz = Kuu + (jitter * jnp.mean(jnp.diag(Kuu))) * jnp.eye(M)
    return bound, T.T @ c, T.T @ T, kzz


def _old_terms(Za, ma, Sa, Kaa_old, jitter):
    """What the online bound needs from the old posterior; independent of the new parameters,
    so it is computed once per update rather than at every optimiser step:
    S_a^-1 m_a, P = S_a^-1 - K'_aa^-1 = D_a^-1, and the constant
    -m_a' S_a^-1 m_a / 2 + p (log|K'_aa| - log|S_a|) / 2."""
    p = ma.shape[1]
    LSa = _chol(Sa, jitter)
    La = _chol(Kaa_old, jitter)
    Sainv_ma = jsl.cho_solve((LSa, True), ma)
    eye = jnp.eye(Sa.shape[0])
    P = jsl.cho_solve((LSa, True), eye) - jsl.cho_solve((La, True), eye)
    P = 0.5 * (P + P.T)
    const = -0.5 * jnp.sum(ma * Sainv_ma) + p * (
        jnp.sum(jnp.log(jnp.diag(La))) - jnp.sum(jnp.log(jnp.diag(LSa)))
    )
    return Za, Sainv_ma, P, const


def _osgpr_terms(Z, ell, sf2, noise, X, Y, w, Za, Sainv_ma, P, const, jitter):
    """Online VFE bound of Bui et al. (2017) in Cholesky form, and the new q(b).

    With W = Lb^-1 K_ba: D = I + Lb^-1 K_bf K_fb Lb^-T / sigma^2 + W P W', c = K_bf y / sigma^2 +
    K_ba S_a^-1 m_a, and the trace term tr[P (K_aa - Q_aa)].
    """
    M = Z.shape[0]
    p = Y.shape[1]
    N = jnp.sum(w)
    sigma = jnp.sqrt(noise)
    Kbb = se_ard(Z, Z, ell, sf2)
    Lb = _chol(Kbb, jitter)
    Kbf = se_ard(Z, X, ell, sf2) * w[None, :]
    Kba = se_ard(Z, Za, ell, sf2)
    Kaa_cur = se_ard(Za, Za, ell, sf2)
    Yw = Y * w[:, None]

    c = Kbf @ Yw / noise + Kba @ Sainv_ma
    Lbinv_c = _tri(Lb, c)
    W = _tri(Lb, Kba)  # (M, Ma)
    Lbinv_Kbf = _tri(Lb, Kbf) / sigma
    d1 = Lbinv_Kbf @ Lbinv_Kbf.T
    D = jnp.eye(M) + d1 + W @ P @ W.T
    LD = _chol(D, jitter)
    v = _tri(LD, Lbinv_c)

    tr = jnp.sum(P * Kaa_cur) - jnp.sum(P * (W.T @ W))
    bound = (
        -0.5 * N * p * (_LOG2PI + jnp.log(noise))
        - 0.5 * jnp.sum(Yw * Yw) / noise
        + 0.5 * jnp.sum(v * v)
        - p * jnp.sum(jnp.log(jnp.diag(LD)))
        - 0.5 * p * (sf2 * N / noise - jnp.trace(d1))
        - 0.5 * p * tr
        + const
    )
    T = _tri(LD, Lb.T)  # LD^-1 Lb^T: q_cov = T^T T, q_mu = T^T v
    kzz = Kbb + (jitter * jnp.mean(jnp.diag(Kbb))) * jnp.eye(M)
    return bound, T.T @ v, T.T @ T, kzz


def _sgpr_objective(theta, X, Y, w, jitter, M, D):
    Z, ell, sf2, noise = _unpack(theta, M, D)
    return -_sgpr_terms(Z, ell, sf2, noise, X, Y, w, jitter)[0]


def _osgpr_objective(theta, X, Y, w, Za, Sainv_ma, P, const, jitter, M, D):
    Z, ell, sf2, noise = _unpack(theta, M, D)
    return -_osgpr_terms(Z, ell, sf2, noise, X, Y, w, Za, Sainv_ma, P, const, jitter)[0]


_sgpr_vg = jax.jit(jax.value_and_grad(_sgpr_objective), static_argnums=(5, 6))
_osgpr_vg = jax.jit(jax.value_and_grad(_osgpr_objective), static_argnums=(9, 10))
_sgpr_terms_jit = jax.jit(_sgpr_terms)
_osgpr_terms_jit = jax.jit(_osgpr_terms)
_old_terms_jit = jax.jit(_old_terms)


def _predict(Z, ell, sf2, q_mu, q_cov, kzz, Xs):
    Ksz = se_ard(Xs, Z, ell, sf2)
    Lz = jnp.linalg.cholesky(kzz)
    A = jsl.cho_solve((Lz, True), Ksz.T)  # Kzz^-1 Kzs, (M, n)
    mean = A.T @ q_mu
    var = sf2 - jnp.sum(Ksz.T * A, 0) + jnp.sum(A * (q_cov @ A), 0)
    return mean, jnp.maximum(var, 0.0)


_predict_jit = jax.jit(_predict)
#: every expert at once: leading axis over experts, shared test inputs
predict_many = jax.jit(jax.vmap(_predict, in_axes=(0, 0, 0, 0, 0, 0, None)))
#: one (expert, test input) pair per leading index: each query fused from its own experts
predict_pairs = jax.jit(jax.vmap(_predict))


# ---------------------------------------------------------------- NumPy-level driver


def _pad(X, Y):
    n = X.shape[0]
    size = bucket_size(n)
    Xp = np.zeros((size, X.shape[1]))
    Yp = np.zeros((size, Y.shape[1]))
    w = np.zeros(size)
    Xp[:n], Yp[:n], w[:n] = X, Y, 1.0
    # padded rows sit at the first sample so they stay inside the data's range
    Xp[n:] = X[0]
    return Xp, Yp, w


def _pack(Z, lengthscale, variance, noise):
    return np.concatenate([np.ravel(Z), np.log(lengthscale), [np.log(variance)], [np.log(noise)]])


def _bounds(M, D, lengthscale_max, min_noise_variance, min_signal_variance):
    upper = [None] * D if lengthscale_max is None else list(np.log(lengthscale_max) * np.ones(D))
    return (
        [(None, None)] * (M * D)
        + [(None, u) for u in upper]
        + [(math.log(min_signal_variance), None)]
        + [(math.log(min_noise_variance), None)]
    )


def _optimize(vg, theta0, args, static, bounds, max_iter, jitter):
    """L-BFGS-B on vg (value and gradient of the negative bound), escalating the jitter."""
    state = {"jitter": jitter}

    def fun(theta):
        while True:
            v, g = vg(theta, *args, state["jitter"], *static)
            v = float(v)
            g = np.asarray(g)
            if math.isfinite(v) and np.all(np.isfinite(g)):
                return v, g
            if state["jitter"] * 10 > JITTER_MAX * (1 + 1e-9):
                # an extreme trial point: tell the line search to step back
                return 1e300, np.zeros_like(theta)
            state["jitter"] *= 10

    res = minimize(
        fun,
        theta0,
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"maxiter": max_iter},
    )
    return res.x, state["jitter"], res


def _until_finite(fn, jitter, failure: str, hint: str = ""):
    """Call ``fn(jitter)`` (a tuple of arrays), escalating the jitter tenfold until every output
    is finite; raise :class:`CholeskyError` with ``failure`` once JITTER_MAX did not suffice."""
    while True:
        out = tuple(np.asarray(o) for o in fn(jitter))
        if all(np.all(np.isfinite(o)) for o in out):
            return out, jitter
        if jitter * 10 > JITTER_MAX * (1 + 1e-9):
            raise CholeskyError(f"{failure} even with relative jitter {jitter:.0e}{hint}")
        jitter *= 10


def _checked_terms(terms_fn, theta_or_parts, args, jitter, what):
    """Evaluate bound and posterior, escalating jitter until every factor is finite."""
    (bound, q_mu, q_cov, kzz), jitter = _until_finite(
        lambda j: terms_fn(*theta_or_parts, *args, j),
        jitter,
        f"{what}: Cholesky factorisation failed",
        "; the inputs may contain many duplicates or the hyperparameters are degenerate",
    )
    return float(bound), q_mu, 0.5 * (q_cov + q_cov.T), kzz, jitter


def check_xy(X, Y, input_dim=None):
    """Validate training data: X (n, D) and y (n,) or (n, p) as float64, y returned 2-D."""
    X = as_float_array(X, "X", ndim=2)
    Y = as_float_array(Y, "y")
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.ndim != 2:
        raise ValueError(f"y must have shape (N,) or (N, p), got {Y.shape}")
    if X.shape[0] != Y.shape[0]:
        raise ValueError(
            f"X and y must have the same number of rows, got {X.shape[0]} and {Y.shape[0]}"
        )
    if X.shape[0] == 0:
        raise ValueError("X must contain at least one sample")
    if input_dim is not None and X.shape[1] != input_dim:
        raise ValueError(f"X must have {input_dim} columns, got {X.shape[1]}")
    return X, Y


def fit_sgpr(
    X,
    Y,
    inducing_inputs,
    kernel: SquaredExponential,
    noise_variance: float,
    *,
    lengthscale_max=None,
    min_noise_variance: float = 1e-6,
    min_signal_variance: float = 1e-6,
    max_iter: int = 200,
    optimize: bool = True,
) -> GPState:
    """Fit Titsias' SGPR from initial Z and hyperparameters; returns the optimal q(u).

    ``optimize=False`` keeps Z and the hyperparameters and only computes the posterior.
    """
    X, Y = check_xy(X, Y)
    Z = as_float_array(inducing_inputs, "inducing_inputs", trailing=(X.shape[1],), ndim=2)
    M, D = Z.shape
    ell = kernel.lengthscale
    if lengthscale_max is not None:
        ell = np.minimum(ell, _cap(lengthscale_max, D))
    noise = max(float(noise_variance), min_noise_variance * 1.0001)
    Xp, Yp, w = _pad(X, Y)
    theta = _pack(Z, ell, max(kernel.variance, min_signal_variance * 1.0001), noise)
    jitter = JITTER_START
    if optimize:
        theta, jitter, _ = _optimize(
            _sgpr_vg,
            theta,
            (Xp, Yp, w),
            (M, D),
            _bounds(M, D, _cap(lengthscale_max, D), min_noise_variance, min_signal_variance),
            max_iter,
            jitter,
        )
    Zt, ell_t, sf2_t, noise_t = (np.asarray(a) for a in _unpack(jnp.asarray(theta), M, D))
    bound, q_mu, q_cov, kzz, jitter = _checked_terms(
        _sgpr_terms_jit, (Zt, ell_t, sf2_t, noise_t), (Xp, Yp, w), jitter, "SGPR"
    )
    return GPState(
        Zt, ell_t, float(sf2_t), float(noise_t), q_mu, q_cov, kzz, jitter, bound, X.shape[0]
    )


def check_forgetting(value) -> float:
    """The forgetting factor gamma of :func:`osgpr_update`, checked to lie in (0, 1]."""
    gamma = as_scalar(value, "forgetting", positive=True)
    if gamma > 1.0:
        raise ValueError(f"forgetting must be in (0, 1], got {gamma}")
    return gamma


def _cap(lengthscale_max, D):
    if lengthscale_max is None:
        return None
    return np.broadcast_to(np.asarray(lengthscale_max, dtype=float), (D,)) * (1 - 1e-9)


def osgpr_update(
    state: GPState,
    X,
    Y,
    inducing_inputs=None,
    *,
    kernel: SquaredExponential | None = None,
    noise_variance: float | None = None,
    lengthscale_max=None,
    min_noise_variance: float = 1e-6,
    min_signal_variance: float = 1e-6,
    max_iter: int = 200,
    optimize: bool = True,
    forgetting: float = 1.0,
) -> GPState:
    """One online VFE update (Bui et al. 2017) of ``state`` with the batch (X, Y).

    Args:
        state: the posterior so far (Z_a, m_a, S_a, K'_aa and the hyperparameters, which are the
            starting point of the optimisation).
        X, Y: the new batch, (n, D) and (n,) or (n, p).
        inducing_inputs: initial Z_b (M, D); defaults to Z_a.
        kernel, noise_variance: initial hyperparameters; default to the state's.
        optimize: False keeps Z_b and the hyperparameters fixed (then, for Z_b = Z_a, the update
            is exact Bayesian conditioning of the sparse model).
        forgetting: gamma in (0, 1], the power to which the old data's term q_old(a) / p_old(a)
            of the bound is raised (1: the bound of Bui et al. as published). Its precision
            P = S_a^-1 - K'_aa^-1, natural mean S_a^-1 m_a and constant scale by gamma: the
            data seen so far count as if their noise variance were sigma^2 / gamma, so after k
            updates an old batch weighs gamma^k, as in exponentially weighted recursive least
            squares. An addition to the source, for targets that change (a removed obstacle).
    """
    gamma = check_forgetting(forgetting)
    X, Y = check_xy(X, Y, state.input_dim)
    if Y.shape[1] != state.n_outputs:
        raise ValueError(f"y must have {state.n_outputs} output column(s), got {Y.shape[1]}")
    Z = state.inducing_inputs if inducing_inputs is None else inducing_inputs
    Z = as_float_array(Z, "inducing_inputs", trailing=(state.input_dim,), ndim=2)
    M, D = Z.shape
    kernel = state.kernel if kernel is None else kernel
    noise = state.noise_variance if noise_variance is None else float(noise_variance)
    ell = kernel.lengthscale
    if lengthscale_max is not None:
        ell = np.minimum(ell, _cap(lengthscale_max, D))
    noise = max(noise, min_noise_variance * 1.0001)
    Xp, Yp, w = _pad(X, Y)
    theta = _pack(Z, ell, max(kernel.variance, min_signal_variance * 1.0001), noise)
    # the old posterior's factors, with jitter escalated if they fail
    old, jitter = _until_finite(
        lambda j: _old_terms_jit(state.inducing_inputs, state.q_mu, state.q_cov, state.kzz, j),
        JITTER_START,
        "OSGPR: the old posterior's covariance is not positive definite",
    )
    if gamma != 1.0:
        Za, Sainv_ma, P, const = old
        old = (Za, gamma * Sainv_ma, gamma * P, gamma * const)
    if optimize:
        theta, jitter, _ = _optimize(
            _osgpr_vg,
            theta,
            (Xp, Yp, w, *old),
            (M, D),
            _bounds(M, D, _cap(lengthscale_max, D), min_noise_variance, min_signal_variance),
            max_iter,
            jitter,
        )
    Zt, ell_t, sf2_t, noise_t = (np.asarray(a) for a in _unpack(jnp.asarray(theta), M, D))
    bound, q_mu, q_cov, kzz, jitter = _checked_terms(
        _osgpr_terms_jit, (Zt, ell_t, sf2_t, noise_t), (Xp, Yp, w, *old), jitter, "OSGPR"
    )
    return GPState(
        Zt,
        ell_t,
        float(sf2_t),
        float(noise_t),
        q_mu,
        q_cov,
        kzz,
        jitter,
        bound,
        state.n_seen + X.shape[0],
    )


def prior_state(inducing_inputs, kernel: SquaredExponential, noise_variance: float, n_outputs=1):
    """The GP prior written as a state: q(u) = p(u) = N(0, K_zz).

    An online update from this state is exactly the SGPR fit of the batch.
    """
    Z = as_float_array(inducing_inputs, "inducing_inputs", trailing=(kernel.input_dim,), ndim=2)
    K = np.asarray(se_ard(Z, Z, kernel.lengthscale, kernel.variance))
    K = K + JITTER_START * np.mean(np.diag(K)) * np.eye(Z.shape[0])
    return GPState(
        Z,
        kernel.lengthscale,
        kernel.variance,
        float(noise_variance),
        np.zeros((Z.shape[0], n_outputs)),
        K.copy(),
        K,
    )


def predict_state(state: GPState, X, include_noise: bool = False):
    """Posterior mean (n, p) and variance (n,) of f (or of y with ``include_noise``) at X."""
    X = as_float_array(X, "X", trailing=(state.input_dim,), ndim=2)
    mean, var = _predict_jit(
        state.inducing_inputs,
        state.lengthscale,
        state.variance,
        state.q_mu,
        state.q_cov,
        state.kzz,
        X,
    )
    var = np.asarray(var)
    if include_noise:
        var = var + state.noise_variance
    return np.asarray(mean), var


# ---------------------------------------------------------------- estimators


class _SparseGPBase:
    def __init__(
        self,
        num_inducing: int = 50,
        lengthscale_bound=None,
        min_noise_variance: float = 1e-6,
        max_iter: int = 200,
        optimize: bool = True,
        seed: int = 0,
    ):
        self.num_inducing = num_inducing
        self.lengthscale_bound = lengthscale_bound
        self.min_noise_variance = min_noise_variance
        self.max_iter = max_iter
        self.optimize = optimize
        self.seed = seed

    def _check_params(self):
        as_int(self.num_inducing, "num_inducing", minimum=1)
        as_int(self.max_iter, "max_iter", minimum=0)
        as_scalar(self.min_noise_variance, "min_noise_variance", positive=True)
        if self.lengthscale_bound is not None:
            b = as_float_array(self.lengthscale_bound, "lengthscale_bound")
            if np.any(b <= 0):
                raise ValueError("lengthscale_bound must be > 0")

    def _initial_fit(self, X, Y, rng):
        n = X.shape[0]
        Z = initial_inducing_inputs(X, self.num_inducing, rng)
        ell = np.where(np.std(X, 0) > 0, np.std(X, 0), 1.0)
        if self.lengthscale_bound is not None:
            ell = np.minimum(ell, 0.5 * np.asarray(self.lengthscale_bound, dtype=float))
        var = float(np.mean(np.var(Y, 0))) if n > 1 else 1.0
        var = var if var > 0 else 1.0
        return fit_sgpr(
            X,
            Y,
            Z,
            SquaredExponential(ell, var),
            0.1 * var,
            lengthscale_max=self.lengthscale_bound,
            min_noise_variance=self.min_noise_variance,
            max_iter=self.max_iter,
            optimize=self.optimize,
        )

    def predict(self, X, return_std: bool = False):
        """Posterior mean of f at X (shape (n,) for a 1-D target, else (n, p)); with
        ``return_std`` also the latent standard deviation (n,)."""
        if not hasattr(self, "state_"):
            raise RuntimeError(f"{type(self).__name__} is not fitted yet")
        mean, var = predict_state(self.state_, X)
        if self._squeeze:
            mean = mean[:, 0]
        return (mean, np.sqrt(var)) if return_std else mean

    @property
    def lower_bound_(self) -> float:
        return self.state_.lower_bound


class SGPR(_SparseGPBase):
    """Titsias' sparse GP regression (batch): Z initialised as a random subset of X, then
    optimised with the hyperparameters on the collapsed bound.

    Example:
        >>> import numpy as np
        >>> x = np.linspace(-3, 3, 60)[:, None]
        >>> gp = SGPR(num_inducing=15).fit(x, np.sin(x[:, 0]))
        >>> bool(abs(gp.predict([[0.5]])[0] - np.sin(0.5)) < 0.05)
        True
    """

    def fit(self, X, y):
        self._check_params()
        X, Y = check_xy(X, y)
        self._squeeze = np.ndim(y) == 1
        self.state_ = self._initial_fit(X, Y, np.random.default_rng(self.seed))
        return self


class OSGPR(_SparseGPBase):
    """Streaming sparse GP (Bui et al. 2017): the first batch is an SGPR fit, each later batch an
    online VFE update with Z_b initialised from a mix of the old Z_a and the new inputs
    (``forgetting`` < 1 down-weights the old data at every update, see :func:`osgpr_update`)."""

    def __init__(self, *args, forgetting: float = 1.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.forgetting = forgetting

    def _check_params(self):
        super()._check_params()
        check_forgetting(self.forgetting)

    def partial_fit(self, X, y):
        if not hasattr(self, "state_"):
            self._check_params()
            X, Y = check_xy(X, y)
            self._squeeze = np.ndim(y) == 1
            self._rng = np.random.default_rng(self.seed)
            self.state_ = self._initial_fit(X, Y, self._rng)
            return self
        X, Y = check_xy(X, y, self.state_.input_dim)
        Z = mix_inducing_inputs(self.state_.inducing_inputs, X, self._rng)
        self.state_ = osgpr_update(
            self.state_,
            X,
            Y,
            Z,
            lengthscale_max=self.lengthscale_bound,
            min_noise_variance=self.min_noise_variance,
            max_iter=self.max_iter,
            optimize=self.optimize,
            forgetting=self.forgetting,
        )
        return self


def initial_inducing_inputs(X, M: int, rng):
    """M initial inducing inputs: a random subset of X, or, with fewer than M samples, the
    samples repeated with a small spread (1% of each input's spread, plus 1e-5)."""
    n, D = X.shape
    if n >= M:
        return X[rng.choice(n, M, replace=False)]
    spread = 1e-2 * (X.std(axis=0) + 1e-3)
    return X[rng.choice(n, M, replace=True)] + spread * rng.standard_normal((M, D))


def mix_inducing_inputs(Z_old, X_new, rng, fraction: float = 0.5):
    """Initial Z_b: the old inducing inputs with up to ``fraction`` of them (and at most one per
    new sample) replaced by randomly chosen new inputs; M stays fixed."""
    M = Z_old.shape[0]
    k = min(max(round(fraction * M), 1 if fraction > 0 else 0), X_new.shape[0])
    Z = np.array(Z_old, copy=True)
    if k > 0:
        Z[rng.choice(M, k, replace=False)] = X_new[rng.choice(X_new.shape[0], k, replace=False)]
    return Z
