"""Squared-exponential kernel with automatic relevance determination (Eq. 3.1).

    k(x, x') = sf^2 exp(-0.5 (x - x')^T W^-1 (x - x')),   W = diag(l_1^2, ..., l_D^2).

The optimisers work on unconstrained parameters: log lengthscales and log signal variance
(bounds such as l_i <= 2 lambda become box bounds on log l_i, which L-BFGS-B enforces).
The traceable kernels ``se_ard`` / ``se_ard_diag`` are used inside jitted objectives; the
dataclass :class:`SquaredExponential` is the NumPy-facing view of one set of hyperparameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_scalar

__all__ = ["SquaredExponential", "se_ard", "se_ard_diag"]


def se_ard(x1, x2, lengthscale, variance):
    """Gram matrix k(x1_i, x2_j) (Eq. 3.1); x1 (n, D), x2 (m, D), lengthscale (D,)."""
    a = x1 / lengthscale
    b = x2 / lengthscale
    # |a - b|^2 by expansion; clipped at 0 because round-off can make it slightly negative
    sq = jnp.sum(a * a, 1)[:, None] + jnp.sum(b * b, 1)[None, :] - 2.0 * a @ b.T
    return variance * jnp.exp(-0.5 * jnp.maximum(sq, 0.0))


def se_ard_diag(x, variance):
    """Diagonal of the Gram matrix of x with itself: sf^2 everywhere."""
    return jnp.full(x.shape[0], variance)


@dataclass(frozen=True)
class SquaredExponential:
    """SE-ARD kernel hyperparameters (Eq. 3.1).

    Args:
        lengthscale: (D,) positive lengthscales l_i, in input units.
        variance: signal variance sf^2 > 0.

    Example:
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

    @property
    def input_dim(self) -> int:
        return self.lengthscale.size

    def __call__(self, x1, x2=None) -> np.ndarray:
        """Gram matrix between the rows of x1 (n, D) and x2 (m, D) (x2 defaults to x1)."""
        x1 = as_float_array(x1, "x1", trailing=(self.input_dim,), ndim=2)
        x2 = x1 if x2 is None else as_float_array(x2, "x2", trailing=(self.input_dim,), ndim=2)
        return np.asarray(se_ard(x1, x2, self.lengthscale, self.variance))

    def to_unconstrained(self) -> np.ndarray:
        """[log l_1, ..., log l_D, log sf^2]."""
        return np.concatenate([np.log(self.lengthscale), [np.log(self.variance)]])

    @classmethod
    def from_unconstrained(cls, theta) -> SquaredExponential:
        theta = np.asarray(theta, dtype=float)
        return cls(np.exp(theta[:-1]), float(np.exp(theta[-1])))
