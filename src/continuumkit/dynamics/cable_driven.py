r"""Constant-curvature dynamic model of a single cable-driven section (dissertation chapter 4).

Configuration $x = (\theta_x, \theta_y)$ [rad], the bending *angles* $h (k_x, k_y)$ of a
constant-curvature arc of fixed length $h$; $q$ [m] are the motor positions in cable-length
units (pulley radius times encoder angle). Cable $i$ at $\theta_i = 2 \pi i / n$ and radius
$\rho$ has length $l(x) = h \mathbf{1} + J x$, $J_i = \rho [\sin\theta_i, -\cos\theta_i]$
(Eqs. 4.4-4.6, the law of
[`ConstantCurvatureSegment`][continuumkit.kinematics.constant_curvature.ConstantCurvatureSegment] in
angle coordinates). The equations of motion are those of an elastic-joint arm (Eq. 4.13):

$$
\begin{aligned}
M \ddot x + D \dot x + K_b (x - x_{eq}) &= J^T K_s (q - l(x)) + \tau_{ext}(x) \\
\Phi \ddot q + K_s (q - l(x)) &= u - f_m(q, \dot q, u), \qquad u = -\mathrm{pull}.
\end{aligned}
$$

The source writes $u$ for the motor force with a pulling cable at $u < 0$; this API takes
``pull`` [N] (>= 0 pulls) and uses u = -pull inside. The cable tension is $K_s (l - q)$.
$\tau_{ext} = J_{tip}(x)^T F$ is the generalised force of a tip force $F$ (a payload): a plant
has it, the model an estimator uses does not.

At rest ($\dot x = \dot q = 0$ and $f_m(q, 0, u) = 0$) the model reduces to the kineto-static
law $K_b (x - x_{eq}) = J^T u = -J^T \mathrm{pull}$, whatever the cable stiffness.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from functools import cached_property
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.dynamics.friction import ViscousFriction
from continuumkit.integrators import ros2_hold
from continuumkit.kinematics.constant_curvature import arc_tip_pose
from continuumkit.savefile import read_npz, write_npz

#: version of the ``.npz`` written by `CableRobotParameters.save`
FORMAT_VERSION = 1

__all__ = [
    "CableDrivenModel",
    "CableRobotParameters",
    "SimulationResult",
    "cable_jacobian_matrix",
    "simulate_states",
    "state_derivative",
    "tip_angles_from_position",
]


@dataclass(frozen=True)
class CableRobotParameters:
    """Parameters of the constant-curvature cable-driven model, SI units.

    Defaults are the identified values of Table 4.1, converted once here (original unit in the
    comment). Stiffness, damping and inertia are in angle coordinates (per radian of bending).

    Attributes:
        cable_radius: rho [m] (4.2 mm).
        length: backbone length h [m] (295 mm).
        cable_stiffness: Ks of each cable [N/m] (3.98 N/mm).
        bending_stiffness: Kb = diag(kx, ky) [N m/rad] (35.87, 38.16 N mm/rad).
        bending_damping: D = diag(dx, dy) [kg m^2/s = N m s/rad] (781, 857 kg mm^2/s).
        inertia: M (times I) [kg m^2] (76.33 kg mm^2).
        motor_inertia: Phi (times I) [kg] in cable-length units (0.0175 kg).
        motor_friction: viscous b [kg/s] (48 kg/s).
        pulley_diameter: [m] (11 mm), used for encoder quantisation.
        rest_angles: x_eq [rad], the unloaded configuration.
        n_cables: number of equally spaced cables (3).
    """

    cable_radius: float = 4.2e-3  # 4.2 mm
    length: float = 0.295  # 295 mm
    cable_stiffness: float = 3980.0  # 3.98 N/mm
    bending_stiffness: tuple[float, float] = (35.87e-3, 38.16e-3)  # N mm/rad
    bending_damping: tuple[float, float] = (781e-6, 857e-6)  # kg mm^2/s
    inertia: float = 76.33e-6  # kg mm^2
    motor_inertia: float = 0.0175  # kg
    motor_friction: float = 48.0  # kg/s
    pulley_diameter: float = 11e-3  # 11 mm
    rest_angles: tuple[float, float] = (0.0, 0.0)
    n_cables: int = 3

    def __post_init__(self):
        for name in (
            "cable_radius",
            "length",
            "cable_stiffness",
            "inertia",
            "motor_inertia",
            "pulley_diameter",
        ):
            object.__setattr__(self, name, as_scalar(getattr(self, name), name, positive=True))
        object.__setattr__(
            self,
            "motor_friction",
            as_scalar(self.motor_friction, "motor_friction", nonnegative=True),
        )
        for name, positive in (("bending_stiffness", True), ("bending_damping", False)):
            v = as_float_array(getattr(self, name), name)
            if v.shape != (2,):
                raise ValueError(f"{name} must have 2 entries (x and y), got shape {v.shape}")
            if positive and not np.all(v > 0):
                raise ValueError(f"{name} must be > 0, got {v.tolist()}")
            if not np.all(v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v.tolist()}")
            object.__setattr__(self, name, tuple(float(a) for a in v))
        v = as_float_array(self.rest_angles, "rest_angles")
        if v.shape != (2,):
            raise ValueError(f"rest_angles must have 2 entries, got shape {v.shape}")
        object.__setattr__(self, "rest_angles", tuple(float(a) for a in v))
        object.__setattr__(self, "n_cables", as_int(self.n_cables, "n_cables", minimum=3))

    def replace(self, **changes) -> CableRobotParameters:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def save(self, path) -> Path:
        """Write the parameters (e.g. identified ones) to one ``.npz`` with a format version."""
        arrays = {k: np.asarray(v) for k, v in self.to_dict().items()}
        return write_npz(path, "cable-parameters", FORMAT_VERSION, **arrays)

    @classmethod
    def load(cls, path) -> CableRobotParameters:
        """Read parameters written by `save` (exact round trip), each one validated.

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a readable parameter file, another version, or a missing or
                out-of-range parameter; the message starts with the path and names it.
        """
        with read_npz(path) as f:
            f.header("cable-parameters", FORMAT_VERSION)
            kw = {}
            for fld in fields(cls):
                v = f.array(fld.name, dtype="int" if fld.name == "n_cables" else "float")
                kw[fld.name] = tuple(v.tolist()) if v.ndim else v.item()
            try:
                return cls(**kw)
            except (TypeError, ValueError) as exc:
                raise f.fail(str(exc)) from None

    @property
    def cable_angles(self) -> np.ndarray:
        return 2.0 * np.pi * np.arange(self.n_cables) / self.n_cables

    @property
    def cable_jacobian(self) -> np.ndarray:
        """J, dl/dx = rho [sin theta_i, -cos theta_i], shape (n, 2)."""
        a = self.cable_angles
        return self.cable_radius * np.stack([np.sin(a), -np.cos(a)], axis=-1)

    def arrays(self) -> dict[str, jax.Array]:
        """The parameters as JAX arrays, the pytree the traced equations take."""
        return {
            "rho": jnp.asarray(self.cable_radius),
            "h": jnp.asarray(self.length),
            "Ks": jnp.asarray(self.cable_stiffness),
            "Kb": jnp.asarray(self.bending_stiffness),
            "D": jnp.asarray(self.bending_damping),
            "M": jnp.asarray(self.inertia),
            "Phi": jnp.asarray(self.motor_inertia),
            "b": jnp.asarray(self.motor_friction),
            "x_eq": jnp.asarray(self.rest_angles),
        }


@dataclass(frozen=True)
class SimulationResult:
    """A simulated run sampled at the control instants.

    Attributes: time (T,), x (T, 2) bending angles, x_dot (T, 2), q (T, n) motor positions,
    q_dot (T, n), pull (T, n) the input held over [t_k, t_k+1), tip_position (T, 3) [m].
    """

    time: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    pull: np.ndarray
    tip_position: np.ndarray


def cable_jacobian_matrix(p, n):
    """dl/dx = rho [sin theta_i, -cos theta_i] (n, 2) for parameter arrays p (traceable)."""
    a = 2.0 * jnp.pi * jnp.arange(n) / n
    return p["rho"] * jnp.stack([jnp.sin(a), -jnp.cos(a)], axis=-1)


def _tip_position(x, h):
    return arc_tip_pose(x / h, h)[:3, 3]


def state_derivative(p, n, friction, state, pull, tip_force):
    """Right-hand side of Eq. (4.13) for state [x, x', q, q'] (2 + 2 + n + n)."""
    x, xd = state[:2], state[2:4]
    q, qd = state[4 : 4 + n], state[4 + n :]
    J = cable_jacobian_matrix(p, n)
    l = p["h"] + J @ x
    stretch_force = p["Ks"] * (q - l)  # = -tension
    tau = J.T @ stretch_force - p["D"] * xd - p["Kb"] * (x - p["x_eq"])
    if tip_force is not None:  # static: no load costs nothing to compile
        tau = tau + jax.jacfwd(_tip_position)(x, p["h"]).T @ tip_force
    xdd = tau / p["M"]
    qdd = (-pull - friction(q, qd, pull) - stretch_force) / p["Phi"]
    return jnp.concatenate([xd, xdd, qd, qdd])


def tip_angles_from_position(tip_position) -> np.ndarray:
    """Bending angles (theta_x, theta_y) of the constant-curvature arc through a tip position.

    Inverse of the arc's tip map: the bending angle theta = 2 atan2(|p_xy|, p_z), the bending
    plane the direction of p_xy, and the rotation axis perpendicular to it in the base xy plane.
    Independent of the length. ``(..., 3) -> (..., 2)``.
    """
    p = as_float_array(tip_position, "tip_position", trailing=(3,))
    r = np.hypot(p[..., 0], p[..., 1])
    theta = 2.0 * np.arctan2(r, p[..., 2])
    safe = np.where(r > 0, r, 1.0)
    # rotating about +x moves the tip to -y, about +y to +x
    return np.stack([-theta * p[..., 1] / safe, theta * p[..., 0] / safe], axis=-1)


class CableDrivenModel:
    """The constant-curvature dynamic model of Eq. (4.13) and its kineto-static counterpart.

    Args:
        params: `CableRobotParameters` (Table 4.1 by default).
        friction: motor friction f_m(q, q', pull); default viscous b q' with the parameters' b.

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> model = ck.dynamics.CableDrivenModel()
        >>> model.kineto_static([6.0, 0.0, 0.0]).round(4)          # 6 N on cable 0
        array([0.    , 0.6604])
        >>> run = model.simulate(np.tile([6.0, 0.0, 0.0], (300, 1)), dt=1 / 150)
        >>> run.x[-1].round(4) + 0.0                # settled after 2 s (+ 0.0: no -0.)
        array([0.    , 0.6604])
    """

    def __init__(self, params: CableRobotParameters | None = None, friction=None):
        if params is None:
            params = CableRobotParameters()
        if not isinstance(params, CableRobotParameters):
            raise TypeError(f"params must be CableRobotParameters, got {type(params).__name__}")
        self.params = params
        self.friction = ViscousFriction(params.motor_friction) if friction is None else friction
        if not callable(self.friction):
            raise TypeError("friction must be callable as friction(q, q_dot, pull)")

    @property
    def n_cables(self) -> int:
        return self.params.n_cables

    @property
    def state_size(self) -> int:
        return 4 + 2 * self.n_cables

    @property
    def cable_jacobian(self) -> np.ndarray:
        return self.params.cable_jacobian

    # -- kinematics and statics -------------------------------------------------------------

    def cable_lengths(self, x) -> np.ndarray:
        """l(x) = h 1 + J x, ``(..., 2) -> (..., n)``.

        Raises:
            ValueError: where the bending angles would give a cable of zero or negative length
                (|x| rho >= h: beyond the physical range of the section).
        """
        x = as_float_array(x, "x", trailing=(2,))
        lengths = self.params.length + x @ self.cable_jacobian.T
        if np.any(lengths <= 0):
            limit = self.params.length / self.params.cable_radius
            raise ValueError(
                "x gives non-positive cable length(s): the bending angle |x| must stay below "
                f"h / rho = {limit:.6g} rad"
            )
        return lengths

    def tip_pose(self, x) -> np.ndarray:
        """Tip pose of the arc with bending angles x, ``(..., 2) -> (..., 4, 4)``."""
        x = as_float_array(x, "x", trailing=(2,))
        poses = np.asarray(self._tip_pose_jit(x.reshape(-1, 2)))
        return poses.reshape((*x.shape[:-1], 4, 4))

    def tip_position(self, x) -> np.ndarray:
        return self.tip_pose(x)[..., :3, 3]

    def kineto_static(self, pull) -> np.ndarray:
        """Kineto-static configuration Kb (x - x_eq) = -J^T pull, (..., n) -> (..., 2).

        Pulls are >= 0: a cable cannot push (a ValueError otherwise).
        """
        pull = _check_pull(as_float_array(pull, "pull", trailing=(self.n_cables,)))
        Kb = np.asarray(self.params.bending_stiffness)
        return np.asarray(self.params.rest_angles) - (pull @ self.cable_jacobian) / Kb

    def equilibrium(self, pull=None) -> np.ndarray:
        """The rest state [x, 0, q, 0] under a constant pull (zero friction at rest)."""
        pull = np.zeros(self.n_cables) if pull is None else pull
        pull = as_float_array(pull, "pull", trailing=(self.n_cables,), ndim=1)
        x = self.kineto_static(pull)
        q = self.cable_lengths(x) - pull / self.params.cable_stiffness
        return np.concatenate([x, np.zeros(2), q, np.zeros(self.n_cables)])

    # -- dynamics ------------------------------------------------------------------------------

    def derivative(self, state, pull, tip_force=None) -> np.ndarray:
        """d/dt of the state [x, x', q, q'] (Eq. 4.13)."""
        state, pull, F = self._check(state, pull, tip_force)
        F = None if F is None else jnp.asarray(F)
        return np.asarray(self._derivative_jit(jnp.asarray(state), jnp.asarray(pull), F))

    def simulate(
        self, pull, dt: float, initial_state=None, tip_force=None, substeps: int = 8
    ) -> SimulationResult:
        """Simulate with the pull held constant over each step of ``dt`` (zero-order hold).

        Args:
            pull: ``(T, n)`` pulls [N] (>= 0: cables only pull), one per sample period, T >= 1.
            dt: sample (control) period [s]; ``substeps`` ROS2 steps integrate each period
                (8 at 150 Hz is a 1.2 kHz integrator).
            initial_state: [x, x', q, q'] (default: the rest state under the first pull).
            tip_force: constant tip force in the base frame [N] (payload), default none.

        Returns:
            `SimulationResult` with T + 1 samples, the first the initial state.
        """
        dt = as_scalar(dt, "dt", positive=True)
        substeps = as_int(substeps, "substeps", minimum=1)
        pull = _check_pull(as_float_array(pull, "pull", trailing=(self.n_cables,), ndim=2))
        if pull.shape[0] == 0:
            raise ValueError("pull must have at least one sample, got shape (0, n)")
        state0 = self.equilibrium(pull[0]) if initial_state is None else initial_state
        state0, _, F = self._check(state0, pull[0], tip_force)
        F = None if F is None else jnp.asarray(F)
        states = np.asarray(
            self._simulate_jit(jnp.asarray(state0), jnp.asarray(pull), F, dt, substeps)
        )
        if not np.all(np.isfinite(states)):
            raise FloatingPointError("the simulation diverged (non-finite state); reduce dt")
        return self._result(states, pull, dt)

    def linearize(self, pull=None):
        """Linearise Eq. (4.13) about the rest state under a constant pull (default zero).

        Returns a ``control.StateSpace`` with states [x, x', q, q'] (x in rad), inputs the
        pulls [N] and outputs [x, q]. With viscous friction the model is linear and this is exact.
        """
        import control

        pull = np.zeros(self.n_cables) if pull is None else pull
        s0 = self.equilibrium(pull)
        pull = as_float_array(pull, "pull", trailing=(self.n_cables,), ndim=1)
        A, B = (np.asarray(m) for m in self._jacobians_jit(jnp.asarray(s0), jnp.asarray(pull)))
        n = self.n_cables
        C = np.zeros((2 + n, self.state_size))
        C[:2, :2] = np.eye(2)
        C[2:, 4 : 4 + n] = np.eye(n)
        return control.StateSpace(A, B, C, np.zeros((2 + n, n)))

    def backbone_modes(self) -> tuple[np.ndarray, np.ndarray]:
        """Natural frequency [rad/s] and damping ratio of the backbone alone (M, D, Kb) per axis."""
        Kb = np.asarray(self.params.bending_stiffness)
        D = np.asarray(self.params.bending_damping)
        wn = np.sqrt(Kb / self.params.inertia)
        return wn, D / (2.0 * np.sqrt(Kb * self.params.inertia))

    # -- internals -------------------------------------------------------------------------------

    def _f(self, state, pull, tip_force, p=None):
        p = self.params.arrays() if p is None else p
        return state_derivative(p, self.n_cables, self.friction, state, pull, tip_force)

    @cached_property
    def _tip_pose_jit(self):
        h = self.params.length
        return jax.jit(jax.vmap(lambda x: arc_tip_pose(x / h, h)))

    @cached_property
    def _derivative_jit(self):
        return jax.jit(lambda s, u, F: self._f(s, u, F))

    @cached_property
    def _jacobians_jit(self):
        # one program (op by op, forward-mode autodiff compiled ~80 small programs, ~7 s cold)
        return jax.jit(jax.jacfwd(lambda s, u: self._f(s, u, None), argnums=(0, 1)))

    @cached_property
    def _simulate_jit(self):
        return jax.jit(
            lambda s0, pulls, F, dt, sub: simulate_states(self._f, s0, pulls, F, dt, sub),
            static_argnums=(4,),
        )

    def _check(self, state, pull, tip_force):
        state = as_float_array(state, "initial_state", trailing=(self.state_size,), ndim=1)
        pull = _check_pull(as_float_array(pull, "pull", trailing=(self.n_cables,), ndim=1))
        F = (
            None
            if tip_force is None
            else as_float_array(tip_force, "tip_force", trailing=(3,), ndim=1)
        )
        return state, pull, F

    def _result(self, states, pull, dt):
        n = self.n_cables
        x = states[:, :2]
        return SimulationResult(
            time=dt * np.arange(states.shape[0]),
            x=x,
            x_dot=states[:, 2:4],
            q=states[:, 4 : 4 + n],
            q_dot=states[:, 4 + n :],
            pull=np.vstack([pull, pull[-1:]]),
            tip_position=self.tip_position(x),
        )


def _check_pull(pull: np.ndarray) -> np.ndarray:
    if np.any(pull < 0):
        raise ValueError(
            f"pull must be >= 0 (cables only pull, a push is not physical), got {pull.min():.6g}"
        )
    return pull


def simulate_states(f, state0, pulls, tip_force, dt, substeps):
    """States at the control instants of y' = f(y, pull, F) under held pulls (T+1, n)."""

    def body(s, u):
        s = ros2_hold(lambda y: f(y, u, tip_force), s, dt, substeps)
        return s, s

    _, states = jax.lax.scan(body, state0, pulls)
    return jnp.concatenate([state0[None], states])
