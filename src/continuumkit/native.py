"""numba for the CPU kernels: an on-disk cache in continuumkit's cache folder, and an
interpreted twin that answers while the kernels compile elsewhere.

``jit_for(__name__)`` is the decorator a kernel module applies to its functions: ``numba.njit``
(``nogil``; cached unless caching is off) in the module itself, and no decorator at all in the
module's *interpreted twin*, a second copy of the same source run by the Python interpreter.
numba compiles a kernel family like the concentric-tube solver's in ~25 s on one core (its
type inference and lowering, not LLVM's optimisation: ``NUMBA_OPT=0`` saves little), where the
interpreter runs the same code at ~0.1 s per solve and an on-disk cache loads the compiled
kernels in ~0.3 s. `Kernels` serves the twin until the compiled kernels are ready
(compiled by a separate process into the cache, then loaded by a background thread), so a
fresh process's first answer never waits for the compiler.

The cache: [`continuumkit.cachedir.native_dir`][continuumkit.cachedir.native_dir]
(``CONTINUUMKIT_CACHE_DIR`` moves it, ``off`` disables it); a ``NUMBA_CACHE_DIR`` the user set is
left alone (a module that calls another's kernels caches in a versioned subfolder of it, as below).
The folder is applied to continuumkit's own functions only (numba fixes a function's cache location
when it is decorated) and numba's global setting is restored at once. ``continuumkit warmup``
compiles the kernels ahead of time.

A kernel module that calls another's kernels names it (``jit_for(__name__, depends)``,
``Kernels(..., depends=)``): numba's cache checks a function's own source file only, so such a
module is versioned by both sources; it takes those kernels with `kernels_from`, so that its twin
calls the other module's twin. `slp_vectorizer` turns on LLVM's SLP vectorizer
(off in numba by default) for the kernels a warm-up compiles in its block.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.metadata
import importlib.util
import os
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np

from continuumkit.cachedir import native_dir

__all__ = [
    "CACHE_FOLDER",
    "INTERPRETED_SUFFIX",
    "Kernels",
    "compile_into_cache",
    "jit_for",
    "kernels_from",
    "slp_vectorizer",
]


def _usable(folder: Path | None) -> Path | None:
    """The folder if it exists or can be made (a read-only home: no cache rather than fail)."""
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return folder


#: where this process's kernels are cached (None: caching off, or no usable folder)
CACHE_FOLDER = _usable(native_dir())
#: the module-name suffix of an interpreted twin
INTERPRETED_SUFFIX = "__interpreted"


def _identity(fn):
    return fn


def _njit(fn, folder: Path | None = None, versioned: bool = False):
    """numba's njit of fn, cached in ``folder`` when ``versioned`` (None there: not cached),
    else in the user's NUMBA_CACHE_DIR if set, else in CACHE_FOLDER."""
    import numba

    # error_model="numpy": a division by zero gives inf / nan as in NumPy (the root finders
    # treat a non-finite step as no step) instead of raising ZeroDivisionError
    options = {"nogil": True, "error_model": "numpy"}
    saved = numba.config.CACHE_DIR
    target = folder if versioned else (saved or CACHE_FOLDER)
    if target is None:
        return numba.njit(**options)(fn)
    numba.config.CACHE_DIR = str(target)
    try:
        return numba.njit(cache=True, **options)(fn)
    finally:
        numba.config.CACHE_DIR = saved


def _sources_digest(module_names) -> str:
    """A digest of these modules' source files (found without importing them)."""
    digest = hashlib.sha256()
    for name in module_names:
        digest.update(Path(importlib.util.find_spec(name).origin).read_bytes())
    return digest.hexdigest()[:16]


def jit_for(module_name: str, depends: tuple[str, ...] = ()) -> Callable:
    """The kernel decorator for the module named ``module_name``: numba's ``njit``, or the
    identity in an interpreted twin.

    ``depends``: the kernel modules whose kernels these call. numba's cache checks a function's
    own source file only, so such functions are cached in a subfolder named by a digest of
    those modules' sources: a change there compiles them anew instead of loading stale code.
    The subfolder lies in the user's NUMBA_CACHE_DIR when one is set (else in
    `CACHE_FOLDER`); where it cannot be made, these functions are not cached.
    """
    if module_name.endswith(INTERPRETED_SUFFIX):
        return _identity
    if not depends or CACHE_FOLDER is None:
        return _njit
    import numba

    base = Path(numba.config.CACHE_DIR) if numba.config.CACHE_DIR else CACHE_FOLDER
    folder = _usable(base / f"{module_name}.{_sources_digest(depends)}")
    return functools.partial(_njit, folder=folder, versioned=True)


