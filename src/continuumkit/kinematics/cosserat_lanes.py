"""A batch of concentric-tube solves in SIMD lanes: `batch` returns the answers of
[`continuumkit.kinematics.cosserat_native.batch`][continuumkit.kinematics.cosserat_native.batch] to
the bit, about 1.7 times as fast.

LANES configurations integrate in lockstep. Every quantity of the state equations is a 4-tuple,
one entry per configuration, which LLVM's SLP vectorizer turns into AVX instructions (these
kernels compile with it on:
[`continuumkit.native.slp_vectorizer`][continuumkit.native.slp_vectorizer], in the warm-up of
[`continuumkit.kinematics.concentric_tube`][continuumkit.kinematics.concentric_tube]): an
integration of four configurations costs about two of one. Each lane performs the scalar kernels'
floating-point operations in their order (no reassociation, no fused multiply-add), so the lanes
return the scalar kernels' answers to the bit (tested). A lane whose configuration has converged, or
a padding lane, integrates along and is ignored: a group of four costs its slowest member's
iterations.

The batch's algorithm is that of the scalar kernels (``cosserat_native.batch_member``): one
damped Newton step on the coarse grid with its Jacobian on the shortest grid (tangent-linear
equations), Broyden on the coarse grid, Broyden on the full grid from Newton's Jacobian; the
members that leave unconverged take the scalar pass with restarts, one at a time. These
kernels compile in their own process after the solver's
([`continuumkit.native.Kernels`][continuumkit.native.Kernels]); until they are ready, batches run on
the scalar kernel, with the same answers.
"""

from __future__ import annotations

import numpy as np

from continuumkit.kinematics.cosserat_native import (
    BATCH_BROYDEN,
    BATCH_HALVINGS,
    BATCH_ITERATIONS,
    COARSE_TOL_FACTOR,
    COS_SERIES,
    NEAR,
    REFINE_BUDGET,
    SIN_SERIES,
    batch_member,
    finite,
    grid,
    guess,
    initial_state,
    initial_tangent,
    jacobian_from_tip,
    lin_solve,
    make_grid,
    merit,
    norm_inf,
    residual_from_tip,
    stiffness,
    tube_constants,
)
from continuumkit.native import jit_for

#: the kernel modules these kernels call (their sources version this module's cache)
DEPENDS = ("continuumkit.kinematics.cosserat_native",)
njit = jit_for(__name__, DEPENDS)  # numba, or the interpreter in the twin (continuumkit.native)

__all__ = ["LANES", "batch", "lane_grid"]

LANES = 4


@njit
def _ld(a, q):
    return (a[q, 0], a[q, 1], a[q, 2], a[q, 3])


@njit
def _st(a, q, v):
    a[q, 0] = v[0]
    a[q, 1] = v[1]
    a[q, 2] = v[2]
    a[q, 3] = v[3]


@njit
def _ld1(a):
    return (a[0], a[1], a[2], a[3])


@njit
def _bc(c):
    return (c, c, c, c)


@njit
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3])


@njit
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3])


@njit
def _mul(a, b):
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2], a[3] * b[3])


@njit
def _div(a, b):
    return (a[0] / b[0], a[1] / b[1], a[2] / b[2], a[3] / b[3])


@njit
def _neg(a):
    return (-a[0], -a[1], -a[2], -a[3])


@njit
def _pos(a):
    return (a[0] > 0, a[1] > 0, a[2] > 0, a[3] > 0)


@njit
def _any(m):
    return m[0] or m[1] or m[2] or m[3]


@njit
def _where(m, a, b):
    return (
        a[0] if m[0] else b[0],
        a[1] if m[1] else b[1],
        a[2] if m[2] else b[2],
        a[3] if m[3] else b[3],
    )


@njit
def lane_grid(P, betas, members, n_steps, h, Kst, cm):
    """The grids (`grid`) of the lanes' configurations betas[members] side by side: step
    lengths h and stiffnesses Kst (`stiffness`) (n_steps, LANES), curved masks cm
    (n_steps, n, LANES)."""
    n = betas.shape[1]
    start = np.empty(n_steps)
    hh = np.empty(n_steps)
    pres = np.empty((n_steps, n), np.bool_)
    curv = np.empty((n_steps, n), np.bool_)
    for lane in range(LANES):
        grid(P, betas[members[lane]], n_steps, start, hh, pres, curv)
        for j in range(n_steps):
            h[j, lane] = hh[j]
            Kst[j, lane] = stiffness(P, pres[j], n)
            for i in range(n):
                cm[j, i, lane] = curv[j, i]


