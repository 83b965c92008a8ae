"""SARCOS loader: instructions when absent, registration, checksum recording and verification."""

import numpy as np
import pytest
from scipy.io import savemat

from continuumkit import datasets
from continuumkit.cli import main


@pytest.fixture
def data_home(tmp_path, monkeypatch):
    monkeypatch.setenv("CONTINUUMKIT_DATA", str(tmp_path / "home"))
    # small stand-ins for the release's 44,484 and 4,449 rows
    monkeypatch.setattr(datasets, "SARCOS_SHAPES", {"train": (30, 28), "test": (7, 28)})
    return tmp_path


def _fake_sarcos(folder, n_train=30, n_test=7):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    savemat(folder / "sarcos_inv.mat", {"sarcos_inv": rng.standard_normal((n_train, 28))})
    savemat(folder / "sarcos_inv_test.mat", {"sarcos_inv_test": rng.standard_normal((n_test, 28))})
    return folder


def test_absent_files_say_how_to_get_them(data_home):
    with pytest.raises(datasets.DatasetNotFoundError, match="continuumkit data sarcos"):
        datasets.sarcos()


def test_register_load_and_checksum(data_home):
    folder = _fake_sarcos(data_home / "files")
    datasets.register_sarcos(folder)
    d = datasets.sarcos()
    assert d.X_train.shape == (30, 21) and d.torque_test.shape == (7, 7)
    y, yt = d.target(1)
    assert np.array_equal(y, d.torque_train[:, 0]) and yt.shape == (7,)
    assert (folder / "sarcos.sha256.json").exists()
    # a changed file no longer matches the recorded sha256
    savemat(folder / "sarcos_inv.mat", {"sarcos_inv": np.zeros((30, 28))})
    with pytest.raises(ValueError, match="sha256"):
        datasets.sarcos()


def test_wrong_columns_rejected(data_home):
    folder = data_home / "bad"
    folder.mkdir()
    savemat(folder / "sarcos_inv.mat", {"sarcos_inv": np.zeros((5, 27))})
    savemat(folder / "sarcos_inv_test.mat", {"sarcos_inv_test": np.zeros((5, 27))})
    with pytest.raises(ValueError, match="28 columns"):
        datasets.register_sarcos(folder)


def test_cli_data_sarcos(data_home, capsys):
    assert main(["data", "sarcos", "--path", str(data_home / "missing")]) == 2
    assert "lacks" in capsys.readouterr().err
    folder = _fake_sarcos(data_home / "ok")
    assert main(["data", "sarcos", "--path", str(folder)]) == 0


def test_wrong_files_first_do_not_poison_the_record(data_home):
    folder = data_home / "later_right"
    folder.mkdir()
    savemat(folder / "sarcos_inv.mat", {"sarcos_inv": np.zeros((12, 28))})
    savemat(folder / "sarcos_inv_test.mat", {"sarcos_inv_test": np.zeros((7, 28))})
    with pytest.raises(ValueError, match="expected 30 rows"):
        datasets.register_sarcos(folder)
    with pytest.raises(ValueError, match="expected 30 rows"):
        datasets.sarcos(folder)
    assert not (folder / "sarcos.sha256.json").exists()
    _fake_sarcos(folder)  # the right files now
    datasets.register_sarcos(folder)
    assert datasets.sarcos().X_train.shape == (30, 21)


def test_files_with_nan_are_refused(data_home):
    folder = _fake_sarcos(data_home / "nan")
    a = np.zeros((30, 28))
    a[3, 4] = np.nan
    savemat(folder / "sarcos_inv.mat", {"sarcos_inv": a})
    with pytest.raises(ValueError, match="NaN"):
        datasets.register_sarcos(folder)


def test_downloads_use_https():
    assert datasets._BASE_URL.startswith("https://")
