"""The rasterisation kernels (numba) and their NumPy forms return the same arrays to the bit; the
energy kernels and the JAX energy agree to rounding, so a segmentation does not depend on whether
the kernels were compiled yet (beyond rounding)."""

import itertools

import numpy as np
import pytest

from continuumkit.sim import scenes
from continuumkit.vision import ColorRangeBackground, raster, segment_robot
from continuumkit.vision import silhouette as sil
from continuumkit.vision.energy import JaxModel, NativeModel
from continuumkit.vision.pyramid import PyramidLevel, block_means, mask_colours


@pytest.fixture(scope="module")
def kernels():
    return raster.KERNELS.wait()


def test_capsule_distances_equal_the_numpy_form(kernels):
    rng = np.random.default_rng(0)
    w, h = 320, 240
    for _ in range(30):
        n = int(rng.integers(2, 30))
        # chains partly outside the image, zero-length segments, radii of a few pixels
        centres = np.cumsum(rng.normal(0.0, 12.0, (n, 2)), axis=0) + np.array([w / 2, h / 2])
        centres[rng.integers(0, n)] = centres[0]
        radii = rng.uniform(0.3, 6.0, n)
        margin = float(rng.uniform(0.5, 12.0))
        want, want_seg = sil.distances_numpy((w, h), centres, radii, margin)
        got, got_seg = np.empty(w * h), np.empty(w * h, dtype=np.int64)
        kernels.capsule_distances(w, h, centres, radii, margin, got, got_seg)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got_seg, want_seg)
        assert np.isfinite(got).any()


def test_block_means_equal_the_numpy_form(kernels, monkeypatch):
    rng = np.random.default_rng(4)
    for shape, level in (((61, 83), 1), ((48, 64), 2), ((35, 43), 3)):
        f = 2**level
        image = rng.uniform(0.0, 1.0, (*shape, 3))
        background = rng.uniform(size=shape) < 0.4
        background[:8, :8] = True  # whole blocks of background, and ties at one half (f = 2)
        fast = block_means(image, background, level)
        monkeypatch.setattr(raster.KERNELS, "compiled", lambda: None)
        slow = block_means(image, background, level)
        monkeypatch.undo()
        assert fast[0].shape == (shape[0] // f, shape[1] // f, 3)
        np.testing.assert_array_equal(fast[0], slow[0])
        np.testing.assert_array_equal(fast[1], slow[1])
        assert 0 < fast[1].sum() < fast[1].size


def test_background_removal_equals_the_numpy_form(kernels, monkeypatch):
    rng = np.random.default_rng(5)
    image = rng.uniform(0.0, 1.0, (37, 53, 3))
    background = rng.uniform(size=(37, 53)) < 0.3
    fast = image.copy()
    fast_sq = mask_colours(fast, background)
    monkeypatch.setattr(raster.KERNELS, "compiled", lambda: None)
    slow = image.copy()
    slow_sq = mask_colours(slow, background)
    np.testing.assert_array_equal(fast, slow)
    np.testing.assert_array_equal(fast_sq, slow_sq)
    # I' = I o M, and |I'|^2 summed over the colours
    np.testing.assert_array_equal(fast[background], 0.0)
    np.testing.assert_array_equal(fast[~background], image[~background])
    np.testing.assert_allclose(fast_sq, np.sum(fast**2, axis=-1), rtol=1e-15)


def _numpy_only(monkeypatch):
    """As where the kernels failed to compile: NumPy forms, and the segmentation's JAX energy."""

    def failed():
        raise RuntimeError("compiling failed (simulated)")

    monkeypatch.setattr(raster.KERNELS, "compiled", lambda: None)
    monkeypatch.setattr(raster.KERNELS, "wait", failed)


def test_a_segmentation_waits_for_kernels_still_compiling(kernels, monkeypatch):
    """segment_robot's first call waits for the kernels (not the JAX energy, whose compile cost
    as much); only kernels that failed to compile leave it the JAX form."""
    from continuumkit.vision import segmentation as seg

    waited = []
    monkeypatch.setattr(raster.KERNELS, "compiled", lambda: None)  # still compiling
    monkeypatch.setattr(raster.KERNELS, "wait", lambda: waited.append(1) or kernels)
    assert seg._raster_kernels() is kernels and waited == [1]
    _numpy_only(monkeypatch)
    assert seg._raster_kernels() is None


def test_the_band_and_a_segmentation_do_not_depend_on_the_kernels(kernels, monkeypatch):
    ds = scenes.make_dataset("orthogonal", n_images=1, seed=3)
    frame, camera = ds.frames[0], ds.camera
    B = ColorRangeBackground().mask(frame.image)
    rgb = frame.image.astype(float) / 255.0 * (~B)[..., None]
    level = PyramidLevel(rgb, B, camera, 0)
    c, r = np.array([[200.0, 100.0], [320.0, 260.0], [420.0, 300.0]]), np.array([6.0, 5.0, 4.0])
    d, seg = sil.distance_image(camera, c, r, 10.0, segments=True)
    fast = [segment_robot(frame.image, frame.prior, camera, background=B)]
    fast_band = [np.asarray(a) for a in level.band(d, seg, 8.0)[0]]
    _numpy_only(monkeypatch)
    d_np, seg_np = sil.distance_image(camera, c, r, 10.0, segments=True)
    np.testing.assert_array_equal(d_np, d)
    np.testing.assert_array_equal(seg_np, seg)
    for a, b in zip(fast_band, level.band(d, seg, 8.0)[0], strict=True):
        np.testing.assert_array_equal(a, np.asarray(b))
    slow = segment_robot(frame.image, frame.prior, camera, background=B)
    # the energy and its gradient come from the compiled kernels or from JAX: the same function
    # to rounding (not to the bit; tested on its own above). Over the 74-96 L-BFGS iterations
    # of a frame those rounding differences grow along the energy's flat directions: on the
    # orthogonal data set's seeds 0-4 the two paths' corrections differed by 1e-10 to 3e-7
    # with the CTR kernels of 994cbf0 and by 1e-10 to 2e-6 with the next (seed 2 both times),
    # with the same masks and iteration counts and every iteration's energy within 4e-10
    # relative. So, on this frame (3e-8): same mask, same iterations, the same energy to 1e-11,
    # and corrections that agree far below what moves a pixel.
    np.testing.assert_array_equal(slow.mask, fast[0].mask)
    np.testing.assert_allclose(
        slow.curvature_correction, fast[0].curvature_correction, rtol=0, atol=1e-6
    )
    np.testing.assert_allclose(slow.energy, fast[0].energy, rtol=1e-11)
    assert slow.iterations == fast[0].iterations


def test_the_colour_range_mask_equals_the_numpy_form(kernels, monkeypatch):
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (60, 80, 3)).astype(np.uint8)
    image[:10] = image[:10, :, :1]  # grey pixels (no hue) and ties of the channels
    image[10:20, :, 1] = image[10:20, :, 0]
    models = [
        ColorRangeBackground(),  # hue wrapping through 0
        ColorRangeBackground(hue=(40.0, 200.0), saturation=(0.0, 0.8), value=(0.2, 0.9)),
    ]
    scene = scenes.make_dataset("endoscopic", n_images=1, seed=2).frames[0].image
    images = [image, scene, scene.astype(float) / 255.0]
    fast = [m.mask(im) for m in models for im in images]
    _numpy_only(monkeypatch)
    for (m, im), got in zip(itertools.product(models, images), fast, strict=True):
        np.testing.assert_array_equal(got, m.mask(im))
    assert all(0 < got.sum() < got.size for got in fast[:1] + fast[3:4])


