import numpy as np
import pytest

from continuumkit.control import quintic
from continuumkit.dynamics import (
    CableDrivenModel,
    QuasiStaticController,
    ReferenceIntegralController,
)


def test_static_pulls_hold_the_target_and_all_cables_pull():
    model = CableDrivenModel()
    ctrl = QuasiStaticController(model, pretension=0.7)
    p = model.params
    for x in ([0.3, -0.2], [-0.5, 0.1], [0.0, 0.0]):
        pull = np.asarray(ctrl.static_pulls(np.array(x)))
        assert pull.min() == pytest.approx(0.7)
        # Eq. 4.28: Kb (x - x_eq) = J^T u, u = -pull
        np.testing.assert_allclose(
            np.asarray(p.bending_stiffness) * x, -p.cable_jacobian.T @ pull, atol=1e-14
        )
        np.testing.assert_allclose(model.kineto_static(pull), x, atol=1e-12)
        # Eq. 4.29: q* = Ks^-1 u + l(x*)
        q_star = np.asarray(ctrl.motor_targets(np.array(x)))
        np.testing.assert_allclose(q_star, model.cable_lengths(x) - pull / p.cable_stiffness)


def test_pid_reaches_the_motor_targets_on_the_model():
    # the model itself as the plant: the loop must put q at q* and hence x at x*
    model = CableDrivenModel()
    ctrl = QuasiStaticController(model)
    dt = 1 / 150
    x_target = np.array([0.25, -0.3])
    state = model.equilibrium(np.full(3, 0.5))
    ctrl.reset()
    import jax
    import jax.numpy as jnp

    from continuumkit.integrators import ros2_hold

    step = jax.jit(lambda s, u: ros2_hold(lambda y: model._f(y, u, None), s, dt, 4))
    for _ in range(600):
        pull = ctrl.update(x_target, state[4:7], state[7:10])
        state = np.asarray(step(jnp.asarray(state), jnp.asarray(pull)))
    np.testing.assert_allclose(state[:2], x_target, atol=1e-4)


def test_reference_integral_needs_an_estimate_and_clamps_the_offset():
    model = CableDrivenModel()
    ctrl = ReferenceIntegralController(model, integral_gain=50.0, windup_limit=0.1)
    with pytest.raises(ValueError, match="x_hat"):
        ctrl.update([0.1, 0.0], np.full(3, 0.295), np.zeros(3))
    ctrl.reset()
    for _ in range(300):  # the estimate never moves: the offset must saturate, not wind up
        ctrl.update([0.3, 0.0], np.full(3, 0.295), np.zeros(3), x_hat=[0.0, 0.0])
    np.testing.assert_allclose(np.asarray(ctrl.state_["offset"]), [0.1, 0.0])


def test_quintic_is_rest_to_rest():
    t = np.linspace(0, 12, 1201)
    x = quintic(t, 10.0, [0.0, 1.0], [2.0, -1.0])
    np.testing.assert_allclose(x[0], [0.0, 1.0])
    np.testing.assert_allclose(x[1000:], np.tile([2.0, -1.0], (201, 1)))
    v = np.gradient(x[:, 0], t)
    assert abs(v[0]) < 1e-3 and abs(v[1000]) < 2e-3
    assert np.all(np.diff(x[:1001, 0]) >= 0)
    np.testing.assert_allclose(x[500], [1.0, 0.0])
    with pytest.raises(ValueError, match="duration"):
        quintic(t, 0.0, [0.0], [1.0])
    with pytest.raises(ValueError, match="same shape"):
        quintic(t, 1.0, [0.0], [1.0, 2.0])
