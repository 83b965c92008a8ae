r"""Segment a continuum robot in an image from its kinematic prior (dissertation chapter 5).

The recorded joint values give a shape prior ([`ShapePrior`][continuumkit.vision.prior.ShapePrior]);
its curvature is corrected by $\delta u(s)$ (piecewise linear on a few knots per bending
component) so that the projected silhouette $R$ explains the image best. With
$I' = I \circ M$ the background-removed image and $B$ the background set, the energy
(Eqs. 5.5-5.6) is

$$
E(\delta u) = g_1 \sum_{R \setminus B} \lvert I' - \mu_{in} \rvert^2
  + g_2 \sum_{R^c \setminus B} \lvert I' - \mu_{out} \rvert^2
  + g_3 L \int_0^L \lvert \delta u \rvert^2 \, ds + g_4 \lvert R \cap B \rvert,
$$

$\mu_{in}$, $\mu_{out}$ the mean colours inside and outside $R$ (they move with $R$: the sums
are written as $n_{in}$, $\sum I$, $\sum \lvert I \rvert^2$ over the soft region, so
$E_{in} = \sum \lvert I \rvert^2 - \lvert \sum I \rvert^2 / n_{in}$ exactly).
Normalisation, so that the default weights g = 1 put every term on the same order on a typical
image (the published advice) whatever its size: the two data terms are divided by A sigma^2 and
the background term by A, where A is the area in pixels of the prior's silhouette and sigma^2 the
colour variance of the non-background pixels; the smoothness term is the dimensionless mean
squared extra bend (du L)^2.

Numerics: R is the soft silhouette H = clip(1/2 - d / width, 0, 1) of the signed pixel distance d
([`silhouette`][continuumkit.vision.silhouette]), the area a pixel's footprint shares with the tube
(what a camera integrates; a sigmoid's long tails biased thin tubes by a pixel or more), evaluated
only in a band of pixels around the current contour (inside the band the soft mask
changes; outside it is 0 or 1 and enters through fixed sums), as region-based trackers do, so
the cost grows with the contour length, not the image area. The band is rebuilt when the
contour leaves it. L-BFGS (SciPy) on the value and exact gradient: from the compiled kernels
([`prior_projection`][continuumkit.vision.raster_native.prior_projection], the projected prior and
its forward-mode tangents; [`band_energy`][continuumkit.vision.raster_native.band_energy], the
band's sums and their gradient). The first segmentation of a process whose cache lacks them waits
for their compilation (~15 s on one core, once per machine and version); the JAX program
`energy_and_grad`, the same function in double precision (they agree to rounding),
serves where they cannot be compiled: compiling it and its projection took as long as the
kernels on the same core, and while the kernels compiled beside it each went slower. Coarse to
fine over an image pyramid (block means, the camera scaled with the image); for the JAX program
the band is padded to a few static sizes so a new frame does not recompile. Each round of
L-BFGS-B runs in a box (trust region) in which no centerline point moves by more than half the
band, to first order, so the band approximation stays valid; rounds repeat from a rebuilt band
while the optimum lies on the box.
Warm start a sequence from the previous frame's du (`segment_sequence`); a warm-started
frame runs at full resolution only by default (the coarse level is for large initial offsets).

Defaults, and what they are for (chosen on the synthetic scenes of
[`continuumkit.sim.scenes`][continuumkit.sim.scenes]): g1 = 0.5 because a shaded tube (Lambert term,
highlight) has a large colour spread of its own, which with g1 = 1 pushes R off the tube; levels (1,
0) because at quarter resolution a tube of 3 px radius is under one pixel wide and the block means
bias the optimum. Known limit: a shaded tube is not piecewise constant, so even with no model error
the optimum sits about a pixel off the truth (IoU ~0.85-0.9 on the test scene; > 0.99 for a
uniformly coloured tube).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.optim import minimize_lbfgsb
from continuumkit.threads import single_blas_thread
from continuumkit.vision.camera import PinholeCamera
from continuumkit.vision.energy import JaxModel, NativeModel, energy_and_grad
from continuumkit.vision.evidence import MIN_CONTRAST, MIN_SEPARATION, contour_evidence
from continuumkit.vision.image import as_image, as_mask
from continuumkit.vision.prior import ShapePrior
from continuumkit.vision.pyramid import MAX_WARM_BAND, PyramidLevel, band_sizes, mask_colours
from continuumkit.vision.raster import KERNELS as RASTER
from continuumkit.vision.silhouette import distance_image

__all__ = [
    "MAX_WARM_BAND",
    "SegmentationResult",
    "SegmentationWeights",
    "band_sizes",
    "segment_robot",
    "segment_sequence",
    "warm_up_bands",
]


@dataclass(frozen=True)
class SegmentationWeights:
    """The weights g1..g4 of Eq. (5.5), applied to the normalised terms (see the module)."""

    inside: float = 0.5  # g1, colour spread inside R (the shaded tube's own spread is large)
    outside: float = 1.0  # g2, colour spread outside R
    smoothness: float = 1.0  # g3, int |du|^2
    background: float = 1.0  # g4, silhouette on surely-background pixels

    def __post_init__(self):
        for name in ("inside", "outside", "smoothness", "background"):
            object.__setattr__(self, name, as_scalar(getattr(self, name), name, nonnegative=True))

    def array(self) -> np.ndarray:
        return np.array([self.inside, self.outside, self.smoothness, self.background])


@dataclass
class SegmentationResult:
    """What `segment_robot` found.

    Attributes:
        mask: (h, w) boolean silhouette of the whole robot (occluded parts included).
        curvature_correction: (n_knots, 2) knot values of du [1/m] (body x, y).
        centerline: (n + 1, 3) corrected centerline [m].
        initial_mask: (h, w) silhouette of the prior before the correction.
        energy: energy after every L-BFGS iteration, all levels in order (levels differ in
            resolution, so compare values within a level, ``energy_levels``).
        energy_levels: pyramid level of each energy entry (0 = full resolution).
        iterations: L-BFGS iterations over all levels and rounds.
        converged: the verdict on the answer (``verdict == "segmented"``): the image gives
            evidence of an object at the result's contour. With a background model, just
            inside the contour must hold clearly more non-background pixels than just outside
            (``separation`` >= `MIN_SEPARATION`); without one, the colours must differ
            across it (``contrast`` >= `MIN_CONTRAST`, a weaker test). It does not say
            the contour is exactly the robot's (see the IoU in the experiments), only that the
            optimiser had something to fit; blank, uniform, noise and robot-less images fail.
        time_s: wall time of the call [s].
        verdict: ``"segmented"``, ``"no evidence"`` (no colour boundary at the contour, or too
            few non-background pixels on one side) or ``"prior outside the image"``.
        contrast: |mu_in - mu_out| / sigma of the non-background pixels within ``band`` pixels
            inside and outside the final contour (sigma the pooled within-side spread).
        separation: share of non-background pixels within ``band`` inside the contour minus
            the share outside.
        optimizer_converged: whether the last L-BFGS run met its tolerance (it often stops at
            its iteration limit on a good frame; that is not a failure).
    """

    mask: np.ndarray
    curvature_correction: np.ndarray
    centerline: np.ndarray
    initial_mask: np.ndarray
    energy: np.ndarray
    energy_levels: np.ndarray
    iterations: int
    converged: bool
    time_s: float
    message: str = ""
    band_pixels: list[int] = field(default_factory=list)
    verdict: str = "segmented"
    contrast: float = float("nan")
    separation: float = float("nan")
    optimizer_converged: bool = True


def _check_background(background, image: np.ndarray) -> np.ndarray:
    shape = image.shape[:2]
    if background is None:
        return np.zeros(shape, bool)
    if hasattr(background, "mask") and not isinstance(background, np.ndarray):
        return as_mask(background.mask(image), "background.mask(image)", shape)
    return as_mask(background, "background", shape)


def warm_up_bands(
    shape_prior: ShapePrior,
    camera: PinholeCamera,
    knots: int = 4,
    softness: float = 1.0,
    max_pixels: int = MAX_WARM_BAND,
) -> int:
    """Compile the energy of Eq. (5.5) for every band size up to ``max_pixels``, for priors with
    ``shape_prior``'s static sizes (its grid: every prior of one robot has the same) and
    ``knots``, so that segmenting later frames compiles nothing new for their bands.
    Returns the number of band sizes (programs)."""
    if not isinstance(shape_prior, ShapePrior):
        raise TypeError(f"shape_prior must be a ShapePrior, got {type(shape_prior).__name__}")
    knots = as_int(knots, "knots", minimum=2)
    softness = as_scalar(softness, "softness", positive=True)
    basis = jnp.asarray(shape_prior.basis(knots))
    gram_L = jnp.asarray(shape_prior.gram(knots) * shape_prior.length)
    radius = jnp.asarray(shape_prior.radius)
    arrays = shape_prior.jax_arrays()
    cam = tuple(jnp.asarray(a) for a in camera.params())
    w_arr = jnp.asarray(SegmentationWeights().array())
    norms = jnp.asarray([1.0, 1.0])
    sizes = band_sizes(max_pixels)
    for size in sizes:
        # the dtypes and shapes of PyramidLevel.band; an all-zero (padding-only) band
        band_arrays = (
            jnp.zeros((2, size), jnp.float32),
            jnp.zeros(size, jnp.int64),
            jnp.zeros((size, 6)),
            jnp.zeros(11),
        )
        x = np.zeros(2 * knots)
        energy_and_grad(x, arrays, radius, cam, basis, gram_L, w_arr, norms, band_arrays, softness)
    return len(sizes)


def _raster_kernels():
    """The compiled kernels, waiting for them if need be (module docstring); None where they
    failed to compile."""
    try:
        return RASTER.wait()
    except RuntimeError:
        return None


@single_blas_thread()
def segment_robot(
    image,
    shape_prior: ShapePrior,
    camera: PinholeCamera,
    background=None,
    weights: SegmentationWeights | None = None,
    knots: int = 4,
    levels: Sequence[int] | None = None,
    band: float = 8.0,
    softness: float = 1.0,
    max_iterations: int | None = None,
    max_rounds: int = 6,
    initial_correction=None,
) -> SegmentationResult:
    """Segment the robot: minimise Eq. (5.5) over the curvature correction du(s).

    Args:
        image: (h, w, 3) RGB image (uint8, uint16 or float in [0, 1]).
        shape_prior: the kinematic prior (from the recorded joint values), world frame.
        camera: the calibrated camera; its ``image_size`` must be the image's (w, h).
        background: the background set B: an (h, w) boolean mask, an object with
            ``mask(image)`` ([`ColorRangeBackground`][continuumkit.vision.ColorRangeBackground],
            ...), or None.
        weights: g1..g4 (`SegmentationWeights`), default all 1 on normalised terms.
        knots: knots of du per bending component (>= 2; 2 is a linear correction).
        levels: pyramid levels, coarse to fine (0 = full resolution, 1 = half, ...). Default:
            (1, 0) from du = 0, and (0,) with ``initial_correction`` (see below).
        band: half width of the evaluation band around the contour, in pixels of each level.
        softness: width of the soft silhouette's coverage ramp, in pixels of each level.
        max_iterations: L-BFGS iterations per round (one band and trust region). Default: 16
            from du = 0, 12 with ``initial_correction``. From du = 0, 16 rather than 8 raised
            the mean IoU on every synthetic data set (10 frames each, seeds 0 and 1) by 0.004 to
            0.053, at ~30 against ~26 ms a 640 x 480 frame (one core); 24 gained up to 0.04 more
            at twice the time. The coarse level is there to catch a large initial offset; a warm
            start from the previous frame is already within a few pixels, so it spends its
            iterations at full resolution (on the synthetic sequences, 20 frames of each data
            set and two seeds, the warm IoU is within 0.003 of the two levels' or better, in
            about three quarters of the time).
        max_rounds: band rebuilds per level while the optimum lies on the trust-region box.
        initial_correction: (knots, 2) du to start from (warm start), zero by default.

    Returns:
        `SegmentationResult` (mask of the whole robot at full resolution).

    The call runs with one BLAS thread
    ([`continuumkit.threads.single_blas_thread`][continuumkit.threads.single_blas_thread]): its many
    small NumPy and SciPy operations otherwise compete with the two libraries' spinning thread pools
    (2-4x slower on an idle 2-core machine).
    """
    t0 = time.perf_counter()
    rgb = as_image(image)
    if not isinstance(shape_prior, ShapePrior):
        raise TypeError(f"shape_prior must be a ShapePrior, got {type(shape_prior).__name__}")
    if not isinstance(camera, PinholeCamera):
        raise TypeError(f"camera must be a PinholeCamera, got {type(camera).__name__}")
    if tuple(camera.image_size) != (rgb.shape[1], rgb.shape[0]):
        raise ValueError(
            f"camera.image_size {camera.image_size} does not match the image (w, h) = "
            f"{(rgb.shape[1], rgb.shape[0])}"
        )
    weights = SegmentationWeights() if weights is None else weights
    if not isinstance(weights, SegmentationWeights):
        raise TypeError(f"weights must be SegmentationWeights, got {type(weights).__name__}")
    knots = as_int(knots, "knots", minimum=2)
    warm = initial_correction is not None
    if levels is None:
        levels = (0,) if warm else (1, 0)
    if max_iterations is None:
        max_iterations = 12 if warm else 16
    levels = [as_int(lv, "levels[i]", minimum=0) for lv in levels]
    if not levels or any(b >= a for a, b in itertools.pairwise(levels)):
        raise ValueError(f"levels must be a non-empty, strictly decreasing sequence, got {levels}")
    band = as_scalar(band, "band", positive=True)
    softness = as_scalar(softness, "softness", positive=True)
    max_iterations = as_int(max_iterations, "max_iterations", minimum=1)
    max_rounds = as_int(max_rounds, "max_rounds", minimum=1)
    c = np.zeros((knots, 2))
    if initial_correction is not None:
        c = as_float_array(initial_correction, "initial_correction")
        if c.shape != (knots, 2):
            raise ValueError(f"initial_correction must have shape ({knots}, 2), got {c.shape}")
        c = c.copy()
    B = _check_background(background, rgb)
    squares = mask_colours(rgb, B)  # I' = I o M in place (as_image returned a new array)

    kernels = _raster_kernels()  # one form for the whole call: the answer is one function's
    if kernels is not None:
        model = NativeModel(kernels, shape_prior, knots, weights)
    else:
        model = JaxModel(shape_prior, knots, weights)

    def silhouette(camera_obj, coeffs, margin):
        positions, centres, radii, depth = model.project(camera_obj, coeffs)
        if np.any(depth <= 0):
            raise ValueError("the shape prior lies (partly) behind the camera")
        d, seg = distance_image(camera_obj, centres, radii, margin, segments=True)
        return d, seg, positions

    d0, _, _ = silhouette(camera, c, 1.0)
    initial_mask = d0 <= 0.0
    keep = ~B
    area_ref = max(float(initial_mask.sum()), 1.0)
    n_keep = np.count_nonzero(keep)
    if n_keep:  # colour variance of the non-background pixels (I' is zero on B)
        flat = rgb.reshape(-1, 3)
        mean = np.ones(flat.shape[0]) @ flat / n_keep  # BLAS: faster than a strided sum
        var = float(flat.ravel() @ flat.ravel() / n_keep - mean @ mean)
    else:
        var = 1.0
    norms = np.array([1.0 / (area_ref * max(var, 1e-12)), 1.0 / area_ref])

    energies, energy_levels, band_pixels = [], [], []
    iterations, converged, message = 0, True, ""
    for lv in levels:
        level = PyramidLevel(rgb, B, camera, lv, squares=squares)
        margin = band + 2.0
        d, seg, _ = silhouette(level.camera, c, margin)
        for _ in range(max_rounds):
            band_arrays, n_band = level.band(d, seg, band)
            band_pixels.append(n_band)
            if n_band == 0:
                message = f"the prior's silhouette is outside the image at level {lv}"
                converged = False
                break

            energy = model.energy_function(level.camera, band_arrays, n_band, norms, softness)
            last = {}

            def fun(x, energy=energy, last=last):
                # L-BFGS-B starts by evaluating x0, which record() has just done: reuse it
                if "x" in last and np.array_equal(last["x"], x):
                    return last["f"], last["g"].copy()
                last["x"] = np.array(x)
                last["f"], last["g"] = energy(last["x"])
                return last["f"], last["g"].copy()

            def record(xk, lv=lv, fun=fun):
                # the line search's last evaluation is (almost always) the accepted point
                energies.append(fun(xk)[0])
                energy_levels.append(lv)

            # trust region: a box on du in which no centerline point moves by more than half
            # the band (first order), so the band approximation stays valid; the round is
            # repeated from a new band while the optimum lies on the box
            J = model.centre_jacobian(level.camera, c)
            px_per_unit = np.max(np.linalg.norm(J, axis=1), axis=0) + 1e-12  # (2 knots,)
            step = 0.5 * band / px_per_unit
            x0 = c.ravel()
            record(x0)
            res = minimize_lbfgsb(
                fun,
                x0,
                bounds=list(zip(x0 - step, x0 + step, strict=True)),
                callback=record,
                max_iter=max_iterations,
            )
            if not np.all(np.isfinite(res.x)):
                raise FloatingPointError("segmentation produced a non-finite curvature correction")
            c = res.x.reshape(knots, 2)
            iterations += res.iterations
            converged, message = res.converged, res.message
            on_box = np.any(np.abs(res.x - x0) > 0.999 * step)
            if not on_box:
                break
            d, seg, _ = silhouette(level.camera, c, margin)

    # one distance image serves the mask (d <= 0 does not depend on the margin: a pixel inside
    # a capsule is always in its box) and the evidence within ``band`` of the contour
    d_final, _, centerline = silhouette(camera, c, band)
    optimizer_converged = converged
    if message.startswith("the prior's silhouette is outside"):
        verdict, contrast, separation = "prior outside the image", float("nan"), float("nan")
    else:
        separation, contrast = contour_evidence(rgb, B, d_final, band)
        if B.any():  # the background model says what is not the robot: the strong test
            evidence = separation is not None and separation >= MIN_SEPARATION
        else:
            evidence = contrast is not None and contrast >= MIN_CONTRAST
        verdict = "segmented" if evidence else "no evidence"
        separation = float("nan") if separation is None else separation
        contrast = float("nan") if contrast is None else contrast
    return SegmentationResult(
        mask=d_final <= 0.0,
        curvature_correction=c,
        centerline=centerline,
        initial_mask=initial_mask,
        energy=np.asarray(energies),
        energy_levels=np.asarray(energy_levels, dtype=int),
        iterations=iterations,
        converged=verdict == "segmented",
        time_s=time.perf_counter() - t0,
        message=message,
        band_pixels=band_pixels,
        verdict=verdict,
        contrast=float(contrast),
        separation=float(separation),
        optimizer_converged=optimizer_converged,
    )


def segment_sequence(
    images, shape_priors, camera: PinholeCamera, warm_start: bool = True, **kwargs
):
    """Segment a sequence, each frame warm-started from the previous frame's correction.

    A frame whose result has no evidence of the robot at its contour (``converged`` False, see
    `SegmentationResult`) does not seed the next one, which starts from du = 0: a wrong
    basin would otherwise persist along the sequence. On the synthetic endoscopic sequence of
    seed 0 (20 frames) with 16 iterations on the first frame, that frame failed (IoU 0.30, no
    evidence) and held the next 12 warm frames at 0.29-0.30: a mean IoU of 0.37, against 0.54
    with this rule. Over the four data sets x 20 frames of seeds 0 and 1 the rule changed two
    other means, by +0.019 and -0.008 (endoscopic-occluded, seed 0).

    Args:
        images: sequence of (h, w, 3) images.
        shape_priors: one `ShapePrior` per image (from that frame's joint values).
        camera: the camera (fixed over the sequence).
        warm_start: start each frame from the previous du (else from zero).
        **kwargs: passed to `segment_robot` (``initial_correction`` is set here).

    Returns:
        list of `SegmentationResult`.
    """
    images, shape_priors = list(images), list(shape_priors)
    if len(images) != len(shape_priors):
        raise ValueError(
            f"need one shape prior per image, got {len(shape_priors)} for {len(images)}"
        )
    if "initial_correction" in kwargs:
        raise TypeError("segment_sequence sets initial_correction itself; pass warm_start instead")
    out, previous = [], None
    for im, prior in zip(images, shape_priors, strict=True):
        res = segment_robot(im, prior, camera, initial_correction=previous, **kwargs)
        out.append(res)
        # a frame without evidence of the robot at its contour (``converged`` False) does not
        # seed the next: its correction is a wrong basin the next frame would stay in
        previous = res.curvature_correction if warm_start and res.converged else None
    return out
