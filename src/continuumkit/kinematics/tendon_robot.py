"""Tendon-driven continuum robots (TDCR): a backbone rod with spacer disks, several segments, and
tendons routed through the disks, each ending at the end of its segment.

Two models so far (the field's benchmark, Rao, Peyron, Lilge and Burgner-Kahrs, Frontiers in
Robotics and AI 7, 2021, compares five):

* ``"cosserat"`` (`TendonDrivenRobot.solve`): the Cosserat rod with tendon loads of Rucker and
  Webster (IEEE T-RO 2011), tendons continuously supported along the backbone, tip force and
  moment; solved by shooting on the compiled kernels of
  [`tdcr_native`][continuumkit.kinematics.tdcr_native] (their equations there), certified like
  the CTR solver: ``converged`` means the tip conditions hold to ``tol`` and the tip's RK4 error
  estimate (step doubling) is at most ``tip_tolerance``.
* ``"cc"`` (`TendonDrivenRobot.constant_curvature`): constant curvature per segment from tendon
  displacements (geometric, inextensible). For straight routing a tendon at r in a segment of
  body curvature u = (u_x, u_y, 0) and length L is shortened by exactly L (u_y r_x - u_x r_y),
  so each segment's curvature is the least-squares solution of a linear system in the
  displacements of the tendons ending there, less what the segments before it took.

Units: SI (m, N, Pa). Tendon i sits at ``routing[i]`` = (x, y) in the disk frame and ends at the
distal end of segment ``tendon_segment[i]`` (0 = the first segment from the base).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from continuumkit import native
from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.errors import ConvergenceError

__all__ = ["MODELS", "TDCRShape", "TendonDrivenRobot"]

#: the models `TendonDrivenRobot.solve` runs (the constant-curvature model has its own method)
MODELS = ("cosserat",)


def warm_up(kernels) -> None:
    """Call every entry kernel of [`tdcr_native`][continuumkit.kinematics.tdcr_native] once (a
    one-segment, one-tendon robot: the argument types are those of every robot)."""
    routing, tau, seg = np.array([[0.0, 0.01, 0.0]]), np.array([1.0]), np.zeros(1, np.int64)
    kse, kbt, lengths = np.array([1e4, 1e4, 3e4]), np.array([0.1, 0.1, 0.08]), np.array([0.2])
    x0, w = np.zeros(6), np.zeros(3)
    states = np.empty((5, 19))
    for warm in (False, True):
        kernels.solve(
            x0, np.eye(6), warm, kse, kbt, routing, tau, seg, lengths, 4, w, w, 1e-10, 2,
            np.empty(6), np.empty((6, 6)), states,
        )  # fmt: skip
    kernels.integrate(x0, kse, kbt, routing, tau, seg, lengths, 4, states)


#: the TDCR kernels, served by their interpreted twin until they are compiled
KERNELS = native.Kernels(
    "continuumkit.kinematics.tdcr_native",
    f"{__name__}:warm_up",
    depends=(
        "continuumkit.kinematics.lanes",
        "continuumkit.kinematics.cosserat_rk4",
        "continuumkit.kinematics.cosserat_shooting",
    ),
)


@dataclass(frozen=True)
class TDCRShape:
    """The solved shape of a tendon-driven robot.

    Attributes:
        arclength: (n,) the grid from 0 to the total length [m] (reference arc length).
        positions: (n, 3) backbone points [m]; rotations: (n, 3, 3) body to world.
        tip_pose: (4, 4) the tip's pose.
        disk_frames: (D + 1, 4, 4) the base and every disk's pose, base first.
        strain: (n, 3) v, shear and extension (v = e3 unloaded); curvature: (n, 3) u [1/m]. At a
            segment end where tendons end, the values after their jump.
        tendon_lengths: (T,) each tendon's length from the base to its end [m].
        tendon_displacements: (T,) how far each tendon was pulled in: its unloaded length less
            ``tendon_lengths`` [m] (what `TendonDrivenRobot.constant_curvature` takes).
        model: the model that solved it.
        converged: the answer is right to its tolerances (tip conditions to ``tol``, the tip's
            integration error estimate to ``tip_tolerance``); always True for ``"cc"``.
        residual: infinity norm of the tip conditions (strain units; curvature times length).
        iterations: Newton iterations.
        integration_error: estimated error of the tip position from the RK4 grid [m].
        shooting: (6,) the solved internal force and moment at the base, in units of EI / L^2
            and EI / L (L the total length); pass the shape (or this vector) as
            ``initial_guess`` to warm-start the next solve.
        tensions: (T,) the tensions it carries [N] (None for ``"cc"``).
        jacobian: (6, 6) the tip conditions' Jacobian from the last iteration (a difference
            Jacobian or its Broyden update), or None; a shape passed as ``initial_guess`` hands
            it on, so the warm start runs Broyden iterations (one integration each).
        wrench: (2, 3) the tip force (row 0) and moment (row 1) it carries (None for ``"cc"``).
        previous: (tensions, shooting) of the shape this one was warm-started from under the
            same tip wrench, or None; the next warm start extrapolates along the two.
    """

    arclength: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    tip_pose: np.ndarray
    disk_frames: np.ndarray
    strain: np.ndarray
    curvature: np.ndarray
    tendon_lengths: np.ndarray
    tendon_displacements: np.ndarray
    model: str
    converged: bool
    residual: float
    iterations: int
    integration_error: float
    shooting: np.ndarray | None = None
    tensions: np.ndarray | None = None
    jacobian: np.ndarray | None = None
    wrench: np.ndarray | None = None
    previous: tuple | None = None

    @property
    def tip_position(self) -> np.ndarray:
        return self.tip_pose[:3, 3]


class TendonDrivenRobot:
    """A tendon-driven continuum robot of S >= 1 segments on one elastic backbone.

    Args:
        segment_lengths: (S,) backbone length of each segment, base first [m].
        youngs_modulus: E of the backbone [Pa].
        backbone_radius: radius of the (solid, round) backbone [m].
        disks_per_segment: (S,) or one int: spacer disks in each segment, evenly spaced, the
            last at the segment's end.
        routing: (T, 2) each tendon's (x, y) position in the disk frame [m] (straight routing).
        tendon_segment: (T,) the segment whose distal end each tendon ends at (0-based).
        poisson_ratio: nu; the shear modulus is G = E / (2 (1 + nu)).
        steps_per_disk: RK4 steps between two disks.
        tol: Newton tolerance on the tip conditions (infinity norm).
        max_iterations: Newton iterations before giving up (``converged=False``).
        tip_tolerance: the largest accepted integration error estimate of the tip [m].

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> robot = ck.kinematics.TendonDrivenRobot.reference()
        >>> shape = robot.solve([2.0, 0, 0, 0, 0, 0])
        >>> bool(shape.converged), np.round(shape.tip_position, 4)
        (True, array([0.    , 0.1153, 0.3797]))
    """

    def __init__(
        self,
        segment_lengths,
        youngs_modulus: float,
        backbone_radius: float,
        disks_per_segment,
        routing,
        tendon_segment,
        poisson_ratio: float = 0.3,
        steps_per_disk: int = 2,
        tol: float = 1e-10,
        max_iterations: int = 30,
        tip_tolerance: float = 1e-6,
    ):
        self.segment_lengths = as_float_array(segment_lengths, "segment_lengths", ndim=1)
        S = self.segment_lengths.size
        if S == 0 or not np.all(self.segment_lengths > 0):
            raise ValueError("segment_lengths must be one or more positive lengths")
        self.youngs_modulus = as_scalar(youngs_modulus, "youngs_modulus", positive=True)
        self.backbone_radius = as_scalar(backbone_radius, "backbone_radius", positive=True)
        self.poisson_ratio = as_scalar(poisson_ratio, "poisson_ratio")
        if not -1.0 < self.poisson_ratio < 0.5:
            raise ValueError(f"poisson_ratio must be in (-1, 0.5), got {self.poisson_ratio}")
        disks = np.broadcast_to(np.asarray(disks_per_segment), (S,))
        if disks.dtype.kind not in "iu" or np.any(disks < 1):
            raise ValueError("disks_per_segment must be positive integers, one per segment")
        self.disks_per_segment = disks.astype(np.int64)
        if len(set(self.disks_per_segment.tolist())) != 1:
            raise ValueError("disks_per_segment must be the same in every segment for now")
        r = as_float_array(routing, "routing", trailing=(2,), ndim=2)
        self.routing = r
        seg = np.asarray(tendon_segment)
        if seg.shape != (r.shape[0],) or seg.dtype.kind not in "iu":
            raise ValueError(f"tendon_segment must be {r.shape[0]} integers, one per tendon")
        if np.any(seg < 0) or np.any(seg >= S):
            raise ValueError(f"tendon_segment must name segments 0..{S - 1}, got {seg.tolist()}")
        self.tendon_segment = seg.astype(np.int64)
        self.steps_per_disk = as_int(steps_per_disk, "steps_per_disk", minimum=1)
        self.tol = as_scalar(tol, "tol", positive=True)
        self.max_iterations = as_int(max_iterations, "max_iterations", minimum=1)
        self.tip_tolerance = as_scalar(tip_tolerance, "tip_tolerance", positive=True)
        E, rad = self.youngs_modulus, self.backbone_radius
        G = E / (2.0 * (1.0 + self.poisson_ratio))
        area, inertia = np.pi * rad**2, 0.25 * np.pi * rad**4
        self._kse = np.array([G * area, G * area, E * area])
        self._kbt = np.array([E * inertia, E * inertia, 2.0 * G * inertia])
        self._routing3 = np.ascontiguousarray(np.column_stack([r, np.zeros(r.shape[0])]))
        # each tendon's unloaded length: from the base to the end of its segment
        self._ends = np.cumsum(self.segment_lengths)[self.tendon_segment]

    @classmethod
    def reference(cls, **kwargs) -> TendonDrivenRobot:
        """The benchmark's robot: two 0.2 m segments, E = 54 GPa, nu = 0.3, backbone radius
        0.7 mm, 10 disks per segment, tendons at 10 mm and 90, -30 and 210 degrees (tendons
        0-2 end at segment 0, 3-5 at segment 1)."""
        angles = np.deg2rad([90.0, -30.0, 210.0] * 2)
        routing = 0.01 * np.column_stack([np.cos(angles), np.sin(angles)])
        routing[np.abs(routing) < 1e-15] = 0.0
        return cls([0.2, 0.2], 54e9, 0.7e-3, 10, routing, [0, 0, 0, 1, 1, 1], 0.3, **kwargs)

    @property
    def n_segments(self) -> int:
        return self.segment_lengths.size

    @property
    def n_tendons(self) -> int:
        return self.routing.shape[0]

    @property
    def bending_stiffness(self) -> float:
        """E I of the backbone [N m^2]."""
        return float(self._kbt[0])

    def _steps(self) -> int:
        return int(self.disks_per_segment[0]) * self.steps_per_disk

    def _tensions(self, tensions) -> np.ndarray:
        tau = as_float_array(tensions, "tensions", ndim=1)
        if tau.shape != (self.n_tendons,):
            raise ValueError(f"tensions must have shape ({self.n_tendons},), got {tau.shape}")
        if np.any(tau < 0):
            raise ValueError("tensions must be >= 0 (a tendon can only pull)")
        return tau

    def _load(self, value, name: str) -> np.ndarray:
        if value is None:
            return np.zeros(3)
        return np.ascontiguousarray(as_float_array(value, name, trailing=(3,), ndim=1))

    def _static_guess(self, kernels, tau, F, Mt, n) -> np.ndarray:
        """The base's internal force and moment from the global balance of backbone and tendons
        (scaled as the shooting unknowns). The tendons cut at the base pull along -e3 at r_i
        when the base has no shear or twist, so tendon loads alone give n(0) = -sum tau_i e3 and
        m(0) = -sum tau_i r_i x e3 exactly; a tip wrench adds F and M + p_tip x F, with the tip
        where the tendon loads alone put it (one integration)."""
        x = self._tendon_base_loads(kernels, tau)
        if F.any() or Mt.any():
            states = np.empty((self.n_segments * n + 1, 18 + self.n_tendons))
            args = (self._kse, self._kbt, self._routing3, tau, self.tendon_segment)
            kernels.integrate(x, *args, self.segment_lengths, n, states)
            fc, mc = kernels.scales(self._kbt, self.segment_lengths)
            x = x + np.concatenate([F / fc, (Mt + np.cross(states[-1, :3], F)) / mc])
        return x

    def _tendon_base_loads(self, kernels, tau) -> np.ndarray:
        """The base's internal force and moment that the tendon tensions alone give, scaled as
        the shooting unknowns."""
        rx, ry = self.routing.T  # m(0) = -sum tau_i r_i x e3 = sum tau_i (-r_y, r_x, 0)
        fc, mc = kernels.scales(self._kbt, self.segment_lengths)
        return np.array([0.0, 0.0, -tau.sum() / fc, -(tau @ ry) / mc, (tau @ rx) / mc, 0.0])

    def _guess(self, kernels, initial_guess, tau, wrench) -> np.ndarray:
        """A warm start from a shape: along a trajectory (the shape itself warm-started, the
        same tip wrench) the secant x_k + t (x_k - x_{k-1}), t the projection of the tensions'
        step onto the last one, clipped to [0, 2]; otherwise its base loads moved by what its
        tensions' change moves them by (exact for tendon loads alone). A shooting vector is
        taken as given."""
        if isinstance(initial_guess, TDCRShape):
            if initial_guess.shooting is None:
                raise ValueError("initial_guess: a constant-curvature shape has no base loads")
            x = initial_guess.shooting.copy()
            prev, same = initial_guess.previous, np.array_equal(initial_guess.wrench, wrench)
            if prev is not None and same and prev[0].shape == tau.shape:
                d_old, d_new = initial_guess.tensions - prev[0], tau - initial_guess.tensions
                den = float(d_old @ d_old)
                if den > 0.0:
                    t = min(max(float(d_new @ d_old) / den, 0.0), 2.0)
                    return x + t * (x - prev[1])
            if initial_guess.tensions is not None and initial_guess.tensions.shape == tau.shape:
                x += self._tendon_base_loads(kernels, tau)
                x -= self._tendon_base_loads(kernels, initial_guess.tensions)
            return x
        return np.ascontiguousarray(as_float_array(initial_guess, "initial_guess", trailing=(6,)))

    def solve(
        self,
        tensions,
        tip_force=None,
        tip_moment=None,
        model: str = "cosserat",
        initial_guess=None,
        raise_on_failure: bool = False,
    ) -> TDCRShape:
        """The static shape under tendon tensions and a tip wrench.

        Args:
            tensions: (T,) tendon tensions [N], >= 0.
            tip_force: (3,) world-frame force at the tip [N]; zero by default.
            tip_moment: (3,) world-frame moment at the tip [N m]; zero by default.
            model: ``"cosserat"`` (the only static model so far; for the constant-curvature
                model from tendon displacements see `constant_curvature`).
            initial_guess: a previous `TDCRShape` (warm start: its base loads, moved by the
                tensions' change) or a ``shooting`` vector; by
                default the base loads from the global balance (exact for tendon loads alone,
                which then need no Newton iteration).
            raise_on_failure: raise `ConvergenceError` instead of returning ``converged=False``.

        Returns:
            the `TDCRShape`.
        """
        if model == "cc":
            raise ValueError(
                "model 'cc' takes tendon displacements, not tensions: use "
                "robot.constant_curvature(displacements)"
            )
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {model!r}")
        tau = self._tensions(tensions)
        F, Mt = self._load(tip_force, "tip_force"), self._load(tip_moment, "tip_moment")
        kernels = KERNELS.get()
        args = (self._kse, self._kbt, self._routing3, tau, self.tendon_segment)
        n = self._steps()
        wrench = np.stack([F, Mt])
        if initial_guess is None:
            x0 = self._static_guess(kernels, tau, F, Mt, n)
        else:
            x0 = self._guess(kernels, initial_guess, tau, wrench)
        S = self.n_segments
        states = np.empty((S * n + 1, 18 + self.n_tendons))
        x, J = np.empty(6), np.empty((6, 6))

        def newton(start, scale, J0=None):
            return kernels.solve(
                start, np.eye(6) if J0 is None else J0, J0 is not None, *args,
                self.segment_lengths, n, scale * F, scale * Mt, self.tol, self.max_iterations,
                x, J, states,
            )  # fmt: skip

        J0 = getattr(initial_guess, "jacobian", None)
        conv, its, res = newton(x0, 1.0, J0)
        if not conv and initial_guess is None and (F.any() or Mt.any()):
            conv, its, res = self._continuation(newton, x, kernels, tau, its)
        # the integration error: the same base loads on half the steps (RK4: error / 15)
        err = float("inf")  # an odd grid has no half grid to compare with
        if n % 2 == 0:
            coarse = np.empty(((S * n) // 2 + 1, states.shape[1]))
            kernels.integrate(x, *args, self.segment_lengths, n // 2, coarse)
            err = float(np.linalg.norm(coarse[-1, :3] - states[-1, :3])) / 15.0
        previous = None
        if isinstance(initial_guess, TDCRShape) and initial_guess.tensions is not None:
            if np.array_equal(initial_guess.wrench, wrench):
                previous = (initial_guess.tensions, initial_guess.shooting)
        shape = self._shape(
            states, n, "cosserat", bool(conv), float(res), int(its), err, x, tau,
            jacobian=J.copy() if its else J0, wrench=wrench, previous=previous,
        )  # fmt: skip
        if raise_on_failure and not shape.converged:
            raise ConvergenceError(
                f"TDCR solve did not converge in {its} iterations (residual {res:.3e}, tol "
                f"{self.tol:.1e}; integration error {err:.1e} m, tolerance "
                f"{self.tip_tolerance:.1e} m)"
            )
        return shape

    def _continuation(self, newton, x, kernels, tau, its):
        """Newton along the tip wrench scaled by lambda from 0 (tendon loads alone: the exact
        base loads) to 1, each step from the last solution; a failed step is halved (down to
        1/256 of the wrench). Returns the last solve's (converged, iterations in all,
        residual); x and the states hold its answer."""
        last = self._tendon_base_loads(kernels, tau)
        lam, step, conv, res = 0.0, 0.25, False, np.inf
        while lam < 1.0 and step >= 1.0 / 256:
            target = min(1.0, lam + step)
            conv, k, res = newton(last, target)
            its += k
            if conv:
                lam, last = target, x.copy()
                step *= 1.5
            else:
                step *= 0.5
        if lam < 1.0:  # the wrench could not be reached: report the full load's residual
            conv, k, res = newton(last, 1.0)
            its += k
        return conv, its, res

    def _grid(self, n: int) -> np.ndarray:
        """The nodes' arc lengths for n steps a segment (cached: a read-only array)."""
        cache = self.__dict__.setdefault("_grids", {})
        if n not in cache:
            starts = np.cumsum(self.segment_lengths) - self.segment_lengths
            steps = np.arange(1, n + 1) / n
            grid = np.concatenate(
                [[0.0], *(a + L * steps for a, L in zip(starts, self.segment_lengths, strict=True))]
            )
            grid.flags.writeable = False
            cache[n] = grid
        return cache[n]

    def _shape(self, states, n, model, conv, res, its, err, x, tau, **extra) -> TDCRShape:
        S = self.n_segments
        s = self._grid(n)
        R = states[:, 3:12].reshape(-1, 3, 3)
        frames = np.zeros((states.shape[0], 4, 4))
        frames[:, :3, :3], frames[:, :3, 3], frames[:, 3, 3] = R, states[:, :3], 1.0
        disk_rows = np.arange(0, S * n + 1, n // int(self.disks_per_segment[0]))
        lengths = states[-1, 18:].copy()
        return TDCRShape(
            arclength=s,
            positions=states[:, :3].copy(),
            rotations=R.copy(),
            tip_pose=frames[-1].copy(),
            disk_frames=frames[disk_rows],
            strain=states[:, 12:15] + [0.0, 0.0, 1.0],
            curvature=states[:, 15:18].copy(),
            tendon_lengths=lengths,
            tendon_displacements=self._ends - lengths,
            model=model,
            converged=conv and err <= self.tip_tolerance,
            residual=res,
            iterations=its,
            integration_error=err,
            shooting=None if x is None else x.copy(),
            tensions=None if tau is None else tau.copy(),
            **extra,
        )

    def constant_curvature(self, displacements) -> TDCRShape:
        """The constant-curvature model: each segment an arc whose curvature the tendon
        displacements give (see the module; least squares where a segment has more than two
        tendons, as the benchmark's robot has three).

        Args:
            displacements: (T,) how far each tendon is pulled in [m] (negative: let out).

        Raises:
            ValueError: a segment has fewer than two tendons ending at it, or their positions do
                not span the plane (its curvature is not determined).
        """
        q = as_float_array(displacements, "displacements", ndim=1)
        if q.shape != (self.n_tendons,):
            raise ValueError(f"displacements must have shape ({self.n_tendons},), got {q.shape}")
        S, L = self.n_segments, self.segment_lengths
        rx, ry = self.routing[:, 0], self.routing[:, 1]
        # shortening of tendon i in segment j: L_j (u_y r_x - u_x r_y)
        curv = np.zeros((S, 3))
        taken = np.zeros(self.n_tendons)
        for j in range(S):
            mine = self.tendon_segment == j
            A = L[j] * np.column_stack([-ry[mine], rx[mine]])
            if mine.sum() < 2 or np.linalg.matrix_rank(A) < 2:
                raise ValueError(
                    f"segment {j} needs two or more tendons ending at it, at positions that span "
                    "the disk plane, for its curvature"
                )
            ux_uy, *_ = np.linalg.lstsq(A, q[mine] - taken[mine], rcond=None)
            curv[j, :2] = ux_uy
            passing = self.tendon_segment >= j
            taken[passing] += L[j] * (ux_uy[1] * rx[passing] - ux_uy[0] * ry[passing])
        from continuumkit import geometry

        n = self._steps()
        s_local = np.arange(1, n + 1) / n
        frames = [np.eye(4)]
        for j in range(S):
            twist = np.concatenate([[0.0, 0.0, 1.0], curv[j]]) * L[j]
            steps = geometry.se3_exp(s_local[:, None] * twist)
            frames.extend(frames[-1] @ steps)
        frames = np.asarray(frames)
        states = np.zeros((frames.shape[0], 18 + self.n_tendons))
        states[:, :3], states[:, 3:12] = frames[:, :3, 3], frames[:, :3, :3].reshape(-1, 9)
        states[:, 15:18] = np.concatenate([[curv[0]], np.repeat(curv, n, axis=0)])
        states[-1, 18:] = self._ends - taken  # each tendon's length on these arcs
        return self._shape(states, n, "cc", True, 0.0, 0, 0.0, None, None)
