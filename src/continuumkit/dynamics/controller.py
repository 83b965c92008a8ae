"""Quasi-static configuration control and reference-input integral compensation (Eqs. 4.28-4.31).

Quasi-static loop (no robot sensor): for a target configuration x*, the cable forces that hold it
at rest solve Kb (x* - x_eq) = J^T u (Eq. 4.28); the minimum-norm solution plus a common
pretension (J^T 1 = 0 for equally spaced cables, so it bends nothing) makes every cable pull. The
motor targets are q* = Ks^-1 u + l(x*) (Eq. 4.29), tracked by a PID on q* - q at 150 Hz with the
forces as feedforward. The loop is blind to a tip load: the robot settles where the load and the
stiffened backbone balance.

Compensated loop (Eq. 4.31): the reference is moved by the integral of the configuration error
the observer sees,

    x** = x* + K_x integral (x* - x^_f) dt,

with x^_f a first-order low-pass of the observer's estimate and the integral clamped
(anti-windup); x** goes through the same quasi-static map. At steady state x^_f = x*, so the
payload is rejected as well as the observer sees it.

Both controllers are written as pure functions of a small state (``init`` / ``step``), traceable
for jitted closed loops, with a NumPy ``update`` for real-time use.
"""

from __future__ import annotations

from functools import cached_property, partial

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_scalar

__all__ = ["ControlLoop", "QuasiStaticController", "ReferenceIntegralController"]


class QuasiStaticController:
    """Eqs. (4.28)-(4.29) with a PID on the motor positions.

    Args:
        model: [`CableDrivenModel`][continuumkit.dynamics.CableDrivenModel] (its Kb, J, Ks, h are
            used).
        pretension: the smallest cable pull [N] (> 0 keeps every cable taut).
        kp: proportional gain on q* - q [N/m].
        ki: integral gain [N/(m s)].
        kd: derivative gain [N s/m]; the derivative acts on -q'.
        feedforward: add the static forces of Eq. (4.28) to the PID output.
        max_pull: pull commands are clipped to [0, max_pull] (cables only pull).
        dt: control period [s] (150 Hz).
    """

    def __init__(
        self,
        model,
        pretension: float = 0.5,
        kp: float = 3000.0,
        ki: float = 3.0e4,
        kd: float = 0.0,
        feedforward: bool = True,
        max_pull: float = 30.0,
        dt: float = 1.0 / 150.0,
    ):
        self.model = model
        self.pretension = as_scalar(pretension, "pretension", nonnegative=True)
        self.kp = as_scalar(kp, "kp", nonnegative=True)
        self.ki = as_scalar(ki, "ki", nonnegative=True)
        self.kd = as_scalar(kd, "kd", nonnegative=True)
        self.feedforward = bool(feedforward)
        self.max_pull = as_scalar(max_pull, "max_pull", positive=True)
        self.dt = as_scalar(dt, "dt", positive=True)
        self.state_ = None

    @cached_property
    def _c(self):
        p = self.model.params
        J = p.cable_jacobian
        return {
            "J": np.asarray(J),
            "JTp": np.asarray(np.linalg.pinv(J.T)),
            "Kb": np.asarray(p.bending_stiffness),
            "x_eq": np.asarray(p.rest_angles),
            "Ks": p.cable_stiffness,
            "h": p.length,
        }

    # -- Eqs. 4.28-4.29 ------------------------------------------------------------------------

    def static_pulls(self, x_target):
        """Pulls [N] that hold x_target at rest, the smallest equal to the pretension (Eq. 4.28)."""
        c = self._c
        u = c["JTp"] @ (c["Kb"] * (x_target - c["x_eq"]))
        pull = -u
        return pull - jnp.min(pull) + self.pretension

    def motor_targets(self, x_target):
        """q* = Ks^-1 u + l(x*) with u = -pull (Eq. 4.29)."""
        c = self._c
        return -self.static_pulls(x_target) / c["Ks"] + c["h"] + c["J"] @ x_target

    # -- traceable loop ------------------------------------------------------------------------

    def init(self, x_hat=None):
        """Controller state: the PID integrals (n,) (``x_hat`` is unused here)."""
        return {"pid": jnp.zeros(self.model.n_cables)}

    def _pid(self, state, x_ref, q, q_dot):
        e = self.motor_targets(x_ref) - q
        integral = state["pid"] + e * self.dt
        u = self.kp * e + self.ki * integral - self.kd * q_dot
        pull = -u + (self.static_pulls(x_ref) if self.feedforward else 0.0)
        clipped = jnp.clip(pull, 0.0, self.max_pull)
        # anti-windup: keep the integral that was not clipped away
        integral = jnp.where(pull == clipped, integral, state["pid"])
        return integral, clipped

    def step(self, state, x_target, q, q_dot, x_hat=None):
        """One control period: returns (new state, pull command)."""
        integral, pull = self._pid(state, x_target, q, q_dot)
        return {**state, "pid": integral}, pull

    # -- NumPy interface -----------------------------------------------------------------------

    def reset(self) -> None:
        self.state_ = self.init()

    def update(self, x_target, q, q_dot, x_hat=None) -> np.ndarray:
        """One control period from measurements; returns the pull command (n,) [N]."""
        if self.state_ is None:
            self.reset()
        n = self.model.n_cables
        args = [
            as_float_array(x_target, "x_target", trailing=(2,), ndim=1),
            as_float_array(q, "q", trailing=(n,), ndim=1),
            as_float_array(q_dot, "q_dot", trailing=(n,), ndim=1),
        ]
        if x_hat is not None:
            x_hat = as_float_array(x_hat, "x_hat", trailing=(2,), ndim=1)
        self.state_, pull = self._step_jit(self.state_, *args, x_hat)
        return np.asarray(pull)

    @cached_property
    def _step_jit(self):
        return jax.jit(self.step)


