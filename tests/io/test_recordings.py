"""Recordings: bags written by rosbags' own writer read back to the bit, our writer's round trip,
CSV, and clear errors for missing topics, wrong types and damaged files."""

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

import continuumkit as ck
from continuumkit.io import RecordingError, Series, read_topics, write_topics

N = 7
RNG = np.random.default_rng(3)
STAMPS = 1_700_000_000 * 10**9 + np.cumsum(RNG.integers(1_000_000, 9_000_000, N))
FIELDS = RNG.normal(scale=3e-5, size=(N, 3))
QUATS = RNG.normal(size=(N, 4))
QUATS /= np.linalg.norm(QUATS, axis=1, keepdims=True)
POS = RNG.normal(size=(N, 3))
JOINTS = RNG.normal(size=(N, 3))
ARRAYS = RNG.normal(size=(N, 5))
IMAGES = RNG.integers(0, 256, size=(N, 4, 6, 3), dtype=np.uint8)


def _native_bag(path, kind):
    """A recording made with rosbags' own writer and message classes (not continuumkit's)."""
    ros1 = kind == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = ts.types
    if ros1:
        writer, ser = Writer1(path), ts.serialize_ros1
    else:
        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer, ser = Writer2(path, version=9, storage_plugin=plugin), ts.serialize_cdr

    def header(ns, frame):
        stamp = T["builtin_interfaces/msg/Time"](sec=int(ns // 10**9), nanosec=int(ns % 10**9))
        if ros1:
            return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    with writer:
        c_mag = writer.add_connection("/mag", "sensor_msgs/msg/MagneticField", typestore=ts)
        c_pose = writer.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        c_tf = writer.add_connection("/tf_tip", "geometry_msgs/msg/TransformStamped", typestore=ts)
        c_js = writer.add_connection("/joints", "sensor_msgs/msg/JointState", typestore=ts)
        c_arr = writer.add_connection("/arr", "std_msgs/msg/Float64MultiArray", typestore=ts)
        c_img = writer.add_connection("/image", "sensor_msgs/msg/Image", typestore=ts)
        c_info = writer.add_connection("/info", "sensor_msgs/msg/CameraInfo", typestore=ts)
        c_str = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        for i, ns in enumerate(STAMPS.tolist()):
            recv = ns + 500  # the receive time differs from the header stamp
            h = header(ns, "sensor_0")
            q = Q(x=QUATS[i, 0], y=QUATS[i, 1], z=QUATS[i, 2], w=QUATS[i, 3])
            p = T["geometry_msgs/msg/Point"](x=POS[i, 0], y=POS[i, 1], z=POS[i, 2])
            msg = T["sensor_msgs/msg/MagneticField"](
                header=h,
                magnetic_field=V3(x=FIELDS[i, 0], y=FIELDS[i, 1], z=FIELDS[i, 2]),
                magnetic_field_covariance=np.zeros(9),
            )
            writer.write(c_mag, recv, ser(msg, c_mag.msgtype))
            pose = T["geometry_msgs/msg/PoseStamped"](
                header=h, pose=T["geometry_msgs/msg/Pose"](position=p, orientation=q)
            )
            writer.write(c_pose, recv, ser(pose, c_pose.msgtype))
            tf = T["geometry_msgs/msg/TransformStamped"](
                header=h,
                child_frame_id="tip",
                transform=T["geometry_msgs/msg/Transform"](
                    translation=V3(x=POS[i, 0], y=POS[i, 1], z=POS[i, 2]), rotation=q
                ),
            )
            writer.write(c_tf, recv, ser(tf, c_tf.msgtype))
            js = T["sensor_msgs/msg/JointState"](
                header=h,
                name=["a", "b", "c"],
                position=JOINTS[i],
                velocity=2 * JOINTS[i],
                effort=np.zeros(0),
            )
            writer.write(c_js, recv, ser(js, c_js.msgtype))
            layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
            arr = T["std_msgs/msg/Float64MultiArray"](layout=layout, data=ARRAYS[i])
            writer.write(c_arr, recv, ser(arr, c_arr.msgtype))
            bgr = IMAGES[i][..., ::-1].reshape(-1).copy()
            img = T["sensor_msgs/msg/Image"](
                header=h, height=4, width=6, encoding="bgr8", is_bigendian=0, step=18, data=bgr
            )
            writer.write(c_img, recv, ser(img, c_img.msgtype))
            writer.write(c_str, recv, ser(T["std_msgs/msg/String"](data="hi"), c_str.msgtype))
        roi = T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        K = np.array([500.0, 0, 3, 0, 510.0, 2, 0, 0, 1])
        info = dict(
            header=header(int(STAMPS[0]), "cam"),
            height=4,
            width=6,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
        )
        if ros1:
            info.update(D=np.array([0.1, -0.01, 0, 0, 0]), K=K, R=np.eye(3).ravel(), P=np.zeros(12))
        else:
            info.update(d=np.array([0.1, -0.01, 0, 0, 0]), k=K, r=np.eye(3).ravel(), p=np.zeros(12))
        msg = T["sensor_msgs/msg/CameraInfo"](**info)
        writer.write(c_info, int(STAMPS[0]), ser(msg, c_info.msgtype))
    return path


TOPICS = {
    "mag": "/mag",
    "pose": "/pose",
    "tf": "/tf_tip",
    "joints": "/joints",
    "arr": "/arr",
    "image": "/image",
    "info": "/info",
}


@pytest.mark.parametrize("kind", ["ros1", "mcap", "sqlite3"])
def test_a_native_bag_reads_back_to_the_bit(tmp_path, kind):
    path = _native_bag(tmp_path / ("run.bag" if kind == "ros1" else "run"), kind)
    got = read_topics(path, TOPICS)
    for name, s in got.items():
        # header stamps; Float64MultiArray has no header: the receive time
        ns = STAMPS[: len(s)] + (500 if name == "arr" else 0)
        np.testing.assert_array_equal(s.stamp_ns, ns)
        np.testing.assert_array_equal(s.t, ns / 1e9)
    np.testing.assert_array_equal(got["mag"].values, FIELDS)
    assert got["mag"].kind == "magnetic_field" and got["mag"].frame_id == "sensor_0"
    expected = np.tile(np.eye(4), (N, 1, 1))
    expected[:, :3, :3] = ck.io.quaternion_to_matrix(QUATS)
    expected[:, :3, 3] = POS
    np.testing.assert_array_equal(got["pose"].values, expected)
    np.testing.assert_array_equal(got["tf"].values, expected)
    # and the rotation is the quaternion's (an independent reference)
    from scipy.spatial.transform import Rotation

    np.testing.assert_allclose(
        got["pose"].values[:, :3, :3], Rotation.from_quat(QUATS).as_matrix(), atol=1e-14
    )
    js = got["joints"]
    np.testing.assert_array_equal(js.values, JOINTS)
    np.testing.assert_array_equal(js.velocity, 2 * JOINTS)
    assert js.effort is None and js.names == ("a", "b", "c")
    np.testing.assert_array_equal(got["arr"].values, ARRAYS)
    frames = got["image"].values
    assert len(frames) == N
    np.testing.assert_array_equal(frames[3], IMAGES[3])  # one frame, decoded on demand
    np.testing.assert_array_equal(frames[1:5], IMAGES[1:5])
    chunks = list(frames.chunks(3))
    assert [len(i) for i, _ in chunks] == [3, 3, 1]
    np.testing.assert_array_equal(np.concatenate([f for _, f in chunks]), IMAGES)
    cam = got["info"].camera
    np.testing.assert_array_equal(cam.K, [[500.0, 0, 3], [0, 510.0, 2], [0, 0, 1]])
    np.testing.assert_array_equal(cam.dist, [0.1, -0.01, 0, 0, 0])
    assert cam.image_size == (6, 4)


def _our_series():
    t = STAMPS / 1e9
    P = np.tile(np.eye(4), (N, 1, 1))
    P[:, :3, :3] = ck.io.quaternion_to_matrix(QUATS)
    P[:, :3, 3] = POS
    return {
        "/mag": Series(t, FIELDS, "magnetic_field", stamp_ns=STAMPS, frame_id="s0"),
        "/tip": Series(t, P, "pose", stamp_ns=STAMPS, frame_id="world"),
        "/joints": Series(
            t, JOINTS, "joint_state", stamp_ns=STAMPS, names=("a", "b", "c"), velocity=JOINTS
        ),
        "/arr": Series(t, ARRAYS, "vector", stamp_ns=STAMPS),
        "/image": Series(t, IMAGES, "image", stamp_ns=STAMPS),
    }


@pytest.mark.parametrize("fmt", ["mcap", "sqlite3", "ros1"])
def test_write_then_read_round_trips(tmp_path, fmt):
    series = _our_series()
    path = write_topics(tmp_path / ("out.bag" if fmt == "ros1" else "out"), series, format=fmt)
    got = read_topics(path, {k: k for k in series})
    for topic, s in series.items():
        g = got[topic]
        assert g.kind == s.kind and g.frame_id == s.frame_id
        np.testing.assert_array_equal(g.stamp_ns, s.stamp_ns)
        if s.kind == "image":
            np.testing.assert_array_equal(g.values[:], s.values)
        elif s.kind == "pose":  # through a quaternion: exact to rounding
            np.testing.assert_allclose(g.values, s.values, atol=1e-15)
        else:
            np.testing.assert_array_equal(g.values, s.values)
    np.testing.assert_array_equal(got["/joints"].velocity, JOINTS)


def test_mcap_is_the_default_format(tmp_path):
    path = write_topics(tmp_path / "default", {"/arr": _our_series()["/arr"]})
    assert list(path.glob("*.mcap"))


def test_csv_round_trip_and_mixed_rates(tmp_path):
    t_fast, t_slow = np.arange(6) * 0.01, np.arange(3) * 0.02 + 0.005
    fast = Series(t_fast, np.arange(12.0).reshape(6, 2), "vector")
    slow = Series(t_slow, np.arange(3.0)[:, None] * 0.5, "vector")
    path = write_topics(tmp_path / "run.csv", {"fast": fast, "slow": slow}, format="csv")
    got = read_topics(path, {"f": "fast", "s": "slow"})
    np.testing.assert_array_equal(got["f"].values, fast.values)
    np.testing.assert_array_equal(got["f"].t, t_fast)
    np.testing.assert_array_equal(got["s"].values, slow.values)
    np.testing.assert_array_equal(got["s"].t, t_slow)
    # a hand-written CSV with named columns
    (tmp_path / "hand.csv").write_text("t,tip.x,tip.y,pull\n0.0,1,2,5\n0.1,3,4,\n0.2,5,6,7\n")
    got = read_topics(
        tmp_path / "hand.csv", {"tip": "tip", "pull": "pull", "both": ["tip.y", "pull"]}
    )
    np.testing.assert_array_equal(got["tip"].values, [[1, 2], [3, 4], [5, 6]])
    assert got["tip"].names == ("tip.x", "tip.y")
    np.testing.assert_array_equal(got["pull"].t, [0.0, 0.2])
    np.testing.assert_array_equal(got["both"].values, [[2, 5], [6, 7]])


def test_missing_topic_wrong_type_and_damage_are_named(tmp_path):
    path = _native_bag(tmp_path / "run.bag", "ros1")
    with pytest.raises(RecordingError, match=r"run\.bag: no topic '/nope' \(tip\)"):
        read_topics(path, {"tip": "/nope"})
    with pytest.raises(RecordingError, match=r"'/chatter' \(talk\) has type std_msgs/msg/String"):
        read_topics(path, {"talk": "/chatter"})
    with pytest.raises(
        RecordingError, match=r"'/mag' \(tip\) holds .*MagneticField.*not the expected pose"
    ):
        read_topics(path, {"tip": "/mag"}, expect={"tip": "pose"})
    data = path.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=r"cut\.bag"):
        read_topics(cut, {"mag": "/mag"})
    (tmp_path / "garbage.bag").write_bytes(b"not a bag at all")
    with pytest.raises(RecordingError, match=r"garbage\.bag"):
        read_topics(tmp_path / "garbage.bag", {"mag": "/mag"})
    with pytest.raises(FileNotFoundError, match=r"absent\.bag"):
        read_topics(tmp_path / "absent.bag", {"mag": "/mag"})
    (tmp_path / "bad.csv").write_text("time,x\n0,1\n")
    with pytest.raises(RecordingError, match=r"bad\.csv: no 't' column"):
        read_topics(tmp_path / "bad.csv", {"x": "x"})


def test_a_failed_write_leaves_nothing(tmp_path):
    bad = dict(_our_series())
    frames = np.zeros((N, 4, 6, 3), np.uint8)
    bad["/image"] = Series(STAMPS / 1e9, frames, "image", stamp_ns=STAMPS)
    bad["/image"].values[3] = 0  # fine so far; now make one frame unwritable
    object.__setattr__(bad["/image"], "values", list(frames[:3]) + ["not an image"] * (N - 3))
    target = tmp_path / "never"
    with pytest.raises(ValueError):
        write_topics(target, bad)
    assert not target.exists() and not list(tmp_path.iterdir())
    with pytest.raises(FileExistsError):
        write_topics(tmp_path, {"/arr": _our_series()["/arr"]})
