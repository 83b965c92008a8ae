"""Batched constant-curvature tip poses (target >= 1e5 configurations/s on one core)."""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg

from continuumkit import geometry
from continuumkit.bench import BenchResult, median_time, register
from continuumkit.kinematics import ConstantCurvatureSegment


@register("cc-tip-poses")
def bench(quick: bool) -> list[BenchResult]:
    rng = np.random.default_rng(0)
    batch = 10_000 if quick else 100_000
    seg = ConstantCurvatureSegment(length=0.2, cable_radius=0.01)
    kappa = rng.uniform(-30, 30, size=(batch, 2))

    t0 = time.perf_counter()
    seg.tip_pose(kappa)  # first call compiles for this batch shape
    compile_s = time.perf_counter() - t0
    t_batch = median_time(lambda: seg.tip_pose(kappa), repeats=5 if quick else 11)

    # baseline in the same run: scipy.linalg.expm of the 4x4 twist, one configuration at a time
    n_ref = 200 if quick else 1000
    W = geometry.hat(np.concatenate([kappa[:n_ref], np.zeros((n_ref, 1))], axis=1)) * seg.length

    def reference():
        for i in range(n_ref):
            M = np.zeros((4, 4))
            M[:3, :3], M[2, 3] = W[i], seg.length
            scipy.linalg.expm(M)

    t_ref = median_time(reference, repeats=3)
    single = np.array([3.0, 4.0])
    seg.tip_pose(single)
    t_single = median_time(lambda: seg.tip_pose(single), repeats=5, number=200)
    return [
        BenchResult(
            name=f"CC tip poses, batch of {batch} (public API)",
            value=batch / t_batch,
            unit="configurations/s",
            target=1e5,
            compile_s=compile_s,
            baseline="scipy.linalg.expm per configuration",
            baseline_value=n_ref / t_ref,
            repeats=5 if quick else 11,
        ),
        BenchResult(
            name="CC tip pose, single configuration (public API)",
            value=t_single * 1e6,
            unit="us/call",
            higher_is_better=False,
            baseline="scipy.linalg.expm",
            baseline_value=t_ref / n_ref * 1e6,
            repeats=5,
            notes="dominated by argument checks and the NumPy/JAX boundary",
        ),
    ]
