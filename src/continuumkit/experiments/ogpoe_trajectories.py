"""``ogpoe-trajectories``: OGPoE on time-correlated trajectory streams, tested off the training
trajectory.

A robot's data are not random samples of its workspace: they arrive along trajectories, so
consecutive batches are correlated, and the motions the model must predict later differ from
the one it learned on. This experiment streams the inverse dynamics of the project's simulated
7-DoF arm ([`continuumkit.sim.arm`][continuumkit.sim.arm]: rigid-body torques plus friction and
sensor noise) along one smooth multi-sine joint trajectory, in batches of 100 in time order, and
scores the joint-1 torque on three other trajectories:

* ``phase``: the same sines with every phase shifted by 0.5 rad (the joints' motions keep
  their shapes but combine differently: nearby, not identical, inputs);
* ``frequency``: every frequency scaled by 1.3 (faster motions: larger velocities and
  accelerations than any trained on);
* ``region``: the training trajectory about a posture shifted by 0.3 rad per joint (partly
  outside the trained region).

Methods: OGPoE with the published settings (M = 50, lambda = 3.5, GPoE fusion over all experts),
the same model fused over its 8 nearest experts, the same stream learned with at most two expert
updates per batch (``max_batch_updates=2``, ``ogpoe_k2``: a bounded cost per batch, an
addition), OGPoE with one hyperparameter set shared by its experts (``mode="shared"``: an SGPR
fitted to a uniform reservoir of the stream, inducing inputs chosen by variance; an addition)
at lambda = 3.5 (``ogpoe_shared``) and at lambda = 5 (``ogpoe_shared_l5``: fewer, larger
experts; lambda chosen on this stream's seeds 0-3), the lambda-5 shared mode with the reservoir's
SGPR posterior fused as one more expert (``ogpoe_shared_global``) and the same with an affine
least-squares prior mean for that expert (``ogpoe_shared_global_linear``: the torques are
linear in the joint accelerations, which the 1.3x faster test trajectory takes beyond the
trained range), the same with three starts per shared refit on a 1,500-sample reservoir refitted
whenever the samples seen grow by 1.41 (``ogpoe_shared_refits``: ``shared_starts=3,
reservoir_size=1500, shared_refit_growth=1.41``; the hyperparameters are what limits the shared
mode on the hardest streams, and these refits see more of the stream and keep the best of three
fits), OGPoE with the library's defaults (``ogpoe_defaults``: M = 50, lambda = 3.5,
``mode="shared"`` with the linear-mean global expert and rBCM fusion; the other shared rows
fuse by GPoE), an offline SGPR (M = 50) fitted on the
whole training stream at once, and an exact GP on a random subset of it. Inputs and target are
standardised with the training stream's statistics; the score is the normalised MSE (MSE over
the test target's variance). Also reported: the number of experts, the median and
99th-percentile ``partial_fit`` latency and the single-query prediction rate.

The same protocol runs on the project's concentric tube robot (``ConcentricTubeRobot.reference()``,
the Cosserat model): a multi-sine trajectory of its three translations and rotations about a
home configuration, the tip position (3-D, mm, 0.3 mm tracker noise per axis) learned from the
joints, tested on phase-shifted, 1.3x faster (a different path through joint space) and
shifted-posture joint trajectories (metrics ``*_ctr_*``). OGPoE with the CTR learning
experiments' settings (M = 25, lambda = 3.75 in their units: beta in mm, alpha in rad) and, in
``mode="shared"``, on inputs standardised with the training stream's statistics as on the arm
(``input_scale``: lambda 3.75 there is in standard deviations; with the units of the published
settings the 6-D stream was cut into 11-14 local experts and the shared mode's nMSE was 11-24
times the SGPR's) with its lengthscales bounded by 8 lambda instead of the source's 2 lambda (the
map is smooth over the whole joint range; chosen on stream seeds 0-3, held on seeds 4-7), and
the library's defaults on the same standardised inputs (``ogpoe_defaults``: M = 50, the bound
2 lambda, the linear-mean global expert).

The reference numbers are this project's, not published ones (the method's source reports none
for this setting); the claim checked is the goal for OGPoE's defaults: an nMSE within 1.5 times
the offline SGPR's on these streams.
"""

