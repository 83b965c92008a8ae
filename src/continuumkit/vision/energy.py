"""The segmentation's energy, Eq. (5.5), and its gradient on the two backends that compute it:
the JAX program (`energy_and_grad`, `project_prior`: traceable, differentiated by JAX) and the
compiled CPU kernels of [`raster_native`][continuumkit.vision.raster_native] chained with the
smoothness term (`NativeModel`). `JaxModel` and `NativeModel` offer one interface (project the
corrected prior, the centres' Jacobian, x -> (E, dE/dx) on a band) with the same answers to
rounding; [`segment_robot`][continuumkit.vision.segmentation.segment_robot] takes the native
one where the kernels compiled. Layer: vision.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from continuumkit.vision.camera import PinholeCamera
from continuumkit.vision.prior import ShapePrior, prior_frames
from continuumkit.vision.silhouette import capsule_distance_band, project_tube

__all__ = ["JaxModel", "NativeModel", "energy_and_grad", "project_prior"]


def _energy(c, prior_arrays, radius, cam, basis, gram_L, weights, norms, band, width) -> jax.Array:
    """Eq. (5.5) for the knot values c (2 n_knots,), over the band plus fixed sums."""
    base, twists, ds = prior_arrays
    px, seg, data, sums = band  # see PyramidLevel.band
    n_knots = basis.shape[1]
    C = c.reshape(n_knots, 2)
    frames = prior_frames(base, twists, ds, basis @ C)
    centres, radii, _ = project_tube(cam, frames[:, :3, 3], radius)
    # double precision, as the compiled kernel (raster_native.band_energy) computes it
    d = capsule_distance_band(px.astype(centres.dtype), seg, centres, radii)
    H = jnp.clip(0.5 - d / width, 0.0, 1.0)  # area coverage of each pixel (anti-aliasing)
    fixed, total = sums[:6], sums[6:]
    hw = H * data[:, 0]  # area-weighted coverage of the data pixels
    n_in = fixed[0] + jnp.sum(hw)
    s_in = fixed[1:5] + hw @ data[:, 2:6]  # sum I (3), sum |I|^2
    s1_in, s2_in = s_in[:3], s_in[3]
    n_out = total[0] - n_in
    s1_out = total[1:4] - s1_in
    s2_out = total[4] - s2_in
    e_in = s2_in - jnp.sum(s1_in**2) / jnp.maximum(n_in, 1e-9)
    e_out = s2_out - jnp.sum(s1_out**2) / jnp.maximum(n_out, 1e-9)
    e_bg = fixed[5] + H @ data[:, 1]
    e_smooth = jnp.sum(C * (gram_L @ C))
    data_norm, bg_norm = norms[0], norms[1]
    return (
        weights[0] * e_in * data_norm
        + weights[1] * e_out * data_norm
        + weights[2] * e_smooth
        + weights[3] * e_bg * bg_norm
    )


#: the traceable kernel of the segmentation: Eq. (5.5) and its gradient with respect to the
#: correction's coefficients, on one pyramid level's band (jitted; arrays in and out)
energy_and_grad = jax.jit(jax.value_and_grad(_energy))


@jax.jit
def _centre_jacobian(prior_arrays, basis, C, radius, cam):
    """d centres / d C, (n + 1, 2, 2 n_knots): pixels per unit of every knot value."""

    def centres(x):
        return project_prior(prior_arrays, basis, x.reshape(C.shape), radius, cam)[1]

    return jax.jacfwd(centres)(C.ravel())


@jax.jit
def project_prior(prior_arrays, basis, C, radius, cam):
    """The corrected prior's frames along s, and its projection: centres, pixel radii, depths
    (traceable; ``C`` the (knots, 2) correction coefficients)."""
    frames = prior_frames(*prior_arrays, basis @ C)
    centres, radii, depth = project_tube(cam, frames[:, :3, 3], radius)
    return frames, centres, radii, depth


class JaxModel:
    """The corrected prior's projection and the energy of Eq. (5.5) with its gradient, in JAX
    (`project_prior`, `energy_and_grad`): what a segmentation uses where the
    compiled kernels failed to compile (`NativeModel` computes the same function)."""

    def __init__(self, shape_prior: ShapePrior, knots: int, weights):
        self.knots = knots
        self.basis = jnp.asarray(shape_prior.basis(knots))
        self.gram_L = jnp.asarray(shape_prior.gram(knots) * shape_prior.length)
        self.radius = jnp.asarray(shape_prior.radius)
        self.arrays = shape_prior.jax_arrays()
        self.weights = jnp.asarray(weights.array())

    def project(self, camera: PinholeCamera, coeffs):
        """(positions, centres, pixel radii, depths) of the corrected prior, NumPy."""
        cam = tuple(jnp.asarray(a) for a in camera.params())
        C = jnp.asarray(coeffs)
        frames, centres, radii, depth = project_prior(self.arrays, self.basis, C, self.radius, cam)
        return (
            np.asarray(frames)[:, :3, 3],
            np.asarray(centres),
            np.asarray(radii),
            np.asarray(depth),
        )

    def centre_jacobian(self, camera: PinholeCamera, coeffs) -> np.ndarray:
        """d centres / d coeffs.ravel(), (n + 1, 2, 2 knots)."""
        cam = tuple(jnp.asarray(a) for a in camera.params())
        C = jnp.asarray(coeffs)
        return np.asarray(_centre_jacobian(self.arrays, self.basis, C, self.radius, cam))

    def energy_function(self, camera: PinholeCamera, band_arrays, n_band, norms, width):
        """x -> (E, dE/dx) on one band (NumPy in and out)."""
        cam = tuple(jnp.asarray(a) for a in camera.params())
        # device_put: a plain transfer (jnp.asarray would compile a staging copy per size)
        band_arrays = tuple(jax.device_put(a) for a in band_arrays)
        norms = jnp.asarray(norms)

        def fun(x):
            val, grad = energy_and_grad(
                np.asarray(x, dtype=float),  # numpy in: no eager jnp conversion per call
                self.arrays,
                self.radius,
                cam,
                self.basis,
                self.gram_L,
                self.weights,
                norms,
                band_arrays,
                width,
            )
            return float(val), np.asarray(grad, dtype=float)

        return fun


class NativeModel:
    """`JaxModel`'s functions through the compiled kernels
    ([`prior_projection`][continuumkit.vision.raster_native.prior_projection], forward-mode tangents
    of the centres and radii; [`band_energy`][continuumkit.vision.raster_native.band_energy], the
    band's terms and their gradient with respect to the centres and radii), chained here with the
    smoothness
    term: dE/dc = (dE/d centres) (d centres/dc) + (dE/d radii) (d radii/dc) + 2 g3 G_L C.
    0.25-0.4 ms an evaluation on a 12,000-pixel band where the JAX program takes 1.1-1.9 ms in
    the same benchmark runs, nearly all of it XLA's fixed cost per kernel."""

    def __init__(self, kernels, shape_prior: ShapePrior, knots: int, weights):
        self.kernels = kernels
        self.knots = knots
        self.prior = (
            np.ascontiguousarray(shape_prior.base_pose, dtype=float),
            np.ascontiguousarray(shape_prior.twists, dtype=float),
            np.diff(shape_prior.arclength),
        )
        self.basis = np.ascontiguousarray(shape_prior.basis(knots))
        self.gram_L = shape_prior.gram(knots) * shape_prior.length
        self.radius = np.ascontiguousarray(shape_prior.radius, dtype=float)
        self.weights = weights.array()
        m = self.radius.size
        self.out = (
            np.empty((m, 3)),
            np.empty((m, 2)),
            np.empty(m),
            np.empty(m),
            np.empty((m, 2, 2 * knots)),
            np.empty((m, 2 * knots)),
        )

    def _run(self, camera: PinholeCamera, coeffs):
        K, R, t, dist = (np.ascontiguousarray(a, dtype=float) for a in camera.params())
        C = np.ascontiguousarray(np.reshape(coeffs, (self.knots, 2)), dtype=float)
        self.kernels.prior_projection(
            *self.prior, self.basis, C, K, R, t, dist, self.radius, *self.out
        )
        return C

    def project(self, camera: PinholeCamera, coeffs):
        self._run(camera, coeffs)
        return tuple(a.copy() for a in self.out[:4])

    def centre_jacobian(self, camera: PinholeCamera, coeffs) -> np.ndarray:
        self._run(camera, coeffs)
        return self.out[4].copy()

    def energy_function(self, camera: PinholeCamera, band_arrays, n_band, norms, width):
        px, segment, data, sums = band_arrays
        m, n_t = self.radius.size, 2 * self.knots
        grad_centres, grad_radii = np.empty((m, 2)), np.empty(m)
        distance, window = np.empty(n_band), np.empty(n_band, dtype=np.int64)
        norms = np.asarray(norms, dtype=float)
        w = self.weights
        _, centres, radii, _, d_centres, d_radii = self.out

        def fun(x):
            C = self._run(camera, x)
            val = self.kernels.band_energy(
                px, segment, data, n_band, centres, radii, sums, w, norms, float(width),
                grad_centres, grad_radii, distance, window,
            )  # fmt: skip
            GC = self.gram_L @ C
            val += w[2] * float(np.sum(C * GC))
            grad = grad_centres.ravel() @ d_centres.reshape(-1, n_t) + grad_radii @ d_radii
            return float(val), grad + 2.0 * w[2] * GC.ravel()

        return fun
