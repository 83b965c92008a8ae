"""OGPoE estimator: streaming, experts, hybrid mean function, persistence, background learner."""

import json
import threading

import numpy as np
import pytest

from continuumkit.learning import FitOptions, OGPoE, OnlineLearner, SharedOptions
from continuumkit.learning.aggregation import aggregate
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.learning.ogpoe_experts import lengthscale_max
from continuumkit.learning.ogpoe_prediction import stacked
from continuumkit.learning.scaling import scale_batch
from continuumkit.learning.shared_hyperparameters import (
    AFFINE_RIDGE,
    SharedHyperparameters,
    affine_mean,
    fit_affine_mean,
)
from continuumkit.learning.sparse_gp import fit_sgpr, predict_state

# the accuracy tests on seeded streams carry this: CI runs them again with the CPU features
# limited to AVX2 (the save, validation and bookkeeping tests do not depend on rounding)
statistical = pytest.mark.statistical


def _sinc_stream(n=200, seed=0):
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(-4, 4, n))
    return x[:, None], np.sinc(x) + 0.05 * rng.standard_normal(n)


@pytest.fixture(scope="module")
def fitted():
    X, y = _sinc_stream()
    model = OGPoE(
        num_inducing=8,
        cluster_size=0.5,
        fitting=FitOptions(lengthscale_bound=1.0),
        max_iter=60,
        mode="published",
    )
    return model.fit(X, y, batch_size=25), X, y


@statistical
def test_streams_into_several_accurate_experts(fitted):
    model = fitted[0]
    assert model.n_experts >= 2
    assert model.cluster_centers_.shape == (model.n_experts, 1)
    xt = np.linspace(-4, 4, 200)[:, None]
    for method in ("gpoe", "nle", "moe", "poe", "bcm", "rbcm"):
        rmse = np.sqrt(np.mean((model.predict(xt, aggregation=method) - np.sinc(xt[:, 0])) ** 2))
        assert rmse < 0.1, method
    _, std = model.predict(xt, return_std=True)
    assert std.shape == (200,) and np.all(std > 0)
    means, stds = model.predict_experts(xt)
    assert means.shape == (model.n_experts, 200, 1) and stds.shape == (model.n_experts, 200)


@statistical
def test_far_from_data_the_fused_prediction_is_the_prior(fitted):
    model, _, _ = fitted
    mean, std = model.predict([[60.0]], return_std=True)
    assert mean[0] == pytest.approx(model.y_mean_[0], abs=1e-6)
    prior_sd = np.sqrt(np.mean([e.variance for e in model.experts_])) * model.y_scale_[0]
    assert std[0] == pytest.approx(prior_sd, rel=1e-6)


@statistical
def test_lengthscales_obey_the_bound(fitted):
    model, _, _ = fitted
    for e in model.experts_:
        assert np.all(e.lengthscale <= 1.0 * 0.5 + 1e-12)


def test_save_load_round_trip_is_exact(fitted, tmp_path):
    model, X, y = fitted
    path = model.save(tmp_path / "model.npz")
    loaded = OGPoE.load(path)
    xt = np.linspace(-5, 5, 50)[:, None]
    assert np.array_equal(model.predict(xt), loaded.predict(xt))
    # training continues identically (inducing-input draws come from the saved generator)
    a, b = model.snapshot(), loaded
    a.partial_fit(X[:20] + 0.01, y[:20])
    b.partial_fit(X[:20] + 0.01, y[:20])
    assert np.array_equal(a.predict(xt), b.predict(xt))


def test_mean_function_hybrid():
    X, y = _sinc_stream(100)
    prior = lambda X: np.sinc(X[:, 0])  # noqa: E731  a perfect model
    model = OGPoE(num_inducing=6, cluster_size=1.0, mean_function=prior)
    xt = np.array([[0.3], [1.7]])
    assert np.array_equal(model.predict(xt), prior(xt))  # before any data: the model itself
    model.fit(X, y, batch_size=50)
    assert np.max(np.abs(model.predict(xt) - prior(xt))) < 0.05


def test_hybrid_model_needs_its_mean_function_to_load(tmp_path):
    X, y = _sinc_stream(50)
    model = OGPoE(num_inducing=5, cluster_size=1.0, mean_function=lambda X: 0 * X[:, 0])
    path = model.fit(X, y, batch_size=50).save(tmp_path / "hybrid.npz")
    with pytest.raises(ValueError, match="mean_function"):
        OGPoE.load(path)


def test_multi_output():
    X, y = _sinc_stream(100)
    Y = np.stack([y, -y, 2 * y], axis=1)
    model = OGPoE(num_inducing=6, cluster_size=1.0, max_iter=30).fit(X, Y, batch_size=50)
    assert model.predict(X[:4]).shape == (4, 3)


def test_bad_input():
    with pytest.raises(ValueError, match="aggregation"):
        OGPoE(aggregation="mean").partial_fit([[0.0]], [0.0])
    with pytest.raises(ValueError, match="cluster_size"):
        OGPoE(cluster_size=0).partial_fit([[0.0]], [0.0])
    with pytest.raises(ValueError, match="same number of rows"):
        OGPoE().partial_fit(np.zeros((3, 1)), np.zeros(2))
    with pytest.raises(RuntimeError, match="not fitted"):
        OGPoE().predict([[0.0]])


