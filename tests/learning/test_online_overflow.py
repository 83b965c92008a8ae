"""OnlineLearner's overflow policies and staleness, with a model that blocks on an event (no
timing assumptions)."""

import threading

import numpy as np
import pytest

from continuumkit.learning import OnlineLearner


class _Gated:
    """partial_fit waits for ``gate`` and records the batches it trained."""

    def __init__(self):
        self.gate = threading.Event()
        self.started = threading.Event()
        self.seen: list[float] = []

    def partial_fit(self, X, y):
        self.started.set()
        self.gate.wait()
        self.seen.extend(np.asarray(y).ravel().tolist())
        return self

    def snapshot(self):
        return self


def _batch(i, n=5):
    return np.full((n, 2), float(i)), np.full(n, float(i))


def test_drop_oldest_caps_the_backlog_and_keeps_the_newest():
    model = _Gated()
    learner = OnlineLearner(model, overflow="drop_oldest", max_backlog=12, max_merge=100)
    learner.submit(*_batch(0))
    assert model.started.wait(10)  # batch 0 is in training: the rest queue behind it
    for i in range(1, 11):
        learner.submit(*_batch(i))
        assert learner.backlog <= 12
    # 10 batches of 5 queued against a cap of 12: the 8 oldest were dropped, 9 and 10 kept
    assert learner.dropped_batches == 8 and learner.dropped_samples == 40
    assert learner.backlog == 10
    model.gate.set()
    learner.wait()
    assert sorted(set(model.seen)) == [0.0, 9.0, 10.0]
    learner.close()


def test_merge_keeps_every_sample():
    model = _Gated()
    learner = OnlineLearner(model, max_merge=1000)
    learner.submit(*_batch(0))
    assert model.started.wait(10)
    for i in range(1, 11):
        learner.submit(*_batch(i))
    assert learner.backlog == 50 and learner.dropped_samples == 0
    model.gate.set()
    learner.wait()
    assert sorted(set(model.seen)) == [float(i) for i in range(11)]
    # one update for batch 0, then one merged update for the ten queued behind it
    assert learner.batch_sizes == [5, 50]
    assert len(learner.delays) == len(learner.update_times) == 2
    learner.close()


def test_lag_grows_while_the_model_is_stale_and_is_zero_once_served():
    model = _Gated()
    learner = OnlineLearner(model)
    assert learner.lag_s == 0.0
    learner.submit(*_batch(0))
    assert model.started.wait(10)
    first = learner.lag_s
    learner.submit(*_batch(1))
    assert 0.0 < first <= learner.lag_s  # measured from the oldest unserved sample
    model.gate.set()
    learner.wait()
    assert learner.lag_s == 0.0
    assert all(d >= 0 for d in learner.delays)
    learner.close()


def test_overflow_arguments_are_checked():
    with pytest.raises(ValueError, match="overflow"):
        OnlineLearner(_Gated(), overflow="newest")
    with pytest.raises(ValueError, match="max_backlog"):
        OnlineLearner(_Gated(), max_backlog=10)
    with pytest.raises(ValueError, match="max_backlog"):
        OnlineLearner(_Gated(), overflow="drop_oldest", max_backlog=0)
    learner = OnlineLearner(_Gated(), overflow="drop_oldest", max_merge=30)
    assert learner.max_backlog == 60
    learner.close(wait=False)
