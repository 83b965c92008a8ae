"""Background subtraction: the set B of pixels that surely are not robot, and I' = I o M(I).

Chapter 5 first removes what cannot be robot with a colour mask M(I, theta) and keeps
I' = I o M (Hadamard product, M = 1 - B). Two models of B are given:

- `ColorRangeBackground`: a pixel is background when its HSV colour lies in a range
  (hue in degrees, wrapping at 360: ``hue=(330, 30)`` is red; saturation and value in [0, 1]);
  the default range is saturated red-pink tissue.
- `GaussianMixtureBackground`: a Gaussian mixture in RGB fitted to background-only
  pixels; a pixel is background when its log-likelihood is above the ``quantile`` of the training
  pixels' log-likelihoods (it looks like the training background).

On tissue whose colour is close to the robot's, neither removes much: that is the published
finding (background-subtraction IoU ~0.016) the kinematic prior then makes up for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from continuumkit._validation import as_int, as_scalar
from continuumkit.vision.image import as_image, as_mask
from continuumkit.vision.raster import KERNELS

__all__ = ["ColorRangeBackground", "GaussianMixtureBackground", "apply_background", "rgb_to_hsv"]


def rgb_to_hsv(image) -> np.ndarray:
    """(h, w, 3) HSV of an RGB image: hue in degrees [0, 360), saturation and value in [0, 1]."""
    rgb = as_image(image)
    mx, mn = rgb.max(axis=2), rgb.min(axis=2)
    delta = mx - mn
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    safe = np.where(delta > 0, delta, 1.0)
    hue = np.where(
        mx == r,
        ((g - b) / safe) % 6.0,
        np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0),
    )
    hue = np.where(delta > 0, 60.0 * hue, 0.0) % 360.0
    sat = np.where(mx > 0, delta / np.where(mx > 0, mx, 1.0), 0.0)
    return np.stack([hue, sat, mx], axis=2)


def _range(value, name, low, high):
    if len(value) != 2:
        raise ValueError(f"{name} must be a (low, high) pair, got {value!r}")
    a, b = (as_scalar(v, f"{name}[{i}]") for i, v in enumerate(value))
    if not (low <= a <= high and low <= b <= high):
        raise ValueError(f"{name} must lie in [{low}, {high}], got {value!r}")
    return a, b


@dataclass(frozen=True)
class ColorRangeBackground:
    """Background = pixels whose HSV colour lies in the given ranges (all three at once).

    Args:
        hue: (low, high) in degrees; low > high wraps through 0 (red).
        saturation: (low, high) in [0, 1].
        value: (low, high) in [0, 1].
    """

    hue: tuple[float, float] = (330.0, 25.0)
    saturation: tuple[float, float] = (0.45, 1.0)
    value: tuple[float, float] = (0.15, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "hue", _range(self.hue, "hue", 0.0, 360.0))
        object.__setattr__(self, "saturation", _range(self.saturation, "saturation", 0.0, 1.0))
        object.__setattr__(self, "value", _range(self.value, "value", 0.0, 1.0))

    def mask(self, image) -> np.ndarray:
        """(h, w) boolean background set B of an RGB image (a numba kernel once compiled, ~4 ms
        at 640 x 480 against ~40 ms in NumPy; the same expressions, the same mask)."""
        kernels = KERNELS.compiled()
        if kernels is not None:
            rgb = as_image(image)
            out = np.empty(rgb.shape[:2], dtype=bool)
            kernels.hsv_range_mask(rgb, self.hue, self.saturation, self.value, out)
            return out
        hsv = rgb_to_hsv(image)
        h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        lo, hi = self.hue
        in_hue = (h >= lo) & (h <= hi) if lo <= hi else (h >= lo) | (h <= hi)
        in_s = (s >= self.saturation[0]) & (s <= self.saturation[1])
        in_v = (v >= self.value[0]) & (v <= self.value[1])
        return in_hue & in_s & in_v


class GaussianMixtureBackground:
    """A Gaussian mixture of background colours, fitted to background-only images.

    Args:
        n_components: mixture components (RGB, full covariances).
        quantile: pixels at least as likely as this quantile of the training pixels are background.
        max_pixels: training pixels kept (a random subset, ``seed``).
        seed: randomness of the subset and of the mixture's initialisation.
    """

    def __init__(
        self, n_components: int = 5, quantile: float = 0.05, max_pixels: int = 20000, seed=0
    ):
        self.n_components = as_int(n_components, "n_components", minimum=1)
        self.quantile = as_scalar(quantile, "quantile")
        if not 0.0 <= self.quantile < 1.0:
            raise ValueError(f"quantile must lie in [0, 1), got {self.quantile}")
        self.max_pixels = as_int(max_pixels, "max_pixels", minimum=10)
        self.seed = seed

    def fit(self, images, masks=None) -> GaussianMixtureBackground:
        """Fit to background pixels of ``images`` (a list; ``masks`` selects pixels if given)."""
        from sklearn.mixture import GaussianMixture

        if isinstance(images, np.ndarray) and images.ndim == 3:
            images = [images]
        pixels = []
        for i, im in enumerate(images):
            rgb = as_image(im, f"images[{i}]")
            sel = (
                np.ones(rgb.shape[:2], bool)
                if masks is None
                else as_mask(masks[i], f"masks[{i}]", rgb.shape[:2])
            )
            pixels.append(rgb[sel])
        X = np.concatenate(pixels, axis=0)
        if X.shape[0] < 10 * self.n_components:
            raise ValueError(
                f"too few background pixels ({X.shape[0]}) for {self.n_components} components"
            )
        rng = np.random.default_rng(self.seed)
        if X.shape[0] > self.max_pixels:
            X = X[rng.choice(X.shape[0], self.max_pixels, replace=False)]
        seed = int(rng.integers(2**31 - 1))
        self.mixture_ = GaussianMixture(
            self.n_components, covariance_type="full", random_state=seed
        ).fit(X)
        self.threshold_ = float(np.quantile(self.mixture_.score_samples(X), self.quantile))
        return self

    def mask(self, image) -> np.ndarray:
        """(h, w) boolean background set B: pixels the fitted mixture finds likely."""
        if not hasattr(self, "mixture_"):
            raise RuntimeError("GaussianMixtureBackground is not fitted; call fit(images) first")
        rgb = as_image(image)
        ll = self.mixture_.score_samples(rgb.reshape(-1, 3)).reshape(rgb.shape[:2])
        return ll >= self.threshold_


def apply_background(image, background) -> np.ndarray:
    """I' = I o M with M = 1 - B: the image (float, [0, 1]) with background pixels set to zero."""
    rgb = as_image(image)
    B = as_mask(background, "background", rgb.shape[:2])
    return rgb * (~B)[..., None]
