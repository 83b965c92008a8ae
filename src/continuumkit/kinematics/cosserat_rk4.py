"""The concentric-tube model's grid, state equations, their tangent-linear equations and RK4,
compiled for the CPU with numba (the solver around them:
[`cosserat_native`][continuumkit.kinematics.cosserat_native]).

Written once with the lane operations of
[`continuumkit.kinematics.lanes`][continuumkit.kinematics.lanes]: with 1-D state arrays these are
the scalar kernels, with a trailing axis of four configurations
([`cosserat_lanes`][continuumkit.kinematics.cosserat_lanes]) the same source integrates four
configurations in lockstep. They follow the JAX model of
[`cosserat_ctr`][continuumkit.kinematics.cosserat_ctr] step for step: its transition-aligned grid
(``CosseratModel._grid``, zero-length padding steps skipped), classical RK4 of its state equations,
and the tangent-linear equations integrated beside the state by the same RK4 (the exact derivative
of the discrete integration, as ``jax.jacfwd`` gives it).

Robot parameters travel as one array P (5, N): rows k, c, kappa, straight length, length.
"""

from __future__ import annotations

import math

import numpy as np

from continuumkit.kinematics import lanes
from continuumkit.kinematics.lanes import (
    add,
    cos_sin,
    div,
    ld,
    ld2,
    libm_where_far,
    mul,
    neg,
    pos,
    some,
    splat,
    st,
    st2,
    sub,
    where,
)
from continuumkit.native import INTERPRETED_SUFFIX, jit_for

#: the modules whose functions these kernels call (their sources version this module's cache)
DEPENDS = ("continuumkit.kinematics.lanes",)
njit = jit_for(__name__, DEPENDS)  # numba, or the interpreter in the twin (continuumkit.native)
if __name__.endswith(INTERPRETED_SUFFIX):
    globals().update(lanes.PLAIN)  # Python's operators: faster in the twin than calls
else:
    lanes.use_numba()

__all__ = [
    "integrate",
    "integrate_tangent",
    "make_grid",
    "rhs",
    "rhs_tangent",
    "rk4",
    "rk4_tangent",
]

#: the rows of the parameter array P: k, c, kappa, straight length, length
ROW_K, ROW_C, ROW_KAPPA, ROW_LS, ROW_LEN = 0, 1, 2, 3, 4


# -- the grid -------------------------------------------------------------------------------------


@njit
def breakpoints(P, beta):
    """The 2n + 1 sorted points of [0, L] between which the tube set and the curvatures are
    constant (0, the tube ends, the starts of the curved sections), and L."""
    n = beta.shape[0]
    b = np.empty(2 * n + 1)
    L = -np.inf
    for i in range(n):
        L = max(L, beta[i] + P[ROW_LEN, i])
    b[0] = 0.0
    for i in range(n):
        b[1 + i] = min(max(beta[i] + P[ROW_LEN, i], 0.0), L)
        b[1 + n + i] = min(max(beta[i] + P[ROW_LS, i], 0.0), L)
    b.sort()
    return b, L


@njit
def grid(P, beta, n_steps, start, h, K, curved):
    """Fill the aligned grid of ``n_steps`` steps (step starts and lengths; at each step's
    midpoint the present tubes' summed stiffness K (`stiffness`) and the curved tubes); return
    the steps used (the rest have h = 0 and sit at s = L). Each interval between breakpoints
    gets max(ceil((n_steps - intervals) seg / L), 1) equal steps, filled interval by
    interval."""
    n = beta.shape[0]
    b, L = breakpoints(P, beta)
    n_int = b.shape[0] - 1
    total = 0.0
    j = 0
    for q in range(n_int):
        seg = b[q + 1] - b[q]
        cnt = 0.0
        if seg > 0:
            cnt = max(math.ceil((n_steps - n_int) * seg / L), 1.0)
        total += cnt
        hj = seg / max(cnt, 1.0)
        first = total - cnt  # the interval's first step
        while j < total and j < n_steps:
            start[j] = b[q] + (j - first) * hj
            h[j] = hj
            j += 1
    for k in range(j, n_steps):  # padding
        start[k] = L
        h[k] = 0.0
    present = np.empty(n, np.bool_)
    for k in range(n_steps):
        mid = start[k] + 0.5 * h[k]
        for i in range(n):
            present[i] = mid < beta[i] + P[ROW_LEN, i]
            curved[k, i] = present[i] and mid > beta[i] + P[ROW_LS, i]
        K[k] = stiffness(P, present, n)
    return int(total), L


