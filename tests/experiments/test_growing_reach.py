"""The reaching runs of the growing-robot experiments (magnet feedback, noise, walls)."""

import numpy as np
import pytest

import continuumkit as ck
from continuumkit.experiments import growing_reach as gr
from continuumkit.sim import GrowingWorld, branching_channel
from continuumkit.sim import growing_loops as gl

Q0 = np.array([6e3, 6e3, 6e3, 0.15])


def _check_rows(rows):
    ctrl, loc, total = rows[:, 0], rows[:, 1], rows[:, 2]
    assert np.all(np.isfinite(rows))
    # total = |target - actual| <= |target - estimate| + |estimate - actual|
    assert np.all(total <= ctrl + loc + 1e-12)
    assert np.all(total >= np.abs(ctrl - loc) - 1e-12)


def test_free_reach_with_magnet_feedback():
    targets = [np.array([0.03, 0.0, 0.2]), np.array([0.0, 0.03, 0.21])]
    world = GrowingWorld()
    rows, actual, estimated, body = gl.reach_run(
        world, "corrected", targets, [True, True], Q0, seed=0, speed=2e-3, dwell=10
    )
    _check_rows(rows)
    assert rows.shape == (2, 5)
    assert actual.shape == estimated.shape and actual.shape[1] == 3
    # the localizer follows the tip to about a millimetre along the whole path
    assert np.median(np.linalg.norm(actual - estimated, axis=1)) < 2e-3
    assert np.all(rows[:, 2] < 0.01)  # both targets reached to within 10 mm
    assert np.all(rows[:, 4] == 0)  # free space: never in contact
    np.testing.assert_allclose(body[-1], actual[-1], atol=1e-9)  # the body ends at the tip
    # the same seed draws the same sensor errors and noise
    again = gl.reach_run(world, "corrected", targets, [True, True], Q0, 0, 2e-3, 10)[0]
    np.testing.assert_array_equal(rows, again)


def test_channel_reach_makes_wall_contact():
    world = GrowingWorld(walls=branching_channel())
    waypoints, is_target = gr._branch_waypoints("upper", stations=(0.07,))
    assert is_target == [False, True]
    rows, actual, _, body = gl.reach_run(
        world, "corrected", waypoints, is_target, np.array([6e3, 6e3, 6e3, 0.1]), 0, 3e-3, 8
    )
    _check_rows(rows)
    assert rows[0, 4] == 1  # the body touches the channel walls at the target
    assert actual[-1, 0] > 0.02  # the tip went into the upper branch
    assert rows[0, 2] < 0.012  # within the 7.5 mm play plus a few mm
    play = (0.035 - world.robot.body_diameter) / 2
    assert np.max(np.abs(body[:, 1])) < play + 1e-3  # the floor and lid hold the body


def test_quick_free_reach_experiment():
    result = ck.experiments.run("growing-reach-free", quick=True)
    m = result.metrics
    for key in ("total_error_mean_mm", "total_error_sd_mm", "final_length_mm"):
        assert key in result.published and key in result.sources
    assert m["corrected_total_error_mean_mm"] < m["uncorrected_total_error_mean_mm"]
    assert m["total_error_mean_mm"] < 15.0
    assert 250.0 < m["final_length_mm"] < 350.0
    assert len(result.tables["targets (corrected)"]) == 5
    assert set(gl.ESTIMATORS) <= {row["estimator"] for row in result.tables["estimators"]}
    # actuator noise is what limits the corrected controller here
    assert m["exact_actuators_total_error_mean_mm"] < m["total_error_mean_mm"]
    assert "paths" in result.figures


def test_branch_waypoints_lie_on_the_branch_axes():
    for branch, sign in (("upper", 1), ("middle", 0), ("lower", -1)):
        waypoints, _ = gr._branch_waypoints(branch)
        d = waypoints[-1] - waypoints[0]
        angle = np.arctan2(d[0], d[2])
        assert angle == pytest.approx(sign * 0.61)
