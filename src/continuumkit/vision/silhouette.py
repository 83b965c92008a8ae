"""The silhouette of a tube in an image: a union of capsules along its projected centerline.

The centerline points p_k project to pixels c_k with depth z_k; the tube of outer radius r_k
appears there with the pixel radius rho_k = f r_k / z_k (f the focal length in pixels). Between
c_k and c_{k+1} the silhouette is the capsule of linearly varying radius, and a pixel x has the
signed distance

    d(x) = min_k ( |x - c_k - t_k (c_{k+1} - c_k)| - rho_k - t_k (rho_{k+1} - rho_k) ),
    t_k = clip((x - c_k) . (c_{k+1} - c_k) / |c_{k+1} - c_k|^2, 0, 1),

negative inside. The hard mask is d <= 0 (pixel centres, the evaluation mask); the soft mask is
sigmoid(-d / width) with a width of about one pixel, smooth in the centerline and therefore in the
curvature correction (the optimisation mask of Eq. 5.5). Perspective foreshortening of the tube
cross-section is neglected (a cylinder seen at an angle is drawn with its perpendicular radius).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from continuumkit._validation import as_float_array, as_scalar
from continuumkit.vision.camera import PinholeCamera, project_world_points

__all__ = ["hard_mask", "project_tube", "signed_distance", "soft_mask"]

_CHUNK = 8192  # pixels per distance evaluation (bounds the (pixels, segments) temporaries)


def project_tube(params, positions: jax.Array, radius: jax.Array):
    """Traceable: (centres (n, 2) [px], pixel radii (n,), depths (n,)) of a tube's centerline."""
    K = params[0]
    centres, depth = project_world_points(params, positions)
    f = 0.5 * (K[0, 0] + K[1, 1])
    return centres, f * radius / jnp.maximum(depth, 1e-9), depth


def capsule_distance(pixels: jax.Array, centres: jax.Array, radii: jax.Array) -> jax.Array:
    """Traceable: signed distance (P,) of pixels (P, 2) to the union of capsules (< 0 inside)."""
    a, b = centres[:-1], centres[1:]
    ab = b - a
    ab2 = jnp.sum(ab * ab, axis=-1)
    ap = pixels[:, None, :] - a[None, :, :]
    t = jnp.clip(jnp.sum(ap * ab[None], axis=-1) / jnp.maximum(ab2, 1e-12)[None], 0.0, 1.0)
    diff = ap - t[..., None] * ab[None]
    # a tiny floor keeps the gradient of |.| finite on the centerline itself
    dist = jnp.sqrt(jnp.sum(diff * diff, axis=-1) + 1e-12)
    rho = radii[:-1][None] + t * (radii[1:] - radii[:-1])[None]
    return jnp.min(dist - rho, axis=1)


_capsule_distance_jit = jax.jit(capsule_distance)


def _check(camera, positions, radius):
    if not isinstance(camera, PinholeCamera):
        raise TypeError(f"camera must be a PinholeCamera, got {type(camera).__name__}")
    p = as_float_array(positions, "positions", trailing=(3,), ndim=2)
    if p.shape[0] < 2:
        raise ValueError("positions must have at least two centerline points")
    r = as_float_array(radius, "radius")
    r = np.full(p.shape[0], float(r)) if r.ndim == 0 else r
    if r.shape != (p.shape[0],) or np.any(r < 0):
        raise ValueError(f"radius must be a scalar or ({p.shape[0]},), >= 0")
    if np.any(camera.to_camera(p)[:, 2] <= 0):
        raise ValueError("the tube must lie in front of the camera (camera z > 0)")
    return p, r


def _segment_distance(pu, pv, au, av, bu, bv, ra, rb):
    abu, abv = bu - au, bv - av
    apu, apv = pu - au, pv - av
    t = jnp.clip((apu * abu + apv * abv) / jnp.maximum(abu * abu + abv * abv, 1e-12), 0.0, 1.0)
    du, dv = apu - t * abu, apv - t * abv
    return jnp.sqrt(du * du + dv * dv + 1e-12) - (ra + t * (rb - ra))


