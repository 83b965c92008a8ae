"""``growing-reach-free`` and ``growing-reach-channel`` (dissertation ch. 2): the tip of a growing
robot is driven along straight lines between targets (free space: five targets; the branching
channel: three targets along each branch) with feedback from the permanent-magnet localizer
([`continuumkit.localization`][continuumkit.localization]): the readings of the 4 x 2 magnetometer
array carry 30 nT noise, an Earth field that the localizer estimates, and per-run sensor placement
(0.5 mm) and gain (1 %) errors it does not know; the actuators add pressure (50 Pa) and length (0.2
mm) noise. Each target is held for a dwell and the three errors are taken at its end. The seed of a
run draws its sensor errors and noise; the three estimators see the same draws. The loop is in
[`continuumkit.sim.growing_loops`][continuumkit.sim.growing_loops].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from continuumkit.experiments.registry import Progress, register
from continuumkit.result import Result
from continuumkit.sim import Box, GrowingWorld, branching_channel
from continuumkit.sim.growing_loops import (
    BIAS_PRESSURE,
    DWELL,
    ESTIMATORS,
    FREE_TARGETS,
    IN_CONTACT,
    LENGTH,
    SPEED,
    TOTAL,
    reach_run,
)


def _published(mean_mm: float, sd_mm: float, length_mm: float, table: str) -> dict:
    """A reaching experiment's published figures (the reference column, never an input) and
    where each comes from: the mean and SD of the total error in ``table`` of chapter 2, and
    the deployed length."""
    error_source = f"dissertation ch. 2, {table}"
    return {
        "published": {
            "total_error_mean_mm": mean_mm,
            "total_error_sd_mm": sd_mm,
            "final_length_mm": length_mm,
        },
        "sources": {
            "total_error_mean_mm": error_source,
            "total_error_sd_mm": error_source,
            "final_length_mm": f"dissertation ch. 2, deployed length ~{length_mm:.0f} mm",
        },
    }


def _error_stats(rows):
    """mean and sd [mm] of the controller, localization and total errors over target rows."""
    r = 1e3 * rows[:, :3]
    return r.mean(axis=0), r.std(axis=0)


class Scenario(NamedTuple):
    """A reaching task: waypoints (targets flagged), in a world with these walls."""

    label: str
    waypoints: list
    is_target: list
    walls: list


def _reach_experiment(seed, progress, scenarios, q0, n_runs):
    """Run every estimator on every scenario (label, waypoints, is_target) and run seed."""
    world = GrowingWorld(walls=scenarios[0].walls)
    results = {k: {} for k in ESTIMATORS}
    total = len(ESTIMATORS) * len(scenarios) * n_runs
    done = 0
    for label, waypoints, is_target, _ in scenarios:
        for kind in ESTIMATORS:
            runs = []
            for r in range(n_runs):
                progress(done, total, f"{label} {kind} run {r + 1}")
                runs.append(
                    reach_run(world, kind, waypoints, is_target, q0, seed * 1000 + r, SPEED, DWELL)
                )
                done += 1
            results[kind][label] = runs
    progress(total, total, "done")
    return results


def _error_columns(rows):
    """The three errors of Fig. 2.4 as "mean +- sd" table cells [mm]."""
    mean, sd = _error_stats(rows)
    names = ("controller [mm]", "localization [mm]", "total [mm]")
    return {n: f"{m:.2f} +- {d:.2f}" for n, m, d in zip(names, mean, sd, strict=True)}


def _summary_row(name, rows):
    return {
        "estimator": name,
        **_error_columns(rows),
        "max total [mm]": float(1e3 * rows[:, TOTAL].max()),
        "targets in contact": f"{int(rows[:, IN_CONTACT].sum())}/{len(rows)}",
    }


def _reach_tables(results, labels):
    """Per-target rows of the corrected estimator (Table 2.1/2.2 style) and a summary."""
    per_target, summary, metrics = [], [], {}
    for label in labels:
        runs = results["corrected"][label]
        rows = np.stack([run.rows for run in runs])  # (runs, targets, 5)
        for j in range(rows.shape[1]):
            per_target.append(
                {
                    "scenario": label,
                    "target": j + 1,
                    **_error_columns(rows[:, j]),
                    "length [mm]": float(1e3 * rows[:, j, LENGTH].mean()),
                    "in contact": f"{int(rows[:, j, IN_CONTACT].sum())}/{len(runs)}",
                }
            )
    for kind in ESTIMATORS:
        rows = np.concatenate([run.rows for label in labels for run in results[kind][label]])
        mean, sd = _error_stats(rows)
        summary.append(_summary_row(kind, rows))
        metrics[f"{kind}_total_error_mean_mm"] = float(mean[2])
        metrics[f"{kind}_total_error_sd_mm"] = float(sd[2])
        if kind == "corrected":
            metrics["total_error_mean_mm"] = float(mean[2])
            metrics["total_error_sd_mm"] = float(sd[2])
            metrics["controller_error_mean_mm"] = float(mean[0])
            metrics["localization_error_mean_mm"] = float(mean[1])
            metrics["final_length_mm"] = float(
                1e3
                * np.mean(
                    [run.rows[-1, LENGTH] for label in labels for run in results[kind][label]]
                )
            )
    return per_target, summary, metrics


def _draw_walls(ax, walls, color="0.6"):
    """Wall sections in the plane y = 0 of a 3-D axis (x, y, z in mm)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    polys = []
    for wall in walls:
        if isinstance(wall, Box) and wall.center[1] != 0.0:
            continue  # floor and lid: left out so the body stays visible
        xz = 1e3 * wall.outline()
        polys.append(np.stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]], axis=1))
    ax.add_collection3d(Poly3DCollection(polys, facecolor=color, alpha=0.35, edgecolor="0.4"))


