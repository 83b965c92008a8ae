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

Robot parameters travel as one array P (5, N): rows k, c, kappa, straight length, length.
Small linear systems (N + 2 unknowns) are solved by Gaussian elimination with partial
pivoting, written out; a singular matrix gives a non-finite step, which the root finders treat
as "no step", as the JAX model does.
"""

from __future__ import annotations

import math

import numpy as np

from continuumkit.native import jit_for

njit = jit_for(__name__)  # numba, or the interpreter in this module's twin (continuumkit.native)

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
def grid(P, beta, n_steps, start, h, present, curved):
    """Fill the aligned grid of ``n_steps`` steps (step starts, lengths, tube masks at each
    step's midpoint); return the steps used (the rest have h = 0 and sit at s = L). Each
    interval between breakpoints gets max(ceil((n_steps - intervals) seg / L), 1) equal
    steps, filled interval by interval."""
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
    for k in range(n_steps):
        mid = start[k] + 0.5 * h[k]
        for i in range(n):
            pres = mid < beta[i] + P[ROW_LEN, i]
            present[k, i] = pres
            curved[k, i] = pres and mid > beta[i] + P[ROW_LS, i]
    return int(total), L


@njit
def make_grid(P, beta, n_steps):
    """The grid of ``n_steps`` for these joints: (start, h, present, curved)."""
    n = beta.shape[0]
    g = (
        np.empty(n_steps),
        np.empty(n_steps),
        np.empty((n_steps, n), np.bool_),
        np.empty((n_steps, n), np.bool_),
    )
    grid(P, beta, n_steps, g[0], g[1], g[2], g[3])
    return g


# -- the state equations and their tangent --------------------------------------------------------


# Taylor coefficients of sin(d) / d and cos(d) in d^2, to d^12: below the rounding of 1 for
# |d| < NEAR (the last term left out, d^14 / 14!, is ~4e-20 there)
SIN_SERIES = (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880, -1 / 39916800, 1 / 6227020800)
COS_SERIES = (1.0, -1 / 2, 1 / 24, -1 / 720, 1 / 40320, -1 / 3628800, 1 / 479001600)
NEAR = 0.25


@njit
def _sincos_near(th, th0, c0, s0):
    """cos and sin of th, given those of a nearby th0: the angle-addition formula with the
    Taylor series of the difference (libm when |th - th0| >= NEAR)."""
    d = th - th0
    if not abs(d) < NEAR:
        return np.cos(th), np.sin(th)
    e = d * d
    sd = SIN_SERIES[6]
    cd = COS_SERIES[6]
    for q in range(5, -1, -1):  # Horner's rule in d^2
        sd = SIN_SERIES[q] + e * sd
        cd = COS_SERIES[q] + e * cd
    sd *= d
    return c0 * cd - s0 * sd, s0 * cd + c0 * sd


@njit
def angles(y, curv, n, anchor, cs, first):
    """cos and sin of theta_i = psi_i - psi_1 at y for the curved tubes, into cs (2, n).

    At a step's first RK4 stage (``first``) they come from libm and are kept in anchor (3, n:
    theta, cos, sin); the later stages' angles lie within h |u_iz - u_1z| of that (over a batch
    of random configurations of the reference robot: median 0.001 rad, 99th percentile 0.06,
    under 1e-4 of them past 0.25), where the angle-addition formula with a short Taylor series
    of the difference costs a fraction of libm's sin and cos and agrees with them to rounding.
    libm's sin and cos had been a third of an integration's time."""
    for i in range(n):
        if curv[i]:
            th = y[12 + i] - y[12]
            if first:
                c, s = np.cos(th), np.sin(th)
                anchor[0, i], anchor[1, i], anchor[2, i] = th, c, s
            else:
                c, s = _sincos_near(th, anchor[0, i], anchor[1, i], anchor[2, i])
            cs[0, i], cs[1, i] = c, s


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
def rhs(y, F, n, K, C, curv, cs, out):
    """y' of the state equations (``CosseratModel._rhs``), written into out, on a step with
    stiffness K (`stiffness`) and curved tubes curv; C from `tube_constants`; cs
    (2, n) holds cos and sin of theta_i at y for the curved tubes (`angles`)."""
    s0 = 0.0
    s1 = 0.0
    for i in range(n):
        if curv[i]:
            s0 += cs[0, i] * C[0, i]
            s1 += cs[1, i] * C[0, i]
    mo = 12 + 2 * n
    m0, m1, m2 = y[mo], y[mo + 1], y[mo + 2]
    # R is stored row-major at y[3:12]; (R^T m)_xy
    mb0 = y[3] * m0 + y[6] * m1 + y[9] * m2
    mb1 = y[4] * m0 + y[7] * m1 + y[10] * m2
    ux = (mb0 + s0) / K
    uy = (mb1 + s1) / K
    uz = y[12 + n]
    out[0] = y[5]
    out[1] = y[8]
    out[2] = y[11]
    for i in range(3):
        r0, r1, r2 = y[3 + 3 * i], y[4 + 3 * i], y[5 + 3 * i]
        out[3 + 3 * i] = r1 * uz - r2 * uy
        out[4 + 3 * i] = r2 * ux - r0 * uz
        out[5 + 3 * i] = r0 * uy - r1 * ux
    for i in range(n):
        out[12 + i] = y[12 + n + i]
        if curv[i]:
            uiy = -cs[1, i] * ux + cs[0, i] * uy
            out[12 + n + i] = C[1, i] * uiy
        else:
            out[12 + n + i] = 0.0
    d0, d1, d2 = y[5], y[8], y[11]
    out[mo] = -(d1 * F[2] - d2 * F[1])
    out[mo + 1] = -(d2 * F[0] - d0 * F[2])
    out[mo + 2] = -(d0 * F[1] - d1 * F[0])


@njit
def rhs_tangent(y, dY, F, n, K, C, curv, cs, out, dout, tmp):
    """y' and its directional derivatives dY' = (df/dy) dY (dY: (ny, m) columns; cs (2, n) as
    in `rhs`; tmp (2, m) is work space), except the rows of p (0-2), which nothing reads.
    Loops run over the columns innermost, on contiguous rows."""
    rhs(y, F, n, K, C, curv, cs, out)
    nx = dY.shape[1]
    mo = 12 + 2 * n
    m0, m1, m2 = y[mo], y[mo + 1], y[mo + 2]
    mb0 = y[3] * m0 + y[6] * m1 + y[9] * m2
    mb1 = y[4] * m0 + y[7] * m1 + y[10] * m2
    s0 = 0.0
    s1 = 0.0
    for i in range(n):
        if curv[i]:
            s0 += cs[0, i] * C[0, i]
            s1 += cs[1, i] * C[0, i]
    ux = (mb0 + s0) / K
    uy = (mb1 + s1) / K
    uz = y[12 + n]
    dux, duy = tmp[0], tmp[1]
    # d(R^T m)_xy and the precurvature terms' derivative through theta_i = psi_i - psi_1
    for col in range(nx):
        dux[col] = (
            dY[3, col] * m0
            + dY[6, col] * m1
            + dY[9, col] * m2
            + y[3] * dY[mo, col]
            + y[6] * dY[mo + 1, col]
            + y[9] * dY[mo + 2, col]
        )
        duy[col] = (
            dY[4, col] * m0
            + dY[7, col] * m1
            + dY[10, col] * m2
            + y[4] * dY[mo, col]
            + y[7] * dY[mo + 1, col]
            + y[10] * dY[mo + 2, col]
        )
    for i in range(n):
        if curv[i]:
            c, s = cs[0, i] * C[0, i], cs[1, i] * C[0, i]
            for col in range(nx):
                dth = dY[12 + i, col] - dY[12, col]
                dux[col] -= s * dth
                duy[col] += c * dth
    for col in range(nx):
        dux[col] /= K
        duy[col] /= K
    for i in range(3):  # (the tangent of p' = R e3 is not needed: see integrate_tangent)
        r0, r1, r2 = y[3 + 3 * i], y[4 + 3 * i], y[5 + 3 * i]
        a, b, c = 3 + 3 * i, 4 + 3 * i, 5 + 3 * i
        for col in range(nx):
            duz = dY[12 + n, col]
            q0, q1, q2 = dY[a, col], dY[b, col], dY[c, col]
            dout[a, col] = q1 * uz - q2 * uy + r1 * duz - r2 * duy[col]
            dout[b, col] = q2 * ux - q0 * uz + r2 * dux[col] - r0 * duz
            dout[c, col] = q0 * uy - q1 * ux + r0 * duy[col] - r1 * dux[col]
    for i in range(n):
        for col in range(nx):
            dout[12 + i, col] = dY[12 + n + i, col]
        if curv[i]:
            c, s = cs[0, i], cs[1, i]
            f = C[1, i]
            for col in range(nx):
                dth = dY[12 + i, col] - dY[12, col]
                duiy = -c * dth * ux - s * dux[col] - s * dth * uy + c * duy[col]
                dout[12 + n + i, col] = f * duiy
        else:
            for col in range(nx):
                dout[12 + n + i, col] = 0.0
    for col in range(nx):
        e0, e1, e2 = dY[5, col], dY[8, col], dY[11, col]
        dout[mo, col] = -(e1 * F[2] - e2 * F[1])
        dout[mo + 1, col] = -(e2 * F[0] - e0 * F[2])
        dout[mo + 2, col] = -(e0 * F[1] - e1 * F[0])


# -- integration ----------------------------------------------------------------------------------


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
def integrate(P, x, beta, alpha, F, g, y, states):
    """RK4 along the grid g = (start, h, present, curved); y ends at the tip. With states of
    shape (n_steps + 1, ny), every node is kept (padding nodes repeat the tip)."""
    _, h, present, curved = g
    n = beta.shape[0]
    ny = y.shape[0]
    initial_state(P, x, beta, alpha, n, y)
    keep = states.shape[0] > 0
    if keep:
        states[0, :] = y
    k = np.empty(ny)
    acc = np.empty(ny)
    yt = np.empty(ny)
    cs = np.empty((2, n))
    anchor = np.empty((3, n))
    C = np.empty((2, n))
    tube_constants(P, n, C)
    for j in range(h.shape[0]):
        hj = h[j]
        if hj > 0:
            curv = curved[j]
            K = stiffness(P, present[j], n)
            angles(y, curv, n, anchor, cs, True)
            rhs(y, F, n, K, C, curv, cs, k)
            for q in range(ny):
                acc[q] = k[q]
                yt[q] = y[q] + 0.5 * hj * k[q]
            angles(yt, curv, n, anchor, cs, False)
            rhs(yt, F, n, K, C, curv, cs, k)
            for q in range(ny):
                acc[q] += 2.0 * k[q]
                yt[q] = y[q] + 0.5 * hj * k[q]
            angles(yt, curv, n, anchor, cs, False)
            rhs(yt, F, n, K, C, curv, cs, k)
            for q in range(ny):
                acc[q] += 2.0 * k[q]
                yt[q] = y[q] + hj * k[q]
            angles(yt, curv, n, anchor, cs, False)
            rhs(yt, F, n, K, C, curv, cs, k)
            for q in range(ny):
                y[q] = y[q] + (hj / 6.0) * (acc[q] + k[q])
        if keep:
            states[j + 1, :] = y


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
def integrate_tangent(P, x, beta, alpha, F, g, y, dY):
    """RK4 of the state and of its derivatives with respect to x (dY: (ny, n + 2))."""
    _, h, present, curved = g
    n = beta.shape[0]
    ny, nx = dY.shape
    initial_tangent(P, x, beta, alpha, n, y, dY)
    k = np.empty(ny)
    acc = np.empty(ny)
    yt = np.empty(ny)
    # p enters no other equation and no residual: its tangent rows (0-2) stay zero, unused
    dk = np.zeros((ny, nx))
    dacc = np.zeros((ny, nx))
    dyt = np.zeros((ny, nx))
    cs = np.empty((2, n))
    anchor = np.empty((3, n))
    C = np.empty((2, n))
    tube_constants(P, n, C)
    tmp = np.empty((2, nx))
    for j in range(h.shape[0]):
        hj = h[j]
        if not hj > 0:
            continue
        curv = curved[j]
        K = stiffness(P, present[j], n)
        angles(y, curv, n, anchor, cs, True)
        rhs_tangent(y, dY, F, n, K, C, curv, cs, k, dk, tmp)
        for q in range(ny):
            acc[q] = k[q]
            yt[q] = y[q] + 0.5 * hj * k[q]
        for q in range(3, ny):
            for col in range(nx):
                dacc[q, col] = dk[q, col]
                dyt[q, col] = dY[q, col] + 0.5 * hj * dk[q, col]
        angles(yt, curv, n, anchor, cs, False)
        rhs_tangent(yt, dyt, F, n, K, C, curv, cs, k, dk, tmp)
        for q in range(ny):
            acc[q] += 2.0 * k[q]
            yt[q] = y[q] + 0.5 * hj * k[q]
        for q in range(3, ny):
            for col in range(nx):
                dacc[q, col] += 2.0 * dk[q, col]
                dyt[q, col] = dY[q, col] + 0.5 * hj * dk[q, col]
        angles(yt, curv, n, anchor, cs, False)
        rhs_tangent(yt, dyt, F, n, K, C, curv, cs, k, dk, tmp)
        for q in range(ny):
            acc[q] += 2.0 * k[q]
            yt[q] = y[q] + hj * k[q]
        for q in range(3, ny):
            for col in range(nx):
                dacc[q, col] += 2.0 * dk[q, col]
                dyt[q, col] = dY[q, col] + hj * dk[q, col]
        angles(yt, curv, n, anchor, cs, False)
        rhs_tangent(yt, dyt, F, n, K, C, curv, cs, k, dk, tmp)
        for q in range(ny):
            y[q] = y[q] + (hj / 6.0) * (acc[q] + k[q])
        for q in range(3, ny):
            for col in range(nx):
                dY[q, col] = dY[q, col] + (hj / 6.0) * (dacc[q, col] + dk[q, col])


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
    the residual at x (``newton``: g_jac = g)."""
    nx = x0.shape[0]
    tip = np.empty(3)
    x[:] = x0
    residual(P, x, beta, alpha, F, M, g, r, tip)
    if not finite(r):
        x[:] = 0.0
        residual(P, x, beta, alpha, F, M, g, r, tip)
    J[:, :] = 0.0
    for q in range(nx):
        J[q, q] = 1.0
    dx = np.empty(nx)
    x_new = np.empty(nx)
    r_new = np.empty(nx)
    it = 0
    while norm_inf(r) > tol and it < max_it:
        residual_and_jacobian(P, x, beta, alpha, F, M, g_jac, r_new, J)
        lin_solve(J, r, dx)
        if finite(dx):
            for q in range(nx):
                dx[q] = -dx[q]
        else:
            dx[:] = 0.0
        f0 = merit(r)
        a = 1.0
        for q in range(nx):
            x_new[q] = x[q] + dx[q]
        residual(P, x_new, beta, alpha, F, M, g, r_new, tip)
        tries = 0
        while merit(r_new) > (1.0 - 2e-4 * a) * f0 and tries < max_halvings:
            a = 0.5 * a
            for q in range(nx):
                x_new[q] = x[q] + a * dx[q]
            residual(P, x_new, beta, alpha, F, M, g, r_new, tip)
            tries += 1
        it += 1
        if merit(r_new) < f0:
            x[:] = x_new
            r[:] = r_new
        else:  # a failed line search keeps the last finite iterate and stops
            break
    res = norm_inf(r)
    return res <= tol, it, res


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
    iterate's on return)."""
    nx = x0.shape[0]
    trial = np.empty_like(states)
    r = r0.copy()
    x[:] = x0
    J[:, :] = J0
    if not finite(r):
        r[:] = np.inf
    dx = np.empty(nx)
    x1 = np.empty(nx)
    r1 = np.empty(nx)
    tip1 = np.empty(3)
    it = 0
    ok = True
    while norm_inf(r) > tol and it < max_it and ok:
        lin_solve(J, r, dx)
        if finite(dx):
            for q in range(nx):
                dx[q] = -dx[q]
        else:
            dx[:] = 0.0
        for q in range(nx):
            x1[q] = x[q] + dx[q]
        residual_keeping(P, x1, beta, alpha, F, M, g, r1, tip1, trial)
        if not finite(r1):
            r1[:] = np.inf
        s_new, s_old, dd = 0.0, 0.0, 0.0
        for q in range(nx):
            s_new += r1[q] * r1[q]
            s_old += r[q] * r[q]
            dd += dx[q] * dx[q]
        ok = s_new < s_old
        it += 1
        if ok:
            dd = max(dd, 1e-300)
            for row in range(nx):
                jd = 0.0
                for q in range(nx):
                    jd += J[row, q] * dx[q]
                f = (r1[row] - r[row] - jd) / dd
                for q in range(nx):
                    J[row, q] += f * dx[q]
            x[:] = x1
            r[:] = r1
            tip[:] = tip1
            states[:, :] = trial
    res = norm_inf(r)
    return res <= tol, it, res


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