@njit
def angles_lanes(y, cm, n, anchor, cs, first):
    """`angles` in every lane: y (ny, LANES), cm (n, LANES), anchor (3, n, LANES); cs
    (2 n, LANES) receives cos and sin of theta_i in rows 2 i and 2 i + 1."""
    y12 = _ld(y, 12)
    for i in range(n):
        th = _sub(_ld(y, 12 + i), y12)
        if first:
            for lane in range(LANES):
                if cm[i, lane]:
                    c, s = np.cos(th[lane]), np.sin(th[lane])
                    anchor[0, i, lane], anchor[1, i, lane], anchor[2, i, lane] = th[lane], c, s
                    cs[2 * i, lane], cs[2 * i + 1, lane] = c, s
        else:  # _sincos_near in every lane at once, then libm where a lane is far
            d = _sub(th, _ld(anchor[0], i))
            e = _mul(d, d)
            sd = _bc(SIN_SERIES[6])
            cd = _bc(COS_SERIES[6])
            for q in range(5, -1, -1):
                sd = _add(_bc(SIN_SERIES[q]), _mul(e, sd))
                cd = _add(_bc(COS_SERIES[q]), _mul(e, cd))
            sd = _mul(sd, d)
            c0, s0 = _ld(anchor[1], i), _ld(anchor[2], i)
            _st(cs, 2 * i, _sub(_mul(c0, cd), _mul(s0, sd)))
            _st(cs, 2 * i + 1, _add(_mul(s0, cd), _mul(c0, sd)))
            for lane in range(LANES):
                if cm[i, lane] and not abs(d[lane]) < NEAR:
                    cs[2 * i, lane], cs[2 * i + 1, lane] = np.cos(th[lane]), np.sin(th[lane])


@njit
def rhs_lanes(y, F, n, K, C, cm, cs, out):
    """`rhs` in every lane: y, out (ny, LANES), F (3, LANES), K (LANES,), cm (n, LANES),
    cs from `angles_lanes`."""
    zero = _bc(0.0)
    s0 = zero
    s1 = zero
    for i in range(n):
        m = _ld(cm, i)
        c0 = _bc(C[0, i])
        s0 = _where(m, _add(s0, _mul(_ld(cs, 2 * i), c0)), s0)
        s1 = _where(m, _add(s1, _mul(_ld(cs, 2 * i + 1), c0)), s1)
    mo = 12 + 2 * n
    m0, m1, m2 = _ld(y, mo), _ld(y, mo + 1), _ld(y, mo + 2)
    y3, y4, y5 = _ld(y, 3), _ld(y, 4), _ld(y, 5)
    y6, y7, y8 = _ld(y, 6), _ld(y, 7), _ld(y, 8)
    y9, y10, y11 = _ld(y, 9), _ld(y, 10), _ld(y, 11)
    mb0 = _add(_add(_mul(y3, m0), _mul(y6, m1)), _mul(y9, m2))
    mb1 = _add(_add(_mul(y4, m0), _mul(y7, m1)), _mul(y10, m2))
    k = _ld1(K)
    ux = _div(_add(mb0, s0), k)
    uy = _div(_add(mb1, s1), k)
    uz = _ld(y, 12 + n)
    _st(out, 0, y5)
    _st(out, 1, y8)
    _st(out, 2, y11)
    _st(out, 3, _sub(_mul(y4, uz), _mul(y5, uy)))
    _st(out, 4, _sub(_mul(y5, ux), _mul(y3, uz)))
    _st(out, 5, _sub(_mul(y3, uy), _mul(y4, ux)))
    _st(out, 6, _sub(_mul(y7, uz), _mul(y8, uy)))
    _st(out, 7, _sub(_mul(y8, ux), _mul(y6, uz)))
    _st(out, 8, _sub(_mul(y6, uy), _mul(y7, ux)))
    _st(out, 9, _sub(_mul(y10, uz), _mul(y11, uy)))
    _st(out, 10, _sub(_mul(y11, ux), _mul(y9, uz)))
    _st(out, 11, _sub(_mul(y9, uy), _mul(y10, ux)))
    for i in range(n):
        _st(out, 12 + i, _ld(y, 12 + n + i))
        uiy = _add(_mul(_neg(_ld(cs, 2 * i + 1)), ux), _mul(_ld(cs, 2 * i), uy))
        _st(out, 12 + n + i, _where(_ld(cm, i), _mul(_bc(C[1, i]), uiy), zero))
    F0, F1, F2 = _ld(F, 0), _ld(F, 1), _ld(F, 2)
    _st(out, mo, _neg(_sub(_mul(y8, F2), _mul(y11, F1))))
    _st(out, mo + 1, _neg(_sub(_mul(y11, F0), _mul(y5, F2))))
    _st(out, mo + 2, _neg(_sub(_mul(y5, F1), _mul(y8, F0))))


