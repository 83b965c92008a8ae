"""segment_robot: recovery without model error, correction of a curvature error, inputs."""

import numpy as np
import pytest

import continuumkit as ck
from continuumkit.sim.scenes import render_tube, tissue_texture
from continuumkit.vision import (
    ColorRangeBackground,
    PinholeCamera,
    SegmentationWeights,
    ShapePrior,
    iou,
    segment_robot,
    segment_sequence,
)

# segmentation IoU on the synthetic scenes: CI runs them again with the CPU features limited to AVX2
pytestmark = pytest.mark.statistical

CAM = PinholeCamera.look_at([0.17, -0.03, 0.075], [0.0, -0.03, 0.075], up=[0, -1, 0])
ROBOT = ck.kinematics.ConcentricTubeRobot.reference()
BETA = np.array([-0.12, -0.10, -0.08])


def _scene(prior: ShapePrior, seed=0, shaded=True):
    """The tube of ``prior`` rendered over tissue: (uint8 image, true mask)."""
    cover, shade, depth = render_tube(CAM, prior.centerline(), prior.radius)
    img = tissue_texture(CAM.image_size, seed)
    metal = np.clip(np.array([0.72, 0.62, 0.62]) * (shade[..., None] if shaded else 0.8), 0, 1)
    img = (1 - cover[..., None]) * img + cover[..., None] * metal
    return np.round(img * 255).astype(np.uint8), np.isfinite(depth) & (cover >= 0.5)


def _bent(prior: ShapePrior) -> ShapePrior:
    """The true robot bends more than the model says: +2 1/m about body x over the whole length."""
    extra = np.array([0, 0, 0, 2.0, 0.0, 0])
    return ShapePrior(prior.arclength, prior.twists + extra, prior.radius, prior.base_pose)


@pytest.fixture(scope="module")
def prior():
    return ShapePrior.from_ctr(ROBOT, ROBOT.solve(BETA, [0.2, 1.0, -0.5]), BETA)


def test_zero_model_error_is_recovered(prior):
    # a uniformly coloured tube: the piecewise-constant model of Eq. (5.5) is exact, so the
    # prior is a fixed point
    image, truth = _scene(prior, shaded=False)
    res = segment_robot(image, prior, CAM, background=ColorRangeBackground())
    assert iou(res.initial_mask, truth) > 0.95
    assert iou(res.mask, truth) > 0.95
    assert np.max(np.abs(res.curvature_correction)) < 0.5  # stays near du = 0 [1/m]


def test_shading_biases_the_fixed_point_by_about_a_pixel(prior):
    # a shaded (Lambert + highlight) tube is not piecewise constant: the optimum drifts by about
    # a pixel from the truth (documented in segment_robot), it does not run away
    image, truth = _scene(prior, shaded=True)
    res = segment_robot(image, prior, CAM, background=ColorRangeBackground())
    assert 0.75 < iou(res.mask, truth) < 1.0


def test_a_curvature_error_is_corrected_and_the_energy_falls(prior):
    true = _bent(prior)
    image, truth = _scene(true, seed=1)
    res = segment_robot(image, prior, CAM, background=ColorRangeBackground())
    before, after = iou(res.initial_mask, truth), iou(res.mask, truth)
    assert before < 0.5
    assert after > 0.75
    assert after > before + 0.3
    for lv in np.unique(res.energy_levels):
        e = res.energy[res.energy_levels == lv]
        assert e[-1] < e[0]
    assert res.iterations > 0 and res.time_s > 0
    # the recovered correction is close to the true +2 1/m about x on average
    assert np.mean(res.curvature_correction[:, 0]) == pytest.approx(2.0, abs=0.8)


def test_weights_matter_and_a_huge_smoothness_weight_keeps_the_prior(prior):
    true = _bent(prior)
    image, _ = _scene(true, seed=1)
    stiff = segment_robot(image, prior, CAM, weights=SegmentationWeights(smoothness=1e6))
    assert np.max(np.abs(stiff.curvature_correction)) < 0.05
    assert iou(stiff.mask, stiff.initial_mask) > 0.9


def test_sequence_warm_start_hands_on_the_correction(prior):
    true = _bent(prior)
    image, _ = _scene(true, seed=1)
    out = segment_sequence([image, image], [prior, prior], CAM, max_rounds=2)
    assert len(out) == 2
    again = segment_robot(
        image, prior, CAM, initial_correction=out[0].curvature_correction, max_rounds=2
    )
    np.testing.assert_allclose(out[1].curvature_correction, again.curvature_correction)
    with pytest.raises(ValueError, match="one shape prior per image"):
        segment_sequence([image], [prior, prior], CAM)


