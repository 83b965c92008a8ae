"""Ground-truth world for the growing robot: a discretised vine body in contact with rigid walls.

The controller never sees this model. The body of deployed length h is split into N segments of
constant curvature kappa_j (the vine model gives the *actuated* curvature kappa_act, the same
for every segment). Each control step the shape minimises

    E(kappa) = (h / N) sum_j |kappa_j - kappa_act|^2 + (mu / N) sum_points penetration(p)^2,

bending energy plus a penalty on how far the body (radius r) penetrates the walls, with L-BFGS
on a jitted JAX value-and-gradient, warm-started from the previous shape. In free space the
minimiser is kappa_j = kappa_act and the tip is the vine model's; against a wall the body bends
away and the tip is deflected, anywhere along its length.

Walls are convex solids, each the intersection of half-spaces n . p <= b: oriented boxes
(``Box``) and vertical prisms over a convex polygon in the x-z plane (``Prism``, e.g. the wedge
between two branches). A body point of radius r penetrates a wall by
max(0, -max_i (n_i . p - b_i - r)) (exact for a face, conservative at edges and corners). A
channel is a list of walls; ``branching_channel()`` builds the published three-outlet channel
(35 mm wide, for a 20 mm body).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit import geometry
from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.kinematics.vine import VineRobot
from continuumkit.loop import Measurement
from continuumkit.optim import minimize_lbfgsb

__all__ = [
    "Actuators",
    "Box",
    "GrowingRobotPlant",
    "GrowingWorld",
    "Prism",
    "branching_channel",
]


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

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """Outward normals (6, 3) and offsets (6,): the box is {p : n_i . p <= b_i}."""
        R, c, e = self.rotation(), np.asarray(self.center), np.asarray(self.half_extents)
        normals = np.concatenate([R.T, -R.T])  # rows +-R e_i
        return normals, normals @ c + np.concatenate([e, e])

    def outline(self) -> np.ndarray:
        """Corners (4, 2) of the wall's section in the x-z plane, for figures."""
        R, c, e = self.rotation(), np.asarray(self.center), np.asarray(self.half_extents)
        corners = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]]) * e
        return (c + corners @ R.T)[:, [0, 2]]


@dataclass(frozen=True)
class Prism:
    """A rigid wall: a vertical prism (along y) over a convex polygon in the x-z plane.

    Args:
        vertices: (k, 2) polygon corners (x, z) [m], k >= 3, in either winding order.
        half_height: half extent along y [m], centred on y = 0.
    """

    vertices: tuple
    half_height: float = 0.1

    def __post_init__(self):
        v = as_float_array(self.vertices, "vertices", trailing=(2,), ndim=2)
        if v.shape[0] < 3:
            raise ValueError("vertices must have at least three corners")
        edges = np.roll(v, -1, axis=0) - v
        cross = (
            edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
            - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
        )
        if not (np.all(cross > 0) or np.all(cross < 0)):
            raise ValueError("vertices must form a strictly convex polygon")
        object.__setattr__(self, "vertices", tuple(map(tuple, v)))
        object.__setattr__(
            self, "half_height", as_scalar(self.half_height, "half_height", positive=True)
        )

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """Outward normals (k + 2, 3) and offsets: the prism is {p : n_i . p <= b_i}."""
        v = np.asarray(self.vertices)
        edges = np.roll(v, -1, axis=0) - v
        n2 = np.stack([edges[:, 1], -edges[:, 0]], axis=1)  # edge normals in (x, z)
        n2 /= np.linalg.norm(n2, axis=1, keepdims=True)
        b = np.sum(n2 * v, axis=1)
        if np.any(n2 @ v.mean(axis=0) > b):  # clockwise winding: flip to point outward
            n2, b = -n2, -b
        normals = np.zeros((len(v) + 2, 3))
        normals[: len(v), 0], normals[: len(v), 2] = n2[:, 0], n2[:, 1]
        normals[-2:, 1] = (1.0, -1.0)
        return normals, np.concatenate([b, [self.half_height, self.half_height]])

    def outline(self) -> np.ndarray:
        """Corners (k, 2) of the section in the x-z plane, for figures."""
        return np.asarray(self.vertices)


def _wall(face_start, direction, length, outward, half_thickness=0.01, half_height=0.1) -> Box:
    """A wall whose inner face runs from ``face_start`` along ``direction`` (unit, x-z plane)
    for ``length``; the wall lies on the ``outward`` side of the face (unit, x-z plane)."""
    face_start, direction, outward = (
        np.asarray(v, dtype=float) for v in (face_start, direction, outward)
    )
    center = face_start + direction * length / 2 + outward * half_thickness
    yaw = float(np.arctan2(direction[0], direction[2]))  # local z -> direction
    return Box(tuple(center), (half_thickness, half_height, length / 2), yaw=yaw)