def test_online_learner_serves_predictions_while_training():
    X, y = _sinc_stream(200)
    model = OGPoE(num_inducing=8, cluster_size=0.5, standardize=False, max_iter=50)
    model.partial_fit(X[:25], y[:25])
    served = []
    # the first update holds until released: predictions are asked for while it is training
    training, release = threading.Event(), threading.Event()
    original = model.partial_fit

    def gated(X, y):
        training.set()
        assert release.wait(timeout=120)
        return original(X, y)

    model.partial_fit = gated
    with OnlineLearner(model) as learner:
        for i in range(25, 200, 25):
            learner.submit(X[i : i + 25], y[i : i + 25])
        assert training.wait(timeout=120)
        # predictions answer at once from the last complete snapshot, while training runs
        for _ in range(5):
            served.append(learner.predict([[0.0]])[0])
        assert learner.pending  # still training: nothing waited for it
        release.set()
        assert learner.wait(timeout=120)
        final = learner.predict([[0.0]])[0]
    assert len(served) > 0 and np.all(np.isfinite(served))
    assert learner.update_times and sum(learner.batch_sizes) == 175
    assert abs(final - 1.0) < 0.15


def test_online_learner_surfaces_training_errors():
    class Broken:
        is_fitted = False
        mean_function = None

        def partial_fit(self, X, y):
            raise FloatingPointError("boom")

        def snapshot(self):
            return self

    learner = OnlineLearner(Broken())
    learner.submit(np.zeros((2, 1)), np.zeros(2))
    with pytest.raises(RuntimeError, match="boom"):
        learner.wait(timeout=10)
    with pytest.raises(RuntimeError, match="boom"):  # kept until cleared
        learner.close()
    assert isinstance(learner.clear_error(), FloatingPointError)
    learner.close()  # closing twice is fine
    assert not any(t.name == "OnlineLearner" and t.is_alive() for t in threading.enumerate())


@statistical
@pytest.mark.parametrize(("mode", "stays"), [("published", 0.25), ("shared", 0.15)])
def test_forgetting_lets_the_model_follow_a_target_that_changed(tmp_path, mode, stays):
    # the same inputs, first labelled sin(x) then sin(x) + 0.3 (an obstacle removed, a tube
    # re-seated): without forgetting the update explains the conflict by a larger noise variance
    # (published) or averages both in its global expert (shared) and stays off the new target;
    # with it the old data fade and the model follows the new one
    rng = np.random.default_rng(4)
    x = rng.uniform(-2, 2, (240, 1))
    noise = 0.05 * rng.standard_normal(240)
    old, new = np.sin(x[:, 0]) + noise, np.sin(x[:, 0]) + 0.3 + noise
    xt = np.linspace(-1.8, 1.8, 30)[:, None]
    errors = {}
    for gamma in (1.0, 0.3):
        model = OGPoE(num_inducing=10, cluster_size=10.0, max_iter=30, forgetting=gamma, mode=mode)
        for lo in range(0, 240, 30):  # one stream: four batches of the old target, four new
            model.partial_fit(x[lo : lo + 30], (old if lo < 120 else new)[lo : lo + 30])
        errors[gamma] = np.max(np.abs(model.predict(xt) - (np.sin(xt[:, 0]) + 0.3)))
    assert errors[1.0] > stays  # off the new target (measured 0.31 published, 0.21 shared)
    assert errors[0.3] < 0.1  # measured 0.035 / 0.038
    path = model.save(tmp_path / "forgetting.npz")
    assert OGPoE.load(path).forgetting == 0.3
    with pytest.raises(ValueError, match="forgetting"):
        OGPoE(forgetting=0.0).partial_fit(x[:5], old[:5])


def test_inducing_refresh_candidates_and_validation():
    X, y = _sinc_stream(80)
    refresh = FitOptions(inducing_refresh=(0.1, 0.5))
    model = OGPoE(num_inducing=6, cluster_size=1.0, fitting=refresh, max_iter=20)
    model.fit(X, y, batch_size=40)
    assert np.all(np.isfinite(model.predict(X[:3])))
    with pytest.raises(ValueError, match="inducing_refresh"):
        OGPoE(fitting=FitOptions(inducing_refresh=1.5)).partial_fit(X[:5], y[:5])


@statistical
def test_fusing_only_the_nearest_experts(fitted):
    model = fitted[0]
    K = model.n_experts
    assert K >= 3
    xt = np.linspace(-4, 4, 101)[:, None]
    for method in ("gpoe", "nle", "moe", "poe"):
        full = model.predict(xt, aggregation=method)
        # all experts "nearest": the same computation, to round-off
        np.testing.assert_allclose(model.predict(xt, aggregation=method, nearest=K), full)
        np.testing.assert_allclose(
            model.predict(xt, aggregation=method, nearest=K - 1), full, atol=0.05
        )
    # one nearest expert fused by GPoE is that expert's own prediction: NLE
    np.testing.assert_allclose(
        model.predict(xt, nearest=1), model.predict(xt, aggregation="nle"), atol=1e-10
    )
    # the standard deviation comes with it, one query at a time as in a control loop
    m, s = model.predict(xt[:1], return_std=True, nearest=2)
    assert m.shape == (1,) and s.shape == (1,) and s[0] > 0
    with pytest.raises(ValueError, match="nearest"):
        model.predict(xt, nearest=0)