def local_capsule_distance(pixels_t, segment, centres, radii, reach: int = 1):
    """Traceable: signed distance (P,) to the capsules ``segment - reach .. segment + reach`` only.

    The fast form: every pixel carries a nearby segment (the nearest when the band was built, or
    the one whose neighbourhood it was found in), and the window covers the change of nearest
    segment as the contour moves. ``pixels_t`` is (2, P) (structure of arrays: the pixel loop
    vectorises), ``segment`` (P,) integer. Returns the distance, and the nearest segment when
    ``reach`` > 1 (a static int).
    """
    A = jnp.concatenate([centres, radii[:, None]], axis=1)
    n = A.shape[0]
    rows = jnp.arange(n - 1)
    offsets = range(-reach, reach + 2)
    table = jnp.concatenate([A[jnp.clip(rows + o, 0, n - 1)] for o in offsets], axis=1)
    E = jnp.take(table.T, segment, axis=1)  # (3 (2 reach + 2), P): the window's endpoints
    pu, pv = pixels_t[0], pixels_t[1]
    d = jnp.stack(
        [
            _segment_distance(
                pu,
                pv,
                E[3 * i],
                E[3 * i + 1],
                E[3 * i + 3],
                E[3 * i + 4],
                E[3 * i + 2],
                E[3 * i + 5],
            )
            for i in range(2 * reach + 1)
        ]
    )
    if reach == 1:
        return jnp.minimum(jnp.minimum(d[0], d[1]), d[2])
    nearest = jnp.clip(segment + jnp.argmin(d, axis=0) - reach, 0, n - 2)
    return jnp.min(d, axis=0), nearest


@functools.partial(jax.jit, static_argnames="reach")
def _local_distance_jit(pixels_t, segment, centres, radii, reach):
    return local_capsule_distance(pixels_t, segment, centres, radii, reach)


def _candidates(size, centres, radii, margin: float):
    """Pixels within (radius + margin) of the projected centerline (a superset): (v, u, segment)
    where ``segment`` is the segment of a centerline sample near the pixel."""
    w, h = size
    seg_len = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    # samples <= 2 px apart; none on zero-length segments (padding at the tip), whose window
    # would not reach the real segments around them
    n_sub = np.where(seg_len > 1e-9, np.maximum(np.ceil(seg_len / 2.0), 1), 0).astype(int)
    ids = np.repeat(np.arange(len(seg_len)), n_sub)
    first = np.concatenate([[0], np.cumsum(n_sub)[:-1]])
    s = (np.arange(ids.size) - first[ids] + 1) / n_sub[ids]  # (0, 1] along each segment
    pts = centres[ids] + s[:, None] * (centres[ids + 1] - centres[ids])
    pts, ids = np.concatenate([centres[:1], pts]), np.concatenate([[0], ids])
    mask = np.zeros((h, w), bool)
    # union of the segments' bounding boxes grown by radius + margin (a superset, one slice each)
    grow = np.maximum(radii[:-1], radii[1:]) + margin + 1.0
    lo = np.floor(np.minimum(centres[:-1], centres[1:]) - grow[:, None]).astype(int)
    hi = np.ceil(np.maximum(centres[:-1], centres[1:]) + grow[:, None]).astype(int)
    for (u0, v0), (u1, v1) in zip(np.maximum(lo, 0), hi, strict=True):
        if u0 < w and v0 < h and u1 >= 0 and v1 >= 0:
            mask[v0 : v1 + 1, u0 : u1 + 1] = True
    v, u = np.nonzero(mask)
    # the segment of the nearest sample: the nearest segment is at most one away from it
    _, nearest = cKDTree(pts).query(np.stack([u, v], axis=1))
    return v, u, ids[nearest]


