"""cable-disturbance: rejecting an unknown tip payload from motor data only (Fig. 4.10).

A payload hangs at the tip of the truth plant (the robot hangs down, gravity along its base z).
For six targets spread over the workspace the robot follows a quintic from straight to the
target over 10 s and holds it for 10 s, under

* the quasi-static loop alone (Eqs. 4.28-4.29, PID on the motors): blind to the payload;
* the reference-input integral loop (Eq. 4.31) fed by the high-gain observer (Eq. 4.21) with the
  viscous friction model b q';
* the same with a GP friction model trained on open-loop data of the plant without payload.

The final tip error is the mean distance between the EM tracker's samples over the last second
and the target tip. The payload mass is chosen so that the uncompensated errors are of the
published size (stated in the notes); it is the same for every method and target.
"""

from __future__ import annotations

import numpy as np

from continuumkit.control import quintic
from continuumkit.dynamics import (
    CableDrivenModel,
    CableRobotParameters,
    GPFriction,
    HighGainObserver,
    QuasiStaticController,
    ReferenceIntegralController,
    tip_angles_from_position,
)
from continuumkit.experiments.registry import Progress, register
from continuumkit.result import Result
from continuumkit.sim.cable_robot import CONTROL_RATE, CableRobotPlant, closed_loop

_SOURCE = "dissertation Sec. 4.6 (Fig. 4.10, hardware)"
PAYLOAD_MASS = 0.05  # kg
#: six targets (theta_x, theta_y) [rad] spread over the workspace
TARGETS = np.array(
    [[0.25, 0.40], [-0.45, 0.15], [0.10, -0.35], [-0.30, -0.40], [0.15, 0.05], [0.45, -0.20]]
)
PUBLISHED_WITHOUT = (40.77, 45.51, 26.31, 65.56, 7.71, 25.58)
PUBLISHED_WITH = (9.08, 26.49, 11.84, 16.47, 4.94, 19.64)


def friction_training_data(
    plant: CableRobotPlant, model: CableDrivenModel, duration: float, seed: int
):
    """Open-loop run with random piecewise-constant pulls; friction samples at tracker times.

    f = u - Ks (q - l(x_measured)), u = -pull, x_measured from the EM tracker's tip (the arc
    through it), q and q' from the encoders.
    """
    rng = np.random.default_rng(seed)
    per = int(0.5 * CONTROL_RATE)
    n_blocks = int(np.ceil(duration * CONTROL_RATE / per))
    levels = rng.uniform(0.3, 8.0, (n_blocks, 3))
    pulls = np.repeat(levels, per, axis=0)
    rec = plant.simulate(pulls, seed=seed)
    idx = np.searchsorted(rec.time, rec.tracker_time)
    x_meas = tip_angles_from_position(rec.tracker_position)
    l_meas = model.cable_lengths(x_meas)
    q, qd, pull = rec.q_measured[idx], rec.q_dot_measured[idx], rec.pull[idx]
    f = -pull - model.params.cable_stiffness * (q - l_meas)
    return q, qd, pull, f


def _final_error(rec, model, target, window=1.0):
    keep = rec.tracker_time > rec.tracker_time[-1] - window
    tip = model.tip_position(target)
    return float(np.linalg.norm(rec.tracker_position[keep].mean(axis=0) - tip))


def _figure(runs, model, target, label):
    from continuumkit import plotting as plt

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    colors = {
        "uncompensated": "tab:red",
        "compensated (viscous)": "tab:blue",
        "compensated (GP)": "tab:green",
    }
    for j, ax in enumerate(axes):
        r0 = next(iter(runs.values()))
        ax.plot(r0.time, r0.x_target[:, j], "k--", lw=1, label="target x*")
        for name, r in runs.items():
            ax.plot(r.time, r.x[:, j], color=colors[name], label=f"{name}: measured")
            if name != "uncompensated":
                ax.plot(r.time, r.x_hat[:, j], ":", color=colors[name], label=f"{name}: estimated")
        ax.set_ylabel(f"theta_{'xy'[j]} [rad]")
    axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Payload rejection, target {label} (like Fig. 4.10)")
    fig.tight_layout()
    return fig


