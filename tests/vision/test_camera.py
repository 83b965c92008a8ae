"""Pinhole camera: OpenCV's projection formulas, constructors and input checks."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import continuumkit as ck
from continuumkit import geometry
from continuumkit.vision import PinholeCamera

K = np.array([[810.0, 0.5, 322.0], [0.0, 805.0, 241.0], [0.0, 0.0, 1.0]])


def _opencv_formula(X, K, R, t, dist):
    """cv2.projectPoints written out (OpenCV docs, 'Camera Calibration and 3D Reconstruction')."""
    k1, k2, p1, p2, k3 = dist
    Xc = X @ R.T + t
    x, y = Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2]
    r2 = x**2 + y**2
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x**2)
    yd = y * radial + p1 * (r2 + 2 * y**2) + 2 * p2 * x * y
    return np.stack([K[0, 0] * xd + K[0, 1] * yd + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=1)


def test_projection_of_known_points():
    cam = PinholeCamera(
        np.diag([800.0, 800.0, 1.0]) + np.array([[0, 0, 320], [0, 0, 240], [0, 0, 0]]),
        np.eye(3),
        [0, 0, 0.5],
    )
    uv = cam.project([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, -0.02, 0.5]])
    # on the axis: the principal point; 1 cm right at 0.5 m: 16 px; 2 cm up at 1 m: 16 px up
    np.testing.assert_allclose(uv, [[320, 240], [336, 240], [320, 224]], atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3),
    st.lists(st.floats(-0.2, 0.2), min_size=5, max_size=5),
)
def test_projection_matches_the_opencv_formulas(rvec, dist):
    rng = np.random.default_rng(0)
    dist = np.array(dist) * np.array([1, 1, 0.05, 0.05, 1])
    t = np.array([0.01, -0.02, 0.4])
    cam = PinholeCamera.from_opencv(rvec, t, K, dist)
    X = rng.uniform(-0.05, 0.05, (20, 3))
    expected = _opencv_formula(X, K, geometry.so3_exp(rvec), t, dist)
    np.testing.assert_allclose(cam.project(X), expected, rtol=1e-12, atol=1e-9)


def test_projection_matches_cv2_when_installed():
    cv2 = pytest.importorskip("cv2")
    rvec, tvec = np.array([0.1, -0.2, 0.05]), np.array([0.01, 0.02, 0.35])
    dist = np.array([-0.12, 0.05, 0.001, -0.002, 0.01])
    X = np.random.default_rng(1).uniform(-0.04, 0.04, (15, 3))
    K0 = K.copy()
    K0[0, 1] = 0.0  # cv2.projectPoints ignores the skew entry
    ref, _ = cv2.projectPoints(X, rvec, tvec, K0, dist)
    cam = PinholeCamera.from_opencv(rvec, tvec, K0, dist)
    np.testing.assert_allclose(cam.project(X), ref[:, 0, :], atol=1e-6)


def test_look_at_puts_the_target_at_the_image_centre_and_up_up():
    cam = PinholeCamera.look_at([0.3, 0.1, 0.2], [0.0, 0.0, 0.05], up=[0, 0, 1])
    np.testing.assert_allclose(cam.project([[0.0, 0.0, 0.05]]), [[319.5, 239.5]], atol=1e-9)
    above = cam.project([[0.0, 0.0, 0.06]])
    assert above[0, 1] < 239.5  # world up is image up (smaller v)


def test_scaled_camera_matches_a_resized_image():
    cam = PinholeCamera.look_at([0.3, 0.1, 0.2], [0.0, 0.0, 0.05])
    half = cam.scaled(0.5)
    X = np.random.default_rng(2).uniform(-0.03, 0.03, (10, 3))
    # pixel centre u in the full image sits at (u + 1/2) / 2 - 1/2 in the half-size image
    np.testing.assert_allclose(half.project(X), (cam.project(X) + 0.5) / 2 - 0.5, atol=1e-12)
    assert half.image_size == (320, 240)


def test_rigid_motion_of_world_and_camera_leaves_the_image_unchanged():
    cam = PinholeCamera.look_at([0.3, 0.1, 0.2], [0.0, 0.0, 0.05])
    G = geometry.se3_exp([0.01, -0.02, 0.03, 0.2, -0.1, 0.3])
    X = np.random.default_rng(3).uniform(-0.03, 0.03, (10, 3))
    moved = X @ G[:3, :3].T + G[:3, 3]
    Ginv = np.linalg.inv(G)
    cam2 = cam.replace(R=cam.R @ Ginv[:3, :3], t=cam.R @ Ginv[:3, 3] + cam.t)
    np.testing.assert_allclose(cam2.project(moved), cam.project(X), atol=1e-9)


def test_bad_cameras_and_points_are_rejected():
    with pytest.raises(ValueError, match="K"):
        PinholeCamera(np.eye(2), np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="R must be a rotation"):
        PinholeCamera(K, 2 * np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="dist"):
        PinholeCamera(K, np.eye(3), np.zeros(3), dist=[0.1, 0.2])
    cam = PinholeCamera(K, np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="in front"):
        cam.project([[0.0, 0.0, -1.0]])
    with pytest.raises(ValueError, match="points"):
        cam.project([[0.0, 0.0]])
    with pytest.raises(ValueError, match="finite"):
        cam.project([[np.nan, 0.0, 1.0]])
    assert isinstance(ck.vision.PinholeCamera, type)