def test_the_energy_kernels_equal_the_jax_energy_and_its_autodiff(kernels):
    """The compiled energy of Eq. (5.5) (band_energy + prior_projection, chained in
    energy.NativeModel) against the JAX program and jax.value_and_grad: the corrected
    prior's centres, radii and their Jacobian (jacfwd), the energy and its gradient, on both
    pyramid levels, with and without lens distortion, at random corrections."""
    from continuumkit.vision import segmentation as seg

    weights = seg.SegmentationWeights(inside=0.7, outside=1.3, smoothness=0.4, background=2.0)
    for name, seed in (("orthogonal", 0), ("endoscopic-occluded", 1)):
        ds = scenes.make_dataset(name, n_images=1, seed=seed)
        frame = ds.frames[0]
        B = ColorRangeBackground().mask(frame.image)
        rgb = frame.image.astype(float) / 255.0
        squares = mask_colours(rgb, B)
        jax_model = JaxModel(frame.prior, 4, weights)
        native = NativeModel(kernels, frame.prior, 4, weights)
        rng = np.random.default_rng(seed)
        distorted = ds.camera.replace(dist=[0.08, -0.03, 0.002, -0.001, 0.01])
        for camera, lv in itertools.product((ds.camera, distorted), (1, 0)):
            level = PyramidLevel(rgb, B, camera, lv, squares=squares if lv == 0 else None)
            C = rng.normal(0.0, 1.0, (4, 2))
            want, got = jax_model.project(level.camera, C), native.project(level.camera, C)
            for a, b in zip(want, got, strict=True):
                np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(
                native.centre_jacobian(level.camera, C),
                jax_model.centre_jacobian(level.camera, C),
                rtol=1e-11,
                atol=1e-11 * np.abs(jax_model.centre_jacobian(level.camera, C)).max(),
            )
            d, nearest = sil.distance_image(level.camera, got[1], got[2], 10.0, segments=True)
            band, n = level.band(d, nearest, 8.0)
            assert n > 1000
            norms = (1.0 / (n * 0.05), 1.0 / n)
            f_jax = jax_model.energy_function(level.camera, band, n, norms, 1.0)
            f_native = native.energy_function(level.camera, band, n, norms, 1.0)
            for _ in range(3):
                x = C.ravel() + rng.normal(0.0, 0.3, 8)
                (e_j, g_j), (e_n, g_n) = f_jax(x), f_native(x)
                assert abs(e_n - e_j) <= 1e-12 * abs(e_j)
                np.testing.assert_allclose(g_n, g_j, rtol=1e-9, atol=1e-11 * np.abs(g_j).max())
                assert np.abs(g_j).max() > 0
