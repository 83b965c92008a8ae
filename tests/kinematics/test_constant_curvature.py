import numpy as np
import pytest
import scipy.linalg
from hypothesis import given
from hypothesis import strategies as st

from continuumkit import geometry
from continuumkit.kinematics import (
    ConstantCurvatureSegment,
    PiecewiseConstantCurvatureRobot,
    arc_from_cable_lengths,
    integrate_centerline,
)

SEG = ConstantCurvatureSegment(length=0.2, cable_radius=0.01, n_cables=3)
curv = st.floats(-40.0, 40.0, allow_nan=False)


def _expm_tip(kappa, h):
    M = np.zeros((4, 4))
    M[:3, :3] = geometry.hat([kappa[0], kappa[1], 0.0]) * h
    M[2, 3] = h
    return scipy.linalg.expm(M)


def test_spec_fixture():
    T = SEG.tip_pose([3.0, 4.0])
    np.testing.assert_allclose(T[:3, 3], [0.07355163, -0.05516372, 0.16829420], atol=5e-9)
    np.testing.assert_allclose(
        SEG.cable_lengths([3.0, 4.0]), [0.192, 0.209196, 0.198804], atol=5e-7
    )


@pytest.mark.parametrize("scale", [0.0, 1e-12, 1e-6, 1e-3, 1.0, 10.0, 30.0])
def test_tip_pose_equals_expm_of_the_twist(scale):
    rng = np.random.default_rng(int(scale * 1e3) % 2**32)
    for kappa in rng.normal(size=(20, 2)) * scale:
        np.testing.assert_allclose(SEG.tip_pose(kappa), _expm_tip(kappa, SEG.length), atol=1e-12)


@given(curv, curv)
def test_tip_pose_equals_expm_property(kx, ky):
    np.testing.assert_allclose(SEG.tip_pose([kx, ky]), _expm_tip([kx, ky], 0.2), atol=1e-12)


def test_straight_and_nearly_straight_are_exact():
    T = SEG.tip_pose([0.0, 0.0])
    expected = np.eye(4)
    expected[2, 3] = 0.2
    assert np.array_equal(T, expected)
    for k in (1e-12, 1e-9, 1e-6):
        # second-order expansion of the arc: x = h^2 ky / 2, y = -h^2 kx / 2, z = h (1 - k^2 h^2/6)
        p = SEG.tip_pose([k, 2 * k])[:3, 3]
        h = 0.2
        np.testing.assert_allclose(
            p, [h**2 * 2 * k / 2, -(h**2) * k / 2, h * (1 - 5 * k**2 * h**2 / 6)], rtol=1e-12
        )


@given(curv, curv, st.floats(-np.pi, np.pi))
def test_rotating_the_bending_plane_rotates_the_tip_about_z(kx, ky, phi):
    c, s = np.cos(phi), np.sin(phi)
    p = SEG.tip_pose([kx, ky])[:3, 3]
    q = SEG.tip_pose([c * kx - s * ky, s * kx + c * ky])[:3, 3]
    np.testing.assert_allclose(q, geometry.rot_z(phi) @ p, atol=1e-13)


def test_batched_shapes_match_single_calls():
    kappa = np.random.default_rng(0).uniform(-20, 20, size=(2, 5, 2))
    T = SEG.tip_pose(kappa)
    assert T.shape == (2, 5, 4, 4)
    np.testing.assert_allclose(T[1, 3], SEG.tip_pose(kappa[1, 3]), atol=0)
    assert SEG.cable_lengths(kappa).shape == (2, 5, 3)
    assert SEG.backbone(kappa, 7).shape == (2, 5, 7, 3)


def test_cable_lengths_match_the_length_of_the_cable_path():
    rng = np.random.default_rng(1)
    for kappa in rng.uniform(-30, 30, size=(4, 2)):
        th = SEG.cable_angles
        offsets = SEG.cable_radius * np.stack([np.cos(th), np.sin(th), 0 * th], axis=1)

        def polyline(n, kappa=kappa, offsets=offsets):
            rod = integrate_centerline([kappa[0], kappa[1], 0.0], SEG.length, n)
            path = rod.positions[:, None] + np.einsum("kij,nj->kni", rod.rotations, offsets)
            return np.linalg.norm(np.diff(path, axis=0), axis=-1).sum(axis=0)

        # the chord error is O(ds^2): Richardson extrapolation leaves O(ds^4)
        extrapolated = (4 * polyline(1000) - polyline(500)) / 3
        np.testing.assert_allclose(SEG.cable_lengths(kappa), extrapolated, rtol=1e-11)


