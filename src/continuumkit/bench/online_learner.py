"""OnlineLearner under a real-time stream: does the learner keep up, and how stale is the model?

A producer thread submits 20-sample batches of 21-D inputs at 20 Hz (the control-loop rate of
chapter 3's experiments) for a fixed time, against a wall clock. Reported: the largest backlog
after a warm-up second, as a multiple of the median merged update (the target: at most two
updates' worth of data), the staleness of the served model (``lag_s``) sampled during the run,
and the delay from a batch's submit to the snapshot that includes it.

An update costs one expert update (~40 ms here) per expert its samples fall in, and where the
stream enters new ground a merged update touches 10-20 experts, so the next merge is larger and
touches more: with every touched expert updated (the published method) the backlog runs away
there. The target run bounds the cost of an update with
``OGPoE(fitting=FitOptions(max_batch_updates=2))`` (the other experts' samples wait for their
next update; the waiting and dropped samples are reported); the published setting is measured
beside it. A last run with three producers (60 batches/s, more than the learner can train) uses
``overflow="drop_oldest"`` and shows the backlog held at its cap, with the fraction of samples
dropped."""

from __future__ import annotations

import threading
import time

import numpy as np

from continuumkit.bench import BenchResult, register
from continuumkit.learning import FitOptions, OGPoE, OnlineLearner


def _data():
    from continuumkit.sim.arm import sarcos_like_stream

    data = sarcos_like_stream(12000, 10, seed=0)
    y, _ = data.target(1)
    X = (data.X_train - data.X_train.mean(0)) / data.X_train.std(0)
    return X, (y - y.mean()) / y.std()


def _run(learner, X, y, producers, seconds, start=400, batch=20, rate=20.0, warmup=1.0):
    """Stream for ``seconds``; returns (backlog samples, lag_s) sampled after ``warmup``."""
    stop = time.monotonic() + seconds
    t_start = time.monotonic()

    def produce(k):
        pos, i, t0 = start + k * batch, 0, time.monotonic()
        while time.monotonic() < stop:
            learner.submit(X[pos : pos + batch], y[pos : pos + batch])
            pos += batch * producers
            if pos + batch > len(X):
                pos = start + k * batch
            i += 1
            time.sleep(max(0.0, t0 + i / rate - time.monotonic()))

    threads = [threading.Thread(target=produce, args=(k,), daemon=True) for k in range(producers)]
    for t in threads:
        t.start()
    backlog, lags = [], []
    while any(t.is_alive() for t in threads):
        if time.monotonic() - t_start > warmup:
            backlog.append(learner.backlog)
            lags.append(learner.lag_s)
        time.sleep(0.02)
    return np.array(backlog), np.array(lags)


@register("ogpoe-learner")
def bench(quick: bool) -> list[BenchResult]:
    X, y = _data()
    seconds = 10.0 if quick else 30.0
    max_merge = 500

    def model(max_batch_updates=None):
        m = OGPoE(
            num_inducing=50,
            cluster_size=3.5,
            standardize=False,
            fitting=FitOptions(max_batch_updates=max_batch_updates),
            mode="published",
        )
        m.fit(X[:400], y[:400], batch_size=100)
        return m.warm_up(max_merge)  # every padded per-expert size an update can take

    def stream(m):
        learner = OnlineLearner(m, max_merge=max_merge)
        backlog, lags = _run(learner, X, y, 1, seconds)
        learner.close(wait=False)
        sizes = np.array(learner.batch_sizes[1:] or learner.batch_sizes)
        median_update = float(np.median(sizes))
        ratio = float(backlog.max()) / median_update
        notes = (
            f"max backlog {int(backlog.max())} samples, median merged update "
            f"{median_update:.0f} samples in {np.median(learner.update_times):.3f} s, "
            f"{len(learner.update_times)} updates in {seconds:.0f} s, {m.n_experts} experts"
        )
        return learner, ratio, lags, notes

    bounded = model(max_batch_updates=2)
    learner, ratio, lags, notes = stream(bounded)
    waiting = (
        f"; {bounded.pending_samples} samples waiting for their expert's next update and "
        f"{sum(bounded.history_['dropped_samples'])} dropped at the end"
    )
    _, ratio_published, _, notes_published = stream(model())

    dropper = OnlineLearner(model(), max_merge=max_merge, overflow="drop_oldest", max_backlog=1000)
    backlog3, lags3 = _run(dropper, X, y, 3, seconds)
    dropper.close(wait=False)
    submitted = int(dropper.dropped_samples + sum(dropper.batch_sizes) + dropper.backlog)
    return [
        BenchResult(
            "OnlineLearner at 20 Hz x 20 samples, max_batch_updates=2: max backlog / median update",
            ratio,
            "updates",
            target=2.0,
            higher_is_better=False,
            baseline="every touched expert updated (published)",
            baseline_value=ratio_published,
            notes=f"{notes}{waiting}; published setting: {notes_published}",
        ),
        BenchResult(
            "OnlineLearner at 20 Hz, max_batch_updates=2: served-model staleness lag_s, 95th "
            "percentile",
            float(np.percentile(lags, 95)),
            "s",
            notes=(
                f"median {np.median(lags):.3f} s; submit-to-served delay median "
                f"{np.median(learner.delays):.3f} s (samples waiting in the model not counted)"
            ),
        ),
        BenchResult(
            "OnlineLearner at 3 x 20 Hz, drop_oldest (cap 1000): max backlog",
            float(backlog3.max()),
            "samples",
            target=1000.0,
            higher_is_better=False,
            notes=(
                f"{dropper.dropped_samples} of {submitted} samples dropped; lag_s 95th "
                f"percentile {np.percentile(lags3, 95):.2f} s"
            ),
        ),
    ]
