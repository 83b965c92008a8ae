"""Training in the background while predictions are served (chapter 3's two-process system).

`OnlineLearner` owns a model with ``partial_fit`` and ``snapshot`` (an
[`OGPoE`][continuumkit.learning.OGPoE]). Samples are queued with `OnlineLearner.submit` and a
training thread folds them in; `OnlineLearner.predict` always answers from the last
*complete* snapshot of the model and never waits for training. Batches that queue up while an
update runs are merged into one update, as a real-time system that cannot keep up would do.

When the producer outruns the learner, the ``overflow`` policy decides: ``"merge"`` (default)
keeps every sample and trains the backlog in merged updates of up to ``max_merge`` samples (the
backlog stays bounded while one merged update takes less time than ``max_merge`` samples take to
arrive); ``"drop_oldest"`` also caps the backlog at ``max_backlog`` samples, dropping the oldest
queued batches first (counted in `OnlineLearner.dropped_samples`), so the backlog and the
model's staleness stay bounded whatever the rates. `OnlineLearner.lag_s` is the staleness
of the served model: the age of the oldest submitted sample it does not include yet.

Compile before streaming: an OGPoE update compiles a program for each padded number of samples
an expert receives, the first time it occurs (seconds, during which the backlog grows). Call
``model.warm_up(max_merge)`` on the fitted model before the learner starts
([`warm_up`][continuumkit.learning.ogpoe.OGPoE.warm_up]).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import NamedTuple

import numpy as np

from continuumkit._validation import as_float_array, as_int

__all__ = ["OnlineLearner"]

_STOP = object()


class _Batch(NamedTuple):
    """A submitted batch in the backlog."""

    X: np.ndarray
    y: np.ndarray
    submitted: float  # time.monotonic() at submission


OVERFLOW_POLICIES = ("merge", "drop_oldest")


class _Backlog:
    """FIFO of submitted batches (X, y, submit time) with a sample count, a task count for
    `OnlineLearner.wait`, and dropping of the oldest batches on overflow."""

    def __init__(self):
        self._items: deque = deque()
        self.cond = threading.Condition()
        self.samples = 0
        self.unfinished = 0  # batches queued or in training

    def put(self, item, max_samples=None) -> tuple[int, int]:
        """Queue ``item``; with ``max_samples``, drop the oldest batches (never the new one)
        while more samples are queued. Returns (batches, samples) dropped."""
        dropped = [0, 0]
        with self.cond:
            self._items.append(item)
            self.unfinished += 1
            if item is not _STOP:
                self.samples += len(item.X)
            while max_samples is not None and self.samples > max_samples and len(self._items) > 1:
                if self._items[0] is _STOP:
                    break
                old = self._items.popleft()
                self.samples -= len(old.X)
                self.unfinished -= 1
                dropped[0] += 1
                dropped[1] += len(old.X)
            self.cond.notify_all()
        return dropped[0], dropped[1]

    def take(self, max_samples: int, merge: bool) -> list:
        """Block for the next batch and, with ``merge``, the batches queued behind it (up to
        ``max_samples`` in all, stopping at a stop marker)."""
        with self.cond:
            while not self._items:
                self.cond.wait()
            first = self._items.popleft()
            if first is _STOP:
                return [first]
            items, size = [first], len(first.X)
            while merge and self._items and size < max_samples and self._items[0] is not _STOP:
                nxt = self._items.popleft()
                items.append(nxt)
                size += len(nxt.X)
            self.samples -= size
            return items

    def oldest_submit(self) -> float | None:
        with self.cond:
            for item in self._items:
                if item is not _STOP:
                    return item.submitted
            return None

    def done(self, n: int) -> None:
        with self.cond:
            self.unfinished -= n
            self.cond.notify_all()

    def clear(self) -> None:
        """Drop every queued batch (not a stop marker)."""
        with self.cond:
            keep = [i for i in self._items if i is _STOP]
            self.unfinished -= len(self._items) - len(keep)
            self._items = deque(keep)
            self.samples = 0
            self.cond.notify_all()


class OnlineLearner:
    """Background trainer for a streaming model.

    Args:
        model: the estimator to train (it is trained in place by the thread).
        merge_queued: merge batches that queued up during an update into one update.
        max_merge: at most this many samples per merged update.
        overflow: what happens when the producer outruns the learner (module docstring):
            ``"merge"`` keeps every sample, ``"drop_oldest"`` keeps at most ``max_backlog``
            queued samples by dropping the oldest batches.
        max_backlog: the cap of ``"drop_oldest"``, in samples (default ``2 * max_merge``); not
            used by ``"merge"``.
        on_error: ``on_error(exc, X, y)`` called (on the training thread) when an update fails,
            with the batch that failed; the learner then carries on. Without it the error is
            kept and raised by every later `submit`, `wait`, `predict` and
            `close`, from any thread, until `clear_error`.
        drain_on_exit: leaving a ``with`` block trains the queued batches first, also when the
            block raised (False: drop them).

    Data are checked at `submit`: a batch with NaN or infinity, or with another number of
    columns than the batches before it, raises ``ValueError`` to the caller that sent it and is
    never queued. When an update of merged batches fails, the model is put back as it was
    before the update (for a model with a ``snapshot``) and the batches are trained one by one,
    so one bad batch never costs the others: only the batch whose own update fails is dropped
    (and reported).

    Thread safety: `submit`, `predict`, `wait`, `pending`,
    `snapshot`, `error` and `clear_error` may be called from any number of
    threads at once. `close` may be called from any thread, once or more; after it,
    `submit` raises. The model itself must only be read through `snapshot` (or
    `predict`) while the learner runs: the training thread writes to it.

    Examples:
        >>> import numpy as np
        >>> from continuumkit.learning import OGPoE
        >>> x = np.linspace(-3, 3, 120)[:, None]
        >>> with OnlineLearner(OGPoE(num_inducing=8, cluster_size=1.0, standardize=False)) as lr:
        ...     for i in range(0, 120, 20):
        ...         lr.submit(x[i : i + 20], np.sin(x[i : i + 20, 0]))
        ...     trained = lr.wait()  # True: every batch trained
        ...     y = lr.predict([[0.3]])
        >>> bool(abs(y[0] - np.sin(0.3)) < 0.05)
        True
    """

    def __init__(
        self,
        model,
        merge_queued: bool = True,
        max_merge: int = 1000,
        on_error=None,
        drain_on_exit: bool = True,
        overflow: str = "merge",
        max_backlog: int | None = None,
    ):
        if not callable(getattr(model, "partial_fit", None)):
            raise TypeError("model must have a partial_fit(X, y) method")
        if on_error is not None and not callable(on_error):
            raise TypeError("on_error must be callable as on_error(exc, X, y) or None")
        self.model = model
        self.merge_queued = bool(merge_queued)
        self.max_merge = as_int(max_merge, "max_merge", minimum=1)
        if overflow not in OVERFLOW_POLICIES:
            raise ValueError(f"overflow must be one of {OVERFLOW_POLICIES}, got {overflow!r}")
        if overflow == "merge" and max_backlog is not None:
            raise ValueError('max_backlog applies to overflow="drop_oldest" only')
        self.overflow = overflow
        self.max_backlog = (
            None
            if overflow == "merge"
            else as_int(
                2 * self.max_merge if max_backlog is None else max_backlog, "max_backlog", minimum=1
            )
        )
        self.on_error = on_error
        self.drain_on_exit = bool(drain_on_exit)
        self._queue = _Backlog()
        self._snapshot = model.snapshot() if getattr(model, "is_fitted", False) else None
        self._error: BaseException | None = None
        self._lock = threading.Lock()
        self._submit_lock = threading.Lock()
        self._shape = _model_shape(model)
        self.update_times: list[float] = []
        self.batch_sizes: list[int] = []
        #: per published snapshot: seconds from the submit of its oldest new batch to the snapshot
        #: being served (the longest any of its samples waited to count)
        self.delays: list[float] = []
        self.failed_batches = 0
        self.dropped_batches = 0
        self.dropped_samples = 0
        self._training_since: float | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._work, name="OnlineLearner", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ worker

    def _work(self):
        while True:
            items = self._queue.take(self.max_merge, self.merge_queued)
            if items[0] is _STOP:
                self._queue.done(1)
                return
            with self._lock:
                self._training_since = items[0].submitted
            try:
                self._train([(b.X, b.y) for b in items], items[0].submitted)
            finally:
                with self._lock:
                    self._training_since = None
                self._queue.done(len(items))

    def _train(self, items, submitted):
        """One merged update; if it fails, restore the model and train the batches singly."""
        if len(items) > 1:
            X = np.concatenate([X for X, _ in items])
            y = np.concatenate([y for _, y in items])
            backup = _backup(self.model)
            try:
                self._update(X, y, submitted)
                return
            except BaseException as exc:
                if backup is None:  # a half-done update cannot be undone: report it as it is
                    self._fail(exc, X, y)
                    return
                _restore(self.model, backup)
        for X, y in items:
            backup = _backup(self.model)
            try:
                self._update(X, y, submitted)
            except BaseException as exc:
                if backup is not None:
                    _restore(self.model, backup)
                self._fail(exc, X, y)

    def _update(self, X, y, submitted):
        t0 = time.perf_counter()
        self.model.partial_fit(X, y)
        snap = self.model.snapshot()
        with self._lock:
            self._snapshot = snap
            self.update_times.append(time.perf_counter() - t0)
            self.batch_sizes.append(len(X))
            self.delays.append(time.monotonic() - submitted)

    def _fail(self, exc, X, y):
        with self._lock:
            self.failed_batches += 1
        if self.on_error is not None:
            try:
                self.on_error(exc, X, y)
                return
            except BaseException as cb_exc:  # a failing callback is itself an error to report
                exc = cb_exc
        with self._lock:
            if self._error is None:  # keep the first: later ones are usually its consequence
                self._error = exc

    def _raise_if_failed(self):
        with self._lock:
            err = self._error
        if err is not None:
            raise RuntimeError(
                f"background training failed: {err!r} (call clear_error() to go on)"
            ) from err

    # ------------------------------------------------------------ caller side

    @property
    def error(self) -> BaseException | None:
        """The first training error not yet cleared (None if none)."""
        with self._lock:
            return self._error

    def clear_error(self) -> BaseException | None:
        """Forget the kept training error (returned), so that calls stop raising it."""
        with self._lock:
            err, self._error = self._error, None
        return err

    def submit(self, X, y) -> None:
        """Check one batch and queue it for training; returns at once.

        Raises:
            ValueError: X is not (n, D) with n >= 1, y not (n,) or (n, p), a value is not
                finite, or D (or p) differs from the earlier batches or the fitted model.
            RuntimeError: the learner is closed, or a kept training error (see ``on_error``).
        """
        self._raise_if_failed()
        X = as_float_array(X, "X", ndim=2).copy()
        y = as_float_array(y, "y").copy()
        if y.ndim not in (1, 2):
            raise ValueError(f"y must have shape (n,) or (n, p), got {y.shape}")
        if len(X) != len(y):
            raise ValueError(
                f"X and y must have the same number of rows, got {len(X)} and {len(y)}"
            )
        if len(X) == 0:
            raise ValueError("X must contain at least one sample")
        shape = (X.shape[1], y.shape[1] if y.ndim == 2 else 1)
        with self._submit_lock:
            if self._closed:
                raise RuntimeError("OnlineLearner is closed")
            if self._shape is None:
                self._shape = shape
            elif shape[0] != self._shape[0]:
                raise ValueError(
                    f"X must have {self._shape[0]} column(s) like the earlier batches, "
                    f"got {shape[0]}"
                )
            elif shape[1] != self._shape[1]:
                raise ValueError(
                    f"y must have {self._shape[1]} output column(s) like the earlier batches, "
                    f"got {shape[1]}"
                )
            batches, samples = self._queue.put(_Batch(X, y, time.monotonic()), self.max_backlog)
            if batches:
                with self._lock:
                    self.dropped_batches += batches
                    self.dropped_samples += samples

    def wait(self, timeout: float | None = None) -> bool:
        """Block until every queued batch is trained (True) or ``timeout`` passes (False)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._queue.cond:
            while self._queue.unfinished:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._queue.cond.wait(left)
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
        return self._queue.unfinished

    @property
    def backlog(self) -> int:
        """Samples queued and not yet in training."""
        return self._queue.samples

    @property
    def lag_s(self) -> float:
        """Staleness of the served model [s]: the age of the oldest submitted sample that the
        served snapshot does not include yet (queued or in training); 0 when it is up to date."""
        with self._lock:
            oldest = self._training_since
        queued = self._queue.oldest_submit()
        if oldest is None or (queued is not None and queued < oldest):
            oldest = queued
        return 0.0 if oldest is None else max(time.monotonic() - oldest, 0.0)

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
        """Stop the thread, after training the queued batches (``wait``) or dropping them."""
        with self._submit_lock:
            first = not self._closed
            self._closed = True
        if first:
            if not wait:
                self._queue.clear()
            self._queue.put(_STOP)
        self._thread.join()
        self._raise_if_failed()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close(wait=self.drain_on_exit)
            return False
        try:  # the block's own exception goes on; a training error is attached to it
            self.close(wait=self.drain_on_exit)
        except RuntimeError as train_exc:
            if hasattr(exc, "add_note"):
                exc.add_note(f"also, while draining the OnlineLearner: {train_exc}")
        return False


def _model_shape(model):
    """(D, p) of a fitted model (None when unknown), so mismatched batches fail at submit."""
    if not getattr(model, "is_fitted", False):
        return None
    D, p = getattr(model, "n_features_in_", None), getattr(model, "n_outputs_", None)
    return None if D is None or p is None else (int(D), int(p))


def _backup(model):
    """A copy of the model to restore after a failed update (None if it cannot be copied)."""
    snapshot = getattr(model, "snapshot", None)
    if snapshot is None or not hasattr(model, "__dict__"):
        return None
    return snapshot()


def _restore(model, backup) -> None:
    """Put ``model`` back in the state of ``backup`` (in place: callers hold the object)."""
    model.__dict__.clear()
    model.__dict__.update(backup.__dict__)
