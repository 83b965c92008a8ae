"""numba kernels of the segmentation's per-pixel work: the capsule distance image, the pixel sets
of the evaluation band, the background-removed image, the image pyramid's block means, the
colour-range background mask; and the energy of Eq. (5.5) on a band with its gradient
(`band_energy`, `prior_projection`).

[`continuumkit.vision.silhouette.distance_image`][continuumkit.vision.silhouette.distance_image],
[`continuumkit.vision.pyramid.PyramidLevel.band`][continuumkit.vision.pyramid.PyramidLevel.band],
[`continuumkit.vision.pyramid.block_means`][continuumkit.vision.pyramid.block_means],
[`continuumkit.vision.pyramid.mask_colours`][continuumkit.vision.pyramid.mask_colours] and
[`ColorRangeBackground.mask`][continuumkit.vision.background.ColorRangeBackground.mask] call them
once they are compiled (`continuumkit.vision.raster.KERNELS`) and their vectorised NumPy forms until
then; both evaluate the same expressions in the same order, so they return the same arrays to the
bit (tested). The energy kernels are the exception: ``segment_robot`` waits for them and uses the
JAX energy only where they fail to compile, and the two agree to rounding, not to the bit
(tested to 1e-10).
"""

from __future__ import annotations

import math

import numpy as np

from continuumkit.native import jit_for

njit = jit_for(__name__)

__all__ = [
    "band_energy",
    "band_pixels",
    "block_means",
    "capsule_distances",
    "hsv_range_mask",
    "mask_colours",
    "prior_projection",
]


@njit
def capsule_distances(w, h, centres, radii, margin, out, nearest):
    """Signed distance of every pixel of the (h, w) image to the chain of capsules (segment
    k from centres[k] to centres[k + 1], radius from radii[k] to radii[k + 1] along it) where
    it is <= margin, +inf beyond; nearest: the segment that gives it (-1 beyond). out and
    nearest are flat (h w,) arrays, overwritten.

    Each segment visits the pixels of its bounding box grown by its larger radius + margin +
    1 (a pixel within radius + margin of a capsule lies in that capsule's box), so the minimum
    over the boxes containing a pixel is its exact distance wherever it is <= margin; on a tie
    the later segment wins (as NumPy's last write does)."""
    out[:] = np.inf
    nearest[:] = -1
    lo_u, lo_v, hi_u, hi_v = w, h, -1, -1  # the union of the boxes
    for k in range(centres.shape[0] - 1):
        ax, ay = centres[k, 0], centres[k, 1]
        bx, by = centres[k + 1, 0], centres[k + 1, 1]
        ex, ey = bx - ax, by - ay
        inv_len2 = 1.0 / max(ex * ex + ey * ey, 1e-12)
        ra, dr = radii[k], radii[k + 1] - radii[k]
        grow = max(radii[k], radii[k + 1]) + margin + 1.0
        u0 = max(math.floor(min(ax, bx) - grow), 0)
        v0 = max(math.floor(min(ay, by) - grow), 0)
        u1 = min(math.ceil(max(ax, bx) + grow), w - 1)
        v1 = min(math.ceil(max(ay, by) + grow), h - 1)
        lo_u, lo_v, hi_u, hi_v = min(lo_u, u0), min(lo_v, v0), max(hi_u, u1), max(hi_v, v1)
        for v in range(v0, v1 + 1):
            for u in range(u0, u1 + 1):
                pu, pv = u - ax, v - ay
                t = min(max((pu * ex + pv * ey) * inv_len2, 0.0), 1.0)
                pu -= t * ex
                pv -= t * ey
                d = np.sqrt(pu * pu + pv * pv + 1e-12) - (ra + t * dr)
                i = v * w + u
                if d <= out[i]:
                    out[i] = d
                    nearest[i] = k
    for v in range(lo_v, hi_v + 1):
        for u in range(lo_u, hi_u + 1):
            i = v * w + u
            if out[i] > margin:
                out[i] = np.inf
                nearest[i] = -1


