"""The concentric-tube model's shooting problem, compiled for the CPU with numba: the tip
boundary conditions and their derivative, and damped Newton and Broyden's good method over rows
(one configuration, or four in lockstep in SIMD lanes), the iterations of
[`continuumkit.roots.newton`][continuumkit.roots.newton] and
[`continuumkit.roots.broyden`][continuumkit.roots.broyden]. Small linear systems (N + 2 unknowns)
are solved by Gaussian elimination with partial pivoting, written out; a singular matrix gives a
non-finite step, which the root finders treat as "no step", as the JAX model does.

Each row of X is a configuration betas[members[row]]; the rows integrate side by side in lanes
when the work array y has a lane axis ([`cosserat_lanes`][continuumkit.kinematics.cosserat_lanes]),
else y is one state and X one row. A row that has converged, or a padding row, integrates along
and is ignored.
"""

from __future__ import annotations

import numpy as np

from continuumkit.kinematics import lanes
from continuumkit.kinematics.lanes import get_lane, set_lane
from continuumkit.native import INTERPRETED_SUFFIX, jit_for, kernels_from

#: the modules whose functions these kernels call (their sources version this module's cache)
DEPENDS = ("continuumkit.kinematics.lanes", "continuumkit.kinematics.cosserat_rk4")
njit = jit_for(__name__, DEPENDS)  # numba, or the interpreter in the twin (continuumkit.native)
if __name__.endswith(INTERPRETED_SUFFIX):
    globals().update(lanes.PLAIN)  # Python's operators: faster in the twin than calls
else:
    lanes.use_numba()

_RK4 = "continuumkit.kinematics.cosserat_rk4"
ROW_C, ROW_K, ROW_LEN, rk4, rk4_tangent = kernels_from(
    __name__, _RK4, "ROW_C", "ROW_K", "ROW_LEN", "rk4", "rk4_tangent"
)
initial_state, initial_tangent, integrate, integrate_tangent = kernels_from(
    __name__, _RK4, "initial_state", "initial_tangent", "integrate", "integrate_tangent"
)

__all__ = ["broyden_rows", "newton_rows", "residual", "residual_rows"]


# -- the shooting residual ------------------------------------------------------------------------


@njit
def _last_tube(P, beta):
    best, last = -np.inf, 0
    for i in range(beta.shape[0]):
        e = beta[i] + P[ROW_LEN, i]
        if e > best:
            best, last = e, i
    return last


@njit
def residual_from_tip(P, beta, M, y, r):
    """The tip boundary conditions at y(L): free tube ends (u_z = 0), the last tube's torsion
    against the tip moment, (R^T (m - M))_xy = 0 (scaled by 1 / sum k)."""
    n = beta.shape[0]
    last = _last_tube(P, beta)
    mo = 12 + 2 * n
    Ksum = 0.0
    for i in range(n):
        Ksum += P[ROW_K, i]
    # R^T M (z) and R^T (m - M) (x, y); R row-major at y[3:12]
    tz = y[5] * M[0] + y[8] * M[1] + y[11] * M[2]
    e0, e1, e2 = y[mo] - M[0], y[mo + 1] - M[1], y[mo + 2] - M[2]
    for i in range(n):
        r[i] = y[12 + n + i]
    r[last] -= tz / P[ROW_C, last]
    r[n] = (y[3] * e0 + y[6] * e1 + y[9] * e2) / Ksum
    r[n + 1] = (y[4] * e0 + y[7] * e1 + y[10] * e2) / Ksum


@njit
def jacobian_from_tip(P, beta, M, y, dY, J):
    """d r / d x from the tip state and its tangent (the derivative of residual_from_tip)."""
    n = beta.shape[0]
    last = _last_tube(P, beta)
    mo = 12 + 2 * n
    Ksum = 0.0
    for i in range(n):
        Ksum += P[ROW_K, i]
    e0, e1, e2 = y[mo] - M[0], y[mo + 1] - M[1], y[mo + 2] - M[2]
    for col in range(dY.shape[1]):
        for i in range(n):
            J[i, col] = dY[12 + n + i, col]
        dtz = dY[5, col] * M[0] + dY[8, col] * M[1] + dY[11, col] * M[2]
        J[last, col] -= dtz / P[ROW_C, last]
        d0, d1, d2 = dY[mo, col], dY[mo + 1, col], dY[mo + 2, col]
        J[n, col] = (
            dY[3, col] * e0 + dY[6, col] * e1 + dY[9, col] * e2 + y[3] * d0 + y[6] * d1 + y[9] * d2
        ) / Ksum
        J[n + 1, col] = (
            dY[4, col] * e0
            + dY[7, col] * e1
            + dY[10, col] * e2
            + y[4] * d0
            + y[7] * d1
            + y[10] * d2
        ) / Ksum


