"""Synthetic images of a concentric tube robot over tissue: the stand-in for chapter 5's data.

The published images show a three-tube CTR over animal tissue, seen by a Logitech C920 at
640 x 480. Here the robot is rendered as a shaded tube (Lambert term plus a highlight, in image
space from the pixel's offset across the projected tube) along the *true* shape, which differs
from what the algorithm is told in three ways, fixed per dataset (``seed``):

- parameter error: the true tubes' precurvatures differ by a few per cent from the nominal ones;
- joint offsets: the true alpha and beta differ from the recorded joint values;
- calibration error: the true camera is rotated by 0.4 deg (random axis) and shifted across the
  robot's image from the nominal one, a draw of its own per view. By default the shift is
  *calibrated*: its size is chosen (bisection) so that the unoptimised projection's IoU with
  the whole robot, averaged over the dataset's frames, is ``prior_iou`` (0.28: the issue asks
  that the scenes put the prior near the published ~0.28, so that number is an input of the
  scene design here, not a result); ``prior_iou=None`` uses a fixed 0.5 mm shift of random sign.

The background is a procedural tissue texture (smooth noise between deep red and pink, pale fat
patches, specular speckles, vignetting, sensor noise) whose pale regions are close in colour to the
pinkish-grey metal of the tubes: a colour mask removes only the saturated red. Views:
"orthogonal" (camera normal to the insertion axis, the robot's distal 13 cm across the image) and
"endoscopic" (camera beside the base, looking nearly along the insertion axis: the proximal part is
close and large, the tip far). The occluder is a 10 mm laparoscopic instrument (dark steel
shaft) crossing the robot between it and the camera. Left out (stated): shadows, self-occlusion
order within the robot (the nearest segment shades a pixel), the actuation unit (the robot
enters the view from the image border).

Each frame carries the ground truth: full-robot mask (occluded parts included), visible mask,
occluder mask (the instrument's footprint) and occlusion mask (robot pixels it hides), the
recorded joint values, the prior built from them with the nominal model.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter

from continuumkit import geometry
from continuumkit._validation import as_int
from continuumkit.kinematics import ConcentricTubeRobot, Tube
from continuumkit.vision.camera import PinholeCamera
from continuumkit.vision.metrics import iou
from continuumkit.vision.prior import ShapePrior
from continuumkit.vision.silhouette import hard_mask, project_tube_jit

__all__ = [
    "DATASETS",
    "SceneDataset",
    "SceneFrame",
    "make_dataset",
    "render_tube",
    "tissue_texture",
]

#: the four datasets of Table 5.2: (view, occluder)
DATASETS = {
    "orthogonal": ("orthogonal", False),
    "endoscopic": ("endoscopic", False),
    "orthogonal-occluded": ("orthogonal", True),
    "endoscopic-occluded": ("endoscopic", True),
}

# calibration error of the nominal camera (magnitudes; directions drawn per view)
_CAMERA_ROTATION_DEG = 0.4
_CAMERA_SHIFT_M = 0.5e-3  # the fixed shift when the prior's IoU is not calibrated
_MAX_SHIFT_M = 4e-3  # the calibrated shift is searched within +-4 mm
_CALIBRATION_FRAMES = 5  # frames (evenly spaced) whose mean IoU is calibrated
_INSTRUMENT_RADIUS_M = 5e-3  # a 10 mm laparoscopic instrument
_METAL = np.array([0.72, 0.62, 0.62])  # nitinol reflecting the tissue around it
_STEEL = np.array([0.30, 0.30, 0.33])  # instrument shaft


@dataclass(frozen=True)
class SceneFrame:
    image: np.ndarray  # (h, w, 3) uint8
    robot_mask: np.ndarray  # (h, w) bool, whole robot (occluded parts included)
    visible_mask: np.ndarray  # (h, w) bool
    occlusion_mask: np.ndarray  # (h, w) bool, robot pixels hidden by the occluder
    occluder_mask: np.ndarray  # (h, w) bool, the occluder's footprint (empty without one)
    beta: np.ndarray  # recorded joint values (what the algorithm is told)
    alpha: np.ndarray
    prior: ShapePrior  # nominal model at the recorded joints, world frame
    true_centerline: np.ndarray  # (n, 3)


@dataclass
class SceneDataset:
    name: str
    view: str
    occluder: bool
    camera: PinholeCamera  # nominal (what the algorithm is told)
    true_camera: PinholeCamera
    robot: ConcentricTubeRobot  # nominal model
    frames: list[SceneFrame] = field(default_factory=list)
    mismatch: dict = field(default_factory=dict)


def tissue_texture(size=(640, 480), rng=None) -> np.ndarray:
    """(h, w, 3) float tissue-like background in [0, 1] (deterministic for a seed)."""
    rng = np.random.default_rng(rng)
    w, h = size

    def noise(sigma):
        n = gaussian_filter(rng.standard_normal((h, w)), sigma, mode="wrap")
        return (n - n.mean()) / n.std()

    t = 0.6 * noise(40) + 0.3 * noise(12) + 0.1 * noise(3)
    t = 1.0 / (1.0 + np.exp(-1.6 * t))  # into (0, 1), most mass in the middle
    deep, pink = np.array([0.55, 0.14, 0.15]), np.array([0.86, 0.56, 0.54])
    img = deep + t[..., None] * (pink - deep)
    fat = np.clip((noise(25) - 0.9) / 0.5, 0.0, 1.0)[..., None]
    img = (1 - fat) * img + fat * np.array([0.90, 0.80, 0.72])
    speck = np.clip((noise(1.5) - 2.6) / 0.6, 0.0, 1.0)[..., None]
    return np.clip((1 - speck) * img + speck * 0.97, 0.0, 1.0)


def _vignette(size) -> np.ndarray:
    w, h = size
    v, u = np.mgrid[0:h, 0:w]
    r2 = ((u - w / 2) / (w / 2)) ** 2 + ((v - h / 2) / (h / 2)) ** 2
    return 1.0 - 0.3 * r2 / 2


def render_tube(camera: PinholeCamera, positions, radius, light=0.5):
    """Image-space rendering of a tube: (coverage (h, w) in [0, 1], shade (h, w), depth (h, w)).

    Coverage is the anti-aliased area fraction clip(0.5 - d, 0, 1) of the signed distance d;
    shade = Lambert + highlight for a light ``light`` rad to the side of the viewing direction.
    """
    w, h = camera.image_size
    p = np.asarray(positions, dtype=float)
    r = np.broadcast_to(np.asarray(radius, dtype=float), (p.shape[0],))
    c, rho, z = (np.asarray(a) for a in project_tube_jit(camera.params(), p, r))
    cover, shade, depth = np.zeros((h, w)), np.zeros((h, w)), np.full((h, w), np.inf)
    pad = rho.max() + 2
    u0, u1 = max(int(c[:, 0].min() - pad), 0), min(int(c[:, 0].max() + pad) + 1, w)
    v0, v1 = max(int(c[:, 1].min() - pad), 0), min(int(c[:, 1].max() + pad) + 1, h)
    if u1 <= u0 or v1 <= v0:
        return cover, shade, depth
    uu, vv = np.meshgrid(np.arange(u0, u1, dtype=float), np.arange(v0, v1, dtype=float))
    px = np.stack([uu.ravel(), vv.ravel()], axis=1)
    a, ab = c[:-1], c[1:] - c[:-1]
    ab2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    best_d = np.full(px.shape[0], np.inf)
    best_q = np.zeros(px.shape[0])
    best_z = np.full(px.shape[0], np.inf)
    for k in range(a.shape[0]):  # one segment at a time keeps memory flat
        ap = px - a[k]
        t = np.clip(ap @ ab[k] / ab2[k], 0.0, 1.0)
        diff = ap - t[:, None] * ab[k]
        dist = np.hypot(diff[:, 0], diff[:, 1])
        rr = rho[k] + t * (rho[k + 1] - rho[k])
        d = dist - rr
        side = np.sign(ab[k, 0] * diff[:, 1] - ab[k, 1] * diff[:, 0])
        better = d < best_d
        best_d = np.where(better, d, best_d)
        best_q = np.where(better, side * np.clip(dist / np.maximum(rr, 1e-9), 0, 1), best_q)
        best_z = np.where(better, z[k] + t * (z[k + 1] - z[k]), best_z)
    nz = np.sqrt(np.clip(1 - best_q**2, 0, 1))
    lam = np.clip(nz * np.cos(light) + best_q * np.sin(light), 0, 1)
    spec = np.clip(nz * np.cos(light / 2) + best_q * np.sin(light / 2), 0, 1) ** 30
    sl = (slice(v0, v1), slice(u0, u1))
    cover[sl] = np.clip(0.5 - best_d, 0, 1).reshape(v1 - v0, u1 - u0)
    shade[sl] = (0.25 + 0.75 * lam + 0.55 * spec).reshape(v1 - v0, u1 - u0)
    depth[sl] = np.where(best_d <= 0.5, best_z, np.inf).reshape(v1 - v0, u1 - u0)
    return cover, shade, depth


def _trajectory(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n joint values spanning the workspace: tubes extend and rotate along the sequence."""
    s = np.linspace(0.0, 1.0, n)
    beta = np.stack(
        [-0.150 + 0.040 * s, -0.125 + 0.035 * s, -0.085 + 0.02 * np.sin(np.pi * s)], axis=1
    )
    alpha = np.stack([0.4 * np.sin(2 * np.pi * s), -1.6 + 3.2 * s, 1.0 - 2.0 * s**2], axis=1)
    return beta, alpha


