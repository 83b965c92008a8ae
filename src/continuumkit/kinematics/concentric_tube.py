"""Concentric tube robots: the Cosserat-rod model with torsion and a tip wrench.

The model of Rucker, Jones & Webster (IEEE T-RO 2010) and Dupont et al. (IEEE T-RO 2010), in
the form below. Tube i (1 = innermost) has bending stiffness
k_i = E_i I_i and torsional stiffness c_i = G_i J_i with I = pi (OD^4 - ID^4) / 64 and J = 2 I; it
is straight for ``straight_length`` and then has the constant precurvature u*_i = [kappa_i, 0, 0]
(about its body x axis, so a positive kappa bends toward -y) for ``curved_length``.

Joint values: beta_i <= 0 is where tube i's base sits on the backbone axis (behind the robot base
at s = 0), alpha_i its base rotation. Tube i occupies s in [beta_i, beta_i + ls_i + lc_i].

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
method on the shooting residual with a ``jax.jacfwd`` Jacobian and a backtracking line search,
started from the torsion of a lumped energy model (``_CosseratModel._torsion_guess``): where
large relative rotations give the BVP several solutions, this selects the one reached by relaxing
the tubes from their untwisted state (lower energy than what Newton from zero torsion finds).
Moments are scaled by the total bending stiffness so that every unknown and residual is in 1/m.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit import geometry
from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.errors import ConvergenceError, ConvergenceWarning

__all__ = ["SNAP_RATIO", "CTRShape", "CTRStability", "ConcentricTubeRobot", "Tube"]

#: a continuation step whose shooting unknowns move this many times faster per unit joint step
#: than on the step before is a snap (a jump between equilibria). Along a sweep of tube 2's
#: rotation through the reference robot's snap, smooth steps give ratios <= 1.9 and the snap
#: 24-38 (31 to 121 samples per turn).
SNAP_RATIO = 8.0
_BROYDEN_BUDGET = 6  # Broyden iterations of a warm start before falling back to Newton
_RESTART_BUDGET = 8  # Newton iterations per restart
# the vmapped batch's first pass on the coarse grid: a few Newton iterations (damped, few
# halvings), then Broyden, whose iterations cost one residual instead of a Jacobian's N + 3
_BATCH_ITERATIONS, _BATCH_HALVINGS, _BATCH_BROYDEN = 3, 3, 10
_CHUNK = 16  # configurations per vmapped batch solve (fixed size: compiled once)
_ROBUST_CHUNK = 1  # members per robust re-solve (vmapped, the slowest member would set the pace)
_REFINE_BUDGET = 4  # Broyden iterations on the full grid after the coarse-grid Newton
_GUESS_ITERATIONS = 30  # majorise-minimise steps of the lumped torsion model (the default guess)


@dataclass(frozen=True)
class Tube:
    """One precurved superelastic tube (SI units).

    Args:
        outer_diameter, inner_diameter: [m], 0 <= inner < outer.
        youngs_modulus, shear_modulus: E and G [Pa], > 0.
        straight_length: length of the straight proximal section [m], >= 0.
        curved_length: length of the precurved distal section [m], >= 0 (total length > 0).
        curvature: precurvature kappa of the curved section [1/m], about the body x axis.
    """

    outer_diameter: float
    inner_diameter: float
    youngs_modulus: float
    shear_modulus: float
    straight_length: float
    curved_length: float
    curvature: float

    def __post_init__(self):
        checks = {
            "outer_diameter": {"positive": True},
            "inner_diameter": {"nonnegative": True},
            "youngs_modulus": {"positive": True},
            "shear_modulus": {"positive": True},
            "straight_length": {"nonnegative": True},
            "curved_length": {"nonnegative": True},
            "curvature": {},
        }
        for name, kw in checks.items():
            object.__setattr__(self, name, as_scalar(getattr(self, name), name, **kw))
        if not self.inner_diameter < self.outer_diameter:
            raise ValueError(
                f"inner_diameter ({self.inner_diameter}) must be smaller than outer_diameter "
                f"({self.outer_diameter})"
            )
        if self.length <= 0:
            raise ValueError("straight_length + curved_length must be > 0")

    @classmethod
    def from_poisson_ratio(cls, *, youngs_modulus: float, poisson_ratio: float, **kwargs) -> Tube:
        """A tube with G = E / (2 (1 + nu))."""
        nu = as_scalar(poisson_ratio, "poisson_ratio")
        if not -1.0 < nu < 0.5:
            raise ValueError(f"poisson_ratio must be in (-1, 0.5), got {nu}")
        return cls(
            youngs_modulus=youngs_modulus,
            shear_modulus=youngs_modulus / (2.0 * (1.0 + nu)),
            **kwargs,
        )

    @property
    def length(self) -> float:
        """Total tube length [m]."""
        return self.straight_length + self.curved_length

    @property
    def second_moment(self) -> float:
        """I = pi (OD^4 - ID^4) / 64 [m^4]."""
        return math.pi * (self.outer_diameter**4 - self.inner_diameter**4) / 64.0

    @property
    def bending_stiffness(self) -> float:
        """k = E I [N m^2]."""
        return self.youngs_modulus * self.second_moment

    @property
    def torsional_stiffness(self) -> float:
        """c = G J with J = 2 I [N m^2]."""
        return self.shear_modulus * 2.0 * self.second_moment


@dataclass(frozen=True)
class CTRShape:
    """The solved shape of a concentric tube robot.

    Attributes:
        arclength: (n,) arclength grid from 0 to L, aligned to the transition points.
        positions: (n, 3) backbone points [m].
        rotations: (n, 3, 3) material frame of tube 1 (body to world).
        tube_angles: (n, N) absolute angles psi_i of every tube [rad].
        torsion: (n, N) torsional curvatures u_iz [1/m].
        moment: (n, 3) internal moment m in the world frame [N m].
        tip_position: (3,), tip_rotation: (3, 3) at s = L.
        converged: the answer is right to its tolerances: the shooting residual met ``tol``
            and the tip's integration error estimate met ``tip_tolerance``.
        residual: infinity norm of the final shooting residual [1/m].
        iterations: Newton iterations used.
        shooting: (N + 2,) the solved unknowns [u_z(0), m_xy(0) / sum k]; pass the shape (or this
            vector) as ``initial_guess`` to warm-start the next solve.
        jacobian: (N + 2, N + 2) the shooting residual's Jacobian from the last iteration (or its
            Broyden update), or None; a shape passed as ``initial_guess`` hands it on, so the warm
            start runs Broyden iterations (one integration each) instead of Newton.
        joints: (2, N) the beta (row 0) and alpha (row 1) this shape solves.
        wrench: (2, 3) the tip force (row 0) and tip moment (row 1) it carries.
        previous: (joints, wrench, shooting) of the shape this one was warm-started from, or
            None; the next warm start extrapolates along the last two solutions (secant
            predictor) before its Broyden iterations.
        integration_error: estimated error of ``tip_position`` from the RK4 grid [m] (step
            doubling: the solution on twice the steps, to first order, against this one).
        n_steps: the RK4 steps of the grid it was solved on (more than the robot's when the
            solve refined the grid to meet ``tip_tolerance``).
        root_converged: whether the shooting residual alone met ``tol`` on that grid.
        stable: the conjugate-point test's verdict (:meth:`ConcentricTubeRobot.stability`)
            when the solve was asked to check it, else None.
        snapped: for a solve continued from a shape along a trajectory: whether it jumped to
            another equilibrium (a snap; the robot would move suddenly there) instead of
            following the branch; None without two steps of history.
    """

    arclength: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    tube_angles: np.ndarray
    torsion: np.ndarray
    moment: np.ndarray
    tip_position: np.ndarray
    tip_rotation: np.ndarray
    converged: bool
    residual: float
    iterations: int
    shooting: np.ndarray
    jacobian: np.ndarray | None = None
    joints: np.ndarray | None = None
    wrench: np.ndarray | None = None
    previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    integration_error: float = float("nan")
    n_steps: int = 0
    root_converged: bool = True
    stable: bool | None = None
    snapped: bool | None = None

    @property
    def tip_pose(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.tip_rotation, self.tip_position
        return T


@dataclass(frozen=True)
class CTRStability:
    """The conjugate-point test of an equilibrium (:meth:`ConcentricTubeRobot.stability`).

    Attributes:
        stable: no conjugate point in (0, L] (and the shape converged).
        min_determinant: the smallest determinant of the tip-condition Jacobian along the arc
            (1 at the base; near 0: near a snap).
        conjugate_arclength: the first arclength where the determinant is <= 0, or None.
    """

    stable: bool
    min_determinant: float
    conjugate_arclength: float | None


class ConcentricTubeRobot:
    """A concentric tube robot of N >= 1 tubes, innermost first.

    Args:
        tubes: the tubes, innermost first.
        n_steps: RK4 steps over [0, L] (static: the grid moves with the joints, never its size).
            Cold solves iterate on a coarse grid of ``max(4 N, n_steps // 4)`` steps first and
            finish on this one; every returned solution meets ``tol`` on this grid.
        tol: Newton tolerance on the infinity norm of the residual [1/m].
        max_iterations: Newton iterations before giving up (``converged=False``).
        tip_tolerance: the largest accepted integration error estimate of the tip [m] (step
            doubling); a solve above it refines the grid (see :meth:`solve`).
        max_steps: the finest grid a refining solve may use.
        n_restarts: fallback initial guesses tried in turn when Newton from the given guess
            fails (a fixed, deterministic list on the scale of the precurvatures), each with at
            most ``min(max_iterations, 8)`` iterations.

    Joint limits (checked): beta_i <= 0; beta_1 <= beta_2 <= ... (inner tubes start further
    back); and tube ends beta_i + length_i non-increasing outward with the outermost end > 0
    (every tube reaches past the base, inner tubes extend beyond outer ones).

    Example:
        >>> import numpy as np, continuumkit as ck
        >>> robot = ck.kinematics.ConcentricTubeRobot.reference()
        >>> shape = robot.solve(beta=[-0.12, -0.10, -0.08], alpha=[0.0, 0.0, 0.0])
        >>> shape.converged, np.round(shape.tip_position, 6)
        (True, array([ 0.      , -0.055709,  0.103004]))
    """

    def __init__(
        self,
        tubes: Sequence[Tube],
        n_steps: int = 64,
        tol: float = 1e-10,
        max_iterations: int = 20,
        n_restarts: int = 16,
        tip_tolerance: float = 1e-6,
        max_steps: int = 1024,
    ):
        tubes = tuple(tubes)
        if not tubes:
            raise ValueError("tubes must contain at least one Tube")
        for i, t in enumerate(tubes):
            if not isinstance(t, Tube):
                raise TypeError(f"tubes[{i}] must be a Tube, got {type(t).__name__}")
        for i in range(1, len(tubes)):
            if tubes[i].inner_diameter < tubes[i - 1].outer_diameter:
                raise ValueError(
                    f"tubes[{i}] (inner diameter {tubes[i].inner_diameter}) cannot contain "
                    f"tubes[{i - 1}] (outer diameter {tubes[i - 1].outer_diameter})"
                )
        self.tubes = tubes
        self.n_steps = as_int(n_steps, "n_steps", minimum=4 * len(tubes))
        self.tol = as_scalar(tol, "tol", positive=True)
        self.max_iterations = as_int(max_iterations, "max_iterations", minimum=1)
        self.n_restarts = as_int(n_restarts, "n_restarts", minimum=0)
        self.tip_tolerance = as_scalar(tip_tolerance, "tip_tolerance", positive=True)
        self.max_steps = as_int(max_steps, "max_steps", minimum=self.n_steps)
        self._k = np.array([t.bending_stiffness for t in tubes])
        self._c = np.array([t.torsional_stiffness for t in tubes])
        self._kappa = np.array([t.curvature for t in tubes])
        self._ls = np.array([t.straight_length for t in tubes])
        self._lengths = np.array([t.length for t in tubes])
        # Newton from a given guess can end in a local minimum of |r|^2 (from zero torsion: ~11 %
        # of random configurations, those with large relative base rotations); the BVP still has
        # a solution there, reached from a fixed, deterministic list of torsion guesses on the
        # scale of the precurvatures (restarts cost nothing when the first attempt converges).
        scale = max(float(np.max(np.abs(self._kappa))), 1.0 / float(np.max(self._lengths)))
        starts = np.random.default_rng(20100525).uniform(
            -scale, scale, (self.n_restarts, len(tubes))
        )
        self._restarts = np.concatenate([starts, np.zeros((self.n_restarts, 2))], axis=1)
        self._restart_budget = min(self.max_iterations, _RESTART_BUDGET)

    @classmethod
    def reference(cls, **kwargs) -> ConcentricTubeRobot:
        """The project's three-tube reference robot (E = 65 GPa, nu = 0.32)."""
        mm = 1e-3
        spec = [  # OD, ID [mm]; straight, curved [mm]; radius of curvature [m]
            (0.92, 0.80, 190.0, 60.0, 0.040),
            (1.10, 0.97, 120.0, 80.0, 0.100),
            (1.40, 1.20, 90.0, 40.0, 0.140),
        ]
        tubes = [
            Tube.from_poisson_ratio(
                youngs_modulus=65e9,
                poisson_ratio=0.32,
                outer_diameter=od * mm,
                inner_diameter=idia * mm,
                straight_length=ls * mm,
                curved_length=lc * mm,
                curvature=1.0 / r,
            )
            for od, idia, ls, lc, r in spec
        ]
        return cls(tubes, **kwargs)

    @property
    def n_tubes(self) -> int:
        return len(self.tubes)

    def sample_joints(self, n: int, rng: np.random.Generator | int | None = None):
        """Random joint values inside the limits, e.g. for tests and learning data.

        The outermost tube's beta is uniform in (-length_N, 0]; each inner tube's beta is then
        uniform in the interval the ordering constraints leave, and every alpha is uniform in
        [-pi, pi).

        Returns:
            (betas (n, N), alphas (n, N)).
        """
        n = as_int(n, "n", minimum=1)
        rng = np.random.default_rng(rng)
        N, ell = self.n_tubes, self._lengths
        if np.any(np.diff(ell) > 0):
            raise ValueError("sample_joints needs tube lengths non-increasing outward")
        betas = np.empty((n, N))
        # stay 1% of a tube length away from the limit where the outer tube vanishes
        betas[:, -1] = -rng.uniform(0.0, 0.99 * ell[-1], n)
        for i in range(N - 2, -1, -1):
            low = betas[:, i + 1] + ell[i + 1] - ell[i]  # inner end beyond outer end
            betas[:, i] = rng.uniform(low, betas[:, i + 1])
        alphas = rng.uniform(-np.pi, np.pi, (n, N))
        return betas, alphas

    # -- input checks ---------------------------------------------------------------------

    def _joints(self, beta, alpha, batched: bool):
        n = self.n_tubes
        b = as_float_array(beta, "betas" if batched else "beta", trailing=(n,))
        a = as_float_array(alpha, "alphas" if batched else "alpha", trailing=(n,))
        bname = "betas" if batched else "beta"
        want = 2 if batched else 1
        if b.ndim != want:
            raise ValueError(f"{bname} must have shape {'(B, N)' if batched else '(N,)'}")
        if a.shape != b.shape:
            raise ValueError(f"alpha(s) must have shape {b.shape} to match {bname}, got {a.shape}")
        if np.any(b > 0):
            raise ValueError(f"{bname}: every beta_i must be <= 0 (tube bases behind the base)")
        if np.any(np.diff(b, axis=-1) < 0):
            raise ValueError(f"{bname}: tube bases must be ordered beta_1 <= beta_2 <= ...")
        ends = b + self._lengths
        if np.any(np.diff(ends, axis=-1) > 0):
            raise ValueError(
                f"{bname}: inner tubes must end beyond outer ones "
                "(beta_i + length_i non-increasing)"
            )
        if np.any(ends[..., -1] <= 0):
            raise ValueError(f"{bname}: the outermost tube must reach past the base (end > 0)")
        return b, a

    def _wrench(self, value, name: str, shape):
        if value is None:
            return np.zeros(shape)
        w = as_float_array(value, name, trailing=(3,))
        try:
            return np.broadcast_to(w, shape).copy()
        except ValueError:
            raise ValueError(f"{name} must have shape {shape}, got {w.shape}") from None

    def _guess(self, initial_guess, shape):
        if initial_guess is None:
            return np.zeros(shape)
        if isinstance(initial_guess, CTRShape):
            initial_guess = initial_guess.shooting
        g = as_float_array(initial_guess, "initial_guess", trailing=(self.n_tubes + 2,))
        try:
            return np.broadcast_to(g, shape).copy()
        except ValueError:
            raise ValueError(f"initial_guess must have shape {shape}, got {g.shape}") from None

    # -- public solves ----------------------------------------------------------------------

    def solve(
        self,
        beta,
        alpha,
        tip_force=None,
        tip_moment=None,
        initial_guess=None,
        raise_on_failure: bool = False,
        refine: bool = True,
        start=None,
        check_stability: bool = False,
    ) -> CTRShape:
        """Solve the boundary-value problem for one configuration.

        Args:
            beta: (N,) tube base positions [m], see the class docstring for the limits.
            alpha: (N,) tube base rotations [rad].
            tip_force: (3,) force at the tip, world frame [N]; zero by default.
            tip_moment: (3,) moment at the tip, world frame [N m]; zero by default.
            initial_guess: a previous :class:`CTRShape` (warm start with Broyden iterations from
                its Jacobian, falling back to Newton) or a ``shooting`` vector (Newton from it).
                By default Newton starts from the torsion of a lumped energy model (the tubes
                relaxed from their untwisted state), which also picks the equilibrium where the
                BVP has several (large relative rotations).
            raise_on_failure: raise :class:`~continuumkit.errors.ConvergenceError` instead of
                returning ``converged=False``.
            start: where a solve without ``initial_guess`` starts: ``"lumped"`` (the default,
                the lumped torsion model above), ``"zero"`` (zero torsion and moment: Newton from
                the untwisted tubes, which can end in another equilibrium where there are
                several), or a :class:`CTRShape` / shooting vector (the same as
                ``initial_guess``).
            check_stability: also run the conjugate-point test (:meth:`stability`, about 1 ms)
                and set ``shape.stable``.
            refine: when the shooting converged but the tip's integration error estimate is
                above ``tip_tolerance``, solve again on doubled grids (up to ``max_steps``; each
                new grid compiles once); False returns the shape as it is (``converged=False``).
                A solve whose shooting fails is reported as failed, not refined (a robot with a
                larger ``n_steps`` may find the root where a coarse grid did not, e.g. under a
                large axial load).

        Returns:
            the :class:`CTRShape`; ``converged`` certifies both the shooting residual (``tol``)
            and the tip's integration error (``integration_error <= tip_tolerance``).
        """
        b, a = self._joints(beta, alpha, batched=False)
        F = self._wrench(tip_force, "tip_force", (3,))
        M = self._wrench(tip_moment, "tip_moment", (3,))
        if start is not None:
            if initial_guess is not None:
                raise ValueError("give start or initial_guess, not both")
            if isinstance(start, str):
                if start not in ("lumped", "zero"):
                    raise ValueError(f"start must be 'lumped', 'zero' or a shape, got {start!r}")
                initial_guess = np.zeros(self.n_tubes + 2) if start == "zero" else None
            else:
                initial_guess = start
        x0 = self._guess(initial_guess, (self.n_tubes + 2,))
        J0 = getattr(initial_guess, "jacobian", None)
        warm = J0 is not None
        joints, wrench = np.stack([b, a]), np.stack([F, M])
        previous = None
        if isinstance(initial_guess, CTRShape) and initial_guess.joints is not None:
            previous = (initial_guess.joints, initial_guess.wrench, initial_guess.shooting)
            if warm:
                x0 = self._secant_predictor(initial_guess, joints, wrench, x0)
        J0 = np.eye(self.n_tubes + 2) if J0 is None else J0
        has_guess = initial_guess is not None
        out = self._solve_jit(b, a, F, M, x0, J0, has_guess, warm=warm)
        extra = 0
        if warm and not out[1]:  # the warm start failed: the cold path from its best point
            extra = int(out[2])
            out = self._solve_jit(b, a, F, M, np.asarray(out[0]), J0, True, warm=False)
        # one np.asarray per output: several times cheaper than jax.device_get of the tuple
        x, conv, iters, rnorm, J, states, s_nodes, n_used, rotations, tip_err = map(np.asarray, out)
        n_used, iters = int(n_used), int(iters) + extra
        states, s_nodes = states[: n_used + 1], s_nodes[: n_used + 1]
        rotations = rotations[: n_used + 1]  # projected back to SO(3) in the solve
        n = self.n_tubes
        shape = CTRShape(
            arclength=s_nodes,
            positions=states[:, 0:3],
            rotations=rotations,
            tube_angles=states[:, 12 : 12 + n],
            torsion=states[:, 12 + n : 12 + 2 * n],
            moment=states[:, 12 + 2 * n : 15 + 2 * n],
            tip_position=states[-1, 0:3].copy(),
            tip_rotation=rotations[-1].copy(),
            converged=bool(conv) and float(tip_err) <= self.tip_tolerance,
            residual=float(rnorm),
            iterations=iters,
            shooting=x,
            # identity placeholder when no iteration ran (the guess was already a solution)
            jacobian=J if iters > 0 or warm else None,
            joints=joints,
            wrench=wrench,
            previous=previous,
            integration_error=float(tip_err),
            n_steps=self.n_steps,
            root_converged=bool(conv),
        )
        if shape.root_converged and not shape.converged:  # a root, but too coarse a grid
            shape = self._refined(shape, b, a, F, M, refine)
        if isinstance(initial_guess, CTRShape):
            shape = replace(shape, snapped=self._snapped(initial_guess, shape))
        if check_stability:
            shape = replace(shape, stable=self.stability(shape).stable)
        if raise_on_failure and not shape.converged:
            raise ConvergenceError(
                f"CTR solve did not converge in {shape.iterations} iterations "
                f"(residual {shape.residual:.3e} 1/m, tol {self.tol:.1e})"
            )
        return shape

    def stability(self, shape: CTRShape) -> CTRStability:
        """Elastic stability of a solved equilibrium by the conjugate-point test.

        The shape is an equilibrium of the elastic energy (dead tip loads); it is a stable one
        (a strict local minimum) when no conjugate point lies in (0, L]: the Jacobian of the tip
        boundary conditions, evaluated along the arc as if the robot ended at s, with respect
        to the shooting unknowns at s = 0 stays non-singular. Its determinant is 1 at s = 0; a
        sign change along the arc marks a conjugate point and an unstable equilibrium, one
        near zero a configuration near a snap (the stability literature of concentric tube
        robots: Gilbert, Hendrick and Webster 2016; Ha, Park and Dupont 2015).

        Returns:
            :class:`CTRStability` (``stable``, the smallest determinant along the arc, where a
            conjugate point lies).
        """
        if not isinstance(shape, CTRShape) or shape.joints is None:
            raise TypeError("shape must be a CTRShape returned by solve()")
        robot = self if shape.n_steps in (0, self.n_steps) else self._with_steps(shape.n_steps)
        b, a = shape.joints
        F, M = shape.wrench
        dets, s = _compiled(robot._static).stability(
            robot._params,
            jnp.asarray(shape.shooting),
            jnp.asarray(b),
            jnp.asarray(a),
            jnp.asarray(F),
            jnp.asarray(M),
        )
        dets, s = np.asarray(dets), np.asarray(s)
        bad = np.flatnonzero(dets <= 0)
        return CTRStability(
            stable=bool(bad.size == 0 and shape.converged),
            min_determinant=float(np.min(dets)),
            conjugate_arclength=float(s[bad[0]]) if bad.size else None,
        )

    def _snapped(self, guess: CTRShape, shape: CTRShape) -> bool | None:
        """Whether the step from ``guess`` to ``shape`` jumped between equilibria: the shooting
        unknowns moved more than :data:`SNAP_RATIO` times as far per unit joint step as on the
        step before (joint steps scaled as in the secant predictor). None without the history
        of two steps (the first step of a trajectory, another wrench)."""
        if guess.previous is None or guess.joints is None or not guess.converged:
            return None
        q_prev, w_prev, x_prev = guess.previous
        if not (
            np.array_equal(w_prev, guess.wrench) and np.array_equal(shape.wrench, guess.wrench)
        ):
            return None
        scale = np.array([[1.0 / float(np.max(self._lengths))], [1.0]])
        dq_old = np.linalg.norm((guess.joints - q_prev) * scale)
        dq_new = np.linalg.norm((shape.joints - guess.joints) * scale)
        if dq_old == 0.0 or dq_new == 0.0:
            return None
        rate_old = np.linalg.norm(guess.shooting - x_prev) / dq_old
        rate_new = np.linalg.norm(shape.shooting - guess.shooting) / dq_new
        # a floor on the old rate: a branch that hardly moved would make any motion a "snap"
        floor = 1e-3 * (np.linalg.norm(guess.shooting) + 1.0)
        return bool(rate_new > SNAP_RATIO * max(rate_old, floor))

    def _refined(self, shape: CTRShape, b, a, F, M, refine: bool) -> CTRShape:
        """The shape on doubled grids until its integration error meets ``tip_tolerance`` (up to
        ``max_steps``), each solve Newton from the last one's shooting unknowns; the last shape
        tried (``converged=False``) when the budget runs out or ``refine`` is off."""
        steps = self.n_steps
        while refine and steps * 2 <= self.max_steps:
            steps *= 2
            finer = self._with_steps(steps)
            nxt = finer.solve(b, a, F, M, initial_guess=shape.shooting, refine=False)
            if not nxt.root_converged:
                break
            shape = nxt
            if shape.converged:
                break
        return shape

    def _with_steps(self, n_steps: int) -> ConcentricTubeRobot:
        """This robot on a grid of ``n_steps`` (cached: each grid compiles its own programs)."""
        cache = self.__dict__.setdefault("_finer", {})
        if n_steps not in cache:
            cache[n_steps] = ConcentricTubeRobot(
                self.tubes,
                n_steps=n_steps,
                tol=self.tol,
                max_iterations=self.max_iterations,
                n_restarts=self.n_restarts,
                tip_tolerance=self.tip_tolerance,
                max_steps=self.max_steps,
            )
        return cache[n_steps]

    def _secant_predictor(self, guess: CTRShape, joints, wrench, x0):
        """Continuation along a trajectory: x_k + t (x_k - x_{k-1}), with t the projection of
        the joint step onto the last one (betas scaled by the longest tube, so a tube length is
        worth a radian), clipped to [0, 2]; x_k when there is no usable history (no previous
        solution, a different or changing tip wrench, an unconverged guess)."""
        if guess.previous is None or not guess.converged:
            return x0
        q_prev, w_prev, x_prev = guess.previous
        if not (np.array_equal(w_prev, guess.wrench) and np.array_equal(wrench, guess.wrench)):
            return x0
        scale = np.array([[1.0 / float(np.max(self._lengths))], [1.0]])
        d_old = ((guess.joints - q_prev) * scale).ravel()
        d_new = ((joints - guess.joints) * scale).ravel()
        den = float(d_old @ d_old)
        if den == 0.0:
            return x0
        t = min(max(float(d_new @ d_old) / den, 0.0), 2.0)
        return x0 + t * (x0 - x_prev)

    def tip_positions(
        self,
        betas,
        alphas,
        tip_forces=None,
        tip_moments=None,
        initial_guess=None,
        return_info: bool = False,
    ):
        """Tip positions for a batch of configurations, solved in parallel (vmap).

        Args:
            betas, alphas: (B, N) joint values.
            tip_forces, tip_moments: (3,) or (B, 3) world-frame tip wrench; zero by default.
            initial_guess: (N + 2,) or (B, N + 2) shooting vectors to start from; by default
                the lumped-model guess of :meth:`solve`, so both return the same equilibrium.
            return_info: also return ``(converged (B,), residual (B,), shooting (B, N + 2))``.

        Returns:
            (B, 3) tip positions [m] (and the info tuple). Configurations that did not converge
            keep their last finite iterate and raise a
            :class:`~continuumkit.errors.ConvergenceWarning` unless ``return_info`` is set.
        """
        b, a = self._joints(betas, alphas, batched=True)
        B = b.shape[0]
        F = self._wrench(tip_forces, "tip_forces", (B, 3))
        M = self._wrench(tip_moments, "tip_moments", (B, 3))
        x0 = self._guess(initial_guess, (B, self.n_tubes + 2))
        has_guess = np.full(B, initial_guess is not None)
        tips, x = np.empty((B, 3)), np.empty((B, self.n_tubes + 2))
        conv, rnorm = np.zeros(B, dtype=bool), np.full(B, np.inf)
        # vmapped coarse-to-fine solves in fixed-size chunks (compiled once), then the members
        # they leave unconverged (~11 % of random configurations) one by one with restarts ...
        stages = ((np.arange(B), _CHUNK, self._batch_jit), (None, _ROBUST_CHUNK, self._robust_jit))
        for idx, size, fn in stages:
            idx = np.flatnonzero(~conv) if idx is None else idx
            for lo in range(0, idx.size, size):
                sub = idx[lo : lo + size]
                pad = np.concatenate([sub, np.full(size - sub.size, sub[-1])])
                out = fn(b[pad], a[pad], F[pad], M[pad], x0[pad], has_guess[pad])
                out = [np.asarray(o)[: sub.size] for o in out]
                better = out[2] | (out[3] < rnorm[sub])
                sub = sub[better]
                tips[sub], x[sub], conv[sub], rnorm[sub] = (o[better] for o in out)
        # ... and any left after that get the single solve's last resort (Newton on the full grid)
        for i in np.flatnonzero(~conv):
            guess = x0[i] if initial_guess is not None else None
            shape = self.solve(b[i], a[i], F[i], M[i], initial_guess=guess)
            if shape.converged or shape.residual < rnorm[i]:
                tips[i], x[i] = shape.tip_position, shape.shooting
                conv[i], rnorm[i] = shape.converged, shape.residual
        if return_info:
            return tips, (conv, rnorm, x)
        if not np.all(conv):
            warnings.warn(
                f"{int(np.sum(~conv))} of {B} CTR solves did not converge "
                f"(max residual {np.max(rnorm):.3e} 1/m); use return_info=True to see which",
                ConvergenceWarning,
                stacklevel=2,
            )
        return tips

    @property
    def _static(self):
        return _Settings(
            self.n_tubes,
            self.n_steps,
            self.tol,
            self.max_iterations,
            self.n_restarts,
            self._restart_budget,
        )

    @cached_property
    def _params(self):
        names = ("k", "c", "kappa", "ls", "lengths", "restarts")
        arrays = (self._k, self._c, self._kappa, self._ls, self._lengths, self._restarts)
        return {n: jnp.asarray(a) for n, a in zip(names, arrays, strict=True)}

    def _solve_jit(self, *args, warm: bool):
        programs = _compiled(self._static)
        return (programs.solve_warm if warm else programs.solve)(self._params, *args)

    def _batch_jit(self, *args):
        return _compiled(self._static).batch(self._params, *args)

    def _robust_jit(self, *args):
        return _compiled(self._static).batch_robust(self._params, *args)


class _Settings(NamedTuple):
    """What a compilation depends on (hashable: the key of the compiled-function cache)."""

    n_tubes: int
    n_steps: int
    tol: float
    max_iterations: int
    n_restarts: int
    restart_budget: int


class _CosseratModel:
    """The equations and solvers, for one static configuration (tube count, grid, budgets).

    The tube parameters arrive as (traced) arrays, so one compilation serves every robot with
    the same tube count and solver settings.
    """

    def __init__(self, static: _Settings, params):
        self.n_tubes, self.n_steps, self.tol = static.n_tubes, static.n_steps, static.tol
        # cold solves iterate on a grid of a quarter of the steps (16 by default, 4x cheaper)
        # and finish on the full grid; see _coarse_root
        self.coarse_steps = min(self.n_steps, max(4 * self.n_tubes, self.n_steps // 4))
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
        n = self.n_tubes
        k, c, kappa = self._k, self._c, self._kappa
        R = y[3:12].reshape(3, 3)
        psi = y[12 : 12 + n]
        uz = y[12 + n : 12 + 2 * n]
        m = y[12 + 2 * n : 15 + 2 * n]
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
        """A cold solve's starting point: the caller's guess, else :meth:`_torsion_guess` (a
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
            k1 = self._rhs(y, F, pres, curv)
            k2 = self._rhs(y + 0.5 * hj * k1, F, pres, curv)
            k3 = self._rhs(y + 0.5 * hj * k2, F, pres, curv)
            k4 = self._rhs(y + hj * k3, F, pres, curv)
            y_next = y + (hj / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            return y_next, (y_next if keep_states else None)

        yL, ys = jax.lax.scan(step, y0, (h, present, curved), unroll=1)
        s_nodes = jnp.concatenate([jnp.zeros(1), start + h])
        return yL, y0, ys, s_nodes, n_used

    def _residual(self, x, beta, alpha, F, M, n_steps=None, with_tip: bool = False):
        n = self.n_tubes
        yL, *_ = self._integrate(x, beta, alpha, F, keep_states=False, n_steps=n_steps)
        R = yL[3:12].reshape(3, 3)
        uz = yL[12 + n : 12 + 2 * n]
        m = yL[12 + 2 * n : 15 + 2 * n]
        ends = beta + self._lengths
        last = jnp.argmax(ends)
        mb = R.T @ (m - M)
        # torsion: free tube ends, and at s = L the tip moment's z part acts on the last tube
        tip_torsion = (R.T @ M)[2] / self._c
        r_torsion = jnp.where(jnp.arange(n) == last, uz - tip_torsion, uz)
        r = jnp.concatenate([r_torsion, mb[:2] / jnp.sum(self._k)])
        return (r, yL[:3]) if with_tip else r

    def _newton(self, beta, alpha, F, M, x0, max_it, max_halvings: int = 8, n_steps=None):
        res = lambda x: self._residual(x, beta, alpha, F, M, n_steps)  # noqa: E731
        jac = jax.jacfwd(res)
        tol = self.tol

        def norm_inf(r):
            return jnp.where(jnp.all(jnp.isfinite(r)), jnp.max(jnp.abs(r)), jnp.inf)

        def merit(r):  # smooth merit for the Armijo test; the Newton step descends on it
            return jnp.where(jnp.all(jnp.isfinite(r)), 0.5 * jnp.sum(r * r), jnp.inf)

        def cond(state):
            _x, r, it, stalled, _J = state
            return (norm_inf(r) > tol) & (it < max_it) & ~stalled

        def body(state):
            x, r, it, _, _ = state
            J = jac(x)
            dx = -jnp.linalg.solve(J, r)
            dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, 0.0)
            f0 = merit(r)

            def ls_cond(ls):
                a, _, r_new, tries = ls
                # Armijo on 0.5 |r|^2 along the Newton direction: f(a) <= (1 - 2e-4 a) f0
                return (merit(r_new) > (1.0 - 2e-4 * a) * f0) & (tries < max_halvings)

            def ls_body(ls):
                a, _, _, tries = ls
                a = 0.5 * a
                x_new = x + a * dx
                return a, x_new, res(x_new), tries + 1

            x1 = x + dx
            _a, x_new, r_new, _ = jax.lax.while_loop(ls_cond, ls_body, (1.0, x1, res(x1), 0))
            ok = merit(r_new) < f0
            # a failed line search keeps the last finite iterate and stops
            return (
                jnp.where(ok, x_new, x),
                jnp.where(ok, r_new, r),
                it + 1,
                ~ok,
                J,
            )

        x0 = jnp.asarray(x0)
        r0 = res(x0)
        # an initial guess whose integration is not finite falls back to the zero guess
        bad = ~jnp.all(jnp.isfinite(r0))
        x0 = jnp.where(bad, jnp.zeros_like(x0), x0)
        # (a cond, so a single solve integrates again only when it must; under vmap it is a select)
        r0 = jax.lax.cond(bad, res, lambda _: r0, x0)
        J0 = jnp.eye(x0.shape[0], dtype=x0.dtype)  # placeholder until the first iteration
        x, r, it, _, J = jax.lax.while_loop(cond, body, (x0, r0, 0, False, J0))
        return x, norm_inf(r) <= tol, it, norm_inf(r), J

    def _newton_with_restarts(self, beta, alpha, F, M, x0, n_steps=None):
        restarts = jnp.asarray(self._restarts)

        def cond(st):
            _, conv, _, _, _, k = st
            return ~conv & (k < restarts.shape[0])

        def body(st):
            x, _conv, it, rnorm, J, k = st
            x2, conv2, it2, rnorm2, J2 = self._newton(
                beta, alpha, F, M, restarts[k], self._restart_budget, n_steps=n_steps
            )
            better = conv2 | (rnorm2 < rnorm)
            return (
                jnp.where(better, x2, x),
                conv2,
                it + it2,
                jnp.where(better, rnorm2, rnorm),
                jnp.where(better, J2, J),
                k + 1,
            )

        x, conv, it, rnorm, J = self._newton(
            beta, alpha, F, M, x0, self.max_iterations, n_steps=n_steps
        )
        if self.n_restarts == 0:
            return x, conv, it, rnorm, J
        x, conv, it, rnorm, J, _ = jax.lax.while_loop(cond, body, (x, conv, it, rnorm, J, 0))

        # a restart that ran out of budget close to a root gets the full budget to finish
        def polish(_):
            x2, c2, it2, r2, J2 = self._newton(
                beta, alpha, F, M, x, self.max_iterations, n_steps=n_steps
            )
            better = c2 | (r2 < rnorm)
            pick = lambda u, v: jnp.where(better, u, v)  # noqa: E731
            return pick(x2, x), c2, it + it2, pick(r2, rnorm), pick(J2, J)

        return jax.lax.cond(conv, lambda _: (x, conv, it, rnorm, J), polish, None)

    def _broyden(self, beta, alpha, F, M, x0, J0, max_it, n_steps=None, with_tip: bool = False):
        """Warm start: Broyden's method from the previous solution's Jacobian.

        Near the previous configuration the old Jacobian is a good model, so each iteration
        costs one integration instead of a forward-mode Jacobian (N + 3 integrations). (Keeping
        every iterate's states to skip the final integration was tried: storing the states
        adds about as much to the iterations as the one integration it saves.)
        """
        tol = self.tol

        def res(x):
            # (with_tip: the batch keeps the accepted iterate's tip instead of integrating again)
            r, tip = self._residual(x, beta, alpha, F, M, n_steps, with_tip=True)
            return jnp.where(jnp.all(jnp.isfinite(r)), r, jnp.inf), tip

        def norm_inf(r):
            return jnp.max(jnp.abs(r))

        def cond(st):
            _x, r, _J, it, ok, _tip = st
            return (norm_inf(r) > tol) & (it < max_it) & ok

        def body(st):
            x, r, J, it, _, tip = st
            dx = -jnp.linalg.solve(J, r)
            dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, 0.0)
            x1 = x + dx
            r1, tip1 = res(x1)
            ok = jnp.sum(r1 * r1) < jnp.sum(r * r)
            # "good" Broyden update: J dx = dr after the step
            J1 = J + jnp.outer(r1 - r - J @ dx, dx) / jnp.maximum(dx @ dx, 1e-300)
            pick = lambda u, v: jnp.where(ok, u, v)  # noqa: E731
            return pick(x1, x), pick(r1, r), pick(J1, J), it + 1, ok, pick(tip1, tip)

        r0, tip0 = res(x0)
        x, r, J, it, _, tip = jax.lax.while_loop(cond, body, (x0, r0, J0, 0, True, tip0))
        out = (x, norm_inf(r) <= tol, it, norm_inf(r), J)
        return (*out, tip) if with_tip else out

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

        ``restarts``: Newton with the restarts of :meth:`_newton_with_restarts` (robust, for the
        single solve and the batch's second pass); without, the batch's first pass: a few damped
        Newton iterations, then Broyden on the coarse grid (887 of the 891 still converge, in
        0.40 s instead of 0.55 s for the 1000).

        Returns:
            (coarse root, iterations, coarse Jacobian).
        """
        nc = self.coarse_steps
        if restarts:
            xc, _, itc, _, Jc = self._newton_with_restarts(beta, alpha, F, M, x0, n_steps=nc)
            return xc, itc, Jc
        xc, _, itc, _, Jc = self._newton(
            beta, alpha, F, M, x0, _BATCH_ITERATIONS, _BATCH_HALVINGS, n_steps=nc
        )
        xc, _, itb, _, Jc = self._broyden(beta, alpha, F, M, xc, Jc, _BATCH_BROYDEN, n_steps=nc)
        return xc, itc + itb, Jc

    def _solve(self, beta, alpha, F, M, x0, J0, has_guess, warm: bool):
        """One configuration, then its shape: Broyden from (x0, J0) when ``warm`` (a compiled
        program of its own, so the warm start carries none of the cold path's machinery: ~40 us
        per solve), else Newton on the coarse grid with restarts, then on the full grid."""
        if warm:
            x, conv, it, rnorm, J = self._broyden(beta, alpha, F, M, x0, J0, _BROYDEN_BUDGET)
        else:
            x0 = self._start(beta, alpha, x0, has_guess)
            xc, itc, _ = self._coarse_root(beta, alpha, F, M, x0, restarts=True)
            # Newton on the full grid: its Jacobian (not the coarse one) is what the next warm
            # start's Broyden iterations should begin from, and it is the last resort when the
            # coarse grid found no root
            x, conv, it, rnorm, J = self._newton(beta, alpha, F, M, xc, self.max_iterations)
            it = it + itc
        it = jnp.asarray(it, jnp.int32)
        _, y0, ys, s_nodes, n_used = self._integrate(x, beta, alpha, F, keep_states=True)
        states = jnp.concatenate([y0[None], ys], axis=0)
        tip_error = self._tip_error(x, J, beta, alpha, F, M, ys[-1, 0:3])
        # classical RK4 on the nine entries of R leaves them ~1e-9 off SO(3): two Newton
        # (Bjorck) steps of the polar decomposition, X <- X (3 I - X^T X) / 2, give the
        # closest rotation to rounding error at that distance, with static shapes
        X = states[:, 3:12].reshape(-1, 3, 3)
        for _ in range(2):
            X = 0.5 * X @ (3.0 * jnp.eye(3) - jnp.swapaxes(X, 1, 2) @ X)
        return x, conv, it, rnorm, J, states, s_nodes, n_used, X, tip_error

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
        n = self.n_tubes
        _, _, ys, s_nodes, _ = self._integrate(x, beta, alpha, F, keep_states=True)
        R = ys[:, 3:12].reshape(-1, 3, 3)
        uz = ys[:, 12 + n : 12 + 2 * n]
        m = ys[:, 12 + 2 * n : 15 + 2 * n]
        mb = jnp.einsum("kji,kj->ki", R, m - M)
        return jnp.concatenate([uz, mb[:, :2] / jnp.sum(self._k)], axis=1), s_nodes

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
        x, conv, _, rnorm, _, tip = self._broyden(
            beta, alpha, F, M, xc, Jc, _REFINE_BUDGET, with_tip=True
        )
        return tip, x, conv, rnorm


class _Programs(NamedTuple):
    """The compiled programs of one static configuration."""

    solve: Callable
    solve_warm: Callable
    batch: Callable
    batch_robust: Callable
    stability: Callable


@functools.lru_cache(maxsize=16)
def _compiled(static) -> _Programs:
    """jit-compiled single and batched solves for one static configuration."""

    def solve(params, *args):
        return _CosseratModel(static, params)._solve(*args, warm=False)

    def solve_warm(params, *args):
        return _CosseratModel(static, params)._solve(*args, warm=True)

    def batch_one(params, *args):
        return _CosseratModel(static, params)._batch_one(*args, robust=False)

    def batch_robust(params, *args):
        return _CosseratModel(static, params)._batch_one(*args, robust=True)

    def stability(params, *args):
        return _CosseratModel(static, params)._stability(*args)

    axes = (None, 0, 0, 0, 0, 0, 0)
    return _Programs(
        stability=jax.jit(stability),
        solve=jax.jit(solve),
        solve_warm=jax.jit(solve_warm),
        batch=jax.jit(jax.vmap(batch_one, in_axes=axes)),
        batch_robust=jax.jit(jax.vmap(batch_robust, in_axes=axes)),
    )
