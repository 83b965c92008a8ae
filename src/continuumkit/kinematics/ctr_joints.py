"""The joint space of a concentric tube robot: its limits, their checks and random samples.

Tube i (1 = innermost, length ell_i) sits with its base at beta_i on the backbone axis and turns
by alpha_i. The limits: beta_i <= 0 (every base behind the robot base), beta_1 <= beta_2 <= ...
(inner tubes start further back), ends beta_i + ell_i non-increasing outward (inner tubes extend
beyond outer ones) and the outermost end > 0. Layer: kinematics (NumPy and the package's input
checks only).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from continuumkit._validation import as_float_array, as_int


def plain_vector(v, n: int) -> bool:
    """Whether v is already a float64 NumPy array of shape (n,) (no conversion needed)."""
    return type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (n,)


def sample_joints(lengths: np.ndarray, n: int, rng=None):
    """n random joint values inside the limits of tubes of these ``lengths`` (innermost first).

    The outermost tube's beta is uniform in (-ell_N, 0]; each inner tube's beta is then uniform
    in the interval the ordering constraints leave, and every alpha is uniform in [-pi, pi).

    Returns:
        (betas (n, N), alphas (n, N)).
    """
    n = as_int(n, "n", minimum=1)
    rng = np.random.default_rng(rng)
    N, ell = lengths.size, lengths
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


def check_joints(beta, alpha, lengths: np.ndarray, length_list: list, batched: bool):
    """Contiguous float64 (beta, alpha) of shape (N,) (or (B, N) when ``batched``) inside the
    limits, or a ValueError that names the argument and the limit; ``length_list`` is
    ``lengths.tolist()`` (a control loop's fast path reads Python floats)."""
    n = lengths.size
    if not batched and plain_vector(beta, n) and plain_vector(alpha, n):
        # a control loop's case: float64 (N,) arrays, checked on a few Python floats
        bl, al = beta.tolist(), alpha.tolist()
        if math.isfinite(sum(bl) + sum(al)):  # (an inf or nan in either makes it so)
            # the limits below, in one pass: beta_i <= 0, non-decreasing, ends beta_i +
            # length_i non-increasing, the last end > 0
            last_b, last_e, inside = -math.inf, math.inf, True
            for u, ell in zip(bl, length_list, strict=True):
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
    ends = b + lengths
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
            f"{bname}: inner tubes must end beyond outer ones (beta_i + length_i non-increasing)"
        )
    if short:
        raise ValueError(f"{bname}: the outermost tube must reach past the base (end > 0)")
    return np.ascontiguousarray(b), np.ascontiguousarray(a)
