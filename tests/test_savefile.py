"""The one save format: every saver writes a kind and a version, atomically; a file of another
kind is refused by name; files from before the kind entry still load."""

import numpy as np
import pytest

from continuumkit.dynamics import CableRobotParameters
from continuumkit.savefile import read_npz, write_npz


def _savers(tmp_path):
    from continuumkit.dynamics import GPFriction
    from continuumkit.learning import OGPoE
    from continuumkit.localization import MagnetometerCalibration

    rng = np.random.default_rng(0)
    q, qd, pull = rng.normal(size=(3, 40))
    gp = GPFriction.fit(q, qd, pull, 2.0 * qd, max_iter=10)
    x = rng.uniform(-1, 1, (40, 1))
    model = OGPoE(num_inducing=5, cluster_size=1.0, max_iter=5).fit(x, np.sin(3 * x[:, 0]))
    cal = MagnetometerCalibration(np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 3)), np.zeros(3), 0.0)
    return {
        "cable-parameters": (CableRobotParameters(), CableRobotParameters.load),
        "gp-friction": (gp, GPFriction.load),
        "ogpoe": (model, OGPoE.load),
        "magnetometer-calibration": (cal, MagnetometerCalibration.load),
    }


def test_every_saver_writes_its_kind_and_refuses_the_others(tmp_path):
    savers = _savers(tmp_path)
    paths = {}
    for kind, (obj, _) in savers.items():
        paths[kind] = obj.save(tmp_path / kind)  # no suffix: .npz appended
        assert paths[kind] == tmp_path / f"{kind}.npz" and paths[kind].is_file()
        with read_npz(paths[kind]) as f:
            assert str(f.array("format", (), dtype="str")) == kind
            assert "format_version" in f
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{k}.npz" for k in savers)
    for kind, (_, load) in savers.items():
        load(paths[kind])  # its own kind loads
        other = next(k for k in savers if k != kind)
        with pytest.raises(ValueError, match=rf"{other}\.npz.*'{other}' file, not '{kind}'"):
            load(paths[other])


def test_a_file_from_before_the_kind_entry_still_loads(tmp_path):
    path = CableRobotParameters(cable_stiffness=4000.0).save(tmp_path / "p.npz")
    with np.load(path) as d:
        np.savez(tmp_path / "old.npz", **{k: d[k] for k in d.files if k != "format"})
    assert CableRobotParameters.load(tmp_path / "old.npz").cable_stiffness == 4000.0


def test_write_is_atomic_and_guards_the_header(tmp_path):
    write_npz(tmp_path / "a.npz", "thing", 3, x=np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]  # no temporary file left
    with read_npz(tmp_path / "a.npz") as f:
        assert f.header("thing", 3) == 3
        with pytest.raises(ValueError, match="format version 3 is not supported"):
            f.header("thing", 2)
    with pytest.raises(ValueError, match="header"):
        write_npz(tmp_path / "b.npz", "thing", 1, format_version=np.asarray(2))


@pytest.mark.parametrize(
    ("content", "what"),
    [
        (b"this is not a saved model\n" * 4, "neither the zip header"),
        (b"", "neither the zip header"),
        (b"PK\x03\x04 truncated", "not a readable .npz"),
    ],
)
def test_a_junk_file_is_named_without_numpys_pickle_hint(tmp_path, content, what):
    path = tmp_path / "junk.npz"
    path.write_bytes(content)

    def opened(p):
        with read_npz(p):
            pass

    for load in (opened, CableRobotParameters.load):
        with pytest.raises(ValueError, match=what) as err:
            load(path)
        message = str(err.value)
        assert message.startswith(str(path)) and "pickle" not in message


def test_an_npz_entry_of_pickled_objects_is_refused_without_the_hint(tmp_path):
    path = tmp_path / "objects.npz"
    np.savez(path, format=np.array("ogpoe"), format_version=np.asarray(1), x=np.array([{}, 1]))
    with read_npz(path) as f, pytest.raises(ValueError, match="pickled Python objects") as err:
        f.array("x")
    assert "allow_pickle" not in str(err.value) and str(err.value).startswith(str(path))
