"""Traceable JAX kernels of SO(3) and SE(3): ``jax.Array`` in, ``jax.Array`` out, no validation.

These are what [`continuumkit.geometry`][continuumkit.geometry]'s NumPy functions wrap and what the
other packages call inside ``jax.jit`` (kinematics, simulators, vision). Same names, conventions and
batching as the NumPy layer: rotations are 3x3 matrices mapping body to world, poses 4x4, twists
``[v, w]``, every function batched over leading axes. Closed forms switch to Taylor series near zero
angle so that straight (``theta = 0``) and nearly straight configurations are exact to rounding, and
their derivatives stay finite.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

import continuumkit.runtime  # noqa: F401  (float64 before any JAX)

__all__ = [
    "chain",
    "hat",
    "mean_rotation",
    "pose",
    "project_to_so3",
    "rodrigues_align",
    "rot_z",
    "se3_exp",
    "se3_inv",
    "se3_log",
    "so3_exp",
    "so3_log",
    "vee",
]

# Below this angle the closed forms of A, C and D lose digits to cancellation; the series used
# instead are truncated where the next term is below 1e-17 relative.
_SERIES_ANGLE = 0.1


def hat(w: jax.Array) -> jax.Array:
    """Skew-symmetric matrix [w] with [w] v = w x v; shape (..., 3) -> (..., 3, 3)."""
    z = jnp.zeros_like(w[..., 0])
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    return jnp.stack(
        [
            jnp.stack([z, -wz, wy], axis=-1),
            jnp.stack([wz, z, -wx], axis=-1),
            jnp.stack([-wy, wx, z], axis=-1),
        ],
        axis=-2,
    )


def vee(W: jax.Array) -> jax.Array:
    """Inverse of `hat` (uses the skew part, so it is exact for skew input)."""
    return 0.5 * jnp.stack(
        [W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]],
        axis=-1,
    )


def _exp_coefficients(t2: jax.Array):
    """A = sin t / t, B = (1 - cos t) / t^2, C = (t - sin t) / t^3 from t^2, exact near 0."""
    small = t2 < _SERIES_ANGLE**2
    # safe values in the unused branch: no sqrt'(0) and no 1/0, so reverse-mode gradients (which
    # flow through both sides of a where) stay finite at zero angle
    t2_safe = jnp.where(small, 1.0, t2)
    t = jnp.sqrt(t2_safe)
    a_series = 1 - t2 / 6 * (1 - t2 / 20 * (1 - t2 / 42 * (1 - t2 / 72)))
    c_series = (1 - t2 / 20 * (1 - t2 / 42 * (1 - t2 / 72 * (1 - t2 / 110)))) / 6
    A = jnp.where(small, a_series, jnp.sin(t) / t)
    # B = sinc(t/2)^2 / 2 has no cancellation at any angle.
    half = 0.5 * t
    sinc_half = jnp.where(small, 1 - t2 / 24 * (1 - t2 / 80 * (1 - t2 / 168)), jnp.sin(half) / half)
    B = 0.5 * sinc_half**2
    C = jnp.where(small, c_series, (t - jnp.sin(t)) / (t * t2_safe))
    return A, B, C


def so3_exp(w: jax.Array) -> jax.Array:
    """Rodrigues' formula R = I + A [w] + B [w]^2."""
    W = hat(w)
    A, B, _ = _exp_coefficients(jnp.sum(w * w, axis=-1))
    eye = jnp.eye(3, dtype=w.dtype)
    return eye + A[..., None, None] * W + B[..., None, None] * (W @ W)


