"""Sparse variational Gaussian processes: the batch (SGPR) and the streaming (OSGPR) bound.

Model: y = f(x) + e, f ~ GP(0, k) with the SE-ARD kernel (Eq. 3.1), e ~ N(0, sigma^2), and a
Gaussian q(u) over the function values u = f(Z) at M inducing inputs Z.

* `SGPR` maximises Titsias' (2009) collapsed bound

      F = log N(y | 0, Q_ff + sigma^2 I) - tr(K_ff - Q_ff) / (2 sigma^2),  Q_ff = K_fu K_uu^-1 K_uf,

  jointly over Z, the kernel hyperparameters and the noise (the initial expert of OGPoE).
* `OSGPR` is the online variational free energy of Bui, Nguyen & Turner (NeurIPS 2017),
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
`CholeskyError` rather than return NaN. Inducing inputs and hyperparameters are optimised
by a projected L-BFGS compiled with the bound into one program (``continuumkit.optim.lbfgs_box``;
SciPy's L-BFGS-B with ``optimizer="scipy"``), so box bounds (l_i <= 2 lambda) hold at every
iterate and an update makes no Python round trip per iteration. Batches
are padded to a power-of-two size of at least `MIN_PADDED_BATCH` with a 0/1 mask, so
streams of varying batch sizes compile a handful of times only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_scalar
from continuumkit.errors import ConvergenceError
from continuumkit.learning.bounds import (
    old_terms_jit,
    osgpr_objective,
    osgpr_objective_and_grad,
    osgpr_terms_jit,
    osgpr_value_and_grad,
    predict_jit,
    sgpr_objective,
    sgpr_terms_jit,
    sgpr_value_and_grad,
    unpack_params,
)

# their home until the inducing inputs got a module of their own (still importable from here)
from continuumkit.learning.inducing import (  # noqa: F401
    initial_inducing_inputs,
    mix_inducing_inputs,
    swap_inducing_inputs,
)
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.optim import NONFINITE_START, lbfgs_box, minimize_lbfgsb
from continuumkit.padding import bucket_size

__all__ = [
    "MIN_PADDED_BATCH",
    "CholeskyError",
    "GPState",
    "check_xy",
    "fit_sgpr",
    "osgpr_update",
    "predict_state",
    "prior_state",
]

JITTER_START = 1e-8
JITTER_MAX = 1e-2
#: the smallest padded batch of a fit or an update: one optimiser program serves every batch of
#: up to 32 samples (each padded size compiles its own, ~3-5 s on one core). A padded row costs
#: little: an iteration's cost is dominated by the M x M factorisations, not the n x M products
MIN_PADDED_BATCH = 32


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


# ---------------------------------------------------------------- NumPy-level driver


def _pad(X, Y, pad_to=None):
    n = X.shape[0]
    size = bucket_size(max(n, pad_to or 0), minimum=MIN_PADDED_BATCH)
    Xp = np.zeros((size, X.shape[1]))
    Yp = np.zeros((size, Y.shape[1]))
    w = np.zeros(size)
    Xp[:n], Yp[:n], w[:n] = X, Y, 1.0
    # padded rows sit at the first sample so they stay inside the data's range
    Xp[n:] = X[0]
    return Xp, Yp, w


def _unpacked(theta, M, D):
    """(Z, kernel, noise) of an unconstrained vector, as NumPy arrays."""
    Z, kern, noise = jax.tree.map(np.asarray, unpack_params(jnp.asarray(theta), M, D))
    return Z, kern, noise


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


def _compile_fit(value_and_grad_fn):
    """One jitted program: projected L-BFGS on ``value_and_grad_fn`` (the negative bound and its
    gradient) to the end."""

    def run(theta0, lower, upper, max_iter, args, jitter, M, D):
        vg = lambda t: value_and_grad_fn(t, *args, jitter, M, D)  # noqa: E731
        return lbfgs_box(vg, theta0, lower, upper, max_iter)

    return jax.jit(run, static_argnums=(6, 7))


_SGPR_FIT = _compile_fit(jax.value_and_grad(sgpr_objective))  # one program for both
_FITS = {
    # the expert update's gradient by hand (bounds.osgpr_objective_and_grad: ~2/3 of the cost)
    "jax": {"sgpr": _SGPR_FIT, "osgpr": _compile_fit(osgpr_objective_and_grad)},
    # autodiff through the Cholesky form: the same-run baseline of the benchmark
    "jax-autodiff": {"sgpr": _SGPR_FIT, "osgpr": _compile_fit(jax.value_and_grad(osgpr_objective))},
}
_VALUE_AND_GRADS = {"sgpr": sgpr_value_and_grad, "osgpr": osgpr_value_and_grad}
#: the optimisers an update may use: the jitted projected L-BFGS (default; the online bound's
#: gradient derived by hand), the same with autodiff gradients ("jax-autodiff"), and SciPy's
#: L-BFGS-B with one host round trip per evaluation (the method before); the last two are kept
#: as benchmark baselines
OPTIMIZERS = ("jax", "jax-autodiff", "scipy")


def check_optimizer(value) -> str:
    if value not in OPTIMIZERS:
        raise ValueError(f"optimizer must be one of {OPTIMIZERS}, got {value!r}")
    return value


def _optimize(bound, theta0, args, static, bounds, max_iter, jitter, optimizer="jax"):
    """Minimise the negative ``bound`` ("sgpr" or "osgpr") over theta within ``bounds``.

    The jitted optimiser treats a non-finite trial point as no decrease; a non-finite start
    escalates the jitter tenfold and starts again. Returns (theta, jitter, iterations).
    """
    if optimizer == "scipy":
        return _optimize_scipy(
            _VALUE_AND_GRADS[bound], theta0, args, static, bounds, max_iter, jitter
        )
    lower = np.array([-np.inf if b[0] is None else b[0] for b in bounds])
    upper = np.array([np.inf if b[1] is None else b[1] for b in bounds])
    fit = _FITS[optimizer][bound]
    while True:
        res = fit(theta0, lower, upper, max_iter, args, jitter, *static)
        if int(res.status) != NONFINITE_START or jitter * 10 > JITTER_MAX * (1 + 1e-9):
            return np.asarray(res.x), jitter, int(res.iterations)
        jitter *= 10


def _optimize_scipy(vg, theta0, args, static, bounds, max_iter, jitter):
    """SciPy's L-BFGS-B on vg, escalating the jitter when an evaluation is not finite."""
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

    res = minimize_lbfgsb(fun, theta0, bounds=bounds, max_iter=max_iter)
    return res.x, state["jitter"], res.iterations


