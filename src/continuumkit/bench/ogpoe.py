"""OGPoE speed: one expert update (M = 50, batch 100, 21-D), a whole batch through the
estimator, and single-query / batched prediction, against the published 0.3 s and 106 Hz.

Baselines measured in the same run: the same expert update with SciPy's L-BFGS-B (the optimiser
before the jitted projected L-BFGS, one host round trip per evaluation), refitting one offline
SGPR on everything seen so far (what a batch method pays per new batch), and an exact GP's
single-query prediction on 1000 points. The bound each optimiser reaches is reported beside its
time, so a faster update that stops at a worse optimum would show.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from continuumkit.bench import BenchResult, median_time, register
from continuumkit.learning import OGPoE, fit_sgpr, osgpr_update
from continuumkit.learning.bounds import predict_gp
from continuumkit.learning.inducing import mix_inducing_inputs
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.padding import bucket_size


@register("ogpoe")
def bench(quick: bool) -> list[BenchResult]:
    from continuumkit.sim.arm import sarcos_like_stream

    data = sarcos_like_stream(1100, 200, seed=0)
    y, _ = data.target(1)
    X = (data.X_train - data.X_train.mean(0)) / data.X_train.std(0)
    y = (y - y.mean()) / y.std()
    Xt = (data.X_test - data.X_train.mean(0)) / data.X_train.std(0)
    repeats = 3 if quick else 7

    # one expert: an SGPR state on 1000 samples, then online updates with the next batch of 100
    rng = np.random.default_rng(0)
    state = fit_sgpr(
        X[:1000],
        y[:1000],
        X[rng.choice(1000, 50, replace=False)],
        _kernel(21),
        0.1,
        lengthscale_max=7.0,
        max_iter=100,
    )
    Xb, yb = X[1000:1100], y[1000:1100]
    Z = mix_inducing_inputs(state.inducing_inputs, Xb, rng)
    t0 = time.perf_counter()
    osgpr_update(state, Xb, yb, Z, lengthscale_max=7.0, max_iter=100)
    compile_s = time.perf_counter() - t0
    t_update = median_time(
        lambda: osgpr_update(state, Xb, yb, Z, lengthscale_max=7.0, max_iter=100), repeats
    )
    bound_jax = osgpr_update(state, Xb, yb, Z, lengthscale_max=7.0, max_iter=100).lower_bound

    def scipy_update():
        return osgpr_update(state, Xb, yb, Z, lengthscale_max=7.0, max_iter=100, optimizer="scipy")

    bound_scipy = scipy_update().lower_bound  # compiles its value-and-gradient
    t_scipy = median_time(scipy_update, repeats)

    def autodiff_update():
        return osgpr_update(
            state, Xb, yb, Z, lengthscale_max=7.0, max_iter=100, optimizer="jax-autodiff"
        )

    bound_autodiff = autodiff_update().lower_bound  # compiles
    t_autodiff = median_time(autodiff_update, repeats)
    t_refit = median_time(
        lambda: fit_sgpr(
            X[:1100],
            y[:1100],
            state.inducing_inputs,
            state.kernel,
            state.noise_variance,
            lengthscale_max=7.0,
            max_iter=100,
        ),
        max(1, repeats // 2),
    )

    # the whole estimator: a batch of 100 through DP-means and the experts it touches
    model = OGPoE(num_inducing=50, cluster_size=3.5, standardize=False, mode="published").fit(
        X[:1000], y[:1000], batch_size=100
    )
    snaps = [model.snapshot() for _ in range(repeats + 1)]
    snaps[0].partial_fit(Xb, yb)  # compile
    it = iter(snaps[1:])
    t_batch = median_time(lambda: next(it).partial_fit(Xb, yb), repeats)

    # prediction: single queries (the control-loop case) and a batch of 200
    q = Xt[:1]
    model.predict(q)
    t_single = median_time(lambda: model.predict(q), repeats, 50)
    model.predict(Xt)
    t_batched = median_time(lambda: model.predict(Xt), repeats, 5)

    # ~100 experts (the fusion case): a longer stream, small clusters, few iterations
    # (prediction cost depends on the number of experts, not on how well they are fitted)
    big = sarcos_like_stream(3000, 10, seed=1)
    yb_big, _ = big.target(1)
    Xbig = (big.X_train - big.X_train.mean(0)) / big.X_train.std(0)
    many = OGPoE(
        num_inducing=50, cluster_size=2.4, standardize=False, max_iter=5, mode="published"
    ).fit(Xbig, (yb_big - yb_big.mean()) / yb_big.std(), batch_size=100)
    many.predict(q)
    t_many = median_time(lambda: many.predict(q), repeats, 50)
    many.predict(q, nearest=8)
    t_near = median_time(lambda: many.predict(q, nearest=8), repeats, 50)
    # the form before: a Cholesky of every expert's K_zz inside each query, a query padded to 8
    old = jax.jit(jax.vmap(predict_gp, in_axes=(0, 0, 0, 0, 0, None)))
    pad = bucket_size(many.n_experts) - many.n_experts
    raw = [
        np.stack([getattr(e, f) for e in many.experts_] + [getattr(many.experts_[0], f)] * pad)
        for f in ("inducing_inputs", "lengthscale", "variance", "q_mu", "q_cov", "kzz")
    ]
    raw = [raw[0], SquaredExponential.unchecked(raw[1], raw[2]), *raw[3:]]
    q8 = np.repeat(q, 8, axis=0)
    jax.block_until_ready(old(*raw, q8))
    t_old = median_time(lambda: jax.block_until_ready(old(*raw, q8)), repeats, 50)

    # exact GP baseline: single-query prediction on 1000 points (factorisation done once)
    from scipy.linalg import cho_factor, cho_solve

    k = state.kernel
    K = k(X[:1000]) + state.noise_variance * np.eye(1000)
    alpha = cho_solve(cho_factor(K, lower=True), y[:1000])
    t_exact = median_time(lambda: k(q, X[:1000]) @ alpha, repeats, 50)

    return [
        BenchResult(
            "OGPoE expert update (M=50, batch 100, 21-D)",
            t_update,
            "s",
            target=0.05,
            higher_is_better=False,
            compile_s=compile_s,
            baseline="SGPR refit on 1100",
            baseline_value=t_refit,
            repeats=repeats,
            notes=(
                f"published 0.3 s; the online bound's gradient by hand; bound after 100 "
                f"iterations {bound_jax:.1f} (autodiff gradient: {bound_autodiff:.1f}; SciPy "
                f"L-BFGS-B: {bound_scipy:.1f})"
            ),
        ),
        BenchResult(
            "OGPoE expert update, autodiff gradient (the jitted update before)",
            t_autodiff,
            "s",
            higher_is_better=False,
            baseline="the gradient by hand",
            baseline_value=t_update,
            repeats=repeats,
        ),
        BenchResult(
            "OGPoE expert update, SciPy L-BFGS-B (the optimiser before)",
            t_scipy,
            "s",
            higher_is_better=False,
            baseline="jitted projected L-BFGS",
            baseline_value=t_update,
            repeats=repeats,
        ),
        BenchResult(
            f"OGPoE partial_fit, batch of 100 ({model.n_experts} experts)",
            t_batch,
            "s",
            target=0.3,
            higher_is_better=False,
            repeats=repeats,
        ),
        *(
            BenchResult(
                f"OGPoE single-query prediction{which}",
                1.0 / t,
                "Hz",
                target=target,
                baseline=baseline,
                baseline_value=1.0 / t_base,
                repeats=repeats,
            )
            for which, t, target, baseline, t_base in (
                (
                    f" ({model.n_experts} experts)",
                    t_single,
                    106.0,
                    "exact GP on 1000, mean only",
                    t_exact,
                ),
                (
                    f", all {many.n_experts} experts fused",
                    t_many,
                    1000.0,
                    "Cholesky per query (before), device call only",
                    t_old,
                ),
                (
                    f", nearest=8 of {many.n_experts} experts",
                    t_near,
                    5000.0,
                    "all experts fused",
                    t_many,
                ),
            )
        ),
        BenchResult(
            "OGPoE batched prediction (200 queries)",
            len(Xt) / t_batched,
            "queries/s",
            repeats=repeats,
        ),
    ]


def _kernel(D):
    from continuumkit.learning import SquaredExponential

    return SquaredExponential(np.full(D, 3.0), 1.0)
