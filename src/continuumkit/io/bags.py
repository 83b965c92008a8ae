"""Reading and writing recordings: ROS 1 bags, ROS 2 bags (sqlite3 or MCAP) and CSV.

ROS bags are read and written with ``rosbags`` (pure Python, no ROS installation; the
``continuumkit[bags]`` extra). Which format a path is:

* a file ending in ``.bag``: ROS 1;
* a folder (with ``metadata.yaml``): ROS 2, sqlite3 or MCAP storage;
* a file ending in ``.csv``: a header row with a ``t`` column [s] and named columns
  (see [`continuumkit.io.csvfile`][continuumkit.io.csvfile]).
"""

from __future__ import annotations

import heapq
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from continuumkit.io import messages as msgs
from continuumkit.io.series import Series

__all__ = ["FORMATS", "ImageFrames", "RecordingError", "read_topics", "write_topics"]

FORMATS = ("mcap", "sqlite3", "ros1", "csv")


class RecordingError(ValueError):
    """A recording cannot be read or written as asked; the message names the file and topic."""


def _rosbags():
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise ImportError(
            "reading and writing ROS bags needs rosbags: pip install 'continuumkit[bags]'"
        ) from None


def _format_of(path: Path) -> str:
    if path.suffix == ".csv":
        return "csv"
    if path.suffix == ".bag":
        return "ros1"
    if path.is_dir() or path.suffix == "":
        return "ros2"
    raise RecordingError(
        f"{path}: not a recording this reads (a .bag file, a ROS 2 bag folder or a .csv file)"
    )


