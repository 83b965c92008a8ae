"""Closed-loop control of a growing robot with online Jacobian corrections (dissertation ch. 2).

``growing-spiral``: the tip follows a spiral while the body grows, with true pose feedback
(tip position and 2-DoF tangent), the Jacobian initialised by one actuator increment at a time.
The corrected estimator (:class:`~continuumkit.control.OnlineJacobian`) is compared on the same
path with the uncorrected initial Jacobian and with Broyden's update. Errors (Fig. 2.4):
controller = target - estimated, localization = estimated - actual (zero with true feedback),
total = target - actual.

``growing-reach-free`` and ``growing-reach-channel``: the tip is driven along straight lines
between targets (free space: five targets; the branching channel: three targets along each
branch) with feedback from the permanent-magnet localizer (:mod:`continuumkit.localization`):
the readings of the 4 x 2 magnetometer array carry 30 nT noise, an Earth field that the
localizer estimates, and per-run sensor placement (0.5 mm) and gain (1 %) errors it does not
know; the actuators add pressure (50 Pa) and length (0.2 mm) noise. Each target is held for a
dwell and the three errors are taken at its end. The seed of a run draws its sensor errors and
noise; the three estimators see the same draws.
"""

from __future__ import annotations

import numpy as np

from continuumkit.control import (
    BroydenJacobian,
    OnlineJacobian,
    finite_difference_jacobian,
    resolved_rate,
)
from continuumkit.experiments.registry import Progress, register
from continuumkit.experiments.result import Result
from continuumkit.localization import (
    MagnetLocalizer,
    ring_magnet_moment,
    sensor_array,
    simulate_readings,
)
from continuumkit.loop import run_loop
from continuumkit.sim import Actuators, Box, GrowingRobotPlant, GrowingWorld, branching_channel

# actuator step limits per control sample: pressures [Pa] and length [m]
_STEP_LIMITS = np.array([1500.0, 1500.0, 1500.0, 0.004])
_BIAS_PRESSURE = 6e3  # common-mode pressure: bends nothing, leaves room to relieve a muscle


def _spiral(n: int, start_length: float, end_length: float, radius: float, turns: float):
    """Tip targets: a spiral around the growth axis whose radius grows with the deployed length."""
    s = np.linspace(0.0, 1.0, n + 1)
    phase = 2 * np.pi * turns * s
    r = radius * s  # starts on the axis, where the straight robot is
    h = start_length + (end_length - start_length) * s
    # a bent body's tip sits lower than h: roughly h - r^2 / (2 h) for a shallow arc
    z = h - 0.5 * r**2 / h
    return np.stack([r * np.cos(phase), r * np.sin(phase), z], axis=1)


def _limit(dq):
    scale = np.max(np.abs(dq) / _STEP_LIMITS)
    return dq / scale if scale > 1 else dq


def _run_path(world, estimator_kind, targets, q0):
    robot = world.robot
    q = q0.copy()

    def tip(u):
        return world.tip_pose(robot.clip_pressures(u[:3]), np.clip(u[3], 1e-3, robot.max_length))[
            :3, 3
        ]

    J0 = finite_difference_jacobian(tip, q, [500.0, 500.0, 500.0, 2e-3])
    T = world.tip_pose(q[:3], q[3])  # after the increments, which moved the world
    if estimator_kind == "corrected":
        est = OnlineJacobian(J0, orientation="tangent")
    elif estimator_kind == "broyden":
        est = BroydenJacobian(J0)
    else:
        est = None
    errors, sigmas, lengths, columns = [], [], [], []
    for k in range(1, len(targets)):
        J = J0 if est is None else est.jacobian_
        dq = _limit(resolved_rate(J, targets[k] - T[:3, 3]))
        q_new = q + dq
        q_new[:3] = robot.clip_pressures(q_new[:3])
        q_new[3] = np.clip(q_new[3], 0.05, robot.max_length)
        T_new = world.tip_pose(q_new[:3], q_new[3])
        if est is not None:
            est.update(q_new - q, T_new[:3, 3] - T[:3, 3], T[:3, 2], T_new[:3, 2])
        q, T = q_new, T_new
        errors.append(np.linalg.norm(targets[k] - T[:3, 3]))
        lengths.append(q[3])
        sigmas.append(getattr(est, "sigma_", np.nan))
        columns.append((T[:3, 3].copy(), J[:, :3].copy()))
    return np.array(errors), np.array(sigmas), np.array(lengths), columns


