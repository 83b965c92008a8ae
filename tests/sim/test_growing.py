import numpy as np
import pytest

from continuumkit.kinematics import VineRobot
from continuumkit.sim import Actuators, Box, GrowingWorld, Prism, branching_channel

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


def _box_penetration(box, p, r):
    """The box's depth formula written out in its own frame (the old implementation)."""
    local = box.rotation().T @ (np.asarray(p) - np.asarray(box.center))
    return max(0.0, -np.max(np.abs(local) - (np.asarray(box.half_extents) + r)))


def test_box_halfspaces_give_the_box_depth():
    rng = np.random.default_rng(0)
    box = Box((0.02, -0.01, 0.2), (0.01, 0.03, 0.05), yaw=0.4)
    world = GrowingWorld(walls=[box])
    pts = rng.uniform([-0.03, -0.06, 0.12], [0.07, 0.04, 0.28], (400, 3))
    depth = np.asarray(world._penetration(pts))[:, 0]
    r = VINE.body_diameter / 2
    expected = [_box_penetration(box, p, r) for p in pts]
    np.testing.assert_allclose(depth, expected, atol=1e-15)
    assert (depth > 0).sum() > 20 and (depth == 0).sum() > 20  # both cases were exercised


def test_prism_depth_and_winding():
    tri = [(0.0, 0.2), (0.05, 0.2), (0.0, 0.3)]
    a, b = Prism(tri, 0.05), Prism(tri[::-1], 0.05)
    for na, nb in zip(a.halfspaces(), b.halfspaces(), strict=True):
        assert na.shape == nb.shape
    world_a, world_b = GrowingWorld(walls=[a]), GrowingWorld(walls=[b])
    r = VINE.body_diameter / 2
    pts = np.array(
        [
            [0.01, 0.0, 0.22],  # inside: nearest face x = 0 at 0.01, depth 0.01 + r
            [-0.005, 0.0, 0.25],  # outside the x = 0 face by 5 mm: depth r - 0.005
            [-0.02, 0.0, 0.25],  # 20 mm out: no contact
            [0.01, 0.07, 0.22],  # above the prism by 20 mm: no contact
        ]
    )
    for world in (world_a, world_b):
        d = np.asarray(world._penetration(pts))[:, 0]
        np.testing.assert_allclose(d, [0.01 + r, r - 0.005, 0.0, 0.0], atol=1e-15)
    with pytest.raises(ValueError, match="convex"):
        Prism([(0, 0), (1, 0), (0.2, 0.2), (0, 1)])
    with pytest.raises(ValueError, match="three"):
        Prism([(0, 0), (1, 0)])


def test_channel_lid_holds_the_body_in_the_section():
    out_of_plane = np.array([0.0, 9e3, 0.0])  # bends toward (cos 120, sin 120): mostly +y
    closed = GrowingWorld(walls=branching_channel())
    slot = GrowingWorld(walls=branching_channel(height=None))
    free = VINE.tip_pose(out_of_plane, 0.25)[:3, 3]
    tip_closed = closed.tip_pose(out_of_plane, 0.25)[:3, 3]
    tip_slot = slot.tip_pose(out_of_plane, 0.25)[:3, 3]
    play = (0.035 - VINE.body_diameter) / 2
    assert abs(free[1]) > 0.05  # the free tip leaves the section
    assert abs(tip_closed[1]) < play + 2e-4  # floor / lid: the tip stays within the play
    assert abs(tip_slot[1]) > 2 * play  # an open slot lets it bend out of the plane
    assert np.max(np.abs(closed.shape(out_of_plane, 0.25)[1][:, 1])) < play + 2e-4


def test_channel_geometry_bad_input():
    with pytest.raises(ValueError, match="branch_length"):
        branching_channel(branch_length=0.03)
    with pytest.raises(ValueError, match="angle"):
        branching_channel(angle=2.0)


def test_actuator_lag_noise_and_limits():
    act = Actuators(time_constant=0.2, sample_time=0.1)
    act.reset([0.0, 0.0, 0.0, 0.2])
    gain = 1 - np.exp(-0.5)
    np.testing.assert_allclose(act([1e3, 2e3, 0.0, 0.25]), [gain * 1e3, gain * 2e3, 0.0, 0.25])
    # the lag remembers: a second sample closes the same fraction of what is left
    np.testing.assert_allclose(act([1e3, 2e3, 0.0, 0.25])[0], 1e3 * (1 - (1 - gain) ** 2))
    no_lag = Actuators()
    np.testing.assert_allclose(no_lag([5e3, 0.0, 1e3, 0.3]), [5e3, 0.0, 1e3, 0.3])
    # saturation at the robot's range, and the achieved values kept
    np.testing.assert_allclose(no_lag([5e4, -1.0, 1e3, 2.0]), [2e4, 0.0, 1e3, VINE.max_length])
    np.testing.assert_allclose(no_lag.achieved_, [2e4, 0.0, 1e3, VINE.max_length])
    noisy = Actuators(pressure_noise=50.0, length_noise=2e-4)
    rng = np.random.default_rng(1)
    draws = np.array([noisy([1e4, 1e4, 1e4, 0.3], rng) for _ in range(2000)])
    np.testing.assert_allclose(draws.std(axis=0), [50, 50, 50, 2e-4], rtol=0.06)
    np.testing.assert_allclose(draws.mean(axis=0), [1e4, 1e4, 1e4, 0.3], rtol=1e-3)
    with pytest.raises(ValueError, match="command"):
        no_lag([1.0, 2.0])
    with pytest.raises(ValueError, match="time_constant"):
        Actuators(time_constant=-1.0)
