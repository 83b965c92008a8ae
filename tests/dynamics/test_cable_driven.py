import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import continuumkit as ck
import control
from continuumkit.dynamics import CableDrivenModel, CableRobotParameters, tip_angles_from_position

P = CableRobotParameters()


def test_table_4_1_is_converted_to_si():
    assert P.cable_radius == pytest.approx(4.2e-3)
    assert P.length == pytest.approx(0.295)
    assert P.cable_stiffness == pytest.approx(3980.0)
    assert P.bending_stiffness == pytest.approx((0.03587, 0.03816))
    assert P.bending_damping == pytest.approx((7.81e-4, 8.57e-4))
    assert P.inertia == pytest.approx(7.633e-5)


@settings(max_examples=25, deadline=None)
@given(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8))
def test_cable_lengths_and_tip_equal_the_constant_curvature_segment(tx, ty):
    model = CableDrivenModel()
    seg = ck.kinematics.ConstantCurvatureSegment(P.length, P.cable_radius)
    x = np.array([tx, ty])
    np.testing.assert_allclose(model.cable_lengths(x), seg.cable_lengths(x / P.length), atol=1e-15)
    np.testing.assert_allclose(model.tip_pose(x), seg.tip_pose(x / P.length), atol=1e-14)
    # and the inverse map from the tip position recovers the angles
    np.testing.assert_allclose(tip_angles_from_position(model.tip_position(x)), x, atol=1e-12)


def test_backbone_alone_rings_at_the_identified_mode():
    wn, zeta = CableDrivenModel().backbone_modes()
    assert wn[0] == pytest.approx(21.7, abs=0.05)
    assert zeta[0] == pytest.approx(0.24, abs=0.01)
    # independently: the roots of M s^2 + D s + Kb about the x axis
    roots = np.roots([P.inertia, P.bending_damping[0], P.bending_stiffness[0]])
    assert abs(roots[0]) == pytest.approx(wn[0], rel=1e-12)
    assert -roots[0].real / abs(roots[0]) == pytest.approx(zeta[0], rel=1e-12)


def _hand_linearisation(p: CableRobotParameters):
    """Eq. (4.13) written out in blocks, states [x, x', q, q'], input pull."""
    J = p.cable_jacobian
    n = J.shape[0]
    Kb, D = np.diag(p.bending_stiffness), np.diag(p.bending_damping)
    M, Phi, Ks, b = p.inertia, p.motor_inertia, p.cable_stiffness, p.motor_friction
    A = np.zeros((4 + 2 * n, 4 + 2 * n))
    A[0:2, 2:4] = np.eye(2)
    A[2:4, 0:2] = -(Kb + Ks * J.T @ J) / M
    A[2:4, 2:4] = -D / M
    A[2:4, 4 : 4 + n] = Ks * J.T / M
    A[4 : 4 + n, 4 + n :] = np.eye(n)
    A[4 + n :, 0:2] = Ks * J / Phi
    A[4 + n :, 4 : 4 + n] = -Ks * np.eye(n) / Phi
    A[4 + n :, 4 + n :] = -b * np.eye(n) / Phi
    B = np.zeros((4 + 2 * n, n))
    B[4 + n :, :] = -np.eye(n) / Phi
    return A, B


def test_linearize_matches_an_independent_linearisation():
    model = CableDrivenModel()
    sys = model.linearize([1.0, 2.0, 0.5])
    assert isinstance(sys, control.StateSpace)
    A, B = _hand_linearisation(P)
    np.testing.assert_allclose(sys.A, A, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(sys.B, B, rtol=1e-12)
    ours = np.sort_complex(control.poles(sys))
    ref = np.sort_complex(np.linalg.eigvals(A))
    np.testing.assert_allclose(ours, ref, rtol=1e-8)
    # cables and motors move the backbone modes: stiffer, faster than the backbone alone
    slow = ours[np.abs(ours.imag) > 1]
    assert np.all(np.abs(slow) > 21.7)


def test_static_equilibrium_is_the_kineto_static_model():
    model = CableDrivenModel()
    pull = np.array([5.0, 1.0, 2.5])
    run = model.simulate(np.tile(pull, (450, 1)), dt=1 / 150, initial_state=model.equilibrium())
    np.testing.assert_allclose(run.x[-1], model.kineto_static(pull), atol=1e-9)
    # Kb x = J^T u with u = -pull
    x = model.kineto_static(pull)
    np.testing.assert_allclose(np.asarray(P.bending_stiffness) * x, -P.cable_jacobian.T @ pull)
    np.testing.assert_allclose(
        model.equilibrium(pull),
        np.concatenate([x, [0, 0], model.cable_lengths(x) - pull / P.cable_stiffness, [0, 0, 0]]),
    )
    # the state derivative vanishes there
    np.testing.assert_allclose(model.derivative(model.equilibrium(pull), pull), 0.0, atol=1e-9)


def test_equal_pulls_do_not_bend():
    model = CableDrivenModel()
    np.testing.assert_allclose(model.kineto_static([2.0, 2.0, 2.0]), 0.0, atol=1e-15)


def test_tip_force_deflects_the_model_and_is_the_tip_jacobian_transpose():
    model = CableDrivenModel()
    s = model.equilibrium()
    F = np.array([0.1, 0.0, 0.0])
    d = model.derivative(s, np.zeros(3), tip_force=F)
    # at straight, a lateral x force bends about +y: tau = J_tip^T F = (0, h/2 * 0.1)
    assert d[3] == pytest.approx(0.5 * P.length * 0.1 / P.inertia, rel=1e-9)
    assert d[2] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"cable_stiffness": -1.0}, "cable_stiffness"),
        ({"bending_stiffness": (0.03, -0.01)}, "bending_stiffness"),
        ({"bending_stiffness": (0.03, 0.03, 0.03)}, "bending_stiffness"),
        ({"inertia": 0.0}, "inertia"),
        ({"motor_friction": -2.0}, "motor_friction"),
        ({"n_cables": 2}, "n_cables"),
        ({"rest_angles": (0.0,)}, "rest_angles"),
    ],
)
def test_bad_parameters_raise(changes, match):
    with pytest.raises(ValueError, match=match):
        P.replace(**changes)


def test_bad_inputs_raise():
    model = CableDrivenModel()
    with pytest.raises(ValueError, match="pull"):
        model.kineto_static([1.0, 2.0])
    with pytest.raises(ValueError, match="pull"):
        model.simulate(np.zeros((10, 2)), dt=0.01)
    with pytest.raises(ValueError, match="dt"):
        model.simulate(np.zeros((10, 3)), dt=0.0)
    with pytest.raises(ValueError, match="initial_state"):
        model.simulate(np.zeros((10, 3)), dt=0.01, initial_state=np.zeros(4))
    with pytest.raises(ValueError, match="x"):
        model.cable_lengths([np.nan, 0.0])
    with pytest.raises(TypeError, match="params"):
        CableDrivenModel({"length": 0.3})