def test_equally_spaced_cables_sum_to_n_h():
    kappa = np.random.default_rng(2).uniform(-30, 30, size=(50, 2))
    for n in (3, 4, 6):
        seg = ConstantCurvatureSegment(0.15, 0.008, n_cables=n)
        np.testing.assert_allclose(seg.cable_lengths(kappa).sum(-1), n * 0.15, rtol=1e-13)


def test_cable_jacobian_is_the_constant_derivative():
    J = SEG.cable_jacobian()
    assert J.shape == (3, 2)
    for kappa in np.random.default_rng(3).uniform(-20, 20, size=(5, 2)):
        fd = np.stack(
            [
                (SEG.cable_lengths(kappa + d) - SEG.cable_lengths(kappa - d)) / 2e-4
                for d in 1e-4 * np.eye(2)
            ],
            axis=1,
        )
        np.testing.assert_allclose(fd, J, atol=1e-12)
    # cable 0 sits at theta = 0 on +x: bending toward +x (ky > 0) shortens it
    assert J[0, 1] == pytest.approx(-SEG.length * SEG.cable_radius)


@pytest.mark.parametrize("n", [3, 4, 7])
def test_inverse_cable_map_round_trips(n):
    seg = ConstantCurvatureSegment(0.12, 0.005, n_cables=n)
    kappa = np.random.default_rng(n).uniform(-25, 25, size=(30, 2))
    np.testing.assert_allclose(seg.curvature_from_cable_lengths(seg.cable_lengths(kappa)), kappa)


def test_arc_from_cable_lengths_recovers_curvature_and_length():
    rng = np.random.default_rng(4)
    for n in (3, 5):
        for h in (0.05, 0.3):
            seg = ConstantCurvatureSegment(h, 0.01, n_cables=n)
            kappa = rng.uniform(-20, 20, size=(10, 2))
            k_hat, h_hat = arc_from_cable_lengths(seg.cable_lengths(kappa), 0.01)
            np.testing.assert_allclose(k_hat, kappa, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(h_hat, h, rtol=1e-13)


def test_tip_position_jacobian_matches_finite_differences():
    kappa = np.array([7.0, -3.0])
    J = SEG.tip_position_jacobian(kappa)
    fd = np.stack(
        [
            (SEG.tip_pose(kappa + d)[:3, 3] - SEG.tip_pose(kappa - d)[:3, 3]) / 2e-6
            for d in 1e-6 * np.eye(2)
        ],
        axis=1,
    )
    np.testing.assert_allclose(J, fd, atol=1e-9)
    # straight: bending ky moves the tip toward +x by h^2 / 2
    J0 = SEG.tip_position_jacobian([0.0, 0.0])
    np.testing.assert_allclose(J0, [[0, 0.02], [-0.02, 0], [0, 0]], atol=1e-15)
    assert SEG.tip_position_jacobian(np.zeros((4, 2))).shape == (4, 3, 2)


def test_backbone_ends_at_the_tip():
    kappa = np.array([-5.0, 12.0])
    pts = SEG.backbone(kappa, 40)
    np.testing.assert_allclose(pts[0], 0.0, atol=0)
    np.testing.assert_allclose(pts[-1], SEG.tip_pose(kappa)[:3, 3], atol=1e-15)
    # arclength of the polyline approaches h from below
    length = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    assert 0.2 * (1 - 1e-3) < length <= 0.2


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"length": -0.1, "cable_radius": 0.01}, "length"),
        ({"length": 0.0, "cable_radius": 0.01}, "length"),
        ({"length": np.nan, "cable_radius": 0.01}, "length"),
        ({"length": 0.1, "cable_radius": -0.01}, "cable_radius"),
        ({"length": 0.1, "cable_radius": 0.01, "n_cables": 2}, "n_cables"),
    ],
)
def test_bad_segment_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        ConstantCurvatureSegment(**kwargs)


