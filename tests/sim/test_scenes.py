"""Synthetic segmentation scenes: ground truth consistency, mismatch, determinism."""

import numpy as np
import pytest

from continuumkit.sim import scenes
from continuumkit.vision import ColorRangeBackground, hard_mask, iou


@pytest.fixture(scope="module")
def occluded():
    return scenes.make_dataset("orthogonal-occluded", n_images=2, seed=0)


def test_ground_truth_masks_are_consistent(occluded):
    for f in occluded.frames:
        assert f.image.shape == (480, 640, 3) and f.image.dtype == np.uint8
        np.testing.assert_array_equal(f.visible_mask, f.robot_mask & ~f.occlusion_mask)
        np.testing.assert_array_equal(f.occlusion_mask, f.robot_mask & f.occluder_mask)
        # a 10 mm instrument: a footprint several times its share of the robot
        assert f.occluder_mask.sum() > 2 * f.occlusion_mask.sum()
        assert f.occlusion_mask.any()  # the instrument hides part of the robot
        assert 500 < f.robot_mask.sum() < 0.05 * f.robot_mask.size
        # the whole-robot mask is the true shape's silhouette seen by the true camera
        truth = hard_mask(occluded.true_camera, f.true_centerline, 0.5e-3)
        assert iou(truth, f.robot_mask) > 0.6


def test_colour_mask_fails_and_the_prior_is_off(occluded):
    bg = ColorRangeBackground()
    for f in occluded.frames:
        B = bg.mask(f.image)
        assert iou(~B, f.robot_mask) < 0.1  # the colour mask keeps far too much
        assert not B[f.visible_mask].mean() > 0.1  # and removes little of the robot
        prior = hard_mask(occluded.camera, f.prior.centerline(), f.prior.radius)
        assert 0.1 < iou(prior, f.robot_mask) < 0.7  # the model mismatch shows


def test_datasets_are_deterministic_and_validated():
    a = scenes.make_dataset("endoscopic", n_images=1, seed=3)
    b = scenes.make_dataset("endoscopic", n_images=1, seed=3)
    np.testing.assert_array_equal(a.frames[0].image, b.frames[0].image)
    assert not a.occluder and not a.frames[0].occlusion_mask.any()
    assert not a.frames[0].occluder_mask.any()
    with pytest.raises(ValueError, match="name"):
        scenes.make_dataset("side", n_images=1)


def _prior_iou(ds):
    return np.mean(
        [
            iou(hard_mask(ds.camera, f.prior.centerline(), f.prior.radius), f.robot_mask)
            for f in ds.frames
        ]
    )


def test_camera_error_is_calibrated_to_the_requested_prior_iou():
    for target in (0.28, 0.2):
        ds = scenes.make_dataset("orthogonal", n_images=2, seed=1, prior_iou=target)
        assert abs(_prior_iou(ds) - target) < 0.03
    fixed = scenes.make_dataset("orthogonal", n_images=1, seed=1, prior_iou=None)
    shift = np.linalg.norm(fixed.mismatch["camera_translation_error_m"])
    assert shift == pytest.approx(0.5e-3)
    with pytest.raises(ValueError, match="prior_iou"):
        scenes.make_dataset("orthogonal", n_images=1, prior_iou=1.5)


def test_an_unreachable_prior_iou_takes_the_nearest_with_a_warning():
    """A drawn error that no camera shift within the range brings to the target IoU (seed 8 of
    the full orthogonal-occluded set at 0.28; here a target no prior reaches) gives the dataset
    whose prior is nearest to it instead of failing."""
    with pytest.warns(UserWarning, match="using the nearest") as caught:
        ds = scenes.make_dataset("orthogonal", n_images=2, seed=1, prior_iou=0.95)
    reached = float(str(caught[0].message).split("nearest, ")[1].split(" ")[0])
    assert len(ds.frames) == 2
    assert _prior_iou(ds) == pytest.approx(reached, abs=1e-3) and reached < 0.95
    best_calibrated = scenes.make_dataset("orthogonal", n_images=2, seed=1, prior_iou=0.2)
    assert _prior_iou(ds) > _prior_iou(best_calibrated)
