"""Where a sparse GP's inducing inputs start: a random subset of the first batch (Z of SGPR), and
for an online update the new set Z_b, chosen by variance (the shared mode) or by a random refresh
(the published mode). M stays fixed; the optimiser of
[`sparse_gp`][continuumkit.learning.sparse_gp] moves them from there. NumPy only. Layer: learning.
"""

from __future__ import annotations

import numpy as np

from continuumkit.learning.kernels import SquaredExponential

__all__ = ["initial_inducing_inputs", "mix_inducing_inputs", "swap_inducing_inputs"]


def initial_inducing_inputs(X, M: int, rng):
    """M initial inducing inputs: a random subset of X, or, with fewer than M samples, the
    samples repeated with a small spread (1% of each input's spread, plus 1e-5)."""
    n, D = X.shape
    if n >= M:
        return X[rng.choice(n, M, replace=False)]
    spread = 1e-2 * (X.std(axis=0) + 1e-3)
    return X[rng.choice(n, M, replace=True)] + spread * rng.standard_normal((M, D))


def swap_inducing_inputs(Z_old, X_new, kernel: SquaredExponential, jitter: float = 1e-6):
    """Initial Z_b chosen by variance: while some new input x has a larger conditional
    variance given the current set, Var(f(x) | f(Z)), than the member z whose leave-one-out
    variance Var(f(z) | f(Z without z)) is smallest, z is replaced by that x (at most one swap
    per new sample); M stays fixed.

    Deterministic, and it replaces only the most redundant inducing inputs: on a time-ordered
    stream the set keeps covering the stretches seen before, where a random refresh
    (`mix_inducing_inputs`) moves half of the set to the latest stretch at every update.
    (The greedy rule of sparse online GPs, Csato & Opper 2002, applied to the inducing set.)
    """
    Z_old = np.asarray(Z_old, dtype=float)
    X_new = np.asarray(X_new, dtype=float)
    M, n = Z_old.shape[0], X_new.shape[0]
    pool = np.concatenate([Z_old, X_new])
    d2 = np.sum(((pool[:, None, :] - pool[None, :, :]) / np.asarray(kernel.lengthscale)) ** 2, -1)
    sf2 = float(kernel.variance)
    K = sf2 * np.exp(-0.5 * d2)
    chosen = np.arange(M)
    free = np.ones(n, dtype=bool)
    for _ in range(n):
        Kinv = np.linalg.inv(K[np.ix_(chosen, chosen)] + jitter * sf2 * np.eye(M))
        cand = M + np.flatnonzero(free)
        kx = K[np.ix_(cand, chosen)]
        var_new = sf2 - np.einsum("ij,jk,ik->i", kx, Kinv, kx)
        loo = 1.0 / np.diag(Kinv)
        i, j = int(np.argmax(var_new)), int(np.argmin(loo))
        if not var_new[i] > loo[j]:
            break
        chosen[j] = cand[i]
        free[cand[i] - M] = False
    return pool[chosen]


def mix_inducing_inputs(Z_old, X_new, rng, fraction: float = 0.5):
    """Initial Z_b: the old inducing inputs with up to ``fraction`` of them (and at most one per
    new sample) replaced by randomly chosen new inputs; M stays fixed."""
    M = Z_old.shape[0]
    k = min(max(round(fraction * M), 1 if fraction > 0 else 0), X_new.shape[0])
    Z = np.array(Z_old, copy=True)
    if k > 0:
        Z[rng.choice(M, k, replace=False)] = X_new[rng.choice(X_new.shape[0], k, replace=False)]
    return Z
