import itertools
import warnings

import numpy as np
import pytest

from _references.ctr import reference_solve
from continuumkit import geometry
from continuumkit.errors import ConvergenceError, ConvergenceWarning
from continuumkit.kinematics import ConcentricTubeRobot, Tube
from continuumkit.kinematics.ctr_continuation import joint_steps, secant_predictor

# CTR equilibria against the reference, seeded cold solves: CI runs them again with the CPU
# features limited to AVX2
pytestmark = pytest.mark.statistical

HOME_BETA = np.array([-0.12, -0.10, -0.08])
HOME_TIP = np.array([0.0, -0.0557090412, 0.1030038017])


@pytest.fixture(scope="module", params=["auto", pytest.param("jax", marks=pytest.mark.slow)])
def robot(request):
    """The reference robot on the default backend (numba kernels) and, in the slow suite, on
    JAX (test_ctr_backends.py compares the two in the default suite)."""
    return ConcentricTubeRobot.reference(backend=request.param)


def _reference(robot, beta, alpha, F=None, M=None, x0=None):
    F = np.zeros(3) if F is None else np.asarray(F, dtype=float)
    M = np.zeros(3) if M is None else np.asarray(M, dtype=float)
    return reference_solve(robot.tubes, np.asarray(beta), np.asarray(alpha), F, M, x0)


def _reference_unknowns(robot, shape):
    """Our shooting vector in the reference's unknowns (m_xy(0) in N m, not scaled)."""
    n = robot.n_tubes
    return np.concatenate([shape.shooting[:n], shape.shooting[n:] * np.sum(robot._k)])


def _check_against_reference(robot, beta, alpha, F=None, M=None):
    shape = robot.solve(beta, alpha, tip_force=F, tip_moment=M)
    assert shape.converged
    ref_tip, sol, ref_energy = _reference(robot, beta, alpha, F, M)
    if not sol.success:
        # the reference's basin of attraction, not ours: start it next to our answer (a skip
        # here would let the comparison pass unchecked wherever the CPU's rounding moved it)
        ref_tip, sol, ref_energy = _reference(
            robot, beta, alpha, F, M, x0=_reference_unknowns(robot, shape) + 1e-3
        )
        assert sol.success
    if np.linalg.norm(shape.tip_position - ref_tip) >= 1e-6:
        # The BVP has several solutions here and the reference's zero guess found another one.
        # Ours must be a solution of the reference's equations too (SciPy from a slightly
        # perturbed copy comes back to it; the basins are narrow, from 5 % away it may find a
        # third), and without load the lower-energy one (the default guess relaxes the tubes
        # from their untwisted state, see _torsion_guess).
        x0 = _reference_unknowns(robot, shape) + 1e-3
        ref_tip, sol, energy = _reference(robot, beta, alpha, F, M, x0=x0)
        assert sol.success
        if F is None and M is None:
            assert energy < ref_energy
    assert np.linalg.norm(shape.tip_position - ref_tip) < 1e-6
    return shape


def _random_configs(robot, n, seed):
    betas, alphas = robot.sample_joints(n, seed)
    return list(zip(betas, alphas, strict=True))


@pytest.mark.parametrize("i", range(3))
def test_matches_the_scipy_reference_without_load(robot, i):
    beta, alpha = _random_configs(robot, 3, 11)[i]
    _check_against_reference(robot, beta, alpha)


def test_matches_the_scipy_reference_with_tip_force_and_moment(robot):
    beta, alpha = _random_configs(robot, 1, 12)[0]
    _check_against_reference(robot, beta, alpha, F=[0.05, -0.1, 0.02])
    _check_against_reference(robot, beta, alpha, M=[0.002, -0.001, 0.0005])
    _check_against_reference(
        robot, HOME_BETA, [0.3, -0.4, 1.0], F=[-0.2, 0.1, -0.3], M=[0.0, 0.001, -0.001]
    )


