"""Bad input, silent wrong results and corrupted saved state, probed as a user would.

Each test is one probe: a call that used to return a wrong answer without a word (or fail with a
message that named nothing the caller wrote) and must now either raise a clear error that names
the argument or file, or return a documented, correct result.
"""

import json
import threading
import zipfile

import numpy as np
import pytest

import continuumkit as ck
from continuumkit.dynamics import (
    CableDrivenModel,
    CableRobotParameters,
    GPFriction,
    HighGainObserver,
)
from continuumkit.kinematics import ConstantCurvatureSegment
from continuumkit.learning import OGPoE, OnlineLearner, SharedOptions
from continuumkit.learning.aggregation import aggregate


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return ck.geometry.so3_exp(axis * angle)


# ------------------------------------------------------------------ kinematics and dynamics


def test_cable_lengths_beyond_the_physical_range_are_refused():
    with pytest.raises(ValueError, match=r"x .*non-positive cable length"):
        CableDrivenModel().cable_lengths([1000.0, 0.0])
    seg = ConstantCurvatureSegment(length=0.2, cable_radius=0.01)
    with pytest.raises(ValueError, match=r"curvature_xy .*non-positive cable length"):
        seg.cable_lengths([1000.0, 0.0])
    # the physical range itself still works
    assert np.all(CableDrivenModel().cable_lengths([1.0, 0.5]) > 0)


def test_negative_cable_lengths_cannot_be_inverted():
    seg = ConstantCurvatureSegment(length=0.2, cable_radius=0.01)
    with pytest.raises(ValueError, match="cable_lengths must be > 0"):
        seg.curvature_from_cable_lengths([-1.0, -1.0, -1.0])


