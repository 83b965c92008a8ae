"""The Cosserat rod with tendon loads (Rucker and Webster, IEEE T-RO 27(6), 2011), compiled for
the CPU with numba: the state equations, RK4 along the segments, the jumps where tendons end, the
tip conditions and a damped Newton shooting solver (the robot around them:
[`tendon_robot`][continuumkit.kinematics.tendon_robot]).

The backbone has body-frame shear/extension strain v and curvature u, stiffnesses
K_se = diag(GA, GA, EA) and K_bt = diag(EI, EI, GJ), no precurvature (v* = e3, u* = 0) and no
distributed external load. Tendon i, at the constant position r_i of the disk frame (straight
routing), tension tau_i, runs from the base to the end of its segment; in the body frame its path
has the tangent pb_i = u x r_i + v. With A_i = -tau_i / |pb_i|^3 hat(pb_i)^2, B_i = hat(r_i) A_i,
G = -sum A_i hat(r_i), H = -sum B_i hat(r_i), a_i = A_i (u x pb_i), b_i = r_i x a_i summed over
the tendons that pass the point (Rucker and Webster's Eqs. 17-19 for r_i' = 0):

    [K_se + A   G      ] [v']   [-u x K_se (v - e3) - a                    ]
    [B          K_bt + H] [u'] = [-u x K_bt u - v x K_se (v - e3) - b        ],
    p' = R v,  R' = R hat(u),  l_i' = |pb_i| (tendon i's length, while it runs).

A tendon ending at s pulls that cross-section with the point force F_i = -tau_i pb_i / |pb_i|
(body frame) and moment r_i x F_i. At the tip the internal force n = K_se (v - e3) and moment
m = K_bt u equal R^T f_tip + sum F_i and R^T l_tip + sum r_i x F_i over the tendons ending
there (the six residuals). Between segments, the cross-section's total force n - sum F_i and
moment m - sum r_i x F_i over every tendon through it carry across the end of a segment, where
the ending tendons leave the sum; the tendons that go on turn with the backbone's strain there
(a kink, with its point force on the disk), so their F_i after the end are the new strain's.
(The reference implementation of the benchmark drops the ending tendons' loads only, which
leaves the whole robot out of balance by the continuing tendons' kink: 2e-4 N of a 0.04 N tip
force in one of this package's tests.) Unknowns: the base's internal force
n(0) and moment m(0). Both are scaled by the backbone's own loads, F_c = EI / L^2 and M_c = EI / L
(L the total length): shooting on the strains v(0), u(0) instead is ill-conditioned (a shear
strain of 1e-6 is a force that moves the tip moment like a curvature of 1/m; condition numbers
of 1e11 on the benchmark's robot, where Newton with a difference Jacobian wanders).

State rows: p (0-2), R row-major (3-11), v - e3 (12-14: the strain itself, so that its rounding
error is relative to it, not to 1; times EA it would otherwise floor the force residual near
1e-10 F_c), u (15-17), tendon lengths (18-).
"""

from __future__ import annotations

import math

import numpy as np

from continuumkit.native import jit_for, kernels_from

#: the kernel modules these kernels call (their sources version this module's cache)
DEPENDS = (
    "continuumkit.kinematics.lanes",
    "continuumkit.kinematics.cosserat_rk4",
    "continuumkit.kinematics.cosserat_shooting",
)
njit = jit_for(__name__, DEPENDS)
lin_solve, lin_solve_in_place, norm_inf = kernels_from(
    __name__,
    "continuumkit.kinematics.cosserat_shooting",
    "lin_solve",
    "lin_solve_in_place",
    "norm_inf",
)

__all__ = ["N_STATE", "integrate", "residual", "rhs", "scales", "solve"]

#: the backbone's state rows (the tendon lengths follow them)
N_STATE = 18