@njit
def residual(P, x, beta, alpha, F, M, g, r, tip):
    """r(x) on grid g; tip (3,) receives the tip position."""
    residual_keeping(P, x, beta, alpha, F, M, g, r, tip, np.empty((0, 15 + 2 * beta.shape[0])))


@njit
def residual_keeping(P, x, beta, alpha, F, M, g, r, tip, states):
    """``residual``; states of shape (n_steps + 1, ny) also receive every node (see
    ``integrate``), states of shape (0, ny) none."""
    y = np.empty(15 + 2 * beta.shape[0])
    integrate(P, x, beta, alpha, F, g, y, states)
    residual_from_tip(P, beta, M, y, r)
    tip[0], tip[1], tip[2] = y[0], y[1], y[2]


@njit
def residual_and_jacobian(P, x, beta, alpha, F, M, g, r, J):
    n = beta.shape[0]
    y = np.empty(15 + 2 * n)
    dY = np.empty((15 + 2 * n, n + 2))
    integrate_tangent(P, x, beta, alpha, F, g, y, dY)
    residual_from_tip(P, beta, M, y, r)
    jacobian_from_tip(P, beta, M, y, dY, J)


# -- small dense algebra --------------------------------------------------------------------------


@njit
def lin_solve(A, b, out):
    """out = A^-1 b by Gaussian elimination with partial pivoting (A, b unchanged); a singular
    A gives non-finite entries (like LAPACK's answer under jnp.linalg.solve)."""
    lin_solve_in_place(A.copy(), b.copy(), out)


@njit
def lin_solve_in_place(a, v, out):
    """`lin_solve` that overwrites a and v (work arrays: no copies)."""
    n = v.shape[0]
    for col in range(n):
        p = col
        best = abs(a[col, col])
        for row in range(col + 1, n):
            if abs(a[row, col]) > best:
                best, p = abs(a[row, col]), row
        if p != col:
            for q in range(n):
                a[col, q], a[p, q] = a[p, q], a[col, q]
            v[col], v[p] = v[p], v[col]
        piv = a[col, col]
        for row in range(col + 1, n):
            f = a[row, col] / piv
            if f != 0.0:
                for q in range(col, n):
                    a[row, q] -= f * a[col, q]
                v[row] -= f * v[col]
    for row in range(n - 1, -1, -1):
        acc = v[row]
        for q in range(row + 1, n):
            acc -= a[row, q] * out[q]
        out[row] = acc / a[row, row]


@njit
def finite(v):
    for q in range(v.shape[0]):
        if not np.isfinite(v[q]):
            return False
    return True


@njit
def norm_inf(r):
    if not finite(r):
        return np.inf
    best = 0.0
    for q in range(r.shape[0]):
        best = max(best, abs(r[q]))
    return best


@njit
def merit(r):
    if not finite(r):
        return np.inf
    acc = 0.0
    for q in range(r.shape[0]):
        acc += r[q] * r[q]
    return 0.5 * acc


# -- root finders over rows: one configuration, or LANES in lockstep ------------------------------
#
# Each row of X is a configuration betas[members[row]]; the rows integrate side by side in lanes
# when the work array y has a lane axis (cosserat_lanes), else y is one state and X one row. A
# row that has converged, or a padding row, integrates along and is ignored.