def test_cables_only_pull():
    model = CableDrivenModel()
    with pytest.raises(ValueError, match="pull must be >= 0"):
        model.kineto_static([-1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="pull must be >= 0"):
        model.simulate(np.tile([-1.0, 0.0, 0.0], (10, 1)), dt=0.01)


def test_an_empty_pull_sequence_names_the_argument():
    with pytest.raises(ValueError, match="pull must have at least one sample"):
        CableDrivenModel().simulate(np.zeros((0, 3)), dt=0.01)


def test_observer_refuses_a_step_beyond_its_stability_limit():
    model = CableDrivenModel()
    obs = HighGainObserver(model)
    obs.reset(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"dt = 5 s .*stability"):
        obs.update(np.zeros(3), np.zeros(3), np.zeros(3), dt=5.0)
    # the state is unchanged by the refused step and a normal step still works
    x = obs.update(np.zeros(3), np.zeros(3), np.zeros(3), dt=1 / 150)
    assert np.all(np.isfinite(x))


def test_observer_reports_divergence_instead_of_nan():
    model = CableDrivenModel()
    obs = HighGainObserver(model)
    obs.reset(np.zeros(3), np.zeros(3))
    before = np.asarray(obs.state_).copy()
    with pytest.raises(FloatingPointError, match="observer diverged"):
        obs.update(np.full(3, 1e305), np.full(3, 1e305), np.zeros(3), dt=1 / 150)
    np.testing.assert_array_equal(np.asarray(obs.state_), before)


# ------------------------------------------------------------------ geometry


def test_mean_rotation_rejects_matrices_that_are_not_rotations():
    with pytest.raises(ValueError, match="Rs must be rotation matrices"):
        ck.geometry.mean_rotation(np.stack([np.eye(3), 2.0 * np.eye(3)]))
    with pytest.raises(ValueError, match="Rs must be rotation matrices"):
        ck.geometry.mean_rotation(np.stack([np.eye(3), np.diag([1.0, 1.0, -1.0])]))


@pytest.mark.parametrize("angle_deg", [30.0, 80.0, 100.0, 170.0])
def test_mean_of_a_rotation_and_its_inverse_is_the_documented_one(angle_deg):
    """Within 90 deg the chordal mean of R and R^T is I; beyond, the half turn about R's axis,
    which is nearer to both (geodesic distance 180 - angle < angle)."""
    axis = np.array([0.3, -0.4, 0.8])
    R = _rot(axis, np.radians(angle_deg))
    M = ck.geometry.mean_rotation(np.stack([R, R.T]))
    expected = np.eye(3) if angle_deg < 90 else _rot(axis, np.pi)
    np.testing.assert_allclose(M, expected, atol=1e-12)
    # and it is the chordal minimiser: no other candidate is closer to both
    for C in (np.eye(3), _rot(axis, np.pi)):
        cost = lambda Q: np.sum((R - Q) ** 2) + np.sum((R.T - Q) ** 2)  # noqa: E731
        assert cost(M) <= cost(C) + 1e-12


@pytest.mark.parametrize("scale", [1e-200, 1e160, 1e300])
def test_rodrigues_align_of_extreme_vectors(scale):
    a, b = np.array([1.0, 2.0, -0.5]) * scale, np.array([-0.3, 0.2, 1.0]) * scale
    R = ck.geometry.rodrigues_align(a, b)
    unit = lambda v: v / np.linalg.norm(v / scale) / scale  # noqa: E731
    np.testing.assert_allclose(R @ unit(a), unit(b), atol=1e-14)
    np.testing.assert_allclose(R, ck.geometry.rodrigues_align(a / scale, b / scale), atol=1e-14)


def test_online_jacobian_names_the_zero_orientation():
    est = ck.control.OnlineJacobian(np.eye(3), orientation="tangent")
    with pytest.raises(ValueError, match="orientation_prev"):
        est.update(
            [1e-3, 0, 0], [1e-3, 0, 0], orientation_prev=[0, 0, 0], orientation_now=[0, 0, 1]
        )
    with pytest.raises(ValueError, match="orientation_now"):
        est.update(
            [1e-3, 0, 0], [1e-3, 0, 0], orientation_prev=[0, 0, 1], orientation_now=[0, 0, 0]
        )
    full = ck.control.OnlineJacobian(np.eye(3), orientation="full")
    with pytest.raises(ValueError, match="orientation_now must be rotation"):
        full.update(
            [1e-3, 0, 0], [1e-3, 0, 0], orientation_prev=np.eye(3), orientation_now=np.ones((3, 3))
        )


# ------------------------------------------------------------------ aggregation and OGPoE


def test_aggregate_refuses_negative_variances():
    means, var = np.zeros((2, 3, 1)), np.array([[1.0, -1.0, 1.0], [1.0, 1.0, 1.0]])
    with pytest.raises(ValueError, match="variances must be >= 0"):
        aggregate("gpoe", means, var, np.ones(2))
    with pytest.raises(ValueError, match="prior_variances must be > 0"):
        aggregate("gpoe", means, np.ones((2, 3)), np.array([1.0, -2.0]))


def test_aggregate_names_mismatched_shapes():
    with pytest.raises(ValueError, match=r"variances must have shape \(2, 3\)"):
        aggregate("gpoe", np.zeros((2, 3, 1)), np.ones((2, 4)), np.ones(2))
    with pytest.raises(ValueError, match=r"prior_variances must have shape"):
        aggregate("gpoe", np.zeros((2, 3, 1)), np.ones((2, 3)), np.ones(5))
    with pytest.raises(ValueError, match=r"means must have shape \(K, n, p\)"):
        aggregate("gpoe", np.zeros((2, 3)), np.ones((2, 3)), np.ones(2))
    with pytest.raises(ValueError, match=r"distances must have shape \(2, 3\)"):
        aggregate("nle", np.zeros((2, 3, 1)), np.ones((2, 3)), np.ones(2), np.ones((3, 2)))


def test_ogpoe_on_huge_targets_predicts_them():
    x = np.linspace(-3, 3, 60)[:, None]
    y = 1e300 * np.sin(x[:, 0])
    model = OGPoE(num_inducing=8, cluster_size=2.0, max_iter=30).fit(x, y, batch_size=30)
    pred = model.predict([[0.5]])
    assert np.all(np.isfinite(pred))
    assert abs(pred[0] / 1e300 - np.sin(0.5)) < 0.05


def test_ogpoe_unstandardised_huge_targets_are_refused():
    x = np.linspace(-3, 3, 20)[:, None]
    with pytest.raises(ValueError, match=r"y .*too large"):
        OGPoE(num_inducing=4, standardize=False).partial_fit(x, 1e300 * np.ones(20))


def _truth(X):
    return 0.01 * np.sin(150 * X[:, 0]) + 0.01 * np.cos(120 * X[:, 1])


def _trajectory(n=600):
    """A slowly moving 2-D trajectory (positions in m) and a smooth target on it (m), with
    0.5 mm noise: the first batch of 30 covers a few per cent of the stream's spread."""
    t = np.linspace(0.0, 1.0, n)
    X = np.stack([0.05 * t * np.cos(3 * t), 0.04 * t * np.sin(4 * t) + 0.01 * t], axis=-1)
    return X, _truth(X) + 5e-4 * np.random.default_rng(1).normal(size=n)


def test_ogpoe_streaming_with_a_given_input_scale_matches_fit():
    X, y = _trajectory()
    test = np.random.default_rng(0).choice(len(X), 150, replace=False)
    kw = dict(num_inducing=20, cluster_size=1.0, max_iter=60)
    rmse = lambda m: float(np.sqrt(np.mean((m.predict(X[test]) - _truth(X[test])) ** 2)))  # noqa: E731
    fitted = OGPoE(**kw).fit(X, y, batch_size=30)
    # streamed with the scaling a user knows beforehand (here: the workspace's mean and spread)
    streamed = OGPoE(**kw, input_scale=(X.mean(axis=0), X.std(axis=0)))
    for i in range(0, len(X), 30):
        streamed.partial_fit(X[i : i + 30], y[i : i + 30])
    assert rmse(fitted) < 1e-3  # well below the noise: a fair reference
    assert rmse(streamed) <= 1.5 * rmse(fitted)
    assert streamed.n_experts <= 2 * fitted.n_experts
    np.testing.assert_array_equal(streamed.x_mean_, X.mean(axis=0))


def test_ogpoe_warns_when_the_first_batch_scaling_does_not_cover_the_stream():
    X, y = _trajectory()
    model = OGPoE(num_inducing=10, cluster_size=1.0, max_iter=10)
    model.partial_fit(X[:30], y[:30])
    with pytest.warns(UserWarning, match="input_scale"):
        for i in range(30, 300, 30):
            model.partial_fit(X[i : i + 30], y[i : i + 30])


def test_ogpoe_input_scale_is_validated():
    with pytest.raises(ValueError, match="input_scale"):
        OGPoE(input_scale=([0.0], [-1.0])).partial_fit([[0.0]], [0.0])
    with pytest.raises(ValueError, match="input_scale"):
        OGPoE(input_scale=([0.0, 0.0], [1.0, 1.0])).partial_fit([[0.0]], [0.0])


# ------------------------------------------------------------------ saved state


@pytest.fixture(scope="module")
def saved_ogpoe(tmp_path_factory):
    x = np.linspace(-3, 3, 40)[:, None]
    model = OGPoE(num_inducing=6, cluster_size=1.5, max_iter=20).fit(x, np.sin(x[:, 0]), 20)
    path = tmp_path_factory.mktemp("ogpoe") / "model.npz"
    model.save(path)
    return path


def _tamper(src, dst, **changes):
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    for k, v in changes.items():
        arrays[k] = v(arrays[k]) if callable(v) else v
    np.savez(dst, **arrays)
    return dst


def _meta_with(path, edit):
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
    edit(meta)
    return np.array(json.dumps(meta))


def test_ogpoe_load_refuses_a_nan_posterior(saved_ogpoe, tmp_path):
    def nan_first(a):
        a = a.copy()
        a.flat[0] = np.nan
        return a

    bad = _tamper(saved_ogpoe, tmp_path / "nan.npz", expert_q_mu=nan_first)
    with pytest.raises(ValueError, match=r"nan\.npz.*expert_q_mu.*finite"):
        OGPoE.load(bad)


def test_ogpoe_load_refuses_bad_metadata(saved_ogpoe, tmp_path):
    meta = _meta_with(saved_ogpoe, lambda m: m["params"].update(num_inducing=-5))
    bad = _tamper(saved_ogpoe, tmp_path / "meta.npz", meta=meta)
    with pytest.raises(ValueError, match=r"meta\.npz.*num_inducing"):
        OGPoE.load(bad)


def test_ogpoe_load_refuses_wrong_shapes(saved_ogpoe, tmp_path):
    bad = _tamper(saved_ogpoe, tmp_path / "shape.npz", expert_q_cov=lambda a: a[..., :-1])
    with pytest.raises(ValueError, match=r"shape\.npz.*expert_q_cov.*shape"):
        OGPoE.load(bad)
    bad = _tamper(saved_ogpoe, tmp_path / "centers.npz", centers=lambda a: a[:, :0])
    with pytest.raises(ValueError, match=r"centers\.npz.*centers.*shape"):
        OGPoE.load(bad)


def test_ogpoe_load_refuses_an_unknown_version(saved_ogpoe, tmp_path):
    meta = _meta_with(saved_ogpoe, lambda m: m.update(format_version=99))
    bad = _tamper(saved_ogpoe, tmp_path / "v99.npz", meta=meta)
    with pytest.raises(ValueError, match=r"v99\.npz.*format version 99"):
        OGPoE.load(bad)


def test_ogpoe_load_refuses_a_global_expert_without_its_inducing_inputs(tmp_path):
    x = np.linspace(-3, 3, 60)[:, None]
    on = SharedOptions(global_expert=True)
    model = OGPoE(num_inducing=6, cluster_size=1.5, max_iter=10, mode="shared", shared=on)
    path = model.fit(x, np.sin(x[:, 0]), 20).save(tmp_path / "global.npz")
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if k != "shared_Z"}
    np.savez(tmp_path / "noZ.npz", **arrays)
    with pytest.raises(ValueError, match=r"noZ\.npz.*shared_Z"):
        OGPoE.load(tmp_path / "noZ.npz")
    bad = _tamper(path, tmp_path / "bigZ.npz", shared_Z=lambda a: np.vstack([a, a]))
    with pytest.raises(ValueError, match=r"bigZ\.npz.*shared_Z"):
        OGPoE.load(bad)