def _spiral_figures(targets, paths, sigmas, lengths, columns):
    from continuumkit import plotting as plt

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*(1e3 * targets.T), "k--", lw=1, label="reference")
    for name, path in paths.items():
        ax.plot(*(1e3 * path.T), lw=1.5, label=name)
    # Jacobian columns (pressure directions) of the corrected estimator along the path
    for i in range(0, len(columns), max(1, len(columns) // 12)):
        p, J = columns[i]
        for j, color in enumerate(("tab:red", "tab:green", "tab:blue")):
            d = J[:, j] / max(np.linalg.norm(J[:, j]), 1e-12) * 10.0  # 10 mm arrows
            ax.quiver(*(1e3 * p), *d, color=color, lw=0.8)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.legend(fontsize=8)
    ax.set_title("Spiral following (arrows: corrected Jacobian's pressure columns)")
    fig2, ax2 = plt.subplots(figsize=(5, 3.5))
    ax2.plot(1e3 * lengths, sigmas)
    ax2.set_xlabel("deployed length [mm]")
    ax2.set_ylabel("sigma")
    ax2.set_title("Jacobian magnitude correction vs length")
    return fig, fig2


@register("growing-spiral")
def spiral(quick: bool, seed: int, progress: Progress) -> Result:
    n = 600  # quick and full alike: the whole published spiral takes seconds
    world = GrowingWorld()  # free space: the published spiral is a simulation
    targets = _spiral(n, start_length=0.15, end_length=0.40, radius=0.05, turns=2.0)
    q0 = np.array([_BIAS_PRESSURE] * 3 + [0.15])
    rows, metrics, paths = [], {}, {}
    figure_data = None
    kinds = ("corrected", "uncorrected", "broyden")
    for i, kind in enumerate(kinds):
        progress(i, len(kinds), kind)
        world.reset()
        errors, sigmas, lengths, columns = _run_path(world, kind, targets, q0)
        path = np.array([c[0] for c in columns])
        paths[kind] = path
        if kind == "corrected":
            figure_data = (sigmas, lengths, columns)
        mean, sd = 1e3 * errors.mean(), 1e3 * errors.std()
        metrics[f"{kind}_total_error_mean_mm"] = mean
        rows.append(
            {
                "estimator": kind,
                "controller mean +- sd [mm]": f"{mean:.3f} +- {sd:.3f}",
                "localization [mm]": "0 (true feedback)",
                "total mean +- sd [mm]": f"{mean:.3f} +- {sd:.3f}",
                "max [mm]": 1e3 * errors.max(),
            }
        )
    progress(len(kinds), len(kinds), "done")
    metrics["total_error_mean_mm"] = metrics["corrected_total_error_mean_mm"]
    metrics["final_sigma"] = float(figure_data[0][-1])
    fig, fig2 = _spiral_figures(targets, paths, *figure_data)
    return Result(
        name="growing-spiral",
        metrics=metrics,
        published={"total_error_mean_mm": 0.45},
        sources={"total_error_mean_mm": "dissertation ch. 2, spiral simulation (0.45 mm mean)"},
        figures={"spiral": fig, "sigma_vs_length": fig2},
        tables={"errors": rows},
        notes=(
            f"{n} control samples; spiral of 50 mm final radius, 2 turns, while the body grows "
            "from 150 to 400 mm; true tip pose feedback (position + tangent); step limits "
            "1.5 kPa and 4 mm per sample; 6 kPa bias pressure. Free-space vine model with the "
            "assumed pressure-strain law (see kinematics/vine.py); deterministic (the seed "
            "does not enter). Observed: the corrected estimator tracks well early on and then "
            "oscillates as the body lengthens; its single magnitude sigma is shared by the "
            "pressure columns (gain ~ h^2) and the length column (gain ~ 1), so it settles "
            "between the two and under-estimates the pressure gains late in the run. "
            "Broyden's per-column update has no such constraint here (noise-free)."
        ),
        params={"n": n},
    )


# -- reaching with magnet feedback ----------------------------------------------------------

_EARTH_FIELD = np.array([20e-6, -40e-6, 15e-6])  # [T], a mid-latitude field in the world frame
_FD_STEPS = [500.0, 500.0, 500.0, 2e-3]  # actuator increments of the initial Jacobian
_NOISE_FLOOR = 0.5e-3  # [m], ~5 sd of the localizer's step-to-step noise: below it, skip
_ESTIMATORS = ("corrected", "uncorrected", "broyden")
_SPEED, _DWELL = 2e-3, 15  # reference speed [m per sample] and samples held at each target
_LOOP_RATE = 20.0  # Hz, the reaching loop (one localization per sample)


class _MagnetFeedback:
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
            background=_EARTH_FIELD,
            rng=self.rng,
        )
        readings = self.gains * B
        self.pose = self.localizer.solve(readings, self.pose)
        if self.log is not None:
            self.log.append((readings, T.copy(), self.pose))
        return self.pose.position, self.pose.direction


def _reach_policy(
    kind, waypoints, is_target, q0, speed, dwell, robot, world, rows, actual, est_path
):
    """The reaching controller as a loop policy: it yields actuator commands and receives the
    localizer's tip position and tangent; the truth in each measurement only fills the
    evaluation lists (rows per target, actual and estimated tip paths)."""
    q = q0.copy()
    # initial Jacobian: one actuator increment at a time, measured by the localizer
    h = np.asarray(_FD_STEPS, dtype=float)
    x0 = (yield q.copy())["tip"]
    cols = []
    for i in range(q.size):
        qi = q.copy()
        qi[i] += h[i]
        cols.append(((yield qi)["tip"] - x0) / h[i])
    J0 = np.stack(cols, axis=1)
    m = yield q
    T, x, t = m.truth["pose"], m["tip"], m["tangent"]
    if kind == "corrected":
        est = OnlineJacobian(J0, orientation="tangent", noise_floor=_NOISE_FLOOR)
    elif kind == "broyden":
        est = BroydenJacobian(J0, noise_floor=_NOISE_FLOOR)
    else:
        est = None
    actual.append(T[:3, 3].copy())
    est_path.append(x.copy())
    start = x.copy()
    for waypoint, target in zip(waypoints, is_target, strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(waypoint - start) / speed)))
        refs = [start + (waypoint - start) * (i + 1) / n for i in range(n)]
        refs += [waypoint] * (dwell if target else 0)
        for ref in refs:
            J = J0 if est is None else est.jacobian_
            dq = _limit(resolved_rate(J, ref - x))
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
            contact = world.max_penetration(*_split(achieved)) > 0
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


