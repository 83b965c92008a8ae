import numpy as np
import pytest
import scipy.linalg
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

import continuumkit as ck
from continuumkit import geometry as g

vec3 = arrays(np.float64, 3, elements=st.floats(-10, 10, allow_nan=False, allow_infinity=False))


def _random_rotations(n, seed=0):
    return Rotation.random(n, random_state=seed).as_matrix()


def _assert_rotation(R, tol=1e-12):
    R = np.asarray(R)
    eye = np.broadcast_to(np.eye(3), R.shape)
    assert np.abs(np.swapaxes(R, -1, -2) @ R - eye).max() < tol
    assert np.abs(np.linalg.det(R) - 1.0).max() < tol


def test_hat_is_cross_product_and_vee_inverts_it():
    rng = np.random.default_rng(1)
    w, v = rng.normal(size=(2, 50, 3))
    W = g.hat(w)
    assert W.shape == (50, 3, 3)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", W, v), np.cross(w, v), atol=1e-14)
    np.testing.assert_allclose(W, -np.swapaxes(W, -1, -2))
    np.testing.assert_allclose(g.vee(W), w, atol=0)


def test_so3_exp_matches_scipy_expm_including_small_angles():
    rng = np.random.default_rng(2)
    w = rng.normal(size=(40, 3)) * rng.choice([1e-12, 1e-7, 1e-3, 0.05, 0.5, 2.0, 3.1], (40, 1))
    w[0] = 0.0
    R = g.so3_exp(w)
    for wi, Ri in zip(w, R, strict=True):
        np.testing.assert_allclose(Ri, scipy.linalg.expm(g.hat(wi)), atol=1e-14)
    assert np.array_equal(g.so3_exp(np.zeros(3)), np.eye(3))


def test_so3_log_inverts_exp_over_the_whole_ball():
    rng = np.random.default_rng(3)
    special = [0.0, 1e-12, 1e-9, 1e-5, 1e-3, 0.1, 1.5, 1.6]
    near_pi = np.pi - np.array([1e-3, 1e-5, 1e-7, 1e-9, 1e-12, 0.0])
    angles = np.concatenate([rng.uniform(0, np.pi, 280), special, near_pi])
    axes = rng.normal(size=(len(angles), 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    w = axes * angles[:, None]
    # log is unique only up to the sign of the axis at exactly pi: compare rotations there
    back = g.so3_log(g.so3_exp(w))
    np.testing.assert_allclose(g.so3_exp(back), g.so3_exp(w), atol=1e-13)
    np.testing.assert_allclose(np.linalg.norm(back, axis=1), angles, atol=1e-12)
    # away from pi the log is accurate to rounding
    mask = angles < 3.0
    np.testing.assert_allclose(g.so3_log(g.so3_exp(w[mask])), w[mask], atol=1e-13, rtol=0)


def test_exp_of_log_recovers_random_rotations_and_half_turns():
    R = _random_rotations(500)
    np.testing.assert_allclose(g.so3_exp(g.so3_log(R)), R, atol=1e-13)
    half = Rotation.from_rotvec(np.pi * np.eye(3)).as_matrix()
    w = g.so3_log(half)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), np.pi, atol=1e-12)
    np.testing.assert_allclose(g.so3_exp(w), half, atol=1e-12)


def test_se3_exp_matches_expm_and_log_round_trips():
    rng = np.random.default_rng(4)
    xi = rng.normal(size=(60, 6))
    # rotation angles in [0, pi), where the log is unique
    xi[:, 3:] /= np.linalg.norm(xi[:, 3:], axis=1, keepdims=True)
    xi[:, 3:] *= rng.choice([0.0, 1e-10, 1e-4, 0.3, 1.0, 3.0], (60, 1))
    T = g.se3_exp(xi)
    for x, Ti in zip(xi, T, strict=True):
        M = np.zeros((4, 4))
        M[:3, :3], M[:3, 3] = g.hat(x[3:]), x[:3]
        np.testing.assert_allclose(Ti, scipy.linalg.expm(M), atol=1e-13)
    np.testing.assert_allclose(g.se3_log(T), xi, atol=1e-12)
    np.testing.assert_allclose(g.se3_inv(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-13)


def test_se3_log_near_half_turn():
    xi = np.array([0.1, -0.2, 0.3, 0.0, 0.0, np.pi - 1e-9])
    np.testing.assert_allclose(g.se3_log(g.se3_exp(xi)), xi, atol=1e-8)


@given(vec3, vec3)
def test_rodrigues_align_properties(a, b):
    assume(np.linalg.norm(a) > 1e-6 and np.linalg.norm(b) > 1e-6)
    R = g.rodrigues_align(a, b)
    _assert_rotation(R)
    err = R @ (a / np.linalg.norm(a)) - b / np.linalg.norm(b)
    assert np.linalg.norm(err) < 1e-12


@given(vec3, st.floats(-1e-6, 1e-6), st.sampled_from([1.0, -1.0]))
def test_rodrigues_align_nearly_parallel_and_antiparallel(a, eps, sign):
    assume(np.linalg.norm(a) > 1e-3)
    perturb = np.cross(a, [0.3, -0.5, 0.8]) * eps
    b = sign * a + perturb
    R = g.rodrigues_align(a, b)
    _assert_rotation(R)
    assert np.linalg.norm(R @ a / np.linalg.norm(a) - b / np.linalg.norm(b)) < 1e-12


def test_rodrigues_align_parallel_is_identity_and_antiparallel_is_half_turn():
    a = np.array([0.3, -1.2, 2.0])
    assert np.abs(g.rodrigues_align(a, 5 * a) - np.eye(3)).max() < 1e-15
    for v in (a, np.array([1.0, 0, 0]), np.array([0, 0, -2.0])):
        R = g.rodrigues_align(v, -v)
        _assert_rotation(R, 1e-14)
        np.testing.assert_allclose(R @ v, -v, atol=1e-14)
        assert abs(np.trace(R) + 1.0) < 1e-14  # angle pi


def test_rodrigues_align_is_the_minimal_rotation_of_eq_2_8():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 100, 3))
    R = g.rodrigues_align(a, b)
    an = a / np.linalg.norm(a, axis=1, keepdims=True)
    bn = b / np.linalg.norm(b, axis=1, keepdims=True)
    w = np.cross(an, bn)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    t = np.arccos(np.clip(np.sum(an * bn, axis=1), -1, 1))
    W = g.hat(w)
    direct = np.eye(3) + np.sin(t)[:, None, None] * W + (1 - np.cos(t))[:, None, None] * (W @ W)
    np.testing.assert_allclose(R, direct, atol=1e-12)


