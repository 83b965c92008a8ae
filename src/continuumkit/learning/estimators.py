"""The sparse GPs as scikit-learn-style estimators: `SGPR` (batch) and `OSGPR`
(streaming), built on the driver in
[`continuumkit.learning.sparse_gp`][continuumkit.learning.sparse_gp]."""

from __future__ import annotations

import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.learning.inducing import initial_inducing_inputs, mix_inducing_inputs
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.learning.sparse_gp import (
    check_forgetting,
    check_xy,
    fit_sgpr,
    osgpr_update,
    predict_state,
)
from continuumkit.params import Estimator

__all__ = ["OSGPR", "SGPR"]


class _SparseGPBase(Estimator):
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

    Examples:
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
    (``forgetting`` < 1 down-weights the old data at every update, see `osgpr_update`)."""

    def __init__(
        self,
        num_inducing: int = 50,
        lengthscale_bound=None,
        min_noise_variance: float = 1e-6,
        max_iter: int = 200,
        optimize: bool = True,
        seed: int = 0,
        forgetting: float = 1.0,
    ):
        super().__init__(
            num_inducing, lengthscale_bound, min_noise_variance, max_iter, optimize, seed
        )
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