def test_a_few_pairs_are_predicted_on_the_host_as_on_the_device(fitted):
    """ExpertStack.predict_pairs runs up to HOST_PAIRS (expert, input) pairs in NumPy: the
    device program's answers to rounding, on the 1-D model and on a 3-D, two-output one."""
    from continuumkit.learning.bounds import predict_pairs
    from continuumkit.learning.expert_stack import HOST_PAIRS

    rng = np.random.default_rng(0)
    X3 = rng.uniform(-2, 2, (300, 3))
    Y3 = np.stack([np.sin(X3).sum(1), np.cos(X3[:, 0])], 1)
    m3 = OGPoE(num_inducing=10, cluster_size=1.5, max_iter=20).fit(X3, Y3, batch_size=50)
    for model in (fitted[0], m3):
        stack = stacked(model)
        assert stack.n_experts >= 2
        experts = rng.integers(0, stack.n_experts, HOST_PAIRS)
        Xs = rng.normal(size=(HOST_PAIRS, model.n_features_in_))
        host_mean, host_var = stack.predict_pairs(experts, Xs, 256)
        dev_mean, dev_var = (
            np.asarray(v)[:, 0] for v in predict_pairs(*stack._arrays, experts, Xs)
        )
        assert host_mean.shape == dev_mean.shape == (HOST_PAIRS, model.n_outputs_)
        np.testing.assert_allclose(host_mean, dev_mean, rtol=1e-10, atol=1e-12)
        # sf^2 - k' V k cancels: its rounding is relative to sf^2, not to the difference
        scale = float(np.max(stack.prior_variance))
        np.testing.assert_allclose(host_var, dev_var, rtol=1e-9, atol=1e-9 * scale)
        assert np.all(host_var >= 0)
        # one query fused from its nearest experts takes the host path
        many = stack.predict_pairs(experts[:3], Xs[:3], 256)
        np.testing.assert_allclose(many[0], dev_mean[:3], rtol=1e-10, atol=1e-12)


def test_max_batch_updates_bounds_the_updates_and_loses_no_sample():
    """A batch over four clusters with max_batch_updates=2: two experts are updated (the two
    with most samples), the others' samples wait and are learned by a later batch; a save with
    waiting samples round-trips exactly."""
    rng = np.random.default_rng(0)
    centres = np.array([-6.0, -2.0, 2.0, 6.0])

    def batch(sizes):
        x = np.concatenate(
            [c + 0.3 * rng.standard_normal(n) for c, n in zip(centres, sizes, strict=True)]
        )
        return x[:, None], np.sin(x)

    two = FitOptions(max_batch_updates=2)
    model = OGPoE(num_inducing=5, cluster_size=1.0, standardize=False, max_iter=10, fitting=two)
    model.partial_fit(*batch([10, 10, 10, 10]))  # first batch: one SGPR expert on all of it
    model.partial_fit(*batch([10, 10, 10, 10]))
    assert model.history_["experts_updated"][-1] == 2
    assert model.pending_samples == 20  # two clusters' 10 samples each wait
    assert OGPoE().pending_samples == 0
    seen_before = sum(e.n_seen for e in model.experts_)
    # a save with samples waiting round-trips them
    import tempfile
    from pathlib import Path

    path = model.save(Path(tempfile.mkdtemp()) / "m.npz")
    again = OGPoE.load(path)
    # every constructor parameter and option survives the save
    assert again.get_params() == model.get_params()
    assert again._pending.items.keys() == model._pending.items.keys()
    for c, (X, R) in model._pending.items.items():
        np.testing.assert_array_equal(again._pending.items[c][0], X)
        np.testing.assert_array_equal(again._pending.items[c][1], R)
    # a batch on the waiting clusters only: they are updated with their waiting samples too
    waiting = sorted(model._pending.items)
    sizes = [5 if k in waiting else 0 for k in range(4)]
    total_waiting = model.pending_samples
    model.partial_fit(*batch(sizes))
    assert model.history_["experts_updated"][-1] == 2 and model.pending_samples == 0
    assert sum(e.n_seen for e in model.experts_) == seen_before + total_waiting + sum(sizes)
    assert sum(model.history_["dropped_samples"]) == 0
    # the same stream without a bound updates every touched expert at once
    free = OGPoE(num_inducing=5, cluster_size=1.0, standardize=False, max_iter=10)
    rng = np.random.default_rng(0)
    free.partial_fit(*batch([10, 10, 10, 10]))
    free.partial_fit(*batch([10, 10, 10, 10]))
    assert free.history_["experts_updated"][-1] == 4 and free.pending_samples == 0


