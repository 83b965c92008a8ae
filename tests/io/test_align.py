"""Time alignment: exact for signals the interpolation represents, never extrapolated."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import continuumkit as ck
from continuumkit.io import Series, align, nearest_indices

W, V = np.array([0.3, -1.2, 0.5]), np.array([0.01, 0.02, -0.03])


def _rotating_pose(t, w=W, v=V):
    P = np.tile(np.eye(4), (len(t), 1, 1))
    P[:, :3, :3] = ck.geometry.so3_exp(t[:, None] * w)
    P[:, :3, 3] = t[:, None] * v
    return P


@given(st.floats(5.0, 200.0), st.floats(0.0, 0.05))
def test_linear_signals_and_constant_rate_rotations_are_exact(rate, shift):
    t_fast = np.sort(np.random.default_rng(1).uniform(0, 1, 40))
    t_slow = np.linspace(shift, 1.0, 9)
    vec = Series(t_fast, np.stack([2 * t_fast + 1, -t_fast], 1), "vector")
    pose = Series(t_slow, _rotating_pose(t_slow), "pose")
    t, (a, b) = align(vec, pose, rate=rate)
    assert t[0] >= max(t_fast[0], t_slow[0]) and t[-1] <= min(t_fast[-1], t_slow[-1])
    np.testing.assert_allclose(np.diff(t), 1.0 / rate, rtol=1e-9)
    np.testing.assert_allclose(a.values, np.stack([2 * t + 1, -t], 1), atol=1e-12)
    # SLERP of a constant-rate rotation is that rotation; the translation is linear
    np.testing.assert_allclose(b.values, _rotating_pose(t), atol=1e-12)


def test_reference_times_outside_the_common_span_are_dropped():
    a = Series(np.linspace(0, 1, 11), np.arange(11.0)[:, None], "vector")
    b = Series(np.linspace(0.25, 2, 8), np.zeros((8, 3)), "magnetic_field")
    ref = np.linspace(-1, 3, 41)
    t, (ra, _) = align(a, b, reference=ref)
    assert t.min() >= 0.25 and t.max() <= 1.0
    np.testing.assert_allclose(ra.values[:, 0], 10 * t, atol=1e-12)
    with pytest.raises(ValueError, match="no extrapolation"):
        a.at([1.5])
    with pytest.raises(ValueError, match="share no time span"):
        align(a, Series([2.0, 3.0], [[0.0], [1.0]], "vector"), rate=10)
    with pytest.raises(ValueError, match="exactly one of rate or reference"):
        align(a, b)


def test_joint_states_interpolate_velocity_and_effort_too():
    t = np.linspace(0, 1, 5)
    js = Series(
        t,
        t[:, None] * [1, 2],
        "joint_state",
        names=("a", "b"),
        velocity=np.ones((5, 2)),
        effort=t[:, None] * [3, 3],
    )
    out = js.at([0.1, 0.6])
    np.testing.assert_allclose(out.values, [[0.1, 0.2], [0.6, 1.2]])
    np.testing.assert_allclose(out.effort, [[0.3, 0.3], [1.8, 1.8]])
    assert out.names == ("a", "b")


def test_unsorted_and_duplicate_stamps_are_put_in_order():
    s = Series([0.2, 0.0, 0.1, 0.1], [[2.0], [0.0], [1.0], [9.0]], "vector").sorted()
    np.testing.assert_array_equal(s.t, [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(s.values[:, 0], [0.0, 1.0, 2.0])


def test_images_are_matched_to_the_nearest_frame_not_interpolated():
    frames = Series([0.0, 0.1, 0.2], np.zeros((3, 2, 2, 3), np.uint8), "image")
    np.testing.assert_array_equal(nearest_indices(frames, [0.01, 0.06, 0.14, 0.5]), [0, 1, 1, 2])
    with pytest.raises(TypeError, match="nearest_indices"):
        frames.at([0.05])


def test_quaternion_round_trip_including_half_turns():
    rng = np.random.default_rng(0)
    R = ck.geometry.so3_exp(rng.normal(size=(50, 3)))
    half = ck.geometry.so3_exp(np.pi * np.eye(3))
    for M in (R, half):
        q = ck.io.matrix_to_quaternion(M)
        np.testing.assert_allclose(ck.io.quaternion_to_matrix(q), M, atol=1e-14)
        assert np.all(q[..., 3] >= 0)