@njit
def make_grid(P, beta, n_steps):
    """The grid of ``n_steps`` for these joints: (start, h, K, curved)."""
    n = beta.shape[0]
    g = (
        np.empty(n_steps),
        np.empty(n_steps),
        np.empty(n_steps),
        np.empty((n_steps, n), np.bool_),
    )
    grid(P, beta, n_steps, g[0], g[1], g[2], g[3])
    return g


# -- the state equations and their tangent, in lanes ----------------------------------------------
#
# These kernels are written once with the lane operations of continuumkit.kinematics.lanes: with
# 1-D state arrays they are the scalar kernels, with a trailing axis of LANES configurations
# (cosserat_lanes) the same source integrates four configurations in lockstep.


# Taylor coefficients of sin(d) / d and cos(d) in d^2, to d^12: below the rounding of 1 for
# |d| < NEAR (the last term left out, d^14 / 14!, is ~4e-20 there)
SIN_SERIES = (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880, -1 / 39916800, 1 / 6227020800)
COS_SERIES = (1.0, -1 / 2, 1 / 24, -1 / 720, 1 / 40320, -1 / 3628800, 1 / 479001600)


@njit
def angles(y, cm, n, anchor, cs, first):
    """cos and sin of theta_i = psi_i - psi_1 at y for the curved tubes cm (n), into rows 2 i
    and 2 i + 1 of cs (2 n).

    At a step's first RK4 stage (``first``) they come from libm and are kept in anchor (3, n:
    theta, cos, sin); the later stages' angles lie within h |u_iz - u_1z| of that (over a batch
    of random configurations of the reference robot: median 0.001 rad, 99th percentile 0.06,
    under 1e-4 of them past NEAR = 0.25, where libm is called instead), where the angle-addition
    formula with a short Taylor series of the difference costs a fraction of libm's sin and cos
    and agrees with them to rounding. libm's sin and cos had been a third of an integration's
    time."""
    y12 = ld(y, 12)
    for i in range(n):
        m = ld(cm, i)
        if not some(m):  # (the rows of a straight tube are not read)
            continue
        th = sub(ld(y, 12 + i), y12)
        if first:
            c, s = cos_sin(m, th)
            st2(anchor, 0, i, th)
            st2(anchor, 1, i, c)
            st2(anchor, 2, i, s)
        else:
            d = sub(th, ld2(anchor, 0, i))
            e = mul(d, d)
            sd = splat(SIN_SERIES[6], d)
            cd = splat(COS_SERIES[6], d)
            for q in range(5, -1, -1):  # Horner's rule in d^2
                sd = add(SIN_SERIES[q], mul(e, sd))
                cd = add(COS_SERIES[q], mul(e, cd))
            sd = mul(sd, d)
            c0, s0 = ld2(anchor, 1, i), ld2(anchor, 2, i)
            c = sub(mul(c0, cd), mul(s0, sd))
            s = add(mul(s0, cd), mul(c0, sd))
            c, s = libm_where_far(m, d, th, c, s)
        st(cs, 2 * i, c)
        st(cs, 2 * i + 1, s)


@njit
def tube_constants(P, n, C):
    """C (2, n): each tube's k kappa and -(k / c) kappa, the precurvature's terms in u_xy and
    in the torsion equation."""
    for i in range(n):
        C[0, i] = P[ROW_K, i] * P[ROW_KAPPA, i]
        C[1, i] = -(P[ROW_K, i] / P[ROW_C, i]) * P[ROW_KAPPA, i]