def test_rodrigues_align_broadcasts():
    a = np.array([0.0, 0.0, 1.0])
    b = np.random.default_rng(6).normal(size=(7, 3))
    R = g.rodrigues_align(a, b)
    assert R.shape == (7, 3, 3)
    np.testing.assert_allclose(R @ a, b / np.linalg.norm(b, axis=1, keepdims=True), atol=1e-14)


def test_mean_rotation_of_identical_rotations_is_that_rotation():
    R = _random_rotations(1, seed=7)[0]
    Rs = np.stack([R] * 5)
    np.testing.assert_allclose(g.mean_rotation(Rs, np.arange(1.0, 6.0)), R, atol=1e-14)
    np.testing.assert_allclose(g.mean_rotation(Rs), R, atol=1e-14)


def test_mean_rotation_is_symmetric_and_left_invariant():
    R = _random_rotations(1, seed=8)[0]
    d = np.array([0.1, -0.2, 0.05])
    Rs = np.stack([R @ g.so3_exp(d), R @ g.so3_exp(-d)])
    np.testing.assert_allclose(g.mean_rotation(Rs, [2.0, 2.0]), R, atol=1e-14)
    Rs = _random_rotations(6, seed=9)
    w = np.random.default_rng(9).uniform(0.1, 1.0, 6)
    Q = _random_rotations(1, seed=10)[0]
    M = g.mean_rotation(Rs, w)
    _assert_rotation(M)
    np.testing.assert_allclose(g.mean_rotation(Q @ Rs, w), Q @ M, atol=1e-12)
    one_hot = np.zeros(6)
    one_hot[3] = 1.0
    np.testing.assert_allclose(g.mean_rotation(Rs, one_hot), Rs[3], atol=1e-13)


def test_mean_rotation_batched():
    Rs = _random_rotations(12, seed=11).reshape(3, 4, 3, 3)
    M = g.mean_rotation(Rs, np.ones((3, 4)))
    assert M.shape == (3, 3, 3)
    for i in range(3):
        np.testing.assert_allclose(M[i], g.mean_rotation(Rs[i]), atol=1e-14)


def test_project_to_so3_fixes_reflections():
    M = np.diag([1.0, 1.0, -1.0]) * 0.9
    _assert_rotation(g.project_to_so3(M))


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: g.rodrigues_align([0, 0, 0], [1, 0, 0]), "a"),
        (lambda: g.rodrigues_align([1, 0, 0], [0, 0, 0]), "b"),
        (lambda: g.rodrigues_align([1, np.nan, 0], [1, 0, 0]), "a"),
        (lambda: g.rodrigues_align([1, 0], [1, 0, 0]), "a"),
        (lambda: g.so3_exp([1.0, 2.0]), "omega"),
        (lambda: g.so3_exp([np.inf, 0, 0]), "omega"),
        (lambda: g.so3_log(np.eye(4)), "R"),
        (lambda: g.se3_exp(np.zeros(3)), "xi"),
        (lambda: g.se3_inv(np.ones((4, 4))), "T"),
        (lambda: g.hat(np.zeros((3, 2))), "w"),
        (lambda: g.mean_rotation(np.eye(3)), "Rs"),
        (lambda: g.mean_rotation(np.stack([np.eye(3)] * 2), [1.0, -1.0]), "weights"),
        (lambda: g.mean_rotation(np.stack([np.eye(3)] * 2), [0.0, 0.0]), "weights"),
        (lambda: g.mean_rotation(np.stack([np.eye(3)] * 2), [1.0]), "weights"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        call()


def test_non_numeric_input_raises_type_error():
    with pytest.raises(TypeError, match="omega"):
        g.so3_exp("abc")
    with pytest.raises(TypeError, match="omega"):
        g.so3_exp([1j, 0, 0])


def test_outputs_are_numpy_float64():
    out = ck.geometry.so3_exp([0.1, 0.2, 0.3])
    assert type(out) is np.ndarray and out.dtype == np.float64


def test_reverse_mode_gradients_are_finite_at_zero_angle():
    import jax
    import jax.numpy as jnp

    def tip_sum(k):
        return g.kernels.se3_exp(jnp.array([0.0, 0.0, 0.1, k[0], k[1], 0.0]))[:3, 3].sum()

    grad = np.asarray(jax.grad(tip_sum)(jnp.zeros(2)))
    assert np.all(np.isfinite(grad))
    # p = (I + [w]/2 + ...) v at w = 0: d p / d w_y = e_y x v / 2 = +0.05 x, d p / d w_x = -0.05 y
    np.testing.assert_allclose(grad, [-0.05, 0.05], atol=1e-15)
    assert np.all(
        np.isfinite(
            np.asarray(
                jax.grad(lambda w: g.kernels.so3_log(g.kernels.so3_exp(w)).sum())(
                    jnp.array([1e-3, 0.0, 0.0])
                )
            )
        )
    )
