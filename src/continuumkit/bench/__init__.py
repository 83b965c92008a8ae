"""Speed benchmarks: medians over repeats, compile time apart, a baseline from the same run.

Run with ``continuumkit bench`` (or ``python -m benchmarks`` in a checkout). Benchmarks are
never part of the test suite's pass/fail: speed depends on the machine.

Layer: the reproduction. Imports the models, the methods, the simulators and the
experiments' settings.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import continuumkit.runtime  # noqa: F401  (float64 and the compile cache, before any JAX)

__all__ = ["BenchResult", "cases", "median_time", "register", "run_all"]


@dataclass(frozen=True)
class BenchResult:
    """One measured rate or time, with its target and the baseline measured beside it."""

    name: str
    value: float
    unit: str
    target: float | None = None
    higher_is_better: bool = True
    compile_s: float | None = None
    baseline: str | None = None
    baseline_value: float | None = None
    repeats: int = 0
    notes: str = ""

    @property
    def meets_target(self) -> bool | None:
        if self.target is None:
            return None
        return self.value >= self.target if self.higher_is_better else self.value <= self.target

    @property
    def speedup(self) -> float | None:
        """How many times better than the baseline (for rates: value / baseline)."""
        if not self.baseline_value:
            return None
        if self.higher_is_better:
            return self.value / self.baseline_value
        return self.baseline_value / self.value

    def to_dict(self) -> dict:
        d = asdict(self)
        d["meets_target"], d["speedup"] = self.meets_target, self.speedup
        return d


def median_time(fn: Callable[[], object], repeats: int = 7, number: int = 1) -> float:
    """Median over ``repeats`` of the mean wall time of ``number`` calls of fn [s]."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times)


_CASES: dict[str, Callable[[bool], list[BenchResult]]] = {}


def register(name: str):
    """Register ``fn(quick) -> list[BenchResult]`` as a benchmark case."""

    def wrap(fn):
        _CASES[name] = fn
        return fn

    return wrap


def cases() -> list[str]:
    _load()
    return sorted(_CASES)


def run_all(pattern: str | None = None, quick: bool = False) -> list[BenchResult]:
    """Run every registered case (or those matching a shell-style pattern)."""
    import fnmatch

    _load()
    out: list[BenchResult] = []
    for name in sorted(_CASES):
        if pattern is None or fnmatch.fnmatchcase(name, pattern):
            out.extend(_CASES[name](quick))
    return out


def _load() -> None:
    from continuumkit.bench import (  # noqa: F401
        cable_dynamics,
        concentric_tube,
        constant_curvature,
        jacobian_control,
        localization,
        ogpoe,
        ogpoe_stream,
        online_learner,
        segmentation,
        startup,
        tdcr,
    )
