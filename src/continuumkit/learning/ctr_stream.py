"""Online learning of a concentric tube robot's tip from a stream of joints and tracked tips: the
pipeline that the CTR learning experiments (``ogpoe-ctr-*``) run on simulated streams and that
[`continuumkit.playback`][continuumkit.playback] replays on a robot's recording.

Two [`OGPoE`][continuumkit.learning.OGPoE] models learn the tip from features (beta in mm, alpha
in rad): *learned* (a GP on the tip, outputs standardised) and *hybrid* (the nominal Cosserat
model as the mean function, a GP on its residual). Each sample is predicted before it is learned;
the models are updated every `SYNC_EVERY` samples (`synchronous`, no threads and no clock: the
same numbers on any machine). Tips are learned in mm (`MM`) and returned in m.
"""

from __future__ import annotations

import numpy as np

from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.learning.ogpoe import OGPoE

__all__ = [
    "LAMBDA",
    "MM",
    "NUM_INDUCING",
    "SYNC_EVERY",
    "CachedModel",
    "features",
    "initial_models",
    "learn_stream",
    "solve_path",
    "synchronous",
]

#: the CTR learning experiments' OGPoE settings (beta mm / alpha rad features)
LAMBDA, NUM_INDUCING = 3.75, 25
# the deterministic twin updates every 6 samples: 0.3 s (the published update time) at 20 Hz;
# the real-time loop hands the learners its samples in groups of the same size: an update now
# takes ~35 ms, so the learners would otherwise train on every single sample, and one-sample
# updates (hyperparameters and inducing inputs optimised on one point) leave degenerate experts
# (noise variance 1e5, or lengthscale 0.07 with noise 3e-4, in one seed's run) whose fused
# predictions jump by up to 235 mm, where 6-sample updates give the twin's 0.6-0.7 mm
SYNC_EVERY = 6
MM = 1e3  # the models learn tips in mm (the loop and the tables keep metres)


def features(betas, alphas):
    """Learning inputs: beta in mm and alpha in rad (the units lambda = 3.75 is a length in)."""
    return np.concatenate([1e3 * betas, alphas], axis=1)


def solve_path(robot, betas, alphas, offsets=(0.0, 0.0)):
    out, last = np.empty((len(betas), 3)), None
    for i in range(len(betas)):
        s = robot.solve(betas[i] + offsets[0], alphas[i] + offsets[1], initial_guess=last)
        if not s.converged:
            s = robot.solve(betas[i] + offsets[0], alphas[i] + offsets[1])
        out[i], last = s.tip_position, s
    return out


class CachedModel:
    """The nominal model as a mean function: tips of the joints it has already solved, in mm
    (the models' output unit) from tips in m."""

    def __init__(self, robot, X, tips):
        self.robot = robot
        self.cache = {self._key(x): t for x, t in zip(X, tips, strict=True)}

    @staticmethod
    def _key(x):
        return np.asarray(x, dtype=float).tobytes()

    def __call__(self, X):
        X = np.atleast_2d(np.asarray(X, dtype=float))
        out = np.empty((len(X), 3))
        for i, x in enumerate(X):
            tip = self.cache.get(self._key(x))
            if tip is None:
                tip = self.robot.solve(x[:3] * 1e-3, x[3:]).tip_position
                self.cache[self._key(x)] = tip
            out[i] = tip
        return MM * out


def initial_models(seed, model_fn, X_init, init_meas, forgetting=1.0):
    """The learned and hybrid OGPoE models after the initialisation samples (tips in m; the
    models learn mm, see `MM`)."""
    options = dict(
        num_inducing=NUM_INDUCING,
        cluster_size=LAMBDA,
        seed=seed,
        forgetting=forgetting,
        mode="published",
    )
    learned = OGPoE(**options, standardize="outputs")
    hybrid = OGPoE(**options, standardize=False, mean_function=model_fn)
    learned.partial_fit(X_init, MM * init_meas)
    hybrid.partial_fit(X_init, MM * init_meas)
    return learned, hybrid


def synchronous(models, X_traj, meas, n_traj, every=SYNC_EVERY):
    """The deterministic twin of the real-time loop: the same inputs and measured tips, each
    model predicting before it learns, updated in the loop with every ``every`` samples (no
    threads, no clock: the same numbers on any machine)."""
    steps = len(meas)
    preds = {k: np.empty((steps, 3)) for k in models}
    batch = []
    for k in range(steps):
        x = X_traj[k % n_traj : k % n_traj + 1]
        for key, model in models.items():
            preds[key][k] = model.predict(x)[0] / MM
        batch.append(k)
        if len(batch) == every or k == steps - 1:
            rows = np.asarray(batch)
            for model in models.values():
                model.partial_fit(X_traj[rows % n_traj], MM * meas[rows])
            batch = []
    return preds


def learn_stream(betas, alphas, measured, n_init: int, seed: int = 0, every: int = SYNC_EVERY):
    """The deterministic online learning of a recorded or simulated stream: learned and hybrid
    OGPoE (the experiment's settings) initialised on the first ``n_init`` samples, then each
    sample predicted before it is learned, with an update every ``every`` samples; the analytic
    model is the nominal reference robot. Returns the predictions (N - n_init, 3) [m] by model."""
    nominal = ConcentricTubeRobot.reference()
    X = features(np.asarray(betas), np.asarray(alphas))
    analytic = np.concatenate(
        [
            solve_path(nominal, betas[:n_init], alphas[:n_init]),
            solve_path(nominal, betas[n_init:], alphas[n_init:]),
        ]
    )
    # a joint configuration seen again (the second pass) keeps its first solve's tip, as in
    # the experiment (the two agree to ~1e-13 m, but the hybrid's optimiser is that sensitive)
    _, first = np.unique(X, axis=0, return_index=True)
    model_fn = CachedModel(nominal, X[first], analytic[first])
    learned, hybrid = initial_models(seed, model_fn, X[:n_init], measured[:n_init])
    X_s, meas_s = X[n_init:], np.asarray(measured[n_init:])
    preds = synchronous({"learned": learned, "hybrid": hybrid}, X_s, meas_s, len(X_s), every)
    return {"analytic": analytic[n_init:], **preds}
