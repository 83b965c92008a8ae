"""Root finders for small nonlinear systems r(x) = 0, traceable JAX (``jit``, ``vmap``).

The shooting methods of the concentric-tube model solve a boundary-value problem this way: the
unknown initial conditions x are adjusted until the tip conditions r(x) vanish.

* `newton`: Newton's method with a forward-mode Jacobian and a backtracking (Armijo) line
  search on the merit 0.5 |r|^2; a step that finds no decrease stops the iteration at the last
  finite iterate, and a start whose residual is not finite falls back to x = 0.
* `broyden`: Broyden's "good" method from a given Jacobian; each iteration costs one
  residual evaluation instead of a Jacobian's n + 1. A step that does not decrease |r|^2 is
  refused and stops the iteration.

Both return a `RootResult`; ``converged`` means max |r_i| <= ``tol`` at the returned x,
the residual the caller defined (not a step-size or iteration test).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = ["RootResult", "broyden", "newton"]


class RootResult(NamedTuple):
    """What a root finder returns (a pytree: it passes through ``jit`` and ``vmap``).

    Attributes:
        x: the last accepted iterate.
        converged: max |r(x)| <= tol.
        iterations: iterations taken.
        residual: max |r(x)| (inf when r(x) is not finite).
        jacobian: the last Jacobian used (Newton: dr/dx at the last iterate's predecessor;
            Broyden: the updated approximation), a warm start for the next solve.
    """

    x: jax.Array
    converged: jax.Array
    iterations: jax.Array
    residual: jax.Array
    jacobian: jax.Array


def _norm_inf(r):
    return jnp.where(jnp.all(jnp.isfinite(r)), jnp.max(jnp.abs(r)), jnp.inf)


def _merit(r):  # smooth merit for the Armijo test; the Newton step descends on it
    return jnp.where(jnp.all(jnp.isfinite(r)), 0.5 * jnp.sum(r * r), jnp.inf)


def newton(
    residual: Callable, x0, tol: float, max_it, max_halvings: int = 8, jacobian=None
) -> RootResult:
    """Damped Newton on ``residual`` (x (n,) -> r (n,)) from ``x0``.

    Args:
        residual: traceable function of x.
        x0: starting point; replaced by zeros when r(x0) is not finite.
        tol: convergence test max |r| <= tol.
        max_it: iteration limit (may be traced).
        max_halvings: line-search step halvings per iteration (Armijo on 0.5 |r|^2).
        jacobian: traceable x -> (n, n) matrix giving the Newton direction; ``jax.jacfwd`` of
            ``residual`` by default (an approximation makes it a quasi-Newton method).
    """
    jac = jax.jacfwd(residual) if jacobian is None else jacobian

    def cond(state):
        _x, r, it, stalled, _J = state
        return (_norm_inf(r) > tol) & (it < max_it) & ~stalled

    def body(state):
        x, r, it, _, _ = state
        J = jac(x)
        dx = -jnp.linalg.solve(J, r)
        dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, 0.0)
        f0 = _merit(r)

        def ls_cond(ls):
            a, _, r_new, tries = ls
            # Armijo on 0.5 |r|^2 along the Newton direction: f(a) <= (1 - 2e-4 a) f0
            return (_merit(r_new) > (1.0 - 2e-4 * a) * f0) & (tries < max_halvings)

        def ls_body(ls):
            a, _, _, tries = ls
            a = 0.5 * a
            x_new = x + a * dx
            return a, x_new, residual(x_new), tries + 1

        x1 = x + dx
        _a, x_new, r_new, _ = jax.lax.while_loop(ls_cond, ls_body, (1.0, x1, residual(x1), 0))
        ok = _merit(r_new) < f0
        # a failed line search keeps the last finite iterate and stops
        return (
            jnp.where(ok, x_new, x),
            jnp.where(ok, r_new, r),
            it + 1,
            ~ok,
            J,
        )

    x0 = jnp.asarray(x0)
    r0 = residual(x0)
    # an initial guess whose residual is not finite falls back to the zero guess
    bad = ~jnp.all(jnp.isfinite(r0))
    x0 = jnp.where(bad, jnp.zeros_like(x0), x0)
    # (a cond, so a single solve evaluates again only when it must; under vmap it is a select)
    r0 = jax.lax.cond(bad, residual, lambda _: r0, x0)
    J0 = jnp.eye(x0.shape[0], dtype=x0.dtype)  # placeholder until the first iteration
    x, r, it, _, J = jax.lax.while_loop(cond, body, (x0, r0, 0, False, J0))
    return RootResult(x, _norm_inf(r) <= tol, it, _norm_inf(r), J)


def broyden(residual: Callable, x0, J0, tol: float, max_it, has_aux: bool = False):
    """Broyden's good method on ``residual`` from (``x0``, ``J0``).

    Args:
        residual: traceable x -> r, or x -> (r, aux) with ``has_aux``.
        x0: starting point (e.g. a previous solve's answer).
        J0: Jacobian approximation at x0 (e.g. a previous solve's).
        tol: as in `newton`.
        max_it: as in `newton`.
        has_aux: the residual returns (r, aux); the aux of the last accepted iterate is
            returned beside the result (the CTR batch keeps the tip so).

    Returns:
        `RootResult`, or (RootResult, aux) with ``has_aux``.
    """

    def res(x):
        r, aux = residual(x) if has_aux else (residual(x), None)
        return jnp.where(jnp.all(jnp.isfinite(r)), r, jnp.inf), aux

    def norm_inf(r):
        return jnp.max(jnp.abs(r))

    def cond(st):
        _x, r, _J, it, ok, _aux = st
        return (norm_inf(r) > tol) & (it < max_it) & ok

    def body(st):
        x, r, J, it, _, aux = st
        dx = -jnp.linalg.solve(J, r)
        dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, 0.0)
        x1 = x + dx
        r1, aux1 = res(x1)
        ok = jnp.sum(r1 * r1) < jnp.sum(r * r)
        # "good" Broyden update: J dx = dr after the step
        J1 = J + jnp.outer(r1 - r - J @ dx, dx) / jnp.maximum(dx @ dx, 1e-300)
        pick = lambda u, v: jax.tree.map(lambda a, b: jnp.where(ok, a, b), u, v)  # noqa: E731
        return pick(x1, x), pick(r1, r), pick(J1, J), it + 1, ok, pick(aux1, aux)

    r0, aux0 = res(x0)
    x, r, J, it, _, aux = jax.lax.while_loop(cond, body, (x0, r0, J0, 0, True, aux0))
    out = RootResult(x, norm_inf(r) <= tol, it, norm_inf(r), J)
    return (out, aux) if has_aux else out
