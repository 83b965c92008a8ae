"""``ogpoe-sinc``: OGPoE on the 1-D sinc toy of chapter 3 (Fig. 3.2).

y = sinc(x) + e (numpy's normalised sinc), e ~ N(0, 0.04); 500 inputs drawn uniformly on
[-4, 4] without [-0.5, 0], streamed in increasing order in batches of 20; lambda = 0.5, M = 10.
RMSE on the noise-free function over [-5, 5] for the fused GPoE prediction, the nearest local
expert (NLE), the heuristic mixture of experts (MoE) and the best single expert.

Two conventions the source leaves open are measured here (table ``conventions``): the DP-means
distance (|x - mu| <= lambda, or |x - mu|^2 <= lambda as Kulis & Jordan) and whether inputs are
standardised (statistics of the whole stream, fixed before streaming). Standardised inputs with the
Euclidean rule give the published four experts and are the library default. With the published
lengthscale bound l <= 2 lambda, however, the first expert (which sees only the flat, noise-level
tail near x = -4) settles on a long lengthscale with a large noise, and every expert that inherits
its posterior stays in that "flat + noise" optimum: the headline runs use l <= lambda instead, and
table ``lengthscale bound`` reports both (see the notes).
"""

from __future__ import annotations

import numpy as np

from continuumkit.experiments.registry import Progress, register
from continuumkit.learning import SGPR, FitOptions, OGPoE, SharedOptions, SquaredExponential
from continuumkit.result import Result
from continuumkit.threads import single_blas_thread

_PUBLISHED = {
    "rmse_gpoe": 0.059,
    "rmse_nle": 0.085,
    "rmse_moe": 0.084,
    "rmse_best_expert": 0.091,
    "n_experts": 4.0,
}
_SOURCE = "dissertation ch. 3, sinc toy (Fig. 3.2 and text)"
_LAMBDA, _M, _BATCH = 0.5, 10, 20


def sinc_stream(seed: int, n: int = 500):
    """The published stream: inputs on [-4, 4] minus [-0.5, 0], sorted; noisy normalised sinc."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-4.0, 3.5, n)
    x = np.sort(np.where(u >= -0.5, u + 0.5, u))  # map [-4, 3.5) onto [-4, 4] \ [-0.5, 0)
    y = np.sinc(x) + np.sqrt(0.04) * rng.standard_normal(n)
    return x[:, None], y


def _fit(seed, standardize=True, distance="euclidean", bound=1.0, mode="published"):
    """One model on one stream. ``mode``: "published", "shared", "shared_global" (the shared
    mode with the zero-mean global expert, the reservoir's SGPR, fused too) or "defaults" (the
    library's: the shared mode with the linear-mean global expert)."""
    X, y = sinc_stream(seed)
    kw = dict(
        num_inducing=_M,
        cluster_size=_LAMBDA,
        standardize=standardize,
        fitting=FitOptions(lengthscale_bound=bound, distance=distance),
        seed=seed,
    )
    if mode == "shared_global":
        kw.update(mode="shared", shared=SharedOptions(global_expert=True, global_mean="zero"))
    elif mode != "defaults":
        kw.update(mode=mode, shared=SharedOptions(global_expert=False))
    return OGPoE(**kw).fit(X, y, batch_size=_BATCH), X, y


def _scores(model, xt, yt):
    def rmse(p):
        return float(np.sqrt(np.mean((p - yt) ** 2)))

    out = {f"rmse_{a}": rmse(model.predict(xt, aggregation=a)) for a in ("gpoe", "nle", "moe")}
    out["rmse_default"] = rmse(model.predict(xt))  # the model's own fusion rule ("auto")
    means, _ = model.predict_experts(xt)
    out["rmse_best_expert"] = min(rmse(m[:, 0]) for m in means)
    out["n_experts"] = float(model.n_experts)
    # why a bound fails: lengthscales pinned at it, noise absorbing the signal (true 0.04)
    cap = float(model.lengthscale_bound) * float(model.cluster_size)
    out["lengthscale_at_bound"] = float(
        np.mean([np.all(e.lengthscale >= 0.95 * cap) for e in model.experts_])
    )
    out["noise_variance"] = float(
        np.mean([e.noise_variance for e in model.experts_]) * np.mean(model.y_scale_**2)
    )
    return out


def _figure(model, X, y, xt, yt):
    from continuumkit import plotting as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), sharey=True)
    means, _ = model.predict_experts(xt)
    centers = model.cluster_centers_[:, 0]
    for ax, method in zip(axes, ("gpoe", "nle", "moe"), strict=True):
        ax.scatter(X[:, 0], y, s=4, color="0.7", label="data")
        ax.plot(xt[:, 0], yt, "k--", lw=1, label="sinc(x)")
        for k, m in enumerate(means):
            ax.plot(xt[:, 0], m[:, 0], lw=0.8, alpha=0.7, label="experts" if k == 0 else None)
        mean, std = model.predict(xt, return_std=True, aggregation=method)
        ax.plot(xt[:, 0], mean, color="tab:red", lw=2, label=f"{method} mean")
        ax.fill_between(
            xt[:, 0], mean - std, mean + std, color="tab:red", alpha=0.2, label="+-1 sd"
        )
        ax.plot(centers, np.full_like(centers, -0.6), "kv", label="cluster means")
        ax.set_ylim(-0.7, 1.4)
        ax.set_xlabel("x")
        ax.set_title(method.upper())
    axes[0].set_ylabel("y")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"OGPoE on the sinc toy: {model.n_experts} experts, lambda = 0.5, M = 10")
    return fig