from __future__ import annotations

import time

import numpy as np

from continuumkit.experiments.registry import Progress, register
from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.learning import SGPR, FitOptions, OGPoE, SharedOptions, SquaredExponential
from continuumkit.learning.ctr_stream import LAMBDA as CTR_LAMBDA
from continuumkit.learning.ctr_stream import NUM_INDUCING as CTR_M
from continuumkit.result import Result
from continuumkit.sim.arm import MULTISINE_FREQS, MULTISINE_RATE_HZ, multisine_stream

_M, _LAMBDA, _BATCH = 50, 3.5, 100
_LAMBDA_SHARED = 5.0
_SGPR_RESTARTS = 2  # refits of the offline reference from other initial inducing inputs
_TESTS = ("phase", "frequency", "region")
_GLOBAL_LINEAR = {"global_expert": True, "global_mean": "linear"}  # SharedOptions
# the shared refits of ogpoe_shared_refits: more starts, a larger sample, more of the stream
_REFITS = {"starts": 3, "reservoir_size": 1500, "refit_growth": 1.41}
_METHODS = (
    "ogpoe",
    "ogpoe_nearest8",
    "ogpoe_k2",
    "ogpoe_shared",
    "ogpoe_shared_l5",
    "ogpoe_shared_global",
    "ogpoe_shared_global_linear",
    "ogpoe_shared_refits",
    "ogpoe_defaults",
    "offline_sgpr",
    "exact_gp_subset",
)


def _nmse(pred, y):
    """Normalised MSE, averaged over the outputs (each MSE over its target's variance)."""
    return float(np.mean(np.mean((pred - y) ** 2, axis=0) / np.var(y, axis=0)))


def _record(metrics, prefix, test, scores):
    """Store one test trajectory's scores as metrics; its table row."""
    for method, v in scores.items():
        metrics[f"{prefix}{method}_{test}"] = v
    return {"test trajectory": test, **{f"nMSE {k}": v for k, v in scores.items()}}


def _means(metrics, prefix, methods):
    for method in methods:
        metrics[f"{prefix}{method}_mean"] = float(
            np.mean([metrics[f"{prefix}{method}_{t}"] for t in _TESTS])
        )


def _stream(model, Xs, ys, progress=None):
    """Feed the stream in time order; the steady-state ``partial_fit`` latencies (s)."""
    latencies = []
    n = len(Xs)
    for start in range(0, n, _BATCH):
        t0 = time.perf_counter()
        model.partial_fit(Xs[start : start + _BATCH], ys[start : start + _BATCH])
        latencies.append(time.perf_counter() - t0)
        if progress is not None:
            progress(start / n)
    return np.array(latencies[2:] or latencies)  # the first batches compile


def _exact_gp(X, y, Xs_list):
    """An exact GP with SE-ARD hyperparameters from an SGPR fit on the same points."""
    sg = SGPR(num_inducing=min(100, len(X)), max_iter=200).fit(X, y)
    st = sg.state_
    k = SquaredExponential(st.lengthscale, st.variance)
    K = k(X) + st.noise_variance * np.eye(len(X))
    L = np.linalg.cholesky(K)
    alpha = np.linalg.solve(L.T, np.linalg.solve(L, y))
    return [k(Xs, X) @ alpha for Xs in Xs_list]


# -- the CTR stream ---------------------------------------------------------------------------

_CTR_RATE_HZ = 20.0
_CTR_FREQS = np.array([0.07, 0.11, 0.19])  # Hz: a quick stream (75 s) spans 5-14 periods
_CTR_NOISE_MM = 0.3  # the CTR learning experiments' tracker, in the models' unit
# the shared lengthscales' bound in lambdas on this stream: its tip map is smooth over the joint
# range (an offline SGPR's lengthscales are 10-170 standard deviations), and the source's 2
# lambda caps them at 7.5; 8 was chosen on seeds 0-3 (quick nMSE ratio 4.5 -> 1.27 on average)
# and held on seeds 4-7 (4.26 -> 1.19)
_CTR_SHARED_BOUND = 8.0


