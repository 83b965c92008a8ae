"""The concentric-tube Cosserat model of
[`continuumkit.kinematics.cosserat_ctr`][continuumkit.kinematics.cosserat_ctr], compiled for the CPU
with numba: the same equations, grid, root finders and certificates, without XLA.

Why a second implementation: a solve is a few hundred RK4 steps of a 21-entry state, about
1e5 floating-point operations. Under XLA:CPU each step of ``lax.scan`` costs several
microseconds of per-kernel overhead, whatever the arithmetic, and the first solve of a process
compiles for seconds; here a step is straight-line machine code (well under a microsecond) and
the kernels load from numba's on-disk cache in a fraction of a second. The JAX model stays the
one to ``jit``, ``vmap`` or differentiate through; this one is what
[`ConcentricTubeRobot`][continuumkit.kinematics.concentric_tube.ConcentricTubeRobot] calls by
default (``backend="numba"``).

It follows the JAX model step for step (so both find the same equilibrium, to rounding):

* the transition-aligned grid of ``CosseratModel._grid`` (zero-length padding steps skipped);
* classical RK4 of the state equations (the module docstring of ``cosserat_ctr``), the
  stages' cos / sin of the tube angles by angle addition from the step's first (`angles`);
* the shooting Jacobian from the tangent-linear equations integrated beside the state, the
  same RK4 applied to (y, dy/dx): the exact derivative of the discrete residual, as
  ``jax.jacfwd`` gives it;
* Newton with the Armijo backtracking and the zero-guess fallback of
  [`continuumkit.roots.newton`][continuumkit.roots.newton], Broyden's good method of
  [`continuumkit.roots.broyden`][continuumkit.roots.broyden], the restart list, the coarse-grid
  iterations, the lumped torsion guess and the Richardson estimate of the tip's integration error,
  each as documented on ``CosseratModel``.

One source for one configuration and for a batch in SIMD lanes: the equations, their tangent,
RK4 and the root finders are written with the lane operations of
[`continuumkit.kinematics.lanes`][continuumkit.kinematics.lanes]. Given 1-D state arrays they are
the scalar kernels; given work arrays with a trailing axis of four configurations
([`cosserat_lanes`][continuumkit.kinematics.cosserat_lanes]) numba compiles the same source into
kernels that integrate four in lockstep. Newton and Broyden run over rows (`newton_rows`,
`broyden_rows`): one row for a solve, four for a group of a batch.

Robot parameters travel as one array P (5, N): rows k, c, kappa, straight length, length.
Small linear systems (N + 2 unknowns) are solved by Gaussian elimination with partial
pivoting, written out; a singular matrix gives a non-finite step, which the root finders treat
as "no step", as the JAX model does.
"""

from __future__ import annotations

import math

import numpy as np

from continuumkit.kinematics import lanes
from continuumkit.kinematics.lanes import (
    add,
    cos_sin,
    div,
    get_lane,
    ld,
    ld2,
    libm_where_far,
    mul,
    neg,
    pos,
    set_lane,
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

__all__ = ["batch", "guess", "make_grid", "solve"]

# the budgets of the JAX model (cosserat_ctr), repeated so both run the same iterations
BROYDEN_BUDGET = 6
BATCH_ITERATIONS, BATCH_HALVINGS, BATCH_BROYDEN = 1, 3, 10
REFINE_BUDGET = 4
COARSE_TOL_FACTOR = 1e3
GUESS_ITERATIONS = 30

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
    n = b.shape[0]
    a = A.copy()
    v = b.copy()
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
