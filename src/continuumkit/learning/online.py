"""Training in the background while predictions are served (chapter 3's two-process system).

:class:`OnlineLearner` owns a model with ``partial_fit`` and ``snapshot`` (an
:class:`~continuumkit.learning.OGPoE`). Samples are queued with :meth:`OnlineLearner.submit` and a
training thread folds them in; :meth:`OnlineLearner.predict` always answers from the last
*complete* snapshot of the model and never waits for training. Batches that queue up while an
update runs are merged into one update, as a real-time system that cannot keep up would do.
"""

from __future__ import annotations

import queue
import threading
import time

import numpy as np

__all__ = ["OnlineLearner"]

_STOP = object()


class OnlineLearner:
    """Background trainer for a streaming model.

    Args:
        model: the estimator to train (it is trained in place by the thread).
        merge_queued: merge batches that queued up during an update into one update.
        max_merge: at most this many samples per merged update.

    Use as a context manager or call :meth:`close`. An exception raised by training is re-raised
    on the caller at the next :meth:`submit`, :meth:`wait`, :meth:`predict` or :meth:`close`.

    Example:
        >>> import numpy as np
        >>> from continuumkit.learning import OGPoE
        >>> x = np.linspace(-3, 3, 120)[:, None]
        >>> with OnlineLearner(OGPoE(num_inducing=8, cluster_size=1.0, standardize=False)) as lr:
        ...     for i in range(0, 120, 20):
        ...         lr.submit(x[i : i + 20], np.sin(x[i : i + 20, 0]))
        ...     lr.wait()
        ...     y = lr.predict([[0.3]])
        >>> bool(abs(y[0] - np.sin(0.3)) < 0.05)
        True
    """

    def __init__(self, model, merge_queued: bool = True, max_merge: int = 1000):
        self.model = model
        self.merge_queued = merge_queued
        self.max_merge = max_merge
        self._queue: queue.Queue = queue.Queue()
        self._snapshot = model.snapshot() if getattr(model, "is_fitted", False) else None
        self._error: BaseException | None = None
        self._lock = threading.Lock()
        self.update_times: list[float] = []
        self.batch_sizes: list[int] = []
        self._closed = False
        self._thread = threading.Thread(target=self._work, name="OnlineLearner", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ worker

    def _work(self):
        while True:
            item = self._queue.get()
            if item is _STOP:
                self._queue.task_done()
                return
            items, n_got = [item], 1
            stop_after = False
            if self.merge_queued:
                size = len(item[0])
                while size < self.max_merge:
                    try:
                        nxt = self._queue.get_nowait()
                    except queue.Empty:
                        break
                    n_got += 1
                    if nxt is _STOP:
                        stop_after = True
                        break
                    items.append(nxt)
                    size += len(nxt[0])
            try:
                if self._error is None:
                    X = np.concatenate([i[0] for i in items])
                    y = np.concatenate([i[1] for i in items])
                    t0 = time.perf_counter()
                    self.model.partial_fit(X, y)
                    snap = self.model.snapshot()
                    with self._lock:
                        self._snapshot = snap
                        self.update_times.append(time.perf_counter() - t0)
                        self.batch_sizes.append(len(X))
            except BaseException as exc:  # surfaced on the caller
                self._error = exc
            finally:
                for _ in range(n_got):
                    self._queue.task_done()
            if stop_after:
                return

    def _raise_if_failed(self):
        if self._error is not None:
            err, self._error = self._error, None
            raise RuntimeError(f"background training failed: {err!r}") from err

    # ------------------------------------------------------------ caller side

    def submit(self, X, y) -> None:
        """Queue one batch for training; returns at once."""
        self._raise_if_failed()
        if self._closed:
            raise RuntimeError("OnlineLearner is closed")
        X = np.array(X, dtype=float, copy=True)
        y = np.array(y, dtype=float, copy=True)
        if X.ndim != 2 or len(X) != len(y):
            raise ValueError(f"X must be (n, D) with len(y) == n, got {X.shape} and {y.shape}")
        self._queue.put((X, y))

    def wait(self, timeout: float | None = None) -> bool:
        """Block until every queued batch is trained (True) or ``timeout`` passes (False)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self._queue.unfinished_tasks:
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.002)
        self._raise_if_failed()
        return True

    @property
    def ready(self) -> bool:
        """True once a snapshot exists to predict from."""
        return self._snapshot is not None

    @property
    def snapshot(self):
        """The last complete model snapshot (None before the first update of an unfitted model)."""
        with self._lock:
            return self._snapshot

    @property
    def pending(self) -> int:
        """Batches queued or in training."""
        return self._queue.unfinished_tasks

    def predict(self, X, **kwargs):
        """Predict with the last complete snapshot (never waits for training).

        Before the first update, a model whose ``predict`` works unfitted (an OGPoE with a mean
        function) answers itself; otherwise this raises RuntimeError.
        """
        self._raise_if_failed()
        with self._lock:
            snap = self._snapshot
        if snap is None:
            if getattr(self.model, "mean_function", None) is not None:
                return self.model.snapshot().predict(X, **kwargs)
            raise RuntimeError("no trained model yet: submit data and wait for the first update")
        return snap.predict(X, **kwargs)

    def close(self, wait: bool = True) -> None:
        """Stop the thread (after the queued batches with ``wait``)."""
        if not self._closed:
            self._closed = True
            if not wait:
                while True:
                    try:
                        self._queue.get_nowait()
                        self._queue.task_done()
                    except queue.Empty:
                        break
            self._queue.put(_STOP)
            self._thread.join()
        self._raise_if_failed()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(wait=exc_type is None)
        return False