def ctr_multisine_joints(n, seed, freq_scale=1.0, posture_shift=0.0, phase_shift=0.0, t0=0.0):
    """Betas (n, 3) [m] and alphas (n, 3) [rad] of a smooth multi-sine joint trajectory about
    the CTR home configuration (translations +-6 mm, rotations +-1.2 rad, which keep the tubes'
    ordering); ``posture_shift`` moves the centre by 3 mm and 0.3 rad per unit."""
    rng = np.random.default_rng([seed, 7])
    t = t0 + np.arange(n) / _CTR_RATE_HZ
    phases = rng.uniform(0, 2 * np.pi, (len(_CTR_FREQS), 6)) + phase_shift
    w = 2 * np.pi * _CTR_FREQS * freq_scale
    wave = np.sin(w[:, None, None] * t[None, :, None] + phases[:, None, :]).sum(0)  # (n, 6)
    wave /= len(_CTR_FREQS)
    betas = (
        np.array(ConcentricTubeRobot.REFERENCE_HOME_BETA)
        + 3e-3 * posture_shift
        + 6e-3 * wave[:, :3]
    )
    alphas = 0.3 * posture_shift + 1.2 * wave[:, 3:]
    return betas, alphas


def _ctr_stream(robot, n, seed, noise_seed, **kw):
    """Features (beta in mm, alpha in rad) and measured tips [mm] along a joint trajectory."""
    betas, alphas = ctr_multisine_joints(n, seed, **kw)
    tips = 1e3 * robot.tip_positions(betas, alphas)
    rng = np.random.default_rng([seed, noise_seed])
    return np.hstack([1e3 * betas, alphas]), tips + _CTR_NOISE_MM * rng.standard_normal(tips.shape)


def _ctr_part(n_train, n_test, n_subset, seed, progress):
    """The CTR stream's metrics and table rows."""
    robot = ConcentricTubeRobot.reference()
    X, Y = _ctr_stream(robot, n_train, seed, 1)
    t_end = n_train / _CTR_RATE_HZ
    tests = {
        "phase": _ctr_stream(robot, n_test, seed, 2, phase_shift=0.5, t0=t_end),
        "frequency": _ctr_stream(robot, n_test, seed, 3, freq_scale=1.3, t0=t_end),
        "region": _ctr_stream(robot, n_test, seed, 4, posture_shift=1.0, t0=t_end),
    }
    # the training stream's statistics: the batch references and the shared mode learn inputs
    # and outputs standardised with them, as on the arm's stream
    mx, sx = X.mean(0), X.std(0)
    my, sy = Y.mean(0), Y.std(0)
    models = {
        # the CTR learning experiments' settings: lambda in beta-mm and alpha-rad units
        "ogpoe": OGPoE(
            num_inducing=CTR_M,
            cluster_size=CTR_LAMBDA,
            standardize="outputs",
            seed=seed,
            mode="published",
        ),
        **{
            k: OGPoE(
                num_inducing=CTR_M,
                cluster_size=CTR_LAMBDA,
                input_scale=(mx, sx),
                mode="shared",
                fitting=FitOptions(lengthscale_bound=_CTR_SHARED_BOUND),
                seed=seed,
                shared=SharedOptions(global_expert=g, global_mean="zero"),
                aggregation="gpoe",  # as measured when added (the defaults fuse by rBCM)
            )
            for k, g in (("ogpoe_shared", False), ("ogpoe_shared_global", True))
        },
        # the library's defaults given the stream's input scale (M = 50, bound 2 lambda)
        "ogpoe_defaults": OGPoE(input_scale=(mx, sx), seed=seed),
    }
    steady = {}
    n = len(models)
    for i, (k, m) in enumerate(models.items()):
        steady[k] = _stream(m, X, Y, lambda f, i=i: progress(i + f, n, f"CTR stream {i + 1} / {n}"))
    Xs, Ys = (X - mx) / sx, (Y - my) / sy
    sgpr = SGPR(num_inducing=CTR_M, max_iter=200, seed=seed).fit(Xs, Ys)
    idx = np.random.default_rng(seed).choice(n_train, min(n_subset, n_train), replace=False)
    exact = _exact_gp(Xs[idx], Ys[idx], [(tests[k][0] - mx) / sx for k in _TESTS])
    metrics, rows = {}, []
    methods = (*models, "offline_sgpr", "exact_gp_subset")
    for i, name in enumerate(_TESTS):
        Xt, Yt = tests[name]
        scores = {k: _nmse(m.predict(Xt), Yt) for k, m in models.items()}
        scores["offline_sgpr"] = _nmse(sgpr.predict((Xt - mx) / sx) * sy + my, Yt)
        scores["exact_gp_subset"] = _nmse(exact[i] * sy + my, Yt)
        rows.append(_record(metrics, "nmse_ctr_", name, scores))
    _means(metrics, "nmse_ctr_", methods)
    for k, m in models.items():
        metrics[f"n_experts_ctr_{k}"] = float(m.n_experts)
        metrics[f"partial_fit_ctr_{k}_median_s"] = float(np.median(steady[k]))
        metrics[f"nmse_ratio_ctr_{k}_to_sgpr"] = (
            metrics[f"nmse_ctr_{k}_mean"] / metrics["nmse_ctr_offline_sgpr_mean"]
        )
    return metrics, rows


