"""The concentric-tube Cosserat model of
[`continuumkit.kinematics.cosserat_ctr`][continuumkit.kinematics.cosserat_ctr], compiled for the CPU
with numba: the same equations, grid, root finders and certificates, without XLA. This module holds
the solver's entry points (`solve`, `batch`) and its strategies; the grid, the state equations and
RK4 are in [`cosserat_rk4`][continuumkit.kinematics.cosserat_rk4], the tip conditions and the root
finders in [`cosserat_shooting`][continuumkit.kinematics.cosserat_shooting].

Why a second implementation: a solve is a few hundred RK4 steps of a 21-entry state, about
1e5 floating-point operations. Under XLA:CPU each step of ``lax.scan`` costs several
microseconds of per-kernel overhead, whatever the arithmetic, and the first solve of a process
compiles for seconds; here a step is straight-line machine code (well under a microsecond) and
the kernels load from numba's on-disk cache in a fraction of a second. The JAX model stays the
one to ``jit``, ``vmap`` or differentiate through; this one is what
[`ConcentricTubeRobot`][continuumkit.kinematics.concentric_tube.ConcentricTubeRobot] calls by
default (``backend="numba"``).

It follows the JAX model step for step (so both find the same equilibrium, to rounding): the
transition-aligned grid, classical RK4 of the state equations with the stages' cos / sin of the
tube angles by angle addition from the step's first, the shooting Jacobian from the
tangent-linear equations integrated beside the state (the exact derivative of the discrete
residual, as ``jax.jacfwd`` gives it), Newton with the Armijo backtracking and the zero-guess
fallback of [`continuumkit.roots.newton`][continuumkit.roots.newton], Broyden's good method of
[`continuumkit.roots.broyden`][continuumkit.roots.broyden], and here the restart list, the
coarse-grid iterations, the lumped torsion guess and the Richardson estimate of the tip's
integration error, each as documented on ``CosseratModel``.

One source for one configuration and for a batch in SIMD lanes: the kernels are written with the
lane operations of [`continuumkit.kinematics.lanes`][continuumkit.kinematics.lanes], and Newton
and Broyden run over rows (``newton_rows``, ``broyden_rows``): one row for a solve here, four
configurations in lockstep for a group of a batch in
[`cosserat_lanes`][continuumkit.kinematics.cosserat_lanes].

Robot parameters travel as one array P (5, N): rows k, c, kappa, straight length, length.
"""

from __future__ import annotations

import numpy as np

from continuumkit.native import jit_for, kernels_from

#: the kernel modules these kernels call (their sources version this module's cache)
DEPENDS = (
    "continuumkit.kinematics.lanes",
    "continuumkit.kinematics.cosserat_rk4",
    "continuumkit.kinematics.cosserat_shooting",
)
njit = jit_for(__name__, DEPENDS)  # numba, or the interpreter in the twin (continuumkit.native)

_RK4 = "continuumkit.kinematics.cosserat_rk4"
_SHOOTING = "continuumkit.kinematics.cosserat_shooting"
ROW_C, ROW_K, ROW_KAPPA, ROW_LEN, ROW_LS = kernels_from(
    __name__, _RK4, "ROW_C", "ROW_K", "ROW_KAPPA", "ROW_LEN", "ROW_LS"
)
breakpoints, integrate, make_grid, tube_constants = kernels_from(
    __name__, _RK4, "breakpoints", "integrate", "make_grid", "tube_constants"
)
broyden_rows, newton_rows, residual, residual_keeping = kernels_from(
    __name__, _SHOOTING, "broyden_rows", "newton_rows", "residual", "residual_keeping"
)
finite, lin_solve, norm_inf = kernels_from(__name__, _SHOOTING, "finite", "lin_solve", "norm_inf")

__all__ = ["batch", "guess", "make_grid", "solve"]

# the budgets of the JAX model (cosserat_ctr), repeated so both run the same iterations
BROYDEN_BUDGET = 6
BATCH_ITERATIONS, BATCH_HALVINGS, BATCH_BROYDEN = 1, 3, 10
REFINE_BUDGET = 4
COARSE_TOL_FACTOR = 1e3
GUESS_ITERATIONS = 30

# -- root finders (continuumkit.roots, the same iterations) ---------------------------------------


@njit
def newton(P, beta, alpha, F, M, g, x0, tol, max_it, max_halvings, x, J):
    """Damped Newton from x0 into x (J: the last Jacobian). Returns (converged, iterations,
    residual norm)."""
    r = np.empty(x0.shape[0])
    return newton_into(P, beta, alpha, F, M, g, g, x0, tol, max_it, max_halvings, x, J, r)


