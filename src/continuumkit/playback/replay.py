"""Run an estimator over a recording and report its errors (the usual report).

``replay(path, config)`` reads the topics the configuration names (see
`continuumkit.playback.config`), aligns them to the estimator's input stamps (linear
interpolation, no extrapolation), runs the estimator in recording order as a live loop would (warm
starts included), and returns a [`Result`][continuumkit.result.Result] with the error
statistics against the ``[truth]`` topic when one is named, the estimator's rate, and figures.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from continuumkit.io import align, nearest_indices, read_topics
from continuumkit.playback.config import load_config

__all__ = ["ctr_error_metrics", "error_metrics", "replay", "run_observer", "segment_frames"]


def error_metrics(errors, prefix: str) -> dict[str, float]:
    """median, mean, 95th percentile and max of position errors [m], in mm."""
    e = 1e3 * np.asarray(errors)
    return {
        f"{prefix}_error_median_mm": float(np.median(e)),
        f"{prefix}_error_mean_mm": float(np.mean(e)),
        f"{prefix}_error_p95_mm": float(np.percentile(e, 95)),
        f"{prefix}_error_max_mm": float(np.max(e)),
        "n_samples": float(e.size),
    }


def run_observer(
    model, q, q_dot, pull, t, gain: float = 80.0, substeps: int = 10, times=None
) -> np.ndarray:
    """The high-gain observer over motor samples, as the live loop runs it: at sample k it
    advances over t[k] - t[k-1] with the measurement (q[k], q'[k]) and the pull applied since
    k - 1. Returns the estimated tip positions (N, 3) (the model's tip for x^); ``times``, a
    list, collects each update's wall time [s]."""
    from continuumkit.dynamics import HighGainObserver

    obs = HighGainObserver(model, gain=gain, substeps=substeps)
    obs.reset(q[0], pull[0])
    x = [np.asarray(obs.estimate(obs.state_)[0])]
    for k in range(1, len(t)):
        t0 = time.perf_counter()
        x.append(obs.update(q[k], q_dot[k], pull[k - 1], float(t[k] - t[k - 1])))
        if times is not None:
            times.append(time.perf_counter() - t0)
    return model.tip_position(np.stack(x))


def _truth_positions(path, cfg, t):
    """(inside, positions): the truth tip (M, 3) at the times ``t[inside]`` inside its span
    (linear interpolation); (None, None) without a ``[truth] tip`` topic."""
    topic = cfg["truth"].get("tip")
    if topic is None:
        return None, None
    truth = read_topics(path, {"tip": topic})["tip"]
    inside = (t >= truth.t[0]) & (t <= truth.t[-1])
    if not np.any(inside):
        raise ValueError(f"{path}: the truth topic {topic!r} does not overlap the estimates")
    return inside, _positions(path, topic, truth.at(t[inside]))


def _truth_errors(path, cfg, t, estimate):
    """Errors [m] of estimated positions against the truth topic at the times inside its span."""
    inside, ref = _truth_positions(path, cfg, t)
    if inside is None:
        return None, None
    return np.linalg.norm(estimate[inside] - ref, axis=1), ref


def _positions(path, topic, s) -> np.ndarray:
    """Tip positions (N, 3) of a pose series, or of a CSV's 3 (x, y, z) or 16 (pose) columns."""
    if s.kind == "pose":
        return s.values[:, :3, 3]
    if s.kind == "vector" and s.values.shape[1] == 3:
        return s.values
    if s.kind == "vector" and s.values.shape[1] == 16:
        return s.values.reshape(-1, 4, 4)[:, :3, 3]
    raise ValueError(f"{path}: truth topic {topic!r} must hold poses or 3-D positions")


def _check_kinds(path, series, kinds, width, what):
    """Each series of one of ``kinds`` (CSV gives 'vector') with ``width`` columns."""
    for s in series:
        if s.kind not in kinds or (width is not None and s.values.shape[1] != width):
            raise ValueError(
                f"{path}: topic {s.topic!r} must hold {what}, it holds {s.msgtype or s.kind}"
            )


def _replay_magnet(path, cfg):
    from continuumkit.localization import MagnetLocalizer, MagnetometerCalibration

    m = cfg["magnet"]
    topics = {f"s{i}": tp for i, tp in enumerate(m["sensor_topics"])}
    series = read_topics(path, topics)
    _check_kinds(path, series.values(), ("magnetic_field", "vector"), 3, "3-axis magnetic fields")
    sensors = np.asarray(m["sensor_positions"], dtype=float)
    if sensors.shape != (len(topics), 3):
        raise ValueError(
            f"sensor_positions must be {len(topics)} rows of 3 (one per sensor topic), "
            f"got shape {sensors.shape}"
        )
    if "moment" in m:
        moment = float(m["moment"])
    else:
        from continuumkit.localization import ring_magnet_moment

        moment = ring_magnet_moment(**m.get("ring", {}))
    calibration = MagnetometerCalibration.load(m["calibration"]) if "calibration" in m else None
    loc = MagnetLocalizer(
        sensors,
        moment,
        estimate_background=bool(m.get("estimate_background", True)),
        calibration=calibration,
        **({"workspace": m["workspace"]} if "workspace" in m else {}),
    )
    ordered = [series[f"s{i}"] for i in range(len(topics))]
    t, aligned = align(*ordered, reference=ordered[0])
    B = np.stack([s.values for s in aligned], axis=1)  # (N, n, 3)
    pose, est, times, converged = None, [], [], []
    for k in range(len(t)):
        t0 = time.perf_counter()
        pose = loc.solve(B[k], pose)
        times.append(time.perf_counter() - t0)
        est.append(pose.position)
        converged.append(pose.converged)
    est = np.array(est)
    metrics = {
        "n_samples": float(len(t)),
        "solve_time_median_ms": 1e3 * float(np.median(times[1:] if len(times) > 1 else times)),
        "converged_fraction": float(np.mean(converged)),
    }
    errors, ref = _truth_errors(path, cfg, t, est)
    if errors is not None:
        metrics.update(error_metrics(errors, "localization"))
    return t, est, ref, errors, metrics


def _replay_observer(path, cfg):
    from continuumkit.dynamics import CableDrivenModel, CableRobotParameters

    o = cfg["observer"]
    series = read_topics(path, {"joints": o["joint_states"], "pull": o["pull"]})
    _check_kinds(path, [series["joints"]], ("joint_state",), None, "sensor_msgs/JointState")
    _check_kinds(path, [series["pull"]], ("vector",), None, "pulls (Float64MultiArray)")
    joints = series["joints"]
    if joints.velocity is None:
        raise ValueError(
            f"{path}: {o['joint_states']!r} carries no velocities (q') for the observer"
        )
    params = (
        CableRobotParameters.load(o["parameters"]) if "parameters" in o else CableRobotParameters()
    )
    model = CableDrivenModel(params)
    t, (js, pull) = align(joints, series["pull"], reference=joints)
    times = []
    est = run_observer(
        model,
        js.values,
        js.velocity,
        pull.values,
        t,
        gain=float(o.get("gain", 80.0)),
        substeps=int(o.get("substeps", 10)),
        times=times,
    )
    metrics = {
        "n_samples": float(len(t)),
        "update_time_median_ms": 1e3 * float(np.median(times)) if times else float("nan"),
    }
    errors, ref = _truth_errors(path, cfg, t, est)
    if errors is not None:
        metrics.update(error_metrics(errors, "observer_tip"))
    return t, est, ref, errors, metrics


def ctr_error_metrics(preds, measured, true=None) -> dict[str, float]:
    """Mean and max tip errors [mm] of each model's predictions against the tracker (and the
    truth when given), the figures of the ``ogpoe-ctr`` experiments."""
    out = {}
    for name, p in preds.items():
        e = 1e3 * np.linalg.norm(p - measured, axis=1)
        out[f"{name}_error_mean_mm"] = float(e.mean())
        out[f"{name}_error_max_mm"] = float(e.max())
        if true is not None:
            e_true = 1e3 * np.linalg.norm(p - true, axis=1)
            out[f"{name}_true_error_mean_mm"] = float(e_true.mean())
    out["n_samples"] = float(len(measured))
    return out


def _replay_ctr(path, cfg):
    from continuumkit.learning.ctr_stream import learn_stream

    o = cfg["ogpoe-ctr"]
    series = read_topics(path, {"joints": o["joints"], "tip": o["tip"]})
    joints = series["joints"]
    _check_kinds(path, [joints], ("joint_state", "vector"), 6, "6 joints (3 betas, 3 alphas)")
    t, (tip,) = align(series["tip"], reference=joints)
    if len(t) != len(joints):
        raise ValueError(f"{path}: the tip topic {o['tip']!r} does not cover every joint sample")
    measured = _positions(path, o["tip"], tip)
    q = joints.values
    n = int(o.get("n_init", 50))
    if not 1 <= n < len(t):
        raise ValueError(f"n_init must be in 1..{len(t) - 1} (samples in the recording), got {n}")
    t0 = time.perf_counter()
    preds = learn_stream(
        q[:, :3],
        q[:, 3:],
        measured,
        n,
        seed=int(o.get("seed", 0)),
        every=int(o.get("update_every", 6)),
    )
    wall = time.perf_counter() - t0
    inside, truth = _truth_positions(path, cfg, t[n:])
    if inside is not None and not inside.all():
        raise ValueError(f"{path}: the truth topic does not cover every learned sample")
    metrics = ctr_error_metrics(preds, measured[n:], truth)
    metrics["learning_wall_s"] = wall
    ref = truth if truth is not None else measured[n:]
    errors = np.linalg.norm(preds["hybrid"] - ref, axis=1)
    return t[n:], preds["hybrid"], ref, errors, metrics


def segment_frames(images, joints, camera, truth_masks=None) -> dict[str, float]:
    """Segment each frame from the reference CTR's prior at its joints (cold, colour-range
    background) and score the prior's and the result's IoU against the truth masks. ``images``
    and ``truth_masks`` are iterated once, in order (lazy frames stream)."""
    from continuumkit.kinematics import ConcentricTubeRobot
    from continuumkit.vision import ColorRangeBackground, ShapePrior, iou, segment_robot

    robot, background = ConcentricTubeRobot.reference(), ColorRangeBackground()
    before, after, times = [], [], []
    masks = iter(truth_masks) if truth_masks is not None else None
    for k, image in enumerate(images):
        beta, alpha = joints[k, :3], joints[k, 3:]
        shape = robot.solve(beta, alpha)
        prior = ShapePrior.from_ctr(robot, shape, beta)
        res = segment_robot(image, prior, camera, background=background.mask(image))
        times.append(res.time_s)
        if masks is not None:
            truth = next(masks)
            before.append(iou(res.initial_mask, truth))
            after.append(iou(res.mask, truth))
    out = {"n_samples": float(len(times)), "segment_time_median_s": float(np.median(times))}
    if truth_masks is not None:
        out["iou_unoptimised_mean"] = float(np.mean(before))
        out["iou_optimised_mean"] = float(np.mean(after))
        out["iou_optimised_min"] = float(np.min(after))
    return out


def _replay_segmentation(path, cfg):
    o = cfg["segmentation"]
    series = read_topics(
        path, {"image": o["image"], "info": o["camera_info"], "joints": o["joints"]}
    )
    _check_kinds(path, [series["image"]], ("image",), None, "images (sensor_msgs/Image)")
    _check_kinds(path, [series["info"]], ("camera_info",), None, "sensor_msgs/CameraInfo")
    joints = series["joints"]
    _check_kinds(path, [joints], ("joint_state", "vector"), 6, "6 joints (3 betas, 3 alphas)")
    camera = series["info"].camera.replace(
        R=np.asarray(o["camera_R"], dtype=float), t=np.asarray(o["camera_t"], dtype=float)
    )
    frames = series["image"]
    # each frame with the joints at its stamp (linear between joint samples)
    t, (q,) = align(joints, reference=frames)
    images = frames.values.subset(np.searchsorted(frames.t, t))  # decoded one at a time
    masks = None
    if cfg["truth"].get("mask"):
        truth = read_topics(path, {"mask": cfg["truth"]["mask"]})["mask"]
        nearest = truth.values.subset(nearest_indices(truth, t))
        masks = (m[..., 0] > 0 for m in nearest)
    metrics = segment_frames(images, q.values, camera, masks)
    return t, None, None, None, metrics


def _figure(t, est, ref, errors, method):
    import matplotlib.figure

    fig = matplotlib.figure.Figure(figsize=(9, 3.4))
    ax1, ax2 = fig.subplots(1, 2)
    if ref is not None:
        ax1.plot(1e3 * ref[:, 0], 1e3 * ref[:, 2], "k-", lw=1, label="truth")
    ax1.plot(1e3 * est[:, 0], 1e3 * est[:, 2], ".", ms=2, label=method)
    ax1.set_xlabel("x [mm]")
    ax1.set_ylabel("z [mm]")
    ax1.legend()
    ax1.set_aspect("equal", adjustable="datalim")
    if errors is not None:
        ax2.plot(t[: len(errors)] - t[0], 1e3 * errors, lw=0.8)
        ax2.set_xlabel("time [s]")
        ax2.set_ylabel("error [mm]")
    fig.tight_layout()
    return fig


def replay(path, config=None, method: str | None = None, config_text: str | None = None):
    """Run ``method`` (or the configuration's) over the recording at ``path``.

    Args:
        path: the recording (see [`continuumkit.io.read_topics`][continuumkit.io.read_topics]).
        config: a TOML file (default: ``<path>.toml``, which ``continuumkit record`` writes).
        method: ``"magnet"``, ``"observer"``, ``"ogpoe-ctr"`` or ``"segmentation"``; overrides
            the configuration's.
        config_text: the configuration as a string instead of a file.

    Returns:
        a [`Result`][continuumkit.result.Result] named ``replay-<method>``.
    """
    from continuumkit.result import Result

    path = Path(path)
    if config_text is None:
        config = Path(config) if config is not None else path.with_name(path.name + ".toml")
    cfg = load_config(config, text=config_text, method=method)
    method = cfg["method"]
    wall = time.perf_counter()
    runners = {
        "magnet": _replay_magnet,
        "observer": _replay_observer,
        "ogpoe-ctr": _replay_ctr,
        "segmentation": _replay_segmentation,
    }
    runner = runners[method]
    t, est, ref, errors, metrics = runner(path, cfg)
    wall = time.perf_counter() - wall
    if method == "segmentation":
        truth = (
            f"IoU against {cfg['truth']['mask']!r} (the frame nearest each image)"
            if cfg["truth"].get("mask")
            else "No [truth] mask: no IoU reported."
        )
    elif errors is not None:
        truth = (
            f"Errors against {cfg['truth']['tip']!r} at the estimate stamps (linear "
            "interpolation of the truth, no extrapolation)."
        )
    else:
        truth = "No [truth] topic: no errors reported."
    span = t[-1] - t[0] if len(t) else 0.0
    notes = (
        f"{method} replayed over {path.name}: {len(t)} samples over {span:.2f} s of "
        f"recording, in recording order as a live loop runs it. {truth}"
    )
    figures = {} if est is None else {"replay": _figure(t, est, ref, errors, method)}
    return Result(
        name=f"replay-{method}",
        description=f"{method} estimator over a recording",
        metrics=metrics,
        figures=figures,
        notes=notes,
        params={"recording": str(path), "config": str(config) if config_text is None else "text"},
        wall_time_s=wall,
    )
