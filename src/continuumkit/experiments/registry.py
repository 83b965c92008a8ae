"""The experiment registry: name -> function that reproduces one published experiment.

An experiment is ``fn(quick: bool, seed: int, progress: Progress) -> Result``. ``quick=True`` is
a reduced run that finishes in seconds (what the tests use); ``quick=False`` is the published
setup. Nothing is tuned per seed, and published numbers enter only ``Result.published``.
"""

from __future__ import annotations

import fnmatch
import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from continuumkit.experiments.catalog import CATALOG
from continuumkit.result import Result

__all__ = ["Experiment", "Progress", "describe", "names", "register", "run", "select"]


class Progress(Protocol):
    """Progress callback: ``progress(completed, total, message)``."""

    def __call__(self, completed: float, total: float, message: str = "") -> None: ...


def _no_progress(completed: float, total: float, message: str = "") -> None:
    return None


@dataclass(frozen=True)
class Experiment:
    name: str
    description: str
    fn: Callable[[bool, int, Progress], Result]


_REGISTRY: dict[str, Experiment] = {}


def register(name: str):
    """Decorator that registers an experiment function under ``name``.

    The name must be in [`CATALOG`][continuumkit.experiments.catalog.CATALOG], which holds its
    description and the module that registers it.
    """
    if name not in CATALOG:
        raise ValueError(f"experiment {name!r} is not in the catalog (experiments/catalog.py)")

    def wrap(fn):
        if name in _REGISTRY:
            raise ValueError(f"experiment {name!r} is registered twice")
        _REGISTRY[name] = Experiment(name, CATALOG[name].description, fn)
        return fn

    return wrap


def names() -> list[str]:
    """Experiment names, sorted (from the catalog: imports no experiment)."""
    return list(CATALOG)


def describe(name: str) -> str:
    """One-line description of an experiment (from the catalog: imports no experiment)."""
    _check_name(name)
    return CATALOG[name].description


def select(pattern: str | None = None) -> list[str]:
    """Names matching a shell-style pattern (``"ogpoe-*"``); all names when pattern is None."""
    if pattern is None:
        return names()
    return [n for n in names() if fnmatch.fnmatchcase(n, pattern)]


def _check_name(name) -> None:
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    if name not in CATALOG:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(names())}")


def _get(name: str) -> Experiment:
    """The registered experiment, importing its module on first use."""
    _check_name(name)
    if name not in _REGISTRY:
        importlib.import_module(f"continuumkit.experiments.{CATALOG[name].module}")
    if name not in _REGISTRY:
        raise RuntimeError(f"module {CATALOG[name].module!r} did not register experiment {name!r}")
    return _REGISTRY[name]


def run(name: str, quick: bool = False, seed: int = 0, progress: Progress | None = None) -> Result:
    """Run one registered experiment and return its `Result` (wall time filled in)."""
    exp = _get(name)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    t0 = time.perf_counter()
    result = exp.fn(bool(quick), seed, progress or _no_progress)
    if not isinstance(result, Result):
        raise TypeError(f"experiment {name!r} returned {type(result).__name__}, not Result")
    result.wall_time_s = time.perf_counter() - t0
    result.description = exp.description
    result.seed, result.quick = seed, bool(quick)
    return result
