"""numba for the CPU kernels: an on-disk cache in continuumkit's cache folder, and an
interpreted twin that answers while the kernels compile.

``jit_for(__name__)`` is the decorator a kernel module applies to its functions: ``numba.njit``
(``nogil``; cached unless caching is off) in the module itself, and no decorator at all in the
module's *interpreted twin*, a second copy of the same source run by the Python interpreter.
numba compiles a kernel family like the concentric-tube solver's in ~25 s on one core (its
type inference and lowering, not LLVM's optimisation: ``NUMBA_OPT=0`` saves little), where the
interpreter runs the same code at ~0.1 s per solve and an on-disk cache loads the compiled
kernels in ~0.3 s. :class:`Kernels` serves the twin until the compiled kernels are ready
(compiled or loaded from the cache by a background thread), so a fresh process's first answer
never waits for the compiler.

The cache: :func:`continuumkit.cachedir.native_dir` (``CONTINUUMKIT_CACHE_DIR`` moves it,
``off`` disables it); a ``NUMBA_CACHE_DIR`` the user set is left alone. The folder is applied to
continuumkit's own functions only (numba fixes a function's cache location when it is
decorated) and numba's global setting is restored at once. ``continuumkit warmup`` compiles
the kernels ahead of time.
"""

from __future__ import annotations

import importlib.util
import sys
import threading
from collections.abc import Callable
from types import ModuleType

import numpy as np

from continuumkit.cachedir import native_dir

__all__ = ["CACHE_FOLDER", "INTERPRETED_SUFFIX", "Kernels", "jit_for"]

#: where this process's kernels are cached (None: caching off)
CACHE_FOLDER = native_dir()
#: the module-name suffix of an interpreted twin
INTERPRETED_SUFFIX = "__interpreted"


def _identity(fn):
    return fn


def _njit(fn):
    import numba

    # error_model="numpy": a division by zero gives inf / nan as in NumPy (the root finders
    # treat a non-finite step as no step) instead of raising ZeroDivisionError
    options = {"nogil": True, "error_model": "numpy"}
    if CACHE_FOLDER is None:
        return numba.njit(**options)(fn)
    saved = numba.config.CACHE_DIR
    if not saved:
        numba.config.CACHE_DIR = str(CACHE_FOLDER)
    try:
        return numba.njit(cache=True, **options)(fn)
    finally:
        numba.config.CACHE_DIR = saved


def jit_for(module_name: str) -> Callable:
    """The kernel decorator for the module named ``module_name``: numba's ``njit``, or the
    identity in an interpreted twin."""
    return _identity if module_name.endswith(INTERPRETED_SUFFIX) else _njit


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
        module_name: the kernel module (its functions decorated with :func:`jit_for`).
        warm_up: called with the compiled module in a background thread: calls every entry
            kernel once with arguments of the types the library passes, so each compiles (or
            loads from the cache) before it is used.

    :meth:`get` returns the compiled module once ``warm_up`` has finished, else the twin
    (starting the background thread on the first call); :meth:`wait` blocks until the compiled
    kernels are ready (``backend="numba"``).
    """

    def __init__(self, module_name: str, warm_up: Callable[[ModuleType], None]):
        self._name = module_name
        self._warm_up = warm_up
        self._ready = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._compiled: ModuleType | None = None

    @property
    def ready(self) -> bool:
        """Whether the compiled kernels are in use (compiled or loaded in this process)."""
        return self._ready.is_set() and self._error is None

    def _build(self) -> None:
        try:
            module = importlib.import_module(self._name)
            self._warm_up(module)
            self._compiled = module
        except BaseException as exc:  # reported by wait(); get() keeps serving the twin
            self._error = exc
        finally:
            self._ready.set()

    def start(self) -> None:
        """Start compiling (or loading) the kernels in a background thread, once."""
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(
                    target=self._build, name=f"compile {self._name}", daemon=True
                )
                self._thread.start()

    def get(self) -> ModuleType | _Quiet:
        """The compiled module if ready, else the interpreted twin."""
        if self._compiled is not None:
            return self._compiled
        self.start()
        return self._compiled if self.ready else self.interpreted()

    def interpreted(self) -> _Quiet:
        """The interpreted twin (the same kernels run by the Python interpreter), its functions
        called under ``np.errstate(all="ignore")``: inf and nan arise as in the compiled code,
        without NumPy's warnings."""
        return _Quiet(_twin(self._name))

    def wait(self) -> ModuleType:
        """The compiled module, compiling (or loading) it first if need be."""
        self.start()
        self._ready.wait()
        if self._error is not None:
            raise RuntimeError(f"compiling {self._name} failed") from self._error
        return self._compiled
