"""Ground truth for learning concentric-tube-robot kinematics: a mismatched robot, a tracker with
noise, and a rigid obstacle met by the tip (ogpoe.md experiment 3).

* The *true* robot is the nominal
  [`ConcentricTubeRobot`][continuumkit.kinematics.concentric_tube.ConcentricTubeRobot] with
  deliberately different parameters (`mismatched_robot`: straighter tubes, as clearance between the
  tubes causes, and joint offsets), so the analytic model is wrong by millimetres.
* The tracker reports the true tip plus isotropic Gaussian noise (0.3 mm by default).
* An obstacle is a rigid plane. When the free tip would pass it, the tip is pushed back by a
  frictionless normal force F = f n at the tip, solved with the Cosserat model's tip-force
  boundary condition so that the deflected tip lies on the plane (complementarity: f >= 0, gap
  >= 0, f gap = 0): the rest of the body bends as a real robot's would.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from continuumkit._validation import as_float_array, as_scalar
from continuumkit.errors import ConvergenceError
from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.loop import Measurement

__all__ = [
    "ALPHA_OFFSET",
    "BETA_OFFSET",
    "CURVATURE_SCALE",
    "HOME_BETA",
    "TRACKER_NOISE",
    "CTRPlant",
    "CTRWorld",
    "PlaneObstacle",
    "TipSample",
    "free_stream",
    "init_samples",
    "learning_trajectory",
    "mismatched_robot",
]

# The world of the CTR learning experiments (``ogpoe-ctr-*``): the reference robot with straighter
# tubes and joint offsets, a tracker with 0.3 mm noise per axis (`mismatched_robot`, `CTRWorld`).
#: the precurvature scale of each true tube
CURVATURE_SCALE = (0.91, 0.94, 0.95)
#: the true robot's joint offsets [rad], [m]
ALPHA_OFFSET = np.array([0.0, 0.06, -0.06])
BETA_OFFSET = np.array([0.0, 0.0, 0.002])
#: the simulated tracker's noise [m per axis]
TRACKER_NOISE = 0.3e-3
#: the reference robot's home translations [m], the centre of the joint paths
HOME_BETA = np.array(ConcentricTubeRobot.REFERENCE_HOME_BETA)


def mismatched_robot(
    nominal: ConcentricTubeRobot, curvature_scale=1.0, stiffness_scale=1.0
) -> ConcentricTubeRobot:
    """A copy of ``nominal`` with every tube's precurvature (and optionally stiffness) scaled.

    ``curvature_scale`` may be a scalar or one value per tube.
    """
    n = nominal.n_tubes
    cs = np.broadcast_to(as_float_array(curvature_scale, "curvature_scale"), (n,))
    ss = np.broadcast_to(as_float_array(stiffness_scale, "stiffness_scale"), (n,))
    if np.any(cs < 0) or np.any(ss <= 0):
        raise ValueError("curvature_scale must be >= 0 and stiffness_scale > 0")
    tubes = [
        replace(
            t,
            curvature=t.curvature * c,
            youngs_modulus=t.youngs_modulus * s,
            shear_modulus=t.shear_modulus * s,
        )
        for t, c, s in zip(nominal.tubes, cs, ss, strict=True)
    ]
    return ConcentricTubeRobot(
        tubes,
        n_steps=nominal.n_steps,
        tol=nominal.tol,
        max_iterations=nominal.max_iterations,
        n_restarts=nominal.n_restarts,
    )


@dataclass(frozen=True)
class PlaneObstacle:
    """The half-space n . (p - point) < 0 is solid; ``normal`` points into free space."""

    point: np.ndarray
    normal: np.ndarray

    def __post_init__(self):
        p = as_float_array(self.point, "point", ndim=1, trailing=(3,))
        n = as_float_array(self.normal, "normal", ndim=1, trailing=(3,))
        norm = np.linalg.norm(n)
        if norm == 0:
            raise ValueError("normal must be non-zero")
        object.__setattr__(self, "point", p)
        object.__setattr__(self, "normal", n / norm)

    def gap(self, p) -> float:
        """Signed distance of p from the plane (negative inside the obstacle)."""
        return float(self.normal @ (np.asarray(p) - self.point))


@dataclass(frozen=True)
class TipSample:
    measured: np.ndarray  # tracker reading (3,) [m]
    true: np.ndarray  # true tip (3,) [m]
    contact_force: np.ndarray  # force the obstacle applies at the tip (3,) [N]
    in_contact: bool


class CTRWorld:
    """The true robot in its world, read through a noisy tracker.

    Args:
        robot: the true robot (e.g. from `mismatched_robot`).
        beta_offset: (N,) offsets added to the commanded translations (calibration errors
            of the real system).
        alpha_offset: (N,) offsets added to the commanded rotations.
        tracker_noise: standard deviation of each coordinate of the tracker [m].
        obstacle: a `PlaneObstacle` or None; ``obstacle_active`` switches it on and off.
        seed: seeds the tracker noise.
    """

    def __init__(
        self,
        robot: ConcentricTubeRobot,
        beta_offset=None,
        alpha_offset=None,
        tracker_noise: float = 0.3e-3,
        obstacle: PlaneObstacle | None = None,
        seed=0,
    ):
        self.robot = robot
        n = robot.n_tubes
        self.beta_offset = (
            np.zeros(n)
            if beta_offset is None
            else as_float_array(beta_offset, "beta_offset", ndim=1, trailing=(n,))
        )
        self.alpha_offset = (
            np.zeros(n)
            if alpha_offset is None
            else as_float_array(alpha_offset, "alpha_offset", ndim=1, trailing=(n,))
        )
        self.tracker_noise = as_scalar(tracker_noise, "tracker_noise", nonnegative=True)
        self.obstacle = obstacle
        self.obstacle_active = obstacle is not None
        self._rng = np.random.default_rng(seed)
        self._last = None  # last shape: warm start along a trajectory

    def _solve(self, beta, alpha, force=None):
        shape = self.robot.solve(beta, alpha, tip_force=force, initial_guess=self._last)
        if not shape.converged:  # a jump the warm start cannot follow: cold start
            shape = self.robot.solve(beta, alpha, tip_force=force)
        if not shape.converged:
            raise ConvergenceError(f"true robot did not converge at beta={beta}, alpha={alpha}")
        self._last = shape
        return shape

    def true_tip(self, beta, alpha):
        """(true tip (3,), contact force (3,)) for commanded joints."""
        beta = np.asarray(beta, dtype=float) + self.beta_offset
        alpha = np.asarray(alpha, dtype=float) + self.alpha_offset
        free = self._solve(beta, alpha)
        obstacle = self.obstacle if self.obstacle_active else None
        if obstacle is None or obstacle.gap(free.tip_position) >= 0:
            return free.tip_position, np.zeros(3)
        return self._contact(beta, alpha, obstacle, obstacle.gap(free.tip_position))

    def _contact(self, beta, alpha, obstacle, gap0, tol=1e-7, max_iter=40):
        # the gap rises monotonically with the normal force f: extrapolate with secants until
        # the root is bracketed, then regula falsi with a bisection every third step
        n = obstacle.normal
        points = [(0.0, gap0)]
        f = 0.02
        for it in range(max_iter):
            tip = self._solve(beta, alpha, f * n).tip_position
            g = obstacle.gap(tip)
            if abs(g) < tol:
                return tip, f * n
            points.append((f, g))
            below = [p for p in points if p[1] < 0]
            above = [p for p in points if p[1] > 0]
            if not above:
                (fa, ga), (fb, gb) = points[-2], points[-1]
                slope = (gb - ga) / (fb - fa)
                f = fb - gb / slope if slope > 0 else 2.0 * fb
                f = min(max(f, 1.1 * fb), 10.0 * fb)
                continue
            lo = max(below, key=lambda p: p[0])
            hi = min(above, key=lambda p: p[0])
            f = lo[0] - lo[1] * (hi[0] - lo[0]) / (hi[1] - lo[1])
            if it % 3 == 2 or not lo[0] < f < hi[0]:
                f = 0.5 * (lo[0] + hi[0])
        raise ConvergenceError(f"contact force did not converge (gap {g:.2e} m at f = {f:.3g} N)")

    def sample(self, beta, alpha) -> TipSample:
        """Move to the commanded joints and read the tracker."""
        tip, force = self.true_tip(beta, alpha)
        measured = tip + self.tracker_noise * self._rng.standard_normal(3)
        return TipSample(measured, tip, force, bool(np.any(force != 0)))


class CTRPlant:
    """A `CTRWorld` as a [`Plant`][continuumkit.loop.Plant]: the command is the joints
    ``(beta (N,), alpha (N,))``, the measurement the tracker's ``tip`` (3,); the truth holds the
    true ``tip`` and ``in_contact``.

    Args:
        world: the world.
        rate: the tracker's rate [Hz].
        obstacle_steps: the obstacle is present for the first this many steps and removed
            after (None: left as the world has it).
    """

    def __init__(self, world: CTRWorld, rate: float, obstacle_steps: int | None = None):
        self.world, self.rate, self.obstacle_steps = world, float(rate), obstacle_steps
        self._k = 0

    def step(self, command):
        beta, alpha = command
        if self.obstacle_steps is not None:
            self.world.obstacle_active = self._k < self.obstacle_steps
        s = self.world.sample(beta, alpha)
        self._k += 1
        return Measurement(
            t=self._k / self.rate,
            values={"tip": s.measured},
            truth={"tip": s.true, "in_contact": s.in_contact},
        )


def learning_trajectory(n: int):
    """The open-loop joint trajectory: one smooth closed loop that starts and ends at home, where
    the initialisation samples were taken (betas, alphas (n, 3)).

    (An earlier loop started 43 deg of alpha_1 and alpha_3 away from home: its first samples
    were a jump into unexplored joint space, and the learned model's first predictions there
    were off by ~20 mm, which is the initialisation's reach, not the learner's.)
    """
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    common = 0.008 * np.sin(t)[:, None]
    own = 0.004 * np.stack([np.sin(2 * t), np.sin(3 * t), np.sin(2 * t)], 1)
    betas = HOME_BETA + common + own
    alphas = np.stack([0.9 * np.sin(t), 1.0 * np.sin(2 * t), 0.8 * np.sin(3 * t)], 1)
    return betas, alphas


def init_samples(n, rng):
    betas = HOME_BETA + rng.uniform(-2.5e-3, 2.5e-3, (n, 3))
    alphas = rng.uniform(-np.deg2rad(5), np.deg2rad(5), (n, 3))
    return betas, alphas


def free_stream(seed: int, quick: bool = True) -> dict:
    """The sample stream of ``ogpoe-ctr-free`` (the same world, seeds and order as the
    experiment): 50 initialisation samples, then the trajectory twice (``quick``: a 60-point
    trajectory, a short recording; otherwise the full run's 600). Returns ``betas``,
    ``alphas`` (N, 3), ``measured`` and ``true`` tips (N, 3) [m] and ``n_init``."""
    rng = np.random.default_rng(seed)
    true = mismatched_robot(ConcentricTubeRobot.reference(), CURVATURE_SCALE)
    n_traj = 60 if quick else 600
    tb, ta = learning_trajectory(n_traj)
    ib, ia = init_samples(50, rng)
    world = CTRWorld(true, BETA_OFFSET, ALPHA_OFFSET, TRACKER_NOISE, None, seed=seed)
    idx = np.arange(2 * n_traj) % n_traj
    betas, alphas = np.concatenate([ib, tb[idx]]), np.concatenate([ia, ta[idx]])
    samples = [world.sample(b, a) for b, a in zip(betas, alphas, strict=True)]
    return {
        "betas": betas,
        "alphas": alphas,
        "measured": np.array([s.measured for s in samples]),
        "true": np.array([s.true for s in samples]),
        "n_init": 50,
    }
