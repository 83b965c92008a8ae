"""Calibration of a magnetometer array for magnet localization.

A real 3-axis magnetometer reads B_meas = G B + o: a gain and misalignment matrix G (3 x 3,
near the identity) and an offset o (hard iron, tens of uT), both per sensor; and the Earth's field
e is always there. This module estimates every G_i, o_i and e from two recordings, with no
other instrument than the magnet itself:

1. **the magnet at known poses** (positions and axes, e.g. in a fixture or measured with a
   tracker), the array in its working orientation: sensor i then reads
   B_ij = G_i d_ij + c_i with d_ij the dipole field (known) and c_i = G_i e + o_i, linear in
   (G_i, c_i): a least-squares fit per sensor (at least 4 poses whose fields span 3-D);
2. **the array turned by hand into several orientations without the magnet** (the rotations
   need not be known): then B_ik - c_i = G_i (Q_k^T e - e), so w_ik = G_i^-1 (B_ik - c_i)
   satisfies |w_ik + e| = |e|, i.e. 2 w_ik . e = -|w_ik|^2, linear in e; with e, o_i = c_i - G_i e.

`MagnetometerCalibration.apply` turns raw readings into the magnet's field alone,
G_i^-1 (B_i - o_i) - e, which is what [`MagnetLocalizer`][continuumkit.localization.MagnetLocalizer]
fits (give it ``calibration=``). e is in the array frame of the working orientation: the array must
not be turned during use.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from continuumkit._validation import as_float_array, as_scalar

__all__ = ["FORMAT_VERSION", "MagnetometerCalibration", "calibrate_magnetometers"]

FORMAT_VERSION = 1


@dataclass(frozen=True, eq=False)
class MagnetometerCalibration:
    """Per-sensor gains and offsets of an array and the Earth field.

    Attributes:
        gains: (n, 3, 3) G_i (reading = G_i B + o_i).
        offsets: (n, 3) o_i [T].
        earth_field: (3,) e [T] in the array frame (working orientation).
        residual: RMS misfit of the calibration recordings [T].
    """

    gains: np.ndarray
    offsets: np.ndarray
    earth_field: np.ndarray
    residual: float = 0.0

    def __post_init__(self):
        G = as_float_array(self.gains, "gains", trailing=(3, 3), ndim=3)
        o = as_float_array(self.offsets, "offsets", trailing=(3,), ndim=2)
        e = as_float_array(self.earth_field, "earth_field", trailing=(3,), ndim=1)
        if o.shape[0] != G.shape[0]:
            raise ValueError(f"offsets must have {G.shape[0]} rows like gains, got {o.shape}")
        if np.any(np.abs(np.linalg.det(G)) < 1e-6):
            raise ValueError("gains must be invertible 3 x 3 matrices")
        object.__setattr__(self, "gains", G)
        object.__setattr__(self, "offsets", o)
        object.__setattr__(self, "earth_field", e)
        object.__setattr__(self, "residual", as_scalar(self.residual, "residual", nonnegative=True))
        object.__setattr__(self, "_inverse", np.linalg.inv(G))

    @property
    def n_sensors(self) -> int:
        return int(self.gains.shape[0])

    def apply(self, readings, subtract_earth: bool = True) -> np.ndarray:
        """Raw readings (..., n, 3) [T] -> the field at each sensor G_i^-1 (B_i - o_i), minus
        the Earth field unless ``subtract_earth=False``."""
        B = as_float_array(readings, "readings", trailing=(self.n_sensors, 3))
        out = np.einsum("nij,...nj->...ni", self._inverse, B - self.offsets)
        return out - self.earth_field if subtract_earth else out

    def save(self, path) -> Path:
        """Write to one ``.npz`` (format version `FORMAT_VERSION`)."""
        from continuumkit.savefile import write_npz

        return write_npz(
            path,
            "magnetometer-calibration",
            FORMAT_VERSION,
            gains=self.gains,
            offsets=self.offsets,
            earth_field=self.earth_field,
            residual=np.asarray(self.residual),
        )

    @classmethod
    def load(cls, path) -> MagnetometerCalibration:
        """Read a calibration written by `save`, every entry checked."""
        from continuumkit.savefile import read_npz

        with read_npz(path) as f:
            f.header("magnetometer-calibration", FORMAT_VERSION)
            G = f.array("gains", (None, 3, 3))
            try:
                return cls(
                    G,
                    f.array("offsets", (G.shape[0], 3)),
                    f.array("earth_field", (3,)),
                    float(f.array("residual", (), nonnegative=True)),
                )
            except ValueError as exc:
                raise f.fail(str(exc)) from None


def calibrate_magnetometers(
    sensor_positions,
    moment_magnitude,
    magnet_positions,
    magnet_directions,
    magnet_readings,
    rotation_readings,
) -> MagnetometerCalibration:
    """Estimate gains, offsets and the Earth field from two recordings (module docstring).

    Args:
        sensor_positions: (n, 3) [m].
        moment_magnitude: |m| of the calibration magnet [A m^2].
        magnet_positions: (J, 3) the known magnet positions (J >= 4), array in its working
            orientation.
        magnet_directions: (J, 3) the known magnet axes at those positions.
        magnet_readings: (J, n, 3) raw readings [T] at those poses.
        rotation_readings: (K, n, 3) raw readings [T] without the magnet, the array in K >= 3
            different orientations (unknown; turn it about at least two axes).

    Returns:
        `MagnetometerCalibration`.
    """
    from continuumkit.localization.magnet import dipole_field

    S = as_float_array(sensor_positions, "sensor_positions", trailing=(3,), ndim=2)
    n = S.shape[0]
    mag = as_scalar(moment_magnitude, "moment_magnitude", positive=True)
    P = as_float_array(magnet_positions, "magnet_positions", trailing=(3,), ndim=2)
    U = as_float_array(magnet_directions, "magnet_directions", trailing=(3,), ndim=2)
    if P.shape != U.shape:
        raise ValueError(f"magnet_directions must match magnet_positions {P.shape}, got {U.shape}")
    if P.shape[0] < 4:
        raise ValueError(f"magnet_positions: at least 4 known poses are needed, got {P.shape[0]}")
    norms = np.linalg.norm(U, axis=1, keepdims=True)
    if np.any(norms == 0):
        raise ValueError("magnet_directions must be non-zero")
    Bm = as_float_array(magnet_readings, "magnet_readings", trailing=(n, 3), ndim=3)
    if Bm.shape[0] != P.shape[0]:
        raise ValueError(f"magnet_readings must have {P.shape[0]} poses, got {Bm.shape[0]}")
    Br = as_float_array(rotation_readings, "rotation_readings", trailing=(n, 3), ndim=3)
    if Br.shape[0] < 3:
        raise ValueError(
            f"rotation_readings: at least 3 orientations are needed, got {Br.shape[0]}"
        )

    D = dipole_field(P, mag * U / norms, S)  # (J, n, 3) the true magnet fields
    gains, consts, misfit = np.empty((n, 3, 3)), np.empty((n, 3)), []
    for i in range(n):
        # B_ij = G_i d_ij + c_i: one least-squares problem [d 1] [G^T; c^T] = B
        A = np.hstack([D[:, i], np.ones((D.shape[0], 1))])
        if (
            np.linalg.matrix_rank(
                A[:, :3] - A[:, :3].mean(axis=0), tol=1e-3 * np.abs(A[:, :3]).max()
            )
            < 3
        ):
            raise ValueError(
                f"magnet_positions: the fields at sensor {i} do not span 3-D; use more varied "
                "poses (different positions and axes around every sensor)"
            )
        X, *_ = np.linalg.lstsq(A, Bm[:, i], rcond=None)
        gains[i], consts[i] = X[:3].T, X[3]
        misfit.append(Bm[:, i] - A @ X)
    inv = np.linalg.inv(gains)
    W = np.einsum("nij,knj->kni", inv, Br - consts)  # w_ik = Q_k^T e - e
    A = 2.0 * W.reshape(-1, 3)
    b = -np.sum(W**2, axis=-1).reshape(-1)
    if np.linalg.matrix_rank(A, tol=1e-3 * max(np.abs(A).max(), 1e-30)) < 3:
        raise ValueError(
            "rotation_readings: the orientations do not determine the Earth field; turn the "
            "array about at least two different axes"
        )
    e, *_ = np.linalg.lstsq(A, b, rcond=None)
    offsets = consts - np.einsum("nij,j->ni", gains, e)
    # the rotation data's misfit in field units: | |w + e| - |e| |
    rot_misfit = np.linalg.norm(W + e, axis=-1) - np.linalg.norm(e)
    r = np.concatenate([np.concatenate(misfit).ravel(), rot_misfit.ravel()])
    return MagnetometerCalibration(gains, offsets, e, float(np.sqrt(np.mean(r**2))))
