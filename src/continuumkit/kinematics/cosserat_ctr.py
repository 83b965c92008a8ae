"""The Cosserat-rod equations of a concentric tube robot and their shooting solvers, traceable
JAX for one static configuration (tube count, grid, iteration budgets); the tube parameters are
traced arrays, so one compilation serves every robot of that configuration.
[`ConcentricTubeRobot`][continuumkit.kinematics.concentric_tube.ConcentricTubeRobot] validates
inputs and calls the programs of `compiled_programs`; the model itself (equations, integration,
Newton with restarts, Broyden, the lumped torsion guess, stability) is `CosseratModel`.

Along s in [0, L] the state is p, R (material frame of tube 1), the absolute tube angles psi_i,
the torsional curvatures u_iz and the internal moment m (world frame). With theta_i = psi_i - psi_1
and P the set of tubes present at s,

    (u_1)_xy = ((R^T m)_xy + sum_P k_i Rz(theta_i) u*_i,xy) / sum_P k_i,   (u_1)_z = u_1z
    p' = R e3,  R' = R u_1^,  psi_i' = u_iz,  m' = -p' x F
    u_iz' = (k_i / c_i) (u_ix u*_iy - u_iy u*_ix),  (u_ix, u_iy) = Rz(theta_i)^T (u_1)_xy,

with u_iz' = 0 where tube i is straight or absent. At s = 0: p = 0,
psi_i = alpha_i - beta_i u_iz(0), R = Rz(psi_1), m = [m_x0, m_y0, sum_i c_i u_iz(0)]. The shooting
unknowns are u_iz(0) for every tube and (m_x0, m_y0); the residuals are u_iz = 0 at the end of
every tube except the one that reaches s = L, where c u_z = (R^T M)_z, and (R^T (m - M))_xy = 0
at s = L (F, M: tip force and moment in the world frame).

Numerics: fixed-step classical RK4 in ``jax.lax.scan`` on a grid with a static number of steps
whose nodes are aligned to every transition point (tube ends and starts of curved sections), so
the right-hand side is smooth within each step and a new joint value never recompiles; Newton's
method ([`continuumkit.roots.newton`][continuumkit.roots.newton]) on the shooting residual with a
``jax.jacfwd`` Jacobian and a backtracking line search, started from the torsion of a lumped energy
model (``CosseratModel._torsion_guess``): where large relative rotations give the BVP several
solutions, this selects the one reached by relaxing the tubes from their untwisted state (lower
energy than what Newton from zero torsion finds); warm starts along a trajectory use Broyden's
method ([`continuumkit.roots.broyden`][continuumkit.roots.broyden]) from the previous Jacobian.
Moments are scaled by the total bending stiffness so that every unknown and residual is in 1/m.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from continuumkit import geometry
from continuumkit.integrators import rk4_step
from continuumkit.kinematics.ctr_types import RodState, grid_steps, split_state
from continuumkit.roots import RootResult, broyden, newton

__all__ = [
    "BatchMember",
    "CosseratModel",
    "Integration",
    "Programs",
    "RodState",
    "Settings",
    "Solution",
    "compiled_programs",
    "split_state",
]

_BROYDEN_BUDGET = 6  # Broyden iterations of a warm start before falling back to Newton
# the vmapped batch's first pass on the coarse grid: a few Newton iterations (damped, few
# halvings), then Broyden, whose iterations cost one residual instead of a Jacobian's N + 3
_BATCH_ITERATIONS, _BATCH_HALVINGS, _BATCH_BROYDEN = 1, 3, 10
_REFINE_BUDGET = 4  # Broyden iterations on the full grid after the coarse-grid Newton
# the batch's first pass stops on the coarse grid at this multiple of tol: the coarse root
# differs from the full grid's by the discretisation (~1e-5 of its size), which the full-grid
# Broyden removes anyway, so iterating the coarse residual down to tol bought nothing
_COARSE_TOL_FACTOR = 1e3
_GUESS_ITERATIONS = 30  # majorise-minimise steps of the lumped torsion model (the default guess)


class Settings(NamedTuple):
    """What a compilation depends on (hashable: the key of the compiled-function cache)."""

    n_tubes: int
    n_steps: int
    tol: float
    max_iterations: int
    n_restarts: int
    restart_budget: int


class Integration(NamedTuple):
    """One integration of the state equations along the grid."""

    end: jax.Array  # y at the last grid node (the tip)
    start: jax.Array  # y(0)
    states: jax.Array | None  # y at every node after the first (None unless kept)
    s_nodes: jax.Array  # arc length of every node, 0 first
    n_used: jax.Array  # grid steps actually used (the rest are zero-length padding)


class Solution(NamedTuple):
    """A single solve: the root found and the shape it implies."""

    root: RootResult
    states: jax.Array  # y at every node, s = 0 first
    s_nodes: jax.Array
    n_used: jax.Array
    rotations: jax.Array  # R at every node, re-orthonormalised
    tip_error: jax.Array  # estimated integration error of the tip [m]


class BatchMember(NamedTuple):
    """One member of a vmapped batch."""

    tip: jax.Array
    x: jax.Array
    converged: jax.Array
    residual: jax.Array


class CosseratModel:
    """The equations and solvers, for one static configuration (tube count, grid, budgets).

    The tube parameters arrive as (traced) arrays, so one compilation serves every robot with
    the same tube count and solver settings.
    """

    def __init__(self, static: Settings, params):
        self.n_tubes, self.n_steps, self.tol = static.n_tubes, static.n_steps, static.tol
        # cold solves iterate on a grid of a quarter of the steps (16 by default, 4x cheaper)
        # and finish on the full grid; see _coarse_root
        self.coarse_steps, self.jacobian_steps = grid_steps(self.n_steps, self.n_tubes)
        self.max_iterations, self.n_restarts = static.max_iterations, static.n_restarts
        self._restart_budget = static.restart_budget
        self._k, self._c, self._kappa = params["k"], params["c"], params["kappa"]
        self._ls, self._lengths = params["ls"], params["lengths"]
        self._restarts = params["restarts"]

    def _transitions(self, beta):
        """Tube ends, starts of the curved sections, L and the 2n + 1 sorted breakpoints in
        [0, L] between which the tube set and their curvatures are constant."""
        ends = beta + self._lengths
        curve_starts = beta + self._ls
        L = jnp.max(ends)
        pts = jnp.clip(jnp.concatenate([ends, curve_starts]), 0.0, L)
        return ends, curve_starts, L, jnp.sort(jnp.concatenate([jnp.zeros(1), pts]))

    @staticmethod
    def _masks(s, ends, curve_starts):
        """Which tubes are present, and curved, at the arclengths s (a point inside each piece)."""
        present = s[:, None] < ends[None, :]
        return present, present & (s[:, None] > curve_starts[None, :])

    def _grid(self, beta, n_steps=None):
        """Step starts s_j, lengths h_j and per-step tube masks on the aligned grid."""
        N = self.n_steps if n_steps is None else n_steps
        ends, curve_starts, L, b = self._transitions(beta)
        seg = jnp.diff(b)  # 2n intervals, some of zero length
        n_int = seg.shape[0]
        # steps per interval: ceil of a proportional share of N - 2n, so sum <= N; the rest are
        # zero-length padding steps at s = L that leave the state unchanged
        counts = jnp.where(seg > 0, jnp.ceil((N - n_int) * seg / L), 0.0)
        counts = jnp.where(seg > 0, jnp.maximum(counts, 1.0), 0.0)
        cum = jnp.cumsum(counts)
        j = jnp.arange(N, dtype=cum.dtype)
        k = jnp.clip(jnp.sum(j[:, None] >= cum[None, :], axis=1), 0, n_int - 1)
        valid = j < cum[-1]
        h = jnp.where(valid, seg[k] / jnp.maximum(counts[k], 1.0), 0.0)
        start = jnp.where(valid, b[k] + (j - (cum[k] - counts[k])) * h, L)
        present, curved = self._masks(start + 0.5 * h, ends, curve_starts)
        return start, h, present, curved, cum[-1].astype(jnp.int32), L

    def _rhs(self, y, F, present, curved):
        # Written with a few small vector operations (slices, elementwise products, cross
        # products): XLA fuses them into ~5 kernels per evaluation. Scalar-by-scalar code
        # became ~25 one-element kernels, and on the CPU the per-kernel cost, not arithmetic,
        # is the price of a step (2.4x slower).
        k, c, kappa = self._k, self._c, self._kappa
        _, R, psi, uz, m = split_state(y, self.n_tubes)
        theta = psi - psi[0]
        kp = jnp.where(present, k, 0.0)
        ustar = jnp.where(curved, kappa, 0.0)  # u*_i = [ustar_i, 0, 0]
        K = jnp.sum(kp)
        K_safe = jnp.where(K > 0, K, 1.0)
        mb = jnp.sum(R * m[:, None], axis=0)  # R^T m
        cs = jnp.stack([jnp.cos(theta), jnp.sin(theta)])  # (2, n)
        uxy = (mb[:2] + jnp.sum(cs * (kp * ustar), axis=1)) / K_safe  # (u_1)_xy
        # each tube's own bending: (u_ix, u_iy) = Rz(theta_i)^T (u_1)_xy; with u*_iy = 0 the
        # torsion equation reduces to u_iz' = -(k_i / c_i) u_iy u*_ix
        u_iy = -cs[1] * uxy[0] + cs[0] * uxy[1]
        duz = jnp.where(curved, -(k / c) * u_iy * ustar, 0.0)
        dp = R[:, 2]  # R e3
        dR = jnp.cross(R, jnp.concatenate([uxy, uz[:1]])[None, :])  # rows of R [u]^ = r x u
        dm = -jnp.cross(dp, F)  # m' = -p' x F
        return jnp.concatenate([dp, dR.ravel(), uz, duz, dm])

    def _torsion_guess(self, beta, alpha):
        """The default initial guess: each tube's torsion from a lumped energy model.

        Minimising the bending energy sum_P k_i |u_xy - R(theta_i) u*_i|^2 / 2 over the common
        curvature leaves the interaction energy -sum_{i<j} (k_i k_j kappa_i kappa_j / K)
        cos(theta_i - theta_j) per unit length where tubes i and j are both curved (K = sum_P
        k). Lumping it: tube i is a torsion spring of stiffness c_i / l_i from its base to its
        curved section (l_i = its straight length inside plus half its curved length inside
        the robot), turned from alpha_i to phi_i, and the curved sections interact with weights
        W_ij = k_i k_j kappa_i kappa_j * integral of 1 / K over their common curved arclength.
        The phi that minimises

            E(phi) = sum_i c_i (phi_i - alpha_i)^2 / (2 l_i) - sum_{i<j} W_ij cos(phi_i - phi_j)

        is reached from the untwisted phi = alpha by majorise-minimise steps phi <- phi - g / D,
        with g = grad E and D_i = c_i / l_i + 2 sum_j |W_ij| >= the Hessian (Gershgorin), so every
        step lowers E, and the guess is u_iz(0) = (phi_i - alpha_i) / l_i, m_xy(0) = 0.

        Why: Newton from zero torsion stalls for ~11 % of random configurations of the reference
        robot (large relative rotations) and converges to a higher-energy equilibrium for
        another ~18 %: measured on 1000, every configuration whose solution from this guess
        differed from the zero-guess one had the lower elastic energy (median 0.67 of it), and
        the batch's first pass converged for all 1000 instead of 887.
        """
        n = self.n_tubes
        # the intervals between transition points, where presence and curvature are constant
        ends, curve_starts, L, b = self._transitions(beta)
        seg = jnp.diff(b)
        present, curved = self._masks(0.5 * (b[1:] + b[:-1]), ends, curve_starts)
        curved = curved.astype(beta.dtype)
        K = jnp.sum(jnp.where(present, self._k, 0.0), axis=1)
        w = jnp.where(K > 0, seg / jnp.where(K > 0, K, 1.0), 0.0)
        kk = self._k * self._kappa
        W = (curved.T * w) @ curved * jnp.outer(kk, kk) * (1.0 - jnp.eye(n))
        lever = jnp.maximum(curve_starts, 0.0) - beta + 0.5 * (seg @ curved)
        lever = jnp.maximum(lever, 1e-9 * L)
        spring = self._c / lever
        D = spring + 2.0 * jnp.sum(jnp.abs(W), axis=1)  # |W|: precurvatures may differ in sign

        def step(_, phi):
            g = spring * (phi - alpha) + jnp.sum(W * jnp.sin(phi[:, None] - phi[None, :]), axis=1)
            return phi - g / D

        phi = jax.lax.fori_loop(0, _GUESS_ITERATIONS, step, alpha)
        return jnp.concatenate([(phi - alpha) / lever, jnp.zeros(2, beta.dtype)])

    def _start(self, beta, alpha, x0, has_guess):
        """A cold solve's starting point: the caller's guess, else `_torsion_guess` (a
        cond, so a single solve from a given guess skips it; under vmap it is a select)."""
        return jax.lax.cond(has_guess, lambda: x0, lambda: self._torsion_guess(beta, alpha))

    def _initial_state(self, x, beta, alpha):
        n = self.n_tubes
        uz0 = x[:n]
        psi0 = alpha - beta * uz0
        R0 = geometry.kernels.rot_z(psi0[0])
        m0 = jnp.concatenate([x[n:] * jnp.sum(self._k), jnp.sum(self._c * uz0)[None]])
        return jnp.concatenate([jnp.zeros(3), R0.ravel(), psi0, uz0, m0])

    def _integrate(self, x, beta, alpha, F, keep_states: bool, n_steps=None):
        start, h, present, curved, n_used, _L = self._grid(beta, n_steps)
        y0 = self._initial_state(x, beta, alpha)

        def step(y, inp):
            hj, pres, curv = inp
            y_next = rk4_step(lambda z: self._rhs(z, F, pres, curv), y, hj)
            return y_next, (y_next if keep_states else None)

        yL, ys = jax.lax.scan(step, y0, (h, present, curved), unroll=1)
        s_nodes = jnp.concatenate([jnp.zeros(1), start + h])
        return Integration(yL, y0, ys, s_nodes, n_used)

    def _residual(self, x, beta, alpha, F, M, n_steps=None, with_tip: bool = False):
        n = self.n_tubes
        yL = self._integrate(x, beta, alpha, F, keep_states=False, n_steps=n_steps).end
        _, R, _, uz, m = split_state(yL, n)
        ends = beta + self._lengths
        last = jnp.argmax(ends)
        mb = R.T @ (m - M)
        # torsion: free tube ends, and at s = L the tip moment's z part acts on the last tube
        tip_torsion = (R.T @ M)[2] / self._c
        r_torsion = jnp.where(jnp.arange(n) == last, uz - tip_torsion, uz)
        r = jnp.concatenate([r_torsion, mb[:2] / jnp.sum(self._k)])
        return (r, yL[:3]) if with_tip else r

    def _newton(
        self,
        beta,
        alpha,
        F,
        M,
        x0,
        max_it,
        max_halvings: int = 8,
        n_steps=None,
        tol=None,
        jacobian_steps=None,
    ):
        """Damped Newton on the grid of ``n_steps``, its Jacobians on ``jacobian_steps``'s."""
        res = lambda x: self._residual(x, beta, alpha, F, M, n_steps)  # noqa: E731
        jac = None
        if jacobian_steps is not None:
            jac = jax.jacfwd(lambda x: self._residual(x, beta, alpha, F, M, jacobian_steps))
        return newton(res, x0, self.tol if tol is None else tol, max_it, max_halvings, jac)

    def _newton_with_restarts(self, beta, alpha, F, M, x0, n_steps=None) -> RootResult:
        restarts = jnp.asarray(self._restarts)

        def better_of(new: RootResult, best: RootResult, iterations) -> RootResult:
            better = new.converged | (new.residual < best.residual)
            pick = lambda u, v: jnp.where(better, u, v)  # noqa: E731
            return RootResult(
                pick(new.x, best.x),
                new.converged,
                iterations,
                pick(new.residual, best.residual),
                pick(new.jacobian, best.jacobian),
            )

        def cond(st):
            best, k = st
            return ~best.converged & (k < restarts.shape[0])

        def body(st):
            best, k = st
            new = self._newton(
                beta, alpha, F, M, restarts[k], self._restart_budget, n_steps=n_steps
            )
            return better_of(new, best, best.iterations + new.iterations), k + 1

        first = self._newton(beta, alpha, F, M, x0, self.max_iterations, n_steps=n_steps)
        if self.n_restarts == 0:
            return first
        best, _ = jax.lax.while_loop(cond, body, (first, 0))

        # a restart that ran out of budget close to a root gets the full budget to finish
        def polish(_):
            new = self._newton(beta, alpha, F, M, best.x, self.max_iterations, n_steps=n_steps)
            return better_of(new, best, best.iterations + new.iterations)

        return jax.lax.cond(best.converged, lambda _: best, polish, None)

    def _broyden(
        self, beta, alpha, F, M, x0, J0, max_it, n_steps=None, with_tip: bool = False, tol=None
    ):
        """Warm start: Broyden's method from the previous solution's Jacobian.

        Near the previous configuration the old Jacobian is a good model, so each iteration
        costs one integration instead of a forward-mode Jacobian (N + 3 integrations). (Keeping
        every iterate's states to skip the final integration was tried: storing the states
        adds about as much to the iterations as the one integration it saves.)
        """
        # (with_tip: the batch keeps the accepted iterate's tip instead of integrating again)
        res = lambda x: self._residual(x, beta, alpha, F, M, n_steps, with_tip=True)  # noqa: E731
        out, tip = broyden(res, x0, J0, self.tol if tol is None else tol, max_it, has_aux=True)
        return (out, tip) if with_tip else out

    def _coarse_root(self, beta, alpha, F, M, x0, restarts: bool):
        """Newton on the coarse grid (``coarse_steps``); the callers finish on the full grid.

        A coarse-grid residual costs a quarter of a full one and its Jacobian is close to the
        full grid's (16 transition-aligned RK4 steps move the root by ~1e-5 of its size), so the
        Newton iterations, the expensive part of a cold solve, run here and the full grid only
        finishes the job: Broyden from the coarse root and Jacobian (the batch) meets ``tol`` in
        1-2 residual evaluations, Newton (the single solve) in one iteration. Measured on 1000
        random configurations of the reference robot, vmapped Newton on the coarse grid then
        Broyden on the full one converged for the same 891 members as Newton on the full grid
        alone, tips equal to 2e-12 m, in a third of the time.

        ``restarts``: Newton with the restarts of `_newton_with_restarts` (robust, for the
        single solve and the batch's second pass); without, the batch's first pass: one damped
        Newton iteration, then Broyden on the coarse grid, and the full grid starts from that
        Newton Jacobian. A Jacobian (tangent-linear integration of N + 2 directions) costs
        about seven coarse residuals, so one of them and a few more cheap residuals beat
        Newton's quadratic steps: on 100 random configurations of the reference robot a
        member took 1 Jacobian, 5.9 coarse and 3.2 full-grid residuals, against 2.7, 4.7 and
        2.4 with three Newton iterations (tips equal to 3e-12 m on 1000; 2 of 400 others
        needed the second pass, against 1). The coarse iterations stop at
        ``_COARSE_TOL_FACTOR`` x tol: 4.9 coarse residuals, the same 3.2 full-grid ones. That
        Jacobian is taken on the coarser grid of `grid_steps` (8 steps for the reference
        robot, 10 us instead of 20): the same counts.

        Returns:
            (coarse root, iterations, coarse Jacobian).
        """
        nc = self.coarse_steps
        if restarts:
            c = self._newton_with_restarts(beta, alpha, F, M, x0, n_steps=nc)
            return c.x, c.iterations, c.jacobian
        ctol = self.tol * _COARSE_TOL_FACTOR
        c = self._newton(
            beta,
            alpha,
            F,
            M,
            x0,
            _BATCH_ITERATIONS,
            _BATCH_HALVINGS,
            n_steps=nc,
            tol=ctol,
            jacobian_steps=self.jacobian_steps,
        )
        b = self._broyden(beta, alpha, F, M, c.x, c.jacobian, _BATCH_BROYDEN, n_steps=nc, tol=ctol)
        # the full grid starts from Newton's Jacobian: Broyden's, updated only along the
        # coarse steps, made the full-grid refinement take more residuals (measured)
        return b.x, c.iterations + b.iterations, c.jacobian

    def _solve(self, beta, alpha, F, M, x0, J0, has_guess, warm: bool):
        """One configuration, then its shape: Broyden from (x0, J0) when ``warm`` (a compiled
        program of its own, so the warm start carries none of the cold path's machinery: ~40 us
        per solve), else Newton on the coarse grid with restarts, then on the full grid."""
        if warm:
            root = self._broyden(beta, alpha, F, M, x0, J0, _BROYDEN_BUDGET)
            it = root.iterations
        else:
            x0 = self._start(beta, alpha, x0, has_guess)
            xc, itc, _ = self._coarse_root(beta, alpha, F, M, x0, restarts=True)
            # Newton on the full grid: its Jacobian (not the coarse one) is what the next warm
            # start's Broyden iterations should begin from, and it is the last resort when the
            # coarse grid found no root
            root = self._newton(beta, alpha, F, M, xc, self.max_iterations)
            it = root.iterations + itc
        it = jnp.asarray(it, jnp.int32)
        run = self._integrate(root.x, beta, alpha, F, keep_states=True)
        states = jnp.concatenate([run.start[None], run.states], axis=0)
        tip_error = self._tip_error(root.x, root.jacobian, beta, alpha, F, M, run.states[-1, 0:3])
        # classical RK4 on the nine entries of R leaves them ~1e-9 off SO(3): two Newton
        # (Bjorck) steps of the polar decomposition, X <- X (3 I - X^T X) / 2, give the
        # closest rotation to rounding error at that distance, with static shapes
        X = split_state(states, self.n_tubes).rotation
        for _ in range(2):
            X = 0.5 * X @ (3.0 * jnp.eye(3) - jnp.swapaxes(X, 1, 2) @ X)
        return Solution(root._replace(iterations=it), states, run.s_nodes, run.n_used, X, tip_error)

    def _tip_error(self, x, J, beta, alpha, F, M, tip):
        """Integration error estimate of the tip by step halving (Richardson): the solution on a
        grid of half the steps, to first order one Newton step from x with this grid's Jacobian
        (x_h = x - J^-1 r_h(x)), differs from this grid's tip by (2^4 - 1) times this grid's
        error for RK4, so the estimate is |tip_h - tip| / 15. Half the steps keeps it cheap (one
        integration's cost in all); a singular J falls back to the coarse tip at x itself."""
        nh = max(self.n_steps // 2, 2 * self.n_tubes)
        r_h = self._residual(x, beta, alpha, F, M, n_steps=nh)
        dx = jnp.linalg.solve(J, r_h)
        dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, jnp.zeros_like(dx))
        _, tip_h = self._residual(x - dx, beta, alpha, F, M, n_steps=nh, with_tip=True)
        return jnp.linalg.norm(tip_h - tip) / 15.0

    def _tip_conditions_along(self, x, beta, alpha, F, M):
        """The tip boundary conditions evaluated at every grid node as if the robot ended
        there: [u_z(s), (R^T (m - M))_xy / sum k], (steps, N + 2)."""
        run = self._integrate(x, beta, alpha, F, keep_states=True)
        _, R, _, uz, m = split_state(run.states, self.n_tubes)
        mb = jnp.einsum("kji,kj->ki", R, m - M)
        return jnp.concatenate([uz, mb[:, :2] / jnp.sum(self._k)], axis=1), run.s_nodes

    def _stability(self, x, beta, alpha, F, M):
        """Conjugate-point test: det of d(tip conditions at s)/d(shooting unknowns) at every
        node s > 0 (1 at s = 0: the conditions there are the unknowns themselves)."""
        conditions = lambda xx: self._tip_conditions_along(xx, beta, alpha, F, M)  # noqa: E731
        jac, s_nodes = jax.jacfwd(conditions, has_aux=True)(x)
        return jnp.linalg.det(jac), s_nodes[1:]

    def _batch_one(self, beta, alpha, F, M, x0, has_guess, robust: bool):
        """One member of a vmapped batch: the tip position and the solver's verdict."""
        x0 = self._start(beta, alpha, x0, has_guess)
        # not robust: small budgets (converging solves need 3-6 iterations; a configuration that
        # needs more, or long line searches, is cheaper to re-solve in a small robust chunk than
        # to hold up the whole vmapped chunk)
        xc, _, Jc = self._coarse_root(beta, alpha, F, M, x0, restarts=robust)
        # Broyden on the full grid; the tip of its last accepted iterate comes with the result
        root, tip = self._broyden(beta, alpha, F, M, xc, Jc, _REFINE_BUDGET, with_tip=True)
        return BatchMember(tip, root.x, root.converged, root.residual)


class Programs(NamedTuple):
    """The compiled programs of one static configuration."""

    solve: Callable
    solve_warm: Callable
    batch: Callable
    batch_robust: Callable
    stability: Callable


@functools.lru_cache(maxsize=16)
def compiled_programs(static) -> Programs:
    """jit-compiled single and batched solves for one static configuration."""

    def solve(params, *args):
        return CosseratModel(static, params)._solve(*args, warm=False)

    def solve_warm(params, *args):
        return CosseratModel(static, params)._solve(*args, warm=True)

    def batch_one(params, *args):
        return CosseratModel(static, params)._batch_one(*args, robust=False)

    def batch_robust(params, *args):
        return CosseratModel(static, params)._batch_one(*args, robust=True)

    def stability(params, *args):
        return CosseratModel(static, params)._stability(*args)

    axes = (None, 0, 0, 0, 0, 0, 0)
    return Programs(
        stability=jax.jit(stability),
        solve=jax.jit(solve),
        solve_warm=jax.jit(solve_warm),
        batch=jax.jit(jax.vmap(batch_one, in_axes=axes)),
        batch_robust=jax.jit(jax.vmap(batch_robust, in_axes=axes)),
    )