def _bar_figure(errors, published_without, published_with):
    from continuumkit import plotting as plt

    names = list(errors)
    k = len(next(iter(errors.values())))
    fig, ax = plt.subplots(figsize=(9, 3.8))
    w = 0.8 / (len(names) + 2)
    x = np.arange(k)
    for i, name in enumerate(names):
        ax.bar(x + i * w, errors[name], w, label=f"{name} (sim)")
    ax.bar(x + len(names) * w, published_without[:k], w, color="0.6", label="published without")
    ax.bar(x + (len(names) + 1) * w, published_with[:k], w, color="0.3", label="published with")
    ax.set_xticks(x + 0.4 - w / 2, [f"target {i + 1}" for i in range(k)])
    ax.set_ylabel("final tip error [mm]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


@register("cable-disturbance")
def run(quick: bool, seed: int, progress: Progress) -> Result:
    params = CableRobotParameters()
    model = CableDrivenModel(params)
    free_plant = CableRobotPlant(params)
    plant = CableRobotPlant(params, payload_mass=PAYLOAD_MASS)
    targets = TARGETS[[0, 3]] if quick else TARGETS
    move, hold = (3.0, 5.0) if quick else (10.0, 10.0)
    steps = round((move + hold) * CONTROL_RATE)
    t = np.arange(1, steps + 1) / CONTROL_RATE
    total = 1 + 3 * len(targets)
    progress(0, total, "friction data + GP")
    q, qd, pull, f = friction_training_data(free_plant, model, 20.0 if quick else 90.0, seed)
    gp = GPFriction.fit(q, qd, pull, f, max_points=600 if quick else 1700)
    variants = {
        "uncompensated": (QuasiStaticController(model), None),
        "compensated (viscous)": (ReferenceIntegralController(model), HighGainObserver(model)),
        "compensated (GP)": (
            ReferenceIntegralController(model),
            HighGainObserver(model, friction=gp),
        ),
    }
    errors = {name: [] for name in variants}
    # where the error comes from, compensated runs: observer error |x^ - J# (l - h)| and the
    # gap between the arc the cables imply and the arc through the tip |J# (l - h) - x|
    observer_err, shape_gap, cable_err = [], [], []
    # the same in tip distance [mm], for the uncompensated and the compensated (viscous) runs:
    # the tip the cables imply (the arc at J# (l - h)) against the true tip (what no cable-length
    # observer can see), and against the target's tip (what a motor-side loop can remove)
    unseen_tip = {"uncompensated": [], "compensated (viscous)": []}
    cable_tip = {"uncompensated": [], "compensated (viscous)": []}
    shown = {}
    done = 1
    for k, target in enumerate(targets):
        xt = quintic(t, move, np.zeros(2), target)
        for name, (controller, observer) in variants.items():
            progress(done, total, f"target {k + 1}: {name}")
            rec = closed_loop(plant, controller, xt, observer=observer, seed=seed + k)
            errors[name].append(1e3 * _final_error(rec, model, target))
            last = slice(-int(CONTROL_RATE), None)
            if name in unseen_tip:
                implied = model.tip_position(rec.x_cables[last])
                unseen_tip[name].append(
                    1e3 * np.linalg.norm(implied - rec.tip_position[last], axis=1).mean()
                )
                cable_tip[name].append(
                    1e3 * np.linalg.norm(implied - model.tip_position(target), axis=1).mean()
                )
            if name == "compensated (viscous)":
                observer_err.append(
                    np.linalg.norm(rec.x_hat[last] - rec.x_cables[last], axis=1).mean()
                )
                shape_gap.append(np.linalg.norm(rec.x_cables[last] - rec.x[last], axis=1).mean())
                cable_err.append(np.linalg.norm(rec.x_cables[last] - target, axis=1).mean())
            if k == 0:
                shown[name] = rec
            done += 1
    progress(total, total, "done")
    idx = [0, 3] if quick else list(range(6))
    metrics, published = {}, {}
    for j, k in enumerate(idx):
        for key, name in (
            ("without", "uncompensated"),
            ("with_viscous", "compensated (viscous)"),
            ("with_gp", "compensated (GP)"),
        ):
            metrics[f"target{k + 1}_{key}_mm"] = errors[name][j]
    mean = {name: float(np.mean(v)) for name, v in errors.items()}
    metrics["mean_without_mm"] = mean["uncompensated"]
    metrics["mean_with_viscous_mm"] = mean["compensated (viscous)"]
    metrics["mean_with_gp_mm"] = mean["compensated (GP)"]
    metrics["mean_reduction_gp_mm"] = mean["uncompensated"] - mean["compensated (GP)"]
    metrics["mean_reduction_viscous_mm"] = mean["uncompensated"] - mean["compensated (viscous)"]
    metrics["viscous_observer_error_rad"] = float(np.mean(observer_err))
    metrics["viscous_cable_configuration_error_rad"] = float(np.mean(cable_err))
    metrics["viscous_shape_gap_rad"] = float(np.mean(shape_gap))
    metrics["viscous_unobservable_tip_error_mm"] = float(
        np.mean(unseen_tip["compensated (viscous)"])
    )
    metrics["viscous_cable_arc_tip_error_mm"] = float(np.mean(cable_tip["compensated (viscous)"]))
    metrics["uncompensated_unobservable_tip_error_mm"] = float(np.mean(unseen_tip["uncompensated"]))
    metrics["uncompensated_cable_arc_tip_error_mm"] = float(np.mean(cable_tip["uncompensated"]))
    # what a loop that brings the cable lengths exactly to the target's would remove: the
    # compensated run's unobservable part stays (the payload's non-uniform bend)
    metrics["motor_only_best_reduction"] = 1.0 - (
        metrics["viscous_unobservable_tip_error_mm"] / metrics["mean_without_mm"]
    )
    metrics["cable_arc_reduction_viscous"] = 1.0 - (
        metrics["viscous_cable_arc_tip_error_mm"] / metrics["uncompensated_cable_arc_tip_error_mm"]
    )
    # per-target values are in the table: the published targets are hardware targets, not ours
    published["mean_without_mm"] = float(np.mean(PUBLISHED_WITHOUT))
    published["mean_with_gp_mm"] = float(np.mean(PUBLISHED_WITH))
    published["mean_reduction_gp_mm"] = 20.5
    pub_w = [PUBLISHED_WITHOUT[k] for k in idx]
    pub_c = [PUBLISHED_WITH[k] for k in idx]
    table = [
        {
            "target": k + 1,
            "x* [rad]": f"({targets[j][0]:+.2f}, {targets[j][1]:+.2f})",
            "without [mm]": round(errors["uncompensated"][j], 2),
            "with, viscous [mm]": round(errors["compensated (viscous)"][j], 2),
            "with, GP [mm]": round(errors["compensated (GP)"][j], 2),
            "published without": PUBLISHED_WITHOUT[k],
            "published with": PUBLISHED_WITH[k],
        }
        for j, k in enumerate(idx)
    ]
    notes = (
        f"Payload {1e3 * PAYLOAD_MASS:.0f} g hung at the tip of the 10-link truth plant (robot "
        "hanging down); targets are bending angles, errors are tip distances from the tracker's "
        f"mean over the last second. {move:.0f} s quintic + {hold:.0f} s hold. GP friction trained "
        f"on {q.size} samples (cables stacked; kept {gp.X_train.shape[0]}) from an open-loop run "
        "without payload. The published values are hardware measurements with their own targets: "
        "compare the sizes and the reduction, not target by target. 'published with' is the "
        "published compensated error (GP friction). Diagnostics (compensated, viscous, last "
        "second): observer error |x^ - J#(l - h)|, configuration error of the cable lengths "
        "|J#(l - h) - x*|, and the gap |J#(l - h) - x| between the arc the cables imply and the "
        "arc through the tip. Why the published halving does not hold here: the error splits "
        "into the part the cable lengths see (the tip of the arc they imply, against the "
        "target's tip) and the part they cannot see (the true tip against that arc's tip: the "
        "payload bends the chain non-uniformly, more near the base, while the cables measure only "
        "the total bend). Uncompensated: "
        f"{metrics['uncompensated_cable_arc_tip_error_mm']:.1f} mm seen, "
        f"{metrics['uncompensated_unobservable_tip_error_mm']:.1f} mm unseen; compensated "
        f"(viscous): {metrics['viscous_cable_arc_tip_error_mm']:.1f} mm seen (the loop removes "
        f"{100 * metrics['cable_arc_reduction_viscous']:.0f} % of it; the rest is the observer's "
        "bias from the unmodelled payload torque), "
        f"{metrics['viscous_unobservable_tip_error_mm']:.1f} mm unseen. So a loop that brings "
        "the cable lengths exactly to the target's, the most a motor-side observer can aim at, "
        f"would still remove only {100 * metrics['motor_only_best_reduction']:.0f} % of the "
        "payload error in this plant. "
        "The cables are about three times stiffer than the backbone (identified values): they "
        "already resist the payload's total bend without compensation, while only the backbone "
        "resists its non-uniform part, so the unseen share is large; the hardware's larger "
        "reduction implies a "
        "larger share of error the motors could see there. Published means over the six: "
        f"without {np.mean(PUBLISHED_WITHOUT):.2f} mm, with {np.mean(PUBLISHED_WITH):.2f} mm."
    )
    figures = {
        "disturbance_target1": _figure(shown, model, targets[0], "1"),
        "disturbance_errors": _bar_figure(errors, pub_w, pub_c),
    }
    return Result(
        name="cable-disturbance",
        metrics=metrics,
        published=published,
        sources=dict.fromkeys(published, _SOURCE),
        higher_is_better=frozenset({"mean_reduction_gp_mm", "mean_reduction_viscous_mm"}),
        # the payload is sized to give uncompensated errors of the published size
        matched=frozenset({"mean_without_mm"}),
        tolerances={"mean_without_mm": 0.25},
        tables={"final tip error per target": table},
        figures=figures,
        notes=notes,
        seed=seed,
        quick=quick,
        params={
            "payload_kg": PAYLOAD_MASS,
            "move_s": move,
            "hold_s": hold,
            "targets": targets.tolist(),
        },
    )
