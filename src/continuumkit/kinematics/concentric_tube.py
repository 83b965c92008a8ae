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

import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import replace
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from continuumkit import native
from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.errors import ConvergenceError, ConvergenceWarning
from continuumkit.kinematics.ctr_types import (
    BatchInfo,
    CTRShape,
    CTRStability,
    Tube,
    grid_steps,
    split_state,
)
from continuumkit.padding import padded_chunks

__all__ = ["BACKENDS", "SNAP_RATIO", "CTRShape", "CTRStability", "ConcentricTubeRobot", "Tube"]

#: the solver implementations (see ConcentricTubeRobot's ``backend``)
BACKENDS = ("auto", "numba", "python", "jax")

#: a continuation step whose shooting unknowns move this many times faster per unit joint step
#: than on the step before is a snap (a jump between equilibria). Along a sweep of tube 2's
#: rotation through the reference robot's snap, smooth steps give ratios <= 1.9 and the snap
#: 24-38 (31 to 121 samples per turn).
SNAP_RATIO = 8.0
_RESTART_BUDGET = 8  # Newton iterations per restart
_CHUNK = 16  # configurations per vmapped batch solve (fixed size: compiled once)
_ROBUST_CHUNK = 1  # members per robust re-solve (vmapped, the slowest member would set the pace)
_INTERPRETED_BATCH = 8  # the largest batch "auto" solves interpreted while the kernels compile
_LANE_BATCH = 32  # the smallest batch that asks for the SIMD-lane kernels (cosserat_lanes)


def warm_up_kernels(kernels) -> None:
    """Call every entry kernel of [`cosserat_native`][continuumkit.kinematics.cosserat_native] once,
    so each compiles or loads from the cache (a one-tube robot: the argument types are those of
    every robot)."""
    P = np.array([[0.01], [0.008], [10.0], [0.05], [0.1]])
    restarts = np.zeros((1, 3))
    b, a, w = np.array([-0.02]), np.array([0.3]), np.zeros(3)
    x0, J0 = np.zeros(3), np.eye(3)
    x, J = np.empty(3), np.empty((3, 3))
    states, rot, s_nodes = np.empty((9, 17)), np.empty((9, 3, 3)), np.empty(9)
    kernels.solve(
        P,
        restarts,
        b,
        a,
        w,
        w,
        x0,
        J0,
        False,
        False,
        1e-10,
        20,
        8,
        4,
        4,
        x,
        J,
        states,
        rot,
        s_nodes,
    )
    _warm_batch(kernels)


def _warm_batch(kernels) -> None:
    """A one-tube batch of one configuration through ``kernels.batch``."""
    P = np.array([[0.01], [0.008], [10.0], [0.05], [0.1]])
    restarts = np.zeros((1, 3))
    b, a, w, x0 = np.array([-0.02]), np.array([0.3]), np.zeros(3), np.zeros(3)
    tips, xs, conv, rnorm = np.empty((1, 3)), np.empty((1, 3)), np.zeros(1, bool), np.empty(1)
    kernels.batch(
        P,
        restarts,
        b[None],
        a[None],
        w[None],
        w[None],
        x0[None],
        np.zeros(1, bool),
        1e-10,
        20,
        8,
        8,
        4,
        2,
        tips,
        xs,
        conv,
        rnorm,
    )


def warm_up_lane_kernels(kernels) -> None:
    """Compile (or load) the SIMD-lane batch of
    [`cosserat_lanes`][continuumkit.kinematics.cosserat_lanes], with LLVM's SLP vectorizer on: its
    4-tuples become AVX vectors."""
    with native.slp_vectorizer():
        _warm_batch(kernels)


#: the kernel modules the solver's kernels call (their sources version its cache)
_NATIVE_DEPENDS = (
    "continuumkit.kinematics.lanes",
    "continuumkit.kinematics.cosserat_rk4",
    "continuumkit.kinematics.cosserat_shooting",
)
#: the numba kernels of the CTR model, served by their interpreted twin until they are compiled
KERNELS = native.Kernels(
    "continuumkit.kinematics.cosserat_native",
    f"{__name__}:warm_up_kernels",
    depends=_NATIVE_DEPENDS,
)
#: the batch in SIMD lanes (the same answers, ~1.7x as fast), compiled after KERNELS
LANE_KERNELS = native.Kernels(
    "continuumkit.kinematics.cosserat_lanes",
    f"{__name__}:warm_up_lane_kernels",
    depends=("continuumkit.kinematics.cosserat_native", *_NATIVE_DEPENDS),
)


