"""A tip-everting ("vine") growing robot steered by three pneumatic artificial muscles.

The body of deployed length h (paid out by a spool) carries three fabric pneumatic artificial
muscles along its whole length at angles theta_i = 0, 120, 240 deg and distance d from the body
axis. Pressure p_i gives the free contraction strain e_i = c p_i (linear pressure-contraction
law). The body is inextensible, so the curvature that best matches the three strains is


    kappa d (cos phi, sin phi) = (2/3) sum_i e_i (cos theta_i, sin theta_i),

a bend of magnitude kappa toward the direction phi, linear in the pressures. In the
constant-curvature convention of
[`continuumkit.kinematics.constant_curvature`][continuumkit.kinematics.constant_curvature] a bend
toward (cos phi, sin phi) is the curvature vector (kx, ky) = kappa (-sin phi, cos phi), and the tip
pose is the arc exp(xi^ h). Inputs are the three pressures and the length, so the tip-position
Jacobian is 3 x 4: the matrix the online Jacobian controller approximates.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit import geometry
from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.kinematics.constant_curvature import arc_tip_pose

__all__ = ["VineRobot"]

_ANGLES = np.deg2rad([0.0, 120.0, 240.0])


@dataclass(frozen=True)
class VineRobot:
    """Growing robot model (SI units).

    Args:
        max_length: longest deployable body [m] (published robot: 0.445 m).
        body_diameter: [m] (published: 20 mm).
        muscle_offset: distance d of the muscles from the body axis [m] (10 mm).
        max_pressure: highest muscle pressure [Pa]. Assumed 20 kPa (no value in the source).
        strain_per_pascal: c of e = c p [1/Pa]. Assumed 1.25e-5 (25 % free contraction at
            20 kPa, typical of fabric PAMs; no value in the source).

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> vine = ck.kinematics.VineRobot()
        >>> vine.tip_pose([0.0, 0.0, 0.0], 0.3)[:3, 3]
        array([0. , 0. , 0.3])
        >>> vine.jacobian([5e3, 0.0, 0.0], 0.3).shape   # d tip / d (p1, p2, p3, length)
        (3, 4)
    """

    max_length: float = 0.445
    body_diameter: float = 0.020
    muscle_offset: float = 0.010
    max_pressure: float = 20e3
    strain_per_pascal: float = 1.25e-5

    def __post_init__(self):
        for name in (
            "max_length",
            "body_diameter",
            "muscle_offset",
            "max_pressure",
            "strain_per_pascal",
        ):
            object.__setattr__(self, name, as_scalar(getattr(self, name), name, positive=True))

    @property
    def muscle_angles(self) -> np.ndarray:
        """theta_i of the three muscles [rad]."""
        return _ANGLES.copy()

    # -- checks -----------------------------------------------------------------------------

    def check_pressures(self, pressures) -> np.ndarray:
        """pressures (..., 3) as float64, or a ValueError outside [0, max_pressure]."""
        p = as_float_array(pressures, "pressures", trailing=(3,))
        if np.any(p < 0) or np.any(p > self.max_pressure):
            raise ValueError(f"pressures must be in [0, max_pressure = {self.max_pressure:g}] Pa")
        return p

    def check_length(self, length) -> np.ndarray:
        """length as float64, or a ValueError outside (0, max_length]."""
        h = as_float_array(length, "length")
        if np.any(h <= 0) or np.any(h > self.max_length):
            raise ValueError(f"length must be in (0, max_length = {self.max_length:g}] m")
        return h

    def clip_pressures(self, pressures) -> np.ndarray:
        """Pressures saturated to the actuators' range [0, max_pressure]."""
        p = as_float_array(pressures, "pressures", trailing=(3,))
        return np.clip(p, 0.0, self.max_pressure)

    # -- model ------------------------------------------------------------------------------

    def _curvature(self, p):
        e = self.strain_per_pascal * p
        vx = (2.0 / 3.0) * jnp.sum(e * np.cos(_ANGLES), axis=-1) / self.muscle_offset
        vy = (2.0 / 3.0) * jnp.sum(e * np.sin(_ANGLES), axis=-1) / self.muscle_offset
        # bend of kappa toward (cos phi, sin phi)  <=>  (kx, ky) = kappa (-sin phi, cos phi)
        return jnp.stack([-vy, vx], axis=-1)

    def _tip(self, p, h):
        return arc_tip_pose(self._curvature(p), h)

    def curvature(self, pressures) -> np.ndarray:
        """Curvature vector (kx, ky) [1/m] for pressures (..., 3)."""
        return np.asarray(self._curvature(jnp.asarray(self.check_pressures(pressures))))

    def tip_pose(self, pressures, length) -> np.ndarray:
        """Tip pose (..., 4, 4) for pressures (..., 3) [Pa] and deployed length (...) [m]."""
        p, h = self.check_pressures(pressures), self.check_length(length)
        return np.asarray(self._tip_jit(p, h))

    def jacobian(self, pressures, length) -> np.ndarray:
        """d tip position / d (p1, p2, p3, length), (3, 4), by forward-mode autodiff."""
        p, h = self.check_pressures(pressures), self.check_length(length)
        if p.shape != (3,) or h.shape != ():
            raise ValueError("jacobian takes one configuration: pressures (3,), length scalar")
        return np.asarray(self._jacobian_jit(np.append(p, h)))

    def backbone(self, pressures, length, n_points: int = 50) -> np.ndarray:
        """Body centerline (n_points, 3) from the base to the tip."""
        p, h = self.check_pressures(pressures), self.check_length(length)
        if p.shape != (3,) or h.shape != ():
            raise ValueError("backbone takes one configuration: pressures (3,), length scalar")
        n_points = as_int(n_points, "n_points", minimum=2)
        k = self.curvature(p)
        s = np.linspace(0.0, float(h), n_points)
        xi = s[:, None] * np.array([0.0, 0.0, 1.0, k[0], k[1], 0.0])
        return geometry.se3_exp(xi)[:, :3, 3]

    @cached_property
    def _tip_jit(self):
        return jax.jit(self._tip)

    @cached_property
    def _jacobian_jit(self):
        return jax.jit(jax.jacfwd(lambda u: self._tip(u[:3], u[3])[:3, 3]))
