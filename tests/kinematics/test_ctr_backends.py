"""The concentric-tube solvers agree whichever implementation runs them: the numba kernels
(compiled and interpreted) and the JAX programs solve the same equations with the same
iterations, so they must return the same equilibrium, iteration counts and certificates."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.kinematics import cosserat_native as cn
from continuumkit.kinematics import cosserat_rk4 as rk
from continuumkit.kinematics import cosserat_shooting as sh
from continuumkit.kinematics.cosserat_ctr import CosseratModel
from continuumkit.kinematics.ctr_solvers import KERNELS, LANE_KERNELS, run_batch_kernel

# the CTR backends agree (to the bit where claimed): CI runs them again with the CPU features
# limited to AVX2
pytestmark = pytest.mark.statistical


@pytest.fixture(scope="module")
def robots():
    KERNELS.wait()
    LANE_KERNELS.wait()
    return {b: ConcentricTubeRobot.reference(backend=b) for b in ("numba", "python", "jax")}


def _wrenches(rng):
    return rng.normal(0.0, 0.05, 3), rng.normal(0.0, 0.002, 3)


def _same(a, b, tip=1e-12, iterations=0):
    """Equal answers; ``iterations``: how far the iteration counts may differ (a residual that
    ends within rounding of ``tol`` may take one iteration more on one side)."""
    assert a.converged == b.converged and a.root_converged == b.root_converged
    assert abs(a.iterations - b.iterations) <= iterations
    np.testing.assert_allclose(a.tip_position, b.tip_position, rtol=0, atol=tip)
    np.testing.assert_allclose(a.shooting, b.shooting, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=tip)
    np.testing.assert_allclose(a.rotations, b.rotations, rtol=0, atol=1e-11)
    np.testing.assert_allclose(a.arclength, b.arclength, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a.integration_error, b.integration_error, rtol=1e-5, atol=1e-12)


def test_cold_solves_agree_with_and_without_tip_load(robots):
    rng = np.random.default_rng(3)
    betas, alphas = robots["numba"].sample_joints(12, rng=11)
    for i, (b, a) in enumerate(zip(betas, alphas, strict=True)):
        F, M = _wrenches(rng) if i % 2 else (None, None)
        shapes = {k: r.solve(b, a, tip_force=F, tip_moment=M) for k, r in robots.items()}
        _same(shapes["numba"], shapes["jax"], iterations=1)
        # the same code; equal to the bit where the CPU's libm and NumPy's cos / sin agree
        _same(shapes["numba"], shapes["python"], iterations=1)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-50.0, 50.0, allow_nan=False),
    st.floats(-0.3, 0.3, allow_nan=False),
)
def test_the_stage_angles_sine_and_cosine_equal_libm_to_rounding(th0, d):
    """The RK4 stages' cos / sin by angle addition from the step's first stage (a Taylor
    series of the difference below 0.25 rad, libm beyond) agree with np.cos / np.sin."""
    n = 2
    y = np.zeros(15 + 2 * n)
    curv = np.array([False, True])
    anchor, cs = np.zeros((3, n)), np.zeros(2 * n)
    y[13] = th0
    rk.angles(y, curv, n, anchor, cs, True)  # the step's first stage: libm at th0
    th = th0 + d
    y[13] = th
    rk.angles(y, curv, n, anchor, cs, False)
    c, s = cs[2], cs[3]
    ulps = 4 * np.finfo(float).eps  # libm's own error on both sides, and three roundings
    assert abs(c - np.cos(th)) <= ulps and abs(s - np.sin(th)) <= ulps
    if abs(th - th0) >= 0.25:  # the fallback is libm itself
        assert (c, s) == (np.cos(th), np.sin(th))


def test_the_stage_angles_fill_only_the_curved_tubes():
    n = 3
    y = np.zeros(15 + 2 * n)
    y[12:15] = [0.3, 1.1, -2.0]
    curv = np.array([False, True, True])
    anchor, cs = np.full((3, n), np.nan), np.full(2 * n, np.nan)
    rk.angles(y, curv, n, anchor, cs, True)
    # rows 2 i and 2 i + 1: cos and sin of tube i's angle
    np.testing.assert_array_equal(cs[2:], [np.cos(0.8), np.sin(0.8), np.cos(-2.3), np.sin(-2.3)])
    assert np.isnan(cs[:2]).all() and np.isnan(anchor[:, 0]).all()
    y[13:15] += [0.01, -0.2]  # a later stage: from the anchor, to rounding
    rk.angles(y, curv, n, anchor, cs, False)
    want = [np.cos(0.81), np.sin(0.81), np.cos(-2.5), np.sin(-2.5)]
    np.testing.assert_allclose(cs[2:], want, atol=1e-15)
    assert np.isnan(cs[:2]).all()


def test_warm_starts_along_a_trajectory_agree(robots):
    steps = 25
    traj_b = np.array([-0.12, -0.10, -0.08]) + np.linspace(0.0, -0.02, steps)[:, None]
    traj_a = np.linspace(0.0, 1.0, steps)[:, None] * np.array([0.5, -1.0, 1.5])
    prev = robots["numba"].solve(traj_b[0], traj_a[0])
    for b, a in zip(traj_b[1:], traj_a[1:], strict=True):
        # each backend takes the same step from the same shape (its Jacobian, its history)
        step = {k: r.solve(b, a, initial_guess=prev) for k, r in robots.items()}
        _same(step["numba"], step["jax"], tip=1e-10, iterations=1)
        _same(step["numba"], step["python"], tip=1e-10, iterations=1)
        assert step["numba"].snapped == step["jax"].snapped
        prev = step["numba"]


def test_batches_agree(robots):
    betas, alphas = robots["numba"].sample_joints(40, rng=5)
    forces = np.random.default_rng(0).normal(0.0, 0.03, (40, 3))
    tips_n, info_n = robots["numba"].tip_positions(betas, alphas, forces, return_info=True)
    tips_j, info_j = robots["jax"].tip_positions(betas, alphas, forces, return_info=True)
    np.testing.assert_array_equal(info_n.converged, info_j.converged)
    assert info_n.converged.all()
    np.testing.assert_allclose(tips_n, tips_j, rtol=0, atol=1e-12)
    # and each member is the single solve's equilibrium
    for i in range(0, 40, 8):
        shape = robots["numba"].solve(betas[i], alphas[i], tip_force=forces[i])
        np.testing.assert_allclose(shape.tip_position, tips_n[i], rtol=0, atol=1e-9)


def _raw_batch(kernel, robot, betas, alphas, forces, moments, x0, has_guess):
    B = betas.shape[0]
    tips, xs = np.empty((B, 3)), np.empty((B, robot.n_tubes + 2))
    conv, rnorm = np.zeros(B, dtype=bool), np.full(B, np.inf)
    run_batch_kernel(
        kernel, robot, betas, alphas, forces, moments, x0, has_guess, tips, xs, conv, rnorm
    )
    return tips, xs, conv, rnorm


@pytest.mark.parametrize("case", ["free", "loaded", "guessed", "two tubes"])
def test_the_lane_batch_is_the_scalar_batch_to_the_bit(robots, case):
    """The batch integrates four configurations in lockstep as 4-tuples that LLVM vectorizes;
    each lane performs the scalar kernels' floating-point operations in their order, so tips,
    shooting vectors, verdicts and residuals equal the scalar batch's to the bit: with padding
    lanes (41 is not a multiple of four), unconverged members and the pass with restarts
    (large random wrenches), initial guesses, and another tube count and grid."""
    robot = robots["numba"]
    if case == "two tubes":
        robot = ConcentricTubeRobot(robot.tubes[:2], backend="numba", n_steps=48)
    B, n = 41, robot.n_tubes
    rng = np.random.default_rng(11)
    betas, alphas = robot.sample_joints(B, rng=7)
    forces, moments = np.zeros((B, 3)), np.zeros((B, 3))
    x0, has_guess = np.zeros((B, n + 2)), np.zeros(B, dtype=bool)
    if case == "loaded":
        forces, moments = rng.normal(0.0, 0.5, (B, 3)), rng.normal(0.0, 0.02, (B, 3))
    if case == "guessed":
        x0, has_guess = rng.normal(0.0, 3.0, (B, n + 2)), np.ones(B, dtype=bool)
    args = (robot, betas, alphas, forces, moments, x0, has_guess)
    lanes = _raw_batch(LANE_KERNELS.wait().batch, *args)
    scalar = _raw_batch(cn.batch, *args)
    for a, b in zip(lanes, scalar, strict=True):
        np.testing.assert_array_equal(a, b)
    if case == "loaded":  # the restart pass and the unconverged verdicts were exercised
        assert 0 < lanes[2].sum() < B
    else:
        assert lanes[2].all()


@pytest.mark.parametrize("n_steps", [4, 8, 16, 64])
def test_the_lane_grids_are_the_scalar_grids(robots, n_steps):
    """lane_grid lays the lanes' grids side by side: the same step lengths, stiffnesses and
    curved masks as grid's, to the bit, also when the intervals outnumber the steps (4); a
    step's stiffness is the sum of the tubes present at its midpoint (1 where none is)."""
    robot = robots["numba"]
    P, n = robot._P, robot.n_tubes
    betas, _ = robot.sample_joints(40, rng=2)
    betas[:4] = [[-0.1, -0.1, -0.1], [0.0, 0.0, 0.0], [-0.2, -0.05, 0.0], betas[4, ::-1]]
    cl = LANE_KERNELS.wait()
    h = np.empty((n_steps, cl.LANES))
    K = np.empty((n_steps, cl.LANES))
    cm = np.empty((n_steps, n, cl.LANES), dtype=bool)
    for first in range(0, 40, cl.LANES):
        members = np.arange(first, first + cl.LANES)
        cl.lane_grid(P, betas, members, n_steps, h, K, cm)
        for lane, b in enumerate(members):
            start, hb, Kb, curved = cn.make_grid(P, betas[b], n_steps)
            np.testing.assert_array_equal(h[:, lane], hb)
            np.testing.assert_array_equal(cm[:, :, lane], curved)
            np.testing.assert_array_equal(K[:, lane], Kb)
            present = (start + hb / 2)[:, None] < betas[b] + robot._lengths
            stiff = (present * P[cn.ROW_K]).sum(axis=1)
            np.testing.assert_allclose(Kb, np.where(stiff > 0, stiff, 1.0), rtol=1e-15)