@njit
def newton_into(P, beta, alpha, F, M, g, g_jac, x0, tol, max_it, max_halvings, x, J, r):
    """``newton`` with the Jacobians taken on grid ``g_jac`` (the residuals on g); r receives
    the residual at x (``newton``: g_jac = g). The one-configuration case of `newton_rows`."""
    n, nx = beta.shape[0], x0.shape[0]
    ny = 15 + 2 * n
    C = np.empty((2, n))
    tube_constants(P, n, C)
    live = np.ones(1, np.bool_)
    it = np.zeros(1, np.int64)
    newton_rows(
        P,
        beta.reshape(1, n),
        alpha.reshape(1, n),
        F,
        M.reshape(1, 3),
        np.zeros(1, np.int64),
        (g[1], g[2], g[3]),
        (g_jac[1], g_jac[2], g_jac[3]),
        C,
        x0.reshape(1, nx),
        tol,
        max_it,
        max_halvings,
        live,
        x.reshape(1, nx),
        J.reshape(1, nx, nx),
        r.reshape(1, nx),
        np.empty(ny),
        np.empty((ny, nx)),
        it,
    )
    res = norm_inf(r)
    return res <= tol, it[0], res


@njit
def broyden(P, beta, alpha, F, M, g, x0, J0, tol, max_it, x, J, tip, states):
    """Broyden's good method from (x0, J0) into (x, J); tip: the accepted iterate's tip, and its
    nodes into states unless that has no rows (``residual_keeping``; a converged solve then
    needs no integration of its own). Returns (converged, iterations, residual norm)."""
    r = np.empty(x0.shape[0])
    residual_keeping(P, x0, beta, alpha, F, M, g, r, tip, states)
    return broyden_from(P, beta, alpha, F, M, g, x0, r, J0, tol, max_it, x, J, tip, states)


@njit
def broyden_from(P, beta, alpha, F, M, g, x0, r0, J0, tol, max_it, x, J, tip, states):
    """``broyden`` given r0 = r(x0) on grid g (tip and states: x0's on entry, the accepted
    iterate's on return). The one-configuration case of `broyden_rows`."""
    n, nx = beta.shape[0], x0.shape[0]
    C = np.empty((2, n))
    tube_constants(P, n, C)
    r = r0.copy()
    x[:] = x0
    J[:, :] = J0
    out = np.empty((2, 1))
    it = np.zeros(1, np.int64)
    broyden_rows(
        P,
        beta.reshape(1, n),
        alpha.reshape(1, n),
        F,
        M.reshape(1, 3),
        np.zeros(1, np.int64),
        (g[1], g[2], g[3]),
        C,
        x.reshape(1, nx),
        r.reshape(1, nx),
        J.reshape(1, nx, nx),
        tip.reshape(1, 3),
        tol,
        max_it,
        np.ones(1, np.bool_),
        out,
        np.empty(15 + 2 * n),
        states,
        it,
    )
    return out[1, 0] > 0, it[0], out[0, 0]


@njit
def newton_with_restarts(P, restarts, beta, alpha, F, M, g, x0, tol, max_it, restart_budget, x, J):
    """Newton from x0, then from each restart in turn until one converges (keeping the best),
    then a full-budget polish of the best (``CosseratModel._newton_with_restarts``)."""
    conv, its, res = newton(P, beta, alpha, F, M, g, x0, tol, max_it, 8, x, J)
    if restarts.shape[0] == 0:
        return conv, its, res
    nx = x0.shape[0]
    xn = np.empty(nx)
    Jn = np.empty((nx, nx))
    k = 0
    while not conv and k < restarts.shape[0]:
        c2, i2, r2 = newton(P, beta, alpha, F, M, g, restarts[k], tol, restart_budget, 8, xn, Jn)
        if c2 or r2 < res:
            x[:] = xn
            J[:, :] = Jn
            res = r2
        conv = c2
        its += i2
        k += 1
    if not conv:
        c2, i2, r2 = newton(P, beta, alpha, F, M, g, x.copy(), tol, max_it, 8, xn, Jn)
        if c2 or r2 < res:
            x[:] = xn
            J[:, :] = Jn
            res = r2
        conv = c2
        its += i2
    return conv, its, res


# -- the lumped torsion guess ---------------------------------------------------------------------


