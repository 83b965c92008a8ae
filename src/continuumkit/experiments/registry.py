"""The experiment registry: name -> function that reproduces one published experiment.

An experiment is ``fn(quick: bool, seed: int, progress: Progress) -> Result``. ``quick=True`` is
a reduced run that finishes in seconds (what the tests use); ``quick=False`` is the published
setup. Nothing is tuned per seed, and published numbers enter only ``Result.published``.
"""

from __future__ import annotations

import fnmatch
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from continuumkit.experiments.result import Result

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


def register(name: str, description: str):
    """Decorator that registers an experiment function under ``name``."""

    def wrap(fn):
        if name in _REGISTRY:
            raise ValueError(f"experiment {name!r} is registered twice")
        _REGISTRY[name] = Experiment(name, description, fn)
        return fn

    return wrap


def names() -> list[str]:
    """Registered experiment names, sorted."""
    return sorted(_REGISTRY)


def describe(name: str) -> str:
    """One-line description of an experiment."""
    return _get(name).description


def select(pattern: str | None = None) -> list[str]:
    """Names matching a shell-style pattern (``"ogpoe-*"``); all names when pattern is None."""
    if pattern is None:
        return names()
    return [n for n in names() if fnmatch.fnmatchcase(n, pattern)]


def _get(name: str) -> Experiment:
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"unknown experiment {name!r}; known: {', '.join(names()) or 'none'}"
        ) from None


def run(name: str, quick: bool = False, seed: int = 0, progress: Progress | None = None) -> Result:
    """Run one registered experiment and return its :class:`Result` (wall time filled in)."""
    exp = _get(name)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    t0 = time.perf_counter()
    result = exp.fn(bool(quick), seed, progress or _no_progress)
    if not isinstance(result, Result):
        raise TypeError(f"experiment {name!r} returned {type(result).__name__}, not Result")
    result.wall_time_s = time.perf_counter() - t0
    result.seed, result.quick = seed, bool(quick)
    return result
