"""Where a concentric tube robot's solves run: the numba kernels (compiled, or their interpreted
twin while they compile), the SIMD-lane batch, and the XLA programs.

[`ConcentricTubeRobot`][continuumkit.kinematics.concentric_tube.ConcentricTubeRobot] checks the
inputs and certifies the answers; the functions here take its arrays, call the backend its
``backend`` names and hand back NumPy arrays (`Solved` for one solve; a batch fills the arrays it
is given). The kernels themselves are in
[`cosserat_native`][continuumkit.kinematics.cosserat_native] (one configuration, and the batch),
[`cosserat_lanes`][continuumkit.kinematics.cosserat_lanes] (the batch four configurations at a
time) and [`cosserat_ctr`][continuumkit.kinematics.cosserat_ctr] (JAX). Layer: kinematics; JAX is
imported only by the ``"jax"`` backend and the stability test.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from continuumkit import native
from continuumkit.padding import padded_chunks

_CHUNK = 16  # configurations per vmapped batch solve (fixed size: compiled once)
_ROBUST_CHUNK = 1  # members per robust re-solve (vmapped, the slowest member would set the pace)
_INTERPRETED_BATCH = 8  # the largest batch "auto" solves interpreted while the kernels compile
_LANE_BATCH = 32  # the smallest batch that asks for the SIMD-lane kernels (cosserat_lanes)


def warm_up_kernels(kernels) -> None:
    """Call every entry kernel of [`cosserat_native`][continuumkit.kinematics.cosserat_native] once,
    so each compiles or loads from the cache (a one-tube robot: the argument types are those of
    every robot)."""
    P = np.array([[0.01], [0.008], [10.0], [0.05], [0.1]])
    restarts = np.zeros((1, 3))
    b, a, w = np.array([-0.02]), np.array([0.3]), np.zeros(3)
    x0, J0 = np.zeros(3), np.eye(3)
    x, J = np.empty(3), np.empty((3, 3))
    states, rot, s_nodes = np.empty((9, 17)), np.empty((9, 3, 3)), np.empty(9)
    kernels.solve(
        P,
        restarts,
        b,
        a,
        w,
        w,
        x0,
        J0,
        False,
        False,
        1e-10,
        20,
        8,
        4,
        4,
        x,
        J,
        states,
        rot,
        s_nodes,
    )
    _warm_batch(kernels)


def _warm_batch(kernels) -> None:
    """A one-tube batch of one configuration through ``kernels.batch``."""
    P = np.array([[0.01], [0.008], [10.0], [0.05], [0.1]])
    restarts = np.zeros((1, 3))
    b, a, w, x0 = np.array([-0.02]), np.array([0.3]), np.zeros(3), np.zeros(3)
    tips, xs, conv, rnorm = np.empty((1, 3)), np.empty((1, 3)), np.zeros(1, bool), np.empty(1)
    kernels.batch(
        P,
        restarts,
        b[None],
        a[None],
        w[None],
        w[None],
        x0[None],
        np.zeros(1, bool),
        1e-10,
        20,
        8,
        8,
        4,
        2,
        tips,
        xs,
        conv,
        rnorm,
    )


def warm_up_lane_kernels(kernels) -> None:
    """Compile (or load) the SIMD-lane batch of
    [`cosserat_lanes`][continuumkit.kinematics.cosserat_lanes], with LLVM's SLP vectorizer on: its
    4-tuples become AVX vectors."""
    with native.slp_vectorizer():
        _warm_batch(kernels)


#: the kernel modules the solver's kernels call (their sources version its cache)
_NATIVE_DEPENDS = (
    "continuumkit.kinematics.lanes",
    "continuumkit.kinematics.cosserat_rk4",
    "continuumkit.kinematics.cosserat_shooting",
)
#: the numba kernels of the CTR model, served by their interpreted twin until they are compiled
KERNELS = native.Kernels(
    "continuumkit.kinematics.cosserat_native",
    f"{__name__}:warm_up_kernels",
    depends=_NATIVE_DEPENDS,
)
#: the batch in SIMD lanes (the same answers, ~1.7x as fast), compiled after KERNELS
LANE_KERNELS = native.Kernels(
    "continuumkit.kinematics.cosserat_lanes",
    f"{__name__}:warm_up_lane_kernels",
    depends=("continuumkit.kinematics.cosserat_native", *_NATIVE_DEPENDS),
)


class Root(NamedTuple):
    """The shooting root of one solve."""

    x: np.ndarray
    converged: bool
    iterations: int
    residual: float
    jacobian: np.ndarray


class Solved(NamedTuple):
    """One solve's answer, whichever backend gave it."""

    root: Root
    states: np.ndarray
    s_nodes: np.ndarray
    n_used: int
    rotations: np.ndarray
    tip_error: float


