"""Squared-exponential kernel with automatic relevance determination (Eq. 3.1).

    k(x, x') = sf^2 exp(-0.5 (x - x')^T W^-1 (x - x')),   W = diag(l_1^2, ..., l_D^2).

The optimisers work on unconstrained parameters: log lengthscales and log signal variance
(bounds such as l_i <= 2 lambda become box bounds on log l_i, which L-BFGS-B enforces).

`SquaredExponential` is the kernel object the sparse-GP bounds take
([`continuumkit.learning.bounds`][continuumkit.learning.bounds]): a JAX pytree whose leaves are its
hyperparameters, so it passes through ``jit`` and ``vmap`` (a stack of kernels is one object with a
leading axis). Constructed by a user it validates its arguments; rebuilt by JAX inside a trace it
does not (`SquaredExponential.unchecked`). A kernel for the bounds needs ``gram(x1, x2)``,
``diag(x)``, ``weighted_trace(x, w)`` and the unconstrained parameterisation
(``n_unconstrained``, ``from_unconstrained``).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_scalar

__all__ = ["SquaredExponential", "se_ard", "se_ard_diag", "se_ard_gram"]


def se_ard(x1, x2, lengthscale, variance):
    """Gram matrix k(x1_i, x2_j) (Eq. 3.1); x1 (n, D), x2 (m, D), lengthscale (D,)."""
    a = x1 / lengthscale
    b = x2 / lengthscale
    # |a - b|^2 by expansion; clipped at 0 because round-off can make it slightly negative
    sq = jnp.sum(a * a, 1)[:, None] + jnp.sum(b * b, 1)[None, :] - 2.0 * a @ b.T
    return variance * jnp.exp(-0.5 * jnp.maximum(sq, 0.0))


@jax.custom_vjp
def se_ard_gram(x1, x2, lengthscale, variance):
    """`se_ard` with its reverse-mode derivative written out: with E = G o K for the
    cotangent G, a = x1 / l, b = x2 / l, r = E 1 and c = E' 1,

        dx1 = -(a r - E b) / l,   dx2 = -(b c - E' a) / l,   dsf^2 = sum(E) / sf^2,
        dl_d = (sum_i r_i a_id^2 + sum_j c_j b_jd^2 - 2 sum_i a_id (E b)_id) / l_d

    (two products instead of autodiff's graph through the expansion; about half its cost).
    Reverse mode only: forward-mode callers use `se_ard`."""
    return se_ard(x1, x2, lengthscale, variance)


def _se_ard_fwd(x1, x2, lengthscale, variance):
    K = se_ard(x1, x2, lengthscale, variance)
    return K, (x1 / lengthscale, x2 / lengthscale, K, lengthscale, variance)


def _se_ard_bwd(res, G):
    a, b, K, lengthscale, variance = res
    E = G * K
    r, c = jnp.sum(E, 1), jnp.sum(E, 0)
    Eb, Ea = E @ b, E.T @ a
    dx1 = -(a * r[:, None] - Eb) / lengthscale
    dx2 = -(b * c[:, None] - Ea) / lengthscale
    dl = (r @ (a * a) + c @ (b * b) - 2.0 * jnp.sum(a * Eb, 0)) / lengthscale
    return dx1, dx2, dl, jnp.sum(E) / variance


se_ard_gram.defvjp(_se_ard_fwd, _se_ard_bwd)


def se_ard_diag(x, variance):
    """Diagonal of the Gram matrix of x with itself: sf^2 everywhere."""
    return jnp.full(x.shape[0], variance)


@dataclass(frozen=True)
class SquaredExponential:
    """SE-ARD kernel hyperparameters (Eq. 3.1).

    Args:
        lengthscale: (D,) positive lengthscales l_i, in input units.
        variance: signal variance sf^2 > 0.

    Examples:
        >>> k = SquaredExponential(lengthscale=[1.0, 2.0], variance=0.5)
        >>> float(k([[0.0, 0.0]], [[0.0, 0.0]])[0, 0])
        0.5
    """

    lengthscale: np.ndarray
    variance: float

    def __post_init__(self):
        ell = as_float_array(self.lengthscale, "lengthscale", ndim=1)
        if ell.size == 0 or np.any(ell <= 0):
            raise ValueError("lengthscale must be a non-empty vector of positive values")
        object.__setattr__(self, "lengthscale", ell)
        object.__setattr__(self, "variance", as_scalar(self.variance, "variance", positive=True))

    @classmethod
    def unchecked(cls, lengthscale, variance) -> SquaredExponential:
        """A kernel from (possibly traced) arrays, without validation: for use inside a trace."""
        k = object.__new__(cls)
        object.__setattr__(k, "lengthscale", lengthscale)
        object.__setattr__(k, "variance", variance)
        return k

    @property
    def input_dim(self) -> int:
        return self.lengthscale.size

    # traceable: what the bounds and predictions call
    def gram(self, x1, x2):
        """Gram matrix k(x1_i, x2_j), traceable (no validation); reverse-mode derivatives by
        `se_ard_gram`'s closed form."""
        return se_ard_gram(x1, x2, self.lengthscale, self.variance)

    def diag(self, x):
        """k(x_i, x_i) for every row of x, traceable."""
        return se_ard_diag(x, self.variance)

    def weighted_trace(self, x, w):
        """sum_i w_i k(x_i, x_i), traceable: the tr(K_ff) of a batch with 0/1 row weights w."""
        return self.variance * jnp.sum(w)

    @staticmethod
    def n_unconstrained(input_dim: int) -> int:
        """Length of the unconstrained parameter vector: D log lengthscales and log sf^2."""
        return input_dim + 1

    def __call__(self, x1, x2=None) -> np.ndarray:
        """Gram matrix between the rows of x1 (n, D) and x2 (m, D) (x2 defaults to x1)."""
        x1 = as_float_array(x1, "x1", trailing=(self.input_dim,), ndim=2)
        x2 = x1 if x2 is None else as_float_array(x2, "x2", trailing=(self.input_dim,), ndim=2)
        return np.asarray(se_ard(x1, x2, self.lengthscale, self.variance))

    def to_unconstrained(self) -> np.ndarray:
        """[log l_1, ..., log l_D, log sf^2]."""
        return np.concatenate([np.log(self.lengthscale), [np.log(self.variance)]])

    @classmethod
    def from_unconstrained(cls, theta, *, checked: bool = True) -> SquaredExponential:
        """The kernel of [log l_1, ..., log l_D, log sf^2]; ``checked=False`` is traceable."""
        if not checked:
            return cls.unchecked(jnp.exp(theta[:-1]), jnp.exp(theta[-1]))
        theta = np.asarray(theta, dtype=float)
        return cls(np.exp(theta[:-1]), float(np.exp(theta[-1])))


# the hyperparameters are the leaves; JAX rebuilds the kernel without validating tracers
jax.tree_util.register_pytree_node(
    SquaredExponential,
    lambda k: ((k.lengthscale, k.variance), None),
    lambda _, leaves: SquaredExponential.unchecked(*leaves),
)