def kernels_from(importer: str, module_name: str, *names: str) -> tuple:
    """The kernels ``names`` of another kernel module, as the module named ``importer`` calls
    them: the compiled ones, or in an interpreted twin those of the other module's twin (a plain
    ``from ... import`` would hand a twin compiled kernels, which compile on the first call)."""
    if importer.endswith(INTERPRETED_SUFFIX):
        module = _twin(module_name)
    else:
        module = importlib.import_module(module_name)
    return tuple(getattr(module, name) for name in names)


def _twin(module_name: str) -> ModuleType:
    """The interpreted twin of a kernel module: its source executed again under another name,
    with every kernel a plain Python function (numba is not imported)."""
    name = module_name + INTERPRETED_SUFFIX
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(
        name, importlib.util.find_spec(module_name).origin
    )
    twin = importlib.util.module_from_spec(spec)
    sys.modules[name] = twin
    spec.loader.exec_module(twin)
    return twin


class _Quiet:
    """A module whose functions run with NumPy's floating-point warnings off."""

    def __init__(self, module: ModuleType):
        self._module = module

    def __getattr__(self, name: str):
        value = getattr(self._module, name)
        if not callable(value):
            return value

        def quiet(*args, **kwargs):
            with np.errstate(all="ignore"):
                return value(*args, **kwargs)

        return quiet


class Kernels:
    """A kernel module served tiered: its interpreted twin until the compiled kernels are ready.

    Args:
        module_name: the kernel module (its functions decorated with `jit_for`).
        warm_up: ``"package.module:function"``, a function called with the compiled module
            that calls every entry kernel once with arguments of the types the library passes,
            so each compiles (or loads from the cache) before it is used.
        depends: the kernel modules whose kernels this module's call (as given to
            `jit_for`): their sources are part of the cache's version.

    `get` returns the compiled module once it is ready, else the twin. Its first call
    loads the kernels at once when the cache holds this source version's, and otherwise starts
    a background thread: with the cache on, that thread runs the compilation in a separate,
    low-priority Python process (`compile_into_cache`; it does not hold this process's
    GIL, and it finishes and fills the cache even when this process exits first; one such
    process at a time per cache folder, by a file lock), and the first call after it has
    finished loads the kernels from the cache; with the cache off, the thread compiles them
    in-process. `wait` blocks until the compiled kernels are ready.
    """

    def __init__(self, module_name: str, warm_up: str, depends: tuple[str, ...] = ()):
        if ":" not in warm_up:
            raise ValueError(f"warm_up must be 'module:function', got {warm_up!r}")
        self._name = module_name
        self._warm_up = warm_up
        self._depends = tuple(depends)
        self._ready = threading.Event()
        self._cached = threading.Event()  # the compiler process has finished
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._compiled: ModuleType | None = None

    @property
    def ready(self) -> bool:
        """Whether the compiled kernels are in use (compiled or loaded in this process)."""
        return self._ready.is_set() and self._error is None

    def _load(self) -> None:
        """Import the compiled module and warm it up (from the cache, or compiling here)."""
        try:
            module = importlib.import_module(self._name)
            _call(self._warm_up, module)
            marker = _marker(self._name, self._depends)
            if marker is not None:
                with contextlib.suppress(OSError):  # a full disk costs a reload, not the kernels
                    marker.touch()
            self._compiled = module
        except BaseException as exc:  # reported by wait(); get() keeps serving the twin
            self._error = exc
        finally:
            self._ready.set()

    def _compile(self) -> None:
        """The background thread: compile into the cache in another process, then leave the
        loading to the next call in the caller's thread (`_take_cached`); with the cache
        off, compile here."""
        marker = _marker(self._name, self._depends)
        if marker is None:
            self._load()
            return
        _compile_elsewhere(self._name, self._warm_up, self._depends)
        self._cached.set()

    def _take_cached(self) -> None:
        # loading takes ~0.4 s in the calling thread; in a background thread it waits for the
        # GIL at each of its thousands of calls into LLVM while interpreted solves hold it
        with self._lock:
            if not self._ready.is_set():
                self._load()

    def start(self) -> None:
        """Start making the compiled kernels ready, once: at once in this thread when the
        cache holds them (~0.4 s), else in a background thread (see the class docstring)."""
        with self._lock:
            if self._thread is not None or self._ready.is_set():
                return
            marker = _marker(self._name, self._depends)
            if marker is not None and marker.exists():
                self._load()
                return
            self._thread = threading.Thread(
                target=self._compile, name=f"compile {self._name}", daemon=True
            )
            self._thread.start()

    def get(self) -> ModuleType | _Quiet:
        """The compiled module if ready, else the interpreted twin."""
        if self._compiled is not None:
            return self._compiled
        self.start()
        if self._cached.is_set():
            self._take_cached()
        return self._compiled if self.ready else self.interpreted()

    def compiled(self) -> ModuleType | None:
        """The compiled module if ready, else None (starting to make it ready): for kernels
        whose interpreted form would be too slow, where the caller has a NumPy form."""
        if self._compiled is None:
            self.start()
            if self._cached.is_set():
                self._take_cached()
        return self._compiled if self.ready else None

    def interpreted(self) -> _Quiet:
        """The interpreted twin (the same kernels run by the Python interpreter), its functions
        called under ``np.errstate(all="ignore")``: inf and nan arise as in the compiled code,
        without NumPy's warnings."""
        return _Quiet(_twin(self._name))

    def wait(self) -> ModuleType:
        """The compiled module, compiling (or loading) it first if need be."""
        if self._compiled is not None:  # a solver's every call: no lock
            return self._compiled
        self.start()
        while not self._ready.is_set():
            if self._cached.wait(0.05):
                self._take_cached()
        if self._error is not None:
            raise RuntimeError(f"compiling {self._name} failed") from self._error
        return self._compiled


