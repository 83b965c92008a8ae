"""Draw docs/images/overview.png, the README's picture: python tools/readme_figure.py

Three of the toolkit's models, computed by the library itself: the reference concentric tube
robot at several joint values (Cosserat rod), the growing robot pressed into the branching
channel, and a segmentation of a rendered frame from its kinematic prior.
"""

from pathlib import Path

import numpy as np

import continuumkit as ck
from continuumkit.plotting import subplots
from continuumkit.sim.scenes import make_dataset

OUT = Path(__file__).resolve().parents[1] / "docs" / "images" / "overview.png"


def main() -> None:
    fig, _ = subplots(1, 3, figsize=(12, 4.2))
    for ax in fig.axes:
        ax.remove()

    # 1. concentric tube robot shapes
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    robot = ck.kinematics.ConcentricTubeRobot.reference()
    rng = np.random.default_rng(3)
    betas, alphas = robot.sample_joints(6, rng=rng)
    for b, a in zip(betas, alphas, strict=True):
        shape = robot.solve(b, a)
        p = 1e3 * shape.positions
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=2)
    ax.set_title("concentric tube robot (Cosserat rod)")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")

    # 2. the growing robot in the branching channel
    ax = fig.add_subplot(1, 3, 2)
    world = ck.sim.GrowingWorld(walls=ck.sim.branching_channel())
    for wall in world.walls:
        if isinstance(wall, ck.sim.Box) and wall.center[1] != 0.0:
            continue  # floor and lid
        corners = 1e3 * wall.outline()
        ax.fill(corners[:, 0], corners[:, 1], color="0.75")
    for pressures in ([20e3, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 20e3, 20e3]):
        world.reset()
        for length in np.linspace(0.02, 0.36, 70):  # grown with the pressures held
            _, body = world.shape(pressures, length)
        # the contact points come point-of-segment major: put them in arclength order
        k = world.points_per_segment
        body = body.reshape(k, -1, 3).swapaxes(0, 1).reshape(-1, 3)
        body = np.vstack([np.zeros(3), body])
        ax.plot(1e3 * body[:, 0], 1e3 * body[:, 2], lw=4)
    ax.set_aspect("equal")
    ax.set_title("growing robot in the branching channel")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("z [mm]")

    # 3. segmentation from the kinematic prior
    ax = fig.add_subplot(1, 3, 3)
    scene = make_dataset("orthogonal", n_images=1)
    frame = scene.frames[0]
    result = ck.vision.segment_robot(
        frame.image, frame.prior, scene.camera, background=ck.vision.ColorRangeBackground()
    )
    ax.imshow(frame.image)
    ax.contour(result.initial_mask, levels=[0.5], colors="yellow", linewidths=1)
    ax.contour(result.mask, levels=[0.5], colors="cyan", linewidths=1.5)
    iou0 = ck.vision.iou(result.initial_mask, frame.robot_mask)
    iou = ck.vision.iou(result.mask, frame.robot_mask)
    ax.set_title(f"segmentation: IoU {iou0:.2f} prior (yellow), {iou:.2f} found (cyan)")
    ax.set_axis_off()

    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=80)
    print(OUT)


if __name__ == "__main__":
    main()