def so3_log(R: jax.Array) -> jax.Array:
    """Rotation vector of R, angle in [0, pi]; accurate near 0 and near pi."""
    eye = jnp.eye(3, dtype=R.dtype)
    cos_t = jnp.clip(0.5 * (jnp.trace(R, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    skew = vee(R)  # = sin(t) n
    sin_t = jnp.linalg.norm(skew, axis=-1)
    t = jnp.arctan2(sin_t, cos_t)
    # Branch for cos t > 0: w = t / sin t * skew, with the series of t / sin t near 0.
    small = t < 1e-4
    sin_safe = jnp.where(small, 1.0, sin_t)
    factor = jnp.where(small, 1 + t**2 / 6 + 7 * t**4 / 360, t / sin_safe)
    w_near_zero = factor[..., None] * skew
    # Branch for cos t <= 0: n n^T = (sym(R) - cos t I) / (1 - cos t); sign from the skew part.
    denom = jnp.where(cos_t > 0, 1.0, 1.0 - cos_t)
    S = (0.5 * (R + jnp.swapaxes(R, -1, -2)) - cos_t[..., None, None] * eye) / denom[
        ..., None, None
    ]
    diag = jnp.diagonal(S, axis1=-2, axis2=-1)
    k = jnp.argmax(diag, axis=-1)
    col = jnp.take_along_axis(S, k[..., None, None], axis=-1)[..., 0]
    n = col / jnp.sqrt(jnp.maximum(jnp.take_along_axis(diag, k[..., None], axis=-1), 1e-300))
    sign = jnp.where(jnp.sum(n * skew, axis=-1) < 0, -1.0, 1.0)
    w_near_pi = (t * sign)[..., None] * n
    return jnp.where((cos_t > 0)[..., None], w_near_zero, w_near_pi)


def se3_exp(xi: jax.Array) -> jax.Array:
    """exp of the twist xi = [v, w]: R = exp([w]), p = (I + B [w] + C [w]^2) v."""
    v, w = xi[..., :3], xi[..., 3:]
    W = hat(w)
    W2 = W @ W
    A, B, C = _exp_coefficients(jnp.sum(w * w, axis=-1))
    eye = jnp.eye(3, dtype=xi.dtype)
    R = eye + A[..., None, None] * W + B[..., None, None] * W2
    V = eye + B[..., None, None] * W + C[..., None, None] * W2
    p = jnp.einsum("...ij,...j->...i", V, v)
    return pose(R, p)


def chain(g0: jax.Array, steps: jax.Array) -> jax.Array:
    """The poses g_0 = g0, g_{k+1} = g_k steps_k along a grid: (n + 1, 4, 4) from a (4, 4) start
    and (n, 4, 4) steps (each a step's se3_exp), by one sequential scan."""

    def body(g, step):
        g_next = g @ step
        return g_next, g_next

    _, gs = jax.lax.scan(body, g0, steps)
    return jnp.concatenate([g0[None], gs], axis=0)


def se3_log(T: jax.Array) -> jax.Array:
    """Twist [v, w] of a pose, with |w| in [0, pi]."""
    R, p = T[..., :3, :3], T[..., :3, 3]
    w = so3_log(R)
    W = hat(w)
    t2 = jnp.sum(w * w, axis=-1)
    small = t2 < _SERIES_ANGLE**2
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    half = 0.5 * t
    # D = (1 - (t/2) cot(t/2)) / t^2, from V^-1 = I - [w]/2 + D [w]^2.
    d_series = (1 + t2 / 60 * (1 + t2 / 42 * (1 + t2 / 40))) / 12
    D = jnp.where(small, d_series, (1 - half * jnp.cos(half) / jnp.sin(half)) / t**2)
    eye = jnp.eye(3, dtype=T.dtype)
    Vinv = eye - 0.5 * W + D[..., None, None] * (W @ W)
    v = jnp.einsum("...ij,...j->...i", Vinv, p)
    return jnp.concatenate([v, w], axis=-1)


def pose(R: jax.Array, p: jax.Array) -> jax.Array:
    """Assemble 4x4 poses from rotations (..., 3, 3) and positions (..., 3)."""
    top = jnp.concatenate([R, p[..., :, None]], axis=-1)
    bottom = jnp.broadcast_to(
        jnp.array([0.0, 0.0, 0.0, 1.0], dtype=R.dtype), (*top.shape[:-2], 1, 4)
    )
    return jnp.concatenate([top, bottom], axis=-2)


def se3_inv(T: jax.Array) -> jax.Array:
    R, p = T[..., :3, :3], T[..., :3, 3]
    Rt = jnp.swapaxes(R, -1, -2)
    return pose(Rt, -jnp.einsum("...ij,...j->...i", Rt, p))


def rot_z(phi: jax.Array) -> jax.Array:
    c, s = jnp.cos(phi), jnp.sin(phi)
    z, o = jnp.zeros_like(phi), jnp.ones_like(phi)
    return jnp.stack(
        [jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2
    )


def _any_perpendicular(a: jax.Array) -> jax.Array:
    """A unit vector normal to the unit vector a (cross with the axis a is least aligned with)."""
    k = jnp.argmin(jnp.abs(a), axis=-1)
    e = jax.nn.one_hot(k, 3, dtype=a.dtype)
    n = jnp.cross(a, e)
    return n / jnp.linalg.norm(n, axis=-1, keepdims=True)


def rodrigues_align(a: jax.Array, b: jax.Array) -> jax.Array:
    """Minimal rotation R with R a/|a| = b/|b| (Eqs. 2.6-2.8), exact at every angle.

    With unit a, b, w = a x b = sin(t) n and c = cos(t), Eq. (2.8) reads
    R = I + [w] + (1 - c)/|w|^2 [w]^2 = I + [w] + [w]^2 / (1 + c). The last form is exact for
    c >= 0 (parallel included). For c < 0 the 1 + c cancels, so R is built as a half turn about
    an axis n normal to a (R1 a = -a exactly) followed by the small rotation taking -a to b, which
    is again in the exact regime; with n along a x b the product is the same minimal rotation.
    """
    a = a / jnp.linalg.norm(a, axis=-1, keepdims=True)
    b = b / jnp.linalg.norm(b, axis=-1, keepdims=True)
    c = jnp.sum(a * b, axis=-1)
    w = jnp.cross(a, b)
    eye = jnp.eye(3, dtype=a.dtype)
    W = hat(w)
    W2 = W @ W
    pos = c >= 0
    R_pos = eye + W + W2 / jnp.where(pos, 1.0 + c, 1.0)[..., None, None]
    # c < 0: half turn about n (normal to a, along a x b when defined), then -a -> b. Below
    # ~64 eps the direction of a x b is rounding noise; any normal axis aligns exactly there.
    has_axis = jnp.linalg.norm(w, axis=-1, keepdims=True) > 64 * jnp.finfo(a.dtype).eps
    n0 = jnp.where(has_axis, w, _any_perpendicular(a))
    n = n0 - jnp.sum(n0 * a, axis=-1, keepdims=True) * a
    n = n / jnp.linalg.norm(n, axis=-1, keepdims=True)
    R_half = 2.0 * n[..., :, None] * n[..., None, :] - eye
    R_small = eye - W + W2 / jnp.where(pos, 1.0, 1.0 - c)[..., None, None]
    return jnp.where(pos[..., None, None], R_pos, R_small @ R_half)


def project_to_so3(M: jax.Array) -> jax.Array:
    """Closest rotation to M in the Frobenius norm: U diag(1, 1, det(U V^T)) V^T."""
    U, _, Vt = jnp.linalg.svd(M)
    d = jnp.sign(jnp.linalg.det(U @ Vt))
    d = jnp.where(d == 0, 1.0, d)
    U = U.at[..., :, 2].multiply(d[..., None])
    return U @ Vt


def mean_rotation(Rs: jax.Array, weights: jax.Array) -> jax.Array:
    """Weighted element mean projected to SO(3) (Eq. 2.10)."""
    wn = weights / jnp.sum(weights, axis=-1, keepdims=True)
    M = jnp.einsum("...n,...nij->...ij", wn, Rs)
    return project_to_so3(M)