@contextlib.contextmanager
def slp_vectorizer():
    """LLVM's SLP vectorizer on for the kernels that compile in this block (a warm-up calls
    the kernels that want it here; loading them from the cache needs nothing). numba leaves it
    off by default since LLVM miscompiled some code with it (numba PR 8852), so a kernel
    compiled this way is tested against a scalar form to the bit. The setting is numba's
    global one, restored at once: a function compiled meanwhile in another thread gets it
    too."""
    import numba

    saved = numba.config.SLP_VECTORIZE
    numba.config.SLP_VECTORIZE = 1
    try:
        yield
    finally:
        numba.config.SLP_VECTORIZE = saved


def _call(ref: str, *args):
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)(*args)


@functools.cache  # the source does not change within a process
def _marker(module_name: str, depends: tuple[str, ...] = ()) -> Path | None:
    """The file that says this source version's kernels are in the cache (None: cache off):
    named by a digest of the kernel module's source, numba's and Python's versions."""
    if CACHE_FOLDER is None:
        return None
    key = _sources_digest((module_name, *depends)).encode()
    key += importlib.metadata.version("numba").encode() + sys.version.encode()
    return CACHE_FOLDER / f"{module_name}.{hashlib.sha256(key).hexdigest()[:16]}.ready"


def _compile_elsewhere(module_name: str, warm_up: str, depends: tuple[str, ...] = ()) -> None:
    """Run `compile_into_cache` in a new Python process and wait for it. Its failure is
    not an error here: the caller then compiles in-process."""
    code = (
        "from continuumkit.native import compile_into_cache\n"
        f"compile_into_cache({module_name!r}, {warm_up!r}, {tuple(depends)!r})\n"
    )
    try:
        subprocess.run(  # the environment is inherited: the same cache folder
            [sys.executable, "-c", code],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # not killed with this process's terminal or group
            check=False,
        )
    except OSError:
        pass


def compile_into_cache(module_name: str, warm_up: str, depends: tuple[str, ...] = ()) -> None:
    """Compile a kernel module into the cache, one process at a time per cache folder (the
    body of the compiler process `Kernels` starts; at low priority where the OS has
    one). A process that finds the kernels already there returns at once."""
    if hasattr(os, "nice"):
        try:
            os.nice(10)
        except OSError:
            pass
    marker = _marker(module_name, tuple(depends))
    if marker is None:
        return
    marker.parent.mkdir(parents=True, exist_ok=True)
    with _exclusive(marker.with_suffix(".lock")):
        if marker.exists():
            return
        _call(warm_up, importlib.import_module(module_name))
        marker.touch()


@contextlib.contextmanager
def _exclusive(path: Path):
    """An exclusive lock on ``path`` for the block (POSIX ``flock``; elsewhere no lock)."""
    try:
        import fcntl
    except ImportError:  # Windows: concurrent compilers only repeat work
        yield
        return
    with open(path, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
