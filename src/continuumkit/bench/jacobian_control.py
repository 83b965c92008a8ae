"""Online Jacobian estimator update and resolved-rate control step (median microseconds)."""

from __future__ import annotations

import numpy as np

from continuumkit.bench import BenchResult, median_time, register
from continuumkit.control import BroydenJacobian, OnlineJacobian


@register("jacobian-control")
def bench(quick: bool) -> list[BenchResult]:
    rng = np.random.default_rng(0)
    J0 = rng.normal(size=(3, 4)) * 1e-2
    J_true = 1.3 * J0
    n = 200 if quick else 2000
    dqs = rng.normal(size=(n, 4)) * 1e-2
    dxs = dqs @ J_true.T
    t = np.array([0.0, 0.0, 1.0])
    repeats = 3 if quick else 7
    results = []
    for name, est, args in [
        ("OnlineJacobian update, position only", OnlineJacobian(J0, orientation=None), ()),
        ("OnlineJacobian update, tangent fused", OnlineJacobian(J0, orientation="tangent"), (t, t)),
        ("Broyden update (baseline)", BroydenJacobian(J0), ()),
    ]:
        k = {"i": 0}

        def step(est=est, args=args, k=k):
            i = k["i"] = (k["i"] + 1) % n
            est.update(dqs[i], dxs[i], *args)

        results.append(
            BenchResult(
                name,
                median_time(step, repeats, 200) * 1e6,
                "us",
                higher_is_better=False,
                repeats=repeats,
            )
        )
    est = OnlineJacobian(J0, orientation=None)
    dx = np.array([1e-3, -2e-3, 5e-4])
    t_cmd = median_time(lambda: est.command(dx, step_limit=0.1), repeats, 500)
    results.append(
        BenchResult(
            "resolved-rate control step (pinv)",
            t_cmd * 1e6,
            "us",
            higher_is_better=False,
            repeats=repeats,
        )
    )
    return results
