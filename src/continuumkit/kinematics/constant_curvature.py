r"""Constant-curvature arcs and the cable-length maps of cable/tendon-driven segments.

A segment of length $h$ bends with a constant curvature vector $(k_x, k_y)$ [1/m] about its
body x and y axes. Its body twist per unit arclength is $\xi = [0, 0, 1, k_x, k_y, 0]$ (linear;
angular), so the pose at arclength $s$ is $g(s) = \exp(\hat\xi s)$ and the tip pose is
$\exp(\hat\xi h)$ (Eq. 5.1 with constant $u$).

Cable $i$ runs parallel to the backbone at radius $\rho$ and angle $\theta_i = 2 \pi i / n$ from
the body x axis. Along the arc its path is $p(s) + R(s) \rho [\cos\theta_i, \sin\theta_i, 0]^T$,
whose arclength rate is $1 + \rho (k_x \sin\theta_i - k_y \cos\theta_i)$, hence (Eqs. 4.4-4.6)

$$
l_i = h \left(1 + \rho (k_x \sin\theta_i - k_y \cos\theta_i)\right),
$$

linear in the curvature with the constant Jacobian
$\partial l_i / \partial (k_x, k_y) = h \rho [\sin\theta_i, -\cos\theta_i]$.
The dissertation's $l_1 = h - \rho v$ is the same law with $v = k_y h$, a bending angle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit import geometry
from continuumkit._validation import as_float_array, as_int, as_scalar

__all__ = [
    "ConstantCurvatureSegment",
    "PiecewiseConstantCurvatureRobot",
    "arc_from_cable_lengths",
    "arc_tip_pose",
]


def _twist(curvature_xy: jax.Array, length) -> jax.Array:
    """Twist xi h = h [0, 0, 1, kx, ky, 0] of an arc, batched over leading axes."""
    kx, ky = curvature_xy[..., 0], curvature_xy[..., 1]
    z = jnp.zeros_like(kx)
    return jnp.asarray(length)[..., None] * jnp.stack([z, z, jnp.ones_like(kx), kx, ky, z], axis=-1)


def arc_tip_pose(curvature_xy: jax.Array, length) -> jax.Array:
    """Closed-form tip pose exp(xi^ h) of arcs with curvature (kx, ky) and length h (series near
    kappa = 0): a traceable JAX kernel (``jax.Array`` in and out, batched, no validation) for
    models built on constant-curvature arcs."""
    return geometry.kernels.se3_exp(_twist(curvature_xy, length))


def _cable_matrix(n_cables: int, cable_radius: float) -> np.ndarray:
    """rho [sin theta_i, -cos theta_i] per cable: l = h (1 + M kappa)."""
    theta = 2.0 * np.pi * np.arange(n_cables) / n_cables
    return cable_radius * np.stack([np.sin(theta), -np.cos(theta)], axis=-1)


@dataclass(frozen=True)
class ConstantCurvatureSegment:
    """One constant-curvature segment actuated by ``n_cables`` cables.

    Args:
        length: backbone length h [m], > 0.
        cable_radius: distance rho of the cables from the backbone [m], > 0.
        n_cables: number of cables, equally spaced at theta_i = 2 pi i / n, >= 3 (two cables
            cannot sense or produce bending about the axis through them).

    All methods take curvature vectors ``(..., 2)`` in 1/m and broadcast over leading axes.

    Examples:
        >>> import continuumkit as ck
        >>> seg = ck.kinematics.ConstantCurvatureSegment(length=0.2, cable_radius=0.01)
        >>> seg.tip_pose([3.0, 4.0])[:3, 3].round(8)
        array([ 0.07355163, -0.05516372,  0.1682942 ])
        >>> seg.cable_lengths([3.0, 4.0]).round(6)
        array([0.192   , 0.209196, 0.198804])
    """

    length: float
    cable_radius: float
    n_cables: int = 3

    def __post_init__(self):
        object.__setattr__(self, "length", as_scalar(self.length, "length", positive=True))
        object.__setattr__(
            self, "cable_radius", as_scalar(self.cable_radius, "cable_radius", positive=True)
        )
        object.__setattr__(self, "n_cables", as_int(self.n_cables, "n_cables", minimum=3))

    # -- geometry of the cables ------------------------------------------------------------

    @property
    def cable_angles(self) -> np.ndarray:
        """Angles theta_i = 2 pi i / n of the cables about the backbone [rad]."""
        return 2.0 * np.pi * np.arange(self.n_cables) / self.n_cables

    def cable_jacobian(self) -> np.ndarray:
        """The constant Jacobian dl/d(kx, ky) = h rho [sin theta_i, -cos theta_i], shape (n, 2)."""
        return self.length * _cable_matrix(self.n_cables, self.cable_radius)

    def cable_lengths(self, curvature_xy) -> np.ndarray:
        """Cable lengths l_i = h (1 + rho (kx sin theta_i - ky cos theta_i)), shape (..., n).

        Raises:
            ValueError: where a curvature would give a cable of zero or negative length
                (|kappa| rho >= 1: the cable would pass through the backbone's centre of
                curvature, outside the physical range of the segment).
        """
        kappa = self._curvature(curvature_xy)
        lengths = self.length + kappa @ self.cable_jacobian().T
        if np.any(lengths <= 0):
            raise ValueError(
                "curvature_xy gives non-positive cable length(s): |kappa| rho must stay below 1 "
                f"(rho = {self.cable_radius} m, so |kappa| < {1 / self.cable_radius:.6g} 1/m)"
            )
        return lengths

    def curvature_from_cable_lengths(self, cable_lengths) -> np.ndarray:
        """Inverse map: the curvature (..., 2) whose cable lengths best match ``cable_lengths``.

        Least squares over the n cables (exact when the lengths are consistent); the segment
        length h is held fixed. Use `arc_from_cable_lengths` to recover h as well.
        """
        lengths = as_float_array(cable_lengths, "cable_lengths", trailing=(self.n_cables,))
        if np.any(lengths <= 0):
            raise ValueError("cable_lengths must be > 0 (a cable has a positive length)")
        J = self.cable_jacobian()
        return (lengths - self.length) @ np.linalg.pinv(J).T

    # -- shape --------------------------------------------------------------------------------

    def twist(self, curvature_xy) -> np.ndarray:
        """The twist xi h = h [0, 0, 1, kx, ky, 0] whose exponential is the tip pose, (..., 6)."""
        return np.asarray(_twist(jnp.asarray(self._curvature(curvature_xy)), self.length))

    def tip_pose(self, curvature_xy) -> np.ndarray:
        """Tip pose exp(xi^ h) in the base frame, (..., 2) -> (..., 4, 4)."""
        return np.asarray(self._tip_pose_jit(self._curvature(curvature_xy)))

    def tip_position_jacobian(self, curvature_xy) -> np.ndarray:
        """d p_tip / d(kx, ky), (..., 2) -> (..., 3, 2), by forward-mode autodiff."""
        kappa = self._curvature(curvature_xy)
        flat = kappa.reshape(-1, 2)
        J = np.asarray(self._position_jacobian_jit(flat))
        return J.reshape((*kappa.shape[:-1], 3, 2))

    def backbone(self, curvature_xy, n_points: int = 50) -> np.ndarray:
        """Backbone points at n_points arclengths from 0 to h, (..., 2) -> (..., n_points, 3)."""
        n_points = as_int(n_points, "n_points", minimum=2)
        kappa = self._curvature(curvature_xy)
        s = np.linspace(0.0, self.length, n_points)
        xi = _twist(jnp.asarray(kappa)[..., None, :], 1.0) * s[:, None]
        return np.asarray(self._se3_exp_jit(xi))[..., :3, 3]

    # -- internals ----------------------------------------------------------------------------

    def _curvature(self, curvature_xy) -> np.ndarray:
        return as_float_array(curvature_xy, "curvature_xy", trailing=(2,))

    @cached_property
    def _tip_pose_jit(self):
        return jax.jit(lambda k: arc_tip_pose(k, self.length))

    @cached_property
    def _position_jacobian_jit(self):
        jac = jax.jacfwd(lambda k: arc_tip_pose(k, self.length)[:3, 3])
        return jax.jit(jax.vmap(jac))

    @cached_property
    def _se3_exp_jit(self):
        return jax.jit(geometry.kernels.se3_exp)


def arc_from_cable_lengths(cable_lengths, cable_radius) -> tuple[np.ndarray, np.ndarray]:
    """Recover curvature and length of an extensible arc from n >= 3 cable lengths.

    l_i = h + (h kx) rho sin theta_i - (h ky) rho cos theta_i is linear in (h, h kx, h ky), so the
    least-squares solution over the cables gives h and then (kx, ky).

    Returns:
        (curvature_xy (..., 2), length (...,)).
    """
    lengths = as_float_array(cable_lengths, "cable_lengths")
    if lengths.ndim < 1 or lengths.shape[-1] < 3:
        raise ValueError(f"cable_lengths must have shape (..., n) with n >= 3, got {lengths.shape}")
    rho = as_scalar(cable_radius, "cable_radius", positive=True)
    n = lengths.shape[-1]
    A = np.concatenate([np.ones((n, 1)), _cable_matrix(n, rho)], axis=1)
    coef = lengths @ np.linalg.pinv(A).T
    h = coef[..., 0]
    if np.any(h <= 0):
        raise ValueError("cable_lengths imply a non-positive backbone length")
    return coef[..., 1:] / h[..., None], h


class PiecewiseConstantCurvatureRobot:
    """A chain of constant-curvature segments, each bending in its own base frame.

    The tip pose is the product of segment exponentials g = exp(xi_1^ h_1) ... exp(xi_S^ h_S).
    Configurations are curvatures of shape (..., S, 2). Jacobians come from ``jax.jacfwd``.

    Args:
        segments: the segments, base first.
    """

    def __init__(self, segments: Sequence[ConstantCurvatureSegment]):
        segments = tuple(segments)
        if not segments:
            raise ValueError("segments must contain at least one ConstantCurvatureSegment")
        for i, seg in enumerate(segments):
            if not isinstance(seg, ConstantCurvatureSegment):
                raise TypeError(
                    f"segments[{i}] must be a ConstantCurvatureSegment, got {type(seg).__name__}"
                )
        self.segments = segments
        self._lengths = jnp.array([s.length for s in segments])
        self._segment_poses_jit = jax.jit(self._segment_poses)
        jac = jax.jacfwd(lambda k: self._spatial_pose(k), argnums=0)
        self._pose_derivative_jit = jax.jit(jax.vmap(jac))

    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def length(self) -> float:
        """Total backbone length [m]."""
        return float(sum(s.length for s in self.segments))

    def _segment_poses(self, curvatures: jax.Array) -> jax.Array:
        local = arc_tip_pose(curvatures, self._lengths)  # (..., S, 4, 4)
        poses = [local[..., 0, :, :]]
        for j in range(1, self.n_segments):
            poses.append(poses[-1] @ local[..., j, :, :])
        return jnp.stack(poses, axis=-3)

    def _spatial_pose(self, curvatures: jax.Array) -> jax.Array:
        return self._segment_poses(curvatures)[-1]

    def _curvatures(self, curvatures) -> np.ndarray:
        return as_float_array(curvatures, "curvatures", trailing=(self.n_segments, 2))

    def segment_poses(self, curvatures) -> np.ndarray:
        """Pose of the end of every segment in the base frame, (..., S, 2) -> (..., S, 4, 4)."""
        return np.asarray(self._segment_poses_jit(self._curvatures(curvatures)))

    def tip_pose(self, curvatures) -> np.ndarray:
        """Tip pose in the base frame, (..., S, 2) -> (..., 4, 4)."""
        return self.segment_poses(curvatures)[..., -1, :, :]

    def tip_jacobian(self, curvatures) -> np.ndarray:
        """Spatial tip Jacobian, (..., S, 2) -> (..., 6, 2 S).

        Rows 0-2: d p_tip / d q; rows 3-5: the world-frame angular velocity of the tip per unit
        rate of each curvature, vee(dR/dq R^T). Columns are (kx_1, ky_1, kx_2, ky_2, ...).
        """
        k = self._curvatures(curvatures)
        flat = k.reshape((-1, self.n_segments, 2))
        T = np.asarray(self._segment_poses_jit(flat))[:, -1]
        dT = np.asarray(self._pose_derivative_jit(flat))  # (B, 4, 4, S, 2)
        dT = dT.reshape((*dT.shape[:3], 2 * self.n_segments))
        dp = dT[:, :3, 3, :]
        dR = np.moveaxis(dT[:, :3, :3, :], -1, 1)  # (B, 2S, 3, 3)
        omega = geometry.vee(dR @ np.swapaxes(T[:, None, :3, :3], -1, -2))  # (B, 2S, 3)
        J = np.concatenate([dp, np.swapaxes(omega, -1, -2)], axis=1)
        return J.reshape((*k.shape[:-2], 6, 2 * self.n_segments))

    def backbone(self, curvatures, points_per_segment: int = 30) -> np.ndarray:
        """Backbone points base to tip, (..., S, 2) -> (..., S * points_per_segment, 3)."""
        k = self._curvatures(curvatures)
        ends = self.segment_poses(k)
        eye = np.broadcast_to(np.eye(4), (*ends.shape[:-3], 1, 4, 4))
        starts = np.concatenate([eye, ends[..., :-1, :, :]], axis=-3)
        pts = []
        for j, seg in enumerate(self.segments):
            local = seg.backbone(k[..., j, :], points_per_segment)  # (..., n, 3)
            R, p = starts[..., j, None, :3, :3], starts[..., j, None, :3, 3]
            pts.append(np.einsum("...ij,...j->...i", R, local) + p)
        return np.concatenate(pts, axis=-2)

    def cable_lengths(self, curvatures) -> np.ndarray:
        """Length of each segment's cables within that segment, (..., S, 2) -> (..., S, n).

        A cable that ends at segment j and passes through segments 0..j-1 at the same angle has
        length ``cable_lengths(q)[..., :j + 1, i].sum(-1)``.
        """
        k = self._curvatures(curvatures)
        n = {s.n_cables for s in self.segments}
        if len(n) != 1:
            raise ValueError("cable_lengths needs the same n_cables in every segment")
        return np.stack(
            [seg.cable_lengths(k[..., j, :]) for j, seg in enumerate(self.segments)], axis=-2
        )
