"""How [`OGPoE`][continuumkit.learning.ogpoe.OGPoE] fits its experts: the first expert (SGPR,
Titsias' bound), an expert's online update (Bui et al. 2017, Eqs. 3.4-3.6) with its inducing
inputs Z_b, the shared mode's refit, and the warm-up that compiles every padded update size.

The functions take the model and read its parameters and state (standardised data in, a new
`GPState` out); they never change an expert in place. Layer: learning.
"""

from __future__ import annotations

import copy

import numpy as np

from continuumkit._validation import as_int
from continuumkit.learning.inducing import (
    initial_inducing_inputs,
    mix_inducing_inputs,
    swap_inducing_inputs,
)
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.learning.sparse_gp import (
    MIN_PADDED_BATCH,
    GPState,
    fit_sgpr,
    osgpr_update,
)
from continuumkit.padding import bucket_size


def lengthscale_max(model) -> float | None:
    """The lengthscales' bound, ``lengthscale_bound * cluster_size`` (None: no bound)."""
    if model.lengthscale_bound is None:
        return None
    return float(model.lengthscale_bound) * float(model.cluster_size)


def initial_expert(model, Xs, Rs) -> GPState:
    """The first expert: SGPR on the first batch, lengthscales from the cluster size."""
    n, D = Xs.shape
    bound = lengthscale_max(model)
    Z = initial_inducing_inputs(Xs, int(model.num_inducing), model._rng)
    ell = np.full(D, float(model.cluster_size))
    if bound is not None:
        ell = np.minimum(ell, 0.5 * bound)
    var = float(np.mean(Rs.var(axis=0))) if n > 1 else 1.0
    var = var if var > 1e-12 else 1.0
    return fit_sgpr(
        Xs,
        Rs,
        Z,
        SquaredExponential(ell, var),
        0.1 * var,
        lengthscale_max=bound,
        min_noise_variance=model.min_noise_variance,
        min_signal_variance=model.min_signal_variance,
        max_iter=model.max_iter,
    )


def update_expert(model, state, Xs, Rs) -> GPState:
    """An expert updated with new samples: in the shared mode on the shared hyperparameters
    (inducing inputs optimised, Z_b by variance), in the published mode on its own (Z_b the
    candidate of ``inducing_refresh`` with the best bound)."""
    options = dict(
        lengthscale_max=lengthscale_max(model),
        min_noise_variance=model.min_noise_variance,
        min_signal_variance=model.min_signal_variance,
        forgetting=model.forgetting,
    )
    if model._shared is not None:
        kernel, noise = model._shared.kernel(options["lengthscale_max"])
        Z = swap_inducing_inputs(state.inducing_inputs, Xs, kernel)
        return osgpr_update(
            state,
            Xs,
            Rs,
            Z,
            kernel=kernel,
            noise_variance=noise,
            max_iter=model.max_iter,
            fix_hyperparameters=True,
            **options,
        )
    fractions = np.atleast_1d(np.asarray(model.inducing_refresh, dtype=float))
    candidates = [
        mix_inducing_inputs(state.inducing_inputs, Xs, model._rng, fraction=float(f))
        for f in fractions
    ]
    Z = candidates[0]
    if len(candidates) > 1:  # start from the initial Z_b with the best bound
        bounds = [
            osgpr_update(state, Xs, Rs, Zc, optimize=False, **options).lower_bound
            for Zc in candidates
        ]
        Z = candidates[int(np.nanargmax(bounds))]
    return osgpr_update(state, Xs, Rs, Z, max_iter=model.max_iter, **options)


def refit_shared(model, Xs, Rs) -> None:
    """Offer the batch to the shared fit's reservoir; refit when due, and follow the global
    expert."""
    if model._shared.add(Xs, Rs):
        model._shared.fit(model.min_noise_variance, model.min_signal_variance)
    if model._global_on:
        model._shared.follow(Xs)
        model._global = global_posterior(model)


def global_posterior(model) -> tuple[GPState, np.ndarray | None]:
    """The global expert's posterior and its linear mean's weights (None for zero)."""
    return model._shared.posterior(
        model.min_noise_variance, model.min_signal_variance, linear=model._global_mean == "linear"
    )


def warm_up_updates(model, max_samples: int) -> None:
    """Compile the update programs of every padded sample count up to ``max_samples`` (see
    `OGPoE.warm_up`): one update of the first expert each on placeholder samples, discarded,
    the model's random state restored."""
    max_samples = as_int(max_samples, "max_samples", minimum=1)
    if not model.is_fitted:
        raise RuntimeError("OGPoE is not fitted yet: call partial_fit or fit first")
    if model._max_batch_updates is not None:
        max_samples += model._pending.capacity  # waiting samples join the next update
    state = model.experts_[0]
    rng = copy.deepcopy(model._rng)
    try:
        size = bucket_size(1, minimum=MIN_PADDED_BATCH)
        while True:
            rows = np.resize(np.arange(state.inducing_inputs.shape[0]), size)
            Xs = state.inducing_inputs[rows]
            update_expert(model, state, Xs, np.zeros((size, model.n_outputs_)))
            if size >= max_samples:
                break
            size *= 2
    finally:
        model._rng = rng
