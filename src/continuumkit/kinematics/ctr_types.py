"""Data of a concentric tube robot: a `Tube`, a solved `CTRShape` and its
`CTRStability` verdict; the solvers' grid sizes (`grid_steps`, shared by both
backends)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from continuumkit._validation import as_scalar

__all__ = [
    "BatchInfo",
    "CTRShape",
    "CTRStability",
    "RodState",
    "Tube",
    "grid_steps",
    "split_state",
]


@dataclass(frozen=True)
class Tube:
    """One precurved superelastic tube (SI units).

    Args:
        outer_diameter: [m], > inner_diameter.
        inner_diameter: [m], >= 0.
        youngs_modulus: E [Pa], > 0.
        shear_modulus: G [Pa], > 0.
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
        stable: the conjugate-point test's verdict (`ConcentricTubeRobot.stability`)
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
    """The conjugate-point test of an equilibrium (`ConcentricTubeRobot.stability`).

    Attributes:
        stable: no conjugate point in (0, L] (and the shape converged).
        min_determinant: the smallest determinant of the tip-condition Jacobian along the arc
            (1 at the base; near 0: near a snap).
        conjugate_arclength: the first arclength where the determinant is <= 0, or None.
    """

    stable: bool
    min_determinant: float
    conjugate_arclength: float | None


class BatchInfo(NamedTuple):
    """The per-configuration verdict of ``tip_positions(..., return_info=True)``.

    Attributes:
        converged: (B,) the shooting residual met ``tol``.
        residual: (B,) max-norm of the shooting residual [1/m].
        shooting: (B, N + 2) the shooting unknowns found (a warm start for each configuration).
    """

    converged: np.ndarray
    residual: np.ndarray
    shooting: np.ndarray


class RodState(NamedTuple):
    """The integrated state y = [p, vec R, psi, u_z, m] (15 + 2N entries) split by name; any
    leading axes of y (grid nodes) are kept (NumPy or JAX arrays alike)."""

    position: np.ndarray  # p (..., 3), the backbone point
    rotation: np.ndarray  # R (..., 3, 3), the material frame
    tube_angles: np.ndarray  # psi_i (..., N)
    torsion: np.ndarray  # u_z,i (..., N)
    moment: np.ndarray  # m (..., 3), internal moment in the world frame


def split_state(y, n_tubes: int) -> RodState:
    """`RodState` of y (..., 15 + 2 n_tubes)."""
    n = n_tubes
    return RodState(
        y[..., 0:3],
        y[..., 3:12].reshape((*y.shape[:-1], 3, 3)),
        y[..., 12 : 12 + n],
        y[..., 12 + n : 12 + 2 * n],
        y[..., 12 + 2 * n : 15 + 2 * n],
    )


def grid_steps(n_steps: int, n_tubes: int) -> tuple[int, int]:
    """Steps of the coarse grid of cold solves (a quarter of the full grid's, at least two per
    interval between transitions) and of the Jacobian of the batch's first Newton iteration
    (half the coarse grid's, at least one per interval).

    The first-pass Jacobian only points the Newton step and seeds Broyden, which the full grid
    then certifies, so it need not be accurate: on 300 random configurations of the reference
    robot a Jacobian on 6, 8, 12 or 16 steps gave the same iterations (4.0 coarse and 3.25
    full-grid residuals a member, 1 of 300 to the second pass), at 7.5 to 20 us a Jacobian.
    """
    coarse = min(n_steps, max(4 * n_tubes, n_steps // 4))
    return coarse, min(coarse, max(2 * n_tubes, coarse // 2))
