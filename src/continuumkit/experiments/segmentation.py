"""Segmentation of a concentric tube robot from its kinematic prior: Table 5.2 in simulation.

Four synthetic datasets ([`continuumkit.sim.scenes`][continuumkit.sim.scenes]; 20 frames each, 640 x
480) stand in for the published images. For every frame: the colour mask alone (background
subtraction, the pixels not in B), the unoptimised projection of the prior and the optimised
projection ([`segment_robot`][continuumkit.vision.segment_robot], every frame from du = 0, "cold"),
each scored by IoU against the whole-robot ground truth (raw) and with the occluded pixels left out
(adjusted). The sequence is segmented a second time warm-started from the previous frame's du
([`segment_sequence`][continuumkit.vision.segment_sequence]) for the timing and its IoU.

Dataset order as published (an assumption): 1 orthogonal, 2 endoscopic, 3 orthogonal
with an occluding instrument, 4 endoscopic with the instrument.
"""

from __future__ import annotations

import time

import numpy as np

from continuumkit.experiments.registry import Progress, register
from continuumkit.result import Result
from continuumkit.sim import scenes
from continuumkit.vision import (
    ColorRangeBackground,
    centerline_distance,
    dice,
    iou,
    segment_robot,
)

_SOURCE = "Table 5.2"
# published mean IoU per dataset: background, unoptimised, optimised (adjusted where given)
_PUBLISHED = {
    "orthogonal": {"background": 0.016, "unoptimised": 0.284, "optimised": 0.665},
    "endoscopic": {"background": 0.015, "unoptimised": 0.292, "optimised": 0.603},
    "orthogonal-occluded": {
        "background": 0.022,
        "unoptimised": 0.284,
        "unoptimised_adjusted": 0.415,
        "optimised": 0.414,
        "optimised_adjusted": 0.636,
    },
    "endoscopic-occluded": {
        "background": 0.013,
        "unoptimised": 0.254,
        "unoptimised_adjusted": 0.427,
        "optimised": 0.300,
        "optimised_adjusted": 0.520,
    },
}


def _overlay(frame, result):
    """RGB overlay: ground truth outline in blue, prior in white, result in yellow (filled)."""
    from scipy.ndimage import binary_erosion

    img = frame.image.astype(float) / 255.0
    out = img.copy()
    fill = result.mask
    out[fill] = 0.45 * out[fill] + 0.55 * np.array([1.0, 0.9, 0.0])
    for mask, colour in ((frame.robot_mask, [0.1, 0.3, 1.0]), (result.initial_mask, [1, 1, 1])):
        edge = mask & ~binary_erosion(mask)
        out[edge] = colour
    return out


def _figures(examples, energy_example):
    from continuumkit import plotting as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 9.5))
    for ax, (name, frame, result, scores) in zip(axes.ravel(), examples, strict=False):
        ax.imshow(_overlay(frame, result))
        ax.set_title(f"{name}: IoU prior {scores[0]:.2f} -> optimised {scores[1]:.2f}", fontsize=10)
        ax.set_axis_off()
    fig.suptitle(
        "Overlays (like Table 5.3): truth outline blue, prior outline white, result filled yellow"
    )
    fig.tight_layout()

    res = energy_example
    fig2, ax = plt.subplots(figsize=(8, 3.8))
    it = np.arange(res.energy.size)
    for lv in np.unique(res.energy_levels)[::-1]:
        on = res.energy_levels == lv
        ax.plot(it[on], res.energy[on], ".-", label=f"pyramid level {lv} (1/{2**lv} resolution)")
    ax.set_xlabel("L-BFGS iteration (all rounds)")
    ax.set_ylabel("energy, Eq. (5.5)")
    ax.set_title("Energy per iteration, one frame (levels differ in resolution)")
    ax.legend(fontsize=8)
    fig2.tight_layout()
    return {"overlays": fig, "energy": fig2}