@njit
def rhs(y, kse, kbt, routing, tau, active, M, q, z, A, B, dy):
    """dy = y' at one point; ``active[i]``: tendon i passes it. M (6, 6), q (6,), z (6,),
    A, B (3, 3) are work arrays."""
    v0, v1, v2 = y[12], y[13], y[14] + 1.0
    u0, u1, u2 = y[15], y[16], y[17]
    M[:, :] = 0.0
    for i in range(3):
        M[i, i] = kse[i]
        M[3 + i, 3 + i] = kbt[i]
    n0, n1, n2 = kse[0] * v0, kse[1] * v1, kse[2] * y[14]
    m0, m1, m2 = kbt[0] * u0, kbt[1] * u1, kbt[2] * u2
    a0 = a1 = a2 = 0.0
    b0 = b1 = b2 = 0.0
    for t in range(tau.shape[0]):
        dy[N_STATE + t] = 0.0
        if not active[t]:
            continue
        rx, ry, rz = routing[t, 0], routing[t, 1], routing[t, 2]
        # pb = u x r + v
        p0 = u1 * rz - u2 * ry + v0
        p1 = u2 * rx - u0 * rz + v1
        p2 = u0 * ry - u1 * rx + v2
        sq = p0 * p0 + p1 * p1 + p2 * p2
        norm = math.sqrt(sq)
        dy[N_STATE + t] = norm
        if tau[t] == 0.0:
            continue
        c = -tau[t] / (norm * sq)
        pb = (p0, p1, p2)
        for i in range(3):  # A = c hat(pb)^2 = c (pb pb^T - |pb|^2 I)
            for j in range(3):
                A[i, j] = c * (pb[i] * pb[j] - (sq if i == j else 0.0))
        for j in range(3):  # B = hat(r) A: r x each column
            B[0, j] = ry * A[2, j] - rz * A[1, j]
            B[1, j] = rz * A[0, j] - rx * A[2, j]
            B[2, j] = rx * A[1, j] - ry * A[0, j]
        for i in range(3):
            for j in range(3):
                M[i, j] += A[i, j]
                M[3 + i, j] += B[i, j]
            # G = -A hat(r), H = -B hat(r): row i of X hat(r) is -(r x X[i, :])
            M[i, 3] += ry * A[i, 2] - rz * A[i, 1]
            M[i, 4] += rz * A[i, 0] - rx * A[i, 2]
            M[i, 5] += rx * A[i, 1] - ry * A[i, 0]
            M[3 + i, 3] += ry * B[i, 2] - rz * B[i, 1]
            M[3 + i, 4] += rz * B[i, 0] - rx * B[i, 2]
            M[3 + i, 5] += rx * B[i, 1] - ry * B[i, 0]
        # a_t = A (u x pb), b_t = r x a_t
        w0 = u1 * p2 - u2 * p1
        w1 = u2 * p0 - u0 * p2
        w2 = u0 * p1 - u1 * p0
        ai0 = A[0, 0] * w0 + A[0, 1] * w1 + A[0, 2] * w2
        ai1 = A[1, 0] * w0 + A[1, 1] * w1 + A[1, 2] * w2
        ai2 = A[2, 0] * w0 + A[2, 1] * w1 + A[2, 2] * w2
        a0 += ai0
        a1 += ai1
        a2 += ai2
        b0 += ry * ai2 - rz * ai1
        b1 += rz * ai0 - rx * ai2
        b2 += rx * ai1 - ry * ai0
    # d = -u x n - a;  c = -u x m - v x n - b
    q[0] = -(u1 * n2 - u2 * n1) - a0
    q[1] = -(u2 * n0 - u0 * n2) - a1
    q[2] = -(u0 * n1 - u1 * n0) - a2
    q[3] = -(u1 * m2 - u2 * m1) - (v1 * n2 - v2 * n1) - b0
    q[4] = -(u2 * m0 - u0 * m2) - (v2 * n0 - v0 * n2) - b1
    q[5] = -(u0 * m1 - u1 * m0) - (v0 * n1 - v1 * n0) - b2
    lin_solve_in_place(M, q, z)
    for i in range(6):
        dy[12 + i] = z[i]
    for i in range(3):
        r0, r1, r2 = y[3 + 3 * i], y[4 + 3 * i], y[5 + 3 * i]
        dy[i] = r0 * v0 + r1 * v1 + r2 * v2  # p' = R v
        dy[3 + 3 * i] = r1 * u2 - r2 * u1  # row i of R' = R hat(u): R[i, :] x u
        dy[4 + 3 * i] = r2 * u0 - r0 * u2
        dy[5 + 3 * i] = r0 * u1 - r1 * u0


@njit
def _tendon_force(y, r, tau):
    """A tendon's point force on the cross-section where it ends, body frame, and its moment."""
    p0 = y[16] * r[2] - y[17] * r[1] + y[12]
    p1 = y[17] * r[0] - y[15] * r[2] + y[13]
    p2 = y[15] * r[1] - y[16] * r[0] + y[14] + 1.0
    s = -tau / math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    f0, f1, f2 = s * p0, s * p1, s * p2
    return f0, f1, f2, r[1] * f2 - r[2] * f1, r[2] * f0 - r[0] * f2, r[0] * f1 - r[1] * f0


