"""Truth plant for the cable-driven experiments: a pseudo-rigid-body robot the estimators never see.

The constant-curvature model of
[`continuumkit.dynamics.cable_driven`][continuumkit.dynamics.cable_driven] is what the observer and
controller know. This plant is deliberately richer, so that their errors are real errors:

* **Backbone**: a chain of N rigid links joined by 2-DoF elastic joints (rotation exp([a, b, 0]^),
  no torsion) at s = (k + 1/2) h / N, with disks at s = (k + 1) h / N (the last is the tip). Joint
  stiffness N Kb and damping N D make the chain bend like the arc under a pure tip moment (N
  springs in series); a tip force bends it non-uniformly, unlike the model. Each disk carries an
  equal point mass, sized so that the uniform-bending generalised inertia equals M. Dynamics are
  Mq(phi) phi'' = generalised forces, with the configuration-dependent mass matrix (Jacobians by
  autodiff); velocity-product (Coriolis) terms are left out (below 1e-3 of the elastic forces at
  the speeds of these experiments).
* **Cables**: routed through holes at radius rho in every disk; a cable's length is the sum of
  its straight runs between holes (the arc law of the model only to first order). Tension
  Ks (l - q)_+ : a slack cable pushes nothing.
* **Motors**: inertia Phi, viscous b plus Coulomb friction that grows with the cable tension
  (capstan-like), smoothed over ``stiction_speed``: f = b q' + (c0 + mu T) tanh(q' / v_s).
* **Payload**: an optional tip mass under gravity (``gravity`` in the base frame; default the
  robot hangs down, gravity along +z). The backbone's own weight is not applied: on the real robot
  it is part of the identified stiffness and rest shape.
* **Sensors**: 14-bit absolute encoders on the pulleys (position quantised to pi d / 2^14 of
  cable), velocity by one-step backward difference at the control rate (150 Hz), an EM tracker at
  30 Hz with 0.7 mm RMS isotropic noise (per axis 0.7 / sqrt(3) mm), for evaluation only.

Integration is ROS2 (stiff-safe) with ``substeps`` steps per control period.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, partial

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.dynamics import CableRobotParameters, tip_angles_from_position
from continuumkit.geometry.kernels import so3_exp
from continuumkit.integrators import ros2_hold
from continuumkit.loop import Measurement

__all__ = [
    "CableRobotPlant",
    "CableRobotRig",
    "ClosedLoopRecord",
    "PlantRecord",
    "closed_loop",
    "step_pulls",
]

CONTROL_RATE = 150.0  # Hz
TRACKER_RATE = 30.0  # Hz
ENCODER_BITS = 14


@dataclass(frozen=True)
class PlantRecord:
    """An open-loop run of the plant, sampled at the control rate (T + 1 samples).

    Attributes:
        time: (T+1,) [s].
        tip_position: (T+1, 3) true tip [m].
        x: (T+1, 2) bending angles of the constant-curvature arc through the true tip.
        q: (T+1, n) true motor positions.
        q_measured: (T+1, n) encoder readings.
        q_dot_measured: (T+1, n) backward differences of the readings.
        pull: (T+1, n) the pull held from each sample on.
        tension: (T+1, n) true cable tensions.
        tracker_time: (K,) times of the EM tracker samples.
        tracker_position: (K, 3) EM tracker samples.
    """

    time: np.ndarray
    tip_position: np.ndarray
    x: np.ndarray
    q: np.ndarray
    q_measured: np.ndarray
    q_dot_measured: np.ndarray
    pull: np.ndarray
    tension: np.ndarray
    tracker_time: np.ndarray
    tracker_position: np.ndarray


class CableRobotPlant:
    """Pseudo-rigid-body cable-driven robot with friction, payload and sensor effects.

    Args:
        params: nominal [`CableRobotParameters`][continuumkit.dynamics.CableRobotParameters]; the
            plant is built from them, scaled by the mismatch factors below.
        n_links: rigid links N (>= 10).
        coulomb: Coulomb friction c0 of each motor [N].
        capstan: growth mu of the Coulomb friction with cable tension [N/N].
        stiction_speed: v_s of the tanh smoothing [m/s].
        stiffness_scale: true Kb relative to the nominal value.
        damping_scale: true D relative to the nominal value.
        payload_mass: tip mass [kg] (0: none); ``gravity`` [m/s^2] in the base frame.
        tracker_noise: RMS of the EM tracker's 3-D error [m].
        substeps: ROS2 steps per 1/150 s control period.
    """

    def __init__(
        self,
        params: CableRobotParameters | None = None,
        n_links: int = 10,
        coulomb: float = 0.15,
        capstan: float = 0.05,
        stiction_speed: float = 2e-4,
        stiffness_scale: float = 1.0,
        damping_scale: float = 1.0,
        payload_mass: float = 0.0,
        gravity=(0.0, 0.0, 9.81),
        tracker_noise: float = 0.7e-3,
        substeps: int = 4,
    ):
        self.params = CableRobotParameters() if params is None else params
        if not isinstance(self.params, CableRobotParameters):
            raise TypeError("params must be CableRobotParameters")
        self.n_links = as_int(n_links, "n_links", minimum=10)
        self.coulomb = as_scalar(coulomb, "coulomb", nonnegative=True)
        self.capstan = as_scalar(capstan, "capstan", nonnegative=True)
        self.stiction_speed = as_scalar(stiction_speed, "stiction_speed", positive=True)
        self.stiffness_scale = as_scalar(stiffness_scale, "stiffness_scale", positive=True)
        self.damping_scale = as_scalar(damping_scale, "damping_scale", nonnegative=True)
        self.payload_mass = as_scalar(payload_mass, "payload_mass", nonnegative=True)
        self.gravity = as_float_array(gravity, "gravity", trailing=(3,), ndim=1)
        self.tracker_noise = as_scalar(tracker_noise, "tracker_noise", nonnegative=True)
        self.substeps = as_int(substeps, "substeps", minimum=1)
        self.dt = 1.0 / CONTROL_RATE
        n = self.params.n_cables
        a = self.params.cable_angles
        self._holes = jnp.asarray(
            self.params.cable_radius * np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=-1)
        )
        N = self.n_links
        self._K = jnp.asarray(N * self.stiffness_scale * np.asarray(self.params.bending_stiffness))
        self._D = jnp.asarray(N * self.damping_scale * np.asarray(self.params.bending_damping))
        # equal disk masses with uniform-bending generalised inertia M
        J = jax.jacfwd(lambda x: self._disks(jnp.tile(x / N, (N, 1)))[0])(jnp.zeros(2))
        per_mass = float(jnp.sum(J[:, :, 1] ** 2))
        self.disk_mass = self.params.inertia / per_mass
        self.encoder_resolution = np.pi * self.params.pulley_diameter / 2**ENCODER_BITS

    @property
    def n_cables(self) -> int:
        return self.params.n_cables

    @property
    def state_size(self) -> int:
        return 4 * self.n_links + 2 * self.n_cables

    # -- geometry ------------------------------------------------------------------------------

    def _disks(self, phi):
        """Disk positions (N, 3) and rotations (N, 3, 3) for joint angles phi (N, 2)."""
        half = 0.5 * self.params.length / self.n_links
        ez = jnp.array([0.0, 0.0, 1.0])

        def body(carry, ab):
            p, R = carry
            R = R @ so3_exp(jnp.array([ab[0], ab[1], 0.0]))
            disk = p + R @ ez * half
            return (disk + R @ ez * half, R), (disk, R)

        _, (P, Rs) = jax.lax.scan(body, (ez * half, jnp.eye(3)), phi)
        return P, Rs

    def _cable_lengths(self, phi):
        P, Rs = self._disks(phi)
        holes = P[:, None, :] + jnp.einsum("kij,cj->kci", Rs, self._holes)  # (N, n, 3)
        holes = jnp.concatenate([self._holes[None], holes])
        return jnp.sum(jnp.linalg.norm(jnp.diff(holes, axis=0), axis=-1), axis=0)

    def _tip(self, phi):
        return self._disks(phi)[0][-1]

    # -- dynamics ------------------------------------------------------------------------------

    def _split(self, state):
        N, n = self.n_links, self.n_cables
        phi = state[: 2 * N].reshape(N, 2)
        return phi, state[2 * N : 4 * N], state[4 * N : 4 * N + n], state[4 * N + n :]

    def _tension(self, phi, q):
        return self.params.cable_stiffness * jnp.maximum(self._cable_lengths(phi) - q, 0.0)

    def _terms(self, state, pull):
        """State derivative and the W-method Jacobian of one state (see `step`)."""
        N, n = self.n_links, self.n_cables
        phi, phid, q, qd = self._split(state)
        flat = phi.reshape(-1)
        m, mp, Ks, Phi = (
            self.disk_mass,
            self.payload_mass,
            self.params.cable_stiffness,
            self.params.motor_inertia,
        )

        def geometry(f):
            return self._disks(f.reshape(N, 2))[0], self._cable_lengths(f.reshape(N, 2))

        _, lengths = geometry(flat)
        Jd, Jl = jax.jacfwd(geometry)(flat)  # (N, 3, 2N), (n, 2N)
        Mq = m * jnp.einsum("kia,kib->ab", Jd, Jd) + mp * Jd[-1].T @ Jd[-1]
        active = (lengths > q).astype(state.dtype)
        T = Ks * active * (lengths - q)
        K, D = jnp.tile(self._K, N), jnp.tile(self._D, N)
        Q = -K * flat - D * phid - Jl.T @ T + mp * Jd[-1].T @ jnp.asarray(self.gravity)
        Minv = jnp.linalg.inv(Mq)
        phidd = Minv @ Q
        c = self.coulomb + self.capstan * T
        th = jnp.tanh(qd / self.stiction_speed)
        qdd = (T - pull - self.params.motor_friction * qd - c * th) / Phi
        deriv = jnp.concatenate([phid, phidd, qd, qdd])
        # Jacobian of the stiff, linear-in-state part: joint springs and dampers, cable springs,
        # motor friction. Left out: the change of Mq, Jl and gravity's lever with configuration.
        Kc = Ks * Jl.T @ (active[:, None] * Jl)
        Z2, Zc = jnp.zeros((2 * N, 2 * N)), jnp.zeros((2 * N, n))
        rows = [
            jnp.hstack([Z2, jnp.eye(2 * N), Zc, Zc]),
            jnp.hstack(
                [
                    -Minv @ (jnp.diag(K) + Kc),
                    -Minv * D[None, :],
                    Minv @ Jl.T * (Ks * active)[None, :],
                    Zc,
                ]
            ),
            jnp.hstack([Zc.T, Zc.T, jnp.zeros((n, n)), jnp.eye(n)]),
            jnp.hstack(
                [
                    (Ks * active)[:, None] * Jl / Phi,
                    Zc.T,
                    -jnp.diag(Ks * active) / Phi,
                    -jnp.diag(self.params.motor_friction + c * (1 - th**2) / self.stiction_speed)
                    / Phi,
                ]
            ),
        ]
        return deriv, jnp.vstack(rows)

    def _derivative(self, state, pull):
        return self._terms(state, pull)[0]

    def step(self, state, pull):
        """One control period (1/150 s) under a held pull; traceable (use inside jit/scan).

        ROS2 as a W-method: the stage matrix uses the Jacobian of the stiff linear part (joint
        springs/dampers, cable springs, motor friction), so the step is stable for the chain's
        fast, heavily damped modes; velocity-product (Coriolis) terms are left out of the
        dynamics — at the speeds here they are below 1e-3 of the elastic forces.
        """
        return ros2_hold(
            lambda s: self._derivative(s, pull),
            state,
            self.dt,
            self.substeps,
            f_and_jac=lambda s: self._terms(s, pull),
        )

    def tip_position_of(self, state):
        """Tip position of a state, traceable."""
        phi = self._split(state)[0]
        return self._tip(phi)

    def encoder(self, q):
        """Quantised encoder reading of motor positions q (cable-length units), traceable."""
        r = self.encoder_resolution
        return jnp.round(q / r) * r

    def _tracker(self, tips, first: int, rng):
        """EM tracker readings of 150 Hz tips: every 5th sample from ``first``, with noise."""
        rng = np.random.default_rng(rng)
        idx = np.arange(first, tips.shape[0], round(CONTROL_RATE / TRACKER_RATE))
        noise = rng.normal(0.0, self.tracker_noise / np.sqrt(3), (idx.size, 3))
        return idx, tips[idx] + noise

    @cached_property
    def _straight_lengths(self) -> np.ndarray:
        """Cable lengths of the straight chain (once per plant: an eager scan compiles)."""
        return np.asarray(self._cable_lengths(jnp.zeros((self.n_links, 2))))

    def rest_state(self, pretension: float = 0.0) -> np.ndarray:
        """The straight rest state with every cable at the same tension [N] (>= 0).

        Equal tensions balance by symmetry, so the straight chain with motors at rest is an
        equilibrium; any other start is reached by simulating from here.
        """
        pretension = as_scalar(pretension, "pretension", nonnegative=True)
        N, n = self.n_links, self.n_cables
        q0 = self._straight_lengths - pretension / self.params.cable_stiffness
        return np.concatenate([np.zeros(4 * N), q0, np.zeros(n)])

    # -- open-loop runs ------------------------------------------------------------------------

    @cached_property
    def _rollout_jit(self):
        def run(state0, pulls):
            def body(s, u):
                s = self.step(s, u)
                return s, s

            _, states = jax.lax.scan(body, state0, pulls)
            states = jnp.concatenate([state0[None], states])
            tips = jax.vmap(self.tip_position_of)(states)
            N, n = self.n_links, self.n_cables
            q = states[:, 4 * N : 4 * N + n]
            tension = jax.vmap(lambda s: self._tension(*self._split(s)[::2]))(states)
            return tips, q, tension

        return jax.jit(run)

    def simulate(self, pull, initial_state=None, seed=0) -> PlantRecord:
        """Run open loop under pulls ``(T, n)`` held over each 1/150 s period.

        Starts straight with slack-free, tension-free cables unless ``initial_state`` is given.
        Sensor noise is drawn from ``seed`` (an int or ``numpy.random.Generator``).
        """
        pull = as_float_array(pull, "pull", trailing=(self.n_cables,), ndim=2)
        state0 = (
            self.rest_state()
            if initial_state is None
            else as_float_array(initial_state, "initial_state", trailing=(self.state_size,), ndim=1)
        )
        tips, q, tension = (
            np.asarray(a) for a in self._rollout_jit(jnp.asarray(state0), jnp.asarray(pull))
        )
        if not np.all(np.isfinite(tips)):
            raise FloatingPointError("the plant simulation diverged (non-finite state)")
        rng = np.random.default_rng(seed)
        q_meas = np.asarray(self.encoder(q))
        qd_meas = np.vstack([np.zeros((1, self.n_cables)), np.diff(q_meas, axis=0) / self.dt])
        t = self.dt * np.arange(q.shape[0])
        idx, tracker = self._tracker(tips, 0, rng)
        return PlantRecord(
            time=t,
            tip_position=tips,
            x=tip_angles_from_position(tips),
            q=q,
            q_measured=q_meas,
            q_dot_measured=qd_meas,
            pull=np.vstack([pull, pull[-1:]]),
            tension=tension,
            tracker_time=t[idx],
            tracker_position=tracker,
        )


@dataclass(frozen=True)
class ClosedLoopRecord:
    """A closed-loop run sampled at 150 Hz (T samples, each after the period's control update).

    Attributes:
        time: (T,) [s].
        tip_position: (T, 3) true tip.
        x: (T, 2) angles of the arc through the true tip.
        x_hat: (T, 2) observer estimate (zeros without an observer).
        x_cables: (T, 2) the bending angles the true cable lengths imply under the arc law,
            J# (l - h 1) (what a perfect observer would estimate; differs from x when the
            body is not an arc).
        x_target: (T, 2) the target.
        x_reference: (T, 2) the reference given to the quasi-static map (x** when
            compensated).
        pull: (T, n) commands.
        tracker_time: (K,) times of the tracker samples.
        tracker_position: (K, 3) tracker samples.
    """

    time: np.ndarray
    tip_position: np.ndarray
    x: np.ndarray
    x_hat: np.ndarray
    x_cables: np.ndarray
    x_target: np.ndarray
    x_reference: np.ndarray
    pull: np.ndarray
    tracker_time: np.ndarray
    tracker_position: np.ndarray


class CableRobotRig:
    """A `CableRobotPlant` as a [`Plant`][continuumkit.loop.Plant] at 150 Hz: the command
    is the pull (n,) [N] held over one period, the measurement what the motor drivers report,
    the quantised encoder positions ``q`` and their backward differences ``q_dot``.

    The truth of each measurement holds the ``tip`` (3,) and ``x_cables`` (2,), the angles the
    true cable lengths imply under the arc law. `initial` is the measurement at rest,
    before the first command.

    Args:
        plant: the truth plant.
        pretension: the equal cable tension of the rest state it starts from [N].
    """

    def __init__(self, plant: CableRobotPlant, pretension: float = 0.0):
        self.plant, self.rate = plant, CONTROL_RATE
        n, N = plant.n_cables, plant.n_links
        self.state = jnp.asarray(plant.rest_state(pretension))
        self._q = plant.encoder(self.state[4 * N : 4 * N + n])
        self._k = 0
        self.initial = Measurement(0.0, {"q": self._q, "q_dot": jnp.zeros(n)})

    def step(self, pull):
        self.state, q, qd, tip, x_cables = _rig_step(self.plant, self.state, self._q, pull)
        self._q = q
        self._k += 1
        return Measurement(
            self._k / self.rate, {"q": q, "q_dot": qd}, truth={"tip": tip, "x_cables": x_cables}
        )


@partial(jax.jit, static_argnums=0)
def _rig_step(plant, s, q_prev, pull):
    n, N = plant.n_cables, plant.n_links
    s = plant.step(s, pull)
    q = plant.encoder(s[4 * N : 4 * N + n])
    Jp = np.linalg.pinv(plant.params.cable_jacobian)
    lengths = plant._cable_lengths(s[: 2 * N].reshape(N, 2))
    x_cables = Jp @ (lengths - plant.params.length)
    return s, q, (q - q_prev) / plant.dt, plant.tip_position_of(s), x_cables


def closed_loop(
    plant: CableRobotPlant, controller, x_targets, observer=None, seed=0, pretension=None
):
    """Run a controller (and observer) against the plant at 150 Hz.

    Each period: read the encoders (quantised), difference them for q', advance the observer over
    the last period with the pull that was applied, compute the new pull, step the plant: the
    [`ControlLoop`][continuumkit.dynamics.ControlLoop] policy on a `CableRobotRig`, run by
    [`continuumkit.loop.run_loop`][continuumkit.loop.run_loop] (the same loop a real robot's adapter
    would run).

    Args:
        plant: the truth plant.
        controller: [`QuasiStaticController`][continuumkit.dynamics.QuasiStaticController] or
            [`ReferenceIntegralController`][continuumkit.dynamics.ReferenceIntegralController]
            (which needs ``observer``).
        x_targets: ``(T, 2)`` target configurations, one per period.
        observer: optional [`HighGainObserver`][continuumkit.dynamics.HighGainObserver].
        seed: tracker noise seed.
        pretension: initial equal cable tension [N] (default: the controller's pretension).
    """
    from continuumkit.dynamics import ControlLoop
    from continuumkit.loop import Recorder, run_loop

    x_targets = as_float_array(x_targets, "x_targets", trailing=(2,), ndim=2)
    n, dt = plant.n_cables, plant.dt
    pre = controller.pretension if pretension is None else pretension
    rig = CableRobotRig(plant, pre)
    policy = ControlLoop(controller, x_targets, rig.initial, jnp.full(n, pre), observer, dt=dt)
    recorder = Recorder(rig)
    run_loop(recorder, policy)
    truth = [m.truth for m in recorder.measurements]
    tips = np.stack([np.asarray(m["tip"]) for m in truth])
    x_cables = np.stack([np.asarray(m["x_cables"]) for m in truth])
    x_hat, x_ref, pulls = policy.x_hat, policy.x_reference, policy.pulls
    if not np.all(np.isfinite(tips)):
        raise FloatingPointError("the closed-loop simulation diverged (non-finite state)")
    t = dt * np.arange(1, x_targets.shape[0] + 1)
    # samples are taken after each period's step: the tracker's first reading is the 5th
    idx, tracker = plant._tracker(tips, round(CONTROL_RATE / TRACKER_RATE) - 1, seed)
    return ClosedLoopRecord(
        time=t,
        tip_position=tips,
        x=tip_angles_from_position(tips),
        x_hat=x_hat,
        x_cables=x_cables,
        x_target=x_targets,
        x_reference=x_ref,
        pull=pulls,
        tracker_time=t[idx],
        tracker_position=tracker,
    )


def step_pulls(
    magnitude: float = 6.0, hold: float = 4.0, rest: float = 4.0, rate: float = CONTROL_RATE
):
    """Pulls (T, 3): rest, then ``magnitude`` on each cable in turn for ``hold`` s, then rest."""
    k_rest, k_hold = round(rest * rate), round(hold * rate)
    pulls = np.zeros((2 * k_rest + 3 * k_hold, 3))
    for i in range(3):
        pulls[k_rest + i * k_hold : k_rest + (i + 1) * k_hold, i] = magnitude
    return pulls