def branching_channel(width=0.035, trunk_length=0.15, branch_length=0.25, angle=0.61, height=0.035):
    """Walls of a channel along +z that splits into upper (+x), middle and lower (-x) outlets.

    The trunk runs from z = 0 to ``trunk_length`` (the split point S on the axis); from S three
    straight branches, each ``width`` wide, leave at +angle, 0 and -angle [rad, default 35 deg]
    in the x-z plane and run ``branch_length`` from S. The walls are 20 mm thick boxes: the two
    trunk walls, the outer walls of the side branches (from where they meet the trunk walls),
    and the two wedge-shaped dividers, each built from the middle branch's wall and the side
    branch's inner wall, both starting at the wedge tip where the two faces meet. The channel
    is open in y (it is a slot: the body moves freely out of the x-z plane).
    """
    width = as_scalar(width, "width", positive=True)
    trunk_length = as_scalar(trunk_length, "trunk_length", positive=True)
    branch_length = as_scalar(branch_length, "branch_length", positive=True)
    angle = as_scalar(angle, "angle", positive=True)
    if not angle < np.pi / 2:
        raise ValueError("angle must be below pi/2")
    w = width / 2
    S = np.array([0.0, 0.0, trunk_length])
    z_axis = np.array([0.0, 0.0, 1.0])
    # the side branches' inner faces meet the middle branch's faces at arclength s_tip from S
    s_tip = w * (1 + np.cos(angle)) / np.sin(angle)
    # the side branches' outer faces meet the trunk walls at arclength s_out
    s_out = w * (1 - np.cos(angle)) / np.sin(angle)
    if s_tip >= branch_length:
        raise ValueError("branch_length is too short for the dividers at this width and angle")
    t = 0.01  # wall half thickness
    if height is None:
        half_height = 0.1
    else:
        half_height = as_scalar(height, "height", positive=True) / 2 + 2 * t
    walls = []
    for side in (-1.0, 1.0):
        x_out = np.array([side, 0.0, 0.0])
        walls.append(_wall(x_out * w, z_axis, trunk_length, x_out, t, half_height))  # trunk
        a = side * angle
        d = np.array([np.sin(a), 0.0, np.cos(a)])  # branch direction
        n = side * np.array([np.cos(a), 0.0, -np.sin(a)])  # away from the middle branch
        outer_start = S + n * w + d * s_out
        walls.append(_wall(outer_start, d, branch_length - s_out, n, t, half_height))
        # the divider: a wedge from its tip, between the middle branch's face (x = side w)
        # and the side branch's inner face, closed where the branches end
        tip = S + d * s_tip - n * w
        middle_end = np.array([side * w, 0.0, trunk_length + branch_length])
        side_end = S + d * branch_length - n * w
        corners = tuple(tuple(p[[0, 2]]) for p in (tip, middle_end, side_end))
        walls.append(Prism(corners, half_height))
    if height is not None:
        # floor and lid over the whole footprint
        reach_x = branch_length * np.sin(angle) + w + 2 * t
        length = trunk_length + branch_length
        for side in (-1.0, 1.0):
            center = (0.0, side * (height / 2 + t), length / 2)
            walls.append(Box(center, (reach_x, t, length / 2)))
    return walls


