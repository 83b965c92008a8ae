"""``ogpoe-ctr-free`` and ``ogpoe-ctr-obstacle``: online learning of concentric-tube-robot tip
positions from joint values (chapter 3, experiment 3; Figs. 3.6-3.7).

Truth ([`continuumkit.sim.ctr`][continuumkit.sim.ctr]): the reference robot with straighter tubes
    (precurvatures
x 0.91, 0.94, 0.95: clearance between the tubes), joint offsets (alpha_2 +3.4 deg, alpha_3
-3.4 deg, beta_3 +2 mm) and a tracker with 0.3 mm noise per axis. The mismatch was chosen once so
that the analytic model's error is of the published size (about 5 mm); it is not tuned per seed.

Protocol: 50 samples uniformly within +-2.5 mm / +-5 deg of home initialise two OGPoE models
(M = 25, lambda = 3.75 on inputs in mm (beta) and rad (alpha); tips in mm): *learned* (GP on the
tip position, outputs standardised from the initialisation) and *hybrid* (the nominal Cosserat
model as mean function, GP on the residual in mm, not standardised: the initialisation's residual
spread is little more than the tracker noise, and standardising by it made the wall's ~10 mm
deflection a ~30 sd outlier that the online bound explained as noise, with noise variances of
3-29 standardised units where the tracker's is ~0.1 mm^2). Then an
open-loop joint trajectory of 600 points is traversed twice. At each point the three models
predict the tip *before* the sample is learned; the measured tips are then queued, six at a
time (the published update's worth at 20 Hz), to the
background [`OnlineLearner`][continuumkit.learning.OnlineLearner] of each model, which trains while
the loop goes on at a 20 Hz tracker rate (predictions come from the last complete model, as on the
real system), so the batch sizes and the exact numbers depend on the machine's speed. Errors
are against the tracker reading (what the published experiment could measure) and, in a second
table, against the true tip. A third table is the deterministic twin: the same samples replayed
with each model updated in the loop every 6 samples (the published 0.3 s update at 20 Hz), no
threads and no clock, so its numbers depend only on the seed.

With the obstacle, a rigid plane meets the tip during the first pass (the tip is deflected onto
it by the contact force, solved with the tip-force model) and is removed for the second pass.
"""

from __future__ import annotations

import time

import numpy as np

from continuumkit.experiments.registry import Progress, register
from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.learning import OnlineLearner
from continuumkit.learning.ctr_stream import (
    LAMBDA,
    MM,
    NUM_INDUCING,
    SYNC_EVERY,
    CachedModel,
    features,
    initial_models,
    solve_path,
    synchronous,
)
from continuumkit.loop import WallClock, run_loop
from continuumkit.result import Result
from continuumkit.sim.ctr import (
    ALPHA_OFFSET,
    BETA_OFFSET,
    CURVATURE_SCALE,
    TRACKER_NOISE,
    CTRPlant,
    CTRWorld,
    PlaneObstacle,
    free_stream,
    init_samples,
    learning_trajectory,
    mismatched_robot,
)

#: the sample stream of ``ogpoe-ctr-free`` (its former name here; now `sim.ctr.free_stream`)
simulate_free_stream = free_stream