@njit
def guess(P, beta, alpha, out):
    """The lumped-energy torsion guess of ``CosseratModel._torsion_guess`` into out (n + 2)."""
    n = beta.shape[0]
    b, L = breakpoints(P, beta)
    m = b.shape[0]
    W = np.zeros((n, n))
    curved_len = np.zeros(n)
    curved = np.empty(n, dtype=np.bool_)
    for q in range(m - 1):
        seg = b[q + 1] - b[q]
        mid = 0.5 * (b[q + 1] + b[q])
        K = 0.0
        for i in range(n):
            present = mid < beta[i] + P[ROW_LEN, i]
            if present:
                K += P[ROW_K, i]
            curved[i] = present and mid > beta[i] + P[ROW_LS, i]
        w = seg / K if K > 0 else 0.0
        for i in range(n):
            if curved[i]:
                curved_len[i] += seg
                for j in range(n):
                    if curved[j] and j != i:
                        W[i, j] += w
    lever = np.empty(n)
    spring = np.empty(n)
    D = np.empty(n)
    for i in range(n):
        for j in range(n):
            W[i, j] *= P[ROW_K, i] * P[ROW_KAPPA, i] * P[ROW_K, j] * P[ROW_KAPPA, j]
    for i in range(n):
        lev = max(beta[i] + P[ROW_LS, i], 0.0) - beta[i] + 0.5 * curved_len[i]
        lever[i] = max(lev, 1e-9 * L)
        spring[i] = P[ROW_C, i] / lever[i]
        acc = 0.0
        for j in range(n):
            acc += abs(W[i, j])
        D[i] = spring[i] + 2.0 * acc
    phi = alpha.copy()
    gr = np.empty(n)
    S = np.zeros((n, n))  # sin(phi_i - phi_j), one sine per pair (sin is odd to the bit)
    for _ in range(GUESS_ITERATIONS):
        for i in range(n):
            for j in range(i + 1, n):
                S[i, j] = np.sin(phi[i] - phi[j])
                S[j, i] = -S[i, j]
        for i in range(n):
            acc = spring[i] * (phi[i] - alpha[i])
            for j in range(n):
                acc += W[i, j] * S[i, j]
            gr[i] = acc
        for i in range(n):
            phi[i] -= gr[i] / D[i]
    for i in range(n):
        out[i] = (phi[i] - alpha[i]) / lever[i]
    out[n] = 0.0
    out[n + 1] = 0.0


# -- a single solve -------------------------------------------------------------------------------


@njit
def tip_error(P, x, J, beta, alpha, F, M, g_half, tip):
    """Richardson estimate of the tip's integration error (``CosseratModel._tip_error``)."""
    nx = x.shape[0]
    r_h = np.empty(nx)
    tip_h = np.empty(3)
    residual(P, x, beta, alpha, F, M, g_half, r_h, tip_h)
    dx = np.empty(nx)
    lin_solve(J, r_h, dx)
    if not finite(dx):
        dx[:] = 0.0
    xh = np.empty(nx)
    for q in range(nx):
        xh[q] = x[q] - dx[q]
    residual(P, xh, beta, alpha, F, M, g_half, r_h, tip_h)
    e = 0.0
    for q in range(3):
        e += (tip_h[q] - tip[q]) ** 2
    return np.sqrt(e) / 15.0


@njit
def solve(
    P,
    restarts,
    beta,
    alpha,
    F,
    M,
    x0,
    J0,
    has_guess,
    warm,
    tol,
    max_it,
    restart_budget,
    coarse_steps,
    half_steps,
    x,
    J,
    states,
    rotations,
    s_nodes,
):
    """One configuration (``CosseratModel._solve``): Broyden from (x0, J0) when ``warm``, else
    Newton with restarts on the coarse grid and Newton on the full grid; then the shape (states
    at every node, rotations projected onto SO(3)) and the tip's integration error.

    The full grid has ``states.shape[0] - 1`` steps; ``half_steps`` is the grid of the error
    estimate. Returns (converged, iterations, residual norm, steps used, tip error estimate)."""
    n = beta.shape[0]
    nx = n + 2
    g_full = make_grid(P, beta, states.shape[0] - 1)
    g_half = make_grid(P, beta, half_steps)
    tip = np.empty(3)
    if warm:  # Broyden keeps its accepted iterate's nodes
        conv, its, res = broyden(
            P, beta, alpha, F, M, g_full, x0, J0, tol, BROYDEN_BUDGET, x, J, tip, states
        )
    else:
        start = np.empty(nx)
        if has_guess:
            start[:] = x0
        else:
            guess(P, beta, alpha, start)
        xc = np.empty(nx)
        Jc = np.empty((nx, nx))
        g_coarse = make_grid(P, beta, coarse_steps)
        _, itc, _ = newton_with_restarts(
            P, restarts, beta, alpha, F, M, g_coarse, start, tol, max_it, restart_budget, xc, Jc
        )
        conv, its, res = newton(P, beta, alpha, F, M, g_full, xc, tol, max_it, 8, x, J)
        its += itc
        y = np.empty(15 + 2 * n)
        integrate(P, x, beta, alpha, F, g_full, y, states)
        for q in range(3):
            tip[q] = y[q]
    err = tip_error(P, x, J, beta, alpha, F, M, g_half, tip)
    # two Newton (Bjorck) steps of the polar decomposition, X <- X (3 I - X^T X) / 2
    X = np.empty((3, 3))
    G = np.empty((3, 3))
    for node in range(states.shape[0]):
        for a in range(3):
            for b in range(3):
                X[a, b] = states[node, 3 + 3 * a + b]
        for _ in range(2):
            for a in range(3):
                for b in range(3):
                    acc = 0.0
                    for c in range(3):
                        acc += X[c, a] * X[c, b]
                    G[a, b] = (3.0 if a == b else 0.0) - acc
            for a in range(3):
                for b in range(3):
                    acc = 0.0
                    for c in range(3):
                        acc += X[a, c] * G[c, b]
                    rotations[node, a, b] = 0.5 * acc
            X[:, :] = rotations[node]
    n_used = 0
    s_nodes[0] = 0.0
    for j in range(g_full[1].shape[0]):
        s_nodes[j + 1] = g_full[0][j] + g_full[1][j]
        if g_full[1][j] > 0:
            n_used += 1
    return conv, its, res, n_used, err


