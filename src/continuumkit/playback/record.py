"""Simulated runs written as real recordings: what a robot would publish, plus the truth.

``record("growing-reach-free", path)`` runs the growing robot's reaching loop with magnet
feedback and writes, per localization (20 Hz): the 8 magnetometer readings exactly as the
localizer saw them (``/array/sensor_<i>``, sensor_msgs/MagneticField, with the sensors' placement
and gain errors and the Earth field in them) and the true tip pose (``/truth/tip``). The live
localizer's errors are returned beside it, so a replay can be checked against the live run.

``record("ogpoe-ctr-free", path)`` simulates the CTR learning run's samples (the same world and
seeds as the experiment): joints (``/ctr/joints``, JointState: the three betas then the three
alphas), the tracker's tip (``/tracker/tip``) and the true tip; the live run is the deterministic
online learning (learned and hybrid OGPoE, each sample predicted before it is learned).

``record("segmentation-ctr", path)`` renders the orthogonal dataset of the segmentation
experiment and writes the camera images (``/camera/image``), the nominal intrinsics
(``/camera/info``), the joints and the true visible mask (``/truth/mask``); the live run is the
cold ``segment_robot`` of every frame.

``record("cable-step", path)`` runs the cable-driven plant on the open-loop 6 N step and
writes the motor data a controller sees at 150 Hz (``/motor/joint_states``: encoder positions and
their backward-difference velocities; ``/motor/pull``), the EM tracker at 30 Hz
(``/tracker/tip``) and the true tip (``/truth/tip``); the live run is the high-gain observer on
the same samples.

Each recording comes with a replay configuration (``<path>.toml``) naming its topics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from continuumkit.io import Series, write_topics
from continuumkit.playback.replay import (
    ctr_error_metrics,
    error_metrics,
    run_observer,
    segment_frames,
)

__all__ = ["RECORDABLE", "Recording", "record"]

#: experiment -> the estimator its recording is replayed with
RECORDABLE = {
    "growing-reach-free": "magnet",
    "cable-step": "observer",
    "ogpoe-ctr-free": "ogpoe-ctr",
    "segmentation-ctr": "segmentation",
}
MAGNET_RATE = 20.0  # Hz, the growing robot's loop


@dataclass
class Recording:
    """What `record` wrote: the recording, its replay configuration, and the errors of the
    estimator run live in the simulation (the figures a replay must reproduce)."""

    path: Path
    config_path: Path
    method: str
    topics: dict[str, str]
    live_metrics: dict[str, float] = field(default_factory=dict)


#: the joint order of the CTR recordings: the three betas [m], then the three alphas [rad]
CTR_JOINTS = ("beta_1", "beta_2", "beta_3", "alpha_1", "alpha_2", "alpha_3")


def _toml_value(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v.item() if isinstance(v, np.generic) else v)


def _config(experiment: str, method: str, settings: dict, truth: dict, notes=()) -> str:
    """The replay configuration of a recording, as TOML (the format of
    `continuumkit.playback.config`); ``notes`` become comments above the settings."""
    lines = [f"# replay configuration written by `continuumkit record {experiment}`"]
    lines += [f'method = "{method}"', "", f'["{method}"]', *(f"# {n}" for n in notes)]
    lines += [f"{k} = {_toml_value(v)}" for k, v in settings.items()]
    lines += ["", "[truth]", *(f"{k} = {_toml_value(v)}" for k, v in truth.items()), ""]
    return "\n".join(lines)


def _pose_series(t, T, frame="world"):
    return Series(t, np.asarray(T), "pose", frame_id=frame)


def _positions_pose(p):
    T = np.tile(np.eye(4), (len(p), 1, 1))
    T[:, :3, 3] = p
    return T


def _record_magnet(path, seed, quick, format):
    from continuumkit.localization import ring_magnet_moment, sensor_array
    from continuumkit.sim.growing_loops import reach_free_run

    log = []
    reach_free_run(seed, n_targets=2 if quick else 5, log=log)
    B = np.stack([entry[0] for entry in log])  # (N, n, 3)
    T = np.stack([entry[1] for entry in log])
    live = np.array([entry[2].position for entry in log])
    t = 1.0 + np.arange(len(log)) / MAGNET_RATE
    topics = {
        f"/array/sensor_{i}": Series(t, B[:, i], "magnetic_field", frame_id=f"sensor_{i}")
        for i in range(B.shape[1])
    }
    topics["/truth/tip"] = _pose_series(t, T)
    write_topics(path, topics, format=format)
    config = _config(
        "growing-reach-free",
        "magnet",
        {
            "sensor_topics": [f"/array/sensor_{i}" for i in range(B.shape[1])],
            "sensor_positions": sensor_array(),
            "moment": ring_magnet_moment(),
            "estimate_background": True,
        },
        {"tip": "/truth/tip"},
        notes=(
            "sensor_positions: the nominal ones [m]; the simulated array has placement errors",
            "(0.5 mm sd) and gain errors (1 % sd) that the localizer does not know",
        ),
    )
    errors = np.linalg.norm(live - T[:, :3, 3], axis=1)
    return config, error_metrics(errors, "localization"), {k: k for k in topics}


def _record_cable(path, seed, quick, format):
    from continuumkit.dynamics import CableDrivenModel, CableRobotParameters
    from continuumkit.sim.cable_robot import CableRobotPlant, step_pulls

    params = CableRobotParameters()
    plant = CableRobotPlant(params)
    hold, rest = (1.5, 1.0) if quick else (4.0, 4.0)
    pulls = step_pulls(6.0, hold, rest)
    rec = plant.simulate(pulls, seed=seed)
    t = 1.0 + rec.time
    names = tuple(f"cable_{i}" for i in range(params.n_cables))
    topics = {
        "/motor/joint_states": Series(
            t, rec.q_measured, "joint_state", names=names, velocity=rec.q_dot_measured
        ),
        "/motor/pull": Series(t, rec.pull, "vector"),
        "/tracker/tip": _pose_series(1.0 + rec.tracker_time, _positions_pose(rec.tracker_position)),
        "/truth/tip": _pose_series(t, _positions_pose(rec.tip_position)),
    }
    write_topics(path, topics, format=format)
    config = _config(
        "cable-step",
        "observer",
        {"joint_states": "/motor/joint_states", "pull": "/motor/pull", "gain": 80.0},
        {"tip": "/truth/tip"},
    )
    est = run_observer(CableDrivenModel(params), rec.q_measured, rec.q_dot_measured, rec.pull, t)
    errors = np.linalg.norm(est - rec.tip_position, axis=1)
    return config, error_metrics(errors, "observer_tip"), {k: k for k in topics}


def _record_ctr(path, seed, quick, format):
    from continuumkit.learning.ctr_stream import learn_stream
    from continuumkit.sim.ctr import free_stream

    s = free_stream(seed, quick)
    t = 1.0 + np.arange(len(s["betas"])) / 20.0  # the 20 Hz tracker
    topics = {
        "/ctr/joints": Series(
            t, np.hstack([s["betas"], s["alphas"]]), "joint_state", names=CTR_JOINTS
        ),
        "/tracker/tip": _pose_series(t, _positions_pose(s["measured"])),
        "/truth/tip": _pose_series(t, _positions_pose(s["true"])),
    }
    write_topics(path, topics, format=format)
    config = _config(
        "ogpoe-ctr-free",
        "ogpoe-ctr",
        {
            "joints": "/ctr/joints",
            "tip": "/tracker/tip",
            "n_init": s["n_init"],
            "update_every": 6,
            "seed": seed,
        },
        {"tip": "/truth/tip"},
    )
    n = s["n_init"]
    preds = learn_stream(s["betas"], s["alphas"], s["measured"], n, seed=seed, every=6)
    live = ctr_error_metrics(preds, s["measured"][n:], s["true"][n:])
    return config, live, {k: k for k in topics}


def _record_segmentation(path, seed, quick, format):
    from continuumkit.sim import scenes

    ds = scenes.make_dataset("orthogonal", n_images=2 if quick else 20, seed=seed)
    t = 1.0 + np.arange(len(ds.frames)) / 10.0
    images = np.stack([f.image for f in ds.frames])
    masks = np.stack(
        [np.repeat(255 * f.visible_mask[..., None].astype(np.uint8), 3, 2) for f in ds.frames]
    )
    joints = np.stack([np.concatenate([f.beta, f.alpha]) for f in ds.frames])
    topics = {
        "/camera/image": Series(t, images, "image", frame_id="camera"),
        "/camera/info": Series(t[:1], [ds.camera], "camera_info", frame_id="camera"),
        "/ctr/joints": Series(t, joints, "joint_state", names=CTR_JOINTS),
        "/truth/mask": Series(t, masks, "image", frame_id="camera"),
    }
    write_topics(path, topics, format=format)
    config = _config(
        "segmentation-ctr",
        "segmentation",
        {
            "image": "/camera/image",
            "camera_info": "/camera/info",
            "joints": "/ctr/joints",
            "camera_R": ds.camera.R,
            "camera_t": ds.camera.t,
        },
        {"mask": "/truth/mask"},
        notes=("the nominal extrinsics: the rendering camera differs by a calibration error",),
    )
    live = segment_frames(images, joints, ds.camera, [f.visible_mask for f in ds.frames])
    return config, live, {k: k for k in topics}


def record(
    experiment: str, path, seed: int = 0, quick: bool = True, format: str = "mcap"
) -> Recording:
    """Simulate ``experiment`` and write it as a recording at ``path`` (see the module).

    Args:
        experiment: one of `RECORDABLE`.
        path: the recording to create (a ROS 2 bag folder for ``mcap``/``sqlite3``, a ``.bag``
            for ``ros1``, a ``.csv`` for ``csv``); it must not exist.
        seed: the simulation's seed.
        quick: a short run (seconds) rather than the experiment's full length.
        format: a format of [`continuumkit.io.write_topics`][continuumkit.io.write_topics].
    """
    if experiment not in RECORDABLE:
        raise ValueError(f"experiment must be one of {sorted(RECORDABLE)}, got {experiment!r}")
    path = Path(path)
    config_path = path.with_name(path.name + ".toml")
    if config_path.exists():
        raise FileExistsError(f"{config_path} exists already")
    maker = {
        "growing-reach-free": _record_magnet,
        "cable-step": _record_cable,
        "ogpoe-ctr-free": _record_ctr,
        "segmentation-ctr": _record_segmentation,
    }[experiment]
    config, live, topics = maker(path, seed, quick, format)
    config_path.write_text(config)
    return Recording(path, config_path, RECORDABLE[experiment], topics, live)
