r"""Permanent-magnet tip localization from a grid of 3-axis magnetometers (dissertation ch. 2).

A magnet at the robot tip, magnetised along the tip tangent, is a point dipole of moment
$m = \lvert m \rvert u$. At a sensor at $r$ from the magnet, with $\hat r = r / \lVert r \rVert$,
it produces

$$
B = \frac{\mu_0}{4 \pi} \, \frac{3 (m \cdot \hat r) \hat r - m}{\lVert r \rVert^3}.
$$

The localizer fits the 5-DoF pose (position and unit axis u; roll about u is unobservable) to
the readings of all sensors with Levenberg-Marquardt (``scipy.optimize.least_squares``, Jacobian
by forward-mode autodiff), warm-started from the last pose or, without one, from a coarse grid
search over the workspace. Optionally a uniform background field (e.g. the Earth's) is estimated
with the pose.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

from continuumkit._validation import as_float_array, as_int, as_scalar

__all__ = [
    "MU0",
    "MagnetLocalizer",
    "MagnetPose",
    "dipole_field",
    "ring_magnet_moment",
    "sensor_array",
    "simulate_readings",
]

MU0 = 4e-7 * np.pi  # vacuum permeability [T m / A] (the pre-2019 exact value; 1e-10 relative)


def _dipole_field(position, moment, sensors):
    r = sensors - position[..., None, :]
    d = jnp.linalg.norm(r, axis=-1, keepdims=True)
    rhat = r / d
    m = moment[..., None, :]
    return (MU0 / (4 * np.pi)) * (3.0 * jnp.sum(m * rhat, -1, keepdims=True) * rhat - m) / d**3


_dipole_field_jit = jax.jit(_dipole_field)


def dipole_field(magnet_position, magnet_moment, sensor_positions) -> np.ndarray:
    """Field [T] of a point dipole at the sensors, (..., n, 3).

    Args:
        magnet_position: (..., 3) [m].
        magnet_moment: (..., 3) moment vector [A m^2].
        sensor_positions: (n, 3) [m]; none may coincide with the magnet.
    """
    p = as_float_array(magnet_position, "magnet_position", trailing=(3,))
    m = as_float_array(magnet_moment, "magnet_moment", trailing=(3,))
    s = as_float_array(sensor_positions, "sensor_positions", trailing=(3,), ndim=2)
    if np.any(np.linalg.norm(s - p[..., None, :], axis=-1) == 0):
        raise ValueError("sensor_positions must not coincide with magnet_position")
    p, m = np.broadcast_arrays(p, m)
    return np.asarray(_dipole_field_jit(p, m, s))


def ring_magnet_moment(
    outer_diameter=12.7e-3, inner_diameter=6.4e-3, height=9.5e-3, remanence=1.45
) -> float:
    """|m| = Br V / mu0 of an axially magnetised ring [A m^2] (default: the N52 ring, ~1.04)."""
    od = as_scalar(outer_diameter, "outer_diameter", positive=True)
    idia = as_scalar(inner_diameter, "inner_diameter", nonnegative=True)
    h = as_scalar(height, "height", positive=True)
    br = as_scalar(remanence, "remanence", positive=True)
    if idia >= od:
        raise ValueError("inner_diameter must be smaller than outer_diameter")
    volume = np.pi / 4.0 * (od**2 - idia**2) * h
    return br * volume / MU0


def sensor_array(shape=(4, 2), spacing=(0.1, 0.1), standoff=0.08, start=0.05) -> np.ndarray:
    """A grid of sensors in the plane y = -standoff, below a workspace that grows along +z.

    Rows run along the growth direction z (from ``start``), columns across x (centred).
    Default: 4 x 2 sensors 0.1 m apart, z = 0.05 ... 0.35 m, x = -0.05, 0.05 m, y = -0.08 m,
    covering a body of up to ~0.4 m (the published robot deploys 0.31-0.42 m).

    Returns:
        (rows * cols, 3) sensor positions [m].
    """
    rows, cols = (as_int(v, "shape", minimum=1) for v in shape)
    dz, dx = (as_scalar(v, "spacing", positive=True) for v in spacing)
    standoff = as_scalar(standoff, "standoff")
    start = as_scalar(start, "start")
    z = start + dz * np.arange(rows)
    x = dx * (np.arange(cols) - (cols - 1) / 2.0)
    Z, X = np.meshgrid(z, x, indexing="ij")
    return np.stack([X.ravel(), np.full(X.size, -standoff), Z.ravel()], axis=1)


def simulate_readings(
    position,
    direction,
    moment_magnitude,
    sensor_positions,
    noise=30e-9,
    background=None,
    rng=None,
) -> np.ndarray:
    """Sensor readings (n, 3) [T]: dipole field + background + Gaussian noise per axis."""
    u = as_float_array(direction, "direction", trailing=(3,))
    if np.any(np.linalg.norm(u, axis=-1) == 0):
        raise ValueError("direction must be non-zero")
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    mag = as_scalar(moment_magnitude, "moment_magnitude", positive=True)
    B = dipole_field(position, mag * u, sensor_positions)
    if background is not None:
        B = B + as_float_array(background, "background", trailing=(3,))
    sigma = as_scalar(noise, "noise", nonnegative=True)
    if sigma > 0:
        B = B + np.random.default_rng(rng).normal(scale=sigma, size=B.shape)
    return B


@dataclass(frozen=True)
class MagnetPose:
    """A localizer solution.

    Attributes:
        position: (3,) [m].
        direction: (3,) unit magnet axis (the tip tangent).
        background: (3,) estimated uniform field [T] (zeros when not estimated).
        residual: RMS of the field residual [T].
        covariance: (5, 5) covariance of (position [m], two small rotations of the axis
            [rad]) from the Gauss-Newton approximation with the residual variance.
        converged: the fit verdict passed (see ``verdict``): the answer is consistent with
            the readings, not merely where the optimiser stopped.
        n_evaluations: model evaluations (all starts).
        verdict: ``"ok"`` or why not: ``"solver did not converge"``, ``"residual too large for
            the noise"`` (chi-square test), ``"outside the workspace"``, ``"covariance not
            finite"``.
        chi2: sum of squared residuals in units of each reading's standard deviation.
        p_value: the chi-square probability of a residual at least this large if the model
            holds.
        n_starts: how many starts a cold solve tried.
        n_agree: how many of them
            reached the returned minimum with a passing verdict (a cold solve stops at 2;
            1 means no second start confirmed it, 0 that none passed).
    """

    position: np.ndarray
    direction: np.ndarray
    background: np.ndarray
    residual: float
    covariance: np.ndarray
    converged: bool
    n_evaluations: int
    verdict: str = "ok"
    chi2: float = float("nan")
    p_value: float = float("nan")
    n_starts: int = 1
    n_agree: int = 1


def _axis(ab, frame):
    """Unit axis u = normalise(u0 + a e1 + b e2) in the tangent plane of a reference axis u0.

    Re-centring the chart on the guess at every solve keeps it regular for every direction
    (spherical angles are singular at the poles, e.g. along the growth axis).
    """
    v = frame[0] + ab[..., 0:1] * frame[1] + ab[..., 1:2] * frame[2]
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def _frame(u0) -> np.ndarray:
    """Rows u0, e1, e2: an orthonormal frame with the unit axis u0 first."""
    u0 = np.asarray(u0, dtype=float)
    u0 = u0 / np.linalg.norm(u0)
    helper = np.eye(3)[int(np.argmin(np.abs(u0)))]
    e1 = np.cross(u0, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([u0, e1, np.cross(u0, e1)])


class MagnetLocalizer:
    """5-DoF dipole localization by Levenberg-Marquardt, with a verdict on every answer.

    Args:
        sensor_positions: (n, 3) sensor positions [m], n >= 2 (>= 3 with a background field).
        moment_magnitude: |m| of the magnet [A m^2], e.g. `ring_magnet_moment`.
        estimate_background: also fit a uniform background field (3 more unknowns). On by
            default: the Earth's ~50 uT is always there, and ignoring it costs centimetres.
        workspace: ((xmin, ymin, zmin), (xmax, ymax, zmax)) [m] searched when no initial guess
            is given, and where an answer must lie to pass the verdict; default: the box above
            the default sensor array.
        calibration: a
            [`MagnetometerCalibration`][continuumkit.localization.MagnetometerCalibration] of
            the array: raw readings are corrected (gains, offsets) and the Earth field removed
            before the fit. None: readings are taken as the field itself.
        noise: standard deviation of each reading component [T] (the sensors' noise).
        model_error: relative error of the field model per reading (the dipole assumption, gain
            errors): reading i has variance noise^2 + (model_error |B_i|)^2 in the chi-square.
            The default covers the dipole assumption for the default ring magnet down to 4 cm
            from a sensor (at most 2.0 % there, against a finite-size model).
        n_starts: at most this many grid candidates a cold solve starts Levenberg-Marquardt
            from (best first, no two within one grid step); it stops once two starts agree on
            the passing minimum of lowest chi-square, and returns that minimum.
        significance: the chi-square test rejects a fit whose p-value is below this.

    Guarantees: ``converged`` is True only if least squares converged, the chi-square test
    passes for the stated noise and model error, the position is inside the workspace, and the
    covariance is finite and positive definite. A cold solve returns the passing minimum of
    lowest chi-square among its starts, confirmed by a second start where one reaches it: a
    wrong local minimum can pass the chi-square test (the model error is generous), so one
    passing start is not enough. Cold solves over the default workspace, with the magnet at
    least 4 cm above the default array and 30 nT noise, found the right minimum in 10,000 of
    10,000 random poses, also with the readings perturbed by 1e-13 relative (which the
    single-start rule got wrong on some CPUs; ``tests/localization``); readings of noise alone
    fail. A correct fit fails the chi-square test with probability ``significance`` (by
    design).
    """

    def __init__(
        self,
        sensor_positions,
        moment_magnitude,
        estimate_background: bool = True,
        workspace=((-0.1, -0.04, 0.0), (0.1, 0.1, 0.4)),
        calibration=None,
        noise: float = 30e-9,
        model_error: float = 0.025,
        n_starts: int = 8,
        significance: float = 1e-3,
    ):
        self.sensor_positions = as_float_array(
            sensor_positions, "sensor_positions", trailing=(3,), ndim=2
        )
        n = self.sensor_positions.shape[0]
        if 3 * n < (8 if estimate_background else 5):
            raise ValueError("sensor_positions: too few sensors for the unknowns")
        self.moment_magnitude = as_scalar(moment_magnitude, "moment_magnitude", positive=True)
        self.estimate_background = bool(estimate_background)
        ws = as_float_array(workspace, "workspace")
        if ws.shape != (2, 3) or np.any(ws[1] <= ws[0]):
            raise ValueError("workspace must be ((xmin, ymin, zmin), (xmax, ymax, zmax))")
        self.workspace = ws
        if calibration is not None:
            from continuumkit.localization.calibration import MagnetometerCalibration

            if not isinstance(calibration, MagnetometerCalibration):
                raise TypeError("calibration must be a MagnetometerCalibration or None")
            if calibration.n_sensors != n:
                raise ValueError(
                    f"calibration is for {calibration.n_sensors} sensors, the array has {n}"
                )
        self.calibration = calibration
        self.noise = as_scalar(noise, "noise", positive=True)
        self.model_error = as_scalar(model_error, "model_error", nonnegative=True)
        self.n_starts = as_int(n_starts, "n_starts", minimum=1)
        self.significance = as_scalar(significance, "significance", nonnegative=True)
        if self.significance >= 1:
            raise ValueError(f"significance must be in [0, 1), got {self.significance}")
        s = jnp.asarray(self.sensor_positions)
        mag = self.moment_magnitude

        def model(params, frame):
            B = _dipole_field(params[:3], mag * _axis(params[3:5], frame), s)
            if self.estimate_background:
                B = B + params[5:8]
            return B.ravel()

        self._model = jax.jit(model)
        self._jac = jax.jit(jax.jacfwd(model))
        self._batch_field = jax.jit(jax.vmap(lambda p, u: _dipole_field(p, mag * u, s).ravel()))

    @cached_property
    def _candidates(self):
        """Grid-search candidates (positions, axes) and their fields: geometry only, so once."""
        lo, hi = self.workspace
        axes = [np.linspace(lo[i], hi[i], 7) for i in range(3)]
        P = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        # directions: a Fibonacci sphere of 26 axes
        k = np.arange(26) + 0.5
        polar, azim = np.arccos(1 - 2 * k / 26), np.pi * (1 + 5**0.5) * k
        U = np.stack([np.sin(polar) * np.cos(azim), np.sin(polar) * np.sin(azim), np.cos(polar)], 1)
        PP = np.repeat(P, len(U), axis=0)
        UU = np.tile(U, (len(P), 1))
        # keep candidates away from the sensors themselves
        d = np.linalg.norm(PP[:, None, :] - self.sensor_positions[None], axis=-1).min(axis=1)
        keep = d > 1e-3
        PP, UU = PP[keep], UU[keep]
        where = np.unique(PP, axis=0, return_inverse=True)[1].ravel()  # grid position index
        pred = np.asarray(self._batch_field(PP, UU))
        # with a background, the best uniform offset for a candidate is its mean residual per
        # axis: the cost compares fields with their per-axis means removed
        centred = pred.reshape(len(pred), -1, 3)
        if self.estimate_background:
            centred = centred - centred.mean(axis=1, keepdims=True)
        centred = centred.reshape(len(pred), -1)
        return PP, UU, pred, where, centred, np.sum(centred**2, axis=1)

    def _grid_starts(self, readings, k: int):
        """The k best grid candidates (position, axis, background), best first, no two within
        one grid step of each other (so the starts are different basins, not neighbours)."""
        PP, UU, pred, where, centred, norm2 = self._candidates
        y = readings.ravel()
        yc = readings - readings.mean(axis=0) if self.estimate_background else readings
        # |yc - c|^2 up to the constant |yc|^2
        cost = norm2 - 2.0 * (centred @ yc.ravel())
        lo, hi = self.workspace
        step = np.linalg.norm((hi - lo) / 6.0)
        # candidates sharing a grid position are neighbours: rank positions by their best axis
        order = np.lexsort((cost, where))  # by position, then cost
        first = np.r_[True, where[order][1:] != where[order][:-1]]
        best_at = order[first]
        starts = []
        for idx in best_at[np.argsort(cost[best_at])]:
            p = PP[idx]
            if all(np.linalg.norm(p - q[0]) > step for q in starts):
                background = (y - pred[idx]).reshape(-1, 3).mean(axis=0)
                starts.append((p, UU[idx], background))
                if len(starts) == k:
                    break
        return starts

    def solve(self, readings, initial_guess: MagnetPose | None = None) -> MagnetPose:
        """Fit the pose to readings (n, 3) [T].

        Args:
            readings: one 3-axis reading per sensor.
            initial_guess: the last `MagnetPose` (warm start: one Levenberg-Marquardt
                run from it); None for a cold solve from up to ``n_starts`` grid candidates.

        Returns:
            the `MagnetPose` with the lowest residual found, with its verdict
            (``converged`` only when the verdict passes; see the class docstring). After a
            failed warm solve, a cold one (``initial_guess=None``) may recover the track.
        """
        B = as_float_array(readings, "readings", trailing=(3,), ndim=2)
        if B.shape != self.sensor_positions.shape:
            raise ValueError(
                f"readings must have shape {self.sensor_positions.shape}, got {B.shape}"
            )
        if self.calibration is not None:
            B = self.calibration.apply(B)
        if initial_guess is not None:
            if not isinstance(initial_guess, MagnetPose):
                raise TypeError("initial_guess must be a MagnetPose (or None)")
            g = initial_guess
            return self._fit(B, g.position, g.direction, g.background)
        # A start can stop in a wrong local minimum whose residual still passes the verdict
        # (the model error allows 2.5 % per reading); which basin the first start falls into
        # can then hang on the last bits of floating point. So a cold solve runs starts until
        # the best passing minimum has been reached from two distinct starts.
        best, evaluations, tried = None, 0, 0
        minima = []  # [pose, starts that reached it] for each distinct passing minimum
        for p0, u0, b0 in self._grid_starts(B, self.n_starts):
            pose = self._fit(B, p0, u0, b0)
            evaluations += pose.n_evaluations
            tried += 1
            if best is None or pose.residual < best.residual:
                best = pose
            if not pose.converged:
                continue
            for entry in minima:
                if _same_minimum(entry[0], pose):
                    entry[1] += 1
                    break
            else:
                minima.append([pose, 1])
            top = min(minima, key=lambda e: e[0].chi2)
            if top[1] >= 2:
                break
        if minima:
            best, agree = min(minima, key=lambda e: e[0].chi2)
        else:
            agree = 0
        return replace(best, n_evaluations=evaluations, n_starts=tried, n_agree=agree)

    def _fit(self, B, p0, u0, b0) -> MagnetPose:
        """Levenberg-Marquardt from (p0, u0, b0) and the verdict on its answer.

        The axis chart u = normalise(u0 + a e1 + b e2) covers the hemisphere around u0 and
        flattens towards its rim: an axis more than 90 degrees from the start is reached only as
        (a, b) runs off to infinity, where the cost no longer changes and the solver stops on
        its tolerance short of the minimum. So when the answer lies more than 45 degrees from
        the chart's centre (|(a, b)| > 1), the chart is re-centred on it and the fit resumed.
        """
        frame = _frame(u0)
        x0 = np.concatenate([p0, np.zeros(2)] + ([b0] if self.estimate_background else []))
        # fields of 1e-5 T: scale residuals to uT so the solver's tolerances mean something
        scale = 1e6
        y = B.ravel()

        def fun(x):
            return (np.asarray(self._model(x, frame)) - y) * scale

        def jac(x):
            return np.asarray(self._jac(x, frame)) * scale

        nfev = 0
        for _ in range(MAX_RECENTRES + 1):
            sol = least_squares(fun, x0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
            nfev += sol.nfev
            if np.linalg.norm(sol.x[3:5]) <= 1.0:
                break
            frame = _frame(np.asarray(_axis(sol.x[3:5], frame)))
            x0 = sol.x.copy()
            x0[3:5] = 0.0
        regular_chart = np.linalg.norm(sol.x[3:5]) <= 1.0
        x = sol.x
        r = sol.fun / scale
        dof = max(r.size - x.size, 1)
        s2 = float(r @ r) / dof
        J = sol.jac / scale
        try:
            cov = s2 * np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            cov = np.full((x.size, x.size), np.inf)
        background = x[5:8] if self.estimate_background else np.zeros(3)
        # the chi-square of the residual for the stated noise and model error
        magnet_field = (y + r).reshape(-1, 3) - background  # the model's field at x
        var = self.noise**2 + (self.model_error * np.linalg.norm(magnet_field, axis=1)) ** 2
        chi2 = float(np.sum(r.reshape(-1, 3) ** 2 / var[:, None]))
        p_value = float(_chi2_sf(chi2, dof))
        position = x[:3].copy()
        lo, hi = self.workspace
        if not (sol.success and regular_chart):
            verdict = "solver did not converge"
        elif p_value < self.significance:
            verdict = "residual too large for the noise"
        elif np.any(position < lo) or np.any(position > hi):
            verdict = "outside the workspace"
        elif not np.all(np.isfinite(cov)) or np.any(np.linalg.eigvalsh(cov[:5, :5]) <= 0):
            verdict = "covariance not finite"
        else:
            verdict = "ok"
        return MagnetPose(
            position=position,
            direction=np.asarray(_axis(x[3:5], frame)),
            background=np.array(background),
            residual=float(np.sqrt(np.mean(r**2))),
            covariance=cov[:5, :5],
            converged=verdict == "ok",
            n_evaluations=int(nfev),
            verdict=verdict,
            chi2=chi2,
            p_value=p_value,
        )


MAX_RECENTRES = 4  # re-centrings of the axis chart in one fit (one is almost always enough)
SAME_MINIMUM = 1e-4  # [m]: two fits this close (and within 1e-3 rad) are one minimum


def _same_minimum(a: MagnetPose, b: MagnetPose) -> bool:
    """Whether two fits stopped at the same minimum (LM runs into one basin agree to ~1e-9)."""
    close = np.linalg.norm(a.position - b.position) < SAME_MINIMUM
    return bool(close and np.linalg.norm(a.direction - b.direction) < 1e-3)


def _chi2_sf(x, dof):
    from scipy.stats import chi2

    return chi2.sf(x, dof)