def _reach_run(
    world, kind, waypoints, is_target, q0, seed, speed, dwell, actuator_noise=True, log=None
):
    """One run through the waypoints; errors at the end of each target's dwell (``log``: a
    list that collects every localization, for recording the run).

    Returns per-target rows (controller, localization, total error [m], length [m], in
    contact), the actual and estimated tip paths and the final body points.
    """
    robot = world.robot
    rng = np.random.default_rng(seed)
    feedback = _MagnetFeedback(rng, log=log)
    noise = (50.0, 0.2e-3) if actuator_noise else (0.0, 0.0)
    actuators = Actuators(robot, pressure_noise=noise[0], length_noise=noise[1])
    world.reset()
    actuators.reset(q0)

    plant = GrowingRobotPlant(world, actuators, feedback, rng, rate=_LOOP_RATE)
    rows, actual, estimated = [], [], []
    policy = _reach_policy(
        kind, waypoints, is_target, q0, speed, dwell, robot, world, rows, actual, estimated
    )
    run_loop(plant, policy)
    _, body = world.shape(*_split(actuators.achieved_))
    return np.array(rows, dtype=float), np.array(actual), np.array(estimated), body


def _split(q):
    return q[:3], q[3]


def _error_stats(rows):
    """mean and sd [mm] of the controller, localization and total errors over target rows."""
    r = 1e3 * rows[:, :3]
    return r.mean(axis=0), r.std(axis=0)


