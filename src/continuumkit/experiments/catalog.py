"""The experiments' names, modules and descriptions: the one place each is written.

Reading the catalog imports nothing but this module (no JAX, no models), so ``continuumkit
list`` and ``--help`` stay fast;
[`continuumkit.experiments.registry`][continuumkit.experiments.registry] imports an experiment's
module only when it is run.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CATALOG", "Entry"]


@dataclass(frozen=True)
class Entry:
    """One experiment: its name, the module that registers it, one line on what it measures."""

    name: str
    module: str
    description: str


_ENTRIES = (
    Entry(
        "cable-disturbance",
        "cable_disturbance",
        "cable-driven robot: final tip error under an unknown tip payload, without and with "
        "observer-based integral control",
    ),
    Entry(
        "cable-step",
        "cable_step",
        "cable-driven robot: tip error and time lead of the dynamic and kineto-static models "
        "on open-loop 6 N steps",
    ),
    Entry(
        "cc-fixture",
        "cc_fixture",
        "constant-curvature tip pose and cable lengths vs independent references",
    ),
    Entry(
        "ctr-shapes",
        "ctr_shapes",
        "concentric tube robot shapes, home tip, convergence over the workspace",
    ),
    Entry(
        "growing-reach-channel",
        "growing_reach",
        "growing robot reaches targets in a branching channel",
    ),
    Entry(
        "growing-reach-free",
        "growing_reach",
        "growing robot reaches five targets, magnet localizer feedback",
    ),
    Entry(
        "growing-spiral",
        "growing_spiral",
        "growing robot follows a spiral with online Jacobian corrections",
    ),
    Entry(
        "ogpoe-ctr-free",
        "ogpoe_ctr",
        "online learning of CTR tip positions in free space: analytic vs learned vs hybrid "
        "tip prediction",
    ),
    Entry(
        "ogpoe-ctr-obstacle",
        "ogpoe_ctr",
        "online learning of CTR tip positions, obstacle on the first pass: analytic vs "
        "learned vs hybrid tip prediction",
    ),
    Entry(
        "ogpoe-sarcos",
        "ogpoe_sarcos",
        "OGPoE on inverse dynamics (SARCOS or a simulated arm), lambda/M sweeps",
    ),
    Entry(
        "ogpoe-trajectories",
        "ogpoe_trajectories",
        "OGPoE on time-correlated arm trajectories, tested on other trajectories (nMSE against "
        "offline SGPR and an exact GP)",
    ),
    Entry(
        "ogpoe-sinc",
        "ogpoe_sinc",
        "OGPoE on the sinc toy: fused vs nearest / mixture / single expert RMSE",
    ),
    Entry(
        "segmentation-ctr",
        "segmentation",
        "segment a concentric tube robot from its kinematic prior (Table 5.2, synthetic images)",
    ),
)

#: name -> entry, sorted by name
CATALOG: dict[str, Entry] = {e.name: e for e in sorted(_ENTRIES, key=lambda e: e.name)}