def kernels(backend: str, configurations: int = 1):
    """The native kernels a robot with this ``backend`` calls for that many configurations: with
    "auto", a batch larger than a few waits for the compiled kernels (it would take longer
    interpreted, ~50 ms a configuration, than compiling does)."""
    if backend == "python":
        return KERNELS.interpreted()
    if backend == "numba" or configurations > _INTERPRETED_BATCH:
        return KERNELS.wait()
    return KERNELS.get()


def batch_kernel(backend: str, configurations: int):
    """The native batch kernel: the SIMD lanes once compiled (a batch of _LANE_BATCH or more
    starts their compilation, once the solver's kernels are ready), else the scalar kernel; both
    give the same answers to the bit."""
    scalar = kernels(backend, configurations)
    if backend != "python" and KERNELS.ready and configurations >= _LANE_BATCH:
        lanes = LANE_KERNELS.compiled()
        if lanes is not None:
            return lanes.batch
    return scalar.batch


def solve_native(robot, b, a, F, M, x0, J0, has_guess, warm: bool) -> Solved:
    """One configuration on the numba kernels (`cosserat_native.solve`)."""
    N, nx = robot.n_steps, robot.n_tubes + 2
    x, J = np.empty(nx), np.empty((nx, nx))
    states = np.empty((N + 1, 15 + 2 * robot.n_tubes))
    rotations, s_nodes = np.empty((N + 1, 3, 3)), np.empty(N + 1)
    conv, its, res, n_used, err = kernels(robot.backend).solve(
        robot._P,
        robot._restarts,
        b,
        a,
        F,
        M,
        np.ascontiguousarray(x0, dtype=float),
        np.ascontiguousarray(J0, dtype=float),
        bool(has_guess),
        warm,
        robot.tol,
        robot.max_iterations,
        robot._restart_budget,
        robot._coarse_steps,
        robot._half_steps,
        x,
        J,
        states,
        rotations,
        s_nodes,
    )
    root = Root(x, bool(conv), int(its), float(res), J)
    return Solved(root, states, s_nodes, int(n_used), rotations, float(err))


def batch(robot, b, a, F, M, x0, has_guess, tips, x, conv, rnorm) -> None:
    """A batch on the robot's backend; tips, x, conv and rnorm are filled in place."""
    if robot.backend == "jax":
        batch_jax(robot, b, a, F, M, x0, has_guess, tips, x, conv, rnorm)
        return
    run_batch_kernel(
        batch_kernel(robot.backend, b.shape[0]),
        robot,
        b,
        a,
        F,
        M,
        x0,
        has_guess,
        tips,
        x,
        conv,
        rnorm,
    )


def run_batch_kernel(kernel, robot, b, a, F, M, x0, has_guess, tips, x, conv, rnorm) -> None:
    """Call a native batch kernel (``cosserat_native.batch`` or ``cosserat_lanes.batch``) on the
    robot's parameters and settings; tips, x, conv, rnorm are filled in place."""
    kernel(
        robot._P,
        robot._restarts,
        b,
        a,
        F,
        M,
        x0,
        has_guess,
        robot.tol,
        robot.max_iterations,
        robot._restart_budget,
        robot.n_steps,
        robot._coarse_steps,
        robot._jacobian_steps,
        tips,
        x,
        conv,
        rnorm,
    )