def _reach_experiment(seed, progress, scenarios, q0, n_runs):
    """Run every estimator on every scenario (label, waypoints, is_target) and run seed."""
    world = GrowingWorld(walls=scenarios[0][3])
    results = {k: {} for k in _ESTIMATORS}
    total = len(_ESTIMATORS) * len(scenarios) * n_runs
    done = 0
    for label, waypoints, is_target, _ in scenarios:
        for kind in _ESTIMATORS:
            runs = []
            for r in range(n_runs):
                progress(done, total, f"{label} {kind} run {r + 1}")
                runs.append(
                    _reach_run(
                        world, kind, waypoints, is_target, q0, seed * 1000 + r, _SPEED, _DWELL
                    )
                )
                done += 1
            results[kind][label] = runs
    progress(total, total, "done")
    return results


def _error_columns(rows):
    """The three errors of Fig. 2.4 as "mean +- sd" table cells [mm]."""
    mean, sd = _error_stats(rows)
    names = ("controller [mm]", "localization [mm]", "total [mm]")
    return {n: f"{m:.2f} +- {d:.2f}" for n, m, d in zip(names, mean, sd, strict=True)}


def _summary_row(name, rows):
    return {
        "estimator": name,
        **_error_columns(rows),
        "max total [mm]": float(1e3 * rows[:, 2].max()),
        "targets in contact": f"{int(rows[:, 4].sum())}/{len(rows)}",
    }


def _reach_tables(results, labels):
    """Per-target rows of the corrected estimator (Table 2.1/2.2 style) and a summary."""
    per_target, summary, metrics = [], [], {}
    for label in labels:
        runs = results["corrected"][label]
        rows = np.stack([run[0] for run in runs])  # (runs, targets, 5)
        for j in range(rows.shape[1]):
            per_target.append(
                {
                    "scenario": label,
                    "target": j + 1,
                    **_error_columns(rows[:, j]),
                    "length [mm]": float(1e3 * rows[:, j, 3].mean()),
                    "in contact": f"{int(rows[:, j, 4].sum())}/{len(runs)}",
                }
            )
    for kind in _ESTIMATORS:
        rows = np.concatenate([run[0] for label in labels for run in results[kind][label]])
        mean, sd = _error_stats(rows)
        summary.append(_summary_row(kind, rows))
        metrics[f"{kind}_total_error_mean_mm"] = float(mean[2])
        metrics[f"{kind}_total_error_sd_mm"] = float(sd[2])
        if kind == "corrected":
            metrics["total_error_mean_mm"] = float(mean[2])
            metrics["total_error_sd_mm"] = float(sd[2])
            metrics["controller_error_mean_mm"] = float(mean[0])
            metrics["localization_error_mean_mm"] = float(mean[1])
            metrics["final_length_mm"] = float(
                1e3 * np.mean([run[0][-1, 3] for label in labels for run in results[kind][label]])
            )
    return per_target, summary, metrics