@njit
def integrate_lanes(P, X, betas, alphas, members, F, lg, C, y):
    """`integrate` in every lane (no nodes kept): X (LANES, n + 2) the lanes' shooting
    vectors, F (3, LANES), lg = (h, Kst, cm) from `lane_grid`, C from
    `tube_constants`; y (ny, LANES) ends at the tips."""
    h, Kst, cm = lg
    n = betas.shape[1]
    ny = y.shape[0]
    yl = np.empty(ny)
    for lane in range(LANES):
        b = members[lane]
        initial_state(P, X[lane], betas[b], alphas[b], n, yl)
        for q in range(ny):
            y[q, lane] = yl[q]
    k = np.empty((ny, LANES))
    acc = np.empty((ny, LANES))
    yt = np.empty((ny, LANES))
    cs = np.zeros((2 * n, LANES))
    anchor = np.zeros((3, n, LANES))
    for j in range(h.shape[0]):
        hj = _ld(h, j)
        live = _pos(hj)
        if not _any(live):
            continue
        half = _mul(_bc(0.5), hj)
        sixth = _div(hj, _bc(6.0))
        two = _bc(2.0)
        K = Kst[j]
        cmj = cm[j]
        angles_lanes(y, cmj, n, anchor, cs, True)
        rhs_lanes(y, F, n, K, C, cmj, cs, k)
        for q in range(ny):
            kq = _ld(k, q)
            _st(acc, q, kq)
            _st(yt, q, _add(_ld(y, q), _mul(half, kq)))
        angles_lanes(yt, cmj, n, anchor, cs, False)
        rhs_lanes(yt, F, n, K, C, cmj, cs, k)
        for q in range(ny):
            kq = _ld(k, q)
            _st(acc, q, _add(_ld(acc, q), _mul(two, kq)))
            _st(yt, q, _add(_ld(y, q), _mul(half, kq)))
        angles_lanes(yt, cmj, n, anchor, cs, False)
        rhs_lanes(yt, F, n, K, C, cmj, cs, k)
        for q in range(ny):
            kq = _ld(k, q)
            _st(acc, q, _add(_ld(acc, q), _mul(two, kq)))
            _st(yt, q, _add(_ld(y, q), _mul(hj, kq)))
        angles_lanes(yt, cmj, n, anchor, cs, False)
        rhs_lanes(yt, F, n, K, C, cmj, cs, k)
        for q in range(ny):
            yq = _ld(y, q)
            _st(y, q, _where(live, _add(yq, _mul(sixth, _add(_ld(acc, q), _ld(k, q)))), yq))


@njit
def residual_lanes(P, X, betas, alphas, F, Ms, members, lg, C, R, TIP, y, yl):
    """`residual` in every lane: R (LANES, n + 2) and the tips TIP (LANES, 3); y and yl
    are work space (ny, LANES) and (ny,)."""
    integrate_lanes(P, X, betas, alphas, members, F, lg, C, y)
    for lane in range(LANES):
        for q in range(y.shape[0]):
            yl[q] = y[q, lane]
        b = members[lane]
        residual_from_tip(P, betas[b], Ms[b], yl, R[lane])
        TIP[lane, 0], TIP[lane, 1], TIP[lane, 2] = yl[0], yl[1], yl[2]


