"""ROS messages <-> arrays: which message types are read, what they become, how they are written.

The conversions work on the message objects of ``rosbags`` (ROS 1 and ROS 2 alike: field names
are matched without case, so CameraInfo's ``K`` (ROS 1) and ``k`` (ROS 2) are the same).
"""

from __future__ import annotations

import numpy as np

from continuumkit.io.series import matrix_to_quaternion, quaternion_to_matrix

__all__ = ["KIND_OF", "MSGTYPES", "build_message", "camera_from_info", "image_to_rgb", "stamp_ns"]

#: ROS 2 message type -> series kind
KIND_OF = {
    "sensor_msgs/msg/MagneticField": "magnetic_field",
    "geometry_msgs/msg/PoseStamped": "pose",
    "geometry_msgs/msg/TransformStamped": "pose",
    "sensor_msgs/msg/JointState": "joint_state",
    "std_msgs/msg/Float64MultiArray": "vector",
    "sensor_msgs/msg/Image": "image",
    "sensor_msgs/msg/CameraInfo": "camera_info",
}
#: series kind -> the message type it is written as
MSGTYPES = {
    "magnetic_field": "sensor_msgs/msg/MagneticField",
    "pose": "geometry_msgs/msg/PoseStamped",
    "joint_state": "sensor_msgs/msg/JointState",
    "vector": "std_msgs/msg/Float64MultiArray",
    "image": "sensor_msgs/msg/Image",
    "camera_info": "sensor_msgs/msg/CameraInfo",
}