def _draw_walls(ax, walls, color="0.6"):
    """Wall sections in the plane y = 0 of a 3-D axis (x, y, z in mm)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    polys = []
    for wall in walls:
        if isinstance(wall, Box) and wall.center[1] != 0.0:
            continue  # floor and lid: left out so the body stays visible
        xz = 1e3 * wall.outline()
        polys.append(np.stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]], axis=1))
    ax.add_collection3d(Poly3DCollection(polys, facecolor=color, alpha=0.35, edgecolor="0.4"))


def _reach_figure(title, scenarios, results, walls=()):
    """One 3-D panel per estimator: actual tip paths of every run, targets, final body."""
    from continuumkit import plotting as plt

    colors = {"upper": "tab:red", "middle": "tab:blue", "lower": "tab:green", "free": "tab:blue"}
    # common limits from the corrected runs, so a diverging baseline does not rescale them
    ref = np.concatenate([run[1] for runs in results["corrected"].values() for run in runs])
    lo, hi = 1e3 * ref.min(axis=0) - 20.0, 1e3 * ref.max(axis=0) + 20.0
    fig = plt.figure(figsize=(15, 5.5))
    for k, kind in enumerate(_ESTIMATORS):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        if walls:
            _draw_walls(ax, walls)
        for label, waypoints, is_target, _ in scenarios:
            tg = 1e3 * np.array([w for w, t in zip(waypoints, is_target, strict=True) if t])
            ax.scatter(*tg.T, color="k", marker="x", s=30)
            for r, run in enumerate(results[kind][label]):
                path = np.clip(1e3 * run[1], lo, hi)  # a diverged run is drawn at the box edge
                ax.plot(*path.T, color=colors[label], lw=0.8 if r == 0 else 0.5, alpha=0.8)
            body = np.clip(1e3 * results[kind][label][0][3], lo, hi)
            ax.plot(*body.T, color=colors[label], lw=5, alpha=0.25)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(np.maximum(hi - lo, 0.15 * np.max(hi - lo)))  # to scale, y kept legible
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.set_title(f"{kind} (x: targets, thick: final body)", fontsize=9)
    fig.suptitle(title, fontsize=10)
    return fig


_FREE_TARGETS = np.array(
    [
        [0.04, 0.00, 0.29],
        [0.00, 0.05, 0.28],
        [-0.04, 0.02, 0.30],
        [-0.02, -0.04, 0.29],
        [0.03, -0.03, 0.30],
    ]
)


@register("growing-reach-free")
def reach_free(quick: bool, seed: int, progress: Progress) -> Result:
    n_runs = 2 if quick else 5
    q0 = np.array([_BIAS_PRESSURE] * 3 + [0.15])
    scenarios = [("free", list(_FREE_TARGETS), [True] * len(_FREE_TARGETS), [])]
    results = _reach_experiment(seed, progress, scenarios, q0, n_runs)
    per_target, summary, metrics = _reach_tables(results, ["free"])
    # ablation: the corrected estimator with exact actuators, on the same seeds
    world = GrowingWorld()
    rows = np.concatenate(
        [
            _reach_run(
                world, "corrected", *scenarios[0][1:3], q0, seed * 1000 + r, _SPEED, _DWELL, False
            )[0]
            for r in range(n_runs)
        ]
    )
    summary.append(_summary_row("corrected, exact actuators", rows))
    metrics["exact_actuators_total_error_mean_mm"] = float(1e3 * rows[:, 2].mean())
    fig = _reach_figure("Reaching five targets in free space (magnet feedback)", scenarios, results)
    return Result(
        name="growing-reach-free",
        metrics=metrics,
        published={
            "total_error_mean_mm": 3.22,
            "total_error_sd_mm": 1.31,
            "final_length_mm": 308.0,
        },
        sources={
            "total_error_mean_mm": "dissertation ch. 2, Table 2.1 (hardware, 5 runs)",
            "total_error_sd_mm": "dissertation ch. 2, Table 2.1 (hardware, 5 runs)",
            "final_length_mm": "dissertation ch. 2, deployed length ~308 mm",
        },
        figures={"paths": fig},
        tables={"targets (corrected)": per_target, "estimators": summary},
        notes=(
            f"{n_runs} runs (seeds {seed * 1000}..{seed * 1000 + n_runs - 1}), five targets joined "
            "by straight lines at 2 mm per sample, 15 samples of dwell per target, errors at the "
            "end of the dwell; start 150 mm straight at 6 kPa bias; initial Jacobian from one "
            "actuator increment at a time (500 Pa, 2 mm) measured by the localizer. Feedback: "
            "magnet localizer (LM, Earth field estimated) on readings with 30 nT noise, sensor "
            "placement errors 0.5 mm sd and gain errors 1 % sd that it does not know; actuator "
            "noise 50 Pa and 0.2 mm (white, per sample: ~2 mm of tip jitter at 300 mm, which the "
            "full-gain resolved-rate law passes on as the difference of two draws, so it sets "
            "the controller error; the row 'exact actuators' is the same runs without it). The "
            "published numbers are hardware; the localization error here comes only from the "
            "modelled error sources."
        ),
        params={"n_runs": n_runs},
    )


def reach_free_run(seed: int, n_targets: int = 5, log=None):
    """One run of ``growing-reach-free`` (the corrected estimator, with actuator noise) through
    its first ``n_targets`` targets; ``log`` collects every localization (readings, true pose,
    estimate) for :mod:`continuumkit.playback`. Returns the per-target rows (controller,
    localization, total error [m], length [m], in contact)."""
    q0 = np.array([_BIAS_PRESSURE] * 3 + [0.15])
    targets = list(_FREE_TARGETS[:n_targets])
    rows = _reach_run(
        GrowingWorld(),
        "corrected",
        targets,
        [True] * len(targets),
        q0,
        seed,
        _SPEED,
        _DWELL,
        log=log,
    )[0]
    return rows


#: the growing-robot experiments' world-frame Earth field [T]
EARTH_FIELD = _EARTH_FIELD


def _branch_waypoints(branch, trunk_length=0.15, angle=0.61, stations=(0.09, 0.16, 0.23)):
    """The trunk exit, then three targets along a branch's centreline [m]."""
    a = {"upper": angle, "middle": 0.0, "lower": -angle}[branch]
    d = np.array([np.sin(a), 0.0, np.cos(a)])
    split = np.array([0.0, 0.0, trunk_length])
    return [split] + [split + d * s for s in stations], [False] + [True] * len(stations)