def test_the_tangent_jacobian_is_the_derivative_of_the_residual(robots):
    """The hand-written tangent-linear equations against jax.jacfwd of the JAX residual (the
    same discrete map) and against central differences of the kernels' own residual."""
    robot = robots["jax"]
    model = CosseratModel(robot._static, robot._params)
    rng = np.random.default_rng(8)
    betas, alphas = robot.sample_joints(4, rng=2)
    for b, a in zip(betas, alphas, strict=True):
        F, M = _wrenches(rng)
        x = rng.normal(0.0, 3.0, 5)
        g = cn.make_grid(robot._P, b, robot.n_steps)
        r, J = np.empty(5), np.empty((5, 5))
        sh.residual_and_jacobian(robot._P, x, b, a, F, M, g, r, J)
        res = lambda z, b=b, a=a, F=F, M=M: model._residual(z, b, a, F, M)  # noqa: E731
        J_jax = np.asarray(jax.jacfwd(res)(jnp.asarray(x)))
        np.testing.assert_allclose(J, J_jax, rtol=1e-9, atol=1e-9 * np.abs(J_jax).max())
        np.testing.assert_allclose(r, np.asarray(res(jnp.asarray(x))), rtol=1e-10, atol=1e-12)
        h, tip, fd = 1e-6, np.empty(3), np.empty((5, 5))
        for j in range(5):
            rp, rm, e = np.empty(5), np.empty(5), np.eye(5)[j] * h
            cn.residual(robot._P, x + e, b, a, F, M, g, rp, tip)
            cn.residual(robot._P, x - e, b, a, F, M, g, rm, tip)
            fd[:, j] = (rp - rm) / (2 * h)
        np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_a_warm_solve_keeps_the_nodes_of_its_accepted_iterate(robots):
    """Broyden stores the nodes of each accepted iterate, so a warm solve skips integrating
    its answer again: they are the nodes an integration at the returned shooting gives."""
    robot = robots["numba"]
    b1, a0 = np.array([-0.121, -0.103, -0.08]), np.array([0.3, -0.2, 0.5])
    a = a0 + np.array([0.0, 0.05, -0.05])
    shape = robot.solve(b1, a0)
    g = cn.make_grid(robot._P, b1, robot.n_steps)
    F, M, nx, ny = np.zeros(3), np.zeros(3), 5, 21
    x, J, tip = np.empty(nx), np.empty((nx, nx)), np.empty(3)
    kept = np.full((robot.n_steps + 1, ny), np.nan)
    conv, its, _ = cn.broyden(
        robot._P, b1, a, F, M, g, shape.shooting, shape.jacobian, robot.tol, 6, x, J, tip, kept
    )
    assert conv and its >= 1
    again, y = np.empty_like(kept), np.empty(ny)
    cn.integrate(robot._P, x, b1, a, F, g, y, again)
    np.testing.assert_array_equal(kept, again)
    np.testing.assert_array_equal(tip, y[:3])
    warm = robot.solve(b1, a, initial_guess=shape)
    np.testing.assert_array_equal(warm.positions, again[: warm.positions.shape[0], :3])