@njit
def band_pixels(d, half_width, keep, background):
    """The pixel sets of a band (``PyramidLevel.band``), in row-major order: the flat indices
    of the band (|d| <= half_width) and of the fixed interior (d < -half_width, finite, not
    background), and the count of interior background pixels."""
    h, w = d.shape
    band = np.empty(h * w, dtype=np.int64)
    fixed = np.empty(h * w, dtype=np.int64)
    n_band, n_fixed, n_bg = 0, 0, 0
    for v in range(h):
        for u in range(w):
            x = d[v, u]
            if abs(x) <= half_width:
                band[n_band] = v * w + u
                n_band += 1
            elif x < -half_width and np.isfinite(x):
                if keep[v, u]:
                    fixed[n_fixed] = v * w + u
                    n_fixed += 1
                if background[v, u]:
                    n_bg += 1
    return band[:n_band], fixed[:n_fixed], n_bg


@njit
def mask_colours(image, background, squares):
    """I' = I o M in place: the (h, w, 3) image set to zero on the background set; and
    squares[v, u] = |I'(v, u)|^2 summed r, g, b in that order (the NumPy form's column adds)."""
    for v in range(image.shape[0]):
        for u in range(image.shape[1]):
            if background[v, u]:
                image[v, u, 0] = 0.0
                image[v, u, 1] = 0.0
                image[v, u, 2] = 0.0
                squares[v, u] = 0.0
            else:
                r, g, b = image[v, u, 0], image[v, u, 1], image[v, u, 2]
                squares[v, u] = r * r + g * g + b * b


@njit
def block_means(image, background, f, im, bg):
    """Means over f x f blocks of the (h, w, 3) image into im (h // f, w // f, 3), and the
    background share of each block > 1/2 into bg: the sums run over the block's pixels row by
    row from zero and are divided by f^2, the order of the NumPy form's strided adds."""
    n_v, n_u = bg.shape
    area = float(f * f)
    for a in range(n_v):
        for b in range(n_u):
            s0, s1, s2, nb = 0.0, 0.0, 0.0, 0.0
            for i in range(f):
                for j in range(f):
                    v, u = a * f + i, b * f + j
                    s0 += image[v, u, 0]
                    s1 += image[v, u, 1]
                    s2 += image[v, u, 2]
                    if background[v, u]:
                        nb += 1.0
            im[a, b, 0] = s0 / area
            im[a, b, 1] = s1 / area
            im[a, b, 2] = s2 / area
            bg[a, b] = nb / area > 0.5


@njit
def hsv_range_mask(rgb, hue, saturation, value, out):
    """``ColorRangeBackground.mask``: out[v, u] = the pixel's HSV colour lies in the ranges
    (hue in degrees, low > high wrapping through 0), with ``rgb_to_hsv``'s values."""
    h_lo, h_hi = hue
    s_lo, s_hi = saturation
    v_lo, v_hi = value
    for v in range(rgb.shape[0]):
        for u in range(rgb.shape[1]):
            r, g, b = rgb[v, u, 0], rgb[v, u, 1], rgb[v, u, 2]
            mx = max(max(r, g), b)
            delta = mx - min(min(r, g), b)
            safe = delta if delta > 0 else 1.0
            # the remainders of rgb_to_hsv without fmod, exactly: |g - b| <= delta, so x lies
            # in [-1, 1] and x % 6 is x or x + 6; then 60 x lies in [0, 360] and % 360 only
            # maps 360 (rounding) to 0, where y - 360 is exact
            if mx == r:
                x = (g - b) / safe
                if x < 0:
                    x = x + 6.0
            elif mx == g:
                x = (b - r) / safe + 2.0
            else:
                x = (r - g) / safe + 4.0
            x = 60.0 * x if delta > 0 else 0.0
            if x >= 360.0:
                x = x - 360.0
            s = delta / mx if mx > 0 else 0.0
            in_hue = (h_lo <= x <= h_hi) if h_lo <= h_hi else (x >= h_lo or x <= h_hi)
            out[v, u] = in_hue and s_lo <= s <= s_hi and v_lo <= mx <= v_hi


