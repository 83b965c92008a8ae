"""Box-constrained quasi-Newton minimisation, the one optimiser of the library.

Two implementations of the same method family, chosen by where the objective lives:

* `lbfgs_box` is traceable JAX: the whole optimisation is one ``lax.while_loop`` that can
  be jitted together with the objective, so an expert update of a sparse GP is one compiled
  program with no Python round trip per iteration. It is a projected L-BFGS (Bertsekas 1982;
  Kim, Sra & Dhillon 2010): variables on a bound whose gradient points outwards are held fixed,
  the two-loop recursion (Nocedal & Wright, Alg. 7.4) gives the step on the others, and a
  backtracking Armijo search runs along the projected path ``clip(x + a d, lower, upper)``, so
  every iterate satisfies the bounds. Each loop pass evaluates the objective exactly once (one
  trace of it in the program).
* `minimize_lbfgsb` calls SciPy's L-BFGS-B (Byrd, Lu, Nocedal & Zhu 1995) on a NumPy
  value-and-gradient, for objectives whose evaluation already leaves Python (ODE simulations,
  image energies with a host-side band), with one result type for every caller.

Both stop on the same tests as SciPy's L-BFGS-B: the projected gradient's largest entry at most
``gtol``, or a relative decrease ``(f_k - f_k+1) / max(|f_k|, |f_k+1|, 1)`` at most ``ftol``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "FTOL",
    "GTOL",
    "STATUS_MESSAGES",
    "LBFGSResult",
    "MinimizeResult",
    "lbfgs_box",
    "minimize_lbfgsb",
]

#: SciPy L-BFGS-B's defaults (factr = 1e7 times the machine epsilon, pgtol)
FTOL = 1e7 * float(np.finfo(float).eps)
GTOL = 1e-5

RUNNING, GTOL_REACHED, FTOL_REACHED, MAX_ITER, LINE_SEARCH_FAILED, NONFINITE_START = range(6)
#: what each `LBFGSResult.status` means
STATUS_MESSAGES = {
    RUNNING: "running",
    GTOL_REACHED: "projected gradient below gtol",
    FTOL_REACHED: "relative reduction of the objective below ftol",
    MAX_ITER: "iteration limit reached",
    LINE_SEARCH_FAILED: "line search found no decrease",
    NONFINITE_START: "objective or gradient not finite at the starting point",
}


class LBFGSResult(NamedTuple):
    """Outcome of `lbfgs_box` (arrays, so it can leave a jitted function).

    Attributes:
        x: the last accepted point (inside the bounds).
        fun: the objective there.
        grad: its gradient there.
        iterations: accepted steps.
        evaluations: objective evaluations, the starting point included.
        status: a key of `STATUS_MESSAGES`; 1 and 2 are convergence, 3 means no descent
            was found along the last direction (often: converged to round-off), 5 that the start
            was not finite (nothing was done).
    """

    x: jax.Array
    fun: jax.Array
    grad: jax.Array
    iterations: jax.Array
    evaluations: jax.Array
    status: jax.Array


def _direction(g, S, Y, rho):
    """-H g by the two-loop recursion over the stored pairs (oldest first in S, Y; unused slots
    are zero with rho = 0 and drop out). Unrolled: the memory is small and static."""
    m = S.shape[0]
    q = g
    alphas = []
    for i in range(m - 1, -1, -1):
        a = rho[i] * jnp.dot(S[i], q)
        alphas.append(a)
        q = q - a * Y[i]
    sy, yy = jnp.dot(S[-1], Y[-1]), jnp.dot(Y[-1], Y[-1])
    r = jnp.where(yy > 0, sy / jnp.where(yy > 0, yy, 1.0), 1.0) * q
    for i in range(m):
        b = rho[i] * jnp.dot(Y[i], r)
        r = r + (alphas[m - 1 - i] - b) * S[i]
    return -r


def lbfgs_box(
    value_and_grad: Callable,
    x0,
    lower,
    upper,
    max_iter,
    *,
    memory: int = 10,
    ftol: float = FTOL,
    gtol: float = GTOL,
    max_linesearch: int = 20,
    armijo: float = 1e-4,
) -> LBFGSResult:
    """Minimise ``value_and_grad`` (x -> (f, df/dx)) over the box lower <= x <= upper.

    Traceable: call it inside ``jax.jit`` with the objective (``max_iter`` may be traced, so one
    program serves every iteration limit). Use -inf / inf for unbounded entries. A trial point
    whose value or gradient is not finite counts as no decrease: the step is halved.

    Args:
        value_and_grad: objective, returning a scalar and a gradient shaped like x.
        x0: (n,) starting point, projected onto the box first.
        lower: (n,) lower bounds.
        upper: (n,) upper bounds.
        max_iter: accepted steps at most (0: only evaluate the start).
        memory: stored (s, y) pairs of the L-BFGS Hessian model.
        ftol: the relative-decrease stopping test of SciPy's L-BFGS-B (module docstring).
        gtol: the projected-gradient stopping test of SciPy's L-BFGS-B.
        max_linesearch: halvings of the step before the search gives up.
        armijo: sufficient-decrease constant c1.
    """
    x0 = jnp.clip(jnp.asarray(x0), lower, upper)
    n = x0.shape[0]

    def project(x):
        return jnp.clip(x, lower, upper)

    def plan(x, g, S, Y, rho, n_pairs):
        """Direction and first step length from the accepted point (x, g)."""
        held = ((x <= lower) & (g > 0)) | ((x >= upper) & (g < 0))
        g_free = jnp.where(held, 0.0, g)
        d = jnp.where(held, 0.0, _direction(g_free, S, Y, rho))
        steep = (n_pairs == 0) | ~(jnp.dot(d, g_free) < 0)
        d = jnp.where(steep, -g_free, d)
        norm = jnp.sqrt(jnp.dot(g_free, g_free))
        a = jnp.where(steep, jnp.minimum(1.0, 1.0 / jnp.where(norm > 0, norm, 1.0)), 1.0)
        return d, a

    def body(c):
        f_t, g_t = value_and_grad(c["x_trial"])
        finite = jnp.isfinite(f_t) & jnp.all(jnp.isfinite(g_t))
        first = c["iterations"] < 0
        step = c["x_trial"] - c["x"]
        decrease = f_t <= c["f"] + armijo * jnp.dot(c["g"], step)
        accept = finite & (first | decrease)

        # curvature pair of the accepted step, kept only when s'y > 0 (the model stays positive)
        y = g_t - c["g"]
        sy = jnp.dot(step, y)
        store = accept & ~first & (sy > 1e-10 * jnp.dot(y, y))
        S = jnp.where(store, jnp.concatenate([c["S"][1:], step[None]]), c["S"])
        Y = jnp.where(store, jnp.concatenate([c["Y"][1:], y[None]]), c["Y"])
        safe_sy = jnp.where(store, sy, 1.0)
        rho = jnp.where(store, jnp.concatenate([c["rho"][1:], (1.0 / safe_sy)[None]]), c["rho"])
        n_pairs = c["n_pairs"] + store.astype(jnp.int32)

        x = jnp.where(accept, c["x_trial"], c["x"])
        f = jnp.where(accept, f_t, c["f"])
        g = jnp.where(accept, g_t, c["g"])
        iterations = c["iterations"] + accept.astype(jnp.int32)

        rel = (c["f"] - f_t) / jnp.maximum(jnp.maximum(jnp.abs(c["f"]), jnp.abs(f_t)), 1.0)
        pg = jnp.max(jnp.abs(project(x - g) - x))
        n_ls = jnp.where(accept, 0, c["n_ls"] + 1).astype(jnp.int32)
        status_accepted = jnp.where(
            pg <= gtol,
            GTOL_REACHED,
            jnp.where(
                ~first & (rel <= ftol),
                FTOL_REACHED,
                jnp.where(iterations >= max_iter, MAX_ITER, RUNNING),
            ),
        )
        status_rejected = jnp.where(
            first, NONFINITE_START, jnp.where(n_ls >= max_linesearch, LINE_SEARCH_FAILED, RUNNING)
        )
        status = jnp.where(accept, status_accepted, status_rejected).astype(jnp.int32)

        d_new, a_new = plan(x, g, S, Y, rho, n_pairs)
        d = jnp.where(accept, d_new, c["d"])
        a = jnp.where(accept, a_new, 0.5 * c["a"])
        return dict(
            x=x,
            f=f,
            g=g,
            d=d,
            a=a,
            x_trial=project(x + a * d),
            S=S,
            Y=Y,
            rho=rho,
            n_pairs=n_pairs,
            iterations=iterations,
            evaluations=c["evaluations"] + 1,
            n_ls=n_ls,
            status=status,
        )

    dtype = x0.dtype
    init = dict(
        x=x0,
        f=jnp.asarray(jnp.inf, dtype),
        g=jnp.zeros(n, dtype),
        d=jnp.zeros(n, dtype),
        a=jnp.asarray(1.0, dtype),
        x_trial=x0,
        S=jnp.zeros((memory, n), dtype),
        Y=jnp.zeros((memory, n), dtype),
        rho=jnp.zeros(memory, dtype),
        n_pairs=jnp.asarray(0, jnp.int32),
        iterations=jnp.asarray(-1, jnp.int32),
        evaluations=jnp.asarray(0, jnp.int32),
        n_ls=jnp.asarray(0, jnp.int32),
        status=jnp.asarray(RUNNING, jnp.int32),
    )
    out = jax.lax.while_loop(lambda c: c["status"] == RUNNING, body, init)
    return LBFGSResult(
        out["x"],
        out["f"],
        out["g"],
        jnp.maximum(out["iterations"], 0),
        out["evaluations"],
        out["status"],
    )


@dataclass(frozen=True)
class MinimizeResult:
    """Outcome of `minimize_lbfgsb`.

    Attributes:
        x: the solution (NumPy).
        fun: the objective there.
        iterations: optimiser iterations.
        evaluations: objective evaluations.
        converged: whether a stopping test (not the iteration limit) ended the run.
        message: SciPy's message.
    """

    x: np.ndarray
    fun: float
    iterations: int
    evaluations: int
    converged: bool
    message: str


def minimize_lbfgsb(
    value_and_grad: Callable,
    x0,
    *,
    bounds=None,
    max_iter: int = 15000,
    ftol: float | None = None,
    gtol: float | None = None,
    callback: Callable | None = None,
) -> MinimizeResult:
    """SciPy's L-BFGS-B on ``value_and_grad`` (NumPy x -> (float, NumPy gradient)).

    Args:
        bounds: a sequence of (low, high) pairs, None for an unbounded side, or None.
        max_iter: iteration limit.
        ftol: relative-decrease tolerance; None keeps SciPy's default (`FTOL`).
        gtol: projected-gradient tolerance; None keeps SciPy's default (`GTOL`).
        callback: called with each iterate.
    """
    from scipy.optimize import minimize

    options = {"maxiter": int(max_iter)}
    if ftol is not None:
        options["ftol"] = ftol
    if gtol is not None:
        options["gtol"] = gtol
    res = minimize(
        value_and_grad,
        np.asarray(x0, dtype=float),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        callback=callback,
        options=options,
    )
    return MinimizeResult(
        np.asarray(res.x),
        float(res.fun),
        int(res.nit),
        int(res.nfev),
        bool(res.success),
        str(res.message),
    )