@njit
def stiffness(P, pres, n):
    """The sum of the present tubes' bending stiffnesses (1 where none is present)."""
    K = 0.0
    for i in range(n):
        if pres[i]:
            K += P[ROW_K, i]
    return K if K > 0 else 1.0


@njit
def rhs(y, F, n, K, C, cm, cs, out):
    """y' of the state equations (``CosseratModel._rhs``), written into out, on a step with
    stiffness K (`stiffness`) and curved tubes cm; C from `tube_constants`; cs holds cos and
    sin of theta_i at y for the curved tubes (`angles`). Returns the curvature (u_x, u_y, u_z)
    of tube 1: (R^T m)_xy plus the curved tubes' precurvature terms, over K, and u_1z."""
    s0 = splat(0.0, K)
    s1 = s0
    for i in range(n):
        m = ld(cm, i)
        s0 = where(m, add(s0, mul(ld(cs, 2 * i), C[0, i])), s0)
        s1 = where(m, add(s1, mul(ld(cs, 2 * i + 1), C[0, i])), s1)
    mo = 12 + 2 * n
    m0, m1, m2 = ld(y, mo), ld(y, mo + 1), ld(y, mo + 2)
    # R is stored row-major at y[3:12]; (R^T m)_xy
    mb0 = add(add(mul(ld(y, 3), m0), mul(ld(y, 6), m1)), mul(ld(y, 9), m2))
    mb1 = add(add(mul(ld(y, 4), m0), mul(ld(y, 7), m1)), mul(ld(y, 10), m2))
    ux, uy, uz = div(add(mb0, s0), K), div(add(mb1, s1), K), ld(y, 12 + n)
    st(out, 0, ld(y, 5))
    st(out, 1, ld(y, 8))
    st(out, 2, ld(y, 11))
    for i in range(3):
        r0, r1, r2 = ld(y, 3 + 3 * i), ld(y, 4 + 3 * i), ld(y, 5 + 3 * i)
        st(out, 3 + 3 * i, sub(mul(r1, uz), mul(r2, uy)))
        st(out, 4 + 3 * i, sub(mul(r2, ux), mul(r0, uz)))
        st(out, 5 + 3 * i, sub(mul(r0, uy), mul(r1, ux)))
    zero = splat(0.0, uz)
    for i in range(n):
        st(out, 12 + i, ld(y, 12 + n + i))
        uiy = add(mul(neg(ld(cs, 2 * i + 1)), ux), mul(ld(cs, 2 * i), uy))
        st(out, 12 + n + i, where(ld(cm, i), mul(C[1, i], uiy), zero))
    d0, d1, d2 = ld(y, 5), ld(y, 8), ld(y, 11)
    F0, F1, F2 = ld(F, 0), ld(F, 1), ld(F, 2)
    st(out, mo, neg(sub(mul(d1, F2), mul(d2, F1))))
    st(out, mo + 1, neg(sub(mul(d2, F0), mul(d0, F2))))
    st(out, mo + 2, neg(sub(mul(d0, F1), mul(d1, F0))))
    return ux, uy, uz