# -- the energy of Eq. (5.5) on a band, and the corrected prior's projection with its tangents --

#: the step of the complex-step derivative of one interval's exponential: df/dx = Im f(x + ih) / h
#: exactly to rounding (no subtraction), for any h far below the inputs' scale
_COMPLEX_STEP = 1e-30
#: below this angle the exponential's coefficients use their series (as the JAX form does)
_SERIES_ANGLE = 0.1


@njit
def _se3_exp(xi, out):
    """out[:3, :4] = the top rows of exp(xi^) for the twist xi = [v, w] (real or complex): the
    expressions of ``geometry.kernels.se3_exp`` (R = I + A W + B W^2, p = (I + B W + C W^2) v,
    the series of A, B, C below `_SERIES_ANGLE`)."""
    v0, v1, v2, w0, w1, w2 = xi[0], xi[1], xi[2], xi[3], xi[4], xi[5]
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    if t2.real < _SERIES_ANGLE * _SERIES_ANGLE:
        A = 1 - t2 / 6 * (1 - t2 / 20 * (1 - t2 / 42 * (1 - t2 / 72)))
        C = (1 - t2 / 20 * (1 - t2 / 42 * (1 - t2 / 72 * (1 - t2 / 110)))) / 6
        sinc_half = 1 - t2 / 24 * (1 - t2 / 80 * (1 - t2 / 168))
    else:
        t = np.sqrt(t2)
        A = np.sin(t) / t
        C = (t - np.sin(t)) / (t * t2)
        sinc_half = np.sin(0.5 * t) / (0.5 * t)
    B = 0.5 * sinc_half * sinc_half
    # W = [w]^, W^2 = w w^T - t^2 I
    W = ((0.0 * w0, -w2, w1), (w2, 0.0 * w0, -w0), (-w1, w0, 0.0 * w0))
    ww = ((w0 * w0, w0 * w1, w0 * w2), (w1 * w0, w1 * w1, w1 * w2), (w2 * w0, w2 * w1, w2 * w2))
    v = (v0, v1, v2)
    for i in range(3):
        p = 0.0 * w0
        for j in range(3):
            W2 = ww[i][j] - (t2 if i == j else 0.0 * t2)
            eye = 1.0 if i == j else 0.0
            out[i, j] = eye + A * W[i][j] + B * W2
            p += (eye + B * W[i][j] + C * W2) * v[j]
        out[i, 3] = p