def _typestore(ros1: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


class ImageFrames:
    """The frames of an image topic, decoded only when asked (a long recording never has to
    fit in memory).

    ``frames[i]`` is one (H, W, 3) uint8 RGB frame, ``frames[a:b]`` or ``frames[[i, j]]`` a
    stacked (k, H, W, 3) array; iterating or `chunks` streams through the recording once.
    """

    def __init__(self, path: Path, topic: str, index: np.ndarray):
        self.path, self.topic = Path(path), topic
        self._index = np.asarray(index, dtype=np.int64)  # message numbers within the topic

    def __len__(self) -> int:
        return int(self._index.size)

    def __repr__(self) -> str:
        return f"ImageFrames({len(self)} frames of {self.topic!r} in {self.path})"

    def subset(self, idx) -> ImageFrames:
        return ImageFrames(self.path, self.topic, self._index[np.asarray(idx)])

    def _decode(self, wanted: np.ndarray):
        """Yield (position in ``wanted``, frame) in recording order for message numbers."""
        order = np.argsort(wanted, kind="stable")
        targets = wanted[order]
        k = 0
        if targets.size == 0:
            return
        with _open_reader(self.path) as (reader, conns):
            conn = [c for c in conns if c.topic == self.topic]
            for j, (c, _, raw) in enumerate(reader.messages(connections=conn)):
                while k < targets.size and targets[k] == j:
                    yield int(order[k]), msgs.image_to_rgb(reader.deserialize(raw, c.msgtype))
                    k += 1
                if k == targets.size:
                    return
        if k < targets.size:
            raise RecordingError(f"{self.path}: {self.topic} has fewer frames than indexed")

    def __getitem__(self, i):
        if isinstance(i, (int, np.integer)):
            return next(iter(self._decode(self._index[[int(i)]])))[1]
        wanted = self._index[i]
        out = [None] * wanted.size
        for pos, frame in self._decode(wanted):
            out[pos] = frame
        return np.stack(out) if out else np.zeros((0, 0, 0, 3), np.uint8)

    def __iter__(self):
        if np.all(np.diff(self._index) >= 0):  # in recording order: one pass
            for _, frame in self._decode(self._index):
                yield frame
        else:
            for i in range(len(self)):
                yield self[i]

    def chunks(self, size: int = 32):
        """Yield (indices, frames (k, H, W, 3)) of at most ``size`` frames, in recording order
        (indices into these frames)."""
        buf, idx = [], []
        for pos, frame in self._decode(self._index):
            buf.append(frame)
            idx.append(pos)
            if len(buf) == size:
                yield np.array(idx), np.stack(buf)
                buf, idx = [], []
        if buf:
            yield np.array(idx), np.stack(buf)


class _open_reader:
    """AnyReader opened on one recording, with errors that name the file."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self):
        _rosbags()
        from rosbags.highlevel import AnyReader

        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such recording")
        try:
            self.reader = AnyReader(
                [self.path], default_typestore=_typestore(self.path.suffix == ".bag")
            )
            self.reader.open()
        except FileNotFoundError:
            raise
        except Exception as exc:  # rosbags raises its own types for every kind of damage
            raise RecordingError(f"{self.path}: cannot be read as a ROS bag ({exc})") from None
        return self.reader, self.reader.connections

    def __exit__(self, *exc):
        self.reader.close()
        return False


def read_topics(path, topics: Mapping[str, str], expect: Mapping[str, str] | None = None):
    """Read topics of a recording into [`Series`][continuumkit.io.Series].

    Args:
        path: a ROS 1 ``.bag``, a ROS 2 bag folder (sqlite3 or MCAP), or a ``.csv``.
        topics: your name -> topic (for CSV: a column name, the prefix of columns named
            ``prefix.<anything>``, or a list of column names).
        expect: optional your name -> kind (``"magnetic_field"``, ``"pose"``, ...): a topic of
            another kind is an error naming it.

    Returns:
        dict your name -> Series, samples in stamp order (header stamps; the recording's
        receive time for messages without a header, e.g. Float64MultiArray).

    Raises:
        FileNotFoundError: no such recording.
        RecordingError: a topic is missing, of an unsupported or unexpected type, has no
            messages, or the file is damaged; the message names the file and the topic.
    """
    path = Path(path)
    if not isinstance(topics, Mapping) or not topics:
        raise TypeError("topics must be a non-empty mapping of your names to topic names")
    expect = dict(expect or {})
    unknown = set(expect) - set(topics)
    if unknown:
        raise ValueError(f"expect names {sorted(unknown)} that are not in topics")
    fmt = _format_of(path)
    if fmt == "csv":
        from continuumkit.io.csvfile import read_csv

        out = read_csv(path, topics)
    else:
        out = _read_bag(path, topics)
    for name, kind in expect.items():
        if out[name].kind != kind:
            raise RecordingError(
                f"{path}: topic {topics[name]!r} ({name}) holds "
                f"{out[name].msgtype or out[name].kind}, not the expected {kind}"
            )
    return out


def _read_bag(path: Path, topics: Mapping[str, str]) -> dict:
    with _open_reader(path) as (reader, conns):
        by_topic = {}
        for c in conns:
            by_topic.setdefault(c.topic, c)
        for name, topic in topics.items():
            if topic not in by_topic:
                have = ", ".join(sorted(by_topic)) or "none"
                raise RecordingError(f"{path}: no topic {topic!r} ({name}); the topics are: {have}")
            mt = msgs.normalise_msgtype(by_topic[topic].msgtype)
            if mt not in msgs.KIND_OF:
                raise RecordingError(
                    f"{path}: topic {topic!r} ({name}) has type {mt}, which is not read; the "
                    f"types read are: {', '.join(msgs.KIND_OF)}"
                )
        wanted = set(topics.values())
        conn = [c for c in conns if c.topic in wanted]
        acc = {
            t: {"ns": [], "v": [], "vel": [], "eff": [], "names": None, "frame": None}
            for t in wanted
        }
        counters = dict.fromkeys(wanted, 0)
        try:
            for c, recv_ns, raw in reader.messages(connections=conn):
                mt = msgs.normalise_msgtype(c.msgtype)
                kind = msgs.KIND_OF[mt]
                a = acc[c.topic]
                m = reader.deserialize(raw, c.msgtype)
                if kind == "image":  # only the stamp now; frames are decoded on demand
                    a["v"].append(counters[c.topic])
                    counters[c.topic] += 1
                elif kind == "joint_state":
                    a["v"].append(np.asarray(m.position, float))
                    a["vel"].append(np.asarray(m.velocity, float))
                    a["eff"].append(np.asarray(m.effort, float))
                    if a["names"] is None:
                        a["names"] = tuple(m.name)
                elif kind == "camera_info":
                    a["v"].append(msgs.camera_from_info(m))
                else:
                    a["v"].append(msgs.values_of(kind, mt, m))
                ns = msgs.stamp_ns(m)
                a["ns"].append(recv_ns if ns is None else ns)
                if a["frame"] is None and getattr(m, "header", None) is not None:
                    a["frame"] = str(m.header.frame_id)
        except RecordingError:
            raise
        except Exception as exc:
            raise RecordingError(
                f"{path}: a message cannot be read ({exc}); the file may be truncated"
            ) from None
    out = {}
    for name, topic in topics.items():
        a = acc[topic]
        if not a["ns"]:
            raise RecordingError(f"{path}: topic {topic!r} ({name}) has no messages")
        mt = msgs.normalise_msgtype(by_topic[topic].msgtype)
        kind = msgs.KIND_OF[mt]
        ns = np.asarray(a["ns"], dtype=np.int64)
        if kind == "image":
            values = ImageFrames(path, topic, np.asarray(a["v"]))
        elif kind == "camera_info":
            values = a["v"]
        else:
            try:
                values = np.stack(a["v"])
            except ValueError:
                raise RecordingError(
                    f"{path}: topic {topic!r} ({name}) changes its size between messages"
                ) from None
        vel = eff = None
        if kind == "joint_state":
            n = values.shape[1]
            vel = np.stack(a["vel"]) if all(v.size == n for v in a["vel"]) else None
            eff = np.stack(a["eff"]) if all(v.size == n for v in a["eff"]) else None
        s = Series(
            t=ns / 1e9,
            stamp_ns=ns,
            values=values,
            kind=kind,
            names=a["names"] or (),
            velocity=vel,
            effort=eff,
            frame_id=a["frame"] or "",
            topic=topic,
            msgtype=mt,
        )
        out[name] = s.sorted()
    return out


def write_topics(path, series: Mapping[str, Series], format: str = "mcap") -> Path:
    """Write series to a recording: topic -> [`Series`][continuumkit.io.Series].

    Args:
        path: the recording to create (it must not exist): a ROS 2 bag folder for ``"mcap"``
            (the default) or ``"sqlite3"``, a ``.bag`` file for ``"ros1"``, a ``.csv`` for
            ``"csv"``.
        series: topic name -> Series; each kind is written as its message type
            (magnetic_field -> sensor_msgs/MagneticField, pose -> geometry_msgs/PoseStamped,
            joint_state -> sensor_msgs/JointState, vector -> std_msgs/Float64MultiArray,
            image -> sensor_msgs/Image (rgb8), camera_info -> sensor_msgs/CameraInfo).
        format: one of `FORMATS`.

    The recording is written to a temporary place and moved to ``path`` only when complete: an
    error leaves nothing behind.
    """
    path = Path(path)
    if format not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {format!r}")
    if not isinstance(series, Mapping) or not series:
        raise TypeError("series must be a non-empty mapping of topic names to Series")
    for topic, s in series.items():
        if not isinstance(s, Series):
            raise TypeError(f"series[{topic!r}] must be a Series, got {type(s).__name__}")
        if not isinstance(topic, str) or not topic:
            raise ValueError(f"topic names must be non-empty strings, got {topic!r}")
    if path.exists():
        raise FileExistsError(f"{path} exists already; not overwriting a recording")
    if format == "csv":
        from continuumkit.io.csvfile import write_csv

        return write_csv(path, series)
    _rosbags()
    tmpdir = Path(
        tempfile.mkdtemp(prefix=".ck-", dir=path.parent if path.parent.exists() else None)
    )
    tmp = tmpdir / "bag.bag" if format == "ros1" else tmpdir / "bag"
    try:
        _write_bag(tmp, series, format)
        shutil.move(str(tmp), str(path))
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    return path


def _write_bag(path: Path, series: Mapping[str, Series], format: str) -> None:
    ros1 = format == "ros1"
    ts = _typestore(ros1)
    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
        serialize = ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if format == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
        serialize = ts.serialize_cdr
    with writer:
        streams = []
        for k, (topic, s) in enumerate(series.items()):
            mt = msgs.MSGTYPES[s.kind]
            conn = writer.add_connection(topic, mt, typestore=ts)
            streams.append(_messages(s.sorted(), k, conn, mt, ts, serialize))
        # all topics in stamp order, one message in memory per topic (images stream)
        for ns, _, conn, data in heapq.merge(*streams, key=lambda e: (e[0], e[1])):
            writer.write(conn, ns, data)


def _messages(s: Series, k: int, conn, mt: str, ts, serialize):
    frames = iter(s.values) if s.kind == "image" else None
    for i in range(len(s)):
        frame = next(frames) if frames is not None else None
        m = msgs.build_message(ts, mt, msgs.message_fields(s, i, frame))
        yield int(s.stamp_ns[i]), k, conn, serialize(m, mt)
