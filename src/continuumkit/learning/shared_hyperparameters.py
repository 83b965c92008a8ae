"""One set of kernel hyperparameters for every OGPoE expert, fitted to a uniform sample of the
whole stream (``OGPoE(mode="shared")``; an addition to the source).

Why: a robot's stream is time-ordered. In the published method each expert re-optimises its
own lengthscales, signal and noise variances on the online bound at every update, i.e. on the
~100 samples of one stretch of trajectory, and the model fits that stretch rather than the map.
Here a reservoir (Vitter's algorithm R) keeps a uniform random sample of every sample seen so
far, whatever the stream's order; Titsias' SGPR is fitted to it (hyperparameters and inducing
inputs on the collapsed bound) at the first batch and whenever the number of samples seen has
doubled since the last fit (grown by ``growth``: 2 by default), so the set is refitted O(log n)
times over a stream of n samples and each fit costs at most ``starts`` SGPR fits of
``capacity`` samples. The experts' updates then optimise
their inducing inputs only. (A schedule of ``capacity`` x 2^k left the sinc toy's 500-sample
stream with the hyperparameters of its first 20 samples: RMSE 0.23 against 0.095 over ten
seeds; on the arm's trajectory streams the two schedules were equal within the seeds' spread,
nMSE ratio 1.77 against 1.71 over eight stream seeds.)

The same reservoir also gives a *global expert*
(``OGPoE(shared=SharedOptions(global_expert=True))``): the SGPR posterior on the current
reservoir with the shared hyperparameters, uncapped, and inducing inputs that start from the
last fit's optimised ones and follow the stream by the variance rule of
[`swap_inducing_inputs`][continuumkit.learning.inducing.swap_inducing_inputs]. It is a coarse
model of the whole stream that the local experts refine where they have data. With a linear mean
(``SharedOptions(global_mean="linear")``) an affine map fitted to the reservoir by least squares
is its prior mean and the posterior models the residual, so far from every expert's data the
fused prediction follows that plane rather than the output mean."""

from __future__ import annotations

import copy

import numpy as np

from continuumkit.learning.inducing import initial_inducing_inputs, swap_inducing_inputs
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.learning.sparse_gp import (
    GPState,
    fit_sgpr,
)
from continuumkit.threads import single_blas_thread

__all__ = ["AFFINE_RIDGE", "SharedHyperparameters", "affine_mean", "fit_affine_mean"]

#: ridge penalty of the global expert's affine mean, per sample, on the slopes (in the model's
#: scaled input units): W minimises |[X, 1] W - R|^2 + AFFINE_RIDGE n |W_slopes|^2
AFFINE_RIDGE = 1e-2


def fit_affine_mean(X, R, ridge: float = AFFINE_RIDGE) -> np.ndarray:
    """Ridge least-squares weights W, (D + 1, p), of the affine map [X, 1] W ~ R: the slopes
    penalised by ``ridge * n`` (n samples; the intercept is not), the minimum-norm solution
    where that leaves directions undetermined (``ridge=0`` and collinear inputs, e.g. a joint
    that never moved).

    Why a ridge: early in a stream the reservoir holds a few stretches of one trajectory, whose
    21 inputs are nearly collinear; the plain least-squares plane is then steep across the
    directions the data hardly vary in, and a batch from a new region is predicted far off
    (on the SARCOS-like stream, each batch predicted before it is learned: mean squared error
    up to 2.6e6 in standardised units). With the penalty 0.01 n that error fell to 21 and the
    final scores on held-out trajectories moved by at most 0.1 of the offline SGPR's (see the
    OGPoE methods page).

    On one BLAS thread: LAPACK's threads would keep spinning after this small solve and slow
    the expert updates that follow it (a 2-core machine: 50-70 ms more per batch)."""
    n, D = X.shape
    A = np.hstack([X, np.ones((n, 1))])
    B = R
    if ridge > 0:  # the penalty as extra rows: sqrt(ridge n) I W_slopes ~ 0
        A = np.vstack([A, np.hstack([np.sqrt(ridge * n) * np.eye(D), np.zeros((D, 1))])])
        B = np.vstack([R, np.zeros((D, R.shape[1]))])
    with single_blas_thread():
        return np.linalg.lstsq(A, B, rcond=None)[0]