# -- a batch --------------------------------------------------------------------------------------


@njit
def batch_member(
    P,
    restarts,
    beta,
    alpha,
    F,
    M,
    x0,
    has_guess,
    robust,
    tol,
    max_it,
    restart_budget,
    g_full,
    g_coarse,
    g_jac,
    x,
    tip,
):
    """One configuration's tip and verdict (``CosseratModel._batch_one``): the first pass's
    Newton Jacobian on ``g_jac``, its residuals on ``g_coarse``; Broyden starts from Newton's
    last residual instead of integrating it again (the JAX model integrates it twice)."""
    nx = beta.shape[0] + 2
    none = np.empty((0, 15 + 2 * beta.shape[0]))  # no nodes kept
    start = np.empty(nx)
    if has_guess:
        start[:] = x0
    else:
        guess(P, beta, alpha, start)
    xc = np.empty(nx)
    Jc = np.empty((nx, nx))
    if robust:
        newton_with_restarts(
            P, restarts, beta, alpha, F, M, g_coarse, start, tol, max_it, restart_budget, xc, Jc
        )
    else:
        xn = np.empty(nx)
        Jn = np.empty((nx, nx))
        ctol = tol * COARSE_TOL_FACTOR  # the full grid finishes to tol (cosserat_ctr)
        its, halvings = BATCH_ITERATIONS, BATCH_HALVINGS
        rn = np.empty(nx)
        newton_into(P, beta, alpha, F, M, g_coarse, g_jac, start, ctol, its, halvings, xn, Jn, rn)
        tipc = np.empty(3)  # unused: Broyden starts from Newton's last residual
        broyden_from(
            P, beta, alpha, F, M, g_coarse, xn, rn, Jn, ctol, BATCH_BROYDEN, xc, Jc, tipc, none
        )
        Jc[:, :] = Jn  # the full grid starts from Newton's Jacobian (cosserat_ctr._coarse)
    J = np.empty((nx, nx))
    conv, _, res = broyden(
        P, beta, alpha, F, M, g_full, xc, Jc, tol, REFINE_BUDGET, x, J, tip, none
    )
    return conv, res


@njit
def batch(
    P,
    restarts,
    betas,
    alphas,
    Fs,
    Ms,
    x0s,
    has_guess,
    tol,
    max_it,
    restart_budget,
    n_steps,
    coarse_steps,
    jac_steps,
    tips,
    xs,
    conv,
    rnorm,
):
    """Every configuration of a batch: the fast pass (a few damped Newton and Broyden
    iterations on the coarse grid, Broyden on the full one), then, for the members it leaves
    unconverged, the pass with restarts; the better answer of the two is kept."""
    B, n = betas.shape
    x = np.empty(n + 2)
    tip = np.empty(3)
    for b in range(B):
        beta = betas[b]
        g_full = make_grid(P, beta, n_steps)
        g_coarse = make_grid(P, beta, coarse_steps)
        g_jac = make_grid(P, beta, jac_steps)
        rnorm[b] = np.inf
        conv[b] = False
        for robust in (False, True):
            if conv[b]:
                break
            c, r = batch_member(
                P,
                restarts,
                beta,
                alphas[b],
                Fs[b],
                Ms[b],
                x0s[b],
                has_guess[b],
                robust,
                tol,
                max_it,
                restart_budget,
                g_full,
                g_coarse,
                g_jac,
                x,
                tip,
            )
            if c or r < rnorm[b]:
                conv[b], rnorm[b] = c, r
                xs[b, :] = x
                tips[b, :] = tip