class ReferenceIntegralController(QuasiStaticController):
    """Eq. (4.31): the quasi-static loop with the reference moved by the integral of x* - x^_f.

    Args:
        model: the model.
        integral_gain: K_x [1/s].
        filter_cutoff: cut-off of the first-order low-pass on x^ [Hz].
        windup_limit: bound on |x** - x*| per axis [rad].
        **kwargs: the PID settings of `QuasiStaticController`.
    """

    def __init__(
        self,
        model,
        integral_gain: float = 1.0,
        filter_cutoff: float = 1.0,
        windup_limit: float = 0.5,
        **kwargs,
    ):
        super().__init__(model, **kwargs)
        self.integral_gain = as_scalar(integral_gain, "integral_gain", nonnegative=True)
        self.filter_cutoff = as_scalar(filter_cutoff, "filter_cutoff", positive=True)
        self.windup_limit = as_scalar(windup_limit, "windup_limit", positive=True)

    def init(self, x_hat=None):
        """State: PID integrals, offset x** - x*, filtered estimate (start: x_hat or 0)."""
        xf = jnp.zeros(2) if x_hat is None else jnp.asarray(x_hat, dtype=float)
        return {**super().init(), "offset": jnp.zeros(2), "x_filtered": xf}

    def step(self, state, x_target, q, q_dot, x_hat=None):
        if x_hat is None:
            raise ValueError("the compensated controller needs x_hat (the observer's estimate)")
        a = 1.0 - jnp.exp(-2.0 * jnp.pi * self.filter_cutoff * self.dt)
        xf = state["x_filtered"] + a * (x_hat - state["x_filtered"])
        offset = jnp.clip(
            state["offset"] + self.integral_gain * (x_target - xf) * self.dt,
            -self.windup_limit,
            self.windup_limit,
        )
        integral, pull = self._pid(state, x_target + offset, q, q_dot)
        return {"pid": integral, "offset": offset, "x_filtered": xf}, pull


class ControlLoop:
    """A cable controller (with its observer) as a [`continuumkit.loop`][continuumkit.loop] policy.

    Each tick it takes the last motor measurement (``q``, ``q_dot``), advances the observer over
    the last period with the pull that was applied, and commands the controller's pull for the
    next target; it runs one compiled program per tick.

    Args:
        controller: `QuasiStaticController` or `ReferenceIntegralController`.
        x_targets: (T, 2) target configurations, one per tick (the loop ends after them).
        initial: the measurement at rest before the first command (e.g. a rig's ``initial``).
        pull0: the pull applied before the first command (the rest state's pretension).
        observer: optional [`HighGainObserver`][continuumkit.dynamics.HighGainObserver].
        dt: the loop period the observer integrates over [s] (default: the controller's).

    After the loop, ``x_hat`` (T, 2), ``x_reference`` (T, 2) and ``pulls`` (T, n) hold what it
    estimated, aimed at and commanded.
    """

    def __init__(self, controller, x_targets, initial, pull0, observer=None, dt=None):
        self.controller, self.observer = controller, observer
        self.dt = float(controller.dt if dt is None else dt)
        # NumPy on the host: a row of it is the same (2,) argument at every tick, whatever the
        # number of targets (indexing a device array would compile per length)
        self.x_targets = np.asarray(x_targets, dtype=float)
        n = controller.model.n_cables
        q0 = initial["q"]
        self._z = observer.initial_state(q0, pull0) if observer is not None else jnp.zeros(3 * n)
        x_hat0 = observer.estimate(self._z)[0] if observer is not None else jnp.zeros(2)
        self._c = controller.init(x_hat0)
        self._m, self._pull, self._k = initial, jnp.asarray(pull0), 0
        self._out = []

    def command(self):
        if self._k >= self.x_targets.shape[0]:
            return None
        self._z, self._c, self._pull, x_hat, x_ref = _control_tick(
            self.controller,
            self.observer,
            self._z,
            self._c,
            self._m["q"],
            self._m["q_dot"],
            self._pull,
            self.x_targets[self._k],
            self.dt,
        )
        self._out.append((x_hat, x_ref, self._pull))
        return self._pull

    def observe(self, measurement) -> None:
        self._m = measurement
        self._k += 1

    def _stack(self, j):
        return np.stack([np.asarray(o[j]) for o in self._out])

    @property
    def x_hat(self):
        return self._stack(0)

    @property
    def x_reference(self):
        return self._stack(1)

    @property
    def pulls(self):
        return self._stack(2)


@partial(jax.jit, static_argnums=(0, 1, 8))
def _control_tick(controller, observer, z, c, q, qd, pull_prev, x_target, dt):
    if observer is not None:
        z = observer.step_fn(z, q, qd, pull_prev, dt)
        x_hat = observer.estimate(z)[0]
    else:
        x_hat = None
    c, pull = controller.step(c, x_target, q, qd, x_hat)
    x_ref = x_target + c["offset"] if "offset" in c else x_target
    return z, c, pull, jnp.zeros(2) if x_hat is None else x_hat, x_ref
