"""No recompilation in steady state: after a warm-up, the real-time entry points build no new
XLA program for any input size up to their documented limits (counted with JAX's own compile
events through :class:`continuumkit.runtime.CompileCounter`)."""

import numpy as np
import pytest

import continuumkit as ck
from continuumkit.learning.ogpoe import PREDICT_CHUNK
from continuumkit.localization import (
    MagnetLocalizer,
    ring_magnet_moment,
    sensor_array,
    simulate_readings,
)
from continuumkit.padding import bucket_size
from continuumkit.runtime import CompileCounter


def _programs(fn, inputs) -> int:
    with CompileCounter() as counter:
        for x in inputs:
            fn(x)
    return counter.programs


def test_online_jacobian_command_and_update():
    rng = np.random.default_rng(0)
    est = ck.control.OnlineJacobian(rng.normal(size=(3, 4)), orientation="tangent")
    z = np.array([0.0, 0.0, 1.0])

    def step(k):
        est.command(1e-3 * rng.normal(size=3), step_limit=500.0)
        t = z + 0.01 * k * np.array([0.0, 1.0, 0.0])
        est.update(1e-3 * rng.normal(size=4), 1e-3 * rng.normal(size=3), z, t / np.linalg.norm(t))

    _programs(step, range(2))
    assert _programs(step, range(2, 8)) == 0


def test_cable_observer_and_controller_steps():
    model = ck.dynamics.CableDrivenModel()
    obs = ck.dynamics.HighGainObserver(model, gain=80.0)
    obs.reset(np.full(3, 0.295), np.zeros(3))
    ctrl = ck.dynamics.ReferenceIntegralController(model, integral_gain=50.0, windup_limit=0.1)
    ctrl.reset()

    def step(k):
        q = np.full(3, 0.295) + 1e-4 * k
        x_hat = obs.update(q, np.zeros(3), [2.0, 0.5, 0.5], 1 / 150)
        ctrl.update([0.1, 0.0], q, np.zeros(3), x_hat=[x_hat[0], x_hat[1]])

    _programs(step, range(2))
    assert _programs(step, range(2, 8)) == 0


def test_ctr_solves_and_batches_of_any_size():
    # the JAX backend (the default, numba, compiles nothing with JAX; its kernels' single
    # specialization is tested in tests/kinematics/test_ctr_backends.py)
    robot = ck.kinematics.ConcentricTubeRobot.reference(backend="jax")
    b, a = robot.sample_joints(12, rng=1)
    shape = robot.solve(b[0], a[0])
    robot.solve(b[1], a[1], initial_guess=shape)
    robot.tip_positions(b[:3], a[:3])
    cold = _programs(lambda i: robot.solve(b[i], a[i]), range(2, 6))
    warm = _programs(lambda i: robot.solve(b[i], a[i], initial_guess=shape), range(6, 12))
    batch = _programs(lambda n: robot.tip_positions(*robot.sample_joints(n, rng=n)), [1, 5, 17])
    assert (cold, warm, batch) == (0, 0, 0)


def test_ctr_stability_checks():
    robot = ck.kinematics.ConcentricTubeRobot.reference()
    b, a = robot.sample_joints(6, rng=2)
    shapes = [robot.solve(b[i], a[i]) for i in range(6)]
    robot.stability(shapes[0])
    assert _programs(robot.stability, shapes[1:]) == 0


def test_cable_control_loop_ticks():
    from continuumkit.dynamics import ControlLoop
    from continuumkit.loop import run_loop
    from continuumkit.sim.cable_robot import CableRobotPlant, CableRobotRig

    model = ck.dynamics.CableDrivenModel()
    plant = CableRobotPlant()
    ctrl = ck.dynamics.ReferenceIntegralController(model)
    obs = ck.dynamics.HighGainObserver(model)

    def run(n):
        rig = CableRobotRig(plant, ctrl.pretension)
        targets = np.tile([0.05 * n, 0.0], (n, 1))
        policy = ControlLoop(ctrl, targets, rig.initial, np.full(3, ctrl.pretension), obs, plant.dt)
        run_loop(rig, policy)

    run(2)
    assert _programs(run, [3, 7, 20]) == 0  # any loop length


def test_magnet_localizer_solve():
    sensors, moment = sensor_array(), ring_magnet_moment()
    loc = MagnetLocalizer(sensors, moment)

    def solve(i):
        p = np.array([0.01 * i, 0.02, 0.1])
        loc.solve(simulate_readings(p, [0.0, 0.0, 1.0], moment, sensors, noise=0.0))

    _programs(solve, range(2))
    assert _programs(solve, range(2, 6)) == 0