def _home_chord(robot) -> np.ndarray:
    """Base and tip of the robot in the middle of the trajectory, (2, 3)."""
    beta, alpha = _trajectory(3)
    shape = robot.solve(beta[1], alpha[1])
    return np.stack([shape.positions[0], shape.tip_position])


def _views(view: str, size):
    if view == "orthogonal":
        # normal to the insertion axis z, the distal 13 cm across the image (+z to the right)
        return PinholeCamera.look_at(
            [0.17, -0.03, 0.075], [0.0, -0.03, 0.075], up=[0.0, -1.0, 0.0], image_size=size
        )
    if view == "endoscopic":
        # beside the base, looking nearly along the insertion axis
        return PinholeCamera.look_at(
            [0.02, 0.045, -0.05], [0.0, -0.03, 0.10], up=[1.0, 0.0, 0.0], image_size=size
        )
    raise ValueError(f"view must be 'orthogonal' or 'endoscopic', got {view!r}")


def _calibrated_shift(camera, rot_err, across, sign, priors, truths, target):
    """Signed shift [m] along ``across`` (camera frame) whose mean prior IoU is ``target``.

    The IoU is unimodal in the shift (largest where the shift cancels the robot's own error):
    the root nearest to zero is taken, on the drawn ``sign``'s side when both are as near. Where
    no shift within the range reaches ``target`` (a drawn error that leaves the prior's IoU above
    or below it everywhere), the grid shift whose IoU is nearest to it, with a warning.
    """
    R, t0 = rot_err @ camera.R, rot_err @ camera.t
    prior_masks = [hard_mask(camera, p.centerline(), p.radius) for p in priors]
    lines = [(tr.centerline(), tr.radius) for tr in truths]

    def mean_iou(shift):
        true_camera = camera.replace(R=R, t=t0 + shift * across)
        return float(
            np.mean(
                [
                    iou(m, hard_mask(true_camera, *ln))
                    for m, ln in zip(prior_masks, lines, strict=True)
                ]
            )
        )

    grid = np.linspace(0.0, _MAX_SHIFT_M, 17)
    best = None
    nearest = (np.inf, 0.0, np.nan)  # (|IoU - target|, shift, IoU) on the grid: the fallback
    for direction in (sign, -sign):
        values = [mean_iou(direction * g) for g in grid]
        for g, v in zip(grid, values, strict=True):
            if abs(v - target) < nearest[0]:
                nearest = (abs(v - target), direction * g, v)
        for i in range(len(grid) - 1):
            if (values[i] - target) * (values[i + 1] - target) <= 0:
                lo, hi = grid[i], grid[i + 1]
                f_lo = values[i] - target
                for _ in range(10):
                    mid = 0.5 * (lo + hi)
                    f_mid = mean_iou(direction * mid) - target
                    if f_mid * f_lo <= 0:
                        hi = mid
                    else:
                        lo, f_lo = mid, f_mid
                root = 0.5 * (lo + hi)
                if best is None or root < abs(best):
                    best = direction * root
                break
    if best is None:
        warnings.warn(
            f"no camera shift within {_MAX_SHIFT_M * 1e3:.0f} mm gives the prior an IoU of "
            f"{target}: using the nearest, {nearest[2]:.3f} at {nearest[1] * 1e3:.2f} mm",
            stacklevel=3,
        )
        return nearest[1]
    return best


