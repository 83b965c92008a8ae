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

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit._validation import as_float_array, as_scalar
from continuumkit.vision.camera import PinholeCamera, project_world_points
from continuumkit.vision.raster import KERNELS

__all__ = ["hard_mask", "project_tube", "signed_distance", "soft_mask"]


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
#: project_tube as one program, for callers outside a trace (op by op, its ~40 operations each
#: compiled a program of their own: ~4 s of a scene's first rendering)
project_tube_jit = jax.jit(project_tube)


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


def local_capsule_distance(pixels_t, segment, centres, radii):
    """Traceable: signed distance (P,) to the capsules ``segment - 1 .. segment + 1`` only.

    The band form: every pixel carries a nearby segment (the nearest when the band was built),
    and the window covers the change of nearest segment as the contour moves. ``pixels_t`` is
    (2, P) (structure of arrays: the pixel loop vectorises), ``segment`` (P,) integer. Written
    for reverse-mode autodiff; `capsule_distance_band` is the same function with a
    hand-written gradient, checked against this one in the tests.
    """
    A = jnp.concatenate([centres, radii[:, None]], axis=1)
    n = A.shape[0]
    rows = jnp.arange(n - 1)
    table = jnp.concatenate([A[jnp.clip(rows + o, 0, n - 1)] for o in range(-1, 3)], axis=1)
    E = jnp.take(table.T, segment, axis=1)  # (12, P): the window's end points and radii
    pu, pv = pixels_t[0], pixels_t[1]
    d = [
        _segment_distance(
            pu, pv, E[3 * i], E[3 * i + 1], E[3 * i + 3], E[3 * i + 4], E[3 * i + 2], E[3 * i + 5]
        )
        for i in range(3)
    ]
    return jnp.minimum(jnp.minimum(d[0], d[1]), d[2])


def _segment_partials(pu, pv, au, av, bu, bv, ra, rb):
    """d and its partials (d/da_u, d/da_v, d/db_u, d/db_v, d/dr_a, d/dr_b) for one segment.

    With e = b - a, t = clip((p - a).e / |e|^2, 0, 1), q = a + t e, n = (p - q) / |p - q| and
    d = |p - q| - (r_a + t (r_b - r_a)): d|p - q|/dt = 0 for an interior t (q is the
    projection), so d/da = -(1 - t) n - (r_b - r_a) dt/da and d/db = -t n - (r_b - r_a) dt/db
    with dt/da = ((2t - 1) e - (p - a)) / |e|^2, dt/db = ((p - a) - 2t e) / |e|^2 (zero where
    t is clipped); d/dr_a = -(1 - t), d/dr_b = -t.
    """
    eu, ev = bu - au, bv - av
    apu, apv = pu - au, pv - av
    L2 = jnp.maximum(eu * eu + ev * ev, 1e-12)
    t_raw = (apu * eu + apv * ev) / L2
    t = jnp.clip(t_raw, 0.0, 1.0)
    du, dv = apu - t * eu, apv - t * ev
    dist = jnp.sqrt(du * du + dv * dv + 1e-12)
    d = dist - (ra + t * (rb - ra))
    nu, nv = du / dist, dv / dist
    interior = ((t_raw > 0.0) & (t_raw < 1.0)).astype(d.dtype)
    k = -(rb - ra) * interior / L2
    grads = (
        -(1 - t) * nu + k * ((2 * t - 1) * eu - apu),
        -(1 - t) * nv + k * ((2 * t - 1) * ev - apv),
        -t * nu + k * (apu - 2 * t * eu),
        -t * nv + k * (apv - 2 * t * ev),
        -(1 - t),
        -t,
    )
    return d, grads


@jax.custom_vjp
def capsule_distance_band(pixels_t, segment, centres, radii):
    """Traceable: `local_capsule_distance` (reach 1) with a hand-written gradient.

    Same values; the gradient with respect to ``centres`` and ``radii`` comes from the analytic
    partials of the nearest window segment (`_segment_partials`) scattered onto its two
    end points, instead of reverse-mode through every window segment (which on the CPU is ~20x
    the forward pass). ``pixels_t`` and ``segment`` get no gradient.
    """
    return _band_forward(pixels_t, segment, centres, radii)[0]