# the wall sits at this quantile of the free tip's x along the path: a design constant, set once
# so that the analytic model's largest pass-1 error (mismatch plus deflection) is of the published
# size (13.0 mm from the true tip on the full path, against the published 13.42; quantiles
# 0.87 / 0.88 / 0.885 / 0.895 / 0.9 gave 16.6 / 14.9 / 13.9 / 12.4 / 11.4 mm)
_WALL_QUANTILE = 0.89
_QUICK_POINTS = 200  # trajectory points of a quick run (the full run: 600, as published)
_MAX_BATCH = 64  # at most this many queued samples per background update
_SAMPLE_PERIOD_S = 0.05  # the loop runs at a 20 Hz tracker rate (wall clock)
# forgetting factor of the extra twin (an addition to the source, which never forgets): chosen on
# seed 0 from {1, 0.7, 0.5}; twin errors vs tracker, mm, for gamma = 1 / 0.7 / 0.5: free hybrid
# 0.51 / 0.54 / 0.56 and learned 2.04 / 0.70 / 0.80; obstacle pass 2 (wall removed) hybrid
# 1.11 / 0.54 / 0.57 and learned 1.08 / 0.65 / 0.74. Seeds 1 and 2 were not looked at to choose.
_FORGETTING = 0.7
_SRC = "dissertation ch. 3, CTR online learning (Figs. 3.6-3.7)"
_PUBLISHED = {
    "free": {
        "analytic_error_mean_mm": 4.8,
        "learned_error_mean_mm": 0.79,
        "hybrid_error_mean_mm": 0.58,
    },
    "obstacle": {
        "analytic_error_mean_mm": 4.73,
        "learned_error_mean_mm": 0.75,
        "hybrid_error_mean_mm": 0.72,
        "analytic_error_max_mm": 13.42,
        "learned_error_max_mm": 4.67,
        "hybrid_error_max_mm": 5.00,
    },
}
_PUBLISHED_SD = {
    "free": {"analytic": 1.52, "learned": 0.48, "hybrid": 0.40},
    "obstacle": {"analytic": 2.23, "learned": 0.49, "hybrid": 0.84},
}


def _figures(meas, preds, errors, n_experts, obstacle_steps, n_init, title):
    from continuumkit import plotting as plt

    colors = {"analytic": "tab:red", "learned": "tab:blue", "hybrid": "tab:green"}
    fig1, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, (i, j), lab in zip(axes, ((0, 1), (0, 2)), ("x-y", "x-z"), strict=True):
        ax.plot(meas[:, i] * 1e3, meas[:, j] * 1e3, "k.", ms=2, label="measured")
        for k, p in preds.items():
            ax.plot(p[:, i] * 1e3, p[:, j] * 1e3, "-", lw=0.8, color=colors[k], label=k)
        ax.set_xlabel("xyz"[i] + " [mm]")
        ax.set_ylabel("xyz"[j] + " [mm]")
        ax.set_title(f"tip path, {lab} plane")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=8)
    fig1.suptitle(title + ": predicted (before learning each sample) vs measured tip")

    fig2, (ax1, ax2) = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    steps = np.arange(len(meas))
    for k, e in errors.items():
        style = dict(color=colors[k]) if k in colors else dict(color="tab:purple", ls="--")
        ax1.plot(steps, e, lw=0.8, label=k, **style)
    if obstacle_steps is not None and obstacle_steps.any():
        ax1.fill_between(
            steps,
            0,
            1,
            where=obstacle_steps,
            color="0.85",
            transform=ax1.get_xaxis_transform(),
            label="in contact",
        )
    ax1.set_ylabel("tip error [mm]")
    ax1.set_yscale("log")
    ax1.legend(fontsize=8, ncol=4)
    half = (len(meas)) // 2
    ax1.axvline(half, color="k", lw=0.8, ls=":")
    for k, n in n_experts.items():
        ax2.step(steps, n, where="post", color=colors[k], label=k)
    ax2.set_ylabel("experts")
    ax2.set_xlabel(f"trajectory sample (after {n_init} initialisation samples; pass 2 from {half})")
    ax2.legend(fontsize=8)
    fig2.suptitle(title + ": error and number of experts over time")
    return fig1, fig2


