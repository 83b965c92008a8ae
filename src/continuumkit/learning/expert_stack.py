"""The experts' posteriors stacked for fast prediction: one device-resident array per quantity,
a leading axis over experts.

Built once per change of the experts (:class:`ExpertStack`): each expert's posterior is factored
once (:func:`~continuumkit.learning.bounds.prediction_factors`), so a query costs two
matrix-vector products per expert, and the stack is padded to a power of two (copies of expert
0), so a growing number of experts reuses one compiled program per doubling. Queries run in
chunks of ``chunk`` rows, a smaller batch padded to a power of two with copies of its first row
(rows do not interact): no batch size compiles a new program.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from continuumkit.learning.bounds import predict_many, predict_pairs, prediction_factors_many
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.padding import bucket_size, padded_chunks

__all__ = ["ExpertStack"]


class ExpertStack:
    """Stacked prediction arrays of a list of sparse-GP states (the OGPoE experts).

    Attributes:
        n_experts: experts in the stack (before padding).
        n_outputs: output columns p.
        prior_variance: (n_experts,) each expert's prior variance of f (the GPoE priors).
    """

    def __init__(self, experts):
        stack = [
            np.stack([getattr(e, f) for e in experts])
            for f in ("inducing_inputs", "lengthscale", "variance", "q_mu", "q_cov", "kzz")
        ]
        self.n_experts = len(experts)
        pad = bucket_size(self.n_experts) - self.n_experts
        Z, ell, sf2, q_mu, q_cov, kzz = (
            np.concatenate([a, np.repeat(a[:1], pad, axis=0)]) for a in stack
        )
        # kept on the device: a query then moves only its inputs
        factors = prediction_factors_many(q_mu, q_cov, kzz)
        kernels = SquaredExponential.unchecked(jnp.asarray(ell), jnp.asarray(sf2))
        self._arrays = (jnp.asarray(Z), kernels, *factors)
        self.n_outputs = q_mu.shape[-1]
        self.prior_variance = sf2[: self.n_experts]

    def predict_all(self, Xs, chunk: int):
        """Every expert's latent mean (K, n, p) and variance (K, n) at the (scaled) inputs Xs."""
        K, n = self.n_experts, Xs.shape[0]
        if n == 0:
            return np.zeros((K, 0, self.n_outputs)), np.zeros((K, 0))
        means, var = [], []
        for rows, idx in padded_chunks(n, min(chunk, bucket_size(n, minimum=1))):
            m, v = predict_many(*self._arrays, Xs[idx])
            means.append(np.asarray(m)[:K, :rows])
            var.append(np.asarray(v)[:K, :rows])
        return np.concatenate(means, axis=1), np.concatenate(var, axis=1)

    def predict_pairs(self, experts, Xs, chunk: int):
        """One prediction per (expert, input) pair: experts (P,) indices, Xs (P, D) scaled
        inputs; mean (P, p) and variance (P,)."""
        means, var = [], []
        for rows, idx in padded_chunks(
            experts.size, min(chunk, bucket_size(experts.size, minimum=1))
        ):
            m, v = predict_pairs(*self._arrays, experts[idx], Xs[idx])
            means.append(np.asarray(m)[:rows, 0])
            var.append(np.asarray(v)[:rows, 0])
        return np.concatenate(means), np.concatenate(var)
