"""Constant-curvature fixture: closed forms against independent numerical references.

Checks the three layers every later model stands on:

* the closed-form tip pose exp(xi^ h) against ``scipy.linalg.expm`` of the 4x4 twist matrix over
  random curvatures (zero and near-zero included);
* the cable-length law l_i = h (1 + rho (kx sin theta_i - ky cos theta_i)) (Eqs. 4.4-4.6) against
  the length of the cable's path measured as a fine polyline around the integrated rod;
* the rod integrator (Eq. 5.1) with a constant curvature against the closed form.

The reference values are the project's closed-form fixture (kx = 3, ky = 4 1/m, h = 0.2 m,
rho = 0.01 m), not a dissertation table.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from continuumkit import geometry
from continuumkit.experiments.registry import Progress, register
from continuumkit.kinematics import ConstantCurvatureSegment, integrate_centerline
from continuumkit.result import Result

_FIXTURE_SOURCE = "closed-form fixture (kx = 3, ky = 4 1/m, h = 0.2 m, rho = 0.01 m)"
_FIXTURE = {
    "tip_x_m": 0.07355163,
    "tip_y_m": -0.05516372,
    "tip_z_m": 0.16829420,
    "cable_0_length_m": 0.192,
    "cable_1_length_m": 0.209196,
    "cable_2_length_m": 0.198804,
}


def _random_curvatures(rng: np.random.Generator, n: int) -> np.ndarray:
    """Curvatures up to 30 1/m, with exact zero and near-zero magnitudes mixed in."""
    k = rng.uniform(-30.0, 30.0, size=(n, 2))
    k[0] = 0.0
    scales = np.array([1e-12, 1e-9, 1e-6, 1e-3])
    k[1 : 1 + len(scales)] = rng.normal(size=(len(scales), 2)) * scales[:, None]
    return k


def _cable_polyline_length(seg: ConstantCurvatureSegment, kappa, n_steps: int) -> np.ndarray:
    rod = integrate_centerline([kappa[0], kappa[1], 0.0], seg.length, n_steps)
    theta = seg.cable_angles
    offsets = seg.cable_radius * np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], 1)
    pts = rod.positions[:, None, :] + np.einsum("kij,nj->kni", rod.rotations, offsets)
    return np.linalg.norm(np.diff(pts, axis=0), axis=-1).sum(axis=0)


def _figure(seg: ConstantCurvatureSegment, curvatures: np.ndarray):
    from continuumkit import plotting as plt

    fig = plt.figure(figsize=(5.5, 5))
    ax = fig.add_subplot(projection="3d")
    theta = seg.cable_angles
    for kappa in curvatures:
        rod = integrate_centerline([kappa[0], kappa[1], 0.0], seg.length, 60)
        p = rod.positions * 1e3
        (line,) = ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=2.5)
        for th in theta:
            off = seg.cable_radius * np.array([np.cos(th), np.sin(th), 0.0])
            c = (rod.positions + rod.rotations @ off) * 1e3
            ax.plot(c[:, 0], c[:, 1], c[:, 2], lw=0.8, color=line.get_color(), alpha=0.7)
        tip = seg.tip_pose(kappa)[:3, 3] * 1e3
        ax.scatter(*tip, color=line.get_color(), marker="o")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title("Constant-curvature arcs with their three cables")
    return fig


@register("cc-fixture")
def run(quick: bool, seed: int, progress: Progress) -> Result:
    rng = np.random.default_rng(seed)
    n_random = 200 if quick else 5000
    n_cable_checks = 5 if quick else 50
    seg = ConstantCurvatureSegment(length=0.2, cable_radius=0.01, n_cables=3)
    total = 4
    progress(0, total, "fixture")

    tip = seg.tip_pose([3.0, 4.0])[:3, 3]
    lengths = seg.cable_lengths([3.0, 4.0])
    measured = {
        "tip_x_m": tip[0],
        "tip_y_m": tip[1],
        "tip_z_m": tip[2],
        "cable_0_length_m": lengths[0],
        "cable_1_length_m": lengths[1],
        "cable_2_length_m": lengths[2],
    }
    progress(1, total, "closed form vs scipy expm")

    kappa = _random_curvatures(rng, n_random)
    closed = seg.tip_pose(kappa)
    twists = geometry.hat(np.concatenate([kappa, np.zeros((n_random, 1))], axis=1))
    ref = np.empty_like(closed)
    for i in range(n_random):
        M = np.zeros((4, 4))
        M[:3, :3] = twists[i] * seg.length
        M[2, 3] = seg.length
        ref[i] = scipy.linalg.expm(M)
    expm_error = np.abs(closed - ref).max()
    progress(2, total, "cable lengths vs polyline")

    # the straight configuration plus random bends (the near-zero ones are covered by expm)
    picks = np.concatenate([kappa[:1], kappa[-(n_cable_checks - 1) :]])
    cable_error = 0.0
    for k in picks:
        # Richardson extrapolation of the O(ds^2) polyline length to O(ds^4)
        coarse = _cable_polyline_length(seg, k, 1000)
        fine = _cable_polyline_length(seg, k, 2000)
        polyline = (4.0 * fine - coarse) / 3.0
        cable_error = max(cable_error, np.abs(polyline - seg.cable_lengths(k)).max())
    progress(3, total, "rod integration vs closed form")

    rod_error = 0.0
    for k in picks:
        rod = integrate_centerline([k[0], k[1], 0.0], seg.length, 20)
        rod_error = max(rod_error, np.abs(rod.tip_pose - seg.tip_pose(k)).max())
    progress(4, total, "done")

    metrics = dict(measured)
    metrics["tip_pose_error_vs_expm_max"] = expm_error
    metrics["cable_length_error_vs_polyline_max_m"] = cable_error
    metrics["rod_tip_error_vs_closed_form_max"] = rod_error
    return Result(
        name="cc-fixture",
        metrics=metrics,
        published=dict(_FIXTURE),
        sources={k: _FIXTURE_SOURCE for k in _FIXTURE},
        matched=frozenset(_FIXTURE),
        # the fixture is quoted to 6 decimals (cables): half a unit in the last place is ~2.5e-6
        tolerances={k: 5e-6 for k in _FIXTURE},
        figures={"arcs": _figure(seg, np.array([[3.0, 4.0], [-8.0, 2.0], [0.0, -10.0]]))},
        tables={
            "checks": [
                {
                    "check": "tip pose vs scipy.linalg.expm",
                    "configurations": n_random,
                    "max abs error": expm_error,
                },
                {
                    "check": "cable length vs polyline (Richardson, 1000/2000 steps)",
                    "configurations": n_cable_checks,
                    "max abs error": cable_error,
                },
                {
                    "check": "rod integrator (20 steps) vs closed form",
                    "configurations": n_cable_checks,
                    "max abs error": rod_error,
                },
            ]
        },
        notes=(
            "Reference values are the closed-form fixture (not a dissertation table). "
            "The cable reference is the length of the cable's path around the integrated rod, "
            "measured as a polyline and Richardson-extrapolated; its residual error is "
            "discretisation, not model error."
        ),
        params={"n_random": n_random, "n_cable_checks": n_cable_checks},
    )