def test_the_kernels_compile_once_for_every_robot_and_size(robots):
    """One machine-code specialization per kernel whatever the tube count, batch size, grid
    or wrench (a new one would be a compile in a real-time loop)."""
    two = ConcentricTubeRobot(robots["numba"].tubes[:2], backend="numba", n_steps=48)
    for robot in (robots["numba"], two):
        b, a = robot.sample_joints(41, rng=4)
        shape = robot.solve(b[0], a[0], tip_force=[0.0, 0.02, 0.0])
        robot.solve(b[1], a[1], initial_guess=shape)
        robot.solve(b[2], a[2], initial_guess=shape.shooting)
        for n in (1, 5, 9, 33, 41):  # 33 and 41 in SIMD lanes
            robot.tip_positions(b[:n], a[:n])
    assert len(cn.solve.signatures) == 1
    assert len(cn.batch.signatures) == 1
    assert len(LANE_KERNELS.wait().batch.signatures) == 1


def test_backend_is_validated():
    with pytest.raises(ValueError, match="backend"):
        ConcentricTubeRobot.reference(backend="cuda")


_FIRST_SOLVE = (
    "import sys\n"
    "import continuumkit as ck\n"
    "from continuumkit.kinematics.ctr_solvers import KERNELS\n"
    "r = ck.kinematics.ConcentricTubeRobot.reference()\n"
    "s = r.solve([-0.12, -0.10, -0.08], [0.0, 0.0, 0.0])\n"
    "print(s.converged, KERNELS.ready, 'jax' in sys.modules, repr(s.tip_position.tolist()))\n"
)