def _trajectory_stream(n, seed=0):
    """A 2-D input swept along a slow figure-eight: consecutive batches cover one stretch."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4 * np.pi, n)
    X = np.column_stack([2.0 * np.sin(t), 1.5 * np.sin(2 * t)]) + 0.05 * rng.standard_normal((n, 2))
    return X, np.sin(X[:, 0]) * np.cos(X[:, 1]) + 0.05 * rng.standard_normal(n)


def test_shared_mode_fits_one_hyperparameter_set_from_a_uniform_reservoir(tmp_path):
    """mode='shared': every expert update keeps the shared hyperparameters (the bound applied),
    the reservoir is a uniform sample of the whole stream (not its last stretch), refits happen
    at the first batch and when the samples seen reach capacity x 2^k, and a save round-trips
    the reservoir, the set and the further training exactly."""
    X, y = _trajectory_stream(1600)
    small = SharedOptions(reservoir_size=200)
    model = OGPoE(num_inducing=10, cluster_size=1.5, max_iter=30, mode="shared", shared=small)
    fits = []
    for lo in range(0, 1200, 100):
        before = model._shared.next_fit if model.is_fitted else None
        model.partial_fit(X[lo : lo + 100], y[lo : lo + 100])
        if before is None or model._shared.next_fit != before:
            fits.append(lo + 100)
    assert fits == [100, 200, 400, 800]
    sh = model._shared
    assert sh.n_seen == 1200 and sh.X.shape == (200, 2) and sh.next_fit == 1600
    # uniform over the stream: its reservoir holds samples from every third of it
    rows = [
        np.flatnonzero(np.all(scale_batch(model, X, y[:, None])[0] == r, axis=1))[0] for r in sh.X
    ]
    assert min(np.histogram(rows, bins=3, range=(0, 1200))[0]) > 30
    kernel, noise = sh.kernel(lengthscale_max(model))
    updated = [e for e in model.experts_ if e.n_seen > 100]
    assert updated
    for e in updated:  # every expert updated since the last refit carries the shared set
        assert np.all(e.lengthscale <= lengthscale_max(model))
    last = max(model.experts_, key=lambda e: e.n_seen)
    np.testing.assert_allclose(last.lengthscale, kernel.lengthscale, rtol=1e-12)
    assert last.noise_variance == pytest.approx(noise, rel=1e-12)
    # save / load: predictions, the reservoir and further training are identical
    loaded = OGPoE.load(model.save(tmp_path / "shared.npz"))
    xt = np.linspace(-2, 2, 30)[:, None].repeat(2, axis=1)
    assert np.array_equal(model.predict(xt), loaded.predict(xt))
    assert loaded.get_params() == model.get_params()
    np.testing.assert_array_equal(loaded._shared.X, sh.X)
    a = model.snapshot()
    for m in (a, loaded):
        for lo in range(1200, 1600, 100):  # crosses the refit at 1600 samples
            m.partial_fit(X[lo : lo + 100], y[lo : lo + 100])
    assert a._shared.next_fit == loaded._shared.next_fit == 3200
    assert np.array_equal(a.predict(xt), loaded.predict(xt))
    # the snapshot trained on; the original did not move
    assert model._shared.n_seen == 1200


def test_shared_starts_keep_the_highest_bound_of_their_draws(tmp_path):
    """shared_starts=k: each refit fits the reservoir from k random initial inducing inputs and
    keeps the highest collapsed bound. Checked against one-start fits drawn from the same
    random stream one after another (the k candidates), and through a save round trip."""
    X, y = _trajectory_stream(300, seed=3)
    R = y[:, None]
    one = SharedHyperparameters(500, 8, 30, seed=4)
    three = SharedHyperparameters(500, 8, 30, seed=4, starts=3)
    for sh in (one, three):
        sh.add(X, R)  # under capacity: no draws for the reservoir
    candidates = []
    for _ in range(3):
        one.fit(1e-6, 1e-2)
        candidates.append((one.lower_bound, one.lengthscale.copy(), one.noise_variance))
    three.fit(1e-6, 1e-2)
    best = max(candidates, key=lambda c: c[0])
    assert len({c[0] for c in candidates}) == 3  # the draws differ
    assert three.lower_bound == best[0]
    np.testing.assert_array_equal(three.lengthscale, best[1])
    assert three.noise_variance == best[2]
    # in OGPoE: validated, saved with the model, and training continues identically
    with pytest.raises(ValueError, match="starts"):
        OGPoE(mode="shared", shared=SharedOptions(starts=0)).fit(np.zeros((5, 1)), np.zeros(5))
    Xs, ys = _trajectory_stream(600, seed=5)
    kw = dict(num_inducing=8, cluster_size=1.5, max_iter=20, mode="shared")
    model = OGPoE(shared=SharedOptions(reservoir_size=150, starts=2), **kw)
    for lo in range(0, 300, 100):  # refits at 100 and 200 samples; the next at 400
        model.partial_fit(Xs[lo : lo + 100], ys[lo : lo + 100])
    loaded = OGPoE.load(model.save(tmp_path / "starts.npz"))
    assert loaded.shared.starts == 2 and loaded._shared.starts == 2
    assert loaded.shared == model.shared
    assert loaded._shared.lower_bound == model._shared.lower_bound
    for m in (model, loaded):
        for lo in range(300, 600, 100):  # crosses the refit at 400 samples
            m.partial_fit(Xs[lo : lo + 100], ys[lo : lo + 100])
    assert model._shared.next_fit == loaded._shared.next_fit == 800
    assert loaded._shared.lower_bound == model._shared.lower_bound
    xt = np.linspace(-2, 2, 20)[:, None].repeat(2, axis=1)
    assert np.array_equal(model.predict(xt), loaded.predict(xt))


def test_shared_refit_growth_sets_the_refit_schedule(tmp_path, monkeypatch):
    """shared_refit_growth=g: the shared set is refitted at the first batch and whenever the
    samples seen have grown by g since the last fit (2: doubling), also after a save round
    trip; a factor of 1 or less is refused, naming the argument."""
    fits = []
    original = SharedHyperparameters.fit

    def counted(self, *args, **kwargs):
        fits.append(self.n_seen)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(SharedHyperparameters, "fit", counted)
    X, y = _trajectory_stream(400, seed=2)
    kw = dict(num_inducing=5, cluster_size=1.5, max_iter=5, mode="shared")
    OGPoE(shared=SharedOptions(reservoir_size=100), **kw).fit(X, y, batch_size=20)
    assert fits == [20, 40, 80, 160, 320]
    fits.clear()
    model = OGPoE(shared=SharedOptions(reservoir_size=100, refit_growth=1.5), **kw)
    for lo in range(0, 200, 20):
        model.partial_fit(X[lo : lo + 20], y[lo : lo + 20])
    # due at ceil(1.5 n): 30 -> 40, 60, 90 -> 100, 150 -> 160
    assert fits == [20, 40, 60, 100, 160]
    loaded = OGPoE.load(model.save(tmp_path / "growth.npz"))
    assert loaded.shared.refit_growth == 1.5 and loaded._shared.next_fit == 240
    fits.clear()
    for lo in range(200, 400, 20):
        loaded.partial_fit(X[lo : lo + 20], y[lo : lo + 20])
    assert fits == [240, 360]
    for bad in (1.0, 0.5):
        with pytest.raises(ValueError, match="refit_growth"):
            growth = SharedOptions(refit_growth=bad)
            OGPoE(mode="shared", shared=growth).fit(np.zeros((5, 1)), np.zeros(5))
    for lo in range(200, 400, 20):  # the original continues as the loaded copy did
        model.partial_fit(X[lo : lo + 20], y[lo : lo + 20])
    xt = np.linspace(-2, 2, 20)[:, None].repeat(2, axis=1)
    assert np.array_equal(model.predict(xt), loaded.predict(xt))


@statistical
def test_shared_mode_learns_a_time_ordered_stream():
    """On a time-ordered stream, scored on the whole region swept, both modes learn the map
    (on this 2-D toy with 10 inducing inputs per expert they are about equal, RMSE 0.020
    published against 0.021 shared, 0.025 with the global expert: the shared mode is not a
    universal improvement)."""
    X, y = _trajectory_stream(2000, seed=1)
    rng = np.random.default_rng(2)
    Xt = np.column_stack([rng.uniform(-2, 2, 400), rng.uniform(-1.5, 1.5, 400)])
    yt = np.sin(Xt[:, 0]) * np.cos(Xt[:, 1])
    rmse = {}
    for mode in ("published", "shared"):
        m = OGPoE(num_inducing=10, cluster_size=1.5, max_iter=30, mode=mode, seed=1)
        m.fit(X, y, batch_size=50)
        rmse[mode] = float(np.sqrt(np.mean((m.predict(Xt) - yt) ** 2)))
    assert rmse["published"] < 0.05 and rmse["shared"] < 0.05, rmse


def _reservoir_posterior(sh, R, xt):
    """The SGPR posterior on the reservoir's inputs and targets R with the shared kernel and
    the global expert's inducing inputs, computed here: its mean, variance at xt and sf^2."""
    kernel = SquaredExponential(sh.lengthscale, sh.variance)
    g = fit_sgpr(sh.X, R, sh.inducing_inputs, kernel, sh.noise_variance, optimize=False)
    gm, gv = predict_state(g, xt)
    return gm, gv, g.variance