def distance_image(camera: PinholeCamera, centres, radii, margin: float = 8.0, segments=False):
    """(h, w) signed pixel distance to the capsules, evaluated within radius + ``margin`` of the
    centerline (+inf beyond); with ``segments=True`` also the nearest segment (-1 beyond).

    Each candidate pixel is compared with the five segments around its nearest centerline
    sample (samples are at most 2 px apart)."""
    w, h = camera.image_size
    out, seg_img = np.full((h, w), np.inf), np.full((h, w), -1, dtype=np.int64)
    v, u, k0 = _candidates((w, h), centres, radii, margin)
    c, r = jnp.asarray(centres), jnp.asarray(radii)
    d, k = np.empty(u.size), np.empty(u.size, dtype=np.int64)
    for i in range(0, u.size, _CHUNK):
        n = min(_CHUNK, u.size - i)
        pad = np.zeros((2, _CHUNK))  # fixed chunk size: one compilation per segment count
        pad[0, :n], pad[1, :n] = u[i : i + n], v[i : i + n]
        seg = np.zeros(_CHUNK, dtype=np.int64)
        seg[:n] = k0[i : i + n]
        di, ki = _local_distance_jit(jnp.asarray(pad), jnp.asarray(seg), c, r, 2)
        d[i : i + n], k[i : i + n] = np.asarray(di)[:n], np.asarray(ki)[:n]
    out[v, u], seg_img[v, u] = d, k
    return (out, seg_img) if segments else out


def signed_distance(camera: PinholeCamera, positions, radius, pixels) -> np.ndarray:
    """Signed distance [px] of pixels (P, 2) = (u, v) to the tube's silhouette (negative inside).

    Args:
        camera: the :class:`PinholeCamera`.
        positions: (n, 3) centerline points in the world frame [m].
        radius: outer radius [m], scalar or (n,).
        pixels: (P, 2) pixel coordinates (u, v).
    """
    p, r = _check(camera, positions, radius)
    px = as_float_array(pixels, "pixels", trailing=(2,), ndim=2)
    centres, radii, _ = project_tube(camera.params(), jnp.asarray(p), jnp.asarray(r))
    return np.asarray(_capsule_distance_jit(jnp.asarray(px), centres, radii))


def hard_mask(camera: PinholeCamera, positions, radius) -> np.ndarray:
    """(h, w) boolean silhouette: pixel centres inside the union of capsules.

    Example:
        >>> import numpy as np, continuumkit as ck
        >>> cam = ck.vision.PinholeCamera.look_at([0.2, 0.0, 0.05], [0.0, 0.0, 0.05])
        >>> line = np.stack([np.zeros(11), np.zeros(11), np.linspace(0, 0.1, 11)], axis=1)
        >>> mask = ck.vision.hard_mask(cam, line, radius=0.001)  # 1 mm at 0.2 m: 4 px radius
        >>> int(mask.sum(axis=1).max())  # pixel centres within 4 px of u = 319.5: 316 .. 323
        8
    """
    p, r = _check(camera, positions, radius)
    centres, radii, _ = (np.asarray(a) for a in project_tube(camera.params(), p, r))
    return distance_image(camera, centres, radii, margin=1.0) <= 0.0


def soft_mask(camera: PinholeCamera, positions, radius, width: float = 1.0) -> np.ndarray:
    """(h, w) soft silhouette sigmoid(-d / width) in [0, 1] (``width`` in pixels, > 0)."""
    width = as_scalar(width, "width", positive=True)
    p, r = _check(camera, positions, radius)
    centres, radii, _ = (np.asarray(a) for a in project_tube(camera.params(), p, r))
    d = distance_image(camera, centres, radii, margin=12.0 * width)
    return np.where(np.isfinite(d), 1.0 / (1.0 + np.exp(np.clip(d / width, -50, 50))), 0.0)
