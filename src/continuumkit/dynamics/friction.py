"""Motor friction models f_m(q, q', pull) for the cable-driven model and its observer.

The motor equation of Eq. (4.13) is Phi q'' + Ks (q - l(x)) = u - f_m with u = -pull. Friction
is the model's least certain term: the observer's cable-length estimate is biased by exactly the
friction error divided by the cable stiffness (Eq. 4.27), so a better friction model is a better
configuration estimate. Two models:

- `ViscousFriction`: f_m = b q' (the identified b of Table 4.1);
- `GPFriction`: a Gaussian process on (q, q', pull) trained on measured data with
  f = u - Ks (q - l(x_measured)) (the motor's force balance at low acceleration), isotropic SE
  kernel (the learning package's SE kernel with one lengthscale) on standardised inputs. One GP
  is shared by the cables (identical motors); its training set is the cables' samples stacked.

Both are callables ``f(q, q_dot, pull) -> (..., n)`` written in JAX, so they run inside jitted
simulations and observers.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.errors import ConvergenceError
from continuumkit.learning.bounds import exact_neg_log_marginal
from continuumkit.learning.kernels import se_ard
from continuumkit.optim import minimize_lbfgsb

__all__ = ["GPFriction", "ViscousFriction"]

_FORMAT = "gp-friction"  # the kind of file GPFriction.save writes


@dataclass(frozen=True)
class ViscousFriction:
    """f_m = b q' [N], b in kg/s."""

    b: float

    def __post_init__(self):
        object.__setattr__(self, "b", as_scalar(self.b, "b", nonnegative=True))

    def __call__(self, q, q_dot, pull):
        return self.b * q_dot


def _neg_log_marginal(theta, X, y):
    """-log p(y | X) of a zero-mean GP, theta = log [lengthscale, variance, noise variance]."""
    ell, sf2, sn2 = jnp.exp(theta)
    K = se_ard(X, X, ell, sf2) + (sn2 + 1e-10 * sf2) * jnp.eye(X.shape[0])
    return exact_neg_log_marginal(K, y)