def test_ogpoe_load_of_truncated_or_foreign_files_names_the_file(saved_ogpoe, tmp_path):
    data = saved_ogpoe.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "text.npz").write_text("not a model")
    with zipfile.ZipFile(tmp_path / "empty.npz", "w"):
        pass
    for name in ("cut.npz", "text.npz", "empty.npz"):
        with pytest.raises(ValueError, match=name.replace(".", r"\.")):
            OGPoE.load(tmp_path / name)
    with pytest.raises(FileNotFoundError, match=r"missing\.npz"):
        OGPoE.load(tmp_path / "missing.npz")


def test_parameter_and_friction_files_are_validated(tmp_path):
    path = CableRobotParameters().save(tmp_path / "params.npz")
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.npz"):
        CableRobotParameters.load(tmp_path / "cut.npz")
    bad = _tamper(path, tmp_path / "neg.npz", cable_stiffness=np.asarray(-1.0))
    with pytest.raises(ValueError, match=r"neg\.npz.*cable_stiffness"):
        CableRobotParameters.load(bad)
    missing = tmp_path / "missing_field.npz"
    with np.load(path) as d:
        np.savez(missing, **{k: d[k] for k in d.files if k != "length"})
    with pytest.raises(ValueError, match=r"missing_field\.npz.*length"):
        CableRobotParameters.load(missing)

    rng = np.random.default_rng(0)
    q, qd, pull = rng.normal(size=(3, 60))
    gp = GPFriction.fit(q, qd, pull, 2.0 * qd + 0.1 * np.sin(q), max_iter=20)
    fpath = gp.save(tmp_path / "friction.npz")
    bad = _tamper(fpath, tmp_path / "fnan.npz", alpha=lambda a: np.full_like(a, np.nan))
    with pytest.raises(ValueError, match=r"fnan\.npz.*alpha"):
        GPFriction.load(bad)
    bad = _tamper(fpath, tmp_path / "fshape.npz", X_train=lambda a: a[:, :2])
    with pytest.raises(ValueError, match=r"fshape\.npz.*X_train"):
        GPFriction.load(bad)
    fdata = fpath.read_bytes()
    (tmp_path / "fcut.npz").write_bytes(fdata[:100])
    with pytest.raises(ValueError, match=r"fcut\.npz"):
        GPFriction.load(tmp_path / "fcut.npz")


