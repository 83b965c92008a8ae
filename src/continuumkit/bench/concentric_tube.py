"""Concentric tube robot solves: warm-started, cold and batched, against the SciPy reference.

Targets: warm-started solve <= 1 ms median, cold <= 20 ms,
batched ``tip_positions`` >= 2000 configurations/s. The baseline is the independent SciPy
reference of the test suite (``tests/_references/ctr.py``), measured in the same run when the
benchmarks run from a checkout.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from continuumkit.bench import BenchResult, median_time, register
from continuumkit.kinematics import ConcentricTubeRobot


def _reference_solver():
    """The test suite's SciPy reference, when a checkout is at hand (else None)."""
    for root in (Path.cwd(), Path(__file__).resolve().parents[3]):
        tests = root / "tests"
        if (tests / "_references" / "ctr.py").exists():
            if str(tests) not in sys.path:
                sys.path.insert(0, str(tests))
            from _references.ctr import reference_solve

            return reference_solve
    return None


@register("ctr-solve")
def bench(quick: bool) -> list[BenchResult]:
    robot = ConcentricTubeRobot.reference()
    n_batch = 128 if quick else 1000
    betas, alphas = robot.sample_joints(n_batch, 0)
    repeats = 3 if quick else 7

    # compile once for each path, timed apart
    t0 = time.perf_counter()
    robot.solve(betas[0], alphas[0])
    compile_single = time.perf_counter() - t0
    t0 = time.perf_counter()
    robot.tip_positions(betas[:2], alphas[:2])
    compile_batch = time.perf_counter() - t0

    # cold: the default initial guess, a fresh configuration each call
    cold = [robot.solve(b, a) for b, a in zip(betas[:20], alphas[:20], strict=True)]
    counter = {"k": 0}

    def cold_step():
        k = counter["k"] = (counter["k"] + 1) % 20
        robot.solve(betas[k], alphas[k])

    t_cold = median_time(cold_step, repeats, 5)

    # warm: a smooth trajectory (0.1 mm and < 0.5 deg per step), each solve started from the last
    steps = 200
    traj_b = np.array([-0.12, -0.10, -0.08]) + np.linspace(0.0, -0.02, steps)[:, None]
    traj_a = np.linspace(0.0, 1.0, steps)[:, None] * np.array([0.5, -1.0, 1.5])
    state = {"prev": robot.solve(traj_b[0], traj_a[0]), "k": 0}

    def warm_step():
        k = state["k"] = (state["k"] + 1) % steps
        state["prev"] = robot.solve(traj_b[k], traj_a[k], initial_guess=state["prev"])

    t_warm = median_time(warm_step, repeats, steps // 4)

    tips = robot.tip_positions(betas, alphas)
    t_batch = median_time(lambda: robot.tip_positions(betas, alphas), max(2, repeats // 2))

    results = []
    reference = _reference_solver()
    t_ref = None
    note = "baseline unavailable: run from a checkout for the SciPy reference"
    if reference is not None:
        n_ref = 2 if quick else 5
        t0 = time.perf_counter()
        errs, failed, other = [], 0, 0
        for b, a, tip in zip(betas[:n_ref], alphas[:n_ref], tips[:n_ref], strict=True):
            ref_tip, sol, _ = reference(robot.tubes, b, a, np.zeros(3), np.zeros(3))
            if not sol.success:
                failed += 1
            elif np.linalg.norm(ref_tip - tip) > 1e-6:
                other += 1  # the reference's zero guess found another equilibrium
            else:
                errs.append(np.linalg.norm(ref_tip - tip))
        t_ref = (time.perf_counter() - t0) / n_ref
        worst = f"{max(errs):.1e} m" if errs else "n/a"
        note = (
            f"tip difference to the reference <= {worst} over {len(errs)} converged reference "
            f"solves on the same equilibrium ({failed} of {n_ref} did not converge from zero, "
            f"{other} found another equilibrium)"
        )

    mean_iters = float(np.mean([s.iterations for s in cold]))
    results.append(
        BenchResult(
            name="CTR solve, warm-started along a trajectory",
            value=t_warm * 1e3,
            unit="ms/solve",
            target=1.0,
            higher_is_better=False,
            compile_s=compile_single,
            baseline="SciPy reference, cold" if t_ref else None,
            baseline_value=t_ref * 1e3 if t_ref else None,
            repeats=repeats,
        )
    )
    results.append(
        BenchResult(
            name="CTR solve, cold (default initial guess)",
            value=t_cold * 1e3,
            unit="ms/solve",
            target=20.0,
            higher_is_better=False,
            compile_s=compile_single,
            baseline="SciPy reference, cold" if t_ref else None,
            baseline_value=t_ref * 1e3 if t_ref else None,
            repeats=repeats,
            notes=f"{mean_iters:.1f} Newton iterations on average; {note}",
        )
    )
    results.append(
        BenchResult(
            name=f"CTR tip_positions, batch of {n_batch}, cold",
            value=n_batch / t_batch,
            unit="configurations/s",
            target=2000.0,
            compile_s=compile_batch,
            baseline="SciPy reference" if t_ref else None,
            baseline_value=1.0 / t_ref if t_ref else None,
            repeats=max(2, repeats // 2),
        )
    )
    return results