def test_cold_solves_find_the_lower_energy_equilibrium(robot):
    # with large relative rotations the BVP has several solutions; Newton from zero torsion
    # often lands on a higher-energy one (~18 % of random configurations), the default guess
    # on the one reached by relaxing the tubes from their untwisted state
    betas, alphas = robot.sample_joints(12, 11)
    compared = 0
    for b, a in zip(betas, alphas, strict=True):
        default = robot.solve(b, a)
        from_zero = robot.solve(b, a, initial_guess=np.zeros(robot.n_tubes + 2))
        assert default.converged and from_zero.converged
        if np.linalg.norm(default.tip_position - from_zero.tip_position) < 1e-6:
            continue
        energies = []
        for shape in (default, from_zero):  # each confirmed a root by the reference
            x0 = _reference_unknowns(robot, shape) + 1e-3
            ref_tip, sol, energy = _reference(robot, b, a, x0=x0)
            assert sol.success and np.linalg.norm(ref_tip - shape.tip_position) < 1e-6
            energies.append(energy)
        assert energies[0] < energies[1]
        compared += 1
    assert compared >= 2  # the sample holds configurations with several equilibria


def test_two_and_four_tube_robots_match_the_reference():
    def tube(od, idia, ls, lc, kappa):
        return Tube.from_poisson_ratio(
            youngs_modulus=60e9,
            poisson_ratio=0.33,
            outer_diameter=od,
            inner_diameter=idia,
            straight_length=ls,
            curved_length=lc,
            curvature=kappa,
        )

    two = ConcentricTubeRobot(
        [tube(1.0e-3, 0.8e-3, 0.15, 0.05, 15.0), tube(1.4e-3, 1.1e-3, 0.08, 0.05, 8.0)]
    )
    _check_against_reference(two, [-0.06, -0.03], [0.2, 1.7], F=[0.02, 0.0, 0.0])
    four = ConcentricTubeRobot(
        [
            tube(0.6e-3, 0.4e-3, 0.20, 0.05, 20.0),
            tube(0.9e-3, 0.7e-3, 0.15, 0.06, 12.0),
            tube(1.2e-3, 1.0e-3, 0.10, 0.06, 8.0),
            tube(1.6e-3, 1.3e-3, 0.08, 0.04, 5.0),
        ]
    )
    _check_against_reference(four, [-0.1, -0.07, -0.05, -0.04], [0.0, 0.8, -0.5, 2.0])


# -- analytic checks ------------------------------------------------------------------------


def test_reference_robot_home_tip(robot):
    shape = robot.solve(HOME_BETA, np.zeros(3))
    assert shape.converged
    assert np.linalg.norm(shape.tip_position - HOME_TIP) < 1e-7
    assert shape.arclength[-1] == pytest.approx(0.13)


def test_straight_tubes_give_a_straight_line():
    tubes = [
        Tube(0.9e-3, 0.8e-3, 60e9, 23e9, 0.2, 0.05, 0.0),
        Tube(1.2e-3, 1.0e-3, 60e9, 23e9, 0.1, 0.05, 0.0),
    ]
    shape = ConcentricTubeRobot(tubes).solve([-0.1, -0.05], [0.3, -1.0])
    assert shape.converged
    np.testing.assert_allclose(shape.positions[:, :2], 0.0, atol=1e-15)
    np.testing.assert_allclose(shape.positions[:, 2], shape.arclength, atol=1e-15)
    np.testing.assert_allclose(shape.torsion, 0.0, atol=1e-15)


def test_rotating_all_tubes_together_rotates_the_shape_rigidly(robot):
    beta, alpha = _random_configs(robot, 1, 13)[0]
    base = robot.solve(beta, alpha)
    for delta in (0.7, -2.0):
        turned = robot.solve(beta, alpha + delta)
        Rz = geometry.rot_z(delta)
        np.testing.assert_allclose(turned.positions, base.positions @ Rz.T, atol=1e-12)
        np.testing.assert_allclose(turned.tip_rotation, Rz @ base.tip_rotation, atol=1e-10)