def _run(code, cache, timeout=120):
    env = {"CONTINUUMKIT_CACHE_DIR": str(cache), "PATH": ""}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout
    )
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_a_fresh_process_answers_before_the_kernels_compile():
    """Without compiled kernels (here the cache is off, so they compile in-process) the first
    solve runs interpreted, without importing JAX, and the process exits cleanly while the
    compilation is still running."""
    converged, ready, jax_loaded, tip = _run(_FIRST_SOLVE, "off").split(maxsplit=3)
    assert (converged, ready, jax_loaded) == ("True", "False", "False")
    home = ConcentricTubeRobot.reference(backend="numba").solve([-0.12, -0.10, -0.08], [0] * 3)
    np.testing.assert_allclose(eval(tip), home.tip_position, rtol=0, atol=1e-15)


@pytest.mark.slow
def test_the_kernels_compile_once_per_cache_and_load_from_it(tmp_path):
    """An empty cache: the first process answers interpreted and a compiler process fills the
    cache, which outlives it; the next process loads every kernel from the cache (numba's own
    hit and miss counts) before its first solve."""
    assert _run(_FIRST_SOLVE, tmp_path).split()[1] == "False"
    wait = (
        "from continuumkit.kinematics.ctr_solvers import KERNELS\n"
        "from continuumkit.kinematics import cosserat_native as cn\n"
        "KERNELS.wait()\n"
        "misses = lambda f: sum(f.stats.cache_misses.values())\n"
        "print(misses(cn.solve), misses(cn.batch))\n"
    )
    _run(wait, tmp_path, timeout=600)  # waits for the compiler (or compiles, if it died)
    assert len(list((tmp_path / "numba").glob("*.ready"))) == 1
    loaded = _run(_FIRST_SOLVE + wait, tmp_path).split()
    assert loaded[1] == "True"  # ready before the first solve: loaded from the cache
    assert loaded[-2:] == ["0", "0"]  # no kernel compiled in this process


def test_a_diverging_solve_is_reported_alike_compiled_and_interpreted(robots):
    """A load far beyond what the tubes carry: the integration overflows; both kernels report
    the failure (inf and nan handled as NumPy does, no exception, no warning)."""
    b, a = np.array([-0.12, -0.10, -0.08]), np.array([0.3, -0.5, 1.0])
    shapes = {
        k: robots[k].solve(b, a, tip_force=[1e9, 0.0, 0.0], tip_moment=[0.0, 1e9, 0.0])
        for k in ("numba", "python")
    }
    for shape in shapes.values():
        assert not shape.converged and not shape.root_converged
        assert np.isfinite(shape.shooting).all()