class _LearningLoop:
    """The online loop's policy: each tick predicts the tip for the next joints (analytic,
    learned, hybrid), commands them, and queues the tracker's measurements for both learners in
    groups of ``SYNC_EVERY``."""

    def __init__(self, joints, X_traj, analytic, L_learned, L_hybrid, steps, n_traj, progress):
        self.tb, self.ta = joints
        self.X, self.analytic, self.steps, self.n_traj = X_traj, analytic, steps, n_traj
        self.L = {"learned": L_learned, "hybrid": L_hybrid}
        self.progress = progress
        self.k = 0
        self.meas, self.true_tips = np.empty((steps, 3)), np.empty((steps, 3))
        self.preds = {k: np.empty((steps, 3)) for k in ("analytic", "learned", "hybrid")}
        self.contact = np.zeros(steps, dtype=bool)
        self.experts = {"learned": np.empty(steps, int), "hybrid": np.empty(steps, int)}
        self.predict_s = []

    def command(self):
        k = self.k
        if k >= self.steps:
            return None
        i = k % self.n_traj
        x = self.X[i : i + 1]
        self.preds["analytic"][k] = self.analytic[i]
        self.preds["learned"][k] = self.L["learned"].predict(x)[0] / MM
        t0 = time.perf_counter()
        self.preds["hybrid"][k] = self.L["hybrid"].predict(x)[0] / MM
        self.predict_s.append(time.perf_counter() - t0)
        return self.tb[i], self.ta[i]

    def observe(self, m):
        k = self.k
        self.meas[k], self.true_tips[k], self.contact[k] = (
            m["tip"],
            m.truth["tip"],
            m.truth["in_contact"],
        )
        for name, learner in self.L.items():
            self.experts[name][k] = learner.snapshot.n_experts
        # the learners get the samples in groups of SYNC_EVERY (the published update's worth)
        if (k + 1) % SYNC_EVERY == 0 or k + 1 == self.steps:
            start = k - k % SYNC_EVERY
            rows = np.arange(start, k + 1) % self.n_traj
            for learner in self.L.values():
                learner.submit(self.X[rows], MM * self.meas[start : k + 1])
        if k % 20 == 0:
            self.progress(2 + k / self.steps, 4, f"sample {k}/{self.steps}")
        self.k += 1


