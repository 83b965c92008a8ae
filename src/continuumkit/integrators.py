"""Fixed-step integrators shared by the library: classical RK4 and the stiff-safe ROS2.

* `rk4_step`: the classical fourth-order Runge-Kutta step, for smooth, non-stiff systems
  (the Cosserat rod equations along the arclength, the cable observer's error dynamics).
* `ros2_step` / `ros2_hold`: for the cable-driven robot models. The motor side of a
  cable-driven robot is stiff (the cable spring against the motor inertia and its viscous
  friction gives a real pole near -2.7e3 1/s with the Table 4.1 values), and a pseudo-rigid-body
  truth plant is stiffer still, so explicit Runge-Kutta at a 1 kHz step is at or past its
  stability limit. ROS2, the two-stage L-stable Rosenbrock method of Verwer, Spee, Blom and
  Hundsdorfer (1999), is second order, needs one Jacobian (by forward-mode autodiff) and two
  linear solves per step, and is stable for any step.

All are traceable JAX.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["rk4_step", "ros2_hold", "ros2_step", "ros2_w_step"]

_GAMMA = 1.0 + 1.0 / jnp.sqrt(2.0)


def rk4_step(f, y: jax.Array, h) -> jax.Array:
    """One classical Runge-Kutta step of y' = f(y) with step h."""
    k1 = f(y)
    k2 = f(y + 0.5 * h * k1)
    k3 = f(y + 0.5 * h * k2)
    k4 = f(y + h * k3)
    return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def ros2_step(f, y: jax.Array, dt: float) -> jax.Array:
    """One ROS2 step of y' = f(y) (inputs held constant over the step).

    (I - gamma dt J) k1 = f(y)
    (I - gamma dt J) k2 = f(y + dt k1) - 2 k1
    y+ = y + dt (3/2 k1 + 1/2 k2),     gamma = 1 + 1/sqrt(2), J = df/dy (y).
    """
    J = jax.jacfwd(f)(y)
    W = jnp.eye(y.shape[0]) - _GAMMA * dt * J
    lu = jax.scipy.linalg.lu_factor(W)
    k1 = jax.scipy.linalg.lu_solve(lu, f(y))
    k2 = jax.scipy.linalg.lu_solve(lu, f(y + dt * k1) - 2.0 * k1)
    return y + dt * (1.5 * k1 + 0.5 * k2)


def ros2_w_step(f_and_jac, f, y: jax.Array, dt: float) -> jax.Array:
    """ROS2 with a supplied Jacobian: ``f_and_jac(y) -> (f(y), W-matrix Jacobian)``.

    With an approximate Jacobian this is a W-method: still stable for the stiff part the
    approximation captures, but only first order in the neglected terms.
    """
    fy, J = f_and_jac(y)
    W = jnp.eye(y.shape[0]) - _GAMMA * dt * J
    lu = jax.scipy.linalg.lu_factor(W)
    k1 = jax.scipy.linalg.lu_solve(lu, fy)
    k2 = jax.scipy.linalg.lu_solve(lu, f(y + dt * k1) - 2.0 * k1)
    return y + dt * (1.5 * k1 + 0.5 * k2)


def ros2_hold(f, y: jax.Array, dt: float, substeps: int, f_and_jac=None) -> jax.Array:
    """Integrate y' = f(y) over ``dt`` with ``substeps`` ROS2 steps (a zero-order-hold period).

    ``f_and_jac`` optionally supplies the step's Jacobian (see `ros2_w_step`); by default
    it is the exact one, by forward-mode autodiff.
    """
    h = dt / substeps

    def body(y, _):
        if f_and_jac is None:
            return ros2_step(f, y, h), None
        return ros2_w_step(f_and_jac, f, y, h), None

    y, _ = jax.lax.scan(body, y, None, length=substeps)
    return y
