"""Where continuumkit keeps compiled code between processes (no JAX or numba import here, so
the command line and the numba kernels can ask without paying for them).

- XLA programs: ``$XDG_CACHE_HOME/continuumkit/jax`` or ``~/.cache/continuumkit/jax`` on Linux,
  ``~/Library/Caches/continuumkit/jax`` on macOS, ``%LOCALAPPDATA%\\continuumkit\\jax`` on
  Windows (see [`continuumkit.runtime`][continuumkit.runtime]);
- numba kernels: the ``numba`` folder beside it (see [`continuumkit.native`][continuumkit.native]).

``CONTINUUMKIT_CACHE_DIR`` moves both (XLA programs in the folder itself, numba kernels in its
``numba`` subfolder); ``off`` (or ``0``, ``false``, ``no``, ``none``, empty) disables both.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["CACHE_ENV", "default_cache_dir", "native_dir", "requested_dir"]

#: environment variable that moves (a path) or disables (``off``) the compilation caches
CACHE_ENV = "CONTINUUMKIT_CACHE_DIR"

_OFF = {"", "off", "0", "false", "no", "none"}


def default_cache_dir() -> Path:
    """The platform's per-user cache folder for continuumkit's XLA programs."""
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "continuumkit" / "jax"


def requested_dir(environ=None) -> Path | None:
    """The XLA cache folder the environment asks for (None: caching off)."""
    environ = os.environ if environ is None else environ
    value = environ.get(CACHE_ENV)
    if value is None:
        return default_cache_dir()
    if value.strip().lower() in _OFF:
        return None
    return Path(value).expanduser()


def native_dir(environ=None) -> Path | None:
    """The numba kernel cache folder the environment asks for (None: caching off)."""
    environ = os.environ if environ is None else environ
    folder = requested_dir(environ)
    if folder is None:
        return None
    if environ.get(CACHE_ENV) is None:
        return folder.parent / "numba"
    return folder / "numba"
