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
    with pytest.raises(ValueError, match="name"):
        scenes.make_dataset("side", n_images=1)
