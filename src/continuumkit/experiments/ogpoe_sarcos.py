"""``ogpoe-sarcos``: OGPoE on inverse dynamics (chapter 3, SARCOS torque 1; Fig. 3.3).

Torque of joint 1 from 21 inputs (7 joint positions, velocities, accelerations); the training
stream is processed in time order in batches of 100, M = 50 inducing inputs per expert,
lambda = 3.5 on inputs standardised with the training set's statistics. Compared with an offline
sparse GP (Titsias) fitted on a random subset of the same training data and a full GP
(scikit-learn, ARD squared exponential + white noise) on a smaller subset; sweeps of lambda and M
(Fig. 3.3), run through [`sweep_map`][continuumkit.experiments.parallel.sweep_map] (serial, local
pool or Dask).

Data: SARCOS itself when the files are on this machine (``continuumkit data sarcos``); otherwise
the SARCOS-shaped stream of [`continuumkit.sim.arm`][continuumkit.sim.arm] (a rigid-body 7-DoF arm).
Published RMSEs are in SARCOS's units and compare only with a SARCOS run; on the simulated arm the
experiment reports its own numbers and the one published figure that is unit-free, the ratio of
OGPoE's RMSE to the offline model's (3.507 / 3.195).
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from continuumkit.experiments.parallel import sweep_map
from continuumkit.experiments.registry import Progress, register
from continuumkit.learning import SGPR, OGPoE
from continuumkit.result import Result

_LAMBDA, _M, _BATCH, _MAX_ITER = 3.5, 50, 100, 50
_NEAREST = 8  # experts fused per query in the bounded-cost prediction
_OFFLINE_RESTARTS = 2  # refits of the offline reference from other initial inducing inputs
_SRC = "dissertation ch. 3, SARCOS torque 1 (RA-L 2022 Table)"


def _load(quick: bool, seed: int):
    from continuumkit import datasets
    from continuumkit.sim.arm import sarcos_like_stream

    n_train, n_test = (1200, 300) if quick else (44484, 4449)
    try:
        data = datasets.sarcos()
        name = f"SARCOS ({data.source})"
        real = True
    except datasets.DatasetNotFoundError as exc:
        data = sarcos_like_stream(n_train, n_test, seed=seed)
        name = f"simulated 7-DoF arm (continuumkit.sim.arm). {exc}"
        real = False
    y, yt = data.target(1)
    X, Xt = data.X_train[:n_train], data.X_test[:n_test]
    return X, y[:n_train], Xt, yt[:n_test], name, real


def _ogpoe(X, y, lam, M, seed):
    model = OGPoE(num_inducing=M, cluster_size=lam, max_iter=_MAX_ITER, seed=seed, mode="published")
    t0 = time.perf_counter()
    model.fit(X, y, batch_size=_BATCH)
    return model, time.perf_counter() - t0


def _sweep_point(args):
    """One sweep point (top level, so that process pools and Dask can pickle it)."""
    import continuumkit  # noqa: F401  (float64 in a fresh process)

    X, y, Xt, yt, lam, M, seed = args
    model, wall = _ogpoe(X, y, lam, M, seed)
    rmse = float(np.sqrt(np.mean((model.predict(Xt) - yt) ** 2)))
    return {
        "lambda": lam,
        "M": M,
        "rmse": rmse,
        "experts": model.n_experts,
        "update_median_s": float(np.median(model.history_["update_s"][1:])),
        "wall_s": wall,
    }


def _prediction_rate(model, Xt, n=200, nearest=None):
    model.predict(Xt[:1], nearest=nearest)
    t0 = time.perf_counter()
    for i in range(n):
        model.predict(Xt[i % len(Xt) : i % len(Xt) + 1], nearest=nearest)
    return n / (time.perf_counter() - t0)


def _full_gp(X, y, Xt, seed):
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    kernel = ConstantKernel(1.0) * RBF(np.ones(X.shape[1]), (1e-2, 1e3)) + WhiteKernel(0.1)
    gp = GaussianProcessRegressor(kernel, normalize_y=True, random_state=seed)
    with warnings.catch_warnings():  # lengthscales of irrelevant inputs run to the bound
        warnings.simplefilter("ignore", ConvergenceWarning)
        return gp.fit(X, y).predict(Xt)


def _figure(lam_rows, m_rows):
    from continuumkit import plotting as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for ax, rows, key, label in (
        (axes[0], lam_rows, "lambda", "lambda (standardised inputs)"),
        (axes[1], m_rows, "M", "inducing inputs per expert M"),
    ):
        x = [r[key] for r in rows]
        ax.plot(x, [r["rmse"] for r in rows], "o-", color="tab:blue")
        ax.set_xlabel(label)
        ax.set_ylabel("test RMSE [N m]", color="tab:blue")
        twin = ax.twinx()
        other = "experts" if key == "lambda" else "update_median_s"
        twin.plot(x, [r[other] for r in rows], "s--", color="tab:orange")
        twin.set_ylabel(
            "experts" if key == "lambda" else "median batch update [s]", color="tab:orange"
        )
    axes[0].set_title("lambda sweep (M = 50)")
    axes[1].set_title("M sweep (lambda = 3.5)")
    fig.tight_layout()
    return fig


@register("ogpoe-sarcos")
def run(quick: bool, seed: int, progress: Progress) -> Result:
    X, y, Xt, yt, data_name, real = _load(quick, seed)
    rng = np.random.default_rng(seed)
    steps = 6
    progress(0, steps, "OGPoE stream")
    model, wall = _ogpoe(X, y, _LAMBDA, _M, seed)
    pred = model.predict(Xt)
    rmse = float(np.sqrt(np.mean((pred - yt) ** 2)))
    rate = _prediction_rate(model, Xt)
    # fusing only the nearest experts bounds the cost of a query as experts accumulate
    pred_near = model.predict(Xt, nearest=_NEAREST)
    rmse_near = float(np.sqrt(np.mean((pred_near - yt) ** 2)))
    rate_near = _prediction_rate(model, Xt, nearest=_NEAREST)
    batch_pred = Xt[: min(1000, len(Xt))]
    model.predict(batch_pred)
    t0 = time.perf_counter()
    model.predict(batch_pred)
    batch_rate = len(batch_pred) / (time.perf_counter() - t0)

    progress(1, steps, "offline sparse GP")
    n_off = min(len(X), 1000 if quick else 5000)
    sub = rng.choice(len(X), n_off, replace=False)
    mu, sd = X.mean(0), X.std(0)
    sd = np.where(sd > 0, sd, 1.0)
    ym, ys = y.mean(), y.std()

    m_off = _M if quick else 100

    def offline_rmse(fit_seed):
        offline = SGPR(num_inducing=m_off, seed=fit_seed, max_iter=200)
        offline.fit((X[sub] - mu) / sd, (y[sub] - ym) / ys)
        return float(np.sqrt(np.mean((offline.predict((Xt - mu) / sd) * ys + ym - yt) ** 2)))

    rmse_off = offline_rmse(seed)
    # the reference's own spread: the same fit from other random initial inducing inputs
    restarts = [offline_rmse(seed + 1000 * (k + 1)) for k in range(_OFFLINE_RESTARTS)]

    progress(2, steps, "full GP on a subset")
    n_full = min(len(X), 300 if quick else 2000)
    sub_f = rng.choice(len(X), n_full, replace=False)
    pred_full = _full_gp((X[sub_f] - mu) / sd, y[sub_f], (Xt - mu) / sd, seed)
    rmse_full = float(np.sqrt(np.mean((pred_full - yt) ** 2)))

    progress(3, steps, "lambda and M sweeps")
    # sweeps on a prefix of the stream, scored on every 10th sample of that prefix held out
    # (a test set drawn from the whole stream would score movements the prefix never saw)
    n_sweep = min(len(X), 800 if quick else 10000)
    held = np.zeros(n_sweep, dtype=bool)
    held[::10] = True
    Xs, ys = X[:n_sweep], y[:n_sweep]
    common = (Xs[~held], ys[~held], Xs[held], ys[held])
    lams = [3.5, 6.0] if quick else [3.25, 4.0, 5.0, 6.0, 7.0]
    Ms = [20, 50] if quick else [20, 35, 50, 70]
    points = list(dict.fromkeys([(lam, _M) for lam in lams] + [(_LAMBDA, M) for M in Ms]))
    done = dict(
        zip(
            points,
            sweep_map(_sweep_point, [(*common, lam, M, seed) for lam, M in points]),
            strict=True,
        )
    )
    lam_rows = [done[(lam, _M)] for lam in lams]
    m_rows = [done[(_LAMBDA, M)] for M in Ms]
    progress(5, steps, "figures")

    updates = np.asarray(model.history_["update_s"][1:])
    metrics = {
        "rmse_ogpoe": rmse,
        "rmse_offline_sgpr": rmse_off,
        "rmse_full_gp_subset": rmse_full,
        "nmse_ogpoe": rmse**2 / float(np.var(yt)),
        "rmse_ratio_ogpoe_to_offline": rmse / rmse_off,
        "offline_restart_ratio_min": min(restarts) / rmse_off,
        "offline_restart_ratio_max": max(restarts) / rmse_off,
        "n_experts": float(model.n_experts),
        "update_median_s": float(np.median(updates)),
        "update_p95_s": float(np.percentile(updates, 95)),
        "prediction_rate_hz": rate,
        f"rmse_ogpoe_nearest{_NEAREST}": rmse_near,
        f"prediction_rate_nearest{_NEAREST}_hz": rate_near,
        "batched_prediction_rate_hz": batch_rate,
        "stream_wall_s": wall,
    }
    published = {"rmse_ratio_ogpoe_to_offline": 3.507 / 3.195}
    sources = {"rmse_ratio_ogpoe_to_offline": f"derived: 3.507 / 3.195 ({_SRC})"}
    if real:
        published.update(rmse_ogpoe=3.507, rmse_offline_sgpr=3.195)
        sources.update(rmse_ogpoe=_SRC, rmse_offline_sgpr=_SRC + ", offline LGPR")
    published["update_median_s"] = 0.3
    sources["update_median_s"] = "dissertation ch. 3 (0.3 s per update, hardware of the time)"
    published["prediction_rate_hz"] = 106.0
    published[f"prediction_rate_nearest{_NEAREST}_hz"] = 106.0
    sources[f"prediction_rate_nearest{_NEAREST}_hz"] = "dissertation ch. 3 (106 Hz prediction)"
    sources["prediction_rate_hz"] = "dissertation ch. 3 (106 Hz prediction)"
    progress(steps, steps, "done")
    return Result(
        name="ogpoe-sarcos",
        metrics=metrics,
        published=published,
        sources=sources,
        higher_is_better=frozenset(
            {
                "prediction_rate_hz",
                "batched_prediction_rate_hz",
                f"prediction_rate_nearest{_NEAREST}_hz",
            }
        ),
        figures={"sweeps": _figure(lam_rows, m_rows)},
        tables={
            "models": [
                {
                    "model": "OGPoE (streamed)",
                    "training samples": len(X),
                    "RMSE [N m]": rmse,
                    "experts": model.n_experts,
                },
                {
                    "model": f"offline SGPR (M = {m_off})",
                    "training samples": n_off,
                    "RMSE [N m]": rmse_off,
                    "experts": 1,
                },
                {
                    "model": "full GP (scikit-learn)",
                    "training samples": n_full,
                    "RMSE [N m]": rmse_full,
                    "experts": 1,
                },
            ],
            "lambda sweep": lam_rows,
            "M sweep": m_rows,
        },
        notes=(
            f"Data: {data_name}. {len(X)} training samples streamed in batches of {_BATCH}, "
            f"{len(Xt)} test samples; M = {_M}, lambda = {_LAMBDA}, {_MAX_ITER} projected "
            f"L-BFGS iterations per expert update; sweeps on the first {n_sweep} samples, "
            "scored on every 10th of them held out. The update "
            "times include the few JIT compilations (one per padded batch size), which is why "
            "the 95th percentile is far above the median. "
            + (
                ""
                if real
                else "Absolute RMSEs are the simulated arm's (torque noise sd 0.3 N m) and do not "
                "compare with SARCOS's; only the ratio to the offline model does. "
            )
            + f"The offline SGPR refitted from {_OFFLINE_RESTARTS} other random initial "
            "inducing inputs reaches "
            f"{metrics['offline_restart_ratio_min']:.3f}-{metrics['offline_restart_ratio_max']:.3f}"
            " times the reference's RMSE (offline_restart_ratio_min/max): the reference's own "
            "spread, against which the 10 % band of the ratio is to be read. "
            "Timings are this machine's, one process."
        ),
        params={"n_train": len(X), "n_test": len(Xt), "lambda": _LAMBDA, "M": _M, "real": real},
    )
