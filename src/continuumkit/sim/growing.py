"""Ground-truth world for the growing robot: a discretised vine body in contact with rigid walls.

The controller never sees this model. The body of deployed length h is split into N segments of
constant curvature kappa_j (the vine model gives the *actuated* curvature kappa_act, the same
for every segment). Each control step the shape minimises

    E(kappa) = (h / N) sum_j |kappa_j - kappa_act|^2 + (mu / N) sum_points penetration(p)^2,

bending energy plus a penalty on how far the body (radius r) penetrates the walls, with L-BFGS
on a jitted JAX value-and-gradient, warm-started from the previous shape. In free space the
minimiser is kappa_j = kappa_act and the tip is the vine model's; against a wall the body bends
away and the tip is deflected, anywhere along its length.

Walls are oriented boxes (``Box``); a channel is a set of them. ``branching_channel()`` builds
the published three-outlet channel (35 mm wide, for a 20 mm body).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize

from continuumkit import geometry
from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.kinematics.vine import VineRobot

__all__ = ["Box", "GrowingWorld", "branching_channel"]


@dataclass(frozen=True)
class Box:
    """A rigid wall: a box with centre [m], half extents [m] and a rotation about y [rad]."""

    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    yaw: float = 0.0  # rotation about the world y axis (the channel lies in the x-z plane)

    def __post_init__(self):
        c = as_float_array(self.center, "center")
        e = as_float_array(self.half_extents, "half_extents")
        if c.shape != (3,) or e.shape != (3,):
            raise ValueError("center and half_extents must have three entries")
        if np.any(e <= 0):
            raise ValueError("half_extents must be > 0")
        object.__setattr__(self, "center", tuple(c))
        object.__setattr__(self, "half_extents", tuple(e))
        object.__setattr__(self, "yaw", as_scalar(self.yaw, "yaw"))

    def rotation(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def branching_channel(width=0.035, branch_length=0.2, trunk_length=0.15, angle=0.61):
    """Walls of a channel along +z that splits into upper (+x), middle and lower (-x) outlets.

    The trunk runs from z = 0 to ``trunk_length``; from there three straight branches of
    ``width`` leave at +angle, 0 and -angle [rad, default 35 deg] in the x-z plane. Walls are
    thick boxes on both sides
    of each branch plus the two dividers between branches; the channel is open in y.
    """
    width = as_scalar(width, "width", positive=True)
    t = 0.02  # wall half thickness
    tall = 0.1  # half extent along y (open channel)
    walls = []
    # trunk walls
    for side in (-1, 1):
        walls.append(
            Box((side * (width / 2 + t), 0.0, trunk_length / 2), (t, tall, trunk_length / 2))
        )
    # branch side walls: outer walls of the upper and lower branches
    for sign in (-1, 1):
        a = sign * angle
        d = np.array([np.sin(a), 0.0, np.cos(a)])  # branch direction in x-z
        nrm = np.array([np.cos(a), 0.0, -np.sin(a)])  # in-plane normal
        start = np.array([0.0, 0.0, trunk_length])
        mid = start + d * branch_length / 2 + sign * nrm * (width / 2 + t)
        walls.append(Box(tuple(mid), (t, tall, branch_length / 2), yaw=a))
    # dividers between the middle branch and the side branches: wedges approximated by a box
    # whose inner face runs along the middle branch's wall (x = +-width/2), from a little
    # downstream of the split
    for sign in (-1, 1):
        a = sign * angle / 2  # the divider leans half-way toward its side branch
        d = np.array([np.sin(a), 0.0, np.cos(a)])
        nrm = np.array([np.cos(a), 0.0, -np.sin(a)])
        start = np.array([sign * width / 2, 0.0, trunk_length + 0.05])
        length = branch_length - 0.05
        mid = start + d * length / 2 + sign * nrm * (t / 2)
        walls.append(Box(tuple(mid), (t / 2, tall, length / 2), yaw=a))
    return walls


@dataclass
class GrowingWorld:
    """The vine in a world of walls; ``tip_pose(pressures, length)`` is the measured tip.

    Args:
        robot: the vine model giving the actuated curvature.
        walls: list of :class:`Box` (empty: free space).
        n_segments: body discretisation N.
        penalty: mu of the penetration penalty; 1e8 leaves ~0.2 mm of penetration against a
            firmly pressed wall, 1e10 ~2 um (at a harder optimisation).
        points_per_segment: contact points checked per segment.
        ramp_steps: actuation increments of the first solve (no warm start yet).
    """

    robot: VineRobot = field(default_factory=VineRobot)
    walls: list = field(default_factory=list)
    n_segments: int = 40
    penalty: float = 1e8
    points_per_segment: int = 2
    ramp_steps: int = 10

    def __post_init__(self):
        self.n_segments = as_int(self.n_segments, "n_segments", minimum=2)
        self.penalty = as_scalar(self.penalty, "penalty", positive=True)
        self.points_per_segment = as_int(self.points_per_segment, "points_per_segment", minimum=1)
        self.ramp_steps = as_int(self.ramp_steps, "ramp_steps", minimum=1)
        for i, w in enumerate(self.walls):
            if not isinstance(w, Box):
                raise TypeError(f"walls[{i}] must be a Box, got {type(w).__name__}")
        if self.walls:
            self._centers = jnp.array([w.center for w in self.walls])
            self._half = jnp.array([w.half_extents for w in self.walls])
            self._rot = jnp.array([w.rotation() for w in self.walls])
        self._radius = self.robot.body_diameter / 2.0
        self._last = None
        self._solved = None  # (inputs, curvatures, points) of the last solve
        self._energy_jit = jax.jit(jax.value_and_grad(self._energy))
        self._points_jit = jax.jit(self._points)
        self._frames_jit = jax.jit(self._frames)

    # -- body shape ------------------------------------------------------------------------

    def _frames(self, kappa, length):
        """Poses at the segment ends (N + 1, 4, 4) for per-segment curvatures (N, 2)."""
        ds = length / self.n_segments
        z = jnp.zeros(self.n_segments)
        xi = ds * jnp.stack([z, z, jnp.ones_like(z), kappa[:, 0], kappa[:, 1], z], axis=-1)
        steps = geometry._se3_exp(xi)

        def body(g, step):
            g = g @ step
            return g, g

        _, gs = jax.lax.scan(body, jnp.eye(4), steps)
        return jnp.concatenate([jnp.eye(4)[None], gs], axis=0)

    def _points(self, kappa, length):
        """Contact points along the body (interior points of each segment and its end)."""
        frames = self._frames(kappa, length)
        ds = length / self.n_segments
        fracs = (jnp.arange(self.points_per_segment) + 1.0) / self.points_per_segment
        # point at arclength f ds inside segment j: g_j exp(f ds xi_j)
        z = jnp.zeros(self.n_segments)
        pts = []
        for f in fracs:
            xi = f * ds * jnp.stack([z, z, jnp.ones_like(z), kappa[:, 0], kappa[:, 1], z], axis=-1)
            local = geometry._se3_exp(xi)[:, :3, 3]
            pts.append(jnp.einsum("nij,nj->ni", frames[:-1, :3, :3], local) + frames[:-1, :3, 3])
        return jnp.concatenate(pts, axis=0)

    def _penetration(self, pts):
        """Depth by which each body point (radius r) is inside each wall, >= 0."""
        local = jnp.einsum("wji,pwj->pwi", self._rot, pts[:, None, :] - self._centers[None])
        q = jnp.abs(local) - (self._half[None] + self._radius)
        inside = jnp.max(q, axis=-1)  # < 0 inside the inflated box: depth to the nearest face
        return jnp.maximum(-inside, 0.0)

    def _energy(self, kappa_flat, kappa_act, length):
        kappa = kappa_flat.reshape(self.n_segments, 2)
        bending = (length / self.n_segments) * jnp.sum((kappa - kappa_act) ** 2)
        if not self.walls:
            return bending
        depth = self._penetration(self._points(kappa, length))
        return bending + self.penalty * jnp.sum(depth**2) / self.n_segments

    def _minimise(self, x0, kappa_act, h):
        def fun(x):
            v, g = self._energy_jit(jnp.asarray(x), jnp.asarray(kappa_act), h)
            return float(v), np.asarray(g)

        sol = minimize(fun, x0, jac=True, method="L-BFGS-B", options={"maxiter": 1000})
        return sol.x

    def shape(self, pressures, length):
        """Per-segment curvatures (N, 2) and body points at equilibrium.

        Warm-started from the previous call (control steps are small). Without a previous shape
        the actuation is ramped up from a straight body in ``ramp_steps`` increments, so the body
        meets the walls as it bends instead of starting deep inside them.
        """
        p = self.robot._pressures(pressures)
        h = float(self.robot._length(length))
        key = (tuple(p.ravel()), h)
        if self._solved is not None and self._solved[0] == key:
            return self._solved[1], self._solved[2]  # same inputs: the equilibrium is known
        kappa_act = self.robot.curvature(p)
        if not self.walls:
            kappa = np.tile(kappa_act, (self.n_segments, 1))
        elif self._last is not None:
            kappa = self._minimise(self._last, kappa_act, h).reshape(self.n_segments, 2)
        else:
            x = np.zeros(2 * self.n_segments)
            for f in np.linspace(0.0, 1.0, self.ramp_steps + 1)[1:]:
                x = self._minimise(x, f * kappa_act, h)
            kappa = x.reshape(self.n_segments, 2)
        self._last = kappa.ravel().copy()
        points = np.asarray(self._points_jit(jnp.asarray(kappa), h))
        self._solved = (key, kappa, points)
        return kappa, points

    def tip_pose(self, pressures, length) -> np.ndarray:
        """The true tip pose (4, 4) at equilibrium with the walls."""
        kappa, _ = self.shape(pressures, length)
        h = float(self.robot._length(length))
        return np.asarray(self._frames_jit(jnp.asarray(kappa), h)[-1])

    def max_penetration(self, pressures, length) -> float:
        """Deepest wall penetration of the equilibrium body [m] (0 in free space)."""
        if not self.walls:
            return 0.0
        _, pts = self.shape(pressures, length)
        return float(np.max(np.asarray(self._penetration(jnp.asarray(pts)))))

    def reset(self) -> None:
        """Forget the warm start."""
        self._last = None
        self._solved = None
