"""Parameter sweeps of an experiment, serial, on a local process pool or on a Dask cluster.

``sweep_map(fn, items)`` evaluates a picklable top-level function on every item and returns the
results in order. Where it runs:

* inside a Dask worker (``continuumkit reproduce --scheduler ADDRESS`` sends experiments there),
  or with ``$CONTINUUMKIT_SCHEDULER`` set: the points are submitted to that cluster;
* with ``$CONTINUUMKIT_SWEEP_WORKERS`` > 1: a local pool of that many spawned processes;
* otherwise serially, in this process (the default: ``reproduce`` already runs one experiment per
  core, and a nested pool would oversubscribe them).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable

__all__ = ["sweep_map"]


def _dask_client():
    address = os.environ.get("CONTINUUMKIT_SCHEDULER")
    try:
        from distributed import get_worker, worker_client
    except ImportError:
        if address:
            raise RuntimeError(
                "CONTINUUMKIT_SCHEDULER is set but dask is not installed: "
                "pip install 'continuumkit[dask]'"
            ) from None
        return None
    try:
        get_worker()
        return worker_client()  # a context manager that seceded from the worker's slot
    except ValueError:  # not inside a worker
        pass
    if address:
        from distributed import Client

        return Client(address)
    return None


def sweep_map(fn: Callable, items: Iterable, progress: Callable | None = None) -> list:
    """``[fn(item) for item in items]``, possibly in parallel (see the module docstring).

    ``progress(done, total)`` is called as points finish (in order when serial).
    """
    items = list(items)
    total = len(items)
    client = _dask_client()
    if client is not None:
        with client as c:
            futures = c.map(fn, items, pure=False)
            return c.gather(futures)
    workers = int(os.environ.get("CONTINUUMKIT_SWEEP_WORKERS", "1") or 1)
    if workers > 1 and total > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            out = []
            for i, r in enumerate(pool.map(fn, items)):
                out.append(r)
                if progress is not None:
                    progress(i + 1, total)
            return out
    out = []
    for i, item in enumerate(items):
        out.append(fn(item))
        if progress is not None:
            progress(i + 1, total)
    return out
