"""OGPoE's cost per batch over a long time-ordered stream: does ``partial_fit`` stay bounded?

The stream is the simulated arm's multi-sine trajectory ([`continuumkit.sim.arm.
multisine_stream`][continuumkit.sim.arm.
multisine_stream]: 21-D inputs q, qd, qdd, the joint-1 torque), 6,000 samples in batches of 100
in time order (the ``ogpoe-trajectories`` setting: M = 50, lambda = 3.5, inputs standardised with
the stream's statistics). Each batch's ``partial_fit`` is timed after a first pass over the same
stream has compiled every program it needs, so the figures are steady-state costs; reported: the
median and 99th-percentile batch, the worst, and the number of experts a batch updates (k: one
expert update per cluster the batch's samples fall into); then the same stream with
``max_batch_updates=2``; then ``mode="shared"`` at lambda 5 with the linear-mean global expert
(the ``ogpoe_shared_global_linear`` row of ``ogpoe-trajectories``), whose slowest batches are
the shared set's refits: with the defaults (one start on a 500-sample reservoir, refit when the
samples seen double) and with three starts on a 1,500-sample reservoir refitted whenever they
grow by 1.41; and OGPoE's defaults (the shared mode with the linear-mean global expert at
lambda 3.5); last, the defaults on the same samples in random order, where every batch falls
into most clusters, with their bound on the updates per batch and without it.
"""

from __future__ import annotations

import time

import numpy as np

from continuumkit.bench import BenchResult, register
from continuumkit.learning import FitOptions, OGPoE, SharedOptions
from continuumkit.sim.arm import multisine_stream

_SHARED = dict(
    cluster_size=5.0, mode="shared", shared=SharedOptions(global_expert=True, global_mean="linear")
)
_SHARED_STARTS = dict(
    _SHARED,
    shared=SharedOptions(
        global_expert=True, global_mean="linear", starts=3, reservoir_size=1500, refit_growth=1.41
    ),
)
_TWO_UPDATES = FitOptions(max_batch_updates=2)


def _stream_times(X, y, batch, **options):
    options = {"cluster_size": 3.5, "mode": "published", **options}
    model = OGPoE(num_inducing=50, standardize=False, **options)
    times = []
    for lo in range(0, len(X), batch):
        t0 = time.perf_counter()
        model.partial_fit(X[lo : lo + batch], y[lo : lo + batch])
        times.append(time.perf_counter() - t0)
    return np.array(times), model


def _p99(label, later, notes) -> BenchResult:
    """The 99th-percentile batch, against the median batch of the same stream."""
    return BenchResult(
        f"{label}, 99th percentile",
        float(np.percentile(later, 99)),
        "s",
        higher_is_better=False,
        baseline="median batch",
        baseline_value=float(np.median(later)),
        repeats=len(later),
        notes=notes,
    )


@register("ogpoe-stream")
def bench(quick: bool) -> list[BenchResult]:
    n, batch = (2000 if quick else 6000), 100
    X, y = multisine_stream(n, 0)
    X = (X - X.mean(0)) / X.std(0)
    y = (y - y.mean()) / y.std()
    _stream_times(X, y, batch)  # compiles every padded size the stream meets
    times, model = _stream_times(X, y, batch)
    k = np.array(model.history_["experts_updated"][1:])
    later = times[1:]  # the first batch fits the initial SGPR expert
    note = (
        f"{n} samples, batches of {batch}, {model.n_experts} experts at the end; experts updated "
        f"per batch: median {np.median(k):.0f}, max {k.max()}; worst batch "
        f"{1e3 * later.max():.0f} ms"
    )
    results = [
        BenchResult(
            f"OGPoE partial_fit over a {n}-sample trajectory stream, median batch",
            float(np.median(later)),
            "s",
            higher_is_better=False,
            repeats=len(later),
            notes=note,
        ),
        _p99(f"OGPoE partial_fit over a {n}-sample trajectory stream", later, note),
    ]
    _stream_times(X, y, batch, fitting=_TWO_UPDATES)
    times2, model2 = _stream_times(X, y, batch, fitting=_TWO_UPDATES)
    later2 = times2[1:]
    note2 = (
        f"max_batch_updates=2: {model2.n_experts} experts; samples dropped "
        f"{sum(model2.history_['dropped_samples'])}; worst batch {1e3 * later2.max():.0f} ms"
    )
    results.append(_p99("the same, at most 2 expert updates per batch", later2, note2))
    for label, options in (
        # OGPoE's own defaults (M = 50 and lambda 3.5 as above; the global expert "auto")
        ("the library's defaults (shared mode, lambda 3.5)", {"mode": "shared"}),
        ("shared mode, lambda 5, linear-mean global expert", _SHARED),
        ("the same, 3 starts, reservoir 1,500, refit growth 1.41", _SHARED_STARTS),
    ):
        _stream_times(X, y, batch, **options)
        times3, model3 = _stream_times(X, y, batch, **options)
        later3 = times3[1:]
        note3 = f"{model3.n_experts} experts; worst batch (a refit) {1e3 * later3.max():.0f} ms"
        results.append(_p99(label, later3, note3))
    # the same samples in random order: every batch falls into most clusters, so k is large
    # and the defaults' bound (at most SHARED_MAX_BATCH_UPDATES updates a batch) is reached
    order = np.random.default_rng(0).permutation(n)
    Xr, yr = X[order], y[order]
    for label, options in (
        ("the defaults on the same samples shuffled", {"mode": "shared"}),
        (
            "the same without the bound (max_batch_updates=None)",
            {"mode": "shared", "fitting": FitOptions(max_batch_updates=None)},
        ),
    ):
        _stream_times(Xr, yr, batch, **options)
        times4, model4 = _stream_times(Xr, yr, batch, **options)
        later4 = times4[1:]
        k4 = np.array(model4.history_["experts_updated"][1:])
        note4 = (
            f"{model4.n_experts} experts; experts updated per batch: median {np.median(k4):.0f}, "
            f"max {k4.max()}; samples waiting at the end {model4.pending_samples}; worst batch "
            f"{1e3 * later4.max():.0f} ms"
        )
        results.append(_p99(label, later4, note4))
    return results