def affine_mean(X, weights) -> np.ndarray:
    """[X, 1] W: the affine map of `fit_affine_mean` at X, (n, p)."""
    return X @ weights[:-1] + weights[-1]


class SharedHyperparameters:
    """A reservoir of (scaled) samples and the hyperparameters last fitted to it.

    Args:
        capacity: reservoir size (samples).
        num_inducing: inducing inputs of the fitting SGPR.
        max_iter: optimiser iterations of each fit.
        seed: seeds the reservoir's choices and the fit's initial inducing inputs.
        starts: fits of each refit, from as many random initial inducing inputs; the one with
            the highest collapsed bound on the reservoir is kept (1: one fit, the first of
            those draws).
        growth: refit when the samples seen have grown by this factor since the last fit
            (2: doubling). Over a stream of n samples that is about log(n) / log(growth)
            refits, the last one on the first n / growth samples or more.
        affine_ridge: the ridge of the global expert's affine mean (`fit_affine_mean`;
            0 in models saved before save format 6).
    """

    def __init__(
        self,
        capacity: int,
        num_inducing: int,
        max_iter: int,
        seed: int,
        starts: int = 1,
        growth: float = 2.0,
        affine_ridge: float = AFFINE_RIDGE,
    ):
        self.capacity = int(capacity)
        self.affine_ridge = float(affine_ridge)
        self.num_inducing = int(num_inducing)
        self.max_iter = int(max_iter)
        self.starts = int(starts)
        self.growth = float(growth)
        self.rng = np.random.default_rng([int(seed), 1])  # a stream of its own
        self.X = None  # (filled, D), rows in reservoir order
        self.R = None
        self.n_seen = 0
        self.next_fit = 0  # fit when n_seen reaches this
        self.lengthscale = None
        self.variance = None
        self.noise_variance = None
        self.inducing_inputs = None  # the global expert's, (M, D)
        self.lower_bound = float("nan")  # the kept fit's collapsed bound on the reservoir

    @classmethod
    def for_model(cls, model) -> SharedHyperparameters:
        """The shared fit of an `OGPoE` model, from its parameters and ``shared`` options."""
        return cls(
            model.reservoir_size,
            model.num_inducing,
            model.max_iter,
            model.seed,
            model.shared_starts,
            model.shared_refit_growth,
        )

    def add(self, X, R) -> bool:
        """Offer a batch to the reservoir; True when a refit is due."""
        if self.X is None:
            self.X = np.empty((0, X.shape[1]))
            self.R = np.empty((0, R.shape[1]))
        room = max(0, min(self.capacity - self.X.shape[0], X.shape[0]))
        if room:
            self.X = np.concatenate([self.X, X[:room]])
            self.R = np.concatenate([self.R, R[:room]])
        for i in range(room, X.shape[0]):  # algorithm R: sample t replaces with prob. cap / t
            j = int(self.rng.integers(self.n_seen + i + 1))
            if j < self.capacity:
                self.X[j], self.R[j] = X[i], R[i]
        self.n_seen += X.shape[0]
        return self.n_seen >= self.next_fit

    def fit(self, min_noise_variance: float, min_signal_variance: float):
        """Fit SGPR to the reservoir; sets the shared hyperparameters and the next refit.

        With ``starts`` > 1 the fit is repeated from other random initial inducing inputs and
        the highest bound wins: 21 ARD lengthscales fitted to a few hundred samples of one
        trajectory have several optima that fit it alike and extrapolate differently, and a
        single draw decides how well the model generalises off the trajectory."""
        X, R = self.X, self.R
        std = X.std(axis=0)
        ell = np.where(std > 0, std, 1.0)
        var = float(np.mean(R.var(axis=0))) if X.shape[0] > 1 else 1.0
        var = var if var > 1e-12 else 1.0
        kernel = SquaredExponential(ell, var)
        fits = [
            fit_sgpr(
                X,
                R,
                initial_inducing_inputs(X, self.num_inducing, self.rng),
                kernel,
                0.1 * var,
                min_noise_variance=min_noise_variance,
                min_signal_variance=min_signal_variance,
                max_iter=self.max_iter,
                pad_to=self.capacity,  # one program however full the reservoir is
            )
            for _ in range(self.starts)
        ]
        # the first of the highest bounds; a nan bound (a failed fit) ranks below every other
        state = max(fits, key=lambda s: -np.inf if np.isnan(s.lower_bound) else s.lower_bound)
        self.lower_bound = float(state.lower_bound)
        self.lengthscale = np.asarray(state.lengthscale, dtype=float)
        self.variance = float(state.variance)
        self.noise_variance = float(state.noise_variance)
        self.inducing_inputs = np.asarray(state.inducing_inputs, dtype=float)
        self.next_fit = int(np.ceil(self.growth * self.n_seen))

    def follow(self, X):
        """Move the global expert's inducing inputs towards a new batch (variance rule)."""
        self.inducing_inputs = swap_inducing_inputs(self.inducing_inputs, X, self.kernel()[0])

    def posterior(
        self, min_noise_variance: float, min_signal_variance: float, linear: bool = False
    ) -> tuple[GPState, np.ndarray | None]:
        """The global expert: SGPR's optimal q(u) on the reservoir, hyperparameters and
        inducing inputs fixed, and with ``linear`` the weights of its affine mean (fitted to
        the reservoir; q(u) is then of the residual; None otherwise). A deterministic function
        of this object's saved state."""
        kernel, noise = self.kernel()  # uncapped
        weights = fit_affine_mean(self.X, self.R, self.affine_ridge) if linear else None
        R = self.R if weights is None else self.R - affine_mean(self.X, weights)
        state = fit_sgpr(
            self.X,
            R,
            self.inducing_inputs,
            kernel,
            noise,
            min_noise_variance=min_noise_variance,
            min_signal_variance=min_signal_variance,
            optimize=False,
            pad_to=self.capacity,
        )
        return state, weights

    def kernel(self, lengthscale_max=None) -> tuple[SquaredExponential, float]:
        """The shared kernel (lengthscales capped at ``lengthscale_max``) and noise variance."""
        ell = self.lengthscale
        if lengthscale_max is not None:
            ell = np.minimum(ell, float(lengthscale_max) * (1 - 1e-9))
        return SquaredExponential(ell, self.variance), self.noise_variance

    def copy(self) -> SharedHyperparameters:
        other = copy.copy(self)
        other.rng = copy.deepcopy(self.rng)
        if self.X is not None:
            other.X, other.R = self.X.copy(), self.R.copy()
        if self.inducing_inputs is not None:
            other.inducing_inputs = self.inducing_inputs.copy()
        return other

    # -- saving ----------------------------------------------------------------------------------

    def meta(self) -> dict:
        return {
            "n_seen": self.n_seen,
            "next_fit": self.next_fit,
            "variance": self.variance,
            "noise_variance": self.noise_variance,
            "rng": self.rng.bit_generator.state,
            "lower_bound": self.lower_bound,
            "affine_ridge": self.affine_ridge,
        }

    def arrays(self) -> dict:
        out = {"shared_X": self.X, "shared_R": self.R, "shared_lengthscale": self.lengthscale}
        if self.inducing_inputs is not None:
            out["shared_Z"] = self.inducing_inputs
        return out

    @classmethod
    def restore(
        cls,
        capacity,
        num_inducing,
        max_iter,
        meta,
        X,
        R,
        lengthscale,
        Z=None,
        starts=1,
        growth=2.0,
        affine_ridge=AFFINE_RIDGE,
    ):
        out = cls(capacity, num_inducing, max_iter, 0, starts, growth, affine_ridge)
        out.lower_bound = float(meta.get("lower_bound", float("nan")))  # absent in older files
        out.inducing_inputs = Z
        out.rng.bit_generator.state = meta["rng"]
        out.n_seen, out.next_fit = int(meta["n_seen"]), int(meta["next_fit"])
        out.variance, out.noise_variance = float(meta["variance"]), float(meta["noise_variance"])
        out.X, out.R, out.lengthscale = X, R, lengthscale
        return out
