import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from continuumkit import geometry
from continuumkit.control import (
    BroydenJacobian,
    OnlineJacobian,
    finite_difference_jacobian,
    resolved_rate,
)

J0 = np.array([[0.02, -0.01, 0.005, 0.0], [0.0, 0.017, -0.012, 0.001], [0.003, 0.002, 0.004, 1.0]])


def _rel_err(J, J_true):
    return np.linalg.norm(J - J_true) / np.linalg.norm(J_true)


def _step(rng):
    """A random actuator step moving the tip ~0.1 mm per actuator (columns differ in scale)."""
    return rng.normal(size=J0.shape[1]) * 1e-4 / np.linalg.norm(J0, axis=0)


def _drive(est, J_true, n, rng, orientation=None, Q_of_k=None):
    """Feed n random small steps of a world with Jacobian J_true (or Q_k J0 s if Q_of_k)."""
    T_prev = np.eye(3)
    for k in range(n):
        dq = _step(rng)
        if Q_of_k is not None:
            Q = Q_of_k(k)
            J_true = Q @ J0
            T_now = Q  # the tip frame turns with the world
        else:
            T_now = T_prev
        dx = J_true @ dq
        if orientation == "full":
            est.update(dq, dx, T_prev, T_now)
        elif orientation == "tangent":
            est.update(dq, dx, T_prev[:, 2], T_now[:, 2])
        else:
            est.update(dq, dx)
        T_prev = T_now
    return J_true


@pytest.mark.parametrize("orientation", [None, "tangent", "full"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_converges_to_a_constant_scaled_rotated_jacobian(orientation, seed):
    rng = np.random.default_rng(seed)
    Q = Rotation.random(random_state=seed).as_matrix()
    Q = geometry.so3_exp(0.6 * geometry.so3_log(Q) / np.linalg.norm(geometry.so3_log(Q)))
    s = rng.uniform(0.5, 2.0)
    J_true = s * Q @ J0
    est = OnlineJacobian(J0, orientation=orientation)
    _drive(est, J_true, 600, rng, orientation)
    assert _rel_err(est.jacobian_, J_true) < 1e-3
    assert est.sigma_ == pytest.approx(1.0 / s, rel=1e-4)
    # D is J0 rotated: singular values (hence rank) are preserved exactly
    np.testing.assert_allclose(
        np.linalg.svd(est.direction_, compute_uv=False), np.linalg.svd(J0, compute_uv=False)
    )


@pytest.mark.parametrize("orientation", ["tangent", "full"])
def test_tracks_a_rigid_rotation_of_the_whole_world(orientation):
    rng = np.random.default_rng(3)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])

    def Q_of_k(k):
        return geometry.so3_exp(axis * 0.004 * k)  # 1.2 rad over the run

    est = OnlineJacobian(J0, orientation=orientation)
    J_true = _drive(est, None, 300, rng, orientation, Q_of_k)
    assert _rel_err(est.jacobian_, J_true) < 1e-2
    # without correction the error would be that of a 1.2 rad rotation
    assert _rel_err(J0, J_true) > 0.5


def test_full_orientation_uses_the_world_frame_product():
    # a known rotation between samples: T_now = Q T_prev. The update must rotate D by Q.
    rng = np.random.default_rng(4)
    T_prev = Rotation.random(random_state=4).as_matrix()
    Q = geometry.so3_exp([0.0, 0.0, 0.3])
    est = OnlineJacobian(J0, orientation="full", orientation_weight=1.0, magnitude_filter=0.0)
    dq = rng.normal(size=4) * 1e-2
    est.update(dq, Q @ J0 @ dq, T_prev, Q @ T_prev)
    np.testing.assert_allclose(est.direction_, Q @ J0, atol=1e-12)
    # the body-frame product T_prev^T T_now would rotate by T_prev^T Q T_prev instead
    wrong = T_prev.T @ Q @ T_prev
    assert np.linalg.norm(est.direction_ - wrong @ J0) > 1e-3


def test_sigma_falls_as_the_robot_lengthens():
    # a growing robot: the same actuator step moves the tip further as the body gets longer
    rng = np.random.default_rng(5)
    est = OnlineJacobian(J0, orientation=None)
    sigmas = []
    for k in range(400):
        gain = 1.0 + k / 100.0  # length grows 5x over the run
        dq = rng.normal(size=4) * 1e-2
        est.update(dq, gain * J0 @ dq)
        sigmas.append(est.sigma_)
    assert np.all(np.diff(sigmas) <= 1e-15)
    assert sigmas[-1] < 0.25