@njit
def broyden_lanes(P, betas, alphas, F, Ms, members, lg, C, X, R, J, TIP, tol, max_it, live, out):
    """`broyden_from` in every live lane, in lockstep: from (X, R = r(X), J) (LANES rows
    each) to the accepted iterates (X, R, J, TIP on return); out (2, LANES) receives the
    residual norms (row 0) and the converged flags as 0 / 1 (row 1)."""
    nx = X.shape[1]
    ny = 15 + 2 * betas.shape[1]
    y = np.empty((ny, LANES))
    yl = np.empty(ny)
    X1 = np.empty((LANES, nx))
    R1 = np.empty((LANES, nx))
    TIP1 = np.empty((LANES, 3))
    DX = np.empty((LANES, nx))
    it = np.zeros(LANES, np.int64)
    ok = np.ones(LANES, np.bool_)
    act = np.empty(LANES, np.bool_)
    for lane in range(LANES):
        if not finite(R[lane]):
            R[lane, :] = np.inf
    while True:
        busy = False
        for lane in range(LANES):
            act[lane] = live[lane] and norm_inf(R[lane]) > tol and it[lane] < max_it and ok[lane]
            busy = busy or act[lane]
        if not busy:
            break
        for lane in range(LANES):
            X1[lane, :] = X[lane]
            if act[lane]:
                dx = DX[lane]
                lin_solve(J[lane], R[lane], dx)
                if finite(dx):
                    for q in range(nx):
                        dx[q] = -dx[q]
                else:
                    dx[:] = 0.0
                for q in range(nx):
                    X1[lane, q] = X[lane, q] + dx[q]
        residual_lanes(P, X1, betas, alphas, F, Ms, members, lg, C, R1, TIP1, y, yl)
        for lane in range(LANES):
            if not act[lane]:
                continue
            r, r1, x, x1, dx, Jl = R[lane], R1[lane], X[lane], X1[lane], DX[lane], J[lane]
            if not finite(r1):
                r1[:] = np.inf
            s_new, s_old, dd = 0.0, 0.0, 0.0
            for q in range(nx):
                s_new += r1[q] * r1[q]
                s_old += r[q] * r[q]
                dd += dx[q] * dx[q]
            ok[lane] = s_new < s_old
            it[lane] += 1
            if ok[lane]:
                dd = max(dd, 1e-300)
                for row in range(nx):
                    jd = 0.0
                    for q in range(nx):
                        jd += Jl[row, q] * dx[q]
                    f = (r1[row] - r[row] - jd) / dd
                    for q in range(nx):
                        Jl[row, q] += f * dx[q]
                x[:] = x1
                r[:] = r1
                TIP[lane, :] = TIP1[lane]
    for lane in range(LANES):
        out[0, lane] = norm_inf(R[lane])
        out[1, lane] = 1.0 if out[0, lane] <= tol else 0.0


@njit
def _ld3(a, q, c):
    return (a[q, c, 0], a[q, c, 1], a[q, c, 2], a[q, c, 3])


@njit
def _st3(a, q, c, v):
    a[q, c, 0] = v[0]
    a[q, c, 1] = v[1]
    a[q, c, 2] = v[2]
    a[q, c, 3] = v[3]