def _same(u: np.ndarray, v: np.ndarray) -> bool:
    """np.array_equal of two float arrays of one shape, with a fast path for equal bytes."""
    return u.tobytes() == v.tobytes() or bool(np.array_equal(u, v))


_UNSET = object()  # "not computed yet", where None is a meaningful value


def _plain_vector(v, n: int) -> bool:
    """Whether v is already a float64 NumPy array of shape (n,) (no conversion needed)."""
    return type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (n,)


class _Root(NamedTuple):
    x: np.ndarray
    converged: bool
    iterations: int
    residual: float
    jacobian: np.ndarray


class _Solved(NamedTuple):  # one solve's answer, whichever backend gave it
    root: _Root
    states: np.ndarray
    s_nodes: np.ndarray
    n_used: int
    rotations: np.ndarray
    tip_error: float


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
        if not batched and _plain_vector(beta, n) and _plain_vector(alpha, n):
            # a control loop's case: float64 (N,) arrays, checked on a few Python floats
            bl, al = beta.tolist(), alpha.tolist()
            if math.isfinite(sum(bl) + sum(al)):  # (an inf or nan in either makes it so)
                # the limits below, in one pass: beta_i <= 0, non-decreasing, ends beta_i +
                # length_i non-increasing, the last end > 0
                last_b, last_e, inside = -math.inf, math.inf, True
                for u, ell in zip(bl, self._length_list, strict=True):
                    e = u + ell
                    if u > 0 or u < last_b or e > last_e:
                        inside = False
                        break
                    last_b, last_e = u, e
                if inside and last_e > 0:
                    return np.ascontiguousarray(beta), np.ascontiguousarray(alpha)
            # otherwise the general checks below name what is wrong
        b = as_float_array(beta, "betas" if batched else "beta", trailing=(n,))
        a = as_float_array(alpha, "alphas" if batched else "alpha", trailing=(n,))
        bname = "betas" if batched else "beta"
        want = 2 if batched else 1
        if b.ndim != want:
            raise ValueError(f"{bname} must have shape {'(B, N)' if batched else '(N,)'}")
        if a.shape != b.shape:
            raise ValueError(f"alpha(s) must have shape {b.shape} to match {bname}, got {a.shape}")
        ends = b + self._lengths
        if batched:
            positive, unordered = np.any(b > 0), np.any(np.diff(b, axis=-1) < 0)
            crossing, short = np.any(np.diff(ends, axis=-1) > 0), np.any(ends[..., -1] <= 0)
        else:  # a control loop's case: the same tests on a few floats, without NumPy calls
            bl, el = b.tolist(), ends.tolist()
            positive = max(bl) > 0
            unordered = any(u > v for u, v in itertools.pairwise(bl))
            crossing = any(u < v for u, v in itertools.pairwise(el))
            short = el[-1] <= 0
        if positive:
            raise ValueError(f"{bname}: every beta_i must be <= 0 (tube bases behind the base)")
        if unordered:
            raise ValueError(f"{bname}: tube bases must be ordered beta_1 <= beta_2 <= ...")
        if crossing:
            raise ValueError(
                f"{bname}: inner tubes must end beyond outer ones "
                "(beta_i + length_i non-increasing)"
            )
        if short:
            raise ValueError(f"{bname}: the outermost tube must reach past the base (end > 0)")
        return np.ascontiguousarray(b), np.ascontiguousarray(a)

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
            if _plain_vector(initial_guess, shape[-1]) and len(shape) == 1:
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
            steps = self._joint_steps(initial_guess, joints, wrench)
            if warm:
                x0 = self._secant_predictor(initial_guess, joints, wrench, x0, steps)
        J0 = np.eye(n + 2) if J0 is None else J0
        has_guess = initial_guess is not None
        solve_one = self._solve_jax if self.backend == "jax" else self._solve_native
        out = solve_one(b, a, F, M, x0, J0, has_guess, warm=warm)
        extra = 0
        if warm and not out.root.converged:  # the warm start failed: the cold path from its best
            extra = out.root.iterations
            out = solve_one(b, a, F, M, out.root.x, J0, True, warm=False)
        n_used, iters = out.n_used, out.root.iterations + extra
        snapped = None
        if from_shape:
            snapped = self._snapped(initial_guess, joints, wrench, out.root.x, steps)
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
            snapped=snapped,
        )
        if shape.root_converged and not shape.converged:  # a root, but too coarse a grid
            shape = self._refined(shape, b, a, F, M, refine)
            if from_shape:
                snapped = self._snapped(initial_guess, joints, wrench, shape.shooting, steps)
                shape = replace(shape, snapped=snapped)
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
        import jax.numpy as jnp

        from continuumkit.kinematics.cosserat_ctr import compiled_programs  # float64 first

        robot = self if shape.n_steps in (0, self.n_steps) else self._with_steps(shape.n_steps)
        b, a = shape.joints
        F, M = shape.wrench
        dets, s = compiled_programs(robot._static).stability(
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

    def _snapped(self, guess: CTRShape, joints, wrench, shooting, steps=_UNSET) -> bool | None:
        """Whether the step from ``guess`` to (joints, wrench, shooting) jumped between
        equilibria: the shooting unknowns moved more than `SNAP_RATIO` times as far per
        unit joint step as on the step before (joint steps scaled as in the secant predictor).
        None without the history of two steps (the first step of a trajectory, another
        wrench). ``steps``: `_joint_steps` if already computed."""
        if steps is _UNSET:
            steps = self._joint_steps(guess, joints, wrench)
        if steps is None:
            return None
        _, _, sq_old, sq_new = steps
        if sq_old == 0.0 or sq_new == 0.0:
            return None
        # plain floats: a few times cheaper than NumPy calls on N + 2 numbers
        x_new, x_guess = shooting.tolist(), guess.shooting.tolist()
        rate_old = math.dist(x_guess, guess.previous[2].tolist()) / math.sqrt(sq_old)
        rate_new = math.dist(x_new, x_guess) / math.sqrt(sq_new)
        # a floor on the old rate: a branch that hardly moved would make any motion a "snap"
        floor = 1e-3 * (math.hypot(*x_guess) + 1.0)
        return bool(rate_new > SNAP_RATIO * max(rate_old, floor))

    def _joint_steps(self, guess: CTRShape, joints, wrench):
        """The joint step that led to ``guess`` and the one from it to ``joints``, betas scaled
        by the longest tube (so a tube length is worth a radian), as two lists of floats; None
        without a usable history (no previous solution, a different or changing tip wrench,
        an unconverged guess), with the squares of their lengths. Plain floats: cheaper than
        NumPy on 2 N numbers."""
        if guess.previous is None or guess.joints is None or not guess.converged:
            return None
        q_prev, w_prev, _ = guess.previous
        if not (_same(w_prev, guess.wrench) and _same(wrench, guess.wrench)):
            return None
        scale = self._step_scale
        qp, qg, qn = q_prev.ravel().tolist(), guess.joints.ravel().tolist(), joints.ravel().tolist()
        d_old = [(g - p) * c for g, p, c in zip(qg, qp, scale, strict=True)]
        d_new = [(n - g) * c for n, g, c in zip(qn, qg, scale, strict=True)]
        return d_old, d_new, sum([u * u for u in d_old]), sum([u * u for u in d_new])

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

    def _secant_predictor(self, guess: CTRShape, joints, wrench, x0, steps=_UNSET):
        """Continuation along a trajectory: x_k + t (x_k - x_{k-1}), with t the projection of
        the joint step onto the last one (betas scaled by the longest tube, so a tube length is
        worth a radian), clipped to [0, 2]; x_k when there is no usable history (no previous
        solution, a different or changing tip wrench, an unconverged guess). ``steps``:
        `_joint_steps` if already computed."""
        if steps is _UNSET:
            steps = self._joint_steps(guess, joints, wrench)
        if steps is None:
            return x0
        d_old, d_new, den, _ = steps
        if den == 0.0:
            return x0
        t = min(max(sum([u * v for u, v in zip(d_new, d_old, strict=True)]) / den, 0.0), 2.0)
        return x0 + t * (x0 - guess.previous[2])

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
        if self.backend == "jax":
            self._batch_jax(b, a, F, M, x0, has_guess, tips, x, conv, rnorm)
        else:
            self._batch_kernel(B)(
                self._P,
                self._restarts,
                b,
                a,
                F,
                M,
                x0,
                has_guess,
                self.tol,
                self.max_iterations,
                self._restart_budget,
                self.n_steps,
                self._coarse_steps,
                self._jacobian_steps,
                tips,
                x,
                conv,
                rnorm,
            )
        # ... and any left after that get the single solve's last resort (Newton on the full grid)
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

    def _batch_jax(self, b, a, F, M, x0, has_guess, tips, x, conv, rnorm):
        """The batch on the XLA programs: vmapped coarse-to-fine solves in fixed-size chunks
        (compiled once), then the members they leave unconverged (~11 % of random
        configurations) one by one with restarts; tips, x, conv, rnorm are filled in place."""
        from continuumkit.kinematics.cosserat_ctr import BatchMember

        programs = self._programs()
        stages = (
            (np.arange(b.shape[0]), _CHUNK, programs.batch),
            (None, _ROBUST_CHUNK, programs.batch_robust),
        )
        for idx, size, fn in stages:
            idx = np.flatnonzero(~conv) if idx is None else idx
            for rows, j in padded_chunks(idx.size, size):
                sub, pad = idx[j[:rows]], idx[j]
                out = fn(self._params, b[pad], a[pad], F[pad], M[pad], x0[pad], has_guess[pad])
                out = BatchMember(*(np.asarray(o)[: sub.size] for o in out))
                better = out.converged | (out.residual < rnorm[sub])
                sub = sub[better]
                tips[sub], x[sub] = out.tip[better], out.x[better]
                conv[sub], rnorm[sub] = out.converged[better], out.residual[better]

    def _batch_kernel(self, configurations: int):
        """The native batch kernel: the SIMD lanes once compiled (a batch of _LANE_BATCH or
        more starts their compilation, once the solver's kernels are ready), else the scalar
        kernel; both give the same answers to the bit."""
        kernels = self._kernels(configurations)
        if self.backend != "python" and KERNELS.ready and configurations >= _LANE_BATCH:
            lanes = LANE_KERNELS.compiled()
            if lanes is not None:
                return lanes.batch
        return kernels.batch

    def _kernels(self, configurations: int = 1):
        """The native kernels this robot's backend calls for that many configurations: with
        "auto", a batch larger than a few waits for the compiled kernels (it would take longer
        interpreted, ~50 ms a configuration, than compiling does)."""
        if self.backend == "python":
            return KERNELS.interpreted()
        if self.backend == "numba" or configurations > _INTERPRETED_BATCH:
            return KERNELS.wait()
        return KERNELS.get()

    def _solve_native(self, b, a, F, M, x0, J0, has_guess, warm: bool) -> _Solved:
        N, nx = self.n_steps, self._n + 2
        x, J = np.empty(nx), np.empty((nx, nx))
        states = np.empty((N + 1, 15 + 2 * self._n))
        rotations, s_nodes = np.empty((N + 1, 3, 3)), np.empty(N + 1)
        conv, its, res, n_used, err = self._kernels().solve(
            self._P,
            self._restarts,
            b,
            a,
            F,
            M,
            np.ascontiguousarray(x0, dtype=float),
            np.ascontiguousarray(J0, dtype=float),
            bool(has_guess),
            warm,
            self.tol,
            self.max_iterations,
            self._restart_budget,
            self._coarse_steps,
            self._half_steps,
            x,
            J,
            states,
            rotations,
            s_nodes,
        )
        root = _Root(x, bool(conv), int(its), float(res), J)
        return _Solved(root, states, s_nodes, int(n_used), rotations, float(err))

    @property
    def _static(self):
        from continuumkit.kinematics.cosserat_ctr import Settings

        return Settings(
            self.n_tubes,
            self.n_steps,
            self.tol,
            self.max_iterations,
            self.n_restarts,
            self._restart_budget,
        )

    @cached_property
    def _params(self) -> dict[str, Any]:
        import jax.numpy as jnp

        import continuumkit.runtime  # noqa: F401  (float64 before the arrays)

        names = ("k", "c", "kappa", "ls", "lengths", "restarts")
        arrays = (self._k, self._c, self._kappa, self._ls, self._lengths, self._restarts)
        return {n: jnp.asarray(a) for n, a in zip(names, arrays, strict=True)}

    def _programs(self):
        from continuumkit.kinematics.cosserat_ctr import compiled_programs

        return compiled_programs(self._static)

    def _solve_jax(self, b, a, F, M, x0, J0, has_guess, warm: bool) -> _Solved:
        programs = self._programs()
        out = (programs.solve_warm if warm else programs.solve)(
            self._params, b, a, F, M, x0, J0, has_guess
        )
        # one np.asarray per output: several times cheaper than jax.device_get of the tuple
        r = out.root
        root = _Root(
            np.asarray(r.x),
            bool(r.converged),
            int(r.iterations),
            float(r.residual),
            np.asarray(r.jacobian),
        )
        return _Solved(
            root,
            np.asarray(out.states),
            np.asarray(out.s_nodes),
            int(out.n_used),
            np.asarray(out.rotations),
            float(out.tip_error),
        )
