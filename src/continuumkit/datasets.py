"""Data sets: SARCOS inverse dynamics (Vijayakumar & Schaal 2000; Rasmussen & Williams 2006).

SARCOS is two MATLAB files published with "Gaussian Processes for Machine Learning":
``sarcos_inv.mat`` (44,484 x 28) and ``sarcos_inv_test.mat`` (4,449 x 28); columns 1-21 are the
inputs (7 joint positions, velocities, accelerations), columns 22-28 the 7 joint torques.

Where the files are looked for, in order: the ``path`` argument; the folder registered with
``continuumkit data sarcos --path P``; ``$CONTINUUMKIT_DATA/sarcos`` (default
``~/.cache/continuumkit/sarcos``).

Integrity: the files are fetched over https, and a folder is accepted only once both files parse
and have the release's shapes (`SARCOS_SHAPES`). Only then is their sha256 written to
``sarcos.sha256.json`` beside them (a folder of wrong files therefore never records anything),
and every later load verifies it. The release's own hashes are not pinned in the code: this
project could not download the files when it was written (no network); pin them yourself with
``$CONTINUUMKIT_SARCOS_SHA256_TRAIN`` / ``..._TEST``, which take precedence over the record.
"""

from __future__ import annotations

import hashlib
import json
import os
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "SARCOS_FILES",
    "SARCOS_SHAPES",
    "DatasetNotFoundError",
    "SarcosData",
    "fetch_sarcos",
    "sarcos",
]

_BASE_URL = "https://gaussianprocess.org/gpml/data/"
#: split -> (file name, MATLAB variable)
SARCOS_FILES = {
    "train": ("sarcos_inv.mat", "sarcos_inv"),
    "test": ("sarcos_inv_test.mat", "sarcos_inv_test"),
}
#: split -> (rows, columns) of the published release
SARCOS_SHAPES = {"train": (44484, 28), "test": (4449, 28)}
_CHECKSUMS = "sarcos.sha256.json"
_REGISTRY = "sarcos_location.json"


class DatasetNotFoundError(FileNotFoundError):
    """The data files are not on this machine; the message says how to get them."""


@dataclass(frozen=True)
class SarcosData:
    X_train: np.ndarray  # (44484, 21)
    torque_train: np.ndarray  # (44484, 7)
    X_test: np.ndarray  # (4449, 21)
    torque_test: np.ndarray  # (4449, 7)
    source: Path

    def target(self, joint: int = 1):
        """(y_train, y_test) for 1-based ``joint``."""
        if not 1 <= int(joint) <= 7:
            raise ValueError(f"joint must be 1..7, got {joint}")
        return self.torque_train[:, joint - 1], self.torque_test[:, joint - 1]


def data_home() -> Path:
    """``$CONTINUUMKIT_DATA`` or ``~/.cache/continuumkit``."""
    env = os.environ.get("CONTINUUMKIT_DATA")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "continuumkit"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _candidates(path):
    if path is not None:
        yield Path(path).expanduser()
        return
    reg = data_home() / _REGISTRY
    if reg.exists():
        yield Path(json.loads(reg.read_text())["path"])
    yield data_home() / "sarcos"


def _how_to_get() -> str:
    return (
        "SARCOS files not found. Get them with `continuumkit data sarcos` (downloads "
        f"{_BASE_URL}sarcos_inv.mat and sarcos_inv_test.mat into {data_home() / 'sarcos'}), or "
        "download them yourself and run `continuumkit data sarcos --path FOLDER`, or set "
        "CONTINUUMKIT_DATA to a folder containing sarcos/."
    )


def _verify(folder: Path, record: bool) -> None:
    sums_file = folder / _CHECKSUMS
    sums = json.loads(sums_file.read_text()) if sums_file.exists() else {}
    for split, (name, _) in SARCOS_FILES.items():
        digest = _sha256(folder / name)
        pinned = os.environ.get(f"CONTINUUMKIT_SARCOS_SHA256_{split.upper()}") or sums.get(name)
        if pinned and pinned != digest:
            raise ValueError(
                f"{folder / name}: sha256 {digest} does not match the expected {pinned}; "
                "the file is corrupt or not the SARCOS release"
            )
        sums[name] = digest
    if record:
        sums_file.write_text(json.dumps(sums, indent=1))


def _load(folder: Path) -> SarcosData:
    from scipy.io import loadmat

    arrays = {}
    for split, (name, var) in SARCOS_FILES.items():
        mat = loadmat(folder / name)
        if var not in mat:
            raise ValueError(f"{folder / name} has no variable {var!r}")
        a = np.asarray(mat[var], dtype=float)
        rows, cols = SARCOS_SHAPES[split]
        if a.ndim != 2 or a.shape[1] != cols:
            raise ValueError(f"{folder / name}: expected {cols} columns, got shape {a.shape}")
        if a.shape[0] != rows:
            raise ValueError(
                f"{folder / name}: expected {rows} rows (the published release), got {a.shape[0]}"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{folder / name}: holds NaN or infinite values")
        arrays[split] = a
    tr, te = arrays["train"], arrays["test"]
    return SarcosData(tr[:, :21], tr[:, 21:], te[:, :21], te[:, 21:], folder)


def sarcos(path=None) -> SarcosData:
    """Load SARCOS (verifying the recorded sha256); raises `DatasetNotFoundError` with
    instructions when the files are absent. Never downloads by itself."""
    for folder in _candidates(path):
        if all((folder / name).exists() for name, _ in SARCOS_FILES.values()):
            data = _load(folder)  # parse and check shapes before any checksum is recorded
            _verify(folder, record=not (folder / _CHECKSUMS).exists())
            return data
    raise DatasetNotFoundError(_how_to_get())


def register_sarcos(path) -> Path:
    """Record a folder that holds the two SARCOS files (and their sha256)."""
    folder = Path(path).expanduser().resolve()
    missing = [n for n, _ in SARCOS_FILES.values() if not (folder / n).exists()]
    if missing:
        raise DatasetNotFoundError(f"{folder} lacks {', '.join(missing)}. " + _how_to_get())
    _load(folder)  # readable and of the right shape, before anything is recorded
    _verify(folder, record=True)
    data_home().mkdir(parents=True, exist_ok=True)
    (data_home() / _REGISTRY).write_text(json.dumps({"path": str(folder)}))
    return folder


def fetch_sarcos(folder=None, base_url: str = _BASE_URL) -> Path:
    """Download the two files (if absent) into ``folder`` (default ``data_home()/sarcos``),
    record and check their sha256."""
    folder = Path(folder).expanduser() if folder else data_home() / "sarcos"
    folder.mkdir(parents=True, exist_ok=True)
    for name, _ in SARCOS_FILES.values():
        target = folder / name
        if target.exists():
            continue
        tmp = target.with_suffix(".part")
        try:
            with urllib.request.urlopen(base_url + name, timeout=60) as r, open(tmp, "wb") as fh:
                while chunk := r.read(1 << 20):
                    fh.write(chunk)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise DatasetNotFoundError(
                f"could not download {base_url + name}: {exc}. " + _how_to_get()
            ) from None
        tmp.rename(target)
    _load(folder)
    _verify(folder, record=True)
    return folder