def _reach_figure(title, scenarios, results, walls=()):
    """One 3-D panel per estimator: actual tip paths of every run, targets, final body."""
    from continuumkit import plotting as plt

    colors = {"upper": "tab:red", "middle": "tab:blue", "lower": "tab:green", "free": "tab:blue"}
    # common limits from the corrected runs, so a diverging baseline does not rescale them
    ref = np.concatenate([run.actual for runs in results["corrected"].values() for run in runs])
    lo, hi = 1e3 * ref.min(axis=0) - 20.0, 1e3 * ref.max(axis=0) + 20.0
    fig = plt.figure(figsize=(15, 5.5))
    for k, kind in enumerate(ESTIMATORS):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        if walls:
            _draw_walls(ax, walls)
        for label, waypoints, is_target, _ in scenarios:
            tg = 1e3 * np.array([w for w, t in zip(waypoints, is_target, strict=True) if t])
            ax.scatter(*tg.T, color="k", marker="x", s=30)
            for r, run in enumerate(results[kind][label]):
                path = np.clip(1e3 * run.actual, lo, hi)  # a diverged run is drawn at the box edge
                ax.plot(*path.T, color=colors[label], lw=0.8 if r == 0 else 0.5, alpha=0.8)
            body = np.clip(1e3 * results[kind][label][0].body, lo, hi)
            ax.plot(*body.T, color=colors[label], lw=5, alpha=0.25)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(np.maximum(hi - lo, 0.15 * np.max(hi - lo)))  # to scale, y kept legible
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.set_title(f"{kind} (x: targets, thick: final body)", fontsize=9)
    fig.suptitle(title, fontsize=10)
    return fig