@dataclass
class GrowingWorld:
    """The vine in a world of walls; ``tip_pose(pressures, length)`` is the measured tip.

    Args:
        robot: the vine model giving the actuated curvature.
        walls: list of `Box` and `Prism` (empty: free space).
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
            if not isinstance(w, (Box, Prism)):
                raise TypeError(f"walls[{i}] must be a Box or a Prism, got {type(w).__name__}")
        if self.walls:
            planes = [w.halfspaces() for w in self.walls]
            k = max(len(b) for _, b in planes)
            # pad every wall to k planes by repeating its first one (the max is unchanged)
            pad = [
                (np.vstack([n] + [n[:1]] * (k - len(b))), np.r_[b, [b[0]] * (k - len(b))])
                for n, b in planes
            ]
            self._normals = jnp.array([n for n, _ in pad])
            self._offsets = jnp.array([b for _, b in pad])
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
        steps = geometry.kernels.se3_exp(xi)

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
            local = geometry.kernels.se3_exp(xi)[:, :3, 3]
            pts.append(jnp.einsum("nij,nj->ni", frames[:-1, :3, :3], local) + frames[:-1, :3, 3])
        return jnp.concatenate(pts, axis=0)

    def _penetration(self, pts):
        """Depth by which each body point (radius r) is inside each wall, >= 0."""
        q = jnp.einsum("wki,pi->pwk", self._normals, pts) - self._offsets[None] - self._radius
        inside = jnp.max(q, axis=-1)  # < 0 inside the inflated wall: depth to the nearest face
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

        return minimize_lbfgsb(fun, x0, max_iter=1000).x

    def shape(self, pressures, length):
        """Per-segment curvatures (N, 2) and body points at equilibrium.

        Warm-started from the previous call (control steps are small). Without a previous shape
        the actuation is ramped up from a straight body in ``ramp_steps`` increments, so the body
        meets the walls as it bends instead of starting deep inside them.
        """
        p = self.robot.check_pressures(pressures)
        h = float(self.robot.check_length(length))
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
        h = float(self.robot.check_length(length))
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


@dataclass
class Actuators:
    """What the robot achieves for a command: pressure lag and actuator noise.

    Pressures follow the command with a first-order lag of ``time_constant`` [s] over a
    control sample of ``sample_time`` [s] (p <- p + (1 - exp(-dt / tau)) (p_cmd - p); 0: no lag);
    the achieved pressures carry Gaussian noise of ``pressure_noise`` [Pa] and the spool's
    length of ``length_noise`` [m] (regulator ripple, spool backlash). The result is clipped to
    the robot's range; ``achieved_`` keeps the last result.

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> act = ck.sim.Actuators(time_constant=0.1, sample_time=0.1)
        >>> act.reset([0.0, 0.0, 0.0, 0.2])
        >>> float(act([1000.0, 0.0, 0.0, 0.2], rng=0)[0].round(1))   # 1 - exp(-1) of the step
        632.1
    """

    robot: VineRobot = field(default_factory=VineRobot)
    time_constant: float = 0.0
    sample_time: float = 0.1
    pressure_noise: float = 0.0
    length_noise: float = 0.0

    def __post_init__(self):
        self.time_constant = as_scalar(self.time_constant, "time_constant", nonnegative=True)
        self.sample_time = as_scalar(self.sample_time, "sample_time", positive=True)
        self.pressure_noise = as_scalar(self.pressure_noise, "pressure_noise", nonnegative=True)
        self.length_noise = as_scalar(self.length_noise, "length_noise", nonnegative=True)
        self._pressures = None

    def reset(self, q) -> None:
        """Start from actuator values q = (p1, p2, p3, length), reached (no lag pending)."""
        q = as_float_array(q, "q", ndim=1)
        if q.shape != (4,):
            raise ValueError(f"q must have shape (4,), got {q.shape}")
        self._pressures = q[:3].copy()

    def __call__(self, command, rng=None) -> np.ndarray:
        """Achieved (p1, p2, p3, length) for a command of the same shape."""
        cmd = as_float_array(command, "command", ndim=1)
        if cmd.shape != (4,):
            raise ValueError(f"command must have shape (4,), got {cmd.shape}")
        if self._pressures is None:
            self.reset(cmd)
        if self.time_constant > 0:
            gain = 1.0 - np.exp(-self.sample_time / self.time_constant)
            self._pressures = self._pressures + gain * (cmd[:3] - self._pressures)
        else:
            self._pressures = cmd[:3].copy()
        rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
        p = self._pressures + rng.normal(scale=self.pressure_noise, size=3)
        h = cmd[3] + rng.normal(scale=self.length_noise)
        p = self.robot.clip_pressures(p)
        self.achieved_ = np.append(p, np.clip(h, 1e-3, self.robot.max_length))
        return self.achieved_.copy()


class GrowingRobotPlant:
    """A growing robot in its world as a [`Plant`][continuumkit.loop.Plant].

    ``step(command)`` drives the actuators (with their noise and limits), lets the world settle
    the body, and measures the tip with ``sensor`` (true tip pose (4, 4) -> (position, unit
    tangent), e.g. a magnet localizer on simulated readings).

    Args:
        world: the `GrowingWorld`.
        actuators: its `Actuators` (reset by the caller).
        sensor: the tip sensor.
        rng: the actuators' noise source.
        rate: the loop rate [Hz].

    The measurement holds ``tip`` and ``tangent``; its ``truth`` the true tip ``pose`` and the
    achieved actuator values ``q`` (for evaluation only).
    """

    def __init__(self, world, actuators, sensor, rng, rate: float = 20.0):
        self.world, self.actuators, self.sensor, self.rng = world, actuators, sensor, rng
        self.rate = float(rate)
        self._k = 0

    def step(self, command):
        q = self.actuators(command, self.rng)
        T = self.world.tip_pose(q[:3], q[3])
        x, t = self.sensor(T)
        self._k += 1
        return Measurement(
            t=self._k / self.rate, values={"tip": x, "tangent": t}, truth={"pose": T, "q": q.copy()}
        )