# ------------------------------------------------------------------ the streaming learner


def _ogpoe():
    return OGPoE(num_inducing=6, cluster_size=1.0, standardize=False, max_iter=20)


def _batch(i, n=20):
    x = np.linspace(-3, 3, 200)[:, None]
    sl = slice((i * n) % 200, (i * n) % 200 + n)
    return x[sl], np.sin(x[sl, 0])


def test_online_learner_refuses_bad_data_at_submit():
    with OnlineLearner(_ogpoe()) as learner:
        X, y = _batch(0)
        y = y.copy()
        y[3] = np.nan
        with pytest.raises(ValueError, match="y must be finite"):
            learner.submit(X, y)
        with pytest.raises(ValueError, match="X must have 1 column"):
            learner.submit(*_batch(1))  # fine
            learner.wait()
            learner.submit(np.zeros((4, 2)), np.zeros(4))
        assert learner.wait(timeout=60)
        assert learner.error is None


class _FailsOnce:
    """A model whose update fails on one marked batch (y[0] == 99) and works otherwise."""

    is_fitted = False
    mean_function = None

    def __init__(self):
        self.seen = []

    def partial_fit(self, X, y):
        if np.any(y == 99.0):
            raise FloatingPointError("boom")
        self.seen.extend(np.asarray(y).tolist())
        self.is_fitted = True
        return self

    def snapshot(self):
        other = _FailsOnce()
        other.seen, other.is_fitted = list(self.seen), self.is_fitted
        return other

    def predict(self, X):
        return np.zeros(len(X))