def _fused_with(model, xt, gm, gv, prior_variance):
    """GPoE (the public ``aggregate``) of the model's local experts and one more expert."""
    means, std = model.predict_experts(xt)
    prior = np.array([e.variance for e in model.experts_])
    fused, _, _ = aggregate(
        "gpoe",
        np.concatenate([means, gm[None]]),
        np.concatenate([std**2, gv[None]]),
        np.append(prior, prior_variance),
    )
    return fused[:, 0], means, std, prior


def test_global_expert_is_the_reservoir_posterior_fused_by_gpoe(tmp_path):
    """global_expert=True: the fused prediction is GPoE (the public ``aggregate``) over the
    local experts plus one more, the SGPR posterior on the reservoir with the shared kernel and
    the expert's inducing inputs, computed here independently; with ``nearest`` it joins the
    nearest experts; nle ignores it; a save round-trips it and further training exactly."""
    X, y = _trajectory_stream(1200)
    model = OGPoE(
        num_inducing=10,
        cluster_size=1.5,
        max_iter=30,
        mode="shared",
        shared=SharedOptions(global_expert=True, global_mean="zero"),
        standardize=False,  # the reservoir is in the model's units
        aggregation="gpoe",  # ("auto" would fuse by rBCM with the global expert)
    )
    for lo in range(0, 1000, 100):
        model.partial_fit(X[lo : lo + 100], y[lo : lo + 100])
    sh = model._shared
    assert sh.inducing_inputs.shape == (10, 2)
    xt = np.column_stack([np.linspace(-3, 3, 40), np.linspace(-2, 2, 40)])
    gm, gv, g_variance = _reservoir_posterior(sh, sh.R, xt)
    expected, means, std, prior = _fused_with(model, xt, gm, gv, g_variance)
    np.testing.assert_allclose(model.predict(xt), expected, rtol=1e-9, atol=1e-12)
    # without the global expert the fusion differs (it carries weight)
    plain, _, _ = aggregate("gpoe", means, std**2, prior)
    assert np.max(np.abs(plain[:, 0] - expected)) > 1e-3
    # nearest: the global expert joins each input's nearest experts
    near = model.predict(xt, nearest=1)
    k = np.argmin(model._dp.distances(xt), axis=1)
    nm, _, _ = aggregate(
        "gpoe",
        np.stack([means[k, np.arange(40)], gm]),
        np.stack([std[k, np.arange(40)] ** 2, gv]),
        np.stack([prior[k], np.full(40, g_variance)]),
    )
    np.testing.assert_allclose(near, nm[:, 0], rtol=1e-9, atol=1e-12)
    # nle picks an expert by distance: the global expert is not one of the candidates
    np.testing.assert_allclose(
        model.predict(xt, aggregation="nle"), means[k, np.arange(40), 0], rtol=1e-12
    )
    loaded = OGPoE.load(model.save(tmp_path / "global.npz"))
    assert loaded.global_expert is True
    assert np.array_equal(model.predict(xt), loaded.predict(xt))
    for m in (model, loaded):
        for lo in range(1000, 1200, 100):
            m.partial_fit(X[lo : lo + 100], y[lo : lo + 100])
    assert np.array_equal(model.predict(xt), loaded.predict(xt))
    np.testing.assert_array_equal(model._shared.inducing_inputs, loaded._shared.inducing_inputs)


