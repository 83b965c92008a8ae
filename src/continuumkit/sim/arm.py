"""A SARCOS-like inverse-dynamics stream from a rigid-body model of a 7-DoF arm.

The SARCOS data (Vijayakumar & Schaal 2000) map 21 inputs (7 joint positions, velocities and
accelerations of an anthropomorphic arm) to 7 joint torques, recorded during rhythmic movements.
This module produces data of the same form from the rigid-body dynamics of a published arm:

* kinematics: the Franka Emika Panda in modified (Craig) Denavit-Hartenberg parameters, from the
  manufacturer's documentation;
* link masses and centres of mass after Gaz et al. (2019, IEEE RA-L, "Dynamic identification of the
  Franka Emika Panda robot"); the inertia tensors are *approximations* (diagonal, a solid cylinder
  of the link's mass and length), not the identified values;
* torques by the recursive Newton-Euler algorithm (Craig, ch. 6) with gravity, plus viscous and
  smoothed Coulomb friction and Gaussian sensor noise;
* motions: rhythmic movements, every joint a sum of two sinusoids whose two frequencies
  (0.2-0.8 Hz) all joints share, about a random posture inside the joint limits, redrawn every
  ``segment_s`` seconds (a new "movement"), sampled at 100 Hz.
  Velocities and accelerations are the analytic derivatives.

It is a stand-in to exercise the learning code offline; its numbers are not SARCOS's.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar

__all__ = [
    "MULTISINE_FREQS",
    "MULTISINE_RATE_HZ",
    "Q_MAX",
    "Q_MIN",
    "ArmDataset",
    "inverse_dynamics",
    "multisine_stream",
    "multisine_trajectory",
    "sarcos_like_stream",
]

# modified DH (Craig): a_{i-1}, d_i, alpha_{i-1}
_A = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088])
_D = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0])
_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2])
_MASS = np.array([4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522])
_COM = np.array(
    [
        [3.875e-3, 2.081e-3, -0.04762],
        [-3.141e-3, -0.02872, 3.495e-3],
        [0.027518, 0.039252, -0.066502],
        [-0.05317, 0.104419, 0.027454],
        [-0.011953, 0.041065, -0.038437],
        [0.060149, -0.014117, -0.010517],
        [0.010517, -4.252e-3, 0.061597],
    ]
)
#: joint limits [rad] of the arm (the Panda's)
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
_VISCOUS = np.array([0.5, 0.5, 0.4, 0.4, 0.2, 0.2, 0.1])  # N m s / rad
_COULOMB = np.array([0.6, 0.6, 0.5, 0.5, 0.3, 0.3, 0.2])  # N m
_GRAVITY = 9.81


def _inertias():
    # solid cylinder of radius 0.06 m and the link's characteristic length, about its COM
    length = np.maximum(np.abs(_D) + np.abs(np.roll(_A, -1)), 0.1)
    r = 0.06
    out = np.zeros((7, 3, 3))
    for i, (m, h) in enumerate(zip(_MASS, length, strict=True)):
        ixx = m * (3 * r * r + h * h) / 12.0
        out[i] = np.diag([ixx, ixx, 0.5 * m * r * r])
    return out


_INERTIA = _inertias()


def _rnea(q, qd, qdd):
    """Joint torques of the rigid arm (no friction) by recursive Newton-Euler (Craig ch. 6)."""
    z = jnp.array([0.0, 0.0, 1.0])
    w = jnp.zeros(3)
    wd = jnp.zeros(3)
    vd = jnp.array([0.0, 0.0, _GRAVITY])  # base accelerating upwards = gravity
    Rs, ps, Fs, Ns = [], [], [], []
    for i in range(7):
        ca, sa = np.cos(_ALPHA[i]), np.sin(_ALPHA[i])
        ct, st = jnp.cos(q[i]), jnp.sin(q[i])
        # R_{i-1,i} = Rx(alpha_{i-1}) Rz(theta_i)
        R = jnp.array([[ct, -st, 0.0], [st * ca, ct * ca, -sa], [st * sa, ct * sa, ca]])
        p = jnp.array([_A[i], -sa * _D[i], ca * _D[i]])
        Rt = R.T
        w_new = Rt @ w + qd[i] * z
        wd_new = Rt @ wd + jnp.cross(Rt @ w, qd[i] * z) + qdd[i] * z
        vd = Rt @ (jnp.cross(wd, p) + jnp.cross(w, jnp.cross(w, p)) + vd)
        w, wd = w_new, wd_new
        c = _COM[i]
        vcd = jnp.cross(wd, c) + jnp.cross(w, jnp.cross(w, c)) + vd
        Fs.append(_MASS[i] * vcd)
        Ns.append(_INERTIA[i] @ wd + jnp.cross(w, _INERTIA[i] @ w))
        Rs.append(R)
        ps.append(p)
    f = jnp.zeros(3)
    n = jnp.zeros(3)
    tau = []
    for i in reversed(range(7)):
        if i == 6:
            f_next, n_next = jnp.zeros(3), jnp.zeros(3)
        else:
            R_next = Rs[i + 1]
            f_next, n_next = R_next @ f, R_next @ n
        n = (
            Ns[i]
            + n_next
            + jnp.cross(_COM[i], Fs[i])
            + (jnp.cross(ps[i + 1], f_next) if i < 6 else 0.0)
        )
        f = f_next + Fs[i]
        tau.append(n[2])
    return jnp.stack(tau[::-1])


_rnea_batch = jax.jit(jax.vmap(_rnea))


def inverse_dynamics(q, qd, qdd, friction: bool = True) -> np.ndarray:
    """Joint torques (n, 7) [N m] for joint positions, velocities, accelerations (n, 7)."""
    q = as_float_array(q, "q", trailing=(7,))
    qd = as_float_array(qd, "qd", trailing=(7,))
    qdd = as_float_array(qdd, "qdd", trailing=(7,))
    shape = np.broadcast_shapes(q.shape, qd.shape, qdd.shape)
    q, qd, qdd = (np.broadcast_to(a, shape).reshape(-1, 7) for a in (q, qd, qdd))
    tau = np.asarray(_rnea_batch(q, qd, qdd))
    if friction:
        tau = tau + _VISCOUS * qd + _COULOMB * np.tanh(qd / 0.02)
    return tau.reshape(shape)


@dataclass(frozen=True)
class ArmDataset:
    """Inputs X = [q, qd, qdd] (n, 21) and torques (n, 7), split into a train stream (in time
    order) and a test set held out at random from the same movements."""

    X_train: np.ndarray
    torque_train: np.ndarray
    X_test: np.ndarray
    torque_test: np.ndarray

    def target(self, joint: int = 1):
        """(y_train, y_test) for 1-based ``joint`` (SARCOS's "torque 1" is joint=1)."""
        j = as_int(joint, "joint", minimum=1) - 1
        if j > 6:
            raise ValueError(f"joint must be 1..7, got {joint}")
        return self.torque_train[:, j], self.torque_test[:, j]


def _movements(rng, n, rate_hz, segment_s):
    t = np.arange(n) / rate_hz
    seg = (t // segment_s).astype(int)
    q = np.zeros((n, 7))
    qd = np.zeros((n, 7))
    qdd = np.zeros((n, 7))
    mid = 0.5 * (Q_MIN + Q_MAX)
    half = 0.5 * (Q_MAX - Q_MIN)
    for s in np.unique(seg):
        idx = seg == s
        tt = t[idx]
        center = mid + 0.3 * half * rng.uniform(-1, 1, 7)
        # a rhythmic movement: all joints share two base frequencies (as in the SARCOS
        # recordings, the joints move in coordination, so the inputs lie near a low-dimensional
        # manifold of the 21-D space)
        for freq in 2 * np.pi * rng.uniform(0.2, 0.8, 2):
            amp = 0.2 * half * rng.uniform(0.2, 1.0, 7)
            arg = freq * tt[:, None] + rng.uniform(0, 2 * np.pi, 7)
            q[idx] += amp * np.sin(arg)
            qd[idx] += amp * freq * np.cos(arg)
            qdd[idx] -= amp * freq**2 * np.sin(arg)
        q[idx] += center
    return np.clip(q, Q_MIN, Q_MAX), qd, qdd


def sarcos_like_stream(
    n_train: int = 44484,
    n_test: int = 4449,
    seed=0,
    noise_std: float = 0.3,
    rate_hz: float = 100.0,
    segment_s: float = 10.0,
) -> ArmDataset:
    """A SARCOS-shaped data set (default sizes as SARCOS: 44,484 train / 4,449 test).

    Args:
        noise_std: torque sensor noise [N m].
        segment_s: duration of each movement; a new posture and new sinusoids follow.
    """
    n_train = as_int(n_train, "n_train", minimum=1)
    n_test = as_int(n_test, "n_test", minimum=1)
    as_scalar(noise_std, "noise_std", nonnegative=True)
    rng = np.random.default_rng(seed)
    n = n_train + n_test
    q, qd, qdd = _movements(rng, n, rate_hz, segment_s)
    tau = inverse_dynamics(q, qd, qdd) + noise_std * rng.standard_normal((n, 7))
    X = np.concatenate([q, qd, qdd], axis=1)
    # test samples are held out at random from the same movements; the rest stays in time order
    test = np.zeros(n, dtype=bool)
    test[rng.choice(n, n_test, replace=False)] = True
    return ArmDataset(X[~test], tau[~test], X[test], tau[test])


#: sample rate [Hz] and sine frequencies [Hz] (three per joint, shared) of the multi-sine stream
MULTISINE_RATE_HZ = 100.0
MULTISINE_FREQS = np.array([0.11, 0.23, 0.37])


def multisine_trajectory(n, rng_phase, freq_scale=1.0, posture_shift=0.0, phase_shift=0.0, t0=0.0):
    """q, qd, qdd (n, 7) of a smooth multi-sine trajectory about the middle of the joint range
    (amplitudes keep it inside the limits), sampled at `MULTISINE_RATE_HZ` from time t0;
    ``rng_phase`` draws the phases, ``phase_shift`` / ``freq_scale`` / ``posture_shift`` give
    the off-trajectory variants."""
    t = t0 + np.arange(n) / MULTISINE_RATE_HZ
    centre = 0.5 * (Q_MIN + Q_MAX) + posture_shift
    amp = 0.25 * (Q_MAX - Q_MIN) / len(MULTISINE_FREQS)  # (7,): stays inside the limits
    phases = rng_phase.uniform(0, 2 * np.pi, (len(MULTISINE_FREQS), 7)) + phase_shift
    w = 2 * np.pi * MULTISINE_FREQS * freq_scale  # (k,)
    arg = w[:, None, None] * t[None, :, None] + phases[:, None, :]  # (k, n, 7)
    q = centre + amp * np.sin(arg).sum(0)
    qd = amp * (w[:, None, None] * np.cos(arg)).sum(0)
    qdd = -amp * (w[:, None, None] ** 2 * np.sin(arg)).sum(0)
    return q, qd, qdd


def multisine_stream(n, seed, noise_std: float = 0.05, **kw):
    """A time-ordered inverse-dynamics stream along `multisine_trajectory`: inputs
    [q, qd, qdd] (n, 21) and the joint-1 torque (n,) with sensor noise [N m] (``kw``: the
    trajectory's variants)."""
    rng = np.random.default_rng(seed)
    q, qd, qdd = multisine_trajectory(n, rng, **kw)
    tau = inverse_dynamics(q, qd, qdd)[:, 0] + noise_std * rng.standard_normal(n)
    return np.hstack([q, qd, qdd]), tau
