"""Continuation along a concentric tube robot's trajectory: the secant predictor that starts each
solve from the last two, and the snap test that tells a jump between equilibria from a smooth
step.

Joint steps are compared with betas scaled by the longest tube (a tube length is worth a radian).
The functions take plain lists of floats where they can: on 2 N numbers Python's arithmetic is a
few times cheaper than NumPy calls, and these run on every step of a control loop. Layer:
kinematics (NumPy and the standard library only).
"""

from __future__ import annotations

import math

import numpy as np

#: a continuation step whose shooting unknowns move this many times faster per unit joint step
#: than on the step before is a snap (a jump between equilibria). Along a sweep of tube 2's
#: rotation through the reference robot's snap, smooth steps give ratios <= 1.9 and the snap
#: 24-38 (31 to 121 samples per turn).
SNAP_RATIO = 8.0


def same(u: np.ndarray, v: np.ndarray) -> bool:
    """np.array_equal of two float arrays of one shape, with a fast path for equal bytes."""
    return u.tobytes() == v.tobytes() or bool(np.array_equal(u, v))


def joint_steps(step_scale, guess, joints, wrench):
    """The joint step that led to ``guess`` (a solved `CTRShape`) and the one from it to
    ``joints``, each scaled by ``step_scale`` (per joint), as two lists of floats with the
    squares of their lengths; None without a usable history (no previous solution, a different
    or changing tip wrench, an unconverged guess)."""
    if guess.previous is None or guess.joints is None or not guess.converged:
        return None
    q_prev, w_prev, _ = guess.previous
    if not (same(w_prev, guess.wrench) and same(wrench, guess.wrench)):
        return None
    qp, qg, qn = q_prev.ravel().tolist(), guess.joints.ravel().tolist(), joints.ravel().tolist()
    d_old = [(g - p) * c for g, p, c in zip(qg, qp, step_scale, strict=True)]
    d_new = [(n - g) * c for n, g, c in zip(qn, qg, step_scale, strict=True)]
    return d_old, d_new, sum([u * u for u in d_old]), sum([u * u for u in d_new])


def snapped(guess, shooting, steps) -> bool | None:
    """Whether the step from ``guess`` to the solution ``shooting`` jumped between equilibria:
    the shooting unknowns moved more than `SNAP_RATIO` times as far per unit joint step as on
    the step before. None without the history of two steps (``steps`` from `joint_steps` is
    None, or either step is zero)."""
    if steps is None:
        return None
    _, _, sq_old, sq_new = steps
    if sq_old == 0.0 or sq_new == 0.0:
        return None
    x_new, x_guess = shooting.tolist(), guess.shooting.tolist()
    rate_old = math.dist(x_guess, guess.previous[2].tolist()) / math.sqrt(sq_old)
    rate_new = math.dist(x_new, x_guess) / math.sqrt(sq_new)
    # a floor on the old rate: a branch that hardly moved would make any motion a "snap"
    floor = 1e-3 * (math.hypot(*x_guess) + 1.0)
    return bool(rate_new > SNAP_RATIO * max(rate_old, floor))


def secant_predictor(guess, x0, steps):
    """x_k + t (x_k - x_{k-1}), with t the projection of the new joint step onto the last one,
    clipped to [0, 2]; ``x0`` (x_k) itself when ``steps`` (from `joint_steps`) is None or the
    last step was zero."""
    if steps is None:
        return x0
    d_old, d_new, den, _ = steps
    if den == 0.0:
        return x0
    t = min(max(sum([u * v for u, v in zip(d_new, d_old, strict=True)]) / den, 0.0), 2.0)
    return x0 + t * (x0 - guess.previous[2])
