"""The pinhole camera in OpenCV's convention.

A world point X maps to the camera frame by X_c = R X + t (world -> camera; x right, y down, z
forward), to normalised coordinates x' = X_c,x / z, y' = X_c,y / z, through OpenCV's lens
distortion (radial k1, k2, k3 and tangential p1, p2),

    r^2 = x'^2 + y'^2,   radial = 1 + k1 r^2 + k2 r^4 + k3 r^6
    x'' = x' radial + 2 p1 x' y' + p2 (r^2 + 2 x'^2)
    y'' = y' radial + p1 (r^2 + 2 y'^2) + 2 p2 x' y',

and to pixels [u, v, 1]^T = K [x'', y'', 1]^T. Integer pixel coordinates are pixel centres: pixel
(row v, column u) covers [u - 1/2, u + 1/2] x [v - 1/2, v + 1/2]. This is what
``cv2.projectPoints`` computes (``rvec`` = the Rodrigues vector of R, ``tvec`` = t); a skew entry
K[0, 1] is applied here (u = fx x'' + s y'' + cx) where ``projectPoints`` ignores it: keep it 0
to match OpenCV exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit import geometry
from continuumkit._validation import as_float_array, as_int

__all__ = ["PinholeCamera"]


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """A calibrated pinhole camera, OpenCV convention (world -> camera).

    Args:
        K: (3, 3) intrinsic matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] in pixels.
        R: (3, 3) rotation world -> camera.
        t: (3,) translation world -> camera [m] (the world origin in camera coordinates).
        dist: OpenCV distortion coefficients (k1, k2, p1, p2[, k3]); None for none.
        image_size: (width, height) in pixels.

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> cam = ck.vision.PinholeCamera(np.array([[800., 0, 320], [0, 800, 240], [0, 0, 1]]),
        ...                               np.eye(3), [0.0, 0.0, 0.5])
        >>> cam.project([[0.01, 0.0, 0.0]])  # 1 cm to the right, 0.5 m in front: 16 px right
        array([[336., 240.]])
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    dist: np.ndarray | None = None
    image_size: tuple[int, int] = (640, 480)

    def __post_init__(self):
        K = as_float_array(self.K, "K")
        if K.shape != (3, 3):
            raise ValueError(f"K must have shape (3, 3), got {K.shape}")
        if not (K[0, 0] > 0 and K[1, 1] > 0) or np.any(K[2] != [0.0, 0.0, 1.0]) or K[1, 0] != 0:
            raise ValueError("K must be upper triangular with fx, fy > 0 and last row [0, 0, 1]")
        R = as_float_array(self.R, "R")
        if R.shape != (3, 3):
            raise ValueError(f"R must have shape (3, 3), got {R.shape}")
        if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-6 or np.linalg.det(R) < 0:
            raise ValueError("R must be a rotation matrix (orthonormal, det +1)")
        t = as_float_array(self.t, "t")
        if t.shape != (3,):
            raise ValueError(f"t must have shape (3,), got {t.shape}")
        dist = np.zeros(5)
        if self.dist is not None:
            d = as_float_array(self.dist, "dist").ravel()
            if d.size not in (4, 5):
                raise ValueError(
                    f"dist must have 4 or 5 coefficients (k1, k2, p1, p2[, k3]), got {d.size}"
                )
            dist[: d.size] = d
        size = tuple(self.image_size)
        if len(size) != 2:
            raise ValueError(f"image_size must be (width, height), got {self.image_size!r}")
        size = (
            as_int(size[0], "image_size[0]", minimum=1),
            as_int(size[1], "image_size[1]", minimum=1),
        )
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "image_size", size)

    # -- constructors ---------------------------------------------------------------------

    @classmethod
    def from_opencv(cls, rvec, tvec, K, dist=None, image_size=(640, 480)) -> PinholeCamera:
        """From OpenCV's extrinsics: ``rvec`` the Rodrigues vector of R, ``tvec`` = t."""
        rvec = as_float_array(rvec, "rvec").ravel()
        if rvec.shape != (3,):
            raise ValueError(f"rvec must have 3 entries, got {rvec.shape}")
        return cls(K, geometry.so3_exp(rvec), np.ravel(tvec), dist, image_size)

    @classmethod
    def look_at(
        cls, eye, target, up=(0.0, 0.0, 1.0), focal_length=800.0, image_size=(640, 480), dist=None
    ) -> PinholeCamera:
        """A camera at ``eye`` looking at ``target`` with image "up" (-y) toward ``up`` [m]."""
        eye = as_float_array(eye, "eye", trailing=(3,), ndim=1)
        target = as_float_array(target, "target", trailing=(3,), ndim=1)
        up = as_float_array(up, "up", trailing=(3,), ndim=1)
        z = target - eye
        if np.linalg.norm(z) == 0:
            raise ValueError("eye and target must differ")
        z = z / np.linalg.norm(z)
        x = np.cross(z, up)  # image x (right) = forward x up
        if np.linalg.norm(x) < 1e-9:
            raise ValueError("up must not be parallel to the viewing direction")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.stack([x, y, z])  # rows: camera axes in world coordinates
        w, h = image_size
        K = np.array(
            [[focal_length, 0.0, (w - 1) / 2], [0.0, focal_length, (h - 1) / 2], [0, 0, 1]]
        )
        return cls(K, R, -R @ eye, dist, (w, h))

    def replace(self, **changes) -> PinholeCamera:
        """A copy with some fields changed (``R``, ``t``, ``K`` ...)."""
        fields = {k: getattr(self, k) for k in ("K", "R", "t", "dist", "image_size")}
        fields.update(changes)
        return PinholeCamera(**fields)

    def scaled(self, factor: float) -> PinholeCamera:
        """The same camera for an image resized by ``factor`` (pixel centres kept consistent)."""
        S = np.diag([factor, factor, 1.0])
        # pixel centre u maps to (u + 1/2) factor - 1/2
        S[:2, 2] = 0.5 * factor - 0.5
        w, h = self.image_size
        size = (max(1, round(w * factor)), max(1, round(h * factor)))
        return self.replace(K=S @ self.K, image_size=size)

    # -- projection -----------------------------------------------------------------------

    @property
    def focal_length(self) -> float:
        """Mean of fx and fy [px]."""
        return 0.5 * float(self.K[0, 0] + self.K[1, 1])

    def to_camera(self, points) -> np.ndarray:
        """Camera-frame coordinates R X + t of (n, 3) world points."""
        X = as_float_array(points, "points", trailing=(3,))
        return X @ self.R.T + self.t

    def project(self, points) -> np.ndarray:
        """Pixel coordinates (n, 2) = (u, v) of (n, 3) world points (in front of the camera)."""
        X = as_float_array(points, "points", trailing=(3,))
        Xc = X @ self.R.T + self.t
        if np.any(Xc[..., 2] <= 0):
            raise ValueError("points must lie in front of the camera (camera z > 0)")
        return np.asarray(_project_camera_points_jit(self.params(), Xc))

    def params(self) -> tuple:
        """The camera as a tuple of arrays (K, R, t, dist) for the traceable functions."""
        return (self.K, self.R, self.t, self.dist)


def _distort(xy: jax.Array, dist) -> jax.Array:
    k1, k2, p1, p2, k3 = (dist[i] for i in range(5))
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return jnp.stack([xd, yd], axis=-1)


def project_camera_points(params, Xc: jax.Array) -> jax.Array:
    """Traceable: pixels of camera-frame points Xc (..., 3), z > 0 assumed."""
    K, _, _, dist = params
    xy = Xc[..., :2] / Xc[..., 2:3]
    xy = _distort(xy, dist)
    u = K[0, 0] * xy[..., 0] + K[0, 1] * xy[..., 1] + K[0, 2]
    v = K[1, 1] * xy[..., 1] + K[1, 2]
    return jnp.stack([u, v], axis=-1)


_project_camera_points_jit = jax.jit(project_camera_points)


def project_world_points(params, X: jax.Array):
    """Traceable: (pixels (..., 2), depth (...)) of world points X (..., 3)."""
    _, R, t, _ = params
    Xc = X @ jnp.asarray(R).T + jnp.asarray(t)
    return project_camera_points(params, Xc), Xc[..., 2]