def settings(robot):
    """The static settings of the robot's XLA programs (one compilation per distinct value)."""
    from continuumkit.kinematics.cosserat_ctr import Settings

    return Settings(
        robot.n_tubes,
        robot.n_steps,
        robot.tol,
        robot.max_iterations,
        robot.n_restarts,
        robot._restart_budget,
    )


def jax_params(robot) -> dict:
    """The robot's parameters as the XLA programs take them (device arrays)."""
    import jax.numpy as jnp

    import continuumkit.runtime  # noqa: F401  (float64 before the arrays)

    names = ("k", "c", "kappa", "ls", "lengths", "restarts")
    arrays = (robot._k, robot._c, robot._kappa, robot._ls, robot._lengths, robot._restarts)
    return {n: jnp.asarray(v) for n, v in zip(names, arrays, strict=True)}


def programs(robot):
    """The robot's compiled XLA programs (`cosserat_ctr.compiled_programs`)."""
    from continuumkit.kinematics.cosserat_ctr import compiled_programs

    return compiled_programs(robot._static)


def solve_jax(robot, b, a, F, M, x0, J0, has_guess, warm: bool) -> Solved:
    """One configuration on the XLA programs."""
    out = (programs(robot).solve_warm if warm else programs(robot).solve)(
        robot._params, b, a, F, M, x0, J0, has_guess
    )
    # one np.asarray per output: several times cheaper than jax.device_get of the tuple
    r = out.root
    root = Root(
        np.asarray(r.x),
        bool(r.converged),
        int(r.iterations),
        float(r.residual),
        np.asarray(r.jacobian),
    )
    return Solved(
        root,
        np.asarray(out.states),
        np.asarray(out.s_nodes),
        int(out.n_used),
        np.asarray(out.rotations),
        float(out.tip_error),
    )


def batch_jax(robot, b, a, F, M, x0, has_guess, tips, x, conv, rnorm) -> None:
    """The batch on the XLA programs: vmapped coarse-to-fine solves in fixed-size chunks
    (compiled once), then the members they leave unconverged (~11 % of random configurations)
    one by one with restarts; tips, x, conv, rnorm are filled in place."""
    from continuumkit.kinematics.cosserat_ctr import BatchMember

    compiled = programs(robot)
    stages = (
        (np.arange(b.shape[0]), _CHUNK, compiled.batch),
        (None, _ROBUST_CHUNK, compiled.batch_robust),
    )
    for idx, size, fn in stages:
        idx = np.flatnonzero(~conv) if idx is None else idx
        for rows, j in padded_chunks(idx.size, size):
            sub, pad = idx[j[:rows]], idx[j]
            out = fn(robot._params, b[pad], a[pad], F[pad], M[pad], x0[pad], has_guess[pad])
            out = BatchMember(*(np.asarray(o)[: sub.size] for o in out))
            better = out.converged | (out.residual < rnorm[sub])
            sub = sub[better]
            tips[sub], x[sub] = out.tip[better], out.x[better]
            conv[sub], rnorm[sub] = out.converged[better], out.residual[better]


def stability_determinants(robot, shape):
    """The conjugate-point test's determinants along the arc and their arc lengths (XLA)."""
    test = programs(robot).stability  # imports cosserat_ctr: float64 before any array
    import jax.numpy as jnp

    b, a = shape.joints
    F, M = shape.wrench
    dets, s = test(
        robot._params,
        jnp.asarray(shape.shooting),
        jnp.asarray(b),
        jnp.asarray(a),
        jnp.asarray(F),
        jnp.asarray(M),
    )
    return np.asarray(dets), np.asarray(s)