def make_dataset(
    name: str = "orthogonal",
    n_images: int = 20,
    seed: int = 0,
    image_size=(640, 480),
    prior_iou: float | None = 0.28,
) -> SceneDataset:
    """One dataset of Table 5.2: ``n_images`` frames along the trajectory (see the module).

    Args:
        name: one of `DATASETS`.
        n_images: frames along the trajectory (>= 1).
        seed: the mismatch, texture and noise of the dataset.
        image_size: (width, height).
        prior_iou: mean IoU of the unoptimised projection with the whole robot that the
            calibration error is sized for (over up to 5 evenly spaced frames); None for a
            fixed 0.5 mm shift.
    """
    if name not in DATASETS:
        raise ValueError(f"name must be one of {sorted(DATASETS)}, got {name!r}")
    n_images = as_int(n_images, "n_images", minimum=1)
    view, occluder = DATASETS[name]
    rng = np.random.default_rng(seed)
    robot = ConcentricTubeRobot.reference()
    # model mismatch (fixed per dataset): precurvature error, joint offsets, calibration error
    kappa_scale = 1.0 + rng.uniform(0.06, 0.12, robot.n_tubes) * rng.choice([-1, 1], robot.n_tubes)
    true_tubes = [
        Tube(**{**t.__dict__, "curvature": t.curvature * k})
        for t, k in zip(robot.tubes, kappa_scale, strict=True)
    ]
    true_robot = ConcentricTubeRobot(true_tubes)
    d_alpha = rng.uniform(-0.15, 0.15, robot.n_tubes)
    d_beta = rng.uniform(-2.0e-3, 2.0e-3) * np.ones(robot.n_tubes)  # a common insertion offset
    camera = _views(view, image_size)
    # the robot is the same in every dataset of a seed; each view has its own calibration error
    view_rng = np.random.default_rng([seed, 1 + list(DATASETS).index(name)])
    axis = view_rng.standard_normal(3)
    rot_err = geometry.so3_exp(np.deg2rad(_CAMERA_ROTATION_DEG) * axis / np.linalg.norm(axis))
    # the shift is across the robot's image (along it, a shift hardly shows): in the image plane,
    # perpendicular to the home shape's base-to-tip chord, with a random sign
    ends = camera.project(_home_chord(robot))
    chord = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    across = np.array([-chord[1], chord[0], 0.0])
    sign = view_rng.choice([-1.0, 1.0])
    betas, alphas = _trajectory(n_images)
    priors, truths = [], []
    for k in range(n_images):
        beta, alpha = betas[k], alphas[k]
        nominal = robot.solve(beta, alpha)
        true = true_robot.solve(beta + d_beta, alpha + d_alpha)
        if not (nominal.converged and true.converged):
            raise RuntimeError(f"CTR solve failed at frame {k} of dataset {name!r}")
        priors.append(ShapePrior.from_ctr(robot, nominal, beta))
        truths.append(ShapePrior.from_ctr(true_robot, true, beta + d_beta))
    if prior_iou is None:
        shift = sign * _CAMERA_SHIFT_M
    else:
        if not 0.0 < prior_iou < 1.0:
            raise ValueError(f"prior_iou must be in (0, 1) or None, got {prior_iou}")
        pick = np.unique(np.linspace(0, n_images - 1, min(n_images, _CALIBRATION_FRAMES)).round())
        pick = pick.astype(int)
        shift = _calibrated_shift(
            camera,
            rot_err,
            across,
            sign,
            [priors[i] for i in pick],
            [truths[i] for i in pick],
            prior_iou,
        )
    t_err = shift * across  # camera frame
    true_camera = camera.replace(R=rot_err @ camera.R, t=rot_err @ camera.t + t_err)
    texture = tissue_texture(image_size, view_rng)
    vignette = _vignette(image_size)
    ds = SceneDataset(
        name=name,
        view=view,
        occluder=occluder,
        camera=camera,
        true_camera=true_camera,
        robot=robot,
        mismatch={
            "precurvature_scale": kappa_scale,
            "alpha_offset_rad": d_alpha,
            "beta_offset_m": d_beta,
            "camera_rotation_error_deg": _CAMERA_ROTATION_DEG,
            "camera_translation_error_m": t_err,
        },
    )
    w, h = image_size
    for k in range(n_images):
        beta, alpha = betas[k], alphas[k]
        prior, truth = priors[k], truths[k]
        pts = truth.centerline()
        cover, shade, depth = render_tube(true_camera, pts, truth.radius)
        robot_mask = np.isfinite(depth) & (cover >= 0.5)
        img = texture.copy()
        robot_rgb = np.clip(_METAL[None, None] * shade[..., None], 0, 1)
        img = (1 - cover[..., None]) * img + cover[..., None] * robot_rgb
        occl = np.zeros((h, w), bool)
        footprint = np.zeros((h, w), bool)
        if occluder:
            occl_cover, occl_shade, _ = _instrument(true_camera, pts, k, n_images, rng)
            img = (1 - occl_cover[..., None]) * img + occl_cover[..., None] * np.clip(
                _STEEL[None, None] * occl_shade[..., None], 0, 1
            )
            footprint = occl_cover >= 0.5
            occl = robot_mask & footprint
        img = img * vignette[..., None] + rng.normal(0.0, 0.012, img.shape)
        image = np.round(np.clip(img, 0, 1) * 255).astype(np.uint8)
        ds.frames.append(
            SceneFrame(
                image=image,
                robot_mask=robot_mask,
                visible_mask=robot_mask & ~occl,
                occlusion_mask=occl,
                occluder_mask=footprint,
                beta=beta,
                alpha=alpha,
                prior=prior,
                true_centerline=pts,
            )
        )
    return ds


def _instrument(camera, robot_points, k, n, rng):
    """A straight instrument shaft 2.5 cm in front of the robot, drifting over the frames."""
    mid = robot_points[int(0.55 * len(robot_points))]
    cam_centre = -camera.R.T @ camera.t
    toward = cam_centre - mid
    toward /= np.linalg.norm(toward)
    tangent = robot_points[-1] - robot_points[0]
    across = np.cross(toward, tangent)
    across /= np.linalg.norm(across)
    drift = (k / max(n - 1, 1) - 0.5) * 0.02 * tangent / np.linalg.norm(tangent)
    centre = mid + 0.025 * toward + drift
    direction = across + 0.3 * tangent / np.linalg.norm(tangent)
    direction /= np.linalg.norm(direction)
    line = centre + np.linspace(-0.2, 0.2, 41)[:, None] * direction
    line = line[camera.to_camera(line)[:, 2] > 0.01]
    return render_tube(camera, line, _INSTRUMENT_RADIUS_M, light=-0.4)
