"""cable-step: open-loop steps, dynamic vs kineto-static prediction of the tip (Figs. 4.6-4.7).

6 N on each cable in turn, 4 s each, with 4 s of zero at both ends (20 s), applied to the
pseudo-rigid-body truth plant ([`continuumkit.sim.cable_robot`][continuumkit.sim.cable_robot]). The
dynamic model (Eq. 4.13, Table 4.1 parameters, viscous friction) is simulated with the same pulls;
the kineto-static model maps each pull to a configuration instantly. Both predicted tips are
compared with the EM tracker's 30 Hz samples: mean tip error (mm and % of the 295 mm length) and the
time lead that best aligns the prediction with the measurement (positive: the prediction is early).

The truth differs from the model by construction, not by tuning: its cables run in straight
chords between 10 disks (a larger moment arm in a bent joint than the arc's rho), it has Coulomb
friction growing with tension, and its sensors are quantised and noisy.
"""

from __future__ import annotations

import numpy as np

from continuumkit.dynamics import CableDrivenModel, CableRobotParameters
from continuumkit.experiments.registry import Progress, register
from continuumkit.result import Result
from continuumkit.sim.cable_robot import CONTROL_RATE, CableRobotPlant, step_pulls

_SOURCE = "dissertation Sec. 4.5 (Figs. 4.6-4.7)"


def time_lead(
    t_measured, measured, t_predicted, predicted, max_shift: float = 0.5, resolution=1e-3
):
    """Time shift L [s] minimising sum |m(t_k) - p(t_k - L)|^2 (cross-correlation alignment).

    L > 0: the prediction is *early* (leads); L < 0: it lags. The prediction is linearly
    interpolated; only measured samples whose shifted time stays inside the prediction count.
    """
    shifts = np.arange(-max_shift, max_shift + resolution / 2, resolution)
    lo, hi = t_predicted[0] + max_shift, t_predicted[-1] - max_shift
    keep = (t_measured >= lo) & (t_measured <= hi)
    tm, m = t_measured[keep], measured[keep]
    cost = []
    for L in shifts:
        p = np.stack(
            [np.interp(tm - L, t_predicted, predicted[:, j]) for j in range(m.shape[1])], -1
        )
        cost.append(np.sum((m - p) ** 2))
    return float(shifts[int(np.argmin(cost))])


def _figures(t, tracker_t, tracker, dyn_tip, ks_tip, err_dyn, err_ks):
    from continuumkit import plotting as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(tracker_t, 1e3 * tracker[:, j], ".", ms=2.5, color="k", label="truth (EM tracker)")
        ax.plot(t, 1e3 * dyn_tip[:, j], color="tab:blue", label="dynamic model")
        ax.plot(t, 1e3 * ks_tip[:, j], "--", color="tab:orange", label="kineto-static model")
        ax.set_ylabel(f"tip {'xyz'[j]} [mm]")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("Open-loop 6 N steps on each cable (like Fig. 4.6)")
    fig.tight_layout()

    fig2, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(tracker_t, 1e3 * err_dyn, color="tab:blue", label="dynamic")
    ax.plot(tracker_t, 1e3 * err_ks, color="tab:orange", label="kineto-static")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tip error [mm]")
    ax.legend()
    ax.set_title("Tip prediction error (like Fig. 4.7)")
    fig2.tight_layout()
    return {"step_response": fig, "step_error": fig2}


@register("cable-step")
def run(quick: bool, seed: int, progress: Progress) -> Result:
    params = CableRobotParameters()
    model = CableDrivenModel(params)
    plant = CableRobotPlant(params)
    hold, rest = (1.5, 1.0) if quick else (4.0, 4.0)
    pulls = step_pulls(6.0, hold, rest)
    progress(0, 3, "truth plant")
    truth = plant.simulate(pulls, seed=seed)
    progress(1, 3, "dynamic model")
    dyn = model.simulate(pulls, dt=plant.dt, initial_state=model.equilibrium())
    progress(2, 3, "kineto-static model")
    ks_tip = model.tip_position(model.kineto_static(np.vstack([pulls, pulls[-1:]])))
    t = truth.time
    tt, meas = truth.tracker_time, truth.tracker_position
    idx = np.searchsorted(t, tt)
    err_dyn = np.linalg.norm(dyn.tip_position[idx] - meas, axis=-1)
    err_ks = np.linalg.norm(ks_tip[idx] - meas, axis=-1)
    h = params.length
    lead_dyn = time_lead(tt, meas, t, dyn.tip_position)
    lead_ks = time_lead(tt, meas, t, ks_tip)
    progress(3, 3, "done")
    metrics = {
        "dynamic_mean_error_mm": 1e3 * err_dyn.mean(),
        "kinetostatic_mean_error_mm": 1e3 * err_ks.mean(),
        "dynamic_mean_error_percent": 100 * err_dyn.mean() / h,
        "kinetostatic_mean_error_percent": 100 * err_ks.mean() / h,
        "dynamic_lead_s": lead_dyn,
        "kinetostatic_lead_s": lead_ks,
        "dynamic_max_error_mm": 1e3 * err_dyn.max(),
        "kinetostatic_max_error_mm": 1e3 * err_ks.max(),
        "true_settled_bend_rad": float(
            np.linalg.norm(truth.x[int(rest * CONTROL_RATE) + int(hold * CONTROL_RATE) - 1])
        ),
        "model_settled_bend_rad": float(np.linalg.norm(model.kineto_static([6.0, 0.0, 0.0]))),
    }
    published = {
        "dynamic_mean_error_mm": 13.98,
        "kinetostatic_mean_error_mm": 14.70,
        "dynamic_mean_error_percent": 4.74,
        "kinetostatic_mean_error_percent": 4.98,
        "dynamic_lead_s": -0.04,
        "kinetostatic_lead_s": 0.17,
    }
    notes = (
        "Truth: 10-link pseudo-rigid-body plant (cables in straight chords between disks, "
        "Coulomb friction 0.15 N + 5 % of tension per motor, 14-bit encoders, EM tracker 30 Hz "
        "0.7 mm RMS). Models: Table 4.1 parameters, viscous friction. Under the same 6 N pull "
        f"the truth settles at {metrics['true_settled_bend_rad']:.3f} rad of bending, the model at "
        f"{metrics['model_settled_bend_rad']:.3f} rad: the chord routing's larger moment arm, a "
        "mismatch neither model can see. Lead: shift that best aligns prediction and measurement "
        "(least squares over the tracker samples, 1 ms grid); positive = prediction early."
    )
    figures = _figures(t, tt, meas, dyn.tip_position, ks_tip, err_dyn, err_ks)
    return Result(
        name="cable-step",
        metrics=metrics,
        published=published,
        sources=dict.fromkeys(published, _SOURCE),
        matched=frozenset({"dynamic_lead_s", "kinetostatic_lead_s"}),
        tolerances={"dynamic_lead_s": 1.0, "kinetostatic_lead_s": 0.5},
        figures=figures,
        notes=notes,
        seed=seed,
        quick=quick,
        params={"hold_s": hold, "rest_s": rest, "pull_N": 6.0},
    )