@njit
def rhs_tangent_lanes(y, dY, F, n, K, C, cm, cs, out, dout):
    """`rhs_tangent` in every lane: dY, dout (ny, n + 2, LANES), the rest as in
    `rhs_lanes`."""
    rhs_lanes(y, F, n, K, C, cm, cs, out)
    nx = dY.shape[1]
    mo = 12 + 2 * n
    zero = _bc(0.0)
    s0 = zero
    s1 = zero
    for i in range(n):
        m = _ld(cm, i)
        c0 = _bc(C[0, i])
        s0 = _where(m, _add(s0, _mul(_ld(cs, 2 * i), c0)), s0)
        s1 = _where(m, _add(s1, _mul(_ld(cs, 2 * i + 1), c0)), s1)
    m0, m1, m2 = _ld(y, mo), _ld(y, mo + 1), _ld(y, mo + 2)
    y3, y4, y6, y7, y9, y10 = _ld(y, 3), _ld(y, 4), _ld(y, 6), _ld(y, 7), _ld(y, 9), _ld(y, 10)
    mb0 = _add(_add(_mul(y3, m0), _mul(y6, m1)), _mul(y9, m2))
    mb1 = _add(_add(_mul(y4, m0), _mul(y7, m1)), _mul(y10, m2))
    k = _ld1(K)
    ux = _div(_add(mb0, s0), k)
    uy = _div(_add(mb1, s1), k)
    uz = _ld(y, 12 + n)
    F0, F1, F2 = _ld(F, 0), _ld(F, 1), _ld(F, 2)
    for col in range(nx):
        # d(R^T m)_xy, six terms summed left to right as in rhs_tangent
        dm0, dm1, dm2 = _ld3(dY, mo, col), _ld3(dY, mo + 1, col), _ld3(dY, mo + 2, col)
        dux = _add(_mul(_ld3(dY, 3, col), m0), _mul(_ld3(dY, 6, col), m1))
        dux = _add(_add(dux, _mul(_ld3(dY, 9, col), m2)), _mul(y3, dm0))
        dux = _add(_add(dux, _mul(y6, dm1)), _mul(y9, dm2))
        duy = _add(_mul(_ld3(dY, 4, col), m0), _mul(_ld3(dY, 7, col), m1))
        duy = _add(_add(duy, _mul(_ld3(dY, 10, col), m2)), _mul(y4, dm0))
        duy = _add(_add(duy, _mul(y7, dm1)), _mul(y10, dm2))
        dth1 = _ld3(dY, 12, col)
        for i in range(n):
            m = _ld(cm, i)
            c0 = _bc(C[0, i])
            c, s = _mul(_ld(cs, 2 * i), c0), _mul(_ld(cs, 2 * i + 1), c0)
            dth = _sub(_ld3(dY, 12 + i, col), dth1)
            dux = _where(m, _sub(dux, _mul(s, dth)), dux)
            duy = _where(m, _add(duy, _mul(c, dth)), duy)
        dux = _div(dux, k)
        duy = _div(duy, k)
        duz = _ld3(dY, 12 + n, col)
        for i in range(3):
            a, b, c = 3 + 3 * i, 4 + 3 * i, 5 + 3 * i
            r0, r1, r2 = _ld(y, a), _ld(y, b), _ld(y, c)
            q0, q1, q2 = _ld3(dY, a, col), _ld3(dY, b, col), _ld3(dY, c, col)
            va = _sub(_add(_sub(_mul(q1, uz), _mul(q2, uy)), _mul(r1, duz)), _mul(r2, duy))
            vb = _sub(_add(_sub(_mul(q2, ux), _mul(q0, uz)), _mul(r2, dux)), _mul(r0, duz))
            vc = _sub(_add(_sub(_mul(q0, uy), _mul(q1, ux)), _mul(r0, duy)), _mul(r1, dux))
            _st3(dout, a, col, va)
            _st3(dout, b, col, vb)
            _st3(dout, c, col, vc)
        for i in range(n):
            _st3(dout, 12 + i, col, _ld3(dY, 12 + n + i, col))
            c, s = _ld(cs, 2 * i), _ld(cs, 2 * i + 1)
            dth = _sub(_ld3(dY, 12 + i, col), dth1)
            duiy = _sub(_mul(_mul(_neg(c), dth), ux), _mul(s, dux))
            duiy = _add(_sub(duiy, _mul(_mul(s, dth), uy)), _mul(c, duy))
            _st3(dout, 12 + n + i, col, _where(_ld(cm, i), _mul(_bc(C[1, i]), duiy), zero))
        e0, e1, e2 = _ld3(dY, 5, col), _ld3(dY, 8, col), _ld3(dY, 11, col)
        _st3(dout, mo, col, _neg(_sub(_mul(e1, F2), _mul(e2, F1))))
        _st3(dout, mo + 1, col, _neg(_sub(_mul(e2, F0), _mul(e0, F2))))
        _st3(dout, mo + 2, col, _neg(_sub(_mul(e0, F1), _mul(e1, F0))))


