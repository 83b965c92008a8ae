"""continuumkit: modeling, estimation and control of continuum robots.

Subpackages load on first use (``continuumkit.kinematics``, ``ck.learning``, ...), so
``import continuumkit`` and the command line's ``--help`` stay fast. The first JAX-using import
applies the process-wide settings of [`continuumkit.runtime`][continuumkit.runtime]: float64
(``jax_enable_x64``) and the persistent compilation cache.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_SUBPACKAGES = (
    "control",
    "dynamics",
    "experiments",
    "geometry",
    "io",
    "kinematics",
    "learning",
    "localization",
    "playback",
    "runtime",
    "sim",
    "vision",
)

__all__ = ["__version__", *_SUBPACKAGES]


def __getattr__(name: str):
    if name in _SUBPACKAGES:
        module = importlib.import_module(f"continuumkit.{name}")
        globals()[name] = module  # later lookups skip this hook
        return module
    raise AttributeError(f"module 'continuumkit' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_SUBPACKAGES))