@statistical
def test_global_linear_mean_extrapolates_the_reservoirs_plane(tmp_path):
    """global_mean='linear': the global expert is an affine ridge least-squares map of the
    reservoir (computed here by the normal equations, the slopes penalised by AFFINE_RIDGE n)
    plus the SGPR posterior of the residual, fused by
    GPoE; far from the data the fused prediction follows that plane (the zero-mean global
    expert reverts to the output mean there); a save round-trips it and further training."""
    rng = np.random.default_rng(3)
    X, _ = _trajectory_stream(1200)
    y = 0.8 * X[:, 0] - 0.5 * X[:, 1] + 0.3 * np.sin(2 * X[:, 0]) + 0.05 * rng.standard_normal(1200)
    kw = dict(num_inducing=10, cluster_size=1.5, max_iter=30, mode="shared", standardize=False)
    kw["aggregation"] = "gpoe"  # ("auto" would fuse by rBCM with the global expert)
    model = OGPoE(shared=SharedOptions(global_expert=True, global_mean="linear"), **kw)
    zero = OGPoE(shared=SharedOptions(global_expert=True, global_mean="zero"), **kw)
    for lo in range(0, 1000, 100):
        model.partial_fit(X[lo : lo + 100], y[lo : lo + 100])
        zero.partial_fit(X[lo : lo + 100], y[lo : lo + 100])
    sh = model._shared
    A = np.hstack([sh.X, np.ones((sh.X.shape[0], 1))])
    penalty = AFFINE_RIDGE * sh.X.shape[0] * np.diag([1.0, 1.0, 0.0])  # not the intercept
    W = np.linalg.solve(A.T @ A + penalty, A.T @ sh.R)
    xt = np.column_stack([np.linspace(-3, 3, 40), np.linspace(-2, 2, 40)])
    gm, gv, g_variance = _reservoir_posterior(sh, sh.R - A @ W, xt)
    gm = gm + np.hstack([xt, np.ones((40, 1))]) @ W
    expected = _fused_with(model, xt, gm, gv, g_variance)[0]
    np.testing.assert_allclose(model.predict(xt), expected, rtol=1e-8, atol=1e-10)
    assert abs(W[0, 0] - 0.8) < 0.3 and abs(W[1, 0] + 0.5) < 0.1, W  # the target's trend
    # far outside the data (|x0| <= 2.2 there) the zero-mean model reverts to the output mean,
    # the linear one follows the trend (not exactly the plane: the shared lengthscales, fitted
    # to y itself, are long, so the residual posterior is not back at 0 there yet)
    far = np.array([[8.0, -6.0], [-9.0, 5.0]])
    truth = 0.8 * far[:, 0] - 0.5 * far[:, 1] + 0.3 * np.sin(2 * far[:, 0])
    err_linear = np.abs(model.predict(far) - truth)
    err_zero = np.abs(zero.predict(far) - truth)
    assert np.all(err_zero > 5) and np.all(err_linear < err_zero / 3), (err_linear, err_zero)
    loaded = OGPoE.load(model.save(tmp_path / "linear.npz"))
    assert loaded.global_mean == "linear"
    assert np.array_equal(model.predict(xt), loaded.predict(xt))
    for m in (model, loaded):
        for lo in range(1000, 1200, 100):
            m.partial_fit(X[lo : lo + 100], y[lo : lo + 100])
    assert np.array_equal(model.predict(far), loaded.predict(far))


