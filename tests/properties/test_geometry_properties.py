"""Properties of the SO(3)/SE(3) helpers over the whole input range (hypothesis)."""

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from continuumkit import geometry as g

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, 3, elements=finite)
# a rotation vector of angle below pi (so3_log's principal range)
rotvec = arrays(np.float64, 3, elements=st.floats(-1.8, 1.8)).filter(
    lambda w: np.linalg.norm(w) < np.pi - 1e-3
)
exponent = st.integers(-300, 300)


def _is_rotation(R, tol=1e-12):
    return (
        np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max() < tol
        and abs(np.linalg.det(R) - 1.0) < tol
    )


@given(rotvec)
def test_so3_log_inverts_exp(w):
    R = g.so3_exp(w)
    assert _is_rotation(R)
    np.testing.assert_allclose(g.so3_log(R), w, atol=1e-9)


@given(rotvec, arrays(np.float64, 3, elements=st.floats(-1, 1)))
def test_se3_inverse_undoes_the_pose(w, p):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = g.so3_exp(w), p
    np.testing.assert_allclose(g.se3_inv(T) @ T, np.eye(4), atol=1e-12)


@given(vec3, vec3, exponent)
def test_rodrigues_align_at_any_scale(a, b, k):
    """R a/|a| = b/|b| for vectors of any magnitude the float range holds (1e-300 to 1e300)."""
    assume(np.max(np.abs(a)) > 1e-3 and np.max(np.abs(b)) > 1e-3)
    scale = 10.0**k
    R = g.rodrigues_align(a * scale, b * scale)
    assert _is_rotation(R)
    ua, ub = a / np.linalg.norm(a), b / np.linalg.norm(b)
    np.testing.assert_allclose(R @ ua, ub, atol=1e-12)
    np.testing.assert_allclose(R, g.rodrigues_align(a, b), atol=1e-13)


@given(vec3)
def test_rodrigues_align_of_a_vector_onto_itself_is_the_identity(a):
    assume(np.max(np.abs(a)) > 1e-3)
    np.testing.assert_allclose(g.rodrigues_align(a, 3.0 * a), np.eye(3), atol=1e-14)


@given(st.lists(rotvec, min_size=1, max_size=5), st.data())
def test_mean_rotation_is_a_rotation_and_left_invariant(ws, data):
    Rs = np.stack([g.so3_exp(w) for w in ws])
    weights = np.array(data.draw(st.lists(st.floats(0.1, 10), min_size=len(ws), max_size=len(ws))))
    M = g.mean_rotation(Rs, weights)
    assert _is_rotation(M, 1e-10)
    Q = g.so3_exp(data.draw(rotvec))
    np.testing.assert_allclose(g.mean_rotation(Q @ Rs, weights), Q @ M, atol=1e-9)
    # the order of the rotations does not matter
    perm = np.random.default_rng(len(ws)).permutation(len(ws))
    np.testing.assert_allclose(g.mean_rotation(Rs[perm], weights[perm]), M, atol=1e-10)


@given(rotvec, st.floats(0.05, 1.5))
def test_mean_rotation_of_a_close_pair_is_the_geodesic_midpoint(w, angle):
    """Two rotations within 90 deg of their midpoint: the chordal mean is that midpoint."""
    n = w / max(np.linalg.norm(w), 1e-9)
    assume(np.linalg.norm(w) > 1e-6)
    C = g.so3_exp(w)
    R1, R2 = C @ g.so3_exp(angle * n), C @ g.so3_exp(-angle * n)
    np.testing.assert_allclose(g.mean_rotation(np.stack([R1, R2])), C, atol=1e-10)


@given(rotvec, st.floats(1.05, 4.0))
def test_matrices_that_are_not_rotations_are_refused(w, factor):
    R = g.so3_exp(w)
    with pytest.raises(ValueError, match="Rs must be rotation matrices"):
        g.mean_rotation(np.stack([R, factor * R]))
    with pytest.raises(ValueError, match="Rs must be rotation matrices"):
        g.mean_rotation(np.stack([R, -R]))  # det -1
    g.check_rotations(R, "R")  # the rotation itself passes