def test_aligned_tubes_form_the_planar_arc_chain(robot):
    fine = ConcentricTubeRobot(robot.tubes, n_steps=512, backend=robot.backend)
    rng = np.random.default_rng(14)
    betas, _ = robot.sample_joints(3, rng)
    for beta in [*betas, HOME_BETA]:
        shape = fine.solve(beta, np.zeros(3))
        # closed form: on each interval the curvature about x is sum k kappa / sum k
        k = np.array([t.bending_stiffness for t in robot.tubes])
        kap = np.array([t.curvature for t in robot.tubes])
        ends = beta + np.array([t.length for t in robot.tubes])
        cs = beta + np.array([t.straight_length for t in robot.tubes])
        cuts = sorted({0.0, ends.max(), *[x for x in np.r_[ends, cs] if 0 < x < ends.max()]})
        T = np.eye(4)
        for a, b in itertools.pairwise(cuts):
            mid = 0.5 * (a + b)
            present, curved = mid < ends, (mid < ends) & (mid > cs)
            ux = np.sum(k * kap * curved) / np.sum(k * present)
            T = T @ geometry.se3_exp((b - a) * np.array([0, 0, 1, ux, 0, 0]))
        assert np.linalg.norm(shape.tip_position - T[:3, 3]) < 1e-9
        assert abs(shape.tip_position[0]) < 1e-15  # planar: bending toward -y only
        np.testing.assert_allclose(shape.torsion, 0.0, atol=1e-12)


def test_tip_converges_with_the_step_count(robot):
    double = ConcentricTubeRobot(robot.tubes, n_steps=2 * robot.n_steps, backend=robot.backend)
    for beta, alpha in _random_configs(robot, 3, 15):
        a, b = robot.solve(beta, alpha), double.solve(beta, alpha)
        assert a.converged and b.converged
        assert np.linalg.norm(a.tip_position - b.tip_position) < 1e-6


def test_boundary_conditions_and_moment_balance(robot):
    beta, alpha = _random_configs(robot, 1, 16)[0]
    F, M = np.array([0.1, -0.05, 0.02]), np.array([0.001, 0.0, -0.0005])
    shape = robot.solve(beta, alpha, tip_force=F, tip_moment=M)
    assert shape.converged and shape.residual <= robot.tol
    # m(s) = M + (p(L) - p(s)) x F for a tip load and no distributed load
    expected = M + np.cross(shape.tip_position - shape.positions, F)
    np.testing.assert_allclose(shape.moment, expected, atol=1e-9)
    # base: p = 0, R = Rz(psi_1), psi_i = alpha_i - beta_i u_iz(0)
    np.testing.assert_allclose(shape.positions[0], 0.0, atol=0)
    np.testing.assert_allclose(
        shape.rotations[0], geometry.rot_z(shape.tube_angles[0, 0]), atol=1e-15
    )
    np.testing.assert_allclose(shape.tube_angles[0], alpha - beta * shape.torsion[0], atol=1e-14)
    # free ends carry no torsion
    for i, t in enumerate(robot.tubes[1:], start=1):
        end = np.searchsorted(shape.arclength, beta[i] + t.length - 1e-12)
        assert abs(shape.torsion[end, i]) < 1e-8
    RtR = np.swapaxes(shape.rotations, 1, 2) @ shape.rotations
    np.testing.assert_allclose(RtR, np.broadcast_to(np.eye(3), RtR.shape), atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(shape.rotations), 1.0, atol=1e-13)


def test_tip_force_deflects_the_tip_along_the_force(robot):
    free = robot.solve(HOME_BETA, np.zeros(3))
    pushed = robot.solve(HOME_BETA, np.zeros(3), tip_force=[0.05, 0.0, 0.0], initial_guess=free)
    assert pushed.converged
    d = pushed.tip_position - free.tip_position
    assert d[0] > 1e-4  # moves with the force
    assert np.isfinite(pushed.positions).all()


# -- warm starts, batches, convergence reporting ------------------------------------------------