def test_the_affine_mean_is_a_ridge_fit_and_older_files_keep_none(tmp_path):
    """fit_affine_mean: ridge 0 is ordinary least squares; the ridge keeps the plane of a
    nearly collinear stretch (two inputs moving together) from growing steep across it, where
    least squares fits the noise; a file of format 5 (no ridge then) loads with ridge 0."""
    rng = np.random.default_rng(0)
    t = rng.uniform(-1, 1, 200)
    X = np.column_stack([t, t + 1e-4 * rng.standard_normal(200)])  # one direction hardly varies
    R = (t + 0.1 * rng.standard_normal(200))[:, None]
    A = np.hstack([X, np.ones((200, 1))])
    np.testing.assert_allclose(
        fit_affine_mean(X, R, 0.0), np.linalg.lstsq(A, R, rcond=None)[0], rtol=1e-8, atol=1e-10
    )
    plain, ridge = fit_affine_mean(X, R, 0.0), fit_affine_mean(X, R)
    across = np.array([[1.0, -1.0]])  # off the stretch, across the collinear direction
    assert abs(affine_mean(across, plain)[0, 0]) > 10  # least squares: steep across it
    assert abs(affine_mean(across, ridge)[0, 0]) < 0.5  # the ridge: nearly flat across it
    np.testing.assert_allclose(affine_mean(X, ridge), affine_mean(X, plain), atol=0.05)
    # an older file: its reservoir's affine mean was fitted without the ridge
    Xs, ys = _trajectory_stream(300)
    model = OGPoE(num_inducing=6, cluster_size=1.5, max_iter=10).fit(Xs, ys, batch_size=100)
    path = model.save(tmp_path / "m.npz")
    with np.load(path) as f:
        entries = dict(f)
    meta = json.loads(str(entries["meta"]))
    assert meta["shared"]["affine_ridge"] == AFFINE_RIDGE
    del meta["shared"]["affine_ridge"]
    meta["format_version"] = 5
    entries["meta"] = np.array(json.dumps(meta))
    entries["format_version"] = np.array(5)
    np.savez(tmp_path / "v5.npz", **entries)
    old = OGPoE.load(tmp_path / "v5.npz")
    assert old._shared.affine_ridge == 0.0
    np.testing.assert_array_equal(
        old._global[1], fit_affine_mean(model._shared.X, model._shared.R, 0.0)
    )
    meta["shared"]["affine_ridge"] = -1.0
    entries["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "bad.npz", **entries)
    with pytest.raises(ValueError, match="affine_ridge"):
        OGPoE.load(tmp_path / "bad.npz")


def test_global_expert_validation():
    def fit(**kw):
        return OGPoE(**kw).fit(np.zeros((5, 1)), np.zeros(5))

    with pytest.raises(ValueError, match="global_expert"):
        fit(mode="published", shared=SharedOptions(global_expert=True))
    with pytest.raises(TypeError, match="global_expert"):
        fit(mode="shared", shared=SharedOptions(global_expert="yes"))
    with pytest.raises(ValueError, match="global_mean"):
        fit(mode="shared", shared=SharedOptions(global_expert=True, global_mean="quadratic"))
    with pytest.raises(ValueError, match="global_mean='linear' needs global_expert"):
        fit(mode="shared", shared=SharedOptions(global_expert=False, global_mean="linear"))
    with pytest.raises(ValueError, match="global_mean='linear' needs global_expert"):
        fit(mode="published", shared=SharedOptions(global_mean="linear"))
    with pytest.raises(TypeError, match="shared must be a SharedOptions or None"):
        fit(shared=FitOptions())


def test_the_former_parameters_still_work_with_a_deprecation_warning(tmp_path):
    """OGPoE(reservoir_size=...) and set_params(shared_starts=...) of before the option groups:
    the same model as the options give, with a DeprecationWarning that names the new spelling;
    the user's option object is not changed; an unknown keyword is a TypeError."""
    with pytest.warns(DeprecationWarning) as caught:
        old = OGPoE(reservoir_size=120, max_batch_updates=3, num_inducing=5)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 2
    assert any("pass shared=SharedOptions(reservoir_size=...)" in m for m in messages)
    assert any("pass fitting=FitOptions(max_batch_updates=...)" in m for m in messages)
    new = OGPoE(
        num_inducing=5,
        shared=SharedOptions(reservoir_size=120),
        fitting=FitOptions(max_batch_updates=3),
    )
    assert old.get_params() == new.get_params()
    assert old.reservoir_size == 120 and old.max_batch_updates == 3  # read as before
    mine = SharedOptions(starts=2)
    model = OGPoE(shared=mine)
    with pytest.warns(DeprecationWarning, match="shared_starts"):
        model.set_params(shared_starts=4)
    assert model.shared.starts == 4 and mine.starts == 2
    model.set_params(fitting__distance="squared")  # a None group starts from its defaults
    assert model.fitting == FitOptions(distance="squared")
    with pytest.raises(TypeError, match="unexpected keyword argument 'reservoir'"):
        OGPoE(reservoir=10)
    X, y = _trajectory_stream(200)
    fitted = [m.fit(X, y, batch_size=100) for m in (old, new)]
    np.testing.assert_array_equal(fitted[0].predict(X[:10]), fitted[1].predict(X[:10]))


def test_defaults_are_the_shared_mode_with_the_linear_global_expert(tmp_path):
    """The defaults: mode="shared" with the global expert and its linear mean ("auto"); the
    published method without it; "auto" without the global expert when told to forget; the
    resolved choice survives a save, and a file written before format 5 (no mode, no global
    expert entries: the published defaults of then) loads as the published method."""
    X, y = _trajectory_stream(400)
    assert OGPoE().mode == "shared"
    model = OGPoE(num_inducing=6, cluster_size=1.5, max_iter=10).fit(X, y, batch_size=100)
    assert model._global is not None and model._global[1] is not None  # the affine weights
    published = OGPoE(num_inducing=6, cluster_size=1.5, max_iter=10, mode="published")
    assert published.fit(X, y, batch_size=100)._shared is None
    forgetful = OGPoE(num_inducing=6, cluster_size=1.5, max_iter=10, forgetting=0.9)
    assert forgetful.fit(X, y, batch_size=100)._global is None
    # the default fusion: rBCM with the global expert, GPoE without it (the published method)
    assert model._aggregation == "rbcm" and published._aggregation == "gpoe"
    assert forgetful._aggregation == "gpoe"
    np.testing.assert_array_equal(model.predict(X[:20]), model.predict(X[:20], aggregation="rbcm"))
    assert not np.array_equal(model.predict(X[:20]), model.predict(X[:20], aggregation="gpoe"))
    np.testing.assert_array_equal(
        published.predict(X[:20]), published.predict(X[:20], aggregation="gpoe")
    )
    loaded = OGPoE.load(model.save(tmp_path / "auto.npz"))
    assert loaded.global_expert == "auto" and loaded.global_mean == "auto"
    assert loaded.aggregation == "auto"
    np.testing.assert_array_equal(loaded.predict(X[:20]), model.predict(X[:20]))
    # an older file: the same model saved, then its parameters made those of format 4
    path = published.save(tmp_path / "published.npz")
    with np.load(path) as f:
        entries = dict(f)
    meta = json.loads(str(entries["meta"]))
    for key in ("mode", "global_expert", "global_mean"):
        del meta["params"][key]
    meta["params"].update(aggregation="gpoe", max_experts=None, max_batch_updates=None)
    meta["format_version"] = 4
    entries["meta"] = np.array(json.dumps(meta))
    entries["format_version"] = np.array(4)
    np.savez(tmp_path / "old.npz", **entries)
    old = OGPoE.load(tmp_path / "old.npz")
    assert old.mode == "published" and old.global_expert is False
    np.testing.assert_array_equal(old.predict(X[:20]), published.predict(X[:20]))
    with pytest.raises(TypeError, match="global_expert must be True, False or 'auto'"):
        OGPoE(shared=SharedOptions(global_expert="yes")).fit(X[:5], y[:5])


def test_the_shared_mode_bounds_the_experts_and_the_updates_of_a_batch(tmp_path):
    """The shared mode's capacity ("auto"): at most SHARED_MAX_BATCH_UPDATES expert updates per
    batch, however many clusters a batch touches (a shuffled stream over many clusters), and
    at most SHARED_MAX_EXPERTS experts; no sample is lost to the bound; the published mode has
    neither bound; a file of format 5 (explicit None caps) loads without them."""
    from continuumkit.learning.ogpoe import SHARED_MAX_BATCH_UPDATES, SHARED_MAX_EXPERTS

    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 40.0, 400)[:, None]  # ~40 clusters of width 1, every batch over all
    y = np.sin(x[:, 0])
    options = dict(num_inducing=4, cluster_size=1.0, standardize=False, max_iter=3)
    capped = OGPoE(**options).fit(x, y, batch_size=100)
    assert capped.n_experts > SHARED_MAX_BATCH_UPDATES
    assert max(capped.history_["experts_updated"][1:]) == SHARED_MAX_BATCH_UPDATES
    assert capped.pending_samples > 0
    assert sum(capped.history_["dropped_samples"]) == 0
    published = OGPoE(**options, mode="published").fit(x, y, batch_size=100)
    assert max(published.history_["experts_updated"][1:]) > SHARED_MAX_BATCH_UPDATES
    assert published.pending_samples == 0
    # more clusters than the cap: the experts stop at SHARED_MAX_EXPERTS
    fine = OGPoE(**{**options, "cluster_size": 0.1}).fit(x, y, batch_size=100)
    assert fine.n_experts == SHARED_MAX_EXPERTS
    assert OGPoE(**{**options, "cluster_size": 0.1}, max_experts=None)._max_experts is None
    # the resolved caps survive a save; a format-5 file's explicit None caps stay None
    path = capped.save(tmp_path / "capped.npz")
    assert OGPoE.load(path).max_batch_updates == "auto"
    with np.load(path) as f:
        entries = dict(f)
    meta = json.loads(str(entries["meta"]))
    meta["params"].update(max_experts=None, max_batch_updates=None)
    meta["format_version"] = 5
    entries["meta"] = np.array(json.dumps(meta))
    entries["format_version"] = np.array(5)
    np.savez(tmp_path / "v5.npz", **entries)
    old = OGPoE.load(tmp_path / "v5.npz")
    assert old._max_batch_updates is None and old._max_experts is None
    with pytest.raises(TypeError, match="max_experts must be an integer, None or 'auto'"):
        OGPoE(max_experts="many").fit(x[:5], y[:5])
    with pytest.raises(ValueError, match="max_batch_updates"):
        OGPoE(fitting=FitOptions(max_batch_updates=0)).fit(x[:5], y[:5])


def test_mode_and_reservoir_validation():
    with pytest.raises(ValueError, match="mode"):
        OGPoE(mode="global").fit(np.zeros((5, 1)), np.zeros(5))
    with pytest.raises(ValueError, match="reservoir_size"):
        OGPoE(mode="shared", shared=SharedOptions(reservoir_size=1)).fit(
            np.zeros((5, 1)), np.zeros(5)
        )
