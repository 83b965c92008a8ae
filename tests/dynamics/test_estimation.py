"""Identification (Eq. 4.32), the high-gain observer (Eq. 4.21) and the friction models."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from continuumkit.dynamics import (
    CableDrivenModel,
    CableRobotParameters,
    GPFriction,
    HighGainObserver,
    ViscousFriction,
    friction_bias,
    identify,
)
from continuumkit.integrators import ros2_step

P = CableRobotParameters()


def _steps(magnitude, hold, rest, dt):
    k_rest, k_hold = int(rest / dt), int(hold / dt)
    pulls = np.zeros((2 * k_rest + 3 * k_hold, 3))
    for i in range(3):
        pulls[k_rest + i * k_hold : k_rest + (i + 1) * k_hold, i] = magnitude
    return pulls


def test_identification_recovers_model_generated_parameters_within_2_percent():
    true = P.replace(motor_friction=48.0 * 1.15, inertia=76.33e-6 * 0.88)
    dt = 1 / 150
    pulls = _steps(9.0, 1.5, 0.5, dt)  # the published 9 N steps, shortened
    run = CableDrivenModel(true).simulate(pulls, dt, substeps=4)
    res = identify(P, pulls, dt, run.x, run.q_dot)
    assert res.converged and res.cost < 1e-3 * res.initial_cost
    assert res.params.motor_friction == pytest.approx(true.motor_friction, rel=0.02)
    assert res.params.inertia == pytest.approx(true.inertia, rel=0.02)
    assert res.factors["motor_friction"] == pytest.approx(1.15, rel=0.02)


def test_identification_within_ten_percent_bounds_and_bad_input():
    dt = 1 / 150
    pulls = _steps(9.0, 0.5, 0.3, dt)
    run = CableDrivenModel(P.replace(motor_friction=48.0 * 1.3)).simulate(pulls, dt, substeps=4)
    res = identify(P, pulls, dt, run.x, run.q_dot, fit=("motor_friction",), bounds=(0.9, 1.1))
    assert res.factors["motor_friction"] == pytest.approx(1.1)  # pinned at the bound
    with pytest.raises(ValueError, match="cannot fit"):
        identify(P, pulls, dt, run.x, run.q_dot, fit=("length",))
    with pytest.raises(ValueError, match="samples"):
        identify(P, pulls, dt, run.x[:-1], run.q_dot)
    with pytest.raises(ValueError, match="bounds"):
        identify(P, pulls, dt, run.x, run.q_dot, bounds=(1.2, 1.1))


def _coupled(model, observer, pull_fn):
    """Plant (the model itself) and observer as one continuous-time system."""
    n = model.n_cables

    def F(y):
        s, z, t = y[: model.state_size], y[model.state_size : -1], y[-1]
        u = pull_fn(t)
        q, qd = s[4 : 4 + n], s[4 + n :]
        return jnp.concatenate(
            [model._f(s, u, None), observer.derivative(z, q, qd, u), jnp.ones(1)]
        )

    return jax.jit(lambda y: ros2_step(F, y, 2e-4))


def _pull(t):
    return jnp.array([3.0 + 2.0 * jnp.sin(3.0 * t), 1.0, 1.5 + jnp.cos(2.0 * t)])


def _run(model, observer, seconds, z_offset):
    s0 = jnp.asarray(model.equilibrium(np.asarray(_pull(0.0))))
    n = model.n_cables
    z0 = observer.initial_state(s0[4 : 4 + n], _pull(0.0)) + z_offset
    y = jnp.concatenate([s0, z0, jnp.zeros(1)])
    step = _coupled(model, observer, _pull)
    errs = []
    for k in range(round(seconds / 2e-4)):
        y = step(y)
        if k % 100 == 99:
            s, z = y[: model.state_size], y[model.state_size : -1]
            l_true = model.params.length + model.cable_jacobian @ np.asarray(s[:2])
            errs.append(np.asarray(z[n : 2 * n]) - l_true)
    return np.array(errs)


def test_observer_error_decays_exponentially_with_exact_friction():
    model = CableDrivenModel()
    observer = HighGainObserver(model, gain=80.0)
    offset = jnp.concatenate([jnp.zeros(3), 2e-3 * jnp.array([1.0, -1.0, 0.5]), jnp.zeros(3)])
    err = np.abs(_run(model, observer, 0.6, offset)).max(axis=1)
    assert err[0] < 2.5e-3
    assert err[-1] < 1e-9 * 1e3  # < 1 um after 0.6 s, from 2 mm
    # exponential: log error falls roughly linearly; fit the slope over the run
    k = np.arange(err.size)
    slope = np.polyfit(k * 0.02, np.log(err), 1)[0]
    assert slope < -20.0  # [1/s]
    # and monotonically in envelope: each 0.1 s window's max is below the previous one's
    env = err.reshape(-1, 5).max(axis=1)
    assert np.all(np.diff(env) < 0)


def test_friction_error_leaves_the_predicted_bias_which_shrinks_with_stiffer_cables():
    delta = np.array([0.2, 0.2, 0.2])  # a constant over-estimate of friction [N]

    def biased(model):
        b = model.params.motor_friction
        return lambda q, qd, u: b * qd + jnp.asarray(delta)

    biases = []
    for Ks in (3980.0, 4 * 3980.0):
        model = CableDrivenModel(P.replace(cable_stiffness=Ks))
        observer = HighGainObserver(model, gain=80.0, friction=biased(model))
        err = _run(model, observer, 0.8, jnp.zeros(9))
        predicted = friction_bias(observer, delta)
        np.testing.assert_allclose(err[-1], predicted, rtol=0.02, atol=1e-9)
        biases.append(np.abs(err[-1]).max())
        # for a large gain the bias tends to delta f / Ks (Eq. 4.27)
        big = friction_bias(HighGainObserver(model, gain=2000.0), delta)
        np.testing.assert_allclose(big, delta / Ks, rtol=0.02)
    assert biases[1] < 0.4 * biases[0]


def test_observer_arguments_are_checked():
    model = CableDrivenModel()
    with pytest.raises(ValueError, match="poles"):
        HighGainObserver(model, poles=(-1.0, 1.0, -2.0))
    with pytest.raises(ValueError, match="gain"):
        HighGainObserver(model, gain=-3.0)
    obs = HighGainObserver(model)
    with pytest.raises(RuntimeError, match="reset"):
        obs.update(np.zeros(3), np.zeros(3), np.zeros(3), 0.01)
    s = model.equilibrium([2.0, 0.5, 0.5])
    obs.reset(s[4:7], [2.0, 0.5, 0.5])
    x_hat = obs.update(s[4:7], np.zeros(3), [2.0, 0.5, 0.5], 1 / 150)
    np.testing.assert_allclose(x_hat, s[:2], atol=1e-9)
    with pytest.raises(ValueError, match="q_dot"):
        obs.update(s[4:7], np.zeros(2), [2.0, 0.5, 0.5], 1 / 150)


def test_gp_friction_learns_coulomb_friction_that_viscous_cannot():
    rng = np.random.default_rng(0)
    n = 1500
    qd = rng.uniform(-0.02, 0.02, n)
    q = 0.295 + rng.uniform(-2e-3, 2e-3, n)
    pull = rng.uniform(0.5, 8.0, n)
    f = 48.0 * qd + (0.15 + 0.05 * pull) * np.tanh(qd / 2e-3) + rng.normal(0, 0.01, n)
    gp = GPFriction.fit(q, qd, pull, f, max_points=1000)
    assert gp.X_train.shape[0] <= 1000
    test_qd = np.linspace(-0.015, 0.015, 50)
    test_pull = np.full(50, 4.0)
    truth = 48.0 * test_qd + (0.15 + 0.2) * np.tanh(test_qd / 2e-3)
    pred = np.asarray(gp(np.full(50, 0.295), test_qd, test_pull))
    visc = np.asarray(ViscousFriction(48.0)(None, test_qd, None))
    assert np.sqrt(np.mean((pred - truth) ** 2)) < 0.03
    assert np.sqrt(np.mean((visc - truth) ** 2)) > 0.2
    with pytest.raises(ValueError, match="same number"):
        GPFriction.fit(q, qd[:-1], pull, f)


def test_friction_gp_and_parameters_round_trip_exactly(tmp_path):
    rng = np.random.default_rng(1)
    qd = rng.uniform(-0.02, 0.02, 200)
    gp = GPFriction.fit(0.29 + 0 * qd, qd, 0 * qd + 2.0, 40.0 * qd + 0.1 * np.tanh(qd / 1e-3))
    path = gp.save(tmp_path / "friction.npz")
    back = GPFriction.load(path)
    x = np.linspace(-0.02, 0.02, 7)
    np.testing.assert_array_equal(np.asarray(back(0.29, x, 2.0)), np.asarray(gp(0.29, x, 2.0)))
    identified = P.replace(motor_friction=51.234567891, bending_stiffness=(0.0361, 0.0379))
    p2 = CableRobotParameters.load(identified.save(tmp_path / "params.npz"))
    assert p2 == identified
    with pytest.raises(ValueError, match="b"):
        ViscousFriction(-1.0)