@njit
def residual_rows(P, X, betas, alphas, F, Ms, members, lg, C, R, TIP, y, states):
    """r(x) of every row of X on the grids lg = (h, K, cm) into R, the tips into TIP; states
    receives the nodes when it has rows (`rk4`)."""
    n = betas.shape[1]
    yl = np.empty(y.shape[0])
    for row in range(X.shape[0]):
        b = members[row]
        initial_state(P, X[row], betas[b], alphas[b], n, yl)
        set_lane(y, row, yl)
    rk4(y, F, lg[0], lg[1], lg[2], C, states)
    for row in range(X.shape[0]):
        get_lane(y, row, yl)
        b = members[row]
        residual_from_tip(P, betas[b], Ms[b], yl, R[row])
        TIP[row, 0], TIP[row, 1], TIP[row, 2] = yl[0], yl[1], yl[2]


@njit
def jacobian_rows(P, X, betas, alphas, F, Ms, members, lg, C, active, J, y, dY):
    """d r / d x of every active row of X into J, from the tangent-linear equations integrated
    beside the state (`rk4_tangent`); y and dY are work arrays of the rows' kind."""
    n = betas.shape[1]
    ny, nx = y.shape[0], X.shape[1]
    yl = np.empty(ny)
    dYl = np.empty((ny, nx))
    for row in range(X.shape[0]):
        b = members[row]
        initial_tangent(P, X[row], betas[b], alphas[b], n, yl, dYl)
        set_lane(y, row, yl)
        set_lane(dY, row, dYl)
    rk4_tangent(y, dY, F, lg[0], lg[1], lg[2], C)
    for row in range(X.shape[0]):
        if active[row]:
            get_lane(y, row, yl)
            for q in range(ny):
                get_lane(dY[q], row, dYl[q])
            b = members[row]
            jacobian_from_tip(P, betas[b], Ms[b], yl, dYl, J[row])


@njit
def newton_rows(
    P,
    betas,
    alphas,
    F,
    Ms,
    members,
    lg,
    lg_jac,
    C,
    X0,
    tol,
    max_it,
    halvings,
    live,
    X,
    J,
    R,
    y,
    dY,
    it,
):
    """Damped Newton in every live row, in lockstep: residuals on the grids lg, Jacobians on
    lg_jac; X, J and R receive each row's iterate, last Jacobian and residual, ``it`` its
    iterations. A non-finite start is replaced by zero; the Armijo backtracking halves the step
    up to ``halvings`` times, and a failed line search keeps the last finite iterate and stops
    (``continuumkit.roots.newton``)."""
    W, nx = X.shape
    none = np.empty((0,) + y.shape)  # noqa: RUF005 (a shape numba types)
    TIP = np.empty((W, 3))
    Xn = np.empty((W, nx))
    Rn = np.empty((W, nx))
    Rt = np.empty((W, nx))
    DX = np.empty((W, nx))
    a = np.ones(W)
    f0 = np.empty(W)
    tries = np.zeros(W, np.int64)
    act = np.empty(W, np.bool_)
    need = np.empty(W, np.bool_)
    stopped = np.zeros(W, np.bool_)
    it[:] = 0
    X[:, :] = X0
    residual_rows(P, X, betas, alphas, F, Ms, members, lg, C, R, TIP, y, none)
    redo = False
    for row in range(W):
        need[row] = live[row] and not finite(R[row])
        redo = redo or need[row]
    if redo:  # a non-finite start: from zero instead
        for row in range(W):
            Xn[row, :] = X[row]
            if need[row]:
                Xn[row, :] = 0.0
        residual_rows(P, Xn, betas, alphas, F, Ms, members, lg, C, Rt, TIP, y, none)
        for row in range(W):
            if need[row]:
                X[row, :] = 0.0
                R[row, :] = Rt[row]
    for row in range(W):
        J[row, :, :] = 0.0
        for q in range(nx):
            J[row, q, q] = 1.0
    while True:
        busy = False
        for row in range(W):
            act[row] = live[row] and not stopped[row] and norm_inf(R[row]) > tol
            act[row] = act[row] and it[row] < max_it
            busy = busy or act[row]
        if not busy:
            break
        jacobian_rows(P, X, betas, alphas, F, Ms, members, lg_jac, C, act, J, y, dY)
        for row in range(W):
            Xn[row, :] = X[row]
            if not act[row]:
                continue
            dx = DX[row]
            lin_solve(J[row], R[row], dx)
            if finite(dx):
                for q in range(nx):
                    dx[q] = -dx[q]
            else:
                dx[:] = 0.0
            f0[row] = merit(R[row])
            a[row] = 1.0
            tries[row] = 0
            for q in range(nx):
                Xn[row, q] = X[row, q] + dx[q]
        residual_rows(P, Xn, betas, alphas, F, Ms, members, lg, C, Rn, TIP, y, none)
        while True:  # Armijo backtracking, row by row
            more = False
            for row in range(W):
                need[row] = act[row] and tries[row] < halvings
                need[row] = need[row] and merit(Rn[row]) > (1.0 - 2e-4 * a[row]) * f0[row]
                more = more or need[row]
            if not more:
                break
            for row in range(W):
                if need[row]:
                    a[row] = 0.5 * a[row]
                    for q in range(nx):
                        Xn[row, q] = X[row, q] + a[row] * DX[row, q]
            residual_rows(P, Xn, betas, alphas, F, Ms, members, lg, C, Rt, TIP, y, none)
            for row in range(W):
                if need[row]:
                    Rn[row, :] = Rt[row]
                    tries[row] += 1
        for row in range(W):
            if not act[row]:
                continue
            it[row] += 1
            if merit(Rn[row]) < f0[row]:
                X[row, :] = Xn[row]
                R[row, :] = Rn[row]
            else:  # a failed line search keeps the last finite iterate and stops
                stopped[row] = True


