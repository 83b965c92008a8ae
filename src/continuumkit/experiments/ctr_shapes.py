"""Concentric tube robot shapes: the project's three-tube reference robot.

Solves the Cosserat-rod model at a handful of configurations (home, rotated tubes, retracted
tubes, a tip load) and draws each tube's centerline in 3-D; checks the home tip against the
fixture's value and measures, over random configurations inside the joint limits, how often the
solver converges, how many Newton iterations it needs, and how much the tip moves when the step
count doubles (discretisation error).
"""

from __future__ import annotations

import numpy as np

from continuumkit.experiments.registry import Progress, register
from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.result import Result

_HOME_BETA = np.array(ConcentricTubeRobot.REFERENCE_HOME_BETA)
_HOME_SOURCE = "reference robot home tip (CTR fixture)"

# (label, beta, alpha, tip force [N])
_CONFIGS = [
    ("home", _HOME_BETA, np.zeros(3), None),
    ("tubes rotated", _HOME_BETA, np.array([0.0, 2.0, -1.0]), None),
    ("retracted", np.array([-0.17, -0.14, -0.10]), np.array([0.0, 0.5, 1.5]), None),
    ("home, 0.1 N tip load along +y", _HOME_BETA, np.zeros(3), np.array([0.0, 0.1, 0.0])),
]


def _figure(robot, shapes):
    from continuumkit import plotting as plt

    fig = plt.figure(figsize=(11, 9))
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]
    for j, ((label, beta, _, _), shape) in enumerate(zip(_CONFIGS, shapes, strict=True)):
        ax = fig.add_subplot(2, 2, j + 1, projection="3d")
        p = shape.positions * 1e3
        # outermost first and thickest, so the inner tubes stay visible where they emerge
        for i in reversed(range(robot.n_tubes)):
            end = beta[i] + robot.tubes[i].length
            on = shape.arclength <= end + 1e-12
            ax.plot(
                p[on, 0],
                p[on, 1],
                p[on, 2],
                color=colors[i % len(colors)],
                lw=1.0 + 3.0 * i / max(robot.n_tubes - 1, 1),
                label=f"tube {i + 1}",
            )
        ax.scatter(*p[-1], color="k", s=12)
        span = max(np.ptp(p, axis=0).max(), 1.0)
        mid = 0.5 * (p.max(axis=0) + p.min(axis=0))
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, strict=True):
            setter(c - 0.55 * span, c + 0.55 * span)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.set_title(f"{label}\nbeta = {np.round(beta * 1e3, 0)} mm", fontsize=9)
        if j == 0:
            handles, labels = ax.get_legend_handles_labels()
            ax.legend(handles[::-1], labels[::-1], fontsize=8, loc="upper left")
    fig.suptitle("Reference concentric tube robot: centerline of each tube")
    return fig


def stability_map(robot, n: int, beta=_HOME_BETA):
    """Over a grid of relative rotations (alpha_2, alpha_3) with alpha_1 = 0 at ``beta``: the
    conjugate-point test's smallest determinant of the default (lumped-start) equilibrium and
    of the equilibrium Newton reaches from zero torsion, with their stability verdicts."""
    grid = np.linspace(-np.pi, np.pi, n)
    det = {"lumped": np.full((n, n), np.nan), "zero": np.full((n, n), np.nan)}
    for i, a2 in enumerate(grid):
        for j, a3 in enumerate(grid):
            alpha = np.array([0.0, a2, a3])
            for start in det:
                shape = robot.solve(beta, alpha, start=start)
                if shape.converged:
                    det[start][i, j] = robot.stability(shape).min_determinant
    return grid, det


def _stability_figure(grid, det):
    import matplotlib.figure

    fig = matplotlib.figure.Figure(figsize=(11, 4.6))
    axes = fig.subplots(1, 2)
    deg = np.degrees(grid)
    for ax, (start, d) in zip(axes, det.items(), strict=True):
        im = ax.pcolormesh(deg, deg, d.T, cmap="RdBu", vmin=-1.0, vmax=1.0, shading="nearest")
        ax.contour(deg, deg, d.T, levels=[0.0], colors="k", linewidths=1.0)
        ax.set_xlabel("alpha_2 - alpha_1 [deg]")
        ax.set_ylabel("alpha_3 - alpha_1 [deg]")
        unstable = int(np.sum(d <= 0))
        ax.set_title(f"start {start!r}: {unstable} of {d.size} equilibria unstable", fontsize=10)
        fig.colorbar(im, ax=ax, label="min det of the conjugate-point test")
    fig.suptitle("Stability map of the reference robot at home insertion (det <= 0: unstable)")
    fig.tight_layout()
    return fig


