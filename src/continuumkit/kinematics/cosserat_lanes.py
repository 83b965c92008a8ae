"""A batch of concentric-tube solves in SIMD lanes: `batch` returns the answers of
[`continuumkit.kinematics.cosserat_native.batch`][continuumkit.kinematics.cosserat_native.batch] to
the bit, about 1.7 times as fast.

LANES configurations integrate in lockstep: the kernels of
[`cosserat_native`][continuumkit.kinematics.cosserat_native] (the state equations, their tangent,
RK4, Newton and Broyden over rows) run here on work arrays with a trailing lane axis, where every
quantity becomes a 4-tuple ([`continuumkit.kinematics.lanes`][continuumkit.kinematics.lanes]) that
LLVM's SLP vectorizer turns into AVX instructions (these kernels compile with it on:
[`continuumkit.native.slp_vectorizer`][continuumkit.native.slp_vectorizer], in the warm-up of
[`continuumkit.kinematics.concentric_tube`][continuumkit.kinematics.concentric_tube]). This module
holds no equation of its own: only the lanes' grids side by side and the batch's schedule. Each
lane performs the scalar kernels' floating-point operations in their order (no reassociation, no
fused multiply-add), so the lanes return the scalar kernels' answers to the bit (tested). A lane
whose configuration has converged, or a padding lane, integrates along and is ignored: a group of
four costs its slowest member's iterations.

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

from continuumkit.kinematics import lanes
from continuumkit.kinematics.cosserat_native import (
    BATCH_BROYDEN,
    BATCH_HALVINGS,
    BATCH_ITERATIONS,
    COARSE_TOL_FACTOR,
    REFINE_BUDGET,
    batch_member,
    guess,
)
from continuumkit.kinematics.cosserat_rk4 import grid, make_grid, tube_constants
from continuumkit.kinematics.cosserat_shooting import broyden_rows, newton_rows, residual_rows
from continuumkit.kinematics.lanes import LANES
from continuumkit.native import INTERPRETED_SUFFIX, jit_for

#: the kernel modules these kernels call (their sources version this module's cache)
DEPENDS = (
    "continuumkit.kinematics.cosserat_native",
    "continuumkit.kinematics.cosserat_rk4",
    "continuumkit.kinematics.cosserat_shooting",
    "continuumkit.kinematics.lanes",
)
njit = jit_for(__name__, DEPENDS)  # numba, or the interpreter in the twin (continuumkit.native)
if __name__.endswith(INTERPRETED_SUFFIX):
    globals().update(lanes.PLAIN)  # Python's operators: faster in the twin than calls
else:
    lanes.use_numba()

__all__ = ["LANES", "batch", "lane_grid"]


@njit
def lane_grid(P, betas, members, n_steps, h, K, cm):
    """The grids (`grid`) of the lanes' configurations betas[members] side by side: step
    lengths h and stiffnesses K (n_steps, LANES), curved masks cm (n_steps, n, LANES)."""
    n = betas.shape[1]
    start = np.empty(n_steps)
    hh = np.empty(n_steps)
    kk = np.empty(n_steps)
    curv = np.empty((n_steps, n), np.bool_)
    for lane in range(LANES):
        grid(P, betas[members[lane]], n_steps, start, hh, kk, curv)
        for j in range(n_steps):
            h[j, lane] = hh[j]
            K[j, lane] = kk[j]
            for i in range(n):
                cm[j, i, lane] = curv[j, i]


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
    y = np.empty((ny, LANES))  # work arrays with a lane axis: the rows integrate in lanes
    dY = np.empty((ny, nx, LANES))
    none = np.empty((0, ny, LANES))
    it = np.empty(LANES, np.int64)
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
        newton_rows(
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
            y,
            dY,
            it,
        )
        JN[:, :, :] = J
        # Broyden on the coarse grid, then on the full grid from Newton's Jacobian
        broyden_rows(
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
            y,
            none,
            it,
        )
        lane_grid(P, betas, members, n_steps, full[0], full[1], full[2])
        residual_rows(P, X, betas, alphas, F, Ms, members, full, C, R, TIP, y, none)
        J[:, :, :] = JN
        broyden_rows(
            P,
            betas,
            alphas,
            F,
            Ms,
            members,
            full,
            C,
            X,
            R,
            J,
            TIP,
            tol,
            REFINE_BUDGET,
            live,
            out,
            y,
            none,
            it,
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
