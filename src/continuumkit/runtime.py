"""Process-wide JAX settings: float64 and the persistent compilation cache.

Every JAX-using part of continuumkit imports this module first, so the settings hold before the
first program is traced:

- ``jax_enable_x64``: every model here is written and tested in double precision.
- A persistent compilation cache, on by default, in the user's cache directory
  (``$XDG_CACHE_HOME/continuumkit/jax`` or ``~/.cache/continuumkit/jax`` on Linux,
  ``~/Library/Caches/continuumkit/jax`` on macOS, ``%LOCALAPPDATA%\\continuumkit\\jax`` on
  Windows). XLA compilation is most of a fresh process's first call (seconds for a CTR solve);
  with the cache, a second process loads the compiled programs from disk instead.

The environment variable ``CONTINUUMKIT_CACHE_DIR`` overrides the folder; ``off`` (or ``0``,
``false``, ``none``, empty) disables the cache. A cache folder the user gave JAX itself
(``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``) is left alone. ``continuumkit warmup`` fills
the cache ahead of time.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax

from continuumkit.cachedir import CACHE_ENV, default_cache_dir, requested_dir

__all__ = ["CACHE_ENV", "CompileCounter", "cache_dir", "configure", "default_cache_dir"]

# Programs that compile faster than this are not written to disk. JAX's default, 1 s, skips most
# of this library's programs, which compile in 0.01-1 s each and add up at start-up: the 127
# programs of ``continuumkit warmup --only 'lib:*'`` take 3 MB on disk with every one cached.
_MIN_COMPILE_TIME_S = 0.0


def cache_dir() -> Path | None:
    """The compilation cache folder in use, or None when the cache is off."""
    value = jax.config.jax_compilation_cache_dir
    return Path(value) if value else None


_configured = False


def configure(environ=None) -> Path | None:
    """Apply the settings (idempotent); return the cache folder in use, or None.

    Args:
        environ: mapping to read ``CONTINUUMKIT_CACHE_DIR`` from (default ``os.environ``).
    """
    global _configured
    environ = os.environ if environ is None else environ
    jax.config.update("jax_enable_x64", True)
    if _configured:
        return cache_dir()
    _configured = True
    if jax.config.jax_compilation_cache_dir:  # the user configured JAX's cache: keep theirs
        return cache_dir()
    folder = requested_dir(environ)
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # read-only home, no permission: run without a cache rather than fail
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", _MIN_COMPILE_TIME_S)
    return folder


configure()


class CompileCounter:
    """Count the XLA programs built while a block runs, from JAX's own compile events.

    ``programs`` counts lowerings to XLA (every jit cache miss in this process, whether the
    persistent cache then has the binary or not); ``cache_hits`` those whose binary came from
    the persistent cache, and ``backend_compiles`` those the XLA compiler had to build. Use it
    to check that a loop reaches a steady state with no new programs::

        with CompileCounter() as compiles:
            estimator.update(...)
        assert compiles.programs == 0
    """

    _LOWERING = "/jax/core/compile/jaxpr_to_mlir_module_duration"
    _BACKEND = "/jax/core/compile/backend_compile_duration"  # a compile or a cache load
    _HIT = "/jax/compilation_cache/cache_hits"

    def __init__(self) -> None:
        self.programs = 0
        self.cache_hits = 0
        self._backend = 0
        #: seconds spent lowering and compiling (or loading) inside the block
        self.seconds = 0.0

    @property
    def backend_compiles(self) -> int:
        return self._backend - self.cache_hits

    def _on_duration(self, event: str, duration: float, **_) -> None:
        if event == self._LOWERING:
            self.programs += 1
            self.seconds += duration
        elif event == self._BACKEND:
            self._backend += 1
            self.seconds += duration

    def _on_event(self, event: str, **_) -> None:
        if event == self._HIT:
            self.cache_hits += 1

    def __enter__(self) -> CompileCounter:
        jax.monitoring.register_event_duration_secs_listener(self._on_duration)
        jax.monitoring.register_event_listener(self._on_event)
        return self

    def __exit__(self, *exc) -> None:
        from jax._src import monitoring as _monitoring

        # public since JAX 0.5; older versions only have the private spellings
        unregister_duration = getattr(
            jax.monitoring,
            "unregister_event_duration_listener",
            getattr(_monitoring, "_unregister_event_duration_listener_by_callback", None),
        )
        unregister_event = getattr(
            jax.monitoring,
            "unregister_event_listener",
            getattr(_monitoring, "_unregister_event_listener_by_callback", None),
        )
        unregister_duration(self._on_duration)
        unregister_event(self._on_event)
