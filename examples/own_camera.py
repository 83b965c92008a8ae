"""Your own camera: segment a concentric tube robot in an image from its recorded joint values.

You need the camera's OpenCV calibration (K, distortion, and the robot base's pose in the camera:
rvec, tvec from e.g. ``cv2.solvePnP`` on markers at known base coordinates), the joint values
recorded with the image, and your tubes. Without ``--image`` a rendered test frame (a CTR over
tissue texture, with a known true mask) stands in. Run::

    python examples/own_camera.py [--image frame.png --joints b1,b2,b3,a1,a2,a3] [--out mask.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from continuumkit.kinematics import ConcentricTubeRobot
from continuumkit.vision import (
    ColorRangeBackground,
    PinholeCamera,
    ShapePrior,
    iou,
    segment_robot,
)

# your calibration (OpenCV convention: world = robot base frame -> camera)
# (these are the rendered stand-in's: a camera 17 cm from the base, normal to the insertion axis)
K = np.array([[800.0, 0.0, 319.5], [0.0, 800.0, 239.5], [0.0, 0.0, 1.0]])
DIST = np.zeros(5)  # k1, k2, p1, p2, k3
RVEC = np.array([0.0, np.pi / 2, 0.0])
TVEC = np.array([-0.075, 0.03, 0.17])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--image", type=Path, help="an RGB image (PNG/JPEG)")
    ap.add_argument("--joints", help="beta_1..beta_N [m], alpha_1..alpha_N [rad], comma-separated")
    ap.add_argument("--out", type=Path, default=Path("mask.png"), help="the mask written here")
    args = ap.parse_args(argv)

    truth = None
    if args.image is None:  # a rendered stand-in with its own camera, prior and true mask
        from continuumkit.sim.scenes import make_dataset

        scene = make_dataset("orthogonal", n_images=1)
        frame = scene.frames[0]
        image, camera, prior, truth = frame.image, scene.camera, frame.prior, frame.robot_mask
    else:
        import matplotlib.image

        image = matplotlib.image.imread(args.image)[..., :3]
        h, w = image.shape[:2]
        camera = PinholeCamera.from_opencv(RVEC, TVEC, K, DIST, image_size=(w, h))
        robot = ConcentricTubeRobot.reference()  # your tubes: see examples/own_ctr.py
        q = np.array([float(v) for v in args.joints.split(",")])
        beta, alpha = q[: robot.n_tubes], q[robot.n_tubes :]
        shape = robot.solve(beta, alpha)
        prior = ShapePrior.from_ctr(robot, shape, beta)

    result = segment_robot(image, prior, camera, background=ColorRangeBackground())
    print(f"verdict: {result.verdict}, {result.iterations} iterations")
    if truth is not None:
        print(
            f"IoU with the true mask: prior {iou(result.initial_mask, truth):.3f}, "
            f"segmented {iou(result.mask, truth):.3f}"
        )

    import matplotlib.image

    matplotlib.image.imsave(args.out, result.mask, cmap="gray")
    print("mask written to", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
