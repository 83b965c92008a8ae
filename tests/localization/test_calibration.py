"""Magnetometer-array calibration: known offsets, gains and Earth field are recovered from
simulated recordings, and the calibrated localizer is as accurate as with ideal sensors."""

import numpy as np
import pytest

from continuumkit import geometry
from continuumkit.localization import (
    MagnetLocalizer,
    MagnetometerCalibration,
    calibrate_magnetometers,
    dipole_field,
    ring_magnet_moment,
    sensor_array,
)

S = sensor_array()
MAG = ring_magnet_moment()
EARTH = np.array([18e-6, -42e-6, 25e-6])  # ~52 uT


def _sensors(rng):
    n = len(S)
    gains = np.eye(3) + rng.normal(scale=0.04, size=(n, 3, 3))  # 4 % gain and misalignment
    offsets = rng.normal(scale=8e-6, size=(n, 3))  # hard iron, ~8 uT
    return gains, offsets


def _read(gains, offsets, field, rng, noise):
    return (
        np.einsum("nij,...nj->...ni", gains, field)
        + offsets
        + rng.normal(scale=noise, size=field.shape)
    )


def _recordings(rng, noise, J=40, K=30):
    gains, offsets = _sensors(rng)
    P = np.column_stack(
        [rng.uniform(-0.08, 0.08, J), rng.uniform(-0.01, 0.06, J), rng.uniform(0.05, 0.35, J)]
    )
    U = rng.normal(size=(J, 3))
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    Bm = _read(gains, offsets, dipole_field(P, MAG * U, S) + EARTH, rng, noise)
    Q = geometry.so3_exp(rng.normal(scale=1.5, size=(K, 3)))  # unknown orientations
    Br = _read(
        gains,
        offsets,
        np.broadcast_to(np.einsum("kji,j->ki", Q, EARTH)[:, None], (K, len(S), 3)),
        rng,
        noise,
    )
    return gains, offsets, P, U, Bm, Br


def test_noise_free_recordings_recover_every_parameter_exactly():
    rng = np.random.default_rng(0)
    gains, offsets, P, U, Bm, Br = _recordings(rng, noise=0.0)
    cal = calibrate_magnetometers(S, MAG, P, U, Bm, Br)
    np.testing.assert_allclose(cal.gains, gains, atol=1e-9)
    np.testing.assert_allclose(cal.offsets, offsets, atol=1e-12)
    np.testing.assert_allclose(cal.earth_field, EARTH, atol=1e-12)
    assert cal.residual < 1e-12


def test_noisy_recordings_recover_offsets_and_gains_and_fix_localization(tmp_path):
    rng = np.random.default_rng(1)
    gains, offsets, P, U, Bm, Br = _recordings(rng, noise=30e-9, J=60, K=40)
    cal = calibrate_magnetometers(S, MAG, P, U, Bm, Br)
    assert np.abs(cal.offsets - offsets).max() < 0.3e-6  # 0.3 uT against 8 uT offsets
    assert np.abs(cal.gains - gains).max() < 5e-3
    assert np.abs(cal.earth_field - EARTH).max() < 0.3e-6
    assert 10e-9 < cal.residual < 100e-9  # the noise level
    back = MagnetometerCalibration.load(cal.save(tmp_path / "cal.npz"))
    np.testing.assert_array_equal(back.gains, cal.gains)

    # localization on raw readings of this array: without the calibration the errors are large
    raw_loc = MagnetLocalizer(S, MAG)
    cal_loc = MagnetLocalizer(S, MAG, calibration=cal)
    errors_raw, errors_cal = [], []
    for _ in range(8):
        p = np.array([rng.uniform(-0.05, 0.05), rng.uniform(0.0, 0.04), rng.uniform(0.1, 0.3)])
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        B = _read(gains, offsets, dipole_field(p, MAG * u, S) + EARTH, rng, 30e-9)
        errors_raw.append(np.linalg.norm(raw_loc.solve(B).position - p))
        errors_cal.append(np.linalg.norm(cal_loc.solve(B).position - p))
    assert np.median(errors_cal) < 1e-3  # sub-millimetre once calibrated
    assert np.median(errors_raw) > 5 * np.median(errors_cal)


def test_bad_calibration_input_is_named():
    rng = np.random.default_rng(2)
    _, _, P, U, Bm, Br = _recordings(rng, noise=0.0, J=6, K=4)
    with pytest.raises(ValueError, match="at least 4 known poses"):
        calibrate_magnetometers(S, MAG, P[:3], U[:3], Bm[:3], Br)
    with pytest.raises(ValueError, match="at least two different axes"):
        calibrate_magnetometers(S, MAG, P, U, Bm, np.repeat(Br[:1], 4, axis=0))
    with pytest.raises(ValueError, match=r"magnet_readings must have shape"):
        calibrate_magnetometers(S, MAG, P, U, Bm[:, :3], Br)
    with pytest.raises(ValueError, match="calibration is for 8 sensors"):
        MagnetLocalizer(S[:4], MAG, calibration=calibrate_magnetometers(S, MAG, P, U, Bm, Br))