def test_updates_below_the_noise_floor_are_skipped_never_nan():
    est = OnlineJacobian(J0, orientation=None, noise_floor=1e-5)
    before = est.jacobian_.copy()
    J = est.update(np.zeros(4), np.zeros(3))
    assert est.last_info_.skipped and "predicted" in est.last_info_.reason
    J = est.update([1e-2, 0, 0, 0], [0.0, 0.0, 1e-9])
    assert est.last_info_.skipped and "measured" in est.last_info_.reason
    np.testing.assert_array_equal(J, before)
    assert est.n_skipped_ == 2 and est.n_updates_ == 0
    # anti-parallel measured motion is a valid (half-turn) correction, still finite
    dq = np.array([1e-2, 0, 0, 0])
    J = est.update(dq, -J0 @ dq)
    assert np.isfinite(J).all() and not est.last_info_.skipped


@settings(max_examples=40)
@given(st.integers(0, 2**31 - 1))
def test_estimate_stays_finite_and_full_rank_under_random_data(seed):
    rng = np.random.default_rng(seed)
    est = OnlineJacobian(J0, orientation="tangent")
    t = np.array([0.0, 0.0, 1.0])
    for _ in range(30):
        t_new = t + rng.normal(size=3) * 0.05
        est.update(rng.normal(size=4) * 1e-2, rng.normal(size=3) * 1e-3, t, t_new)
        t = t_new
    J = est.jacobian_
    assert np.isfinite(J).all()
    assert np.linalg.matrix_rank(J) == 3


def test_broyden_baseline_converges_on_a_constant_jacobian():
    rng = np.random.default_rng(6)
    J_true = 1.5 * geometry.so3_exp([0.2, -0.1, 0.3]) @ J0
    est = BroydenJacobian(J0)
    for _ in range(300):
        dq = rng.normal(size=4) * 1e-2
        est.update(dq, J_true @ dq)
    assert _rel_err(est.jacobian_, J_true) < 1e-3


def test_finite_difference_jacobian_and_resolved_rate():
    A = np.array([[1.0, 2.0], [0.0, 1.0], [3.0, -1.0]])

    def measure(q):
        return A @ q + 0.5 * q[0] ** 2 * np.array([1.0, 0.0, 0.0])

    J = finite_difference_jacobian(measure, [0.0, 0.0], 1e-6)
    np.testing.assert_allclose(J, A, atol=1e-5)
    J = finite_difference_jacobian(measure, [1.0, 0.0], [1e-6, 1e-3])
    np.testing.assert_allclose(J, A + np.array([[1.0, 0], [0, 0], [0, 0]]), atol=1e-5)
    dx = np.array([0.01, 0.002, -0.004])
    dq = resolved_rate(A, dx)
    np.testing.assert_allclose(dq, np.linalg.lstsq(A, dx, rcond=None)[0])
    assert np.max(np.abs(resolved_rate(A, dx, step_limit=1e-3))) == pytest.approx(1e-3)
    damped = resolved_rate(A, dx, damping=1.0)
    assert np.linalg.norm(damped) < np.linalg.norm(dq)
    est = OnlineJacobian(J0)
    np.testing.assert_allclose(J0 @ est.command([0.01, 0.0, 0.02]), [0.01, 0.0, 0.02], atol=1e-12)


def test_bad_input():
    with pytest.raises(ValueError, match="J0"):
        OnlineJacobian(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="J0"):
        OnlineJacobian(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="orientation"):
        OnlineJacobian(J0, orientation="pose")
    with pytest.raises(ValueError, match="orientation_weight"):
        OnlineJacobian(J0, orientation_weight=1.5)
    with pytest.raises(ValueError, match="magnitude_filter"):
        OnlineJacobian(J0, magnitude_filter=1.0)
    est = OnlineJacobian(J0, orientation="tangent")
    with pytest.raises(ValueError, match="orientation_prev"):
        est.update(np.ones(4) * 1e-2, np.ones(3) * 1e-3)
    with pytest.raises(ValueError, match="dq"):
        est.update(np.ones(3), np.ones(3), [0, 0, 1], [0, 0, 1])
    with pytest.raises(ValueError, match="dx"):
        est.update(np.ones(4), [np.nan, 0, 0], [0, 0, 1], [0, 0, 1])
    with pytest.raises(ValueError, match="step"):
        finite_difference_jacobian(lambda q: q, [0.0, 1.0], [1e-3, 0.0])
    with pytest.raises(TypeError, match="measure"):
        finite_difference_jacobian(None, [0.0], 1e-3)
    with pytest.raises(ValueError, match="dx_desired"):
        resolved_rate(J0, [1.0, 2.0])


def test_broyden_skips_steps_at_the_noise_floor():
    est = BroydenJacobian(J0, noise_floor=1e-4)
    rng = np.random.default_rng(3)
    # a near-zero actuator step with a noisy measured motion must not put noise / |dq| into J
    J = est.update(np.full(4, 1e-9), rng.normal(scale=3e-4, size=3))
    np.testing.assert_array_equal(J, J0)
    assert est.n_skipped_ == 1 and est.n_updates_ == 0
    J = est.update(np.array([0.0, 0.0, 0.0, 1e-2]), J0 @ np.array([0.0, 0.0, 0.0, 1e-2]))
    assert est.n_updates_ == 1 and np.all(np.isfinite(J))