@njit
def rhs_tangent(y, dY, F, n, K, C, cm, cs, out, dout):
    """y' (`rhs`) and its directional derivatives dY' = (df/dy) dY (dY, dout: (ny, m)
    columns), except the rows of p (0-2), which nothing reads."""
    ux, uy, uz = rhs(y, F, n, K, C, cm, cs, out)
    mo = 12 + 2 * n
    m0, m1, m2 = ld(y, mo), ld(y, mo + 1), ld(y, mo + 2)
    y3, y4, y6, y7, y9, y10 = ld(y, 3), ld(y, 4), ld(y, 6), ld(y, 7), ld(y, 9), ld(y, 10)
    F0, F1, F2 = ld(F, 0), ld(F, 1), ld(F, 2)
    zero = splat(0.0, uz)
    for col in range(dY.shape[1]):
        # d(R^T m)_xy, six terms summed left to right
        dm0, dm1, dm2 = ld2(dY, mo, col), ld2(dY, mo + 1, col), ld2(dY, mo + 2, col)
        dux = add(mul(ld2(dY, 3, col), m0), mul(ld2(dY, 6, col), m1))
        dux = add(add(dux, mul(ld2(dY, 9, col), m2)), mul(y3, dm0))
        dux = add(add(dux, mul(y6, dm1)), mul(y9, dm2))
        duy = add(mul(ld2(dY, 4, col), m0), mul(ld2(dY, 7, col), m1))
        duy = add(add(duy, mul(ld2(dY, 10, col), m2)), mul(y4, dm0))
        duy = add(add(duy, mul(y7, dm1)), mul(y10, dm2))
        # the precurvature terms' derivative through theta_i = psi_i - psi_1
        dth1 = ld2(dY, 12, col)
        for i in range(n):
            m = ld(cm, i)
            c, s = mul(ld(cs, 2 * i), C[0, i]), mul(ld(cs, 2 * i + 1), C[0, i])
            dth = sub(ld2(dY, 12 + i, col), dth1)
            dux = where(m, sub(dux, mul(s, dth)), dux)
            duy = where(m, add(duy, mul(c, dth)), duy)
        dux = div(dux, K)
        duy = div(duy, K)
        duz = ld2(dY, 12 + n, col)
        for i in range(3):  # (the tangent of p' = R e3 is not needed: see integrate_tangent)
            a, b, c = 3 + 3 * i, 4 + 3 * i, 5 + 3 * i
            r0, r1, r2 = ld(y, a), ld(y, b), ld(y, c)
            q0, q1, q2 = ld2(dY, a, col), ld2(dY, b, col), ld2(dY, c, col)
            st2(dout, a, col, sub(add(sub(mul(q1, uz), mul(q2, uy)), mul(r1, duz)), mul(r2, duy)))
            st2(dout, b, col, sub(add(sub(mul(q2, ux), mul(q0, uz)), mul(r2, dux)), mul(r0, duz)))
            st2(dout, c, col, sub(add(sub(mul(q0, uy), mul(q1, ux)), mul(r0, duy)), mul(r1, dux)))
        for i in range(n):
            st2(dout, 12 + i, col, ld2(dY, 12 + n + i, col))
            c, s = ld(cs, 2 * i), ld(cs, 2 * i + 1)
            dth = sub(ld2(dY, 12 + i, col), dth1)
            duiy = sub(mul(mul(neg(c), dth), ux), mul(s, dux))
            duiy = add(sub(duiy, mul(mul(s, dth), uy)), mul(c, duy))
            st2(dout, 12 + n + i, col, where(ld(cm, i), mul(C[1, i], duiy), zero))
        e0, e1, e2 = ld2(dY, 5, col), ld2(dY, 8, col), ld2(dY, 11, col)
        st2(dout, mo, col, neg(sub(mul(e1, F2), mul(e2, F1))))
        st2(dout, mo + 1, col, neg(sub(mul(e2, F0), mul(e0, F2))))
        st2(dout, mo + 2, col, neg(sub(mul(e0, F1), mul(e1, F0))))


# -- integration ----------------------------------------------------------------------------------


