"""Segmentation: time per 640 x 480 frame, cold (du = 0) and warm-started; the band's speed-up.

Targets: <= 80 ms a frame cold, <= 40 ms warm-started (region-based real-time trackers take
~20 ms a frame)."""

from __future__ import annotations

import statistics
import time

import numpy as np

from continuumkit.bench import BenchResult, median_time, register
from continuumkit.sim import scenes
from continuumkit.vision import ColorRangeBackground, segment_robot
from continuumkit.vision import segmentation as seg
from continuumkit.vision.energy import JaxModel, NativeModel
from continuumkit.vision.pyramid import PyramidLevel, mask_colours
from continuumkit.vision.raster import KERNELS as RASTER


def _energy_eval_times(frame, camera, background, band, repeats):
    """Median times of one energy + gradient evaluation at full resolution on the band of the
    prior's contour: the compiled kernels (what ``segment_robot`` uses) and the JAX program."""
    rgb = frame.image.astype(float) / 255.0
    squares = mask_colours(rgb, background)
    level = PyramidLevel(rgb, background, camera, 0, squares=squares)
    weights = seg.SegmentationWeights()
    native = NativeModel(RASTER.wait(), frame.prior, 4, weights)
    jax_model = JaxModel(frame.prior, 4, weights)
    C = np.zeros((4, 2))
    _, centres, radii, _ = native.project(level.camera, C)
    d, nearest = seg.distance_image(camera, centres, radii, band + 2.0, segments=True)
    band_arrays, n = level.band(d, nearest, band)
    x = np.zeros(8)
    times = []
    for model in (native, jax_model):
        fun = model.energy_function(level.camera, band_arrays, n, (1e-3, 1e-3), 1.0)
        fun(x)  # compiles the JAX program for this band size
        times.append(median_time(lambda fun=fun: fun(x), repeats, 20))
    return times[0], times[1], n


@register("segmentation")
def bench(quick: bool) -> list[BenchResult]:
    n = 4 if quick else 8
    ds = scenes.make_dataset("orthogonal", n_images=n, seed=0)
    bg = ColorRangeBackground()
    masks = [bg.mask(f.image) for f in ds.frames]
    # a first pass over the frames compiles the energy for every band size they meet (a
    # real-time system meets them once); its time, less the timed pass, is the compile time
    t0 = time.perf_counter()
    previous = None
    for f, B in zip(ds.frames, masks, strict=True):
        segment_robot(f.image, f.prior, ds.camera, background=B)
        w = segment_robot(f.image, f.prior, ds.camera, background=B, initial_correction=previous)
        previous = w.curvature_correction
    first_pass_s = time.perf_counter() - t0
    first = segment_robot(ds.frames[0].image, ds.frames[0].prior, ds.camera, background=masks[0])
    cold, warm = [], []
    previous = first.curvature_correction
    for f, B in zip(ds.frames[1:], masks[1:], strict=True):
        cold.append(segment_robot(f.image, f.prior, ds.camera, background=B).time_s)
        w = segment_robot(f.image, f.prior, ds.camera, background=B, initial_correction=previous)
        warm.append(w.time_s)
        previous = w.curvature_correction
    # the first pass ran every frame cold and warm once, as the timed pass does
    compile_s = max(first_pass_s - sum(cold) - sum(warm), 0.0)
    f, B = ds.frames[n // 2], masks[n // 2]
    repeats = 3 if quick else 7
    t_bg = median_time(lambda: bg.mask(f.image), repeats)
    t_native, t_jax, n_band = _energy_eval_times(f, ds.camera, B, 8.0, repeats)
    return [
        BenchResult(
            "segment_robot, 640 x 480, cold (du = 0)",
            1e3 * statistics.median(cold),
            "ms/frame",
            target=80.0,
            higher_is_better=False,
            compile_s=compile_s,
            repeats=len(cold),
            notes=(
                "median over the frames of one sequence after a compiling pass over them "
                "(compile: that pass's excess time); background mask given"
            ),
        ),
        BenchResult(
            "segment_robot, warm-started from the previous frame",
            1e3 * statistics.median(warm),
            "ms/frame",
            target=40.0,
            higher_is_better=False,
            repeats=len(warm),
        ),
        BenchResult(
            "colour-range background mask, 640 x 480",
            1e3 * t_bg,
            "ms/frame",
            higher_is_better=False,
            repeats=repeats,
        ),
        BenchResult(
            f"energy + gradient, 8 px band ({n_band} px), compiled kernels",
            1e6 * t_native,
            "us",
            higher_is_better=False,
            baseline="the same evaluation as one JAX program (XLA:CPU)",
            baseline_value=1e6 * t_jax,
            repeats=repeats,
        ),
    ]
