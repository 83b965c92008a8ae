"""Your own concentric tube robot: tubes from your measurements, a certified solve, a warm-started
trajectory, a batch of tips and a stability check.

Replace ``TUBES`` with your tubes (innermost first; SI units). Run::

    python examples/own_ctr.py [--steps 50]
"""

from __future__ import annotations

import argparse

import numpy as np

from continuumkit.kinematics import ConcentricTubeRobot, Tube

MM = 1e-3
# innermost first: OD, ID [mm]; straight, curved length [mm]; radius of curvature [m]
TUBES = [
    (0.86, 0.72, 210.0, 50.0, 0.050),
    (1.20, 1.02, 140.0, 70.0, 0.120),
]
YOUNGS_MODULUS, POISSON_RATIO = 60e9, 0.33  # your nitinol's measured values


def build_robot() -> ConcentricTubeRobot:
    tubes = [
        Tube.from_poisson_ratio(
            youngs_modulus=YOUNGS_MODULUS,
            poisson_ratio=POISSON_RATIO,
            outer_diameter=od * MM,
            inner_diameter=idia * MM,
            straight_length=ls * MM,
            curved_length=lc * MM,
            curvature=1.0 / r,
        )
        for od, idia, ls, lc, r in TUBES
    ]
    return ConcentricTubeRobot(tubes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50, help="points along the trajectory")
    args = ap.parse_args(argv)
    robot = build_robot()

    # one certified solve: shooting residual and the tip's integration error both checked
    beta, alpha = np.array([-0.10, -0.06]), np.array([0.0, 0.0])
    shape = robot.solve(beta, alpha, tip_force=[0.0, 0.02, 0.0])
    print(
        f"tip {1e3 * shape.tip_position} mm, converged {shape.converged}, "
        f"integration error {shape.integration_error:.1e} m"
    )
    if not shape.converged:
        print("not converged: residual", shape.residual)
        return 1

    # a trajectory: each solve warm-started from the last (a few Broyden iterations)
    path, converged = [], []
    for k in range(args.steps):
        a = np.array([0.0, 2 * np.pi * k / args.steps])
        shape = robot.solve(beta, a, initial_guess=shape)
        path.append(shape.tip_position)
        converged.append(shape.converged)
        if shape.snapped:  # rotating the outer tube far enough, two precurved tubes snap
            print(f"step {k}: the robot snapped to another equilibrium")
    print(f"trajectory: {sum(converged)}/{len(path)} solves converged")

    # a batch of random configurations, with the per-configuration verdict
    betas, alphas = robot.sample_joints(200, rng=0)
    tips, info = robot.tip_positions(betas, alphas, return_info=True)
    print(
        f"batch: {int(info.converged.sum())}/200 converged, workspace extent "
        f"{1e3 * (tips.max(0) - tips.min(0))} mm"
    )

    # elastic stability of the last shape (conjugate-point test)
    print("stable:", robot.stability(shape).stable)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
