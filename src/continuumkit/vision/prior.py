"""The kinematic shape prior of a continuum robot, and its curvature correction.

A shape prior is a rod (Eq. 5.1, [`continuumkit.kinematics.rod`][continuumkit.kinematics.rod]) given
as a body twist that is constant on each interval of an arclength grid, xi_k = [v_k, u_k] (v = e3
for an inextensible, unshearable rod, u the curvature), a base pose and an outer radius r(s). Its
frames are g_{k+1} = g_k exp(ds_k xi_k^): exact arcs on every interval, so a constant-curvature
prior is reproduced exactly and a solved [`CTRShape`][continuumkit.kinematics.ctr_types.CTRShape] is
reproduced node by node (its twists are taken from consecutive frames).

The segmentation corrects the curvature by du(s), piecewise linear in s on ``n_knots`` equally
spaced knots for the two bending components (body x and y), evaluated at interval mid-points:
u_k <- u_k + du(s_k + ds_k / 2). Its regulariser int_0^L |du|^2 ds (Eq. 5.5, third term) is the
exact quadratic form c^T G c of the hat-function Gram matrix G.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit import geometry
from continuumkit._validation import as_float_array, as_int, as_scalar

__all__ = ["ShapePrior"]


@dataclass(frozen=True, eq=False)
class ShapePrior:
    """A rod shape from a kinematic model, to be projected and corrected.

    Attributes:
        arclength: (n + 1,) increasing grid from 0 to L [m].
        twists: (n, 6) body twist [v, u] on each interval (v = e3 for a pure bending rod).
        radius: (n + 1,) outer radius at the grid points [m].
        base_pose: (4, 4) pose at s = 0 in the world frame.
    """

    arclength: np.ndarray
    twists: np.ndarray
    radius: np.ndarray
    base_pose: np.ndarray

    def __post_init__(self):
        s = as_float_array(self.arclength, "arclength", ndim=1)
        if s.size < 2 or s[0] != 0 or np.any(np.diff(s) < 0) or s[-1] <= 0:
            raise ValueError("arclength must start at 0, be non-decreasing and end above 0")
        xi = as_float_array(self.twists, "twists", trailing=(6,), ndim=2)
        if xi.shape[0] != s.size - 1:
            raise ValueError(
                f"twists must have one row per interval ({s.size - 1}), got {xi.shape[0]}"
            )
        r = as_float_array(self.radius, "radius")
        if r.ndim == 0:
            r = np.full(s.size, float(r))
        if r.shape != s.shape or np.any(r < 0):
            raise ValueError(f"radius must be a scalar or ({s.size},), >= 0")
        g0 = geometry.as_pose(self.base_pose, "base_pose")
        for name, val in (("arclength", s), ("twists", xi), ("radius", r), ("base_pose", g0)):
            object.__setattr__(self, name, val)

    # -- constructors ---------------------------------------------------------------------

    @classmethod
    def from_curvature(
        cls, curvature, length, radius, n_steps: int = 64, base_pose=None
    ) -> ShapePrior:
        """From a curvature u(s): a callable ``u(s) -> (3,)`` (sampled at interval mid-points), a
        constant (3,) or an (n_steps, 3) array of per-interval values; ``radius`` scalar or
        callable."""
        length = as_scalar(length, "length", positive=True)
        n_steps = as_int(n_steps, "n_steps", minimum=1)
        s = np.linspace(0.0, length, n_steps + 1)
        mid = 0.5 * (s[1:] + s[:-1])
        if callable(curvature):
            u = np.array([np.asarray(curvature(x), dtype=float) for x in mid])
        else:
            u = as_float_array(curvature, "curvature")
            u = np.broadcast_to(u, (n_steps, 3)) if u.shape == (3,) else u
        if u.shape != (n_steps, 3) or not np.all(np.isfinite(u)):
            raise ValueError(f"curvature must give finite (3,) vectors, got shape {u.shape}")
        r = np.array([float(radius(x)) for x in s]) if callable(radius) else radius
        twists = np.concatenate([np.tile([0.0, 0.0, 1.0], (n_steps, 1)), u], axis=1)
        return cls(s, twists, r, np.eye(4) if base_pose is None else base_pose)

    @classmethod
    def constant_curvature(cls, curvature_xy, length, radius, n_steps: int = 32, base_pose=None):
        """A constant-curvature arc (kx, ky) [1/m] of the given length and radius."""
        k = as_float_array(curvature_xy, "curvature_xy")
        if k.shape != (2,):
            raise ValueError(f"curvature_xy must have shape (2,), got {k.shape}")
        return cls.from_curvature([k[0], k[1], 0.0], length, radius, n_steps, base_pose)

    @classmethod
    def from_ctr(cls, robot, shape, beta, base_pose=None) -> ShapePrior:
        """From a solved concentric tube robot shape: twists from consecutive frames, radius of the
        outermost tube present (tube i covers s < beta_i + length_i); always ``robot.n_steps``
        intervals (zero-length ones pad the tip)."""
        s = np.asarray(shape.arclength, dtype=float)
        p, R = shape.positions, shape.rotations
        # pad to the robot's static step count with zero-length steps at the tip, so every
        # prior of one robot has the same size (the segmentation then compiles once)
        pad = max(robot.n_steps + 1 - s.size, 0)
        s = np.concatenate([s, np.full(pad, s[-1])])
        p = np.concatenate([p, np.repeat(p[-1:], pad, axis=0)])
        R = np.concatenate([R, np.repeat(R[-1:], pad, axis=0)])
        g = np.zeros((s.size, 4, 4))
        g[:, :3, :3], g[:, :3, 3], g[:, 3, 3] = R, p, 1.0
        rel = np.einsum("kji,kjl->kil", g[:-1, :3, :3], g[1:, :3, :3])
        rel_pose = np.zeros((s.size - 1, 4, 4))
        rel_pose[:, :3, :3] = rel
        rel_pose[:, :3, 3] = np.einsum("kji,kj->ki", g[:-1, :3, :3], p[1:] - p[:-1])
        rel_pose[:, 3, 3] = 1.0
        ds = np.diff(s)
        # zero-length intervals (coinciding transition points, padding) keep a zero twist
        empty = ds <= 1e-12
        rel_pose[empty] = np.eye(4)
        twists = geometry.se3_log(rel_pose) / np.where(empty, 1.0, ds)[:, None]
        beta = as_float_array(beta, "beta", trailing=(robot.n_tubes,), ndim=1)
        ends = beta + np.array([t.length for t in robot.tubes])
        od = np.array([t.outer_diameter for t in robot.tubes])
        radius = np.array([0.5 * od[np.nonzero(x < ends + 1e-12)[0]].max(initial=od[0]) for x in s])
        base = np.eye(4) if base_pose is None else geometry.as_pose(base_pose, "base_pose")
        # the CTR shape is in its base frame; the prior lives in the world frame
        return cls(s, twists, radius, base @ g[0])

    # -- shape ----------------------------------------------------------------------------

    @property
    def length(self) -> float:
        return float(self.arclength[-1])

    def basis(self, n_knots: int) -> np.ndarray:
        """(n, n_knots) hat functions of the equally spaced knots at the interval mid-points."""
        n_knots = as_int(n_knots, "n_knots", minimum=2)
        knots = np.linspace(0.0, self.length, n_knots)
        mid = 0.5 * (self.arclength[1:] + self.arclength[:-1])
        h = knots[1] - knots[0]
        return np.clip(1.0 - np.abs(mid[:, None] - knots[None, :]) / h, 0.0, None)

    def gram(self, n_knots: int) -> np.ndarray:
        """(n_knots, n_knots) int_0^L phi_i phi_j ds of the hat functions (exact)."""
        n_knots = as_int(n_knots, "n_knots", minimum=2)
        h = self.length / (n_knots - 1)
        G = np.diag(np.full(n_knots, 2 * h / 3)) + np.diag(np.full(n_knots - 1, h / 6), 1)
        G += np.diag(np.full(n_knots - 1, h / 6), -1)
        G[0, 0] = G[-1, -1] = h / 3
        return G

    def correction(self, coefficients) -> np.ndarray:
        """(n, 2) correction du at the interval mid-points for (n_knots, 2) knot values."""
        c = as_float_array(coefficients, "coefficients", trailing=(2,), ndim=2)
        return self.basis(c.shape[0]) @ c

    def frames(self, coefficients=None) -> np.ndarray:
        """(n + 1, 4, 4) frames along the rod, with the curvature correction if given."""
        du = (
            np.zeros((self.twists.shape[0], 2))
            if coefficients is None
            else self.correction(coefficients)
        )
        return np.asarray(_frames_jit(*self.jax_arrays(), jnp.asarray(du)))

    def centerline(self, coefficients=None) -> np.ndarray:
        """(n + 1, 3) centerline points [m], with the curvature correction if given."""
        return self.frames(coefficients)[:, :3, 3]

    def jax_arrays(self):
        """(base pose (4, 4), twists (n, 6), segment lengths (n,)) as ``jax.Array``: the prior
        as the traceable kernels of this package take it."""
        return (
            jnp.asarray(self.base_pose),
            jnp.asarray(self.twists),
            jnp.asarray(np.diff(self.arclength)),
        )


def prior_frames(base_pose, twists, ds, du) -> jax.Array:
    """Traceable: frames g_{k+1} = g_k exp(ds_k [v_k, u_k + (du_k, 0)]^), (n + 1, 4, 4)."""
    xi = twists.at[:, 3:5].add(du)
    return geometry.kernels.chain(base_pose, geometry.kernels.se3_exp(ds[:, None] * xi))


_frames_jit = jax.jit(prior_frames)