@njit
def rk4(y, F, h, K, cm, C, states):
    """Classical RK4 of y from its initial value along the steps (h, K, cm: step lengths,
    stiffnesses, curved tubes) of a grid; y ends at the tip. With states of shape
    (n_steps + 1, ny), every node is kept (padding nodes repeat the tip). A step of length 0
    (padding, or a lane's grid shorter than another's) leaves y as it is."""
    n = cm.shape[1]
    ny = y.shape[0]
    k = np.empty_like(y)
    acc = np.empty_like(y)
    yt = np.empty_like(y)
    cs = np.zeros((2 * n,) + y.shape[1:])  # noqa: RUF005 (a shape numba types)
    anchor = np.zeros((3, n) + y.shape[1:])  # noqa: RUF005 (a shape numba types)
    keep = states.shape[0] > 0
    if keep:
        states[0] = y
    for j in range(h.shape[0]):
        hj = ld(h, j)
        live = pos(hj)
        if some(live):
            half = mul(0.5, hj)
            sixth = div(hj, 6.0)
            Kj = ld(K, j)
            cmj = cm[j]
            angles(y, cmj, n, anchor, cs, True)
            rhs(y, F, n, Kj, C, cmj, cs, k)
            for q in range(ny):
                kq = ld(k, q)
                st(acc, q, kq)
                st(yt, q, add(ld(y, q), mul(half, kq)))
            angles(yt, cmj, n, anchor, cs, False)
            rhs(yt, F, n, Kj, C, cmj, cs, k)
            for q in range(ny):
                kq = ld(k, q)
                st(acc, q, add(ld(acc, q), mul(2.0, kq)))
                st(yt, q, add(ld(y, q), mul(half, kq)))
            angles(yt, cmj, n, anchor, cs, False)
            rhs(yt, F, n, Kj, C, cmj, cs, k)
            for q in range(ny):
                kq = ld(k, q)
                st(acc, q, add(ld(acc, q), mul(2.0, kq)))
                st(yt, q, add(ld(y, q), mul(hj, kq)))
            angles(yt, cmj, n, anchor, cs, False)
            rhs(yt, F, n, Kj, C, cmj, cs, k)
            for q in range(ny):
                yq = ld(y, q)
                st(y, q, where(live, add(yq, mul(sixth, add(ld(acc, q), ld(k, q)))), yq))
        if keep:
            states[j + 1] = y


@njit
def rk4_tangent(y, dY, F, h, K, cm, C):
    """`rk4` of the state y and of its derivatives dY (ny, n + 2) with respect to the
    shooting unknowns: the same RK4 applied to (y, dY), the exact derivative of the discrete
    integration. p enters no other equation and no residual: its tangent rows (0-2) are left
    as they are."""
    n = cm.shape[1]
    ny, nx = dY.shape[0], dY.shape[1]
    k = np.empty_like(y)
    acc = np.empty_like(y)
    yt = np.empty_like(y)
    dk = np.zeros_like(dY)
    dacc = np.zeros_like(dY)
    dyt = np.zeros_like(dY)
    cs = np.zeros((2 * n,) + y.shape[1:])  # noqa: RUF005 (a shape numba types)
    anchor = np.zeros((3, n) + y.shape[1:])  # noqa: RUF005 (a shape numba types)
    for j in range(h.shape[0]):
        hj = ld(h, j)
        live = pos(hj)
        if not some(live):
            continue
        half = mul(0.5, hj)
        sixth = div(hj, 6.0)
        Kj = ld(K, j)
        cmj = cm[j]
        angles(y, cmj, n, anchor, cs, True)
        rhs_tangent(y, dY, F, n, Kj, C, cmj, cs, k, dk)
        for q in range(ny):
            kq = ld(k, q)
            st(acc, q, kq)
            st(yt, q, add(ld(y, q), mul(half, kq)))
        for q in range(3, ny):
            for col in range(nx):
                dkq = ld2(dk, q, col)
                st2(dacc, q, col, dkq)
                st2(dyt, q, col, add(ld2(dY, q, col), mul(half, dkq)))
        for stage in range(3):
            angles(yt, cmj, n, anchor, cs, False)
            rhs_tangent(yt, dyt, F, n, Kj, C, cmj, cs, k, dk)
            if stage < 2:
                w = half if stage == 0 else hj
                for q in range(ny):
                    kq = ld(k, q)
                    st(acc, q, add(ld(acc, q), mul(2.0, kq)))
                    st(yt, q, add(ld(y, q), mul(w, kq)))
                for q in range(3, ny):
                    for col in range(nx):
                        dkq = ld2(dk, q, col)
                        st2(dacc, q, col, add(ld2(dacc, q, col), mul(2.0, dkq)))
                        st2(dyt, q, col, add(ld2(dY, q, col), mul(w, dkq)))
        for q in range(ny):
            yq = ld(y, q)
            st(y, q, where(live, add(yq, mul(sixth, add(ld(acc, q), ld(k, q)))), yq))
        for q in range(3, ny):
            for col in range(nx):
                dq = ld2(dY, q, col)
                step = mul(sixth, add(ld2(dacc, q, col), ld2(dk, q, col)))
                st2(dY, q, col, where(live, add(dq, step), dq))