def _stream(n, d, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 2, size=(n, d))
    return X, np.sin(X).sum(axis=1) + 0.05 * rng.normal(size=n)


def test_ogpoe_partial_fit_any_batch_size_up_to_the_largest_bucket():
    # training batches are padded to powers of two: warm each bucket once (8, 16, 32)
    X, y = _stream(400, 3, 0)
    # the published mode: the shared mode's reservoir also passes through padded sizes as the
    # stream starts (compiled by warm_up, below)
    model = ck.learning.OGPoE(
        num_inducing=10, cluster_size=100.0, max_iter=20, seed=0, mode="published"
    )
    pos = 0

    def batch(n):
        nonlocal pos
        model.partial_fit(X[pos : pos + n], y[pos : pos + n])
        pos += n

    _programs(batch, [32, 32, 16, 8])
    assert _programs(batch, [3, 29, 1, 11, 20, 32, 7]) == 0
    assert model.n_experts == 1


@pytest.mark.parametrize("mode", ["shared", "published"])
def test_ogpoe_warm_up_compiles_every_update_size_and_changes_nothing(mode):
    """After ``warm_up(64)`` a stream whose batches DP-means splits over several experts (so
    per-expert sample counts the batches themselves never show) compiles nothing, and the
    model trains exactly as an unwarmed copy does (in the shared mode the stream also takes the
    reservoir through its padded sizes and refits, which warm_up compiles too)."""
    X, y = _stream(700, 3, 2)
    model = ck.learning.OGPoE(num_inducing=10, cluster_size=1.5, max_iter=10, seed=0, mode=mode)
    model.partial_fit(X[:40], y[:40])
    twin = model.snapshot()
    assert model.warm_up(64) is model
    sizes = [64, 5, 37, 12, 60, 1, 23, 64, 9, 50]
    with CompileCounter() as counter:
        pos = 40
        for n in sizes:
            model.partial_fit(X[pos : pos + n], y[pos : pos + n])
            pos += n
    assert counter.programs == 0
    assert model.n_experts > 3  # the batches were split over several experts
    pos = 40
    for n in sizes:
        twin.partial_fit(X[pos : pos + n], y[pos : pos + n])
        pos += n
    np.testing.assert_array_equal(model.predict(X[:50]), twin.predict(X[:50]))
    with pytest.raises(RuntimeError, match="not fitted"):
        ck.learning.OGPoE().warm_up()
    with pytest.raises(ValueError, match="max_samples"):
        model.warm_up(0)


def test_ogpoe_predict_any_batch_size_and_a_growing_number_of_experts():
    X, y = _stream(600, 2, 1)
    model = ck.learning.OGPoE(num_inducing=8, cluster_size=1.0, max_iter=10, seed=0)
    sizes = [1, 3, 8, 9, 31, 100, PREDICT_CHUNK + 5]
    compiled_at, buckets_seen = [], set()
    for start in range(0, 600, 40):
        model.partial_fit(X[start : start + 40], y[start : start + 40])
        bucket = bucket_size(model.n_experts)
        programs = _programs(lambda n: model.predict(X[:n]), sizes)
        if programs:
            compiled_at.append(bucket)
        assert programs == 0 or bucket not in buckets_seen  # compiles once per power of two
        buckets_seen.add(bucket)
    assert model.n_experts > 8  # the stream crossed at least one power of two
    assert len(compiled_at) == len(buckets_seen)


@pytest.mark.slow
def test_segment_robot_frames_of_a_warmed_image_size():
    """After one frame of a size and the band warm-up up to that image's pixel count, new frames
    (other robot shapes, views and occluders, so other band sizes) compile nothing."""
    from continuumkit.sim.scenes import make_dataset
    from continuumkit.vision import ColorRangeBackground, segment_robot
    from continuumkit.vision.segmentation import warm_up_bands

    size = (160, 120)
    datasets = [make_dataset(n, n_images=4, image_size=size) for n in ("orthogonal", "endoscopic")]
    first = datasets[0].frames[0]
    bg = ColorRangeBackground()
    segment_robot(first.image, first.prior, datasets[0].camera, background=bg)
    assert warm_up_bands(first.prior, datasets[0].camera, max_pixels=size[0] * size[1]) >= 10
    for ds in datasets:
        for frame in ds.frames[1:]:
            with CompileCounter() as c:
                segment_robot(frame.image, frame.prior, ds.camera, background=bg)
            assert c.programs == 0, f"{ds.name}: {c.programs} new programs"
