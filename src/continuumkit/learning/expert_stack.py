"""The experts' posteriors stacked for fast prediction: one device-resident array per quantity,
a leading axis over experts.

Built once per change of the experts (`ExpertStack`): each expert's posterior is factored
once ([`prediction_factors`][continuumkit.learning.bounds.prediction_factors]), so a query costs two
matrix-vector products per expert, and the stack is padded to a power of two (copies of expert
0), so a growing number of experts reuses one compiled program per doubling. Queries run in
chunks of ``chunk`` rows, a smaller batch padded to a power of two with copies of its first row
(rows do not interact): no batch size compiles a new program.

A few (expert, input) pairs -- a control loop's single query fused from its nearest experts --
are predicted on the host in NumPy instead (`HOST_PAIRS`): the same formulas from host
copies of the factors, made on the first such query. For 8 pairs the device program cost
~100 us, nearly all of it dispatch and the gathers of XLA:CPU's small operations; NumPy takes
a fraction of that. The two paths agree to rounding (tested).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from continuumkit.learning.bounds import predict_many, predict_pairs, prediction_factors_many
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.padding import bucket_size, padded_chunks

__all__ = ["HOST_PAIRS", "ExpertStack"]

#: the most (expert, input) pairs `ExpertStack.predict_pairs` predicts on the host
HOST_PAIRS = 64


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
        self._host = None  # host copies for predict_pairs, made on its first few-pair query

    def _host_arrays(self):
        """(b, |b|^2, sf^2, lengthscale, a, V) on the host, b = Z / lengthscale per expert."""
        if self._host is None:
            Z, kernels, a, V = self._arrays
            ell = np.asarray(kernels.lengthscale)
            b = np.asarray(Z) / ell[:, None, :]
            self._host = (
                b,
                np.sum(b * b, 2),
                np.asarray(kernels.variance),
                ell,
                np.asarray(a),
                np.asarray(V),
            )
        return self._host

    def _predict_pairs_host(self, experts, Xs):
        """[`predict_factored`][continuumkit.learning.bounds.predict_factored] for each pair, in
        NumPy (the kernel's expansion |a - b|^2 = |a|^2 + |b|^2 - 2 a.b, clipped at 0, as on the
        device)."""
        b, bb, sf2, ell, a, V = self._host_arrays()
        e = experts
        x = Xs / ell[e]  # (P, D)
        sq = np.sum(x * x, 1)[:, None] + bb[e] - 2.0 * np.matmul(b[e], x[:, :, None])[..., 0]
        K = sf2[e][:, None] * np.exp(-0.5 * np.maximum(sq, 0.0))  # (P, M)
        mean = np.matmul(K[:, None, :], a[e])[:, 0]  # (P, p)
        KV = np.matmul(K[:, None, :], V[e])[:, 0]  # (P, M)
        var = sf2[e] - np.sum(KV * K, 1)
        return mean, np.maximum(var, 0.0)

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
        inputs; mean (P, p) and variance (P,). Up to `HOST_PAIRS` pairs on the host."""
        if experts.size <= HOST_PAIRS:
            return self._predict_pairs_host(experts, Xs)
        means, var = [], []
        for rows, idx in padded_chunks(
            experts.size, min(chunk, bucket_size(experts.size, minimum=1))
        ):
            m, v = predict_pairs(*self._arrays, experts[idx], Xs[idx])
            means.append(np.asarray(m)[:rows, 0])
            var.append(np.asarray(v)[:rows, 0])
        return np.concatenate(means), np.concatenate(var)
