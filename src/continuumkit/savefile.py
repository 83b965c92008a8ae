"""Reading saved state back safely: one ``.npz`` reader for every ``load`` of the package.

A saved file can be truncated, corrupt, written by another program, by a newer version, or edited
by hand. Every problem is reported as a ``ValueError`` (``FileNotFoundError`` for a missing file)
whose message starts with the file's path and names the entry that is wrong, before any of it is
used: a model that loads is a model that predicts.
"""

from __future__ import annotations

import contextlib
import zipfile
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

__all__ = ["NpzReader", "read_npz"]


class NpzReader:
    """The arrays of one opened ``.npz``, each fetched with its checks (see :func:`read_npz`)."""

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
            raise self.fail(f"entry {key!r} cannot be read ({exc})") from None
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

    def version(self, key: str, supported: int) -> int:
        """The file's format version, a ValueError naming it when it is not ``supported``."""
        if key not in self._data.files:
            raise self.fail(f"no {key!r}: not a file written by continuumkit")
        v = self._data[key]
        if v.shape != () or not np.issubdtype(v.dtype, np.integer):
            raise self.fail(f"{key!r} must be an integer, got {v!r}")
        return check_version(self.path, int(v), supported)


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
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a readable .npz file ({exc})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: a single .npy array, not an .npz file of saved state")
    with data:
        yield NpzReader(path, data)