def test_warm_start_from_the_solution_takes_no_iterations(robot):
    beta, alpha = _random_configs(robot, 1, 17)[0]
    shape = robot.solve(beta, alpha)
    again = robot.solve(beta, alpha, initial_guess=shape)
    assert again.iterations == 0 and again.converged
    np.testing.assert_allclose(again.tip_position, shape.tip_position, atol=0)
    nearby = robot.solve(beta + 1e-3, alpha + 0.01, initial_guess=shape.shooting)
    assert nearby.converged and nearby.iterations <= 3


def test_broyden_warm_start_matches_a_cold_solve(robot):
    beta, alpha = _random_configs(robot, 1, 19)[0]
    prev = robot.solve(beta, alpha)
    assert prev.jacobian is not None and prev.jacobian.shape == (5, 5)
    for step in range(1, 6):  # a short trajectory, each solve warm-started from the last
        b, a = beta - 5e-4 * step, alpha + 0.01 * step
        warm = robot.solve(b, a, initial_guess=prev)
        cold = robot.solve(b, a)
        assert warm.converged and warm.residual <= robot.tol
        assert np.linalg.norm(warm.tip_position - cold.tip_position) < 1e-9
        prev = warm
    # a far jump: Broyden gives up, Newton takes over and converges to the same equilibrium.
    # (Far larger relative rotations have several equilibria - the CTR snapping regime - and a
    # warm start may then rightly find another one than a cold start.)
    far = robot.solve(HOME_BETA, [0.0, 0.8, -0.6], initial_guess=prev)
    assert far.converged and far.iterations > 0
    ref = robot.solve(HOME_BETA, [0.0, 0.8, -0.6])
    assert np.linalg.norm(far.tip_position - ref.tip_position) < 1e-9


def _secant(robot, guess, joints, wrench, x0):
    """The secant predictor a warm solve starts from (betas scaled as the robot scales them)."""
    steps = joint_steps(robot._step_scale, guess, joints, wrench)
    return secant_predictor(guess, x0, steps)


