"""Silhouettes (capsule distances, masks), the shape prior, metrics and background masks."""

import numpy as np
import pytest

import continuumkit as ck
from continuumkit.vision import (
    ColorRangeBackground,
    GaussianMixtureBackground,
    PinholeCamera,
    ShapePrior,
    apply_background,
    centerline_distance,
    dice,
    hard_mask,
    iou,
    rgb_to_hsv,
    signed_distance,
    soft_mask,
)
from continuumkit.vision import silhouette as sil

CAM = PinholeCamera.look_at([0.2, 0.0, 0.05], [0.0, 0.0, 0.05], up=[0, 0, 1])


def _line(n=11, length=0.1):
    return np.stack([np.zeros(n), np.zeros(n), np.linspace(0, length, n)], axis=1)


def test_straight_tube_mask_has_the_projected_width():
    # 1 mm radius at 0.2 m with f = 800: 4 px; the column through the centre (u = 319.5) keeps
    # the pixel centres within 4 px: u = 316 .. 323
    mask = hard_mask(CAM, _line(), radius=0.001)
    rows = np.nonzero(mask.any(axis=1))[0]
    middle = mask[rows[len(rows) // 2]]
    np.testing.assert_array_equal(np.nonzero(middle)[0], np.arange(316, 324))


def test_signed_distance_is_exact_for_a_capsule():
    c = CAM.project(_line())
    px = np.array([[319.5 + 10, c[5, 1]], [319.5, c[5, 1]], [319.5 + 4, c[5, 1]]])
    d = signed_distance(CAM, _line(), 0.001, px)
    # on the centerline itself the gradient floor sqrt(1e-12) = 1e-6 px shows
    np.testing.assert_allclose(d, [6.0, -4.0, 0.0], atol=2e-6)


def test_fast_distance_image_equals_the_brute_force_distance():
    robot = ck.kinematics.ConcentricTubeRobot.reference()
    beta = [-0.12, -0.10, -0.08]
    prior = ShapePrior.from_ctr(robot, robot.solve(beta, [0.3, 1.2, -0.8]), beta)
    cam = PinholeCamera.look_at([0.15, -0.03, 0.07], [0.0, -0.03, 0.07], up=[0, -1, 0])
    for factor in (1.0, 0.25):
        camera = cam.scaled(factor)
        c, r, _ = (
            np.asarray(a)
            for a in sil.project_tube(camera.params(), prior.centerline(), prior.radius)
        )
        d, seg = sil.distance_image(camera, c, r, margin=8.0, segments=True)
        v, u = np.nonzero(np.isfinite(d))
        brute = np.asarray(sil._capsule_distance_jit(np.stack([u, v], 1).astype(float), c, r))
        np.testing.assert_allclose(d[v, u], brute, atol=1e-4)  # px
        assert np.all((seg[v, u] >= 0) & (seg[v, u] < len(c) - 1))
        assert np.all(seg[~np.isfinite(d)] == -1)
        # every pixel within the margin was evaluated
        w, h = camera.image_size
        uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        all_d = np.asarray(sil._capsule_distance_jit(np.stack([uu.ravel(), vv.ravel()], 1), c, r))
        assert np.all(np.isfinite(d.ravel()[all_d <= 8.0]))


def test_soft_mask_is_a_smooth_version_of_the_hard_mask():
    hard = hard_mask(CAM, _line(), 0.001)
    soft = soft_mask(CAM, _line(), 0.001, width=0.5)
    assert np.all((soft > 0.5) == hard)
    assert 0.0 < soft.min() + 1e-12 and soft.max() < 1.0
    assert abs(soft.sum() - hard.sum()) < 0.1 * hard.sum()


def test_prior_reproduces_the_ctr_shape_and_constant_curvature_arcs():
    robot = ck.kinematics.ConcentricTubeRobot.reference()
    beta = [-0.15, -0.11, -0.07]
    shape = robot.solve(beta, [0.5, -1.0, 2.0])
    prior = ShapePrior.from_ctr(robot, shape, beta)
    line = prior.centerline()
    n = shape.positions.shape[0]
    np.testing.assert_allclose(line[:n], shape.positions, atol=1e-12)
    # padded to the robot's static step count with zero-length steps at the tip
    assert prior.twists.shape == (robot.n_steps, 6)
    np.testing.assert_allclose(
        line[n:], np.broadcast_to(shape.tip_position, line[n:].shape), atol=1e-15
    )
    # radius: outermost tube present
    assert prior.radius[0] == pytest.approx(0.7e-3)
    assert prior.radius[-1] == pytest.approx(0.46e-3)
    arc = ShapePrior.constant_curvature([0.0, 5.0], 0.2, 1e-3, n_steps=10)
    seg = ck.kinematics.integrate_centerline([0.0, 5.0, 0.0], 0.2, n_steps=10)
    np.testing.assert_allclose(arc.centerline(), seg.positions, atol=1e-12)


def test_curvature_correction_basis_and_regulariser():
    prior = ShapePrior.constant_curvature([0.0, 0.0], 0.1, 1e-3, n_steps=400)
    c = np.array([[1.0, -2.0], [0.5, 0.0], [3.0, 1.0]])
    du = prior.correction(c)
    mid = 0.5 * (prior.arclength[1:] + prior.arclength[:-1])
    np.testing.assert_allclose(du[:, 0], np.interp(mid, [0, 0.05, 0.1], c[:, 0]), atol=1e-12)
    # c^T G c is the integral of du^2 (midpoint rule on a fine grid)
    G = prior.gram(3)
    integral = np.sum(du**2 * np.diff(prior.arclength)[:, None], axis=0)
    np.testing.assert_allclose(np.einsum("ic,ij,jc->c", c, G, c), integral, rtol=1e-4)
    # a constant correction bends the straight rod into an arc
    bent = prior.centerline(np.full((3, 2), [0.0, 5.0]))
    arc = ShapePrior.constant_curvature([0.0, 5.0], 0.1, 1e-3, n_steps=400).centerline()
    np.testing.assert_allclose(bent, arc, atol=1e-12)


def test_iou_dice_and_the_empty_mask_policy():
    a = np.zeros((4, 4), bool)
    a[:2] = True
    b = np.zeros((4, 4), bool)
    b[1:3] = True
    assert iou(a, b) == pytest.approx(4 / 12)
    assert dice(a, b) == pytest.approx(2 * 4 / 16)
    assert iou(a, a) == 1.0
    empty = np.zeros((4, 4), bool)
    assert iou(empty, empty) == 1.0 and dice(empty, empty) == 1.0
    assert np.isnan(iou(empty, empty, empty=np.nan))
    assert iou(a, empty) == 0.0
    # ignoring the rows where they differ leaves only agreement
    ignore = np.zeros((4, 4), bool)
    ignore[[0, 2]] = True
    assert iou(a, b, ignore=ignore) == 1.0
    with pytest.raises(ValueError, match="mask_b"):
        iou(a, np.zeros((3, 4), bool))
    with pytest.raises(ValueError, match="boolean"):
        iou(a, np.full((4, 4), 0.5))


def test_centerline_distance():
    line = np.stack([np.arange(10.0), np.zeros(10)], axis=1)
    assert centerline_distance(line, line) == 0.0
    assert centerline_distance(line, line + np.array([0.0, 3.0])) == pytest.approx(3.0)
    with pytest.raises(ValueError, match="two points"):
        centerline_distance(line[:1], line)


def test_hsv_and_colour_range_background():
    img = np.zeros((2, 3, 3))
    img[0, 0] = [1.0, 0.0, 0.0]  # red
    img[0, 1] = [0.0, 1.0, 0.0]  # green
    img[0, 2] = [0.0, 0.0, 1.0]  # blue
    img[1, 0] = [0.5, 0.5, 0.5]  # grey
    img[1, 1] = [1.0, 0.0, 0.1]  # red just past 0 (wraps)
    img[1, 2] = [0.8, 0.6, 0.6]  # pale pink
    hsv = rgb_to_hsv(img)
    np.testing.assert_allclose(hsv[0, :, 0], [0.0, 120.0, 240.0])
    assert hsv[1, 0, 1] == 0.0 and hsv[1, 1, 0] == pytest.approx(354.0)
    B = ColorRangeBackground().mask(img)
    np.testing.assert_array_equal(B, [[True, False, False], [False, True, False]])
    out = apply_background(img, B)
    assert np.all(out[0, 0] == 0) and np.all(out[1, 2] == img[1, 2])
    with pytest.raises(ValueError, match="saturation"):
        ColorRangeBackground(saturation=(0.2, 1.5))


def test_gaussian_mixture_background_learns_the_background_colours():
    rng = np.random.default_rng(0)
    bg = np.clip(rng.normal([0.7, 0.3, 0.3], 0.03, (40, 40, 3)), 0, 1)
    model = GaussianMixtureBackground(n_components=2, seed=0).fit([bg])
    test = bg.copy()
    test[10:20, 10:20] = [0.6, 0.6, 0.65]  # a grey object
    B = model.mask(test)
    assert not B[10:20, 10:20].any()
    assert B.mean() > 0.85
    with pytest.raises(RuntimeError, match="not fitted"):
        GaussianMixtureBackground().mask(bg)


@pytest.mark.parametrize(
    ("image", "error", "match"),
    [
        (np.zeros((10, 10)), ValueError, "shape"),
        (np.zeros((10, 10, 4)), ValueError, "shape"),
        (np.zeros((10, 10, 3), dtype=np.int32), TypeError, "dtype"),
        (np.full((10, 10, 3), np.nan), ValueError, "finite"),
        (np.full((10, 10, 3), 2.0), ValueError, r"\[0, 1\]"),
        ([[0, 0, 0]], TypeError, "numpy array"),
    ],
)
def test_bad_images_raise_clear_errors(image, error, match):
    with pytest.raises(error, match=match):
        rgb_to_hsv(image)


def test_band_distance_gradient_equals_autodiff_of_the_reference():
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(4)
    s = np.linspace(0.0, 1.0, 12)
    centres = np.stack([100 + 200 * s, 80 + 60 * np.sin(3 * s)], axis=1)
    radii = 3.0 + 2.0 * s  # tapered: the radius term moves the projection parameter too
    px = rng.uniform([90, 60], [310, 150], (3000, 2))
    # each pixel's band segment: the nearest (exact), then perturbed by one as in a moved band
    d_all = np.stack(
        [
            np.asarray(sil._capsule_distance_jit(px, centres[k : k + 2], radii[k : k + 2]))
            for k in range(len(centres) - 1)
        ]
    )
    seg = np.clip(np.argmin(d_all, axis=0) + rng.integers(-1, 2, len(px)), 0, len(centres) - 2)
    weights = jnp.asarray(rng.normal(size=len(px)))
    args = (jnp.asarray(px.T), jnp.asarray(seg))

    def energy(fn):
        return lambda c, r: jnp.sum(weights * jnp.tanh(fn(*args, c, r) / 4.0))

    c, r = jnp.asarray(centres), jnp.asarray(radii)
    v_ref, g_ref = jax.value_and_grad(energy(sil.local_capsule_distance), argnums=(0, 1))(c, r)
    v, g = jax.value_and_grad(energy(sil.capsule_distance_band), argnums=(0, 1))(c, r)
    assert float(v) == pytest.approx(float(v_ref), rel=1e-12)
    np.testing.assert_allclose(g[0], g_ref[0], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(g[1], g_ref[1], rtol=1e-7, atol=1e-9)
    # and against central differences of the reference on one centre coordinate
    f = energy(sil.local_capsule_distance)
    h = 1e-5
    fd = (f(c.at[5, 1].add(h), r) - f(c.at[5, 1].add(-h), r)) / (2 * h)
    assert float(g[0][5, 1]) == pytest.approx(float(fd), rel=1e-5)
