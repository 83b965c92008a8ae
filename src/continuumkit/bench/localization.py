"""Magnet localizer solve rate (cold grid-search start and warm start from the last pose)."""

from __future__ import annotations

import time

import numpy as np

from continuumkit.bench import BenchResult, median_time, register
from continuumkit.localization import (
    MagnetLocalizer,
    ring_magnet_moment,
    sensor_array,
    simulate_readings,
)


@register("magnet-localizer")
def bench(quick: bool) -> list[BenchResult]:
    sensors, moment = sensor_array(), ring_magnet_moment()
    loc = MagnetLocalizer(sensors, moment)
    p, u = np.array([0.02, 0.03, 0.2]), np.array([0.0, 0.6, 0.8])
    B = simulate_readings(p, u, moment, sensors, noise=30e-9, rng=0)
    t0 = time.perf_counter()
    first = loc.solve(B)
    compile_s = time.perf_counter() - t0
    # the next sample: the tip moved 0.5 mm
    B2 = simulate_readings(p + 5e-4, u, moment, sensors, noise=30e-9, rng=1)
    repeats = 3 if quick else 7
    t_warm = median_time(lambda: loc.solve(B2, initial_guess=first), repeats, 10)
    t_cold = median_time(lambda: loc.solve(B2), repeats, 2)
    return [
        BenchResult(
            "magnet localizer, warm start",
            1.0 / t_warm,
            "solves/s",
            compile_s=compile_s,
            repeats=repeats,
        ),
        BenchResult(
            "magnet localizer, cold (grid search + LM)", 1.0 / t_cold, "solves/s", repeats=repeats
        ),
    ]
