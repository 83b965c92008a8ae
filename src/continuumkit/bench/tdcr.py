"""Tendon-driven robot solves on the benchmark's reference robot (targets: Cosserat cold
<= 0.3 ms, warm-started along a trajectory <= 0.06 ms), beside the benchmark's reference
implementation when one is built.

The reference (SvenLilge/tdcr-modeling, C++) is not part of this package: build the driver in
``benchmarks/tdcr_reference`` beside a checkout of it and point ``CONTINUUMKIT_TDCR_REFERENCE``
at the executable; its Cosserat solves on the same load cases are then timed in the same run.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import time

from continuumkit.bench import BenchResult, median_time, register
from continuumkit.kinematics import TendonDrivenRobot
from continuumkit.kinematics.tendon_robot import KERNELS

#: the load cases (tensions [N], tip force [N]): tendon loads alone, then with a tip force
_TENDONS = [[4.0, 0, 0, 0, 2.0, 0], [2.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 3.0, 0, 0]]
_LOADED = [
    ([2.0, 0, 0, 0, 1.0, 0], [0.05, 0.0, 0.0]),
    ([1.0, 0, 0, 0, 0.5, 0], [0.0, -0.1, 0.0]),
    ([0, 2.0, 0, 0, 0, 1.0], [0.02, -0.05, 0.03]),
]


def _reference_times(cases) -> list[float] | None:
    """The reference implementation's Cosserat solve times on the cases [s], or None."""
    exe = os.environ.get("CONTINUUMKIT_TDCR_REFERENCE")
    if not exe:
        return None
    lines = "".join(
        " ".join(f"{v:.17g}" for v in [*tau, *force, 0.0, 0.0, 0.0]) + "\n" for tau, force in cases
    )
    out = subprocess.run([exe], input=lines, capture_output=True, text=True, check=True).stdout
    return [float(row.split()[5]) for row in out.splitlines() if row.startswith("cosserat ")]


@register("tdcr")
def bench(quick: bool) -> list[BenchResult]:
    robot = TendonDrivenRobot.reference()
    t0 = time.perf_counter()
    KERNELS.wait()
    compile_s = time.perf_counter() - t0
    repeats = 5 if quick else 11
    number = 20 if quick else 100

    def cold(cases):
        def run():
            for tau, force in cases:
                robot.solve(tau, tip_force=force)

        return median_time(run, repeats=repeats, number=number // 4 + 1) / len(cases)

    tendon_cases = [(tau, [0.0, 0.0, 0.0]) for tau in _TENDONS]
    t_tendons, t_loaded = cold(tendon_cases), cold(_LOADED)
    iterations = statistics.mean(robot.solve(t, tip_force=f).iterations for t, f in _LOADED)
    # a trajectory: tensions ramping at 1 N/s and a tip force, sampled at 100 Hz
    steps = 100
    ramp = [[1.0 + 0.01 * k, 0, 0, 0, 0.5 + 0.005 * k, 0] for k in range(steps + 1)]
    force = [0.05, 0.0, 0.0]

    def trajectory():
        shape = robot.solve(ramp[0], tip_force=force)
        t = time.perf_counter()
        for tau in ramp[1:]:
            shape = robot.solve(tau, tip_force=force, initial_guess=shape)
        return (time.perf_counter() - t) / steps

    t_warm = statistics.median(trajectory() for _ in range(repeats))
    q = robot.solve(_TENDONS[0]).tendon_displacements
    t_cc = median_time(lambda: robot.constant_curvature(q), repeats=repeats, number=number)
    ref = _reference_times(tendon_cases + _LOADED)
    split = len(tendon_cases)
    ref_ms = (
        (None, None)
        if ref is None
        else (1e3 * statistics.mean(ref[:split]), 1e3 * statistics.mean(ref[split:]))
    )
    missing = "" if ref else "; no reference built (CONTINUUMKIT_TDCR_REFERENCE unset)"
    cold_rows = (  # what loads, its time, the reference's, a note
        (
            "tendon loads",
            t_tendons,
            ref_ms[0],
            "no Newton iteration: the base loads follow from the global balance",
        ),
        (
            "tendon loads and a tip force",
            t_loaded,
            ref_ms[1],
            f"{iterations:.1f} Newton iterations on average",
        ),
    )
    return [
        *(
            BenchResult(
                name=f"TDCR Cosserat solve, {loads} (cold)",
                value=t * 1e3,
                unit="ms/solve",
                target=0.3,
                higher_is_better=False,
                compile_s=compile_s,
                baseline="reference implementation (C++, same cases)" if ref else None,
                baseline_value=base,
                repeats=repeats,
                notes=note + missing,
            )
            for loads, t, base, note in cold_rows
        ),
        BenchResult(
            name="TDCR Cosserat solve, warm-started along a trajectory (tip force)",
            value=t_warm * 1e3,
            unit="ms/solve",
            target=0.06,
            higher_is_better=False,
            baseline="cold solves",
            baseline_value=t_loaded * 1e3,
            repeats=repeats,
        ),
        BenchResult(
            name="TDCR constant curvature from tendon displacements",
            value=t_cc * 1e3,
            unit="ms/solve",
            higher_is_better=False,
            repeats=repeats,
        ),
    ]