@register("ogpoe-trajectories")
def run(quick: bool, seed: int, progress: Progress) -> Result:
    n_train = 1500 if quick else 6000
    n_test = 500 if quick else 2000
    n_subset = 500 if quick else 1500
    X, y = multisine_stream(n_train, seed)
    # test trajectories start where the training one ended (no shared time samples)
    t_end = n_train / MULTISINE_RATE_HZ
    tests = {
        "phase": multisine_stream(n_test, seed, phase_shift=0.5, t0=t_end),
        "frequency": multisine_stream(n_test, seed, freq_scale=1.3, t0=t_end),
        "region": multisine_stream(n_test, seed, posture_shift=0.3, t0=t_end),
    }
    mx, sx = X.mean(0), X.std(0)
    sx = np.where(sx > 0, sx, 1.0)
    my, sy = y.mean(), y.std()
    Xs = (X - mx) / sx
    ys = (y - my) / sy
    test_s = {k: ((Xt - mx) / sx, (yt - my) / sy) for k, (Xt, yt) in tests.items()}

    progress(0, 5, "OGPoE stream")
    model = OGPoE(
        num_inducing=_M, cluster_size=_LAMBDA, standardize=False, seed=seed, mode="published"
    )
    steady = _stream(
        model, Xs, ys, lambda f: progress(f, 5, f"OGPoE stream, {model.n_experts} experts")
    )
    # the same stream with at most 2 expert updates per batch (an addition: a bounded cost)
    bounded = OGPoE(
        num_inducing=_M,
        cluster_size=_LAMBDA,
        standardize=False,
        seed=seed,
        fitting=FitOptions(max_batch_updates=2),
        mode="published",
    )
    steady_k2 = _stream(bounded, Xs, ys)
    # one hyperparameter set for all experts (an addition), at lambda 3.5 and 5, and at 5 with
    # the reservoir's SGPR posterior fused as one more expert, with and without an affine prior
    # mean for it, and that with more thorough refits (additions)
    options = {
        "ogpoe_shared": (_LAMBDA, {"global_expert": False}),
        "ogpoe_shared_l5": (_LAMBDA_SHARED, {"global_expert": False}),
        "ogpoe_shared_global": (_LAMBDA_SHARED, {"global_expert": True, "global_mean": "zero"}),
        "ogpoe_shared_global_linear": (_LAMBDA_SHARED, _GLOBAL_LINEAR),
        "ogpoe_shared_refits": (_LAMBDA_SHARED, {**_GLOBAL_LINEAR, **_REFITS}),
    }
    shared = {
        k: OGPoE(
            num_inducing=_M,
            cluster_size=lam,
            standardize=False,
            seed=seed,
            mode="shared",
            aggregation="gpoe",  # as measured when added (the defaults fuse by rBCM)
            shared=SharedOptions(**kw),
        )
        for k, (lam, kw) in options.items()
    }
    # the library's defaults (mode="shared", lambda 3.5, the linear-mean global expert); the
    # inputs are already standardised with the whole stream's statistics
    shared["ogpoe_defaults"] = OGPoE(standardize=False, seed=seed)
    steady_shared = {k: _stream(m, Xs, ys) for k, m in shared.items()}

    progress(1, 5, "offline SGPR")
    sgpr = SGPR(num_inducing=_M, max_iter=200, seed=seed).fit(Xs, ys)
    # the reference's own spread: the same fit from other random initial inducing inputs (21
    # ARD lengthscales on one trajectory's correlated inputs have several optima that fit the
    # training trajectory alike and extrapolate differently)
    restarts = [
        SGPR(num_inducing=_M, max_iter=200, seed=seed + 1000 * (k + 1)).fit(Xs, ys)
        for k in range(_SGPR_RESTARTS)
    ]
    progress(2, 5, "exact GP on a subset")
    idx = np.random.default_rng(seed).choice(n_train, min(n_subset, n_train), replace=False)
    exact = _exact_gp(Xs[idx], ys[idx], [test_s[k][0] for k in _TESTS])

    progress(3, 5, "scores")
    metrics, rows = {}, []
    for i, name in enumerate(_TESTS):
        Xt, yt = test_s[name]
        scores = {
            "ogpoe": _nmse(model.predict(Xt), yt),
            "ogpoe_nearest8": _nmse(model.predict(Xt, nearest=8), yt),
            "ogpoe_k2": _nmse(bounded.predict(Xt), yt),
            **{k: _nmse(m.predict(Xt), yt) for k, m in shared.items()},
            "offline_sgpr": _nmse(sgpr.predict(Xt), yt),
            "exact_gp_subset": _nmse(exact[i], yt),
        }
        rows.append(_record(metrics, "nmse_", name, scores))
        for k, r in enumerate(restarts):
            metrics[f"nmse_offline_sgpr_restart{k + 1}_{name}"] = _nmse(r.predict(Xt), yt)
    _means(metrics, "nmse_", _METHODS)
    restart_means = [
        float(np.mean([metrics[f"nmse_offline_sgpr_restart{k + 1}_{t}"] for t in _TESTS]))
        for k in range(_SGPR_RESTARTS)
    ]
    reference = metrics["nmse_offline_sgpr_mean"]
    metrics["sgpr_restart_ratio_min"] = min(restart_means) / reference
    metrics["sgpr_restart_ratio_max"] = max(restart_means) / reference
    q = test_s["phase"][0][:1]
    model.predict(q)
    t0 = time.perf_counter()
    for _ in range(50):
        model.predict(q)
    rate = 50 / (time.perf_counter() - t0)
    metrics.update(
        n_experts=float(model.n_experts),
        partial_fit_median_s=float(np.median(steady)),
        partial_fit_p99_s=float(np.percentile(steady, 99)),
        partial_fit_k2_median_s=float(np.median(steady_k2)),
        partial_fit_k2_p99_s=float(np.percentile(steady_k2, 99)),
        prediction_rate_hz=float(rate),
        nmse_ratio_ogpoe_to_sgpr=metrics["nmse_ogpoe_mean"] / reference,
    )
    for k, m in shared.items():
        name = k.removeprefix("ogpoe_")
        metrics[f"n_experts_{name}"] = float(m.n_experts)
        metrics[f"partial_fit_{name}_median_s"] = float(np.median(steady_shared[k]))
        metrics[f"partial_fit_{name}_p99_s"] = float(np.percentile(steady_shared[k], 99))
        metrics[f"nmse_ratio_{k}_to_sgpr"] = metrics[f"nmse_{k}_mean"] / reference
    ctr_metrics, ctr_rows = _ctr_part(
        n_train, n_test, n_subset, seed, lambda f, k, msg: progress(4 + f / k, 5, msg)
    )
    metrics.update(ctr_metrics)
    progress(5, 5, "done")
    return Result(
        name="ogpoe-trajectories",
        metrics=metrics,
        tables={
            "normalised MSE on trajectories off the training one": rows,
            "CTR tip: normalised MSE on joint trajectories off the training one": ctr_rows,
        },
        notes=(
            f"Simulated 7-DoF arm, joint-1 torque; training: one multi-sine trajectory of "
            f"{n_train} samples at {MULTISINE_RATE_HZ:.0f} Hz (frequencies "
            f"{MULTISINE_FREQS.tolist()} Hz) in "
            f"batches of {_BATCH}, time order; tests: {n_test} samples each. OGPoE M = {_M}, "
            f"lambda = {_LAMBDA} (published settings), GPoE over all experts; offline SGPR "
            f"M = {_M} on all {n_train} training samples; exact GP on {len(idx)} random "
            "training samples (hyperparameters from an SGPR on them); ogpoe_k2: the same OGPoE "
            "with at most 2 expert updates per batch (max_batch_updates=2; samples of the "
            "other touched experts wait for their next update); ogpoe_shared / ogpoe_shared_l5: "
            f"mode='shared' at lambda = {_LAMBDA} / {_LAMBDA_SHARED} (one hyperparameter set, "
            "fitted by SGPR to a 500-sample uniform reservoir of the stream at the first batch "
            "and whenever the samples seen have doubled; inducing inputs swapped in by variance; "
            "lambda 5 was chosen on this stream's seeds 0-3); ogpoe_shared_global: the lambda-5 "
            "shared mode with global_expert=True (the SGPR posterior on that reservoir, "
            "lengthscales uncapped, fused by GPoE as one more expert); ogpoe_shared_global_linear: "
            "the same with global_mean='linear' (an affine least-squares map of the reservoir as "
            "the global expert's prior mean, its posterior on the residual); "
            "ogpoe_shared_refits: the same with shared_starts=3, reservoir_size=1500, "
            "shared_refit_growth=1.41 (each refit keeps the best collapsed bound of three fits "
            "on up to 1,500 reservoir samples, refitted whenever the samples seen grow by 1.41 "
            "instead of doubling); ogpoe_defaults: OGPoE with the library's defaults (M = 50, "
            "lambda = 3.5, mode='shared' with the linear-mean global expert, fused by rBCM; the "
            "other shared rows fuse by GPoE, as when they were added). "
            "The reference's own spread: "
            f"the offline SGPR fitted again from {_SGPR_RESTARTS} other random initial inducing "
            "inputs reaches "
            f"{metrics['sgpr_restart_ratio_min']:.2f}-{metrics['sgpr_restart_ratio_max']:.2f} "
            "times the reference's mean nMSE (sgpr_restart_ratio_min/max): the 21 ARD "
            "lengthscales have several optima that fit the training trajectory alike and "
            "extrapolate differently, so a ratio to one fit carries that spread. Latencies "
            "after the first two batches (compilation). CTR stream: tip [mm] from the joints "
            f"at {_CTR_RATE_HZ:.0f} Hz, {n_train} training samples; OGPoE M = {CTR_M}, lambda = "
            f"{CTR_LAMBDA} in beta-mm and alpha-rad units (the CTR learning experiments' "
            "settings); ogpoe_shared: mode='shared' on inputs standardised with the training "
            f"stream's statistics, lengthscales bounded by {_CTR_SHARED_BOUND:g} lambda (the "
            "tip map is smooth over the joint range); ogpoe_shared_global: the same with "
            "global_expert=True (both fused by GPoE); ogpoe_defaults: the library's defaults "
            "(M = 50, lambda 3.5, lengthscales bounded by 2 lambda, the linear-mean global "
            "expert, rBCM fusion) on inputs "
            "standardised with the training stream's statistics (input_scale)."
        ),
        params={"n_train": n_train, "n_test": n_test, "n_subset": len(idx)},
    )
