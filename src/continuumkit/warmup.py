"""Compile ahead of time: run the library's real-time entry points and the experiments once, so
their XLA programs land in the persistent compilation cache (see
[`continuumkit.runtime`][continuumkit.runtime]) and the numba kernels in theirs (see
[`continuumkit.native`][continuumkit.native]).

``continuumkit warmup`` runs every task; ``--only PATTERN`` a shell-style selection of names
(``"lib:*"``, ``"exp:ogpoe-*"``). A ``lib:`` task calls one part of the library on the shapes
its documentation names (the reference CTR, 21-D OGPoE inputs with M = 50, 640 x 480 frames);
an ``exp:`` task runs that experiment's quick version, which compiles exactly what
``continuumkit reproduce --quick`` will use. Programs for other shapes (your own robot's tube
count, another input dimension) compile on first use and are cached from then on.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Callable

import numpy as np

__all__ = ["names", "run", "select"]


def _constant_curvature() -> None:
    from continuumkit.kinematics import ConstantCurvatureSegment, PiecewiseConstantCurvatureRobot

    seg = ConstantCurvatureSegment(length=0.2, cable_radius=0.01, n_cables=3)
    seg.curvature_from_cable_lengths(seg.cable_lengths([3.0, 4.0]))
    seg.tip_pose([3.0, 4.0])
    robot = PiecewiseConstantCurvatureRobot([seg, seg])
    robot.tip_pose([[3.0, 4.0], [-2.0, 1.0]])
    robot.tip_jacobian([[3.0, 4.0], [-2.0, 1.0]])


def _ctr() -> None:
    from continuumkit.kinematics import ConcentricTubeRobot
    from continuumkit.kinematics.ctr_solvers import KERNELS, LANE_KERNELS

    KERNELS.wait()  # the numba kernels (the default backend), compiled or loaded
    LANE_KERNELS.wait()  # the batch's SIMD lanes
    for backend in ("numba", "jax"):
        robot = ConcentricTubeRobot.reference(backend=backend)
        shape = robot.solve([-0.12, -0.10, -0.08], [0.0, 0.0, 0.0])
        robot.solve(
            [-0.12, -0.10, -0.08], [0.0, 0.5, -0.5], tip_force=[0, 0.05, 0], initial_guess=shape
        )
        robot.tip_positions(*robot.sample_joints(8, rng=0))
    robot.stability(shape)


def _online_jacobian() -> None:
    from continuumkit.control import OnlineJacobian

    est = OnlineJacobian(np.eye(3, 4), orientation="tangent")
    z = np.array([0.0, 0.0, 1.0])
    est.command(np.full(3, 1e-3), step_limit=500.0)
    est.update(np.full(4, 1e-3), np.full(3, 1e-3), z, np.array([0.0, 0.6, 0.8]))


def _cable_dynamics() -> None:
    from continuumkit.dynamics import (
        CableDrivenModel,
        HighGainObserver,
        ReferenceIntegralController,
    )

    model = CableDrivenModel()
    obs = HighGainObserver(model, gain=80.0)
    obs.reset(np.full(3, 0.295), np.zeros(3))
    x_hat = obs.update(np.full(3, 0.295), np.zeros(3), [2.0, 0.5, 0.5], 1 / 150)
    ctrl = ReferenceIntegralController(model, integral_gain=50.0, windup_limit=0.1)
    ctrl.reset()
    ctrl.update([0.1, 0.0], np.full(3, 0.295), np.zeros(3), x_hat=[x_hat[0], x_hat[1]])


def _cable_loop() -> None:
    from continuumkit.dynamics import (
        CableDrivenModel,
        ControlLoop,
        HighGainObserver,
        QuasiStaticController,
        ReferenceIntegralController,
    )
    from continuumkit.loop import run_loop
    from continuumkit.sim.cable_robot import CableRobotPlant, CableRobotRig

    model = CableDrivenModel()
    plant = CableRobotPlant()
    targets = np.tile([0.1, 0.0], (3, 1))
    for ctrl, obs in (
        (QuasiStaticController(model), None),
        (ReferenceIntegralController(model), HighGainObserver(model)),
    ):
        rig = CableRobotRig(plant, ctrl.pretension)
        pull0 = np.full(3, ctrl.pretension)
        run_loop(rig, ControlLoop(ctrl, targets, rig.initial, pull0, obs, dt=plant.dt))


def _magnet() -> None:
    from continuumkit.localization import (
        MagnetLocalizer,
        ring_magnet_moment,
        sensor_array,
        simulate_readings,
    )

    sensors, moment = sensor_array(), ring_magnet_moment()
    readings = simulate_readings([0.01, 0.02, 0.1], [0.0, 0.0, 1.0], moment, sensors, noise=0.0)
    MagnetLocalizer(sensors, moment).solve(readings)


def _ogpoe() -> None:
    from continuumkit.learning import OGPoE

    rng = np.random.default_rng(0)
    X = rng.uniform(-1.0, 1.0, size=(1024, 21))
    y = np.sin(X[:, :3]).sum(axis=1)
    for mode in ("shared", "published"):  # the default, and the source's method
        model = OGPoE(num_inducing=50, cluster_size=1e3, seed=0, mode=mode)
        # one update per padded batch size (32 is the smallest); the shared mode's reservoir
        # fit and posterior are padded to the reservoir's size: one program each, compiled by
        # the first batch
        pos = 0
        for n in (128, 128, 64, 32):
            model.partial_fit(X[pos : pos + n], y[pos : pos + n])
            pos += n
        for n in (1, 2, 3, 5, 9, 17, 33, 65, 129):  # one prediction per padded query count
            model.predict(X[:n])


#: image sizes (width, height) whose segmentation programs ``warmup`` compiles
SEGMENTATION_IMAGE_SIZES = ((640, 480), (320, 240))


def _segmentation() -> None:
    from continuumkit.sim import scenes
    from continuumkit.vision import ColorRangeBackground, segment_robot
    from continuumkit.vision.raster import KERNELS

    # the segmentation's kernels (distance image, band pixels, the energy and its gradient):
    # with them a frame runs no JAX program, so there are no per-band-size programs to compile
    # (warm_up_bands compiles those of the JAX energy, which serves only if they fail to compile)
    KERNELS.wait()
    bg = ColorRangeBackground()
    for size in SEGMENTATION_IMAGE_SIZES:
        ds = scenes.make_dataset("orthogonal", n_images=2, seed=0, image_size=size)
        for frame in ds.frames:
            segment_robot(frame.image, frame.prior, ds.camera, background=bg.mask(frame.image))


_LIBRARY: dict[str, Callable[[], None]] = {
    "lib:constant-curvature": _constant_curvature,
    "lib:ctr": _ctr,
    "lib:online-jacobian": _online_jacobian,
    "lib:cable-dynamics": _cable_dynamics,
    "lib:cable-loop": _cable_loop,
    "lib:magnet-localizer": _magnet,
    "lib:ogpoe": _ogpoe,
    "lib:segmentation": _segmentation,
}


def names() -> list[str]:
    """Every warm-up task: the library's first, then one per experiment."""
    from continuumkit.experiments import names as experiment_names

    return list(_LIBRARY) + [f"exp:{n}" for n in experiment_names()]


def select(pattern: str | None = None) -> list[str]:
    """Task names matching a shell-style pattern (all when None)."""
    return [n for n in names() if pattern is None or fnmatch.fnmatchcase(n, pattern)]


def run(name: str) -> None:
    """Run one warm-up task (its results are discarded; the compiled programs stay cached)."""
    if name in _LIBRARY:
        _LIBRARY[name]()
        return
    if not name.startswith("exp:"):
        raise ValueError(f"unknown warm-up task {name!r}; known: {', '.join(names())}")
    from continuumkit import experiments

    experiments.run(name[4:], quick=True, seed=0)