@njit
def prior_projection(
    base, twists, ds, basis, coefficients, K, Rc, tc, dist, radius,
    positions, centres, radii, depth, d_centres, d_radii,
):  # fmt: skip
    """The corrected prior's projection and its derivatives with respect to the correction.

    Frames g_{k+1} = g_k exp(ds_k [v_k, u_k + (du_k, 0)]^) with du = basis @ coefficients
    (``vision.prior.prior_frames``), their positions projected by the pinhole camera (K, R, t,
    distortion k1 k2 p1 p2 k3; ``vision.camera.project_world_points``): the positions
    (n + 1, 3) [m] into ``positions``, their pixels into centres (n + 1, 2)
    [px], pixel radii f radius / depth (n + 1,) with f = (K_00 + K_11) / 2, and depths
    (n + 1,). Forward mode: d_centres (n + 1, 2, 2 knots) and d_radii (n + 1, 2 knots) along
    every coefficient in ``coefficients.ravel()`` order; the interval's exponential is
    differentiated by a complex step (exact to rounding), the products and the camera by
    hand."""
    n, n_knots = ds.shape[0], basis.shape[1]
    n_t = 2 * n_knots
    g = base.copy()
    dg = np.zeros((n_t, 3, 4))  # tangents of the top rows (the bottom row is constant)
    T = np.empty((3, 4))
    Tc = np.empty((3, 4), dtype=np.complex128)
    D = np.empty((2, 3, 4))  # d exp / d u_x, d exp / d u_y on this interval
    xi = np.empty(6)
    xic = np.empty(6, dtype=np.complex128)
    new = np.empty((3, 4))
    f = 0.5 * (K[0, 0] + K[1, 1])
    k1, k2, p1, p2, k3 = dist[0], dist[1], dist[2], dist[3], dist[4]
    for k in range(n + 1):
        if k > 0:
            i = k - 1
            du0, du1 = 0.0, 0.0
            for a in range(n_knots):
                du0 += basis[i, a] * coefficients[a, 0]
                du1 += basis[i, a] * coefficients[a, 1]
            for c in range(6):
                xi[c] = ds[i] * twists[i, c]
            xi[3] += ds[i] * du0
            xi[4] += ds[i] * du1
            _se3_exp(xi, T)
            for a in range(2):
                for c in range(6):
                    xic[c] = xi[c]
                xic[3 + a] += 1j * (_COMPLEX_STEP * ds[i])
                _se3_exp(xic, Tc)
                for r in range(3):
                    for c in range(4):
                        D[a, r, c] = Tc[r, c].imag / _COMPLEX_STEP
            # d g_{k} = d g_{k-1} T + basis[i, knot] g_{k-1} D_component (g's bottom row is
            # [0 0 0 1], D's and the tangents' are zero)
            for t in range(n_t):
                knot, comp = t // 2, t % 2
                b = basis[i, knot]
                for r in range(3):
                    for c in range(4):
                        s = dg[t, r, 0] * T[0, c] + dg[t, r, 1] * T[1, c] + dg[t, r, 2] * T[2, c]
                        if c == 3:
                            s += dg[t, r, 3]
                        if b != 0.0:
                            s += b * (
                                g[r, 0] * D[comp, 0, c]
                                + g[r, 1] * D[comp, 1, c]
                                + g[r, 2] * D[comp, 2, c]
                            )
                        new[r, c] = s
                for r in range(3):
                    for c in range(4):
                        dg[t, r, c] = new[r, c]
            for r in range(3):
                for c in range(4):
                    new[r, c] = g[r, 0] * T[0, c] + g[r, 1] * T[1, c] + g[r, 2] * T[2, c]
                new[r, 3] += g[r, 3]
            for r in range(3):
                for c in range(4):
                    g[r, c] = new[r, c]
        # the camera: Xc = R X + t, x = Xc / z, distortion, then K
        X0, X1, X2 = g[0, 3], g[1, 3], g[2, 3]
        positions[k, 0], positions[k, 1], positions[k, 2] = X0, X1, X2
        z = Rc[2, 0] * X0 + Rc[2, 1] * X1 + Rc[2, 2] * X2 + tc[2]
        x = (Rc[0, 0] * X0 + Rc[0, 1] * X1 + Rc[0, 2] * X2 + tc[0]) / z
        y = (Rc[1, 0] * X0 + Rc[1, 1] * X1 + Rc[1, 2] * X2 + tc[1]) / z
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        d_radial = k1 + r2 * (2 * k2 + 3 * k3 * r2)  # d radial / d r2
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        xd_x = radial + 2 * x * x * d_radial + 2 * p1 * y + 6 * p2 * x
        xd_y = 2 * x * y * d_radial + 2 * p1 * x + 2 * p2 * y
        yd_x = 2 * x * y * d_radial + 2 * p1 * x + 2 * p2 * y
        yd_y = radial + 2 * y * y * d_radial + 6 * p1 * y + 2 * p2 * x
        centres[k, 0] = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
        centres[k, 1] = K[1, 1] * yd + K[1, 2]
        zc = max(z, 1e-9)
        radii[k] = f * radius[k] / zc
        depth[k] = z
        for t in range(n_t):
            dX0, dX1, dX2 = dg[t, 0, 3], dg[t, 1, 3], dg[t, 2, 3]
            dz = Rc[2, 0] * dX0 + Rc[2, 1] * dX1 + Rc[2, 2] * dX2
            dx = (Rc[0, 0] * dX0 + Rc[0, 1] * dX1 + Rc[0, 2] * dX2 - x * dz) / z
            dy = (Rc[1, 0] * dX0 + Rc[1, 1] * dX1 + Rc[1, 2] * dX2 - y * dz) / z
            dxd = xd_x * dx + xd_y * dy
            dyd = yd_x * dx + yd_y * dy
            d_centres[k, 0, t] = K[0, 0] * dxd + K[0, 1] * dyd
            d_centres[k, 1, t] = K[1, 1] * dyd
            d_radii[k, t] = -radii[k] / zc * dz if z > 1e-9 else 0.0