@register("segmentation-ctr")
def run(quick: bool, seed: int, progress: Progress) -> Result:
    n_images = 2 if quick else 20
    background = ColorRangeBackground()
    total = 2 * n_images * len(scenes.DATASETS)
    done = 0
    metrics, published, sources, tolerances, matched = {}, {}, {}, {}, set()
    higher = set()
    rows, examples, cold_times, warm_times, bg_times = [], [], [], [], []
    energy_example = None
    for name in scenes.DATASETS:
        progress(done, total, f"rendering {name}")
        ds = scenes.make_dataset(name, n_images=n_images, seed=seed)
        scores = {k: [] for k in ("background", "unoptimised", "optimised", "warm")}
        adjusted = {k: [] for k in ("background", "unoptimised", "optimised", "warm")}
        dices, lines, verdicts = [], [], []
        previous = None
        for k, frame in enumerate(ds.frames):
            progress(done, total, f"{name} frame {k + 1}/{n_images}")
            t0 = time.perf_counter()
            B = background.mask(frame.image)
            bg_times.append(time.perf_counter() - t0)
            cold = segment_robot(frame.image, frame.prior, ds.camera, background=B)
            done += 1
            warm = segment_robot(
                frame.image, frame.prior, ds.camera, background=B, initial_correction=previous
            )
            # as segment_sequence does: a frame without evidence does not seed the next
            previous = warm.curvature_correction if warm.converged else None
            done += 1
            # the first frame of a run also compiles; the timing excludes it
            if k > 0 or name != next(iter(scenes.DATASETS)):
                cold_times.append(cold.time_s)
                warm_times.append(warm.time_s)
            # raw IoU against what an annotator sees (the visible robot); adjusted: the
            # occluder's footprint left out of both masks
            truth, hidden = frame.visible_mask, frame.occluder_mask
            for key, mask in (
                ("background", ~B),
                ("unoptimised", cold.initial_mask),
                ("optimised", cold.mask),
                ("warm", warm.mask),
            ):
                scores[key].append(iou(mask, truth))
                adjusted[key].append(iou(mask, truth, ignore=hidden))
            dices.append(dice(cold.mask, truth))
            verdicts.append(cold.converged)
            true_px = ds.true_camera.project(frame.true_centerline)
            est_px = ds.camera.project(cold.centerline)
            prior_px = ds.camera.project(frame.prior.centerline())
            lines.append(
                (centerline_distance(prior_px, true_px), centerline_distance(est_px, true_px))
            )
            if k == n_images // 2:
                examples.append(
                    (name, frame, cold, (scores["unoptimised"][-1], scores["optimised"][-1]))
                )
                if energy_example is None:
                    energy_example = cold
        row = {"dataset": name}
        for key in scores:
            m, s = np.mean(scores[key]), np.std(scores[key])
            ma, sa = np.mean(adjusted[key]), np.std(adjusted[key])
            row[f"{key} IoU"] = f"{m:.3f} +- {s:.3f}"
            row[f"{key} adjusted"] = f"{ma:.3f} +- {sa:.3f}"
            if key == "warm":
                metrics[f"iou_warm_{name}"] = m
                continue
            metrics[f"iou_{key}_{name}"] = m
            if ds.occluder:
                metrics[f"iou_{key}_adjusted_{name}"] = ma
        row["Dice (optimised)"] = f"{np.mean(dices):.3f}"
        row["verdict: segmented"] = f"{sum(verdicts)}/{len(verdicts)}"
        metrics[f"segmented_fraction_{name}"] = float(np.mean(verdicts))
        lines = np.array(lines)
        row["centerline distance prior / optimised [px]"] = (
            f"{lines[:, 0].mean():.1f} / {lines[:, 1].mean():.1f}"
        )
        metrics[f"centerline_distance_px_{name}"] = float(lines[:, 1].mean())
        for key, value in _PUBLISHED[name].items():
            mkey = f"iou_{key}_{name}"
            published[mkey] = value
            sources[mkey] = _SOURCE
            if key.startswith("optimised"):
                higher.add(mkey)
            else:
                # scene-design targets (colour mask fails, prior is off by the published amount)
                matched.add(mkey)
                tolerances[mkey] = 1.0 if key == "background" else 0.3
        pub = _PUBLISHED[name]
        row["published bg / unopt / opt"] = (
            f"{pub['background']:.3f} / {pub['unoptimised']:.3f} / {pub['optimised']:.3f}"
        )
        rows.append(row)
    metrics["time_per_frame_cold_s"] = float(np.median(cold_times)) if cold_times else np.nan
    metrics["time_per_frame_warm_s"] = float(np.median(warm_times)) if warm_times else np.nan
    metrics["time_background_mask_s"] = float(np.median(bg_times))
    published["time_per_frame_cold_s"] = 0.2
    sources["time_per_frame_cold_s"] = "issue target (one core, 640 x 480)"
    progress(total, total, "figures")
    mismatch = ds.mismatch
    return Result(
        name="segmentation-ctr",
        metrics=metrics,
        published=published,
        sources=sources,
        higher_is_better=frozenset(higher),
        matched=frozenset(matched),
        tolerances=tolerances,
        figures=_figures(examples, energy_example),
        tables={"Table 5.2 (mean +- sd over frames)": rows},
        notes=(
            f"{n_images} synthetic 640 x 480 frames per dataset (seed {seed}), rendered from a "
            "mismatched robot: precurvatures scaled by "
            f"{np.round(mismatch['precurvature_scale'], 3).tolist()}, joint offsets alpha "
            f"{np.round(mismatch['alpha_offset_rad'], 3).tolist()} rad and beta "
            f"{1e3 * mismatch['beta_offset_m'][0]:.2f} mm, camera off by "
            f"{mismatch['camera_rotation_error_deg']} deg and "
            f"{1e3 * np.linalg.norm(mismatch['camera_translation_error_m']):.2f} mm (last "
            "dataset) across the robot's image: the shift is calibrated per view so that the "
            "unoptimised projection's IoU with the whole robot is 0.28 on average (the issue's "
            "scene-design target, so the unoptimised columns of the non-occluded datasets match "
            "the published by construction). Raw IoU is taken against the visible robot, the "
            "adjusted IoU leaves the 10 mm instrument's footprint out of both masks. "
            "Background subtraction: default ColorRangeBackground "
            "(saturated red is background). Optimised: segment_robot defaults (4 knots, levels "
            "1 and 0, band 8 px, g = (0.5, 1, 1, 1)), every frame from du = 0; 'warm' starts "
            "each frame from the previous du (the warm defaults: level 0 only, 12 iterations "
            "a round), except after a frame without evidence, which does not seed the next (as "
            "in segment_sequence). Times: median per frame on this machine, the "
            "first (compiling) frame excluded; the background mask is timed apart."
        ),
        params={"n_images": n_images, "datasets": list(scenes.DATASETS)},
    )