@njit
def initial_state(P, x, beta, alpha, n, y):
    """y(0) from the shooting unknowns x = [u_z(0) (n), m_xy(0) / sum k (2)]."""
    Ksum = 0.0
    cu = 0.0
    for i in range(n):
        Ksum += P[ROW_K, i]
        cu += P[ROW_C, i] * x[i]
    for q in range(y.shape[0]):
        y[q] = 0.0
    for i in range(n):
        y[12 + i] = alpha[i] - beta[i] * x[i]
        y[12 + n + i] = x[i]
    c, s = np.cos(y[12]), np.sin(y[12])
    y[3], y[4], y[5] = c, -s, 0.0
    y[6], y[7], y[8] = s, c, 0.0
    y[9], y[10], y[11] = 0.0, 0.0, 1.0
    mo = 12 + 2 * n
    y[mo] = x[n] * Ksum
    y[mo + 1] = x[n + 1] * Ksum
    y[mo + 2] = cu


@njit
def initial_tangent(P, x, beta, alpha, n, y, dY):
    """y(0) (`initial_state`) and its derivatives dY(0) (ny, n + 2) with respect to x."""
    initial_state(P, x, beta, alpha, n, y)
    ny, nx = dY.shape
    for q in range(ny):
        for col in range(nx):
            dY[q, col] = 0.0
    # d y(0) / dx: u_z(0) directly, psi(0) = alpha - beta u_z(0), R(0) = Rz(psi_1), m(0)
    c, s = np.cos(y[12]), np.sin(y[12])
    mo = 12 + 2 * n
    Ksum = 0.0
    for i in range(n):
        Ksum += P[ROW_K, i]
    for i in range(n):
        dY[12 + n + i, i] = 1.0
        dY[12 + i, i] = -beta[i]
        dY[mo + 2, i] = P[ROW_C, i]
    dY[mo, n] = Ksum
    dY[mo + 1, n + 1] = Ksum
    dpsi = -beta[0]  # only x_0 moves psi_1
    dY[3, 0], dY[4, 0] = -s * dpsi, -c * dpsi
    dY[6, 0], dY[7, 0] = c * dpsi, -s * dpsi


@njit
def integrate(P, x, beta, alpha, F, g, y, states):
    """RK4 (`rk4`) from the shooting unknowns x along the grid g = (start, h, K, curved); y
    ends at the tip. With states of shape (n_steps + 1, ny), every node is kept."""
    n = beta.shape[0]
    initial_state(P, x, beta, alpha, n, y)
    C = np.empty((2, n))
    tube_constants(P, n, C)
    rk4(y, F, g[1], g[2], g[3], C, states)


@njit
def integrate_tangent(P, x, beta, alpha, F, g, y, dY):
    """RK4 of the state and of its derivatives with respect to x (dY: (ny, n + 2))."""
    n = beta.shape[0]
    initial_tangent(P, x, beta, alpha, n, y, dY)
    C = np.empty((2, n))
    tube_constants(P, n, C)
    rk4_tangent(y, dY, F, g[1], g[2], g[3], C)