@njit
def integrate_tangent_lanes(P, X, betas, alphas, members, F, lg, C, y, dY):
    """`integrate_tangent` in every lane: y (ny, LANES), dY (ny, n + 2, LANES)."""
    h, Kst, cm = lg
    n = betas.shape[1]
    ny, nx = dY.shape[0], dY.shape[1]
    yl = np.empty(ny)
    dYl = np.empty((ny, nx))
    for lane in range(LANES):
        b = members[lane]
        initial_tangent(P, X[lane], betas[b], alphas[b], n, yl, dYl)
        for q in range(ny):
            y[q, lane] = yl[q]
            for col in range(nx):
                dY[q, col, lane] = dYl[q, col]
    k = np.empty((ny, LANES))
    acc = np.empty((ny, LANES))
    yt = np.empty((ny, LANES))
    dk = np.zeros((ny, nx, LANES))
    dacc = np.zeros((ny, nx, LANES))
    dyt = np.zeros((ny, nx, LANES))
    cs = np.zeros((2 * n, LANES))
    anchor = np.zeros((3, n, LANES))
    two = _bc(2.0)
    for j in range(h.shape[0]):
        hj = _ld(h, j)
        live = _pos(hj)
        if not _any(live):
            continue
        half = _mul(_bc(0.5), hj)
        sixth = _div(hj, _bc(6.0))
        K = Kst[j]
        cmj = cm[j]
        angles_lanes(y, cmj, n, anchor, cs, True)
        rhs_tangent_lanes(y, dY, F, n, K, C, cmj, cs, k, dk)
        for q in range(ny):
            kq = _ld(k, q)
            _st(acc, q, kq)
            _st(yt, q, _add(_ld(y, q), _mul(half, kq)))
        for q in range(3, ny):
            for col in range(nx):
                dkq = _ld3(dk, q, col)
                _st3(dacc, q, col, dkq)
                _st3(dyt, q, col, _add(_ld3(dY, q, col), _mul(half, dkq)))
        angles_lanes(yt, cmj, n, anchor, cs, False)
        rhs_tangent_lanes(yt, dyt, F, n, K, C, cmj, cs, k, dk)
        for q in range(ny):
            kq = _ld(k, q)
            _st(acc, q, _add(_ld(acc, q), _mul(two, kq)))
            _st(yt, q, _add(_ld(y, q), _mul(half, kq)))
        for q in range(3, ny):
            for col in range(nx):
                dkq = _ld3(dk, q, col)
                _st3(dacc, q, col, _add(_ld3(dacc, q, col), _mul(two, dkq)))
                _st3(dyt, q, col, _add(_ld3(dY, q, col), _mul(half, dkq)))
        angles_lanes(yt, cmj, n, anchor, cs, False)
        rhs_tangent_lanes(yt, dyt, F, n, K, C, cmj, cs, k, dk)
        for q in range(ny):
            kq = _ld(k, q)
            _st(acc, q, _add(_ld(acc, q), _mul(two, kq)))
            _st(yt, q, _add(_ld(y, q), _mul(hj, kq)))
        for q in range(3, ny):
            for col in range(nx):
                dkq = _ld3(dk, q, col)
                _st3(dacc, q, col, _add(_ld3(dacc, q, col), _mul(two, dkq)))
                _st3(dyt, q, col, _add(_ld3(dY, q, col), _mul(hj, dkq)))
        angles_lanes(yt, cmj, n, anchor, cs, False)
        rhs_tangent_lanes(yt, dyt, F, n, K, C, cmj, cs, k, dk)
        for q in range(ny):
            yq = _ld(y, q)
            _st(y, q, _where(live, _add(yq, _mul(sixth, _add(_ld(acc, q), _ld(k, q)))), yq))
        for q in range(3, ny):
            for col in range(nx):
                dq = _ld3(dY, q, col)
                step = _mul(sixth, _add(_ld3(dacc, q, col), _ld3(dk, q, col)))
                _st3(dY, q, col, _where(live, _add(dq, step), dq))


