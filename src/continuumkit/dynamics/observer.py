r"""High-gain observer of the cable-driven robot from motor data only (Eqs. 4.14-4.23).

The model of Eq. (4.13) has the structure of an elastic-joint arm, so in the coordinates
(Eq. 4.14)

$$
z_1 = K_s^{-1} \Phi \dot q, \qquad z_2 = l \text{ (cable lengths)}, \qquad z_3 = \dot l
$$

it is a chain of integrators with the motor velocity at its top (Eqs. 4.15-4.19):

$$
\begin{aligned}
\dot z_1 &= z_2 - y_1 + K_s^{-1} (u - f_m), \quad \dot z_2 = z_3, \quad
  \dot z_3 = \psi(z_2, z_3, y_1), \\
\psi &= J M^{-1} \left( J^T K_s (y_1 - z_2) - D J^\# z_3
  - K_b (J^\# (z_2 - h \mathbf{1}) - x_{eq}) \right),
\end{aligned}
$$

with $y_1 = q$ the measured motor position and $J^\#$ the pseudo-inverse of the cable Jacobian.
The observer (Eq. 4.21) copies these dynamics and injects the error of the measured $z_1$:

$$
\dot{\hat z} = A \hat z + g(\bar z, y, u) + \Gamma L (z_{1,meas} - \hat z_1), \qquad
\Gamma = \operatorname{diag}(g I, g^2 I, g^3 I),
$$

where A - L C is Hurwitz (poles placed by Ackermann's formula, default a triple pole at -1, so the
error poles sit at g times the chosen ones) and zbar is zhat with the cable stretch y1 - z2
saturated to +-N and the cable speed z3 to +-Mv (Eqs. 4.22-4.23), which keeps the peaking of a
high-gain observer out of the nonlinearity. The configuration estimate is x^ = J# (l^ - h 1).

A friction-model error delta f leaves a constant bias in the cable-length estimate of about
delta f / Ks (Eq. 4.27): stiffer cables, smaller bias. `friction_bias` computes it exactly
for the linear model.
"""

from __future__ import annotations

from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.integrators import rk4_step

__all__ = ["HighGainObserver", "friction_bias"]


def _chain(k: int = 3):
    A = np.diag(np.ones(k - 1), 1)
    C = np.zeros((1, k))
    C[0, 0] = 1.0
    return A, C


#: h g |p| kept below this (RK4's real-axis stability limit is 2.785)
_RK4_MARGIN = 2.5


