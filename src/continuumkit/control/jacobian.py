"""Online Jacobian estimation with rotation and magnitude corrections (dissertation ch. 2).

A local Jacobian dx ~ J dq (tip motion per actuator step) is kept as a *direction* part D and a
*magnitude* sigma, J = D / sigma. Every sample corrects D by a rotation and sigma by a filtered
length ratio, so the correction K = sigma R has no shear and cannot create an artificial
singularity: D stays a rotated copy of the initial Jacobian J_0 (Eqs. 2.1-2.14).

Per sample k, with actuator step dq and measured tip motion dx:

1. predicted motion dxh = D dq;
2. rotation estimates that take the new (measured) direction onto the old (predicted) one:
   from position R_pos = rodrigues_align(dx, dxh) (Eqs. 2.6-2.8); from a tip tangent
   R_ori = rodrigues_align(t_k, t_{k-1}); from a full tip orientation R_ori = T_{k-1} T_k^T
   (world frame; Eq. 2.9 prints the body-frame product T_{k-1}^T T_k);
3. fused R = mean_rotation([R_ori, R_pos], [w, 1 - w]) (Eq. 2.10), or R_pos alone;
4. sigma_k = a sigma_{k-1} + (1 - a) |dxh| / |dx| (Eqs. 2.12-2.13): the total scale of J relative
   to J_0, which falls as a growing robot lengthens;
5. D_k = R^T D_{k-1}, J_k = D_k / sigma_k (Eq. 2.14).

Updates whose |dx| or |dxh| is below the noise floor are skipped (and reported), never NaN.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from continuumkit import geometry
from continuumkit._validation import as_float_array, as_scalar

__all__ = [
    "BroydenJacobian",
    "OnlineJacobian",
    "UpdateInfo",
    "finite_difference_jacobian",
    "resolved_rate",
]


@dataclass(frozen=True)
class UpdateInfo:
    """What one estimator update did.

    Attributes:
        skipped: True when the sample was below the noise floor and nothing changed.
        reason: why it was skipped ("" otherwise).
        rotation: the applied rotation R (identity when skipped).
        ratio: the measured |dxh| / |dx| (NaN when skipped).
    """

    skipped: bool
    reason: str
    rotation: np.ndarray
    ratio: float


def resolved_rate(J, dx_desired, damping: float = 0.0, step_limit: float | None = None):
    """Resolved-rate step dq = J^+ dx* (Eq. 2.15), optionally damped and limited.

    Args:
        J: (d, m) Jacobian.
        dx_desired: (d,) desired tip motion x* - x.
        damping: lambda of the damped least-squares inverse J^T (J J^T + lambda^2 I)^-1
            (0 gives the Moore-Penrose pseudo-inverse).
        step_limit: if given, dq is scaled down so that max |dq_i| <= step_limit.
    """
    J = as_float_array(J, "J", ndim=2)
    dx = as_float_array(dx_desired, "dx_desired", ndim=1)
    if dx.shape[0] != J.shape[0]:
        raise ValueError(f"dx_desired must have shape ({J.shape[0]},), got {dx.shape}")
    lam = as_scalar(damping, "damping", nonnegative=True)
    if lam > 0:
        dq = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(J.shape[0]), dx)
    else:
        dq = np.linalg.pinv(J) @ dx
    if step_limit is not None:
        limit = as_scalar(step_limit, "step_limit", positive=True)
        biggest = np.max(np.abs(dq))
        if biggest > limit:
            dq = dq * (limit / biggest)
    return dq


class OnlineJacobian:
    """Online Jacobian with rotation + magnitude corrections (Eqs. 2.1-2.15).

    Args:
        J0: (3, m) initial Jacobian, e.g. from `finite_difference_jacobian`.
        orientation: the orientation source fused with the position estimate: ``"tangent"``
            (unit tip tangent, 2-DoF), ``"full"`` (3x3 tip rotation, world frame) or None
            (position only).
        orientation_weight: w of the orientation estimate in the rotation mean (Eq. 2.10).
        magnitude_filter: a, the low-pass coefficient of sigma (Eq. 2.13).
        noise_floor: samples with |dx| or |dxh| below this [m] are skipped.

    Attributes:
        direction_: D (3, m); sigma_: the magnitude; jacobian_: J = D / sigma;
        n_updates_, n_skipped_: counters; last_info_: the `UpdateInfo` of the last update.

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> est = ck.control.OnlineJacobian(np.eye(3), orientation=None)
        >>> J = est.update([1e-3, 0, 0], [2e-3, 0, 0])   # the robot moves twice as far
        >>> round(float(est.sigma_), 3)                  # 0.95 * 1 + 0.05 * 0.5
        0.975
    """

    def __init__(
        self,
        J0,
        orientation: str | None = "tangent",
        orientation_weight: float = 0.9,
        magnitude_filter: float = 0.95,
        noise_floor: float = 1e-6,
    ):
        J0 = as_float_array(J0, "J0", ndim=2)
        if J0.shape[0] != 3:
            raise ValueError(f"J0 must have shape (3, m) (tip position rows), got {J0.shape}")
        if np.linalg.matrix_rank(J0) < min(J0.shape):
            raise ValueError("J0 must have full rank")
        if orientation not in ("tangent", "full", None):
            raise ValueError(f"orientation must be 'tangent', 'full' or None, got {orientation!r}")
        w = as_scalar(orientation_weight, "orientation_weight")
        if not 0.0 <= w <= 1.0:
            raise ValueError(f"orientation_weight must be in [0, 1], got {w}")
        a = as_scalar(magnitude_filter, "magnitude_filter")
        if not 0.0 <= a < 1.0:
            raise ValueError(f"magnitude_filter must be in [0, 1), got {a}")
        self.J0 = J0
        self.orientation = orientation
        self.orientation_weight = w
        self.magnitude_filter = a
        self.noise_floor = as_scalar(noise_floor, "noise_floor", nonnegative=True)
        self.reset()

    def reset(self) -> None:
        """Back to D = J0, sigma = 1."""
        self.direction_ = self.J0.copy()
        self.sigma_ = 1.0
        self.n_updates_ = 0
        self.n_skipped_ = 0
        self.last_info_ = None

    @property
    def jacobian_(self) -> np.ndarray:
        return self.direction_ / self.sigma_

    def _orientation_rotation(self, prev, now) -> np.ndarray | None:
        if self.orientation is None:
            return None
        if prev is None or now is None:
            raise ValueError(
                f"orientation={self.orientation!r} needs orientation_prev and orientation_now"
            )
        if self.orientation == "tangent":
            t_prev = as_float_array(prev, "orientation_prev", ndim=1)
            t_now = as_float_array(now, "orientation_now", ndim=1)
            if t_prev.shape != (3,) or t_now.shape != (3,):
                raise ValueError("tangent orientations must be vectors of shape (3,)")
            for name, t in (("orientation_prev", t_prev), ("orientation_now", t_now)):
                if not np.any(t):
                    raise ValueError(f"{name} must be a non-zero tangent vector, got {t.tolist()}")
            return geometry.rodrigues_align(t_now, t_prev)  # new onto old
        T_prev = as_float_array(prev, "orientation_prev", ndim=2)
        T_now = as_float_array(now, "orientation_now", ndim=2)
        if T_prev.shape != (3, 3) or T_now.shape != (3, 3):
            raise ValueError("full orientations must be rotation matrices of shape (3, 3)")
        geometry.check_rotations(T_prev, "orientation_prev")
        geometry.check_rotations(T_now, "orientation_now")
        return T_prev @ T_now.T  # world-frame rotation from the new frame back to the old one

    def update(self, dq, dx, orientation_prev=None, orientation_now=None) -> np.ndarray:
        """One sample: actuator step dq (m,), measured tip motion dx (3,); returns J (3, m)."""
        m = self.J0.shape[1]
        dq = as_float_array(dq, "dq", ndim=1)
        dx = as_float_array(dx, "dx", ndim=1)
        if dq.shape != (m,):
            raise ValueError(f"dq must have shape ({m},), got {dq.shape}")
        if dx.shape != (3,):
            raise ValueError(f"dx must have shape (3,), got {dx.shape}")
        R_ori = self._orientation_rotation(orientation_prev, orientation_now)
        dxh = self.direction_ @ dq
        n_dx, n_dxh = float(np.linalg.norm(dx)), float(np.linalg.norm(dxh))
        if n_dx <= self.noise_floor or n_dxh <= self.noise_floor:
            self.n_skipped_ += 1
            reason = "measured motion below the noise floor"
            if n_dxh <= self.noise_floor:
                reason = "predicted motion below the noise floor"
            self.last_info_ = UpdateInfo(True, reason, np.eye(3), float("nan"))
            return self.jacobian_
        R_pos = geometry.rodrigues_align(dx, dxh)  # measured onto predicted (Eqs. 2.6-2.8)
        if R_ori is None:
            R = R_pos
        else:
            w = self.orientation_weight
            R = geometry.mean_rotation(np.stack([R_ori, R_pos]), np.array([w, 1.0 - w]))
        ratio = n_dxh / n_dx
        a = self.magnitude_filter
        self.sigma_ = a * self.sigma_ + (1.0 - a) * ratio  # Eq. 2.13
        self.direction_ = R.T @ self.direction_  # Eq. 2.14
        self.n_updates_ += 1
        self.last_info_ = UpdateInfo(False, "", R, ratio)
        return self.jacobian_

    def command(self, dx_desired, damping: float = 0.0, step_limit: float | None = None):
        """Actuator step for a desired tip motion with the current J (Eq. 2.15)."""
        return resolved_rate(self.jacobian_, dx_desired, damping=damping, step_limit=step_limit)


class BroydenJacobian:
    """Baseline: Broyden's rank-one update J += gain (dx - J dq) dq^T / (dq^T dq).

    The model-less estimator of Yip & Camarillo style controllers, used as the comparison in the
    growing-robot experiments. Same ``update``/``command`` interface as `OnlineJacobian`.
    """

    def __init__(self, J0, gain: float = 1.0, noise_floor: float = 1e-6):
        self.J0 = as_float_array(J0, "J0", ndim=2)
        g = as_scalar(gain, "gain")
        if not 0.0 < g <= 1.0:
            raise ValueError(f"gain must be in (0, 1], got {g}")
        self.gain = g
        self.noise_floor = as_scalar(noise_floor, "noise_floor", nonnegative=True)
        self.reset()

    def reset(self) -> None:
        self.jacobian_ = self.J0.copy()
        self.n_updates_ = 0
        self.n_skipped_ = 0

    def update(self, dq, dx, orientation_prev=None, orientation_now=None) -> np.ndarray:
        dq = as_float_array(dq, "dq", ndim=1)
        dx = as_float_array(dx, "dx", ndim=1)
        if dq.shape != (self.J0.shape[1],) or dx.shape != (self.J0.shape[0],):
            raise ValueError(
                f"dq and dx must have shapes ({self.J0.shape[1]},) and ({self.J0.shape[0]},)"
            )
        q2 = float(dq @ dq)
        # the same skip rule as OnlineJacobian: measured or predicted motion at the noise floor
        # (a tiny dq with a noisy dx would otherwise put noise / |dq| into J)
        predicted = float(np.linalg.norm(self.jacobian_ @ dq))
        if q2 <= 0 or np.linalg.norm(dx) <= self.noise_floor or predicted <= self.noise_floor:
            self.n_skipped_ += 1
            return self.jacobian_
        self.jacobian_ = self.jacobian_ + self.gain * np.outer(dx - self.jacobian_ @ dq, dq) / q2
        self.n_updates_ += 1
        return self.jacobian_

    def command(self, dx_desired, damping: float = 0.0, step_limit: float | None = None):
        return resolved_rate(self.jacobian_, dx_desired, damping=damping, step_limit=step_limit)


def finite_difference_jacobian(measure: Callable[[np.ndarray], object], q0, step) -> np.ndarray:
    """Initial Jacobian by moving one actuator at a time: J_i = (x(q0 + h_i e_i) - x(q0)) / h_i.

    Args:
        measure: q -> tip position (d,) (the robot or a simulation of it).
        q0: (m,) actuator values to start from.
        step: increment h, a scalar or (m,) per actuator (non-zero).
    """
    if not callable(measure):
        raise TypeError("measure must be callable: q -> tip position")
    q0 = as_float_array(q0, "q0", ndim=1)
    h = np.broadcast_to(as_float_array(step, "step"), q0.shape).astype(float)
    if np.any(h == 0):
        raise ValueError("step must be non-zero for every actuator")
    x0 = as_float_array(measure(q0.copy()), "measure(q0)", ndim=1)
    cols = []
    for i in range(q0.size):
        q = q0.copy()
        q[i] += h[i]
        xi = as_float_array(measure(q), f"measure(q0 + step e_{i})", ndim=1)
        cols.append((xi - x0) / h[i])
    return np.stack(cols, axis=1)