@njit
def broyden_rows(
    P, betas, alphas, F, Ms, members, lg, C, X, R, J, TIP, tol, max_it, live, out, y, states, it
):
    """Broyden's good method in every live row, in lockstep, from (X, R = r(X), J) to the
    accepted iterates (X, R, J, TIP on return; states: the accepted nodes, when it has rows);
    a step that does not lower the residual ends the row. out (2, W) receives the residual
    norms (row 0) and the converged flags as 0 / 1 (row 1), ``it`` the iterations."""
    W, nx = X.shape
    trial = np.empty_like(states)
    X1 = np.empty((W, nx))
    R1 = np.empty((W, nx))
    TIP1 = np.empty((W, 3))
    DX = np.empty((W, nx))
    ok = np.ones(W, np.bool_)
    act = np.empty(W, np.bool_)
    it[:] = 0
    for row in range(W):
        if not finite(R[row]):
            R[row, :] = np.inf
    while True:
        busy = False
        for row in range(W):
            act[row] = live[row] and norm_inf(R[row]) > tol and it[row] < max_it and ok[row]
            busy = busy or act[row]
        if not busy:
            break
        for row in range(W):
            X1[row, :] = X[row]
            if act[row]:
                dx = DX[row]
                lin_solve(J[row], R[row], dx)
                if finite(dx):
                    for q in range(nx):
                        dx[q] = -dx[q]
                else:
                    dx[:] = 0.0
                for q in range(nx):
                    X1[row, q] = X[row, q] + dx[q]
        residual_rows(P, X1, betas, alphas, F, Ms, members, lg, C, R1, TIP1, y, trial)
        for row in range(W):
            if not act[row]:
                continue
            r, r1, x, x1, dx, Jl = R[row], R1[row], X[row], X1[row], DX[row], J[row]
            if not finite(r1):
                r1[:] = np.inf
            s_new, s_old, dd = 0.0, 0.0, 0.0
            for q in range(nx):
                s_new += r1[q] * r1[q]
                s_old += r[q] * r[q]
                dd += dx[q] * dx[q]
            ok[row] = s_new < s_old
            it[row] += 1
            if ok[row]:
                dd = max(dd, 1e-300)
                for i in range(nx):
                    jd = 0.0
                    for q in range(nx):
                        jd += Jl[i, q] * dx[q]
                    f = (r1[i] - r[i] - jd) / dd
                    for q in range(nx):
                        Jl[i, q] += f * dx[q]
                x[:] = x1
                r[:] = r1
                TIP[row, :] = TIP1[row]
                if states.shape[0] > 0:  # (an inactive row's trial nodes are its own)
                    states[...] = trial
    for row in range(W):
        out[0, row] = norm_inf(R[row])
        out[1, row] = 1.0 if out[0, row] <= tol else 0.0