def _run(name, obstacle, quick, seed, progress):
    rng = np.random.default_rng(seed)
    nominal = ConcentricTubeRobot.reference()
    true = mismatched_robot(nominal, CURVATURE_SCALE)
    n_traj = _QUICK_POINTS if quick else 600
    tb, ta = learning_trajectory(n_traj)
    ib, ia = init_samples(50, rng)
    offsets = (BETA_OFFSET, ALPHA_OFFSET)

    progress(0, 4, "nominal model along the path")
    X_init, X_traj = features(ib, ia), features(tb, ta)
    analytic_init = solve_path(nominal, ib, ia)
    analytic_traj = solve_path(nominal, tb, ta)
    model_fn = CachedModel(
        nominal, np.concatenate([X_init, X_traj]), np.concatenate([analytic_init, analytic_traj])
    )

    plane = None
    if obstacle:
        # a wall normal to x that the free tip crosses on about an eighth of the path
        free = solve_path(true, tb, ta, offsets)
        wall_x = np.quantile(free[:, 0], _WALL_QUANTILE)
        plane = PlaneObstacle(point=[wall_x, 0.0, 0.0], normal=[-1, 0, 0])
    world = CTRWorld(true, BETA_OFFSET, ALPHA_OFFSET, TRACKER_NOISE, plane, seed=seed)

    progress(1, 4, "initialisation")
    init_meas = np.array([world.sample(b, a).measured for b, a in zip(ib, ia, strict=True)])
    learned, hybrid = initial_models(seed, model_fn, X_init, init_meas)
    # compile the update for every padded batch size once, before the clock runs (a real
    # system does this at start-up); both models share the compiled code
    warm = learned.snapshot()
    for n in (1, 9, 17, 33, 65):
        idx = np.arange(n) % len(X_init)
        warm.partial_fit(X_init[idx], MM * init_meas[idx])
    warm.predict(X_init[:1])

    progress(2, 4, "online loop")
    steps = 2 * n_traj
    plant = CTRPlant(world, 1.0 / _SAMPLE_PERIOD_S, obstacle_steps=n_traj if obstacle else 0)
    with (
        OnlineLearner(learned, max_merge=_MAX_BATCH) as L_learned,
        OnlineLearner(hybrid, max_merge=_MAX_BATCH) as L_hybrid,
    ):
        policy = _LearningLoop(
            (tb, ta), X_traj, analytic_traj, L_learned, L_hybrid, steps, n_traj, progress
        )
        # the tracker's rate on the wall clock: the learners train in the time that is left
        loop = run_loop(plant, policy, clock=WallClock())
        L_learned.wait()
        L_hybrid.wait()
    meas, true_tips, contact = policy.meas, policy.true_tips, policy.contact
    preds, experts, predict_s = policy.preds, policy.experts, policy.predict_s
    updates = np.asarray(L_learned.update_times + L_hybrid.update_times)
    batch_sizes = np.asarray(L_learned.batch_sizes + L_hybrid.batch_sizes)

    progress(3, 4, "deterministic twin")
    twin_learned, twin_hybrid = initial_models(seed, model_fn, X_init, init_meas)
    twin = synchronous({"learned": twin_learned, "hybrid": twin_hybrid}, X_traj, meas, n_traj)
    f_learned, f_hybrid = initial_models(seed, model_fn, X_init, init_meas, _FORGETTING)
    forget = synchronous({"learned": f_learned, "hybrid": f_hybrid}, X_traj, meas, n_traj)
    progress(3.5, 4, "tables and figures")
    err_meas = {k: 1e3 * np.linalg.norm(p - meas, axis=1) for k, p in preds.items()}
    err_true = {k: 1e3 * np.linalg.norm(p - true_tips, axis=1) for k, p in preds.items()}
    metrics, rows, rows_true = {}, [], []
    kind = "obstacle" if obstacle else "free"
    for k in ("analytic", "learned", "hybrid"):
        e = err_meas[k]
        metrics[f"{k}_error_mean_mm"] = float(e.mean())
        metrics[f"{k}_error_sd_mm"] = float(e.std())
        metrics[f"{k}_error_max_mm"] = float(e.max())
        for p, sl in (("1", slice(0, n_traj)), ("2", slice(n_traj, steps))):
            metrics[f"{k}_error_mean_pass{p}_mm"] = float(e[sl].mean())
        rows.append(
            {
                "model": k,
                "mean +- sd [mm]": f"{e.mean():.2f} +- {e.std():.2f}",
                "max [mm]": round(float(e.max()), 2),
                "pass 1 / pass 2 mean [mm]": f"{e[:n_traj].mean():.2f} / {e[n_traj:].mean():.2f}",
                "published mean +- sd [mm]": f"{_PUBLISHED[kind][f'{k}_error_mean_mm']} +- "
                f"{_PUBLISHED_SD[kind][k]}",
            }
        )
        et = err_true[k]
        rows_true.append(
            {
                "model": k,
                "mean +- sd [mm]": f"{et.mean():.2f} +- {et.std():.2f}",
                "max [mm]": round(float(et.max()), 2),
            }
        )
    rows_sync, rows_forget = [], []
    for prefix, run, table in (("sync", twin, rows_sync), ("forget", forget, rows_forget)):
        for k, p in run.items():
            e = 1e3 * np.linalg.norm(p - meas, axis=1)
            metrics[f"{prefix}_{k}_error_mean_mm"] = float(e.mean())
            metrics[f"{prefix}_{k}_error_sd_mm"] = float(e.std())
            metrics[f"{prefix}_{k}_error_max_mm"] = float(e.max())
            table.append(
                {
                    "model": k,
                    "mean +- sd [mm]": f"{e.mean():.2f} +- {e.std():.2f}",
                    "max [mm]": round(float(e.max()), 2),
                    "pass 1 / pass 2 mean [mm]": (
                        f"{e[:n_traj].mean():.2f} / {e[n_traj:].mean():.2f}"
                    ),
                }
            )
    err_fig = dict(err_meas)
    err_fig[f"hybrid, twin with forgetting {_FORGETTING}"] = 1e3 * np.linalg.norm(
        forget["hybrid"] - meas, axis=1
    )
    metrics["update_median_s"] = float(np.median(updates)) if updates.size else float("nan")
    metrics["update_batch_median"] = float(np.median(batch_sizes)) if batch_sizes.size else 0.0
    metrics["prediction_rate_hz"] = 1.0 / float(np.median(predict_s))
    metrics["experts_learned_final"] = float(experts["learned"][-1])
    metrics["experts_hybrid_final"] = float(experts["hybrid"][-1])
    metrics["contact_fraction_pass1"] = float(contact[:n_traj].mean())
    published = dict(_PUBLISHED[kind])
    published.update(update_median_s=0.3, prediction_rate_hz=106.0)
    sources = dict.fromkeys(published, _SRC)
    sources["update_median_s"] = "dissertation ch. 3 (0.3 s update)"
    sources["prediction_rate_hz"] = "dissertation ch. 3 (106 Hz prediction)"
    title = "CTR online learning, " + ("obstacle on pass 1" if obstacle else "free space")
    fig1, fig2 = _figures(meas, preds, err_fig, experts, contact if obstacle else None, 50, title)
    progress(4, 4, "done")
    return Result(
        name=name,
        metrics=metrics,
        published=published,
        sources=sources,
        higher_is_better=frozenset({"prediction_rate_hz"}),
        figures={"tip_paths": fig1, "error_and_experts": fig2},
        tables={
            "errors vs tracker": rows,
            "errors vs true tip": rows_true,
            f"deterministic twin (update every {SYNC_EVERY} samples), errors vs tracker": (
                rows_sync
            ),
            f"deterministic twin with forgetting {_FORGETTING} (not in the source), errors vs "
            "tracker": rows_forget,
        },
        notes=(
            f"{n_traj}-point trajectory traversed twice after 50 initialisation samples; "
            f"M = {NUM_INDUCING}, lambda = {LAMBDA}; truth: precurvatures x {CURVATURE_SCALE}, "
            f"alpha offsets {np.rad2deg(ALPHA_OFFSET).round(1).tolist()} deg, beta offsets "
            f"{(1e3 * BETA_OFFSET).tolist()} mm, tracker noise 0.3 mm per axis (its mean norm, "
            "0.48 mm, is a floor for any model scored against the tracker). The models learn "
            "tips in mm from a path that starts and ends at home; the learned model's outputs "
            "are standardised from the initialisation, the hybrid's residual is not (its spread "
            "there is about the tracker noise). Training runs in "
            f"background threads on groups of {SYNC_EVERY} samples (one-sample updates leave "
            "degenerate experts) while the loop predicts at 20 Hz, so the batch sizes (median "
            f"{metrics['update_batch_median']:.0f} samples) and the numbers depend on the "
            f"machine (the loop overran {loop.overruns} of its {loop.n_steps} ticks). The "
            "deterministic twin replays the same measured samples with an update "
            f"in the loop every {SYNC_EVERY} samples (0.3 s at 20 Hz, the published update "
            "time): the same numbers on any machine, for a given seed. The last table replays "
            f"them once more with forgetting = {_FORGETTING} (OGPoE's old data down-weighted "
            "at every expert update; an addition to the published method, which never forgets "
            "and so keeps predicting the wall after it is removed). "
            + (
                f"A wall normal to x meets the tip on {100 * contact[:n_traj].mean():.0f}% of "
                "the first pass and is removed for the second; it stands at the "
                f"{_WALL_QUANTILE:.2f} quantile of the free tip's x, a constant chosen so that "
                "the analytic model's largest error is of the published size (~13 mm)."
                if obstacle
                else ""
            )
        ),
        params={"n_traj": n_traj, "seed": seed, "lambda": LAMBDA, "M": NUM_INDUCING},
    )


@register("ogpoe-ctr-free")
def run_free(quick: bool, seed: int, progress: Progress) -> Result:
    return _run("ogpoe-ctr-free", False, quick, seed, progress)


@register("ogpoe-ctr-obstacle")
def run_obstacle(quick: bool, seed: int, progress: Progress) -> Result:
    return _run("ogpoe-ctr-obstacle", True, quick, seed, progress)