def _until_finite(fn, jitter, failure: str, hint: str = ""):
    """Call ``fn(jitter)`` (a tuple of arrays), escalating the jitter tenfold until every output
    is finite; raise `CholeskyError` with ``failure`` once JITTER_MAX did not suffice."""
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


def _final_state(terms_fn, theta, M, D, args, jitter, what, n_seen) -> GPState:
    """The state at the optimum theta: the bound and q(u) evaluated there (jitter escalated if a
    factor fails)."""
    Zt, kern, noise_t = _unpacked(theta, M, D)
    bound, q_mu, q_cov, kzz, jitter = _checked_terms(
        terms_fn, (Zt, kern, noise_t), args, jitter, what
    )
    return GPState(
        Zt,
        kern.lengthscale,
        float(kern.variance),
        float(noise_t),
        q_mu,
        q_cov,
        kzz,
        jitter,
        bound,
        n_seen,
    )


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
    optimizer: str = "jax",
    pad_to: int | None = None,
) -> GPState:
    """Fit Titsias' SGPR from initial Z and hyperparameters; returns the optimal q(u).

    ``optimize=False`` keeps Z and the hyperparameters and only computes the posterior;
    ``optimizer`` picks the optimiser (`OPTIMIZERS`: "jax", one jitted projected L-BFGS
    program; "jax-autodiff", the same with autodiff gradients of the online bound; or "scipy",
    SciPy's L-BFGS-B with a host round trip per evaluation). The samples are padded (with
    zero-weight rows) to a power of two, at least 32 and at least ``pad_to``: one compiled
    program serves every sample count up to ``pad_to``, for data that grow (a reservoir).
    """
    X, Y = check_xy(X, Y)
    Z = as_float_array(inducing_inputs, "inducing_inputs", trailing=(X.shape[1],), ndim=2)
    M, D = Z.shape
    ell = kernel.lengthscale
    if lengthscale_max is not None:
        ell = np.minimum(ell, _cap(lengthscale_max, D))
    noise = max(float(noise_variance), min_noise_variance * 1.0001)
    Xp, Yp, w = _pad(X, Y, pad_to)
    theta = _pack(Z, ell, max(kernel.variance, min_signal_variance * 1.0001), noise)
    jitter = JITTER_START
    if optimize:
        theta, jitter, _ = _optimize(
            "sgpr",
            theta,
            (Xp, Yp, w),
            (M, D),
            _bounds(M, D, _cap(lengthscale_max, D), min_noise_variance, min_signal_variance),
            max_iter,
            jitter,
            check_optimizer(optimizer),
        )
    return _final_state(sgpr_terms_jit, theta, M, D, (Xp, Yp, w), jitter, "SGPR", X.shape[0])