def _band_forward(pixels_t, segment, centres, radii):
    n = centres.shape[0]
    pu, pv = pixels_t[0], pixels_t[1]
    best_d, best_g, best_o = None, None, None
    for o in (-1, 0, 1):
        ia = jnp.clip(segment + o, 0, n - 1)
        ib = jnp.clip(segment + o + 1, 0, n - 1)
        ca, cb = centres[ia], centres[ib]
        d, g = _segment_partials(
            pu, pv, ca[:, 0], ca[:, 1], cb[:, 0], cb[:, 1], radii[ia], radii[ib]
        )
        if best_d is None:
            best_d, best_g, best_o = d, g, jnp.full(d.shape, o, dtype=segment.dtype)
        else:
            closer = d < best_d
            best_d = jnp.where(closer, d, best_d)
            best_g = tuple(jnp.where(closer, gi, bi) for gi, bi in zip(g, best_g, strict=True))
            best_o = jnp.where(closer, o, best_o)
    return best_d, (best_g, best_o)


def _band_fwd(pixels_t, segment, centres, radii):
    d, (g, o) = _band_forward(pixels_t, segment, centres, radii)
    return d, (pixels_t, segment, g, o, radii)  # radii: the shape and dtype of the outputs


def _band_bwd(res, cot):
    pixels_t, segment, g, o, radii = res
    n, dtype = radii.shape[0], radii.dtype
    ia = jnp.clip(segment + o, 0, n - 1)
    ib = jnp.clip(segment + o + 1, 0, n - 1)
    d_centres = jnp.zeros((n, 2), dtype)
    d_centres = d_centres.at[ia].add(jnp.stack([cot * g[0], cot * g[1]], axis=1))
    d_centres = d_centres.at[ib].add(jnp.stack([cot * g[2], cot * g[3]], axis=1))
    d_radii = jnp.zeros(n, dtype).at[ia].add(cot * g[4]).at[ib].add(cot * g[5])
    return (jnp.zeros_like(pixels_t), None, d_centres, d_radii)


capsule_distance_band.defvjp(_band_fwd, _band_bwd)


def _box_entries(size, centres, radii, margin: float):
    """(pixel, segment) pairs: every pixel of each segment's bounding box grown by its radius +
    margin + 1, clipped to the image. A pixel within (radius + margin) of a capsule lies in
    that capsule's box, so the minimum over a pixel's entries is its exact distance.

    Returns u, v (pixel coordinates), the entry count of every box (entries are grouped by
    segment, in order, so per-segment values expand with ``np.repeat(values, count)``)."""
    w, h = size
    a, b = centres[:-1], centres[1:]
    grow = np.maximum(radii[:-1], radii[1:]) + margin + 1.0
    lo = np.maximum(np.floor(np.minimum(a, b) - grow[:, None]).astype(np.int64), 0)
    hi = np.minimum(np.ceil(np.maximum(a, b) + grow[:, None]).astype(np.int64), [w - 1, h - 1])
    bw = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    bh = np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    count = bw * bh  # 0 for boxes outside the image
    # k: index of an entry within its box; row k // bw, column k % bw, in float arithmetic
    # (exact for these integers, and a multiply is cheaper than an integer division; the
    # fractional part of (k + 1/2) / bw is >= 1/(2 bw) away from a whole number)
    start = (np.cumsum(count) - count).astype(float)
    k = np.arange(float(count.sum())) - np.repeat(start, count)
    width = np.repeat(bw.astype(float), count)
    row = np.floor((k + 0.5) * np.repeat(1.0 / np.maximum(bw, 1), count))
    u = np.repeat(lo[:, 0].astype(float), count) + (k - row * width)
    v = np.repeat(lo[:, 1].astype(float), count) + row
    return u, v, count


def distance_image(camera: PinholeCamera, centres, radii, margin: float = 8.0, segments=False):
    """(h, w) signed pixel distance to the capsules where it is <= ``margin`` (+inf beyond);
    with ``segments=True`` also the nearest segment of every such pixel (-1 beyond).

    Every box pixel is compared with its box's segment only (a few times the tube's area),
    and each pixel keeps its minimum: in the numba kernel
    [`capsule_distances`][continuumkit.vision.raster_native.capsule_distances] once it is compiled
    (about 0.3 ms at 640 x 480), vectorised NumPy over all (pixel, segment) pairs until then (the
    same
    expressions: the same image to the bit).
    """
    w, h = camera.image_size
    centres = np.ascontiguousarray(centres, dtype=float)
    radii = np.ascontiguousarray(radii, dtype=float)
    kernels = KERNELS.compiled()
    if kernels is not None:
        out, nearest = np.empty(h * w), np.empty(h * w, dtype=np.int64)
        kernels.capsule_distances(w, h, centres, radii, float(margin), out, nearest)
    else:
        out, nearest = distances_numpy((w, h), centres, radii, margin)
    return (out.reshape(h, w), nearest.reshape(h, w)) if segments else out.reshape(h, w)