def test_secant_predictor_extrapolates_along_the_trajectory(robot):
    beta, alpha = _random_configs(robot, 1, 23)[0]
    step_b, step_a = np.array([-4e-4, -4e-4, -4e-4]), np.array([0.01, -0.02, 0.015])
    first = robot.solve(beta, alpha)
    assert first.previous is None and first.joints.shape == (2, 3)
    second = robot.solve(beta + step_b, alpha + step_a, initial_guess=first)
    np.testing.assert_array_equal(second.previous[2], first.shooting)
    b3, a3 = beta + 2 * step_b, alpha + 2 * step_a
    x_secant = _secant(robot, second, np.stack([b3, a3]), second.wrench, second.shooting)
    np.testing.assert_allclose(x_secant, 2 * second.shooting - first.shooting, rtol=1e-12)
    exact = robot.solve(b3, a3).shooting
    # on a straight joint path the secant guess is second-order accurate, the last solution
    # only first-order
    err_secant = np.max(np.abs(x_secant - exact))
    err_last = np.max(np.abs(second.shooting - exact))
    assert err_secant < 0.2 * err_last
    third = robot.solve(b3, a3, initial_guess=second)
    assert third.converged
    np.testing.assert_allclose(third.tip_position, robot.solve(b3, a3).tip_position, atol=1e-9)
    # no extrapolation for a step back against the last one (t is clipped to 0), when the tip
    # wrench changes, or back at the same joints
    back = np.stack([beta + step_b, alpha + step_a - np.array([0.03, 0.0, 0.0])])
    np.testing.assert_array_equal(
        _secant(robot, second, back, second.wrench, second.shooting), second.shooting
    )
    other_wrench = np.array([[0.0, 0.1, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(
        _secant(robot, second, np.stack([b3, a3]), other_wrench, second.shooting),
        second.shooting,
    )
    np.testing.assert_array_equal(
        _secant(robot, second, second.joints, second.wrench, second.shooting),
        second.shooting,
    )


def test_batched_tip_positions_equal_single_solves(robot):
    betas, alphas = robot.sample_joints(70, 18)  # more than one chunk
    tips, (conv, resid, _shooting) = robot.tip_positions(betas, alphas, return_info=True)
    assert tips.shape == (70, 3) and conv.all() and (resid <= robot.tol).all()
    for i in (0, 33, 69):
        np.testing.assert_allclose(
            tips[i], robot.solve(betas[i], alphas[i]).tip_position, atol=1e-9
        )
    F = np.array([0.0, 0.03, 0.0])
    loaded = robot.tip_positions(betas[:3], alphas[:3], tip_forces=F)
    np.testing.assert_allclose(
        loaded[1], robot.solve(betas[1], alphas[1], tip_force=F).tip_position, atol=1e-9
    )


def test_non_convergence_is_reported_never_nan(robot):
    stingy = ConcentricTubeRobot(robot.tubes, max_iterations=1, n_restarts=1, backend=robot.backend)
    beta, alpha = np.array([-0.045, -0.0235, -0.0043]), np.array([1.61, -2.41, -1.59])
    shape = stingy.solve(beta, alpha)
    assert not shape.converged
    assert np.isfinite(shape.residual) and shape.residual > stingy.tol
    assert np.isfinite(shape.positions).all() and np.isfinite(shape.tip_position).all()
    with pytest.raises(ConvergenceError, match="did not converge"):
        stingy.solve(beta, alpha, raise_on_failure=True)
    with pytest.warns(ConvergenceWarning):  # from zero: the batch's budgets do not suffice
        tips = stingy.tip_positions(beta[None], alpha[None], initial_guess=np.zeros(5))
    assert np.isfinite(tips).all()


def test_hard_configurations_converge_with_restarts(robot):
    # Newton from zero torsion stalls here (local minimum of |r|^2); the restarts find the root
    beta, alpha = np.array([-0.045, -0.0235, -0.0043]), np.array([1.61, -2.41, -1.59])
    zero = np.zeros(robot.n_tubes + 2)
    shape = robot.solve(beta, alpha, initial_guess=zero)
    assert shape.converged
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # from zero the batch's first pass fails too: its robust second pass solves it
        tips = robot.tip_positions(beta[None], alpha[None], initial_guess=zero)
    np.testing.assert_allclose(tips[0], shape.tip_position, atol=1e-9)
    assert robot.solve(beta, alpha).converged  # and from the default guess


def test_coarse_grid_changes_the_path_not_the_solution(robot):
    # cold solves iterate on a quarter of the grid and finish on the full one: what they return
    # is a root of the full grid's residual (a warm re-solve from it has nothing left to do)
    betas, alphas = robot.sample_joints(6, 5)
    for b, a in zip(betas, alphas, strict=True):
        cold = robot.solve(b, a)
        assert cold.converged and cold.residual <= robot.tol
        again = robot.solve(b, a, initial_guess=cold)
        assert again.iterations == 0  # already a root of the full-grid residual
        np.testing.assert_array_equal(again.tip_position, cold.tip_position)


# -- input validation --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("beta", "match"),
    [
        ([-0.12, -0.10, 0.01], "<= 0"),
        ([-0.10, -0.12, -0.08], "ordered"),
        ([-0.20, -0.10, -0.08], "end beyond"),
        ([-0.25, -0.20, -0.14], "reach past the base"),
        ([-0.12, -0.10], "shape"),
        ([-0.12, np.nan, -0.08], "finite"),
    ],
)
def test_joint_limits_are_validated(robot, beta, match):
    with pytest.raises(ValueError, match=match):
        robot.solve(beta, np.zeros(len(beta)))
    with pytest.raises(ValueError, match=match):  # float64 arrays take the control loop's path
        robot.solve(np.asarray(beta, dtype=float), np.zeros(len(beta)))


def test_the_fast_joint_check_agrees_with_the_general_one(robot):
    """float64 (N,) arrays are checked on Python floats; any other input by the general checks:
    both accept and reject the same joints, limits included (equal betas, equal tube ends)."""
    rng = np.random.default_rng(3)
    lengths = robot._lengths
    cases = [robot.sample_joints(1, rng)[0][0] for _ in range(200)]
    cases += [rng.uniform(-0.3, 0.02, 3) for _ in range(400)]
    cases += [np.array([-0.1, -0.1, -0.08]), np.array([0.0, 0.0, 0.0])]
    cases += [lengths[-1] - lengths - 0.01]  # every tube ends at the same place
    cases += [np.array([-0.12, -0.10, np.inf]), np.array([-np.inf, -0.1, -0.08])]
    alphas = [np.zeros(3), np.array([0.0, np.nan, 0.0]), np.array([np.inf, 0.0, 0.0])]
    accepted = 0
    for beta in cases:
        for alpha in alphas:
            outcomes = []
            for b, a in ((beta, alpha), (beta.tolist(), alpha.tolist())):
                try:
                    got = robot._joints(b, a, batched=False)
                    outcomes.append(("ok", got[0].tolist(), got[1].tolist()))
                except ValueError as exc:
                    outcomes.append(("error", str(exc)))
            assert outcomes[0] == outcomes[1], (beta, alpha)
            accepted += outcomes[0][0] == "ok"
    assert 200 <= accepted < len(cases) * len(alphas)


def test_other_bad_input(robot):
    with pytest.raises(ValueError, match="alpha"):
        robot.solve(HOME_BETA, [0.0, 0.0])
    with pytest.raises(ValueError, match="tip_force"):
        robot.solve(HOME_BETA, np.zeros(3), tip_force=[1.0, 2.0])
    with pytest.raises(ValueError, match="initial_guess"):
        robot.solve(HOME_BETA, np.zeros(3), initial_guess=np.zeros(3))
    with pytest.raises(ValueError, match="betas"):
        robot.tip_positions(HOME_BETA, np.zeros(3))
    with pytest.raises(ValueError, match="inner_diameter"):
        Tube(1e-3, 1.2e-3, 60e9, 23e9, 0.1, 0.05, 10.0)
    with pytest.raises(ValueError, match="youngs_modulus"):
        Tube(1e-3, 0.8e-3, -60e9, 23e9, 0.1, 0.05, 10.0)
    with pytest.raises(ValueError, match="straight_length"):
        Tube(1e-3, 0.8e-3, 60e9, 23e9, -0.1, 0.05, 10.0)
    with pytest.raises(ValueError, match="contain"):
        ConcentricTubeRobot([robot.tubes[2], robot.tubes[0]])
    with pytest.raises(TypeError, match="tubes"):
        ConcentricTubeRobot(["tube"])
    with pytest.raises(ValueError, match="poisson_ratio"):
        Tube.from_poisson_ratio(
            youngs_modulus=1e9,
            poisson_ratio=0.7,
            outer_diameter=1e-3,
            inner_diameter=0.0,
            straight_length=0.1,
            curved_length=0.0,
            curvature=0.0,
        )


def test_tube_properties():
    t = ConcentricTubeRobot.reference().tubes[0]  # (constructing compiles nothing)
    I = np.pi * (0.92e-3**4 - 0.80e-3**4) / 64
    assert t.second_moment == pytest.approx(I)
    assert t.bending_stiffness == pytest.approx(65e9 * I)
    assert t.torsional_stiffness == pytest.approx(65e9 / 2.64 * 2 * I)
    assert t.length == pytest.approx(0.25)
    assert t.shear_modulus == pytest.approx(65e9 / 2.64)


def test_integration_error_is_estimated_and_certified(robot):
    """A 1 N m tip moment on the 64-step grid: the shooting converges but the tip is ~1 mm off
    the fine-grid solution; the estimate sees it, converged says so, and the default solve
    refines the grid until the estimate meets tip_tolerance."""
    beta, alpha, M = [-0.12, -0.10, -0.08], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]
    fine = ConcentricTubeRobot(robot.tubes, n_steps=1024, backend=robot.backend).solve(
        beta, alpha, tip_moment=M
    )
    coarse = robot.solve(beta, alpha, tip_moment=M, refine=False)
    true_error = np.linalg.norm(coarse.tip_position - fine.tip_position)
    assert true_error > 5e-4  # the probe: the 64-step tip is ~1 mm off
    assert coarse.root_converged and not coarse.converged
    assert coarse.integration_error > 1e-4  # the estimate sees it
    refined = robot.solve(beta, alpha, tip_moment=M)
    assert refined.converged and refined.n_steps > 64
    assert refined.integration_error <= robot.tip_tolerance
    assert np.linalg.norm(refined.tip_position - fine.tip_position) < 2e-6


def test_the_estimate_tracks_the_true_integration_error(robot):
    rng = np.random.default_rng(4)
    betas, alphas = robot.sample_joints(6, rng)
    fine = ConcentricTubeRobot(robot.tubes, n_steps=512, backend=robot.backend)
    for b, a in zip(betas, alphas, strict=True):
        s = robot.solve(b, a)
        t = fine.solve(b, a, initial_guess=s.shooting)
        true = np.linalg.norm(s.tip_position - t.tip_position)
        assert s.converged and s.n_steps == 64  # typical configurations need no refinement
        assert 0.5 * true <= s.integration_error <= 5.0 * true + 1e-12


def test_the_start_of_a_cold_solve_can_be_chosen(robot):
    beta, alpha = np.array([-0.12, -0.10, -0.08]), np.array([0.0, 2.4, -2.0])
    lumped = robot.solve(beta, alpha, start="lumped")
    np.testing.assert_array_equal(lumped.tip_position, robot.solve(beta, alpha).tip_position)
    zero = robot.solve(beta, alpha, start="zero")
    np.testing.assert_array_equal(
        zero.tip_position, robot.solve(beta, alpha, initial_guess=np.zeros(5)).tip_position
    )
    assert lumped.converged and zero.converged
    with pytest.raises(ValueError, match="start must be"):
        robot.solve(beta, alpha, start="random")
    with pytest.raises(ValueError, match="not both"):
        robot.solve(beta, alpha, start="zero", initial_guess=lumped)


def test_the_conjugate_point_test_tells_the_equilibria_apart(robot):
    """At large relative rotations Newton from zero torsion reaches another equilibrium than the
    default start: the test calls the default one stable and the other unstable."""
    beta, alpha = np.array([-0.12, -0.10, -0.08]), np.array([0.0, -np.pi, -1.57])
    default = robot.solve(beta, alpha, check_stability=True)
    zero = robot.solve(beta, alpha, start="zero", check_stability=True)
    assert default.converged and zero.converged
    assert np.linalg.norm(default.tip_position - zero.tip_position) > 1e-3
    assert default.stable is True and zero.stable is False
    st = robot.stability(zero)
    assert st.min_determinant < 0 and 0 < st.conjugate_arclength <= zero.arclength[-1]
    home = robot.stability(robot.solve(beta, np.zeros(3)))
    assert home.stable and home.conjugate_arclength is None
    assert robot.solve(beta, np.zeros(3)).stable is None  # not checked unless asked


def test_continuation_reports_the_snap_instead_of_following_it(robot):
    beta = np.array([-0.12, -0.10, -0.08])
    angles = np.linspace(0.0, 2 * np.pi, 61)
    prev, flags, tips = None, [], []
    for a2 in angles:
        prev = robot.solve(beta, [0.0, a2, 0.0], initial_guess=prev)
        flags.append(prev.snapped)
        tips.append(prev.tip_position)
    assert flags[0] is None and flags[1] is None  # no history yet
    snaps = [k for k, f in enumerate(flags) if f]
    jumps = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    assert len(snaps) == 1  # exactly one snap in a full turn of tube 2
    k = snaps[0]
    assert jumps[k - 1] > 10 * np.median(jumps)  # it is the step where the tip jumps
    assert 180 < np.degrees(angles[k]) < 250
