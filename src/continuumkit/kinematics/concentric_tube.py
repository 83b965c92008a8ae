"""Concentric tube robots: the robot (tubes, joint limits, inputs), its solves and batches.

The model is the Cosserat rod with torsion and a tip wrench of Rucker, Jones & Webster (IEEE T-RO
2010) and Dupont et al. (IEEE T-RO 2010); its equations, the shooting formulation and the
solvers are in [`continuumkit.kinematics.cosserat_ctr`][continuumkit.kinematics.cosserat_ctr]. Tube
i (1 = innermost) has bending stiffness k_i = E_i I_i and torsional stiffness c_i = G_i J_i with I =
pi (OD^4 - ID^4) / 64 and J = 2 I; it is straight for ``straight_length`` and then has the constant
precurvature u*_i = [kappa_i, 0, 0] (about its body x axis, so a positive kappa bends toward -y) for
``curved_length``. Joint values: beta_i <= 0 is where tube i's base sits on the backbone axis
(behind the robot base at s = 0), alpha_i its base rotation; tube i occupies
s in [beta_i, beta_i + ls_i + lc_i].

`ConcentricTubeRobot` validates inputs, calls the compiled programs, certifies each
answer (shooting residual and the tip's integration error; the conjugate-point stability test;
snap detection along a trajectory) and returns NumPy results (`CTRShape`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import replace
from functools import cached_property
from typing import Any

import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.errors import ConvergenceError, ConvergenceWarning
from continuumkit.kinematics import ctr_solvers
from continuumkit.kinematics.ctr_continuation import (
    SNAP_RATIO,
    joint_steps,
    secant_predictor,
    snapped,
)
from continuumkit.kinematics.ctr_joints import check_joints, plain_vector, sample_joints
from continuumkit.kinematics.ctr_solvers import KERNELS, LANE_KERNELS
from continuumkit.kinematics.ctr_types import (
    BatchInfo,
    CTRShape,
    CTRStability,
    Tube,
    grid_steps,
    split_state,
)

__all__ = [
    "BACKENDS",
    "KERNELS",
    "LANE_KERNELS",
    "SNAP_RATIO",
    "CTRShape",
    "CTRStability",
    "ConcentricTubeRobot",
    "Tube",
]

#: the solver implementations (see ConcentricTubeRobot's ``backend``)
BACKENDS = ("auto", "numba", "python", "jax")

_RESTART_BUDGET = 8  # Newton iterations per restart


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
            doubling); a solve above it refines the grid (see `solve`).
        max_steps: the finest grid a refining solve may use.
        n_restarts: fallback initial guesses tried in turn when Newton from the given guess
            fails (a fixed, deterministic list on the scale of the precurvatures), each with at
            most ``min(max_iterations, 8)`` iterations.
        backend: which implementation of the model solves (the same equations, grid and
            iterations; answers equal to rounding):

            - ``"auto"`` (default): numba-compiled CPU kernels
              ([`cosserat_native`][continuumkit.kinematics.cosserat_native], ~40 us a warm solve). A
              process whose kernels are neither compiled nor in the on-disk cache starts compiling
              them in a separate process (~35 s once per machine, or ``continuumkit warmup``) and
              meanwhile solves with the same code in the Python interpreter (~0.1 s a solve;
              a `tip_positions` batch of more than 8 waits for the compiled kernels).
            - ``"numba"``: the compiled kernels, waiting for them if need be.
            - ``"python"``: the interpreted kernels only (slow; a reference).
            - ``"jax"``: the XLA programs of [`cosserat_ctr`][continuumkit.kinematics.cosserat_ctr]
              (what ``jit``, ``vmap`` and differentiation go through).

            `stability` always runs on JAX.

    Joint limits (checked): beta_i <= 0; beta_1 <= beta_2 <= ... (inner tubes start further
    back); and tube ends beta_i + length_i non-increasing outward with the outermost end > 0
    (every tube reaches past the base, inner tubes extend beyond outer ones).

    Examples:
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
        backend: str = "auto",
    ):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.backend = backend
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
        self._n = len(tubes)  # read by the hot paths: an attribute, not a len() per read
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
        self._length_list = self._lengths.tolist()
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
        # continuation scales betas by the longest tube, so a tube length is worth a radian
        self._beta_scale = 1.0 / float(np.max(self._lengths))
        self._step_scale = [self._beta_scale] * len(tubes) + [1.0] * len(tubes)
        # the native kernels' robot parameters (rows k, c, kappa, straight length, length)
        self._P = np.ascontiguousarray(
            np.stack([self._k, self._c, self._kappa, self._ls, self._lengths])
        )
        n = self.n_tubes
        self._coarse_steps, self._jacobian_steps = grid_steps(self.n_steps, n)
        self._half_steps = max(self.n_steps // 2, 2 * n)

    #: the reference robot's home translations [m] (tubes ordered, every tip out), the centre
    #: of the CTR experiments' joint paths
    REFERENCE_HOME_BETA = (-0.12, -0.10, -0.08)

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
        return self._n

    def sample_joints(self, n: int, rng: np.random.Generator | int | None = None):
        """Random joint values inside the limits, e.g. for tests and learning data.

        The outermost tube's beta is uniform in (-length_N, 0]; each inner tube's beta is then
        uniform in the interval the ordering constraints leave, and every alpha is uniform in
        [-pi, pi).

        Returns:
            (betas (n, N), alphas (n, N)).
        """
        return sample_joints(self._lengths, n, rng)

    # -- input checks ---------------------------------------------------------------------

    def _joints(self, beta, alpha, batched: bool):
        return check_joints(beta, alpha, self._lengths, self._length_list, batched)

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
            if plain_vector(initial_guess, shape[-1]) and len(shape) == 1:
                return initial_guess.copy()  # a solve's own output: float64, finite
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
            initial_guess: a previous `CTRShape` (warm start with Broyden iterations from
                its Jacobian, falling back to Newton) or a ``shooting`` vector (Newton from it).
                By default Newton starts from the torsion of a lumped energy model (the tubes
                relaxed from their untwisted state), which also picks the equilibrium where the
                BVP has several (large relative rotations).
            raise_on_failure: raise [`ConvergenceError`][continuumkit.errors.ConvergenceError]
                instead of returning ``converged=False``.
            start: where a solve without ``initial_guess`` starts: ``"lumped"`` (the default,
                the lumped torsion model above), ``"zero"`` (zero torsion and moment: Newton from
                the untwisted tubes, which can end in another equilibrium where there are
                several), or a `CTRShape` / shooting vector (the same as
                ``initial_guess``).
            check_stability: also run the conjugate-point test (`stability`, about 1 ms)
                and set ``shape.stable``.
            refine: when the shooting converged but the tip's integration error estimate is
                above ``tip_tolerance``, solve again on doubled grids (up to ``max_steps``; each
                new grid compiles once); False returns the shape as it is (``converged=False``).
                A solve whose shooting fails is reported as failed, not refined (a robot with a
                larger ``n_steps`` may find the root where a coarse grid did not, e.g. under a
                large axial load).

        Returns:
            the `CTRShape`; ``converged`` certifies both the shooting residual (``tol``)
            and the tip's integration error (``integration_error <= tip_tolerance``).
        """
        b, a = self._joints(beta, alpha, batched=False)
        n = self._n
        joints, wrench = np.empty((2, n)), np.zeros((2, 3))
        joints[0], joints[1] = b, a
        if tip_force is not None:
            wrench[0] = self._wrench(tip_force, "tip_force", (3,))
        if tip_moment is not None:
            wrench[1] = self._wrench(tip_moment, "tip_moment", (3,))
        F, M = wrench  # the rows: contiguous views, as the kernels take them
        if start is not None:
            if initial_guess is not None:
                raise ValueError("give start or initial_guess, not both")
            if isinstance(start, str):
                if start not in ("lumped", "zero"):
                    raise ValueError(f"start must be 'lumped', 'zero' or a shape, got {start!r}")
                initial_guess = np.zeros(n + 2) if start == "zero" else None
            else:
                initial_guess = start
        x0 = self._guess(initial_guess, (n + 2,))
        J0 = getattr(initial_guess, "jacobian", None)
        warm = J0 is not None
        previous, steps = None, None
        from_shape = isinstance(initial_guess, CTRShape)
        if from_shape and initial_guess.joints is not None:
            previous = (initial_guess.joints, initial_guess.wrench, initial_guess.shooting)
            steps = joint_steps(self._step_scale, initial_guess, joints, wrench)
            if warm:
                x0 = secant_predictor(initial_guess, x0, steps)
        J0 = np.eye(n + 2) if J0 is None else J0
        has_guess = initial_guess is not None
        solve_one = ctr_solvers.solve_jax if self.backend == "jax" else ctr_solvers.solve_native
        out = solve_one(self, b, a, F, M, x0, J0, has_guess, warm=warm)
        extra = 0
        if warm and not out.root.converged:  # the warm start failed: the cold path from its best
            extra = out.root.iterations
            out = solve_one(self, b, a, F, M, out.root.x, J0, True, warm=False)
        n_used, iters = out.n_used, out.root.iterations + extra
        snap = None
        if from_shape:
            snap = snapped(initial_guess, out.root.x, steps)
        states, s_nodes = out.states[: n_used + 1], out.s_nodes[: n_used + 1]
        rotations = out.rotations[: n_used + 1]  # projected back to SO(3) in the solve
        y = split_state(states, n)
        shape = CTRShape(
            arclength=s_nodes,
            positions=y.position,
            rotations=rotations,
            tube_angles=y.tube_angles,
            torsion=y.torsion,
            moment=y.moment,
            tip_position=states[-1, 0:3].copy(),
            tip_rotation=rotations[-1].copy(),
            converged=out.root.converged and out.tip_error <= self.tip_tolerance,
            residual=out.root.residual,
            iterations=iters,
            shooting=out.root.x,
            # identity placeholder when no iteration ran (the guess was already a solution)
            jacobian=out.root.jacobian if iters > 0 or warm else None,
            joints=joints,
            wrench=wrench,
            previous=previous,
            integration_error=out.tip_error,
            n_steps=self.n_steps,
            root_converged=out.root.converged,
            snapped=snap,
        )
        if shape.root_converged and not shape.converged:  # a root, but too coarse a grid
            shape = self._refined(shape, b, a, F, M, refine)
            if from_shape:
                shape = replace(shape, snapped=snapped(initial_guess, shape.shooting, steps))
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
            `CTRStability` (``stable``, the smallest determinant along the arc, where a
            conjugate point lies).
        """
        if not isinstance(shape, CTRShape) or shape.joints is None:
            raise TypeError("shape must be a CTRShape returned by solve()")
        robot = self if shape.n_steps in (0, self.n_steps) else self._with_steps(shape.n_steps)
        dets, s = ctr_solvers.stability_determinants(robot, shape)
        bad = np.flatnonzero(dets <= 0)
        return CTRStability(
            stable=bool(bad.size == 0 and shape.converged),
            min_determinant=float(np.min(dets)),
            conjugate_arclength=float(s[bad[0]]) if bad.size else None,
        )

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
                backend=self.backend,
            )
        return cache[n_steps]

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
            betas: (B, N) translations.
            alphas: (B, N) rotations.
            tip_forces: (3,) or (B, 3) world-frame tip force; zero by default.
            tip_moments: (3,) or (B, 3) world-frame tip moment; zero by default.
            initial_guess: (N + 2,) or (B, N + 2) shooting vectors to start from; by default
                the lumped-model guess of `solve`, so both return the same equilibrium.
            return_info: also return a `BatchInfo` (``converged`` (B,), ``residual``
                (B,), ``shooting`` (B, N + 2); it unpacks as that tuple).

        Returns:
            (B, 3) tip positions [m] (and the info tuple). Configurations that did not converge
            keep their last finite iterate and raise a
            [`ConvergenceWarning`][continuumkit.errors.ConvergenceWarning] unless ``return_info`` is
            set.
        """
        b, a = self._joints(betas, alphas, batched=True)
        B = b.shape[0]
        F = self._wrench(tip_forces, "tip_forces", (B, 3))
        M = self._wrench(tip_moments, "tip_moments", (B, 3))
        x0 = self._guess(initial_guess, (B, self.n_tubes + 2))
        has_guess = np.full(B, initial_guess is not None)
        tips, x = np.empty((B, 3)), np.empty((B, self.n_tubes + 2))
        conv, rnorm = np.zeros(B, dtype=bool), np.full(B, np.inf)
        ctr_solvers.batch(self, b, a, F, M, x0, has_guess, tips, x, conv, rnorm)
        # the members the batch leaves unconverged get the single solve's last resort
        for i in np.flatnonzero(~conv):
            guess = x0[i] if initial_guess is not None else None
            shape = self.solve(b[i], a[i], F[i], M[i], initial_guess=guess)
            if shape.converged or shape.residual < rnorm[i]:
                tips[i], x[i] = shape.tip_position, shape.shooting
                conv[i], rnorm[i] = shape.converged, shape.residual
        if return_info:
            return tips, BatchInfo(conv, rnorm, x)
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
        return ctr_solvers.settings(self)

    @cached_property
    def _params(self) -> dict[str, Any]:
        return ctr_solvers.jax_params(self)