@register("growing-reach-channel")
def reach_channel(quick: bool, seed: int, progress: Progress) -> Result:
    n_runs = 1 if quick else 5
    walls = branching_channel()
    q0 = np.array([_BIAS_PRESSURE] * 3 + [0.10])
    scenarios = []
    for branch in ("upper", "middle", "lower"):
        waypoints, is_target = _branch_waypoints(branch)
        scenarios.append((branch, waypoints, is_target, walls))
    results = _reach_experiment(seed, progress, scenarios, q0, n_runs)
    labels = ["upper", "middle", "lower"]
    per_target, summary, metrics = _reach_tables(results, labels)
    for branch in labels:
        rows = np.concatenate([run[0] for run in results["corrected"][branch]])
        metrics[f"{branch}_total_error_mean_mm"] = float(1e3 * rows[:, 2].mean())
    fig = _reach_figure(
        "Branching channel (35 mm wide, 20 mm body): paths to three targets per branch",
        scenarios,
        results,
        walls,
    )
    return Result(
        name="growing-reach-channel",
        metrics=metrics,
        published={
            "total_error_mean_mm": 4.56,
            "total_error_sd_mm": 1.56,
            "final_length_mm": 424.0,
        },
        sources={
            "total_error_mean_mm": "dissertation ch. 2, Table 2.2 (hardware, 5 runs per branch)",
            "total_error_sd_mm": "dissertation ch. 2, Table 2.2 (hardware, 5 runs per branch)",
            "final_length_mm": "dissertation ch. 2, deployed length ~424 mm",
        },
        figures={"channel": fig},
        tables={"targets (corrected)": per_target, "estimators": summary},
        notes=(
            f"{n_runs} run(s) per branch (seeds {seed * 1000}..{seed * 1000 + n_runs - 1}); "
            "channel: 150 mm trunk, three 250 mm branches at -35, 0, +35 deg, 35 mm square "
            "section (floor and lid), 20 mm body, so the tip has 7.5 mm of play each side; "
            "targets on each branch's centreline 90, 160 and 230 mm past the split, reached along "
            "the trunk axis and the branch centreline at 2 mm per sample with 15 samples of "
            "dwell; start 100 mm straight at 6 kPa bias. Feedback and noise as in "
            "growing-reach-free. A target reached with the tip held against a wall scores up to "
            "7.5 mm: the controller cannot push through a wall, and in contact the pressure "
            "columns of the Jacobian nearly vanish, which one scalar sigma cannot represent."
        ),
        params={"n_runs": n_runs},
    )