@register("ctr-shapes")
def run(quick: bool, seed: int, progress: Progress) -> Result:
    robot = ConcentricTubeRobot.reference()
    fine = ConcentricTubeRobot.reference(n_steps=2 * robot.n_steps)
    n_random = 20 if quick else 500
    total = len(_CONFIGS) + 2
    done = 0

    shapes = []
    for label, beta, alpha, force in _CONFIGS:
        progress(done, total, label)
        shapes.append(robot.solve(beta, alpha, tip_force=force))
        done += 1
    home = shapes[0]

    progress(done, total, f"{n_random} random configurations")
    betas, alphas = robot.sample_joints(n_random, seed)
    tips, (conv, resid, _) = robot.tip_positions(betas, alphas, return_info=True)
    done += 1
    progress(done, total, "step-count convergence")
    n_check = min(n_random, 20)
    tips_fine, (conv_fine, _, _) = fine.tip_positions(
        betas[:n_check], alphas[:n_check], return_info=True
    )
    both = conv[:n_check] & conv_fine
    step_change = float(np.max(np.linalg.norm(tips_fine[both] - tips[:n_check][both], axis=1)))
    progress(total, total, "stability map")
    grid, det = stability_map(robot, 9 if quick else 25)
    progress(total, total, "done")

    metrics = {
        "home_tip_x_m": home.tip_position[0],
        "home_tip_y_m": home.tip_position[1],
        "home_tip_z_m": home.tip_position[2],
        "home_tip_error_m": float(
            np.linalg.norm(home.tip_position - [0.0, -0.0557090412, 0.1030038017])
        ),
        "converged_fraction": float(np.mean(conv)),
        "max_residual_per_m": float(np.max(resid)),
        "newton_iterations_mean": float(np.mean([sh.iterations for sh in shapes])),
        "tip_change_when_steps_double_max_m": step_change,
        "unstable_fraction_lumped_start": float(np.mean(det["lumped"] <= 0)),
        "unstable_fraction_zero_start": float(np.mean(det["zero"] <= 0)),
        "integration_error_estimate_max_m": float(max(s.integration_error for s in shapes)),
    }
    published = {"home_tip_y_m": -0.0557090412, "home_tip_z_m": 0.1030038017}
    rows = [
        {
            "configuration": label,
            "tip x [mm]": 1e3 * s.tip_position[0],
            "tip y [mm]": 1e3 * s.tip_position[1],
            "tip z [mm]": 1e3 * s.tip_position[2],
            "converged": s.converged,
            "Newton iterations": s.iterations,
            "residual [1/m]": s.residual,
        }
        for (label, *_), s in zip(_CONFIGS, shapes, strict=True)
    ]
    return Result(
        name="ctr-shapes",
        metrics=metrics,
        published=published,
        sources={k: _HOME_SOURCE for k in published},
        matched=frozenset(published),
        # the reference is quoted to 1e-10 m; the default grid is converged to ~3e-8 m
        tolerances={k: 1e-6 for k in published},
        higher_is_better=frozenset({"converged_fraction"}),
        figures={
            "centerlines": _figure(robot, shapes),
            "stability_map": _stability_figure(grid, det),
        },
        tables={"configurations": rows},
        notes=(
            f"Reference robot, default grid of {robot.n_steps} RK4 steps aligned to "
            f"the transition points. {n_random} random configurations inside the joint limits "
            f"(seed {seed}); the step-count check compares {n_check} of them with a "
            f"{fine.n_steps}-step grid. Newton iterations (restarts included) are the mean "
            "over the figure's configurations. Stability map: the conjugate-point test "
            "(det of the tip conditions' Jacobian along the arc; a sign change is a conjugate "
            f"point) on a {len(grid)} x {len(grid)} grid of relative rotations, for the "
            "default start (lumped torsion model) and for Newton from zero torsion, which "
            "reaches other equilibria at large relative rotations. Measured (quick, 9 x 9): the "
            "zero start lands on unstable equilibria in a band around 180 deg of tube 2; the "
            "default start is stable everywhere except exactly at +-180 deg of tube 2 (with tube "
            "3 at 0 or +-180 deg), where by symmetry it reaches the symmetric equilibrium, the "
            "unstable one between two stable, asymmetric ones (a bifurcation point)."
        ),
        params={"n_random": n_random, "n_steps": robot.n_steps},
    )
