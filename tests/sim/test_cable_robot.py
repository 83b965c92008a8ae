import jax.numpy as jnp
import numpy as np
import pytest

from continuumkit.control import quintic
from continuumkit.dynamics import (
    CableDrivenModel,
    HighGainObserver,
    QuasiStaticController,
    ReferenceIntegralController,
)
from continuumkit.experiments.cable_step import time_lead
from continuumkit.sim.cable_robot import CableRobotPlant, closed_loop, step_pulls

MODEL = CableDrivenModel()


@pytest.fixture(scope="module")
def plant():
    return CableRobotPlant()


def test_uniform_chain_cable_lengths_follow_the_arc_law_to_first_order(plant):
    N = plant.n_links
    for x in (np.array([1e-3, -2e-3]), np.array([0.05, 0.02])):
        l = np.asarray(plant._cable_lengths(jnp.tile(jnp.asarray(x) / N, (N, 1))))
        arc = MODEL.cable_lengths(x)
        # differences are second order in the bend (chord shortening), common to all cables
        dev = l - arc
        assert np.max(np.abs(dev)) < 0.02 * np.max(
            np.abs(arc - MODEL.params.length)
        ) + 1e-3 * np.sum(x**2)
        J_dev = np.linalg.pinv(MODEL.cable_jacobian) @ (l - MODEL.params.length)
        np.testing.assert_allclose(J_dev, x, rtol=2e-3, atol=1e-12)
    # the uniform chain's tip is the arc's tip to O(1/N^2)
    x = np.array([0.3, -0.2])
    tip = np.asarray(plant._tip(jnp.tile(jnp.asarray(x) / N, (N, 1))))
    assert np.linalg.norm(tip - MODEL.tip_position(x)) < 1e-3


def test_straight_rest_is_an_equilibrium_and_sensors_behave():
    # without Coulomb friction, so that the static bend can be compared with the model's
    plant = CableRobotPlant(coulomb=0.0, capstan=0.0)
    s0 = plant.rest_state(1.0)
    d = np.asarray(plant._derivative(jnp.asarray(s0), jnp.full(3, 1.0)))
    np.testing.assert_allclose(d, 0.0, atol=1e-9)
    pulls = step_pulls(1.0, hold=0.6, rest=0.2)
    rec = plant.simulate(pulls, seed=1)
    r = plant.encoder_resolution
    np.testing.assert_allclose(rec.q_measured / r, np.round(rec.q_measured / r), atol=1e-6)
    assert np.max(np.abs(rec.q_measured - rec.q)) <= 0.5 * r + 1e-15
    np.testing.assert_allclose(rec.q_dot_measured[1:], np.diff(rec.q_measured, axis=0) * 150.0)
    assert rec.tracker_time.size == pytest.approx(rec.time.size / 5, abs=1)
    noise = rec.tracker_position - rec.tip_position[np.searchsorted(rec.time, rec.tracker_time)]
    assert np.sqrt(np.mean(np.sum(noise**2, axis=1))) == pytest.approx(0.7e-3, rel=0.25)
    # a light pull bends the chain about as the model says (small bend: moment arm ~ rho)
    k = int(0.2 * 150) + int(0.6 * 150) - 1
    bend_true = rec.x[k]
    bend_model = MODEL.kineto_static([1.0, 0.0, 0.0])
    np.testing.assert_allclose(bend_true, bend_model, rtol=0.1, atol=5e-3)


def test_payload_deflects_only_a_bent_robot():
    heavy = CableRobotPlant(payload_mass=0.05)
    pulls = np.zeros((150, 3))
    pulls[:, 0] = 4.0
    free = CableRobotPlant().simulate(pulls)
    loaded = heavy.simulate(pulls)
    assert np.linalg.norm(loaded.tip_position[-1] - free.tip_position[-1]) > 5e-3
    # the hanging payload pulls the tip back toward straight
    assert np.linalg.norm(loaded.x[-1]) < np.linalg.norm(free.x[-1])
    straight = heavy.simulate(np.full((60, 3), 1.0))
    np.testing.assert_allclose(straight.tip_position[-1], [0, 0, 0.295], atol=1e-9)


def test_compensation_rejects_part_of_the_payload_error():
    plant = CableRobotPlant(payload_mass=0.05)
    target = np.array([0.3, -0.3])
    t = np.arange(1, (7 * 150) + 1) / 150
    xt = quintic(t, 2.0, [0.0, 0.0], target)
    tip = MODEL.tip_position(target)
    plain = closed_loop(plant, QuasiStaticController(MODEL), xt)
    comp = closed_loop(
        plant, ReferenceIntegralController(MODEL), xt, observer=HighGainObserver(MODEL)
    )
    e_plain = np.linalg.norm(plain.tip_position[-75:].mean(0) - tip)
    e_comp = np.linalg.norm(comp.tip_position[-75:].mean(0) - tip)
    assert e_plain > 0.01  # the blind loop settles centimetres off
    assert e_comp < 0.85 * e_plain
    # the reference moved beyond the target, in the direction of the error
    assert np.linalg.norm(comp.x_reference[-1]) > np.linalg.norm(target)
    assert np.all(np.isfinite(comp.x_hat))


def test_time_lead_recovers_a_known_shift():
    t = np.arange(0, 10, 1 / 150)
    sig = np.stack([np.tanh(np.sin(0.7 * t) * 3), np.cos(1.3 * t), 0 * t], -1)
    tm = t[::5]
    for shift in (0.12, -0.05):
        measured = np.stack([np.interp(tm - shift, t, sig[:, j]) for j in range(3)], -1)
        # prediction early by `shift` <=> measured(t) = predicted(t - shift)
        assert time_lead(tm, measured, t, sig) == pytest.approx(shift, abs=1.5e-3)


def test_plant_arguments_are_checked():
    with pytest.raises(ValueError, match="n_links"):
        CableRobotPlant(n_links=4)
    with pytest.raises(ValueError, match="payload_mass"):
        CableRobotPlant(payload_mass=-1.0)
    with pytest.raises(ValueError, match="pull"):
        CableRobotPlant().simulate(np.zeros((5, 2)))
