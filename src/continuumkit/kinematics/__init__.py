"""Models of shape: deterministic maps from actuation to backbone shape (no time, no noise).

Names load on first use: the concentric-tube robot (`ConcentricTubeRobot`) and the
tendon-driven robot's Cosserat model (`TendonDrivenRobot`) run on numba kernels and do not
import JAX, so a script that only solves them starts in a fraction of a second; the other
models are JAX (float64 and the compile cache of
[`continuumkit.runtime`][continuumkit.runtime] are applied when they load).

Holds: constant curvature (`constant_curvature`), rods (`rod`), concentric tubes
(`concentric_tube`, its types `ctr_types`, joint limits `ctr_joints`, continuation
`ctr_continuation`, backends `ctr_solvers`, the JAX model `cosserat_ctr`, the numba kernels
`cosserat_native` written once with the lane operations of `lanes`, and their SIMD batch
`cosserat_lanes`), tendon-driven robots (`tendon_robot`, its numba kernels `tdcr_native`), the
vine robot (`vine`). Layer: the models of shape. Imports the shared
machinery only (`geometry`, `roots`, `integrators`, `native`, ...); the methods, the simulators
and the experiments import it.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "BatchInfo": "ctr_types",
    "CTRShape": "ctr_types",
    "CTRStability": "ctr_types",
    "Tube": "ctr_types",
    "ConcentricTubeRobot": "concentric_tube",
    "ConstantCurvatureSegment": "constant_curvature",
    "PiecewiseConstantCurvatureRobot": "constant_curvature",
    "arc_from_cable_lengths": "constant_curvature",
    "RodShape": "rod",
    "integrate_centerline": "rod",
    "tube_surface": "rod",
    "VineRobot": "vine",
    "TDCRShape": "tendon_robot",
    "TendonDrivenRobot": "tendon_robot",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
        globals()[name] = value  # later lookups skip this hook
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
