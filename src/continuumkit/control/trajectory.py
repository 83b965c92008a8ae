"""Point-to-point reference trajectories."""

from __future__ import annotations

import numpy as np

from continuumkit._validation import as_float_array, as_scalar

__all__ = ["quintic"]


def quintic(t, duration: float, start, goal) -> np.ndarray:
    """Fifth-order polynomial from ``start`` to ``goal`` over ``duration`` (rest to rest).

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 with tau = clip(t / duration, 0, 1): zero velocity
    and acceleration at both ends; constant ``goal`` after ``duration``.

    Args:
        t: times [s], any shape.
        duration: > 0 [s].
        start: ``(d,)`` the first point.
        goal: ``(d,)`` the last point (the shape of ``start``).

    Returns:
        ``(*t.shape, d)`` positions.

    Examples:
        >>> from continuumkit.control import quintic
        >>> quintic([0.0, 5.0, 10.0, 12.0], 10.0, [0.0, 0.0], [1.0, -2.0])
        array([[ 0. ,  0. ],
               [ 0.5, -1. ],
               [ 1. , -2. ],
               [ 1. , -2. ]])
    """
    t = as_float_array(t, "t")
    duration = as_scalar(duration, "duration", positive=True)
    start = as_float_array(start, "start", ndim=1)
    goal = as_float_array(goal, "goal", ndim=1)
    if start.shape != goal.shape:
        raise ValueError(
            f"start and goal must have the same shape, got {start.shape} and {goal.shape}"
        )
    tau = np.clip(t / duration, 0.0, 1.0)[..., None]
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    return start + s * (goal - start)
