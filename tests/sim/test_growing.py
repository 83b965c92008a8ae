import numpy as np
import pytest

from continuumkit.kinematics import VineRobot
from continuumkit.sim import Box, GrowingWorld, branching_channel

VINE = VineRobot()
WALL = Box((0.06, 0.0, 0.25), (0.02, 0.1, 0.15))  # inner face at x = 0.04


@pytest.fixture(scope="module")
def walled():
    return GrowingWorld(walls=[WALL])


def test_free_space_is_the_vine_model():
    world = GrowingWorld()
    for p, h in (([0.0, 0.0, 0.0], 0.2), ([8e3, 1e3, 0.0], 0.3), ([0.0, 5e3, 9e3], 0.44)):
        np.testing.assert_allclose(world.tip_pose(p, h), VINE.tip_pose(p, h), atol=1e-14)
    assert world.max_penetration([1e3, 0, 0], 0.3) == 0.0


def test_a_wall_deflects_the_tip_only_while_in_contact(walled):
    toward = np.array([8e3, 0.0, 0.0])  # bends toward +x, into the wall
    away = np.array([0.0, 4e3, 4e3])  # bends toward -x, away from it
    walled.reset()
    free_away = VINE.tip_pose(away, 0.3)[:3, 3]
    np.testing.assert_allclose(walled.tip_pose(away, 0.3)[:3, 3], free_away, atol=1e-9)
    walled.reset()
    free_toward = VINE.tip_pose(toward, 0.3)[:3, 3]
    tip = walled.tip_pose(toward, 0.3)[:3, 3]
    assert np.linalg.norm(tip - free_toward) > 0.05  # the free tip would be 0.21 m out in x
    # the centreline stays a body radius from the wall face (up to the penalty's give)
    _, pts = walled.shape(toward, 0.3)
    assert pts[:, 0].max() < 0.04 - VINE.body_diameter / 2 + 1e-4
    assert walled.max_penetration(toward, 0.3) < 1e-4
    # contact is lost again when the pressure is released
    released = walled.tip_pose([0.0, 0.0, 0.0], 0.3)[:3, 3]
    np.testing.assert_allclose(released, [0.0, 0.0, 0.3], atol=1e-6)


def test_the_branching_channel_guides_the_body():
    world = GrowingWorld(walls=branching_channel())
    straight = world.tip_pose([0.0, 0.0, 0.0], 0.3)[:3, 3]
    np.testing.assert_allclose(straight, [0.0, 0.0, 0.3], atol=1e-9)  # no contact down the middle
    world.reset()
    bent = world.tip_pose([3e3, 0.0, 0.0], 0.3)[:3, 3]
    free = VINE.tip_pose([3e3, 0.0, 0.0], 0.3)[:3, 3]
    assert bent[0] < free[0] - 0.03  # the trunk wall holds the body back
    assert world.max_penetration([3e3, 0.0, 0.0], 0.3) < 1e-4


def test_warm_start_reproduces_the_equilibrium(walled):
    walled.reset()
    a = walled.tip_pose([8e3, 0.0, 0.0], 0.3)
    b = walled.tip_pose([8e3, 0.0, 0.0], 0.3)
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_bad_input():
    with pytest.raises(ValueError, match="half_extents"):
        Box((0, 0, 0), (0.1, -0.1, 0.1))
    with pytest.raises(ValueError, match="center"):
        Box((0, 0), (0.1, 0.1, 0.1))
    with pytest.raises(TypeError, match="walls"):
        GrowingWorld(walls=["wall"])
    with pytest.raises(ValueError, match="n_segments"):
        GrowingWorld(n_segments=1)
    with pytest.raises(ValueError, match="pressures"):
        GrowingWorld().tip_pose([-1.0, 0.0, 0.0], 0.3)
