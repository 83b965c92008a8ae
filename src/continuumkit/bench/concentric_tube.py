"""Concentric tube robot solves: warm-started, cold and batched.

Targets: warm-started solve along a trajectory <= 0.15 ms median (a hand-tuned single-threaded
C++ shooting solver, J. Till's continuum Stewart-Gough tutorial, takes ~0.24 ms for six coupled
rods), cold <= 0.8 ms, batched ``tip_positions`` >= 20,000 configurations/s on one core. The
default backend (numba kernels) is measured against the JAX backend, the same algorithm on
XLA, in the same run; the independent SciPy reference of the test suite
(``tests/_references/ctr.py``) checks the tips when the benchmarks run from a checkout.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from continuumkit.bench import BenchResult, median_time, register
from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.kinematics.ctr_solvers import KERNELS, LANE_KERNELS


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


def _measure(robot, quick: bool) -> dict:
    """Compile times, then the warm, cold and batch figures of one backend."""
    n_batch = 128 if quick else 1000
    betas, alphas = robot.sample_joints(n_batch, 0)
    repeats = 3 if quick else 7
    out = {"repeats": repeats, "n_batch": n_batch}
    # compile (or load) once for each path, timed apart
    t0 = time.perf_counter()
    if robot.backend == "numba":
        KERNELS.wait()
        LANE_KERNELS.wait()  # the batch's SIMD lanes (else the scalar batch kernel runs)
    robot.solve(betas[0], alphas[0])
    out["compile_single"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    robot.tip_positions(betas[:2], alphas[:2])
    out["compile_batch"] = time.perf_counter() - t0

    # cold: the default initial guess, a fresh configuration each call
    cold = [robot.solve(b, a) for b, a in zip(betas[:20], alphas[:20], strict=True)]
    out["iterations"] = float(np.mean([s.iterations for s in cold]))
    out["integration_error"] = float(np.median([s.integration_error for s in cold]))
    counter = {"k": 0}

    def cold_step():
        k = counter["k"] = (counter["k"] + 1) % 20
        robot.solve(betas[k], alphas[k])

    out["cold"] = median_time(cold_step, repeats, 20)

    # warm: a smooth trajectory (0.1 mm and < 0.5 deg per step), each solve started from the last
    steps = 200
    traj_b = np.array([-0.12, -0.10, -0.08]) + np.linspace(0.0, -0.02, steps)[:, None]
    traj_a = np.linspace(0.0, 1.0, steps)[:, None] * np.array([0.5, -1.0, 1.5])
    state = {"prev": robot.solve(traj_b[0], traj_a[0]), "k": 0}

    def warm_step():
        k = state["k"] = (state["k"] + 1) % steps
        if k == 0:
            state["prev"] = robot.solve(traj_b[0], traj_a[0])
            return
        state["prev"] = robot.solve(traj_b[k], traj_a[k], initial_guess=state["prev"])

    out["warm"] = median_time(warm_step, repeats, steps)
    out["tips"] = robot.tip_positions(betas, alphas)
    out["batch"] = median_time(lambda: robot.tip_positions(betas, alphas), max(2, repeats // 2))
    out["betas"], out["alphas"] = betas, alphas
    return out


@register("ctr-solve")
def bench(quick: bool) -> list[BenchResult]:
    fast = _measure(ConcentricTubeRobot.reference(backend="numba"), quick)
    base = _measure(ConcentricTubeRobot.reference(backend="jax"), quick)
    same = float(np.max(np.abs(fast["tips"] - base["tips"])))
    repeats, n_batch = fast["repeats"], fast["n_batch"]

    reference = _reference_solver()
    note = "SciPy reference unavailable: run from a checkout"
    if reference is not None:
        n_ref = 2 if quick else 5
        t0 = time.perf_counter()
        errs, failed, other = [], 0, 0
        tubes = ConcentricTubeRobot.reference().tubes
        for b, a, tip in zip(
            fast["betas"][:n_ref], fast["alphas"][:n_ref], fast["tips"], strict=False
        ):
            ref_tip, sol, _ = reference(tubes, b, a, np.zeros(3), np.zeros(3))
            if not sol.success:
                failed += 1
            elif np.linalg.norm(ref_tip - tip) > 1e-6:
                other += 1  # the reference's zero guess found another equilibrium
            else:
                errs.append(np.linalg.norm(ref_tip - tip))
        t_ref = (time.perf_counter() - t0) / n_ref
        worst = f"{max(errs):.1e} m" if errs else "n/a"
        note = (
            f"SciPy reference {t_ref * 1e3:.0f} ms a solve, tips within {worst} over "
            f"{len(errs)} solves on the same equilibrium ({failed} of {n_ref} did not converge "
            f"from zero, {other} found another equilibrium)"
        )
    common = (
        f"numba kernels against the JAX programs (the same algorithm) in the same run; batch "
        f"tips equal to {same:.0e} m; median tip integration error "
        f"{fast['integration_error']:.1e} m (certified <= 1e-6 m); compile_s: loading the "
        "cached kernels or compiling them"
    )
    solves = (  # name, timing key, target [ms], notes
        ("CTR solve, warm-started along a trajectory", "warm", 0.15, common),
        (
            "CTR solve, cold (default initial guess)",
            "cold",
            0.8,
            f"{fast['iterations']:.1f} Newton iterations on average; {note}",
        ),
    )
    return [
        *(
            BenchResult(
                name=name,
                value=fast[key] * 1e3,
                unit="ms/solve",
                target=target,
                higher_is_better=False,
                compile_s=fast["compile_single"],
                baseline="JAX backend",
                baseline_value=base[key] * 1e3,
                repeats=repeats,
                notes=notes,
            )
            for name, key, target, notes in solves
        ),
        BenchResult(
            name=f"CTR tip_positions, batch of {n_batch}, cold",
            value=n_batch / fast["batch"],
            unit="configurations/s",
            target=20000.0,
            compile_s=fast["compile_batch"],
            baseline="JAX backend",
            baseline_value=n_batch / base["batch"],
            repeats=max(2, repeats // 2),
        ),
    ]
