"""The replay configuration: which topics hold what, and the hardware's geometry (TOML).

A complete example for the magnet localizer (``continuumkit record growing-reach-free`` writes
one like it next to its recording)::

    method = "magnet"

    [magnet]
    # one sensor_msgs/MagneticField topic per sensor, in the order of sensor_positions
    sensor_topics = ["/array/sensor_0", "/array/sensor_1"]
    sensor_positions = [[-0.05, -0.08, 0.05], [0.05, -0.08, 0.05]]  # [m], array frame
    moment = 1.0402                # |m| [A m^2]; or ring = {outer_diameter = 12.7e-3, ...}
    estimate_background = true     # fit a uniform field (the Earth's) with the pose
    calibration = "array_cal.npz"  # optional: MagnetometerCalibration.save output

    [truth]                        # optional: errors against a ground-truth topic
    tip = "/truth/tip"             # geometry_msgs/PoseStamped in the array frame

and for the cable-driven robot's high-gain observer::

    method = "observer"

    [observer]
    joint_states = "/motor/joint_states"  # position q [m of cable], velocity q' [m/s]
    pull = "/motor/pull"                  # std_msgs/Float64MultiArray [N], one per cable
    gain = 80.0                           # optional; substeps = 10 likewise
    parameters = "identified.npz"         # optional: CableRobotParameters.save output

    [truth]
    tip = "/truth/tip"                    # PoseStamped of the tip (or an EM tracker's topic)

and for online learning of a concentric tube robot's kinematics (OGPoE, learned and hybrid
with the reference robot as the mean function)::

    method = "ogpoe-ctr"

    ["ogpoe-ctr"]
    joints = "/ctr/joints"   # sensor_msgs/JointState: beta_1..3 [m], then alpha_1..3 [rad]
    tip = "/tracker/tip"     # PoseStamped: the measured tip the models learn
    n_init = 50              # the first n_init samples initialise the models
    update_every = 6         # samples per model update (each is predicted before it is learned)

    [truth]
    tip = "/truth/tip"

and for segmenting a concentric tube robot in camera images from its kinematic prior::

    method = "segmentation"

    [segmentation]
    image = "/camera/image"          # sensor_msgs/Image (rgb8, bgr8, mono8)
    camera_info = "/camera/info"     # sensor_msgs/CameraInfo: the intrinsics
    joints = "/ctr/joints"           # JointState: beta_1..3 [m], alpha_1..3 [rad]
    camera_R = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]  # world (robot base) -> camera rotation
    camera_t = [0.0, 0.0, 0.3]       # world -> camera translation [m]

    [truth]
    mask = "/truth/mask"             # optional: Image, the robot's pixels non-zero

Relative file names are relative to the configuration file.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

__all__ = ["METHODS", "load_config"]

METHODS = ("magnet", "observer", "ogpoe-ctr", "segmentation")
_REQUIRED = {
    "magnet": ("sensor_topics", "sensor_positions"),
    "observer": ("joint_states", "pull"),
    "ogpoe-ctr": ("joints", "tip"),
    "segmentation": ("image", "camera_info", "joints", "camera_R", "camera_t"),
}


def load_config(path=None, text: str | None = None, method: str | None = None) -> dict:
    """Read and check a replay configuration (a file, or ``text``); ``method`` overrides
    the file's. Paths in it are resolved against the file's folder."""
    if text is None:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such configuration file")
        text = path.read_text()
    try:
        cfg = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path or 'config'}: not valid TOML ({exc})") from None
    where = path or "config"
    method = method or cfg.get("method")
    if method not in METHODS:
        raise ValueError(f"{where}: method must be one of {METHODS}, got {method!r}")
    cfg["method"] = method
    section = cfg.get(method)
    if not isinstance(section, dict):
        raise ValueError(f"{where}: a [{method}] section is needed")
    missing = [k for k in _REQUIRED[method] if k not in section]
    if missing:
        raise ValueError(f"{where}: [{method}] lacks {', '.join(missing)}")
    base = Path(path).parent if path is not None else Path(".")
    for key in ("calibration", "parameters"):
        if key in section:
            section[key] = str((base / section[key]).resolve())
    truth = cfg.setdefault("truth", {})
    if not isinstance(truth, dict):
        raise ValueError(f"{where}: [truth] must be a table")
    return cfg
