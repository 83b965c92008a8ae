"""System identification of the cable-driven model from open-loop data (Eq. 4.32).

The parameters minimise the squared error between the model's simulated response and the
measured one over open-loop steps (the published protocol: 9 N on each cable in turn, 4 s each),

    min_p  sum_k |x(t_k; p) - x_k|^2 / var(x) + |q'(t_k; p) - q'_k|^2 / var(q'),

subject to box constraints. The simulation is the jitted ROS2 rollout of
[`CableDrivenModel`][continuumkit.dynamics.CableDrivenModel], differentiated by JAX (reverse mode
through the scan) and optimised by SciPy's L-BFGS-B
([`continuumkit.optim.minimize_lbfgsb`][continuumkit.optim.minimize_lbfgsb]). Each fitted entry is a
factor on its nominal value, so the bounds read "within +-10 %" or "between 0.2x and 5x".
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.dynamics.cable_driven import (
    CableRobotParameters,
    cable_jacobian_matrix,
    simulate_states,
    state_derivative,
)
from continuumkit.optim import minimize_lbfgsb

__all__ = ["FITTABLE", "IdentificationResult", "identify"]

#: parameter name -> key in `CableRobotParameters.arrays`
FITTABLE = {
    "motor_friction": "b",
    "inertia": "M",
    "motor_inertia": "Phi",
    "cable_stiffness": "Ks",
    "bending_stiffness": "Kb",
    "bending_damping": "D",
}


@dataclass(frozen=True)
class IdentificationResult:
    """Identified parameters, the factors on the initial values, the final cost, convergence."""

    params: CableRobotParameters
    factors: dict
    cost: float
    initial_cost: float
    converged: bool
    iterations: int
    message: str


def identify(
    params: CableRobotParameters,
    pull,
    dt: float,
    x_measured,
    q_dot_measured,
    fit=("motor_friction", "inertia"),
    bounds=(0.2, 5.0),
    substeps: int = 4,
    max_iter: int = 100,
) -> IdentificationResult:
    """Fit model parameters to an open-loop run (Eq. 4.32).

    Args:
        params: initial (nominal) parameters; entries not in ``fit`` stay fixed.
        pull: ``(T, n)`` pulls held over each period [N].
        dt: sample period [s].
        x_measured: ``(T + 1, 2)`` measured bending angles (first sample: before the first pull).
        q_dot_measured: ``(T + 1, n)`` measured motor velocities [m/s].
        fit: names from `FITTABLE`, or ``"all"``.
        bounds: (low, high) factors on the initial values (``(0.9, 1.1)``: within 10 %); all
            parameters stay >= 0.
        substeps: ROS2 steps per sample period.

    The run must start at rest under ``pull[0]``.
    """
    if not isinstance(params, CableRobotParameters):
        raise TypeError("params must be CableRobotParameters")
    n = params.n_cables
    pull = as_float_array(pull, "pull", trailing=(n,), ndim=2)
    T = pull.shape[0]
    dt = as_scalar(dt, "dt", positive=True)
    x_meas = as_float_array(x_measured, "x_measured", trailing=(2,), ndim=2)
    qd_meas = as_float_array(q_dot_measured, "q_dot_measured", trailing=(n,), ndim=2)
    if x_meas.shape[0] != T + 1 or qd_meas.shape[0] != T + 1:
        raise ValueError(
            f"x_measured and q_dot_measured need T + 1 = {T + 1} samples, got "
            f"{x_meas.shape[0]} and {qd_meas.shape[0]}"
        )
    names = list(FITTABLE) if fit == "all" else list(fit)
    for name in names:
        if name not in FITTABLE:
            raise ValueError(f"cannot fit {name!r}; fittable: {', '.join(FITTABLE)}")
    lo, hi = (float(b) for b in bounds)
    if not 0 <= lo < hi:
        raise ValueError(f"bounds must satisfy 0 <= low < high, got {bounds}")
    substeps = as_int(substeps, "substeps", minimum=1)
    nominal = params.arrays()
    sizes = {name: int(np.size(nominal[FITTABLE[name]])) for name in names}
    offsets = np.cumsum([0] + [sizes[k] for k in names])

    def unpack(theta):
        p = dict(nominal)
        for i, name in enumerate(names):
            key = FITTABLE[name]
            f = theta[offsets[i] : offsets[i + 1]]
            p[key] = nominal[key] * (f if sizes[name] > 1 else f[0])
        return p

    var_x = float(np.var(x_meas)) or 1.0
    var_qd = float(np.var(qd_meas)) or 1.0
    pulls_j, xm, qdm = jnp.asarray(pull), jnp.asarray(x_meas), jnp.asarray(qd_meas)

    def cost(theta):
        p = unpack(theta)
        J = cable_jacobian_matrix(p, n)
        x0 = p["x_eq"] - (J.T @ pulls_j[0]) / p["Kb"]
        q0 = p["h"] + J @ x0 - pulls_j[0] / p["Ks"]
        s0 = jnp.concatenate([x0, jnp.zeros(2), q0, jnp.zeros(n)])

        def f(y, u, F):
            return state_derivative(p, n, lambda q, qd, uu: p["b"] * qd, y, u, None)

        S = simulate_states(f, s0, pulls_j, None, dt, substeps)
        ex = jnp.mean((S[:, :2] - xm) ** 2) / var_x
        ev = jnp.mean((S[:, 4 + n :] - qdm) ** 2) / var_qd
        return ex + ev

    vg = jax.jit(jax.value_and_grad(cost))

    def fun(theta):
        v, g = vg(jnp.asarray(theta))
        return float(v), np.asarray(g, float)

    theta0 = np.ones(offsets[-1])
    initial_cost = fun(theta0)[0]
    res = minimize_lbfgsb(
        fun, theta0, bounds=[(lo, hi)] * theta0.size, max_iter=max_iter, ftol=1e-14, gtol=1e-10
    )
    p = unpack(res.x)
    changes, factors = {}, {}
    for i, name in enumerate(names):
        f = res.x[offsets[i] : offsets[i + 1]]
        factors[name] = f.tolist() if sizes[name] > 1 else float(f[0])
        value = np.asarray(p[FITTABLE[name]])
        changes[name] = tuple(value.tolist()) if sizes[name] > 1 else float(value)
    return IdentificationResult(
        params=params.replace(**changes),
        factors=factors,
        cost=res.fun,
        initial_cost=float(initial_cost),
        converged=res.converged,
        iterations=res.iterations,
        message=res.message,
    )