def test_a_frame_without_evidence_does_not_seed_the_next(prior):
    true = _bent(prior)
    image, _ = _scene(true, seed=1)
    blank = tissue_texture(CAM.image_size, 2)  # tissue, no robot: no evidence at any contour
    blank = np.round(blank * 255).astype(np.uint8)
    bg = ColorRangeBackground()
    out = segment_sequence([image, blank, image], [prior] * 3, CAM, background=bg, max_rounds=2)
    assert [r.converged for r in out] == [True, False, True]
    # the third frame starts from du = 0 (a cold start: both levels), not from the blank's du
    cold = segment_robot(image, prior, CAM, background=bg, max_rounds=2)
    assert set(out[2].energy_levels) == {0, 1}
    np.testing.assert_array_equal(out[2].curvature_correction, cold.curvature_correction)
    # the second frame did start warm, from the first frame's correction
    assert set(out[1].energy_levels) == {0}


def test_a_warm_start_runs_at_full_resolution_and_stays_on_the_answer(prior):
    true = _bent(prior)
    image, truth = _scene(true, seed=1)
    bg = ColorRangeBackground()
    cold = segment_robot(image, prior, CAM, background=bg)
    assert set(cold.energy_levels) == {0, 1}  # coarse to fine from du = 0
    warm = segment_robot(
        image, prior, CAM, background=bg, initial_correction=cold.curvature_correction
    )
    # the default for a warm start: the full-resolution level only, 12 iterations a round
    assert set(warm.energy_levels) == {0}
    assert warm.iterations <= 12 * len(warm.band_pixels)
    assert iou(warm.mask, truth) > iou(cold.mask, truth) - 0.02
    # explicit levels win over the warm default
    both = segment_robot(
        image,
        prior,
        CAM,
        background=bg,
        initial_correction=cold.curvature_correction,
        levels=(1, 0),
        max_iterations=3,
    )
    assert set(both.energy_levels) == {0, 1}
    assert both.iterations <= 3 * len(both.band_pixels)


def test_bad_inputs_raise_clear_errors(prior):
    image, _ = _scene(prior)
    with pytest.raises(ValueError, match="image_size"):
        segment_robot(image[:240], prior, CAM)
    with pytest.raises(TypeError, match="shape_prior"):
        segment_robot(image, "prior", CAM)
    with pytest.raises(TypeError, match="camera"):
        segment_robot(image, prior, None)
    with pytest.raises(ValueError, match="levels"):
        segment_robot(image, prior, CAM, levels=(1, 2))
    with pytest.raises(ValueError, match="initial_correction"):
        segment_robot(image, prior, CAM, initial_correction=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="background"):
        segment_robot(image, prior, CAM, background=np.zeros((10, 10), bool))
    with pytest.raises(TypeError, match="dtype"):
        segment_robot(image.astype(np.int16), prior, CAM)
    bad = image.astype(float) / 255
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        segment_robot(bad, prior, CAM)
    with pytest.raises(ValueError, match="smoothness"):
        SegmentationWeights(smoothness=-1.0)


def test_the_verdict_rests_on_evidence_not_on_the_optimiser(prior):
    # a good frame (IoU > 0.75) is a success even when L-BFGS stops at its iteration limit
    image, truth = _scene(_bent(prior), seed=1)
    res = segment_robot(image, prior, CAM, background=ColorRangeBackground(), max_iterations=2)
    assert iou(res.mask, truth) > 0.5
    assert not res.optimizer_converged  # it hit the limit
    assert res.converged and res.verdict == "segmented" and res.separation > 0.08
    # blank, uniform, noise and robot-less tissue images give no evidence
    rng = np.random.default_rng(0)
    h, w = CAM.image_size[1], CAM.image_size[0]
    images = [
        np.zeros((h, w, 3), np.uint8),
        np.full((h, w, 3), 128, np.uint8),
        rng.integers(0, 256, (h, w, 3)).astype(np.uint8),
    ]
    images += [np.round(255 * tissue_texture(CAM.image_size, s)).astype(np.uint8) for s in range(6)]
    for img in images:
        res = segment_robot(img, prior, CAM, background=ColorRangeBackground())
        assert not res.converged and res.verdict == "no evidence", res.separation
    # without a background model the test is the colour contrast
    res = segment_robot(images[1], prior, CAM)
    assert res.verdict == "no evidence" and res.contrast < 1e-6
