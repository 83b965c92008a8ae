"""OnlineLearner under random interleavings of submit, predict, wait and close (hypothesis).

The model is a fast, deterministic counter so that each example runs in milliseconds; the
worker thread runs freely, so each example also exercises a different thread timing.
"""

import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from continuumkit.learning import OnlineLearner

FAIL = -1.0  # a batch holding this value fails its own update


class Counter:
    """Keeps every training value; an update with FAIL raises (after half-writing itself)."""

    mean_function = None

    def __init__(self):
        self.values: list[float] = []
        self.is_fitted = False

    def partial_fit(self, X, y):
        y = np.asarray(y, float).ravel()
        self.values.extend(y[y != FAIL].tolist())  # a partial write the learner must undo
        if np.any(y == FAIL):
            raise ArithmeticError("bad batch")
        self.is_fitted = True
        return self

    def snapshot(self):
        other = Counter()
        other.values, other.is_fitted = list(self.values), self.is_fitted
        return other

    def predict(self, X):
        return np.full(len(X), float(len(self.values)))


action = st.one_of(
    st.tuples(
        st.just("submit"), st.integers(1, 4), st.sampled_from(["good", "fail", "nan", "cols"])
    ),
    st.tuples(st.just("predict")),
    st.tuples(st.just("wait")),
)


@settings(max_examples=40)
@given(st.lists(action, max_size=25), st.booleans())
def test_every_good_batch_is_trained_exactly_once(actions, merge):
    model = Counter()
    errors = []
    learner = OnlineLearner(model, merge_queued=merge, on_error=lambda e, X, y: errors.append(y))
    expected, n_fail, counter, shape_known = [], 0, 0, False
    for act in actions:
        if act[0] == "submit":
            n, kind = act[1], act[2]
            values = np.arange(counter, counter + n, dtype=float)
            counter += n
            if kind == "nan":
                values[0] = np.nan
                with pytest.raises(ValueError, match="y must be finite"):
                    learner.submit(np.zeros((n, 1)), values)
                continue
            if kind == "cols":
                if not shape_known:  # the first accepted batch fixes the number of columns
                    continue
                with pytest.raises(ValueError, match="column"):
                    learner.submit(np.zeros((n, 2)), values)
                continue
            if kind == "fail":
                values[-1] = FAIL
                n_fail += 1
            else:
                expected.extend(values.tolist())
            learner.submit(np.zeros((n, 1)), values)
            shape_known = True
        elif act[0] == "predict":
            try:
                out = learner.predict(np.zeros((2, 1)))
                assert out.shape == (2,)
            except RuntimeError as exc:  # only before the first update
                assert "no trained model yet" in str(exc)
        else:
            assert learner.wait(timeout=30)
    learner.close()
    assert sorted(model.values) == sorted(expected)  # each good value once, bad ones undone
    assert len(errors) == n_fail == learner.failed_batches
    assert learner.pending == 0
    with pytest.raises(RuntimeError, match="closed"):
        learner.submit(np.zeros((1, 1)), [0.0])


@settings(max_examples=15)
@given(st.lists(st.integers(1, 3), min_size=1, max_size=20), st.integers(2, 4))
def test_concurrent_submitters_lose_nothing(sizes, n_threads):
    model = Counter()
    learner = OnlineLearner(model)
    chunks = [sizes[i::n_threads] for i in range(n_threads)]
    offsets = np.cumsum([0, *sizes])

    def run(k):
        for j, n in enumerate(chunks[k]):
            start = offsets[k + j * n_threads]
            learner.submit(np.zeros((n, 1)), np.arange(start, start + n, dtype=float))
            learner.predict(np.zeros((1, 1))) if learner.ready else None

    threads = [threading.Thread(target=run, args=(k,)) for k in range(n_threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    learner.close()
    assert sorted(model.values) == list(np.arange(offsets[-1], dtype=float))


@settings(max_examples=20)
@given(st.lists(st.sampled_from(["good", "fail"]), min_size=1, max_size=8))
def test_without_a_callback_the_first_error_is_kept_until_cleared(kinds):
    model = Counter()
    learner = OnlineLearner(model)
    for i, kind in enumerate(kinds):
        learner.submit(np.zeros((1, 1)), [FAIL if kind == "fail" else float(i)])
    if "fail" in kinds:
        with pytest.raises(RuntimeError, match="bad batch"):
            learner.wait(timeout=30)
        with pytest.raises(RuntimeError, match="bad batch"):  # still, until cleared
            learner.wait(timeout=30)
        assert isinstance(learner.clear_error(), ArithmeticError)
    assert learner.wait(timeout=30)
    learner.close()
    assert sorted(model.values) == [float(i) for i, k in enumerate(kinds) if k == "good"]