def check_forgetting(value) -> float:
    """The forgetting factor gamma of `osgpr_update`, checked to lie in (0, 1]."""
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
    optimizer: str = "jax",
    fix_hyperparameters: bool = False,
) -> GPState:
    """One online VFE update (Bui et al. 2017) of ``state`` with the batch (X, Y).

    Args:
        state: the posterior so far (Z_a, m_a, S_a, K'_aa and the hyperparameters, which are the
            starting point of the optimisation).
        X: (n, D) inputs of the new batch.
        Y: (n,) or (n, p) its targets.
        inducing_inputs: initial Z_b (M, D); defaults to Z_a.
        kernel: initial kernel hyperparameters; default to the state's.
        noise_variance: initial noise variance; defaults to the state's.
        optimize: False keeps Z_b and the hyperparameters fixed (then, for Z_b = Z_a, the update
            is exact Bayesian conditioning of the sparse model).
        forgetting: gamma in (0, 1], the power to which the old data's term q_old(a) / p_old(a)
            of the bound is raised (1: the bound of Bui et al. as published). Its precision
            P = S_a^-1 - K'_aa^-1, natural mean S_a^-1 m_a and constant scale by gamma: the
            data seen so far count as if their noise variance were sigma^2 / gamma, so after k
            updates an old batch weighs gamma^k, as in exponentially weighted recursive least
            squares. An addition to the source, for targets that change (a removed obstacle).
        optimizer: "jax" (default, the bound's gradient derived by hand), "jax-autodiff" or
            "scipy", as in `fit_sgpr`.
        fix_hyperparameters: True optimises Z_b only: the lengthscales, signal and noise
            variances stay at their initial values (after the bound and the floors), as with
            hyperparameters shared by several experts.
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
        lambda j: old_terms_jit(state.inducing_inputs, state.q_mu, state.q_cov, state.kzz, j),
        JITTER_START,
        "OSGPR: the old posterior's covariance is not positive definite",
    )
    if gamma != 1.0:
        Za, Sainv_ma, P, const = old
        old = (Za, gamma * Sainv_ma, gamma * P, gamma * const)
    if optimize:
        bounds = _bounds(M, D, _cap(lengthscale_max, D), min_noise_variance, min_signal_variance)
        if fix_hyperparameters:  # a box of zero width: the projection keeps them
            bounds = bounds[: M * D] + [(float(t), float(t)) for t in theta[M * D :]]
        theta, jitter, _ = _optimize(
            "osgpr",
            theta,
            (Xp, Yp, w, *old),
            (M, D),
            bounds,
            max_iter,
            jitter,
            check_optimizer(optimizer),
        )
    n_seen = state.n_seen + X.shape[0]
    return _final_state(osgpr_terms_jit, theta, M, D, (Xp, Yp, w, *old), jitter, "OSGPR", n_seen)


def prior_state(inducing_inputs, kernel: SquaredExponential, noise_variance: float, n_outputs=1):
    """The GP prior written as a state: q(u) = p(u) = N(0, K_zz).

    An online update from this state is exactly the SGPR fit of the batch.
    """
    Z = as_float_array(inducing_inputs, "inducing_inputs", trailing=(kernel.input_dim,), ndim=2)
    K = np.asarray(kernel.gram(Z, Z))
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
    mean, var = predict_jit(
        state.inducing_inputs,
        SquaredExponential.unchecked(state.lengthscale, state.variance),
        state.q_mu,
        state.q_cov,
        state.kzz,
        X,
    )
    var = np.asarray(var)
    if include_noise:
        var = var + state.noise_variance
    return np.asarray(mean), var