@njit
def _ending_loads(y, routing, tau, tendon_segment, segment, last=-1):
    """The summed point force and moment (body frame) of the tendons that end at the distal end
    of ``segment`` (or of any segment from ``segment`` to ``last``, where ``last`` > segment)."""
    last = max(last, segment)
    f0 = f1 = f2 = l0 = l1 = l2 = 0.0
    for t in range(tau.shape[0]):
        if segment <= tendon_segment[t] <= last and tau[t] != 0.0:
            g0, g1, g2, k0, k1, k2 = _tendon_force(y, routing[t], tau[t])
            f0 += g0
            f1 += g1
            f2 += g2
            l0 += k0
            l1 += k1
            l2 += k2
    return f0, f1, f2, l0, l1, l2


@njit
def scales(kbt, lengths):
    """(F_c, M_c): the force and moment the unknowns and residuals are measured in."""
    total = 0.0
    for seg in range(lengths.shape[0]):
        total += lengths[seg]
    return kbt[0] / (total * total), kbt[0] / total


@njit
def _jump(y, kse, kbt, routing, tau, tendon_segment, seg, n_segments):
    """The strains after the end of segment ``seg``, in place: the cross-section's total force
    and moment (backbone plus the tendons through it) carry over, less the ending tendons'
    point loads. The tendons that go on follow the backbone's new strain, so their pull after
    the jump is solved for by fixed-point iteration (it contracts by about tau r^2 / EI)."""
    f0, f1, f2, l0, l1, l2 = _ending_loads(y, routing, tau, tendon_segment, seg, n_segments)
    n0, n1, n2 = kse[0] * y[12] - f0, kse[1] * y[13] - f1, kse[2] * y[14] - f2
    m0, m1, m2 = kbt[0] * y[15] - l0, kbt[1] * y[16] - l1, kbt[2] * y[17] - l2
    for _ in range(12):
        g0, g1, g2, k0, k1, k2 = _ending_loads(y, routing, tau, tendon_segment, seg + 1, n_segments)
        y[12], y[13], y[14] = (n0 + g0) / kse[0], (n1 + g1) / kse[1], (n2 + g2) / kse[2]
        y[15], y[16], y[17] = (m0 + k0) / kbt[0], (m1 + k1) / kbt[1], (m2 + k2) / kbt[2]


