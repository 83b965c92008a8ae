"""The CTR truth world: mismatch, tracker noise, and an obstacle that deflects only in contact."""

import numpy as np
import pytest

from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.sim.ctr import CTRWorld, PlaneObstacle, mismatched_robot

BETA = np.array([-0.12, -0.10, -0.08])
ALPHA = np.array([0.0, 0.3, -0.2])


@pytest.fixture(scope="module")
def nominal():
    return ConcentricTubeRobot.reference()


def test_mismatch_changes_the_tip_by_millimetres(nominal):
    true = mismatched_robot(nominal, curvature_scale=0.9)
    a = nominal.solve(BETA, ALPHA).tip_position
    b = true.solve(BETA, ALPHA).tip_position
    assert 1e-3 < np.linalg.norm(a - b) < 2e-2
    assert true.tubes[0].curvature == pytest.approx(0.9 * nominal.tubes[0].curvature)
    # no mismatch: the same robot
    same = mismatched_robot(nominal)
    assert np.allclose(same.solve(BETA, ALPHA).tip_position, a, atol=1e-12)


def test_obstacle_deflects_the_tip_only_in_contact(nominal):
    free_tip = nominal.solve(BETA, ALPHA).tip_position
    # a plane 3 mm short of the free tip along z: the tip must stop on it
    wall = PlaneObstacle(point=free_tip - [0.0, 0.0, 0.003], normal=[0.0, 0.0, -1.0])
    world = CTRWorld(nominal, tracker_noise=0.0, obstacle=wall)
    s = world.sample(BETA, ALPHA)
    assert s.in_contact
    assert abs(wall.gap(s.true)) < 1e-6  # on the plane
    assert s.contact_force @ wall.normal > 0  # pushes, never pulls
    assert np.linalg.norm(s.true - free_tip) > 1e-3
    # the same joints with the obstacle switched off: the free tip
    world.obstacle_active = False
    assert np.allclose(world.sample(BETA, ALPHA).true, free_tip, atol=1e-9)
    # an obstacle the tip does not reach changes nothing
    far = CTRWorld(
        nominal,
        tracker_noise=0.0,
        obstacle=PlaneObstacle(free_tip - [0, 0, 0.003], [0.0, 0.0, 1.0]),
    )
    s = far.sample(BETA, ALPHA)
    assert not s.in_contact and np.allclose(s.true, free_tip, atol=1e-9)


def test_tracker_noise_statistics(nominal):
    world = CTRWorld(nominal, tracker_noise=0.3e-3, seed=1)
    tip = world.true_tip(BETA, ALPHA)[0]
    err = np.array([world.sample(BETA, ALPHA).measured - tip for _ in range(100)])
    assert abs(err.std() - 0.3e-3) < 0.05e-3 and np.abs(err.mean(axis=0)).max() < 0.1e-3


def test_joint_offsets_are_applied(nominal):
    world = CTRWorld(nominal, alpha_offset=[0.0, 0.05, 0.0], tracker_noise=0.0)
    assert np.allclose(
        world.sample(BETA, ALPHA).true,
        nominal.solve(BETA, ALPHA + np.array([0.0, 0.05, 0.0])).tip_position,
        atol=1e-9,
    )
    with pytest.raises(ValueError, match="alpha_offset"):
        CTRWorld(nominal, alpha_offset=[0.0, 1.0])
