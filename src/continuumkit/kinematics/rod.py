"""Rod centerlines from a curvature function, and the tube surface around them.

An inextensible, unshearable rod has p'(s) = R(s) e3 and R'(s) = R(s) u^(s) (Eq. 5.1): its frame
g = (R, p) obeys g' = g xi^(s) with the body twist xi = [e3, u(s)]. We integrate this on SE(3)
itself with the fourth-order Magnus (Gauss-Legendre) Lie-group integrator,

    g_{k+1} = g_k exp(Omega_k),
    Omega_k = ds/2 (xi_a + xi_b) + sqrt(3)/12 ds^2 [xi_a, xi_b],

where xi_a, xi_b are the twist at the two Gauss nodes of step k. Every step is an exact rigid
motion (R stays orthonormal to rounding, no re-orthonormalisation needed), the method is fourth
order for smooth u(s), and it is exact for constant curvature, where it reduces to the closed-form
arc of [`continuumkit.kinematics.constant_curvature`][continuumkit.kinematics.constant_curvature].

The surface of a tube of outer radius r(s) around the centerline is (Eq. 5.7)
S(s, phi) = p(s) + R(s) Rz(phi) [r(s), 0, 0]^T.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit import geometry
from continuumkit._validation import as_float_array, as_int, as_scalar

__all__ = ["RodShape", "integrate_centerline", "tube_surface"]

_GAUSS = np.array([0.5 - np.sqrt(3.0) / 6.0, 0.5 + np.sqrt(3.0) / 6.0])


@dataclass(frozen=True)
class RodShape:
    """A rod centerline sampled on an arclength grid.

    Attributes:
        arclength: (n,) arclengths s_k [m].
        positions: (n, 3) centerline points p(s_k) [m].
        rotations: (n, 3, 3) material frames R(s_k), body to world.
    """

    arclength: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray

    @property
    def tip_pose(self) -> np.ndarray:
        """(4, 4) pose at the last grid point."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.rotations[-1], self.positions[-1]
        return T


def _se3_bracket(a: jax.Array, b: jax.Array) -> jax.Array:
    """[a^, b^]^vee for right-invariant twists [v, w]: (w_a x v_b - w_b x v_a, w_a x w_b)."""
    va, wa = a[..., :3], a[..., 3:]
    vb, wb = b[..., :3], b[..., 3:]
    return jnp.concatenate([jnp.cross(wa, vb) - jnp.cross(wb, va), jnp.cross(wa, wb)], axis=-1)


def _integrate_frames(g0: jax.Array, u_nodes: jax.Array, ds) -> jax.Array:
    """Magnus-4 integration of g' = g [e3, u]^ over steps of length ds.

    Args:
        g0: (4, 4) initial pose.
        u_nodes: (n_steps, 2, 3) curvature at the two Gauss nodes of each step.
        ds: step length.

    Returns:
        (n_steps + 1, 4, 4) poses on the grid.
    """
    e3 = jnp.broadcast_to(jnp.array([0.0, 0.0, 1.0]), u_nodes.shape)
    xi = jnp.concatenate([e3, u_nodes], axis=-1)  # (n, 2, 6)
    omega = 0.5 * ds * (xi[:, 0] + xi[:, 1]) + (np.sqrt(3.0) / 12.0) * ds**2 * _se3_bracket(
        xi[:, 0], xi[:, 1]
    )
    return geometry.kernels.chain(g0, geometry.kernels.se3_exp(omega))


_integrate_frames_jit = jax.jit(_integrate_frames)


def integrate_centerline(
    curvature: Callable[[float], object] | object,
    length: float,
    n_steps: int = 100,
    base_pose=None,
) -> RodShape:
    """Integrate the rod equations p' = R e3, R' = R u^ (Eq. 5.1) from the base to s = length.

    Args:
        curvature: the body curvature u(s) [1/m], either a callable ``u(s) -> (3,)`` (called at
            two Gauss nodes per step) or a constant array ``(3,)``.
        length: rod length [m], > 0.
        n_steps: number of equal integration steps, >= 1.
        base_pose: (4, 4) pose at s = 0; identity (z along the backbone) by default.

    Returns:
        The `RodShape` on the grid of ``n_steps + 1`` arclengths.

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> rod = ck.kinematics.integrate_centerline([0.0, 5.0, 0.0], length=0.2, n_steps=10)
        >>> np.round(rod.positions[-1], 6)  # an arc of curvature 5 1/m bending toward +x
        array([0.09194 , 0.      , 0.168294])
    """
    length = as_scalar(length, "length", positive=True)
    n_steps = as_int(n_steps, "n_steps", minimum=1)
    ds = length / n_steps
    s = np.linspace(0.0, length, n_steps + 1)
    if callable(curvature):
        nodes = s[:-1, None] + ds * _GAUSS[None, :]
        u = np.array([[np.asarray(curvature(si), dtype=float) for si in row] for row in nodes])
        if u.shape != (n_steps, 2, 3):
            raise ValueError(f"curvature(s) must return a vector of shape (3,), got {u.shape[2:]}")
        if not np.all(np.isfinite(u)):
            raise ValueError("curvature(s) returned non-finite values")
    else:
        u0 = as_float_array(curvature, "curvature")
        if u0.shape != (3,):
            raise ValueError(
                f"curvature must be a callable or an array of shape (3,), got {u0.shape}"
            )
        u = np.broadcast_to(u0, (n_steps, 2, 3))
    g0 = np.eye(4) if base_pose is None else geometry.as_pose(base_pose, "base_pose")
    if g0.shape != (4, 4):
        raise ValueError(f"base_pose must have shape (4, 4), got {g0.shape}")
    g = np.asarray(_integrate_frames_jit(jnp.asarray(g0), jnp.asarray(u), ds))
    return RodShape(arclength=s, positions=g[:, :3, 3], rotations=g[:, :3, :3])


def tube_surface(positions, rotations, radius, n_phi: int = 24) -> np.ndarray:
    """Points on the tube surface S(s, phi) = p + R Rz(phi) [r, 0, 0]^T (Eq. 5.7).

    Args:
        positions: (n, 3) centerline points.
        rotations: (n, 3, 3) frames at those points.
        radius: outer radius r [m], a scalar or (n,) per point, >= 0.
        n_phi: number of angles phi in [0, 2 pi) around the tube.

    Returns:
        (n, n_phi, 3) surface points.
    """
    p = as_float_array(positions, "positions", trailing=(3,), ndim=2)
    R = as_float_array(rotations, "rotations", trailing=(3, 3), ndim=3)
    if R.shape[0] != p.shape[0]:
        raise ValueError(
            f"rotations must have one frame per position ({p.shape[0]}), got {R.shape[0]}"
        )
    r = as_float_array(radius, "radius")
    if r.ndim == 0:
        r = np.full(p.shape[0], float(r))
    elif r.shape != (p.shape[0],):
        raise ValueError(f"radius must be a scalar or have shape ({p.shape[0]},), got {r.shape}")
    if np.any(r < 0):
        raise ValueError("radius must be >= 0")
    n_phi = as_int(n_phi, "n_phi", minimum=3)
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    # R Rz(phi) [r, 0, 0] = r (cos phi R[:, 0] + sin phi R[:, 1])
    cos, sin = np.cos(phi)[None, :, None], np.sin(phi)[None, :, None]
    radial = cos * R[:, None, :, 0] + sin * R[:, None, :, 1]
    return p[:, None, :] + r[:, None, None] * radial
