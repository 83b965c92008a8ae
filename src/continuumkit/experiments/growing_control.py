"""Closed-loop control of a growing robot with online Jacobian corrections (dissertation ch. 2).

``growing-spiral``: the tip follows a spiral while the body grows, with true pose feedback
(tip position and 2-DoF tangent), the Jacobian initialised by one actuator increment at a time.
The corrected estimator (:class:`~continuumkit.control.OnlineJacobian`) is compared on the same
path with the uncorrected initial Jacobian and with Broyden's update. Errors (Fig. 2.4):
controller = target - estimated, localization = estimated - actual (zero with true feedback),
total = target - actual.

The reaching experiments (free space with the magnet localizer, and the branching channel) are
not implemented yet.
"""

from __future__ import annotations

import numpy as np

from continuumkit.control import (
    BroydenJacobian,
    OnlineJacobian,
    finite_difference_jacobian,
    resolved_rate,
)
from continuumkit.experiments.registry import Progress, register
from continuumkit.experiments.result import Result
from continuumkit.sim import GrowingWorld

# actuator step limits per control sample: pressures [Pa] and length [m]
_STEP_LIMITS = np.array([1500.0, 1500.0, 1500.0, 0.004])
_BIAS_PRESSURE = 6e3  # common-mode pressure: bends nothing, leaves room to relieve a muscle


def _spiral(n: int, start_length: float, end_length: float, radius: float, turns: float):
    """Tip targets: a spiral around the growth axis whose radius grows with the deployed length."""
    s = np.linspace(0.0, 1.0, n + 1)
    phase = 2 * np.pi * turns * s
    r = radius * s  # starts on the axis, where the straight robot is
    h = start_length + (end_length - start_length) * s
    # a bent body's tip sits lower than h: roughly h - r^2 / (2 h) for a shallow arc
    z = h - 0.5 * r**2 / h
    return np.stack([r * np.cos(phase), r * np.sin(phase), z], axis=1)


def _limit(dq):
    scale = np.max(np.abs(dq) / _STEP_LIMITS)
    return dq / scale if scale > 1 else dq


def _run_path(world, estimator_kind, targets, q0):
    robot = world.robot
    q = q0.copy()

    def tip(u):
        return world.tip_pose(robot.clip_pressures(u[:3]), np.clip(u[3], 1e-3, robot.max_length))[
            :3, 3
        ]

    J0 = finite_difference_jacobian(tip, q, [500.0, 500.0, 500.0, 2e-3])
    T = world.tip_pose(q[:3], q[3])  # after the increments, which moved the world
    if estimator_kind == "corrected":
        est = OnlineJacobian(J0, orientation="tangent")
    elif estimator_kind == "broyden":
        est = BroydenJacobian(J0)
    else:
        est = None
    errors, sigmas, lengths, columns = [], [], [], []
    for k in range(1, len(targets)):
        J = J0 if est is None else est.jacobian_
        dq = _limit(resolved_rate(J, targets[k] - T[:3, 3]))
        q_new = q + dq
        q_new[:3] = robot.clip_pressures(q_new[:3])
        q_new[3] = np.clip(q_new[3], 0.05, robot.max_length)
        T_new = world.tip_pose(q_new[:3], q_new[3])
        if est is not None:
            est.update(q_new - q, T_new[:3, 3] - T[:3, 3], T[:3, 2], T_new[:3, 2])
        q, T = q_new, T_new
        errors.append(np.linalg.norm(targets[k] - T[:3, 3]))
        lengths.append(q[3])
        sigmas.append(getattr(est, "sigma_", np.nan))
        columns.append((T[:3, 3].copy(), J[:, :3].copy()))
    return np.array(errors), np.array(sigmas), np.array(lengths), columns


def _spiral_figures(targets, paths, sigmas, lengths, columns):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*(1e3 * targets.T), "k--", lw=1, label="reference")
    for name, path in paths.items():
        ax.plot(*(1e3 * path.T), lw=1.5, label=name)
    # Jacobian columns (pressure directions) of the corrected estimator along the path
    for i in range(0, len(columns), max(1, len(columns) // 12)):
        p, J = columns[i]
        for j, color in enumerate(("tab:red", "tab:green", "tab:blue")):
            d = J[:, j] / max(np.linalg.norm(J[:, j]), 1e-12) * 10.0  # 10 mm arrows
            ax.quiver(*(1e3 * p), *d, color=color, lw=0.8)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.legend(fontsize=8)
    ax.set_title("Spiral following (arrows: corrected Jacobian's pressure columns)")
    fig2, ax2 = plt.subplots(figsize=(5, 3.5))
    ax2.plot(1e3 * lengths, sigmas)
    ax2.set_xlabel("deployed length [mm]")
    ax2.set_ylabel("sigma")
    ax2.set_title("Jacobian magnitude correction vs length")
    return fig, fig2


@register("growing-spiral", "growing robot follows a spiral with online Jacobian corrections")
def spiral(quick: bool, seed: int, progress: Progress) -> Result:
    n = 120 if quick else 600
    world = GrowingWorld()  # free space: the published spiral is a simulation
    targets = _spiral(n, start_length=0.15, end_length=0.40, radius=0.05, turns=2.0)
    q0 = np.array([_BIAS_PRESSURE] * 3 + [0.15])
    rows, metrics, paths = [], {}, {}
    figure_data = None
    kinds = ("corrected", "uncorrected", "broyden")
    for i, kind in enumerate(kinds):
        progress(i, len(kinds), kind)
        world.reset()
        errors, sigmas, lengths, columns = _run_path(world, kind, targets, q0)
        path = np.array([c[0] for c in columns])
        paths[kind] = path
        if kind == "corrected":
            figure_data = (sigmas, lengths, columns)
        mean, sd = 1e3 * errors.mean(), 1e3 * errors.std()
        metrics[f"{kind}_total_error_mean_mm"] = mean
        rows.append(
            {
                "estimator": kind,
                "controller mean +- sd [mm]": f"{mean:.3f} +- {sd:.3f}",
                "localization [mm]": "0 (true feedback)",
                "total mean +- sd [mm]": f"{mean:.3f} +- {sd:.3f}",
                "max [mm]": 1e3 * errors.max(),
            }
        )
    progress(len(kinds), len(kinds), "done")
    metrics["total_error_mean_mm"] = metrics["corrected_total_error_mean_mm"]
    metrics["final_sigma"] = float(figure_data[0][-1])
    fig, fig2 = _spiral_figures(targets, paths, *figure_data)
    return Result(
        name="growing-spiral",
        description="growing robot follows a spiral with online Jacobian corrections",
        metrics=metrics,
        published={"total_error_mean_mm": 0.45},
        sources={"total_error_mean_mm": "dissertation ch. 2, spiral simulation (0.45 mm mean)"},
        figures={"spiral": fig, "sigma_vs_length": fig2},
        tables={"errors": rows},
        notes=(
            f"{n} control samples; spiral of 50 mm final radius, 2 turns, while the body grows "
            "from 150 to 400 mm; true tip pose feedback (position + tangent); step limits "
            "1.5 kPa and 4 mm per sample; 6 kPa bias pressure. Free-space vine model with the "
            "assumed pressure-strain law (see kinematics/vine.py); deterministic (the seed "
            "does not enter). Observed: the corrected estimator tracks well early on and then "
            "oscillates as the body lengthens; its single magnitude sigma is shared by the "
            "pressure columns (gain ~ h^2) and the length column (gain ~ 1), so it settles "
            "between the two and under-estimates the pressure gains late in the run. "
            "Broyden's per-column update has no such constraint here (noise-free)."
        ),
        params={"n": n},
    )