def test_a_failed_update_keeps_the_other_queued_batches_and_reaches_every_caller():
    model = _FailsOnce()
    learner = OnlineLearner(model)
    gate = threading.Event()
    original = model.partial_fit

    def slow_first(X, y):
        gate.wait(10)  # hold the first update so the next batches queue and merge
        return original(X, y)

    model.partial_fit = slow_first
    learner.submit(np.zeros((1, 1)), [1.0])
    learner.submit(np.zeros((1, 1)), [99.0])
    for v in (2.0, 3.0, 4.0):
        learner.submit(np.zeros((1, 1)), [v])
    gate.set()
    with pytest.raises(RuntimeError, match="boom"):
        learner.wait(timeout=30)
    assert sorted(model.seen) == [1.0, 2.0, 3.0, 4.0]  # nothing behind the bad batch was lost
    # the error reaches every caller, on any thread, until cleared
    seen = []

    def other_thread():
        try:
            learner.predict([[0.0]])
        except RuntimeError as exc:
            seen.append(exc)

    t = threading.Thread(target=other_thread)
    t.start()
    t.join()
    assert seen and "boom" in str(seen[0])
    with pytest.raises(RuntimeError, match="boom"):
        learner.predict([[0.0]])
    err = learner.clear_error()
    assert isinstance(err, FloatingPointError)
    assert learner.predict([[0.0]]).shape == (1,)
    learner.close()


def test_on_error_callback_receives_the_failure_and_the_batch():
    got = []
    learner = OnlineLearner(_FailsOnce(), on_error=lambda exc, X, y: got.append((exc, y)))
    learner.submit(np.zeros((1, 1)), [99.0])
    learner.submit(np.zeros((1, 1)), [1.0])
    assert learner.wait(timeout=30)
    learner.close()
    assert len(got) == 1 and isinstance(got[0][0], FloatingPointError)
    np.testing.assert_array_equal(got[0][1], [99.0])
    assert learner.model.seen == [1.0]


def _gated_learner(model, **kwargs):
    """An OnlineLearner whose first update starts (``started``) and then waits until the
    learner is being closed (the stop marker is queued): no sleeps, no timing assumptions."""
    started, gate = threading.Event(), threading.Event()
    original = model.partial_fit

    def partial_fit(X, y):
        if not started.is_set():
            started.set()
            assert gate.wait(timeout=60), "the learner was never closed"
        return original(X, y)

    model.partial_fit = partial_fit
    learner = OnlineLearner(model, **kwargs)
    put = learner._queue.put

    def put_then_open_gate(item, *args):
        out = put(item, *args)
        if not isinstance(item, tuple):  # the stop marker (batches are tuples)
            gate.set()
        return out

    learner._queue.put = put_then_open_gate
    return learner, started


def test_a_with_block_that_raises_still_trains_the_queued_batches():
    model = _FailsOnce()
    learner, started = _gated_learner(model)
    with pytest.raises(KeyError), learner:
        learner.submit(np.zeros((1, 1)), [0.0])
        assert started.wait(timeout=60)  # batch 0 in training, the others queued behind it
        for v in range(1, 5):
            learner.submit(np.zeros((1, 1)), [float(v)])
        raise KeyError("user code failed")
    assert sorted(model.seen) == [0.0, 1.0, 2.0, 3.0, 4.0]
    # unless told otherwise: the queued batches are dropped, the one in training finishes
    model2 = _FailsOnce()
    learner2, started2 = _gated_learner(model2, drain_on_exit=False)
    with pytest.raises(KeyError), learner2:
        learner2.submit(np.zeros((1, 1)), [0.0])
        assert started2.wait(timeout=60)
        for v in range(1, 5):
            learner2.submit(np.zeros((1, 1)), [float(v)])
        raise KeyError("user code failed")
    assert model2.seen == [0.0]


def test_ogpoe_input_scale_from_a_fitted_scaler_and_round_trip(tmp_path):
    class Scaler:  # the attributes of a fitted sklearn StandardScaler
        mean_, scale_ = np.array([0.5]), np.array([2.0])

    x = np.linspace(-3, 3, 40)[:, None]
    model = OGPoE(num_inducing=6, cluster_size=1.0, max_iter=10, input_scale=Scaler())
    model.partial_fit(x[:20], np.sin(x[:20, 0])).partial_fit(x[20:], np.sin(x[20:, 0]))
    np.testing.assert_array_equal(model.x_mean_, [0.5])
    np.testing.assert_array_equal(model.x_scale_, [2.0])
    back = OGPoE.load(model.save(tmp_path / "scaled.npz"))
    np.testing.assert_array_equal(back.predict(x), model.predict(x))
    assert back.input_scale == [[0.5], [2.0]]