def test_bad_segment_types():
    with pytest.raises(TypeError, match="n_cables"):
        ConstantCurvatureSegment(0.1, 0.01, n_cables=3.5)
    with pytest.raises(TypeError, match="length"):
        ConstantCurvatureSegment("long", 0.01)


def test_bad_curvature_input():
    with pytest.raises(ValueError, match="curvature_xy"):
        SEG.tip_pose([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="curvature_xy"):
        SEG.cable_lengths([np.nan, 0.0])
    with pytest.raises(ValueError, match="cable_lengths"):
        SEG.curvature_from_cable_lengths([0.2, 0.2])
    with pytest.raises(ValueError, match="n_points"):
        SEG.backbone([0.0, 0.0], n_points=1)
    with pytest.raises(ValueError, match="cable_lengths"):
        arc_from_cable_lengths([0.2, 0.2], 0.01)


# -- multi-segment robots -----------------------------------------------------------------------


def _robot():
    return PiecewiseConstantCurvatureRobot(
        [ConstantCurvatureSegment(0.1, 0.01), ConstantCurvatureSegment(0.08, 0.008)]
    )


def test_single_segment_robot_equals_the_segment():
    robot = PiecewiseConstantCurvatureRobot([SEG])
    kappa = np.array([[4.0, -9.0]])
    np.testing.assert_allclose(robot.tip_pose(kappa), SEG.tip_pose(kappa[0]), atol=1e-15)


def test_equal_curvature_segments_join_into_one_arc():
    robot = PiecewiseConstantCurvatureRobot(
        [ConstantCurvatureSegment(0.05, 0.01), ConstantCurvatureSegment(0.15, 0.01)]
    )
    kappa = np.array([3.0, 4.0])
    np.testing.assert_allclose(robot.tip_pose([kappa, kappa]), SEG.tip_pose(kappa), atol=1e-15)


def test_multi_segment_product_of_exponentials():
    robot = _robot()
    q = np.array([[10.0, -4.0], [-20.0, 15.0]])
    T = robot.segment_poses(q)
    T1 = robot.segments[0].tip_pose(q[0])
    np.testing.assert_allclose(T[0], T1, atol=0)
    np.testing.assert_allclose(T[1], T1 @ robot.segments[1].tip_pose(q[1]), atol=1e-15)
    assert robot.tip_pose(np.zeros((6, 2, 2))).shape == (6, 4, 4)
    pts = robot.backbone(q, 10)
    assert pts.shape == (20, 3)
    np.testing.assert_allclose(pts[-1], T[1, :3, 3], atol=1e-15)
    np.testing.assert_allclose(pts[10], T[0, :3, 3], atol=1e-15)
    assert robot.cable_lengths(q).shape == (2, 3)
    assert robot.length == pytest.approx(0.18)


def test_multi_segment_tip_jacobian_matches_finite_differences():
    robot = _robot()
    q = np.array([[10.0, -4.0], [-20.0, 15.0]])
    J = robot.tip_jacobian(q)
    assert J.shape == (6, 4)
    T = robot.tip_pose(q)
    eps = 1e-6
    for col in range(4):
        dq = np.zeros(4)
        dq[col] = eps
        Tp = robot.tip_pose(q + dq.reshape(2, 2))
        Tm = robot.tip_pose(q - dq.reshape(2, 2))
        np.testing.assert_allclose(J[:3, col], (Tp[:3, 3] - Tm[:3, 3]) / (2 * eps), atol=1e-8)
        omega = geometry.so3_log(Tp[:3, :3] @ T[:3, :3].T) - geometry.so3_log(
            Tm[:3, :3] @ T[:3, :3].T
        )
        np.testing.assert_allclose(J[3:, col], omega / (2 * eps), atol=1e-7)
    assert robot.tip_jacobian(np.zeros((3, 2, 2))).shape == (3, 6, 4)


def test_bad_robot_input():
    with pytest.raises(ValueError, match="segments"):
        PiecewiseConstantCurvatureRobot([])
    with pytest.raises(TypeError, match="segments"):
        PiecewiseConstantCurvatureRobot([object()])
    with pytest.raises(ValueError, match="curvatures"):
        _robot().tip_pose([1.0, 2.0])