def _exact_gp_rmse(seed, xt, yt):
    """RMSE of an exact GP on the whole stream, SE hyperparameters from an SGPR fit to it."""
    X, y = sinc_stream(seed)
    # one BLAS thread: the same bits whatever the process's thread settings (a Dask worker
    # runs with one, a serial run with all cores)
    with single_blas_thread():
        st = SGPR(num_inducing=50, max_iter=300, seed=seed).fit(X, y).state_
        k = SquaredExponential(st.lengthscale, st.variance)
        alpha = np.linalg.solve(k(X) + st.noise_variance * np.eye(len(X)), y - y.mean())
        pred = k(xt, X) @ alpha + y.mean()
    return float(np.sqrt(np.mean((pred - yt) ** 2)))


def _mean_sd(values):
    a = np.asarray(values, dtype=float)
    return f"{a.mean():.3f} +- {a.std():.3f}"


@register("ogpoe-sinc")
def run(quick: bool, seed: int, progress: Progress) -> Result:
    seeds = [seed + i for i in range(2 if quick else 10)]
    conv_seeds = seeds[:1] if quick else seeds[:5]
    xt = np.linspace(-5, 5, 1001)[:, None]
    yt = np.sinc(xt[:, 0])
    total = len(seeds) * 6 + 3 * len(conv_seeds)
    done = 0

    per_seed, first = [], None
    for s in seeds:
        progress(done, total, f"seed {s}")
        model, X, y = _fit(s)
        per_seed.append(_scores(model, xt, yt))
        first = first or (model, X, y)
        done += 1
    keys = list(_PUBLISHED)
    metrics = {k: float(np.mean([r[k] for r in per_seed])) for k in keys}
    for k in keys:
        metrics[f"{k}_sd"] = float(np.std([r[k] for r in per_seed]))

    main_rows = [
        {
            "method": label,
            "RMSE mean +- sd": _mean_sd([r[k] for r in per_seed]),
            "published RMSE": _PUBLISHED[k],
        }
        for label, k in (
            ("OGPoE (GPoE fusion)", "rmse_gpoe"),
            ("nearest local expert", "rmse_nle"),
            ("heuristic MoE", "rmse_moe"),
            ("best single expert", "rmse_best_expert"),
        )
    ]
    # the data's own limit: an exact GP on all 500 samples of each stream
    exact = []
    for s in seeds:
        progress(done, total, f"exact GP, seed {s}")
        exact.append(_exact_gp_rmse(s, xt, yt))
        done += 1
    metrics["rmse_exact_gp"] = float(np.mean(exact))
    main_rows.append(
        {
            "method": "exact GP on all 500 samples (offline; not in the source)",
            "RMSE mean +- sd": _mean_sd(exact),
            "published RMSE": "—",
        }
    )
    main_rows.append(
        {
            "method": "number of experts",
            "RMSE mean +- sd": _mean_sd([r["n_experts"] for r in per_seed]),
            "published RMSE": 4,
        }
    )

    bound_rows, by_mode = [], {}
    for label, b, mode in (
        ("l <= lambda (headline)", 1.0, "published"),
        ("l <= 2 lambda (published)", 2.0, "published"),
        ("l <= 2 lambda, mode='shared' (an addition)", 2.0, "shared"),
        ("l <= 2 lambda, mode='shared', global_expert=True (an addition)", 2.0, "shared_global"),
        (
            "l <= 2 lambda, the library's defaults (shared, linear-mean global expert)",
            2.0,
            "defaults",
        ),
    ):
        if b == 1.0:
            res = per_seed
        else:
            res = []
            for s in seeds:
                progress(done, total, f"bound 2 lambda, {mode}, seed {s}")
                res.append(_scores(_fit(s, bound=b, mode=mode)[0], xt, yt))
                done += 1
            by_mode[mode] = res
        bound_rows.append(
            {
                "lengthscale bound": label,
                "GPoE RMSE": _mean_sd([r["rmse_gpoe"] for r in res]),
                "RMSE of the default fusion (GPoE; rBCM with the global expert)": _mean_sd(
                    [r["rmse_default"] for r in res]
                ),
                "best expert RMSE": _mean_sd([r["rmse_best_expert"] for r in res]),
                "experts": _mean_sd([r["n_experts"] for r in res]),
                "seeds with GPoE RMSE > 0.15": int(sum(r["rmse_gpoe"] > 0.15 for r in res)),
                "experts with lengthscale at the bound": _mean_sd(
                    [r["lengthscale_at_bound"] for r in res]
                ),
                "fitted noise variance (true 0.04)": _mean_sd([r["noise_variance"] for r in res]),
            }
        )
    published_bound = by_mode["published"]
    metrics["rmse_gpoe_published_bound"] = float(np.mean([r["rmse_gpoe"] for r in published_bound]))
    for mode in ("shared", "shared_global", "defaults"):
        rmse = [r["rmse_gpoe"] for r in by_mode[mode]]
        metrics[f"rmse_gpoe_published_bound_{mode}"] = float(np.mean(rmse))
        metrics[f"rmse_gpoe_published_bound_{mode}_median"] = float(np.median(rmse))
    default = [r["rmse_default"] for r in by_mode["defaults"]]  # rBCM: the defaults' own fusion
    metrics["rmse_default_published_bound_defaults"] = float(np.mean(default))
    metrics["rmse_default_published_bound_defaults_median"] = float(np.median(default))
    for key in ("noise_variance", "lengthscale_at_bound"):
        metrics[key] = float(np.mean([r[key] for r in per_seed]))
        metrics[f"{key}_published_bound"] = float(np.mean([r[key] for r in published_bound]))

    conv_rows = []
    for std, dist in ((True, "squared"), (False, "euclidean"), (False, "squared")):
        res = []
        for s in conv_seeds:
            progress(done, total, f"convention {dist}, standardize={std}")
            res.append(_scores(_fit(s, standardize=std, distance=dist)[0], xt, yt))
            done += 1
        conv_rows.append(
            {
                "inputs": "standardised" if std else "raw",
                "distance rule": dist,
                "experts": _mean_sd([r["n_experts"] for r in res]),
                "GPoE RMSE": _mean_sd([r["rmse_gpoe"] for r in res]),
            }
        )
    conv_rows.insert(
        0,
        {
            "inputs": "standardised (default)",
            "distance rule": "euclidean (default)",
            "experts": _mean_sd([r["n_experts"] for r in per_seed[: len(conv_seeds)]]),
            "GPoE RMSE": _mean_sd([r["rmse_gpoe"] for r in per_seed[: len(conv_seeds)]]),
        },
    )
    progress(total, total, "done")

    return Result(
        name="ogpoe-sinc",
        metrics=metrics,
        published=_PUBLISHED,
        sources=dict.fromkeys(_PUBLISHED, _SOURCE),
        matched=frozenset({"n_experts"}),
        tolerances={"n_experts": 0.25},
        figures={"sinc_experts": _figure(*first, xt, yt)},
        tables={
            "RMSE over seeds": main_rows,
            "lengthscale bound": bound_rows,
            "conventions": conv_rows,
        },
        notes=(
            f"{len(seeds)} seeds ({seeds[0]}..{seeds[-1]}); 500 samples, batches of 20, "
            "lambda = 0.5, M = 10, inputs standardised with the statistics of the whole stream "
            "(fixed before streaming), Euclidean DP-means rule. Deviation: lengthscales are "
            "bounded by lambda, not 2 lambda; with 2 lambda the first expert, which only sees "
            "the noise-level tail near x = -4, converges to a long lengthscale with a large "
            "noise, and experts that inherit its posterior stay there (table 'lengthscale "
            "bound': with 2 lambda the experts' lengthscales sit at the bound, "
            f"{metrics['lengthscale_at_bound_published_bound']:.2f} of them against "
            f"{metrics['lengthscale_at_bound']:.2f} with lambda, and their mean noise variance "
            f"is {metrics['noise_variance_published_bound']:.3f} against "
            f"{metrics['noise_variance']:.3f} with lambda and 0.04 in the data: the sinc's "
            "oscillations are explained as noise, a local optimum of the bound on batches of "
            "20 sorted samples, each spanning a fraction of one oscillation). With one "
            "hyperparameter set shared by the experts, fitted to a uniform reservoir of the "
            "stream (mode='shared', an addition), the 2 lambda bound gives GPoE RMSE "
            f"{metrics['rmse_gpoe_published_bound_shared']:.3f} (against "
            f"{metrics['rmse_gpoe_published_bound']:.3f}): the set is refitted as the stream "
            "grows, so the early tail's flat optimum does not persist. Fusing the reservoir's "
            "own SGPR as one more expert (global_expert=True) gives "
            f"{metrics['rmse_gpoe_published_bound_shared_global']:.3f} (median "
            f"{metrics['rmse_gpoe_published_bound_shared_global_median']:.3f}; published "
            "0.059): on this 500-sample stream the reservoir holds every sample, so that "
            "expert is an SGPR of the whole stream. The library's defaults (the shared mode "
            "with the global expert and its linear mean) give GPoE RMSE "
            f"{metrics['rmse_gpoe_published_bound_defaults']:.3f} (median "
            f"{metrics['rmse_gpoe_published_bound_defaults_median']:.3f}) and, with their own "
            "fusion rule (rBCM when the global expert is on), "
            f"{metrics['rmse_default_published_bound_defaults']:.3f} (median "
            f"{metrics['rmse_default_published_bound_defaults_median']:.3f}); an exact GP on all "
            f"500 samples of each stream {metrics['rmse_exact_gp']:.3f}. The number of "
            "experts is compared two-sided (25% tolerance)."
        ),
        params={"seeds": seeds, "lambda": _LAMBDA, "M": _M, "batch": _BATCH},
    )
