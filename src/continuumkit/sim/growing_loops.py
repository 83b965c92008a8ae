"""Closed loops of the growing robot in its simulated world (dissertation ch. 2), shared by the
experiments ``growing-spiral`` and ``growing-reach-*`` and by the recordings of
[`continuumkit.playback`][continuumkit.playback]: actuator step limits, the path-following loop with
true pose feedback, and the reaching loop as a [`run_loop`][continuumkit.loop.run_loop] policy with
the permanent-magnet localizer's feedback (sensor errors it does not know, an Earth field it
estimates); `reach_free_run` is one run of the free-space reaching protocol."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from continuumkit.control import (
    BroydenJacobian,
    OnlineJacobian,
    finite_difference_jacobian,
    resolved_rate,
)
from continuumkit.localization import (
    MagnetLocalizer,
    ring_magnet_moment,
    sensor_array,
    simulate_readings,
)
from continuumkit.loop import run_loop
from continuumkit.sim import Actuators, GrowingRobotPlant, GrowingWorld

# actuator step limits per control sample: pressures [Pa] and length [m]
STEP_LIMITS = np.array([1500.0, 1500.0, 1500.0, 0.004])
BIAS_PRESSURE = 6e3  # common-mode pressure: bends nothing, leaves room to relieve a muscle

EARTH_FIELD = np.array([20e-6, -40e-6, 15e-6])  # [T], a mid-latitude field in the world frame
FD_STEPS = [500.0, 500.0, 500.0, 2e-3]  # actuator increments of the initial Jacobian
NOISE_FLOOR = 0.5e-3  # [m], ~5 sd of the localizer's step-to-step noise: below it, skip
ESTIMATORS = ("corrected", "uncorrected", "broyden")
_SPEED, _DWELL = 2e-3, 15  # reference speed [m per sample] and samples held at each target
LOOP_RATE = 20.0  # Hz, the reaching loop (one localization per sample)


def limit_step(dq):
    scale = np.max(np.abs(dq) / STEP_LIMITS)
    return dq / scale if scale > 1 else dq


def jacobian_estimator(kind: str, J0, noise_floor: float):
    """The Jacobian estimator of a run: ``"corrected"`` (rotation + magnitude corrections,
    tangent orientation), ``"broyden"``, or None (``"fixed"``: J0 kept)."""
    if kind == "corrected":
        return OnlineJacobian(J0, orientation="tangent", noise_floor=noise_floor)
    if kind == "broyden":
        return BroydenJacobian(J0, noise_floor=noise_floor)
    return None


def run_path(world, estimator_kind, targets, q0, noise=None, rng=None, noise_floor=1e-6):
    """Follow ``targets`` with pose feedback; errors are against the true tip.

    Args:
        noise: ``None`` (true feedback) or ``(position_sd [m], tangent_sd [rad])``: the loop
            and the estimator see the tip position and tangent with that Gaussian noise per
            axis (the tangent renormalised), drawn from ``rng``.
        noise_floor: the estimators skip samples whose motion is below this [m].
    """
    robot = world.robot
    q = q0.copy()
    if noise is not None and rng is None:
        raise ValueError("rng is required with noise")

    def tip(u):
        return world.tip_pose(robot.clip_pressures(u[:3]), np.clip(u[3], 1e-3, robot.max_length))[
            :3, 3
        ]

    def measure(T):
        if noise is None:
            return T[:3, 3], T[:3, 2]
        p = T[:3, 3] + rng.normal(scale=noise[0], size=3)
        t = T[:3, 2] + rng.normal(scale=noise[1], size=3)
        return p, t / np.linalg.norm(t)

    J0 = finite_difference_jacobian(tip, q, [500.0, 500.0, 500.0, 2e-3])
    T = world.tip_pose(q[:3], q[3])  # after the increments, which moved the world
    x, t = measure(T)
    est = jacobian_estimator(estimator_kind, J0, noise_floor)
    errors, sigmas, lengths, columns = [], [], [], []
    for k in range(1, len(targets)):
        J = J0 if est is None else est.jacobian_
        dq = limit_step(resolved_rate(J, targets[k] - x))
        q_new = q + dq
        q_new[:3] = robot.clip_pressures(q_new[:3])
        q_new[3] = np.clip(q_new[3], 0.05, robot.max_length)
        T_new = world.tip_pose(q_new[:3], q_new[3])
        x_new, t_new = measure(T_new)
        if est is not None:
            est.update(q_new - q, x_new - x, t, t_new)
        q, T, x, t = q_new, T_new, x_new, t_new
        errors.append(np.linalg.norm(targets[k] - T[:3, 3]))
        lengths.append(q[3])
        sigmas.append(getattr(est, "sigma_", np.nan))
        columns.append((T[:3, 3].copy(), J[:, :3].copy()))
    return np.array(errors), np.array(sigmas), np.array(lengths), columns


class MagnetFeedback:
    """The tip estimate from the magnet localizer, with sensor errors it does not know.

    The magnet's centre is the tip and its axis the tip tangent (the ring sits in the tip cap).
    """

    def __init__(self, rng, sensor_error=0.5e-3, gain_error=0.01, noise=30e-9, log=None):
        self.nominal = sensor_array()
        self.true_sensors = self.nominal + rng.normal(scale=sensor_error, size=self.nominal.shape)
        self.gains = 1.0 + rng.normal(scale=gain_error, size=self.nominal.shape)
        self.noise = noise
        self.moment = ring_magnet_moment()
        self.localizer = MagnetLocalizer(self.nominal, self.moment, estimate_background=True)
        self.rng = rng
        self.pose = None
        self.log = log  # a list: (readings the localizer saw, true pose, its estimate) appended

    def __call__(self, T):
        B = simulate_readings(
            T[:3, 3],
            T[:3, 2],
            self.moment,
            self.true_sensors,
            noise=self.noise,
            background=EARTH_FIELD,
            rng=self.rng,
        )
        readings = self.gains * B
        self.pose = self.localizer.solve(readings, self.pose)
        if self.log is not None:
            self.log.append((readings, T.copy(), self.pose))
        return self.pose.position, self.pose.direction


def reach_policy(
    kind, waypoints, is_target, q0, speed, dwell, robot, world, rows, actual, est_path
):
    """The reaching controller as a loop policy: it yields actuator commands and receives the
    localizer's tip position and tangent; the truth in each measurement only fills the
    evaluation lists (rows per target, actual and estimated tip paths)."""
    q = q0.copy()
    # initial Jacobian: one actuator increment at a time, measured by the localizer
    h = np.asarray(FD_STEPS, dtype=float)
    x0 = (yield q.copy())["tip"]
    cols = []
    for i in range(q.size):
        qi = q.copy()
        qi[i] += h[i]
        cols.append(((yield qi)["tip"] - x0) / h[i])
    J0 = np.stack(cols, axis=1)
    m = yield q
    T, x, t = m.truth["pose"], m["tip"], m["tangent"]
    est = jacobian_estimator(kind, J0, NOISE_FLOOR)
    actual.append(T[:3, 3].copy())
    est_path.append(x.copy())
    start = x.copy()
    for waypoint, target in zip(waypoints, is_target, strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(waypoint - start) / speed)))
        refs = [start + (waypoint - start) * (i + 1) / n for i in range(n)]
        refs += [waypoint] * (dwell if target else 0)
        for ref in refs:
            J = J0 if est is None else est.jacobian_
            dq = limit_step(resolved_rate(J, ref - x))
            q_new = q + dq
            q_new[:3] = robot.clip_pressures(q_new[:3])
            q_new[3] = np.clip(q_new[3], 0.05, robot.max_length)
            m = yield q_new
            T_new, x_new, t_new = m.truth["pose"], m["tip"], m["tangent"]
            if est is not None:
                est.update(q_new - q, x_new - x, t, t_new)
            q, T, x, t = q_new, T_new, x_new, t_new
            actual.append(T[:3, 3].copy())
            est_path.append(x.copy())
        if target:
            achieved = m.truth["q"]
            contact = world.max_penetration(*split_actuation(achieved)) > 0
            rows.append(
                (
                    np.linalg.norm(waypoint - x),
                    np.linalg.norm(x - T[:3, 3]),
                    np.linalg.norm(waypoint - T[:3, 3]),
                    achieved[3],
                    contact,
                )
            )
        start = waypoint


#: columns of a reach run's per-target rows
CONTROLLER, LOCALIZATION, TOTAL, LENGTH, IN_CONTACT = range(5)


class ReachRun(NamedTuple):
    """One run of `reach_run`."""

    rows: np.ndarray  # (targets, 5): controller, localization, total error [m], length [m],
    # in contact (columns CONTROLLER .. IN_CONTACT)
    actual: np.ndarray  # (steps, 3) the true tip path [m]
    estimated: np.ndarray  # (steps, 3) the localized tip path [m]
    body: np.ndarray  # (points, 3) the final body [m]


def reach_run(
    world, kind, waypoints, is_target, q0, seed, speed, dwell, actuator_noise=True, log=None
):
    """One run through the waypoints; errors at the end of each target's dwell (``log``: a
    list that collects every localization, for recording the run).

    Returns a `ReachRun`: per-target rows (controller, localization, total error [m],
    length [m], in contact), the actual and estimated tip paths and the final body points.
    """
    robot = world.robot
    rng = np.random.default_rng(seed)
    feedback = MagnetFeedback(rng, log=log)
    noise = (50.0, 0.2e-3) if actuator_noise else (0.0, 0.0)
    actuators = Actuators(robot, pressure_noise=noise[0], length_noise=noise[1])
    world.reset()
    actuators.reset(q0)

    plant = GrowingRobotPlant(world, actuators, feedback, rng, rate=LOOP_RATE)
    rows, actual, estimated = [], [], []
    policy = reach_policy(
        kind, waypoints, is_target, q0, speed, dwell, robot, world, rows, actual, estimated
    )
    run_loop(plant, policy)
    _, body = world.shape(*split_actuation(actuators.achieved_))
    return ReachRun(np.array(rows, dtype=float), np.array(actual), np.array(estimated), body)


def split_actuation(q):
    return q[:3], q[3]


#: the free-space reaching protocol (``growing-reach-free``): five targets [m], the reference
#: speed [m per sample] and the samples held at each target
FREE_TARGETS = np.array(
    [
        [0.04, 0.00, 0.29],
        [0.00, 0.05, 0.28],
        [-0.04, 0.02, 0.30],
        [-0.02, -0.04, 0.29],
        [0.03, -0.03, 0.30],
    ]
)
SPEED, DWELL = 2e-3, 15


def reach_free_run(seed: int, n_targets: int = 5, log=None):
    """One run of ``growing-reach-free`` (the corrected estimator, with actuator noise) through
    its first ``n_targets`` targets; ``log`` collects every localization (readings, true pose,
    estimate) for [`continuumkit.playback`][continuumkit.playback]. Returns the per-target rows
    (controller, localization, total error [m], length [m], in contact)."""
    q0 = np.array([BIAS_PRESSURE] * 3 + [0.15])
    targets = list(FREE_TARGETS[:n_targets])
    run = reach_run(
        GrowingWorld(), "corrected", targets, [True] * len(targets), q0, seed, SPEED, DWELL, log=log
    )
    return run.rows
