"""``growing-spiral``: the tip of a growing robot follows a spiral while the body grows, with
true pose feedback (tip position and 2-DoF tangent), the Jacobian initialised by one actuator
increment at a time (dissertation ch. 2). The corrected estimator
([`OnlineJacobian`][continuumkit.control.OnlineJacobian]) is compared on the same path with the
uncorrected initial Jacobian and with Broyden's update. Errors (Fig. 2.4): controller = target -
estimated, localization = estimated - actual (zero with true feedback), total = target - actual.
"""

from __future__ import annotations

import numpy as np

from continuumkit.experiments.registry import Progress, register
from continuumkit.result import Result
from continuumkit.sim import GrowingWorld
from continuumkit.sim.growing_loops import BIAS_PRESSURE, run_path

#: feedback noise of the noisy spiral: tip position sd per axis [m], tangent sd per axis [rad]
NOISE = (0.2e-3, 0.005)


def _spiral(n: int, start_length: float, end_length: float, radius: float, turns: float):
    """Tip targets: a spiral around the growth axis whose radius grows with the deployed length."""
    s = np.linspace(0.0, 1.0, n + 1)
    phase = 2 * np.pi * turns * s
    r = radius * s  # starts on the axis, where the straight robot is
    h = start_length + (end_length - start_length) * s
    # a bent body's tip sits lower than h: roughly h - r^2 / (2 h) for a shallow arc
    z = h - 0.5 * r**2 / h
    return np.stack([r * np.cos(phase), r * np.sin(phase), z], axis=1)


def _spiral_figures(targets, paths, sigmas, lengths, columns):
    from continuumkit import plotting as plt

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


@register("growing-spiral")
def spiral(quick: bool, seed: int, progress: Progress) -> Result:
    n = 600  # quick and full alike: the whole published spiral takes seconds
    world = GrowingWorld()  # free space: the published spiral is a simulation
    targets = _spiral(n, start_length=0.15, end_length=0.40, radius=0.05, turns=2.0)
    q0 = np.array([BIAS_PRESSURE] * 3 + [0.15])
    rows, metrics, paths = [], {}, {}
    figure_data = None
    kinds = ("corrected", "uncorrected", "broyden")
    for i, kind in enumerate(kinds):
        progress(i, len(kinds) + 2, kind)
        world.reset()
        errors, sigmas, lengths, columns = run_path(world, kind, targets, q0)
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
    # the same spiral with noisy feedback: Broyden's rank-one update fits the noise of each
    # step, the corrected estimator's rotation and one magnitude cannot shear the Jacobian
    rng = np.random.default_rng(seed)
    for i, kind in enumerate(("corrected", "broyden")):
        progress(len(kinds) + i, len(kinds) + 2, f"{kind}, noisy feedback")
        world.reset()
        errors = run_path(world, kind, targets, q0, noise=NOISE, rng=rng)[0]
        mean, sd = 1e3 * errors.mean(), 1e3 * errors.std()
        metrics[f"noisy_{kind}_total_error_mean_mm"] = mean
        metrics[f"noisy_{kind}_total_error_max_mm"] = 1e3 * errors.max()
        rows.append(
            {
                "estimator": f"{kind}, noisy feedback",
                "controller mean +- sd [mm]": "—",
                "localization [mm]": f"{1e3 * NOISE[0]:.1f} per axis (noise)",
                "total mean +- sd [mm]": f"{mean:.3f} +- {sd:.3f}",
                "max [mm]": 1e3 * errors.max(),
            }
        )
    progress(len(kinds) + 2, len(kinds) + 2, "done")
    metrics["total_error_mean_mm"] = metrics["corrected_total_error_mean_mm"]
    metrics["final_sigma"] = float(figure_data[0][-1])
    fig, fig2 = _spiral_figures(targets, paths, *figure_data)
    return Result(
        name="growing-spiral",
        metrics=metrics,
        published={"total_error_mean_mm": 0.45},
        sources={"total_error_mean_mm": "dissertation ch. 2, spiral simulation (0.45 mm mean)"},
        figures={"spiral": fig, "sigma_vs_length": fig2},
        tables={"errors": rows},
        notes=(
            f"{n} control samples; spiral of 50 mm final radius, 2 turns, while the body grows "
            "from 150 to 400 mm; true tip pose feedback (position + tangent); step limits "
            "1.5 kPa and 4 mm per sample; 6 kPa bias pressure. Free-space vine model with the "
            "assumed pressure-strain law (see kinematics/vine.py); with true feedback "
            "deterministic (the seed enters only the noisy rerun). Observed: the corrected "
            "estimator tracks well early on and then "
            "oscillates as the body lengthens; its single magnitude sigma is shared by the "
            "pressure columns (gain ~ h^2) and the length column (gain ~ 1), so it settles "
            "between the two and under-estimates the pressure gains late in the run. "
            "Broyden's per-column update has no such constraint, and with exact feedback and "
            "small steps its secant is exact to first order: noise-free it beats the corrected "
            "estimator. Rerun with noisy feedback (tip position "
            f"{1e3 * NOISE[0]:.1f} mm per axis, tangent {NOISE[1]} rad per axis, from the "
            "run's seed), Broyden's update fits each step's noise and leaves the path for "
            "tens of millimetres at a time (see the max column), while the corrected estimator, "
            "a rotation and one magnitude, stays within a few millimetres."
        ),
        params={"n": n},
    )
