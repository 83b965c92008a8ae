import numpy as np
import pytest

from continuumkit import geometry
from continuumkit.control import OnlineJacobian, finite_difference_jacobian
from continuumkit.kinematics import ConstantCurvatureSegment, VineRobot

VINE = VineRobot()


def test_no_or_equal_pressure_keeps_the_body_straight():
    for p in ([0.0, 0.0, 0.0], [7e3, 7e3, 7e3]):
        T = VINE.tip_pose(p, 0.3)
        np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, 0.3], atol=1e-15)
        np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-15)


@pytest.mark.parametrize("i", [0, 1, 2])
def test_one_muscle_bends_the_body_toward_its_side(i):
    p = np.zeros(3)
    p[i] = 10e3
    k = VINE.curvature(p)
    kappa = (2 / 3) * VINE.strain_per_pascal * 10e3 / VINE.muscle_offset
    assert np.linalg.norm(k) == pytest.approx(kappa)
    tip = VINE.tip_pose(p, 0.3)[:3, 3]
    theta = VINE.muscle_angles[i]
    direction = tip[:2] / np.linalg.norm(tip[:2])
    np.testing.assert_allclose(direction, [np.cos(theta), np.sin(theta)], atol=1e-12)
    # the same arc as the constant-curvature segment
    seg = ConstantCurvatureSegment(0.3, 0.01)
    np.testing.assert_allclose(VINE.tip_pose(p, 0.3), seg.tip_pose(k), atol=1e-15)


def test_curvature_is_linear_in_the_pressures():
    rng = np.random.default_rng(0)
    a, b = rng.uniform(0, 8e3, (2, 3))
    np.testing.assert_allclose(
        VINE.curvature(a + b), VINE.curvature(a) + VINE.curvature(b), rtol=1e-12
    )


def test_cycling_the_pressures_rotates_the_tip_by_120_degrees():
    p = np.array([3e3, 9e3, 1e3])
    tip = VINE.tip_pose(p, 0.25)[:3, 3]
    turned = VINE.tip_pose(np.roll(p, 1), 0.25)[:3, 3]  # muscle i's pressure moves to i + 1
    np.testing.assert_allclose(turned, geometry.rot_z(2 * np.pi / 3) @ tip, atol=1e-14)


def test_jacobian_matches_finite_differences_and_the_controller_init():
    p, h = np.array([4e3, 1e3, 6e3]), 0.31
    J = VINE.jacobian(p, h)
    u0 = np.append(p, h)
    steps = np.array([1.0, 1.0, 1.0, 1e-6])
    central = np.stack(
        [
            (
                VINE.tip_pose((u0 + d)[:3], (u0 + d)[3])[:3, 3]
                - VINE.tip_pose((u0 - d)[:3], (u0 - d)[3])[:3, 3]
            )
            / (2 * d.max())
            for d in np.diag(steps)
        ],
        axis=1,
    )
    np.testing.assert_allclose(J, central, rtol=1e-6, atol=1e-13)
    # one actuator at a time (forward differences), as the controller is initialised
    fd = finite_difference_jacobian(lambda u: VINE.tip_pose(u[:3], u[3])[:3, 3], u0, steps)
    np.testing.assert_allclose(fd, J, rtol=2e-3, atol=1e-12)
    # straight body: growing moves the tip along the body axis
    np.testing.assert_allclose(VINE.jacobian([0.0, 0.0, 0.0], 0.2)[:, 3], [0, 0, 1], atol=1e-15)
    # the estimator starting from J at one configuration learns J at another
    J_far = VINE.jacobian([9e3, 2e3, 0.0], 0.4)
    est = OnlineJacobian(J, orientation=None)
    rng = np.random.default_rng(1)
    for _ in range(400):
        dq = rng.normal(size=4) * np.array([50.0, 50.0, 50.0, 1e-4])
        est.update(dq, J_far @ dq)
    rel = np.linalg.norm(est.jacobian_ - J_far) / np.linalg.norm(J_far)
    assert rel < np.linalg.norm(J - J_far) / np.linalg.norm(J_far)


def test_batched_tip_poses_and_backbone():
    P = np.random.default_rng(2).uniform(0, 2e4, (5, 3))
    T = VINE.tip_pose(P, np.full(5, 0.2))
    assert T.shape == (5, 4, 4)
    np.testing.assert_allclose(T[3], VINE.tip_pose(P[3], 0.2), atol=1e-15)
    pts = VINE.backbone(P[0], 0.2, 30)
    np.testing.assert_allclose(pts[-1], T[0, :3, 3], atol=1e-14)


def test_bad_input():
    with pytest.raises(ValueError, match="pressures"):
        VINE.tip_pose([-1.0, 0.0, 0.0], 0.2)
    with pytest.raises(ValueError, match="pressures"):
        VINE.tip_pose([0.0, 0.0, 1e6], 0.2)
    with pytest.raises(ValueError, match="pressures"):
        VINE.tip_pose([0.0, 0.0], 0.2)
    with pytest.raises(ValueError, match="length"):
        VINE.tip_pose([0.0, 0.0, 0.0], 0.5)
    with pytest.raises(ValueError, match="length"):
        VINE.tip_pose([0.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="muscle_offset"):
        VineRobot(muscle_offset=-0.01)
    np.testing.assert_allclose(VINE.clip_pressures([-5.0, 3e4, 1e3]), [0.0, 2e4, 1e3])
