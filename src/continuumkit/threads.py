"""One BLAS thread around latency-bound calls.

NumPy and SciPy each load an OpenBLAS with its own pool of one thread per core, and a pool's
threads keep spinning for a while after each call. A call that alternates many small BLAS
operations of both libraries (the segmentation's L-BFGS-B in SciPy around NumPy's sums) then
competes with up to two spinning threads per core: on the 2-core development machine, idle, a
cold 640 x 480 ``segment_robot`` frame took a median of 105-169 ms with the default pools and
33-50 ms with one BLAS thread. `single_blas_thread` limits both libraries to one thread
while it holds (process-wide, through ``threadpoolctl``) and restores them afterwards; nested
and concurrent uses share one limit, lifted when the last one leaves.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

__all__ = ["single_blas_thread"]

_lock = threading.Lock()
_depth = 0
_limit = None  # the active threadpoolctl limit while _depth > 0
_controller = None


def _blas_controller():
    global _controller
    if _controller is None:
        import scipy.linalg  # noqa: F401  (loads SciPy's BLAS, so the controller sees it)
        from threadpoolctl import ThreadpoolController

        # scanning the loaded libraries takes ~10 ms: once per process
        _controller = ThreadpoolController()
    return _controller


def _release_openblas() -> None:
    """Let any thread set OpenBLAS's limit next: threadpoolctl (>= 3.6) lets only the thread that
    last set it change it again, and here the limit may be lifted by another thread than the
    one that set it (the lock below serialises them)."""
    try:
        from threadpoolctl import OpenBLASController
    except ImportError:  # older threadpoolctl: no controlling thread
        return
    clear = getattr(OpenBLASController, "clear_controlling_thread", None)
    if clear is not None:
        clear(force=True)


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the block with every loaded BLAS library limited to one thread.

    The limit is process-wide while any such block runs (other threads get one BLAS thread
    too) and costs ~30 us to set and lift. A BLAS library loaded after the first use is not
    limited. As a decorator (``@single_blas_thread()``) it holds for each call.

    Examples:
        >>> import numpy as np
        >>> from continuumkit.threads import single_blas_thread
        >>> with single_blas_thread():
        ...     float(np.ones(3) @ np.ones(3))
        3.0
    """
    global _depth, _limit
    with _lock:
        if _depth == 0:
            controller = _blas_controller()
            _release_openblas()
            _limit = controller.limit(limits=1, user_api="blas")
            _release_openblas()
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _release_openblas()
                _limit.restore_original_limits()
                _release_openblas()
                _limit = None