@njit
def integrate(x, kse, kbt, routing, tau, tendon_segment, lengths, n_steps, states):
    """The rod from the base (p = 0, R = I; n(0) = F_c x[:3], m(0) = M_c x[3:]) to the tip by
    RK4, ``n_steps`` per segment; ``states`` (S n_steps + 1, 18 + T) gets every node (at a
    segment end the state after the ending tendons' jump)."""
    ny = states.shape[1]
    T = tau.shape[0]
    M, q, z = np.empty((6, 6)), np.empty(6), np.empty(6)
    A, B = np.empty((3, 3)), np.empty((3, 3))
    k1, k2, k3, k4, yt = np.empty(ny), np.empty(ny), np.empty(ny), np.empty(ny), np.empty(ny)
    active = np.empty(T, np.bool_)
    y0 = states[0]
    y0[:] = 0.0
    y0[3], y0[7], y0[11] = 1.0, 1.0, 1.0
    fc, mc = scales(kbt, lengths)
    for i in range(3):
        y0[12 + i] = fc * x[i] / kse[i]
        y0[15 + i] = mc * x[3 + i] / kbt[i]
    row = 0
    for seg in range(lengths.shape[0]):
        for t in range(T):
            active[t] = tendon_segment[t] >= seg
        h = lengths[seg] / n_steps
        for _ in range(n_steps):
            y = states[row]
            rhs(y, kse, kbt, routing, tau, active, M, q, z, A, B, k1)
            for j in range(ny):
                yt[j] = y[j] + 0.5 * h * k1[j]
            rhs(yt, kse, kbt, routing, tau, active, M, q, z, A, B, k2)
            for j in range(ny):
                yt[j] = y[j] + 0.5 * h * k2[j]
            rhs(yt, kse, kbt, routing, tau, active, M, q, z, A, B, k3)
            for j in range(ny):
                yt[j] = y[j] + h * k3[j]
            rhs(yt, kse, kbt, routing, tau, active, M, q, z, A, B, k4)
            nxt = states[row + 1]
            for j in range(ny):
                nxt[j] = y[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            row += 1
        if seg < lengths.shape[0] - 1:
            _jump(states[row], kse, kbt, routing, tau, tendon_segment, seg, lengths.shape[0])


@njit
def residual(x, kse, kbt, routing, tau, tendon_segment, lengths, n_steps, F, Mt, states, r):
    """The tip conditions r (6,) for base strains x (see the module); ``states`` as in
    `integrate`; F, Mt: the tip force and moment, world frame."""
    integrate(x, kse, kbt, routing, tau, tendon_segment, lengths, n_steps, states)
    y = states[states.shape[0] - 1]
    last = lengths.shape[0] - 1
    f0, f1, f2, l0, l1, l2 = _ending_loads(y, routing, tau, tendon_segment, last)
    # R^T F and R^T Mt (the tip's body frame)
    g = np.zeros(6)
    for i in range(3):
        for j in range(3):
            g[i] += y[3 + 3 * j + i] * F[j]
            g[3 + i] += y[3 + 3 * j + i] * Mt[j]
    fc, mc = scales(kbt, lengths)
    r[0] = (kse[0] * y[12] - g[0] - f0) / fc
    r[1] = (kse[1] * y[13] - g[1] - f1) / fc
    r[2] = (kse[2] * y[14] - g[2] - f2) / fc
    r[3] = (kbt[0] * y[15] - g[3] - l0) / mc
    r[4] = (kbt[1] * y[16] - g[4] - l1) / mc
    r[5] = (kbt[2] * y[17] - g[5] - l2) / mc


#: Broyden iterations a warm start may take before it falls back to Newton
BROYDEN_BUDGET = 8


@njit
def _step(x, dx, t, xt):
    for i in range(6):
        xt[i] = x[i] - t * dx[i]


@njit
def solve(x0, J0, warm, kse, kbt, routing, tau, tendon_segment, lengths, n_steps, F, Mt, tol,
          max_it, x, J, states):  # fmt: skip
    """The tip conditions solved from x0 into x. A ``warm`` start first takes Broyden's good
    method from the Jacobian J0 (one integration an iteration, at most `BROYDEN_BUDGET`, while
    the residual falls); then damped Newton, the Jacobian by forward differences (steps of
    1e-7 (1 + |x_j|), x in units of F_c and M_c), the step halved while the residual's infinity
    norm does not fall (at most 30 halvings). Returns (converged: |r|_inf <= tol, iterations,
    |r|_inf); ``states`` holds the accepted iterate's nodes and J the last Jacobian (for the
    next warm start)."""
    r, rt, dx, xt = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    x[:] = x0
    residual(x, kse, kbt, routing, tau, tendon_segment, lengths, n_steps, F, Mt, states, r)
    res = norm_inf(r)
    work = np.empty_like(states)
    it = 0
    if warm:
        J[:, :] = J0
        while it < BROYDEN_BUDGET and not res <= tol:
            lin_solve(J, r, dx)
            _step(x, dx, 1.0, xt)
            residual(xt, kse, kbt, routing, tau, tendon_segment, lengths, n_steps, F, Mt, work,
                     rt)  # fmt: skip
            trial = norm_inf(rt)
            if not trial < res:
                break
            it += 1
            # J += (dr - J s) s^T / (s^T s), s = -dx the step taken
            ss = 0.0
            for i in range(6):
                ss += dx[i] * dx[i]
            for i in range(6):
                acc = rt[i] - r[i]
                for j in range(6):
                    acc += J[i, j] * dx[j]
                for j in range(6):
                    J[i, j] -= acc * dx[j] / ss
            x[:] = xt
            r[:] = rt
            res = trial
            states[:, :] = work
    while it < max_it and not res <= tol:
        it += 1
        for j in range(6):
            xt[:] = x
            step = 1e-7 * (1.0 + abs(x[j]))
            xt[j] += step
            residual(xt, kse, kbt, routing, tau, tendon_segment, lengths, n_steps, F, Mt, work,
                     rt)  # fmt: skip
            for i in range(6):
                J[i, j] = (rt[i] - r[i]) / step
        lin_solve(J, r, dx)
        t = 1.0
        accepted = False
        for _ in range(31):
            _step(x, dx, t, xt)
            residual(xt, kse, kbt, routing, tau, tendon_segment, lengths, n_steps, F, Mt, work,
                     rt)  # fmt: skip
            trial = norm_inf(rt)
            if trial < res:
                accepted = True
                break
            t *= 0.5
        if not accepted:
            break
        x[:] = xt
        r[:] = rt
        res = trial
        states[:, :] = work
    return res <= tol, it, res
