"""The arm's Newton-Euler torques against an energy (Lagrangian) computation of the same arm."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from continuumkit.sim import arm


def _link_frames(q):
    """World rotation and COM position of every link by the modified-DH chain."""
    R, p = jnp.eye(3), jnp.zeros(3)
    out = []
    for i in range(7):
        ca, sa = np.cos(arm._ALPHA[i]), np.sin(arm._ALPHA[i])
        ct, st = jnp.cos(q[i]), jnp.sin(q[i])
        Rx = jnp.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
        Rz = jnp.array([[ct, -st, 0], [st, ct, 0], [0, 0, 1.0]])
        p = p + R @ (Rx @ jnp.array([arm._A[i], 0, arm._D[i]]) * jnp.array([1, 1, 1.0]))
        R = R @ Rx @ Rz
        out.append((R, p + R @ arm._COM[i]))
    return out


def _energy(q, qd):
    def com_positions(q):
        return jnp.stack([c for _, c in _link_frames(q)])

    v = jax.jvp(com_positions, (q,), (qd,))[1]  # COM velocities (7, 3)

    # body angular velocity from R^T dR/dt
    def rotations(q):
        return jnp.stack([R for R, _ in _link_frames(q)])

    Rs, Rdot = jax.jvp(rotations, (q,), (qd,))
    ke = 0.0
    pe = 0.0
    for i in range(7):
        W = Rs[i].T @ Rdot[i]
        w = jnp.array([W[2, 1], W[0, 2], W[1, 0]])
        ke = ke + 0.5 * arm._MASS[i] * v[i] @ v[i] + 0.5 * w @ arm._INERTIA[i] @ w
        pe = pe + arm._MASS[i] * arm._GRAVITY * com_positions(q)[i, 2]
    return ke, pe


def test_dh_translation_matches_rnea_offset():
    # the position offset used by the recursion is Rx(alpha) [a, 0, d]
    for i in range(7):
        ca, sa = np.cos(arm._ALPHA[i]), np.sin(arm._ALPHA[i])
        Rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
        assert np.allclose(
            Rx @ [arm._A[i], 0, arm._D[i]], [arm._A[i], -sa * arm._D[i], ca * arm._D[i]]
        )


def test_newton_euler_equals_lagrangian_dynamics():
    rng = np.random.default_rng(0)
    q = jnp.asarray(rng.uniform(-1, 1, 7))
    qd = jnp.asarray(rng.uniform(-1, 1, 7))
    qdd = jnp.asarray(rng.uniform(-1, 1, 7))

    def lagrangian(q, qd):
        ke, pe = _energy(q, qd)
        return ke - pe

    # tau = d/dt dL/dqd - dL/dq = H qdd + (d dL/dqd / dq) qd - dL/dq
    dL_dqd = jax.grad(lagrangian, argnums=1)
    H = jax.jacfwd(dL_dqd, argnums=1)(q, qd)
    C = jax.jacfwd(dL_dqd, argnums=0)(q, qd)
    tau_lagrange = H @ qdd + C @ qd - jax.grad(lagrangian, argnums=0)(q, qd)
    tau_rnea = arm.inverse_dynamics(np.asarray(q), np.asarray(qd), np.asarray(qdd), friction=False)
    assert np.allclose(tau_rnea, tau_lagrange, atol=1e-9, rtol=1e-9)


def test_stream_shapes_and_derivatives():
    d = arm.sarcos_like_stream(n_train=500, n_test=100, seed=1)
    assert d.X_train.shape == (500, 21) and d.X_test.shape == (100, 21)
    y, _ = d.target(1)
    assert y.shape == (500,) and np.all(np.isfinite(y))
    # velocities and accelerations are the derivatives of the positions (100 Hz)
    q, qd, qdd = arm._movements(np.random.default_rng(2), 3000, 100.0, 10.0)
    fd_v = (q[2:] - q[:-2]) / 0.02
    fd_a = (qd[2:] - qd[:-2]) / 0.02
    ok = (np.abs(fd_v - qd[1:-1]) < 0.02) & (np.abs(fd_a - qdd[1:-1]) < 0.05)
    assert ok.mean() > 0.95  # except at movement boundaries and joint-limit clips
    with pytest.raises(ValueError, match="joint"):
        d.target(8)