@njit
def band_energy(
    px, segment, data, n, centres, radii, sums, weights, norms, width,
    grad_centres, grad_radii, distance, window,
):  # fmt: skip
    """The band's part of Eq. (5.5) (every term but the smoothness) and its gradient with
    respect to the centres (m, 2) and pixel radii (m,), into grad_centres and grad_radii.

    The band arrays are ``PyramidLevel.band``'s (pixels (2, P), nearest segment (P,), per-pixel
    data (P, 6), fixed and total sums (11,)), of which the first ``n`` pixels are used (the
    rest is padding). Per pixel: the signed distance to the capsules segment - 1 .. segment + 1
    (the first of equal distances wins, as in ``silhouette.capsule_distance_band``), the
    coverage H = clip(1/2 - d / width, 0, 1), the sums n_in, sum I, sum |I|^2 and the background
    count; then E and dE/dH per pixel, times dH/dd = -1 / width inside the ramp, times the
    analytic partials of the nearest segment (``silhouette._segment_partials``), scattered onto
    its two end points. ``distance`` and ``window`` (P,) are scratch (the pass-1 distances and
    window offsets)."""
    m = centres.shape[0]
    half = 0.5 * width
    # per window segment j = -1 .. m - 1 (row j + 1; its end points clipped to the chain, as the
    # JAX form indexes): start, direction, 1 / |direction|^2, start radius, radius change
    seg_table = np.empty((m + 1, 7))
    for j in range(-1, m):
        ia, ib = min(max(j, 0), m - 1), min(max(j + 1, 0), m - 1)
        eu, ev = centres[ib, 0] - centres[ia, 0], centres[ib, 1] - centres[ia, 1]
        row = seg_table[j + 1]
        row[0], row[1], row[2], row[3] = centres[ia, 0], centres[ia, 1], eu, ev
        row[4] = 1.0 / max(eu * eu + ev * ev, 1e-12)
        row[5], row[6] = radii[ia], radii[ib] - radii[ia]
    n_in, s10, s11, s12, s2, e_bg = sums[0], sums[1], sums[2], sums[3], sums[4], sums[5]
    for p in range(n):
        pu, pv, k = px[0, p], px[1, p], segment[p]
        best, best_o = np.inf, 0
        covered, ramp = False, False
        for o in range(-1, 2):
            j = min(max(k + o, -1), m - 1) + 1
            au, av, eu, ev = seg_table[j, 0], seg_table[j, 1], seg_table[j, 2], seg_table[j, 3]
            apu, apv = pu - au, pv - av
            t = min(max((apu * eu + apv * ev) * seg_table[j, 4], 0.0), 1.0)
            du, dv = apu - t * eu, apv - t * ev
            q = du * du + dv * dv + 1e-12
            rho = seg_table[j, 5] + t * seg_table[j, 6]
            # most band pixels are off the coverage ramp |d| < width / 2 for every segment:
            # decide those on |p - q|^2 (no square root): d <= -width / 2 (covered, H = 1) or
            # d >= width / 2 (H = 0 for this segment)
            if rho >= half and q <= (rho - half) * (rho - half):
                covered = True
                break
            if q >= (rho + half) * (rho + half):
                continue
            d = math.sqrt(q) - rho
            ramp = True
            if d < best:
                best, best_o = d, o
        if covered:  # H = 1, no gradient
            best = -width
        elif not ramp:  # H = 0, no gradient
            best = width
        distance[p], window[p] = best, best_o
        H = min(max(0.5 - best / width, 0.0), 1.0)
        hw = H * data[p, 0]
        n_in += hw
        s10 += hw * data[p, 2]
        s11 += hw * data[p, 3]
        s12 += hw * data[p, 4]
        s2 += hw * data[p, 5]
        e_bg += H * data[p, 1]
    n_out = sums[6] - n_in
    o0, o1, o2, so2 = sums[7] - s10, sums[8] - s11, sums[9] - s12, sums[10] - s2
    ni, no = max(n_in, 1e-9), max(n_out, 1e-9)
    q_in = s10 * s10 + s11 * s11 + s12 * s12
    q_out = o0 * o0 + o1 * o1 + o2 * o2
    g_in, g_out, g_bg = weights[0] * norms[0], weights[1] * norms[0], weights[3] * norms[1]
    energy = g_in * (s2 - q_in / ni) + g_out * (so2 - q_out / no) + g_bg * e_bg
    # dE / d(n_in, sum I_in, sum |I|^2_in); n_out etc. are the totals minus these
    a_n = (g_in * q_in / (ni * ni) if n_in > 1e-9 else 0.0) - (
        g_out * q_out / (no * no) if n_out > 1e-9 else 0.0
    )
    a0 = -2.0 * g_in * s10 / ni + 2.0 * g_out * o0 / no
    a1 = -2.0 * g_in * s11 / ni + 2.0 * g_out * o1 / no
    a2 = -2.0 * g_in * s12 / ni + 2.0 * g_out * o2 / no
    a_s2 = g_in - g_out
    grad_centres[:, :] = 0.0
    grad_radii[:] = 0.0
    for p in range(n):
        ramp = 0.5 - distance[p] / width
        if ramp <= 0.0 or ramp >= 1.0:  # H clipped: no gradient
            continue
        dE_dH = (
            data[p, 0]
            * (a_n + a0 * data[p, 2] + a1 * data[p, 3] + a2 * data[p, 4] + a_s2 * data[p, 5])
            + g_bg * data[p, 1]
        )
        cot = -dE_dH / width
        k = segment[p] + window[p]
        ia, ib = min(max(k, 0), m - 1), min(max(k + 1, 0), m - 1)
        au, av = centres[ia, 0], centres[ia, 1]
        eu, ev = centres[ib, 0] - au, centres[ib, 1] - av
        apu, apv = px[0, p] - au, px[1, p] - av
        L2 = max(eu * eu + ev * ev, 1e-12)
        t_raw = (apu * eu + apv * ev) / L2
        t = min(max(t_raw, 0.0), 1.0)
        du, dv = apu - t * eu, apv - t * ev
        dist = math.sqrt(du * du + dv * dv + 1e-12)
        nu, nv = du / dist, dv / dist
        kk = -(radii[ib] - radii[ia]) / L2 if 0.0 < t_raw < 1.0 else 0.0
        grad_centres[ia, 0] += cot * (-(1 - t) * nu + kk * ((2 * t - 1) * eu - apu))
        grad_centres[ia, 1] += cot * (-(1 - t) * nv + kk * ((2 * t - 1) * ev - apv))
        grad_centres[ib, 0] += cot * (-t * nu + kk * (apu - 2 * t * eu))
        grad_centres[ib, 1] += cot * (-t * nv + kk * (apv - 2 * t * ev))
        grad_radii[ia] -= cot * (1 - t)
        grad_radii[ib] -= cot * t
    return energy
