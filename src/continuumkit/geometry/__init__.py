"""Rigid-body geometry on SO(3) and SE(3).

Conventions (see docs/design.md): rotations are 3x3 matrices mapping body to world (columns are body
axes), poses are 4x4 homogeneous matrices, and twists are ordered ``[v, w]`` (linear; angular).
Every function is batched over leading axes.

Two layers live here:

* public functions (``hat``, ``so3_exp``, ``rodrigues_align``, ...) accept array-likes, validate
  them and return ``numpy.ndarray``;
* the traceable JAX kernels behind them,
  [`continuumkit.geometry.kernels`][continuumkit.geometry.kernels] (same names), take and return
  ``jax.Array`` and are what the other packages of continuumkit call inside ``jax.jit``.

Closed forms switch to Taylor series near zero angle so that straight (``theta = 0``) and nearly
straight configurations are exact to rounding, and their derivatives stay finite.

Layer: the shared machinery. Imports nothing of continuumkit but `runtime` and the
validation helpers; every other package may import it.
"""

from __future__ import annotations

import jax
import numpy as np

import continuumkit.runtime  # noqa: F401  (float64 before any JAX)
from continuumkit._validation import as_float_array
from continuumkit.geometry import kernels

__all__ = [
    "ROTATION_TOLERANCE",
    "as_pose",
    "check_rotations",
    "hat",
    "kernels",
    "mean_rotation",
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

# --------------------------------------------------------------------------------------------
# Public NumPy API
# --------------------------------------------------------------------------------------------

_jit = {
    name: jax.jit(fn)
    for name, fn in {
        "hat": kernels.hat,
        "vee": kernels.vee,
        "so3_exp": kernels.so3_exp,
        "so3_log": kernels.so3_log,
        "se3_exp": kernels.se3_exp,
        "se3_log": kernels.se3_log,
        "se3_inv": kernels.se3_inv,
        "rot_z": kernels.rot_z,
        "rodrigues_align": kernels.rodrigues_align,
        "project_to_so3": kernels.project_to_so3,
        "mean_rotation": kernels.mean_rotation,
    }.items()
}


def hat(w) -> np.ndarray:
    """Skew-symmetric matrix of w, ``hat(w) @ v == cross(w, v)``; (..., 3) -> (..., 3, 3)."""
    return np.asarray(_jit["hat"](as_float_array(w, "w", trailing=(3,))))


def vee(W) -> np.ndarray:
    """Vector of the skew part of W (inverse of `hat`); (..., 3, 3) -> (..., 3)."""
    return np.asarray(_jit["vee"](as_float_array(W, "W", trailing=(3, 3))))


def so3_exp(omega) -> np.ndarray:
    """Rotation matrix exp([omega]) of rotation vectors omega (..., 3) (Rodrigues' formula)."""
    return np.asarray(_jit["so3_exp"](as_float_array(omega, "omega", trailing=(3,))))


def so3_log(R) -> np.ndarray:
    """Rotation vector (angle in [0, pi] times unit axis) of rotation matrices R (..., 3, 3).

    R is assumed to be a rotation; use `project_to_so3` first for noisy matrices.
    """
    return np.asarray(_jit["so3_log"](as_float_array(R, "R", trailing=(3, 3))))


def se3_exp(xi) -> np.ndarray:
    """Pose exp(xi^) of twists xi = [v, w] (..., 6) -> (..., 4, 4)."""
    return np.asarray(_jit["se3_exp"](as_float_array(xi, "xi", trailing=(6,))))


def se3_log(T) -> np.ndarray:
    """Twist [v, w] (..., 6) with |w| <= pi of poses T (..., 4, 4)."""
    return np.asarray(_jit["se3_log"](as_pose(T, "T")))


def se3_inv(T) -> np.ndarray:
    """Inverse of rigid poses T (..., 4, 4)."""
    return np.asarray(_jit["se3_inv"](as_pose(T, "T")))


def rot_z(phi) -> np.ndarray:
    """Rotation by phi about z; phi of any shape -> (..., 3, 3)."""
    return np.asarray(_jit["rot_z"](as_float_array(phi, "phi")))


def rodrigues_align(a, b) -> np.ndarray:
    """The minimal rotation R with ``R @ a/|a| == b/|b|`` (Eqs. 2.6-2.8).

    Exact (to rounding) for parallel vectors (R = I), anti-parallel vectors (a half turn about an
    axis normal to a) and everything between. Batched over leading axes of a and b (broadcast).

    Raises:
        ValueError: if a or b has zero length, wrong shape or non-finite entries.

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> R = ck.geometry.rodrigues_align([1, 0, 0], [0, 2, 0])
        >>> np.round(R @ [1, 0, 0], 12)
        array([0., 1., 0.])
    """
    a = _direction(as_float_array(a, "a", trailing=(3,)), "a")
    b = _direction(as_float_array(b, "b", trailing=(3,)), "b")
    a, b = np.broadcast_arrays(a, b)
    return np.asarray(_jit["rodrigues_align"](a, b))


def _direction(v: np.ndarray, name: str) -> np.ndarray:
    """v divided by its largest |component| (so its norm neither overflows beyond 1e154 nor
    underflows below 1e-154); a ValueError naming ``name`` for a zero vector."""
    peak = np.max(np.abs(v), axis=-1, keepdims=True)
    if np.any(peak == 0.0):
        raise ValueError(f"{name} must be a non-zero vector (its direction is undefined)")
    return v / peak


#: largest |R^T R - I| entry (and |det R - 1|) accepted as a rotation: float32 data pass
ROTATION_TOLERANCE = 1e-6


def check_rotations(R, name: str) -> np.ndarray:
    """R as float64 rotation matrices (..., 3, 3), checked orthonormal with det +1 to
    `ROTATION_TOLERANCE`: a ValueError naming ``name`` otherwise."""
    R = as_float_array(R, name, trailing=(3, 3))
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(initial=0.0)
    det = np.linalg.det(R) if R.size else np.ones(0)
    if err > ROTATION_TOLERANCE or np.any(np.abs(det - 1.0) > ROTATION_TOLERANCE):
        raise ValueError(
            f"{name} must be rotation matrices (orthonormal, det +1): |R^T R - I| = {err:.3g}, "
            f"det in [{np.min(det, initial=1):.6g}, {np.max(det, initial=1):.6g}]"
        )
    return R


def project_to_so3(M) -> np.ndarray:
    """The rotation closest to M (..., 3, 3) in the Frobenius norm (SVD, det fixed to +1)."""
    return np.asarray(_jit["project_to_so3"](as_float_array(M, "M", trailing=(3, 3))))


def mean_rotation(Rs, weights=None) -> np.ndarray:
    """Weighted mean rotation, projected back to SO(3) (Eq. 2.10).

    The element-wise weighted mean M = sum_i w_i R_i / sum_i w_i is projected to the closest
    rotation U diag(1, 1, det(U V^T)) V^T, with M = U S V^T.

    This is the chordal L2 mean: the rotation nearest, in the Frobenius norm, to all of Rs.
    It is the intuitive "average" while the rotations are within 90 deg of their mean; e.g. the
    mean of R and R^T (a turn of angle t about n and its inverse) is the identity for t < 90 deg,
    and for t > 90 deg the half turn about n, which is then closer to both (geodesic distance
    180 - t < t); at exactly 90 deg both are minimisers.

    Args:
        Rs: rotations (..., N, 3, 3) (checked: orthonormal with det +1, to 1e-6).
        weights: non-negative weights (..., N) with a positive sum; ``None`` for equal weights.
    """
    Rs = check_rotations(Rs, "Rs")
    if Rs.ndim < 3:
        raise ValueError(f"Rs must have shape (..., N, 3, 3), got {Rs.shape}")
    if weights is None:
        weights = np.ones(Rs.shape[:-2])
    weights = as_float_array(weights, "weights")
    if weights.shape != Rs.shape[:-2]:
        raise ValueError(
            f"weights must have shape {Rs.shape[:-2]} to match Rs, got {weights.shape}"
        )
    if np.any(weights < 0):
        raise ValueError("weights must be non-negative")
    if np.any(weights.sum(axis=-1) <= 0):
        raise ValueError("weights must have a positive sum")
    return np.asarray(_jit["mean_rotation"](Rs, weights))


def as_pose(T, name: str) -> np.ndarray:
    """T as float64 poses (..., 4, 4), checked: a ValueError naming ``name`` otherwise."""
    T = as_float_array(T, name, trailing=(4, 4))
    if not np.allclose(T[..., 3, :], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"{name} must be homogeneous poses with last row [0, 0, 0, 1]")
    return T