class GPFriction:
    """Gaussian-process friction model f_m(q, q', pull) (chapter 4's learned friction).

    Inputs are standardised with the training statistics; the output is modelled as a linear
    viscous part ``b q'`` (b from least squares on the training data) plus a zero-mean GP with an
    isotropic squared-exponential kernel on the residual. The kernel has two hyperparameters
    (lengthscale, signal variance) and the likelihood one (noise variance), fitted by maximising
    the marginal likelihood (SciPy's L-BFGS-B on a jitted JAX gradient).

    Build with `fit`. The published model used 85,500 samples downsampled by 50 (about 1,700
    points); ``max_points`` caps the training set the same way (every k-th sample).
    """

    def __init__(self, X_mean, X_scale, X_train, alpha, lengthscale, variance, noise, b):
        self.X_mean = np.asarray(X_mean, float)
        self.X_scale = np.asarray(X_scale, float)
        self.X_train = np.asarray(X_train, float)
        self.alpha = np.asarray(alpha, float)
        self.lengthscale, self.variance, self.noise = (
            float(lengthscale),
            float(variance),
            float(noise),
        )
        self.b = float(b)
        self._Xj = jnp.asarray(self.X_train)
        self._aj = jnp.asarray(self.alpha)

    @classmethod
    def fit(cls, q, q_dot, pull, friction, max_points: int = 1700, max_iter: int = 200):
        """Fit to samples (each argument ``(N, n)`` or ``(N,)``; cables are stacked).

        Args:
            q: motor positions [m] in cable-length units.
            q_dot: motor velocities [m/s] in cable-length units.
            pull: commanded pulls [N] (>= 0 pulls; the source's u = -pull).
            friction: measured friction force f = u - Ks (q - l(x_measured)) [N].
            max_points: keep every k-th sample so that at most this many remain.
        """
        arrays = [
            as_float_array(a, n).reshape(-1)
            for a, n in ((q, "q"), (q_dot, "q_dot"), (pull, "pull"), (friction, "friction"))
        ]
        if len({a.size for a in arrays}) != 1:
            raise ValueError("q, q_dot, pull and friction must have the same number of samples")
        max_points = as_int(max_points, "max_points", minimum=10)
        n = arrays[0].size
        if n < 10:
            raise ValueError(f"need at least 10 samples to fit a friction GP, got {n}")
        step = max(1, int(np.ceil(n / max_points)))
        qs, qd, pu, f = (a[::step] for a in arrays)
        X = np.stack([qs, qd, pu], axis=-1)
        mean, scale = X.mean(axis=0), X.std(axis=0)
        scale = np.where(scale > 0, scale, 1.0)
        Xs = (X - mean) / scale
        b = float(np.dot(qd, f) / max(np.dot(qd, qd), 1e-300))
        r = f - b * qd
        var0 = max(float(np.var(r)), 1e-12)
        Xj, rj = jnp.asarray(Xs), jnp.asarray(r)
        vg = jax.jit(jax.value_and_grad(_neg_log_marginal))

        def fun(theta):
            v, g = vg(jnp.asarray(theta), Xj, rj)
            return float(v), np.asarray(g, float)

        theta0 = np.log([1.0, var0, 0.1 * var0])
        bounds = [(np.log(1e-2), np.log(1e2)), (np.log(1e-6 * var0), np.log(1e3 * var0))]
        bounds.append((np.log(1e-8 * var0), np.log(10 * var0)))
        res = minimize_lbfgsb(fun, theta0, bounds=bounds, max_iter=max_iter)
        if not np.isfinite(res.fun):
            raise ConvergenceError(f"friction GP fit failed: {res.message}")
        ell, sf2, sn2 = np.exp(res.x)
        K = np.asarray(se_ard(Xj, Xj, ell, sf2)) + (sn2 + 1e-10 * sf2) * np.eye(len(r))
        alpha = scipy.linalg.cho_solve(scipy.linalg.cho_factor(K, lower=True), r)
        return cls(mean, scale, Xs, alpha, ell, sf2, sn2, b)

    def save(self, path):
        """Write the fitted model to one ``.npz`` (format version 1); `load` is exact."""
        from continuumkit.savefile import write_npz

        return write_npz(
            path,
            _FORMAT,
            1,
            X_mean=self.X_mean,
            X_scale=self.X_scale,
            X_train=self.X_train,
            alpha=self.alpha,
            hyper=np.array([self.lengthscale, self.variance, self.noise, self.b]),
        )

    @classmethod
    def load(cls, path):
        """Read a model written by `save`, every entry checked (shapes, finiteness,
        positive scales and hyperparameters); errors name the file and the entry."""
        from continuumkit.savefile import read_npz

        with read_npz(path) as f:
            f.header(_FORMAT, 1)
            X_train = f.array("X_train", (None, 3))
            n = X_train.shape[0]
            if n < 1:
                raise f.fail("entry 'X_train' holds no training inputs")
            hyper = f.array("hyper", (4,))
            if not np.all(hyper[:3] > 0):
                raise f.fail(
                    f"entry 'hyper' must hold lengthscale, variance, noise > 0, got {hyper[:3]}"
                )
            ell, sf2, sn2, b = hyper
            return cls(
                f.array("X_mean", (3,)),
                f.array("X_scale", (3,), positive=True),
                X_train,
                f.array("alpha", (n,)),
                ell,
                sf2,
                sn2,
                b,
            )

    def __call__(self, q, q_dot, pull):
        q, q_dot, pull = jnp.broadcast_arrays(jnp.asarray(q), jnp.asarray(q_dot), jnp.asarray(pull))
        X = (jnp.stack([q, q_dot, pull], axis=-1) - self.X_mean) / self.X_scale
        flat = X.reshape(-1, 3)
        k = se_ard(flat, self._Xj, self.lengthscale, self.variance)
        return self.b * q_dot + (k @ self._aj).reshape(q.shape)