def distances_numpy(size, centres, radii, margin: float):
    """`distance_image`'s NumPy form: flat (h w,) distances and nearest segments."""
    w, h = size
    u, v, count = _box_entries((w, h), centres, radii, margin)
    # per-segment constants, expanded to the entries (a repeat is cheaper than a gather)
    a, e = centres[:-1], centres[1:] - centres[:-1]
    inv_len2 = 1.0 / np.maximum(np.einsum("ij,ij->i", e, e), 1e-12)
    au, av, eu, ev = (np.repeat(x, count) for x in (a[:, 0], a[:, 1], e[:, 0], e[:, 1]))
    ra = np.repeat(radii[:-1], count)
    dr = np.repeat(radii[1:] - radii[:-1], count)
    pu, pv = u - au, v - av
    t = np.clip((pu * eu + pv * ev) * np.repeat(inv_len2, count), 0.0, 1.0)
    pu -= t * eu
    pv -= t * ev
    d = np.sqrt(pu * pu + pv * pv + 1e-12) - (ra + t * dr)
    pixel = (v * w + u).astype(np.int64)
    out = np.full(h * w, np.inf)
    np.minimum.at(out, pixel, d)
    # beyond the margin a box pixel has seen only its own boxes' segments: not exact, so +inf
    out[pixel[out[pixel] > margin]] = np.inf
    nearest = np.full(h * w, -1, dtype=np.int64)
    best = d == out[pixel]
    nearest[pixel[best]] = np.repeat(np.arange(count.size), count)[best]
    return out, nearest


def signed_distance(camera: PinholeCamera, positions, radius, pixels) -> np.ndarray:
    """Signed distance [px] of pixels (P, 2) = (u, v) to the tube's silhouette (negative inside).

    Args:
        camera: the `PinholeCamera`.
        positions: (n, 3) centerline points in the world frame [m].
        radius: outer radius [m], scalar or (n,).
        pixels: (P, 2) pixel coordinates (u, v).
    """
    p, r = _check(camera, positions, radius)
    px = as_float_array(pixels, "pixels", trailing=(2,), ndim=2)
    centres, radii, _ = project_tube_jit(camera.params(), p, r)
    return np.asarray(_capsule_distance_jit(jnp.asarray(px), centres, radii))


def hard_mask(camera: PinholeCamera, positions, radius) -> np.ndarray:
    """(h, w) boolean silhouette: pixel centres inside the union of capsules.

    Examples:
        >>> import numpy as np, continuumkit as ck
        >>> cam = ck.vision.PinholeCamera.look_at([0.2, 0.0, 0.05], [0.0, 0.0, 0.05])
        >>> line = np.stack([np.zeros(11), np.zeros(11), np.linspace(0, 0.1, 11)], axis=1)
        >>> mask = ck.vision.hard_mask(cam, line, radius=0.001)  # 1 mm at 0.2 m: 4 px radius
        >>> int(mask.sum(axis=1).max())  # pixel centres within 4 px of u = 319.5: 316 .. 323
        8
    """
    p, r = _check(camera, positions, radius)
    centres, radii, _ = (np.asarray(a) for a in project_tube_jit(camera.params(), p, r))
    return distance_image(camera, centres, radii, margin=1.0) <= 0.0


def soft_mask(camera: PinholeCamera, positions, radius, width: float = 1.0) -> np.ndarray:
    """(h, w) soft silhouette sigmoid(-d / width) in [0, 1] (``width`` in pixels, > 0)."""
    width = as_scalar(width, "width", positive=True)
    p, r = _check(camera, positions, radius)
    centres, radii, _ = (np.asarray(a) for a in project_tube_jit(camera.params(), p, r))
    d = distance_image(camera, centres, radii, margin=12.0 * width)
    return np.where(np.isfinite(d), 1.0 / (1.0 + np.exp(np.clip(d / width, -50, 50))), 0.0)