class HighGainObserver:
    """Saturated high-gain observer of Eq. (4.21).

    Args:
        model: the [`CableDrivenModel`][continuumkit.dynamics.CableDrivenModel] it trusts.
        gain: high gain g [1/s] (the error poles are g times ``poles``).
        poles: three poles of A - L C in units of g (default triple pole at -1).
        friction: f_m(q, q', pull) (default: the model's).
        speed_bound: Mv, saturation of the cable-speed estimate [m/s].
        stretch_bound: N, saturation of the estimated cable stretch |q - l| [m].
        substeps: RK4 steps per `step` (the measurement is held over the step).

    The functional core (`derivative`, `step_fn`, `estimate`) is traceable, for
    use inside jitted closed loops; `reset` / `update` keep a state for a real-time
    loop in NumPy.
    """

    def __init__(
        self,
        model,
        gain: float = 80.0,
        poles=(-1.0, -1.0, -1.0),
        friction=None,
        speed_bound: float = 0.5,
        stretch_bound: float = 0.01,
        substeps: int = 10,
    ):
        self.model = model
        self.gain = as_scalar(gain, "gain", positive=True)
        poles = as_float_array(poles, "poles", ndim=1)
        if poles.shape != (3,) or not np.all(poles < 0):
            raise ValueError(f"poles must be three negative reals, got {poles.tolist()}")
        self.poles = poles
        self.friction = model.friction if friction is None else friction
        if not callable(self.friction):
            raise TypeError("friction must be callable as friction(q, q_dot, pull)")
        self.speed_bound = as_scalar(speed_bound, "speed_bound", positive=True)
        self.stretch_bound = as_scalar(stretch_bound, "stretch_bound", positive=True)
        self.substeps = as_int(substeps, "substeps", minimum=1)
        import control

        A, C = _chain()
        self.L = np.asarray(control.acker(A.T, C.T, poles)).reshape(3)
        self.state_ = None

    # -- traceable core ------------------------------------------------------------------------

    @cached_property
    def _constants(self):
        p = self.model.params
        J = p.cable_jacobian
        return {
            "J": np.asarray(J),
            "Jp": np.asarray(np.linalg.pinv(J)),
            "Ks": p.cable_stiffness,
            "Phi": p.motor_inertia,
            "M": p.inertia,
            "D": np.asarray(p.bending_damping),
            "Kb": np.asarray(p.bending_stiffness),
            "x_eq": np.asarray(p.rest_angles),
            "h": p.length,
        }

    def psi(self, z2, z3, y1):
        """Eq. (4.19): l'' as a function of (l, l', q)."""
        c = self._constants
        x = c["Jp"] @ (z2 - c["h"])
        xd = c["Jp"] @ z3
        tau = c["J"].T @ (c["Ks"] * (y1 - z2)) - c["D"] * xd - c["Kb"] * (x - c["x_eq"])
        return c["J"] @ tau / c["M"]

    def derivative(self, zhat, q, q_dot, pull):
        """d zhat / dt (Eq. 4.21) for measured q, q' and the applied pull; traceable."""
        c, n, g = self._constants, self.model.n_cables, self.gain
        z1, z2, z3 = zhat[:n], zhat[n : 2 * n], zhat[2 * n :]
        zb2 = jnp.clip(z2, q - self.stretch_bound, q + self.stretch_bound)
        zb3 = jnp.clip(z3, -self.speed_bound, self.speed_bound)
        err = c["Phi"] * q_dot / c["Ks"] - z1
        f = self.friction(q, q_dot, pull)
        d1 = z2 - q + (-pull - f) / c["Ks"] + g * self.L[0] * err
        d2 = z3 + g**2 * self.L[1] * err
        d3 = self.psi(zb2, zb3, q) + g**3 * self.L[2] * err
        return jnp.concatenate([d1, d2, d3])

    def step_fn(self, zhat, q, q_dot, pull, dt):
        """Advance zhat over dt with the measurement held (RK4 substeps); traceable."""
        h = dt / self.substeps
        f = lambda z: self.derivative(z, q, q_dot, pull)  # noqa: E731

        def body(z, _):
            return rk4_step(f, z, h), None

        z, _ = jax.lax.scan(body, zhat, None, length=self.substeps)
        return z

    def estimate(self, zhat):
        """x^ = J# (l^ - h 1) and x^' = J# l^' from an observer state; traceable."""
        c, n = self._constants, self.model.n_cables
        return c["Jp"] @ (zhat[n : 2 * n] - c["h"]), c["Jp"] @ zhat[2 * n :]

    def initial_state(self, q, pull):
        """A start consistent with rest: no motor motion, cable lengths q + pull / Ks."""
        n, Ks = self.model.n_cables, self.model.params.cable_stiffness
        q = np.asarray(q, dtype=float)  # NumPy: eager jnp compiled a program per operation
        return np.concatenate([np.zeros(n), q + np.asarray(pull, dtype=float) / Ks, np.zeros(n)])

    # -- stateful NumPy interface --------------------------------------------------------------

    def reset(self, q, pull) -> None:
        """Start from rest at measured motor positions q under the pull being applied."""
        n = self.model.n_cables
        q = as_float_array(q, "q", trailing=(n,), ndim=1)
        pull = as_float_array(pull, "pull", trailing=(n,), ndim=1)
        self.state_ = self.initial_state(q, pull)

    def update(self, q, q_dot, pull, dt: float) -> np.ndarray:
        """Advance by dt with new measurements; returns the configuration estimate x^ (2,).

        Raises:
            ValueError: ``dt`` beyond `stability_limit`.
            FloatingPointError: the step gave a non-finite state (the state is not changed).
        """
        if self.state_ is None:
            raise RuntimeError("call reset(q, pull) before update()")
        n = self.model.n_cables
        q = as_float_array(q, "q", trailing=(n,), ndim=1)
        q_dot = as_float_array(q_dot, "q_dot", trailing=(n,), ndim=1)
        pull = as_float_array(pull, "pull", trailing=(n,), ndim=1)
        dt = as_scalar(dt, "dt", positive=True)
        self.check_step(dt)
        state = self._step_jit(self.state_, q, q_dot, pull, dt)
        if not np.all(np.isfinite(np.asarray(state))):
            # keep the last good state: the caller can reset or retry with sane measurements
            raise FloatingPointError(
                "the observer diverged (non-finite estimate) on this update; its state is "
                "left at the previous step: check the measurements q, q_dot and the pull"
            )
        self.state_ = state
        return np.asarray(self.estimate(self.state_)[0])

    def stability_limit(self) -> float:
        """The longest ``dt`` [s] an update integrates stably: RK4 is stable for real error
        poles p g while h g |p| <= 2.78 (h = dt / substeps); 2.5 leaves a margin."""
        return _RK4_MARGIN * self.substeps / (self.gain * float(np.max(np.abs(self.poles))))

    def check_step(self, dt: float) -> None:
        """ValueError if ``dt`` is beyond `stability_limit` (the estimate would blow up)."""
        limit = self.stability_limit()
        if dt > limit:
            raise ValueError(
                f"dt = {dt:g} s is beyond the observer's numerical stability limit of "
                f"{limit:.4g} s (gain {self.gain:g}, {self.substeps} RK4 substeps); use a "
                "shorter dt or more substeps"
            )

    @cached_property
    def _step_jit(self):
        return jax.jit(self.step_fn)


def friction_bias(observer: HighGainObserver, friction_error) -> np.ndarray:
    """Steady cable-length bias l^ - l [m] left by a constant friction-model error (Eq. 4.27).

    ``friction_error`` = f^ - f [N] per cable. With psi linear, the observer error e obeys
    e' = (A - Gamma L C + E) e + d, with d = [-delta f / Ks, 0, 0] and E the Jacobian of psi
    (the observer's Jacobian in zhat, saturation inactive); its equilibrium is the bias. For a
    large gain it tends to +delta f / Ks, independent of the gain.
    """
    n = observer.model.n_cables
    df = as_float_array(friction_error, "friction_error", trailing=(n,), ndim=1)
    Ks = observer.model.params.cable_stiffness
    z = jnp.zeros(3 * n)
    q = jnp.zeros(n)
    # error dynamics are affine in e: take the Jacobian of the observer in zhat about any point
    Jz = np.asarray(jax.jacfwd(lambda zz: observer.derivative(zz, q, q, q))(z))
    A_e = Jz.copy()
    # the plant's own (measured) z1 has no error: injection acts on e1 = zhat1 - z1
    d = np.concatenate([-df / Ks, np.zeros(2 * n)])
    e = np.linalg.solve(A_e, -d)
    return e[n : 2 * n]
