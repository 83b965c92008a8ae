"""The package's one save format: every ``save`` writes, and every ``load`` reads, one ``.npz``.

Format: a NumPy ``.npz`` (never pickled objects) whose entry ``format`` names the kind of file
(``"ogpoe"``, ``"cable-parameters"``, ``"gp-friction"``, ``"magnetometer-calibration"``) and
whose entry ``format_version`` is the version of that kind's layout; the other entries are the
kind's arrays. `write_npz` writes atomically (a temporary file renamed into place, so a
reader never sees half a file) and appends ``.npz`` to a path without it, as NumPy does.

A saved file can be truncated, corrupt, written by another program, by a newer version, or edited
by hand. Every problem is reported as a ``ValueError`` (``FileNotFoundError`` for a missing file)
whose message starts with the file's path and names the entry that is wrong, before any of it is
used: a model that loads is a model that predicts. Files written before the ``format`` entry
existed (same version, no kind) are still read.
"""

from __future__ import annotations

import contextlib
import os
import zipfile
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

__all__ = ["NpzReader", "check_version", "read_npz", "write_npz"]


class NpzReader:
    """The arrays of one opened ``.npz``, each fetched with its checks (see `read_npz`)."""

    def __init__(self, path: Path, data):
        self.path = path
        self._data = data

    def fail(self, message: str) -> ValueError:
        """A ValueError whose message starts with the file's path."""
        return ValueError(f"{self.path}: {message}")

    def __contains__(self, key: str) -> bool:
        return key in self._data.files

    def array(
        self,
        key: str,
        shape: Sequence[int | None] | None = None,
        *,
        dtype: str = "float",
        finite: bool = True,
        positive: bool = False,
        nonnegative: bool = False,
    ) -> np.ndarray:
        """Entry ``key`` checked: ``shape`` (None entries are free), kind, finiteness, sign."""
        if key not in self._data.files:
            raise self.fail(f"entry {key!r} is missing (not a complete file of this kind)")
        try:
            a = self._data[key]
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise self.fail(f"entry {key!r} cannot be read ({_no_pickle_hint(exc)})") from None
        if dtype == "float":
            if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
                raise self.fail(f"entry {key!r} must be numeric, got dtype {a.dtype}")
            a = a.astype(np.float64, copy=False)
        elif dtype == "int":
            if not np.issubdtype(a.dtype, np.integer):
                raise self.fail(f"entry {key!r} must be integers, got dtype {a.dtype}")
        elif dtype == "str":
            if a.dtype.kind != "U":
                raise self.fail(f"entry {key!r} must be text, got dtype {a.dtype}")
            return a
        if shape is not None:
            ok = a.ndim == len(shape) and all(
                w is None or s == w for s, w in zip(a.shape, shape, strict=False)
            )
            if not ok:
                want = "(" + ", ".join("*" if w is None else str(w) for w in shape) + ")"
                raise self.fail(f"entry {key!r} must have shape {want}, got {a.shape}")
        if finite and not np.all(np.isfinite(a)):
            raise self.fail(f"entry {key!r} must be finite (it holds NaN or infinity)")
        if positive and not np.all(a > 0):
            raise self.fail(f"entry {key!r} must be > 0")
        if nonnegative and not np.all(a >= 0):
            raise self.fail(f"entry {key!r} must be >= 0")
        return a

    def header(self, kind: str, supported: int) -> int:
        """Check the file's kind (entry ``format``, when present) and its ``format_version``."""
        if "format" in self:
            found = str(self.array("format", (), dtype="str"))
            if found != kind:
                raise self.fail(f"a continuumkit {found!r} file, not {kind!r}")
        return self.version("format_version", supported)

    def version(self, key: str, supported: int) -> int:
        """The file's format version, a ValueError naming it when it is not ``supported``."""
        if key not in self._data.files:
            raise self.fail(f"no {key!r}: not a file written by continuumkit")
        v = self._data[key]
        if v.shape != () or not np.issubdtype(v.dtype, np.integer):
            raise self.fail(f"{key!r} must be an integer, got {v!r}")
        return check_version(self.path, int(v), supported)


def _no_pickle_hint(exc: Exception) -> str:
    """NumPy's reason for refusing to load, without its hint to load pickles unsafely."""
    text = str(exc)
    if "allow_pickle" in text or "pickled" in text:
        return "it holds pickled Python objects, which saved state never does"
    return text


def check_version(path, version, supported: int) -> int:
    """``version`` if it is ``supported``; a ValueError naming the file and both versions."""
    if version != supported:
        newer = ""
        if isinstance(version, int) and version > supported:
            newer = " (written by a newer continuumkit?)"
        raise ValueError(
            f"{path}: format version {version} is not supported{newer}; this version reads "
            f"format {supported}"
        )
    return version


@contextlib.contextmanager
def read_npz(path) -> Iterator[NpzReader]:
    """Open ``path`` as an ``.npz`` written by ``numpy.savez`` (never unpickling anything).

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file is not a readable ``.npz`` (truncated, corrupt, another format);
            the message starts with the path.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    with open(path, "rb") as fh:
        magic = fh.read(6)
    # NumPy takes a file that is neither a zip nor an .npy for a pickle and suggests
    # allow_pickle=True, which no saved state needs: name what the file is instead
    if not magic.startswith((b"PK\x03\x04", b"PK\x05\x06", b"\x93NUMPY")):
        raise ValueError(
            f"{path}: not a readable .npz file (it starts with neither the zip header of an "
            f".npz nor the header of an .npy: {magic!r})"
        )
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a readable .npz file ({_no_pickle_hint(exc)})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: a single .npy array, not an .npz file of saved state")
    with data:
        yield NpzReader(path, data)


def write_npz(path, kind: str, version: int, **arrays) -> Path:
    """Write ``arrays`` to one ``.npz`` of the given kind and format version (module docstring).

    Returns:
        the path written (``.npz`` appended when ``path`` has another suffix or none).
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    for key in ("format", "format_version"):
        if key in arrays:
            raise ValueError(f"{key!r} is the header's entry, not an array of the file")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, format=np.array(kind), format_version=np.asarray(version), **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