@register("growing-reach-free")
def reach_free(quick: bool, seed: int, progress: Progress) -> Result:
    n_runs = 2 if quick else 5
    q0 = np.array([BIAS_PRESSURE] * 3 + [0.15])
    scenarios = [Scenario("free", list(FREE_TARGETS), [True] * len(FREE_TARGETS), [])]
    results = _reach_experiment(seed, progress, scenarios, q0, n_runs)
    per_target, summary, metrics = _reach_tables(results, ["free"])
    # ablation: the corrected estimator with exact actuators, on the same seeds
    world = GrowingWorld()
    rows = np.concatenate(
        [
            reach_run(
                world,
                "corrected",
                scenarios[0].waypoints,
                scenarios[0].is_target,
                q0,
                seed * 1000 + r,
                SPEED,
                DWELL,
                False,
            )[0]
            for r in range(n_runs)
        ]
    )
    summary.append(_summary_row("corrected, exact actuators", rows))
    metrics["exact_actuators_total_error_mean_mm"] = float(1e3 * rows[:, TOTAL].mean())
    fig = _reach_figure("Reaching five targets in free space (magnet feedback)", scenarios, results)
    return Result(
        name="growing-reach-free",
        metrics=metrics,
        **_published(3.22, 1.31, 308.0, "Table 2.1 (hardware, 5 runs)"),
        figures={"paths": fig},
        tables={"targets (corrected)": per_target, "estimators": summary},
        notes=(
            f"{n_runs} runs (seeds {seed * 1000}..{seed * 1000 + n_runs - 1}), five targets joined "
            "by straight lines at 2 mm per sample, 15 samples of dwell per target, errors at the "
            "end of the dwell; start 150 mm straight at 6 kPa bias; initial Jacobian from one "
            "actuator increment at a time (500 Pa, 2 mm) measured by the localizer. Feedback: "
            "magnet localizer (LM, Earth field estimated) on readings with 30 nT noise, sensor "
            "placement errors 0.5 mm sd and gain errors 1 % sd that it does not know; actuator "
            "noise 50 Pa and 0.2 mm (white, per sample: ~2 mm of tip jitter at 300 mm, which the "
            "full-gain resolved-rate law passes on as the difference of two draws, so it sets "
            "the controller error; the row 'exact actuators' is the same runs without it). The "
            "published numbers are hardware; the localization error here comes only from the "
            "modelled error sources."
        ),
        params={"n_runs": n_runs},
    )


def _branch_waypoints(branch, trunk_length=0.15, angle=0.61, stations=(0.09, 0.16, 0.23)):
    """The trunk exit, then three targets along a branch's centreline [m]."""
    a = {"upper": angle, "middle": 0.0, "lower": -angle}[branch]
    d = np.array([np.sin(a), 0.0, np.cos(a)])
    split = np.array([0.0, 0.0, trunk_length])
    return [split] + [split + d * s for s in stations], [False] + [True] * len(stations)


@register("growing-reach-channel")
def reach_channel(quick: bool, seed: int, progress: Progress) -> Result:
    n_runs = 1 if quick else 5
    walls = branching_channel()
    q0 = np.array([BIAS_PRESSURE] * 3 + [0.10])
    scenarios = []
    for branch in ("upper", "middle", "lower"):
        waypoints, is_target = _branch_waypoints(branch)
        scenarios.append(Scenario(branch, waypoints, is_target, walls))
    results = _reach_experiment(seed, progress, scenarios, q0, n_runs)
    labels = ["upper", "middle", "lower"]
    per_target, summary, metrics = _reach_tables(results, labels)
    for branch in labels:
        rows = np.concatenate([run.rows for run in results["corrected"][branch]])
        metrics[f"{branch}_total_error_mean_mm"] = float(1e3 * rows[:, TOTAL].mean())
    fig = _reach_figure(
        "Branching channel (35 mm wide, 20 mm body): paths to three targets per branch",
        scenarios,
        results,
        walls,
    )
    return Result(
        name="growing-reach-channel",
        metrics=metrics,
        **_published(4.56, 1.56, 424.0, "Table 2.2 (hardware, 5 runs per branch)"),
        figures={"channel": fig},
        tables={"targets (corrected)": per_target, "estimators": summary},
        notes=(
            f"{n_runs} run(s) per branch (seeds {seed * 1000}..{seed * 1000 + n_runs - 1}); "
            "channel: 150 mm trunk, three 250 mm branches at -35, 0, +35 deg, 35 mm square "
            "section (floor and lid), 20 mm body, so the tip has 7.5 mm of play each side; "
            "targets on each branch's centreline 90, 160 and 230 mm past the split, reached along "
            "the trunk axis and the branch centreline at 2 mm per sample with 15 samples of "
            "dwell; start 100 mm straight at 6 kPa bias. Feedback and noise as in "
            "growing-reach-free. A target reached with the tip held against a wall scores up to "
            "7.5 mm: the controller cannot push through a wall, and in contact the pressure "
            "columns of the Jacobian nearly vanish, which one scalar sigma cannot represent."
        ),
        params={"n_runs": n_runs},
    )
