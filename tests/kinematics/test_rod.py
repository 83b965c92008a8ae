import numpy as np
import pytest
from scipy.integrate import solve_ivp

from continuumkit import geometry
from continuumkit.kinematics import ConstantCurvatureSegment, integrate_centerline, tube_surface


@pytest.mark.parametrize("kappa", [(0.0, 0.0), (3.0, 4.0), (-25.0, 7.0), (1e-9, 0.0)])
@pytest.mark.parametrize("n_steps", [1, 7, 50])
def test_constant_curvature_equals_the_closed_form(kappa, n_steps):
    seg = ConstantCurvatureSegment(0.2, 0.01)
    rod = integrate_centerline([kappa[0], kappa[1], 0.0], 0.2, n_steps)
    np.testing.assert_allclose(rod.tip_pose, seg.tip_pose(kappa), atol=1e-13)
    # every grid point lies on the arc
    sub = ConstantCurvatureSegment(0.2 / n_steps, 0.01)
    np.testing.assert_allclose(rod.positions[1], sub.tip_pose(kappa)[:3, 3], atol=1e-14)


def test_constant_curvature_with_twist_is_a_helix():
    # u = [k, 0, tau]: a helix of curvature-vector norm |u|, closed form = se3_exp of the twist
    u = np.array([8.0, 0.0, 5.0])
    rod = integrate_centerline(u, 0.3, 13)
    xi = 0.3 * np.array([0, 0, 1, *u])
    np.testing.assert_allclose(rod.tip_pose, geometry.se3_exp(xi), atol=1e-13)


def _reference(u, length):
    """Tight solve_ivp of p' = R e3, R' = R hat(u(s)) with R stored row-major."""

    def rhs(s, y):
        R = y[3:].reshape(3, 3)
        return np.concatenate([R[:, 2], (R @ geometry.hat(u(s))).ravel()])

    y0 = np.concatenate([np.zeros(3), np.eye(3).ravel()])
    sol = solve_ivp(rhs, (0, length), y0, method="DOP853", rtol=1e-13, atol=1e-15)
    return sol.y[:3, -1], sol.y[3:, -1].reshape(3, 3)


def _u(s):
    return np.array([10.0 * np.sin(20.0 * s), 4.0 + 30.0 * s, 6.0 * np.cos(15.0 * s)])


def test_variable_curvature_matches_solve_ivp():
    p_ref, R_ref = _reference(_u, 0.25)
    rod = integrate_centerline(_u, 0.25, 200)
    np.testing.assert_allclose(rod.positions[-1], p_ref, atol=1e-10)
    np.testing.assert_allclose(rod.rotations[-1], R_ref, atol=1e-9)


def test_integrator_is_fourth_order():
    p_ref, _ = _reference(_u, 0.25)
    errors = [
        np.linalg.norm(integrate_centerline(_u, 0.25, n).positions[-1] - p_ref)
        for n in (10, 20, 40)
    ]
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(rates > 3.7), rates


def test_frames_stay_rotations_and_base_pose_moves_the_rod_rigidly():
    rod = integrate_centerline(_u, 0.25, 100)
    RtR = np.swapaxes(rod.rotations, 1, 2) @ rod.rotations
    np.testing.assert_allclose(RtR, np.broadcast_to(np.eye(3), RtR.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(rod.rotations), 1.0, atol=1e-14)
    # unit-speed centerline: consecutive points are at most ds apart
    assert np.all(np.linalg.norm(np.diff(rod.positions, axis=0), axis=1) <= 0.25 / 100 + 1e-15)
    T = geometry.se3_exp([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    moved = integrate_centerline(_u, 0.25, 100, base_pose=T)
    np.testing.assert_allclose(moved.tip_pose, T @ rod.tip_pose, atol=1e-14)


def test_tube_surface_is_at_the_radius_and_normal_to_the_tangent():
    rod = integrate_centerline(_u, 0.25, 60)
    radius = np.linspace(0.002, 0.001, 61)
    S = tube_surface(rod.positions, rod.rotations, radius, n_phi=16)
    assert S.shape == (61, 16, 3)
    offset = S - rod.positions[:, None]
    np.testing.assert_allclose(np.linalg.norm(offset, axis=-1), radius[:, None] * np.ones(16))
    tangent = rod.rotations[:, :, 2]
    np.testing.assert_allclose(np.einsum("kpi,ki->kp", offset, tangent), 0.0, atol=1e-16)
    # phi = 0 points along the body x axis (Eq. 5.7)
    np.testing.assert_allclose(offset[:, 0], radius[:, None] * rod.rotations[:, :, 0], atol=1e-17)
    assert tube_surface(rod.positions, rod.rotations, 0.001).shape == (61, 24, 3)


def test_bad_rod_input():
    with pytest.raises(ValueError, match="length"):
        integrate_centerline([0, 0, 0], -1.0)
    with pytest.raises(ValueError, match="n_steps"):
        integrate_centerline([0, 0, 0], 1.0, n_steps=0)
    with pytest.raises(ValueError, match="curvature"):
        integrate_centerline([0, 0], 1.0)
    with pytest.raises(ValueError, match="curvature"):
        integrate_centerline(lambda s: [0.0, np.nan, 0.0], 1.0)
    with pytest.raises(ValueError, match="curvature"):
        integrate_centerline(lambda s: [0.0, 1.0], 1.0)
    with pytest.raises(ValueError, match="base_pose"):
        integrate_centerline([0, 0, 0], 1.0, base_pose=np.ones((4, 4)))
    rod = integrate_centerline([0, 1, 0], 0.1, 5)
    with pytest.raises(ValueError, match="radius"):
        tube_surface(rod.positions, rod.rotations, -0.001)
    with pytest.raises(ValueError, match="radius"):
        tube_surface(rod.positions, rod.rotations, np.ones(3))
    with pytest.raises(ValueError, match="rotations"):
        tube_surface(rod.positions, rod.rotations[:-1], 0.001)