def normalise_msgtype(msgtype: str) -> str:
    """``pkg/Type`` (ROS 1 spelling) -> ``pkg/msg/Type``."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def field(msg, name):
    """Attribute ``name`` of a message, matched without case (ROS 1 K vs ROS 2 k)."""
    if hasattr(msg, name):
        return getattr(msg, name)
    for attr in getattr(msg, "__dataclass_fields__", {}):
        if attr.lower() == name.lower():
            return getattr(msg, attr)
    raise AttributeError(name)


def stamp_ns(msg) -> int | None:
    """The header stamp [ns], or None for a message without header."""
    header = getattr(msg, "header", None)
    if header is None:
        return None
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def pose_matrix(position, orientation) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix([orientation.x, orientation.y, orientation.z, orientation.w])
    T[:3, 3] = [position.x, position.y, position.z]
    return T


def values_of(kind: str, msgtype: str, msg):
    """The sample a message becomes (see [`continuumkit.io.series`][continuumkit.io.series])."""
    if kind == "magnetic_field":
        v = msg.magnetic_field
        return np.array([v.x, v.y, v.z])
    if kind == "pose":
        if msgtype.endswith("TransformStamped"):
            return pose_matrix(msg.transform.translation, msg.transform.rotation)
        return pose_matrix(msg.pose.position, msg.pose.orientation)
    if kind == "vector":
        return np.asarray(msg.data, dtype=float)
    raise ValueError(kind)


def image_to_rgb(msg) -> np.ndarray:
    """sensor_msgs/Image -> (H, W, 3) uint8 RGB (rgb8, bgr8, rgba8, bgra8, mono8)."""
    h, w, enc = int(msg.height), int(msg.width), str(msg.encoding).lower()
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1, "8uc3": 3}
    if enc not in channels:
        raise ValueError(f"image encoding {msg.encoding!r} is not supported (8-bit RGB/BGR/mono)")
    c = channels[enc]
    data = np.asarray(msg.data, dtype=np.uint8)
    step = int(msg.step) or w * c
    if data.size < h * step:
        raise ValueError(f"image data holds {data.size} bytes, {h} rows of {step} expected")
    img = data[: h * step].reshape(h, step)[:, : w * c].reshape(h, w, c)
    if enc.startswith("bgr"):
        img = img[..., 2::-1] if c == 4 else img[..., ::-1]
    elif c == 4:
        img = img[..., :3]
    elif c == 1:
        img = np.repeat(img, 3, axis=2)
    return np.ascontiguousarray(img)


def camera_from_info(msg):
    """sensor_msgs/CameraInfo -> [`PinholeCamera`][continuumkit.vision.PinholeCamera] in its own
    optical frame (R = I, t = 0: CameraInfo carries no extrinsics; set them from your
    calibration)."""
    from continuumkit.vision import PinholeCamera

    K = np.asarray(field(msg, "k"), dtype=float).reshape(3, 3)
    d = np.asarray(field(msg, "d"), dtype=float)
    dist = None if d.size == 0 or not np.any(d) else d[:5]
    return PinholeCamera(
        K, np.eye(3), np.zeros(3), dist=dist, image_size=(int(msg.width), int(msg.height))
    )


# ------------------------------------------------------------------ writing


def build_message(typestore, msgtype: str, values: dict):
    """A message of ``msgtype`` with the given fields (nested dicts), the rest zero or empty.

    Field names in ``values`` are matched without case, so one description serves ROS 1 and 2.
    """
    from rosbags.interfaces import Nodetype

    cls = typestore.types[msgtype]
    fields = typestore.fielddefs[msgtype][1]
    given = {k.lower(): v for k, v in values.items()}
    kwargs = {}
    for name, (node, spec) in fields:
        v = given.get(name.lower())
        if node == Nodetype.NAME:
            kwargs[name] = build_message(typestore, spec, v or {})
        elif node == Nodetype.BASE:
            base = spec[0]
            if v is None:
                v = "" if base == "string" else (False if base == "bool" else 0)
            kwargs[name] = v if base == "string" else _scalar(base, v)
        else:  # ARRAY (fixed size) or SEQUENCE
            (sub_node, sub_spec), size = spec
            if sub_node == Nodetype.BASE and sub_spec[0] != "string":
                dt = np.dtype(_DTYPES[sub_spec[0]])
                arr = np.zeros(size, dt) if v is None else np.asarray(v, dtype=dt).ravel()
                if node == Nodetype.ARRAY and arr.size != size:
                    raise ValueError(f"{msgtype}.{name} must have {size} entries, got {arr.size}")
                kwargs[name] = arr
            elif sub_node == Nodetype.BASE:
                kwargs[name] = list(v or [])
            else:
                kwargs[name] = [build_message(typestore, sub_spec, x) for x in (v or [])]
    return cls(**kwargs)


_DTYPES = {
    "bool": "bool",
    "byte": "uint8",
    "char": "uint8",
    "int8": "int8",
    "uint8": "uint8",
    "int16": "int16",
    "uint16": "uint16",
    "int32": "int32",
    "uint32": "uint32",
    "int64": "int64",
    "uint64": "uint64",
    "float32": "float32",
    "float64": "float64",
}


def _scalar(base, v):
    if base == "bool":
        return bool(v)
    if base.startswith("float"):
        return float(v)
    return int(v)


def header(ns: int, frame_id: str) -> dict:
    return {
        "stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
        "frame_id": frame_id,
    }


def _pose_fields(T):
    q = matrix_to_quaternion(T[:3, :3])
    return {
        "position": dict(zip("xyz", map(float, T[:3, 3]), strict=True)),
        "orientation": dict(zip("xyzw", map(float, q), strict=True)),
    }


def message_fields(series, i: int, frame) -> dict:
    """The fields of message i of a series (``frame`` the image of an image series)."""
    ns, fid = int(series.stamp_ns[i]), series.frame_id
    kind = series.kind
    if kind == "magnetic_field":
        v = series.values[i]
        return {
            "header": header(ns, fid),
            "magnetic_field": dict(zip("xyz", map(float, v), strict=True)),
        }
    if kind == "pose":
        return {"header": header(ns, fid), "pose": _pose_fields(series.values[i])}
    if kind == "joint_state":
        out = {"header": header(ns, fid), "name": list(series.names), "position": series.values[i]}
        if series.velocity is not None:
            out["velocity"] = series.velocity[i]
        if series.effort is not None:
            out["effort"] = series.effort[i]
        return out
    if kind == "vector":
        v = np.asarray(series.values[i], dtype=float)
        dim = {"label": "", "size": int(v.size), "stride": int(v.size)}
        return {"layout": {"dim": [dim], "data_offset": 0}, "data": v}
    if kind == "image":
        img = np.asarray(frame, dtype=np.uint8)
        h, w = img.shape[:2]
        return {
            "header": header(ns, fid),
            "height": h,
            "width": w,
            "encoding": "rgb8",
            "is_bigendian": 0,
            "step": 3 * w,
            "data": img.reshape(-1),
        }
    if kind == "camera_info":
        cam = series.values[i]
        K = np.asarray(cam.K, dtype=float)
        P = np.zeros((3, 4))
        P[:, :3] = K
        return {
            "header": header(ns, fid),
            "width": int(cam.image_size[0]),
            "height": int(cam.image_size[1]),
            "distortion_model": "plumb_bob",
            "d": np.asarray(cam.dist, dtype=float),
            "k": K.ravel(),
            "r": np.eye(3).ravel(),
            "p": P.ravel(),
        }
    raise ValueError(f"cannot write a {kind!r} series")