@njit
def newton_lanes(
    P, betas, alphas, F, Ms, members, lg, lg_jac, C, X0, tol, max_it, halvings, live, X, J, R
):
    """`newton_into` in every live lane, in lockstep: residuals on the lanes' grids lg,
    Jacobians on lg_jac; X, J and R receive each lane's iterate, last Jacobian and residual."""
    nx = X.shape[1]
    ny = 15 + 2 * betas.shape[1]
    y = np.empty((ny, LANES))
    yl = np.empty(ny)
    dY = np.empty((ny, nx, LANES))
    dYl = np.empty((ny, nx))
    TIP = np.empty((LANES, 3))
    Xn = np.empty((LANES, nx))
    Rn = np.empty((LANES, nx))
    Rt = np.empty((LANES, nx))
    DX = np.empty((LANES, nx))
    a = np.ones(LANES)
    f0 = np.empty(LANES)
    it = np.zeros(LANES, np.int64)
    tries = np.zeros(LANES, np.int64)
    act = np.empty(LANES, np.bool_)
    need = np.empty(LANES, np.bool_)
    stopped = np.zeros(LANES, np.bool_)
    X[:, :] = X0
    residual_lanes(P, X, betas, alphas, F, Ms, members, lg, C, R, TIP, y, yl)
    redo = False
    for lane in range(LANES):
        need[lane] = live[lane] and not finite(R[lane])
        redo = redo or need[lane]
    if redo:  # a non-finite start: from zero instead
        for lane in range(LANES):
            Xn[lane, :] = X[lane]
            if need[lane]:
                Xn[lane, :] = 0.0
        residual_lanes(P, Xn, betas, alphas, F, Ms, members, lg, C, Rt, TIP, y, yl)
        for lane in range(LANES):
            if need[lane]:
                X[lane, :] = 0.0
                R[lane, :] = Rt[lane]
    for lane in range(LANES):
        J[lane, :, :] = 0.0
        for q in range(nx):
            J[lane, q, q] = 1.0
    while True:
        busy = False
        for lane in range(LANES):
            act[lane] = live[lane] and not stopped[lane] and norm_inf(R[lane]) > tol
            act[lane] = act[lane] and it[lane] < max_it
            busy = busy or act[lane]
        if not busy:
            break
        integrate_tangent_lanes(P, X, betas, alphas, members, F, lg_jac, C, y, dY)
        for lane in range(LANES):
            Xn[lane, :] = X[lane]
            if not act[lane]:
                continue
            b = members[lane]
            for q in range(ny):
                yl[q] = y[q, lane]
                for col in range(nx):
                    dYl[q, col] = dY[q, col, lane]
            jacobian_from_tip(P, betas[b], Ms[b], yl, dYl, J[lane])
            dx = DX[lane]
            lin_solve(J[lane], R[lane], dx)
            if finite(dx):
                for q in range(nx):
                    dx[q] = -dx[q]
            else:
                dx[:] = 0.0
            f0[lane] = merit(R[lane])
            a[lane] = 1.0
            tries[lane] = 0
            for q in range(nx):
                Xn[lane, q] = X[lane, q] + dx[q]
        residual_lanes(P, Xn, betas, alphas, F, Ms, members, lg, C, Rn, TIP, y, yl)
        while True:  # Armijo backtracking, lane by lane
            more = False
            for lane in range(LANES):
                need[lane] = act[lane] and tries[lane] < halvings
                need[lane] = need[lane] and merit(Rn[lane]) > (1.0 - 2e-4 * a[lane]) * f0[lane]
                more = more or need[lane]
            if not more:
                break
            for lane in range(LANES):
                if need[lane]:
                    a[lane] = 0.5 * a[lane]
                    for q in range(nx):
                        Xn[lane, q] = X[lane, q] + a[lane] * DX[lane, q]
            residual_lanes(P, Xn, betas, alphas, F, Ms, members, lg, C, Rt, TIP, y, yl)
            for lane in range(LANES):
                if need[lane]:
                    Rn[lane, :] = Rt[lane]
                    tries[lane] += 1
        for lane in range(LANES):
            if not act[lane]:
                continue
            it[lane] += 1
            if merit(Rn[lane]) < f0[lane]:
                X[lane, :] = Xn[lane]
                R[lane, :] = Rn[lane]
            else:  # a failed line search keeps the last finite iterate and stops
                stopped[lane] = True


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
    """Every configuration of a batch (the arguments of ``cosserat_native.batch``), the answers
    of that scalar kernel to the bit: the fast pass in SIMD lanes, LANES configurations at a
    time, then the pass with restarts, one at a time, for the few the fast pass leaves
    unconverged."""
    B, n = betas.shape
    nx = n + 2
    ny = 15 + 2 * n
    ctol = tol * COARSE_TOL_FACTOR
    C = np.empty((2, n))
    tube_constants(P, n, C)
    members = np.empty(LANES, np.int64)
    live = np.empty(LANES, np.bool_)
    X = np.empty((LANES, nx))
    R = np.empty((LANES, nx))
    J = np.empty((LANES, nx, nx))
    JN = np.empty((LANES, nx, nx))
    TIP = np.empty((LANES, 3))
    F = np.empty((3, LANES))
    out = np.empty((2, LANES))
    coarse = (
        np.empty((coarse_steps, LANES)),
        np.empty((coarse_steps, LANES)),
        np.empty((coarse_steps, n, LANES), np.bool_),
    )
    jac = (
        np.empty((jac_steps, LANES)),
        np.empty((jac_steps, LANES)),
        np.empty((jac_steps, n, LANES), np.bool_),
    )
    X0 = np.empty((LANES, nx))
    full = (
        np.empty((n_steps, LANES)),
        np.empty((n_steps, LANES)),
        np.empty((n_steps, n, LANES), np.bool_),
    )
    y = np.empty((ny, LANES))
    yl = np.empty(ny)
    x = np.empty(nx)
    tip = np.empty(3)
    for first in range(0, B, LANES):
        for lane in range(LANES):
            b = min(first + lane, B - 1)  # padding lanes repeat the last configuration
            members[lane] = b
            live[lane] = first + lane < B
            for q in range(3):
                F[q, lane] = Fs[b, q]
            X0[lane, :] = 0.0
            if not live[lane]:
                continue
            if has_guess[b]:
                X0[lane, :] = x0s[b]
            else:
                guess(P, betas[b], alphas[b], X0[lane])
        # the fast pass's damped Newton step on the coarse grid (batch_member)
        lane_grid(P, betas, members, coarse_steps, coarse[0], coarse[1], coarse[2])
        lane_grid(P, betas, members, jac_steps, jac[0], jac[1], jac[2])
        newton_lanes(
            P,
            betas,
            alphas,
            F,
            Ms,
            members,
            coarse,
            jac,
            C,
            X0,
            ctol,
            BATCH_ITERATIONS,
            BATCH_HALVINGS,
            live,
            X,
            J,
            R,
        )
        JN[:, :, :] = J
        # Broyden on the coarse grid, then on the full grid from Newton's Jacobian
        broyden_lanes(
            P,
            betas,
            alphas,
            F,
            Ms,
            members,
            coarse,
            C,
            X,
            R,
            J,
            TIP,
            ctol,
            BATCH_BROYDEN,
            live,
            out,
        )
        lane_grid(P, betas, members, n_steps, full[0], full[1], full[2])
        residual_lanes(P, X, betas, alphas, F, Ms, members, full, C, R, TIP, y, yl)
        J[:, :, :] = JN
        broyden_lanes(
            P, betas, alphas, F, Ms, members, full, C, X, R, J, TIP, tol, REFINE_BUDGET, live, out
        )
        for lane in range(LANES):
            if not live[lane]:
                continue
            b = members[lane]
            conv[b], rnorm[b] = False, np.inf
            if out[1, lane] > 0 or out[0, lane] < rnorm[b]:
                conv[b], rnorm[b] = out[1, lane] > 0, out[0, lane]
                xs[b, :] = X[lane]
                tips[b, :] = TIP[lane]
            if conv[b]:
                continue
            c, r = batch_member(
                P,
                restarts,
                betas[b],
                alphas[b],
                Fs[b],
                Ms[b],
                x0s[b],
                has_guess[b],
                True,
                tol,
                max_it,
                restart_budget,
                make_grid(P, betas[b], n_steps),
                make_grid(P, betas[b], coarse_steps),
                make_grid(P, betas[b], jac_steps),
                x,
                tip,
            )
            if c or r < rnorm[b]:
                conv[b], rnorm[b] = c, r
                xs[b, :] = x
                tips[b, :] = tip
